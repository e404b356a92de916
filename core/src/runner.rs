//! The mission runner: what AUTO means, around the autopilot step. It is the one step every
//! face calls — `tramline run`'s 10 Hz loop, `tramline sim`'s trial, the controller FMU and the
//! what-if of `tramline replay` — and its output's wheel command is what goes to the motors;
//! nothing is called after it.
//!
//! The runner owns the [`Autopilot`] (the filter, the calibration, the guidance law), the
//! stored mission items, home, and everything the execution of the items needs between
//! steps. Each step takes the samples, the time and a [`Directive`] — what the vehicle's mode
//! asks for — and returns the wheel command, the autopilot's diagnostics, the current item and
//! what happened ([`RunnerEvent`]).
//!
//! # The mission (`Directive::Mission`, Rover's AUTO)
//!
//! Item 0 is home and is not executed. Each navigation item becomes a leg of the autopilot:
//! the first from where the robot is, each next one from the previous target, so the robot
//! drives the straight line between consecutive waypoints, as in the paper. Executed:
//!
//! | command | what |
//! |---|---|
//! | `NAV_WAYPOINT` (16) | drive to the point; param1 = hold there, seconds |
//! | `NAV_LOITER_UNLIM` (17) | drive to the point and hold there; the mission goes no further |
//! | `NAV_LOITER_TIME` (19) | drive to the point and hold there param1 seconds |
//! | `NAV_RETURN_TO_LAUNCH` (20) | drive to home |
//! | `NAV_DELAY` (93) | stop and wait param1 seconds (a time of day, param1 −1, is skipped: the runner has no UTC clock) |
//! | `CONDITION_DELAY` (112) | the DO and CONDITION items after it wait param1 seconds; the robot drives on |
//! | `CONDITION_DISTANCE` (114) | the items after it wait until the robot is within param1 metres of the waypoint it drives to |
//! | `DO_JUMP` (177) | go on at item param1, param2 times (−1: for ever); counted per jump item, from 0 again when the mission restarts |
//! | `DO_CHANGE_SPEED` (178) | param2 = cruise speed, m/s (−2 or 0: back to the configured speed); above the robot's top speed it is capped, and said so |
//! | `DO_SET_HOME` (179) | param1 = 1: here; else the item's position |
//!
//! As in ArduPilot's `AP_Mission`, the DO and CONDITION items between two navigation items
//! run while the robot drives to the second: those before the first CONDITION at once, the
//! rest when its condition holds; those still waiting when the navigation item is done are
//! dropped. A navigation item at latitude 0, longitude 0 means where the robot is
//! (ArduPilot's `Location::sanitize`), and said so. A leg longer than
//! [`RunnerConfig::max_leg_m`] is refused: the robot stops, and says which item and why.
//! Anything else is skipped, and said so. Waiting times run on the step's clock.
//!
//! A waypoint counts as reached where the autopilot's guidance says it arrived (the paper's
//! law: within the arrival radius, `WP_RADIUS`; the line-following laws: across the finish
//! line through it). Where the robot must stop — the last waypoint, or one with a hold — it
//! slows down over the last [`RunnerConfig::approach_m`] in proportion to the distance left,
//! down to [`MIN_APPROACH_SPEED_MPS`], so the motors' lag does not carry it past the waypoint,
//! and it counts as reached at half the arrival radius, so that it comes to rest well inside
//! it. A leg that would start from the robot's own position closer to its target than
//! [`REACHED_FROM_HERE_M`] (or the arrival radius) is not driven: the waypoint is reached
//! where the robot stands (it is within the fix's own error of it, and a pivot towards a point
//! a few centimetres away would point anywhere).
//!
//! The runner waits for the first estimate before it takes the first item (the autopilot
//! stops the motors until it has one); a fault of the estimate (a lost fix or compass) stops
//! the motors and the mission goes on with the same leg when the samples are back.
//!
//! # The other directives
//!
//! * [`Directive::Stop`] (HOLD, disarmed): the motors stop; the estimate runs on. Back in
//!   [`Directive::Mission`], a completed mission starts again at item 1, else the current item
//!   resumes with a leg from where the robot is.
//! * [`Directive::Pause`]: stopped, the mission kept exactly as it was (a sensor hold): back in
//!   [`Directive::Mission`] the same leg goes on.
//! * [`Directive::Manual`]: the given wheel speeds (saturated to the robot's top speed).
//! * [`Directive::GoTo`] (GUIDED, RTL): a leg from where the robot is to the target whenever
//!   the target changes; [`RunnerEvent::Arrived`] when it is reached, then stopped.
//! * [`Directive::Leg`]: the given leg (the controller FMU's one-leg mode, the compass swing's
//!   legs); a different leg replaces it at once; [`RunnerEvent::Arrived`] at its end.
//!
//! In every case the filter dead-reckons on the command the step returned.
//!
//! # Lines
//!
//! Every leg gets a number in the order it is started ([`LegOfStep::number`]), and a leg at
//! least [`MIN_LINE_M`] long is a numbered line for the statistics (the paper's lines are 30 m,
//! the hops between them 0.7 m), unless its directive gives the line number.

use serde::{Deserialize, Serialize};
use thiserror::Error;

