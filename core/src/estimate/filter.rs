//! The filter itself: state, predict, the two updates, gating, seeding and the health check.

use nalgebra::{Cholesky, Const, SMatrix, SVector};
use serde::{Deserialize, Serialize};
use thiserror::Error;

use crate::angle::{wrap_360, wrap_pi};
use crate::error::{finite, in_range};
use crate::geo::En;
use crate::kinematics::Twist;
use crate::sensors::FixQuality;

use super::model::{Control, E, Mat5, N, PSI, State, Step, V, W};
use super::model::{jacobian, process_noise, transition};
use super::params::measurement_sigma;
use super::{Divergence, Estimate, EstimateError, FilterParams, UpdateOutcome};

/// The extended Kalman filter fusing GPS fixes and compass headings (see the
/// [module documentation](super) for the model and the legend of `F H Q R K P x`).
///
/// All of its state is in this value: clone it to branch, compare it, serialise it to save and
/// restore (an FMU's get/set state) or to replay a run bit for bit. Deserialising checks the
/// parameters and the health of the state. Every method works on fixed-size matrices and never
/// allocates.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(try_from = "Snapshot")]
pub struct KalmanFilter {
    params: FilterParams,
    /// `x`: east, north, heading (rad), speed, yaw rate (rad/s).
    x: State,
    /// `P`: covariance of `x`. Rows and columns of parts not yet seeded are zero.
    p: Mat5,
    position_seeded: bool,
    heading_seeded: bool,
    gps_rejections: u32,
    compass_rejections: u32,
    /// The innovation of the last compass reading the gate rejected, radians (0 after one it
    /// let in): [`FilterParams::compass_turn_after_rejections`] compares the next with it.
    last_rejected_compass_rad: f64,
}

/// The serialised form, checked before it becomes a [`KalmanFilter`].
#[derive(Deserialize)]
struct Snapshot {
    params: FilterParams,
    x: State,
    p: Mat5,
    position_seeded: bool,
    heading_seeded: bool,
    gps_rejections: u32,
    compass_rejections: u32,
    #[serde(default)]
    last_rejected_compass_rad: f64,
}

