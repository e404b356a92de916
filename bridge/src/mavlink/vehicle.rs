//! The vehicle: an ArduPilot Rover as ground stations see it, without IO.
//!
//! Three entry points, all taking the time as an argument:
//! * [`Vehicle::handle`]: one decoded message from a peer → answers (to its link) and events;
//! * [`Vehicle::control`]: the 10 Hz step with the sensor samples → the wheel command;
//! * [`Vehicle::tick`]: telemetry streams and protocol timeouts.
//!
//! The vehicle owns modes and arming (the mode, armed, manual input, the GUIDED target, a
//! sensor hold, the compass swing) and is made of components that each own their state and
//! turn messages and time into messages and effects; in `tramline run` none of them does IO on
//! the control task (the state files' writes go to the persistence thread):
//!
//! | component | state | module |
//! |---|---|---|
//! | the mission runner | the autopilot, the mission's execution, home | `tramline_core::runner` |
//! | the mission and fence protocol | the stored items, uploads and downloads in progress | [`super::mission::MissionProtocol`] |
//! | parameters | the values, their file | `parameters` (`Parameters`) |
//! | state files | where the mission and the vehicle's state are kept, what was last written, deferred writes ([`Save`]) | `state_files` |
//! | telemetry | the streams and their intervals, the version; every message from a [`Snapshot`] | [`super::telemetry`] |
//! | failsafes | which are active, debounce, the event record; the decisions are the vehicle's (`failsafes`), since they change the mode | [`super::failsafe`] |
//! | MAVLink FTP | sessions, bursts | [`super::ftp`] |
//!
//! Modes are Rover's numbers (MANUAL 0, HOLD 4, AUTO 10, RTL 11, GUIDED 15). Disarmed, the
//! wheels are stopped whatever the mode. Every COMMAND_LONG / COMMAND_INT gets a COMMAND_ACK;
//! commands not listed in [`Vehicle::command`] get `MAV_RESULT_UNSUPPORTED`. Messages for
//! another system, or with values out of range, change nothing.

// Ground stations still send the legacy messages (MISSION_ITEM, MISSION_REQUEST, SET_MODE,
// MISSION_SET_CURRENT): they are answered, so their deprecation is allowed here.
#![allow(deprecated)]

use thiserror::Error;
use tramline_core::autopilot::{Autopilot, AutopilotConfig, AutopilotOutput, WheelCommand};
use tramline_core::fence::Fence;
use tramline_core::geo::LatLon;
use tramline_core::kinematics::WheelSpeeds;
use tramline_core::mission::Mission;
use tramline_core::mission::item::NAV_WAYPOINT;
use tramline_core::runner::{Directive, MissionRunner, RunnerEvent, RunnerInput, RunnerOutput};
use tramline_core::sensors::{CompassReading, FixQuality, GpsFix};

mod failsafes;
mod parameters;
mod state_files;

use parameters::{Confirm, Parameters};

pub use state_files::Save;
use state_files::{StateFiles, StateKey};

use super::dialect::{
    COMMAND_ACK_DATA, FILE_TRANSFER_PROTOCOL_DATA, MISSION_ITEM_REACHED_DATA, MavCmd, MavMessage,
    MavMissionResult, MavResult, MavSeverity, MavType, MissionState, STATUSTEXT_DATA,
};
use super::failsafe::{Action, Failsafes, Which};
use super::mission::{Change, FENCE, Item, MissionProtocol};
use super::params::{ParamStore, Params, wide};
use super::telemetry::{self, Snapshot, Telemetry};
use super::{Dest, Out, Peer, SYSTEM_ID, out_all, statustext, text};
use crate::devices::driver::roboteq::RoboteqStatus;
use crate::devices::wired::{Level, Notice};

/// The force-arm magic number (ARM_DISARM param2).
pub const FORCE_ARM: f32 = 21196.0;

pub use super::mode::Mode;
pub use crate::clock::Now;

/// What the vehicle starts with.
#[derive(Debug, Clone)]
pub struct VehicleConfig {
    /// The autopilot's configuration before parameters are applied (the filter's tuning).
    pub autopilot: AutopilotConfig,
    /// Home until a mission or DO_SET_HOME moves it; the autopilot's local frame is centred here.
    pub home: LatLon,
    /// The firmware version sent in AUTOPILOT_VERSION (major, minor, patch).
    pub version: (u8, u8, u8),
}

/// Why a vehicle could not be set up, or a mission file not loaded into it.
#[derive(Debug, Error)]
pub enum VehicleError {
    /// The parameters give a configuration the autopilot refuses.
    #[error(transparent)]
    Params(#[from] super::params::ParamError),
    /// Home is not a position the autopilot can centre its frame on.
    #[error("home {lat:.7},{lon:.7}", lat = home.lat_deg, lon = home.lon_deg)]
    Home {
        /// The home given.
        home: LatLon,
        /// Why not.
        source: tramline_core::runner::RunnerError,
    },
    /// A mission item the mission protocol refuses (0-based index, MAVLink's reason).
    #[error("mission item {index}: refused ({result:?})")]
    Item {
        /// The item's index.
        index: usize,
        /// Why.
        result: MavMissionResult,
    },
}

/// Manual input: forward and turn in −1..1, and when it came (wall).
#[derive(Debug, Clone, Copy)]
struct Sticks {
    forward: f64,
    turn: f64,
    wall_s: f64,
}

/// Manual input older than this stops the robot, seconds (wall).
pub const STICK_TIMEOUT_S: f64 = 0.5;

/// The motor failsafe for unacknowledged commands clears this long after the last failure,
/// seconds (robot time).
pub const MOTOR_RECOVERY_S: f64 = 2.0;

/// The vehicle.
#[derive(Debug)]
pub struct Vehicle {
    /// The parameters and their file.
    pub(super) params: Parameters,
    /// The one step: the autopilot, the mission's execution, home.
    runner: MissionRunner,
    pub(super) mission: MissionProtocol,
    pub(super) mode: Mode,
    pub(super) armed: bool,
    pub(super) last_fix: Option<(GpsFix, f64)>,
    pub(super) last_compass: Option<(CompassReading, f64)>,
    pub(super) motors_ok: bool,
    last_out: Option<AutopilotOutput>,
    last_input: Option<RunnerInput>,
    /// The estimate has been there once (before it, "no estimate" is the runner's wait for
    /// the first samples, not a sensor failsafe).
    pub(super) had_estimate: bool,
    pub(super) wheels: WheelCommand,
    sticks: Option<Sticks>,
    guided: Option<LatLon>,
    /// `--auto-start`: arm and enter AUTO at the first control step (see
    /// [`Vehicle::auto_start`]).
    auto_start: bool,
    telemetry: Telemetry,
    gcs_heartbeat_wall_s: Option<f64>,
    /// The failsafes (see [`super::failsafe`] and `docs/run.md`).
    pub(super) fs: Failsafes,
    /// The geofence: the mission's `.plan`'s, or uploaded with `MAV_MISSION_TYPE_FENCE`
    /// (enforced with `FENCE_ENABLE`).
    pub(super) fence: Fence,
    /// The geofence's items for the mission protocol (uploads and downloads of type FENCE).
    fence_items: MissionProtocol,
    pub(super) now: Now,
    /// Frames decoded and skipped on all links (for SYS_STATUS drop rate).
    comm_errors: u64,
    /// The flight log, for SYS_STATUS: `None` when nothing is recorded, else whether it has
    /// dropped nothing ([`Vehicle::set_logging`]).
    logging: Option<bool>,
    /// The stored mission and the vehicle's state across restarts, and their writes.
    files: StateFiles,
    /// Home as configured (`--home`, robot.toml), before a ground station or a mission moved it.
    cfg_home: LatLon,
    /// The compass swing in progress (`MAV_CMD_DO_START_MAG_CAL`).
    pub(super) swing: Option<super::swing::SwingRun>,
    /// Held for lost sensors: the mode to resume when they are back (see [`Vehicle::control`]).
    pub(super) sensor_hold: Option<Mode>,
    /// The motor controller as last reported (see [`Vehicle::set_motor_status`]).
    pub(super) motor_status: Option<RoboteqStatus>,
    /// The id of the last multi-chunk STATUSTEXT.
    text_id: u16,
    /// MAVLink FTP: the parameters' `param.pck` and the flight logs.
    ftp: super::ftp::FtpServer,
}

pub(super) fn rank(q: FixQuality) -> u8 {
    match q {
        FixQuality::RtkFixed => 4,
        FixQuality::RtkFloat => 3,
        FixQuality::Dgps => 2,
        FixQuality::Gps | FixQuality::Pps | FixQuality::Simulation => 1,
        _ => 0,
    }
}

pub(super) fn quality_name(rank: u8) -> &'static str {
    match rank {
        4 => "RTK fixed",
        3 => "RTK float",
        2 => "DGPS",
        _ => "GPS",
    }
}

