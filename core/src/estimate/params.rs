//! The filter's tuning: noise levels, gates and limits, with the source of every default.

use serde::{Deserialize, Serialize};

use crate::error::{in_range, positive};
use crate::sensors::FixQuality;

use super::EstimateError;

/// Tuning of the [`KalmanFilter`](super::KalmanFilter).
///
/// Every field carries its unit in its name. [`FilterParams::default`] documents where each
/// default comes from: a data sheet, the paper, or an assumption to be tuned on the robot.
/// Build with `FilterParams { field: value, ..FilterParams::default() }`; the filter checks the
/// values with [`FilterParams::validate`].
///
/// Process noise is given as the standard deviation of a white-noise rate, "per √s": a random
/// walk that grows by `noise · √dt` over `dt` seconds (the diagonal of `Q` is `noise² · dt`).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct FilterParams {
    /// Time constant of the first-order lag of speed and yaw rate toward the commanded twist,
    /// seconds.
    pub motor_time_constant_s: f64,
    /// Speed disturbance not explained by the command (load, wheel slip), m/s per √s.
    pub speed_noise_mps_per_sqrt_s: f64,
    /// Yaw-rate disturbance not explained by the command (skid-steer slip), °/s per √s.
    pub yaw_rate_noise_dps_per_sqrt_s: f64,
    /// Position random walk (lateral skid, bumps), metres per √s, on each of east and north.
    pub slip_noise_m_per_sqrt_s: f64,
    /// Heading random walk (bumps, tilt), degrees per √s.
    pub heading_noise_deg_per_sqrt_s: f64,
    /// Standard deviation of the speed before anything is known (the filter starts at rest), m/s.
    pub initial_speed_sigma_mps: f64,
    /// Standard deviation of the yaw rate before anything is known, °/s.
    pub initial_yaw_rate_sigma_dps: f64,
    /// Standard deviation of a (calibrated) compass heading, degrees.
    pub compass_sigma_deg: f64,
    /// Standard deviation of a heading the compass sent under a warning (HMR3000 status `M` or
    /// `O`: the field strength is off, something magnetic is near), degrees. The paper's filter
    /// knows no warnings: the default equals `compass_sigma_deg`.
    #[serde(default = "default_compass_sigma_deg")]
    pub compass_warning_sigma_deg: f64,
    /// GPS position standard deviation per axis for an RTK fixed solution (GGA 4), metres.
    pub gps_sigma_rtk_fixed_m: f64,
    /// Per axis for an RTK float solution (GGA 5), metres.
    pub gps_sigma_rtk_float_m: f64,
    /// Per axis for differential GPS (GGA 2), metres.
    pub gps_sigma_dgps_m: f64,
    /// Per axis for an autonomous fix and every other measured quality (GGA 1, 3, 8), metres.
    pub gps_sigma_single_m: f64,
    /// When true, a standard deviation reported by the receiver (GST) replaces the per-quality
    /// value above.
    pub use_receiver_sigma: bool,
    /// The smallest GPS standard deviation used, metres: receivers' own figures are optimistic.
    pub gps_sigma_floor_m: f64,
    /// Gate on the GPS normalised innovation squared (chi-square, 2 degrees of freedom).
    pub gps_gate: f64,
    /// Gate on the compass normalised innovation squared (chi-square, 1 degree of freedom).
    pub compass_gate: f64,
    /// After this many GPS fixes rejected in a row, the next one that fails the gate is accepted
    /// and re-seeds the position: a real jump must not lock the filter out for ever.
    pub max_consecutive_gps_rejections: u32,
    /// The same for compass readings: the next failing one re-seeds the heading.
    pub max_consecutive_compass_rejections: u32,
    /// After this many compass readings in a row have failed the gate, the last two off the
    /// estimate the same way (the same sign, within 3σ of each other), the heading's variance is
    /// raised by the innovation squared and the reading is fused: the robot did turn (a bump on
    /// rough ground swings it 6° in 0.2 s) and the estimate missed it. 0 turns it off: then
    /// only the re-seed after [`max_consecutive_compass_rejections`](Self::max_consecutive_compass_rejections).
    #[serde(default)]
    pub compass_turn_after_rejections: u32,
    /// Position standard deviation (worst direction) above which the filter counts as
    /// diverged, metres.
    pub max_position_sigma_m: f64,
    /// Heading standard deviation above which the filter counts as diverged, degrees.
    pub max_heading_sigma_deg: f64,
}

