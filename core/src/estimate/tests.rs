//! Scenario tests of the filter against a simulated robot with seeded sensor noise.

use crate::math::Portable as _;
use rand_chacha::ChaCha8Rng;
use rand_core::SeedableRng;
use rand_distr::{Distribution, Normal};

use super::*;
use crate::angle::diff_deg;
use crate::error::InvalidValue;
use crate::geo::{En, distance_m};
use crate::kinematics::{Pose, Twist, integrate_arc};
use crate::sensors::FixQuality;

const DT: f64 = 0.1;
const SPEED: f64 = 1.08;

/// A robot whose speed and yaw rate follow the command with the motor lag, as the model says.
struct Robot {
    pose: Pose,
    twist: Twist,
}

impl Robot {
    fn at(position: En, heading_deg: f64) -> Self {
        Self {
            pose: Pose {
                position,
                heading_deg,
            },
            twist: Twist::default(),
        }
    }

    /// Advances `DT` in ten sub-steps (finer than the filter, so the model is not the truth).
    fn step(&mut self, command: Twist, tau_s: f64) {
        let h = DT / 10.0;
        let a = (-h / tau_s).exp_p();
        for _ in 0..10 {
            let next = Twist {
                v_mps: command.v_mps + (self.twist.v_mps - command.v_mps) * a,
                yaw_rate_dps: command.yaw_rate_dps
                    + (self.twist.yaw_rate_dps - command.yaw_rate_dps) * a,
            };
            let mid = Twist {
                v_mps: 0.5 * (self.twist.v_mps + next.v_mps),
                yaw_rate_dps: 0.5 * (self.twist.yaw_rate_dps + next.yaw_rate_dps),
            };
            self.pose = integrate_arc(self.pose, mid, h);
            self.twist = next;
        }
    }
}

/// Seeded sensors: GPS with `gps_sigma_m` per axis, compass with `compass_sigma_deg` plus a bias.
struct Sensors {
    rng: ChaCha8Rng,
    gps: Normal<f64>,
    compass: Normal<f64>,
    compass_bias_deg: f64,
}

impl Sensors {
    fn new(seed: u64, gps_sigma_m: f64, compass_sigma_deg: f64, compass_bias_deg: f64) -> Self {
        Self {
            rng: ChaCha8Rng::seed_from_u64(seed),
            gps: Normal::new(0.0, gps_sigma_m).unwrap(),
            compass: Normal::new(0.0, compass_sigma_deg).unwrap(),
            compass_bias_deg,
        }
    }

    fn gps(&mut self, truth: &Robot) -> En {
        En::new(
            truth.pose.position.east_m + self.gps.sample(&mut self.rng),
            truth.pose.position.north_m + self.gps.sample(&mut self.rng),
        )
    }

    fn compass(&mut self, truth: &Robot) -> f64 {
        crate::angle::wrap_360(
            truth.pose.heading_deg + self.compass_bias_deg + self.compass.sample(&mut self.rng),
        )
    }
}

fn filter() -> KalmanFilter {
    KalmanFilter::new(FilterParams::default()).unwrap()
}

fn straight() -> Twist {
    Twist {
        v_mps: SPEED,
        yaw_rate_dps: 0.0,
    }
}

/// One 10 Hz cycle: robot moves, filter predicts, then fuses a fix and a heading.
fn cycle(kf: &mut KalmanFilter, robot: &mut Robot, sensors: &mut Sensors, command: Twist) {
    robot.step(command, kf.params().motor_time_constant_s);
    kf.predict(DT, command).unwrap();
    let fix = sensors.gps(robot);
    kf.update_gps(fix, FixQuality::RtkFixed, None).unwrap();
    let heading = sensors.compass(robot);
    kf.update_compass(heading).unwrap();
}

/// A filter seeded at the robot's start and run for `seconds` on a straight line.
fn run_straight(
    seconds: f64,
    heading_deg: f64,
    sensors: &mut Sensors,
) -> (KalmanFilter, Robot, Vec<(Estimate, Pose, Twist)>) {
    let mut kf = filter();
    let mut robot = Robot::at(En::new(10.0, -5.0), heading_deg);
    let fix = sensors.gps(&robot);
    assert_eq!(
        kf.update_gps(fix, FixQuality::RtkFixed, None).unwrap(),
        UpdateOutcome::Initialised
    );
    let heading = sensors.compass(&robot);
    assert_eq!(
        kf.update_compass(heading).unwrap(),
        UpdateOutcome::Initialised
    );
    let mut log = Vec::new();
    let steps = (seconds / DT).round() as usize;
    for _ in 0..steps {
        cycle(&mut kf, &mut robot, sensors, straight());
        log.push((kf.estimate().unwrap(), robot.pose, robot.twist));
    }
    (kf, robot, log)
}

