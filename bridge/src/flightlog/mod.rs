//! The flight log: every run of `tramline run` and `tramline sim` recorded to MCAP
//! (Foxglove-ready), recovered after a crash, replayed bit for bit, and reported on.
//!
//! The control loop calls [`LogHandle::log`] (serialise, then `try_send` on a bounded
//! channel: never blocks, a full channel counts a drop); the [`writer`] thread writes zstd
//! chunks and flushes and fsyncs them at least once a second, so after a `kill -9` the file
//! holds everything up to the last flush, which [`recover`] re-indexes. See docs/flightlog.md.

pub mod error;
pub mod read;
pub mod recorder;
pub mod recover;
pub mod schemas;
pub mod tap;
pub mod writer;

use std::sync::Arc;
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::mpsc::{SyncSender, TrySendError};

use serde::Serialize;

pub use error::LogError;
pub use writer::{FlightLog, LogOptions, LogSummary, Rotation};

thread_local! {
    /// The serialisation buffer of [`LogHandle::log_at`], one per thread.
    static SCRATCH: std::cell::RefCell<Vec<u8>> = std::cell::RefCell::new(Vec::with_capacity(4096));
}

/// Messages the channel to the writer holds before the loop's `try_send` starts dropping.
pub const QUEUE: usize = 65_536;

/// The channels of a flight log: ROS-style topic names, each with its schema.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub enum Topic {
    /// Every GPS fix the loop received (`tramline.GpsFix`).
    GpsFix,
    /// The same fix for Foxglove's Map panel (`foxglove.LocationFix`).
    GpsLocation,
    /// Every compass reading the loop received.
    CompassHeading,
    /// What each autopilot step was given.
    AutopilotInput,
    /// What each autopilot step returned.
    AutopilotOutput,
    /// The autopilot's state where the run loop changed it between steps (replay needs it).
    AutopilotState,
    /// The estimate: position, heading, speed, their standard deviations.
    NavEstimate,
    /// The estimated position for the Map panel, its σ as the covariance.
    NavLocation,
    /// The estimated pose in the local east–north frame.
    NavPose,
    /// Guidance: state, leg, heading error, cross-track error.
    GuidanceCommand,
    /// The wheel command sent to the motors.
    MotorsCommand,
    /// The wheel speeds the (simulated) controller applied.
    MotorsApplied,
    /// Bytes to and from the GPS receiver.
    RawGps,
    /// Bytes to and from the compass.
    RawCompass,
    /// Bytes to and from the motor controller.
    RawMotors,
    /// Mode, arming, mission and failsafe changes.
    VehicleEvent,
    /// MAVLink messages received.
    MavlinkIn,
    /// MAVLink messages sent (telemetry, answers, STATUSTEXT).
    MavlinkOut,
    /// The parameters, at start and after every change.
    Params,
    /// The text log (STATUSTEXTs and driver notes) as `foxglove.Log`.
    Log,
    /// `tramline sim`: each control tick's truth, samples and output.
    SimRecord,
    /// `tramline run`: the stored mission, home and the current item, at start and after
    /// every change (what the what-if of `tramline replay` executes again).
    Mission,
    /// `tramline run` in SITL: the simulated robot's true pose at each control step (its
    /// report then measures XTE from the truth, as `tramline sim`'s does).
    SimTruth,
    /// `tramline run` with the drivers: each device's lines decoded and refused (by reason)
    /// so far, when they changed (at most once a second per device).
    DevicesDecode,
}

