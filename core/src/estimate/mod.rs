//! The Kalman filter that fuses RTK GPS and the compass: the paper's §2.2 and Fig. 4.
//!
//! The paper fuses a 10 Hz RTK GPS with a 10 Hz HMR3000 compass in a Kalman filter but does not
//! print its model. This is an extended Kalman filter over the state of a differential-drive
//! robot, predicting with the commanded wheel speeds (as a [`Twist`](crate::kinematics::Twist))
//! and correcting with each GPS fix and compass heading as it comes.
//!
//! # State
//!
//! `x = [e, n, ψ, v, ω]ᵀ`, in this order (see [`KalmanFilter::state`]):
//!
//! | index | symbol | unit | what |
//! |---|---|---|---|
//! | 0 | `e` | m | east of the local frame's origin (turning centre; no lever arm yet) |
//! | 1 | `n` | m | north |
//! | 2 | `ψ` | rad | heading, clockwise from north, kept in `[-π, π)` |
//! | 3 | `v` | m/s | forward speed |
//! | 4 | `ω` | rad/s | yaw rate, clockwise positive (`dψ/dt`) |
//!
//! Outside this module angles are degrees in the compass convention ([`Estimate`]).
//!
//! # Legend (the paper's Fig. 4)
//!
//! | symbol | here | meaning |
//! |---|---|---|
//! | `x̂ₖ⁻`, `Pₖ⁻` | after [`KalmanFilter::predict`] | a priori estimate and its error covariance |
//! | `x̂ₖ⁺`, `Pₖ⁺` | after an update | a posteriori estimate and covariance |
//! | `T` | `dt_s` | time since the last prediction |
//! | `u` | `command` | the commanded twist: control input |
//! | `F` | Jacobian of `f` | state transition matrix, linearised at `x̂ₖ₋₁⁺` |
//! | `Q` | [`FilterParams`] noise terms | process noise covariance |
//! | `z` | GPS `(e, n)` or compass `ψ` | measurement |
//! | `H` | `[I₂ 0]` or `[0 0 1 0 0]` | measurement matrix (the measurements are states) |
//! | `R` | `σ²` from fix quality or compass | measurement noise covariance |
//! | `y`, `S` | `z − H x̂⁻`, `H P⁻ Hᵀ + R` | innovation and its covariance |
//! | `K` | `P⁻ Hᵀ S⁻¹` | Kalman gain |
//! | NIS | `yᵀ S⁻¹ y` | normalised innovation squared, gated (chi-square) |
//!
//! # Predict: `x̂⁻ = f(x̂⁺, u, T)`, `P⁻ = F P⁺ Fᵀ + Q`
//!
//! With τ the motor time constant, `α = e^(−T/τ)` and `βT = τ (1 − α)`:
//!
//! - `v⁻ = v_c + (v − v_c) α` and `ω⁻ = ω_c + (ω − ω_c) α`: first-order lag toward the command;
//! - `ψ⁻ = ψ + θ`, `θ = ∫ω dt = ω_c T + (ω − ω_c) βT`;
//! - `e⁻ = e + s·sinc(θ/2)·sin(ψ + θ/2)`, `n⁻ = n + s·sinc(θ/2)·cos(ψ + θ/2)`,
//!   `s = ∫v dt = v_c T + (v − v_c) βT`: the arc of Eq. 1 (exact once the motors have settled);
//! - `Q = diag(σ_slip², σ_slip², σ_ψ², σ_v², σ_ω²) · T`: independent random walks (wheel slip
//!   and skid, bumps, speed and yaw-rate disturbances the command does not explain).
//!
//! # Update: `x̂⁺ = x̂⁻ + K y`, `P⁺ = (I − K H) P⁻ (I − K H)ᵀ + K R Kᵀ`
//!
//! The Joseph form keeps `P` symmetric positive semi-definite; it is symmetrised after every
//! step. The heading innovation is wrapped to `[-π, π)`, so 359° against 1° is a 2° innovation.
//! `S` is factorised by Cholesky: a failure is [`EstimateError::NotPositiveDefinite`], never a
//! panic. A measurement whose NIS exceeds its gate is [`UpdateOutcome::Rejected`] and leaves
//! the estimate alone; after [`FilterParams::max_consecutive_gps_rejections`] rejections in a
//! row the next failing fix re-seeds the position ([`UpdateOutcome::Reseeded`]), and likewise
//! for the compass and the heading.
//!
//! # Start and recovery
//!
//! The filter starts at rest with neither position nor heading known. The first GPS fix seeds
//! the position (`P` from its σ), the first compass reading the heading; until both have come,
//! [`KalmanFilter::estimate`] is `None` and prediction moves only what is known (speed and yaw
//! rate always; the heading once seeded; the position once both are seeded). After every step
//! the state is checked: anything not finite, a negative variance, or a standard deviation past
//! its limit resets the filter and returns [`EstimateError::Diverged`]. No NaN ever leaves it.
//!
//! # Example
//!
//! ```
//! use tramline_core::estimate::{FilterParams, KalmanFilter, UpdateOutcome};
//! use tramline_core::geo::En;
//! use tramline_core::kinematics::Twist;
//! use tramline_core::sensors::FixQuality;
//!
//! let mut kf = KalmanFilter::new(FilterParams::default()).unwrap();
//! assert_eq!(kf.update_gps(En::new(0.0, 0.0), FixQuality::RtkFixed, None).unwrap(),
//!            UpdateOutcome::Initialised);
//! assert!(kf.estimate().is_none()); // no heading yet
//! kf.update_compass(0.0).unwrap();
//! let command = Twist { v_mps: 1.08, yaw_rate_dps: 0.0 };
//! for k in 1..=50 {
//!     kf.predict(0.1, command).unwrap();
//!     // A robot that really drives north at 1.08 m/s after the same motor lag would be here:
//!     let t = 0.1 * k as f64;
//!     let north = 1.08 * (t - 0.3 * (1.0 - (-t / 0.3f64).exp()));
//!     kf.update_gps(En::new(0.0, north), FixQuality::RtkFixed, None).unwrap();
//!     kf.update_compass(0.0).unwrap();
//! }
//! let est = kf.estimate().unwrap();
//! assert!((est.speed_mps - 1.08).abs() < 0.02);
//! assert!(est.position_sigma_m < 0.02);
//! ```

