//! Drivers against their device simulators over in-memory streams: what the simulator was fed
//! comes back out of the driver, and a scripted RoboteQ conversation byte for byte.
#![allow(clippy::unwrap_used, clippy::expect_used)]

use std::time::Duration;

use tokio::io::{AsyncReadExt, AsyncWriteExt, DuplexStream, duplex};
use tokio::sync::{mpsc, watch};
use tokio::time::timeout;
use tramline_bridge::devices::driver::compass::{CompassDriver, CompassEvent};
use tramline_bridge::devices::driver::gps::{GpsDriver, GpsEvent};
use tramline_bridge::devices::driver::roboteq::{
    MotorCommand, MotorEvent, RoboteqConfig, RoboteqDriver, RoboteqStatus,
};
use tramline_bridge::devices::driver::{Backoff, LinkEvent, Once, shutdown_pair};
use tramline_bridge::devices::hmr3000::ConfigReply;
use tramline_bridge::devices::simulators::compass::{self as compass_sim, CompassSample};
use tramline_bridge::devices::simulators::gps::{self as gps_sim, GpsEpoch, GpsSimConfig};
use tramline_bridge::devices::simulators::roboteq::{
    self as roboteq_sim, MotorOutput, RoboteqSimConfig,
};
use tramline_core::geo::{En, EnuFrame, LatLon};
use tramline_core::kinematics::{Pose, WheelSpeeds};
use tramline_core::sensors::{CompassReading, FixQuality};
use tramline_core::sim::{CompassStatus, Plant, SimConfig};

const T: Duration = Duration::from_secs(10);

async fn next<T>(rx: &mut mpsc::Receiver<T>) -> T {
    timeout(T, rx.recv())
        .await
        .expect("timed out")
        .expect("closed")
}

async fn wait_for<T: Clone>(rx: &mut watch::Receiver<T>, f: impl FnMut(&T) -> bool) -> T {
    timeout(T, rx.wait_for(f))
        .await
        .expect("timed out")
        .expect("closed")
        .clone()
}

/// The core simulator's GPS fixes, through the NMEA simulator and the driver, come back to
/// NMEA's printed precision (1e-7 minute; asserted to 1e-7 degree).
#[tokio::test]
async fn gps_driver_returns_the_plants_fixes() {
    let origin = LatLon::new(36.94, 30.84).unwrap();
    let mut plant = Plant::new(
        &SimConfig::paper(),
        EnuFrame::new(origin).unwrap(),
        Pose {
            position: En {
                east_m: 0.0,
                north_m: 0.0,
            },
            heading_deg: 30.0,
        },
        7,
    )
    .unwrap();
    let (a, b) = duplex(4096);
    let (epoch_tx, epoch_rx) = mpsc::channel(8);
    let sim = tokio::spawn(gps_sim::run(b, epoch_rx, GpsSimConfig::default()));
    let (ev_tx, mut ev_rx) = mpsc::channel(64);
    let (driver, mut stats) = GpsDriver::new(ev_tx, Backoff::default());
    let (_trigger, shutdown) = shutdown_pair();
    let drv = tokio::spawn(driver.run(Once::new("gps", a), shutdown));

    assert_eq!(next(&mut ev_rx).await, GpsEvent::Link(LinkEvent::Connected));
    let mut fed = Vec::new();
    for i in 1..=50 {
        let t = f64::from(i) * 0.1;
        plant.advance(t, WheelSpeeds::new(0.6, 0.5)).unwrap();
        let fix = plant.gps();
        fed.push(fix);
        epoch_tx
            .send(GpsEpoch {
                utc_s: 45_000.0 + t,
                fix: Some(fix),
                speed_mps: Some(0.55),
                course_deg: Some(30.0),
            })
            .await
            .unwrap();
    }
    for want in &fed {
        let GpsEvent::Fix(got) = next(&mut ev_rx).await else {
            panic!("expected a fix")
        };
        assert!((got.position.lat_deg - want.position.lat_deg).abs() < 1e-7);
        assert!((got.position.lon_deg - want.position.lon_deg).abs() < 1e-7);
        assert_eq!(got.quality, want.quality);
        let round = |x: Option<f64>, k: f64| x.map(|v| (v * k).round() / k);
        assert_eq!(got.hdop, round(want.hdop, 10.0));
        match (got.sigma_m, want.sigma_m) {
            (Some(g), Some(w)) => assert!((g - w).abs() <= 0.0005 + 1e-12),
            (g, w) => assert_eq!(g, w),
        }
    }
    let s = wait_for(&mut stats, |s| s.messages >= 150).await;
    assert_eq!(s.rejected, 0);
    drop(epoch_tx);
    timeout(T, sim).await.unwrap().unwrap().unwrap();
    // The simulator closed its end: the driver reports it and, its connector exhausted, stops.
    assert!(matches!(
        next(&mut ev_rx).await,
        GpsEvent::Link(LinkEvent::Disconnected(_))
    ));
    timeout(T, drv).await.unwrap().unwrap();
}

