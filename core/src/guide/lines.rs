//! Line-following laws: they steer onto the leg's line (the AB line), not towards its end point.
//!
//! All three share the geometry of the leg (signed cross-track error `e`, positive right of the
//! direction of travel; heading error `θ = heading − leg bearing`, positive clockwise), the
//! in-place pivot at a leg start and the finish-line arrival, so that they differ only in how
//! they steer:
//!
//! - [`PurePursuit`]: AgOpenGPS-style pure pursuit of a goal point on the line one look-ahead
//!   distance ahead, the look-ahead scheduled with speed;
//! - [`Stanley`]: the Stanley law's steering angle `θ + atan(k·e / v)`, turned into a yaw rate;
//! - [`TramlineLaw`]: Tramline's own law, a second-order line follower in the distance domain
//!   (XTE and heading error together, gains scaled with speed) with an anti-windup integral.
//!
//! Every law turns its yaw rate into wheel speeds within the same actuator limits (the drive's
//! top wheel speed and a yaw-rate ceiling).
//!
//! A leg ends when the robot crosses the finish line (the perpendicular through the leg's end)
//! or enters the arrival radius, so it never circles a point it has passed. On the serpentine
//! field this matters: the short hop between two lines is perpendicular to them, so its finish
//! line is the next line itself and the robot starts that line on it, not up to one arrival
//! radius beside it.

use crate::math::Portable as _;
use serde::{Deserialize, Serialize};

use super::{GuideError, GuideEvent, GuideInput, GuideOutput, LegPhase};
use crate::angle::diff_deg;
use crate::error::{in_range, positive};
use crate::geo::{En, azimuth_deg, distance_m};
use crate::kinematics::{Twist, WheelSpeeds};

/// Where the robot is relative to the leg.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) struct LegGeometry {
    /// Bearing of the leg, degrees.
    pub bearing_deg: f64,
    /// Heading − bearing, `[-180, 180)` degrees, positive when pointing right of the line.
    pub heading_error_deg: f64,
    /// Signed cross-track error, metres, positive right of the direction of travel.
    pub xte_m: f64,
    /// Distance along the leg from its start, metres.
    pub along_m: f64,
    /// Length of the leg, metres.
    pub length_m: f64,
    /// Unit vector along the leg (east, north).
    pub unit: (f64, f64),
}

impl LegGeometry {
    /// The geometry of `input`, or `None` for a degenerate leg (start = end).
    pub(crate) fn of(input: &GuideInput) -> Option<Self> {
        let (a, b) = (input.leg_start, input.leg_end);
        let length_m = distance_m(a, b);
        if length_m.is_nan() || length_m <= 1e-6 {
            return None;
        }
        let unit = (
            (b.east_m - a.east_m) / length_m,
            (b.north_m - a.north_m) / length_m,
        );
        let p = input.pose.position;
        let (de, dn) = (p.east_m - a.east_m, p.north_m - a.north_m);
        let along_m = de * unit.0 + dn * unit.1;
        // Right of the direction of travel is (u_n, −u_e) in (east, north).
        let xte_m = de * unit.1 - dn * unit.0;
        let bearing_deg = azimuth_deg(a, b);
        Some(Self {
            bearing_deg,
            heading_error_deg: diff_deg(input.pose.heading_deg, bearing_deg),
            xte_m,
            along_m,
            length_m,
            unit,
        })
    }

    /// The point on the line `ahead_m` beyond the robot's foot point.
    fn point_ahead(&self, start: En, ahead_m: f64) -> En {
        let s = self.along_m + ahead_m;
        En::new(
            start.east_m + s * self.unit.0,
            start.north_m + s * self.unit.1,
        )
    }
}

