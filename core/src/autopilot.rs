//! The one step: sensor samples and the time in, a wheel command and diagnostics out.
//!
//! This is the paper's Fig. 3 in code: the compass reading is calibrated (Section 2.3), fused
//! with the GPS fix in the Kalman filter (Section 2.2), the mission sequencer picks the leg, and
//! the guidance law (Section 2.5) turns the estimate into wheel speeds. The FMU calls
//! [`Autopilot::step`] from `doStep`, the bridge from its 10 Hz loop, the simulator from its
//! loop; none of them holds a second copy of any of this.
//!
//! # Safe behaviour
//!
//! The wheel command is always finite. The robot stops (both sides 0, state
//! [`AutopilotState::Fault`]) and the output names the reason when:
//! * there is no estimate yet (no GPS fix or no compass heading so far): [`Fault::NoEstimate`];
//! * no usable GPS fix arrived for `gps_timeout_s`: [`Fault::GpsLost`];
//! * no valid compass heading arrived for `compass_timeout_s`: [`Fault::CompassLost`];
//! * the filter diverged (it resets itself and waits for new samples): [`Fault::Diverged`];
//! * the time went backwards or was not finite: [`Fault::BadTime`] (the step is ignored).
//!
//! Within the timeouts the filter dead-reckons on the commanded wheel speeds, so a single
//! dropped fix or an HMR3000 alarm sentence does not stop the robot. When the samples come
//! back the fault clears and the mission resumes where it was. Bad sample values (NaN, a
//! latitude beyond 90°) are not used, and the output's `rejected_input` names them.
//!
//! # What the filter and the law are told about the robot's delays
//!
//! For the line-following laws ([`AutopilotConfig::for_guidance`]) the step models three delays
//! between a command and what the sensors show, each a setting of [`AutopilotConfig`]:
//! * the **command latency** (`command_latency_s`): the filter predicts with the command that
//!   was in force at each moment, and the law steers on the estimate predicted to the moment
//!   its command will reach the motors (a Smith predictor);
//! * the **wheels' acceleration limit** (`max_wheel_accel_mps2`): a drive-off at full command
//!   is predicted at the rate the wheels can gain speed, not along the motors' lag alone;
//! * the **compass's output filter** (`compass_lag_s`): each reading is advanced by what the
//!   compass still owes, the estimated heading's motion passed through the compass's
//!   first-order lag (in a steady turn `lag × yaw rate`; when a turn stops, the compass is
//!   still catching up while the yaw rate is already near zero).
//!
//! Measured with `tramline bench guidance --seeds 20` (Tramline's law at 2 m/s): without the
//! three, the estimate of a drive-off ran 0.2 m ahead of the robot, the GPS fixes failed the
//! gate for a second at a time, and the lines' largest errors were 13–28 cm (the previous
//! release's figures).
//!
//! The step allocates nothing once running (the commands on their way keep the queue's first
//! slots); the autopilot is plain data (`Clone`, `PartialEq`, serde), so an
//! FMU can save and restore it and a logged run replays bit for bit.

use crate::math::Portable as _;
use std::collections::VecDeque;

use serde::{Deserialize, Serialize};
use thiserror::Error;

use crate::analysis::signed_xte_m;
use crate::calibrate::Calibration;
use crate::error::{InvalidValue, finite, in_range, positive};
use crate::estimate::{
    BiasObservation, CompassBias, CompassBiasParams, Estimate, EstimateError, FilterParams,
    KalmanFilter, UpdateOutcome,
};
use crate::geo::{En, EnuFrame, GeoError, LatLon};
use crate::guide::{Guidance, GuideError, GuideEvent, GuideInput, LegPhase};
use crate::kinematics::{DiffDrive, Drivetrain, KinematicsError, Pose, Twist, WheelSpeeds};
use crate::mission::{Mission, MissionError, Sequencer, SequencerState};
use crate::sensors::{CompassReading, GpsFix};