use crate::autopilot::{
    Autopilot, AutopilotConfig, AutopilotError, AutopilotInput, AutopilotOutput, AutopilotState,
    WheelCommand,
};
use crate::error::{InvalidValue, in_range};
use crate::geo::{En, LatLon, distance_m};
use crate::kinematics::WheelSpeeds;
use crate::mission::item::{
    CONDITION_DELAY, CONDITION_DISTANCE, DO_CHANGE_SPEED, DO_JUMP, DO_SET_HOME, Item, NAV_DELAY,
    NAV_LOITER_TIME, NAV_LOITER_UNLIM, NAV_RETURN_TO_LAUNCH, NAV_WAYPOINT,
};
use crate::mission::{Leg, MIN_LEG_LENGTH_M, Mission};
use crate::sensors::{CompassReading, GpsFix};

/// The slowest speed of the final approach, m/s.
pub const MIN_APPROACH_SPEED_MPS: f64 = 0.15;
/// The default of [`RunnerConfig::approach_m`] (`TL_APPROACH`), metres.
pub const DEFAULT_APPROACH_M: f64 = 1.5;
/// The default of [`RunnerConfig::max_leg_m`] (`TL_MAX_LEG`), metres.
pub const DEFAULT_MAX_LEG_M: f64 = 3000.0;
/// Legs at least this long are numbered lines in the statistics, metres.
pub const MIN_LINE_M: f64 = 3.0;
/// A waypoint this close to the robot, when the leg to it would start from the robot's own
/// position, is reached where the robot stands, metres.
pub const REACHED_FROM_HERE_M: f64 = 0.10;

/// Why a runner could not be built or changed.
#[derive(Debug, Clone, Copy, PartialEq, Error)]
pub enum RunnerError {
    /// The autopilot's configuration or home was refused.
    #[error(transparent)]
    Autopilot(#[from] AutopilotError),
    /// A runner setting was out of range.
    #[error(transparent)]
    Invalid(#[from] InvalidValue),
    /// `set_current` named an item the mission does not have.
    #[error("item {seq} does not exist: the mission has items 1 to {last}")]
    NoSuchItem {
        /// The item asked for.
        seq: u16,
        /// The last item (0: no mission).
        last: u16,
    },
}

/// Everything that configures the runner.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct RunnerConfig {
    /// The autopilot: filter, calibration, guidance law.
    pub autopilot: AutopilotConfig,
    /// Slow down over this distance before a waypoint where the robot stops, metres (0: never;
    /// `TL_APPROACH`).
    pub approach_m: f64,
    /// The longest leg the mission may start, metres (`TL_MAX_LEG`): a longer one is refused.
    pub max_leg_m: f64,
}

impl Default for RunnerConfig {
    fn default() -> Self {
        Self {
            autopilot: AutopilotConfig::default(),
            approach_m: DEFAULT_APPROACH_M,
            max_leg_m: DEFAULT_MAX_LEG_M,
        }
    }
}

impl RunnerConfig {
    /// The runner's configuration for `autopilot`, every runner setting at its default.
    pub fn with_autopilot(autopilot: AutopilotConfig) -> Self {
        Self {
            autopilot,
            ..Self::default()
        }
    }

    /// Checks every field; the error names the one that is wrong.
    pub fn validate(self) -> Result<Self, RunnerError> {
        self.autopilot.validate()?;
        in_range("approach_m", self.approach_m, 0.0, 1000.0)?;
        in_range("max_leg_m", self.max_leg_m, 1.0, 1.0e6)?;
        Ok(self)
    }
}

/// What the vehicle's mode asks of this step.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "snake_case")]
pub enum Directive {
    /// Stopped (HOLD, disarmed); re-entering the mission resumes it from where the robot is.
    Stop,
    /// Stopped, the mission kept as it is (a sensor hold).
    Pause,
    /// These wheel speeds (MANUAL).
    Manual {
        /// Left side, m/s.
        left_mps: f64,
        /// Right side, m/s.
        right_mps: f64,
    },
    /// Run the stored mission (AUTO).
    Mission,
    /// Drive from where the robot is to `target` and stop there (GUIDED, RTL).
    GoTo {
        /// The target.
        target: LatLon,
    },
    /// Drive this leg (the FMU's one-leg mode, the compass swing).
    Leg {
        /// Where the leg starts.
        from: LatLon,
        /// Its target.
        to: LatLon,
        /// Its line number for the statistics, if it is one.
        line: Option<u32>,
    },
}

/// One step's input.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct RunnerInput {
    /// Time of this step, seconds (monotonic).
    pub time_s: f64,
    /// A new GPS fix, if one arrived.
    pub gps: Option<GpsFix>,
    /// A new compass reading, if one arrived.
    pub compass: Option<CompassReading>,
    /// What the mode asks for.
    pub directive: Directive,
}

impl RunnerInput {
    /// The samples as the autopilot takes them.
    pub fn sensors(&self) -> AutopilotInput {
        AutopilotInput {
            time_s: self.time_s,
            gps: self.gps,
            compass: self.compass,
        }
    }
}

