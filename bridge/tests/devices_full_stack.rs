//! The autopilot through the whole device layer: the core plant's sensor samples go through
//! the GPS and HMR3000 simulators as bytes, come back through the drivers, and the autopilot's
//! command goes to the RoboteQ driver, over the wire to the controller simulator, whose
//! applied output drives the plant. The same mission run core-only (the samples and the
//! command passed as values) must give the same result up to the wire's quantisation. The
//! core plant already models the HMR3000's 0.1° resolution and the controller's 1000 command
//! steps, so what the wire adds is the GPS position's 1e-7 minute (under 0.2 mm), HDOP to 0.1
//! and sigma to 1 mm: the two runs agree to well under a millimetre (seen: to 1e-6 m and
//! the same tick count).
#![allow(clippy::unwrap_used, clippy::expect_used)]

use std::time::Duration;

use tokio::sync::mpsc;
use tokio::time::timeout;
use tramline_bridge::devices::driver::compass::{CompassDriver, CompassEvent};
use tramline_bridge::devices::driver::gps::{GpsDriver, GpsEvent};
use tramline_bridge::devices::driver::roboteq::{MotorCommand, RoboteqConfig, RoboteqDriver};
use tramline_bridge::devices::driver::{Backoff, shutdown_pair};
use tramline_bridge::devices::simulators::bench::{self, SimOptions};
use tramline_bridge::devices::simulators::compass::CompassSample;
use tramline_bridge::devices::simulators::gps::GpsEpoch;
use tramline_core::analysis::signed_xte_m;
use tramline_core::autopilot::{Autopilot, AutopilotConfig, AutopilotInput, AutopilotState};
use tramline_core::geo::LatLon;
use tramline_core::kinematics::{Pose, WheelSpeeds};
use tramline_core::mission::FieldPattern;
use tramline_core::sim::{Plant, SimConfig};

const T: Duration = Duration::from_secs(10);
const DT: f64 = 0.1;
const MAX_TICKS: u64 = 2000;

struct Outcome {
    done: bool,
    ticks: u64,
    mean_xte_cm: f64,
    final_east_m: f64,
    final_north_m: f64,
}

fn setup() -> (Autopilot, Plant) {
    let pattern = FieldPattern {
        lines: 2,
        length_m: 15.0,
        ..FieldPattern::paper(LatLon::new(36.94, 30.84).unwrap())
    };
    let ap = Autopilot::new(AutopilotConfig::default(), pattern.mission().unwrap()).unwrap();
    let (start, _, _) = ap.current_leg_local().unwrap();
    let plant = Plant::new(
        &SimConfig::paper(),
        *ap.frame(),
        Pose {
            position: start,
            heading_deg: 5.0,
        },
        11,
    )
    .unwrap();
    (ap, plant)
}

struct Xte {
    sum_cm: f64,
    n: u32,
}

impl Xte {
    fn add(&mut self, ap: &Autopilot, plant: &Plant, state: AutopilotState) {
        if state == AutopilotState::Drive {
            let (s, e, _) = ap.current_leg_local().unwrap();
            self.sum_cm += signed_xte_m(plant.truth().position, s, e).unwrap().abs() * 100.0;
            self.n += 1;
        }
    }
}

fn core_only() -> Outcome {
    let (mut ap, mut plant) = setup();
    let mut xte = Xte { sum_cm: 0.0, n: 0 };
    let mut tick = 0;
    let mut done = false;
    while tick < MAX_TICKS {
        let out = ap.step(&AutopilotInput {
            time_s: tick as f64 * DT,
            gps: Some(plant.gps()).filter(|g| g.quality.is_measurement()),
            compass: Some(plant.compass()),
        });
        xte.add(&ap, &plant, out.state);
        if out.state == AutopilotState::Done {
            done = true;
            break;
        }
        tick += 1;
        plant
            .advance(tick as f64 * DT, out.wheels.speeds())
            .unwrap();
    }
    let p = plant.truth().position;
    Outcome {
        done,
        ticks: tick,
        mean_xte_cm: xte.sum_cm / f64::from(xte.n),
        final_east_m: p.east_m,
        final_north_m: p.north_m,
    }
}

