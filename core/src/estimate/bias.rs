//! The online compass-bias learner: what is left of the compass deviation after calibration,
//! learned from the GPS track while the robot drives straight.
//!
//! Over a straight stretch the GPS gives the course over ground to a fraction of a degree
//! (2 m between RTK fixes of 1.5 cm noise: 0.6°). The difference between the mean calibrated
//! compass heading over the stretch and that course is one sample of the residual deviation at
//! that heading. The residual is modelled like the deviation itself,
//! `r(θ) = A + B sin θ + C cos θ + D sin 2θ + E cos 2θ`, and its five coefficients are a small
//! Kalman filter of their own (a random walk, so an old calibration is forgotten at the pace
//! the process noise sets, and directions never driven keep their prior instead of winding up
//! as plain recursive least squares with forgetting would). The autopilot takes `r(θ)` off
//! every calibrated reading before the heading is fused, so a stale calibration heals by
//! itself after a few metres of each direction.
//!
//! Each sample is filed under the heading of the line being driven (the course of its first
//! stretch), not its own course: the small swerves of line following make heading and course
//! differ by something that goes with the swerve (the compass's lag, slip), and fitted against
//! each stretch's own course that became a slope of the deviation, ten degrees and more wrong at
//! the headings a pivot sweeps through.
//!
//! What it learns is the compass against the course over ground, so a steady crab angle (the
//! cross slope) is learned too: for following a line the course is what counts.

use crate::math::Portable as _;
use nalgebra::{SMatrix, SVector};
use serde::{Deserialize, Serialize};

use crate::angle::diff_deg;
use crate::error::{InvalidValue, in_range, positive};
use crate::geo::{En, azimuth_deg, distance_m};

type Vec5 = SVector<f64, 5>;
type Mat5 = SMatrix<f64, 5, 5>;

/// Settings of the bias learner.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct CompassBiasParams {
    /// Learn at all. Off by default: the paper trusts its calibration.
    pub enabled: bool,
    /// Length of one straight stretch, metres (2 m: 0.6° of course noise from RTK fixes).
    pub baseline_m: f64,
    /// Slowest speed that counts as driving, m/s.
    pub min_speed_mps: f64,
    /// Fastest estimated yaw rate that counts as straight, degrees per second. 6°/s: the line
    /// follower's tuned return (0.44 m) answers the compass's noise with corrections of a few
    /// degrees a second, and at 3°/s too few stretches were left to learn from (a 4-line
    /// east–west field learned nothing); a pivot turns at 16.7°/s.
    pub max_yaw_rate_dps: f64,
    /// Standard deviation of one residual sample, degrees (course noise, compass noise,
    /// wander within the stretch).
    pub sample_sigma_deg: f64,
    /// Prior standard deviation of each coefficient, degrees.
    pub prior_sigma_deg: f64,
    /// Random-walk standard deviation of each coefficient per sample, degrees.
    pub walk_sigma_deg: f64,
    /// The learned correction is never larger than this, degrees.
    pub max_correction_deg: f64,
}

impl Default for CompassBiasParams {
    fn default() -> Self {
        Self {
            enabled: false,
            baseline_m: 2.0,
            min_speed_mps: 0.5,
            max_yaw_rate_dps: 6.0,
            sample_sigma_deg: 1.0,
            prior_sigma_deg: 5.0,
            walk_sigma_deg: 0.05,
            max_correction_deg: 15.0,
        }
    }
}

impl CompassBiasParams {
    /// Checks every field; the error names the one that is wrong.
    pub fn validate(self) -> Result<Self, InvalidValue> {
        in_range("bias.baseline_m", self.baseline_m, 0.1, 100.0)?;
        in_range("bias.min_speed_mps", self.min_speed_mps, 0.0, 10.0)?;
        positive("bias.max_yaw_rate_dps", self.max_yaw_rate_dps)?;
        in_range("bias.sample_sigma_deg", self.sample_sigma_deg, 0.01, 45.0)?;
        in_range("bias.prior_sigma_deg", self.prior_sigma_deg, 0.01, 90.0)?;
        in_range("bias.walk_sigma_deg", self.walk_sigma_deg, 0.0, 45.0)?;
        in_range(
            "bias.max_correction_deg",
            self.max_correction_deg,
            0.0,
            90.0,
        )?;
        Ok(self)
    }
}

