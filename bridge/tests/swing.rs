//! `tramline calibrate --swing` as a user runs it: the simulated compass swing, its JSON
//! contract (the keys of `tramline calibrate FILE` plus the swing's own) and its errors.
#![allow(clippy::unwrap_used, clippy::expect_used)]

use std::process::{Command, Output};

use serde_json::Value;

fn tramline(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_tramline"))
        .args(args)
        .output()
        .expect("the tramline binary runs")
}

fn json_of(out: &Output) -> Value {
    assert!(
        out.status.success(),
        "status {:?}\nstderr: {}",
        out.status,
        String::from_utf8_lossy(&out.stderr)
    );
    serde_json::from_slice(&out.stdout).expect("JSON on stdout")
}

fn f(v: &Value, key: &str) -> f64 {
    v[key].as_f64().unwrap_or_else(|| panic!("{key} in {v}"))
}

/// Seed 2 measured: every coefficient within 0.12° of the simulator's, the model within 0.213°
/// over the circle, 48 stretches, 6 per sector, 0.77° RMS per stretch.
#[test]
fn the_simulated_swing_finds_the_true_deviation() {
    let r = json_of(&tramline(&[
        "calibrate",
        "--swing",
        "--seed",
        "2",
        "--json",
    ]));
    assert_eq!(r["headings"], 8);
    assert_eq!(r["completed"], true);
    assert_eq!(r["seed"], 2);
    assert!(f(&r, "samples") >= 40.0, "{r}");
    let counts = r["sector_counts"].as_array().unwrap();
    assert_eq!(counts.len(), 8);
    assert!(counts.iter().all(|c| c.as_u64().unwrap() >= 4), "{r}");
    let fit = &r["five_coefficient"];
    let truth = &r["true_five_coefficient"];
    for key in ["a_deg", "b_deg", "c_deg", "d_deg", "e_deg"] {
        let (got, want) = (f(fit, key), f(truth, key));
        assert!((got - want).abs() < 0.3, "{key}: {got} against {want}");
    }
    // The simulator's deviation is Table 1's fit.
    assert!((f(truth, "a_deg") - 6.630).abs() < 1e-3);
    assert!((f(truth, "e_deg") - 2.547).abs() < 1e-3);
    assert!(f(&r, "model_error_max_deg") < 0.5, "{r}");
    let rms = &r["residual_rms_deg"];
    assert!(f(rms, "five_coefficient") < 1.2, "{r}");
    // A single offset explains the swing worse than the five coefficients.
    assert!(f(rms, "offset") > 1.5 * f(rms, "five_coefficient"), "{r}");
    assert!((f(&r, "correction_deg") + f(&r, "mean_difference_deg")).abs() < 1e-12);
}

#[test]
fn the_text_report_sets_fitted_beside_true() {
    let out = tramline(&["calibrate", "--swing"]);
    assert!(out.status.success());
    let text = String::from_utf8(out.stdout).unwrap();
    assert!(text.contains("8 of 8 headings covered"), "{text}");
    // The fitted offset within 0.15° of the simulator's 6.630° (seed 1: 6.536°).
    let fitted: f64 = text
        .split("5-coefficient model δ(θ) = ")
        .nth(1)
        .and_then(|rest| rest.split_whitespace().next())
        .and_then(|a| a.parse().ok())
        .unwrap_or(f64::NAN);
    assert!((fitted - 6.630).abs() < 0.15, "{fitted}: {text}");
    assert!(
        text.contains(
            "simulator's true  δ(θ) = +6.630 +0.062·sinθ -0.021·cosθ +1.065·sin2θ +2.547·cos2θ"
        ),
        "{text}"
    );
}

#[test]
fn short_legs_are_refused_and_a_file_conflicts() {
    let out = tramline(&["calibrate", "--swing", "--leg-length", "0.5"]);
    assert!(!out.status.success());
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("swing.leg_length_m"), "{err}");
    let out = tramline(&["calibrate", "x.csv", "--swing"]);
    assert_eq!(out.status.code(), Some(2));
    let out = tramline(&["calibrate", "--seed", "3"]);
    assert_eq!(out.status.code(), Some(2));
}