/// Why an autopilot could not be built or changed.
#[derive(Debug, Clone, Copy, PartialEq, Error)]
pub enum AutopilotError {
    /// A configuration value was NaN, infinite or out of range.
    #[error(transparent)]
    Invalid(#[from] InvalidValue),
    /// Bad guidance parameters.
    #[error(transparent)]
    Guide(#[from] GuideError),
    /// Bad filter parameters.
    #[error(transparent)]
    Estimate(#[from] EstimateError),
    /// Bad kinematic parameters.
    #[error(transparent)]
    Kinematics(#[from] KinematicsError),
    /// A bad mission.
    #[error(transparent)]
    Mission(#[from] MissionError),
    /// A bad position.
    #[error(transparent)]
    Geo(#[from] GeoError),
}

/// Everything that configures the autopilot.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct AutopilotConfig {
    /// The guidance law and its parameters (default: the paper's angular correction).
    pub guidance: Guidance,
    /// The Kalman filter's parameters.
    pub filter: FilterParams,
    /// How compass readings are corrected (default: the paper's 9.21° offset).
    pub calibration: Calibration,
    /// Distance between the left and right wheels, metres. The paper gives the robot's width,
    /// 1.61 m, not the track; 1.40 m between tyre centres is assumed.
    pub track_width_m: f64,
    /// Wheel speed at full motor command, m/s: the normalised command is speed / this.
    /// Default: the paper's drivetrain (1440 rpm, 20:1) with an assumed 0.20 m wheel radius.
    pub max_wheel_speed_mps: f64,
    /// Stop when no usable GPS fix has arrived for this long, seconds (10 fixes at 10 Hz).
    pub gps_timeout_s: f64,
    /// Stop when no valid compass heading has arrived for this long, seconds.
    pub compass_timeout_s: f64,
    /// The compass's own output filter delays its heading by about this much, seconds; the
    /// reading is advanced by `lag × estimated yaw rate` before it reaches the Kalman filter.
    /// Default 0 (the paper compensates nothing); [`AutopilotConfig::for_guidance`] sets 0.29 s
    /// for the line-following laws, the first-order lag of the HMR3000's default filter.
    /// Without it an in-place pivot at 20°/s ends some 5° past the bearing.
    pub compass_lag_s: f64,
    /// Time from a wheel command leaving the autopilot to the motors starting to follow it,
    /// seconds (the serial link, the motor controller's loop), as measured on this robot
    /// (robot.toml's `robot.command_latency_s`); `None`: the law's own assumption
    /// ([`AutopilotConfig::command_latency`]: 0.05 s for the line-following laws, the
    /// simulator's default; none for the paper's law, whose filter applies a command at once).
    /// The filter predicts each step with the command that was in force at each moment of it:
    /// the one before the last until `latency` after the last was sent. Without it, at a
    /// drive-off from a pivot at 2 m/s the estimate runs centimetres ahead of the robot, the
    /// GPS fixes fail the gate for a second and the line's largest error follows.
    #[serde(default)]
    pub command_latency_s: Option<f64>,
    /// The fastest a wheel's speed changes on this robot, m/s² (the motor controller's
    /// acceleration limit, a RoboteQ's `MAC`/`MDEC`, or the traction; robot.toml's
    /// `robot.max_accel_mps2`), 0 for none; `None`: the law's own assumption
    /// ([`AutopilotConfig::wheel_accel_limit_mps2`]: 2 m/s² for the line-following laws, the
    /// simulator's default; none for the paper's law). The filter predicts each wheel reaching
    /// for its command at this rate at most, as the plant does, rather than along the motors'
    /// lag alone. Without it the estimate of a drive-off at full command runs 0.2 m ahead of
    /// the robot.
    #[serde(default)]
    pub max_wheel_accel_mps2: Option<f64>,
    /// Where the GPS antenna sits from the turning centre, metres forward (negative: behind).
    /// Each fix is moved back to the turning centre along the estimated heading before it is
    /// fused, so a mast off the axle neither shifts the track nor swings it in pivots.
    pub gps_lever_forward_m: f64,
    /// Where the GPS antenna sits from the turning centre, metres to the right.
    pub gps_lever_right_m: f64,
    /// A skid-steer robot turns slower than Eq. 2 says: it turns as if its track were
    /// `track × factor` wide. The filter predicts the yaw rate as `(v_L − v_R) / (track ×
    /// factor)`, and the laws ask for the wheel speeds of a yaw rate with the same effective
    /// track, so that the robot turns at the rate a law asks for. 1.0 (Eq. 2) in the paper's
    /// configuration. Measure it
    /// with a spin test: command an in-place turn and divide Eq. 2's rate by the compass's.
    /// [`AutopilotConfig::for_guidance`] uses 1.2 for the line-following laws, typical of a
    /// four-wheel skid-steer on soil (an assumption, and the simulator's own default).
    pub skid_factor: f64,
    /// The online compass-bias learner ([`CompassBias`]): off in the paper's configuration,
    /// on for the line-following laws ([`AutopilotConfig::for_guidance`]).
    pub compass_bias: CompassBiasParams,
}

/// Predicts `filter` from `from_s` over `dt_s` with the wheel command of `sent` (time sent,
/// command; oldest first) in force at each moment, each taking over `latency_s` after it was
/// sent. The first error is returned; the prediction goes on to the end.
fn predict_through(
    filter: &mut KalmanFilter,
    sent: &VecDeque<(f64, WheelCommand)>,
    drive: DiffDrive,
    (latency_s, accel_mps2): (f64, f64),
    from_s: f64,
    dt_s: f64,
) -> Result<(), EstimateError> {
    let end = from_s + dt_s;
    let mut t = from_s;
    let mut result = Ok(());
    while t < end {
        // The newest command in force at `t`; before any, the robot was at rest.
        let command = sent
            .iter()
            .rev()
            .find(|&&(ts, _)| ts + latency_s <= t)
            .map_or(WheelCommand::STOP, |&(_, c)| c);
        let until = sent
            .iter()
            .map(|&(ts, _)| ts + latency_s)
            .filter(|&change| change > t)
            .fold(end, f64::min);
        let twist = shaped_command(filter, drive, command.speeds(), accel_mps2, until - t);
        if let Err(e) = filter.predict(until - t, twist)
            && result.is_ok()
        {
            result = Err(e);
        }
        t = until;
    }
    result
}

/// The twist to predict `filter` with over `dt_s` so that its lag toward it ends at the wheel
/// speeds the plant reaches going for `target` with each wheel's change limited to
/// `accel_mps2` (0: `target` itself).
///
/// The filter's model is an exact first-order lag of speed and yaw rate toward the command
/// (its Jacobian checked against finite differences); a rate limit is folded in as the command
/// whose lag ends where the limited response does, rather than in the model, which keeps both
/// exact where the limit does not bite.
fn shaped_command(
    filter: &KalmanFilter,
    drive: DiffDrive,
    target: WheelSpeeds,
    accel_mps2: f64,
    dt_s: f64,
) -> Twist {
    let tau = filter.params().motor_time_constant_s;
    if accel_mps2 <= 0.0 || dt_s <= 0.0 {
        return drive.forward(target);
    }
    // The state's speed (m/s) and yaw rate (rad/s), as KalmanFilter::state orders it.
    let x = filter.state();
    let now = drive.inverse(Twist {
        v_mps: x[3],
        yaw_rate_dps: x[4].to_degrees(),
    });
    let alpha = (-dt_s / tau).exp_p();
    // Below this gap the lag's own rate is within the limit.
    let knee = accel_mps2 * tau;
    let shape = |w: f64, c: f64| {
        let gap = c - w;
        if gap.abs() <= knee {
            return c;
        }
        let linear_s = (gap.abs() - knee) / accel_mps2;
        let end = if linear_s >= dt_s {
            w + gap.signum() * accel_mps2 * dt_s
        } else {
            c - gap.signum() * knee * (-(dt_s - linear_s) / tau).exp_p()
        };
        w + (end - w) / (1.0 - alpha)
    };
    drive.forward(WheelSpeeds {
        left_mps: shape(now.left_mps, target.left_mps),
        right_mps: shape(now.right_mps, target.right_mps),
    })
}

/// The drive as the robot turns: its track times the skid factor
/// ([`AutopilotConfig::skid_factor`]). The filter's prediction and every law's wheel speeds use
/// it, so that what a law asks for is what the filter expects and the robot does.
fn effective_drive(config: &AutopilotConfig) -> Result<DiffDrive, AutopilotError> {
    Ok(DiffDrive::new(config.track_width_m * config.skid_factor)?)
}

impl Default for AutopilotConfig {
    fn default() -> Self {
        Self {
            guidance: Guidance::default(),
            filter: FilterParams::default(),
            calibration: Calibration::PAPER,
            track_width_m: 1.40,
            max_wheel_speed_mps: Drivetrain::default().max_wheel_speed_mps(),
            gps_timeout_s: 1.0,
            compass_timeout_s: 1.0,
            compass_lag_s: 0.0,
            command_latency_s: None,
            max_wheel_accel_mps2: None,
            gps_lever_forward_m: 0.0,
            gps_lever_right_m: 0.0,
            compass_bias: CompassBiasParams::default(),
            skid_factor: 1.0,
        }
    }
}

impl AutopilotConfig {
    /// The HMR3000's output lag, seconds (see [`AutopilotConfig::compass_lag_s`]).
    pub const HMR3000_LAG_S: f64 = 0.29;

    /// The command latency the line-following laws assume, seconds (see
    /// [`AutopilotConfig::command_latency_s`]): the simulator's default.
    pub const COMMAND_LATENCY_S: f64 = 0.05;

    /// The wheel acceleration limit the line-following laws assume, m/s² (see
    /// [`AutopilotConfig::max_wheel_accel_mps2`]): the simulator's default.
    pub const MAX_WHEEL_ACCEL_MPS2: f64 = 2.0;

    /// The standard deviation the line-following laws give a heading sent under an HMR3000
    /// warning, degrees: a distorted field bends the heading by degrees (an assumption, the
    /// size the simulator gives a warning episode), six times the nominal 0.5°.
    pub const HMR3000_WARNING_SIGMA_DEG: f64 = 3.0;

    /// After how many compass readings rejected in a row the line laws' filter takes a
    /// consistent innovation as a turn it missed
    /// ([`FilterParams::compass_turn_after_rejections`]): 0.3 s at 10 Hz. On the bench's 20
    /// seeds it took the largest error at 1.08 m/s from 7.9 to 6.9 cm on east–west and at 2 m/s
    /// from 15.7 to 13.3 cm, the means by −0.012 to +0.004 cm; after 2 the mean at 2 m/s rose by
    /// 0.012 cm on south–north; after 5 nothing changed on seeds 1–8.
    pub const COMPASS_TURN_AFTER_REJECTIONS: u32 = 3;

    /// The configuration that goes with a guidance law, with its default parameters: the
    /// paper's law keeps the paper's estimation; the line-following laws also compensate the
    /// compass's lag, model the skid-steer's slower turns, predict with the command latency and
    /// the wheels' acceleration limit (the simulator's, unless the robot's are given: see
    /// [`AutopilotConfig::command_latency`]), learn the compass's residual bias online, and
    /// trust a heading sent under a compass warning less
    /// ([`FilterParams::compass_warning_sigma_deg`]). The calibration stays the paper's offset:
    /// choose it separately.
    pub fn for_guidance(kind: crate::guide::GuidanceKind) -> Self {
        let guidance = Guidance::with_defaults(kind);
        let line_law = kind != crate::guide::GuidanceKind::Paper;
        Self {
            guidance,
            filter: FilterParams {
                compass_warning_sigma_deg: if line_law {
                    Self::HMR3000_WARNING_SIGMA_DEG
                } else {
                    FilterParams::default().compass_warning_sigma_deg
                },
                compass_turn_after_rejections: if line_law {
                    Self::COMPASS_TURN_AFTER_REJECTIONS
                } else {
                    0
                },
                ..FilterParams::default()
            },
            compass_lag_s: if line_law { Self::HMR3000_LAG_S } else { 0.0 },
            skid_factor: if line_law { 1.2 } else { 1.0 },
            compass_bias: CompassBiasParams {
                enabled: line_law,
                ..CompassBiasParams::default()
            },
            ..Self::default()
        }
    }

    /// The command latency the filter and the law work with, seconds: the robot's
    /// ([`AutopilotConfig::command_latency_s`]) when given, else the law's own assumption
    /// ([`AutopilotConfig::COMMAND_LATENCY_S`] for the line-following laws, 0 for the paper's).
    pub fn command_latency(&self) -> f64 {
        self.command_latency_s.unwrap_or(if self.is_line_law() {
            Self::COMMAND_LATENCY_S
        } else {
            0.0
        })
    }

    /// The wheels' acceleration limit the filter works with, m/s² (0: none): the robot's
    /// ([`AutopilotConfig::max_wheel_accel_mps2`]) when given, else the law's own assumption
    /// ([`AutopilotConfig::MAX_WHEEL_ACCEL_MPS2`] for the line-following laws, none for the
    /// paper's).
    pub fn wheel_accel_limit_mps2(&self) -> f64 {
        self.max_wheel_accel_mps2.unwrap_or(if self.is_line_law() {
            Self::MAX_WHEEL_ACCEL_MPS2
        } else {
            0.0
        })
    }

    fn is_line_law(&self) -> bool {
        self.guidance.kind() != crate::guide::GuidanceKind::Paper
    }

    /// Checks every field; the error names the one that is wrong.
    pub fn validate(self) -> Result<Self, AutopilotError> {
        self.guidance.validate()?;
        self.filter.validate()?;
        DiffDrive::new(self.track_width_m)?;
        positive("max_wheel_speed_mps", self.max_wheel_speed_mps)?;
        positive("gps_timeout_s", self.gps_timeout_s)?;
        positive("compass_timeout_s", self.compass_timeout_s)?;
        in_range("compass_lag_s", self.compass_lag_s, 0.0, 5.0)?;
        if let Some(l) = self.command_latency_s {
            in_range("command_latency_s", l, 0.0, 2.0)?;
        }
        if let Some(a) = self.max_wheel_accel_mps2 {
            in_range("max_wheel_accel_mps2", a, 0.0, 100.0)?;
        }
        in_range("gps_lever_forward_m", self.gps_lever_forward_m, -10.0, 10.0)?;
        in_range("gps_lever_right_m", self.gps_lever_right_m, -10.0, 10.0)?;
        self.compass_bias.validate()?;
        in_range("skid_factor", self.skid_factor, 0.5, 3.0)?;
        Ok(self)
    }
}

/// The samples that arrived since the last step, and the time now.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct AutopilotInput {
    /// Time of this step, seconds (any epoch, but monotonic).
    pub time_s: f64,
    /// A new GPS fix, if one arrived.
    pub gps: Option<GpsFix>,
    /// A new compass reading, if one arrived.
    pub compass: Option<CompassReading>,
}

/// The wheel command: speeds, and the same normalised to −1..1 of full speed.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct WheelCommand {
    /// Left side, m/s (after saturation).
    pub left_mps: f64,
    /// Right side, m/s (after saturation).
    pub right_mps: f64,
    /// Left side, −1..1 of full speed.
    pub left_norm: f64,
    /// Right side, −1..1 of full speed.
    pub right_norm: f64,
}

impl WheelCommand {
    /// Both sides stopped.
    pub const STOP: Self = Self {
        left_mps: 0.0,
        right_mps: 0.0,
        left_norm: 0.0,
        right_norm: 0.0,
    };

    /// Saturates `w` to ±`max_mps` (scaling both sides together, so the turn is kept) and
    /// normalises it. Non-finite speeds give [`WheelCommand::STOP`].
    pub fn from_speeds(w: WheelSpeeds, max_mps: f64) -> Self {
        if !w.is_finite() || max_mps.is_nan() || max_mps <= 0.0 {
            return Self::STOP;
        }
        let peak = w.left_mps.abs().max(w.right_mps.abs());
        let scale = if peak > max_mps { max_mps / peak } else { 1.0 };
        let (l, r) = (w.left_mps * scale, w.right_mps * scale);
        Self {
            left_mps: l,
            right_mps: r,
            left_norm: (l / max_mps).clamp(-1.0, 1.0),
            right_norm: (r / max_mps).clamp(-1.0, 1.0),
        }
    }

    /// The command in RoboteQ units, −1000..1000 (`!G 1 n` left, `!G 2 n` right).
    pub fn roboteq(&self) -> (i32, i32) {
        // Both are clamped to ±1, so the products fit an i32 exactly.
        (
            (self.left_norm * 1000.0).round() as i32,
            (self.right_norm * 1000.0).round() as i32,
        )
    }

    /// The speeds as a pair.
    pub fn speeds(&self) -> WheelSpeeds {
        WheelSpeeds::new(self.left_mps, self.right_mps)
    }
}

/// Why the robot is stopped.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Fault {
    /// No estimate yet: waiting for a first GPS fix and compass heading.
    NoEstimate,
    /// No usable GPS fix for longer than the timeout.
    GpsLost,
    /// No valid compass heading for longer than the timeout.
    CompassLost,
    /// The filter diverged and was reset.
    Diverged,
    /// The step's time was not finite or went backwards; the step was ignored.
    BadTime,
}

impl Fault {
    /// A short description for humans (STATUSTEXT, logs).
    pub fn describe(self) -> &'static str {
        match self {
            Self::NoEstimate => "waiting for a GPS fix and a compass heading",
            Self::GpsLost => "GPS lost",
            Self::CompassLost => "compass lost",
            Self::Diverged => "estimator diverged, reset",
            Self::BadTime => "time went backwards or is not finite",
        }
    }
}

/// The autopilot's state as the faces report it.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum AutopilotState {
    /// 0: not started.
    Idle,
    /// 1: turning in place towards the target.
    Rotate,
    /// 2: driving the leg.
    Drive,
    /// 3: reached the current target (this step).
    Arrived,
    /// 4: mission complete.
    Done,
    /// 5: stopped for a fault (see [`Fault`]).
    Fault,
}

