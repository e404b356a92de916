//! The compass swing: an automatic calibration that needs no surveyed points (issue 8).
//!
//! The paper calibrates its compass against eight surveyed points on a circle (Section 2.3).
//! The swing needs none: the robot drives short straight legs on eight headings, 45° apart
//! ([`SwingPattern`], an octagon that ends where it began), and over every straight stretch the
//! RTK course over ground is the true heading while the mean raw compass reading is what the
//! compass makes of it. [`SwingFit`] collects those pairs as [`HeadingAzimuth`] samples (the
//! course standing in for the paper's Eq. 6 azimuth) and fits the 5-coefficient model with
//! [`fit_five_coefficient`]. The straight-stretch detection is the bias learner's
//! ([`crate::estimate::CompassBias`]), so the two agree on what "straight" means.
//!
//! What is fitted is the compass against the course over ground: a steady crab angle (a cross
//! slope) enters the model, so swing on level ground. [`simulate`] drives the swing on the
//! simulated robot and fits it, to see how well the simulator's own deviation comes back.
//!
//! ```
//! use tramline_core::calibrate::FiveCoefficient;
//! use tramline_core::estimate::BiasObservation;
//! use tramline_core::geo::En;
//! use tramline_core::swing::{SwingFit, SwingParams};
//!
//! let truth = FiveCoefficient { a_deg: 3.0, b_deg: 1.0, c_deg: -0.5, d_deg: 0.8, e_deg: 2.0 };
//! let mut fit = SwingFit::new(SwingParams::default())?;
//! for k in 0..8 {
//!     let course = 45.0 * f64::from(k);
//!     for i in 0..60 {
//!         fit.observe(&BiasObservation {
//!             position: En::default().offset(course, 0.1 * f64::from(i)),
//!             heading_deg: course + truth.deviation_deg(course),
//!             speed_mps: 1.0,
//!             yaw_rate_dps: 0.0,
//!         });
//!     }
//!     fit.interrupt();
//! }
//! let result = fit.fit()?;
//! assert_eq!(result.headings, 8);
//! assert!((result.model.e_deg - 2.0).abs() < 1e-6);
//! # Ok::<(), tramline_core::swing::SwingError>(())
//! ```

use serde::{Deserialize, Serialize};
use thiserror::Error;

use crate::angle::wrap_360;
use crate::autopilot::AutopilotConfig;
use crate::calibrate::{
    Calibration, CalibrationError, FiveCoefficient, HeadingAzimuth, fit_five_coefficient, residuals,
};
use crate::error::{InvalidValue, in_range, positive};
use crate::estimate::BiasObservation;
use crate::estimate::bias::{Stretch, straight_stretch_step};
use crate::geo::{En, EnuFrame, LatLon};
use crate::guide::GuidanceKind;
use crate::mission::{Leg, Mission, MissionError};
use crate::sensors::FixQuality;
use crate::sim::SimConfig;
use crate::trial::{TerrainPlan, TrialConfig, TrialError, run_mission_trial};

/// The number of heading sectors of a swing, 45° each, centred on 0°, 45° … 315°.
pub const SECTORS: usize = 8;

/// The width of one heading sector, degrees.
pub const SECTOR_DEG: f64 = 360.0 / SECTORS as f64;

