//! Drivers on real pseudo-terminals, through the serial-port code path (tokio-serial on
//! `/dev/pts/N`), with the device simulators on the master side. The GPS port is unplugged
//! (the pty closed and its by-id style symlink removed) and plugged back under a new pts
//! number: the driver reports the loss, retries with backoff and resumes.
#![allow(clippy::unwrap_used, clippy::expect_used)]

use std::path::Path;
use std::time::Duration;

use tokio::sync::{mpsc, watch};
use tokio::time::timeout;
use tramline_bridge::devices::driver::compass::{CompassDriver, CompassEvent};
use tramline_bridge::devices::driver::gps::{GpsDriver, GpsEvent};
use tramline_bridge::devices::driver::roboteq::{
    MotorCommand, MotorEvent, RoboteqConfig, RoboteqDriver,
};
use tramline_bridge::devices::driver::{Backoff, LinkEvent, shutdown_pair};
use tramline_bridge::devices::port::{Pty, SerialConnector};
use tramline_bridge::devices::simulators::compass::{self as compass_sim, CompassSample};
use tramline_bridge::devices::simulators::gps::{self as gps_sim, GpsEpoch, GpsSimConfig};
use tramline_bridge::devices::simulators::roboteq::{
    self as roboteq_sim, MotorOutput, RoboteqSimConfig,
};
use tramline_core::geo::LatLon;
use tramline_core::sensors::{CompassReading, FixQuality, GpsFix};
use tramline_core::sim::CompassStatus;

const T: Duration = Duration::from_secs(20);

const FAST: Backoff = Backoff {
    initial: Duration::from_millis(10),
    max: Duration::from_millis(100),
};

async fn next<T>(rx: &mut mpsc::Receiver<T>) -> T {
    timeout(T, rx.recv())
        .await
        .expect("timed out")
        .expect("closed")
}

fn fix(lat: f64) -> GpsFix {
    GpsFix {
        position: LatLon::new(lat, 30.8412345).unwrap(),
        quality: FixQuality::RtkFixed,
        hdop: Some(0.7),
        sigma_m: Some(0.02),
    }
}

/// Plugs a "GPS" in: a new pty, the stable symlink pointing at it, a simulator on its master.
fn plug(
    link: &Path,
) -> (
    mpsc::Sender<GpsEpoch>,
    tokio::task::JoinHandle<std::io::Result<()>>,
) {
    let pty = Pty::open().unwrap();
    let _ = std::fs::remove_file(link);
    std::os::unix::fs::symlink(pty.path(), link).unwrap();
    let (tx, rx) = mpsc::channel(8);
    (
        tx,
        tokio::spawn(gps_sim::run(pty, rx, GpsSimConfig::default())),
    )
}

async fn next_fix(rx: &mut mpsc::Receiver<GpsEvent>) -> GpsFix {
    loop {
        match next(rx).await {
            GpsEvent::Fix(f) => return f,
            GpsEvent::Link(_) => {}
            other => panic!("unexpected {other:?}"),
        }
    }
}

#[tokio::test]
async fn gps_on_a_pty_survives_unplug_and_replug() {
    let dir = tempfile::tempdir().unwrap();
    let link = dir.path().join("gps");
    let (tx, sim) = plug(&link);
    let (ev_tx, mut ev) = mpsc::channel(64);
    let (driver, _) = GpsDriver::new(ev_tx, FAST);
    let (trigger, shutdown) = shutdown_pair();
    let drv = tokio::spawn(driver.run(SerialConnector::new(&link, 115_200), shutdown));
    assert_eq!(next(&mut ev).await, GpsEvent::Link(LinkEvent::Connected));

    tx.send(GpsEpoch::new(100.0, fix(36.9412345)))
        .await
        .unwrap();
    let got = next_fix(&mut ev).await;
    assert!((got.position.lat_deg - 36.9412345).abs() < 1e-7);
    assert_eq!(got.sigma_m, Some(0.02));

    // Unplug: the stable link goes first (so a reused pts number is never opened through
    // it), then the simulator ends and drops the pty master: the node vanishes too.
    std::fs::remove_file(&link).unwrap();
    drop(tx);
    timeout(T, sim).await.unwrap().unwrap().unwrap();
    let mut saw_failed_open = false;
    assert!(matches!(
        next(&mut ev).await,
        GpsEvent::Link(LinkEvent::Disconnected(_))
    ));
    // Nothing to open for a while: the driver reports the first failed attempt.
    if let GpsEvent::Link(LinkEvent::ConnectFailed(why)) = next(&mut ev).await {
        saw_failed_open = why.contains("gps");
    }
    assert!(saw_failed_open);

    // Replug under a new pts number behind the same link.
    let (tx, _sim) = plug(&link);
    assert_eq!(next(&mut ev).await, GpsEvent::Link(LinkEvent::Connected));
    tx.send(GpsEpoch::new(101.0, fix(36.9412399)))
        .await
        .unwrap();
    let got = next_fix(&mut ev).await;
    assert!((got.position.lat_deg - 36.9412399).abs() < 1e-7);

    trigger.fire();
    timeout(T, drv).await.unwrap().unwrap();
}