#[tokio::test]
async fn gps_without_a_fix_reports_no_fix() {
    let (a, b) = duplex(4096);
    let (epoch_tx, epoch_rx) = mpsc::channel(8);
    tokio::spawn(gps_sim::run(b, epoch_rx, GpsSimConfig::default()));
    let (ev_tx, mut ev_rx) = mpsc::channel(64);
    let (driver, _) = GpsDriver::new(ev_tx, Backoff::default());
    let (_trigger, shutdown) = shutdown_pair();
    tokio::spawn(driver.run(Once::new("gps", a), shutdown));
    assert_eq!(next(&mut ev_rx).await, GpsEvent::Link(LinkEvent::Connected));
    epoch_tx
        .send(GpsEpoch {
            utc_s: 1.0,
            fix: None,
            speed_mps: None,
            course_deg: None,
        })
        .await
        .unwrap();
    assert_eq!(next(&mut ev_rx).await, GpsEvent::NoFix(FixQuality::Invalid));
}

/// The driver configures the compass (which sends nothing before), then each fed reading
/// comes back with its validity and status; headings to the HMR3000's 0.1°.
#[tokio::test]
async fn compass_driver_configures_and_returns_the_readings() {
    let (a, b) = duplex(4096);
    let (tx, rx) = mpsc::channel(8);
    tokio::spawn(compass_sim::run(b, rx));
    let (ev_tx, mut ev_rx) = mpsc::channel(64);
    let (driver, _) = CompassDriver::new(ev_tx, Backoff::default());
    let (_trigger, shutdown) = shutdown_pair();
    tokio::spawn(driver.run(Once::new("compass", a), shutdown));
    assert_eq!(
        next(&mut ev_rx).await,
        CompassEvent::Link(LinkEvent::Connected)
    );
    for _ in 0..3 {
        assert_eq!(
            next(&mut ev_rx).await,
            CompassEvent::Configured(ConfigReply::Ok)
        );
    }
    let samples = [
        (85.93, true, CompassStatus::Normal),
        (359.97, true, CompassStatus::Normal),
        (72.9, true, CompassStatus::Warning),
        (10.0, false, CompassStatus::Alarm),
        (123.45, true, CompassStatus::Normal),
    ];
    for (h, valid, status) in samples {
        tx.send(CompassSample::new(
            CompassReading {
                heading_deg: h,
                valid,
                warning: false,
            },
            status,
        ))
        .await
        .unwrap();
        let CompassEvent::Reading {
            reading,
            status: got_status,
            ..
        } = next(&mut ev_rx).await
        else {
            panic!("expected a reading")
        };
        assert_eq!(got_status, status);
        assert_eq!(reading.valid, valid);
        if valid {
            let d = (reading.heading_deg - h + 540.0).rem_euclid(360.0) - 180.0;
            assert!(d.abs() <= 0.05 + 1e-9, "{h} -> {}", reading.heading_deg);
        }
    }
}

struct Robot {
    cmd: watch::Sender<MotorCommand>,
    events: mpsc::Receiver<MotorEvent>,
    status: watch::Receiver<RoboteqStatus>,
    motors: watch::Receiver<MotorOutput>,
    trigger: tramline_bridge::devices::driver::ShutdownTrigger,
    driver: tokio::task::JoinHandle<()>,
}