/// Why a swing could not be planned, run or fitted.
#[derive(Debug, Error)]
pub enum SwingError {
    /// A setting was NaN, infinite or out of range; the message names it.
    #[error(transparent)]
    Invalid(#[from] InvalidValue),
    /// The swing's stretches did not cover enough heading sectors for the fit.
    #[error(
        "the swing covered {got} of {SECTORS} heading sectors, at least {needed} are needed; \
         no straight stretch at {}",
        missing_list(.missing_deg)
    )]
    TooFewHeadings {
        /// The least number of sectors accepted, [`SwingParams::min_sectors`].
        needed: usize,
        /// The number covered.
        got: usize,
        /// The centres of the sectors without a stretch, degrees.
        missing_deg: Vec<f64>,
    },
    /// The least-squares fit failed.
    #[error("the five-coefficient fit: {0}")]
    Fit(#[from] CalibrationError),
    /// The swing pattern is not a valid mission.
    #[error("swing pattern: {0}")]
    Mission(#[from] MissionError),
    /// The simulated swing could not run.
    #[error("simulated swing: {0}")]
    Trial(#[from] TrialError),
}

fn missing_list(missing: &[f64]) -> String {
    missing
        .iter()
        .map(|d| format!("{d:.0}°"))
        .collect::<Vec<_>>()
        .join(", ")
}

/// The swing's legs: [`SECTORS`] straight legs, `leg_length_m` long, on the headings
/// `first_heading_deg`, `+45°` … `+315°`, each starting where the last ended (an octagon
/// driven clockwise, back to its start).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct SwingPattern {
    /// Length of each leg, metres. 10 m: some six 1.5 m stretches per heading; 6 m legs leave
    /// about three, and the fit off the simulator's deviation grows from 0.25° to 0.8°.
    pub leg_length_m: f64,
    /// Heading of the first leg, degrees.
    pub first_heading_deg: f64,
}

impl Default for SwingPattern {
    fn default() -> Self {
        Self {
            leg_length_m: 10.0,
            first_heading_deg: 0.0,
        }
    }
}

impl SwingPattern {
    /// Checks every field; the error names the one that is wrong.
    pub fn validate(self) -> Result<Self, InvalidValue> {
        in_range("swing.leg_length_m", self.leg_length_m, 1.0, 1000.0)?;
        in_range(
            "swing.first_heading_deg",
            self.first_heading_deg,
            -360.0,
            360.0,
        )?;
        Ok(self)
    }

    /// The heading of leg `k` (0-based), degrees in `[0, 360)`.
    pub fn heading_deg(&self, k: usize) -> f64 {
        wrap_360(self.first_heading_deg + SECTOR_DEG * k as f64)
    }

    /// The swing as a mission from `start`: eight legs numbered as lines 1–8.
    ///
    /// ```
    /// use tramline_core::geo::LatLon;
    /// use tramline_core::swing::SwingPattern;
    /// let start = LatLon::new(36.94, 30.84).unwrap();
    /// let m = SwingPattern::default().mission(start).unwrap();
    /// assert_eq!(m.line_count(), 8);
    /// ```
    ///
    /// # Errors
    ///
    /// [`SwingError::Invalid`] for a bad setting, [`SwingError::Mission`] for a bad start.
    pub fn mission(&self, start: LatLon) -> Result<Mission, SwingError> {
        let p = self.validate()?;
        let frame = EnuFrame::new(start)
            .map_err(|source| MissionError::BadWaypoint { index: 0, source })?;
        let mut at = En::default();
        let mut legs = Vec::with_capacity(SECTORS);
        for k in 0..SECTORS {
            let next = at.offset(p.heading_deg(k), p.leg_length_m);
            legs.push(Leg {
                from: frame.to_geodetic(at),
                to: frame.to_geodetic(next),
                line: u32::try_from(k + 1).ok(),
            });
            at = next;
        }
        Ok(Mission::from_legs(legs)?)
    }
}

/// Settings of the swing fit.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct SwingParams {
    /// Length of one straight stretch, metres (1.5 m: 0.8° of course noise from RTK fixes).
    pub baseline_m: f64,
    /// Slowest speed that counts as driving, m/s.
    pub min_speed_mps: f64,
    /// Fastest estimated yaw rate that counts as straight, degrees per second. 12°/s: the line
    /// follower's corrections on an uncalibrated compass turn at up to 10°/s, and a stretch's
    /// mean heading still matches its chord; the in-place pivot is kept out by the speed.
    pub max_yaw_rate_dps: f64,
    /// The fewest heading sectors (of [`SECTORS`]) the fit accepts.
    pub min_sectors: usize,
    /// The compass's output lag, seconds: each raw reading is advanced by `lag × yaw rate`
    /// before it is averaged ([`AutopilotConfig::HMR3000_LAG_S`]; the steady-turn form of the
    /// autopilot's correction, which also follows a turn's start and stop).
    /// Without it the steering corrections within a stretch, mostly one way while an
    /// uncalibrated compass pulls the robot off the line, bias the mean reading.
    pub compass_lag_s: f64,
}

impl Default for SwingParams {
    fn default() -> Self {
        Self {
            baseline_m: 1.5,
            min_speed_mps: 0.5,
            max_yaw_rate_dps: 12.0,
            min_sectors: 5,
            compass_lag_s: AutopilotConfig::HMR3000_LAG_S,
        }
    }
}

impl SwingParams {
    /// Checks every field; the error names the one that is wrong.
    pub fn validate(self) -> Result<Self, InvalidValue> {
        in_range("swing.baseline_m", self.baseline_m, 0.1, 100.0)?;
        in_range("swing.min_speed_mps", self.min_speed_mps, 0.0, 10.0)?;
        positive("swing.max_yaw_rate_dps", self.max_yaw_rate_dps)?;
        // Five coefficients need five distinct headings.
        in_range(
            "swing.min_sectors",
            self.min_sectors as f64,
            5.0,
            SECTORS as f64,
        )?;
        in_range("swing.compass_lag_s", self.compass_lag_s, 0.0, 5.0)?;
        Ok(self)
    }
}

/// The sector (0 … 7) of a course, degrees: sector `k` is centred on `45° · k`.
pub fn sector_of(course_deg: f64) -> usize {
    ((wrap_360(course_deg) / SECTOR_DEG).round() as usize) % SECTORS
}