/// Something a ground station should hear about.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "snake_case")]
pub enum RunnerEvent {
    /// Item `seq` was reached (MISSION_ITEM_REACHED).
    Reached {
        /// The item.
        seq: u16,
    },
    /// The last item is done.
    Complete,
    /// Home moved (DO_SET_HOME).
    HomeChanged {
        /// The new home.
        home: LatLon,
    },
    /// A navigation item without a valid position was skipped.
    NoPosition {
        /// The item.
        seq: u16,
    },
    /// An item whose command the runner does not perform was skipped.
    Unsupported {
        /// The item.
        seq: u16,
        /// Its `MAV_CMD`.
        command: u16,
    },
    /// DO_CHANGE_SPEED asked for more than the robot can do: capped.
    SpeedCapped {
        /// The item.
        seq: u16,
        /// The speed asked for, m/s.
        asked_mps: f64,
        /// The speed used, m/s.
        used_mps: f64,
    },
    /// The target of a [`Directive::GoTo`] or [`Directive::Leg`] was reached.
    Arrived,
    /// A DO_JUMP was taken: item `seq` jumps to `target`, the `times`-th time of `repeat`
    /// (`repeat` −1: for ever).
    Jumped {
        /// The DO_JUMP item.
        seq: u16,
        /// Where the mission goes on.
        target: u16,
        /// How many times it has jumped now.
        times: u16,
        /// How many times it jumps (−1: for ever).
        repeat: i32,
    },
    /// A DO_JUMP whose target is not an item of the mission (0, itself or beyond the last) was
    /// skipped.
    BadJump {
        /// The DO_JUMP item.
        seq: u16,
        /// The target it named.
        target: f32,
    },
    /// A navigation item at latitude 0, longitude 0 was taken as the robot's position.
    AtCurrentPosition {
        /// The item.
        seq: u16,
    },
    /// The leg to item `seq` is longer than [`RunnerConfig::max_leg_m`]: not driven, the robot
    /// stopped.
    LegTooLong {
        /// The item.
        seq: u16,
        /// The leg's length, metres.
        length_m: f64,
        /// The longest allowed, metres.
        max_m: f64,
    },
}

/// The leg a step was driven on.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct LegOfStep {
    /// Legs are numbered 1, 2, … in the order they are started.
    pub number: u32,
    /// Start, in the autopilot's local frame.
    pub start: En,
    /// Target, in the autopilot's local frame.
    pub end: En,
    /// Its line number (statistics), if it is one.
    pub line: Option<u32>,
    /// The mission item it drives to, in [`Directive::Mission`].
    pub item: Option<u16>,
}

/// Everything one step produces.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct RunnerOutput {
    /// The step's time, seconds.
    pub time_s: f64,
    /// The wheel command for the motors (always finite).
    pub wheels: WheelCommand,
    /// The autopilot step's output: estimate, tracking, state, fault.
    pub autopilot: AutopilotOutput,
    /// The current mission item.
    pub current: u16,
    /// True once the mission's last item is done.
    pub complete: bool,
    /// The leg this step was driven on (before any change the step made for the next one).
    pub leg: Option<LegOfStep>,
    /// What happened this step, in order (empty on most steps: no allocation).
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub events: Vec<RunnerEvent>,
}

/// What the mission execution is doing.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "snake_case")]
enum Exec {
    /// Take the current item next.
    Next,
    /// Driving to the target of item `seq` (the leg was set after an earlier step, so the
    /// autopilot's output is for this leg).
    Nav {
        seq: u16,
        target: LatLon,
        hold_s: f64,
        stop_there: bool,
        /// NAV_LOITER_UNLIM: once there, hold for ever.
        #[serde(default)]
        forever: bool,
    },
    /// Waiting at a waypoint or for a delay, until this time.
    Wait { until_s: f64 },
    /// Holding at item `seq`'s point for ever (NAV_LOITER_UNLIM).
    Loiter { seq: u16 },
    /// Stopped: the leg to item `seq` was refused (re-entering the mission tries it again).
    Refused { seq: u16 },
    /// The mission is done.
    Complete,
}

/// What the DO items after a CONDITION wait for.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "snake_case")]
enum Condition {
    /// Until this time, seconds.
    Until { time_s: f64 },
    /// Until the robot is within this distance of its waypoint, metres.
    Within { distance_m: f64 },
}

/// What the autopilot's current leg is for.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "snake_case")]
enum Purpose {
    /// A mission item.
    Item { seq: u16 },
    /// A GoTo target.
    GoTo { target: LatLon },
    /// A given leg.
    Given {
        from: LatLon,
        to: LatLon,
        line: Option<u32>,
    },
}

#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
struct CurrentLeg {
    purpose: Purpose,
    info: LegOfStep,
    /// The arrival has been reported (GoTo, Leg).
    arrived: bool,
}

/// Which kind of directive the last step had (for the transitions).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
enum Was {
    Stop,
    Pause,
    Manual,
    Mission,
    GoTo,
    Leg,
}

impl From<&Directive> for Was {
    fn from(d: &Directive) -> Self {
        match d {
            Directive::Stop => Self::Stop,
            Directive::Pause => Self::Pause,
            Directive::Manual { .. } => Self::Manual,
            Directive::Mission => Self::Mission,
            Directive::GoTo { .. } => Self::GoTo,
            Directive::Leg { .. } => Self::Leg,
        }
    }
}

/// The runner: the autopilot, the mission and everything between steps. Plain data (`Clone`,
/// `PartialEq`, serde), so an FMU saves and restores it and a logged run replays bit for bit.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct MissionRunner {
    config: RunnerConfig,
    ap: Autopilot,
    items: Vec<Item>,
    home: LatLon,
    current: u16,
    exec: Exec,
    /// Where the next mission leg starts (the previous target); `None`: from the estimate.
    from: Option<LatLon>,
    started: bool,
    /// The speed DO_CHANGE_SPEED set (`None`: the configured cruise speed).
    speed: Option<f64>,
    /// The approach speed for the next step, while closing in on a stop.
    approach: Option<f64>,
    /// How many times each DO_JUMP item (by index) has jumped since the mission started.
    #[serde(default)]
    jumps: Vec<u16>,
    /// The next DO or CONDITION item to run while the navigation item executes, and what it
    /// waits for.
    #[serde(default)]
    pending: Option<(u16, Condition)>,
    leg: Option<CurrentLeg>,
    legs_started: u32,
    lines_started: u32,
    was: Was,
}

