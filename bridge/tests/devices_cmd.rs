//! `tramline devices --pty` as a user runs it: the three paths on standard output, NMEA on the
//! GPS port, RoboteQ answers on the motor port, and a clean stop on SIGINT.
#![allow(clippy::unwrap_used, clippy::expect_used)]

use std::io::{BufRead, BufReader, Read, Write};
use std::process::{Command, Stdio};
use std::sync::mpsc;
use std::time::Duration;

/// Reads `file` on a thread and returns the text seen until `want` shows, or after 10 s.
fn read_until(mut file: std::fs::File, want: &'static str) -> String {
    let (tx, rx) = mpsc::channel();
    std::thread::spawn(move || {
        let mut seen = String::new();
        let mut buf = [0u8; 256];
        while let Ok(n) = file.read(&mut buf) {
            if n == 0 {
                break;
            }
            seen.push_str(&String::from_utf8_lossy(&buf[..n]));
            if seen.contains(want) {
                break;
            }
        }
        let _ = tx.send(seen);
    });
    rx.recv_timeout(Duration::from_secs(10))
        .unwrap_or_else(|_| panic!("nothing with {want:?} within 10 s"))
}

#[test]
fn devices_pty_serves_the_simulators_on_real_ports() {
    let mut child = Command::new(env!("CARGO_BIN_EXE_tramline"))
        .args(["devices", "--pty", "--seed", "3"])
        .stdout(Stdio::piped())
        .stderr(Stdio::null())
        .spawn()
        .unwrap();
    let mut lines = BufReader::new(child.stdout.take().unwrap()).lines();
    let mut path = |name: &str| {
        let line = lines.next().unwrap().unwrap();
        let (n, p) = line.split_once(' ').unwrap();
        assert_eq!(n, name, "{line}");
        assert!(p.starts_with("/dev/pts/"), "{line}");
        p.to_string()
    };
    let (gps, _compass, roboteq) = (path("gps"), path("compass"), path("roboteq"));

    // The GPS port streams NMEA with an RTK fix near the home point.
    let text = read_until(std::fs::File::open(&gps).unwrap(), "GGA");
    let gga = text
        .lines()
        .find(|l| l.contains("GGA,"))
        .map(str::to_string)
        .unwrap_or_else(|| read_until(std::fs::File::open(&gps).unwrap(), "\r\n"));
    let f: Vec<&str> = gga.split(',').collect();
    let deg = |v: &str, d: usize| -> f64 {
        v[..d].parse::<f64>().unwrap() + v[d..].parse::<f64>().unwrap() / 60.0
    };
    let (lat, lon) = (deg(f[2], 2), deg(f[4], 3));
    // At rest at the home point: within a few centimetres (1e-6° ≈ 11 cm of latitude).
    assert!(
        (lat - 36.94).abs() < 1e-6 && (lon - 30.84).abs() < 1e-6,
        "{gga}"
    );
    assert_eq!((f[3], f[5], f[6]), ("N", "E", "4"), "RTK fixed: {gga}");

    // The RoboteQ port answers a battery query like the controller.
    let mut port = std::fs::OpenOptions::new()
        .read(true)
        .write(true)
        .open(&roboteq)
        .unwrap();
    let reader = port.try_clone().unwrap();
    port.write_all(b"?V\r").unwrap();
    let reply = read_until(reader, "V=");
    assert!(reply.contains("V=135:"), "{reply:?}");

    // Ctrl-C stops it cleanly.
    let sent = Command::new("kill")
        .args(["-INT", &child.id().to_string()])
        .status()
        .unwrap();
    assert!(sent.success());
    let status = child.wait().unwrap();
    assert!(status.success(), "{status:?}");
}

#[test]
fn devices_without_a_mode_is_refused() {
    let out = Command::new(env!("CARGO_BIN_EXE_tramline"))
        .args(["devices"])
        .output()
        .unwrap();
    assert_eq!(out.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&out.stderr).contains("--pty"));
}