impl Default for FilterParams {
    /// The defaults, and where each comes from:
    ///
    /// | field | default | source |
    /// |---|---|---|
    /// | `motor_time_constant_s` | 0.3 | assumption: 500 W geared DC motors behind the RoboteQ's ramp; not in the paper |
    /// | `speed_noise_mps_per_sqrt_s` | 0.05 | assumption: with the lag, lets the speed stray ≈ 0.02 m/s (1σ, 2 % of 1.08 m/s) from the command |
    /// | `yaw_rate_noise_dps_per_sqrt_s` | 5 | assumption: skid steering turns less than Eq. 2 says; ≈ 2 °/s stray (1σ) |
    /// | `slip_noise_m_per_sqrt_s` | 0.01 | assumption: lateral skid on stubble, 1 cm in 1 s |
    /// | `heading_noise_deg_per_sqrt_s` | 0.3 | assumption: bumps and tilt on rough ground |
    /// | `initial_speed_sigma_mps` | 0.5 | assumption: started at rest or near it |
    /// | `initial_yaw_rate_sigma_dps` | 10 | assumption |
    /// | `compass_sigma_deg` | 0.5 | HMR3000 nominal accuracy (paper §2.2, Honeywell data sheet) |
    /// | `compass_warning_sigma_deg` | 0.5 | the paper trusts every heading alike; the line laws use 3 |
    /// | `gps_sigma_rtk_fixed_m` | 0.02 | typical RTK fixed (≈ 1 cm + 1 ppm), rounded up for a network (CORS-TR) baseline |
    /// | `gps_sigma_rtk_float_m` | 0.3 | typical RTK float: decimetres |
    /// | `gps_sigma_dgps_m` | 0.7 | typical code DGPS: sub-metre |
    /// | `gps_sigma_single_m` | 2.5 | typical autonomous GPS: metres |
    /// | `use_receiver_sigma` | true | a GST figure, when sent, knows the satellites of the moment |
    /// | `gps_sigma_floor_m` | 0.01 | assumption: multipath and antenna motion the receiver does not see |
    /// | `gps_gate` | 13.82 | chi-square, 2 dof, 99.9 % |
    /// | `compass_gate` | 10.83 | chi-square, 1 dof, 99.9 % |
    /// | `max_consecutive_gps_rejections` | 10 | 1 s of fixes at the paper's 10 Hz |
    /// | `max_consecutive_compass_rejections` | 10 | 1 s of readings at 10 Hz |
    /// | `compass_turn_after_rejections` | 0 | off, as in the paper; the line laws use 3 (`AutopilotConfig::for_guidance`) |
    /// | `max_position_sigma_m` | 50 | far beyond any working fix: the estimate is useless |
    /// | `max_heading_sigma_deg` | 90 | the heading is no longer known to a quadrant |
    fn default() -> Self {
        Self {
            motor_time_constant_s: 0.3,
            speed_noise_mps_per_sqrt_s: 0.05,
            yaw_rate_noise_dps_per_sqrt_s: 5.0,
            slip_noise_m_per_sqrt_s: 0.01,
            heading_noise_deg_per_sqrt_s: 0.3,
            initial_speed_sigma_mps: 0.5,
            initial_yaw_rate_sigma_dps: 10.0,
            compass_sigma_deg: 0.5,
            compass_warning_sigma_deg: default_compass_sigma_deg(),
            gps_sigma_rtk_fixed_m: 0.02,
            gps_sigma_rtk_float_m: 0.3,
            gps_sigma_dgps_m: 0.7,
            gps_sigma_single_m: 2.5,
            use_receiver_sigma: true,
            gps_sigma_floor_m: 0.01,
            gps_gate: 13.82,
            compass_gate: 10.83,
            max_consecutive_gps_rejections: 10,
            max_consecutive_compass_rejections: 10,
            compass_turn_after_rejections: 0,
            max_position_sigma_m: 50.0,
            max_heading_sigma_deg: 90.0,
        }
    }
}

