//! `tramline sim --full-stack` against the core-only `tramline sim` on 2 lines: the same seed,
//! the samples and commands through the drivers and device simulators as bytes. The wire
//! quantises the GPS position to 1e-7 minute (under 0.2 mm), HDOP to 0.1 and sigma to 1 mm; the
//! core plant already models the compass's 0.1° and the controller's 1000 steps. So the
//! estimates differ by fractions of a millimetre, and the per-line mean |XTE| of the true
//! track must agree within 0.05 cm (seen: equal to every printed digit).
#![allow(clippy::unwrap_used, clippy::expect_used)]

use std::process::Command;

use serde_json::Value;

fn sim(dir: &std::path::Path, extra: &[&str]) -> Value {
    let out = Command::new(env!("CARGO_BIN_EXE_tramline"))
        .args(["sim", "--lines", "2", "--json", "--out"])
        .arg(dir)
        .args(extra)
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    serde_json::from_slice(&out.stdout).unwrap()
}

#[test]
fn the_full_stack_replica_gives_the_core_only_statistics() {
    let dir = tempfile::tempdir().unwrap();
    let core = sim(&dir.path().join("core"), &[]);
    let full = sim(&dir.path().join("full"), &["--full-stack"]);
    let mean = |v: &Value| v["summary"]["mean_of_means_cm"].as_f64().unwrap();
    println!(
        "mean of means: core-only {:.6} cm, full stack {:.6} cm",
        mean(&core),
        mean(&full)
    );
    assert!((mean(&core) - mean(&full)).abs() < 0.05);
    let (a, b) = (
        core["lines"].as_array().unwrap(),
        full["lines"].as_array().unwrap(),
    );
    assert_eq!(a.len(), 2);
    assert_eq!(b.len(), 2);
    for (x, y) in a.iter().zip(b) {
        let (mx, my) = (
            x["mean_xte_cm"].as_f64().unwrap(),
            y["mean_xte_cm"].as_f64().unwrap(),
        );
        println!(
            "line {}: mean |XTE| core-only {mx:.6} cm, full stack {my:.6} cm",
            x["line"]
        );
        assert!((mx - my).abs() < 0.05);
    }
    assert_eq!(full["summary"]["completed"], Value::Bool(true));
    let wire = &full["config"]["full_stack"];
    for k in ["missing_fixes", "missing_headings", "unapplied_commands"] {
        assert_eq!(wire[k], 0, "{k}: {wire}");
    }
    assert!(core["config"].get("full_stack").is_none());
}