/// Position errors (m), speed errors (m/s) and heading errors (°) after the first `skip` cycles.
fn errors(log: &[(Estimate, Pose, Twist)], skip: usize) -> (Vec<f64>, Vec<f64>, Vec<f64>) {
    let settled = &log[skip..];
    (
        settled
            .iter()
            .map(|(e, t, _)| distance_m(e.position, t.position))
            .collect(),
        settled
            .iter()
            .map(|(e, _, tw)| (e.speed_mps - tw.v_mps).abs())
            .collect(),
        settled
            .iter()
            .map(|(e, t, _)| diff_deg(e.heading_deg, t.heading_deg))
            .collect(),
    )
}

fn rms(v: &[f64]) -> f64 {
    (v.iter().map(|x| x * x).sum::<f64>() / v.len() as f64).sqrt()
}

fn worst(v: &[f64]) -> f64 {
    v.iter().fold(0.0, |m, x| m.max(x.abs()))
}

#[test]
fn converges_on_a_straight_30_m_track() {
    // The paper's line: ~30 m at 1.08 m/s, driven north (so the compass noise straddles 0°),
    // starting from rest; 2 cm GPS noise per axis, 0.5° compass noise.
    let mut sensors = Sensors::new(7, 0.02, 0.5, 0.0);
    let (_, robot, log) = run_straight(28.0, 0.0, &mut sensors);
    let travelled = robot.pose.position.north_m + 5.0;
    assert!((travelled - 30.0).abs() < 0.5, "{travelled}");
    for (est, _, _) in &log {
        assert!((0.0..360.0).contains(&est.heading_deg), "{est:?}");
    }
    // After 3 s.
    let (pos, speed, heading) = errors(&log, 30);
    eprintln!(
        "straight: position worst {:.4} rms {:.4} m; speed worst {:.4} m/s; heading worst {:.3}°",
        worst(&pos),
        rms(&pos),
        worst(&speed),
        worst(&heading)
    );
    // Raw fixes are 2 cm per axis, 2.8 cm RMS radially: the filter does better.
    assert!(worst(&pos) < 0.03, "worst position error {} m", worst(&pos));
    assert!(rms(&pos) < 0.015, "RMS position error {} m", rms(&pos));
    assert!(
        worst(&speed) < 0.05 * SPEED,
        "worst speed error {}",
        worst(&speed)
    );
    assert!(
        worst(&heading) < 1.5,
        "worst heading error {}°",
        worst(&heading)
    );
    let last = log.last().unwrap().0;
    assert!(
        last.position_sigma_m < 0.015 && last.heading_sigma_deg < 0.5,
        "{last:?}"
    );
}

#[test]
fn converges_for_many_seeds() {
    // The same line with 20 seeds: statistics, not one lucky run.
    let mut all_pos = Vec::new();
    let mut all_speed = Vec::new();
    for seed in 100..120 {
        let mut sensors = Sensors::new(seed, 0.02, 0.5, 0.0);
        let (_, _, log) = run_straight(28.0, 0.0, &mut sensors);
        let (pos, speed, _) = errors(&log, 30);
        all_pos.extend(pos);
        all_speed.extend(speed);
    }
    all_pos.sort_by(f64::total_cmp);
    let p99 = all_pos[all_pos.len() * 99 / 100];
    eprintln!(
        "20 seeds: position rms {:.4} p99 {:.4} worst {:.4} m; speed worst {:.4} m/s",
        rms(&all_pos),
        p99,
        worst(&all_pos),
        worst(&all_speed)
    );
    assert!(rms(&all_pos) < 0.012, "{}", rms(&all_pos));
    assert!(p99 < 0.025, "{p99}");
    assert!(worst(&all_speed) < 0.05 * SPEED);
}

#[test]
fn a_persistent_wheel_slip_lags_along_track_only() {
    // The robot makes 5 % less speed than commanded (soft ground). The model pulls the speed
    // toward the command within τ, so the filter follows the GPS only partly: the estimate lags
    // along the track by a few centimetres; across the track (what steering uses) it stays good.
    let mut along = Vec::new();
    let mut across = Vec::new();
    let mut speed = Vec::new();
    for seed in 200..210 {
        let mut sensors = Sensors::new(seed, 0.02, 0.5, 0.0);
        let mut kf = filter();
        let mut robot = Robot::at(En::default(), 0.0);
        kf.update_gps(sensors.gps(&robot), FixQuality::RtkFixed, None)
            .unwrap();
        kf.update_compass(sensors.compass(&robot)).unwrap();
        for k in 0..280 {
            let slipping = Twist {
                v_mps: 0.95 * SPEED,
                yaw_rate_dps: 0.0,
            };
            robot.step(slipping, 0.3);
            kf.predict(DT, straight()).unwrap();
            kf.update_gps(sensors.gps(&robot), FixQuality::RtkFixed, None)
                .unwrap();
            kf.update_compass(sensors.compass(&robot)).unwrap();
            if k >= 30 {
                let est = kf.estimate().unwrap();
                along.push(est.position.north_m - robot.pose.position.north_m);
                across.push(est.position.east_m - robot.pose.position.east_m);
                speed.push(est.speed_mps);
            }
        }
    }
    let mean = |v: &[f64]| v.iter().sum::<f64>() / v.len() as f64;
    eprintln!(
        "5 % slip: along mean {:.4} worst {:.4}; across rms {:.4} worst {:.4} m; speed mean {:.4}",
        mean(&along),
        worst(&along),
        rms(&across),
        worst(&across),
        mean(&speed)
    );
    assert!(
        mean(&along) > 0.005,
        "the estimate runs ahead: {}",
        mean(&along)
    );
    assert!(worst(&along) < 0.06, "{}", worst(&along));
    assert!(worst(&across) < 0.03, "{}", worst(&across));
    // The speed estimate moves toward the truth (1.026) but not all the way.
    assert!(
        (0.95 * SPEED..SPEED).contains(&mean(&speed)),
        "{}",
        mean(&speed)
    );
}

