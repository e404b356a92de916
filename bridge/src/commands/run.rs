//! `tramline run`: the companion process — links, the vehicle task and the devices, until
//! SIGINT or SIGTERM.
//!
//! The devices are the three drivers ([`DriverDevices`]) on the serial ports `--config
//! robot.toml` names, or, in SITL (no `--config`), on in-memory streams to the device
//! simulators the core plant feeds ([`SimFeeder`]); `--sitl direct` puts the plant behind the
//! device traits with no bytes ([`Sitl`]).
//!
//! One task owns the [`Vehicle`]: it waits on the control interval (10 Hz of robot time), on
//! the inbound queue the link tasks fill, and on the shutdown signals. Nothing else touches the
//! vehicle, so there are no locks around it.

use std::path::PathBuf;
use std::sync::Arc;
use std::sync::atomic::Ordering;

use anyhow::Context as _;
use tokio::sync::{mpsc, watch};
use tramline_core::autopilot::AutopilotConfig;
use tramline_core::geo::LatLon;
use tramline_core::sim::SimConfig;

use crate::cli::{RunArgs, SitlArg};
use tramline_bridge::clock::TickLatency;
use tramline_bridge::clock::{CONTROL_DT_S, Clock};
use tramline_bridge::devices::config::RobotToml;
use tramline_bridge::devices::wired::{DriverDevices, DriverOptions, spawn_drivers};
use tramline_bridge::devices::{Devices, MotorSink};
use tramline_bridge::error::InputError;
use tramline_bridge::flightlog::recorder::RunRecorder;
use tramline_bridge::flightlog::tap::{TapConnector, TimeFn};
use tramline_bridge::flightlog::writer::Naming;
use tramline_bridge::flightlog::{self, FlightLog, LogHandle, LogOptions, Rotation, Topic};
use tramline_bridge::input::parse_numbers;
use tramline_bridge::mavlink::link::{self, INBOUND_QUEUE, Inbound, LinkCtx, LinkSpec, Router};
use tramline_bridge::mavlink::params::ParamStore;
use tramline_bridge::mavlink::plan;
use tramline_bridge::mavlink::signing::Signing;
use tramline_bridge::mavlink::vehicle::{Now, Vehicle, VehicleConfig};
use tramline_bridge::mavlink::{Dest, Out, dialect};
use tramline_bridge::saver::Saver;
use tramline_bridge::sitl::{SimFeeder, Sitl};

/// The links used when none is given: QGroundControl and MAVSDK on this machine.
pub const DEFAULT_LINKS: [&str; 2] = ["udpout:127.0.0.1:14550", "udpout:127.0.0.1:14540"];

/// The state directory when `--state-dir` is not given: `$XDG_STATE_HOME/tramline`, else
/// `$HOME/.local/state/tramline`, else `./tramline-state`.
pub fn default_state_dir() -> PathBuf {
    if let Some(x) = std::env::var_os("XDG_STATE_HOME").filter(|x| !x.is_empty()) {
        return PathBuf::from(x).join("tramline");
    }
    if let Some(h) = std::env::var_os("HOME").filter(|x| !x.is_empty()) {
        return PathBuf::from(h).join(".local/state/tramline");
    }
    PathBuf::from("tramline-state")
}