impl MissionRunner {
    /// A runner at `home` (the autopilot's local frame is centred there) with no mission,
    /// stopped.
    ///
    /// # Errors
    ///
    /// A configuration the autopilot refuses, or an invalid home.
    pub fn new(config: RunnerConfig, home: LatLon) -> Result<Self, RunnerError> {
        let config = config.validate()?;
        Ok(Self {
            config,
            ap: Autopilot::at(config.autopilot, home)?,
            items: Vec::new(),
            home,
            current: 1,
            exec: Exec::Next,
            from: None,
            started: false,
            speed: None,
            approach: None,
            jumps: Vec::new(),
            pending: None,
            leg: None,
            legs_started: 0,
            lines_started: 0,
            was: Was::Stop,
        })
    }

    /// A runner for `items` at their home (item 0), every setting of `config`.
    ///
    /// # Errors
    ///
    /// As [`MissionRunner::new`]; a mission without a home item with a valid position is
    /// refused as an invalid home.
    pub fn for_items(config: RunnerConfig, items: Vec<Item>) -> Result<Self, RunnerError> {
        let home = items.first().and_then(Item::lat_lon).map_or(
            LatLon {
                lat_deg: f64::NAN,
                lon_deg: f64::NAN,
            },
            |(a, b)| LatLon {
                lat_deg: a,
                lon_deg: b,
            },
        );
        let mut r = Self::new(config, home)?;
        r.set_items(items);
        Ok(r)
    }

    /// Replaces the stored mission; it starts again at item 1 (and at once, in
    /// [`Directive::Mission`], with a leg from where the robot is).
    pub fn set_items(&mut self, items: Vec<Item>) {
        self.items = items;
        self.reset_execution();
        self.started = false;
        if self.was == Was::Mission {
            self.resume();
        }
    }

    /// Makes `seq` the current item (MISSION_SET_CURRENT); the leg to it starts from where
    /// the robot is.
    ///
    /// # Errors
    ///
    /// An item the mission does not have (item 0 is home, never current).
    pub fn set_current(&mut self, seq: u16) -> Result<(), RunnerError> {
        let n = self.items.len();
        if seq == 0 || usize::from(seq) >= n {
            return Err(RunnerError::NoSuchItem {
                seq,
                last: u16::try_from(n.saturating_sub(1)).unwrap_or(u16::MAX),
            });
        }
        self.current = seq;
        self.exec = Exec::Next;
        self.from = None;
        self.approach = None;
        self.pending = None;
        Ok(())
    }

    /// Moves home (DO_SET_HOME from a ground station; a restored state); the autopilot's frame
    /// stays where it was.
    pub fn set_home(&mut self, home: LatLon) {
        self.home = home;
    }

    /// The cruise speed in the mission and GUIDED (DO_CHANGE_SPEED from a ground station):
    /// `None` goes back to the configured speed; a speed above the robot's top speed is
    /// capped. Returns the speed in force.
    ///
    /// # Errors
    ///
    /// A speed that is not a finite positive number.
    pub fn set_speed(&mut self, speed_mps: Option<f64>) -> Result<Option<f64>, RunnerError> {
        self.speed = match speed_mps {
            Some(v) => {
                in_range("speed_mps", v, f64::MIN_POSITIVE, f64::MAX)?;
                Some(v.min(self.config.autopilot.max_wheel_speed_mps))
            }
            None => None,
        };
        Ok(self.speed)
    }

    /// Replaces the configuration (a parameter change): the mission, the current item and the
    /// estimate are kept (the filter restarts only when its own parameters changed).
    ///
    /// # Errors
    ///
    /// The first bad field; the runner is unchanged on error.
    pub fn set_config(&mut self, config: RunnerConfig) -> Result<(), RunnerError> {
        let config = config.validate()?;
        self.ap.set_config(config.autopilot)?;
        self.config = config;
        // The leg in progress carries the old law's tuning: it is set again with the new one.
        if let Some(l) = self.leg {
            let radius = self.leg_radius_factor(&l.purpose);
            self.apply_leg_tuning(radius);
        }
        Ok(())
    }

    /// The configuration.
    pub fn config(&self) -> &RunnerConfig {
        &self.config
    }

    /// The autopilot (read-only).
    pub fn autopilot(&self) -> &Autopilot {
        &self.ap
    }

    /// The stored mission items.
    pub fn items(&self) -> &[Item] {
        &self.items
    }

    /// Home.
    pub fn home(&self) -> LatLon {
        self.home
    }

    /// The current item (MISSION_CURRENT's `seq`).
    pub fn current(&self) -> u16 {
        self.current
    }

    /// True once the mission's last item is done.
    pub fn complete(&self) -> bool {
        self.exec == Exec::Complete
    }

    /// True once the mission has been run (AUTO entered) since it was stored.
    pub fn started(&self) -> bool {
        self.started
    }

    /// The speed a DO_CHANGE_SPEED set, if any.
    pub fn speed(&self) -> Option<f64> {
        self.speed
    }

    /// The target of the mission item being driven to, if one is.
    pub fn target(&self) -> Option<LatLon> {
        match self.exec {
            Exec::Nav { target, .. } => Some(target),
            _ => None,
        }
    }