/// The swing's accumulator: fed every control tick, it keeps one [`HeadingAzimuth`] sample
/// (mean raw compass reading, course over ground) per straight stretch, and fits them.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SwingFit {
    params: SwingParams,
    stretch: Option<Stretch>,
    samples: Vec<HeadingAzimuth>,
}

/// The fitted swing.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct SwingResult {
    /// The fitted deviation model, `δ(θ)` of the true heading θ.
    pub model: FiveCoefficient,
    /// RMS of the fitted model's residuals over the stretches, degrees.
    pub residual_rms_deg: f64,
    /// Largest absolute residual over the stretches, degrees.
    pub residual_max_deg: f64,
    /// The number of straight stretches fitted.
    pub samples: usize,
    /// The number of heading sectors with at least one stretch.
    pub headings: usize,
    /// Stretches per sector, sector `k` centred on `45° · k`.
    pub sector_counts: [usize; SECTORS],
}

impl SwingFit {
    /// An empty accumulator.
    ///
    /// # Errors
    ///
    /// [`SwingError::Invalid`] naming a bad setting.
    pub fn new(params: SwingParams) -> Result<Self, SwingError> {
        Ok(Self {
            params: params.validate()?,
            stretch: None,
            samples: Vec::with_capacity(64),
        })
    }

    /// Its settings.
    pub fn params(&self) -> &SwingParams {
        &self.params
    }

    /// Feeds one tick: `o.position` the turning centre from an RTK-fixed fix (local frame),
    /// `o.heading_deg` the **raw** compass reading, speed and yaw rate from the estimate.
    /// Returns the sample when a straight stretch was completed.
    pub fn observe(&mut self, o: &BiasObservation) -> Option<HeadingAzimuth> {
        let p = self.params;
        let advanced = BiasObservation {
            heading_deg: o.heading_deg + p.compass_lag_s * o.yaw_rate_dps,
            ..*o
        };
        let s = straight_stretch_step(
            &mut self.stretch,
            &advanced,
            p.baseline_m,
            p.min_speed_mps,
            p.max_yaw_rate_dps,
        )?;
        let sample = HeadingAzimuth {
            heading_deg: wrap_360(s.heading_deg),
            azimuth_deg: s.course_deg,
        };
        self.samples.push(sample);
        Some(sample)
    }

    /// Forgets the stretch in progress (no RTK fix, no compass, no estimate).
    pub fn interrupt(&mut self) {
        self.stretch = None;
    }

    /// The samples collected so far.
    pub fn samples(&self) -> &[HeadingAzimuth] {
        &self.samples
    }

    /// Stretches per heading sector.
    pub fn sector_counts(&self) -> [usize; SECTORS] {
        let mut counts = [0; SECTORS];
        for s in &self.samples {
            counts[sector_of(s.azimuth_deg)] += 1;
        }
        counts
    }

    /// Fits the five coefficients to the stretches collected.
    ///
    /// # Errors
    ///
    /// [`SwingError::TooFewHeadings`] (naming the empty sectors) when fewer than
    /// [`SwingParams::min_sectors`] sectors have a stretch; [`SwingError::Fit`] when the
    /// least-squares fit fails.
    pub fn fit(&self) -> Result<SwingResult, SwingError> {
        let sector_counts = self.sector_counts();
        let headings = sector_counts.iter().filter(|&&n| n > 0).count();
        if headings < self.params.min_sectors {
            return Err(SwingError::TooFewHeadings {
                needed: self.params.min_sectors,
                got: headings,
                missing_deg: (0..SECTORS)
                    .filter(|&k| sector_counts[k] == 0)
                    .map(|k| SECTOR_DEG * k as f64)
                    .collect(),
            });
        }
        let model = fit_five_coefficient(&self.samples)?;
        let r = residuals(&self.samples, &Calibration::FiveCoefficient(model))?;
        Ok(SwingResult {
            model,
            residual_rms_deg: r.rms_deg,
            residual_max_deg: r.max_abs_deg,
            samples: self.samples.len(),
            headings,
            sector_counts,
        })
    }
}

/// Feeds one tick of sensor data to `fit`: the fix (as a local position) only if RTK-fixed,
/// the compass only if valid, the estimate's speed and yaw rate; anything missing interrupts
/// the stretch. The helper for every face that drives a swing.
pub fn feed(
    fit: &mut SwingFit,
    rtk_position: Option<En>,
    raw_compass_deg: Option<f64>,
    speed_and_yaw_rate: Option<(f64, f64)>,
) -> Option<HeadingAzimuth> {
    match (rtk_position, raw_compass_deg, speed_and_yaw_rate) {
        (Some(position), Some(heading_deg), Some((speed_mps, yaw_rate_dps))) => {
            fit.observe(&BiasObservation {
                position,
                heading_deg,
                speed_mps,
                yaw_rate_dps,
            })
        }
        _ => {
            fit.interrupt();
            None
        }
    }
}