/// A straight stretch being measured.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub(crate) struct Stretch {
    start: En,
    /// Sum of the unit vectors of the calibrated headings (a circular mean).
    sin_sum: f64,
    cos_sum: f64,
}

/// The learner and its state.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct CompassBias {
    params: CompassBiasParams,
    coefficients: Vec5,
    covariance: Mat5,
    stretch: Option<Stretch>,
    samples: u64,
    /// The heading the samples are filed under: the course of the first stretch in this
    /// direction, kept until a course lies more than [`ANCHOR_SNAP_DEG`] from it.
    #[serde(default)]
    anchor_deg: Option<f64>,
}

/// A course this far from the anchor starts a new one (a new line direction), degrees.
const ANCHOR_SNAP_DEG: f64 = 10.0;

/// One observation for the learner.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct BiasObservation {
    /// The turning centre from an RTK-fixed GPS fix, local frame.
    pub position: En,
    /// The calibrated compass heading, degrees (before the learned correction).
    pub heading_deg: f64,
    /// Estimated speed, m/s.
    pub speed_mps: f64,
    /// Estimated yaw rate, degrees per second.
    pub yaw_rate_dps: f64,
}

fn regressor(heading_deg: f64) -> Vec5 {
    let t = heading_deg.to_radians();
    Vec5::new(
        1.0,
        t.sin_p(),
        t.cos_p(),
        (2.0 * t).sin_p(),
        (2.0 * t).cos_p(),
    )
}

impl CompassBias {
    /// A learner that knows nothing yet.
    pub fn new(params: CompassBiasParams) -> Result<Self, InvalidValue> {
        let params = params.validate()?;
        Ok(Self {
            params,
            coefficients: Vec5::zeros(),
            covariance: Mat5::identity() * params.prior_sigma_deg.powi(2),
            stretch: None,
            samples: 0,
            anchor_deg: None,
        })
    }

    /// Its settings.
    pub fn params(&self) -> &CompassBiasParams {
        &self.params
    }

    /// The learned residual coefficients `[A, B, C, D, E]`, degrees.
    pub fn coefficients(&self) -> [f64; 5] {
        [
            self.coefficients[0],
            self.coefficients[1],
            self.coefficients[2],
            self.coefficients[3],
            self.coefficients[4],
        ]
    }

    /// Straight stretches learned from.
    pub fn samples(&self) -> u64 {
        self.samples
    }

    /// The residual deviation at calibrated heading `heading_deg`: subtract it from the
    /// reading. Zero while disabled.
    pub fn residual_deg(&self, heading_deg: f64) -> f64 {
        if !self.params.enabled || !heading_deg.is_finite() {
            return 0.0;
        }
        let m = self.params.max_correction_deg;
        regressor(heading_deg).dot(&self.coefficients).clamp(-m, m)
    }

    /// Forgets the stretch in progress (the robot turned, stopped or lost RTK).
    pub fn interrupt(&mut self) {
        self.stretch = None;
    }

    /// Feeds one step's observation; returns true when a stretch was completed and learned.
    pub fn observe(&mut self, o: &BiasObservation) -> bool {
        let p = self.params;
        if !p.enabled {
            self.stretch = None;
            return false;
        }
        let Some(sample) = straight_stretch_step(
            &mut self.stretch,
            o,
            p.baseline_m,
            p.min_speed_mps,
            p.max_yaw_rate_dps,
        ) else {
            return false;
        };
        let residual = diff_deg(sample.heading_deg, sample.course_deg);
        // Samples are filed under the line's heading, not each stretch's own course: a robot
        // that corrects a swerve of δ has its heading and course differ by something that goes
        // with δ (lag, slip, the estimate's delay), and fitted against the course that would
        // be learned as a slope of the deviation, ±10° and more at headings never driven.
        // The anchor stays put: one that followed the courses, however slowly, would wander
        // with the swerves and bring the slope back.
        let anchor = match self.anchor_deg {
            Some(a) if diff_deg(sample.course_deg, a).abs() <= ANCHOR_SNAP_DEG => a,
            _ => sample.course_deg,
        };
        self.anchor_deg = Some(anchor);
        self.update(anchor, residual);
        true
    }