impl AutopilotState {
    /// The documented state code (FMU `state` output, flight log).
    pub fn code(self) -> i32 {
        match self {
            Self::Idle => 0,
            Self::Rotate => 1,
            Self::Drive => 2,
            Self::Arrived => 3,
            Self::Done => 4,
            Self::Fault => 5,
        }
    }
}

impl From<SequencerState> for AutopilotState {
    fn from(s: SequencerState) -> Self {
        match s {
            SequencerState::Idle => Self::Idle,
            SequencerState::Rotate => Self::Rotate,
            SequencerState::Drive => Self::Drive,
            SequencerState::Arrived => Self::Arrived,
            SequencerState::Done => Self::Done,
        }
    }
}

/// How the robot stands relative to the current leg.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Tracking {
    /// Azimuth from the estimated position to the target, degrees.
    pub azimuth_deg: f64,
    /// Estimated heading − azimuth, degrees in `[-180, 180)`.
    pub heading_error_deg: f64,
    /// Signed cross-track error to the leg's line, metres (positive right of the line).
    pub xte_m: f64,
    /// Distance from the estimated position to the target, metres.
    pub distance_to_target_m: f64,
}

/// Everything one step produces.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct AutopilotOutput {
    /// The step's time, seconds.
    pub time_s: f64,
    /// The wheel command (always finite).
    pub wheels: WheelCommand,
    /// The autopilot's state.
    pub state: AutopilotState,
    /// Why the robot is stopped, when it is for a fault.
    pub fault: Option<Fault>,
    /// Index of the current leg.
    pub leg_index: usize,
    /// The current leg's line number, or `None` on a transit.
    pub line: Option<u32>,
    /// The filter's estimate, once it has one.
    pub estimate: Option<Estimate>,
    /// Where the robot stands relative to the leg, once there is an estimate.
    pub tracking: Option<Tracking>,
    /// What the filter did with the GPS fix of this step.
    pub gps: UpdateOutcome,
    /// What the filter did with the compass reading of this step.
    pub compass: UpdateOutcome,
    /// The compass reading after calibration, when one arrived and was valid.
    pub calibrated_heading_deg: Option<f64>,
    /// A phase change guidance reported this step.
    pub event: Option<GuideEvent>,
    /// A sample value that was refused this step, and why (recorded, not read back).
    #[serde(skip_deserializing)]
    pub rejected_input: Option<InvalidValue>,
}