    /// The estimated position, once there is one.
    pub fn position(&self) -> Option<LatLon> {
        self.ap.estimate_lat_lon()
    }

    /// The current leg, if any.
    pub fn leg(&self) -> Option<LegOfStep> {
        self.leg.map(|l| l.info)
    }

    fn reset_execution(&mut self) {
        self.current = 1;
        self.exec = Exec::Next;
        self.from = None;
        self.approach = None;
        self.jumps = vec![0; self.items.len()];
        self.pending = None;
    }

    /// Entering the mission: a completed one starts again, else the current item resumes with
    /// a leg from where the robot is.
    fn resume(&mut self) {
        if self.exec == Exec::Complete {
            self.current = 1;
            self.jumps = vec![0; self.items.len()];
        }
        self.pending = None;
        self.exec = Exec::Next;
        self.from = None;
        self.approach = None;
        self.started = true;
    }

    fn cruise_mps(&self) -> f64 {
        self.speed
            .unwrap_or_else(|| self.config.autopilot.guidance.cruise_speed_mps())
    }

    fn leg_radius_factor(&self, purpose: &Purpose) -> f64 {
        match (purpose, self.exec) {
            (
                Purpose::Item { seq },
                Exec::Nav {
                    seq: s, stop_there, ..
                },
            ) if *seq == s && stop_there => 0.5,
            _ => 1.0,
        }
    }

    /// Sets the autopilot's arrival radius for the leg: the configured one × `factor`.
    fn apply_leg_tuning(&mut self, factor: f64) {
        let mut c = self.config.autopilot;
        c.guidance = c
            .guidance
            .with_arrival_radius(c.guidance.arrival_radius_m() * factor);
        // A scaled valid radius stays valid: the autopilot keeps its configuration otherwise.
        let _ = self.ap.set_config(c);
    }

    /// Starts a leg from `from` to `to` for `purpose` (the filter and the frame are kept).
    fn start_leg(&mut self, from: LatLon, to: LatLon, purpose: Purpose, given_line: Option<u32>) {
        let frame = *self.ap.frame();
        let (start, end) = (frame.to_local(from), frame.to_local(to));
        let line = match purpose {
            Purpose::Given { .. } => given_line,
            _ => (distance_m(start, end) >= MIN_LINE_M).then(|| {
                self.lines_started += 1;
                self.lines_started
            }),
        };
        self.legs_started += 1;
        let leg = Leg { from, to, line };
        // A leg shorter than the shortest the autopilot takes is never started (callers check).
        if let Ok(m) = Mission::from_legs(vec![leg]) {
            self.ap.set_mission(m);
        }
        let info = LegOfStep {
            number: self.legs_started,
            start,
            end,
            line,
            item: match purpose {
                Purpose::Item { seq } => Some(seq),
                _ => None,
            },
        };
        self.leg = Some(CurrentLeg {
            purpose,
            info,
            arrived: false,
        });
        let factor = self.leg_radius_factor(&purpose);
        self.apply_leg_tuning(factor);
    }

    /// True when a leg from `from` to `to` is to be driven: it is at least the shortest leg,
    /// and, from the robot's own position, farther than [`REACHED_FROM_HERE_M`] and the
    /// arrival radius.
    fn worth_driving(&self, from: LatLon, to: LatLon, from_here: bool) -> bool {
        let frame = self.ap.frame();
        let d = distance_m(frame.to_local(from), frame.to_local(to));
        let least = if from_here {
            REACHED_FROM_HERE_M
                .max(self.config.autopilot.guidance.arrival_radius_m())
                .max(MIN_LEG_LENGTH_M)
        } else {
            MIN_LEG_LENGTH_M
        };
        d.is_finite() && d >= least
    }

    /// One step. See the module documentation.
    pub fn step(&mut self, input: &RunnerInput) -> RunnerOutput {
        let now = Was::from(&input.directive);
        let mut events = Vec::new();
        if now == Was::Mission && !matches!(self.was, Was::Mission | Was::Pause) {
            self.resume();
        }
        if now != Was::GoTo && now != Was::Leg && matches!(self.was, Was::GoTo | Was::Leg) {
            // A GoTo or given leg is over once the mode moves on: the next one starts afresh.
            self.leg = None;
        }
        // A given leg is set before the step, so that this step drives it.
        if let Directive::Leg { from, to, line } = input.directive {
            let purpose = Purpose::Given { from, to, line };
            if self.leg.map(|l| l.purpose) != Some(purpose) {
                self.start_leg(from, to, purpose, line);
            }
        }
        let guide = matches!(
            input.directive,
            Directive::Mission | Directive::GoTo { .. } | Directive::Leg { .. }
        );
        // The speed of this step: the approach's, else the mission's or the configured one.
        let speed = match input.directive {
            Directive::Mission => self.approach.or(self.speed),
            Directive::GoTo { .. } => self.speed,
            _ => None,
        };
        let speed = speed.map(|v| v.min(self.config.autopilot.max_wheel_speed_mps));
        if self.ap.speed_override() != speed {
            // In range: capped to the top speed when set, and the approach never exceeds it.
            let _ = self.ap.set_speed(speed);
        }
        let leg_of_step = self.leg.map(|l| l.info);
        let o = self.ap.step_with(&input.sensors(), guide);
        let wheels = match input.directive {
            Directive::Stop | Directive::Pause => WheelCommand::STOP,
            Directive::Manual {
                left_mps,
                right_mps,
            } => WheelCommand::from_speeds(
                WheelSpeeds::new(left_mps, right_mps),
                self.config.autopilot.max_wheel_speed_mps,
            ),
            Directive::Mission => self.mission_step(&o, input.time_s, &mut events),
            Directive::GoTo { target } => self.goto_step(&o, target, &mut events),
            Directive::Leg { .. } => self.given_leg_step(&o, &mut events),
        };
        self.ap.note_applied(wheels);
        self.was = now;
        if now == Was::Mission {
            self.started = true;
        }
        // The autopilot's output tells the step as it went out: the runner's command, its leg.
        let mut o = o;
        o.wheels = wheels;
        // Before its first leg the autopilot has nothing to be done with: it waits.
        if leg_of_step.is_none() && o.state == AutopilotState::Done {
            o.state = AutopilotState::Idle;
        }
        o.leg_index = leg_of_step.map_or(0, |l| l.number as usize);
        o.line = leg_of_step.and_then(|l| l.line);
        RunnerOutput {
            time_s: input.time_s,
            wheels,
            autopilot: o,
            current: self.current,
            complete: self.complete(),
            leg: leg_of_step,
            events,
        }
    }

