#![allow(clippy::unwrap_used)]
use super::*;
use crate::autopilot::AutopilotConfig;
use crate::calibrate::{fit_five_coefficient, paper_table1};
use crate::kinematics::Drivetrain;

#[test]
fn every_tunable_is_well_formed() {
    for t in TUNABLES {
        let n = t.name();
        assert!(
            t.mavlink.is_some() || t.fmu.is_some() || t.cli.is_some(),
            "a tunable without a name"
        );
        assert!(!t.doc.is_empty(), "{n} has no doc");
        assert!(
            t.min <= t.default && t.default <= t.max,
            "{n}: default {} outside [{}, {}]",
            t.default,
            t.min,
            t.max
        );
        if t.kind != Kind::Real {
            for x in [t.min, t.max, t.default] {
                assert_eq!(x.fract(), 0.0, "{n}: {x} is not whole");
            }
        }
        if t.kind == Kind::Flag {
            assert_eq!((t.min, t.max), (0.0, 1.0), "{n}");
        }
        if !t.codes.is_empty() {
            assert_ne!(t.kind, Kind::Real, "{n}: a real with codes");
            assert!(
                t.code(t.default as i64).is_some(),
                "{n}: the default is no code"
            );
            for w in t.codes.windows(2) {
                assert!(w[0].value < w[1].value, "{n}: codes out of order");
            }
            for c in t.codes {
                assert!(
                    (t.min..=t.max).contains(&(c.value as f64)),
                    "{n}: code {} out of range",
                    c.value
                );
                assert_eq!(c.cli.is_some(), t.cli.is_some(), "{n}: code {}", c.value);
            }
        }
        if let Some(m) = t.mavlink {
            assert!(m.len() <= 16, "{m} is longer than 16 bytes");
            assert_eq!(
                TUNABLES.iter().filter(|u| u.mavlink == Some(m)).count(),
                1,
                "{m}"
            );
        }
        if let Some(f) = t.fmu {
            assert_eq!(
                TUNABLES.iter().filter(|u| u.fmu == Some(f)).count(),
                1,
                "{f}"
            );
        }
        if let Some(c) = t.cli {
            assert!(c.starts_with("--"), "{c}");
            assert_eq!(
                TUNABLES.iter().filter(|u| u.cli == Some(c)).count(),
                1,
                "{c}"
            );
        }
    }
    assert_eq!(
        mavlink_count(),
        TUNABLES.iter().filter(|t| t.mavlink.is_some()).count()
    );
    // The MAVLink ones come first, in the parameter list's order.
    let first_fmu_only = TUNABLES.iter().position(|t| t.mavlink.is_none()).unwrap();
    assert!(
        TUNABLES[first_fmu_only..]
            .iter()
            .all(|t| t.mavlink.is_none())
    );
}

/// Units live in the FMU names (`_deg`, `_m`, `_mps`, `_dps`, `_s`), and the name agrees with
/// the table's unit.
#[test]
fn fmu_names_carry_the_unit() {
    for t in TUNABLES {
        let Some(f) = t.fmu else { continue };
        let want = [
            ("_deg", Unit::Degree),
            ("_dps", Unit::DegreePerSecond),
            ("_mps", Unit::MetrePerSecond),
            ("_m", Unit::Metre),
            ("_s", Unit::Second),
        ]
        .into_iter()
        .find(|(suffix, _)| f.ends_with(suffix))
        .map(|(_, u)| u);
        assert_eq!(t.unit, want, "{f}");
    }
    assert_eq!(
        by_fmu("turn_rate_dps").unwrap().unit,
        Some(Unit::DegreePerSecond)
    );
    assert_eq!(Unit::DegreePerSecond.symbol(), "deg/s");
}

/// Every default is what the core's configurations use: the defaults, each law's preset and
/// the runner's; a tunable of some laws is used by those laws and by no other.
#[test]
fn defaults_are_what_the_configurations_use() {
    let mut configs = vec![
        ("RunnerConfig::default()", RunnerConfig::default()),
        (
            "AutopilotConfig::default()",
            RunnerConfig::with_autopilot(AutopilotConfig::default()),
        ),
    ];
    for kind in GuidanceKind::ALL {
        configs.push((
            kind.name(),
            RunnerConfig::with_autopilot(AutopilotConfig::for_guidance(kind)),
        ));
    }
    let guidance = by_fmu("guidance").unwrap();
    let mut checked = 0;
    for (what, cfg) in &configs {
        let kind = cfg.autopilot.guidance.kind();
        for t in TUNABLES {
            let Some(read) = t.config_value else { continue };
            let n = t.name();
            if t.fmu == guidance.fmu {
                assert_eq!(read(cfg), Some(kind.number() as f64), "{what}");
                continue;
            }
            match (read(cfg), t.laws.applies_to(kind)) {
                (Some(v), true) => {
                    assert_eq!(
                        v, t.default,
                        "{n}: {what} uses {v}, the table says {}",
                        t.default
                    );
                    checked += 1;
                }
                (Some(v), false) => panic!("{n} ({}) is used by {what}: {v}", t.laws.label()),
                // The deviation model is used under its calibration only (below).
                (None, true) => assert!(n.starts_with("TL_DEV_"), "{n} is not used by {what}"),
                (None, false) => {}
            }
        }
    }
    assert!(
        checked >= 80,
        "only {checked} (tunable, configuration) pairs checked"
    );
    // The laws' default: the paper's.
    assert_eq!(
        AutopilotConfig::default().guidance.kind().number() as f64,
        guidance.default
    );
    assert_eq!(
        AutopilotConfig::default(),
        AutopilotConfig::for_guidance(GuidanceKind::Paper)
    );
}