impl Topic {
    /// Every topic, in channel order.
    pub const ALL: [Topic; 24] = [
        Topic::GpsFix,
        Topic::GpsLocation,
        Topic::CompassHeading,
        Topic::AutopilotInput,
        Topic::AutopilotOutput,
        Topic::AutopilotState,
        Topic::NavEstimate,
        Topic::NavLocation,
        Topic::NavPose,
        Topic::GuidanceCommand,
        Topic::MotorsCommand,
        Topic::MotorsApplied,
        Topic::RawGps,
        Topic::RawCompass,
        Topic::RawMotors,
        Topic::VehicleEvent,
        Topic::MavlinkIn,
        Topic::MavlinkOut,
        Topic::Params,
        Topic::Log,
        Topic::SimRecord,
        Topic::Mission,
        Topic::SimTruth,
        Topic::DevicesDecode,
    ];

    /// The topic's name.
    pub fn name(self) -> &'static str {
        match self {
            Topic::GpsFix => "/gps/fix",
            Topic::GpsLocation => "/gps/location",
            Topic::CompassHeading => "/compass/heading",
            Topic::AutopilotInput => "/autopilot/input",
            Topic::AutopilotOutput => "/autopilot/output",
            Topic::AutopilotState => "/autopilot/state",
            Topic::NavEstimate => "/nav/estimate",
            Topic::NavLocation => "/nav/location",
            Topic::NavPose => "/nav/pose",
            Topic::GuidanceCommand => "/guidance/command",
            Topic::MotorsCommand => "/motors/command",
            Topic::MotorsApplied => "/motors/applied",
            Topic::RawGps => "/raw/gps",
            Topic::RawCompass => "/raw/compass",
            Topic::RawMotors => "/raw/motors",
            Topic::VehicleEvent => "/vehicle/event",
            Topic::MavlinkIn => "/mavlink/in",
            Topic::MavlinkOut => "/mavlink/out",
            Topic::Params => "/params",
            Topic::Log => "/log",
            Topic::SimRecord => "/sim/record",
            Topic::Mission => "/mission",
            Topic::SimTruth => "/sim/truth",
            Topic::DevicesDecode => "/devices/decode",
        }
    }

    /// The name of its schema.
    pub fn schema_name(self) -> &'static str {
        match self {
            Topic::GpsFix => "tramline.GpsFix",
            Topic::GpsLocation | Topic::NavLocation => "foxglove.LocationFix",
            Topic::CompassHeading => "tramline.CompassReading",
            Topic::AutopilotInput => "tramline.AutopilotInput",
            Topic::AutopilotOutput => "tramline.AutopilotOutput",
            Topic::AutopilotState => "tramline.AutopilotState",
            Topic::NavEstimate => "tramline.Estimate",
            Topic::NavPose => "foxglove.PoseInFrame",
            Topic::GuidanceCommand => "tramline.Guidance",
            Topic::MotorsCommand => "tramline.MotorCommand",
            Topic::MotorsApplied => "tramline.WheelSpeeds",
            Topic::RawGps | Topic::RawCompass | Topic::RawMotors => "tramline.RawBytes",
            Topic::VehicleEvent => "tramline.VehicleEvent",
            Topic::MavlinkIn | Topic::MavlinkOut => "tramline.Mavlink",
            Topic::Params => "tramline.Params",
            Topic::Log => "foxglove.Log",
            Topic::SimRecord => "tramline.TrialRecord",
            Topic::Mission => "tramline.Mission",
            Topic::SimTruth => "tramline.Truth",
            Topic::DevicesDecode => "tramline.DecodeCounts",
        }
    }

    /// The topic called `name`.
    pub fn from_name(name: &str) -> Option<Topic> {
        Topic::ALL.into_iter().find(|t| t.name() == name)
    }

    fn index(self) -> usize {
        // The declaration order is the order of `ALL` (checked by a test).
        self as usize
    }
}

/// What goes to the writer.
#[derive(Debug)]
pub enum Item {
    /// A message.
    Message(Entry),
    /// A metadata record (written where it arrives; e.g. a run's result at its end).
    Metadata(String, std::collections::BTreeMap<String, String>),
}

/// One message on its way to the writer: serialised JSON.
#[derive(Debug)]
pub struct Entry {
    /// Its channel.
    pub topic: Topic,
    /// Unix-epoch nanoseconds (never 0).
    pub time_ns: u64,
    /// The JSON.
    pub data: Vec<u8>,
}

