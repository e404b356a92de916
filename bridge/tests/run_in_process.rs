//! `tramline run` as a function, in process, on tokio's paused clock: the companion process's
//! whole loop (parameters from a `.parm`, the stored mission and state files, the SITL robot,
//! a MAVLink link, the flight log) runs a mission in a fraction of a second of wall time, and
//! gives what the simulator gives, bit for bit.

#![allow(clippy::unwrap_used)]

use std::net::UdpSocket;
use std::path::Path;
use std::time::Duration;

use tramline_bridge::clock::{Clock, Speedup};
use tramline_bridge::flightlog::Rotation;
use tramline_bridge::flightlog::read::LogFile;
use tramline_bridge::mavlink::link::LinkSpec;
use tramline_bridge::mavlink::mission::Item;
use tramline_bridge::mavlink::signing::Signing;
use tramline_bridge::report::command_digest;
use tramline_bridge::run::{
    DeviceSetup, Ended, Links, LogSettings, MissionFile, RunConfig, RunSummary, run,
};
use tramline_core::autopilot::AutopilotConfig;
use tramline_core::geo::LatLon;
use tramline_core::guide::GuidanceKind;
use tramline_core::mission::{FieldPattern, Side};
use tramline_core::trial::{TrialConfig, run_trial};

const SEED: u64 = 7;

/// Three 12 m lines at a bearing of 30° near Konya, as `tramline mission field` makes them.
fn items() -> Vec<Item> {
    FieldPattern {
        start: LatLon::new(37.87, 32.49).unwrap(),
        bearing_deg: 30.0,
        lines: 3,
        length_m: 12.0,
        spacing_m: 0.7,
        side: Side::Right,
    }
    .items()
    .unwrap()
}

fn config(dir: &Path, items: Vec<Item>, defaults: &str) -> RunConfig {
    let home = items[0].lat_lon().unwrap();
    RunConfig {
        home: LatLon::new(home.0, home.1).unwrap(),
        heading_deg: tramline_core::sim::DEFAULT_START_HEADING_DEG,
        seed: SEED,
        mission: Some(MissionFile {
            path: dir.join("given.plan"),
            items,
        }),
        defaults: Some((dir.join("law.parm"), defaults.to_string())),
        state_dir: dir.join("state"),
        config_file: None,
        robot_toml: None,
        log: LogSettings {
            dir: dir.join("logs"),
            record: true,
            rotation: Rotation::default(),
            robot_id: "test".into(),
        },
        auto_start: true,
        exit_on_complete: true,
        mavlink: Vec::new(),
    }
}

/// A link to a socket of the test's (a ground station that only listens).
fn link_to(gcs: &Listener) -> Links {
    let spec: LinkSpec = format!("udpout:{}", gcs.socket.local_addr().unwrap())
        .parse()
        .unwrap();
    Links {
        specs: vec![spec],
        trusted: vec![false],
        signing: Signing::default(),
    }
}

/// The wheel commands of the same mission, seed and law in core's simulator (`tramline sim
/// --mission`).
fn simulator_digest(items: Vec<Item>, kind: GuidanceKind) -> (String, usize) {
    let mut cfg = TrialConfig::for_mission(items);
    cfg.seed = SEED;
    cfg.autopilot = AutopilotConfig::for_guidance(kind);
    let mut commands = Vec::new();
    let result = run_trial(&cfg, |r| {
        commands.push((r.output.wheels.left_mps, r.output.wheels.right_mps));
    })
    .unwrap();
    assert!(
        result.completed,
        "the simulator did not complete the mission"
    );
    (command_digest(commands.iter().copied()), commands.len())
}

/// A ground station that only listens: counts the datagrams whose MAVLink 2 frame is a
/// HEARTBEAT (message id 0) on its own thread. The paused clock runs the robot's minutes in a
/// fraction of a second, so loopback UDP may drop some on a busy machine: the count says that
/// heartbeats reach the wire, the flight log says how many were sent when.
struct Listener {
    socket: UdpSocket,
    stop: std::sync::Arc<std::sync::atomic::AtomicBool>,
    thread: std::thread::JoinHandle<usize>,
}

impl Listener {
    fn start() -> Self {
        let socket = UdpSocket::bind("127.0.0.1:0").unwrap();
        socket
            .set_read_timeout(Some(Duration::from_millis(50)))
            .unwrap();
        let stop = std::sync::Arc::new(std::sync::atomic::AtomicBool::new(false));
        let thread = {
            let (socket, stop) = (socket.try_clone().unwrap(), stop.clone());
            std::thread::spawn(move || {
                let mut buf = [0u8; 2048];
                let mut n = 0;
                loop {
                    match socket.recv(&mut buf) {
                        Ok(len) if len >= 10 && buf[0] == 0xFD && buf[7..10] == [0, 0, 0] => n += 1,
                        Ok(_) => {}
                        // Quiet: stop once asked to and the queue is empty.
                        Err(_) if stop.load(std::sync::atomic::Ordering::SeqCst) => return n,
                        Err(_) => {}
                    }
                }
            })
        };
        Self {
            socket,
            stop,
            thread,
        }
    }

    fn heartbeats(self) -> usize {
        self.stop.store(true, std::sync::atomic::Ordering::SeqCst);
        self.thread.join().unwrap()
    }
}

async fn run_mission(dir: &Path, defaults: &str, gcs: &Listener) -> RunSummary {
    run(
        config(dir, items(), defaults),
        DeviceSetup::SitlDirect,
        link_to(gcs),
        Clock::with(Speedup::Times(1.0)),
        std::future::pending(),
    )
    .await
    .unwrap()
}