#[test]
fn a_biased_compass_becomes_a_heading_bias() {
    // +2° of uncorrected deviation: the compass is the only absolute heading reference, so the
    // filter follows it. The GPS track holds some information on the course, and pulls a little
    // back; most of the bias stays.
    let mut sensors = Sensors::new(11, 0.02, 0.5, 2.0);
    let (_, _, log) = run_straight(28.0, 10.0, &mut sensors);
    let (pos, _, heading) = errors(&log, 50);
    let bias = heading.iter().sum::<f64>() / heading.len() as f64;
    eprintln!(
        "compass bias +2°: heading bias {bias:.3}°, position rms {:.4} worst {:.4} m",
        rms(&pos),
        worst(&pos)
    );
    assert!((1.7..=2.1).contains(&bias), "heading bias {bias}°");
    // The position still follows the GPS, a little worse: each prediction now points 2° off.
    assert!(worst(&pos) < 0.05, "{}", worst(&pos));
}

#[test]
fn a_5_m_gps_jump_is_rejected_then_reseeds() {
    let mut sensors = Sensors::new(3, 0.02, 0.5, 0.0);
    let (mut kf, mut robot, _) = run_straight(10.0, 30.0, &mut sensors);
    let max = kf.params().max_consecutive_gps_rejections;
    for i in 0..max {
        robot.step(straight(), 0.3);
        kf.predict(DT, straight()).unwrap();
        let mut fix = sensors.gps(&robot);
        fix.east_m += 5.0;
        match kf.update_gps(fix, FixQuality::RtkFixed, None).unwrap() {
            UpdateOutcome::Rejected { nis } => assert!(nis > 1e4, "{nis}"),
            other => panic!("fix {i}: {other:?}"),
        }
        kf.update_compass(sensors.compass(&robot)).unwrap();
        let est = kf.estimate().unwrap();
        let err = distance_m(est.position, robot.pose.position);
        assert!(err < 0.05, "fix {i}: {err} m off");
        assert_eq!(kf.consecutive_gps_rejections(), i + 1);
    }
    // The jump persists: the next one is taken as the truth.
    robot.step(straight(), 0.3);
    kf.predict(DT, straight()).unwrap();
    let mut fix = sensors.gps(&robot);
    fix.east_m += 5.0;
    assert!(matches!(
        kf.update_gps(fix, FixQuality::RtkFixed, None).unwrap(),
        UpdateOutcome::Reseeded { .. }
    ));
    assert_eq!(kf.consecutive_gps_rejections(), 0);
    let est = kf.estimate().unwrap();
    assert_eq!(est.position, fix);
    assert!((est.position_sigma_m - 0.02).abs() < 1e-12);
    // And the next jumped fix is an ordinary one.
    robot.step(straight(), 0.3);
    kf.predict(DT, straight()).unwrap();
    let mut fix = sensors.gps(&robot);
    fix.east_m += 5.0;
    assert!(matches!(
        kf.update_gps(fix, FixQuality::RtkFixed, None).unwrap(),
        UpdateOutcome::Accepted { .. }
    ));
}

#[test]
fn a_single_outlier_does_not_count_against_the_next_fixes() {
    let mut sensors = Sensors::new(5, 0.02, 0.5, 0.0);
    let (mut kf, mut robot, _) = run_straight(5.0, 200.0, &mut sensors);
    robot.step(straight(), 0.3);
    kf.predict(DT, straight()).unwrap();
    let mut fix = sensors.gps(&robot);
    fix.north_m -= 5.0;
    assert!(matches!(
        kf.update_gps(fix, FixQuality::RtkFixed, None).unwrap(),
        UpdateOutcome::Rejected { .. }
    ));
    cycle(&mut kf, &mut robot, &mut sensors, straight());
    assert_eq!(kf.consecutive_gps_rejections(), 0);
    let err = distance_m(kf.estimate().unwrap().position, robot.pose.position);
    assert!(err < 0.03, "{err}");
}