/// What the writer was sent, dropped and failed to serialise.
#[derive(Debug, Default)]
pub struct Counters {
    /// Messages handed to the channel, per topic (index of [`Topic::ALL`]).
    pub sent: [AtomicU64; Topic::ALL.len()],
    /// Messages dropped because the channel was full or the writer had ended.
    pub dropped: AtomicU64,
    /// Messages that could not be serialised.
    pub unserialisable: AtomicU64,
}

/// The loop's end of the flight log: cheap to clone, never blocks.
#[derive(Debug, Clone)]
pub struct LogHandle {
    tx: Option<SyncSender<Item>>,
    counters: Arc<Counters>,
    /// Unix-epoch nanoseconds of robot time 0.
    epoch_ns: u64,
}

impl LogHandle {
    /// A handle that records nothing (logging off).
    pub fn disabled() -> Self {
        Self {
            tx: None,
            counters: Arc::new(Counters::default()),
            epoch_ns: now_epoch_ns(),
        }
    }

    /// True when messages go somewhere.
    pub fn enabled(&self) -> bool {
        self.tx.is_some()
    }

    /// The log time of robot time `t_s` (seconds since start): the start's Unix-epoch time
    /// plus `t_s`, in nanoseconds; never 0.
    pub fn time_ns(&self, t_s: f64) -> u64 {
        let dt = if t_s.is_finite() && t_s > 0.0 {
            (t_s * 1e9).round() as u64
        } else {
            0
        };
        self.epoch_ns.saturating_add(dt).max(1)
    }

    /// Unix-epoch nanoseconds of robot time 0.
    pub fn epoch_ns(&self) -> u64 {
        self.epoch_ns
    }

    /// Records `msg` on `topic` at robot time `t_s`.
    pub fn log<T: Serialize + ?Sized>(&self, topic: Topic, t_s: f64, msg: &T) {
        self.log_at(topic, self.time_ns(t_s), msg);
    }

    /// Records `msg` on `topic` at Unix-epoch nanoseconds `time_ns`.
    ///
    /// The JSON is written into a buffer kept per thread (no growth on the way), then copied
    /// once into the message's own allocation for the channel.
    pub fn log_at<T: Serialize + ?Sized>(&self, topic: Topic, time_ns: u64, msg: &T) {
        let Some(tx) = &self.tx else { return };
        let data = SCRATCH.with(|b| {
            let mut b = b.borrow_mut();
            b.clear();
            serde_json::to_writer(&mut *b, msg).map(|()| b.as_slice().to_vec())
        });
        let Ok(data) = data else {
            self.counters.unserialisable.fetch_add(1, Ordering::Relaxed);
            return;
        };
        let entry = Entry {
            topic,
            time_ns: time_ns.max(1),
            data,
        };
        match tx.try_send(Item::Message(entry)) {
            Ok(()) => {
                self.counters.sent[topic.index()].fetch_add(1, Ordering::Relaxed);
            }
            Err(TrySendError::Full(_) | TrySendError::Disconnected(_)) => {
                self.counters.dropped.fetch_add(1, Ordering::Relaxed);
            }
        }
    }

    /// Writes a metadata record `name` holding `json` under the key `json`. Counted as a drop
    /// when the queue is full.
    pub fn metadata_json(&self, name: &str, json: &serde_json::Value) {
        let Some(tx) = &self.tx else { return };
        let map = std::collections::BTreeMap::from([("json".to_string(), json.to_string())]);
        if tx.try_send(Item::Metadata(name.to_string(), map)).is_err() {
            self.counters.dropped.fetch_add(1, Ordering::Relaxed);
        }
    }

    /// Messages dropped so far.
    pub fn dropped(&self) -> u64 {
        self.counters.dropped.load(Ordering::Relaxed)
    }
}