    /// One scalar Kalman update of the coefficients with the residual seen at `course_deg`.
    fn update(&mut self, course_deg: f64, residual_deg: f64) {
        let p = self.params;
        let h = regressor(course_deg);
        self.covariance += Mat5::identity() * p.walk_sigma_deg.powi(2);
        let ph = self.covariance * h;
        let s = h.dot(&ph) + p.sample_sigma_deg.powi(2);
        let innovation = residual_deg - h.dot(&self.coefficients);
        // A stretch that disagrees by more than 4σ is an outlier (a bump, a slip): skipped.
        if innovation * innovation > 16.0 * s {
            return;
        }
        let k = ph / s;
        self.coefficients += k * innovation;
        self.covariance -= k * ph.transpose();
        self.covariance = (self.covariance + self.covariance.transpose()) * 0.5;
        self.samples += 1;
    }
}

/// One completed straight stretch: the GPS course over ground from its start to its end and
/// the circular mean of the headings observed along it, degrees.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct StretchSample {
    /// The course over ground, start to end, degrees clockwise from north in `[0, 360)`.
    pub course_deg: f64,
    /// The circular mean of the headings fed over the stretch, degrees in `(-180, 180]`.
    pub heading_deg: f64,
}

/// The straight-stretch detector shared by the bias learner and the compass swing
/// ([`crate::swing::SwingFit`]): a stretch runs while every observation is finite, at least
/// `min_speed_mps` fast and at most `max_yaw_rate_dps` turning; once its start is
/// `baseline_m` behind, it is completed (returned) and the next one starts at that point.
/// Anything unusable forgets the stretch in progress.
pub(crate) fn straight_stretch_step(
    stretch: &mut Option<Stretch>,
    o: &BiasObservation,
    baseline_m: f64,
    min_speed_mps: f64,
    max_yaw_rate_dps: f64,
) -> Option<StretchSample> {
    let usable = o.position.east_m.is_finite()
        && o.position.north_m.is_finite()
        && o.heading_deg.is_finite()
        && o.speed_mps >= min_speed_mps
        && o.yaw_rate_dps.abs() <= max_yaw_rate_dps;
    if !usable {
        *stretch = None;
        return None;
    }
    let (s, c) = o.heading_deg.to_radians().sin_cos_p();
    let Some(st) = stretch.as_mut() else {
        *stretch = Some(Stretch {
            start: o.position,
            sin_sum: s,
            cos_sum: c,
        });
        return None;
    };
    st.sin_sum += s;
    st.cos_sum += c;
    if distance_m(st.start, o.position) < baseline_m {
        return None;
    }
    let sample = StretchSample {
        course_deg: azimuth_deg(st.start, o.position),
        heading_deg: st.sin_sum.atan2_p(st.cos_sum).to_degrees(),
    };
    *stretch = Some(Stretch {
        start: o.position,
        sin_sum: s,
        cos_sum: c,
    });
    Some(sample)
}

