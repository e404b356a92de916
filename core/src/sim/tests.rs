//! Behaviour of the whole plant: determinism, drift, drive response, latency, sensor
//! statistics, bad input.

use super::*;
use crate::angle::diff_deg;
use crate::error::InvalidValue;
use crate::geo::{En, EnuFrame, LatLon};
use crate::kinematics::{Pose, WheelSpeeds};
use crate::sensors::FixQuality;

fn frame() -> EnuFrame {
    EnuFrame::new(LatLon::new(36.94, 30.84).unwrap()).unwrap()
}

fn pose(heading_deg: f64) -> Pose {
    Pose {
        position: En::new(0.0, 0.0),
        heading_deg,
    }
}

fn plant(config: &SimConfig, heading_deg: f64, seed: u64) -> Plant {
    Plant::new(config, frame(), pose(heading_deg), seed).unwrap()
}

fn mean_sd(x: &[f64]) -> (f64, f64) {
    let n = x.len() as f64;
    let m = x.iter().sum::<f64>() / n;
    (
        m,
        (x.iter().map(|v| (v - m) * (v - m)).sum::<f64>() / (n - 1.0)).sqrt(),
    )
}

/// Everything a 60 s run with a paper-like bang-bang controller on the compass produces, as
/// bits: truth, GPS and compass at 10 Hz.
fn run_bits(config: &SimConfig, seed: u64) -> Vec<u64> {
    let mut p = plant(config, 0.0, seed);
    let mut out = Vec::with_capacity(600 * 8);
    for k in 1..=600 {
        let fix = p.gps();
        let c = p.compass();
        let t = p.truth();
        out.extend([
            t.position.east_m.to_bits(),
            t.position.north_m.to_bits(),
            t.heading_deg.to_bits(),
            fix.position.lat_deg.to_bits(),
            fix.position.lon_deg.to_bits(),
            u64::from(fix.quality.gga_code()),
            c.heading_deg.to_bits(),
            u64::from(c.valid),
        ]);
        // The paper's rule on the compass corrected by its 9.21° offset, aiming north.
        let err = diff_deg(c.heading_deg - 9.21, 0.0);
        let cmd = if err > 3.0 {
            WheelSpeeds::new(0.9 * 1.08, 1.08)
        } else if err < -3.0 {
            WheelSpeeds::new(1.08, 0.9 * 1.08)
        } else {
            WheelSpeeds::new(1.08, 1.08)
        };
        if k == 300 {
            p.set_terrain(Terrain::Smooth);
        }
        p.advance(k as f64 * 0.1, cmd).unwrap();
    }
    out
}

#[test]
fn same_seed_gives_a_bit_identical_run_and_another_seed_does_not() {
    let c = SimConfig::default();
    let a = run_bits(&c, 2024);
    let b = run_bits(&c, 2024);
    assert_eq!(a, b);
    let other = run_bits(&c, 2025);
    assert_ne!(a, other);
    // A clone carries on exactly like the original.
    let mut p = plant(&c, 0.0, 1);
    p.advance(3.0, WheelSpeeds::new(1.0, 1.0)).unwrap();
    let mut q = p.clone();
    for plant in [&mut p, &mut q] {
        plant.advance(6.0, WheelSpeeds::new(0.9, 1.0)).unwrap();
    }
    assert_eq!(p, q);
    assert_eq!(p.gps(), q.gps());
}

#[test]
fn a_models_stream_is_its_own() {
    // Noisier GPS (which draws from its stream only) leaves the robot's path and the compass
    // untouched; a different compass leaves the GPS untouched.
    let base = SimConfig::default();
    let mut noisy_gps = base;
    noisy_gps.gps.white_sigma_m = 0.05;
    noisy_gps.gps.float_rate_per_s = 0.1;
    let mut p = plant(&base, 0.0, 8);
    let mut q = plant(&noisy_gps, 0.0, 8);
    let mut odd_compass = base;
    odd_compass.compass.warning_rate_per_s = 0.5;
    let mut r = plant(&odd_compass, 0.0, 8);
    for k in 1..=300 {
        let (gp, gq, gr) = (p.gps(), q.gps(), r.gps());
        assert_ne!(gp, gq);
        assert_eq!(gp, gr);
        assert_eq!(p.compass(), q.compass());
        let _ = r.compass();
        let cmd = WheelSpeeds::new(1.08, 1.0);
        for x in [&mut p, &mut q, &mut r] {
            x.advance(k as f64 * 0.1, cmd).unwrap();
        }
        assert_eq!(p.truth(), q.truth());
        assert_eq!(p.truth(), r.truth());
    }
}

