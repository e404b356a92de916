//! `tramline bench latency` runs real-time SITL for the time asked and writes a well-formed
//! latency.json. Its figures are not asserted against a threshold (wall-clock timing on a
//! shared machine): only their shape and consistency.
#![allow(clippy::unwrap_used, clippy::expect_used)]

use std::process::Command;

#[test]
fn bench_latency_writes_latency_json() {
    let dir = tempfile::tempdir().unwrap();
    let out = Command::new(env!("CARGO_BIN_EXE_tramline"))
        .args(["bench", "latency", "--seconds", "2", "--out"])
        .arg(dir.path())
        .output()
        .unwrap();
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert!(
        out.status.success(),
        "{stdout}{}",
        String::from_utf8_lossy(&out.stderr)
    );
    assert!(stdout.contains("GPS GGA"), "{stdout}");
    assert!(stdout.contains("HMR3000 $PTNTHPR"), "{stdout}");
    let text = std::fs::read_to_string(dir.path().join("latency.json")).unwrap();
    let j: serde_json::Value = serde_json::from_str(&text).unwrap();
    assert_eq!(j["config"]["ticks"], 20, "{text}");
    assert_eq!(j["config"]["control_hz"], 10.0, "{text}");
    // One motor command per tick (and the stop at shutdown).
    let commands = j["config"]["commands"].as_u64().unwrap();
    assert!((20..=22).contains(&commands), "{text}");
    for key in ["gga", "ptnthpr"] {
        let s = &j["sources"][key];
        let n = s["n"].as_u64().unwrap();
        // Every tick's sentence is followed by that tick's command.
        assert!((18..=20).contains(&n), "{key}: {text}");
        let (p50, p99, max) = (
            s["p50_us"].as_f64().unwrap(),
            s["p99_us"].as_f64().unwrap(),
            s["max_us"].as_f64().unwrap(),
        );
        assert!(0.0 < p50 && p50 <= p99 && p99 <= max, "{key}: {text}");
    }
}

#[test]
fn bench_latency_refuses_a_bad_duration() {
    let out = Command::new(env!("CARGO_BIN_EXE_tramline"))
        .args(["bench", "latency", "--seconds", "0"])
        .output()
        .unwrap();
    assert_eq!(out.status.code(), Some(2));
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("--seconds"), "{err}");
}