/// A leg in the autopilot's local frame.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
struct LocalLeg {
    start: En,
    end: En,
    line: Option<u32>,
}

/// The autopilot: configuration, mission and all state between steps.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Autopilot {
    config: AutopilotConfig,
    drive: DiffDrive,
    frame: EnuFrame,
    mission: Mission,
    legs: Vec<LocalLeg>,
    sequencer: Sequencer,
    guidance: Guidance,
    filter: KalmanFilter,
    bias: CompassBias,
    speed_mps: Option<f64>,
    last_time_s: Option<f64>,
    last_gps_s: Option<f64>,
    last_compass_s: Option<f64>,
    last_command: WheelCommand,
    /// How far the compass's output is behind the estimated heading, degrees (clockwise
    /// positive): the estimated heading's motion passed through the compass's first-order lag
    /// (see [`Autopilot::advance_compass_lag`]).
    #[serde(default)]
    compass_behind_deg: f64,
    /// The wheel commands sent, oldest first, with the time each was sent: the newest that is
    /// already in force at the last step's time and every later one (see
    /// [`AutopilotConfig::command_latency_s`]).
    #[serde(default)]
    sent: VecDeque<(f64, WheelCommand)>,
}

impl Autopilot {
    /// An autopilot for `mission`, its local frame centred on the mission's start.
    pub fn new(config: AutopilotConfig, mission: Mission) -> Result<Self, AutopilotError> {
        let config = config.validate()?;
        let frame = EnuFrame::new(mission.start())?;
        let mut ap = Self {
            config,
            drive: effective_drive(&config)?,
            frame,
            legs: Vec::new(),
            sequencer: Sequencer::new(0),
            mission: mission.clone(),
            guidance: config.guidance,
            filter: KalmanFilter::new(config.filter)?,
            bias: CompassBias::new(config.compass_bias)?,
            speed_mps: None,
            last_time_s: None,
            last_gps_s: None,
            last_compass_s: None,
            last_command: WheelCommand::STOP,
            compass_behind_deg: 0.0,
            sent: VecDeque::with_capacity(4),
        };
        ap.set_mission(mission);
        Ok(ap)
    }

    /// An autopilot with no leg yet, its local frame centred on `origin` (the mission runner's
    /// home); it estimates and waits until a leg is set.
    pub fn at(config: AutopilotConfig, origin: LatLon) -> Result<Self, AutopilotError> {
        let config = config.validate()?;
        let frame = EnuFrame::new(origin.validate()?)?;
        Ok(Self {
            config,
            drive: effective_drive(&config)?,
            frame,
            legs: Vec::new(),
            sequencer: Sequencer::new(0),
            mission: Mission::empty(),
            guidance: config.guidance,
            filter: KalmanFilter::new(config.filter)?,
            bias: CompassBias::new(config.compass_bias)?,
            speed_mps: None,
            last_time_s: None,
            last_gps_s: None,
            last_compass_s: None,
            last_command: WheelCommand::STOP,
            compass_behind_deg: 0.0,
            sent: VecDeque::with_capacity(4),
        })
    }

    /// Replaces the mission and starts it from its first leg; the local frame and the filter
    /// are kept (the frame stays accurate to centimetres within tens of kilometres).
    pub fn set_mission(&mut self, mission: Mission) {
        self.legs = mission
            .legs()
            .iter()
            .map(|l| LocalLeg {
                start: self.frame.to_local(l.from),
                end: self.frame.to_local(l.to),
                line: l.line,
            })
            .collect();
        self.sequencer = Sequencer::new(self.legs.len());
        self.mission = mission;
        self.guidance.reset_leg();
    }

    /// Jumps to leg `index` (MISSION_SET_CURRENT); it starts with an in-place turn.
    pub fn set_leg(&mut self, index: usize) -> Result<(), AutopilotError> {
        self.sequencer.set_leg(index)?;
        self.guidance.reset_leg();
        Ok(())
    }

    /// Overrides the cruise speed (DO_CHANGE_SPEED); `None` returns to the law's default.
    pub fn set_speed(&mut self, speed_mps: Option<f64>) -> Result<(), AutopilotError> {
        if let Some(v) = speed_mps {
            crate::error::in_range("speed_mps", v, 0.0, self.config.max_wheel_speed_mps)?;
        }
        self.speed_mps = speed_mps;
        Ok(())
    }

    /// Replaces the configuration (a parameter change from a ground station). The mission, the
    /// leg and the speed override are kept; the filter is kept unless its parameters changed,
    /// in which case it starts again from the next samples.
    ///
    /// # Errors
    ///
    /// The configuration's first bad field; the autopilot is unchanged on error.
    pub fn set_config(&mut self, config: AutopilotConfig) -> Result<(), AutopilotError> {
        let config = config.validate()?;
        let drive = effective_drive(&config)?;
        if config.filter != self.config.filter {
            self.filter = KalmanFilter::new(config.filter)?;
        }
        if config.compass_bias != self.config.compass_bias {
            // What was learned under other settings (or with the learner off) is dropped.
            self.bias = CompassBias::new(config.compass_bias)?;
        }
        self.drive = drive;
        self.guidance = config.guidance;
        self.guidance.reset_leg();
        self.config = config;
        Ok(())
    }