async fn through_devices() -> Outcome {
    let (mut ap, mut plant) = setup();
    let max_mps = ap.config().max_wheel_speed_mps;
    let (mut sims, ends) = bench::spawn_duplex(SimOptions::default());
    let (_trigger, shutdown) = shutdown_pair();
    let (gps_tx, mut gps_rx) = mpsc::channel(64);
    let (gps, _) = GpsDriver::new(gps_tx, Backoff::default());
    tokio::spawn(gps.run(ends.gps, shutdown.clone()));
    let (compass_tx, mut compass_rx) = mpsc::channel(64);
    let (compass, _) = CompassDriver::new(compass_tx, Backoff::default());
    tokio::spawn(compass.run(ends.compass, shutdown.clone()));
    let (cmd_tx, cmd_rx) = tokio::sync::watch::channel(MotorCommand::STOP);
    let (motor_ev, _motor_ev_rx) = mpsc::channel(64);
    let (roboteq, mut status) = RoboteqDriver::new(cmd_rx, motor_ev, RoboteqConfig::default());
    tokio::spawn(roboteq.run(ends.motors, shutdown));
    // The compass answers its configuration before it sends readings.
    let mut configured = 0;
    while configured < 3 {
        if let CompassEvent::Configured(_) = timeout(T, compass_rx.recv()).await.unwrap().unwrap() {
            configured += 1;
        }
    }
    timeout(T, status.wait_for(|s| s.watchdog_set))
        .await
        .unwrap()
        .unwrap();

    let mut xte = Xte { sum_cm: 0.0, n: 0 };
    let mut tick = 0;
    let mut done = false;
    while tick < MAX_TICKS {
        let t = tick as f64 * DT;
        sims.gps
            .send(GpsEpoch::new(40_000.0 + t, plant.gps()))
            .await
            .unwrap();
        sims.compass
            .send(CompassSample::new(plant.compass(), plant.compass_status()))
            .await
            .unwrap();
        let gps = loop {
            match timeout(T, gps_rx.recv()).await.unwrap().unwrap() {
                GpsEvent::Fix(f) => break Some(f).filter(|g| g.quality.is_measurement()),
                GpsEvent::NoFix(_) => break None,
                GpsEvent::Link(_) => {}
            }
        };
        let compass = loop {
            if let CompassEvent::Reading { reading, .. } =
                timeout(T, compass_rx.recv()).await.unwrap().unwrap()
            {
                break reading;
            }
        };
        let out = ap.step(&AutopilotInput {
            time_s: t,
            gps,
            compass: Some(compass),
        });
        xte.add(&ap, &plant, out.state);
        if out.state == AutopilotState::Done {
            done = true;
            break;
        }
        let (left, right) = out.wheels.roboteq();
        cmd_tx.send(MotorCommand { left, right }).unwrap();
        let applied = *timeout(T, sims.motors.wait_for(|m| (m.ch1, m.ch2) == (left, right)))
            .await
            .unwrap()
            .unwrap();
        let speeds = WheelSpeeds::new(
            f64::from(applied.ch1) / 1000.0 * max_mps,
            f64::from(applied.ch2) / 1000.0 * max_mps,
        );
        tick += 1;
        plant.advance(tick as f64 * DT, speeds).unwrap();
    }
    let p = plant.truth().position;
    Outcome {
        done,
        ticks: tick,
        mean_xte_cm: xte.sum_cm / f64::from(xte.n),
        final_east_m: p.east_m,
        final_north_m: p.north_m,
    }
}

#[tokio::test(start_paused = true)]
async fn a_mission_through_the_devices_matches_the_core_only_run() {
    let a = core_only();
    let b = through_devices().await;
    println!(
        "core-only: done {} in {} ticks, mean |XTE| {:.6} cm, end ({:.6}, {:.6}) m",
        a.done, a.ticks, a.mean_xte_cm, a.final_east_m, a.final_north_m
    );
    println!(
        "devices:   done {} in {} ticks, mean |XTE| {:.6} cm, end ({:.6}, {:.6}) m",
        b.done, b.ticks, b.mean_xte_cm, b.final_east_m, b.final_north_m
    );
    assert!(a.done && b.done);
    assert_eq!(a.ticks, b.ticks);
    assert!((a.mean_xte_cm - b.mean_xte_cm).abs() < 0.01);
    let d = (a.final_east_m - b.final_east_m).hypot(a.final_north_m - b.final_north_m);
    assert!(d < 0.001, "ends {d} m apart");
}
