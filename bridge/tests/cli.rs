//! The `tramline` binary as a user runs it: `sim`, `calibrate`, `xte`, and their errors.
#![allow(clippy::unwrap_used, clippy::expect_used)]

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

use serde_json::Value;

fn tramline(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_tramline"))
        .args(args)
        .output()
        .expect("the tramline binary runs")
}

fn table1() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../core/data/paper_table1_calibration.csv")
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

fn sim(dir: &Path, extra: &[&str]) -> Value {
    let mut args = vec!["sim", "--json", "--out", dir.to_str().unwrap()];
    args.extend_from_slice(extra);
    json_of(&tramline(&args))
}

fn f(v: &Value, key: &str) -> f64 {
    v[key].as_f64().unwrap_or_else(|| panic!("{key} in {v}"))
}

#[test]
fn the_paper_trial_completes_and_writes_every_file() {
    let dir = tempfile::tempdir().unwrap();
    let r = sim(dir.path(), &["--seed", "3"]);
    let lines = r["lines"].as_array().unwrap();
    assert_eq!(lines.len(), 18);
    let s = &r["summary"];
    assert_eq!(s["completed"], Value::Bool(true));
    assert!(f(s, "final_distance_to_target_m") <= 0.20, "{s}");
    assert_eq!(f(&s["paper"], "mean_of_means_cm"), 4.14);
    // The GPS's view differs from the truth by the RTK noise (1–2 cm), not by more.
    let (truth, seen) = (f(s, "mean_of_means_cm"), f(s, "gps_mean_of_means_cm"));
    assert!(
        (truth - seen).abs() < 3.0,
        "truth {truth} cm, GPS {seen} cm"
    );
    for (i, l) in lines.iter().enumerate() {
        assert_eq!(l["line"].as_u64(), Some(i as u64 + 1));
        for k in [
            "n",
            "max_xte_cm",
            "min_xte_cm",
            "mean_xte_cm",
            "sd_cm",
            "se_cm",
            "r2",
            "rms_cm",
            "p95_cm",
            "duration_s",
        ] {
            assert!(l[k].is_number(), "line {} lacks {k}: {l}", i + 1);
        }
        // About 28 s per 30 m line at 1.08 m/s, plus the turn.
        assert!((25.0..60.0).contains(&f(l, "duration_s")), "{l}");
        assert!(
            f(l, "min_xte_cm") <= f(l, "mean_xte_cm") && f(l, "mean_xte_cm") <= f(l, "max_xte_cm")
        );
    }
    for k in [
        "mean_of_means_cm",
        "mean_r2",
        "max_xte_cm",
        "total_points",
        "duration_s",
    ] {
        assert!(s[k].is_number(), "summary lacks {k}");
    }
    // The files on disk.
    let on_disk: Value =
        serde_json::from_slice(&std::fs::read(dir.path().join("report.json")).unwrap()).unwrap();
    assert_eq!(on_disk, r);
    let csv = std::fs::read_to_string(dir.path().join("tracks.csv")).unwrap();
    let mut rows = csv.lines();
    assert!(rows.next().unwrap().starts_with("time_s,leg,line,state"));
    let ticks = rows.count();
    assert!(ticks as f64 >= f(s, "duration_s") * 10.0, "{ticks} rows");
    let gj: Value =
        serde_json::from_slice(&std::fs::read(dir.path().join("tracks.geojson")).unwrap()).unwrap();
    let feats = gj["features"].as_array().unwrap();
    let kind = |k: &str| {
        feats
            .iter()
            .filter(|x| x["properties"]["kind"] == k)
            .count()
    };
    assert_eq!((kind("reference"), kind("track")), (18, 18));
    let png = std::fs::read(dir.path().join("tracks.png")).unwrap();
    assert_eq!(&png[..8], b"\x89PNG\r\n\x1a\n");
    assert!(png.len() > 20_000, "{} bytes", png.len());
    // No temporary files left behind.
    let names: Vec<String> = std::fs::read_dir(dir.path())
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .collect();
    assert!(names.iter().all(|n| !n.starts_with('.')), "{names:?}");
}

