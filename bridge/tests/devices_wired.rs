//! `DriverDevices`: the device traits on top of the drivers, over in-memory streams to the
//! device simulators. A sample fed to the GPS and compass simulators comes back through
//! `take_fix` / `take_heading` once (then `None` until the next); a wheel command reaches
//! the RoboteQ simulator's outputs; `answering` follows the watchdog; the compass mounting
//! offset is taken off each heading; shutdown commands a stop the controller acknowledges.
#![allow(clippy::unwrap_used, clippy::expect_used)]

use std::time::Duration;

use tramline_bridge::devices::simulators::bench::{self, SimOptions};
use tramline_bridge::devices::simulators::compass::CompassSample;
use tramline_bridge::devices::simulators::gps::GpsEpoch;
use tramline_bridge::devices::wired::{DeviceNote, DriverOptions, spawn_drivers};
use tramline_bridge::devices::{CompassSource, GpsSource, MotorSink};
use tramline_core::autopilot::WheelCommand;
use tramline_core::geo::LatLon;
use tramline_core::sensors::{CompassReading, FixQuality, GpsFix};
use tramline_core::sim::CompassStatus;

const T: Duration = Duration::from_secs(10);

fn fix() -> GpsFix {
    GpsFix {
        position: LatLon::new(36.94, 30.84).unwrap(),
        quality: FixQuality::RtkFixed,
        hdop: Some(0.8),
        sigma_m: Some(0.02),
    }
}

#[tokio::test]
async fn samples_in_commands_out_through_the_drivers() {
    let (mut sims, ends) = bench::spawn_duplex(SimOptions::default());
    let opts = DriverOptions {
        compass_mounting_offset_deg: 2.5,
        ..DriverOptions::default()
    };
    let mut dev = spawn_drivers(ends.gps, ends.compass, ends.motors, opts);
    assert!(
        dev.wait_ready(T).await,
        "compass configured and watchdog set"
    );
    assert!(dev.answering());

    sims.gps.send(GpsEpoch::new(40_000.0, fix())).await.unwrap();
    let reading = CompassReading::new(1.0);
    sims.compass
        .send(CompassSample::new(reading, CompassStatus::Normal))
        .await
        .unwrap();
    dev.wait_samples(T).await;
    let got = dev.take_fix(0.0).expect("a fix");
    assert_eq!(got.quality, FixQuality::RtkFixed);
    assert!((got.position.lat_deg - 36.94).abs() < 1e-8);
    assert!((got.position.lon_deg - 30.84).abs() < 1e-8);
    let h = dev.take_heading(0.0).expect("a heading");
    // 1.0 − 2.5, wrapped.
    assert!((h.heading_deg - 358.5).abs() < 1e-9, "{}", h.heading_deg);
    assert!(h.valid);
    assert_eq!(dev.take_fix(0.1), None, "each fix is handed over once");
    assert_eq!(dev.take_heading(0.1), None);

    let mut w = WheelCommand::STOP;
    w.left_norm = 0.5;
    w.right_norm = -0.25;
    w.left_mps = 0.754;
    w.right_mps = -0.377;
    dev.send(0.1, w).unwrap();
    let out = *tokio::time::timeout(T, sims.motors.wait_for(|m| (m.ch1, m.ch2) == (500, -250)))
        .await
        .unwrap()
        .unwrap();
    assert!(!out.watchdog_tripped);
    dev.wait_acknowledged(T).await;
    assert!(dev.motor_status().acknowledged.is_some());

    dev.shutdown(T).await;
    let out = *sims.motors.borrow();
    assert_eq!((out.ch1, out.ch2), (0, 0));
    let notes = dev.take_notes();
    assert!(
        notes.contains(&DeviceNote::Motors(
            tramline_bridge::devices::driver::roboteq::MotorEvent::ShutdownStop {
                acknowledged: true
            }
        )),
        "{notes:?}"
    );
}