/// Heading change over `secs` from rest, commanded straight at 1.08 m/s.
fn straight_heading_change(config: &SimConfig, secs: f64, seed: u64) -> f64 {
    let mut p = plant(config, 0.0, seed);
    p.advance(secs, WheelSpeeds::new(1.08, 1.08)).unwrap();
    diff_deg(p.truth().heading_deg, 0.0)
}

/// The drift rate the gain mismatch should give at a steady 1.08 m/s command, °/s.
fn expected_drift_dps(config: &SimConfig) -> f64 {
    let r = &config.robot;
    let v = r.quantise(1.08);
    let g = r.ground_speeds(WheelSpeeds::new(v, v));
    ((g.left_mps - g.right_mps) / r.effective_track_m()).to_degrees()
}

#[test]
fn commanded_straight_the_gain_mismatch_drifts_right() {
    // 1 % mismatch, 1.08 m/s: 0.0106 m/s over a 1.68 m effective track, 0.36 °/s clockwise.
    let mut flat = SimConfig::default();
    flat.terrain.smooth = TerrainProfile::FLAT;
    flat.terrain.initial = Terrain::Smooth;
    let rate = expected_drift_dps(&flat);
    assert!((rate - 0.361).abs() < 0.002, "{rate}");
    // On flat ground exactly that, less the motor lag's start (about τ of lost drift).
    let got = straight_heading_change(&flat, 20.0, 1);
    let want = rate * (20.0 - 0.05 - 0.3);
    assert!((got - want).abs() < 0.02 * want, "{got} vs {want}");

    // On the smooth field the ground adds wander, but the drift still dominates: right, about
    // 7° in 20 s, for every seed tried.
    let mut smooth = SimConfig::default();
    smooth.terrain.initial = Terrain::Smooth;
    let changes: Vec<f64> = (0..8)
        .map(|s| straight_heading_change(&smooth, 20.0, s))
        .collect();
    for d in &changes {
        assert!((3.5..11.0).contains(d), "{changes:?}");
    }
    let (m, _) = mean_sd(&changes);
    assert!((m - want).abs() < 1.5, "mean {m} vs {want}");
}

#[test]
fn commands_are_quantised_to_a_thousandth_of_full_speed() {
    let c = SimConfig::default();
    let mut p = plant(&c, 0.0, 3);
    // Settled (the lag snaps to its target within 1e-9 m/s, after about 20 τ).
    p.advance(8.0, WheelSpeeds::new(0.5, -0.5)).unwrap();
    let step = c.robot.max_wheel_speed_mps() / 1000.0;
    let w = p.applied_wheels();
    for v in [w.left_mps, w.right_mps] {
        let n = v / step;
        assert!((n - n.round()).abs() < 1e-9, "{v} is {n} steps");
        assert_eq!(n.round().abs(), 332.0);
    }
    assert_eq!(
        p.active_command(),
        WheelSpeeds::new(332.0 * step, -332.0 * step)
    );
    // Beyond full speed: clamped.
    p.advance(20.0, WheelSpeeds::new(5.0, -5.0)).unwrap();
    let w = p.applied_wheels();
    assert_eq!(w.left_mps, c.robot.max_wheel_speed_mps());
    assert_eq!(w.right_mps, -c.robot.max_wheel_speed_mps());
}

#[test]
fn the_motors_reach_95_percent_of_a_step_in_three_time_constants() {
    let c = SimConfig {
        latency_s: 0.0,
        ..SimConfig::default()
    };
    let mut p = plant(&c, 0.0, 4);
    let target = c.robot.quantise(0.5);
    let tau = c.robot.motor_time_constant_s;
    p.advance(tau, WheelSpeeds::new(0.5, 0.5)).unwrap();
    let at_tau = p.applied_wheels().left_mps / target;
    assert!((at_tau - 0.632).abs() < 0.01, "{at_tau}");
    p.advance(3.0 * tau, WheelSpeeds::new(0.5, 0.5)).unwrap();
    let at_3tau = p.applied_wheels().left_mps / target;
    assert!((at_3tau - 0.95).abs() < 0.01, "{at_3tau}");
    // Not before: at 2.5 τ it is still short of 92 %.
    let mut q = plant(&c, 0.0, 4);
    q.advance(2.5 * tau, WheelSpeeds::new(0.5, 0.5)).unwrap();
    assert!(q.applied_wheels().left_mps / target < 0.92);
}

