//! What the ground station is told about the devices: STATUSTEXT for a port lost and back,
//! RoboteQ fault flags set and cleared, a command the controller does not acknowledge, a low
//! battery; SYS_STATUS with the battery voltage. Through the drivers ([`spawn_drivers`]) and
//! the vehicle, on in-memory streams, with tokio's paused clock (the drivers' timeouts and
//! backoff run in simulated time, so the test takes well under a second).
#![allow(clippy::unwrap_used, clippy::expect_used)]

use std::io;
use std::sync::{Arc, Mutex};
use std::time::Duration;

use tokio::io::{AsyncReadExt, AsyncWriteExt, DuplexStream, duplex};
use tokio::sync::watch;
use tramline_bridge::devices::MotorSink;
use tramline_bridge::devices::driver::roboteq::RoboteqConfig;
use tramline_bridge::devices::driver::{Backoff, Connector, Once};
use tramline_bridge::devices::simulators::bench::{self, SimOptions};
use tramline_bridge::devices::simulators::roboteq::RoboteqSimConfig;
use tramline_bridge::devices::wired::{DriverDevices, DriverOptions, Level, Notice, spawn_drivers};
use tramline_bridge::mavlink::dialect::{MavMessage, MavSeverity, MavSysStatusSensor};
use tramline_bridge::mavlink::params::Params;
use tramline_bridge::mavlink::telemetry::SYS_STATUS;
use tramline_bridge::mavlink::text;
use tramline_bridge::mavlink::vehicle::{Vehicle, VehicleConfig};
use tramline_core::autopilot::{AutopilotConfig, WheelCommand};
use tramline_core::geo::LatLon;
use tramline_core::kinematics::WheelSpeeds;

const CRITICAL: MavSeverity = MavSeverity::MAV_SEVERITY_CRITICAL;
const WARNING: MavSeverity = MavSeverity::MAV_SEVERITY_WARNING;
const INFO: MavSeverity = MavSeverity::MAV_SEVERITY_INFO;

fn vehicle() -> Vehicle {
    let cfg = VehicleConfig {
        autopilot: AutopilotConfig::default(),
        home: LatLon::new(36.94, 30.84).unwrap(),
        version: (0, 1, 0),
    };
    Vehicle::new(cfg, Params::default(), None).unwrap()
}

/// The STATUSTEXTs the vehicle sends for `notices`, as (severity, text).
fn statustexts(v: &mut Vehicle, notices: &[Notice]) -> Vec<(MavSeverity, String)> {
    let mut out = Vec::new();
    for n in notices {
        v.notice(n, &mut out);
    }
    out.iter()
        .filter_map(|o| match &o.msg {
            MavMessage::STATUSTEXT(t) => Some((t.severity, text(&t.text))),
            _ => None,
        })
        .collect()
}

/// Lets `secs` of (paused-clock) time pass while the drivers work, collecting their notices.
async fn run_for(dev: &mut DriverDevices, secs: f64, notices: &mut Vec<Notice>) {
    let steps = (secs / 0.05).ceil() as u64;
    for _ in 0..steps {
        tokio::time::sleep(Duration::from_millis(50)).await;
        notices.append(&mut dev.take_notices());
    }
}

/// Runs until `pred` holds for the notices gathered (at most `secs`).
async fn run_until(
    dev: &mut DriverDevices,
    secs: f64,
    notices: &mut Vec<Notice>,
    pred: impl Fn(&[Notice]) -> bool,
) {
    let steps = (secs / 0.05).ceil() as u64;
    for _ in 0..steps {
        if pred(notices) {
            return;
        }
        tokio::time::sleep(Duration::from_millis(50)).await;
        notices.append(&mut dev.take_notices());
    }
    panic!("not seen within {secs} s; notices: {notices:?}");
}

fn has(notices: &[Notice], text: &str) -> bool {
    notices.iter().any(|n| n.text == text)
}

fn options() -> DriverOptions {
    DriverOptions {
        backoff: Backoff {
            initial: Duration::from_millis(100),
            max: Duration::from_millis(400),
        },
        // The scripted devices here say nothing to configuration commands.
        configure_compass: false,
        roboteq: RoboteqConfig {
            poll_period: Duration::from_millis(200),
            ..RoboteqConfig::default()
        },
        compass_mounting_offset_deg: 0.0,
    }
}