pub(super) fn required_rank(param: f32) -> u8 {
    match param as i64 {
        4 => 4,
        5 => 3,
        2 | 3 => 2,
        _ => 1,
    }
}

impl Vehicle {
    /// A vehicle with `params` (stored to `store` on every change when given).
    ///
    /// # Errors
    ///
    /// When the parameters give a configuration the autopilot refuses, or home is invalid.
    pub fn new(
        cfg: VehicleConfig,
        params: Params,
        store: Option<ParamStore>,
    ) -> Result<Self, VehicleError> {
        let config = params.to_runner_config(&cfg.autopilot)?;
        let runner = MissionRunner::new(config, cfg.home).map_err(|source| VehicleError::Home {
            home: cfg.home,
            source,
        })?;
        Ok(Self {
            params: Parameters::new(params, store, cfg.autopilot),
            runner,
            mission: MissionProtocol::default(),
            mode: Mode::Hold,
            armed: false,
            last_fix: None,
            last_compass: None,
            motors_ok: false,
            last_out: None,
            last_input: None,
            had_estimate: false,
            wheels: WheelCommand::STOP,
            sticks: None,
            guided: None,
            auto_start: false,
            telemetry: Telemetry::new(cfg.version),
            gcs_heartbeat_wall_s: None,
            fs: Failsafes::default(),
            fence: Fence::default(),
            fence_items: MissionProtocol::new(super::mission::FENCE),
            now: Now::default(),
            comm_errors: 0,
            logging: None,
            files: StateFiles::default(),
            cfg_home: cfg.home,
            swing: None,
            sensor_hold: None,
            motor_status: None,
            text_id: 0,
            ftp: super::ftp::FtpServer::default(),
        })
    }

    /// Hands the state files' writes to the caller ([`Vehicle::take_saves`]) instead of
    /// writing them in the call that changed them: the run loop gives them to its persistence
    /// thread, so that no control step waits for a disk.
    pub fn defer_saves(&mut self) {
        self.files.defer();
    }

    /// The saves waiting for the caller, in order (empty unless [`Vehicle::defer_saves`]).
    pub fn take_saves(&mut self) -> Vec<Save> {
        self.files.take()
    }

    /// Keeps the stored mission (and geofence) in `path`, written on every change.
    pub fn set_mission_file(&mut self, path: std::path::PathBuf) {
        self.files.set_mission_file(path);
    }

    /// Keeps the mission's current item and a ground station's home in `path` across
    /// restarts (written when they change; see [`Vehicle::restore_state`]).
    pub fn set_state_file(&mut self, path: std::path::PathBuf) {
        self.files.set_state_file(path);
    }

    /// A save: deferred, or performed now with its messages into `out`.
    fn save(&mut self, s: Save, out: &mut Vec<Out>) {
        self.files.save(s, out);
    }

    /// Frames decoded and skipped on all links so far (SYS_STATUS's `errors_comm`).
    pub fn set_comm_errors(&mut self, n: u64) {
        self.comm_errors = n;
    }

    /// The folder MAVLink FTP serves as `logs/` (the flight logs; none: no `logs/`).
    pub fn set_ftp_logs(&mut self, dir: Option<std::path::PathBuf>) {
        self.ftp = super::ftp::FtpServer::new(dir);
    }

    /// How many FTP frames still wait for the link of the next message (its paced backlog,
    /// [`super::link::Router::bulk_waiting`]): a repeated burst read is not answered twice
    /// while its packets are on their way.
    pub fn set_ftp_waiting(&mut self, waiting: usize) {
        self.ftp.set_waiting(waiting);
    }

    /// What SYS_STATUS says of the flight log: `None` when there is none, `Some(healthy)`.
    pub fn set_logging(&mut self, logging: Option<bool>) {
        self.logging = logging;
    }

    /// The mode.
    pub fn mode(&self) -> Mode {
        self.mode
    }

    /// True when armed.
    pub fn armed(&self) -> bool {
        self.armed
    }

    /// The stored mission items.
    pub fn items(&self) -> &[Item] {
        self.mission.items()
    }

    /// The parameters.
    pub fn params(&self) -> &Params {
        self.params.values()
    }

    /// Home.
    pub fn home(&self) -> LatLon {
        self.runner.home()
    }

    /// The mission runner (read-only: the flight log records its state).
    pub fn runner(&self) -> &MissionRunner {
        &self.runner
    }

    /// The autopilot (read-only).
    pub fn autopilot(&self) -> &Autopilot {
        self.runner.autopilot()
    }

    /// `--auto-start`: at the first control step the vehicle arms (without the pre-arm checks
    /// of the first samples: the mission runner waits for the first estimate itself, as
    /// `tramline sim` does, so that the worlds line up step for step) and enters AUTO on the
    /// loaded mission, with no ground station.
    pub fn auto_start(&mut self) {
        self.auto_start = true;
    }

    /// The last autopilot output.
    pub fn last_output(&self) -> Option<&AutopilotOutput> {
        self.last_out.as_ref()
    }

    /// The wheel command last returned by [`Vehicle::control`].
    pub fn wheels(&self) -> WheelCommand {
        self.wheels
    }

    /// The current mission item (MISSION_CURRENT's `seq`).
    pub fn current_item(&self) -> u16 {
        self.runner.current()
    }

    /// True once the mission's last item is done.
    pub fn mission_complete(&self) -> bool {
        self.runner.complete()
    }

    /// The estimated position.
    pub fn position(&self) -> Option<LatLon> {
        self.runner.position()
    }

    /// The failsafes: which are active, and their event record (the flight log reads it).
    pub fn failsafes(&self) -> &Failsafes {
        &self.fs
    }