    /// Tells the autopilot which wheel command actually went to the motors when it was not its
    /// own (manual driving), so the filter dead-reckons on what was applied. Only the mission
    /// runner does this, inside its step.
    pub(crate) fn note_applied(&mut self, wheels: WheelCommand) {
        self.last_command = wheels;
    }

    /// The cruise-speed override in force (`None`: the law's own).
    pub(crate) fn speed_override(&self) -> Option<f64> {
        self.speed_mps
    }

    /// The configuration.
    pub fn config(&self) -> &AutopilotConfig {
        &self.config
    }

    /// The mission.
    pub fn mission(&self) -> &Mission {
        &self.mission
    }

    /// The local east–north frame the autopilot works in.
    pub fn frame(&self) -> &EnuFrame {
        &self.frame
    }

    /// The online compass-bias learner.
    pub fn compass_bias(&self) -> &CompassBias {
        &self.bias
    }

    /// The filter.
    pub fn filter(&self) -> &KalmanFilter {
        &self.filter
    }

    /// The sequencer's state.
    pub fn sequencer_state(&self) -> SequencerState {
        self.sequencer.state()
    }

    /// The current leg's start and end in the local frame, and its line number.
    pub fn current_leg_local(&self) -> Option<(En, En, Option<u32>)> {
        self.legs
            .get(self.sequencer.leg())
            .map(|l| (l.start, l.end, l.line))
    }

    /// The estimated position as latitude and longitude.
    pub fn estimate_lat_lon(&self) -> Option<LatLon> {
        self.filter
            .estimate()
            .map(|e| self.frame.to_geodetic(e.position))
    }

    /// One step at `input.time_s`. See the module documentation for the safe behaviour.
    pub fn step(&mut self, input: &AutopilotInput) -> AutopilotOutput {
        self.step_with(input, true)
    }

    /// The step with or without guidance: without, the filter, the calibration and the fault
    /// checks run as in [`Autopilot::step`] but the leg is neither sequenced nor steered (the
    /// robot is held, driven by hand, or paused), and the command is the stop. The mission
    /// runner drives the robot's modes through this.
    pub(crate) fn step_with(&mut self, input: &AutopilotInput, guide: bool) -> AutopilotOutput {
        let mut out = AutopilotOutput {
            time_s: input.time_s,
            wheels: WheelCommand::STOP,
            state: self.sequencer.state().into(),
            fault: None,
            leg_index: self.sequencer.leg(),
            line: self.legs.get(self.sequencer.leg()).and_then(|l| l.line),
            estimate: None,
            tracking: None,
            gps: UpdateOutcome::Skipped,
            compass: UpdateOutcome::Skipped,
            calibrated_heading_deg: None,
            event: None,
            rejected_input: None,
        };

        // Time: finite and monotonic, else the step is ignored.
        let t = input.time_s;
        let dt = match self.last_time_s {
            _ if !t.is_finite() => None,
            Some(last) if t < last => None,
            Some(last) => Some(t - last),
            None => Some(0.0),
        };
        let Some(dt) = dt else {
            out.fault = Some(Fault::BadTime);
            out.state = AutopilotState::Fault;
            out.estimate = self.filter.estimate();
            self.last_command = WheelCommand::STOP;
            return out;
        };
        self.last_time_s = Some(t);

        let before = self.filter.estimate().map(|e| e.heading_deg);
        let mut diverged = self.predict(t - dt, dt).is_err();
        let after = self.filter.estimate().map(|e| e.heading_deg);
        self.advance_compass_lag(dt, before, after);

        let mut rtk_centre = None;
        if let Some(fix) = input.gps {
            match self.gps_position(&fix) {
                Ok(Some(p)) => {
                    self.last_gps_s = Some(t);
                    if fix.quality == crate::sensors::FixQuality::RtkFixed {
                        rtk_centre = Some(p);
                    }
                    match self.filter.update_gps(p, fix.quality, fix.sigma_m) {
                        Ok(o) => out.gps = o,
                        Err(EstimateError::Invalid(e)) => out.rejected_input = Some(e),
                        Err(_) => diverged = true,
                    }
                }
                Ok(None) => {}
                Err(e) => out.rejected_input = Some(e),
            }
        }
        let mut calibrated_for_bias = None;
        if let Some(c) = input.compass.filter(|c| c.valid) {
            match finite("compass_heading_deg", c.heading_deg) {
                Ok(h) => {
                    let calibrated = self.config.calibration.correct(h);
                    let lag_deg = self.compass_behind_deg;
                    // The learner compares the heading with the course: it sees the heading
                    // with the lag taken out, or every swerve would teach it the lag as a
                    // heading-dependent deviation. A warned heading may be bent by a nearby
                    // magnet: not a bias to learn.
                    calibrated_for_bias = (!c.warning).then_some(calibrated + lag_deg);
                    let corrected = calibrated - self.bias.residual_deg(calibrated) + lag_deg;
                    out.calibrated_heading_deg = Some(corrected);
                    self.last_compass_s = Some(t);
                    match self.filter.update_compass_reading(corrected, c.warning) {
                        Ok(o) => out.compass = o,
                        Err(EstimateError::Invalid(e)) => out.rejected_input = Some(e),
                        Err(_) => diverged = true,
                    }
                }
                Err(e) => out.rejected_input = Some(e),
            }
        }

        let estimate = self.filter.estimate();
        out.estimate = estimate;
        match (rtk_centre, calibrated_for_bias, estimate) {
            (Some(position), Some(heading_deg), Some(e)) => {
                self.bias.observe(&BiasObservation {
                    position,
                    heading_deg,
                    speed_mps: e.speed_mps,
                    yaw_rate_dps: e.yaw_rate_dps,
                });
            }
            _ => self.bias.interrupt(),
        }
        let stale = |last: Option<f64>, limit: f64| last.is_none_or(|s| t - s > limit);
        let fault = if diverged {
            Some(Fault::Diverged)
        } else if estimate.is_none() {
            Some(Fault::NoEstimate)
        } else if stale(self.last_gps_s, self.config.gps_timeout_s) {
            Some(Fault::GpsLost)
        } else if stale(self.last_compass_s, self.config.compass_timeout_s) {
            Some(Fault::CompassLost)
        } else {
            None
        };

        let (Some(est), None) = (estimate, fault) else {
            out.fault = fault;
            out.state = AutopilotState::Fault;
            self.last_command = WheelCommand::STOP;
            return out;
        };

        if !guide {
            self.last_command = WheelCommand::STOP;
            return out;
        }
        // Sequencing: a fresh estimate starts the mission; an arrival last step moves on.
        self.sequencer.start();
        if self.sequencer.advance() {
            self.guidance.reset_leg();
        }
        let mut wheels = WheelSpeeds::STOP;
        if let Some(leg) = self.legs.get(self.sequencer.leg()).copied() {
            let ahead = self.estimate_when_applied(t, est);
            let pose = Pose {
                position: ahead.position,
                heading_deg: ahead.heading_deg,
            };
            let phase = match self.sequencer.state() {
                SequencerState::Rotate => Some(LegPhase::Rotate),
                SequencerState::Drive => Some(LegPhase::Drive),
                _ => None,
            };
            let speed = self
                .speed_mps
                .unwrap_or_else(|| self.guidance.cruise_speed_mps());
            let g_in = GuideInput {
                pose,
                leg_start: leg.start,
                leg_end: leg.end,
                phase: phase.unwrap_or(LegPhase::Drive),
                speed_mps: speed,
                estimated_speed_mps: ahead.speed_mps,
                drive: self.drive,
                dt_s: dt,
                max_wheel_speed_mps: self.config.max_wheel_speed_mps,
            };
            let g = self.guidance.step(&g_in);
            out.tracking = Some(Tracking {
                azimuth_deg: g.azimuth_deg,
                heading_error_deg: g.heading_error_deg,
                xte_m: signed_xte_m(est.position, leg.start, leg.end).unwrap_or(0.0),
                distance_to_target_m: g.distance_to_target_m,
            });
            if phase.is_some() {
                out.event = g.event;
                match g.event {
                    Some(GuideEvent::Facing) => self.sequencer.facing(),
                    Some(GuideEvent::Reorient) => self.sequencer.reorient(),
                    Some(GuideEvent::Arrived) => self.sequencer.arrived(),
                    None => wheels = g.wheels,
                }
            }
            out.line = leg.line;
        }
        out.leg_index = self.sequencer.leg();
        out.state = self.sequencer.state().into();
        out.wheels = WheelCommand::from_speeds(wheels, self.config.max_wheel_speed_mps);
        self.last_command = out.wheels;
        out
    }