/// The autopilot that drives a swing: Tramline's line follower with a gentle return (0.8 m,
/// damping 1.5), with no compass calibration (the swing measures the raw compass) and no bias
/// learner. The shipped return (0.44 m, tuned for the least XTE on a calibrated compass) chases
/// an uncalibrated compass's error at more than the 12°/s a stretch may turn, and the swing
/// then found too few straight stretches in some headings.
pub fn swing_autopilot() -> AutopilotConfig {
    let mut ap = AutopilotConfig::for_guidance(GuidanceKind::Tramline);
    if let crate::guide::Guidance::Tramline(law) = &mut ap.guidance {
        law.params.return_length_m = 0.8;
        law.params.damping = 1.5;
        law.params.integral_gain_per_m3 = 0.3 / (0.8 * 0.8 * 0.8);
    }
    ap.calibration = Calibration::None;
    ap.compass_bias.enabled = false;
    // The compass is not calibrated yet: its headings are off by the deviation the swing is
    // there to find, up to 10° on the paper's robot. Trusted at the calibrated 0.5°, the
    // filter's heading sits that far from the GPS's course, the fixes fail its gate in turn
    // and the robot weaves at ±13°/s, beyond what a stretch may turn (north and south kept 2–4
    // stretches of 6, seeds 1–6). Over those seeds 3° fitted best (worst coefficient 0.07–0.22°
    // off, mean 0.14°; 2°: 0.13–0.30°; 5°: 0.10–0.20°, mean 0.16°; 8°: 0.11–0.22°).
    ap.filter.compass_sigma_deg = 3.0;
    ap.filter.compass_warning_sigma_deg = 3.0;
    ap
}

/// A simulated swing: where, the simulated robot and its seed.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SwingSimConfig {
    /// Where the swing starts.
    pub start: LatLon,
    /// The legs.
    pub pattern: SwingPattern,
    /// The fit.
    pub params: SwingParams,
    /// The simulated robot and sensors (its compass deviation is what the swing should find).
    pub sim: SimConfig,
    /// The seed of every random process.
    pub seed: u64,
}

impl SwingSimConfig {
    /// The default swing at the paper's field with seed `seed`.
    pub fn new(seed: u64) -> Result<Self, SwingError> {
        let start = LatLon::new(36.94, 30.84)
            .map_err(|source| MissionError::BadWaypoint { index: 0, source })?;
        Ok(Self {
            start,
            pattern: SwingPattern::default(),
            params: SwingParams::default(),
            sim: SimConfig::default(),
            seed,
        })
    }
}

/// The outcome of a simulated swing.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SwingSimResult {
    /// The fit.
    pub fit: SwingResult,
    /// The stretches it was fitted to (mean raw compass reading, course over ground).
    pub samples: Vec<HeadingAzimuth>,
    /// The simulator's true deviation, for comparison.
    pub truth: FiveCoefficient,
    /// True when every leg was driven.
    pub completed: bool,
    /// Simulated time, seconds.
    pub duration_s: f64,
}

/// Drives the swing on the simulated robot (level, smooth ground) with [`swing_autopilot`] and
/// fits what it saw.
///
/// # Errors
///
/// [`SwingError`] when the configuration is wrong, the trial cannot run or the fit fails.
pub fn simulate(cfg: &SwingSimConfig) -> Result<SwingSimResult, SwingError> {
    let mission = cfg.pattern.mission(cfg.start)?;
    let mut trial = TrialConfig::new(crate::mission::FieldPattern::paper(cfg.start));
    trial.autopilot = swing_autopilot();
    trial.sim = cfg.sim;
    trial.terrain = TerrainPlan::Smooth;
    trial.seed = cfg.seed;
    trial.time_limit_s = 600.0;
    let mut fit = SwingFit::new(cfg.params)?;
    let r = run_mission_trial(&trial, mission, |rec| {
        let rtk = (rec.gps.quality == FixQuality::RtkFixed).then_some(rec.gps_local);
        let compass = rec.compass.valid.then_some(rec.compass.heading_deg);
        let motion = rec.output.estimate.map(|e| (e.speed_mps, e.yaw_rate_dps));
        feed(&mut fit, rtk, compass, motion);
    })?;
    Ok(SwingSimResult {
        fit: fit.fit()?,
        samples: fit.samples().to_vec(),
        truth: cfg.sim.compass.deviation,
        completed: r.completed,
        duration_s: r.duration_s,
    })
}

#[cfg(test)]
mod tests;
