//! `tramline bench latency`: the benchmark in real-time SITL. From the last byte of a
//! GPS `GGA` or HMR3000 `$PTNTHPR` sentence written into its driver's stream to the first byte
//! of the motor command (`!M`, or `!G` after a failure) that results, as the RoboteQ
//! simulator reads it.
//!
//! The rig is `tramline run`'s SITL (the default, through the drivers): one current-thread
//! tokio runtime on the real clock; every 100 ms the plant feeds the GPS and HMR3000
//! simulators, which write their bytes into in-memory streams; the drivers decode them; the
//! control tick waits for both samples, steps the vehicle (armed, AUTO on a 300 m line, so the
//! commands are the autopilot's), hands the command to the RoboteQ driver, builds its
//! telemetry, and waits for the next tick. The only differences from `tramline run`: the three
//! simulators' streams pass through taps that take the timestamps, and there are no MAVLink
//! links (the telemetry is encoded for none).
//!
//! Each tick gives one sample per sentence: its last byte to the first `!` read after it.

use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use anyhow::{Context as _, Result};
use serde::Serialize;
use tokio::io::duplex;
use tokio::sync::{mpsc, watch};
use tokio::task::JoinSet;
use tokio_util::io::{InspectReader, InspectWriter};
use tramline_core::autopilot::AutopilotConfig;
use tramline_core::geo::{EnuFrame, LatLon};
use tramline_core::kinematics::{Pose, WheelSpeeds};
use tramline_core::sim::{Plant, SimConfig};

use tramline_bridge::clock::CONTROL_DT_S;
use tramline_bridge::devices::driver::Once;
use tramline_bridge::devices::simulators::compass::{self as compass_sim, CompassSample};
use tramline_bridge::devices::simulators::gps::{self as gps_sim, GpsEpoch, GpsSimConfig};
use tramline_bridge::devices::simulators::roboteq::{
    self as roboteq_sim, MotorOutput, RoboteqSimConfig,
};
use tramline_bridge::devices::wired::{DriverOptions, spawn_drivers};
use tramline_bridge::devices::{CompassSource, GpsSource, MotorSink};
use tramline_bridge::mavlink::dialect::MavCmd;
use tramline_bridge::mavlink::link::Router;
use tramline_bridge::mavlink::params::Params;
use tramline_bridge::mavlink::vehicle::{Now, Vehicle, VehicleConfig};
use tramline_bridge::mavlink::{Dest, Out};
use tramline_core::mission::item::waypoint_items;

/// How long a tick waits for the samples (as `tramline run`).
const SAMPLE_WAIT: Duration = Duration::from_millis(50);
/// How long the devices get to be ready (compass configured, watchdog set).
const READY_WAIT: Duration = Duration::from_secs(5);
/// UTC time of day at robot time 0, for the NMEA sentences.
const UTC0_S: f64 = 40_000.0;
/// The step at which the vehicle is armed and put in AUTO (the estimate is up by then).
const ARM_STEP: u64 = 20;
/// In-memory stream buffer (as the SITL simulators').
const DUPLEX_BUFFER: usize = 4096;

/// The timestamps the taps take, and the latencies paired from them.
#[derive(Debug, Default)]
struct Marks {
    /// The last byte of the latest GGA not yet followed by a motor command.
    gga: Option<Instant>,
    /// The same for `$PTNTHPR`.
    hpr: Option<Instant>,
    gga_lat: Vec<Duration>,
    hpr_lat: Vec<Duration>,
    /// Motor commands read by the controller.
    commands: u64,
}

impl Marks {
    fn command(&mut self, at: Instant) {
        self.commands += 1;
        if let Some(t) = self.gga.take() {
            self.gga_lat.push(at.saturating_duration_since(t));
        }
        if let Some(t) = self.hpr.take() {
            self.hpr_lat.push(at.saturating_duration_since(t));
        }
    }
}