#[test]
fn a_command_has_no_effect_before_the_latency() {
    for latency in [0.05, 0.2] {
        let c = SimConfig {
            latency_s: latency,
            ..SimConfig::default()
        };
        let mut p = plant(&c, 0.0, 5);
        let go = WheelSpeeds::new(1.0, 1.0);
        // The controller keeps sending the step every 10 ms.
        let mut t = 0.0;
        while t + 0.01 < latency - 1e-9 {
            t += 0.01;
            p.advance(t, go).unwrap();
            assert_eq!(p.applied_wheels(), WheelSpeeds::STOP, "at {t}");
            assert_eq!(p.truth().position, En::new(0.0, 0.0), "at {t}");
        }
        p.advance(latency, go).unwrap();
        assert_eq!(p.applied_wheels(), WheelSpeeds::STOP);
        p.advance(latency + 0.02, go).unwrap();
        assert!(p.applied_wheels().left_mps > 0.0);
        assert!(p.truth().position.north_m > 0.0);
    }
}

#[test]
fn the_gps_antenna_is_ahead_of_the_turning_centre() {
    // A mast 0.5 m ahead of the centre (the default has none), facing east: fixes average 0.5 m
    // east of the turning centre.
    let mut c = SimConfig::default();
    c.gps.lever_forward_m = 0.5;
    let mut p = plant(&c, 90.0, 6);
    let f = frame();
    let mut de = Vec::new();
    let mut dn = Vec::new();
    for k in 1..=1000 {
        let fix = p.gps();
        assert_eq!(fix.quality, FixQuality::RtkFixed);
        assert_eq!(
            fix.sigma_m,
            Some((0.015f64.powi(2) + 0.01f64.powi(2)).sqrt())
        );
        let e = f.to_local(fix.position);
        de.push(e.east_m - p.truth().position.east_m);
        dn.push(e.north_m - p.truth().position.north_m);
        p.advance(k as f64 * 0.1, WheelSpeeds::STOP).unwrap();
    }
    let (me, _) = mean_sd(&de);
    let (mn, _) = mean_sd(&dn);
    assert!((me - 0.5).abs() < 0.04, "east offset {me}");
    assert!(mn.abs() < 0.04, "north offset {mn}");
    // Successive differences: white noise σ within 20 % of 1.5 cm.
    let d: Vec<f64> = dn.windows(2).map(|w| w[1] - w[0]).collect();
    let (_, s) = mean_sd(&d);
    let white = s / 2f64.sqrt();
    assert!((white - 0.015).abs() < 0.003, "white σ {white}");
}

#[test]
fn gps_episodes_report_float_and_no_fix() {
    let mut c = SimConfig::default();
    c.gps.float_rate_per_s = 0.05;
    c.gps.loss_rate_per_s = 0.05;
    c.gps.loss_no_fix_fraction = 1.0;
    let mut p = plant(&c, 0.0, 7);
    let mut seen = [false; 9];
    for k in 1..=3000 {
        let fix = p.gps();
        seen[usize::from(fix.quality.gga_code())] = true;
        assert_eq!(fix.quality, p.gps_mode().quality());
        p.advance(k as f64 * 0.1, WheelSpeeds::STOP).unwrap();
    }
    assert!(seen[4] && seen[5] && seen[0], "{seen:?}");
    assert!(
        !seen[1],
        "no autonomous fixes with loss_no_fix_fraction = 1"
    );
}

#[test]
fn compass_at_90_reads_the_table1_deviation() {
    let c = SimConfig::default();
    let mut p = plant(&c, 90.0, 9);
    let mut errs = Vec::new();
    for k in 1..=2000 {
        let r = p.compass();
        assert!(r.valid);
        errs.push(diff_deg(r.heading_deg, 90.0));
        p.advance(k as f64 * 0.1, WheelSpeeds::STOP).unwrap();
    }
    let (m, s) = mean_sd(&errs);
    let want = PAPER_TABLE1_DEVIATION.deviation_deg(90.0);
    assert!((m - want).abs() < 0.05, "mean error {m} vs δ(90°) {want}");
    assert!((s - 0.5).abs() < 0.1, "noise {s}");
}

#[test]
fn compass_alarms_give_invalid_readings() {
    let mut c = SimConfig::default();
    c.compass.warning_rate_per_s = 0.3;
    c.compass.alarm_fraction = 0.6;
    let mut p = plant(&c, 0.0, 10);
    let mut alarms = 0;
    let mut warnings = 0;
    for k in 1..=3000 {
        let r = p.compass();
        match p.compass_status() {
            CompassStatus::Alarm => {
                alarms += 1;
                assert!(!r.valid);
            }
            CompassStatus::Warning => {
                warnings += 1;
                assert!(r.valid);
            }
            CompassStatus::Normal => assert!(r.valid),
        }
        p.advance(k as f64 * 0.1, WheelSpeeds::new(0.5, 0.5))
            .unwrap();
    }
    assert!(
        alarms > 50 && warnings > 50,
        "{alarms} alarms, {warnings} warnings"
    );
}

