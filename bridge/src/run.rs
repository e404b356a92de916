//! `tramline run` as a function: the companion process — links, the vehicle task and the
//! devices — from a typed configuration until `shutdown` resolves (or, with
//! [`RunConfig::exit_on_complete`], the mission is complete), returning what it did.
//!
//! ```text
//! run(config, devices, links, clock, shutdown) -> RunSummary
//! ```
//!
//! The binary (`tramline run`) turns its arguments into a [`RunConfig`], passes SIGINT and
//! SIGTERM as `shutdown` and prints the [`RunSummary`]; a test calls the same function in
//! process, with tokio's paused clock (the [`Clock`] reads tokio's time), see
//! `bridge/tests/run_in_process.rs`.
//!
//! The devices are the three drivers on the serial ports robot.toml names
//! ([`DeviceSetup::Robot`]), or, in SITL, the drivers on in-memory streams to the device
//! simulators the core plant feeds ([`DeviceSetup::SitlDrivers`], [`SimFeeder`]), or the plant
//! behind the device traits with no bytes ([`DeviceSetup::SitlDirect`], [`Sitl`]).
//!
//! One task owns the [`Vehicle`]: it waits on the control interval (10 Hz of robot time), on
//! the inbound queue the link tasks fill, on the persistence thread's reports and on
//! `shutdown`. Nothing else touches the vehicle, so there are no locks around it.

use std::future::Future;
use std::path::PathBuf;
use std::sync::Arc;
use std::sync::atomic::Ordering;

use thiserror::Error;
use tokio::sync::{mpsc, watch};
use tramline_core::autopilot::{AutopilotConfig, AutopilotError};
use tramline_core::geo::LatLon;
use tramline_core::sim::SimConfig;

use crate::clock::{CONTROL_DT_S, Clock, TickLatency};
use crate::devices::config::RobotToml;
use crate::devices::wired::{DriverDevices, DriverOptions, spawn_drivers};
use crate::devices::{DecodeStats, Devices, MotorSink};
use crate::error::{InputError, chain};
use crate::flightlog::recorder::RunRecorder;
use crate::flightlog::tap::{TapConnector, TimeFn};
use crate::flightlog::writer::Naming;
use crate::flightlog::{self, FlightLog, LogError, LogHandle, LogOptions, Rotation, Topic};
use crate::mavlink::link::{self, INBOUND_QUEUE, Inbound, LinkCtx, LinkSpec, OpenError, Router};
use crate::mavlink::mission::Item;
use crate::mavlink::params::{ParamStore, ParmFileError};
use crate::mavlink::plan;
use crate::mavlink::signing::Signing;
use crate::mavlink::vehicle::{Mode, Now, Vehicle, VehicleConfig, VehicleError};
use crate::mavlink::{Dest, Out, dialect};
use crate::persist::Outcome;
use crate::saver::Saver;
use crate::sitl::{SimFeeder, Sitl, SitlError};

/// How long a SITL tick waits for the drivers to hand over the samples just fed to the
/// simulators (wall time; bytes over in-memory streams take microseconds).
const SAMPLE_WAIT: std::time::Duration = std::time::Duration::from_millis(50);
/// How long SITL waits at start for the compass to be configured and the watchdog set.
const READY_WAIT: std::time::Duration = std::time::Duration::from_secs(5);
/// How long the drivers get at shutdown to command the stop and end.
const STOP_WAIT: std::time::Duration = std::time::Duration::from_secs(1);

/// What robot the run drives.
#[derive(Debug, Clone)]
pub enum DeviceSetup {
    /// The real GPS, HMR3000 and RoboteQ on the serial ports of a robot.toml (`--config`).
    Robot(Box<RobotToml>),
    /// SITL: the drivers ↔ the device simulators over in-memory streams (every line of the
    /// drivers runs; the default).
    SitlDrivers,
    /// SITL: the simulator behind the device traits, no bytes (`--sitl direct`).
    SitlDirect,
}

impl DeviceSetup {
    /// The SITL mode's name in the log's configuration (`None` for a real robot).
    fn sitl_name(&self) -> Option<&'static str> {
        match self {
            Self::Robot(_) => None,
            Self::SitlDrivers => Some("drivers"),
            Self::SitlDirect => Some("direct"),
        }
    }
}