fn robot(cfg: RoboteqConfig) -> Robot {
    let (a, b) = duplex(4096);
    let (out_tx, motors) = watch::channel(MotorOutput::default());
    tokio::spawn(roboteq_sim::run(b, RoboteqSimConfig::default(), out_tx));
    let (cmd, cmd_rx) = watch::channel(MotorCommand::STOP);
    let (ev_tx, events) = mpsc::channel(64);
    let (driver, status) = RoboteqDriver::new(cmd_rx, ev_tx, cfg);
    let (trigger, shutdown) = shutdown_pair();
    let driver = tokio::spawn(driver.run(Once::new("roboteq", a), shutdown));
    Robot {
        cmd,
        events,
        status,
        motors,
        trigger,
        driver,
    }
}

/// Commands reach the simulated motors unchanged; faults and battery are polled; shutdown
/// stops the motors.
#[tokio::test(start_paused = true)]
async fn roboteq_commands_round_trip_and_shutdown_stops() {
    let mut r = robot(RoboteqConfig::default());
    assert_eq!(
        next(&mut r.events).await,
        MotorEvent::Link(LinkEvent::Connected)
    );
    wait_for(&mut r.status, |s| s.watchdog_set && s.battery_v.is_some()).await;
    for (left, right) in [(500, 480), (-1000, 1000), (0, 0), (250, -250)] {
        r.cmd.send(MotorCommand { left, right }).unwrap();
        let m = wait_for(&mut r.motors, |m| (m.ch1, m.ch2) == (left, right)).await;
        assert!(!m.watchdog_tripped);
        let s = wait_for(&mut r.status, |s| {
            s.acknowledged == Some(MotorCommand { left, right })
        })
        .await;
        assert_eq!(s.battery_v, Some(24.5));
        assert_eq!(s.faults.map(|f| f.0), Some(0));
    }
    assert_eq!(r.motors.borrow().ch1, 250);
    r.trigger.fire();
    timeout(T, r.driver).await.unwrap().unwrap();
    let m = wait_for(&mut r.motors, |m| (m.ch1, m.ch2) == (0, 0)).await;
    assert!(
        !m.watchdog_tripped,
        "stopped by the command, not the watchdog"
    );
    let mut saw_stop = false;
    while let Ok(ev) = r.events.try_recv() {
        saw_stop |= ev == MotorEvent::ShutdownStop { acknowledged: true };
    }
    assert!(saw_stop);
}

/// When commands stop coming (the companion hung), the controller's watchdog stops the
/// motors; the next command moves them again.
#[tokio::test(start_paused = true)]
async fn the_watchdog_stops_the_motors_when_commands_stop() {
    let mut r = robot(RoboteqConfig {
        watchdog_ms: 300,
        ..RoboteqConfig::default()
    });
    wait_for(&mut r.status, |s| s.watchdog_set).await;
    r.cmd
        .send(MotorCommand {
            left: 400,
            right: 400,
        })
        .unwrap();
    wait_for(&mut r.motors, |m| m.ch1 == 400).await;
    let m = wait_for(&mut r.motors, |m| m.watchdog_tripped).await;
    assert_eq!((m.ch1, m.ch2), (0, 0));
    r.cmd
        .send(MotorCommand {
            left: 400,
            right: 400,
        })
        .unwrap();
    let m = wait_for(&mut r.motors, |m| m.ch1 == 400).await;
    assert!(!m.watchdog_tripped);
}

/// A scripted peer: reads exactly the expected bytes, then writes the reply.
async fn script(mut peer: DuplexStream, steps: Vec<(&'static str, Option<&'static str>)>) {
    for (expect, reply) in steps {
        let mut buf = vec![0u8; expect.len()];
        timeout(T, peer.read_exact(&mut buf))
            .await
            .unwrap()
            .unwrap();
        assert_eq!(String::from_utf8_lossy(&buf), expect);
        if let Some(r) = reply {
            peer.write_all(r.as_bytes()).await.unwrap();
        }
    }
    // Hold the line open until the driver is done.
    let mut rest = Vec::new();
    let _ = timeout(T, peer.read_to_end(&mut rest)).await;
}