/// What every line-following law shares: pivot, arrival, approach and actuator limits.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct LineCommon {
    /// Forward speed while driving, m/s (the paper's average 1.08 m/s, for a fair comparison).
    pub cruise_speed_mps: f64,
    /// The leg also ends within this distance of its end point, metres. 1 cm: the finish line
    /// ends the leg anyway, and a wider radius ends the short hop between two lines that much
    /// before the next line (the paper's 20 cm would start every line 20 cm beside it).
    pub arrival_radius_m: f64,
    /// ArduPilot-style pivot threshold (its WP_PIVOT_ANGLE, default 60°): while driving, a
    /// heading error beyond this stops the robot and turns it in place. Degrees.
    pub pivot_angle_deg: f64,
    /// The in-place pivot ends when the heading is within this of the leg's bearing, degrees.
    /// 2°: the line follower takes the rest out smoothly; ArduPilot's own 10° would start each
    /// line with a swerve of a few decimetres.
    pub pivot_accuracy_deg: f64,
    /// Highest pivot rate, degrees per second (ArduPilot's WP_PIVOT_RATE defaults to 60°/s).
    /// 16.67°/s, the rate the robot turned at when the laws still asked for their turns with the
    /// geometric track (20°/s, of which the 1.2 skid factor left 83 %): asked for consistently,
    /// 20°/s pivots end with more overshoot behind the compass's lag, and every law's mean XTE
    /// rose by 0.03–0.4 cm on the bench.
    pub pivot_rate_dps: f64,
    /// Pivot angular acceleration limit, degrees per second²: the pivot starts and ends
    /// smoothly, and decelerates in time to stop on the bearing.
    pub pivot_accel_dps2: f64,
    /// Close to the bearing the pivot rate is at most `gain × error` (never below
    /// `pivot_min_rate_dps`), 1/s, so the motors' lag and the compass's own filter lag carry
    /// the robot only a fraction of a degree past it (1.667 /s: 2 /s × 83 %, as above).
    pub pivot_gain_per_s: f64,
    /// Slowest pivot rate, degrees per second, so the pivot always ends.
    pub pivot_min_rate_dps: f64,
    /// Highest yaw rate while driving, degrees per second (the same ceiling for every law).
    pub max_yaw_rate_dps: f64,
    /// Near the end of a leg the speed is `gain × distance to go` (never above the cruise
    /// speed), 1/s, so the motors' lag does not carry the robot past the finish line: with a
    /// first-order motor lag `τ` the approach is critically damped at `1/(4τ)`, 0.8 /s for the
    /// 0.3 s lag.
    pub approach_gain_per_s: f64,
    /// Speed near the finish line, m/s, so that the robot crosses it rather than creeping.
    pub approach_min_speed_mps: f64,
    /// The leg ends this many seconds of the commanded speed before the finish line: the
    /// motors' first-order lag (0.3 s) carries the robot that far after the stop command.
    pub coast_s: f64,
    /// After a pivot the robot stays on the spot this long, seconds, turning only slowly to
    /// take out the pivot's overshoot, so the compass (whose own filter lags 0.3 s) and the
    /// estimate settle before it drives off.
    pub settle_s: f64,
}

impl Default for LineCommon {
    fn default() -> Self {
        Self {
            cruise_speed_mps: 1.08,
            arrival_radius_m: 0.01,
            pivot_angle_deg: 60.0,
            pivot_accuracy_deg: 2.0,
            pivot_rate_dps: 16.67,
            pivot_accel_dps2: 40.0,
            pivot_gain_per_s: 1.667,
            pivot_min_rate_dps: 2.0,
            max_yaw_rate_dps: 30.0,
            approach_gain_per_s: 0.8,
            approach_min_speed_mps: 0.05,
            coast_s: 0.3,
            settle_s: 0.5,
        }
    }
}

impl LineCommon {
    pub(super) fn validate(self) -> Result<Self, GuideError> {
        in_range("cruise_speed_mps", self.cruise_speed_mps, 0.0, 10.0)?;
        positive("arrival_radius_m", self.arrival_radius_m)?;
        in_range("pivot_angle_deg", self.pivot_angle_deg, 5.0, 180.0)?;
        in_range(
            "pivot_accuracy_deg",
            self.pivot_accuracy_deg,
            0.1,
            self.pivot_angle_deg,
        )?;
        in_range("pivot_rate_dps", self.pivot_rate_dps, 1.0, 360.0)?;
        in_range("pivot_accel_dps2", self.pivot_accel_dps2, 1.0, 3600.0)?;
        in_range("pivot_gain_per_s", self.pivot_gain_per_s, 0.01, 100.0)?;
        in_range(
            "pivot_min_rate_dps",
            self.pivot_min_rate_dps,
            0.01,
            self.pivot_rate_dps,
        )?;
        in_range("max_yaw_rate_dps", self.max_yaw_rate_dps, 1.0, 360.0)?;
        in_range("approach_gain_per_s", self.approach_gain_per_s, 0.05, 100.0)?;
        in_range("settle_s", self.settle_s, 0.0, 60.0)?;
        in_range("coast_s", self.coast_s, 0.0, 10.0)?;
        in_range(
            "approach_min_speed_mps",
            self.approach_min_speed_mps,
            0.01,
            10.0,
        )?;
        Ok(self)
    }
}