/// The default deviation model is the fit to the paper's Table 1 (what `tramline sim
/// --calibration five-coefficient` uses), and the offset is the paper's.
#[test]
fn the_calibration_defaults_are_the_papers() {
    let fit = fit_five_coefficient(&paper_table1()).unwrap().to_array();
    for (i, (got, want)) in PAPER_TABLE1_FIT_DEG.iter().zip(fit).enumerate() {
        assert!(
            (got - want).abs() < 1e-12,
            "coefficient {i}: {got} vs {want}"
        );
    }
    let mode = CalibrationMode::FiveCoefficient;
    let model = FiveCoefficient {
        a_deg: by_mavlink("TL_DEV_A").unwrap().default,
        b_deg: by_mavlink("TL_DEV_B").unwrap().default,
        c_deg: by_mavlink("TL_DEV_C").unwrap().default,
        d_deg: by_mavlink("TL_DEV_D").unwrap().default,
        e_deg: by_mavlink("TL_DEV_E").unwrap().default,
    };
    let cfg = RunnerConfig::with_autopilot(AutopilotConfig {
        calibration: mode.calibration(COMPASS_OFFSET_DEG, model),
        ..AutopilotConfig::default()
    });
    for t in TUNABLES.iter().filter(|t| t.name().starts_with("TL_DEV_")) {
        assert_eq!(
            (t.config_value.unwrap())(&cfg),
            Some(t.default),
            "{}",
            t.name()
        );
    }
    assert_eq!(
        Calibration::PAPER,
        Calibration::PaperOffset {
            offset_deg: by_fmu("compass_offset_deg").unwrap().default
        }
    );
    assert_eq!(
        MAX_WHEEL_SPEED_MPS,
        Drivetrain::default().max_wheel_speed_mps()
    );
}

/// One numbering: the table's codes are the core's types' numbers and the CLI's names.
#[test]
fn codes_are_the_types_numbers() {
    let cal = by_mavlink("TL_CAL_MODE").unwrap();
    assert_eq!(cal.fmu, Some("calibration"));
    assert_eq!(cal.codes.len(), CalibrationMode::ALL.len());
    for (c, m) in cal.codes.iter().zip(CalibrationMode::ALL) {
        assert_eq!(c.value, m.code());
        assert_eq!(CalibrationMode::from_code(c.value), Ok(m));
        let json = serde_json::to_string(&m).unwrap();
        assert_eq!(Some(json.trim_matches('"')), c.cli);
        let back = m.calibration(COMPASS_OFFSET_DEG, FiveCoefficient::default());
        assert_eq!(CalibrationMode::of(&back), m);
    }
    assert_eq!(
        cal.codes_text(),
        "0 none, 1 the paper's single offset, 2 the five-coefficient deviation model"
    );
    let e = CalibrationMode::from_code(3).unwrap_err().to_string();
    assert!(e.contains("unknown compass calibration 3"), "{e}");
    let law = by_mavlink("TL_GUIDANCE").unwrap();
    assert_eq!(law.fmu, Some("guidance"));
    assert_eq!(law.codes.len(), GuidanceKind::ALL.len());
    for (c, k) in law.codes.iter().zip(GuidanceKind::ALL) {
        assert_eq!(c.value, k.number());
        assert_eq!(c.cli, Some(k.name()));
    }
}

#[test]
fn descriptions_say_which_laws() {
    let band = by_fmu("deadband_deg").unwrap().describe();
    assert!(band.ends_with("; paper's law only (guidance 0)"), "{band}");
    for name in [
        "deadband_deg",
        "correction_ratio",
        "arrival_radius_m",
        "turn_rate_dps",
        "facing_tolerance_deg",
        "reorient_threshold_deg",
    ] {
        assert_eq!(by_fmu(name).unwrap().laws, Laws::Paper, "{name}");
    }
    assert_eq!(by_fmu("cruise_speed_mps").unwrap().laws, Laws::All);
    let cal = by_fmu("calibration").unwrap().describe();
    assert_eq!(
        cal,
        "Compass calibration: 0 none, 1 the paper's single offset, 2 the five-coefficient deviation model"
    );
    assert!(Laws::Lines.applies_to(GuidanceKind::Stanley));
    assert!(!Laws::Lines.applies_to(GuidanceKind::Paper));
    assert_eq!(by_cli("--speed").unwrap().mavlink, Some("WP_SPEED"));
    assert_eq!(by_mavlink("TL_DEADBAND").unwrap().range_text(), "0 … 45");
}