#[test]
fn rtk_float_moves_the_estimate_less_than_rtk_fixed() {
    let mut sensors = Sensors::new(13, 0.02, 0.5, 0.0);
    let (mut kf, mut robot, _) = run_straight(5.0, 90.0, &mut sensors);
    robot.step(straight(), 0.3);
    kf.predict(DT, straight()).unwrap();
    let before = kf.estimate().unwrap().position;
    // A fix 8 cm north of the prediction (inside the gate for both).
    let fix = En::new(before.east_m, before.north_m + 0.08);
    let moved = |quality, sigma| {
        let mut k = kf.clone();
        let out = k.update_gps(fix, quality, sigma).unwrap();
        assert!(matches!(out, UpdateOutcome::Accepted { .. }), "{out:?}");
        k.estimate().unwrap().position.north_m - before.north_m
    };
    let fixed = moved(FixQuality::RtkFixed, None);
    let float = moved(FixQuality::RtkFloat, None);
    let dgps = moved(FixQuality::Dgps, None);
    eprintln!("moved by fixed {fixed:.4}, float {float:.4}, dgps {dgps:.4}");
    assert!(fixed > 0.01, "{fixed}");
    assert!(float < 0.2 * fixed, "float {float} vs fixed {fixed}");
    assert!(dgps <= float);
    // A receiver-reported σ replaces the per-quality one.
    let reported = moved(FixQuality::RtkFixed, Some(0.3));
    assert!((reported - float).abs() < 1e-12);
}

#[test]
fn gps_sigma_by_quality_receiver_and_floor() {
    let p = FilterParams::default();
    assert_eq!(p.gps_sigma_m(FixQuality::RtkFixed, None), 0.02);
    assert_eq!(p.gps_sigma_m(FixQuality::RtkFloat, None), 0.3);
    assert_eq!(p.gps_sigma_m(FixQuality::Dgps, None), 0.7);
    assert_eq!(p.gps_sigma_m(FixQuality::Gps, None), 2.5);
    assert_eq!(p.gps_sigma_m(FixQuality::Simulation, None), 2.5);
    assert_eq!(p.gps_sigma_m(FixQuality::RtkFixed, Some(0.05)), 0.05);
    assert_eq!(p.gps_sigma_m(FixQuality::RtkFixed, Some(0.001)), 0.01);
    let own = FilterParams {
        use_receiver_sigma: false,
        ..p
    };
    assert_eq!(own.gps_sigma_m(FixQuality::RtkFixed, Some(0.05)), 0.02);
}

#[test]
fn heading_wrap_across_north_does_not_kick_the_estimate() {
    // Turning right through north: 358° to 6° at 1 °/s.
    let mut sensors = Sensors::new(17, 0.02, 0.5, 0.0);
    let mut kf = filter();
    let mut robot = Robot::at(En::default(), 356.0);
    kf.update_gps(sensors.gps(&robot), FixQuality::RtkFixed, None)
        .unwrap();
    kf.update_compass(sensors.compass(&robot)).unwrap();
    let command = Twist {
        v_mps: SPEED,
        yaw_rate_dps: 1.0,
    };
    let mut previous = kf.estimate().unwrap().heading_deg;
    let mut crossed = false;
    for _ in 0..100 {
        cycle(&mut kf, &mut robot, &mut sensors, command);
        let est = kf.estimate().unwrap();
        assert!((0.0..360.0).contains(&est.heading_deg));
        // 0.1° a cycle, plus the compass noise the filter lets through; a kick would be ~180°.
        let step = diff_deg(est.heading_deg, previous) - 0.1;
        assert!(
            step.abs() < 1.0,
            "heading stepped {step}° to {}",
            est.heading_deg
        );
        assert!(diff_deg(est.heading_deg, robot.pose.heading_deg).abs() < 1.0);
        crossed |= previous > 300.0 && est.heading_deg < 60.0;
        previous = est.heading_deg;
    }
    assert!(crossed, "the run did not cross north");
    // Standing still, readings alternating 359.6° and 0.4° average to north, not to 180°.
    let mut still = filter();
    still
        .update_gps(En::default(), FixQuality::RtkFixed, None)
        .unwrap();
    for k in 0..50 {
        still.predict(DT, Twist::default()).unwrap();
        let reading = if k % 2 == 0 { 359.6 } else { 0.4 };
        let out = still.update_compass(reading).unwrap();
        assert!(!matches!(out, UpdateOutcome::Rejected { .. }), "{out:?}");
    }
    let h = still.estimate().unwrap().heading_deg;
    assert!(diff_deg(h, 0.0).abs() < 0.3, "{h}");
}