#[tokio::test(start_paused = true)]
async fn a_mission_in_deterministic_sitl_gives_the_simulators_commands_bit_for_bit() {
    for (kind, number) in [(GuidanceKind::Paper, 0), (GuidanceKind::Tramline, 3)] {
        let dir = tempfile::tempdir().unwrap();
        let gcs = Listener::start();
        let sum = run_mission(
            dir.path(),
            &format!("# the law\nTL_GUIDANCE {number}\n"),
            &gcs,
        )
        .await;
        let (want, steps) = simulator_digest(items(), kind);
        assert_eq!(sum.ended, Ended::MissionComplete, "{kind:?}");
        assert_eq!(
            sum.command_digest.as_deref(),
            Some(want.as_str()),
            "{kind:?}"
        );
        // The mission starts at the first step and the run stops at the step that completes
        // it: as many steps as the simulator's.
        assert_eq!(sum.steps as usize, steps, "{kind:?}");
        assert!(sum.robot_time_s > 60.0, "{}", sum.robot_time_s);
        let on_the_wire = gcs.heartbeats();
        // What the run wrote: its parameters and mission, durable, and one finished log.
        let parm = std::fs::read_to_string(dir.path().join("state/params.parm")).unwrap();
        assert!(
            parm.lines()
                .any(|l| l.split_whitespace().collect::<Vec<_>>()
                    == ["TL_GUIDANCE", &number.to_string()]),
            "{parm}"
        );
        assert!(dir.path().join("state/mission.plan").exists());
        assert_eq!(sum.log_files.len(), 1, "{:?}", sum.log_files);
        let (path, total) = &sum.log_files[0];
        let log = LogFile::read(path).unwrap();
        assert!(log.finished);
        assert_eq!(log.messages.len() as u64, *total);
        assert_eq!(
            log.counts().get("/autopilot/output").copied(),
            Some(steps as u64)
        );
        // Telemetry runs on the same (paused) clock as the control interval: a heartbeat a
        // second of robot time (and one at each of the two mode changes, HOLD to AUTO, AUTO to
        // HOLD at the end), all of which left on the link.
        let sent = heartbeats_logged(&log);
        let expected = sum.robot_time_s;
        assert!(
            (sent.len() as f64 - expected).abs() <= 3.0,
            "{} heartbeats in {expected:.1} s",
            sent.len()
        );
        let gaps = sent.windows(2).map(|w| w[1] - w[0]);
        assert!(gaps.fold(0.0, f64::max) <= 1.05, "{sent:?}");
        assert!(
            on_the_wire >= 1 && on_the_wire <= sent.len(),
            "{on_the_wire} received of {}",
            sent.len()
        );
    }
}

/// The robot times of the HEARTBEATs the log says went out.
fn heartbeats_logged(log: &LogFile) -> Vec<f64> {
    log.decode::<serde_json::Value>("/mavlink/out")
        .unwrap()
        .iter()
        .filter(|m| m["name"] == "HEARTBEAT")
        .map(|m| m["time_s"].as_f64().unwrap())
        .collect()
}

#[tokio::test(start_paused = true)]
async fn shutdown_stops_the_run_at_its_time() {
    let dir = tempfile::tempdir().unwrap();
    let gcs = Listener::start();
    let mut cfg = config(dir.path(), items(), "TL_GUIDANCE 3\n");
    cfg.exit_on_complete = false;
    let sum = run(
        cfg,
        DeviceSetup::SitlDirect,
        link_to(&gcs),
        Clock::with(Speedup::Times(1.0)),
        tokio::time::sleep(Duration::from_secs(20)),
    )
    .await
    .unwrap();
    assert_eq!(sum.ended, Ended::Shutdown);
    assert!(!sum.mission_complete);
    assert_eq!(sum.command_digest, None);
    // 20 s of the paused clock at 10 Hz: 200 steps (the first at t = 0), give or take the one
    // at the instant itself.
    assert!((200..=201).contains(&sum.steps), "{}", sum.steps);
    assert!(
        (sum.robot_time_s - 20.0).abs() <= 0.11,
        "{}",
        sum.robot_time_s
    );
    let on_the_wire = gcs.heartbeats();
    let (path, _) = &sum.log_files[0];
    let sent = heartbeats_logged(&LogFile::read(path).unwrap());
    // 20 s, a heartbeat a second, one more as AUTO starts.
    assert!((20..=22).contains(&sent.len()), "{sent:?}");
    assert!(on_the_wire >= 1 && on_the_wire <= sent.len());
}

#[tokio::test(start_paused = true)]
async fn a_bad_defaults_line_is_refused_by_name_before_anything_starts() {
    let dir = tempfile::tempdir().unwrap();
    let gcs = Listener::start();
    let e = run(
        config(dir.path(), items(), "TL_GUIDANCE 3\nTL_NO_SUCH 1\n"),
        DeviceSetup::SitlDirect,
        link_to(&gcs),
        Clock::with(Speedup::Times(1.0)),
        std::future::pending(),
    )
    .await
    .unwrap_err();
    assert!(e.is_input());
    let text = tramline_bridge::error::chain(&e);
    assert!(text.contains("law.parm"), "{text}");
    assert!(text.contains("TL_NO_SUCH"), "{text}");
    // Once: the cause is not repeated.
    assert_eq!(text.matches("TL_NO_SUCH").count(), 1, "{text}");
    // Nothing was stored and no log started.
    assert!(!dir.path().join("state/params.parm").exists());
    assert!(!dir.path().join("logs").exists());
}