/// State the shared pivot keeps between steps.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct PivotState {
    /// The last commanded pivot rate, degrees per second (clockwise positive).
    pub rate_dps: f64,
    /// Standing time left after the pivot, seconds.
    pub settle_left_s: f64,
    /// The forward speed commanded last step, m/s.
    pub speed_mps: f64,
}

/// The shared part of a step. `Ok(speed)` means: drive, at this forward speed; `Err(out)` means
/// the step is decided (an event, or the pivot's wheels).
fn common_step(
    c: &LineCommon,
    pivot: &mut PivotState,
    input: &GuideInput,
    g: &LegGeometry,
    out: &mut GuideOutput,
) -> Result<f64, ()> {
    let to_go_m = g.length_m - g.along_m;
    let coast_m = pivot.speed_mps.max(0.0) * c.coast_s;
    pivot.speed_mps = 0.0;
    if to_go_m <= coast_m || out.distance_to_target_m <= c.arrival_radius_m {
        out.event = Some(GuideEvent::Arrived);
        pivot.rate_dps = 0.0;
        return Err(());
    }
    match input.phase {
        LegPhase::Rotate => {
            let err = g.heading_error_deg;
            if err.abs() <= c.pivot_accuracy_deg {
                out.event = Some(GuideEvent::Facing);
                pivot.rate_dps = 0.0;
                pivot.settle_left_s = c.settle_s;
                return Err(());
            }
            // Fastest rate from which the acceleration limit can still stop on the bearing,
            // capped by the pivot rate; then slew-limited from the last command.
            let stoppable = (2.0 * c.pivot_accel_dps2 * err.abs()).sqrt();
            let fine = (c.pivot_gain_per_s * err.abs()).max(c.pivot_min_rate_dps);
            let wanted = -(c.pivot_rate_dps.min(stoppable).min(fine)).copysign(err);
            let dv = c.pivot_accel_dps2 * input.dt_s.max(0.0);
            let rate = wanted.clamp(pivot.rate_dps - dv, pivot.rate_dps + dv);
            pivot.rate_dps = rate;
            out.wheels = input.drive.inverse(Twist {
                v_mps: 0.0,
                yaw_rate_dps: rate,
            });
            Err(())
        }
        LegPhase::Drive => {
            if g.heading_error_deg.abs() > c.pivot_angle_deg {
                out.event = Some(GuideEvent::Reorient);
                return Err(());
            }
            pivot.rate_dps = 0.0;
            if pivot.settle_left_s > 0.0 {
                // Settling: the robot stays on the spot and takes out what the pivot's end
                // left, slowly (the gain, capped at the pivot's slowest rate), while the
                // compass and the estimate catch up.
                pivot.settle_left_s -= input.dt_s.max(0.0);
                let err = g.heading_error_deg;
                let rate = -(c.pivot_gain_per_s * err.abs())
                    .min(c.pivot_min_rate_dps)
                    .copysign(err);
                out.wheels = input.drive.inverse(Twist {
                    v_mps: 0.0,
                    yaw_rate_dps: rate,
                });
                return Err(());
            }
            let approach = c.approach_gain_per_s * to_go_m;
            let v = input.speed_mps.min(approach.max(c.approach_min_speed_mps));
            pivot.speed_mps = v;
            Ok(v)
        }
    }
}

/// The start of every line law's step: the leg's geometry and the shared part
/// ([`common_step`]). `Ok((geometry, output, speed))` means the law steers, at that forward
/// speed; `Err(output)` is the step already decided (a degenerate leg, an event, the pivot).
pub(super) fn begin(
    c: &LineCommon,
    pivot: &mut PivotState,
    input: &GuideInput,
) -> Result<(LegGeometry, GuideOutput, f64), GuideOutput> {
    let Some(g) = LegGeometry::of(input) else {
        return Err(degenerate(input));
    };
    let mut out = blank_output(input, &g);
    match common_step(c, pivot, input, &g, &mut out) {
        Ok(v) => Ok((g, out, v)),
        Err(()) => Err(out),
    }
}