#[test]
fn the_cross_slope_pushes_the_robot_downhill() {
    // Flat ground but for the slope (downhill east): driving north, it slips east at 1 cm/s.
    let mut c = SimConfig::default();
    c.robot.left_gain = 1.0;
    c.robot.right_gain = 1.0;
    c.terrain.rough = TerrainProfile {
        slope_slip_mps: 0.01,
        ..TerrainProfile::FLAT
    };
    let mut p = plant(&c, 0.0, 11);
    p.advance(30.0, WheelSpeeds::new(1.08, 1.08)).unwrap();
    let t = p.truth();
    assert!(diff_deg(t.heading_deg, 0.0).abs() < 1e-9);
    let v = c
        .robot
        .ground_speeds(WheelSpeeds::new(c.robot.quantise(1.08), 0.0))
        .left_mps;
    // Slip scales with speed over the reference speed; ~30 s at speed.
    let want = 0.01 * v / 1.08 * (30.0 - 0.35);
    assert!(
        (t.position.east_m - want).abs() < 0.01,
        "{} vs {want}",
        t.position.east_m
    );
}

#[test]
fn bad_input_is_a_typed_error_and_changes_nothing() {
    let c = SimConfig::default();
    let mut p = plant(&c, 0.0, 12);
    p.advance(1.0, WheelSpeeds::new(1.0, 1.0)).unwrap();
    let before = p.clone();
    assert!(matches!(
        p.advance(2.0, WheelSpeeds::new(f64::NAN, 1.0)),
        Err(SimError::Invalid(InvalidValue::NotFinite {
            what: "command.left_mps",
            ..
        }))
    ));
    assert!(matches!(
        p.advance(2.0, WheelSpeeds::new(1.0, f64::INFINITY)),
        Err(SimError::Invalid(InvalidValue::NotFinite {
            what: "command.right_mps",
            ..
        }))
    ));
    let e = p.advance(0.5, WheelSpeeds::STOP).unwrap_err();
    assert_eq!(
        e.to_string(),
        "cannot advance backwards in time: now 1 s, asked for 0.5 s"
    );
    assert!(p.advance(f64::NAN, WheelSpeeds::STOP).is_err());
    assert_eq!(p, before);

    let bad = SimConfig {
        plant_dt_s: -0.01,
        ..SimConfig::default()
    };
    assert!(matches!(
        Plant::new(&bad, frame(), pose(0.0), 1),
        Err(SimError::Invalid(InvalidValue::OutOfRange {
            what: "plant_dt_s",
            ..
        }))
    ));
    let mut bad = SimConfig::default();
    bad.compass.noise_sigma_deg = f64::NAN;
    let e = Plant::new(&bad, frame(), pose(0.0), 1).unwrap_err();
    assert_eq!(
        e.to_string(),
        "compass.noise_sigma_deg must be a finite number, got NaN"
    );
    assert!(Plant::new(&c, frame(), pose(f64::NAN), 1).is_err());
}

