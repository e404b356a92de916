//! `tramline run --config robot.toml` end to end on real pseudo-terminals: three ptys with the
//! device simulators on their masters, a robot.toml naming their slave paths, the real binary
//! opening them as serial ports (tokio-serial), and a tiny MAVLink ground station on loopback.
//! GPS_RAW_INT must show the simulated fix, the RoboteQ simulator must have been sent the
//! `^RWD` watchdog command from robot.toml, and SIGINT must end with an acknowledged stop.
//! A bad robot.toml is refused with one line naming the file, the line and the field, exit 2.
#![allow(clippy::unwrap_used, clippy::expect_used)]

use std::net::UdpSocket;
use std::process::Command;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use tokio::sync::{mpsc, watch};
use tokio_util::io::InspectReader;
use tramline_bridge::devices::port::Pty;
use tramline_bridge::devices::simulators::compass::{self as compass_sim, CompassSample};
use tramline_bridge::devices::simulators::gps::{self as gps_sim, GpsEpoch, GpsSimConfig};
use tramline_bridge::devices::simulators::roboteq::{
    self as roboteq_sim, MotorOutput, RoboteqSimConfig,
};
use tramline_bridge::mavlink::codec::{self, Decoded};
use tramline_bridge::mavlink::dialect::{self, MavMessage};
use tramline_core::geo::LatLon;
use tramline_core::sensors::{CompassReading, FixQuality, GpsFix};
use tramline_core::sim::CompassStatus;

const BIN: &str = env!("CARGO_BIN_EXE_tramline");
const LAT: f64 = 36.9412345;
const LON: f64 = 30.8412345;

#[path = "support/run.rs"]
mod support;
use support::Run;

fn free_udp_port() -> u16 {
    UdpSocket::bind("127.0.0.1:0")
        .unwrap()
        .local_addr()
        .unwrap()
        .port()
}

fn robot_toml(gps: &str, compass: &str, motors: &str) -> String {
    format!(
        r#"[robot]
name = "pty-bench"
track_width_m = 1.40
max_speed_mps = 1.508

[gps]
port = "{gps}"
baud = 115200
lever_forward_m = 0.25
lever_right_m = 0.0

[compass]
port = "{compass}"
baud = 19200
mounting_offset_deg = 0.0

[motors]
port = "{motors}"
baud = 115200
watchdog_ms = 400

[reconnect]
initial_ms = 20
max_ms = 200
"#
    )
}