/// The MAVLink links to open, whether each may install a signing key, and the signing state.
#[derive(Debug)]
pub struct Links {
    /// The links (`--mavlink`).
    pub specs: Vec<LinkSpec>,
    /// Per link: SETUP_SIGNING accepted on it.
    pub trusted: Vec<bool>,
    /// MAVLink 2 signing (docs/signing.md).
    pub signing: Signing,
}

/// The flight log's settings.
#[derive(Debug, Clone)]
pub struct LogSettings {
    /// Where the logs go (also what MAVLink FTP's `logs/` serves, recorded or not).
    pub dir: PathBuf,
    /// Write a flight log of this run (`--no-log`: false).
    pub record: bool,
    /// When a new file starts.
    pub rotation: Rotation,
    /// The robot's name in the log (robot.toml's, else "sitl").
    pub robot_id: String,
}

/// A mission to load at start (`--mission`).
#[derive(Debug, Clone)]
pub struct MissionFile {
    /// The file (attached to the log; its geofence is loaded too).
    pub path: PathBuf,
    /// Its items, item 0 home.
    pub items: Vec<Item>,
}

/// Everything `tramline run` starts from, parsed and checked.
#[derive(Debug, Clone)]
pub struct RunConfig {
    /// Home (and, in SITL, where the robot starts).
    pub home: LatLon,
    /// The simulated robot's initial true heading, degrees.
    pub heading_deg: f64,
    /// The seed of the SITL world.
    pub seed: u64,
    /// A mission to load, else the stored one.
    pub mission: Option<MissionFile>,
    /// A `.parm` file's path and text applied over the stored parameters (`--defaults`).
    pub defaults: Option<(PathBuf, String)>,
    /// Where parameters, the mission and the vehicle's state are kept across restarts.
    pub state_dir: PathBuf,
    /// The robot.toml file given (`--config`), attached to the log.
    pub config_file: Option<PathBuf>,
    /// That file as parsed, recorded in the log's configuration (also with `sitl = true`,
    /// when the devices it names are not used).
    pub robot_toml: Option<RobotToml>,
    /// The flight log.
    pub log: LogSettings,
    /// Arm and enter AUTO at the first control step (`--auto-start`).
    pub auto_start: bool,
    /// Stop once the mission is complete (`--exit-on-complete`).
    pub exit_on_complete: bool,
    /// The links' URLs as given, for the log's configuration.
    pub mavlink: Vec<String>,
}

/// Why the run ended.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Ended {
    /// `shutdown` resolved (SIGINT, SIGTERM, a test).
    Shutdown,
    /// The mission completed under [`RunConfig::exit_on_complete`].
    MissionComplete,
}