/// The RoboteQ simulator reporting `FF=5` and a 21.8 V battery (`V=135:218:4980`): one
/// CRITICAL with the fault names and one WARNING for the battery, however many polls; the
/// battery voltage in SYS_STATUS, the battery and motor outputs unhealthy.
#[tokio::test(start_paused = true)]
async fn roboteq_faults_and_a_low_battery_reach_the_ground_station() {
    let opts = SimOptions {
        motors: RoboteqSimConfig {
            fault_flags: 5,
            battery_dv: 218,
            ..RoboteqSimConfig::default()
        },
        ..SimOptions::default()
    };
    let (_sims, ends) = bench::spawn_duplex(opts);
    let mut dev = spawn_drivers(ends.gps, ends.compass, ends.motors, options());
    let mut notices = Vec::new();
    // Ten polls at 200 ms.
    run_for(&mut dev, 2.0, &mut notices).await;
    let mut v = vehicle();
    assert_eq!(
        statustexts(&mut v, &notices),
        vec![
            (
                CRITICAL,
                "RoboteQ fault: overheat, undervoltage".to_string()
            ),
            (WARNING, "Battery low: 21.8 V (below 22.0 V)".to_string()),
        ]
    );
    let status = dev.motor_status();
    v.set_motor_status(&status);
    let mut out = Vec::new();
    v.control(Default::default(), None, None, dev.answering(), &mut out);
    let Some(MavMessage::SYS_STATUS(s)) = v.build(SYS_STATUS) else {
        panic!("no SYS_STATUS");
    };
    let mv = f64::from(s.voltage_battery);
    assert!((mv - 21_800.0).abs() <= 100.0, "voltage_battery {mv} mV");
    let battery = MavSysStatusSensor::MAV_SYS_STATUS_SENSOR_BATTERY;
    let motors = MavSysStatusSensor::MAV_SYS_STATUS_SENSOR_MOTOR_OUTPUTS;
    assert!(s.onboard_control_sensors_present.contains(battery));
    assert!(!s.onboard_control_sensors_health.contains(battery));
    assert!(!s.onboard_control_sensors_health.contains(motors));
    dev.shutdown(Duration::from_secs(1)).await;
}

/// A healthy controller: 24.5 V in SYS_STATUS, battery healthy, no notice at all.
#[tokio::test(start_paused = true)]
async fn a_healthy_controller_says_nothing_and_reports_its_voltage() {
    let (_sims, ends) = bench::spawn_duplex(SimOptions::default());
    let mut dev = spawn_drivers(ends.gps, ends.compass, ends.motors, options());
    let mut notices = Vec::new();
    run_for(&mut dev, 1.0, &mut notices).await;
    assert_eq!(notices, vec![]);
    let mut v = vehicle();
    v.set_motor_status(&dev.motor_status());
    let Some(MavMessage::SYS_STATUS(s)) = v.build(SYS_STATUS) else {
        panic!("no SYS_STATUS");
    };
    let mv = f64::from(s.voltage_battery);
    assert!((mv - 24_500.0).abs() <= 100.0, "voltage_battery {mv} mV");
    let battery = MavSysStatusSensor::MAV_SYS_STATUS_SENSOR_BATTERY;
    assert!(s.onboard_control_sensors_health.contains(battery));
    dev.shutdown(Duration::from_secs(1)).await;
}

/// What the scripted controller answers.
#[derive(Debug, Clone, Copy)]
struct Script {
    ff: u16,
    battery_dv: i64,
    /// Answer `!M` with `+` (else nothing; `!G` and the rest are always accepted).
    ack_motors: bool,
}

/// A RoboteQ without echo that answers by `script`; unplugged (its stream dropped) when the
/// script's sender is dropped.
async fn scripted(mut s: DuplexStream, mut script: watch::Receiver<Script>) {
    let mut line = Vec::new();
    let mut buf = [0u8; 256];
    loop {
        let n = tokio::select! {
            r = s.read(&mut buf) => match r {
                Ok(0) | Err(_) => return,
                Ok(n) => n,
            },
            c = script.changed() => {
                if c.is_err() {
                    return;
                }
                continue;
            }
        };
        for &b in &buf[..n] {
            if b != b'\r' {
                line.push(b);
                continue;
            }
            let sc = *script.borrow();
            let reply = match line.as_slice() {
                b"?FF" => Some(format!("FF={}\r", sc.ff)),
                b"?V" => Some(format!("V=135:{}:4980\r", sc.battery_dv)),
                l if l.starts_with(b"!M") && !sc.ack_motors => None,
                _ => Some("+\r".to_string()),
            };
            line.clear();
            if let Some(r) = reply
                && s.write_all(r.as_bytes()).await.is_err()
            {
                return;
            }
        }
    }
}