/// Now, in Unix-epoch nanoseconds (at least 1).
pub fn now_epoch_ns() -> u64 {
    std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map_or(1, |d| u64::try_from(d.as_nanos()).unwrap_or(u64::MAX))
        .max(1)
}

/// A Foxglove `time`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
pub struct FoxTime {
    /// Seconds.
    pub sec: u64,
    /// Nanoseconds, below 1e9.
    pub nsec: u32,
}

impl FoxTime {
    /// From Unix-epoch nanoseconds.
    pub fn from_ns(ns: u64) -> Self {
        Self {
            sec: ns / 1_000_000_000,
            nsec: (ns % 1_000_000_000) as u32,
        }
    }
}

/// `foxglove.LocationFix`.
#[derive(Debug, Clone, Serialize)]
pub struct LocationFix {
    /// When.
    pub timestamp: FoxTime,
    /// The frame (the antenna, or the estimated turning centre).
    pub frame_id: &'static str,
    /// Degrees.
    pub latitude: f64,
    /// Degrees.
    pub longitude: f64,
    /// Metres (0: the robot does not measure it).
    pub altitude: f64,
    /// ENU covariance, m², row-major.
    pub position_covariance: [f64; 9],
    /// 0 unknown, 1 approximated, 2 diagonal known, 3 known.
    pub position_covariance_type: u8,
}

impl LocationFix {
    /// A fix at `lat`, `lon` with horizontal standard deviation `sigma_m` (if known).
    pub fn new(
        time_ns: u64,
        frame_id: &'static str,
        lat: f64,
        lon: f64,
        sigma_m: Option<f64>,
    ) -> Self {
        let (cov, kind) = match sigma_m.filter(|s| s.is_finite()) {
            Some(s) => {
                let v = s * s;
                ([v, 0.0, 0.0, 0.0, v, 0.0, 0.0, 0.0, 0.0], 2)
            }
            None => ([0.0; 9], 0),
        };
        Self {
            timestamp: FoxTime::from_ns(time_ns),
            frame_id,
            latitude: lat,
            longitude: lon,
            altitude: 0.0,
            position_covariance: cov,
            position_covariance_type: kind,
        }
    }
}

/// `foxglove.Log`.
#[derive(Debug, Clone, Serialize)]
pub struct FoxLog<'a> {
    /// When.
    pub timestamp: FoxTime,
    /// 1 debug, 2 info, 3 warning, 4 error, 5 fatal.
    pub level: u8,
    /// The text.
    pub message: &'a str,
    /// Who said it.
    pub name: &'a str,
    /// Source file (empty).
    pub file: &'a str,
    /// Source line (0).
    pub line: u32,
}

/// A point or vector in `foxglove.PoseInFrame`.
#[derive(Debug, Clone, Copy, Serialize)]
pub struct Xyz {
    /// x.
    pub x: f64,
    /// y.
    pub y: f64,
    /// z.
    pub z: f64,
}

/// A quaternion in `foxglove.PoseInFrame`.
#[derive(Debug, Clone, Copy, Serialize)]
pub struct Quaternion {
    /// x.
    pub x: f64,
    /// y.
    pub y: f64,
    /// z.
    pub z: f64,
    /// w.
    pub w: f64,
}

/// The pose of `foxglove.PoseInFrame`.
#[derive(Debug, Clone, Copy, Serialize)]
pub struct Pose3 {
    /// Metres.
    pub position: Xyz,
    /// The rotation.
    pub orientation: Quaternion,
}

/// `foxglove.PoseInFrame`.
#[derive(Debug, Clone, Copy, Serialize)]
pub struct PoseInFrame {
    /// When.
    pub timestamp: FoxTime,
    /// The frame (`enu`).
    pub frame_id: &'static str,
    /// The pose.
    pub pose: Pose3,
}