#[test]
fn the_same_seed_gives_the_same_report_byte_for_byte() {
    let (a, b, c) = (
        tempfile::tempdir().unwrap(),
        tempfile::tempdir().unwrap(),
        tempfile::tempdir().unwrap(),
    );
    let args = ["--lines", "4", "--seed", "11"];
    sim(a.path(), &args);
    sim(b.path(), &args);
    sim(c.path(), &["--lines", "4", "--seed", "12"]);
    let read = |d: &Path| std::fs::read(d.join("report.json")).unwrap();
    assert_eq!(read(a.path()), read(b.path()));
    assert_ne!(read(a.path()), read(c.path()));
    let csv = |d: &Path| std::fs::read(d.join("tracks.csv")).unwrap();
    assert_eq!(csv(a.path()), csv(b.path()));
}

#[test]
fn east_west_lines_show_the_bias_of_the_single_offset() {
    // The paper's 9.21° offset is right facing north; on east–west lines the compass error is
    // about 5° (Table 1: 4.1° at 90°, 4.08° at 270° against 9.2° at 0°), which the 5-coefficient
    // model removes.
    let dir = tempfile::tempdir().unwrap();
    let common = [
        "--bearing",
        "90",
        "--lines",
        "6",
        "--terrain",
        "smooth",
        "--seed",
        "5",
    ];
    let mut a = common.to_vec();
    a.extend(["--calibration", "paper-offset"]);
    let offset = sim(dir.path(), &a);
    let mut b = common.to_vec();
    b.extend(["--calibration", "five-coefficient"]);
    let five = sim(dir.path(), &b);
    let m_off = f(&offset["summary"], "mean_of_means_cm");
    let m_five = f(&five["summary"], "mean_of_means_cm");
    assert!(
        m_off > 2.0 * m_five,
        "offset {m_off} cm vs five-coefficient {m_five} cm"
    );
    assert!(
        m_off > 10.0,
        "a 5° aim error bends a 30 m line by decimetres: {m_off} cm"
    );
}

#[test]
fn calibrate_reproduces_table_1() {
    let out = tramline(&[
        "calibrate",
        table1().to_str().unwrap(),
        "--direction",
        "0",
        "--json",
    ]);
    let r = json_of(&out);
    // The paper's Table 1 misprints two headings at 135°; the recorded differences are used.
    let warn = String::from_utf8_lossy(&out.stderr);
    assert_eq!(warn.matches("using difference_deg").count(), 2, "{warn}");
    assert!(warn.contains("difference_deg says 5.67°"), "{warn}");
    assert_eq!(r["samples"].as_u64(), Some(16));
    assert!((f(&r, "mean_difference_deg") - 6.63).abs() < 0.005, "{r}");
    assert!((f(&r, "correction_deg") + 6.63).abs() < 0.005, "{r}");
    let rms = &r["residual_rms_deg"];
    assert!(f(rms, "five_coefficient") < 0.06, "{r}");
    assert!((f(rms, "offset") - 1.95).abs() < 1.5, "{r}");
    for k in ["a_deg", "b_deg", "c_deg", "d_deg", "e_deg"] {
        assert!(r["five_coefficient"][k].is_number(), "{k}");
    }
    // Facing north the model's correction is the paper's 9.21°.
    assert!(
        (f(&r["direction"], "five_coefficient_deg") + 9.21).abs() < 0.1,
        "{r}"
    );
    // Text output for people.
    let out = tramline(&["calibrate", table1().to_str().unwrap()]);
    assert!(out.status.success());
    let text = String::from_utf8_lossy(&out.stdout);
    assert!(text.contains("+6.63") && text.contains("-6.63"), "{text}");
}