#[test]
fn non_finite_inputs_are_named_and_change_nothing() {
    let mut sensors = Sensors::new(19, 0.02, 0.5, 0.0);
    let (mut kf, _, _) = run_straight(2.0, 45.0, &mut sensors);
    let before = kf.clone();
    let named = |e: EstimateError| match e {
        EstimateError::Invalid(InvalidValue::NotFinite { what, .. })
        | EstimateError::Invalid(InvalidValue::OutOfRange { what, .. }) => what,
        other => panic!("{other:?}"),
    };
    let cases: [(Result<(), EstimateError>, &str); 8] = [
        (kf.predict(f64::NAN, straight()), "dt_s"),
        (kf.predict(-0.1, straight()), "dt_s"),
        (kf.predict(f64::INFINITY, straight()), "dt_s"),
        (
            kf.predict(
                DT,
                Twist {
                    v_mps: f64::NAN,
                    yaw_rate_dps: 0.0,
                },
            ),
            "command_v_mps",
        ),
        (
            kf.predict(
                DT,
                Twist {
                    v_mps: 1.0,
                    yaw_rate_dps: f64::NEG_INFINITY,
                },
            ),
            "command_yaw_rate_dps",
        ),
        (
            kf.update_gps(En::new(f64::NAN, 0.0), FixQuality::RtkFixed, None)
                .map(drop),
            "gps_east_m",
        ),
        (
            kf.update_gps(En::new(0.0, 0.0), FixQuality::RtkFixed, Some(f64::NAN))
                .map(drop),
            "gps_sigma_m",
        ),
        (kf.update_compass(f64::NAN).map(drop), "compass_heading_deg"),
    ];
    for (result, what) in cases {
        assert_eq!(named(result.unwrap_err()), what);
    }
    let e = kf
        .update_gps(En::new(0.0, f64::INFINITY), FixQuality::RtkFloat, None)
        .unwrap_err();
    assert_eq!(
        e.to_string(),
        "gps_north_m must be a finite number, got inf"
    );
    assert!(
        kf.update_gps(En::default(), FixQuality::Gps, Some(-0.01))
            .is_err()
    );
    assert_eq!(kf, before);
    // A zero σ (a receiver's GST without a figure) is no figure: the fix counts, with the
    // per-quality σ, as one without GST.
    let (mut zero, mut none) = (kf.clone(), kf.clone());
    let p = En::new(0.01, -0.02);
    zero.update_gps(p, FixQuality::RtkFixed, Some(0.0)).unwrap();
    none.update_gps(p, FixQuality::RtkFixed, None).unwrap();
    assert_eq!(zero, none);
    assert_ne!(zero, kf);
    // A fix that is not a measurement is skipped whatever it holds.
    for q in [
        FixQuality::Invalid,
        FixQuality::DeadReckoning,
        FixQuality::Manual,
    ] {
        assert_eq!(
            kf.update_gps(En::new(f64::NAN, f64::NAN), q, None).unwrap(),
            UpdateOutcome::Skipped
        );
    }
    assert_eq!(kf, before);
    // dt = 0 is a no-op.
    kf.predict(0.0, straight()).unwrap();
    assert_eq!(kf, before);
}

#[test]
fn bad_parameters_are_named() {
    let e = KalmanFilter::new(FilterParams {
        motor_time_constant_s: 0.0,
        ..FilterParams::default()
    })
    .unwrap_err();
    assert!(
        e.to_string()
            .starts_with("motor_time_constant_s must be within"),
        "{e}"
    );
    let e = FilterParams {
        gps_gate: f64::NAN,
        ..FilterParams::default()
    }
    .validate()
    .unwrap_err();
    assert_eq!(e.to_string(), "gps_gate must be a finite number, got NaN");
    assert!(
        FilterParams {
            slip_noise_m_per_sqrt_s: 0.0,
            ..FilterParams::default()
        }
        .validate()
        .is_ok()
    );
}

#[test]
fn divergence_resets_and_never_leaks_nan() {
    let mut sensors = Sensors::new(23, 0.02, 0.5, 0.0);
    let (kf, _, _) = run_straight(2.0, 0.0, &mut sensors);
    // A day without a fix: the heading's random walk alone passes 90°.
    let mut a = kf.clone();
    let e = a.predict(1e6, straight()).unwrap_err();
    assert!(matches!(e, EstimateError::Diverged { .. }), "{e}");
    assert!(e.to_string().contains("it was reset"), "{e}");
    assert!(!a.is_initialised() && a.estimate().is_none());
    assert_eq!(a, KalmanFilter::new(FilterParams::default()).unwrap());
    // An absurd command overflows the covariance.
    let mut b = kf.clone();
    let e = b
        .predict(
            DT,
            Twist {
                v_mps: 1e200,
                yaw_rate_dps: 0.0,
            },
        )
        .unwrap_err();
    assert!(matches!(e, EstimateError::Diverged { .. }), "{e}");
    assert!(b.estimate().is_none());
    assert!(b.state().iter().all(|v| v.is_finite()));
    // After a reset it starts again from the next fix and heading.
    assert_eq!(
        b.update_gps(En::new(1.0, 2.0), FixQuality::RtkFixed, None)
            .unwrap(),
        UpdateOutcome::Initialised
    );
    b.update_compass(90.0).unwrap();
    assert_eq!(b.estimate().unwrap().position, En::new(1.0, 2.0));
    // A first fix too vague to be of use is divergence straight away.
    let mut c = filter();
    let e = c
        .update_gps(En::default(), FixQuality::Gps, Some(100.0))
        .unwrap_err();
    assert!(matches!(
        e,
        EstimateError::Diverged {
            reason: Divergence::PositionSigma { .. }
        }
    ));
    assert!(!c.has_position());
}