    /// The geofence (enforced when `FENCE_ENABLE` is 1).
    pub fn fence(&self) -> &Fence {
        &self.fence
    }

    /// Sets the geofence (from the mission's `.plan`); it is saved with the mission, and a
    /// ground station downloads it as `MAV_MISSION_TYPE_FENCE` items.
    pub fn set_fence(&mut self, fence: Fence) {
        // The items of a valid fence pass their own checks.
        let _ = self.fence_items.load(super::plan::fence_to_items(&fence));
        self.fence = fence;
    }

    /// Stores a mission from a file at start.
    ///
    /// # Errors
    ///
    /// The first bad item's index and reason.
    pub fn load_mission(&mut self, items: Vec<Item>) -> Result<(), VehicleError> {
        self.mission
            .load(items)
            .map_err(|(index, result)| VehicleError::Item { index, result })?;
        self.runner.set_items(self.mission.items().to_vec());
        Ok(())
    }

    fn mission_state(&self) -> MissionState {
        if self.mission.items().len() <= 1 {
            MissionState::MISSION_STATE_NO_MISSION
        } else if self.runner.complete() {
            MissionState::MISSION_STATE_COMPLETE
        } else if self.mode == Mode::Auto && self.armed {
            MissionState::MISSION_STATE_ACTIVE
        } else if self.runner.started() {
            MissionState::MISSION_STATE_PAUSED
        } else {
            MissionState::MISSION_STATE_NOT_STARTED
        }
    }

    // ----- messages in -----------------------------------------------------------------------

    /// One message from `peer`. Answers go to `peer`'s link, events to every link.
    pub fn handle(&mut self, now: Now, peer: Peer, msg: &MavMessage, out: &mut Vec<Out>) {
        let mode = self.mode;
        self.handle_inner(now, peer, msg, out);
        // The operator chose another mode: the fence failsafe has been answered.
        if self.mode != mode && self.fs.is_active(Which::Fence) {
            self.clear_failsafe(Which::Fence, "Fence: mode changed by the operator", out);
        }
    }

    fn handle_inner(&mut self, now: Now, peer: Peer, msg: &MavMessage, out: &mut Vec<Out>) {
        self.now = now;
        use ::mavlink::Message as _;
        if let Some(sys) = msg.target_system_id()
            && sys != 0
            && sys != SYSTEM_ID
        {
            return;
        }
        if let Some(comp) = msg.target_component_id()
            && comp != 0
            && comp != super::COMPONENT_ID
        {
            return;
        }
        match msg {
            MavMessage::HEARTBEAT(h) if h.mavtype == MavType::MAV_TYPE_GCS => {
                self.gcs_heartbeat_wall_s = Some(now.wall_s);
                if self.fs.is_active(Which::Gcs) {
                    self.clear_failsafe(Which::Gcs, "GCS heartbeat back", out);
                }
            }
            MavMessage::COMMAND_LONG(c) => {
                let p = [
                    c.param1, c.param2, c.param3, c.param4, c.param5, c.param6, c.param7,
                ];
                let mut then = Vec::new();
                let r = self.command(c.command, p, None, Dest::Link(peer.link), &mut then);
                // The ACK first, then what the command sends (REQUEST_MESSAGE's message).
                self.ack(peer, c.command, r, out);
                out.append(&mut then);
            }
            MavMessage::COMMAND_INT(c) => {
                let pos = (f64::from(c.x) * 1e-7, f64::from(c.y) * 1e-7);
                let p = [
                    c.param1,
                    c.param2,
                    c.param3,
                    c.param4,
                    f32::NAN,
                    f32::NAN,
                    c.z,
                ];
                let mut then = Vec::new();
                let r = self.command(c.command, p, Some(pos), Dest::Link(peer.link), &mut then);
                self.ack(peer, c.command, r, out);
                out.append(&mut then);
            }
            MavMessage::SET_MODE(m) => {
                if let Some(mode) = Mode::from_number(m.custom_mode) {
                    let _ = self.set_mode(mode, out);
                }
            }
            MavMessage::PARAM_REQUEST_LIST(_) => {
                out.extend(self.params.list(Dest::Link(peer.link)));
            }
            MavMessage::PARAM_REQUEST_READ(r) => {
                out.extend(self.params.read(
                    r.param_index,
                    &text(&r.param_id),
                    Dest::Link(peer.link),
                ));
            }
            MavMessage::PARAM_SET(s) => self.param_set(&text(&s.param_id), s.param_value, out),
            MavMessage::MISSION_COUNT(d) => {
                let start = out.len();
                let c = self.list(d.mission_type).on_count(now.wall_s, peer, d, out);
                self.list_changed(d.mission_type, c, start, out);
            }
            MavMessage::MISSION_ITEM_INT(d) => {
                let item = super::mission::item_from_int(d);
                let start = out.len();
                let c =
                    self.list(d.mission_type)
                        .on_item(now.wall_s, peer, item, d.mission_type, out);
                self.list_changed(d.mission_type, c, start, out);
            }
            MavMessage::MISSION_ITEM(d) => {
                let item = super::mission::item_from_float(d);
                let start = out.len();
                let c =
                    self.list(d.mission_type)
                        .on_item(now.wall_s, peer, item, d.mission_type, out);
                self.list_changed(d.mission_type, c, start, out);
            }
            MavMessage::MISSION_REQUEST_LIST(d) => {
                self.list(d.mission_type)
                    .on_request_list(peer, d.mission_type, out);
            }
            MavMessage::MISSION_REQUEST_INT(d) => {
                self.list(d.mission_type)
                    .on_request(peer, d.seq, d.mission_type, out);
            }
            MavMessage::MISSION_REQUEST(d) => {
                self.list(d.mission_type)
                    .on_request(peer, d.seq, d.mission_type, out);
            }
            MavMessage::MISSION_CLEAR_ALL(d) => {
                let start = out.len();
                let c = self
                    .list(d.mission_type)
                    .on_clear(peer, d.mission_type, out);
                self.list_changed(d.mission_type, c, start, out);
            }
            MavMessage::MISSION_SET_CURRENT(d) if self.set_current(d.seq) => {
                out.push(out_all(self.mission_current()));
            }
            MavMessage::MISSION_ACK(_) => {}
            MavMessage::FILE_TRANSFER_PROTOCOL(f) => {
                let req = super::ftp::Packet::parse(&f.payload);
                let params = self.params.values();
                let replies = self
                    .ftp
                    .handle(now.wall_s, peer, &req, &|i| params.at(i).unwrap_or(0.0));
                out.extend(replies.into_iter().map(|r| Out {
                    to: Dest::Link(peer.link),
                    msg: MavMessage::FILE_TRANSFER_PROTOCOL(FILE_TRANSFER_PROTOCOL_DATA {
                        target_network: 0,
                        target_system: peer.system,
                        target_component: peer.component,
                        payload: r.encode(),
                    }),
                }));
            }
            MavMessage::MANUAL_CONTROL(m) => {
                let ok = |v: i16| (-1000..=1000).contains(&v);
                if ok(m.x) && ok(m.r) {
                    self.sticks = Some(Sticks {
                        forward: f64::from(m.x) / 1000.0,
                        turn: f64::from(m.r) / 1000.0,
                        wall_s: now.wall_s,
                    });
                }
            }
            MavMessage::RC_CHANNELS_OVERRIDE(rc) => {
                // Rover's defaults: channel 1 steering, channel 3 throttle, 1500 µs centre.
                let norm = |v: u16| (f64::from(v) - 1500.0) / 500.0;
                let ok = |v: u16| (1000..=2000).contains(&v);
                if ok(rc.chan1_raw) && ok(rc.chan3_raw) {
                    self.sticks = Some(Sticks {
                        forward: norm(rc.chan3_raw),
                        turn: norm(rc.chan1_raw),
                        wall_s: now.wall_s,
                    });
                }
            }
            MavMessage::SET_POSITION_TARGET_GLOBAL_INT(t) => {
                let lat = f64::from(t.lat_int) * 1e-7;
                let lon = f64::from(t.lon_int) * 1e-7;
                if self.mode == Mode::Guided
                    && let Ok(p) = LatLon::new(lat, lon)
                {
                    self.go_to(p);
                }
            }
            _ => {}
        }
    }