    fn arrived(o: &AutopilotOutput) -> bool {
        matches!(o.state, AutopilotState::Arrived | AutopilotState::Done)
    }

    fn given_leg_step(
        &mut self,
        o: &AutopilotOutput,
        events: &mut Vec<RunnerEvent>,
    ) -> WheelCommand {
        if Self::arrived(o)
            && let Some(l) = self.leg.as_mut()
            && !l.arrived
        {
            l.arrived = true;
            events.push(RunnerEvent::Arrived);
        }
        o.wheels
    }

    fn goto_step(
        &mut self,
        o: &AutopilotOutput,
        target: LatLon,
        events: &mut Vec<RunnerEvent>,
    ) -> WheelCommand {
        let purpose = Purpose::GoTo { target };
        let current = self.leg.filter(|l| l.purpose == purpose);
        match current {
            None => {
                // A new target: the leg from here starts at the next step (this step's output
                // was for another one). Without a position yet, wait.
                if let Some(here) = self.position() {
                    if self.worth_driving(here, target, true) {
                        self.start_leg(here, target, purpose, None);
                    } else {
                        self.leg = Some(CurrentLeg {
                            purpose,
                            info: LegOfStep {
                                number: self.legs_started,
                                start: self.ap.frame().to_local(here),
                                end: self.ap.frame().to_local(target),
                                line: None,
                                item: None,
                            },
                            arrived: true,
                        });
                        events.push(RunnerEvent::Arrived);
                    }
                }
                WheelCommand::STOP
            }
            Some(l) if l.arrived => WheelCommand::STOP,
            Some(_) if Self::arrived(o) => {
                if let Some(l) = self.leg.as_mut() {
                    l.arrived = true;
                }
                events.push(RunnerEvent::Arrived);
                WheelCommand::STOP
            }
            Some(_) => o.wheels,
        }
    }

    fn mission_step(
        &mut self,
        o: &AutopilotOutput,
        now_s: f64,
        events: &mut Vec<RunnerEvent>,
    ) -> WheelCommand {
        let estimate = self.position();
        // The DO items of the navigation item in progress, as their conditions allow.
        if matches!(
            self.exec,
            Exec::Nav { .. } | Exec::Wait { .. } | Exec::Loiter { .. }
        ) {
            let to_go = match self.exec {
                Exec::Nav { .. } => o.tracking.map(|t| t.distance_to_target_m),
                _ => Some(0.0),
            };
            self.run_pending(now_s, to_go, estimate, events);
        }
        // Bounded: each pass moves to another item or returns (a DO_JUMP loop without a
        // navigation item goes on at the next step).
        for _ in 0..=2 * self.items.len() + 2 {
            match self.exec {
                Exec::Complete => return WheelCommand::STOP,
                Exec::Loiter { .. } | Exec::Refused { .. } => return WheelCommand::STOP,
                Exec::Wait { until_s } => {
                    if now_s < until_s {
                        return WheelCommand::STOP;
                    }
                    self.pending = None;
                    self.current = self.current.saturating_add(1);
                    self.exec = Exec::Next;
                }
                Exec::Nav {
                    seq,
                    target,
                    hold_s,
                    stop_there,
                    forever,
                } => {
                    let this_leg = self.leg.is_some_and(|l| l.purpose == Purpose::Item { seq });
                    if this_leg && Self::arrived(o) {
                        self.approach = None;
                        self.reached(seq, target, hold_s, forever, now_s, events);
                        continue;
                    }
                    if stop_there
                        && self.config.approach_m > 0.0
                        && let Some(t) = o.tracking
                    {
                        let cruise = self.cruise_mps();
                        self.approach = Some(
                            (cruise * t.distance_to_target_m / self.config.approach_m)
                                .clamp(MIN_APPROACH_SPEED_MPS.min(cruise), cruise),
                        );
                    }
                    return o.wheels;
                }
                Exec::Next => {
                    let Some(item) = self.items.get(usize::from(self.current)).copied() else {
                        self.exec = Exec::Complete;
                        self.pending = None;
                        events.push(RunnerEvent::Complete);
                        return WheelCommand::STOP;
                    };
                    let seq = self.current;
                    match item.command {
                        NAV_WAYPOINT | NAV_LOITER_TIME | NAV_LOITER_UNLIM
                        | NAV_RETURN_TO_LAUNCH => {
                            if let Some(w) = self.start_nav(&item, estimate, now_s, events) {
                                return w;
                            }
                        }
                        NAV_DELAY => {
                            let d = f64::from(item.params[0]);
                            if d.is_finite() && d >= 0.0 {
                                self.exec = Exec::Wait { until_s: now_s + d };
                                return WheelCommand::STOP;
                            }
                            // A time of day (param1 −1) needs a UTC clock the runner has not.
                            events.push(RunnerEvent::Unsupported {
                                seq,
                                command: NAV_DELAY,
                            });
                            self.current = self.current.saturating_add(1);
                        }
                        DO_JUMP => self.jump(seq, &item, events),
                        command if item.is_nav() => {
                            events.push(RunnerEvent::Unsupported { seq, command });
                            self.current = self.current.saturating_add(1);
                        }
                        _ => {
                            // DO and CONDITION items before the next navigation item: those up
                            // to the first CONDITION now, the rest while it executes.
                            if self.pending.is_none() {
                                self.run_item(seq, &item, now_s, estimate, events);
                            }
                            self.current = self.current.saturating_add(1);
                        }
                    }
                }
            }
        }
        WheelCommand::STOP
    }