/// `foxglove.PoseInFrame` of a heading (degrees clockwise from north) and an east–north
/// position, in frame `enu` (x east, y north, z up).
pub fn pose_in_frame(time_ns: u64, east_m: f64, north_m: f64, heading_deg: f64) -> PoseInFrame {
    // Yaw about z, counter-clockwise from east.
    let yaw = (90.0 - heading_deg).to_radians();
    PoseInFrame {
        timestamp: FoxTime::from_ns(time_ns),
        frame_id: "enu",
        pose: Pose3 {
            position: Xyz {
                x: east_m,
                y: north_m,
                z: 0.0,
            },
            orientation: Quaternion {
                x: 0.0,
                y: 0.0,
                z: (yaw / 2.0).sin(),
                w: (yaw / 2.0).cos(),
            },
        },
    }
}

/// `/gps/fix` (`tramline.GpsFix`).
#[derive(Debug, Serialize)]
struct FixMsg<'a> {
    time_s: f64,
    fix: &'a tramline_core::sensors::GpsFix,
}

/// `/compass/heading` (`tramline.CompassReading`).
#[derive(Debug, Serialize)]
struct CompassMsg<'a> {
    time_s: f64,
    reading: &'a tramline_core::sensors::CompassReading,
}

/// `/nav/estimate` (`tramline.Estimate`).
#[derive(Debug, Serialize)]
struct EstimateMsg<'a> {
    time_s: f64,
    estimate: &'a tramline_core::estimate::Estimate,
    position: tramline_core::geo::LatLon,
    /// The filter's covariance, row by row (see [`record_step`]).
    #[serde(skip_serializing_if = "Option::is_none")]
    covariance: Option<&'a [f64; 25]>,
}

/// `/guidance/command` (`tramline.Guidance`).
#[derive(Debug, Serialize)]
struct GuidanceMsg {
    time_s: f64,
    state: tramline_core::autopilot::AutopilotState,
    leg_index: usize,
    line: Option<u32>,
    leg_start: Option<tramline_core::geo::LatLon>,
    leg_end: Option<tramline_core::geo::LatLon>,
    /// The leg exactly as the mission runner drove it (local frame, number, line, item).
    leg: Option<tramline_core::runner::LegOfStep>,
    heading_error_deg: Option<f64>,
    xte_m: Option<f64>,
    distance_to_target_m: Option<f64>,
    azimuth_deg: Option<f64>,
}

/// `/motors/command` (`tramline.MotorCommand`).
#[derive(Debug, Serialize)]
struct CommandMsg<'a> {
    time_s: f64,
    wheels: &'a tramline_core::autopilot::WheelCommand,
    roboteq: [i32; 2],
}