/// Runs `tramline run`.
///
/// # Errors
///
/// Bad arguments or files ([`InputError`]), a link that cannot be opened.
pub fn main(a: &RunArgs) -> anyhow::Result<()> {
    let level = if a.verbose { "debug" } else { "info" };
    use std::io::IsTerminal as _;
    let _ = tracing_subscriber::fmt()
        .with_writer(std::io::stderr)
        .with_ansi(std::io::stderr().is_terminal())
        .with_env_filter(tracing_subscriber::EnvFilter::new(format!(
            "tramline={level},tramline_bridge={level},warn"
        )))
        .try_init();
    let specs: Vec<LinkSpec> = if a.mavlink.is_empty() {
        DEFAULT_LINKS
            .iter()
            .map(|s| s.parse())
            .collect::<Result<Vec<LinkSpec>, _>>()
    } else {
        a.mavlink
            .iter()
            .map(|s| s.parse())
            .collect::<Result<Vec<LinkSpec>, _>>()
    }
    .map_err(|e: link::LinkError| InputError::Arg(format!("--mavlink {e}")))?;
    let clock = Clock::with(a.speedup);
    let items = a.mission.as_deref().map(plan::load).transpose()?;
    // The robot starts at --home, else at the mission's home (as the plant FMU and `tramline
    // sim --mission` start), else on the paper's field.
    let home = match &a.home {
        Some(h) => {
            let [lat, lon] = parse_numbers::<2>("--home", h)?;
            LatLon::new(lat, lon).map_err(|e| InputError::Arg(format!("--home: {e}")))?
        }
        None => items
            .as_ref()
            .and_then(|i| i.first())
            .and_then(tramline_bridge::mavlink::mission::Item::lat_lon)
            .and_then(|(lat, lon)| LatLon::new(lat, lon).ok())
            .unwrap_or(LatLon {
                lat_deg: DEFAULT_HOME.0,
                lon_deg: DEFAULT_HOME.1,
            }),
    };
    let heading = a
        .heading
        .unwrap_or(tramline_core::sim::DEFAULT_START_HEADING_DEG);
    if !heading.is_finite() {
        return Err(InputError::Arg("--heading must be a finite number".into()).into());
    }
    let defaults = a
        .defaults
        .as_deref()
        .map(|p| {
            std::fs::read_to_string(p)
                .map(|t| (p.to_path_buf(), t))
                .map_err(|e| InputError::file(p, e.to_string()))
        })
        .transpose()?;
    let state_dir = a.state_dir.clone().unwrap_or_else(default_state_dir);
    let robot = a
        .config
        .as_deref()
        .map(RobotToml::load)
        .transpose()
        .map_err(|e| InputError::Arg(e.to_string()))?;
    if let (Some(r), Some(path)) = (&robot, &a.config)
        && clock.factor() != Some(1.0)
        && !r.robot.simulated
        && !r.robot.sitl
    {
        return Err(InputError::Arg(format!(
            "--speedup {} with --config {}: real devices run in real time; a speedup needs \
             simulated ports (`tramline devices --pty --speedup N`) and `simulated = true` in \
             its [robot] section",
            a.speedup,
            path.display()
        ))
        .into());
    }
    // Signing (docs/signing.md): a bad key file stops the run here, before any device starts.
    let signing = Signing::from_args(a.signing_key.as_deref(), a.require_signing, &state_dir)
        .map_err(|e| InputError::Arg(e.to_string()))?;
    let trusted = link::trusted_links(&specs, &a.trusted_link, &a.untrusted_link)
        .map_err(|e| InputError::Arg(e.to_string()))?;

    let rt = tokio::runtime::Builder::new_current_thread()
        .enable_all()
        .build()
        .context("starting the runtime")?;
    rt.block_on(run(
        a,
        robot,
        (specs, trusted, signing),
        clock,
        (home, heading),
        (items, defaults),
        state_dir,
    ))
}

/// Where SITL starts without `--home` or a `--mission`: the paper's field near Antalya.
pub const DEFAULT_HOME: (f64, f64) = (36.94, 30.84);

/// How long a SITL tick waits for the drivers to hand over the samples just fed to the
/// simulators (wall time; bytes over in-memory streams take microseconds).
const SAMPLE_WAIT: std::time::Duration = std::time::Duration::from_millis(50);
/// How long SITL waits at start for the compass to be configured and the watchdog set.
const READY_WAIT: std::time::Duration = std::time::Duration::from_secs(5);
/// How long the drivers get at shutdown to command the stop and end.
const STOP_WAIT: std::time::Duration = std::time::Duration::from_secs(1);

