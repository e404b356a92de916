//! The fault commands of `tramline devices --pty --speedup N` as the soak uses them, through
//! the binary and its ptys: a GPS dropout turns the GGA's quality to 0 for its length and back,
//! a RoboteQ rejection answers `-` to exactly that many motor commands, `faults` counts them;
//! and `tramline run --config robot.toml --speedup N` is refused unless the file says
//! `simulated = true`.
#![allow(clippy::unwrap_used, clippy::expect_used)]

use std::io::{Read, Write};
use std::process::Command;
use std::sync::mpsc;
use std::time::{Duration, Instant};

const BIN: &str = env!("CARGO_BIN_EXE_tramline");

#[path = "support/devices.rs"]
mod support;
use support::Devices;

/// GGA fix-quality fields read from `port` on a thread, one per GGA, until `done` says so
/// (or 20 s pass).
fn gga_qualities(
    mut port: std::fs::File,
    done: impl Fn(&[String]) -> bool + Send + 'static,
) -> mpsc::Receiver<Vec<String>> {
    let (tx, rx) = mpsc::channel();
    std::thread::spawn(move || {
        let deadline = Instant::now() + Duration::from_secs(20);
        let (mut text, mut buf, mut q) = (String::new(), [0u8; 512], Vec::new());
        while Instant::now() < deadline && !done(&q) {
            let Ok(n) = port.read(&mut buf) else { break };
            if n == 0 {
                break;
            }
            text.push_str(&String::from_utf8_lossy(&buf[..n]));
            while let Some(end) = text.find('\n') {
                let line: String = text.drain(..=end).collect();
                if line.contains("GGA,") {
                    q.push(line.split(',').nth(6).unwrap_or("").to_string());
                }
            }
        }
        let _ = tx.send(q);
    });
    rx
}

fn field(answer: &str, name: &str) -> u64 {
    let w: Vec<&str> = answer.split_whitespace().collect();
    let i = w.iter().position(|x| *x == name).unwrap();
    w[i + 1].parse().unwrap()
}

#[test]
fn faults_are_injected_acknowledged_and_counted() {
    let mut d = Devices::start(&["--seed", "2", "--speedup", "10"]);
    let gps = d.line().split_once(' ').unwrap().1.to_string();
    let _compass = d.line();
    let roboteq = d.line().split_once(' ').unwrap().1.to_string();

    // A GPS dropout of 2 s of robot time: at 10 Hz, 20 epochs without a fix, then RTK again.
    let rx = gga_qualities(std::fs::File::open(&gps).unwrap(), |q| {
        let dropped = q.iter().filter(|x| *x == "0").count();
        dropped > 0 && q.last().is_some_and(|x| x != "0")
    });
    let answer = d.ask("gps dropout 2");
    assert!(answer.starts_with("injected gps dropout 2 at "), "{answer}");
    let t: f64 = answer.rsplit(' ').next().unwrap().parse().unwrap();
    assert!(t >= 0.0, "{answer}");
    let q = rx.recv_timeout(Duration::from_secs(30)).unwrap();
    let zeros = q.iter().filter(|x| *x == "0").count();
    // The reader may have joined after the first epochs of the dropout; every one it saw is
    // 0 in one run, between fixes.
    assert!((1..=20).contains(&zeros), "{q:?}");
    let first = q.iter().position(|x| x == "0").unwrap();
    assert!(q[first..first + zeros].iter().all(|x| x == "0"), "{q:?}");
    assert_eq!(q.last().map(String::as_str), Some("4"), "{q:?}");
    let answer = d.ask("faults");
    assert_eq!(field(&answer, "gps_epochs_without_fix"), 20, "{answer}");

    // Two motor commands rejected, the third accepted; a query in between is answered.
    let answer = d.ask("roboteq reject 2");
    assert!(
        answer.starts_with("injected roboteq reject 2 at "),
        "{answer}"
    );
    let mut port = std::fs::OpenOptions::new()
        .read(true)
        .write(true)
        .open(&roboteq)
        .unwrap();
    let (tx, rx) = mpsc::channel();
    let mut reader = port.try_clone().unwrap();
    std::thread::spawn(move || {
        let (mut seen, mut buf) = (String::new(), [0u8; 256]);
        while seen.matches('\r').count() < 8 {
            let Ok(n) = reader.read(&mut buf) else { break };
            if n == 0 {
                break;
            }
            seen.push_str(&String::from_utf8_lossy(&buf[..n]));
        }
        let _ = tx.send(seen);
    });
    port.write_all(b"!M 100 100\r?V\r!M 100 100\r!M 100 100\r")
        .unwrap();
    let seen = rx.recv_timeout(Duration::from_secs(10)).unwrap();
    // Echo on: each command, then its answer.
    assert_eq!(
        seen, "!M 100 100\r-\r?V\rV=135:245:4980\r!M 100 100\r-\r!M 100 100\r+\r",
        "{seen:?}"
    );
    let answer = d.ask("faults");
    assert_eq!(field(&answer, "roboteq_rejected"), 2, "{answer}");
    assert_eq!(field(&answer, "roboteq_pending"), 0, "{answer}");

    let answer = d.ask("compass spike 40 5");
    assert!(
        answer.starts_with("injected compass spike 40 5 at "),
        "{answer}"
    );
    assert!(d.ask("roboteq reject 0").contains("COUNT \"0\""));
}