    /// Starts the navigation item `item` (the current one): its leg, or its arrival where the
    /// robot already is; `Some(command)` when the step ends here.
    fn start_nav(
        &mut self,
        item: &Item,
        estimate: Option<LatLon>,
        now_s: f64,
        events: &mut Vec<RunnerEvent>,
    ) -> Option<WheelCommand> {
        let seq = self.current;
        let target = if item.command == NAV_RETURN_TO_LAUNCH {
            self.home
        } else if item.lat_lon() == Some((0.0, 0.0)) {
            // ArduPilot's Location::sanitize: 0, 0 is where the vehicle is.
            let Some(p) = estimate else {
                return Some(WheelCommand::STOP); // no position yet: wait for one
            };
            events.push(RunnerEvent::AtCurrentPosition { seq });
            p
        } else {
            match item.lat_lon().and_then(|(a, b)| LatLon::new(a, b).ok()) {
                Some(p) => p,
                None => {
                    events.push(RunnerEvent::NoPosition { seq });
                    self.current = self.current.saturating_add(1);
                    return None;
                }
            }
        };
        let forever = item.command == NAV_LOITER_UNLIM;
        let hold_s = match item.command {
            NAV_WAYPOINT | NAV_LOITER_TIME => {
                let h = f64::from(item.params[0]);
                if h.is_finite() { h.max(0.0) } else { 0.0 }
            }
            _ => 0.0,
        };
        let from_here = self.from.is_none();
        let Some(from) = self.from.or(estimate) else {
            // No position yet: wait for one.
            return Some(WheelCommand::STOP);
        };
        let frame = self.ap.frame();
        let length_m = distance_m(frame.to_local(from), frame.to_local(target));
        if length_m > self.config.max_leg_m {
            events.push(RunnerEvent::LegTooLong {
                seq,
                length_m,
                max_m: self.config.max_leg_m,
            });
            self.exec = Exec::Refused { seq };
            self.pending = None;
            return Some(WheelCommand::STOP);
        }
        if self.worth_driving(from, target, from_here) {
            let stop_there = hold_s > 0.0
                || forever
                || item.command == NAV_LOITER_TIME
                || self
                    .next_nav_after(seq)
                    .is_none_or(|next| next.command == NAV_DELAY);
            self.exec = Exec::Nav {
                seq,
                target,
                hold_s,
                stop_there,
                forever,
            };
            self.start_leg(from, target, Purpose::Item { seq }, None);
            return Some(WheelCommand::STOP);
        }
        // Already there.
        self.reached(seq, target, hold_s, forever, now_s, events);
        None
    }

    /// The navigation item the mission goes on with after item `seq`, following the DO_JUMPs
    /// as they would be taken now (`None`: `seq` is the last).
    fn next_nav_after(&self, seq: u16) -> Option<Item> {
        let mut jumps = self.jumps.clone();
        let mut i = usize::from(seq) + 1;
        for _ in 0..=2 * self.items.len() + 2 {
            let item = self.items.get(i)?;
            if item.command == DO_JUMP {
                match self.jump_target(item, &jumps) {
                    Some(t) => {
                        if let Some(n) = jumps.get_mut(i) {
                            *n = n.saturating_add(1);
                        }
                        i = usize::from(t);
                    }
                    None => i += 1,
                }
            } else if item.is_nav() {
                return Some(*item);
            } else {
                i += 1;
            }
        }
        None
    }

    /// The item DO_JUMP `item` names (param1), when it is one of the mission's other than
    /// home and itself.
    fn jump_destination(&self, item: &Item) -> Option<u16> {
        let target = item.params[0];
        let valid = target.is_finite()
            && target >= 1.0
            && (target as usize) < self.items.len()
            && target.fract() == 0.0
            && target as u16 != item.seq;
        valid.then_some(target as u16)
    }

    /// Where DO_JUMP `item` goes with the counts `jumps`: `None` once it has jumped its
    /// repeat count (or its target is not an item).
    fn jump_target(&self, item: &Item, jumps: &[u16]) -> Option<u16> {
        let target = self.jump_destination(item)?;
        let repeat = item.params[1];
        let times = jumps.get(usize::from(item.seq)).copied().unwrap_or(0);
        (repeat < 0.0 || f32::from(times) < repeat).then_some(target)
    }