    /// Predicts the filter from `from_s` over `dt_s`, with the wheel command in force at each
    /// moment: the last one sent (at `from_s`) takes over `command_latency_s` after it left.
    fn predict(&mut self, from_s: f64, dt_s: f64) -> Result<(), EstimateError> {
        let latency = self.config.command_latency();
        self.sent.push_back((from_s, self.last_command));
        // Keep the newest command already in force at `from_s` and every later one.
        while self
            .sent
            .get(1)
            .is_some_and(|&(ts, _)| ts + latency <= from_s)
        {
            self.sent.pop_front();
        }
        let limits = (latency, self.config.wheel_accel_limit_mps2());
        predict_through(
            &mut self.filter,
            &self.sent,
            self.drive,
            limits,
            from_s,
            dt_s,
        )
    }

    /// The estimate as it will be when a command sent now reaches the motors
    /// ([`AutopilotConfig::command_latency_s`] from now, the commands already on their way
    /// driving it there): what the law steers on, so that it answers where the robot will be
    /// when its answer arrives (a Smith predictor of the latency). Without latency, the estimate.
    fn estimate_when_applied(&self, now_s: f64, est: Estimate) -> Estimate {
        let latency = self.config.command_latency();
        if latency == 0.0 {
            return est;
        }
        let mut ahead = self.filter.clone();
        let limits = (latency, self.config.wheel_accel_limit_mps2());
        match predict_through(&mut ahead, &self.sent, self.drive, limits, now_s, latency) {
            Ok(()) => ahead.estimate().unwrap_or(est),
            Err(_) => est,
        }
    }

    /// Moves [`Autopilot::compass_behind_deg`] on by one prediction, the estimated heading
    /// having gone from `before` to `after` (degrees) in `dt_s`.
    ///
    /// The compass shows its heading through a first-order filter of time constant τ
    /// ([`AutopilotConfig::compass_lag_s`]): the gap `d` between the heading and the reading
    /// obeys `ḋ = ω − d/τ`. With the estimated heading turning at a steady `ω = Δψ/T` through the
    /// step, `d(T) = τω + (d(0) − τω)·e^(−T/τ)` exactly. In a steady turn that is the `τω` of
    /// the plain lag correction; where the turn starts or stops (a pivot's end, with the motors'
    /// own lag) it is what the compass really still owes, where `τω` of the moment would be 2°
    /// off after a 20°/s pivot.
    fn advance_compass_lag(&mut self, dt_s: f64, before: Option<f64>, after: Option<f64>) {
        let tau = self.config.compass_lag_s;
        self.compass_behind_deg = match (before, after) {
            (Some(b), Some(a)) if tau > 0.0 && dt_s > 0.0 => {
                let w = crate::angle::diff_deg(a, b) / dt_s;
                let decay = (-dt_s / tau).exp_p();
                tau * w + (self.compass_behind_deg - tau * w) * decay
            }
            (Some(_), Some(_)) if dt_s == 0.0 => self.compass_behind_deg,
            _ => 0.0,
        };
    }