#[test]
fn run_with_a_speedup_needs_simulated_devices() {
    let dir = tempfile::tempdir().unwrap();
    let cfg = dir.path().join("robot.toml");
    let text = "[robot]\nname = \"x\"\ntrack_width_m = 1.4\nmax_speed_mps = 1.5\n\n\
                [gps]\nport = \"/dev/null\"\n\n[compass]\nport = \"/dev/null\"\n\n\
                [motors]\nport = \"/dev/null\"\n";
    std::fs::write(&cfg, text).unwrap();
    let out = Command::new(BIN)
        .args(["run", "--speedup", "10", "--config"])
        .arg(&cfg)
        .arg("--state-dir")
        .arg(dir.path().join("state"))
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(2), "{err}");
    assert!(
        err.contains("--speedup 10 with --config") && err.contains(&cfg.display().to_string()),
        "{err}"
    );
    assert!(err.contains("simulated = true"), "{err}");
}

#[test]
fn a_fault_schedule_runs_by_robot_time() {
    let dir = tempfile::tempdir().unwrap();
    let file = dir.path().join("faults.txt");
    std::fs::write(
        &file,
        "# robot seconds, command\n1.0 gps dropout 0.5\n\n0.5 roboteq reject 1  # first\n",
    )
    .unwrap();
    let d = Devices::start(&[
        "--seed",
        "2",
        "--speedup",
        "10",
        "--faults",
        file.to_str().unwrap(),
    ]);
    for _ in 0..3 {
        d.line();
    }
    // In robot-time order, each at the step it was due (10 Hz: at 0.50 and 1.00 s).
    assert_eq!(d.line(), "injected roboteq reject 1 at 0.50");
    assert_eq!(d.line(), "injected gps dropout 0.5 at 1.00");
}

#[test]
fn a_bad_fault_schedule_is_named_with_its_line() {
    let dir = tempfile::tempdir().unwrap();
    let file = dir.path().join("faults.txt");
    std::fs::write(&file, "1 gps dropout 2\n2 compass spike 30\n").unwrap();
    let out = Command::new(BIN)
        .args(["devices", "--pty", "--faults"])
        .arg(&file)
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(2), "{err}");
    assert!(
        err.contains(&format!(
            "{}: line 2: say compass spike DEG COUNT",
            file.display()
        )),
        "{err}"
    );
    std::fs::write(&file, "soon gps dropout 2\n").unwrap();
    let out = Command::new(BIN)
        .args(["devices", "--pty", "--faults"])
        .arg(&file)
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(2), "{err}");
    assert!(err.contains("line 1: time \"soon\""), "{err}");
}