/// Why a serialised filter was refused.
#[derive(Debug, Clone, Copy, PartialEq, Error)]
enum SnapshotError {
    /// A parameter is out of range.
    #[error("invalid filter parameters: {0}")]
    Params(#[source] EstimateError),
    /// The state or covariance is not healthy.
    #[error("invalid filter state: {0}")]
    State(#[source] Divergence),
    /// A value of the state that must be finite is not.
    #[error("invalid filter state: {0}")]
    Value(#[source] EstimateError),
}

impl TryFrom<Snapshot> for KalmanFilter {
    type Error = SnapshotError;

    fn try_from(s: Snapshot) -> Result<Self, SnapshotError> {
        let params = s.params.validate().map_err(SnapshotError::Params)?;
        let kf = Self {
            params,
            x: s.x,
            p: s.p,
            position_seeded: s.position_seeded,
            heading_seeded: s.heading_seeded,
            gps_rejections: s.gps_rejections,
            compass_rejections: s.compass_rejections,
            last_rejected_compass_rad: crate::error::finite(
                "last_rejected_compass_rad",
                s.last_rejected_compass_rad,
            )
            .map_err(|e| SnapshotError::Value(e.into()))?,
        };
        kf.health().map_err(SnapshotError::State)?;
        Ok(kf)
    }
}

/// The result of a gated update, before the caller's bookkeeping.
enum Gated {
    Accepted(f64),
    Rejected(f64),
}

impl KalmanFilter {
    /// A filter at rest that knows neither position nor heading yet.
    ///
    /// # Errors
    ///
    /// [`EstimateError::Invalid`] when a parameter is out of range (see
    /// [`FilterParams::validate`]).
    pub fn new(params: FilterParams) -> Result<Self, EstimateError> {
        Ok(Self::initial(params.validate()?))
    }

    fn initial(params: FilterParams) -> Self {
        let sv = params.initial_speed_sigma_mps;
        let sw = params.initial_yaw_rate_sigma_dps.to_radians();
        let mut p = Mat5::zeros();
        p[(V, V)] = sv * sv;
        p[(W, W)] = sw * sw;
        Self {
            params,
            x: State::zeros(),
            p,
            position_seeded: false,
            heading_seeded: false,
            gps_rejections: 0,
            compass_rejections: 0,
            last_rejected_compass_rad: 0.0,
        }
    }

    /// The parameters in use (checked).
    pub fn params(&self) -> &FilterParams {
        &self.params
    }

    /// The state `x = [east m, north m, heading rad (clockwise from north, in [-π, π)), speed
    /// m/s, yaw rate rad/s (clockwise positive)]`. Parts not yet seeded are zero.
    pub fn state(&self) -> &SVector<f64, 5> {
        &self.x
    }

    /// The covariance `P` of [`state`](Self::state), in the same order and units. Rows and
    /// columns of parts not yet seeded are zero.
    pub fn covariance(&self) -> &SMatrix<f64, 5, 5> {
        &self.p
    }

    /// `P` row by row (east m, north m, heading rad, speed m/s, yaw rate rad/s), as the flight
    /// log records it.
    pub fn covariance_row_major(&self) -> [f64; 25] {
        let mut out = [0.0; 25];
        for (k, v) in out.iter_mut().enumerate() {
            *v = self.p[(k / 5, k % 5)];
        }
        out
    }

    /// True once a GPS fix has seeded the position.
    pub fn has_position(&self) -> bool {
        self.position_seeded
    }

    /// True once a compass reading has seeded the heading.
    pub fn has_heading(&self) -> bool {
        self.heading_seeded
    }

    /// True once both position and heading are known: [`estimate`](Self::estimate) is `Some`.
    pub fn is_initialised(&self) -> bool {
        self.position_seeded && self.heading_seeded
    }

    /// GPS fixes rejected in a row so far.
    pub fn consecutive_gps_rejections(&self) -> u32 {
        self.gps_rejections
    }

    /// Compass readings rejected in a row so far.
    pub fn consecutive_compass_rejections(&self) -> u32 {
        self.compass_rejections
    }

    /// Back to the start: at rest, neither position nor heading known; the parameters stay.
    pub fn reset(&mut self) {
        *self = Self::initial(self.params);
    }

    /// The current estimate, or `None` until the filter has had both a GPS fix and a compass
    /// heading. Always finite.
    pub fn estimate(&self) -> Option<Estimate> {
        if !self.is_initialised() {
            return None;
        }
        Some(Estimate {
            position: En::new(self.x[E], self.x[N]),
            heading_deg: wrap_360(self.x[PSI].to_degrees()),
            speed_mps: self.x[V],
            yaw_rate_dps: self.x[W].to_degrees(),
            position_sigma_m: self.position_sigma_m(),
            heading_sigma_deg: self.heading_sigma_deg(),
        })
    }

    /// Predicts over `dt_s` seconds with the commanded twist as control input (the wheel
    /// speeds sent to the motor controller, through Eq. 2): `x̂⁻ = f(x̂, u, T)`,
    /// `P⁻ = F P Fᵀ + Q`. A `dt_s` of zero changes nothing.
    ///
    /// Before both position and heading are seeded it moves only what it can: speed and yaw
    /// rate always, the heading once known, the position once both are known (with the heading
    /// unknown, the position's variance grows by the distance travelled, squared).
    ///
    /// # Errors
    ///
    /// - [`EstimateError::Invalid`] for a negative or non-finite `dt_s` or a non-finite
    ///   command; nothing is changed.
    /// - [`EstimateError::Diverged`] when the prediction leaves the state non-finite or too
    ///   uncertain (a huge `dt_s`, an absurd command); the filter has been reset.
    pub fn predict(&mut self, dt_s: f64, command: Twist) -> Result<(), EstimateError> {
        let dt_s = in_range("dt_s", dt_s, 0.0, f64::MAX)?;
        let v_c = finite("command_v_mps", command.v_mps)?;
        let w_c = finite("command_yaw_rate_dps", command.yaw_rate_dps)?;
        if dt_s == 0.0 {
            return Ok(());
        }
        let u = Control {
            v_mps: v_c,
            w_radps: w_c.to_radians(),
        };
        let move_heading = self.heading_seeded;
        let move_position = self.heading_seeded && self.position_seeded;
        let step = Step::new(&self.x, u, dt_s, self.params.motor_time_constant_s);
        let f = jacobian(&step, move_heading, move_position);
        self.x = transition(&self.x, u, &step, move_heading, move_position);
        let mut p = f * self.p * f.transpose() + process_noise(&self.params, dt_s);
        if self.position_seeded && !self.heading_seeded {
            // Moved an unknown way: the distance becomes uncertainty.
            let s2 = step.distance_m() * step.distance_m();
            p[(E, E)] += s2;
            p[(N, N)] += s2;
        }
        self.p = p;
        self.tidy();
        self.finish()
    }

    /// Fuses one GPS position (already in the local frame, of the turning centre).
    ///
    /// `R = σ² I₂` with σ per axis from `quality` (the `gps_sigma_*` fields of
    /// [`FilterParams`]), or from `sigma_m`, the receiver's own figure (GST, taken as a per-axis
    /// standard deviation), when given and [`FilterParams::use_receiver_sigma`] is set; never below
    /// [`FilterParams::gps_sigma_floor_m`]. The first fix seeds the position.
    ///
    /// A fix whose quality is not a measurement ([`FixQuality::is_measurement`]) is
    /// [`UpdateOutcome::Skipped`] without looking at its numbers.
    ///
    /// # Errors
    ///
    /// - [`EstimateError::Invalid`] for a non-finite position (`gps_east_m`, `gps_north_m`) or a
    ///   `sigma_m` that is negative, not finite or above 10⁶; nothing is changed. A `sigma_m` of
    ///   exactly 0 counts as no figure (the per-quality value is used).
    /// - [`EstimateError::NotPositiveDefinite`] or [`EstimateError::Diverged`]: the filter has
    ///   been reset.
    pub fn update_gps(
        &mut self,
        position: En,
        quality: FixQuality,
        sigma_m: Option<f64>,
    ) -> Result<UpdateOutcome, EstimateError> {
        if !quality.is_measurement() {
            return Ok(UpdateOutcome::Skipped);
        }
        let e = finite("gps_east_m", position.east_m)?;
        let n = finite("gps_north_m", position.north_m)?;
        let reported = match sigma_m {
            // A receiver that has no figure fills GST with zeros (and rounding to the
            // millimetre gives 0 below half of one): no figure, not a perfect fix.
            Some(0.0) => None,
            Some(s) => Some(measurement_sigma("gps_sigma_m", s)?),
            None => None,
        };
        let sigma = self.params.gps_sigma_m(quality, reported);
        let r = sigma * sigma;
        if !self.position_seeded {
            self.seed_position(e, n, r);
            self.finish()?;
            return Ok(UpdateOutcome::Initialised);
        }
        let y = SVector::<f64, 2>::new(e - self.x[E], n - self.x[N]);
        let mut h = SMatrix::<f64, 2, 5>::zeros();
        h[(0, E)] = 1.0;
        h[(1, N)] = 1.0;
        let rm = SMatrix::<f64, 2, 2>::identity() * r;
        let gated = self.gated_update(
            y,
            &h,
            &rm,
            self.params.gps_gate,
            "GPS innovation covariance S",
        )?;
        let outcome = match gated {
            Gated::Accepted(nis) => {
                self.gps_rejections = 0;
                UpdateOutcome::Accepted { nis }
            }
            Gated::Rejected(nis)
                if self.gps_rejections >= self.params.max_consecutive_gps_rejections =>
            {
                self.seed_position(e, n, r);
                UpdateOutcome::Reseeded { nis }
            }
            Gated::Rejected(nis) => {
                self.gps_rejections = self.gps_rejections.saturating_add(1);
                return Ok(UpdateOutcome::Rejected { nis });
            }
        };
        self.finish()?;
        Ok(outcome)
    }

    /// Fuses one compass heading, degrees clockwise from north, already calibrated (deviation
    /// and declination applied by the caller); any finite value, wrapped here.
    ///
    /// `R = σ_c²` ([`FilterParams::compass_sigma_deg`]); the innovation is wrapped, so readings
    /// either side of north are a small difference. The first reading seeds the heading.
    ///
    /// # Errors
    ///
    /// - [`EstimateError::Invalid`] for a non-finite heading (`compass_heading_deg`); nothing is
    ///   changed.
    /// - [`EstimateError::NotPositiveDefinite`] or [`EstimateError::Diverged`]: the filter has
    ///   been reset.
    pub fn update_compass(&mut self, heading_deg: f64) -> Result<UpdateOutcome, EstimateError> {
        self.update_compass_reading(heading_deg, false)
    }

    /// [`KalmanFilter::update_compass`] for a heading the compass may have flagged with a
    /// warning: then `R = σ_w²` ([`FilterParams::compass_warning_sigma_deg`]), so a heading
    /// bent by a magnetic disturbance moves the estimate less and the gate judges it by the
    /// larger noise.
    ///
    /// # Errors
    ///
    /// As [`KalmanFilter::update_compass`].
    pub fn update_compass_reading(
        &mut self,
        heading_deg: f64,
        warning: bool,
    ) -> Result<UpdateOutcome, EstimateError> {
        let z = wrap_pi(wrap_360(finite("compass_heading_deg", heading_deg)?).to_radians());
        let sigma = if warning {
            self.params.compass_warning_sigma_deg
        } else {
            self.params.compass_sigma_deg
        }
        .to_radians();
        let r = sigma * sigma;
        if !self.heading_seeded {
            self.seed_heading(z, r);
            self.finish()?;
            return Ok(UpdateOutcome::Initialised);
        }
        let y = SVector::<f64, 1>::new(wrap_pi(z - self.x[PSI]));
        let mut h = SMatrix::<f64, 1, 5>::zeros();
        h[(0, PSI)] = 1.0;
        let rm = SMatrix::<f64, 1, 1>::new(r);
        let gated = self.gated_update(
            y,
            &h,
            &rm,
            self.params.compass_gate,
            "compass innovation covariance S",
        )?;
        let gated = match gated {
            Gated::Rejected(nis) if self.turned(y[0], sigma) => {
                // The readings agree with each other, not with the estimate: the robot turned.
                let before = self.p[(PSI, PSI)];
                self.p[(PSI, PSI)] += y[0] * y[0];
                match self.gated_update(
                    y,
                    &h,
                    &rm,
                    self.params.compass_gate,
                    "compass innovation covariance S",
                )? {
                    Gated::Accepted(after) => Gated::Accepted(after),
                    // The raised variance alone takes the NIS below 1: only a gate set below
                    // 1 still refuses it, and then nothing changes.
                    Gated::Rejected(_) => {
                        self.p[(PSI, PSI)] = before;
                        Gated::Rejected(nis)
                    }
                }
            }
            g => g,
        };
        let outcome = match gated {
            Gated::Accepted(nis) => {
                self.compass_rejections = 0;
                self.last_rejected_compass_rad = 0.0;
                UpdateOutcome::Accepted { nis }
            }
            Gated::Rejected(nis)
                if self.compass_rejections >= self.params.max_consecutive_compass_rejections =>
            {
                self.seed_heading(z, r);
                UpdateOutcome::Reseeded { nis }
            }
            Gated::Rejected(nis) => {
                self.compass_rejections = self.compass_rejections.saturating_add(1);
                self.last_rejected_compass_rad = y[0];
                return Ok(UpdateOutcome::Rejected { nis });
            }
        };
        self.finish()?;
        Ok(outcome)
    }

    /// Whether a compass reading the gate has just rejected, with innovation `y` (radians) and
    /// noise `sigma` (radians), completes [`FilterParams::compass_turn_after_rejections`]
    /// rejected readings in a row, off the estimate the same way as the one before it.
    fn turned(&self, y: f64, sigma: f64) -> bool {
        let k = self.params.compass_turn_after_rejections;
        let last = self.last_rejected_compass_rad;
        k > 0
            && self.compass_rejections.saturating_add(1) >= k
            && last * y > 0.0
            && (y - last).abs() < 3.0 * sigma
    }

    /// The gated Kalman update with innovation `y`, measurement matrix `H` and noise `R`.
    /// On rejection nothing changes; on a failed factorisation the filter is reset.
    fn gated_update<const M: usize>(
        &mut self,
        y: SVector<f64, M>,
        h: &SMatrix<f64, M, 5>,
        r: &SMatrix<f64, M, M>,
        gate: f64,
        what: &'static str,
    ) -> Result<Gated, EstimateError> {
        let s = h * self.p * h.transpose() + r;
        if !all_finite(s.as_slice()) {
            return Err(self.not_positive_definite(what));
        }
        let Some(chol) = Cholesky::<f64, Const<M>>::new(s) else {
            return Err(self.not_positive_definite(what));
        };
        let s_inv_y = chol.solve(&y);
        let nis = y.dot(&s_inv_y);
        // A huge innovation can overflow: that is far outside any gate.
        let nis = if nis.is_finite() {
            nis.max(0.0)
        } else {
            f64::INFINITY
        };
        if nis > gate {
            return Ok(Gated::Rejected(nis));
        }
        // K = P Hᵀ S⁻¹, computed as (S⁻¹ H P)ᵀ since S and P are symmetric.
        let k: SMatrix<f64, 5, M> = chol.solve(&(h * self.p)).transpose();
        self.x += k * y;
        self.x[PSI] = wrap_pi(self.x[PSI]);
        let a = Mat5::identity() - k * h;
        self.p = a * self.p * a.transpose() + k * r * k.transpose();
        self.tidy();
        Ok(Gated::Accepted(nis))
    }

    fn not_positive_definite(&mut self, what: &'static str) -> EstimateError {
        self.reset();
        EstimateError::NotPositiveDefinite { what }
    }

    /// Sets the position to `(e, n)` with variance `r` per axis, uncorrelated with the rest.
    fn seed_position(&mut self, e: f64, n: f64, r: f64) {
        self.x[E] = e;
        self.x[N] = n;
        clear(&mut self.p, E);
        clear(&mut self.p, N);
        self.p[(E, E)] = r;
        self.p[(N, N)] = r;
        self.position_seeded = true;
        self.gps_rejections = 0;
    }

    /// Sets the heading to `psi` (radians, wrapped) with variance `r`, uncorrelated.
    fn seed_heading(&mut self, psi: f64, r: f64) {
        self.x[PSI] = psi;
        clear(&mut self.p, PSI);
        self.p[(PSI, PSI)] = r;
        self.heading_seeded = true;
        self.compass_rejections = 0;
        self.last_rejected_compass_rad = 0.0;
    }

    /// Symmetrises `P` and keeps unseeded parts at zero.
    fn tidy(&mut self) {
        self.p = (self.p + self.p.transpose()) * 0.5;
        if !self.position_seeded {
            self.x[E] = 0.0;
            self.x[N] = 0.0;
            clear(&mut self.p, E);
            clear(&mut self.p, N);
        }
        if !self.heading_seeded {
            self.x[PSI] = 0.0;
            clear(&mut self.p, PSI);
        }
    }

    /// After a step: reset and report if the filter is no longer healthy.
    fn finish(&mut self) -> Result<(), EstimateError> {
        match self.health() {
            Ok(()) => Ok(()),
            Err(reason) => {
                self.reset();
                Err(EstimateError::Diverged { reason })
            }
        }
    }

    /// Finite, variances not negative, standard deviations of known parts within limits.
    fn health(&self) -> Result<(), Divergence> {
        if !all_finite(self.x.as_slice()) {
            return Err(Divergence::NonFiniteState);
        }
        if !all_finite(self.p.as_slice()) {
            return Err(Divergence::NonFiniteCovariance);
        }
        for index in 0..5 {
            let variance = self.p[(index, index)];
            if variance < 0.0 {
                return Err(Divergence::NegativeVariance { index, variance });
            }
        }
        if self.position_seeded {
            let sigma_m = self.position_sigma_m();
            let limit_m = self.params.max_position_sigma_m;
            // A NaN fails too (already excluded above, but the check must not rely on it).
            if sigma_m.is_nan() || sigma_m > limit_m {
                return Err(Divergence::PositionSigma { sigma_m, limit_m });
            }
        }
        if self.heading_seeded {
            let sigma_deg = self.heading_sigma_deg();
            let limit_deg = self.params.max_heading_sigma_deg;
            if sigma_deg.is_nan() || sigma_deg > limit_deg {
                return Err(Divergence::HeadingSigma {
                    sigma_deg,
                    limit_deg,
                });
            }
        }
        Ok(())
    }

    /// Square root of the larger eigenvalue of the east–north block of `P`, metres.
    fn position_sigma_m(&self) -> f64 {
        let a = self.p[(E, E)];
        let b = self.p[(E, N)];
        let d = self.p[(N, N)];
        let h = 0.5 * (a - d);
        // sqrt(h² + b²) rather than `hypot`: variances in m² cannot overflow when squared before
        // the state has long failed its limits, and glibc's hypot costs a tenth of a step.
        let lambda = 0.5 * (a + d) + (h * h + b * b).sqrt();
        lambda.max(0.0).sqrt()
    }

    /// Standard deviation of the heading, degrees.
    fn heading_sigma_deg(&self) -> f64 {
        self.p[(PSI, PSI)].max(0.0).sqrt().to_degrees()
    }
}

/// Zeroes row and column `i` of `p`.
fn clear(p: &mut Mat5, i: usize) {
    for j in 0..5 {
        p[(i, j)] = 0.0;
        p[(j, i)] = 0.0;
    }
}

/// True when every value is finite. `v − v` is 0 for a finite value and NaN for an infinite or
/// NaN one, so the sum is 0 exactly when all are finite: branch-free over the contiguous slice,
/// where nalgebra's element iterator with `all` cost a fifth of a filter step.
#[allow(clippy::eq_op)] // `v - v` is the point: it is NaN exactly for non-finite `v`.
fn all_finite(values: &[f64]) -> bool {
    values.iter().map(|v| v - v).sum::<f64>() == 0.0
}

#[cfg(test)]
mod finite_tests {
    use super::all_finite;

    #[test]
    fn all_finite_spots_every_kind_of_non_finite_value() {
        assert!(all_finite(&[0.0, -1.0, 1e300, -1e-300, f64::MAX, f64::MIN]));
        assert!(all_finite(&[]));
        for bad in [f64::NAN, f64::INFINITY, f64::NEG_INFINITY] {
            assert!(!all_finite(&[1.0, bad, 2.0]), "{bad}");
        }
        // Infinities of both signs do not cancel.
        assert!(!all_finite(&[f64::INFINITY, f64::NEG_INFINITY]));
    }
}
