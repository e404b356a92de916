//! `tramline decode` on real receiver captures (tests/data/captures/, SOURCES): every GGA a
//! receiver sent decodes, nothing with a good checksum is refused for its framing, and the
//! sentences the driver does not read are counted, not lost.
#![allow(clippy::unwrap_used, clippy::expect_used)]

use std::path::{Path, PathBuf};
use std::process::Command;

fn capture(name: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../tests/data/captures")
        .join(name)
}

fn decode(name: &str, extra: &[&str]) -> String {
    let out = Command::new(env!("CARGO_BIN_EXE_tramline"))
        .arg("decode")
        .arg(capture(name))
        .args(extra)
        .output()
        .expect("the tramline binary runs");
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    String::from_utf8(out.stdout).unwrap()
}

/// The count after `label` in the summary (0 when the line is not there).
fn count(summary: &str, label: &str) -> usize {
    summary
        .lines()
        .find_map(|l| {
            let l = l.trim();
            if let Some(rest) = l.strip_prefix(&format!("decoded {label}")) {
                return rest.trim().parse().ok();
            }
            l.strip_prefix("refused")
                .and_then(|r| r.trim().split_once("  "))
                .filter(|(_, why)| why.trim() == label)
                .and_then(|(n, _)| n.trim().parse().ok())
        })
        .unwrap_or(0)
}

fn sentences(name: &str, kind: &str) -> usize {
    std::fs::read_to_string(capture(name))
        .unwrap()
        .lines()
        .filter(|l| l.starts_with('$') && l.get(3..6) == Some(kind))
        .count()
}

#[test]
fn every_fix_of_real_receivers_decodes() {
    for (name, ggas) in [
        ("bu353s4.log", 25),
        ("nmea-rtk.log", 122),
        ("hemi.log", 215),
    ] {
        let s = decode(name, &["--summary"]);
        assert_eq!(sentences(name, "GGA"), ggas, "{name}");
        assert_eq!(count(&s, "GGA"), ggas, "{name}:\n{s}");
        assert_eq!(count(&s, "RMC"), sentences(name, "RMC"), "{name}:\n{s}");
        for bad in [
            "checksum mismatch",
            "no checksum",
            "malformed checksum field",
        ] {
            assert!(!s.contains(bad), "{name}: {bad}\n{s}");
        }
        // The '#' header lines of a gpsd log are what the driver calls garbage.
        let comments = std::fs::read_to_string(capture(name))
            .unwrap()
            .lines()
            .filter(|l| l.starts_with('#'))
            .count();
        assert_eq!(
            count(&s, "N byte(s) of garbage outside a sentence"),
            comments,
            "{name}:\n{s}"
        );
    }
    let s = decode("bu353s4.log", &["--summary"]);
    assert_eq!(count(&s, "unsupported sentence GSA"), 25, "{s}");
    assert_eq!(count(&s, "unsupported sentence GSV"), 15, "{s}");
    assert!(s.starts_with("96 lines: 50 decoded, 46 refused"), "{s}");
}

#[test]
fn the_lines_show_what_each_gave() {
    let all = decode("nmea-rtk.log", &[]);
    // The Trimble reaches an RTK fix partway: both qualities are there, with 8-decimal minutes.
    let gga: Vec<&str> = all.lines().filter(|l| l.contains("Gga(")).collect();
    assert_eq!(gga.len(), 122);
    assert!(gga.iter().any(|l| l.contains("quality: RtkFixed")));
    assert!(gga.iter().any(|l| l.contains("quality: Dgps")));
    assert!(gga[0].trim_start().starts_with("10  Gga("), "{}", gga[0]);
    assert!(gga[0].contains("lat_deg: 41.5749659"), "{}", gga[0]);
    // The Hemisphere starts without a fix: those GGAs (empty fields, quality 0) decode with no
    // position, the driver's "no fix"; the last ones carry its first fixes.
    let hemi = decode("hemi.log", &[]);
    let gga: Vec<&str> = hemi.lines().filter(|l| l.contains("Gga(")).collect();
    let blind = gga.iter().filter(|l| l.contains("position: None")).count();
    assert_eq!(blind, 194, "{hemi}");
    assert!(gga[..blind].iter().all(|l| l.contains("position: None")));
    assert!(gga[blind..].iter().all(|l| l.contains("quality: Gps")));
    let out = Command::new(env!("CARGO_BIN_EXE_tramline"))
        .args(["decode", "/no/such/capture"])
        .output()
        .unwrap();
    assert!(!out.status.success());
    assert!(String::from_utf8_lossy(&out.stderr).contains("reading /no/such/capture"));
}