#[test]
fn calibrate_from_surveyed_points() {
    // Robot at the field, calibration points 5 m away on 8 headings, compass reading 2° high.
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("survey.csv");
    let mut text =
        String::from("robot_lat_deg,robot_lon_deg,point_lat_deg,point_lon_deg,heading_deg\n");
    for k in 0..8 {
        let az = f64::from(k) * 45.0;
        let (dn, de) = (5.0 * az.to_radians().cos(), 5.0 * az.to_radians().sin());
        let lat = 36.94 + dn / 110_977.0;
        let lon = 30.84 + de / 89_082.0;
        text.push_str(&format!("36.94,30.84,{lat:.9},{lon:.9},{:.2}\n", az + 2.0));
    }
    std::fs::write(&path, text).unwrap();
    let r = json_of(&tramline(&["calibrate", path.to_str().unwrap(), "--json"]));
    assert_eq!(r["samples"].as_u64(), Some(8));
    assert!((f(&r, "mean_difference_deg") - 2.0).abs() < 0.02, "{r}");
}

#[test]
fn xte_of_a_recorded_track() {
    // A track 10 cm east of a south–north line, then 20 cm east: |XTE| 10 and 20 cm.
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("track.csv");
    let mut text = String::from("time_s,lat_deg,lon_deg\n");
    for i in 0..20 {
        let off = if i < 10 { 0.10 } else { 0.20 };
        let lat = 36.94 + f64::from(i) * 1.5 / 110_977.0;
        text.push_str(&format!(
            "{:.1},{lat:.10},{:.10}\n",
            f64::from(i) * 0.1,
            30.84 + off / 89_082.0
        ));
    }
    std::fs::write(&path, text).unwrap();
    let r = json_of(&tramline(&[
        "xte",
        "--line",
        "36.94,30.84,36.9403,30.84",
        path.to_str().unwrap(),
        "--json",
    ]));
    assert_eq!(r["n"].as_u64(), Some(20));
    assert!((f(&r, "max_xte_cm") - 20.0).abs() < 0.3, "{r}");
    assert!((f(&r, "min_xte_cm") - 10.0).abs() < 0.3, "{r}");
    assert!((f(&r, "mean_xte_cm") - 15.0).abs() < 0.3, "{r}");
    assert!((f(&r, "duration_s") - 1.9).abs() < 1e-9, "{r}");
}

fn fails_with_2(args: &[&str], needle: &str) {
    let out = tramline(args);
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(2), "{args:?}: {err}");
    assert!(
        err.contains(needle),
        "{args:?}: expected '{needle}' in: {err}"
    );
    assert_eq!(err.trim().lines().count(), 1, "one line: {err}");
    assert!(!err.contains("panicked"), "{err}");
}

#[test]
fn bad_input_is_named_and_exits_2() {
    let dir = tempfile::tempdir().unwrap();
    let bad = dir.path().join("bad.csv");
    std::fs::write(&bad, "heading_deg,azimuth_deg\n9.2,0.01\n52.7,x\n").unwrap();
    fails_with_2(
        &["calibrate", bad.to_str().unwrap()],
        "bad.csv:3: column 'azimuth_deg': 'x' is not a number",
    );
    let few = dir.path().join("few.csv");
    std::fs::write(
        &few,
        "heading_deg,azimuth_deg\n9.2,0.01\n52.7,45\n94.1,90\n",
    )
    .unwrap();
    fails_with_2(&["calibrate", few.to_str().unwrap()], "few.csv");
    let cols = dir.path().join("cols.csv");
    std::fs::write(&cols, "a,b\n1,2\n").unwrap();
    fails_with_2(&["calibrate", cols.to_str().unwrap()], "needs the columns");
    fails_with_2(
        &["calibrate", "/nonexistent/cal.csv"],
        "/nonexistent/cal.csv: cannot read",
    );
    fails_with_2(&["xte", "--line", "1,2,3", "t.csv"], "--line takes 4");
    fails_with_2(
        &[
            "xte",
            "--line",
            "36.94,30.84,36.94,30.84",
            table1().to_str().unwrap(),
        ],
        "missing column 'lat_deg'",
    );
    let out_dir = dir.path().join("o");
    let o = out_dir.to_str().unwrap();
    fails_with_2(
        &["sim", "--out", o, "--home", "95,30"],
        "latitude_deg must be within [-90, 90], got 95",
    );
    fails_with_2(&["sim", "--out", o, "--spacing", "nan"], "spacing_m");
    fails_with_2(&["sim", "--out", o, "--lines", "0"], "lines");
    fails_with_2(&["sim", "--out", o, "--speed=-1"], "--speed");
    fails_with_2(
        &["sim", "--out", o, "--guidance", "bogus"],
        "unknown guidance law 'bogus'",
    );
    fails_with_2(
        &["bench", "guidance", "--out", o, "--home", "95,30"],
        "--home",
    );
    fails_with_2(&["bench", "guidance", "--out", o, "--lines", "0"], "lines");
    fails_with_2(
        &["bench", "guidance", "--out", o, "--speed", "9"],
        "--speed",
    );
    fails_with_2(
        &["bench", "guidance", "--out", o, "--speed", "nan"],
        "--speed",
    );
    assert_eq!(
        tramline(&["bench", "guidance", "--out", o, "--seeds", "0"])
            .status
            .code(),
        Some(2)
    );
    assert!(!out_dir.exists(), "nothing written for refused input");
    // clap's own usage errors also exit 2.
    assert_eq!(tramline(&["sim", "--lines", "many"]).status.code(), Some(2));
    assert_eq!(tramline(&["frobnicate"]).status.code(), Some(2));
}