/// Faults set then cleared; a battery that falls, recovers a little (no new warning), recovers
/// by more than 0.5 V and falls again (a second warning); `!M` unacknowledged for several
/// commands (one CRITICAL when the driver stops the motors), then acknowledged again (INFO).
#[tokio::test(start_paused = true)]
async fn scripted_roboteq_faults_clear_battery_and_unacknowledged_commands() {
    let (script_tx, script_rx) = watch::channel(Script {
        ff: 0,
        battery_dv: 245,
        ack_motors: true,
    });
    let (m_drv, m_dev) = duplex(4096);
    tokio::spawn(scripted(m_dev, script_rx));
    let (g_drv, _g_dev) = duplex(4096);
    let (c_drv, _c_dev) = duplex(4096);
    let mut dev = spawn_drivers(
        Once::new("sim:gps", g_drv),
        Once::new("sim:compass", c_drv),
        Once::new("/dev/ttyACM0", m_drv),
        options(),
    );
    let mut notices = Vec::new();
    run_for(&mut dev, 0.5, &mut notices).await;
    assert_eq!(notices, vec![], "a healthy start is quiet");

    script_tx.send_modify(|s| s.ff = 5);
    let fault = "RoboteQ fault: overheat, undervoltage";
    run_until(&mut dev, 2.0, &mut notices, |n| has(n, fault)).await;
    run_for(&mut dev, 1.0, &mut notices).await;
    script_tx.send_modify(|s| s.ff = 0);
    let cleared = "RoboteQ faults cleared";
    run_until(&mut dev, 2.0, &mut notices, |n| has(n, cleared)).await;

    script_tx.send_modify(|s| s.battery_dv = 218);
    let low = "Battery low: 21.8 V (below 22.0 V)";
    run_until(&mut dev, 2.0, &mut notices, |n| has(n, low)).await;
    // 22.1 V: above the level, within the 0.5 V that re-arms the warning.
    script_tx.send_modify(|s| s.battery_dv = 221);
    run_for(&mut dev, 1.0, &mut notices).await;
    script_tx.send_modify(|s| s.battery_dv = 230);
    run_for(&mut dev, 1.0, &mut notices).await;
    assert!(!dev.motor_status().battery_low);
    script_tx.send_modify(|s| s.battery_dv = 219);
    let low2 = "Battery low: 21.9 V (below 22.0 V)";
    run_until(&mut dev, 2.0, &mut notices, |n| has(n, low2)).await;

    script_tx.send_modify(|s| s.ack_motors = false);
    let w = WheelCommand::from_speeds(WheelSpeeds::new(0.45, 0.30), 1.508);
    let (l, r) = w.roboteq();
    for k in 0..4 {
        dev.send(k as f64, w).unwrap();
        run_for(&mut dev, 0.6, &mut notices).await;
    }
    assert!(dev.motor_status().failures >= 4, "{:?}", dev.motor_status());
    script_tx.send_modify(|s| s.ack_motors = true);
    dev.send(5.0, w).unwrap();
    let again = "RoboteQ answering again";
    run_until(&mut dev, 2.0, &mut notices, |n| has(n, again)).await;

    let mut v = vehicle();
    assert_eq!(
        statustexts(&mut v, &notices),
        vec![
            (CRITICAL, fault.to_string()),
            (INFO, cleared.to_string()),
            (WARNING, low.to_string()),
            (WARNING, low2.to_string()),
            (
                CRITICAL,
                format!("RoboteQ: !M {l} {r} no reply, motors stopped")
            ),
            (INFO, again.to_string()),
        ]
    );
    dev.shutdown(Duration::from_secs(1)).await;
}

/// A port that can be unplugged: `connect` fails ("No such file or directory") while empty.
#[derive(Clone)]
struct Plug {
    name: &'static str,
    slot: Arc<Mutex<Option<DuplexStream>>>,
}

impl Plug {
    fn new(name: &'static str) -> Self {
        Self {
            name,
            slot: Arc::new(Mutex::new(None)),
        }
    }

    /// Plugs a new device in; returns the device's end of the stream.
    fn plug(&self) -> DuplexStream {
        let (drv, device) = duplex(4096);
        *self.slot.lock().unwrap() = Some(drv);
        device
    }
}

impl Connector for Plug {
    type Stream = DuplexStream;

    async fn connect(&mut self) -> io::Result<Option<DuplexStream>> {
        match self.slot.lock().unwrap().take() {
            Some(s) => Ok(Some(s)),
            None => Err(io::Error::new(
                io::ErrorKind::NotFound,
                "No such file or directory",
            )),
        }
    }