    fn ack(&self, peer: Peer, command: MavCmd, result: MavResult, out: &mut Vec<Out>) {
        out.push(Out {
            to: Dest::Link(peer.link),
            msg: MavMessage::COMMAND_ACK(COMMAND_ACK_DATA {
                command,
                result,
                progress: 0,
                result_param2: 0,
                target_system: peer.system,
                target_component: peer.component,
            }),
        });
    }

    /// The list a mission-protocol message of `mission_type` is for: the geofence's items, or
    /// the mission (which answers other types, e.g. rally points, as unsupported).
    fn list(&mut self, mission_type: super::dialect::MavMissionType) -> &mut MissionProtocol {
        if mission_type == FENCE {
            &mut self.fence_items
        } else {
            &mut self.mission
        }
    }

    /// A mission or fence list changed by the messages that put `out[start..]`: a replaced list
    /// is saved, and its MISSION_ACK there goes out only once the save is durable (with
    /// `MAV_MISSION_ERROR` and a STATUSTEXT if it fails).
    fn list_changed(
        &mut self,
        mission_type: super::dialect::MavMissionType,
        c: Change,
        start: usize,
        out: &mut Vec<Out>,
    ) {
        if c != Change::Replaced {
            return;
        }
        let mut said = None;
        let what = if mission_type == FENCE {
            said = Some(self.fence_changed());
            "fence"
        } else {
            // In AUTO the new mission starts at once, from where the robot is.
            self.runner.set_items(self.mission.items().to_vec());
            out.push(out_all(self.mission_current()));
            "mission"
        };
        let Some(mut save) = self.mission_save() else {
            out.extend(said);
            return;
        };
        // The acknowledgement waits for the write.
        let mut k = start;
        while k < out.len() {
            if matches!(out[k].msg, MavMessage::MISSION_ACK(_)) {
                save.then.push(out.remove(k));
            } else {
                k += 1;
            }
        }
        save.failed = save
            .then
            .iter()
            .map(|o| {
                let mut o = o.clone();
                if let MavMessage::MISSION_ACK(a) = &mut o.msg {
                    a.mavtype = MavMissionResult::MAV_MISSION_ERROR;
                }
                o
            })
            .collect();
        save.failed.push(statustext(
            MavSeverity::MAV_SEVERITY_ERROR,
            &format!("{what} not saved"),
        ));
        // "Fence: N zones stored" is true once the write is: it follows the acknowledgement.
        save.then.extend(said);
        save.what = what;
        self.save(save, out);
    }

    /// A fence upload or clear finished: the fence is its items' (checked whole by the
    /// protocol before it accepted them), saved with the mission.
    /// Returns the STATUSTEXT that says so.
    fn fence_changed(&mut self) -> Out {
        self.fence = super::plan::fence_from_items(self.fence_items.items()).unwrap_or_default();
        let n = self.fence.zones.len();
        statustext(
            MavSeverity::MAV_SEVERITY_INFO,
            &if n == 0 {
                "Fence cleared".to_string()
            } else {
                format!("Fence: {n} zone{} stored", if n == 1 { "" } else { "s" })
            },
        )
    }

    /// The save of the stored mission (and fence); `None` without a mission file.
    fn mission_save(&self) -> Option<Save> {
        self.files
            .mission_save(self.mission.items(), &self.fence, self.home())
    }

    /// Writes the stored mission to its file ([`Vehicle::set_mission_file`]) now (removes the file when the
    /// mission is empty).
    ///
    /// # Errors
    ///
    /// The I/O error.
    pub fn save_mission(&self) -> std::io::Result<()> {
        self.mission_save().map_or(Ok(()), |s| s.write())
    }

    /// Reads a mission stored by [`Vehicle::save_mission`] (see [`crate::persist`]): missing,
    /// loaded, loaded without a check (a plan copied in by hand), or refused and moved aside
    /// to `mission.plan.bad-N`.
    ///
    /// # Errors
    ///
    /// An I/O error reading the file or moving it aside.
    pub fn read_mission_file(
        path: &std::path::Path,
    ) -> std::io::Result<crate::persist::Outcome<Vec<Item>>> {
        crate::persist::load(path, crate::persist::Format::Json, super::plan::parse_plan)
    }

    fn state_key(&self) -> StateKey {
        StateKey {
            current: self.runner.current(),
            done: self.runner.complete(),
            home: (self.home() != self.cfg_home).then_some(self.home()),
        }
    }

    /// Writes the state file when the current item, completion or home changed.
    fn save_state_if_changed(&mut self, out: &mut Vec<Out>) {
        let key = self.state_key();
        if let Some(s) = self.files.state_if_changed(key, self.mission.items()) {
            self.save(s, out);
        }
    }

    /// Reads the state file ([`Vehicle::set_state_file`]) after the mission is loaded: the current item comes back
    /// when the state was saved for this same mission (its CRC matches) and it was not done,
    /// so AUTO resumes there; a home moved by a ground station or a mission comes back too.
    /// Returns a warning for the operator when the file was refused (then moved aside to
    /// `vehicle.state.bad-N`; the flag is true) or had no check line (false).
    ///
    /// # Errors
    ///
    /// An I/O error reading the file or moving it aside.
    pub fn restore_state(&mut self) -> std::io::Result<Option<(String, bool)>> {
        let Some(outcome) = self.files.load_state()? else {
            return Ok(None);
        };
        let refused = matches!(outcome, crate::persist::Outcome::Refused(_));
        let warning = outcome.warning().map(|w| (w.to_string(), refused));
        if let Some(st) = outcome.value() {
            if let Some(h) = st.home {
                self.runner.set_home(h);
            }
            let n = self.mission.items().len();
            if st.mission_id.as_deref()
                == Some(state_files::mission_id(self.mission.items()).as_str())
                && !st.done
                && let Some(c) = st.current
                && c >= 1
                && usize::from(c) < n
                && self.runner.set_current(c).is_ok()
            {
                tracing::info!("resuming the stored mission at item {c}");
            }
        }
        self.files.mark_saved(self.state_key());
        Ok(warning)
    }

    fn set_current(&mut self, seq: u16) -> bool {
        // In AUTO the leg to the item starts at the next step, from where the robot is.
        self.runner.set_current(seq).is_ok()
    }