/// What a tap watches.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Watch {
    /// The GPS simulator's writes: the end of each GGA.
    GpsOut,
    /// The compass simulator's writes: the end of each `$PTNTHPR`.
    CompassOut,
    /// The controller simulator's reads: the first byte of each `!` command.
    MotorsIn,
}

/// Timestamps what [`Watch`] names in the bytes a simulator's stream carries (the stream is
/// wrapped in tokio-util's `InspectWriter` or `InspectReader`, which show it the bytes).
#[derive(Debug)]
struct Scanner {
    watch: Watch,
    marks: Arc<Mutex<Marks>>,
    /// The first bytes of the line in progress.
    head: Vec<u8>,
    at_line_start: bool,
}

impl Scanner {
    fn new(watch: Watch, marks: Arc<Mutex<Marks>>) -> Self {
        Self {
            watch,
            marks,
            head: Vec::with_capacity(8),
            at_line_start: true,
        }
    }

    /// Scans bytes the simulator wrote (sentences end with `\n`).
    fn wrote(&mut self, bytes: &[u8], at: Instant) {
        for &b in bytes {
            if self.at_line_start {
                self.head.clear();
                self.at_line_start = false;
            }
            if self.head.len() < 8 {
                self.head.push(b);
            }
            if b == b'\n' {
                self.at_line_start = true;
                let h = self.head.as_slice();
                let mark = match self.watch {
                    Watch::GpsOut => h.len() >= 6 && h[0] == b'$' && &h[3..6] == b"GGA",
                    Watch::CompassOut => h.starts_with(b"$PTNTHPR"),
                    Watch::MotorsIn => false,
                };
                if mark && let Ok(mut m) = self.marks.lock() {
                    match self.watch {
                        Watch::GpsOut => m.gga = Some(at),
                        _ => m.hpr = Some(at),
                    }
                }
            }
        }
    }

    /// Scans bytes the controller read (commands end with `\r`).
    fn read(&mut self, bytes: &[u8], at: Instant) {
        for &b in bytes {
            if self.at_line_start
                && b == b'!'
                && let Ok(mut m) = self.marks.lock()
            {
                m.command(at);
            }
            self.at_line_start = b == b'\r';
        }
    }
}

/// One sentence's latencies, microseconds.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Summary {
    /// Samples.
    pub n: usize,
    /// Median.
    pub p50_us: f64,
    /// 99th percentile (nearest rank).
    pub p99_us: f64,
    /// Largest.
    pub max_us: f64,
    /// Mean.
    pub mean_us: f64,
}

impl Summary {
    /// The figures of `v` (`None` when empty).
    pub fn of(v: &[Duration]) -> Option<Self> {
        if v.is_empty() {
            return None;
        }
        let mut us: Vec<f64> = v.iter().map(|d| d.as_secs_f64() * 1e6).collect();
        us.sort_by(f64::total_cmp);
        let rank = |p: f64| {
            let k = (p * us.len() as f64).ceil() as usize;
            us[k.clamp(1, us.len()) - 1]
        };
        Some(Self {
            n: us.len(),
            p50_us: rank(0.50),
            p99_us: rank(0.99),
            max_us: us[us.len() - 1],
            mean_us: us.iter().sum::<f64>() / us.len() as f64,
        })
    }
}

/// What was run.
#[derive(Debug, Clone, Serialize)]
pub struct LatencyConfig {
    /// Seconds of real time measured.
    pub seconds: f64,
    /// Control ticks per second.
    pub control_hz: f64,
    /// Control ticks run.
    pub ticks: u64,
    /// Motor commands the controller simulator read.
    pub commands: u64,
    /// `release` or `debug`.
    pub build: &'static str,
    /// The 1-minute load average when the run started and ended (`/proc/loadavg`), if known.
    pub load_1m_start: Option<f64>,
    /// As `load_1m_start`, at the end.
    pub load_1m_end: Option<f64>,
    /// CPUs the OS reports.
    pub cpus: usize,
    /// What is measured.
    pub measures: &'static str,
}