/// The yaw rate `yaw_rate_dps` at speed `v` as wheel speeds, within the actuator limits: the
/// yaw-rate ceiling and the top wheel speed (the forward speed gives way to the turn). Returns
/// the wheels and whether a limit was hit (for anti-windup).
pub(super) fn to_wheels(
    c: &LineCommon,
    input: &GuideInput,
    v_mps: f64,
    yaw_rate_dps: f64,
) -> (WheelSpeeds, bool) {
    let max_w = input.max_wheel_speed_mps;
    let mut rate = yaw_rate_dps.clamp(-c.max_yaw_rate_dps, c.max_yaw_rate_dps);
    let mut limited = rate != yaw_rate_dps;
    let half_track = 0.5 * input.drive.track_width_m();
    let half_diff = rate.to_radians().abs() * half_track;
    let v = if v_mps + half_diff > max_w {
        limited = true;
        (max_w - half_diff).max(0.0)
    } else {
        v_mps
    };
    if v + half_diff > max_w {
        rate = (max_w / half_track).to_degrees().copysign(rate);
    }
    (
        input.drive.inverse(Twist {
            v_mps: v,
            yaw_rate_dps: rate,
        }),
        limited,
    )
}

fn blank_output(input: &GuideInput, g: &LegGeometry) -> GuideOutput {
    GuideOutput {
        wheels: WheelSpeeds::STOP,
        azimuth_deg: g.bearing_deg,
        heading_error_deg: g.heading_error_deg,
        distance_to_target_m: distance_m(input.pose.position, input.leg_end),
        event: None,
    }
}

fn degenerate(input: &GuideInput) -> GuideOutput {
    GuideOutput {
        wheels: WheelSpeeds::STOP,
        azimuth_deg: 0.0,
        heading_error_deg: 0.0,
        distance_to_target_m: distance_m(input.pose.position, input.leg_end),
        event: Some(GuideEvent::Arrived),
    }
}

/// Pure pursuit of a goal point on the AB line, AgOpenGPS style.
///
/// The goal point lies on the line one look-ahead distance ahead of the robot's foot point;
/// the look-ahead grows with speed (AgOpenGPS: "look-ahead hold" plus speed times a
/// multiplier). The robot turns on the arc through the goal point: `κ = 2 sin α / L_d`, with
/// `α` the angle from the heading to the goal point, and `ω = v κ`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct PurePursuitParams {
    /// Shared pivot, arrival and limits.
    pub common: LineCommon,
    /// Look-ahead at standstill, metres (AgOpenGPS's hold distance). 0.205 m with 0.414 s:
    /// `tramline bench guidance --tune` (10 tuning seeds, 1001–1010; it was 1 m + 1 s, about
    /// AgOpenGPS's default for a small vehicle, 2.07 cm mean |XTE| there; then 0.245 m + 0.69 s,
    /// 1.18 cm on the bench's seeds once the filter knew the command latency and the wheels'
    /// acceleration limit; then 0.251 m + 0.453 s, 1.131 / 1.131 / 1.151 cm on south–north /
    /// east–west / diagonal, 1.125 / 1.119 / 1.139 with these).
    pub lookahead_min_m: f64,
    /// Look-ahead added per m/s of speed, seconds (AgOpenGPS's multiplier).
    pub lookahead_time_s: f64,
    /// Longest look-ahead, metres.
    pub lookahead_max_m: f64,
}

impl Default for PurePursuitParams {
    fn default() -> Self {
        Self {
            common: LineCommon::default(),
            lookahead_min_m: 0.2051,
            lookahead_time_s: 0.4140,
            lookahead_max_m: 5.0,
        }
    }
}

/// The pure pursuit law.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct PurePursuit {
    /// Its parameters.
    pub params: PurePursuitParams,
    /// The pivot's state.
    pub pivot: PivotState,
}

impl PurePursuit {
    /// The law with checked parameters.
    pub fn new(params: PurePursuitParams) -> Result<Self, GuideError> {
        params.common.validate()?;
        positive("lookahead_min_m", params.lookahead_min_m)?;
        in_range("lookahead_time_s", params.lookahead_time_s, 0.0, 100.0)?;
        in_range(
            "lookahead_max_m",
            params.lookahead_max_m,
            params.lookahead_min_m,
            1000.0,
        )?;
        Ok(Self {
            params,
            pivot: PivotState::default(),
        })
    }