    /// The commands this vehicle does; everything else is `MAV_RESULT_UNSUPPORTED`.
    ///
    /// | command | result |
    /// |---|---|
    /// | `COMPONENT_ARM_DISARM` (400) | param1 1 arm (pre-arm checks unless param2 = 21196), 0 disarm |
    /// | `DO_SET_MODE` (176) | param2 = Rover mode number |
    /// | `MISSION_START` (300) | AUTO from item param1 (if ≥ 1) |
    /// | `DO_SET_MISSION_CURRENT` (224) | param1 = item |
    /// | `NAV_RETURN_TO_LAUNCH` (20) | RTL |
    /// | `DO_REPOSITION` (192) | GUIDED to param5/param6 (x/y of COMMAND_INT) |
    /// | `DO_CHANGE_SPEED` (178) | param2 = m/s |
    /// | `DO_SET_HOME` (179) | param1 1 here, else param5/param6 |
    /// | `SET_MESSAGE_INTERVAL` (511) | param1 message id, param2 µs |
    /// | `REQUEST_MESSAGE` (512) | param1 message id: sent once |
    /// | `REQUEST_AUTOPILOT_CAPABILITIES` (520), `GET_HOME_POSITION` (410) | the message |
    /// | `DO_START_MAG_CAL` (42424) | the compass swing (armed only; see [`super::swing`]) |
    pub fn command(
        &mut self,
        cmd: MavCmd,
        p: [f32; 7],
        pos: Option<(f64, f64)>,
        reply: Dest,
        out: &mut Vec<Out>,
    ) -> MavResult {
        use MavCmd as C;
        use MavResult as R;
        let position = || -> Option<LatLon> {
            let (lat, lon) = pos.unwrap_or((f64::from(p[4]), f64::from(p[5])));
            LatLon::new(lat, lon).ok()
        };
        match cmd {
            C::MAV_CMD_COMPONENT_ARM_DISARM => {
                if p[0] == 1.0 {
                    self.arm(p[1] == FORCE_ARM, out)
                } else if p[0] == 0.0 {
                    if self.armed {
                        out.push(statustext(MavSeverity::MAV_SEVERITY_INFO, "Disarmed"));
                    }
                    self.cancel_swing(out);
                    self.armed = false;
                    // Latched failsafes end with the run.
                    for w in [
                        Which::Gcs,
                        Which::Motors,
                        Which::BatteryLow,
                        Which::BatteryCritical,
                        Which::Fence,
                    ] {
                        if self.fs.is_active(w) {
                            self.clear_failsafe(w, "Disarmed: failsafe cleared", out);
                        }
                    }
                    self.fs.motor_resume = None;
                    R::MAV_RESULT_ACCEPTED
                } else {
                    R::MAV_RESULT_DENIED
                }
            }
            C::MAV_CMD_DO_SET_MODE => {
                let custom = p[1];
                if !(custom.is_finite() && custom >= 0.0 && custom.fract() == 0.0) {
                    return R::MAV_RESULT_DENIED;
                }
                match Mode::from_number(custom as u32) {
                    Some(m) => self.set_mode(m, out),
                    None => R::MAV_RESULT_DENIED,
                }
            }
            C::MAV_CMD_MISSION_START => {
                if self.mission.items().len() <= 1 {
                    return R::MAV_RESULT_FAILED;
                }
                if p[0] >= 1.0 && p[0].is_finite() {
                    let _ = self.set_current(p[0] as u16);
                }
                self.set_mode(Mode::Auto, out)
            }
            C::MAV_CMD_DO_SET_MISSION_CURRENT => {
                if !(p[0].is_finite() && p[0] >= 0.0 && p[0] < 65536.0) {
                    return R::MAV_RESULT_DENIED;
                }
                if self.set_current(p[0] as u16) {
                    out.push(out_all(self.mission_current()));
                    R::MAV_RESULT_ACCEPTED
                } else {
                    R::MAV_RESULT_DENIED
                }
            }
            C::MAV_CMD_NAV_RETURN_TO_LAUNCH => self.set_mode(Mode::Rtl, out),
            C::MAV_CMD_DO_REPOSITION => match position() {
                Some(target) if self.armed => {
                    if self.mode != Mode::Guided {
                        let r = self.set_mode(Mode::Guided, out);
                        if r != R::MAV_RESULT_ACCEPTED {
                            return r;
                        }
                    }
                    self.go_to(target);
                    R::MAV_RESULT_ACCEPTED
                }
                Some(_) => R::MAV_RESULT_TEMPORARILY_REJECTED,
                None => R::MAV_RESULT_DENIED,
            },
            C::MAV_CMD_DO_CHANGE_SPEED => {
                let v = f64::from(p[1]);
                let speed = if v > 0.0 {
                    Some(v)
                } else if v == -2.0 || v == 0.0 {
                    None
                } else {
                    return R::MAV_RESULT_DENIED;
                };
                match self.runner.set_speed(speed) {
                    Ok(Some(used)) if used < v => {
                        out.push(statustext(
                            MavSeverity::MAV_SEVERITY_WARNING,
                            &format!("Speed {v:.2} m/s capped to {used:.2} m/s"),
                        ));
                        R::MAV_RESULT_ACCEPTED
                    }
                    Ok(_) => R::MAV_RESULT_ACCEPTED,
                    Err(_) => R::MAV_RESULT_DENIED,
                }
            }
            C::MAV_CMD_DO_SET_HOME => {
                let p = if p[0] == 1.0 {
                    self.position()
                } else {
                    position()
                };
                match p {
                    Some(h) => {
                        self.runner.set_home(h);
                        out.push(out_all(self.home_position()));
                        R::MAV_RESULT_ACCEPTED
                    }
                    None => R::MAV_RESULT_DENIED,
                }
            }
            C::MAV_CMD_SET_MESSAGE_INTERVAL => {
                let id = p[0];
                if !(id.is_finite() && id >= 0.0 && id.fract() == 0.0) {
                    return R::MAV_RESULT_DENIED;
                }
                if self
                    .telemetry
                    .rates
                    .set_interval(id as u32, p[1], self.now.wall_s)
                {
                    R::MAV_RESULT_ACCEPTED
                } else {
                    R::MAV_RESULT_DENIED
                }
            }
            C::MAV_CMD_REQUEST_MESSAGE => {
                let id = p[0];
                if !(id.is_finite() && id >= 0.0 && id.fract() == 0.0) {
                    return R::MAV_RESULT_DENIED;
                }
                match self.build(id as u32) {
                    Some(m) => {
                        out.push(Out { to: reply, msg: m });
                        R::MAV_RESULT_ACCEPTED
                    }
                    None => R::MAV_RESULT_DENIED,
                }
            }
            C::MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES => {
                out.push(Out {
                    to: reply,
                    msg: telemetry::autopilot_version(self.telemetry.version),
                });
                R::MAV_RESULT_ACCEPTED
            }
            C::MAV_CMD_GET_HOME_POSITION => {
                out.push(Out {
                    to: reply,
                    msg: self.home_position(),
                });
                R::MAV_RESULT_ACCEPTED
            }
            C::MAV_CMD_DO_START_MAG_CAL => self.start_swing(out),
            _ => R::MAV_RESULT_UNSUPPORTED,
        }
    }