    /// The GPS fix in the local frame, `None` when it is no measurement (quality 0, dead
    /// reckoning, manual), or the reason it is unusable.
    fn gps_position(&self, fix: &GpsFix) -> Result<Option<En>, InvalidValue> {
        if !fix.quality.is_measurement() {
            return Ok(None);
        }
        crate::error::in_range("gps_lat_deg", fix.position.lat_deg, -90.0, 90.0)?;
        crate::error::in_range("gps_lon_deg", fix.position.lon_deg, -180.0, 180.0)?;
        if let Some(s) = fix.sigma_m {
            crate::error::in_range("gps_sigma_m", s, 0.0, 1.0e4)?;
        }
        let antenna = self.frame.to_local(fix.position);
        let (fwd, right) = (
            self.config.gps_lever_forward_m,
            self.config.gps_lever_right_m,
        );
        if fwd == 0.0 && right == 0.0 {
            return Ok(Some(antenna));
        }
        // Without a heading yet the lever cannot be taken off; the position stays uncertain by
        // its length anyway until the compass seeds the heading.
        let Some(est) = self.filter.estimate() else {
            return Ok(Some(antenna));
        };
        let (s, c) = est.heading_deg.to_radians().sin_cos_p();
        // Forward is (sin ψ, cos ψ) in (east, north); right is (cos ψ, −sin ψ).
        Ok(Some(En::new(
            antenna.east_m - fwd * s - right * c,
            antenna.north_m - fwd * c + right * s,
        )))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::geo::distance_m;
    use crate::kinematics::integrate_arc;
    use crate::mission::FieldPattern;
    use crate::sensors::FixQuality;

    fn home() -> LatLon {
        LatLon::new(36.94, 30.84).unwrap()
    }

    /// An ideal plant: the wheels do exactly what they are told; perfect sensors.
    struct Ideal {
        pose: Pose,
        frame: EnuFrame,
    }

    impl Ideal {
        fn input(&self, t: f64) -> AutopilotInput {
            AutopilotInput {
                time_s: t,
                gps: Some(GpsFix {
                    position: self.frame.to_geodetic(self.pose.position),
                    quality: FixQuality::RtkFixed,
                    hdop: Some(0.7),
                    sigma_m: None,
                }),
                compass: Some(CompassReading::new(self.pose.heading_deg)),
            }
        }
    }

    fn setup(lines: u32) -> (Autopilot, Ideal) {
        let pattern = FieldPattern {
            lines,
            length_m: 10.0,
            ..FieldPattern::paper(home())
        };
        let config = AutopilotConfig {
            calibration: Calibration::None,
            ..Default::default()
        };
        let ap = Autopilot::new(config, pattern.mission().unwrap()).unwrap();
        let plant = Ideal {
            pose: Pose {
                position: En::default(),
                heading_deg: 300.0,
            },
            frame: *ap.frame(),
        };
        (ap, plant)
    }

    #[test]
    fn drives_a_three_line_pattern_leg_by_leg_to_the_last_target() {
        let (mut ap, mut plant) = setup(3);
        let drive = DiffDrive::new(ap.config().track_width_m).unwrap();
        let mut legs_seen = vec![];
        let mut states = vec![];
        let mut t = 0.0;
        let mut out = ap.step(&plant.input(t));
        for k in 1..5000 {
            assert!(out.wheels.left_mps.is_finite() && out.wheels.right_mps.is_finite());
            if legs_seen.last() != Some(&out.leg_index) {
                legs_seen.push(out.leg_index);
            }
            if states.last() != Some(&out.state) {
                states.push(out.state);
            }
            if out.state == AutopilotState::Done {
                break;
            }
            plant.pose = integrate_arc(plant.pose, drive.forward(out.wheels.speeds()), 0.1);
            t = k as f64 * 0.1;
            out = ap.step(&plant.input(t));
        }
        assert_eq!(
            out.state,
            AutopilotState::Done,
            "stuck in {:?} at {t} s",
            states.last()
        );
        assert_eq!(legs_seen, [0, 1, 2, 3, 4]);
        use AutopilotState::*;
        // Starts turning in place (it faces 300°, the line runs north), then the cycle per leg.
        let mut want = vec![Rotate, Drive, Arrived];
        for _ in 0..4 {
            want.extend([Rotate, Drive, Arrived]);
        }
        want.push(Done);
        assert_eq!(states, want);
        let (_, last_target, _) = ap.current_leg_local().unwrap();
        let d = distance_m(plant.pose.position, last_target);
        assert!(d <= 0.2, "stopped {d} m from the last target");
        assert_eq!(out.wheels, WheelCommand::STOP);
        // Three 10 m lines and two 0.7 m hops at 1.08 m/s (29 s), plus 420° of in-place turns
        // at up to 15°/s, slowing near the end of each (about 35 s).
        assert!((55.0..80.0).contains(&t), "{t}");
    }

    #[test]
    fn losing_the_gps_stops_the_robot_and_it_resumes_when_the_fix_returns() {
        let (mut ap, mut plant) = setup(1);
        let drive = DiffDrive::new(ap.config().track_width_m).unwrap();
        let mut out = ap.step(&plant.input(0.0));
        let mut faults = vec![];
        for k in 1..400 {
            let t = k as f64 * 0.1;
            plant.pose = integrate_arc(plant.pose, drive.forward(out.wheels.speeds()), 0.1);
            let mut input = plant.input(t);
            if (10.0..13.0).contains(&t) {
                input.gps = None; // 3 s without a fix
            }
            out = ap.step(&input);
            if let Some(f) = out.fault {
                assert_eq!(out.wheels, WheelCommand::STOP);
                faults.push((k, f));
            }
            if out.state == AutopilotState::Done {
                break;
            }
        }
        // Dead reckoning for 1 s, then stopped until the fix is back.
        let first = faults.first().copied().unwrap();
        assert_eq!(first.1, Fault::GpsLost);
        assert!((110..=112).contains(&first.0), "{faults:?}");
        assert!(
            faults.iter().all(|f| f.1 == Fault::GpsLost && f.0 < 131),
            "{faults:?}"
        );
        assert_eq!(out.state, AutopilotState::Done);
    }

    #[test]
    fn bad_samples_and_times_never_give_a_nan_command() {
        let (mut ap, plant) = setup(1);
        // Nothing yet: waiting, stopped.
        let out = ap.step(&AutopilotInput {
            time_s: 0.0,
            gps: None,
            compass: None,
        });
        assert_eq!(out.fault, Some(Fault::NoEstimate));
        assert_eq!(out.state, AutopilotState::Fault);
        let mut input = plant.input(0.1);
        input.gps = input.gps.map(|mut g| {
            g.position.lat_deg = f64::NAN;
            g
        });
        let out = ap.step(&input);
        assert!(matches!(
            out.rejected_input,
            Some(InvalidValue::NotFinite {
                what: "gps_lat_deg",
                ..
            })
        ));
        assert_eq!(out.wheels, WheelCommand::STOP);
        let mut input = plant.input(0.2);
        input.compass = Some(CompassReading::new(f64::INFINITY));
        let out = ap.step(&input);
        assert!(matches!(
            out.rejected_input,
            Some(InvalidValue::NotFinite {
                what: "compass_heading_deg",
                ..
            })
        ));
        // Good samples: it starts.
        let out = ap.step(&plant.input(0.3));
        assert_eq!(out.fault, None);
        assert!(out.wheels.left_mps != 0.0);
        // Time going backwards or NaN: ignored, stopped, named.
        for bad in [0.2, f64::NAN] {
            let out = ap.step(&plant.input(bad));
            assert_eq!(out.fault, Some(Fault::BadTime));
            assert_eq!(out.wheels, WheelCommand::STOP);
        }
        assert_eq!(ap.step(&plant.input(0.4)).fault, None);
    }

    #[test]
    fn wheel_commands_saturate_together_and_map_to_roboteq_units() {
        let c = WheelCommand::from_speeds(WheelSpeeds::new(3.0, 1.5), 1.5);
        assert_eq!((c.left_mps, c.right_mps), (1.5, 0.75));
        assert_eq!(c.roboteq(), (1000, 500));
        let c = WheelCommand::from_speeds(WheelSpeeds::new(-0.75, f64::NAN), 1.5);
        assert_eq!(c, WheelCommand::STOP);
        assert_eq!(
            WheelCommand::from_speeds(WheelSpeeds::new(-0.75, 0.3), 1.5).roboteq(),
            (-500, 200)
        );
    }

    #[test]
    fn bad_configuration_is_named() {
        let m = FieldPattern::paper(home()).mission().unwrap();
        let bad = AutopilotConfig {
            track_width_m: -1.0,
            ..Default::default()
        };
        let e = Autopilot::new(bad, m.clone()).unwrap_err();
        assert!(e.to_string().contains("track_width_m"), "{e}");
        let bad = AutopilotConfig {
            gps_timeout_s: f64::NAN,
            ..Default::default()
        };
        assert!(
            Autopilot::new(bad, m)
                .unwrap_err()
                .to_string()
                .contains("gps_timeout_s")
        );
    }

    /// A first-order filter of time constant `tau` run on `heading(t)` in 1 ms steps: how far
    /// the filter's output is behind the heading at `t_end`.
    fn first_order_gap(heading: impl Fn(f64) -> f64, tau: f64, t_end: f64) -> f64 {
        let mut out = heading(0.0);
        let dt = 1e-3;
        let mut t = 0.0;
        while t < t_end - 1e-9 {
            t += dt;
            out += (heading(t) - out) * (1.0 - (-dt / tau).exp_p());
        }
        heading(t_end) - out
    }

    #[test]
    fn the_compass_lag_is_what_the_compass_still_owes_when_a_turn_stops() {
        // A pivot at 20°/s for 3 s whose yaw rate then decays with the motors' 0.3 s lag: the
        // HMR3000's 0.29 s filter is still 2° behind 0.3 s after the stop, where the plain
        // `lag × yaw rate` owes it 0.8° and misses more than 1°.
        let cfg = AutopilotConfig::for_guidance(crate::guide::GuidanceKind::Tramline);
        let mut ap = Autopilot::at(cfg, home()).unwrap();
        let tau = cfg.compass_lag_s;
        let rate = |t: f64| {
            if t < 3.0 {
                20.0
            } else {
                20.0 * (-(t - 3.0) / 0.3).exp_p()
            }
        };
        let heading = |t: f64| {
            if t < 3.0 {
                20.0 * t
            } else {
                60.0 + 20.0 * 0.3 * (1.0 - (-(t - 3.0) / 0.3).exp_p())
            }
        };
        let dt = 0.1;
        let mut worst_plain: f64 = 0.0;
        for k in 0..60 {
            let (t0, t1) = (k as f64 * dt, (k + 1) as f64 * dt);
            ap.advance_compass_lag(dt, Some(heading(t0)), Some(heading(t1)));
            if t1 < 0.5 {
                continue; // the compass starts settled: the first steps differ by its start
            }
            let owed = first_order_gap(heading, tau, t1);
            assert!(
                (ap.compass_behind_deg - owed).abs() < 0.15,
                "at {t1:.1} s: {} against {owed}",
                ap.compass_behind_deg
            );
            worst_plain = worst_plain.max((tau * rate(t1) - owed).abs());
        }
        assert!(worst_plain > 1.0, "{worst_plain}");
        // Without an estimate there is nothing to follow.
        ap.advance_compass_lag(dt, None, Some(1.0));
        assert_eq!(ap.compass_behind_deg, 0.0);
    }

    #[test]
    fn the_filter_sees_a_command_only_after_the_latency_and_at_the_wheels_rate_limit() {
        let drive = DiffDrive::new(1.4 * 1.2).unwrap();
        let params = FilterParams::default();
        let tau = params.motor_time_constant_s;
        let go = WheelCommand::from_speeds(
            WheelSpeeds {
                left_mps: 1.5,
                right_mps: 1.5,
            },
            1.508,
        );
        let sent = VecDeque::from([(0.0, WheelCommand::STOP), (1.0, go)]);
        // No limit: at rest until 1.05 s, then the lag: 1.5 (1 − e^(−0.05/τ)) at 1.1 s.
        let mut kf = KalmanFilter::new(params).unwrap();
        predict_through(&mut kf, &sent, drive, (0.05, 0.0), 1.0, 0.05).unwrap();
        assert_eq!(kf.state()[3], 0.0);
        predict_through(&mut kf, &sent, drive, (0.05, 0.0), 1.05, 0.05).unwrap();
        let want = 1.5 * (1.0 - (-0.05 / tau).exp_p());
        assert!((kf.state()[3] - want).abs() < 1e-12, "{}", kf.state()[3]);
        // At 2 m/s² the wheels gain 0.2 m/s in the first 0.1 s (the lag alone would give
        // 0.43), then follow the lag within 0.6 m/s of the command: 1.5 − 0.6 e^(−0.25/τ) at
        // 0.55 s, the knee reached at 0.45 s.
        let mut kf = KalmanFilter::new(params).unwrap();
        predict_through(&mut kf, &sent, drive, (0.0, 2.0), 1.0, 0.1).unwrap();
        assert!((kf.state()[3] - 0.2).abs() < 1e-12, "{}", kf.state()[3]);
        let mut t = 1.1;
        for _ in 0..5 {
            predict_through(&mut kf, &sent, drive, (0.0, 2.0), t, 0.1).unwrap();
            t += 0.1;
        }
        // Stepped at 0.1 s the knee falls inside a step: the shaped command puts the step's
        // end exactly where the limited response is.
        let want = 1.5 - 0.6 * (-(0.6 - 0.45) / tau).exp_p();
        assert!(
            (kf.state()[3] - want).abs() < 1e-9,
            "{} against {want}",
            kf.state()[3]
        );
        // Turning while braking: each wheel on its own limit, the yaw rate from the two.
        let turn = WheelCommand::from_speeds(
            WheelSpeeds {
                left_mps: 1.5,
                right_mps: 0.3,
            },
            1.508,
        );
        let sent = VecDeque::from([(0.0, turn)]);
        let mut kf = KalmanFilter::new(params).unwrap();
        for k in 0..30 {
            predict_through(&mut kf, &sent, drive, (0.0, 2.0), k as f64 * 0.1, 0.1).unwrap();
        }
        let settled = drive.forward(turn.speeds());
        assert!((kf.state()[3] - settled.v_mps).abs() < 1e-3);
        assert!((kf.state()[4].to_degrees() - settled.yaw_rate_dps).abs() < 0.1);
    }

    #[test]
    fn at_2_mps_the_gps_fixes_pass_the_gate_at_every_drive_off() {
        // The paper's 18 lines at 2 m/s (seed 1, south–north): every line starts from a pivot
        // with a drive-off at full command. Predicted with the command at once and the lag
        // alone, the estimate ran up to 0.2 m ahead of the robot within half a second: the
        // fixes failed the gate for a second at a time and the line's largest error followed
        // (measured: 182 fixes rejected and 8.3 cm at most without the models, none and 7.4 cm
        // with them).
        use crate::compare::{Layout, table1_calibration, trial_config};
        use crate::guide::GuidanceKind;
        let run = |plain: bool| {
            let mut cfg = trial_config(
                GuidanceKind::Tramline,
                Layout::SouthNorth,
                FieldPattern::paper(home()),
                1,
                table1_calibration().unwrap(),
            );
            cfg.autopilot.guidance = cfg.autopilot.guidance.with_cruise_speed(2.0);
            if plain {
                cfg.autopilot.command_latency_s = Some(0.0);
                cfg.autopilot.max_wheel_accel_mps2 = Some(0.0);
            }
            let mut rejected = 0;
            let r = crate::trial::run_trial(&cfg, |rec| {
                if matches!(rec.output.gps, UpdateOutcome::Rejected { .. }) {
                    rejected += 1;
                }
            })
            .unwrap();
            assert!(r.completed);
            (
                rejected,
                r.lines
                    .iter()
                    .map(|l| l.stats.max_xte_cm)
                    .fold(0.0, f64::max),
            )
        };
        let (modelled, max_cm) = run(false);
        let (plain, plain_max_cm) = run(true);
        assert!(
            modelled * 5 < plain,
            "{modelled} fixes rejected, {plain} without the models"
        );
        assert!(
            max_cm < plain_max_cm,
            "{max_cm} cm against {plain_max_cm} cm"
        );
    }

    #[test]
    fn state_round_trips_through_serde_and_replays_identically() {
        let (mut ap, plant) = setup(1);
        for k in 0..20 {
            ap.step(&plant.input(k as f64 * 0.1));
        }
        let saved = serde_json::to_string(&ap).unwrap();
        let mut restored: Autopilot = serde_json::from_str(&saved).unwrap();
        assert_eq!(restored, ap);
        let a = ap.step(&plant.input(2.0));
        let b = restored.step(&plant.input(2.0));
        assert_eq!(a, b);
        // A line law's autopilot carries the commands on their way and the compass's lag.
        let cfg = AutopilotConfig {
            calibration: Calibration::None,
            ..AutopilotConfig::for_guidance(crate::guide::GuidanceKind::Tramline)
        };
        let mut ap = Autopilot::new(cfg, ap.mission().clone()).unwrap();
        let drive = DiffDrive::new(1.4).unwrap();
        let mut plant = plant;
        for k in 0..200 {
            let out = ap.step(&plant.input(k as f64 * 0.1));
            plant.pose = integrate_arc(plant.pose, drive.forward(out.wheels.speeds()), 0.1);
        }
        assert!(!ap.sent.is_empty() && ap.compass_behind_deg != 0.0);
        let saved = serde_json::to_string(&ap).unwrap();
        let mut restored: Autopilot = serde_json::from_str(&saved).unwrap();
        assert_eq!(restored, ap);
        assert_eq!(
            ap.step(&plant.input(20.0)),
            restored.step(&plant.input(20.0))
        );
    }
}
