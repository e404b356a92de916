//! `tramline run --config robot.toml` on real pseudo-terminals with a RoboteQ simulator that
//! reports `FF=5` (overheat, undervoltage) and a 21.8 V battery: a ground station on loopback
//! (the vehicle's `udpout` target) receives the CRITICAL fault and the WARNING low-battery STATUSTEXT, and SYS_STATUS carries
//! the voltage (21.8 V within 0.1 V). SIGINT then ends the process (exit 0).
#![allow(clippy::unwrap_used, clippy::expect_used)]

use std::net::UdpSocket;
use std::time::{Duration, Instant};

use tokio::sync::{mpsc, watch};
use tramline_bridge::devices::port::Pty;
use tramline_bridge::devices::simulators::compass as compass_sim;
use tramline_bridge::devices::simulators::gps::{self as gps_sim, GpsSimConfig};
use tramline_bridge::devices::simulators::roboteq::{
    self as roboteq_sim, MotorOutput, RoboteqSimConfig,
};
use tramline_bridge::mavlink::codec::{self, Decoded};
use tramline_bridge::mavlink::dialect::{MavMessage, MavSeverity};
use tramline_bridge::mavlink::text;

#[path = "support/run.rs"]
mod support;
use support::Run;

const FAULT: &str = "RoboteQ fault: overheat, undervoltage";
const LOW: &str = "Battery low: 21.8 V (below 22.0 V)";

/// What the ground station heard.
#[derive(Debug, Default)]
struct Heard {
    texts: Vec<(MavSeverity, String)>,
    voltage_mv: Option<u16>,
}

impl Heard {
    fn done(&self) -> bool {
        let has = |t: &str| self.texts.iter().any(|(_, x)| x == t);
        has(FAULT) && has(LOW) && self.voltage_mv.is_some_and(|v| v != u16::MAX)
    }
}

/// Gathers, on `sock` (the vehicle's `udpout` target, bound before the vehicle starts, so the
/// notices of its first 100 ms are not lost), STATUSTEXTs and the last SYS_STATUS voltage until
/// both notices and a voltage came, or `limit` passed; heartbeats go back to the sender.
fn listen(sock: &UdpSocket, limit: Duration) -> Heard {
    sock.set_read_timeout(Some(Duration::from_millis(200)))
        .unwrap();
    let mut to = None;
    let mut stats = codec::DecodeStats::default();
    let mut buf = [0u8; 2048];
    let mut heard = Heard::default();
    let deadline = Instant::now() + limit;
    let mut seq = 0u8;
    let mut last_hb = Instant::now() - Duration::from_secs(1);
    while Instant::now() < deadline && !heard.done() {
        if last_hb.elapsed() >= Duration::from_millis(500) {
            if let Some(to) = to {
                let _ = sock.send_to(&support::gcs_heartbeat(seq), to);
            }
            seq = seq.wrapping_add(1);
            last_hb = Instant::now();
        }
        let Ok((n, from)) = sock.recv_from(&mut buf) else {
            continue;
        };
        to = Some(from);
        for d in codec::decode_datagram(&buf[..n], &mut stats) {
            match d {
                Decoded::Msg(h, MavMessage::STATUSTEXT(t)) if h.system_id == 1 => {
                    heard.texts.push((t.severity, text(&t.text)));
                }
                Decoded::Msg(h, MavMessage::SYS_STATUS(s)) if h.system_id == 1 => {
                    heard.voltage_mv = Some(s.voltage_battery);
                }
                _ => {}
            }
        }
    }
    heard
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn roboteq_faults_and_low_battery_reach_a_ground_station() {
    let dir = tempfile::tempdir().unwrap();
    let (g, c, m) = (
        Pty::open().unwrap(),
        Pty::open().unwrap(),
        Pty::open().unwrap(),
    );
    let toml = format!(
        r#"[robot]
name = "pty-status"
track_width_m = 1.40
max_speed_mps = 1.508

[gps]
port = "{}"

[compass]
port = "{}"

[motors]
port = "{}"
poll_period_ms = 200
low_battery_v = 22.0

[reconnect]
initial_ms = 20
max_ms = 200
"#,
        g.path().display(),
        c.path().display(),
        m.path().display()
    );
    let cfg_path = dir.path().join("robot.toml");
    std::fs::write(&cfg_path, toml).unwrap();
    // The GPS and compass simulators stay silent (never fed); the controller reports faults.
    let (_gps_tx, gps_rx) = mpsc::channel(16);
    tokio::spawn(gps_sim::run(g, gps_rx, GpsSimConfig::default()));
    let (_compass_tx, compass_rx) = mpsc::channel(16);
    tokio::spawn(compass_sim::run(c, compass_rx));
    let (out_tx, _out_rx) = watch::channel(MotorOutput::default());
    tokio::spawn(roboteq_sim::run(
        m,
        RoboteqSimConfig {
            fault_flags: 5,
            battery_dv: 218,
            ..RoboteqSimConfig::default()
        },
        out_tx,
    ));

    let gcs = UdpSocket::bind("127.0.0.1:0").unwrap();
    let port = gcs.local_addr().unwrap().port();
    let mut bridge = Run::start(&cfg_path, &format!("udpout:127.0.0.1:{port}"), dir.path());
    let heard = tokio::task::spawn_blocking(move || listen(&gcs, Duration::from_secs(30)))
        .await
        .unwrap();
    println!("heard: {heard:?}");
    assert!(heard.done(), "heard {heard:?}; stderr:\n{}", bridge.log());
    let sev = |t: &str| {
        heard
            .texts
            .iter()
            .filter(|(_, x)| x == t)
            .map(|(s, _)| *s)
            .collect::<Vec<_>>()
    };
    // Once each, however many polls (every 200 ms) came before the voltage was seen.
    assert_eq!(sev(FAULT), vec![MavSeverity::MAV_SEVERITY_CRITICAL]);
    assert_eq!(sev(LOW), vec![MavSeverity::MAV_SEVERITY_WARNING]);
    let mv = f64::from(heard.voltage_mv.unwrap());
    assert!((mv - 21_800.0).abs() <= 100.0, "voltage_battery {mv} mV");

    let status = bridge.interrupt(Duration::from_secs(20)).await;
    assert!(
        status.is_some_and(|s| s.success()),
        "stderr:\n{}",
        bridge.log()
    );
}