/// `latency.json`: `{"config": {…}, "sources": {"gga": SUMMARY, "ptnthpr": SUMMARY}}`, each
/// SUMMARY `{"n", "p50_us", "p99_us", "max_us", "mean_us"}` (a source with no sample is left
/// out). These names are a contract.
#[derive(Debug, Clone, Serialize)]
pub struct LatencyReport {
    /// What was run.
    pub config: LatencyConfig,
    /// `gga` and `ptnthpr`.
    pub sources: std::collections::BTreeMap<&'static str, Summary>,
}

fn load_1m() -> Option<f64> {
    std::fs::read_to_string("/proc/loadavg")
        .ok()?
        .split_whitespace()
        .next()?
        .parse()
        .ok()
}

/// Runs the rig for `seconds` of real time from `home` (robot facing north, `seed` for the
/// simulator's noise) and returns the report.
///
/// # Errors
/// The runtime cannot start, the devices do not get ready, or the simulated robot cannot be
/// set up.
pub fn measure(seconds: f64, home: LatLon, seed: u64) -> Result<LatencyReport> {
    let rt = tokio::runtime::Builder::new_current_thread()
        .enable_all()
        .build()
        .context("starting the runtime")?;
    let load_1m_start = load_1m();
    let (marks, ticks) = rt.block_on(rig(seconds, home, seed))?;
    let load_1m_end = load_1m();
    let m = marks
        .lock()
        .map_err(|_| anyhow::anyhow!("latency marks poisoned"))?;
    let mut sources = std::collections::BTreeMap::new();
    if let Some(s) = Summary::of(&m.gga_lat) {
        sources.insert("gga", s);
    }
    if let Some(s) = Summary::of(&m.hpr_lat) {
        sources.insert("ptnthpr", s);
    }
    Ok(LatencyReport {
        config: LatencyConfig {
            seconds,
            control_hz: 1.0 / CONTROL_DT_S,
            ticks,
            commands: m.commands,
            build: if cfg!(debug_assertions) {
                "debug"
            } else {
                "release"
            },
            load_1m_start,
            load_1m_end,
            cpus: std::thread::available_parallelism().map_or(0, |n| n.get()),
            measures: "real-time SITL (tramline run's drivers and device simulators over \
                       in-memory streams): last byte of a GGA / $PTNTHPR written by the \
                       simulator to the first byte of the next motor command read by the \
                       RoboteQ simulator",
        },
        sources,
    })
}

