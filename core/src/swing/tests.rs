use super::*;
use crate::angle::diff_deg;
use crate::sim::PAPER_TABLE1_DEVIATION;

/// A deterministic noise in [-amp, amp] (a small LCG, so the test needs no RNG crate).
struct Noise(u64);

impl Noise {
    fn next(&mut self, amp: f64) -> f64 {
        self.0 = self
            .0
            .wrapping_mul(6_364_136_223_846_793_005)
            .wrapping_add(1_442_695_040_888_963_407);
        let u = (self.0 >> 11) as f64 / (1u64 << 53) as f64;
        amp * (2.0 * u - 1.0)
    }
}

/// Drives `metres` straight at `course_deg` from `from`, the compass reading the course plus
/// `truth`'s deviation plus noise of `noise_deg`; returns where it ended.
fn leg(
    fit: &mut SwingFit,
    from: En,
    course_deg: f64,
    metres: f64,
    truth: &FiveCoefficient,
    noise: &mut Noise,
    noise_deg: f64,
) -> En {
    let steps = (metres / 0.108) as usize;
    let mut at = from;
    for k in 0..=steps {
        at = from.offset(course_deg, k as f64 * 0.108);
        let jitter = En::new(noise.next(0.015), noise.next(0.015));
        fit.observe(&BiasObservation {
            position: En::new(at.east_m + jitter.east_m, at.north_m + jitter.north_m),
            heading_deg: course_deg + truth.deviation_deg(course_deg) + noise.next(noise_deg),
            speed_mps: 1.08,
            yaw_rate_dps: 0.0,
        });
    }
    fit.interrupt();
    at
}

#[test]
fn fits_a_known_deviation_from_eight_noisy_legs() {
    let truth = PAPER_TABLE1_DEVIATION;
    let mut fit = SwingFit::new(SwingParams::default()).unwrap();
    let mut noise = Noise(7);
    let mut at = En::default();
    for k in 0..SECTORS {
        at = leg(
            &mut fit,
            at,
            SECTOR_DEG * k as f64,
            6.0,
            &truth,
            &mut noise,
            0.3,
        );
    }
    let r = fit.fit().unwrap();
    assert_eq!(r.headings, 8);
    assert_eq!(r.sector_counts, [3; 8]);
    for (got, want) in r.model.to_array().iter().zip(truth.to_array()) {
        assert!(
            (got - want).abs() < 0.3,
            "{:?} against {:?}",
            r.model,
            truth
        );
    }
    assert!(r.residual_rms_deg < 0.5, "{}", r.residual_rms_deg);
}

#[test]
fn refuses_four_sectors_and_names_the_missing_ones() {
    let truth = PAPER_TABLE1_DEVIATION;
    let mut fit = SwingFit::new(SwingParams::default()).unwrap();
    let mut noise = Noise(1);
    for course in [0.0, 90.0, 180.0, 270.0] {
        leg(
            &mut fit,
            En::default(),
            course,
            10.0,
            &truth,
            &mut noise,
            0.0,
        );
    }
    let e = fit.fit().unwrap_err();
    match &e {
        SwingError::TooFewHeadings {
            needed,
            got,
            missing_deg,
        } => {
            assert_eq!((*needed, *got), (5, 4));
            assert_eq!(missing_deg, &[45.0, 135.0, 225.0, 315.0]);
        }
        other => panic!("{other}"),
    }
    assert_eq!(
        e.to_string(),
        "the swing covered 4 of 8 heading sectors, at least 5 are needed; \
         no straight stretch at 45°, 135°, 225°, 315°"
    );
}

#[test]
fn turning_or_slow_ticks_give_no_stretch() {
    let mut fit = SwingFit::new(SwingParams::default()).unwrap();
    for k in 0..200 {
        let d = k as f64 * 0.1;
        fit.observe(&BiasObservation {
            position: En::new(0.0, d),
            heading_deg: 5.0,
            speed_mps: 1.0,
            yaw_rate_dps: 10.0,
        });
        fit.observe(&BiasObservation {
            position: En::new(d, 0.0),
            heading_deg: 95.0,
            speed_mps: 0.1,
            yaw_rate_dps: 0.0,
        });
    }
    assert!(fit.samples().is_empty());
    assert!(matches!(
        fit.fit(),
        Err(SwingError::TooFewHeadings { got: 0, .. })
    ));
}

#[test]
fn the_pattern_is_an_octagon_of_eight_headings_back_to_its_start() {
    let start = LatLon::new(36.94, 30.84).unwrap();
    let pattern = SwingPattern::default();
    let m = pattern.mission(start).unwrap();
    let frame = EnuFrame::new(start).unwrap();
    assert_eq!(m.legs().len(), 8);
    for (k, l) in m.legs().iter().enumerate() {
        let (a, b) = (frame.to_local(l.from), frame.to_local(l.to));
        assert!((crate::geo::distance_m(a, b) - pattern.leg_length_m).abs() < 1e-6);
        let bearing = crate::geo::azimuth_deg(a, b);
        assert!(diff_deg(bearing, 45.0 * k as f64).abs() < 1e-6, "{bearing}");
    }
    let end = frame.to_local(m.legs()[7].to);
    assert!(crate::geo::distance_m(end, En::default()) < 1e-6);
}

#[test]
fn bad_settings_are_named() {
    let e = SwingFit::new(SwingParams {
        min_sectors: 4,
        ..SwingParams::default()
    })
    .unwrap_err();
    assert!(e.to_string().contains("swing.min_sectors"), "{e}");
    let e = SwingPattern {
        leg_length_m: f64::NAN,
        ..SwingPattern::default()
    }
    .mission(LatLon::new(36.94, 30.84).unwrap())
    .unwrap_err();
    assert!(e.to_string().contains("swing.leg_length_m"), "{e}");
}

/// The swing on the simulated robot finds the simulator's deviation (Table 1's fit).
///
/// Measured (10 m legs, seeds 1–3): every coefficient within 0.114° of the truth, the fitted
/// model within 0.247° of the true deviation over the whole circle, 46–48 stretches, residual
/// RMS per stretch 0.74–0.79° (compass noise and steering over 1.5 m). Asserted with margin.
#[test]
fn a_simulated_swing_finds_the_simulators_deviation() {
    for seed in [1, 2, 3] {
        let r = simulate(&SwingSimConfig::new(seed).unwrap()).unwrap();
        let f = r.fit;
        assert!(r.completed, "seed {seed}: the swing did not complete");
        assert_eq!(r.truth, PAPER_TABLE1_DEVIATION);
        assert_eq!(f.headings, 8, "seed {seed}: {:?}", f.sector_counts);
        assert!(f.samples >= 40, "seed {seed}: {} stretches", f.samples);
        for (got, want) in f.model.to_array().iter().zip(r.truth.to_array()) {
            assert!(
                (got - want).abs() < 0.3,
                "seed {seed}: {:?} against {:?}",
                f.model,
                r.truth
            );
        }
        for k in 0..SECTORS {
            let h = SECTOR_DEG * k as f64;
            let e = f.model.deviation_deg(h) - r.truth.deviation_deg(h);
            assert!(e.abs() < 0.5, "seed {seed}: {e:.3}° off at {h}°");
        }
        assert!(
            f.residual_rms_deg < 1.2,
            "seed {seed}: {}",
            f.residual_rms_deg
        );
    }
}