/// Sends heartbeats to the vehicle's udpin port and returns the first GPS_RAW_INT whose
/// latitude is the simulated one, within `limit`.
fn wait_for_fix(port: u16, limit: Duration) -> Option<dialect::GPS_RAW_INT_DATA> {
    let sock = UdpSocket::bind("127.0.0.1:0").unwrap();
    sock.set_read_timeout(Some(Duration::from_millis(200)))
        .unwrap();
    let to = format!("127.0.0.1:{port}");
    let mut stats = codec::DecodeStats::default();
    let mut buf = [0u8; 2048];
    let deadline = Instant::now() + limit;
    let mut seq = 0u8;
    let mut last_hb = Instant::now() - Duration::from_secs(1);
    while Instant::now() < deadline {
        if last_hb.elapsed() >= Duration::from_millis(500) {
            let _ = sock.send_to(&support::gcs_heartbeat(seq), &to);
            seq = seq.wrapping_add(1);
            last_hb = Instant::now();
        }
        let Ok((n, _)) = sock.recv_from(&mut buf) else {
            continue;
        };
        for d in codec::decode_datagram(&buf[..n], &mut stats) {
            if let Decoded::Msg(h, MavMessage::GPS_RAW_INT(g)) = d
                && h.system_id == 1
                && (i64::from(g.lat) - (LAT * 1e7).round() as i64).abs() <= 2
            {
                return Some(g);
            }
        }
    }
    None
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn run_with_robot_toml_drives_the_devices_on_ptys() {
    let dir = tempfile::tempdir().unwrap();
    let (g, c, m) = (
        Pty::open().unwrap(),
        Pty::open().unwrap(),
        Pty::open().unwrap(),
    );
    let toml = robot_toml(
        &g.path().display().to_string(),
        &c.path().display().to_string(),
        &m.path().display().to_string(),
    );
    let cfg_path = dir.path().join("robot.toml");
    std::fs::write(&cfg_path, toml).unwrap();

    // The simulators on the masters; the RoboteQ's input recorded.
    let (gps_tx, gps_rx) = mpsc::channel(16);
    tokio::spawn(gps_sim::run(g, gps_rx, GpsSimConfig::default()));
    let (compass_tx, compass_rx) = mpsc::channel(16);
    tokio::spawn(compass_sim::run(c, compass_rx));
    let seen = Arc::new(Mutex::new(Vec::new()));
    let (out_tx, _out_rx) = watch::channel(MotorOutput::default());
    // Every byte the controller reads (what the driver sent it) recorded.
    let tap = {
        let seen = seen.clone();
        InspectReader::new(m, move |b: &[u8]| seen.lock().unwrap().extend_from_slice(b))
    };
    tokio::spawn(roboteq_sim::run(tap, RoboteqSimConfig::default(), out_tx));
    // Feed 10 Hz samples until told to stop (bounded: 60 s of samples at most).
    let stop = Arc::new(AtomicBool::new(false));
    let feeder = {
        let stop = stop.clone();
        tokio::spawn(async move {
            let fix = GpsFix {
                position: LatLon::new(LAT, LON).unwrap(),
                quality: FixQuality::RtkFixed,
                hdop: Some(0.7),
                sigma_m: Some(0.02),
            };
            let reading = CompassReading::new(12.5);
            for i in 0..600 {
                if stop.load(Ordering::Relaxed) {
                    break;
                }
                let _ = gps_tx
                    .send(GpsEpoch::new(40_000.0 + f64::from(i) * 0.1, fix))
                    .await;
                let _ = compass_tx
                    .send(CompassSample::new(reading, CompassStatus::Normal))
                    .await;
                tokio::time::sleep(Duration::from_millis(100)).await;
            }
        })
    };

    let port = free_udp_port();
    let mut bridge = Run::start(&cfg_path, &format!("udpin:127.0.0.1:{port}"), dir.path());

    let got = tokio::task::spawn_blocking(move || wait_for_fix(port, Duration::from_secs(30)))
        .await
        .unwrap();
    let g = got.unwrap_or_else(|| {
        panic!(
            "no GPS_RAW_INT with the simulated fix; stderr:\n{}",
            bridge.log()
        )
    });
    println!(
        "GPS_RAW_INT: lat {} lon {} fix_type {:?} eph {}",
        g.lat, g.lon, g.fix_type, g.eph
    );
    assert!((i64::from(g.lon) - (LON * 1e7).round() as i64).abs() <= 2);
    assert_eq!(g.fix_type, dialect::GpsFixType::GPS_FIX_TYPE_RTK_FIXED);
    // The fix can come back before the first motor command has gone out: wait for both
    // (bounded), then check.
    let deadline = Instant::now() + Duration::from_secs(10);
    let sent = loop {
        let sent = String::from_utf8_lossy(&seen.lock().unwrap()).into_owned();
        if (sent.contains("^RWD 400\r") && sent.contains("!M 0 0\r")) || Instant::now() > deadline {
            break sent;
        }
        tokio::time::sleep(Duration::from_millis(50)).await;
    };
    assert!(sent.contains("^RWD 400\r"), "the controller got: {sent:?}");
    assert!(sent.contains("!M 0 0\r"), "the controller got: {sent:?}");

    // SIGINT: the motors are commanded to stop, acknowledged, and the process exits 0.
    let status = bridge.interrupt(Duration::from_secs(20)).await;
    stop.store(true, Ordering::Relaxed);
    let _ = feeder.await;
    let text = bridge.log();
    assert!(status.is_some_and(|s| s.success()), "stderr:\n{text}");
    assert!(
        text.contains("motors: stop at shutdown (acknowledged: true)"),
        "stderr:\n{text}"
    );
}

#[test]
fn a_bad_robot_toml_is_named_with_its_line_and_field_and_exits_2() {
    let dir = tempfile::tempdir().unwrap();
    let cfg = dir.path().join("robot.toml");
    let text =
        robot_toml("/dev/null", "/dev/null", "/dev/null").replace("baud = 19200", "baud = 19201");
    std::fs::write(&cfg, text).unwrap();
    let out = Command::new(BIN)
        .args(["run", "--config"])
        .arg(&cfg)
        .arg("--state-dir")
        .arg(dir.path().join("state"))
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&out.stderr);
    println!("{err}");
    assert_eq!(out.status.code(), Some(2), "{err}");
    assert_eq!(err.trim().lines().count(), 1, "{err}");
    assert!(
        err.contains(&format!("{}:14: compass.baud", cfg.display())),
        "{err}"
    );
}