/// Records one autopilot step: its input and output, the samples it got (also for the Map
/// panel), the estimate (as a pose too), guidance and the command. `frame` is the autopilot's
/// local frame, `leg` its leg after the step.
pub fn record_step(
    log: &LogHandle,
    frame: &tramline_core::geo::EnuFrame,
    input: &tramline_core::runner::RunnerInput,
    out: &tramline_core::autopilot::AutopilotOutput,
    leg: Option<&tramline_core::runner::LegOfStep>,
    covariance: Option<&[f64; 25]>,
) {
    if !log.enabled() {
        return;
    }
    let t = input.time_s;
    let ns = log.time_ns(t);
    log.log_at(Topic::AutopilotInput, ns, input);
    log.log_at(Topic::AutopilotOutput, ns, out);
    if let Some(f) = &input.gps {
        log.log_at(Topic::GpsFix, ns, &FixMsg { time_s: t, fix: f });
        log.log_at(
            Topic::GpsLocation,
            ns,
            &LocationFix::new(ns, "gps", f.position.lat_deg, f.position.lon_deg, f.sigma_m),
        );
    }
    if let Some(c) = &input.compass {
        log.log_at(
            Topic::CompassHeading,
            ns,
            &CompassMsg {
                time_s: t,
                reading: c,
            },
        );
    }
    if let Some(e) = &out.estimate {
        let p = frame.to_geodetic(e.position);
        log.log_at(
            Topic::NavEstimate,
            ns,
            &EstimateMsg {
                time_s: t,
                estimate: e,
                position: p,
                covariance,
            },
        );
        log.log_at(
            Topic::NavLocation,
            ns,
            &LocationFix::new(
                ns,
                "base_link",
                p.lat_deg,
                p.lon_deg,
                Some(e.position_sigma_m),
            ),
        );
        log.log_at(
            Topic::NavPose,
            ns,
            &pose_in_frame(ns, e.position.east_m, e.position.north_m, e.heading_deg),
        );
    }
    let tr = out.tracking;
    log.log_at(
        Topic::GuidanceCommand,
        ns,
        &GuidanceMsg {
            time_s: t,
            state: out.state,
            leg_index: out.leg_index,
            line: out.line,
            leg_start: leg.map(|l| frame.to_geodetic(l.start)),
            leg_end: leg.map(|l| frame.to_geodetic(l.end)),
            leg: leg.copied(),
            heading_error_deg: tr.map(|x| x.heading_error_deg),
            xte_m: tr.map(|x| x.xte_m),
            distance_to_target_m: tr.map(|x| x.distance_to_target_m),
            azimuth_deg: tr.map(|x| x.azimuth_deg),
        },
    );
}

/// Records the simulated robot's true pose (SITL) at robot time `t_s`: the turning centre in
/// the local frame `frame` (the autopilot's) and as latitude and longitude, and the heading.
pub fn record_truth(
    log: &LogHandle,
    t_s: f64,
    frame: &tramline_core::geo::EnuFrame,
    pose: &tramline_core::kinematics::Pose,
) {
    if !log.enabled() {
        return;
    }
    let p = frame.to_geodetic(pose.position);
    log.log(
        Topic::SimTruth,
        t_s,
        &serde_json::json!({
            "time_s": t_s, "east_m": pose.position.east_m, "north_m": pose.position.north_m,
            "heading_deg": pose.heading_deg, "lat_deg": p.lat_deg, "lon_deg": p.lon_deg,
        }),
    );
}

/// Records a device's decode counts so far at robot time `t_s`.
pub fn record_decode(log: &LogHandle, t_s: f64, device: &str, s: &crate::devices::DecodeStats) {
    if !log.enabled() {
        return;
    }
    log.log(
        Topic::DevicesDecode,
        t_s,
        &serde_json::json!({
            "time_s": t_s, "device": device, "decoded": s.messages, "refused": s.rejected,
            "by_reason": s.by_reason, "last_refusal": s.last_error,
        }),
    );
}

/// Records the wheel command sent at robot time `t_s`.
pub fn record_command(log: &LogHandle, t_s: f64, w: &tramline_core::autopilot::WheelCommand) {
    if !log.enabled() {
        return;
    }
    let (l, r) = w.roboteq();
    log.log(
        Topic::MotorsCommand,
        t_s,
        &CommandMsg {
            time_s: t_s,
            wheels: w,
            roboteq: [l, r],
        },
    );
}

/// Records a line of text as `foxglove.Log` (level 1 debug … 5 fatal).
pub fn record_text(log: &LogHandle, t_s: f64, level: u8, name: &str, message: &str) {
    if !log.enabled() {
        return;
    }
    let ns = log.time_ns(t_s);
    log.log_at(
        Topic::Log,
        ns,
        &FoxLog {
            timestamp: FoxTime::from_ns(ns),
            level,
            message,
            name,
            file: "",
            line: 0,
        },
    );
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_topics_index_is_its_place_in_all() {
        for (i, t) in Topic::ALL.iter().enumerate() {
            assert_eq!(t.index(), i, "{}", t.name());
            assert_eq!(Topic::from_name(t.name()), Some(*t));
        }
    }
}