/// systemd's service notifications for a `Type=notify` unit (`bridge/packaging/tramline.service`):
/// READY=1 once the devices and links are up, WATCHDOG=1 from the control loop at least every
/// half of `WatchdogSec` (so a loop that hangs is restarted), STOPPING=1 on a signal. Nothing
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

/// The autopilot configuration a robot.toml gives: the lever arm, the track width and the
/// full-command wheel speed (the compass mounting offset is taken off each reading by the
/// driver layer, before the calibration).
pub fn autopilot_for(robot: Option<&RobotToml>) -> AutopilotConfig {
    let mut c = AutopilotConfig::default();
    if let Some(r) = robot {
        c.gps_lever_forward_m = r.gps.lever_forward_m;
        c.gps_lever_right_m = r.gps.lever_right_m;
        c.track_width_m = r.robot.track_width_m;
        c.max_wheel_speed_mps = r.robot.max_speed_mps;
    }
    c
}

/// The log directory when neither `--log-dir` nor robot.toml's `[log] dir` names one.
pub fn default_log_dir(state_dir: &std::path::Path) -> PathBuf {
    state_dir.join("logs")
}

/// The flight logs' folder: --log-dir, else robot.toml's `[log] dir`, else STATE_DIR/logs.
fn log_dir(a: &RunArgs, robot: Option<&RobotToml>, state_dir: &std::path::Path) -> PathBuf {
    a.log_dir
        .clone()
        .or_else(|| robot.and_then(|r| r.log.dir.clone()))
        .unwrap_or_else(|| default_log_dir(state_dir))
}

/// Repairs the unfinished logs in the log directory, then starts this run's log (none with
/// `--no-log`).
fn start_log(
    a: &RunArgs,
    robot: Option<&RobotToml>,
    state_dir: &std::path::Path,
    base: &AutopilotConfig,
    (home, heading): (LatLon, f64),
) -> anyhow::Result<Option<FlightLog>> {
    if a.no_log {
        return Ok(None);
    }
    let section = robot.map(|r| r.log.clone()).unwrap_or_default();
    let dir = log_dir(a, robot, state_dir);
    for r in flightlog::recover::repair_dir(&dir) {
        match r {
            Ok(x) => eprintln!(
                "tramline run: an unfinished log repaired: {} messages into {}",
                x.messages,
                x.path.display()
            ),
            Err(e) => tracing::warn!("{e:#}"),
        }
    }
    let mut opts = LogOptions::new(
        robot.map_or_else(|| "sitl".to_string(), |r| r.robot.name.clone()),
        serde_json::json!({
            "kind": "run",
            "autopilot": base,
            "home": home,
            "heading_deg": heading,
            "seed": a.seed,
            "speedup": a.speedup.to_string(),
            "sitl": robot
                .is_none_or(|r| r.robot.sitl)
                .then(|| format!("{:?}", a.sitl).to_lowercase()),
            "robot": robot,
            "mavlink": a.mavlink,
        }),
    );
    let max_mb = a.log_rotate_mb.unwrap_or(section.rotate_mb);
    let max_min = a.log_rotate_min.unwrap_or(section.rotate_min);
    opts.rotation = Rotation {
        max_bytes: (max_mb > 0.0).then_some((max_mb * 1e6) as u64),
        max_age: (max_min > 0.0).then(|| std::time::Duration::from_secs_f64(max_min * 60.0)),
    };
    let mut attach = |name: &str, media: &str, path: &std::path::Path| {
        if let Ok(b) = std::fs::read(path) {
            opts.attachments
                .push((name.to_string(), media.to_string(), b));
        }
    };
    if let Some(m) = &a.mission {
        attach("mission", "application/json", m);
    } else {
        attach(
            "mission.plan",
            "application/json",
            &state_dir.join("mission.plan"),
        );
    }
    if let Some(c) = &a.config {
        attach("robot.toml", "application/toml", c);
    }
    attach("params.parm", "text/plain", &state_dir.join("params.parm"));
    let f = FlightLog::start(
        Naming::Rotating {
            dir: dir.clone(),
            prefix: "run".into(),
        },
        opts,
    )
    .with_context(|| format!("starting the flight log in {}", dir.display()))?;
    eprintln!("tramline run: flight log {}", f.current_path().display());
    Ok(Some(f))
}