#[tokio::test]
async fn compass_on_a_pty() {
    let pty = Pty::open().unwrap();
    let path = pty.path().to_path_buf();
    let (tx, rx) = mpsc::channel(8);
    tokio::spawn(compass_sim::run(pty, rx));
    let (ev_tx, mut ev) = mpsc::channel(64);
    let (driver, _) = CompassDriver::new(ev_tx, FAST);
    let (trigger, shutdown) = shutdown_pair();
    let drv = tokio::spawn(driver.run(SerialConnector::new(&path, 19_200), shutdown));
    assert_eq!(
        next(&mut ev).await,
        CompassEvent::Link(LinkEvent::Connected)
    );
    // Configured: three `#!0000` replies, then readings flow.
    for _ in 0..3 {
        assert!(matches!(next(&mut ev).await, CompassEvent::Configured(_)));
    }
    tx.send(CompassSample::new(
        CompassReading::new(271.3),
        CompassStatus::Normal,
    ))
    .await
    .unwrap();
    let CompassEvent::Reading { reading, .. } = next(&mut ev).await else {
        panic!("expected a reading")
    };
    assert!((reading.heading_deg - 271.3).abs() < 1e-9);
    trigger.fire();
    timeout(T, drv).await.unwrap().unwrap();
}

#[tokio::test]
async fn roboteq_on_a_pty() {
    let pty = Pty::open().unwrap();
    let path = pty.path().to_path_buf();
    let (out_tx, mut motors) = watch::channel(MotorOutput::default());
    tokio::spawn(roboteq_sim::run(pty, RoboteqSimConfig::default(), out_tx));
    let (cmd, cmd_rx) = watch::channel(MotorCommand::STOP);
    let (ev_tx, mut ev) = mpsc::channel(64);
    let cfg = RoboteqConfig {
        // Real time here: leave the reply generous for a loaded machine.
        reply_timeout: Duration::from_secs(2),
        watchdog_ms: 5000,
        ..RoboteqConfig::default()
    };
    let (driver, mut status) = RoboteqDriver::new(cmd_rx, ev_tx, cfg);
    let (trigger, shutdown) = shutdown_pair();
    let drv = tokio::spawn(driver.run(SerialConnector::new(&path, 115_200), shutdown));
    assert_eq!(next(&mut ev).await, MotorEvent::Link(LinkEvent::Connected));
    timeout(
        T,
        status.wait_for(|s| s.watchdog_set && s.battery_v == Some(24.5)),
    )
    .await
    .unwrap()
    .unwrap();
    cmd.send(MotorCommand {
        left: 640,
        right: -120,
    })
    .unwrap();
    timeout(T, motors.wait_for(|m| (m.ch1, m.ch2) == (640, -120)))
        .await
        .unwrap()
        .unwrap();
    trigger.fire();
    timeout(T, drv).await.unwrap().unwrap();
    let m = *timeout(T, motors.wait_for(|m| m.ch1 == 0 && m.ch2 == 0))
        .await
        .unwrap()
        .unwrap();
    assert!(!m.watchdog_tripped);
}

/// `bench::spawn_pty`: the three simulators on ptys, the three drivers on their paths through
/// the serial-port code path, as `tramline devices --pty` would offer them to other software.
#[tokio::test]
async fn the_bench_exposes_all_three_simulators_on_ptys() {
    use tramline_bridge::devices::simulators::bench::{self, SimOptions};
    let (mut sims, paths) = bench::spawn_pty(SimOptions::default()).unwrap();
    for p in [&paths.gps, &paths.compass, &paths.motors] {
        assert!(p.starts_with("/dev/pts"), "{}", p.display());
    }
    let (_trigger, shutdown) = shutdown_pair();
    let (gtx, mut grx) = mpsc::channel(64);
    let (g, _) = GpsDriver::new(gtx, FAST);
    tokio::spawn(g.run(SerialConnector::new(&paths.gps, 115_200), shutdown.clone()));
    let (ctx, mut crx) = mpsc::channel(64);
    let (c, _) = CompassDriver::new(ctx, FAST);
    tokio::spawn(c.run(
        SerialConnector::new(&paths.compass, 19_200),
        shutdown.clone(),
    ));
    let (cmd, cmd_rx) = watch::channel(MotorCommand::STOP);
    let (mtx, _mrx) = mpsc::channel(64);
    let cfg = RoboteqConfig {
        reply_timeout: Duration::from_secs(2),
        ..RoboteqConfig::default()
    };
    let (m, mut status) = RoboteqDriver::new(cmd_rx, mtx, cfg);
    tokio::spawn(m.run(SerialConnector::new(&paths.motors, 115_200), shutdown));

    assert_eq!(next(&mut grx).await, GpsEvent::Link(LinkEvent::Connected));
    sims.gps.send(GpsEpoch::new(5.0, fix(36.95))).await.unwrap();
    assert!((next_fix(&mut grx).await.position.lat_deg - 36.95).abs() < 1e-7);

    assert_eq!(
        next(&mut crx).await,
        CompassEvent::Link(LinkEvent::Connected)
    );
    for _ in 0..3 {
        assert!(matches!(next(&mut crx).await, CompassEvent::Configured(_)));
    }
    sims.compass
        .send(CompassSample::new(
            CompassReading::new(12.3),
            CompassStatus::Warning,
        ))
        .await
        .unwrap();
    let CompassEvent::Reading {
        reading, status: s, ..
    } = next(&mut crx).await
    else {
        panic!("expected a reading")
    };
    assert!((reading.heading_deg - 12.3).abs() < 1e-9);
    assert_eq!(s, CompassStatus::Warning);

    timeout(T, status.wait_for(|s| s.watchdog_set))
        .await
        .unwrap()
        .unwrap();
    cmd.send(MotorCommand {
        left: -300,
        right: 300,
    })
    .unwrap();
    timeout(T, sims.motors.wait_for(|m| (m.ch1, m.ch2) == (-300, 300)))
        .await
        .unwrap()
        .unwrap();
}