#[test]
fn bench_tune_tunes_every_line_law_with_one_budget_and_reports_both() {
    let dir = tempfile::tempdir().unwrap();
    let o = dir.path().to_str().unwrap();
    let out = tramline(&[
        "bench",
        "guidance",
        "--out",
        o,
        "--seeds",
        "1",
        "--lines",
        "2",
        "--length",
        "10",
        "--tune",
        "--tune-budget",
        "3",
        "--tune-seeds",
        "1",
        "--json",
    ]);
    let j = json_of(&out);
    let laws = j["tuned"]["laws"].as_object().unwrap();
    // Every law but the paper's, each with the same budget, never worse than its defaults.
    assert_eq!(laws.len(), 8, "{laws:?}");
    assert!(!laws.contains_key("paper"));
    for (name, t) in laws {
        assert_eq!(t["evaluations"], 3, "{name}");
        let (d, f) = (
            t["objective_defaults_cm"].as_f64().unwrap(),
            t["objective_cm"].as_f64().unwrap(),
        );
        assert!(f <= d, "{name}: {f} > {d}");
        assert_eq!(
            t["gains"].as_array().unwrap().len(),
            t["defaults"].as_array().unwrap().len()
        );
    }
    assert_eq!(j["tuned"]["seeds"], serde_json::json!([1001]));
    // The tuned laws' figures on the bench's seeds, beside the defaults'.
    for layout in ["south-north", "east-west", "diagonal"] {
        assert_eq!(j["tuned"]["layouts"][layout].as_object().unwrap().len(), 8);
        assert_eq!(j["layouts"][layout].as_object().unwrap().len(), 9);
        assert!(
            j["tuned"]["layouts"][layout]["ardupilot-l1"]["mean_xte_cm"]
                .as_f64()
                .unwrap()
                > 0.0
        );
    }
}

#[test]
fn help_lists_the_commands() {
    let out = tramline(&["--help"]);
    assert!(out.status.success());
    let text = String::from_utf8_lossy(&out.stdout);
    for c in ["sim", "calibrate", "xte"] {
        assert!(text.contains(c), "{text}");
    }
    let out = tramline(&["sim", "--help"]);
    let text = String::from_utf8_lossy(&out.stdout);
    for flag in [
        "--lines",
        "--length",
        "--spacing",
        "--speed",
        "--bearing",
        "--home",
        "--terrain",
        "--seed",
        "--guidance",
        "--calibration",
        "--out",
        "--json",
    ] {
        assert!(text.contains(flag), "{flag} in {text}");
    }
}

