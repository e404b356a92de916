//! A latency probe over in-memory streams, without the SITL loop: from the last byte of a GPS
//! or compass sentence to the first byte of the resulting motor command, through the driver,
//! the autopilot step and the RoboteQ driver. Printed (run with `--no-capture`), not asserted:
//! a shared 2-core machine makes wall-clock figures noisy. The issue's benchmark, in real-time
//! SITL, is `tramline bench latency` (`bridge/src/commands/bench/latency.rs`).
#![allow(clippy::unwrap_used, clippy::expect_used)]

use std::time::Duration;

use tokio::io::{AsyncReadExt, AsyncWriteExt, DuplexStream, duplex};
use tokio::sync::{mpsc, watch};
use tokio::time::{Instant, timeout};
use tramline_bridge::devices::driver::compass::{CompassDriver, CompassEvent};
use tramline_bridge::devices::driver::gps::{GpsDriver, GpsEvent};
use tramline_bridge::devices::driver::roboteq::{MotorCommand, RoboteqConfig, RoboteqDriver};
use tramline_bridge::devices::driver::{Backoff, Once, shutdown_pair};
use tramline_bridge::devices::hmr3000::{Hpr, HprStatus, encode_hpr};
use tramline_bridge::devices::nmea::{Gga, encode_gga};
use tramline_core::autopilot::{Autopilot, AutopilotConfig, AutopilotInput};
use tramline_core::geo::LatLon;
use tramline_core::mission::FieldPattern;
use tramline_core::sensors::FixQuality;

const T: Duration = Duration::from_secs(10);
const N: usize = 400;

/// A controller that answers everything at once and reports when each command's first byte
/// arrives.
async fn controller(mut s: DuplexStream, first_byte: mpsc::UnboundedSender<Instant>) {
    let mut line = Vec::new();
    let mut buf = [0u8; 256];
    loop {
        let Ok(n) = s.read(&mut buf).await else {
            return;
        };
        if n == 0 {
            return;
        }
        for &b in &buf[..n] {
            if line.is_empty() && b == b'!' {
                let _ = first_byte.send(Instant::now());
            }
            if b == b'\r' {
                let reply: &[u8] = match line.as_slice() {
                    b"?FF" => b"FF=0\r",
                    b"?V" => b"V=135:245:4980\r",
                    _ => b"+\r",
                };
                if s.write_all(reply).await.is_err() {
                    return;
                }
                line.clear();
            } else {
                line.push(b);
            }
        }
    }
}

fn percentile(v: &mut [Duration], p: f64) -> Duration {
    v.sort();
    let i = ((v.len() as f64 - 1.0) * p).round() as usize;
    v[i.min(v.len() - 1)]
}

#[tokio::test]
async fn sentence_to_motor_command_latency() {
    let (_trigger, shutdown) = shutdown_pair();
    let (gps_drv, mut gps_dev) = duplex(4096);
    let (gps_tx, mut gps_rx) = mpsc::channel(64);
    let (gps, _) = GpsDriver::new(gps_tx, Backoff::default());
    tokio::spawn(gps.run(Once::new("gps", gps_drv), shutdown.clone()));
    let (compass_drv, mut compass_dev) = duplex(4096);
    let (compass_tx, mut compass_rx) = mpsc::channel(64);
    let (compass, _) = CompassDriver::new(compass_tx, Backoff::default());
    tokio::spawn(compass.run(Once::new("compass", compass_drv), shutdown.clone()));
    let (motor_drv, motor_dev) = duplex(4096);
    let (first_tx, mut first_rx) = mpsc::unbounded_channel();
    tokio::spawn(controller(motor_dev, first_tx));
    let (cmd_tx, cmd_rx) = watch::channel(MotorCommand::STOP);
    let (ev_tx, _ev_rx) = mpsc::channel(64);
    let cfg = RoboteqConfig {
        poll_period: Duration::from_secs(3600),
        ..RoboteqConfig::default()
    };
    let (roboteq, mut status) = RoboteqDriver::new(cmd_rx, ev_tx, cfg);
    tokio::spawn(roboteq.run(Once::new("roboteq", motor_drv), shutdown));
    timeout(
        T,
        status.wait_for(|s| s.watchdog_set && s.battery_v.is_some()),
    )
    .await
    .unwrap()
    .unwrap();
    // The compass driver's configuration goes to a silent device here: drain it.
    let mut sink = [0u8; 64];
    timeout(T, compass_dev.read(&mut sink))
        .await
        .unwrap()
        .unwrap();

    let pattern = FieldPattern::paper(LatLon::new(36.94, 30.84).unwrap());
    let mut ap = Autopilot::new(AutopilotConfig::default(), pattern.mission().unwrap()).unwrap();
    let (mut gps_lat, mut compass_lat) = (Vec::new(), Vec::new());
    for i in 0..N {
        let gps_turn = i % 2 == 0;
        let bytes = if gps_turn {
            encode_gga(&Gga {
                utc_s: Some(i as f64 * 0.05),
                position: Some(LatLon::new(36.94 + i as f64 * 1e-7, 30.84).unwrap()),
                quality: FixQuality::RtkFixed,
                satellites: Some(14),
                hdop: Some(0.7),
                altitude_m: Some(40.0),
                geoid_separation_m: Some(30.0),
                age_of_corrections_s: Some(1.0),
                station_id: Some(1),
            })
        } else {
            encode_hpr(&Hpr {
                heading_deg: Some(9.2),
                heading_status: HprStatus::Normal,
                pitch_deg: Some(0.0),
                pitch_status: HprStatus::Normal,
                roll_deg: Some(0.0),
                roll_status: HprStatus::Normal,
            })
        };
        let dev = if gps_turn {
            &mut gps_dev
        } else {
            &mut compass_dev
        };
        dev.write_all(bytes.as_bytes()).await.unwrap();
        let t0 = Instant::now();
        let mut input = AutopilotInput {
            time_s: i as f64 * 0.05,
            ..AutopilotInput::default()
        };
        if gps_turn {
            loop {
                if let GpsEvent::Fix(f) = timeout(T, gps_rx.recv()).await.unwrap().unwrap() {
                    input.gps = Some(f);
                    break;
                }
            }
        } else {
            loop {
                if let CompassEvent::Reading { reading, .. } =
                    timeout(T, compass_rx.recv()).await.unwrap().unwrap()
                {
                    input.compass = Some(reading);
                    break;
                }
            }
        }
        let out = ap.step(&input);
        let (left, right) = out.wheels.roboteq();
        cmd_tx.send(MotorCommand { left, right }).unwrap();
        let t1 = timeout(T, first_rx.recv()).await.unwrap().unwrap();
        if gps_turn {
            gps_lat.push(t1 - t0);
        } else {
            compass_lat.push(t1 - t0);
        }
        // Let the `+` come back before the next sentence.
        timeout(
            T,
            status.wait_for(|s| s.acknowledged == Some(MotorCommand { left, right })),
        )
        .await
        .unwrap()
        .unwrap();
    }
    for (name, v) in [
        ("GPS GGA", &mut gps_lat),
        ("HMR3000 PTNTHPR", &mut compass_lat),
    ] {
        let (p50, p99) = (percentile(v, 0.5), percentile(v, 0.99));
        println!(
            "{name} last byte -> first motor command byte: p50 {} us, p99 {} us (n = {})",
            p50.as_micros(),
            p99.as_micros(),
            v.len()
        );
    }
    assert_eq!(gps_lat.len() + compass_lat.len(), N);
}
