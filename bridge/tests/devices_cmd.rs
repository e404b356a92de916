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

#[path = "support/devices.rs"]
mod support;
use support::Devices;

/// Reads `file` on a thread until it ends (EOF or an error, as a port whose device is gone);
/// true if that happened within 10 s.
fn ends_within_10_s(mut file: std::fs::File) -> bool {
    let (tx, rx) = mpsc::channel();
    std::thread::spawn(move || {
        let mut buf = [0u8; 256];
        while let Ok(n) = file.read(&mut buf) {
            if n == 0 {
                break;
            }
        }
        let _ = tx.send(());
    });
    rx.recv_timeout(Duration::from_secs(10)).is_ok()
}

#[test]
fn devices_pty_unplugs_and_replugs_behind_stable_links() {
    let dir = tempfile::tempdir().unwrap();
    let links = dir.path().join("links");
    let mut d = Devices::start(&["--link-dir", links.to_str().unwrap()]);
    let mut paths = Vec::new();
    for name in ["gps", "compass", "roboteq"] {
        let line = d.line();
        let (n, p) = line.split_once(' ').unwrap();
        assert_eq!(n, name, "{line}");
        // The link points at the printed pty.
        assert_eq!(
            std::fs::read_link(links.join(name)).unwrap().to_str(),
            Some(p)
        );
        paths.push(p.to_string());
    }
    let gps_link = links.join("gps");

    // NMEA through the link; then unplug: the open port ends, the link is gone.
    let text = read_until(std::fs::File::open(&gps_link).unwrap(), "GGA");
    assert!(text.contains("GGA"), "{text:?}");
    let port = std::fs::File::open(&gps_link).unwrap();
    assert_eq!(d.ask("unplug gps"), "unplugged gps");
    assert!(
        ends_within_10_s(port),
        "the open GPS port did not end on unplug"
    );
    assert!(std::fs::symlink_metadata(&gps_link).is_err(), "link left");
    assert_eq!(d.ask("unplug gps"), "error: gps is already unplugged");
    // The other two stay plugged in.
    assert!(links.join("compass").exists() && links.join("roboteq").exists());

    // Replug: a new pty behind the same link, streaming NMEA again.
    let answer = d.ask("replug gps");
    let new_pty = answer
        .strip_prefix("replugged gps ")
        .unwrap_or_else(|| panic!("{answer:?}"));
    assert!(new_pty.starts_with("/dev/pts/"), "{answer}");
    assert_eq!(
        std::fs::read_link(&gps_link).unwrap().to_str(),
        Some(new_pty)
    );
    let text = read_until(std::fs::File::open(&gps_link).unwrap(), "GGA");
    assert!(text.contains("GGA"), "{text:?}");
    assert_eq!(
        d.ask("replug gps"),
        "error: gps is plugged in; unplug it first"
    );

    // The RoboteQ too: unplugged and back, it answers `?V` on its new pty.
    assert_eq!(d.ask("unplug roboteq"), "unplugged roboteq");
    let answer = d.ask("replug roboteq");
    assert!(
        answer.starts_with("replugged roboteq /dev/pts/"),
        "{answer}"
    );
    let mut port = std::fs::OpenOptions::new()
        .read(true)
        .write(true)
        .open(links.join("roboteq"))
        .unwrap();
    let reader = port.try_clone().unwrap();
    port.write_all(b"?V\r").unwrap();
    assert!(read_until(reader, "V=").contains("V=135:"));

    // The true robot: at rest at the default home, facing north.
    let answer = d.ask("where");
    let f: Vec<&str> = answer.split(' ').collect();
    assert_eq!(f[0], "robot", "{answer}");
    let (lat, lon, hdg): (f64, f64, f64) = (
        f[1].parse().unwrap(),
        f[2].parse().unwrap(),
        f[3].parse().unwrap(),
    );
    assert!(
        (lat - 36.94).abs() < 1e-6 && (lon - 30.84).abs() < 1e-6,
        "{answer}"
    );
    assert!(hdg.abs() < 0.01, "{answer}");

    // Bad commands are answered, naming what was wrong; the program keeps serving.
    assert!(d.ask("unplug radio").contains("\"radio\""));
    assert!(
        d.ask("fly home")
            .starts_with("error: unknown command \"fly home\"")
    );
    assert!(d.ask("unplug").starts_with("error: name a device"));

    // Ctrl-C: a clean exit, and the links it made are removed.
    let status = d.interrupt();
    assert!(status.success(), "{status:?}");
    for name in ["gps", "compass", "roboteq"] {
        assert!(
            std::fs::symlink_metadata(links.join(name)).is_err(),
            "{name} left"
        );
    }
}

#[test]
fn devices_refuses_to_replace_a_file_that_is_not_a_link() {
    let dir = tempfile::tempdir().unwrap();
    std::fs::write(dir.path().join("compass"), "keep me").unwrap();
    let out = Command::new(env!("CARGO_BIN_EXE_tramline"))
        .args(["devices", "--pty", "--link-dir"])
        .arg(dir.path())
        .stdin(Stdio::null())
        .output()
        .unwrap();
    assert_eq!(out.status.code(), Some(2));
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        err.contains("compass") && err.contains("not a symbolic link"),
        "{err}"
    );
    assert_eq!(
        std::fs::read_to_string(dir.path().join("compass")).unwrap(),
        "keep me"
    );
    assert!(out.stdout.is_empty());
}