    /// One step.
    pub fn step(&mut self, input: &GuideInput) -> GuideOutput {
        let p = &self.params;
        let (g, mut out, v) = match begin(&p.common, &mut self.pivot, input) {
            Ok(driving) => driving,
            Err(decided) => return decided,
        };
        let ld = (p.lookahead_min_m + p.lookahead_time_s * v).min(p.lookahead_max_m);
        // The goal point is where a circle of radius L_d round the robot meets the line ahead
        // (or the foot point's L_d ahead when the robot is farther than L_d from the line).
        let ahead = (ld * ld - g.xte_m * g.xte_m).max(0.0).sqrt();
        let goal = g.point_ahead(input.leg_start, ahead);
        let alpha = diff_deg(
            azimuth_deg(input.pose.position, goal),
            input.pose.heading_deg,
        );
        let dist = distance_m(input.pose.position, goal).max(1e-3);
        let kappa = 2.0 * alpha.to_radians().sin_p() / dist;
        (out.wheels, _) = to_wheels(&p.common, input, v, (v * kappa).to_degrees());
        out
    }
}

/// The Stanley law, mapped to a differential drive.
///
/// Stanley's steering angle is `δ = θ + atan(k·e / (v + v_soft))` with `θ` the heading error
/// and `e` the cross-track error (both positive to the right here). A skid-steer robot has no
/// steering angle, so the yaw rate turns it away at `ω = −δ / τ`: the heading reaches the
/// Stanley heading with time constant `τ`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct StanleyParams {
    /// Shared pivot, arrival and limits.
    pub common: LineCommon,
    /// Cross-track gain `k`, 1/s (Hoffmann et al. 2007 use 2.5 on a car). 0.95 /s with
    /// `τ` 0.21 s: `tramline bench guidance --tune` (10 tuning seeds, 1001–1010; it was 1.0 /s
    /// and 0.5 s by hand, 1.37 cm mean |XTE| there against 1.16).
    pub gain_per_s: f64,
    /// Softening speed, m/s, so that the law stays finite at low speed.
    pub softening_mps: f64,
    /// Heading time constant `τ`, seconds.
    pub heading_time_constant_s: f64,
}

impl Default for StanleyParams {
    fn default() -> Self {
        Self {
            common: LineCommon::default(),
            gain_per_s: 0.9543,
            softening_mps: 0.1,
            heading_time_constant_s: 0.2108,
        }
    }
}

/// The Stanley law.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct Stanley {
    /// Its parameters.
    pub params: StanleyParams,
    /// The pivot's state.
    pub pivot: PivotState,
}

impl Stanley {
    /// The law with checked parameters.
    pub fn new(params: StanleyParams) -> Result<Self, GuideError> {
        params.common.validate()?;
        in_range("gain_per_s", params.gain_per_s, 0.0, 100.0)?;
        positive("softening_mps", params.softening_mps)?;
        in_range(
            "heading_time_constant_s",
            params.heading_time_constant_s,
            0.01,
            100.0,
        )?;
        Ok(Self {
            params,
            pivot: PivotState::default(),
        })
    }

    /// One step.
    pub fn step(&mut self, input: &GuideInput) -> GuideOutput {
        let p = &self.params;
        let (g, mut out, v) = match begin(&p.common, &mut self.pivot, input) {
            Ok(driving) => driving,
            Err(decided) => return decided,
        };
        let delta = g.heading_error_deg.to_radians()
            + (p.gain_per_s * g.xte_m / (v + p.softening_mps)).atan_p();
        let rate = -(delta / p.heading_time_constant_s).to_degrees();
        (out.wheels, _) = to_wheels(&p.common, input, v, rate);
        out
    }
}