pub mod bias;
mod filter;
mod model;
mod params;

#[cfg(test)]
mod tests;

use serde::{Deserialize, Serialize};
use thiserror::Error;

use crate::error::InvalidValue;
use crate::geo::En;

pub use bias::{BiasObservation, CompassBias, CompassBiasParams, StretchSample};
pub use filter::KalmanFilter;
pub use params::FilterParams;

/// The filter's best estimate of the robot's motion, in the units of the rest of the crate.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Estimate {
    /// Position of the turning centre in the local east–north frame, metres.
    pub position: En,
    /// Heading, degrees clockwise from north, in `[0, 360)`.
    pub heading_deg: f64,
    /// Forward speed, m/s.
    pub speed_mps: f64,
    /// Yaw rate, degrees per second, clockwise positive.
    pub yaw_rate_dps: f64,
    /// One standard deviation of the position in its worst direction (square root of the larger
    /// eigenvalue of the east–north covariance), metres.
    pub position_sigma_m: f64,
    /// One standard deviation of the heading, degrees.
    pub heading_sigma_deg: f64,
}

/// What became of one measurement.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum UpdateOutcome {
    /// The first of its kind: it seeded the position (GPS) or the heading (compass).
    Initialised,
    /// Passed the gate and was fused.
    Accepted {
        /// Normalised innovation squared `yᵀ S⁻¹ y`.
        nis: f64,
    },
    /// Failed the gate: the estimate is untouched.
    Rejected {
        /// Normalised innovation squared (`+∞` when it overflowed).
        nis: f64,
    },
    /// Failed the gate once more after the allowed run of rejections: taken as the truth, it
    /// re-seeded the position (GPS) or heading (compass).
    Reseeded {
        /// Normalised innovation squared (`+∞` when it overflowed).
        nis: f64,
    },
    /// Not a measurement (a fix of quality invalid, dead reckoning or manual): ignored.
    Skipped,
}

/// Why the filter counted itself as diverged.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize, Error)]
#[serde(rename_all = "snake_case")]
pub enum Divergence {
    /// An entry of the state `x` was NaN or infinite.
    #[error("the state is not finite")]
    NonFiniteState,
    /// An entry of the covariance `P` was NaN or infinite.
    #[error("the covariance is not finite")]
    NonFiniteCovariance,
    /// A variance on the diagonal of `P` was negative.
    #[error("the variance of state {index} is negative ({variance})")]
    NegativeVariance {
        /// The state index (0 east, 1 north, 2 heading, 3 speed, 4 yaw rate).
        index: usize,
        /// The variance found.
        variance: f64,
    },
    /// The position was no longer known well enough.
    #[error("position_sigma_m {sigma_m} exceeds the limit {limit_m}")]
    PositionSigma {
        /// The standard deviation reached, metres.
        sigma_m: f64,
        /// [`FilterParams::max_position_sigma_m`].
        limit_m: f64,
    },
    /// The heading was no longer known well enough.
    #[error("heading_sigma_deg {sigma_deg} exceeds the limit {limit_deg}")]
    HeadingSigma {
        /// The standard deviation reached, degrees.
        sigma_deg: f64,
        /// [`FilterParams::max_heading_sigma_deg`].
        limit_deg: f64,
    },
}

/// What went wrong in the filter.
#[derive(Debug, Clone, Copy, PartialEq, Error)]
pub enum EstimateError {
    /// An input or a parameter was NaN, infinite or out of range; nothing was changed.
    #[error(transparent)]
    Invalid(#[from] InvalidValue),
    /// The step left the filter diverged; it has been reset (uninitialised).
    #[error("Kalman filter diverged ({reason}); it was reset")]
    Diverged {
        /// What was found.
        reason: Divergence,
    },
    /// An innovation covariance `S` could not be factorised; `P` has lost its definiteness, so
    /// the filter has been reset (uninitialised).
    #[error("{what} is not positive definite; the Kalman filter was reset")]
    NotPositiveDefinite {
        /// Which matrix, e.g. `"GPS innovation covariance S"`.
        what: &'static str,
    },
}