/// `--speed` drives every law at that speed: the field takes less time than at the laws' own
/// 1.08 m/s, and bench.json says the speed.
#[test]
fn bench_guidance_at_a_speed_drives_every_law_at_it() {
    let dir = tempfile::tempdir().unwrap();
    let run = |extra: &[&str]| {
        let mut args = vec![
            "bench",
            "guidance",
            "--seeds",
            "1",
            "--lines",
            "2",
            "--json",
            "--out",
            dir.path().to_str().unwrap(),
        ];
        args.extend_from_slice(extra);
        json_of(&tramline(&args))
    };
    let own = run(&[]);
    let fast = run(&["--speed", "2"]);
    assert!(own["config"].get("speed_mps").is_none());
    assert_eq!(fast["config"]["speed_mps"], 2.0);
    for law in ["paper", "tramline", "agopengps-stanley", "ardupilot-l1"] {
        let t = |j: &Value| f(&j["layouts"]["south-north"][law], "duration_s");
        assert!(
            t(&fast) < 0.9 * t(&own),
            "{law}: {} against {}",
            t(&fast),
            t(&own)
        );
        assert_eq!(fast["layouts"]["south-north"][law]["completed"], 1, "{law}");
    }
}

#[test]
fn bench_guidance_writes_every_layout_and_law() {
    let dir = tempfile::tempdir().unwrap();
    let out = tramline(&[
        "bench",
        "guidance",
        "--seeds",
        "1",
        "--lines",
        "2",
        "--out",
        dir.path().to_str().unwrap(),
    ]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let table = String::from_utf8_lossy(&out.stdout);
    assert!(
        table.contains("tramline") && table.contains("÷ paper"),
        "{table}"
    );
    let bench: Value =
        serde_json::from_slice(&std::fs::read(dir.path().join("bench.json")).unwrap()).unwrap();
    for layout in ["south-north", "east-west", "diagonal"] {
        let laws = &bench["layouts"][layout];
        for law in [
            "paper",
            "pure-pursuit",
            "stanley",
            "tramline",
            "agopengps-stanley",
            "agopengps-pure-pursuit",
            "pythonrobotics-stanley",
            "pythonrobotics-pure-pursuit",
            "ardupilot-l1",
        ] {
            let l = &laws[law];
            for k in [
                "mean_xte_cm",
                "p95_xte_cm",
                "max_xte_cm",
                "max_xte_smooth_cm",
                "est_lateral_mean_cm",
                "mean_of_means_cm",
                "duration_s",
                "ratio_to_paper",
            ] {
                assert!(f(l, k).is_finite(), "{layout} {law} {k}");
            }
            assert!(f(l, "mean_xte_cm") <= f(l, "p95_xte_cm"));
            assert!(f(l, "p95_xte_cm") <= f(l, "max_xte_cm"));
            // The estimate is off the truth by some millimetres at least (RTK noise).
            assert!(f(l, "est_lateral_mean_cm") > 0.1, "{layout} {law}");
            assert_eq!(l["completed"], l["trials"], "{layout} {law}");
            // Every line law's gains by name; the paper's law has none to tune.
            let gains = l["gains"].as_object().unwrap();
            assert_eq!(
                gains.is_empty(),
                law == "paper",
                "{layout} {law}: {gains:?}"
            );
            assert!(gains.values().all(|g| g.as_f64().unwrap().is_finite()));
        }
        assert_eq!(f(&laws["paper"], "ratio_to_paper"), 1.0);
        // The line follower's whole point: far less XTE than the paper's law.
        assert!(
            f(&laws["tramline"], "ratio_to_paper") < 0.25,
            "{layout}: {laws}"
        );
    }
}

#[test]
fn sim_drives_every_guidance_law_to_the_end() {
    for law in ["pure-pursuit", "stanley", "tramline"] {
        let dir = tempfile::tempdir().unwrap();
        let r = sim(dir.path(), &["--guidance", law, "--lines", "3"]);
        let s = &r["summary"];
        assert_eq!(s["completed"], Value::Bool(true), "{law}: {s}");
        // They end on the finish line, not within the paper's 20 cm.
        assert!(f(s, "final_distance_to_target_m") < 0.10, "{law}: {s}");
        assert!(f(s, "mean_of_means_cm") < 5.0, "{law}: {s}");
    }
}