/// Parameters of Tramline's line-following law.
///
/// At the reference speed `v₀` the law makes the cross-track error obey
/// `e'' + (2ζ/ℓ) e' + e/ℓ² = 0` in distance along the line (`'` is d/ds), so the robot comes
/// back onto the line within about `ℓ` metres: with `e' = sin θ`, the yaw rate is
/// `ω = −v₀ · (2ζ sin θ / ℓ + e / ℓ²) − v · k_i ∫e ds`, clockwise positive.
///
/// **Scheduled with speed.** At another speed `v` the two yaw-rate gains stay those of `v₀`:
/// the return is then `ℓ·√(v/v₀)` long with damping `ζ·√(v₀/v)`. The robot's delays (the
/// motor lag, the command latency, the compass's filter) are times, and a return that kept its
/// length in metres at every speed would get quicker in time as the speed rose, until it rang;
/// each speed tuned on its own found this schedule: `tramline bench guidance --tune` at 1.08
/// m/s gave ℓ 0.44 m and ζ 1.64, at 2 m/s 0.56 m and 1.15 (the schedule from 1.08 m/s:
/// 0.60 m and 1.20), both a heading gain `2ζv/ℓ` of about 8 /s. The integral takes out what a steady
/// disturbance leaves (cross slope, a left/right gain mismatch, a compass bias); it only
/// integrates near the line and while the actuators are not at a limit, and is clamped
/// (anti-windup).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct TramlineParams {
    /// Shared pivot, arrival and limits.
    pub common: LineCommon,
    /// Return length `ℓ` at the reference speed, metres. 0.44 m with `ζ` 1.5 and `k_i` 1.21:
    /// `tramline bench guidance --tune` (10 tuning seeds, 1001–1010; it was 0.8 m and 0.3/ℓ³ by
    /// hand, 1.27 cm mean |XTE| there against 1.14).
    pub return_length_m: f64,
    /// Damping ratio `ζ` of the return at the reference speed.
    pub damping: f64,
    /// The reference speed `v₀` of `ℓ` and `ζ`, m/s (the paper's 1.08 m/s cruise).
    pub reference_speed_mps: f64,
    /// Integral gain `k_i`, 1/m³ (the integral acts over a few return lengths).
    pub integral_gain_per_m3: f64,
    /// The integral's largest share of the curvature, 1/m: 0.4 /m holds the 5° bias that the
    /// paper's single offset leaves on east–west lines (`2ζ·sin 5°/ℓ ≈ 0.33 /m`).
    pub integral_limit_per_m: f64,
    /// The integral only runs within this distance of the line, metres.
    pub integral_band_m: f64,
}

impl Default for TramlineParams {
    fn default() -> Self {
        Self {
            common: LineCommon::default(),
            return_length_m: 0.4375,
            damping: 1.5,
            reference_speed_mps: 1.08,
            integral_gain_per_m3: 1.2109,
            integral_limit_per_m: 0.4,
            integral_band_m: 0.3,
        }
    }
}

/// Tramline's line-following law and its state.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct TramlineLaw {
    /// Its parameters.
    pub params: TramlineParams,
    /// The pivot's state.
    pub pivot: PivotState,
    /// `k_i ∫e ds`, 1/m, clamped to the limit.
    pub integral_per_m: f64,
}

impl TramlineLaw {
    /// The law with checked parameters.
    pub fn new(params: TramlineParams) -> Result<Self, GuideError> {
        params.common.validate()?;
        in_range("return_length_m", params.return_length_m, 0.05, 100.0)?;
        in_range("damping", params.damping, 0.05, 10.0)?;
        in_range(
            "reference_speed_mps",
            params.reference_speed_mps,
            0.05,
            10.0,
        )?;
        in_range(
            "integral_gain_per_m3",
            params.integral_gain_per_m3,
            0.0,
            100.0,
        )?;
        in_range(
            "integral_limit_per_m",
            params.integral_limit_per_m,
            0.0,
            10.0,
        )?;
        positive("integral_band_m", params.integral_band_m)?;
        Ok(Self {
            params,
            pivot: PivotState::default(),
            integral_per_m: 0.0,
        })
    }

    /// Forgets the integral (at a leg change: the next leg's disturbances differ).
    pub fn reset_leg(&mut self) {
        self.integral_per_m = 0.0;
        self.pivot = PivotState::default();
    }