#[test]
fn config_round_trips_through_json() {
    let c = SimConfig::default();
    let s = serde_json::to_string(&c).unwrap();
    // serde_json without `float_roundtrip` may move a float by one ulp: compare the text of
    // a second round, and the values closely.
    let back: SimConfig = serde_json::from_str(&s).unwrap();
    back.validate().unwrap();
    let again: SimConfig = serde_json::from_str(&serde_json::to_string(&back).unwrap()).unwrap();
    assert_eq!(
        serde_json::to_string(&again).unwrap(),
        serde_json::to_string(&back).unwrap()
    );
    let dev = (back.compass.deviation.b_deg - c.compass.deviation.b_deg).abs();
    assert!(dev < 1e-15, "{dev}");
    assert_eq!(back.robot, c.robot);
    assert!(serde_json::from_str::<SimConfig>(r#"{"plant_dt": 0.01}"#).is_err());
    let smooth: SimConfig = serde_json::from_str(r#"{"terrain": {"initial": "smooth"}}"#).unwrap();
    assert_eq!(smooth.terrain.initial, Terrain::Smooth);
    assert_eq!(smooth.terrain.rough, TerrainProfile::ROUGH);
}

/// The command of step `k` of the save/restore runs: it changes every step, so the drive and
/// the command queue are never settled.
fn wiggle(k: u32) -> WheelSpeeds {
    WheelSpeeds::new(
        1.0 + 0.02 * f64::from(k % 7),
        1.05 - 0.03 * f64::from(k % 3),
    )
}

#[test]
fn a_deserialised_plant_carries_on_bit_identically() {
    // Pending commands at the save (latency over three steps), frequent episodes.
    let mut busy = SimConfig {
        latency_s: 0.35,
        ..SimConfig::default()
    };
    busy.gps.float_rate_per_s = 0.2;
    busy.gps.loss_rate_per_s = 0.1;
    busy.compass.warning_rate_per_s = 0.3;
    // Zero rates: infinite waits for the next bump and the next episodes.
    let mut never = SimConfig::default();
    never.terrain.rough = TerrainProfile::FLAT;
    never.terrain.smooth = TerrainProfile::FLAT;
    never.gps.float_rate_per_s = 0.0;
    never.gps.loss_rate_per_s = 0.0;
    never.compass.warning_rate_per_s = 0.0;
    for (name, config, n) in [
        ("default", SimConfig::default(), 500),
        ("busy", busy, 500),
        ("never", never, 50),
    ] {
        let mut p = plant(&config, 30.0, 77);
        for k in 1..=n {
            let _ = (p.gps(), p.compass());
            if k == n / 2 {
                p.set_terrain(Terrain::Smooth);
            }
            p.advance(f64::from(k) * 0.1, wiggle(k)).unwrap();
        }
        let json = serde_json::to_string(&p).unwrap();
        match name {
            "busy" => assert!(json.contains(r#""pending":[["#), "{json}"),
            "never" => assert!(json.contains(r#""next_change_s":null"#), "{json}"),
            _ => {}
        }
        let mut q: Plant = serde_json::from_str(&json).unwrap();
        assert_eq!(q, p, "{name}");
        for k in n + 1..=n + 300 {
            assert_eq!(q.gps(), p.gps(), "{name} at step {k}");
            assert_eq!(q.compass(), p.compass(), "{name} at step {k}");
            assert_eq!(q.truth(), p.truth(), "{name} at step {k}");
            assert_eq!(q.gps_mode(), p.gps_mode());
            assert_eq!(q.compass_status(), p.compass_status());
            if k == n + 150 {
                p.set_terrain(Terrain::Rough);
                q.set_terrain(Terrain::Rough);
            }
            for x in [&mut p, &mut q] {
                x.advance(f64::from(k) * 0.1, wiggle(k)).unwrap();
            }
        }
        assert_eq!(q, p, "{name}");
    }
}

#[test]
fn steps_need_not_divide_the_interval() {
    // 0.1 s is not a whole number of 0.03 s steps: four equal steps of 0.025 s, ending exactly.
    let c = SimConfig {
        plant_dt_s: 0.03,
        ..SimConfig::default()
    };
    let mut p = plant(&c, 0.0, 13);
    for k in 1..=50 {
        p.advance(k as f64 * 0.1, WheelSpeeds::new(1.0, 1.0))
            .unwrap();
        assert_eq!(p.time_s(), k as f64 * 0.1);
    }
    p.advance(p.time_s(), WheelSpeeds::STOP).unwrap();
    assert!(p.truth().position.north_m > 3.0);
}

mod properties {
    use super::*;
    use proptest::prelude::*;

    proptest! {
        #![proptest_config(ProptestConfig::with_cases(32))]
        #[test]
        fn any_finite_commands_keep_the_plant_finite(
            cmds in proptest::collection::vec((-3.0f64..3.0, -3.0f64..3.0, 0.0f64..0.5), 1..40),
            seed in any::<u64>(),
        ) {
            let mut p = plant(&SimConfig::default(), 45.0, seed);
            let mut t = 0.0;
            for (l, r, dt) in cmds {
                t += dt;
                p.advance(t, WheelSpeeds::new(l, r)).unwrap();
                let w = p.applied_wheels();
                let max = p.config().robot.max_wheel_speed_mps();
                prop_assert!(w.left_mps.abs() <= max && w.right_mps.abs() <= max);
                let pose = p.truth();
                prop_assert!(pose.position.east_m.is_finite() && pose.position.north_m.is_finite());
                prop_assert!((0.0..360.0).contains(&pose.heading_deg));
                let c = p.compass();
                prop_assert!(!c.valid || (0.0..360.0).contains(&c.heading_deg));
                let g = p.gps();
                prop_assert!(g.position.lat_deg.is_finite() && g.position.lon_deg.is_finite());
            }
        }
    }
}