    /// DO_JUMP item `seq`, the current item: jumps (counted) or goes on past it.
    fn jump(&mut self, seq: u16, item: &Item, events: &mut Vec<RunnerEvent>) {
        let n = self.items.len();
        if self.jump_destination(item).is_none() {
            events.push(RunnerEvent::BadJump {
                seq,
                target: item.params[0],
            });
            self.current = self.current.saturating_add(1);
            return;
        }
        match self.jump_target(item, &self.jumps) {
            Some(t) => {
                if self.jumps.len() < n {
                    self.jumps.resize(n, 0);
                }
                let times = &mut self.jumps[usize::from(seq)];
                *times = times.saturating_add(1);
                let repeat = item.params[1];
                events.push(RunnerEvent::Jumped {
                    seq,
                    target: t,
                    times: *times,
                    repeat: if repeat < 0.0 { -1 } else { repeat as i32 },
                });
                self.current = t;
            }
            None => self.current = self.current.saturating_add(1),
        }
    }

    /// Runs the DO or CONDITION item `item` (item `seq`): a DO at once; a CONDITION makes the
    /// items after it wait ([`MissionRunner::run_pending`]).
    fn run_item(
        &mut self,
        seq: u16,
        item: &Item,
        now_s: f64,
        estimate: Option<LatLon>,
        events: &mut Vec<RunnerEvent>,
    ) {
        match item.command {
            DO_CHANGE_SPEED => {
                let v = f64::from(item.params[1]);
                let max = self.config.autopilot.max_wheel_speed_mps;
                self.speed = if v > 0.0 && v.is_finite() {
                    if v > max {
                        events.push(RunnerEvent::SpeedCapped {
                            seq,
                            asked_mps: v,
                            used_mps: max,
                        });
                    }
                    Some(v.min(max))
                } else {
                    None
                };
            }
            DO_SET_HOME => {
                let p = if item.params[0] >= 1.0 {
                    estimate
                } else {
                    item.lat_lon().and_then(|(a, b)| LatLon::new(a, b).ok())
                };
                if let Some(p) = p {
                    self.home = p;
                    events.push(RunnerEvent::HomeChanged { home: p });
                }
            }
            CONDITION_DELAY | CONDITION_DISTANCE => {
                let v = f64::from(item.params[0]);
                let v = if v.is_finite() { v.max(0.0) } else { 0.0 };
                let c = if item.command == CONDITION_DELAY {
                    Condition::Until { time_s: now_s + v }
                } else {
                    Condition::Within { distance_m: v }
                };
                self.pending = Some((seq.saturating_add(1), c));
            }
            command => events.push(RunnerEvent::Unsupported { seq, command }),
        }
    }

    /// The DO and CONDITION items waiting behind a CONDITION: those whose condition holds run,
    /// up to the navigation item (or DO_JUMP) that ends them. `to_go_m` is the distance to the
    /// current waypoint, if known.
    fn run_pending(
        &mut self,
        now_s: f64,
        to_go_m: Option<f64>,
        estimate: Option<LatLon>,
        events: &mut Vec<RunnerEvent>,
    ) {
        for _ in 0..=self.items.len() {
            let Some((i, c)) = self.pending else { return };
            let holds = match c {
                Condition::Until { time_s } => now_s >= time_s,
                Condition::Within { distance_m } => to_go_m.is_some_and(|d| d < distance_m),
            };
            if !holds {
                return;
            }
            self.pending = None;
            // Run the items from `i` until a CONDITION sets a new wait, or the end of the run.
            let mut k = i;
            while let Some(item) = self.items.get(usize::from(k)).copied() {
                if item.is_nav() || item.command == DO_JUMP {
                    break;
                }
                self.run_item(k, &item, now_s, estimate, events);
                k = k.saturating_add(1);
                if self.pending.is_some() {
                    break;
                }
            }
        }
    }

    fn reached(
        &mut self,
        seq: u16,
        target: LatLon,
        hold_s: f64,
        forever: bool,
        now_s: f64,
        events: &mut Vec<RunnerEvent>,
    ) {
        events.push(RunnerEvent::Reached { seq });
        self.from = Some(target);
        if forever {
            self.exec = Exec::Loiter { seq };
        } else if hold_s > 0.0 {
            self.exec = Exec::Wait {
                until_s: now_s + hold_s,
            };
        } else {
            self.pending = None;
            self.current = self.current.saturating_add(1);
            self.exec = Exec::Next;
        }
    }
}

/// Legs driven one after the other through [`Directive::Leg`]: the compass swing's octagon, a
/// trial of given legs. Ask it for the directive before each step and show it each output.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Route {
    legs: Vec<Leg>,
    index: usize,
}

impl Route {
    /// A route over `legs`, at the first.
    pub fn new(legs: Vec<Leg>) -> Self {
        Self { legs, index: 0 }
    }

    /// The directive of the leg being driven; `None` once every leg is done.
    pub fn directive(&self) -> Option<Directive> {
        self.legs.get(self.index).map(|l| Directive::Leg {
            from: l.from,
            to: l.to,
            line: l.line,
        })
    }

    /// Moves on to the next leg when `out` reports the arrival of this one.
    pub fn observe(&mut self, out: &RunnerOutput) {
        if out.events.contains(&RunnerEvent::Arrived) {
            self.index += 1;
        }
    }

    /// True once every leg is done.
    pub fn done(&self) -> bool {
        self.index >= self.legs.len()
    }

    /// The index of the leg being driven.
    pub fn index(&self) -> usize {
        self.index
    }
}

#[cfg(test)]
mod tests;