#[allow(clippy::too_many_arguments)]
async fn run(
    a: &RunArgs,
    robot: Option<RobotToml>,
    (specs, trusted, signing): (Vec<LinkSpec>, Vec<bool>, Signing),
    clock: Clock,
    (home, heading): (LatLon, f64),
    (items, defaults): (
        Option<Vec<tramline_bridge::mavlink::mission::Item>>,
        Option<(PathBuf, String)>,
    ),
    state_dir: PathBuf,
) -> anyhow::Result<()> {
    // `sitl = true` in robot.toml: the simulated robot, as without --config (its [log] section
    // and name still apply).
    let wired = robot.as_ref().filter(|r| !r.robot.sitl);
    if robot.as_ref().is_some_and(|r| r.robot.sitl) {
        tracing::info!("robot.toml says sitl = true: the simulated robot, not the ports it names");
    }
    let base = autopilot_for(wired);
    base.validate()
        .map_err(|e| InputError::Arg(format!("robot.toml: {e}")))?;
    let store = ParamStore::new(&state_dir);
    let mut loaded = store
        .load(&base)
        .with_context(|| format!("reading {}", store.path().display()))?;
    if let Some((path, text)) = &defaults {
        let n = loaded
            .params
            .apply_text(text, &base)
            .map_err(|e| InputError::file(path, e.to_string()))?;
        store
            .save(&loaded.params)
            .with_context(|| format!("saving {}", store.path().display()))?;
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
        home,
        version: (
            version.first().copied().unwrap_or(0),
            version.get(1).copied().unwrap_or(0),
            version.get(2).copied().unwrap_or(0),
        ),
    };
    let mut vehicle = Vehicle::new(cfg, loaded.params, Some(store))?;
    // Ground stations download the logs through MAVLink FTP (`logs/`), this run's and earlier.
    vehicle.set_ftp_logs(Some(log_dir(a, robot.as_ref(), &state_dir)));
    // A log that cannot be started does not keep the robot from running.
    let flight =
        start_log(a, robot.as_ref(), &state_dir, &base, (home, heading)).unwrap_or_else(|e| {
            tracing::warn!("no flight log: {e:#}");
            None
        });
    let log = flight
        .as_ref()
        .map_or_else(LogHandle::disabled, FlightLog::handle);
    let mut recorder = RunRecorder::new(log.clone());
    let mut refusals = tramline_bridge::devices::refusals::RefusalWatch::new();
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
    use tramline_bridge::persist::Outcome;
    let mut state_warnings: Vec<&str> = Vec::new();
    let (items, from_state) = match items {
        Some(i) => (Some(i), false),
        None => {
            let o = Vehicle::read_mission_file(&mission_file)?;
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
        vehicle.load_mission(items).map_err(|e| {
            InputError::Arg(if from_state {
                format!("{}: {e}", mission_file.display())
            } else {
                format!("--mission: {e}")
            })
        })?;
        tracing::info!("mission of {n} items loaded");
    }
    // The geofence of the mission's .plan (given, else stored); docs/run.md "Failsafes".
    let fence_file = a.mission.clone().unwrap_or_else(|| mission_file.clone());
    if fence_file.exists() {
        vehicle.set_fence(plan::load_fence(&fence_file)?);
    }
    vehicle.mission_file = Some(mission_file);
    if !from_state && a.mission.is_some() {
        vehicle.save_mission()?;
    }
    vehicle.state_file = Some(state_dir.join("vehicle.state"));
    if let Some((w, refused)) = vehicle.restore_state()? {
        tracing::warn!("{w}");
        state_warnings.push(if refused {
            "vehicle.state refused, kept aside"
        } else {
            "vehicle.state has no check line"
        });
    }
    let (mut rig, what) = match (wired, a.sitl) {
        (Some(r), _) => {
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
        (None, SitlArg::Drivers) => {
            let (feeder, ends) = SimFeeder::new(&SimConfig::paper(), home, heading, a.seed)?;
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
        (None, SitlArg::Direct) => (
            Rig::Direct(Box::new(Sitl::new(
                &SimConfig::paper(),
                home,
                heading,
                a.seed,
            )?)),
            "SITL robot (direct)".to_string(),
        ),
    };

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
        tasks.push(link::spawn(s, ctx).await?);
    }
    drop(in_tx);
    let links: Vec<String> = specs.iter().map(ToString::to_string).collect();
    eprintln!(
        "tramline run: {what}, home {:.7},{:.7}; MAVLink on {}; parameters in {}; speedup {}",
        home.lat_deg,
        home.lon_deg,
        links.join(", "),
        state_dir.display(),
        clock.setting()
    );
    if a.auto_start {
        vehicle.auto_start();
    }
    let mut service = ServiceNotify::ready();

    let mut out: Vec<Out> = Vec::with_capacity(64);
    if let Some(w) = &loaded.warning {
        out.push(Out {
            to: Dest::All,
            msg: dialect::MavMessage::STATUSTEXT(dialect::STATUSTEXT_DATA {
                severity: dialect::MavSeverity::MAV_SEVERITY_ERROR,
                text: tramline_bridge::mavlink::chars(if loaded.refused {
                    "params.parm refused, defaults used"
                } else {
                    "params.parm has no check line"
                }),
                id: 0,
                chunk_seq: 0,
            }),
        });
        tracing::warn!("{w}");
    }
    for w in state_warnings {
        out.push(Out {
            to: Dest::All,
            msg: dialect::MavMessage::STATUSTEXT(dialect::STATUSTEXT_DATA {
                severity: dialect::MavSeverity::MAV_SEVERITY_WARNING,
                text: tramline_bridge::mavlink::chars(w),
                id: 0,
                chunk_seq: 0,
            }),
        });
    }
    // At `--speedup max` there is no interval: the loop steps as soon as it has handled what
    // is ready (a yield lets the link tasks and the drivers run between steps).
    let mut interval = clock.period().map(|p| {
        let mut i = tokio::time::interval(p);
        i.set_missed_tick_behavior(tokio::time::MissedTickBehavior::Delay);
        i
    });
    let mut step: u64 = 0;
    let mut complete = false;
    // State files are written by the persistence thread from here on; what they promise goes
    // out when they are durable.
    vehicle.defer_saves();
    let mut saver = Saver::start().context("starting the persistence thread")?;
    let mut latency = TickLatency::default();
    let mut log_drops: (u64, Option<f64>) = (0, None);
    use tokio::signal::unix::{SignalKind, signal};
    let mut sigterm = signal(SignalKind::terminate()).context("installing the SIGTERM handler")?;
    let mut sigint = signal(SignalKind::interrupt()).context("installing the SIGINT handler")?;
    // Every link task holds a sender: once they have all ended (a lost serial port), the
    // vehicle keeps running, motors under its control, without ground stations.
    let mut inbound_open = true;
    let now = |step: u64| Now {
        sim_s: step as f64 * CONTROL_DT_S,
        wall_s: clock.wall_s(),
    };
    loop {
        tokio::select! {
            _ = sigint.recv() => { tracing::info!("SIGINT: stopping"); service.stopping(); break; }
            _ = sigterm.recv() => { tracing::info!("SIGTERM: stopping"); service.stopping(); break; }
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
                vehicle.comm_errors = router.stats.skipped.load(Ordering::Relaxed);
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
                complete = a.exit_on_complete && vehicle.mission_complete();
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
                tracing::info!("{}", tramline_bridge::mavlink::text(&t.text));
            }
            recorder.mavlink_out(t_s, &o);
            router.send(&o);
        }
        if complete {
            tracing::info!("mission complete: stopping (--exit-on-complete)");
            break;
        }
    }
    match &mut rig {
        Rig::Direct(s) => {
            if let Err(e) = s.stop(step as f64 * CONTROL_DT_S) {
                tracing::error!("stopping the motors: {e}");
            }
        }
        Rig::Wired(dev, _) => {
            if let Err(e) = dev.stop(step as f64 * CONTROL_DT_S) {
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
            // What the devices sent that their drivers refused, by reason.
            let t_end = step as f64 * CONTROL_DT_S;
            for (device, stats) in dev.decode_stats() {
                flightlog::record_decode(&log, t_end, device, &stats);
                eprintln!("tramline run: {device} lines: {stats}");
            }
        }
    }
    // The writes still queued finish, and what they promised goes out before the links close.
    let t_s = step as f64 * CONTROL_DT_S;
    for o in saver.finish() {
        recorder.mavlink_out(t_s, &o);
        router.send(&o);
    }
    let _ = sd_tx.send(true);
    for t in tasks {
        let _ = tokio::time::timeout(std::time::Duration::from_secs(1), t).await;
    }
    flightlog::record_text(&log, step as f64 * CONTROL_DT_S, 2, "run", "stopped");
    if let Some(f) = flight {
        match f.finish() {
            Ok(sum) => {
                for f in &sum.files {
                    eprintln!(
                        "tramline run: flight log {} ({} messages)",
                        f.path.display(),
                        f.total
                    );
                }
                if sum.dropped > 0 {
                    eprintln!("tramline run: flight log dropped {} messages", sum.dropped);
                }
            }
            Err(e) => eprintln!("tramline run: flight log: {e:#}"),
        }
    }
    let s = &router.stats;
    eprintln!(
        "tramline run: stopped after {:.1} s of robot time; frames in {}, skipped {}, dropped in {} out {}",
        step as f64 * CONTROL_DT_S,
        s.frames.load(Ordering::Relaxed),
        s.skipped.load(Ordering::Relaxed),
        s.dropped_in.load(Ordering::Relaxed),
        s.dropped_out.load(Ordering::Relaxed)
    );
    eprintln!(
        "tramline run: control tick latency (due to motor command sent) p50 {} µs, p99 {} µs, max {} µs over {} ticks",
        latency.quantile_us(0.5),
        latency.quantile_us(0.99),
        latency.max_us(),
        latency.count()
    );
    if let Some(sum) = router.signing.summary() {
        eprintln!("tramline run: {sum}");
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used)]

    use super::*;

    #[test]
    fn robot_toml_geometry_goes_into_the_autopilot() {
        let text = std::fs::read_to_string(concat!(env!("CARGO_MANIFEST_DIR"), "/robot.toml"))
            .unwrap()
            .replace("lever_forward_m = 0.0", "lever_forward_m = 0.35")
            .replace("lever_right_m = 0.0", "lever_right_m = -0.1")
            .replace("track_width_m = 1.40", "track_width_m = 1.25");
        let r = RobotToml::parse(std::path::Path::new("robot.toml"), &text).unwrap();
        let c = autopilot_for(Some(&r));
        assert_eq!(c.gps_lever_forward_m, 0.35);
        assert_eq!(c.gps_lever_right_m, -0.1);
        assert_eq!(c.track_width_m, 1.25);
        assert_eq!(c.max_wheel_speed_mps, 1.508);
        assert!(c.validate().is_ok());
        let d = AutopilotConfig::default();
        let none = autopilot_for(None);
        assert_eq!(none.track_width_m, d.track_width_m);
        assert_eq!(none.gps_lever_forward_m, d.gps_lever_forward_m);
    }
}