    /// GUIDED: drive to `target` (the leg is set at the next control step).
    fn go_to(&mut self, target: LatLon) {
        // A ground station streaming the same target does not restart the leg (the runner
        // starts a leg only when the target changes).
        self.guided = Some(target);
    }

    fn prearm_failure(&self) -> Option<String> {
        self.sensor_prearm_failure()
            .map(str::to_string)
            .or_else(|| self.device_prearm_failure())
            .or_else(|| self.fence_refusal().map(|w| format!("PreArm: {w}")))
    }

    fn sensor_prearm_failure(&self) -> Option<&'static str> {
        let t = self.now.sim_s;
        let cfg = &self.runner.config().autopilot;
        let need = required_rank(self.params.get("TL_ARM_FIX"));
        match self.last_fix {
            Some((f, at)) if t - at <= cfg.gps_timeout_s && rank(f.quality) >= need => {}
            Some((_, at)) if t - at <= cfg.gps_timeout_s => {
                return Some("PreArm: GPS fix quality too low");
            }
            _ => return Some("PreArm: no GPS fix"),
        }
        match self.last_compass {
            Some((c, at)) if c.valid && t - at <= cfg.compass_timeout_s => {}
            _ => return Some("PreArm: compass not valid"),
        }
        if !self.motors_ok {
            return Some("PreArm: motor controller not answering");
        }
        if self.position().is_none() {
            return Some("PreArm: waiting for position estimate");
        }
        None
    }

    fn arm(&mut self, force: bool, out: &mut Vec<Out>) -> MavResult {
        if self.armed {
            return MavResult::MAV_RESULT_ACCEPTED;
        }
        if !force
            && self.params.get("ARMING_CHECK") != 0.0
            && let Some(why) = self.prearm_failure()
        {
            out.push(statustext(MavSeverity::MAV_SEVERITY_CRITICAL, &why));
            return MavResult::MAV_RESULT_FAILED;
        }
        self.armed = true;
        out.push(statustext(MavSeverity::MAV_SEVERITY_INFO, "Armed"));
        MavResult::MAV_RESULT_ACCEPTED
    }

    pub(super) fn set_mode(&mut self, mode: Mode, out: &mut Vec<Out>) -> MavResult {
        if mode == Mode::Auto && self.mission.items().len() <= 1 {
            out.push(statustext(
                MavSeverity::MAV_SEVERITY_WARNING,
                "AUTO: no mission",
            ));
            return MavResult::MAV_RESULT_FAILED;
        }
        if mode == Mode::Auto
            && self.mode != Mode::Auto
            && let Some(why) = self.fence_refusal()
        {
            out.push(statustext(
                MavSeverity::MAV_SEVERITY_CRITICAL,
                &format!("AUTO: {why}"),
            ));
            return MavResult::MAV_RESULT_FAILED;
        }
        if mode == self.mode {
            return MavResult::MAV_RESULT_ACCEPTED;
        }
        self.cancel_swing(out);
        if mode == Mode::Guided {
            // Stay where we are until a target comes.
            self.guided = None;
        }
        // A speed set by a command lasts until the mode changes; resuming a mission after a
        // sensor hold keeps the mission's own.
        let sensor_resume = self.mode == Mode::Hold && self.sensor_hold.is_some();
        if !(mode == Mode::Auto && sensor_resume) {
            let _ = self.runner.set_speed(None);
        }
        self.mode = mode;
        out.push(statustext(
            MavSeverity::MAV_SEVERITY_INFO,
            &format!("Mode {}", mode.name()),
        ));
        out.push(out_all(self.heartbeat()));
        MavResult::MAV_RESULT_ACCEPTED
    }

    fn param_set(&mut self, name: &str, value: f32, out: &mut Vec<Out>) {
        let set = self.params.set(name, value);
        if let Some(cfg) = set.config
            && let Err(e) = self.runner.set_config(cfg)
        {
            out.push(statustext(
                MavSeverity::MAV_SEVERITY_ERROR,
                &format!("{name}: {e}"),
            ));
        }
        out.extend(set.notes);
        match set.confirm {
            Confirm::Send(value) => out.extend(value),
            Confirm::Save(save) => self.save(save, out),
        }
    }

    // ----- control -----------------------------------------------------------------------------

    /// The 10 Hz step: the samples that arrived since the last one, whether the motor
    /// controller answers, and the time. The failsafes look first, at these samples, the
    /// devices and the last step's estimate (a mode they change applies to this step); then the
    /// mission runner steps with the directive the mode gives ([`Vehicle::directive`]), and
    /// its wheel command is returned, to be sent as it is.
    pub fn control(
        &mut self,
        now: Now,
        gps: Option<GpsFix>,
        compass: Option<CompassReading>,
        motors_ok: bool,
        out: &mut Vec<Out>,
    ) -> WheelCommand {
        self.now = now;
        self.motors_ok = motors_ok;
        if let Some(f) = gps {
            self.last_fix = Some((f, now.sim_s));
        }
        if let Some(c) = compass {
            self.last_compass = Some((c, now.sim_s));
        }
        if std::mem::take(&mut self.auto_start) {
            self.start_automatically(out);
        }
        if let Some(o) = self.last_out {
            self.sensor_failsafe(&o, compass, out);
            self.fence_failsafe(&o, out);
        }
        self.device_failsafes(out);
        let input = RunnerInput {
            time_s: now.sim_s,
            gps,
            compass,
            directive: self.directive(now),
        };
        let step = self.runner.step(&input);
        self.had_estimate |= step.autopilot.estimate.is_some();
        self.last_out = Some(step.autopilot);
        self.last_input = Some(input);
        if self.swing.is_some() {
            self.swing_step(&step, out);
        }
        for e in &step.events {
            self.runner_event(e, out);
        }
        self.wheels = step.wheels;
        step.wheels
    }

    /// The input of the last control step (the flight log records it).
    pub fn last_input(&self) -> Option<&RunnerInput> {
        self.last_input.as_ref()
    }

    /// `--auto-start`: arms and enters AUTO on the loaded mission.
    fn start_automatically(&mut self, out: &mut Vec<Out>) {
        if self.mission.items().len() <= 1 {
            out.push(statustext(
                MavSeverity::MAV_SEVERITY_WARNING,
                "Auto-start: no mission",
            ));
            return;
        }
        if let Some(why) = self.fence_refusal() {
            out.push(statustext(
                MavSeverity::MAV_SEVERITY_CRITICAL,
                &format!("Auto-start: {why}"),
            ));
            return;
        }
        self.armed = true;
        out.push(statustext(MavSeverity::MAV_SEVERITY_INFO, "Armed"));
        let _ = self.set_mode(Mode::Auto, out);
    }

    /// What the mode asks of the mission runner this step.
    fn directive(&self, now: Now) -> Directive {
        if !self.armed {
            return Directive::Stop;
        }
        if let Some(sw) = &self.swing {
            return sw.route.directive().unwrap_or(Directive::Stop);
        }
        match self.mode {
            // A sensor hold keeps the mission as it is, to go on when the sensors are back.
            Mode::Hold if self.sensor_hold == Some(Mode::Auto) => Directive::Pause,
            Mode::Hold => Directive::Stop,
            Mode::Manual => match self.manual_wheels(now) {
                Some(w) => Directive::Manual {
                    left_mps: w.left_mps,
                    right_mps: w.right_mps,
                },
                None => Directive::Stop,
            },
            Mode::Auto => Directive::Mission,
            Mode::Rtl => Directive::GoTo {
                target: self.home(),
            },
            Mode::Guided => self
                .guided
                .map_or(Directive::Stop, |target| Directive::GoTo { target }),
        }
    }

    /// What the ground station hears of a step's event.
    fn runner_event(&mut self, e: &RunnerEvent, out: &mut Vec<Out>) {
        let warn = |t: String| statustext(MavSeverity::MAV_SEVERITY_WARNING, &t);
        match *e {
            RunnerEvent::Reached { seq } => {
                out.push(out_all(MavMessage::MISSION_ITEM_REACHED(
                    MISSION_ITEM_REACHED_DATA { seq },
                )));
                out.push(statustext(
                    MavSeverity::MAV_SEVERITY_INFO,
                    &format!("Reached waypoint #{seq}"),
                ));
                out.push(out_all(self.mission_current()));
            }
            RunnerEvent::Complete => {
                out.push(statustext(
                    MavSeverity::MAV_SEVERITY_INFO,
                    "Mission complete",
                ));
                out.push(out_all(self.mission_current()));
            }
            RunnerEvent::HomeChanged { .. } => out.push(out_all(self.home_position())),
            RunnerEvent::NoPosition { seq } => {
                out.push(warn(format!("Skipping item #{seq}: no position")));
            }
            RunnerEvent::Unsupported { seq, command } => {
                out.push(warn(format!(
                    "Skipping item #{seq}: command {command} not supported"
                )));
            }
            RunnerEvent::SpeedCapped {
                seq,
                asked_mps,
                used_mps,
            } => out.push(warn(format!(
                "Item #{seq}: speed {asked_mps:.2} m/s capped to {used_mps:.2}"
            ))),
            RunnerEvent::Jumped {
                seq, times, repeat, ..
            } => out.push(statustext(
                MavSeverity::MAV_SEVERITY_INFO,
                &if repeat < 0 {
                    format!("Mission: {seq} Jump {times}/forever")
                } else {
                    // ArduPilot's own words (AP_Mission::increment_jump_times_run).
                    format!("Mission: {seq} Jump {times}/{repeat}")
                },
            )),
            RunnerEvent::BadJump { seq, target } => {
                out.push(warn(format!(
                    "Skipping item #{seq}: no item {target} to jump to"
                )));
            }
            RunnerEvent::AtCurrentPosition { seq } => out.push(statustext(
                MavSeverity::MAV_SEVERITY_INFO,
                &format!("Item #{seq} at 0,0: the current position"),
            )),
            RunnerEvent::LegTooLong {
                seq,
                length_m,
                max_m,
            } => {
                out.push(statustext(
                    MavSeverity::MAV_SEVERITY_CRITICAL,
                    &format!("Item #{seq}: {length_m:.0} m leg > TL_MAX_LEG {max_m:.0}"),
                ));
                let _ = self.set_mode(Mode::Hold, out);
            }
            RunnerEvent::Arrived if self.swing.is_some() => {}
            RunnerEvent::Arrived => {
                if self.mode == Mode::Rtl {
                    out.push(statustext(MavSeverity::MAV_SEVERITY_INFO, "Reached home"));
                    let _ = self.set_mode(Mode::Hold, out);
                } else if self.mode == Mode::Guided {
                    self.guided = None;
                }
            }
        }
    }

    // ----- the compass swing --------------------------------------------------------------------

    /// `MAV_CMD_DO_START_MAG_CAL`: starts the swing from here (see [`super::swing`]).
    fn start_swing(&mut self, out: &mut Vec<Out>) -> MavResult {
        if self.swing.is_some() {
            return MavResult::MAV_RESULT_TEMPORARILY_REJECTED;
        }
        if !self.armed {
            out.push(statustext(
                MavSeverity::MAV_SEVERITY_WARNING,
                "MagCal: arm first, the swing drives",
            ));
            return MavResult::MAV_RESULT_DENIED;
        }
        let timeout = self.runner.config().autopilot.gps_timeout_s;
        let rtk = self.last_fix.is_some_and(|(f, at)| {
            f.quality == FixQuality::RtkFixed && self.now.sim_s - at <= timeout
        });
        let Some(start) = self.position().filter(|_| rtk) else {
            out.push(statustext(
                MavSeverity::MAV_SEVERITY_WARNING,
                "MagCal: needs an RTK fixed position",
            ));
            return MavResult::MAV_RESULT_FAILED;
        };
        let run = match super::swing::SwingRun::new(start) {
            Ok(r) => r,
            Err(e) => {
                out.push(statustext(
                    MavSeverity::MAV_SEVERITY_ERROR,
                    &format!("MagCal: {e}"),
                ));
                return MavResult::MAV_RESULT_FAILED;
            }
        };
        let _ = self.set_mode(Mode::Guided, out);
        self.guided = None;
        out.push(statustext(
            MavSeverity::MAV_SEVERITY_INFO,
            &format!("MagCal: swing, 8 legs of {:.0} m", run.pattern.leg_length_m),
        ));
        self.swing = Some(run);
        MavResult::MAV_RESULT_ACCEPTED
    }

    fn cancel_swing(&mut self, out: &mut Vec<Out>) {
        if self.swing.take().is_some() {
            out.push(statustext(
                MavSeverity::MAV_SEVERITY_WARNING,
                "MagCal: cancelled",
            ));
        }
    }

    /// After a control step of the swing: feed the fit, move on along the octagon, and at the
    /// end fit and report.
    fn swing_step(&mut self, step: &RunnerOutput, out: &mut Vec<Out>) {
        let cfg = self.runner.config().autopilot;
        let frame = *self.runner.autopilot().frame();
        let (fix, compass, now_s) = (self.last_fix, self.last_compass, self.now.sim_s);
        let Some(run) = self.swing.as_mut() else {
            return;
        };
        run.observe(
            now_s,
            fix,
            compass,
            step.autopilot
                .estimate
                .map(|e| (e.heading_deg, e.speed_mps, e.yaw_rate_dps)),
            &frame,
            cfg.gps_lever_forward_m,
            cfg.gps_lever_right_m,
        );
        run.route.observe(step);
        if !run.route.done() {
            return;
        }
        let result = run.fit.fit();
        self.swing = None;
        match result {
            Ok(r) => {
                let m = r.model;
                for (name, v) in [
                    ("TL_DEV_A", m.a_deg),
                    ("TL_DEV_B", m.b_deg),
                    ("TL_DEV_C", m.c_deg),
                    ("TL_DEV_D", m.d_deg),
                    ("TL_DEV_E", m.e_deg),
                    ("TL_CAL_MODE", 2.0),
                ] {
                    self.param_set(name, v as f32, out);
                }
                out.push(statustext(
                    MavSeverity::MAV_SEVERITY_INFO,
                    &format!(
                        "MagCal A{:.2} B{:.2} C{:.2} D{:.2} E{:.2}",
                        m.a_deg, m.b_deg, m.c_deg, m.d_deg, m.e_deg
                    ),
                ));
                out.push(statustext(
                    MavSeverity::MAV_SEVERITY_INFO,
                    &format!(
                        "MagCal done: rms {:.2} deg, {}/8 headings, {} pts",
                        r.residual_rms_deg, r.headings, r.samples
                    ),
                ));
            }
            Err(e) => out.push(statustext(
                MavSeverity::MAV_SEVERITY_ERROR,
                &format!("MagCal failed: {e}"),
            )),
        }
        let _ = self.set_mode(Mode::Hold, out);
    }

    /// The wheel speeds the sticks ask for, while they are fresh.
    fn manual_wheels(&self, now: Now) -> Option<WheelSpeeds> {
        let max = self.runner.config().autopilot.max_wheel_speed_mps;
        let s = self
            .sticks
            .filter(|s| now.wall_s - s.wall_s <= STICK_TIMEOUT_S)?;
        let v = wide(self.params.get("TL_MAN_SPEED"));
        let clamp = |x: f64| x.clamp(-max, max);
        Some(WheelSpeeds {
            left_mps: clamp((s.forward + s.turn) * v),
            right_mps: clamp((s.forward - s.turn) * v),
        })
    }

    // ----- the devices ---------------------------------------------------------------------------

    /// A notice about the devices (a port lost or back, RoboteQ faults, an unacknowledged
    /// command, a low battery) as a STATUSTEXT to every link: INFO, WARNING or CRITICAL. A text
    /// longer than a STATUSTEXT's 50 characters goes in chunks sharing a non-zero `id`
    /// (MAVLink 2 long STATUSTEXT, which QGroundControl and MAVProxy reassemble).
    pub fn notice(&mut self, n: &Notice, out: &mut Vec<Out>) {
        let sev = match n.level {
            Level::Info => MavSeverity::MAV_SEVERITY_INFO,
            Level::Warning => MavSeverity::MAV_SEVERITY_WARNING,
            Level::Critical => MavSeverity::MAV_SEVERITY_CRITICAL,
        };
        self.send_text(sev, &n.text, out);
    }

    /// A STATUSTEXT to every link, in chunks sharing a non-zero `id` past 50 characters.
    pub(super) fn send_text(&mut self, sev: MavSeverity, text: &str, out: &mut Vec<Out>) {
        const CHUNK: usize = 50;
        let bytes = text.as_bytes();
        if bytes.len() <= CHUNK {
            out.push(statustext(sev, text));
            return;
        }
        self.text_id = self.text_id.checked_add(1).unwrap_or(1);
        let mut chunks: Vec<&[u8]> = bytes.chunks(CHUNK).collect();
        // A last chunk without a NUL tells the receiver more follows: end with an empty one.
        if bytes.len() % CHUNK == 0 {
            chunks.push(&[]);
        }
        for (seq, c) in chunks.into_iter().enumerate() {
            let mut text = [0u8; CHUNK];
            text[..c.len()].copy_from_slice(c);
            out.push(out_all(MavMessage::STATUSTEXT(STATUSTEXT_DATA {
                severity: sev,
                text: ::mavlink::types::CharArray::new(text),
                id: self.text_id,
                chunk_seq: u8::try_from(seq).unwrap_or(u8::MAX),
            })));
        }
    }

    /// The motor controller as its driver last saw it: SYS_STATUS then reports the battery
    /// voltage (`voltage_battery`, mV; the battery sensor present, and healthy unless below
    /// the low level) and the motor outputs unhealthy while the fault flags are not 0.
    pub fn set_motor_status(&mut self, s: &RoboteqStatus) {
        self.motor_status = Some(*s);
    }

    // ----- telemetry ---------------------------------------------------------------------------

    /// Streams that are due, mission re-requests, and the GCS failsafe.
    pub fn tick(&mut self, now: Now, out: &mut Vec<Out>) {
        self.now = now;
        self.save_state_if_changed(out);
        self.mission.tick(now.wall_s, out);
        self.fence_items.tick(now.wall_s, out);
        let enable = self.params.get("FS_GCS_ENABLE");
        if enable >= 1.0
            && self.armed
            && self.mode != Mode::Hold
            && !self.fs.is_active(Which::Gcs)
            && let Some(hb) = self.gcs_heartbeat_wall_s
            && now.wall_s - hb > wide(self.params.get("FS_TIMEOUT"))
        {
            let (action, text) = if enable >= 2.0 && self.mode == Mode::Auto {
                (
                    Action::Report,
                    "Failsafe: GCS lost: AUTO continues".to_string(),
                )
            } else {
                let a = Action::from_param(self.params.get("FS_ACTION"));
                (a, format!("Failsafe: GCS lost: {}", a.name()))
            };
            self.trigger(Which::Gcs, action, text, now.wall_s - hb, out);
        }
        let due = self.telemetry.rates.due(now.wall_s);
        let snapshot = self.snapshot();
        out.extend(
            due.into_iter()
                .filter_map(|id| self.telemetry.build(id, &snapshot))
                .map(out_all),
        );
    }

    /// The vehicle's state as telemetry reports it.
    fn snapshot(&self) -> Snapshot<'_> {
        let autopilot = &self.runner.config().autopilot;
        Snapshot {
            now: self.now,
            mode: self.mode,
            armed: self.armed,
            critical: self.fs.any() || self.sensor_hold.is_some(),
            last_fix: self.last_fix,
            last_compass: self.last_compass,
            gps_timeout_s: autopilot.gps_timeout_s,
            compass_timeout_s: autopilot.compass_timeout_s,
            last_out: self.last_out.as_ref(),
            estimator_failsafe: self.fs.is_active(Which::Estimator),
            motors_ok: self.motors_ok,
            motor_status: self.motor_status,
            fence_present: !self.fence.is_empty() || self.params.get("FENCE_RADIUS") > 0.0,
            fence_enabled: self.fence_enabled(),
            fence_breached: self.fs.is_active(Which::Fence),
            logging: self.logging,
            comm_errors: self.comm_errors,
            wheels: self.wheels,
            track_width_m: autopilot.track_width_m,
            max_wheel_speed_mps: autopilot.max_wheel_speed_mps,
            position: self.position(),
            home: self.home(),
            mission_items: self.mission.items().len(),
            current_item: self.runner.current(),
            mission_state: self.mission_state(),
            mission_id: self.mission.id(),
        }
    }

    /// The message `id` as it stands now, if this vehicle sends it.
    pub fn build(&self, id: u32) -> Option<MavMessage> {
        self.telemetry.build(id, &self.snapshot())
    }

    /// HEARTBEAT as ArduPilot Rover.
    pub fn heartbeat(&self) -> MavMessage {
        telemetry::heartbeat(&self.snapshot())
    }

    fn mission_current(&self) -> MavMessage {
        telemetry::mission_current(&self.snapshot())
    }

    fn home_position(&self) -> MavMessage {
        telemetry::home_position(&self.snapshot())
    }
}

/// The mission of a stored mission's waypoints (for tools); `None` without two positions.
pub fn waypoints_mission(items: &[Item]) -> Option<Mission> {
    let pts: Vec<LatLon> = items
        .iter()
        .skip(1)
        .filter(|i| i.command == NAV_WAYPOINT)
        .filter_map(|i| i.lat_lon())
        .filter_map(|(a, b)| LatLon::new(a, b).ok())
        .collect();
    Mission::from_waypoints(&pts).ok()
}