/// The conversation byte for byte, with echo: the watchdog is set; a command is rejected
/// (`-`), retried, gets no reply; the driver then stops both channels and reports.
#[tokio::test(start_paused = true)]
async fn scripted_conversation_rejection_and_missing_reply() {
    let (a, b) = duplex(4096);
    let peer = tokio::spawn(script(
        b,
        vec![
            ("^RWD 500\r", Some("^RWD 500\r+\r")),
            ("?FF\r", Some("?FF\rFF=4\r")),
            ("?V\r", Some("?V\rV=135:118:4980\r")),
            ("!M 300 -300\r", Some("!M 300 -300\r-\r")),
            ("!M 300 -300\r", None),
            ("!G 1 0\r", Some("!G 1 0\r+\r")),
            ("!G 2 0\r", Some("!G 2 0\r+\r")),
        ],
    ));
    let (cmd, cmd_rx) = watch::channel(MotorCommand::STOP);
    let (ev_tx, mut events) = mpsc::channel(64);
    let cfg = RoboteqConfig {
        poll_period: Duration::from_secs(3600),
        ..RoboteqConfig::default()
    };
    let (driver, mut status) = RoboteqDriver::new(cmd_rx, ev_tx, cfg);
    let (trigger, shutdown) = shutdown_pair();
    let drv = tokio::spawn(driver.run(Once::new("roboteq", a), shutdown));
    assert_eq!(
        next(&mut events).await,
        MotorEvent::Link(LinkEvent::Connected)
    );
    // The first poll is at once: undervoltage (4) and 11.8 V.
    let s = wait_for(&mut status, |s| s.battery_v.is_some()).await;
    assert!(s.watchdog_set);
    assert_eq!(s.battery_v, Some(11.8));
    assert_eq!(s.faults.map(|f| f.names()), Some(vec!["undervoltage"]));
    assert_eq!(
        next(&mut events).await,
        MotorEvent::Faults(tramline_bridge::devices::roboteq::FaultFlags(4))
    );
    // 11.8 V is below the default low level (22.0 V, the paper's 24 V pack).
    assert_eq!(
        next(&mut events).await,
        MotorEvent::BatteryLow {
            volts: 11.8,
            level: 22.0
        }
    );
    cmd.send(MotorCommand {
        left: 300,
        right: -300,
    })
    .unwrap();
    assert_eq!(
        next(&mut events).await,
        MotorEvent::CommandFailed {
            command: "!M 300 -300".into(),
            reason: "no reply".into()
        }
    );
    assert_eq!(
        next(&mut events).await,
        MotorEvent::StoppedAfterFailure { acknowledged: true }
    );
    let s = *status.borrow();
    assert_eq!(s.failures, 1);
    assert_eq!(s.acknowledged, Some(MotorCommand::STOP));
    drop(trigger);
    let _ = timeout(T, drv).await;
    peer.abort();
}

/// `left_channel = 2`: the left command goes to channel 2.
#[tokio::test(start_paused = true)]
async fn the_left_side_can_be_on_channel_2() {
    let mut r = robot(RoboteqConfig {
        left_channel: 2,
        ..RoboteqConfig::default()
    });
    wait_for(&mut r.status, |s| s.watchdog_set).await;
    r.cmd
        .send(MotorCommand {
            left: 100,
            right: 900,
        })
        .unwrap();
    let m = wait_for(&mut r.motors, |m| m.ch1 != 0).await;
    assert_eq!((m.ch1, m.ch2), (900, 100));
}