async fn rig(seconds: f64, home: LatLon, seed: u64) -> Result<(Arc<Mutex<Marks>>, u64)> {
    let marks = Arc::new(Mutex::new(Marks::default()));
    let (g_drv, g_sim) = duplex(DUPLEX_BUFFER);
    let (c_drv, c_sim) = duplex(DUPLEX_BUFFER);
    let (m_drv, m_sim) = duplex(DUPLEX_BUFFER);
    let (gps_tx, gps_rx) = mpsc::channel::<GpsEpoch>(16);
    let (compass_tx, compass_rx) = mpsc::channel::<CompassSample>(16);
    let (motors_tx, motors_rx) = watch::channel(MotorOutput::default());
    let mut sims = JoinSet::new();
    // The simulators' writes (the sentences) and the controller's reads (the commands).
    let writes = |watch| {
        let mut s = Scanner::new(watch, marks.clone());
        move |b: &[u8]| s.wrote(b, Instant::now())
    };
    let mut commands = Scanner::new(Watch::MotorsIn, marks.clone());
    sims.spawn(gps_sim::run(
        InspectWriter::new(g_sim, writes(Watch::GpsOut)),
        gps_rx,
        GpsSimConfig::default(),
    ));
    sims.spawn(compass_sim::run(
        InspectWriter::new(c_sim, writes(Watch::CompassOut)),
        compass_rx,
    ));
    sims.spawn(roboteq_sim::run(
        InspectReader::new(m_sim, move |b: &[u8]| commands.read(b, Instant::now())),
        RoboteqSimConfig::default(),
        motors_tx,
    ));
    let mut dev = spawn_drivers(
        Once::new("sim:gps", g_drv),
        Once::new("sim:compass", c_drv),
        Once::new("sim:roboteq", m_drv),
        DriverOptions::default(),
    );
    if !dev.wait_ready(READY_WAIT).await {
        anyhow::bail!("the simulated devices did not get ready in {READY_WAIT:?}");
    }

    let config = SimConfig::paper();
    let frame = EnuFrame::new(home)?;
    let pose = Pose {
        position: frame.to_local(home),
        heading_deg: 0.0,
    };
    let mut plant = Plant::new(&config, frame, pose, seed)?;
    let max_mps = plant.config().robot.max_wheel_speed_mps();
    let mut vehicle = Vehicle::new(
        VehicleConfig {
            autopilot: AutopilotConfig::default(),
            home,
            version: (0, 0, 0),
        },
        Params::default(),
        None,
    )?;
    // A 300 m line north: longer than any run drives.
    let end = (home.lat_deg + 300.0 / 111_000.0, home.lon_deg);
    vehicle.load_mission(waypoint_items((home.lat_deg, home.lon_deg), &[end]))?;
    let router = Router::default();

    let steps = (seconds / CONTROL_DT_S).round().max(1.0) as u64;
    let mut interval = tokio::time::interval(Duration::from_secs_f64(CONTROL_DT_S));
    interval.set_missed_tick_behavior(tokio::time::MissedTickBehavior::Delay);
    let start = Instant::now();
    let mut out: Vec<Out> = Vec::with_capacity(64);
    for step in 0..steps {
        interval.tick().await;
        let t = Now {
            sim_s: step as f64 * CONTROL_DT_S,
            wall_s: start.elapsed().as_secs_f64(),
        };
        // The feed, as SimFeeder::feed.
        let m = *motors_rx.borrow();
        let applied = WheelSpeeds::new(
            f64::from(m.ch1) / 1000.0 * max_mps,
            f64::from(m.ch2) / 1000.0 * max_mps,
        );
        if t.sim_s > plant.time_s() {
            let _ = plant.advance(t.sim_s, applied);
        }
        let epoch = GpsEpoch::new((UTC0_S + t.sim_s).rem_euclid(86_400.0), plant.gps());
        let sample = CompassSample::new(plant.compass(), plant.compass_status());
        let _ = gps_tx.send(epoch).await;
        let _ = compass_tx.send(sample).await;
        dev.wait_samples(SAMPLE_WAIT).await;
        // The control tick, as tramline run's.
        let gps = dev.take_fix(t.sim_s);
        let compass = dev.take_heading(t.sim_s);
        let ok = dev.answering();
        let w = vehicle.control(t, gps, compass, ok, &mut out);
        if let Err(e) = dev.send(t.sim_s, w) {
            tracing::error!("{e}");
        }
        vehicle.tick(t, &mut out);
        for n in dev.take_notices() {
            vehicle.notice(&n, &mut out);
        }
        vehicle.set_motor_status(&dev.motor_status());
        if step == ARM_STEP {
            for (cmd, p) in [
                (MavCmd::MAV_CMD_COMPONENT_ARM_DISARM, [1.0, 0.0]),
                (MavCmd::MAV_CMD_DO_SET_MODE, [1.0, 10.0]),
            ] {
                let p = [p[0], p[1], 0.0, 0.0, 0.0, 0.0, 0.0];
                vehicle.command(cmd, p, None, Dest::All, &mut out);
            }
        }
        for o in out.drain(..) {
            router.send(&o);
        }
    }
    dev.shutdown(Duration::from_secs(1)).await;
    drop((gps_tx, compass_tx));
    let _ = tokio::time::timeout(Duration::from_secs(1), async {
        while sims.join_next().await.is_some() {}
    })
    .await;
    Ok((marks, steps))
}