impl Default for CompassBias {
    fn default() -> Self {
        let params = CompassBiasParams::default();
        Self {
            params,
            coefficients: Vec5::zeros(),
            covariance: Mat5::identity() * params.prior_sigma_deg.powi(2),
            stretch: None,
            samples: 0,
            anchor_deg: None,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn drive(learner: &mut CompassBias, bearing_deg: f64, bias: impl Fn(f64) -> f64, metres: f64) {
        let steps = (metres / 0.108) as usize;
        let (s, c) = bearing_deg.to_radians().sin_cos_p();
        for k in 0..steps {
            let d = k as f64 * 0.108;
            learner.observe(&BiasObservation {
                position: En::new(d * s, d * c),
                heading_deg: bearing_deg + bias(bearing_deg),
                speed_mps: 1.08,
                yaw_rate_dps: 0.0,
            });
        }
        learner.interrupt();
    }

    #[test]
    fn swerves_along_a_line_do_not_teach_a_slope() {
        // East–west passes that wander ±2.5° about the line (a 10 m wave), with a compass that
        // shows only three quarters of each wander (its lag while the robot turns back): the
        // heading−course difference goes with the wander, not with the heading. Filed under
        // each stretch's own course, that became a slope of the deviation and ±10° and more
        // at north and south; filed under the line's heading, it is no deviation at all.
        let mut learner = CompassBias::new(CompassBiasParams {
            enabled: true,
            ..CompassBiasParams::default()
        })
        .unwrap();
        for pass in 0..18 {
            let bearing = if pass % 2 == 0 { 90.0 } else { 270.0 };
            let mut p = En::new(0.0, f64::from(pass) * 0.7);
            for k in 0..280 {
                let s = f64::from(k) * 0.108;
                let wander = 2.5 * (std::f64::consts::TAU * s / 10.0).sin_p();
                let course = bearing + wander;
                let (sn, cs) = course.to_radians().sin_cos_p();
                p = En::new(p.east_m + 0.108 * sn, p.north_m + 0.108 * cs);
                learner.observe(&BiasObservation {
                    position: p,
                    heading_deg: course - 0.25 * wander,
                    speed_mps: 1.08,
                    yaw_rate_dps: 1.5,
                });
            }
            learner.interrupt();
        }
        assert!(learner.samples() > 200, "{} samples", learner.samples());
        for h in [0.0, 45.0, 90.0, 135.0, 180.0, 225.0, 270.0, 315.0] {
            let r = learner.residual_deg(h);
            assert!(r.abs() < 0.5, "learned {r:.2}° at {h}°");
        }
    }

    #[test]
    fn learns_a_stale_offset_in_the_directions_driven() {
        let mut l = CompassBias::new(CompassBiasParams {
            enabled: true,
            ..CompassBiasParams::default()
        })
        .unwrap();
        // The compass reads 5° high going east and 3° low going west, after calibration.
        let bias = |b: f64| if b == 90.0 { 5.0 } else { -3.0 };
        for _ in 0..3 {
            drive(&mut l, 90.0, bias, 30.0);
            drive(&mut l, 270.0, bias, 30.0);
        }
        assert!(l.samples() > 40);
        assert!(
            (l.residual_deg(90.0) - 5.0).abs() < 0.3,
            "{}",
            l.residual_deg(90.0)
        );
        assert!(
            (l.residual_deg(270.0) + 3.0).abs() < 0.3,
            "{}",
            l.residual_deg(270.0)
        );
    }

    #[test]
    fn learns_nothing_while_turning_slow_or_disabled() {
        let mut l = CompassBias::default();
        drive(&mut l, 0.0, |_| 5.0, 30.0);
        assert_eq!(l.samples(), 0);
        assert_eq!(l.residual_deg(0.0), 0.0);
        let mut l = CompassBias::new(CompassBiasParams {
            enabled: true,
            ..CompassBiasParams::default()
        })
        .unwrap();
        for k in 0..500 {
            let d = k as f64 * 0.1;
            l.observe(&BiasObservation {
                position: En::new(0.0, d),
                heading_deg: 5.0,
                speed_mps: 1.0,
                yaw_rate_dps: 10.0,
            });
        }
        assert_eq!(l.samples(), 0);
    }

    #[test]
    fn bad_settings_are_named() {
        let e = CompassBias::new(CompassBiasParams {
            baseline_m: f64::NAN,
            ..CompassBiasParams::default()
        })
        .unwrap_err();
        assert!(e.to_string().contains("bias.baseline_m"), "{e}");
    }
}