/// With `echo_off`, the exact start-up, command and shutdown bytes.
#[tokio::test(start_paused = true)]
async fn scripted_conversation_echo_off_and_shutdown_stop() {
    let (a, b) = duplex(4096);
    let peer = tokio::spawn(script(
        b,
        vec![
            ("^ECHOF 1\r", Some("^ECHOF 1\r+\r")),
            ("^RWD 250\r", Some("+\r")),
            ("?FF\r", Some("FF=0\r")),
            ("?V\r", Some("V=135:241:4980\r")),
            ("!M 10 20\r", Some("+\r")),
            ("!M 0 0\r", Some("+\r")),
        ],
    ));
    let (cmd, cmd_rx) = watch::channel(MotorCommand::STOP);
    let (ev_tx, mut events) = mpsc::channel(64);
    let cfg = RoboteqConfig {
        echo_off: true,
        watchdog_ms: 250,
        poll_period: Duration::from_secs(3600),
        ..RoboteqConfig::default()
    };
    let (driver, mut status) = RoboteqDriver::new(cmd_rx, ev_tx, cfg);
    let (trigger, shutdown) = shutdown_pair();
    let drv = tokio::spawn(driver.run(Once::new("roboteq", a), shutdown));
    let s = wait_for(&mut status, |s| s.battery_v.is_some()).await;
    assert_eq!(s.battery_v, Some(24.1));
    cmd.send(MotorCommand {
        left: 10,
        right: 20,
    })
    .unwrap();
    wait_for(&mut status, |s| {
        s.acknowledged
            == Some(MotorCommand {
                left: 10,
                right: 20,
            })
    })
    .await;
    trigger.fire();
    timeout(T, drv).await.unwrap().unwrap();
    let mut seen = Vec::new();
    while let Ok(ev) = events.try_recv() {
        seen.push(ev);
    }
    assert!(
        seen.contains(&MotorEvent::ShutdownStop { acknowledged: true }),
        "{seen:?}"
    );
    peer.abort();
}

/// A command out of range is not sent: reported, and the motors are stopped.
#[tokio::test(start_paused = true)]
async fn an_out_of_range_command_is_refused_and_stops() {
    let mut r = robot(RoboteqConfig::default());
    wait_for(&mut r.status, |s| s.watchdog_set).await;
    r.cmd
        .send(MotorCommand {
            left: 500,
            right: 500,
        })
        .unwrap();
    wait_for(&mut r.motors, |m| m.ch1 == 500).await;
    r.cmd
        .send(MotorCommand {
            left: 1500,
            right: 0,
        })
        .unwrap();
    loop {
        match next(&mut r.events).await {
            MotorEvent::CommandFailed { command, reason } => {
                assert_eq!(command, "!M 1500 0");
                assert!(reason.starts_with("not sent: "), "{reason}");
                break;
            }
            MotorEvent::Link(_) | MotorEvent::Faults(_) => {}
            other => panic!("unexpected {other:?}"),
        }
    }
    assert_eq!(
        next(&mut r.events).await,
        MotorEvent::StoppedAfterFailure { acknowledged: true }
    );
    let m = wait_for(&mut r.motors, |m| m.ch1 == 0 && m.ch2 == 0).await;
    assert!(!m.watchdog_tripped);
}

/// Line noise, a cut sentence and a bad checksum on the port: skipped and counted by the
/// driver, and the good sentence after them still gives its fix.
#[tokio::test]
async fn the_gps_driver_skips_and_counts_bad_input() {
    let (a, mut b) = duplex(4096);
    let (ev_tx, mut ev_rx) = mpsc::channel(64);
    let (driver, mut stats) = GpsDriver::new(ev_tx, Backoff::default());
    let (_trigger, shutdown) = shutdown_pair();
    tokio::spawn(driver.run(Once::new("gps", a), shutdown));
    assert_eq!(next(&mut ev_rx).await, GpsEvent::Link(LinkEvent::Connected));
    let good = "$GPGGA,123519.00,3852.1234567,N,03512.7654321,E,4,14,0.7,1075.123,M,36.5,M,1.0,0001*72\r\n";
    let mut bytes = b"\x00\xff\xfe noise\r\n$GPGGA,1235".to_vec();
    bytes.extend_from_slice(good.replace("*72", "*71").as_bytes());
    bytes.extend_from_slice(good.as_bytes());
    b.write_all(&bytes).await.unwrap();
    let GpsEvent::Fix(f) = next(&mut ev_rx).await else {
        panic!("expected the good fix")
    };
    assert_eq!(f.quality, FixQuality::RtkFixed);
    let s = wait_for(&mut stats, |s| s.messages == 1 && s.rejected >= 3).await;
    assert!(s.last_error.unwrap().contains("checksum"));
    // Nothing else came out of the bad bytes.
    assert!(ev_rx.try_recv().is_err());
}