    /// One step.
    pub fn step(&mut self, input: &GuideInput) -> GuideOutput {
        let p = self.params;
        let (g, mut out, v) = match begin(&p.common, &mut self.pivot, input) {
            Ok(driving) => driving,
            Err(decided) => return decided,
        };
        let l = p.return_length_m;
        let theta = g.heading_error_deg.to_radians();
        let return_curvature = 2.0 * p.damping * theta.sin_p() / l + g.xte_m / (l * l);
        let rate =
            -(p.reference_speed_mps * return_curvature + v * self.integral_per_m).to_degrees();
        let (wheels, limited) = to_wheels(&p.common, input, v, rate);
        out.wheels = wheels;
        if !limited && g.xte_m.abs() <= p.integral_band_m {
            let ds = v * input.dt_s.max(0.0);
            self.integral_per_m = (self.integral_per_m + p.integral_gain_per_m3 * g.xte_m * ds)
                .clamp(-p.integral_limit_per_m, p.integral_limit_per_m);
        }
        out
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::kinematics::{DiffDrive, Pose};

    fn input(east_m: f64, north_m: f64, heading_deg: f64, phase: LegPhase) -> GuideInput {
        GuideInput {
            pose: Pose {
                position: En::new(east_m, north_m),
                heading_deg,
            },
            leg_start: En::new(0.0, 0.0),
            leg_end: En::new(0.0, 30.0),
            phase,
            speed_mps: 1.08,
            estimated_speed_mps: 1.08,
            drive: DiffDrive::new(1.4).unwrap(),
            dt_s: 0.1,
            max_wheel_speed_mps: 1.5,
        }
    }

    type Law = Box<dyn FnMut(&GuideInput) -> GuideOutput>;

    fn laws() -> Vec<(&'static str, Law)> {
        let mut pp = PurePursuit::default();
        let mut st = Stanley::default();
        let mut tl = TramlineLaw::default();
        vec![
            ("pure-pursuit", Box::new(move |i| pp.step(i))),
            ("stanley", Box::new(move |i| st.step(i))),
            ("tramline", Box::new(move |i| tl.step(i))),
        ]
    }

    #[test]
    fn geometry_signs_follow_the_direction_of_travel() {
        let g = LegGeometry::of(&input(0.3, 10.0, 5.0, LegPhase::Drive)).unwrap();
        assert!(
            (g.xte_m - 0.3).abs() < 1e-12,
            "east of a northbound line is right"
        );
        assert!((g.along_m - 10.0).abs() < 1e-12);
        assert!((g.heading_error_deg - 5.0).abs() < 1e-12);
        let mut i = input(0.3, 10.0, 185.0, LegPhase::Drive);
        (i.leg_start, i.leg_end) = (En::new(0.0, 30.0), En::new(0.0, 0.0));
        let g = LegGeometry::of(&i).unwrap();
        assert!(
            (g.xte_m + 0.3).abs() < 1e-12,
            "east of a southbound line is left"
        );
        assert!((g.heading_error_deg - 5.0).abs() < 1e-12);
    }

    #[test]
    fn every_law_steers_back_onto_the_line() {
        for (name, mut step) in laws() {
            // 20 cm right of the line, heading along it: turn left (left wheels slower).
            let o = step(&input(0.2, 10.0, 0.0, LegPhase::Drive));
            assert_eq!(o.event, None, "{name}");
            assert!(
                o.wheels.left_mps < o.wheels.right_mps,
                "{name}: {:?}",
                o.wheels
            );
            // On the line but pointing 5° right: also turn left.
            let o = step(&input(0.0, 10.0, 5.0, LegPhase::Drive));
            assert!(
                o.wheels.left_mps < o.wheels.right_mps,
                "{name}: {:?}",
                o.wheels
            );
            // Mirror image: turn right.
            let o = step(&input(-0.2, 10.0, 0.0, LegPhase::Drive));
            assert!(
                o.wheels.left_mps > o.wheels.right_mps,
                "{name}: {:?}",
                o.wheels
            );
            // Far off the line, the wheels stay within the actuators' limits.
            let o = step(&input(5.0, 10.0, 0.0, LegPhase::Drive));
            assert!(o.wheels.left_mps.abs() <= 1.5 + 1e-9, "{name}");
            assert!(o.wheels.right_mps.abs() <= 1.5 + 1e-9, "{name}");
            let yaw = DiffDrive::new(1.4).unwrap().forward(o.wheels).yaw_rate_dps;
            assert!(yaw.abs() <= 30.0 + 1e-9, "{name}: {yaw}");
        }
    }

    #[test]
    fn a_leg_ends_at_its_finish_line_even_beside_the_point() {
        for (name, mut step) in laws() {
            // 40 cm beside the end point, but past the finish line: done, never circled.
            let o = step(&input(0.4, 30.01, 0.0, LegPhase::Drive));
            assert_eq!(o.event, Some(GuideEvent::Arrived), "{name}");
            assert_eq!(o.wheels, WheelSpeeds::STOP, "{name}");
            // Short of it: still driving, and slowing down for it.
            let o = step(&input(0.0, 29.5, 0.0, LegPhase::Drive));
            assert_eq!(o.event, None, "{name}");
            let v = 0.5 * (o.wheels.left_mps + o.wheels.right_mps);
            assert!(v < 0.5 && v > 0.0, "{name}: {v}");
        }
    }

    #[test]
    fn the_pivot_is_rate_and_acceleration_limited_and_ends_on_the_bearing() {
        let mut law = TramlineLaw::default();
        let c = law.params.common;
        let drive = DiffDrive::new(1.4).unwrap();
        // Facing east, the line goes north: pivot left, starting gently.
        let o = law.step(&input(0.0, 0.0, 90.0, LegPhase::Rotate));
        let t = drive.forward(o.wheels);
        assert!(t.v_mps.abs() < 1e-12);
        assert!(t.yaw_rate_dps < 0.0 && t.yaw_rate_dps >= -c.pivot_accel_dps2 * 0.1 - 1e-9);
        // After a while it turns at most at the pivot rate.
        let mut rate: f64 = 0.0;
        for _ in 0..30 {
            rate = drive
                .forward(law.step(&input(0.0, 0.0, 90.0, LegPhase::Rotate)).wheels)
                .yaw_rate_dps;
        }
        assert!((rate + c.pivot_rate_dps).abs() < 1e-9, "{rate}");
        // Within the accuracy: facing, and the robot settles on the spot before it drives,
        // turning only slowly to take out the rest.
        let o = law.step(&input(0.0, 0.0, 1.0, LegPhase::Rotate));
        assert_eq!(o.event, Some(GuideEvent::Facing));
        let o = law.step(&input(0.0, 0.0, 1.0, LegPhase::Drive));
        let t = drive.forward(o.wheels);
        assert!(t.v_mps.abs() < 1e-12, "{t:?}");
        assert!(t.yaw_rate_dps < 0.0 && t.yaw_rate_dps >= -c.pivot_min_rate_dps - 1e-9);
        for _ in 0..10 {
            law.step(&input(0.0, 0.0, 1.0, LegPhase::Drive));
        }
        let o = law.step(&input(0.0, 5.0, 1.0, LegPhase::Drive));
        assert!(drive.forward(o.wheels).v_mps > 0.5, "drives after settling");
        // Driving, an error past the pivot angle turns in place again.
        let o = law.step(&input(0.0, 5.0, 70.0, LegPhase::Drive));
        assert_eq!(o.event, Some(GuideEvent::Reorient));
    }

    #[test]
    fn the_integral_takes_out_a_steady_offset_and_is_clamped() {
        let mut law = TramlineLaw::default();
        let p = law.params;
        // 1 cm right: the yaw rate stays under its ceiling, so the integral winds up to its
        // clamp (at 8 cm the ceiling is reached first and anti-windup stops it short).
        let mut i = input(0.01, 10.0, 0.0, LegPhase::Drive);
        for _ in 0..2000 {
            law.step(&i);
        }
        assert!(
            (law.integral_per_m - p.integral_limit_per_m).abs() < 1e-12,
            "{}",
            law.integral_per_m
        );
        // Outside the band it does not integrate.
        let before = law.integral_per_m;
        i.pose.position = En::new(-1.0, 10.0);
        law.step(&i);
        assert_eq!(law.integral_per_m, before);
        // At the yaw-rate ceiling it does not wind up further.
        law.reset_leg();
        i.pose.position = En::new(0.08, 10.0);
        for _ in 0..2000 {
            law.step(&i);
        }
        let wound = law.integral_per_m;
        assert!(wound > 0.0 && wound < p.integral_limit_per_m, "{wound}");
        law.reset_leg();
        assert_eq!(law.integral_per_m, 0.0);
    }

    #[test]
    fn a_degenerate_leg_arrives_without_nan() {
        for (name, mut step) in laws() {
            let mut i = input(0.0, 0.0, 0.0, LegPhase::Drive);
            i.leg_end = i.leg_start;
            let o = step(&i);
            assert_eq!(o.event, Some(GuideEvent::Arrived), "{name}");
            assert!(o.wheels.is_finite());
        }
    }

    #[test]
    fn bad_parameters_are_named() {
        let e = TramlineLaw::new(TramlineParams {
            damping: f64::NAN,
            ..TramlineParams::default()
        })
        .unwrap_err();
        assert!(e.to_string().contains("damping"), "{e}");
        let e = PurePursuit::new(PurePursuitParams {
            lookahead_max_m: 0.1,
            ..PurePursuitParams::default()
        })
        .unwrap_err();
        assert!(e.to_string().contains("lookahead_max_m"), "{e}");
        let e = Stanley::new(StanleyParams {
            common: LineCommon {
                pivot_rate_dps: 0.0,
                ..LineCommon::default()
            },
            ..StanleyParams::default()
        })
        .unwrap_err();
        assert!(e.to_string().contains("pivot_rate_dps"), "{e}");
    }
}