/// What a run did.
#[derive(Debug, Clone)]
pub struct RunSummary {
    /// Why it ended.
    pub ended: Ended,
    /// Control steps run.
    pub steps: u64,
    /// Robot time at the end, seconds.
    pub robot_time_s: f64,
    /// Whether the loaded mission was complete at the end.
    pub mission_complete: bool,
    /// The mission's wheel commands pinned in one number, as `report.json`'s
    /// `summary.command_digest` ([`crate::report::command_digest`]): every step from the one
    /// after which the vehicle was first in AUTO up to and including the one at which the
    /// mission completed. `None` when no mission completed.
    pub command_digest: Option<String>,
    /// MAVLink frames decoded on all links.
    pub frames_in: u64,
    /// Frames decoded and skipped (another system, bad signature, …).
    pub frames_skipped: u64,
    /// Frames dropped because the inbound queue was full.
    pub dropped_in: u64,
    /// Frames dropped because a link's outbound queue was full.
    pub dropped_out: u64,
    /// The control ticks' latency, from due to motor command sent.
    pub latency: TickLatency,
    /// The flight log's files and their message counts (none without a log).
    pub log_files: Vec<(PathBuf, u64)>,
    /// Messages the flight log dropped.
    pub log_dropped: u64,
    /// Why the flight log could not be finished, when it could not.
    pub log_error: Option<String>,
    /// What each driver decoded and refused (a robot or SITL through the drivers).
    pub device_lines: Vec<(&'static str, DecodeStats)>,
    /// The signing counters' summary, when signing was in use.
    pub signing: Option<String>,
}

/// Why a run could not start.
#[derive(Debug, Error)]
pub enum RunError {
    /// The robot.toml geometry gives an autopilot configuration that is refused.
    #[error("robot.toml")]
    Robot(#[source] AutopilotError),
    /// The stored parameters could not be read.
    #[error("reading {}", path.display())]
    ParamsRead {
        /// The parameter file.
        path: PathBuf,
        /// The cause.
        #[source]
        source: std::io::Error,
    },
    /// A line of the `--defaults` file is refused (the line and why are in the message).
    #[error("{}: {error}", path.display())]
    Defaults {
        /// The `--defaults` file.
        path: PathBuf,
        /// What is wrong with it (not a `source`: its message already has its cause).
        error: ParmFileError,
    },
    /// The parameters could not be saved.
    #[error("saving {}", path.display())]
    ParamsSave {
        /// The parameter file.
        path: PathBuf,
        /// The cause.
        #[source]
        source: std::io::Error,
    },
    /// The vehicle refused the configuration the parameters give, or home.
    #[error("setting up the vehicle")]
    Vehicle(#[source] VehicleError),
    /// The mission (`--mission`, or the stored one: `what` says which) was refused.
    #[error("{what}")]
    Mission {
        /// "--mission" or the stored mission's path.
        what: String,
        /// The cause.
        #[source]
        source: VehicleError,
    },
    /// A mission or geofence file could not be read.
    #[error(transparent)]
    Input(#[from] InputError),
    /// A state file could not be read or written.
    #[error("{what}")]
    State {
        /// Which file, and what was being done.
        what: String,
        /// The cause.
        #[source]
        source: std::io::Error,
    },
    /// The simulated robot could not be set up.
    #[error(transparent)]
    Sitl(#[from] SitlError),
    /// A link could not be opened.
    #[error("--mavlink")]
    Link(#[source] OpenError),
    /// The persistence thread could not be started.
    #[error("starting the persistence thread")]
    Saver(#[source] std::io::Error),
}

impl RunError {
    /// True when the run failed on what the user gave (a file, an argument): exit status 2.
    pub fn is_input(&self) -> bool {
        matches!(
            self,
            Self::Robot(_) | Self::Defaults { .. } | Self::Mission { .. } | Self::Input(_)
        )
    }
}

/// The autopilot configuration a robot.toml gives: the lever arm, the track width, the
/// full-command wheel speed and, when given, the command latency and the wheels' acceleration
/// limit (the compass mounting offset is taken off each reading by the
/// driver layer, before the calibration).
pub fn autopilot_for(robot: Option<&RobotToml>) -> AutopilotConfig {
    let mut c = AutopilotConfig::default();
    if let Some(r) = robot {
        c.gps_lever_forward_m = r.gps.lever_forward_m;
        c.gps_lever_right_m = r.gps.lever_right_m;
        c.track_width_m = r.robot.track_width_m;
        c.max_wheel_speed_mps = r.robot.max_speed_mps;
        c.command_latency_s = r.robot.command_latency_s;
        c.max_wheel_accel_mps2 = r.robot.max_accel_mps2;
    }
    c
}

/// systemd's service notifications for a `Type=notify` unit (`bridge/packaging/tramline.service`):
/// READY=1 once the devices and links are up, WATCHDOG=1 from the control loop at least every
/// half of `WatchdogSec` (so a loop that hangs is restarted), STOPPING=1 at shutdown. Nothing
/// is sent when systemd did not start the process (no `$NOTIFY_SOCKET`).
struct ServiceNotify {
    /// Half the watchdog interval, when systemd set one for this process.
    ping: Option<std::time::Duration>,
    /// When the last WATCHDOG=1 went.
    last: std::time::Instant,
}

impl ServiceNotify {
    fn ready() -> Self {
        Self::send(&[sd_notify::NotifyState::Ready]);
        Self {
            ping: sd_notify::watchdog_enabled().map(|d| d / 2),
            last: std::time::Instant::now(),
        }
    }

    /// A control step has run.
    fn alive(&mut self) {
        if let Some(p) = self.ping
            && self.last.elapsed() >= p
        {
            Self::send(&[sd_notify::NotifyState::Watchdog]);
            self.last = std::time::Instant::now();
        }
    }

    fn stopping(&self) {
        Self::send(&[sd_notify::NotifyState::Stopping]);
    }

    fn send(states: &[sd_notify::NotifyState]) {
        if let Err(e) = sd_notify::notify(states) {
            tracing::warn!("telling systemd: {e}");
        }
    }
}

/// The robot the loop drives.
enum Rig {
    /// The plant behind the traits (`--sitl direct`).
    Direct(Box<Sitl>),
    /// The drivers; with the simulators they talk to in SITL.
    Wired(DriverDevices, Option<Box<SimFeeder>>),
}

/// The mission's command digest, built step by step (see [`RunSummary::command_digest`]).
/// Constant memory: a mission that never completes (a loiter) runs for days.
#[derive(Default)]
struct MissionDigest {
    /// From the first step in AUTO until the mission completes.
    running: Option<crate::report::CommandDigest>,
    done: Option<String>,
}

impl MissionDigest {
    /// After a control step: the vehicle's mode and mission state, the command it gave.
    fn step(&mut self, auto: bool, complete: bool, left_mps: f64, right_mps: f64) {
        if self.done.is_some() {
            return;
        }
        if auto && self.running.is_none() {
            self.running = Some(crate::report::CommandDigest::default());
        }
        if let Some(h) = self.running.as_mut() {
            h.push(left_mps, right_mps);
            if complete {
                self.done = self
                    .running
                    .take()
                    .map(crate::report::CommandDigest::finish);
            }
        }
    }
}

/// Repairs the unfinished logs in the log directory, then starts this run's log (none when
/// it is not recorded).
fn start_log(
    config: &RunConfig,
    devices: &DeviceSetup,
    clock: &Clock,
    base: &AutopilotConfig,
) -> Result<Option<FlightLog>, LogError> {
    let s = &config.log;
    if !s.record {
        return Ok(None);
    }
    for r in flightlog::recover::repair_dir(&s.dir) {
        match r {
            Ok(x) => eprintln!(
                "tramline run: an unfinished log repaired: {} messages into {}",
                x.messages,
                x.path.display()
            ),
            Err(e) => tracing::warn!("{}", chain(&e)),
        }
    }
    let mut opts = LogOptions::new(
        s.robot_id.clone(),
        serde_json::json!({
            "kind": "run",
            "autopilot": base,
            "home": config.home,
            "heading_deg": config.heading_deg,
            "seed": config.seed,
            "speedup": clock.setting().to_string(),
            "sitl": devices.sitl_name(),
            "robot": config.robot_toml,
            "mavlink": config.mavlink,
        }),
    );
    opts.rotation = s.rotation;
    let mut attach = |name: &str, media: &str, path: &std::path::Path| {
        if let Ok(b) = std::fs::read(path) {
            opts.attachments
                .push((name.to_string(), media.to_string(), b));
        }
    };
    match &config.mission {
        Some(m) => attach("mission", "application/json", &m.path),
        None => attach(
            "mission.plan",
            "application/json",
            &config.state_dir.join("mission.plan"),
        ),
    }
    if let Some(c) = &config.config_file {
        attach("robot.toml", "application/toml", c);
    }
    attach(
        "params.parm",
        "text/plain",
        &config.state_dir.join("params.parm"),
    );
    let f = FlightLog::start(
        Naming::Rotating {
            dir: s.dir.clone(),
            prefix: "run".into(),
        },
        opts,
    )?;
    eprintln!("tramline run: flight log {}", f.current_path().display());
    Ok(Some(f))
}

fn statustext(severity: dialect::MavSeverity, text: &str) -> Out {
    Out {
        to: Dest::All,
        msg: dialect::MavMessage::STATUSTEXT(dialect::STATUSTEXT_DATA {
            severity,
            text: crate::mavlink::chars(text),
            id: 0,
            chunk_seq: 0,
        }),
    }
}

/// Runs the companion process until `shutdown` resolves or, with
/// [`RunConfig::exit_on_complete`], the mission completes; the motors are commanded to stop,
/// the state files' queued writes finish and the log is closed before it returns.
///
/// # Errors
///
/// [`RunError`]: what could not be started (a bad state or mission file, a link that cannot be
/// opened, …). The only failure after the devices have started is a link that cannot be
/// opened: the motors are then commanded to stop and the drivers end before it returns (the log
/// is closed when it is dropped). Once running, failures are reported (STATUSTEXT, the log)
/// and it goes on.
pub async fn run(
    config: RunConfig,
    devices: DeviceSetup,
    links: Links,
    clock: Clock,
    shutdown: impl Future<Output = ()>,
) -> Result<RunSummary, RunError> {
    let robot = match &devices {
        DeviceSetup::Robot(r) => Some(r.as_ref()),
        _ => None,
    };
    let base = autopilot_for(robot);
    base.validate().map_err(RunError::Robot)?;
    let state_dir = &config.state_dir;
    let store = ParamStore::new(state_dir);
    let mut loaded = store.load(&base).map_err(|source| RunError::ParamsRead {
        path: store.path().to_path_buf(),
        source,
    })?;
    if let Some((path, text)) = &config.defaults {
        let n = loaded
            .params
            .apply_text(text, &base)
            .map_err(|error| RunError::Defaults {
                path: path.clone(),
                error,
            })?;
        store
            .save(&loaded.params)
            .map_err(|source| RunError::ParamsSave {
                path: store.path().to_path_buf(),
                source,
            })?;
        eprintln!(
            "tramline run: {n} parameters set from {} (--defaults)",
            path.display()
        );
    }
    let version = env!("CARGO_PKG_VERSION")
        .split('.')
        .map(|p| p.parse::<u8>().unwrap_or(0))
        .collect::<Vec<_>>();
    let cfg = VehicleConfig {
        autopilot: base,
        home: config.home,
        version: (
            version.first().copied().unwrap_or(0),
            version.get(1).copied().unwrap_or(0),
            version.get(2).copied().unwrap_or(0),
        ),
    };
    let mut vehicle = Vehicle::new(cfg, loaded.params, Some(store)).map_err(RunError::Vehicle)?;
    // State files are written by the persistence thread once the loop runs (started here, before
    // any device, so that no failure to start it leaves devices running).
    let mut saver = Saver::start().map_err(RunError::Saver)?;
    // Ground stations download the logs through MAVLink FTP (`logs/`), this run's and earlier.
    vehicle.set_ftp_logs(Some(config.log.dir.clone()));
    // A log that cannot be started does not keep the robot from running.
    let flight = start_log(&config, &devices, &clock, &base).unwrap_or_else(|e| {
        tracing::warn!("no flight log: {}", chain(&e));
        None
    });
    let log = flight
        .as_ref()
        .map_or_else(LogHandle::disabled, FlightLog::handle);
    let mut recorder = RunRecorder::new(log.clone());
    let mut refusals = crate::devices::refusals::RefusalWatch::new();
    // The robot's time for the raw device bytes: the wall × the speedup; at `max`, the time of
    // the step in progress (the loop stores it).
    let robot_now = Arc::new(std::sync::atomic::AtomicU64::new(0f64.to_bits()));
    let log_now: TimeFn = {
        let robot_now = robot_now.clone();
        Arc::new(move || match clock.factor() {
            Some(n) => clock.wall_s() * n,
            None => f64::from_bits(robot_now.load(Ordering::Relaxed)),
        })
    };
    // The mission: --mission, else the one stored by the last run (moved aside if it does
    // not load, like a refused parameter file).
    let mission_file = state_dir.join("mission.plan");
    let mut state_warnings: Vec<&str> = Vec::new();
    let (items, from_state) = match config.mission.as_ref().map(|m| m.items.clone()) {
        Some(i) => (Some(i), false),
        None => {
            let o =
                Vehicle::read_mission_file(&mission_file).map_err(|source| RunError::State {
                    what: format!("reading {}", mission_file.display()),
                    source,
                })?;
            if let Some(w) = o.warning() {
                tracing::warn!("{w}");
                state_warnings.push(if matches!(o, Outcome::Refused(_)) {
                    "mission.plan refused, kept aside"
                } else {
                    "mission.plan has no check line"
                });
            }
            let i = o.value();
            let from = i.is_some();
            (i, from)
        }
    };
    if let Some(items) = items {
        let n = items.len();
        vehicle
            .load_mission(items)
            .map_err(|source| RunError::Mission {
                what: if from_state {
                    mission_file.display().to_string()
                } else {
                    "--mission".into()
                },
                source,
            })?;
        tracing::info!("mission of {n} items loaded");
    }
    // The geofence of the mission's .plan (given, else stored); docs/run.md "Failsafes".
    let fence_file = config
        .mission
        .as_ref()
        .map_or_else(|| mission_file.clone(), |m| m.path.clone());
    if fence_file.exists() {
        vehicle.set_fence(plan::load_fence(&fence_file)?);
    }
    vehicle.set_mission_file(mission_file.clone());
    if !from_state && config.mission.is_some() {
        vehicle.save_mission().map_err(|source| RunError::State {
            what: format!("saving {}", mission_file.display()),
            source,
        })?;
    }
    let state_file = state_dir.join("vehicle.state");
    vehicle.set_state_file(state_file.clone());
    if let Some((w, refused)) = vehicle.restore_state().map_err(|source| RunError::State {
        what: format!("reading {}", state_file.display()),
        source,
    })? {
        tracing::warn!("{w}");
        state_warnings.push(if refused {
            "vehicle.state refused, kept aside"
        } else {
            "vehicle.state has no check line"
        });
    }
    let (mut rig, what) = match &devices {
        DeviceSetup::Robot(r) => {
            let opts = DriverOptions {
                backoff: r.backoff(),
                configure_compass: r.compass.configure,
                roboteq: r.roboteq_config(),
                compass_mounting_offset_deg: r.compass.mounting_offset_deg,
            };
            let dev = spawn_drivers(
                TapConnector::new(
                    r.gps_connector(),
                    Topic::RawGps,
                    log.clone(),
                    log_now.clone(),
                ),
                TapConnector::new(
                    r.compass_connector(),
                    Topic::RawCompass,
                    log.clone(),
                    log_now.clone(),
                ),
                TapConnector::new(
                    r.motors_connector(),
                    Topic::RawMotors,
                    log.clone(),
                    log_now.clone(),
                ),
                opts,
            );
            let what = format!(
                "robot {} (GPS {}, compass {}, RoboteQ {})",
                r.robot.name,
                r.gps.port.display(),
                r.compass.port.display(),
                r.motors.port.display()
            );
            (Rig::Wired(dev, None), what)
        }
        DeviceSetup::SitlDrivers => {
            let (feeder, ends) = SimFeeder::new(
                &SimConfig::paper(),
                config.home,
                config.heading_deg,
                config.seed,
            )?;
            let mut dev = spawn_drivers(
                TapConnector::new(ends.gps, Topic::RawGps, log.clone(), log_now.clone()),
                TapConnector::new(
                    ends.compass,
                    Topic::RawCompass,
                    log.clone(),
                    log_now.clone(),
                ),
                TapConnector::new(ends.motors, Topic::RawMotors, log.clone(), log_now.clone()),
                DriverOptions::default(),
            );
            if !dev.wait_ready(READY_WAIT).await {
                tracing::warn!("SITL devices not ready after {READY_WAIT:?}");
            }
            (
                Rig::Wired(dev, Some(Box::new(feeder))),
                "SITL robot through the drivers".to_string(),
            )
        }
        DeviceSetup::SitlDirect => (
            Rig::Direct(Box::new(Sitl::new(
                &SimConfig::paper(),
                config.home,
                config.heading_deg,
                config.seed,
            )?)),
            "SITL robot (direct)".to_string(),
        ),
    };

    let Links {
        specs,
        trusted,
        signing,
    } = links;
    match signing.fingerprint() {
        Some(fp) => eprintln!(
            "tramline run: signing with key {fp}{}",
            if signing.require {
                "; unsigned state-changing messages rejected"
            } else {
                ""
            }
        ),
        None if signing.require => eprintln!(
            "tramline run: warning: --require-signing without a key: state-changing messages \
             are rejected until SETUP_SIGNING on a trusted link installs one"
        ),
        None => {}
    }
    let router = Arc::new(Router::with_signing(signing));
    let (in_tx, mut in_rx) = mpsc::channel::<Inbound>(INBOUND_QUEUE);
    let (sd_tx, sd_rx) = watch::channel(false);
    let mut tasks = Vec::new();
    for (s, trusted) in specs.iter().zip(trusted) {
        let ctx = LinkCtx {
            router: router.clone(),
            inbound: in_tx.clone(),
            shutdown: sd_rx.clone(),
            trusted,
        };
        match link::spawn(s, ctx).await {
            Ok(t) => tasks.push(t),
            Err(e) => {
                // The links already open end; the devices stop as at a normal end.
                let _ = sd_tx.send(true);
                stop_rig(&mut rig, 0.0).await;
                return Err(RunError::Link(e));
            }
        }
    }
    drop(in_tx);
    let names: Vec<String> = specs.iter().map(ToString::to_string).collect();
    eprintln!(
        "tramline run: {what}, home {:.7},{:.7}; MAVLink on {}; parameters in {}; speedup {}",
        config.home.lat_deg,
        config.home.lon_deg,
        names.join(", "),
        state_dir.display(),
        clock.setting()
    );
    if config.auto_start {
        vehicle.auto_start();
    }
    let mut service = ServiceNotify::ready();

    let mut out: Vec<Out> = Vec::with_capacity(64);
    if let Some(w) = &loaded.warning {
        out.push(statustext(
            dialect::MavSeverity::MAV_SEVERITY_ERROR,
            if loaded.refused {
                "params.parm refused, defaults used"
            } else {
                "params.parm has no check line"
            },
        ));
        tracing::warn!("{w}");
    }
    for w in state_warnings {
        out.push(statustext(dialect::MavSeverity::MAV_SEVERITY_WARNING, w));
    }
    // At `--speedup max` there is no interval: the loop steps as soon as it has handled what
    // is ready (a yield lets the link tasks and the drivers run between steps).
    let mut interval = clock.period().map(|p| {
        let mut i = tokio::time::interval(p);
        i.set_missed_tick_behavior(tokio::time::MissedTickBehavior::Delay);
        i
    });
    let mut step: u64 = 0;
    let mut ended = Ended::Shutdown;
    let mut digest = MissionDigest::default();
    // State files are written by the persistence thread from here on; what they promise goes
    // out when they are durable.
    vehicle.defer_saves();
    let mut latency = TickLatency::default();
    let mut log_drops: (u64, Option<f64>) = (0, None);
    // Every link task holds a sender: once they have all ended (a lost serial port), the
    // vehicle keeps running, motors under its control, without ground stations.
    let mut inbound_open = true;
    let now = |step: u64| Now {
        sim_s: step as f64 * CONTROL_DT_S,
        wall_s: clock.wall_s(),
    };
    tokio::pin!(shutdown);
    loop {
        let mut complete = false;
        tokio::select! {
            () = &mut shutdown => { service.stopping(); break; }
            due = async {
                match interval.as_mut() {
                    Some(i) => i.tick().await,
                    None => {
                        tokio::task::yield_now().await;
                        tokio::time::Instant::now()
                    }
                }
            } => {
                let t = now(step);
                robot_now.store(t.sim_s.to_bits(), Ordering::Relaxed);
                if let Rig::Wired(dev, Some(feeder)) = &mut rig {
                    feeder.feed(t.sim_s).await;
                    dev.wait_samples(SAMPLE_WAIT).await;
                }
                let devices: &mut dyn Devices = match &mut rig {
                    Rig::Direct(s) => s.as_mut(),
                    Rig::Wired(d, _) => d,
                };
                let gps = devices.take_fix(t.sim_s);
                let compass = devices.take_heading(t.sim_s);
                let ok = devices.answering();
                vehicle.set_comm_errors(router.stats.skipped.load(Ordering::Relaxed));
                // The log is healthy unless it dropped messages within the last 10 s.
                let dropped = log.dropped();
                if dropped != log_drops.0 {
                    log_drops = (dropped, Some(t.sim_s));
                }
                vehicle.set_logging(
                    log.enabled()
                        .then(|| log_drops.1.is_none_or(|at| t.sim_s - at > 10.0)),
                );
                let before = recorder.before_step(&vehicle, t.sim_s);
                let w = vehicle.control(t, gps, compass, ok, &mut out);
                recorder.after_step(&vehicle, before, &w);
                if let Err(e) = devices.send(t.sim_s, w) {
                    tracing::error!("{e}");
                }
                latency.record(due.elapsed());
                digest.step(
                    vehicle.mode() == Mode::Auto,
                    vehicle.mission_complete(),
                    w.left_mps,
                    w.right_mps,
                );
                // SITL: the truth, for the report of the log.
                match &rig {
                    Rig::Direct(s) => {
                        flightlog::record_truth(&log, t.sim_s, s.plant().frame(), &s.plant().truth());
                    }
                    Rig::Wired(_, Some(f)) => {
                        flightlog::record_truth(&log, t.sim_s, f.plant().frame(), &f.plant().truth());
                    }
                    Rig::Wired(_, None) => {}
                }
                if let (Rig::Wired(_, Some(feeder)), None) = (&mut rig, clock.factor()) {
                    // At `max` the next step comes at once: the simulated controller takes this
                    // command first, as it would within the 100 ms of a real step.
                    let (l, r) = w.roboteq();
                    feeder.wait_applied(l, r, SAMPLE_WAIT).await;
                }
                vehicle.tick(t, &mut out);
                complete = config.exit_on_complete && vehicle.mission_complete();
                if let Rig::Wired(dev, _) = &mut rig {
                    for n in dev.take_notes() {
                        if n.is_routine() {
                            tracing::info!("{n}");
                        } else {
                            tracing::warn!("{n}");
                        }
                        flightlog::record_text(
                            &log,
                            t.sim_s,
                            if n.is_routine() { 2 } else { 3 },
                            "devices",
                            &n.to_string(),
                        );
                    }
                    // Port changes, RoboteQ faults, the battery: STATUSTEXT and SYS_STATUS.
                    for n in dev.take_notices() {
                        vehicle.notice(&n, &mut out);
                    }
                    // The devices' refused lines: logged, and a warning when they rise.
                    let counts = dev.decode_stats();
                    let up = refusals.update(t.sim_s, &counts);
                    for i in up.to_log {
                        flightlog::record_decode(&log, t.sim_s, counts[i].0, &counts[i].1);
                    }
                    for n in up.notices {
                        tracing::warn!("{}", n.text);
                        vehicle.notice(&n, &mut out);
                    }
                    vehicle.set_motor_status(&dev.motor_status());
                }
                step += 1;
                service.alive();
            }
            m = in_rx.recv(), if inbound_open => match m {
                Some(m) => {
                    let t = now(step);
                    recorder.mavlink_in(t.sim_s, &m.peer, &m.msg);
                    if matches!(m.msg, dialect::MavMessage::FILE_TRANSFER_PROTOCOL(_)) {
                        vehicle.set_ftp_waiting(router.bulk_waiting(m.peer.link));
                    }
                    vehicle.handle(t, m.peer, &m.msg, &mut out);
                    recorder.events(&vehicle, t.sim_s);
                }
                None => {
                    tracing::error!("every MAVLink link has ended");
                    inbound_open = false;
                }
            },
            Some(msgs) = saver.recv() => out.extend(msgs),
        }
        for s in vehicle.take_saves() {
            saver.submit(s);
        }
        let t_s = step as f64 * CONTROL_DT_S;
        for o in out.drain(..) {
            if let dialect::MavMessage::STATUSTEXT(t) = &o.msg {
                tracing::info!("{}", crate::mavlink::text(&t.text));
            }
            recorder.mavlink_out(t_s, &o);
            router.send(&o);
        }
        if complete {
            tracing::info!("mission complete: stopping (--exit-on-complete)");
            ended = Ended::MissionComplete;
            break;
        }
    }
    let t_end = step as f64 * CONTROL_DT_S;
    let device_lines = stop_rig(&mut rig, t_end).await;
    for (device, stats) in &device_lines {
        flightlog::record_decode(&log, t_end, device, stats);
    }
    // The writes still queued finish, and what they promised goes out before the links close.
    for o in saver.finish() {
        recorder.mavlink_out(t_end, &o);
        router.send(&o);
    }
    let _ = sd_tx.send(true);
    for t in tasks {
        let _ = tokio::time::timeout(std::time::Duration::from_secs(1), t).await;
    }
    flightlog::record_text(&log, t_end, 2, "run", "stopped");
    let (mut log_files, mut log_dropped, mut log_error) = (Vec::new(), 0, None);
    if let Some(f) = flight {
        match f.finish() {
            Ok(sum) => {
                log_files = sum
                    .files
                    .iter()
                    .map(|f| (f.path.clone(), f.total))
                    .collect();
                log_dropped = sum.dropped;
            }
            Err(e) => log_error = Some(chain(&e)),
        }
    }
    let s = &router.stats;
    Ok(RunSummary {
        ended,
        steps: step,
        robot_time_s: t_end,
        mission_complete: vehicle.mission_complete(),
        command_digest: digest.done,
        frames_in: s.frames.load(Ordering::Relaxed),
        frames_skipped: s.skipped.load(Ordering::Relaxed),
        dropped_in: s.dropped_in.load(Ordering::Relaxed),
        dropped_out: s.dropped_out.load(Ordering::Relaxed),
        latency,
        log_files,
        log_dropped,
        log_error,
        device_lines,
        signing: router.signing.summary(),
    })
}

/// Commands the motors to stop and ends the drivers; returns what each driver decoded.
async fn stop_rig(rig: &mut Rig, t_s: f64) -> Vec<(&'static str, DecodeStats)> {
    match rig {
        Rig::Direct(s) => {
            if let Err(e) = s.stop(t_s) {
                tracing::error!("stopping the motors: {e}");
            }
            Vec::new()
        }
        Rig::Wired(dev, _) => {
            if let Err(e) = dev.stop(t_s) {
                tracing::error!("stopping the motors: {e}");
            }
            // The RoboteQ driver commands the stop and waits for its `+`.
            dev.shutdown(STOP_WAIT).await;
            for n in dev.take_notes() {
                if n.is_routine() {
                    tracing::info!("{n}");
                } else {
                    tracing::warn!("{n}");
                }
            }
            dev.decode_stats().into_iter().collect()
        }
    }
}