    fn name(&self) -> String {
        self.name.to_string()
    }
}

/// The GPS and the RoboteQ unplugged and plugged back, the compass plugged in late: one
/// notice per change whatever the number of reconnection attempts, with the ports' paths.
#[tokio::test(start_paused = true)]
async fn ports_lost_and_back_are_reported_once_per_change() {
    let gps = Plug::new("/dev/ttyUSB0");
    let compass = Plug::new("/dev/ttyUSB1");
    let motors = Plug::new("/dev/ttyACM0");
    let gps_dev = gps.plug();
    let (script_tx, script_rx) = watch::channel(Script {
        ff: 0,
        battery_dv: 245,
        ack_motors: true,
    });
    tokio::spawn(scripted(motors.plug(), script_rx));
    let mut dev = spawn_drivers(gps.clone(), compass.clone(), motors.clone(), options());
    let mut notices = Vec::new();
    let no_compass = "Compass port cannot open: /dev/ttyUSB1";
    run_until(&mut dev, 2.0, &mut notices, |n| has(n, no_compass)).await;
    // Three seconds of attempts every 100..400 ms: no more notices.
    run_for(&mut dev, 3.0, &mut notices).await;
    let _compass_dev = compass.plug();
    run_until(&mut dev, 2.0, &mut notices, |n| has(n, "Compass port back")).await;

    drop(gps_dev);
    let gps_lost = "GPS port lost: /dev/ttyUSB0";
    run_until(&mut dev, 2.0, &mut notices, |n| has(n, gps_lost)).await;
    run_for(&mut dev, 3.0, &mut notices).await;
    let _gps_dev = gps.plug();
    run_until(&mut dev, 2.0, &mut notices, |n| has(n, "GPS port back")).await;

    // The controller unplugged: dropping its script ends its task and its end of the stream.
    drop(script_tx);
    let motors_lost = "RoboteQ port lost: /dev/ttyACM0";
    run_until(&mut dev, 3.0, &mut notices, |n| has(n, motors_lost)).await;
    run_for(&mut dev, 2.0, &mut notices).await;
    let (script_tx, script_rx) = watch::channel(Script {
        ff: 0,
        battery_dv: 245,
        ack_motors: true,
    });
    tokio::spawn(scripted(motors.plug(), script_rx));
    run_until(&mut dev, 2.0, &mut notices, |n| has(n, "RoboteQ port back")).await;

    let mut v = vehicle();
    assert_eq!(
        statustexts(&mut v, &notices),
        vec![
            (WARNING, no_compass.to_string()),
            (INFO, "Compass port back".to_string()),
            (WARNING, gps_lost.to_string()),
            (INFO, "GPS port back".to_string()),
            (CRITICAL, motors_lost.to_string()),
            (INFO, "RoboteQ port back".to_string()),
        ]
    );
    assert!(
        notices
            .iter()
            .all(|n| n.level != Level::Info || n.text.ends_with("back"))
    );
    drop(script_tx);
    dev.shutdown(Duration::from_secs(1)).await;
}

/// A notice longer than a STATUSTEXT (all eight fault bits) goes in 50-character chunks with
/// one non-zero id and chunk_seq 0, 1, …; reassembled it is the whole text.
#[test]
fn a_long_notice_goes_in_chunks() {
    let text_in = "RoboteQ fault: overheat, overvoltage, undervoltage, short circuit, \
                   emergency stop, sensor or script fault, MOSFET failure, default \
                   configuration loaded";
    let mut v = vehicle();
    let mut out = Vec::new();
    v.notice(
        &Notice {
            level: Level::Critical,
            text: text_in.to_string(),
        },
        &mut out,
    );
    let chunks: Vec<_> = out
        .iter()
        .filter_map(|o| match &o.msg {
            MavMessage::STATUSTEXT(t) => Some(t.clone()),
            _ => None,
        })
        .collect();
    assert_eq!(chunks.len(), text_in.len().div_ceil(50));
    assert!(chunks.iter().all(|c| c.id != 0 && c.id == chunks[0].id));
    assert!(chunks.iter().all(|c| c.severity == CRITICAL));
    let seqs: Vec<u8> = chunks.iter().map(|c| c.chunk_seq).collect();
    assert_eq!(seqs, (0..chunks.len() as u8).collect::<Vec<_>>());
    let whole: String = chunks.iter().map(|c| text(&c.text)).collect();
    assert_eq!(whole, text_in);
}