#[test]
fn before_initialisation_predict_moves_only_what_is_known() {
    let mut kf = filter();
    kf.predict(1.0, straight()).unwrap();
    let x = kf.state();
    assert_eq!((x[0], x[1], x[2]), (0.0, 0.0, 0.0));
    assert!(
        (x[3] - SPEED).abs() < 0.05,
        "speed follows the command: {x}"
    );
    // Heading known, position not: the heading turns, the position stays.
    kf.update_compass(10.0).unwrap();
    kf.predict(
        1.0,
        Twist {
            v_mps: SPEED,
            yaw_rate_dps: 5.0,
        },
    )
    .unwrap();
    assert!(kf.estimate().is_none());
    // 10° plus ∫ω dt with ω lagging from 0 toward 5 °/s: 5 · (1 − τ (1 − e^(−1/τ))).
    let turned = 5.0 * (1.0 - 0.3 * (1.0 - (-1.0f64 / 0.3).exp_p()));
    assert!(
        (kf.state()[2].to_degrees() - 10.0 - turned).abs() < 1e-9,
        "{}",
        kf.state()
    );
    assert_eq!((kf.state()[0], kf.state()[1]), (0.0, 0.0));
    assert_eq!(kf.covariance()[(0, 0)], 0.0);
    // Position known, heading not: it stays but grows uncertain by the distance travelled.
    let mut g = filter();
    g.predict(2.0, straight()).unwrap();
    g.update_gps(En::new(3.0, 4.0), FixQuality::RtkFixed, None)
        .unwrap();
    g.predict(1.0, straight()).unwrap();
    assert_eq!((g.state()[0], g.state()[1]), (3.0, 4.0));
    assert!(g.covariance()[(0, 0)].sqrt() > 1.0, "{}", g.covariance());
    assert_eq!(g.covariance()[(2, 2)], 0.0);
}

#[test]
fn a_persistently_different_compass_reseeds_the_heading() {
    let mut sensors = Sensors::new(29, 0.02, 0.5, 0.0);
    let (mut kf, mut robot, _) = run_straight(3.0, 120.0, &mut sensors);
    let max = kf.params().max_consecutive_compass_rejections;
    for _ in 0..max {
        robot.step(straight(), 0.3);
        kf.predict(DT, straight()).unwrap();
        let out = kf.update_compass(robot.pose.heading_deg + 30.0).unwrap();
        assert!(matches!(out, UpdateOutcome::Rejected { .. }), "{out:?}");
    }
    let out = kf.update_compass(robot.pose.heading_deg + 30.0).unwrap();
    assert!(matches!(out, UpdateOutcome::Reseeded { .. }), "{out:?}");
    let h = kf.estimate().unwrap().heading_deg;
    assert!((diff_deg(h, robot.pose.heading_deg) - 30.0).abs() < 1e-9);
}

#[test]
fn serde_round_trip_and_replay_are_bit_for_bit() {
    let mut sensors = Sensors::new(31, 0.02, 0.5, 0.0);
    let (kf, mut robot, _) = run_straight(5.0, 33.0, &mut sensors);
    // Through serde's data model (serde_json::Value holds the f64s themselves): exact.
    let mut back: KalmanFilter =
        serde_json::from_value(serde_json::to_value(&kf).unwrap()).unwrap();
    assert_eq!(back, kf);
    // Through JSON text: serde_json writes the shortest round-trip form, but without its
    // `float_roundtrip` feature it may parse back one ulp off. Within that, equal.
    let text: KalmanFilter = serde_json::from_str(&serde_json::to_string(&kf).unwrap()).unwrap();
    let close = |a: f64, b: f64| (a - b).abs() <= 2.0 * f64::EPSILON * a.abs().max(b.abs());
    assert_eq!(text.params(), kf.params());
    assert!(
        text.state()
            .iter()
            .zip(kf.state().iter())
            .all(|(a, b)| close(*a, *b))
    );
    assert!(
        text.covariance()
            .iter()
            .zip(kf.covariance().iter())
            .all(|(a, b)| close(*a, *b))
    );
    // Both copies, fed the same inputs, stay identical.
    let mut orig = kf.clone();
    let mut robot2 = Robot {
        pose: robot.pose,
        twist: robot.twist,
    };
    let mut s1 = Sensors::new(37, 0.02, 0.5, 0.0);
    let mut s2 = Sensors::new(37, 0.02, 0.5, 0.0);
    for _ in 0..50 {
        cycle(&mut orig, &mut robot, &mut s1, straight());
        cycle(&mut back, &mut robot2, &mut s2, straight());
    }
    assert_eq!(orig, back);
    // The outcome and the estimate serialise too.
    let est = orig.estimate().unwrap();
    let e2: Estimate = serde_json::from_value(serde_json::to_value(est).unwrap()).unwrap();
    assert_eq!(est, e2);
    let o = UpdateOutcome::Rejected { nis: 20.5 };
    assert_eq!(
        serde_json::to_string(&o).unwrap(),
        r#"{"rejected":{"nis":20.5}}"#
    );
}