/// The default compass standard deviation, degrees (also the default under a warning).
fn default_compass_sigma_deg() -> f64 {
    0.5
}

/// The largest standard deviation accepted anywhere, in its unit: beyond it a square overflows
/// nothing, but the number is not a measurement any more.
const MAX_SIGMA: f64 = 1e6;

impl FilterParams {
    /// Checks every field: time constant, standard deviations, gates and limits finite and
    /// positive; process noise finite and not negative; all standard deviations at most 10⁶.
    ///
    /// # Errors
    ///
    /// [`EstimateError::Invalid`] naming the first field that is wrong.
    ///
    /// ```
    /// use tramline_core::estimate::FilterParams;
    /// assert!(FilterParams::default().validate().is_ok());
    /// let bad = FilterParams { compass_sigma_deg: -1.0, ..FilterParams::default() };
    /// assert!(bad.validate().unwrap_err().to_string().contains("compass_sigma_deg"));
    /// ```
    pub fn validate(&self) -> Result<Self, EstimateError> {
        let sigma = |what, v| in_range(what, v, f64::MIN_POSITIVE, MAX_SIGMA);
        let noise = |what, v| in_range(what, v, 0.0, MAX_SIGMA);
        positive("motor_time_constant_s", self.motor_time_constant_s)?;
        noise(
            "speed_noise_mps_per_sqrt_s",
            self.speed_noise_mps_per_sqrt_s,
        )?;
        noise(
            "yaw_rate_noise_dps_per_sqrt_s",
            self.yaw_rate_noise_dps_per_sqrt_s,
        )?;
        noise("slip_noise_m_per_sqrt_s", self.slip_noise_m_per_sqrt_s)?;
        noise(
            "heading_noise_deg_per_sqrt_s",
            self.heading_noise_deg_per_sqrt_s,
        )?;
        sigma("initial_speed_sigma_mps", self.initial_speed_sigma_mps)?;
        sigma(
            "initial_yaw_rate_sigma_dps",
            self.initial_yaw_rate_sigma_dps,
        )?;
        sigma("compass_sigma_deg", self.compass_sigma_deg)?;
        sigma("compass_warning_sigma_deg", self.compass_warning_sigma_deg)?;
        sigma("gps_sigma_rtk_fixed_m", self.gps_sigma_rtk_fixed_m)?;
        sigma("gps_sigma_rtk_float_m", self.gps_sigma_rtk_float_m)?;
        sigma("gps_sigma_dgps_m", self.gps_sigma_dgps_m)?;
        sigma("gps_sigma_single_m", self.gps_sigma_single_m)?;
        sigma("gps_sigma_floor_m", self.gps_sigma_floor_m)?;
        positive("gps_gate", self.gps_gate)?;
        positive("compass_gate", self.compass_gate)?;
        positive("max_position_sigma_m", self.max_position_sigma_m)?;
        positive("max_heading_sigma_deg", self.max_heading_sigma_deg)?;
        Ok(*self)
    }

    /// The GPS standard deviation per axis, metres, for a fix of `quality` with the receiver's
    /// own figure `reported_m` (already checked), never below the floor.
    pub(super) fn gps_sigma_m(&self, quality: FixQuality, reported_m: Option<f64>) -> f64 {
        let by_quality = match quality {
            FixQuality::RtkFixed => self.gps_sigma_rtk_fixed_m,
            FixQuality::RtkFloat => self.gps_sigma_rtk_float_m,
            FixQuality::Dgps => self.gps_sigma_dgps_m,
            _ => self.gps_sigma_single_m,
        };
        let sigma = match reported_m {
            Some(s) if self.use_receiver_sigma => s,
            _ => by_quality,
        };
        sigma.max(self.gps_sigma_floor_m)
    }
}

/// Checks a standard deviation that comes with a measurement.
pub(super) fn measurement_sigma(what: &'static str, value: f64) -> Result<f64, EstimateError> {
    Ok(in_range(what, value, f64::MIN_POSITIVE, MAX_SIGMA)?)
}