#[test]
fn deserialising_checks_parameters_and_state() {
    let kf = filter();
    let mut v: serde_json::Value = serde_json::to_value(&kf).unwrap();
    v["params"]["compass_sigma_deg"] = serde_json::json!(-1.0);
    let e = serde_json::from_value::<KalmanFilter>(v).unwrap_err();
    assert!(e.to_string().contains("compass_sigma_deg"), "{e}");
    let mut v: serde_json::Value = serde_json::to_value(&kf).unwrap();
    v["p"][18] = serde_json::json!(-4.0); // P[3,3], column-major
    let e = serde_json::from_value::<KalmanFilter>(v).unwrap_err();
    assert!(e.to_string().contains("negative"), "{e}");
}

#[test]
fn an_indefinite_covariance_is_reported_not_panicked_on() {
    // A restored state whose P has lost definiteness (variances fine, correlation > 1).
    let mut kf = filter();
    kf.update_gps(En::default(), FixQuality::RtkFixed, None)
        .unwrap();
    kf.update_compass(0.0).unwrap();
    let mut v = serde_json::to_value(&kf).unwrap();
    v["p"][1] = serde_json::json!(1.0); // P[1,0]
    v["p"][5] = serde_json::json!(1.0); // P[0,1]
    let mut bad: KalmanFilter = serde_json::from_value(v).unwrap();
    let e = bad
        .update_gps(En::new(0.01, 0.0), FixQuality::RtkFixed, None)
        .unwrap_err();
    assert_eq!(
        e,
        EstimateError::NotPositiveDefinite {
            what: "GPS innovation covariance S"
        }
    );
    assert_eq!(
        e.to_string(),
        "GPS innovation covariance S is not positive definite; the Kalman filter was reset"
    );
    assert!(!bad.has_position() && !bad.has_heading());
}

#[test]
fn compass_readings_are_wrapped_before_use() {
    let mut a = filter();
    let mut b = filter();
    a.update_compass(-0.4).unwrap();
    b.update_compass(359.6).unwrap();
    a.update_compass(721.0).unwrap();
    b.update_compass(1.0).unwrap();
    let close = a
        .state()
        .iter()
        .zip(b.state().iter())
        .all(|(x, y)| (x - y).abs() < 1e-12);
    assert!(close, "{} vs {}", a.state(), b.state());
}

mod properties {
    use super::*;
    use proptest::prelude::*;

    #[derive(Debug, Clone)]
    enum Input {
        Predict(f64, f64, f64),
        Gps(f64, f64, u8, Option<f64>),
        Compass(f64),
    }

    /// Any finite number, with ordinary ones more often.
    fn num() -> impl Strategy<Value = f64> {
        prop_oneof![
            3 => -100.0f64..100.0,
            1 => any::<f64>().prop_filter("finite", |x| x.is_finite()),
        ]
    }

    fn input() -> impl Strategy<Value = Input> {
        prop_oneof![
            (
                prop_oneof![3 => 0.0f64..1.0, 1 => num().prop_map(f64::abs)],
                num(),
                num()
            )
                .prop_map(|(dt, v, w)| Input::Predict(dt, v, w)),
            (
                num(),
                num(),
                0u8..9,
                proptest::option::of(num().prop_map(f64::abs))
            )
                .prop_map(|(e, n, q, s)| Input::Gps(e, n, q, s)),
            num().prop_map(Input::Compass),
        ]
    }

    proptest! {
        #[test]
        fn finite_inputs_never_give_a_non_finite_estimate(
            inputs in proptest::collection::vec(input(), 1..80)
        ) {
            let mut kf = filter();
            for i in inputs {
                // Errors are allowed (invalid σ, divergence); NaN is not.
                let _ = match i {
                    Input::Predict(dt, v, w) => kf
                        .predict(dt, Twist { v_mps: v, yaw_rate_dps: w })
                        .map(|()| UpdateOutcome::Skipped),
                    Input::Gps(e, n, q, s) => {
                        let q = FixQuality::from_gga(q).unwrap_or(FixQuality::Invalid);
                        kf.update_gps(En::new(e, n), q, s)
                    }
                    Input::Compass(h) => kf.update_compass(h),
                };
                prop_assert!(kf.state().iter().all(|v| v.is_finite()), "{}", kf.state());
                prop_assert!(kf.covariance().iter().all(|v| v.is_finite()));
                if let Some(est) = kf.estimate() {
                    prop_assert!(est.position.east_m.is_finite() && est.position.north_m.is_finite());
                    prop_assert!((0.0..360.0).contains(&est.heading_deg), "{est:?}");
                    prop_assert!(est.speed_mps.is_finite() && est.yaw_rate_dps.is_finite());
                    prop_assert!(est.position_sigma_m.is_finite() && est.position_sigma_m >= 0.0);
                    prop_assert!(est.heading_sigma_deg.is_finite() && est.heading_sigma_deg >= 0.0);
                }
            }
        }
    }
}

#[test]
fn a_warned_heading_moves_the_estimate_less() {
    // Two filters settled on heading 10°; each then gets one reading 1° off, one as normal and
    // one sent under an HMR3000 warning (σ 3° instead of 0.5°).
    let params = FilterParams {
        compass_warning_sigma_deg: 3.0,
        ..FilterParams::default()
    };
    let settled = || {
        let mut kf = KalmanFilter::new(params).unwrap();
        kf.update_gps(En::new(0.0, 0.0), FixQuality::RtkFixed, None)
            .unwrap();
        for _ in 0..20 {
            kf.predict(0.1, Twist::default()).unwrap();
            kf.update_compass(10.0).unwrap();
        }
        kf
    };
    let (mut normal, mut warned) = (settled(), settled());
    let before = normal.estimate().unwrap().heading_deg;
    normal.update_compass_reading(11.0, false).unwrap();
    warned.update_compass_reading(11.0, true).unwrap();
    let moved_normal = normal.estimate().unwrap().heading_deg - before;
    let moved_warned = warned.estimate().unwrap().heading_deg - before;
    assert!(moved_normal > 0.1, "normal reading moved {moved_normal}°");
    assert!(
        moved_warned < moved_normal / 5.0 && moved_warned > 0.0,
        "warned {moved_warned}° vs normal {moved_normal}°"
    );
    // The paper's default treats both alike.
    let mut a = KalmanFilter::new(FilterParams::default()).unwrap();
    let mut b = a.clone();
    for kf in [&mut a, &mut b] {
        kf.update_gps(En::new(0.0, 0.0), FixQuality::RtkFixed, None)
            .unwrap();
        kf.update_compass(10.0).unwrap();
    }
    a.update_compass_reading(13.0, false).unwrap();
    b.update_compass_reading(13.0, true).unwrap();
    assert_eq!(a, b);
}

#[test]
fn a_turn_the_estimate_missed_is_taken_after_three_rejections_that_agree() {
    // Driving east, the heading settled on the compass; then a bump swings the robot 6° and
    // the compass shows it (readings within a few tenths of each other).
    let settled = |turn_after| {
        let mut kf = KalmanFilter::new(FilterParams {
            compass_turn_after_rejections: turn_after,
            ..FilterParams::default()
        })
        .unwrap();
        kf.update_gps(En::new(0.0, 0.0), FixQuality::RtkFixed, None)
            .unwrap();
        kf.update_compass(90.0).unwrap();
        for _ in 0..50 {
            kf.predict(DT, straight()).unwrap();
            kf.update_compass(90.0).unwrap();
        }
        kf
    };
    let bumped = [96.0, 96.2, 95.9, 96.1];
    let mut kf = settled(3);
    let outcomes: Vec<_> = bumped
        .iter()
        .map(|&h| {
            kf.predict(DT, straight()).unwrap();
            kf.update_compass(h).unwrap()
        })
        .collect();
    assert!(
        matches!(outcomes[0], UpdateOutcome::Rejected { nis } if nis > 50.0),
        "{outcomes:?}"
    );
    assert!(
        matches!(outcomes[1], UpdateOutcome::Rejected { .. }),
        "{outcomes:?}"
    );
    // The third agrees with the second: the variance is raised by the innovation squared and
    // the reading goes in (NIS below 1), as does the next.
    assert!(
        matches!(outcomes[2], UpdateOutcome::Accepted { nis } if nis < 1.0),
        "{outcomes:?}"
    );
    assert!(
        matches!(outcomes[3], UpdateOutcome::Accepted { .. }),
        "{outcomes:?}"
    );
    let h = kf.estimate().unwrap().heading_deg;
    assert!((h - 96.0).abs() < 0.3, "heading {h}");
    assert_eq!(kf.consecutive_compass_rejections(), 0);

    // Off (the default, the paper's estimation): still rejected, until the re-seed after 10.
    let mut off = settled(0);
    for &h in &bumped {
        off.predict(DT, straight()).unwrap();
        let out = off.update_compass(h).unwrap();
        assert!(matches!(out, UpdateOutcome::Rejected { .. }), "{out:?}");
    }
    assert!((off.estimate().unwrap().heading_deg - 90.0).abs() < 0.1);

    // Outliers either side of the estimate never agree: no turn is taken, and the re-seed
    // comes as before, after 10 rejections.
    let mut kf = settled(3);
    for k in 0..10 {
        kf.predict(DT, straight()).unwrap();
        let h = if k % 2 == 0 { 96.0 } else { 84.0 };
        let out = kf.update_compass(h).unwrap();
        assert!(
            matches!(out, UpdateOutcome::Rejected { .. }),
            "reading {k}: {out:?}"
        );
    }
    kf.predict(DT, straight()).unwrap();
    let out = kf.update_compass(96.0).unwrap();
    assert!(matches!(out, UpdateOutcome::Reseeded { .. }), "{out:?}");
}
