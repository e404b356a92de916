//! `tramline devices --pty`: the GPS, HMR3000 and RoboteQ simulators on pseudo-terminals, fed
//! by the simulated robot in real time (or `--speedup N` times faster), so the real-port code
//! path (and any other program) can be tried without hardware; faults injected on standard
//! input (GPS dropouts, compass spikes, RoboteQ rejections, unplugs) for soak tests.

use std::io::{BufRead as _, Write as _};
use std::path::Path;

use anyhow::{Context, Result};
use thiserror::Error;
use tokio::sync::mpsc;
use tramline_core::geo::{EnuFrame, LatLon};
use tramline_core::kinematics::{Pose, WheelSpeeds};
use tramline_core::sim::{Plant, SimConfig};

use crate::cli::DevicesArgs;
use tramline_bridge::clock::{CONTROL_DT_S, Clock};
use tramline_bridge::devices::simulators::bench::{BenchDevice, PtyBench, SimOptions};
use tramline_bridge::devices::simulators::compass::CompassSample;
use tramline_bridge::devices::simulators::gps::GpsEpoch;
use tramline_bridge::error::InputError;
use tramline_bridge::input::parse_numbers;

/// `tramline devices`.
pub fn main(a: &DevicesArgs) -> Result<()> {
    if !a.pty {
        return Err(InputError::Arg(
            "tramline devices: say --pty (the simulators on pseudo-terminals; the only mode)"
                .into(),
        )
        .into());
    }
    let [lat, lon] = parse_numbers::<2>("--home", &a.home)?;
    let home = LatLon::new(lat, lon).map_err(|e| InputError::Arg(format!("--home: {e}")))?;
    if !a.heading.is_finite() {
        return Err(InputError::Arg("--heading must be a finite number".into()).into());
    }
    let clock = Clock::new(a.speedup).map_err(|e| InputError::Arg(e.to_string()))?;
    let frame = EnuFrame::new(home)?;
    let pose = Pose {
        position: frame.to_local(home),
        heading_deg: a.heading,
    };
    let schedule = match &a.faults {
        Some(path) => load_schedule(path)?,
        None => Vec::new(),
    };
    let plant = Plant::new(&SimConfig::default(), frame, pose, a.seed)?;
    let rt = tokio::runtime::Builder::new_current_thread()
        .enable_all()
        .build()
        .context("starting the runtime")?;
    rt.block_on(serve(plant, a.link_dir.as_deref(), clock, schedule))
}

/// Reads a `--faults` schedule: `AT_S COMMAND` lines (blank lines and `#` comments skipped),
/// each command checked as standard input would be; sorted by time (ties in file order).
fn load_schedule(path: &Path) -> Result<Vec<(f64, String)>> {
    let text = std::fs::read_to_string(path).map_err(|e| InputError::File {
        path: path.to_path_buf(),
        message: e.to_string(),
    })?;
    let mut out = Vec::new();
    for (i, raw) in text.lines().enumerate() {
        let line = raw.split('#').next().unwrap_or("").trim();
        if line.is_empty() {
            continue;
        }
        let bad = |message: String| InputError::File {
            path: path.to_path_buf(),
            message: format!("line {}: {message}", i + 1),
        };
        let (at, command) = line.split_once(char::is_whitespace).unwrap_or((line, ""));
        let at_s = match at.parse::<f64>() {
            Ok(t) if t.is_finite() && t >= 0.0 => t,
            _ => {
                return Err(bad(format!(
                    "time {at:?}: give robot seconds (0 or more), then a command"
                ))
                .into());
            }
        };
        parse_request(command).map_err(|e| bad(e.to_string()))?;
        out.push((at_s, command.trim().to_string()));
    }
    out.sort_by(|a, b| a.0.total_cmp(&b.0));
    Ok(out)
}

/// The longest GPS dropout taken, robot seconds (a day).
const MAX_DROPOUT_S: f64 = 86_400.0;

/// One line of standard input, parsed.
#[derive(Debug, Clone, Copy, PartialEq)]
enum Request {
    Unplug(BenchDevice),
    Replug(BenchDevice),
    Where,
    GpsDropout(f64),
    CompassSpike { deg: f64, count: u32 },
    RoboteqReject(u32),
    Faults,
}

const SAY: &str = "say unplug DEVICE, replug DEVICE, where, gps dropout SECONDS, \
                   compass spike DEG COUNT, roboteq reject COUNT or faults";

/// Why a line of standard input (or of a `--faults` schedule) was refused.
#[derive(Debug, Clone, PartialEq, Error)]
enum RequestError {
    #[error("name a device: gps, compass or roboteq")]
    NoDevice,
    #[error("no device {0:?}: say gps, compass or roboteq")]
    UnknownDevice(String),
    #[error("{what} {text:?}: give a number from {lo} to {hi}")]
    Number {
        what: &'static str,
        text: String,
        lo: f64,
        hi: f64,
    },
    #[error("COUNT {0:?}: give a whole number from 1 to 1000000")]
    Count(String),
    /// A known device's command with the wrong words; the usage to say instead.
    #[error("{0}")]
    Usage(&'static str),
    #[error("unknown command {0:?}: {SAY}")]
    Unknown(String),
}

fn parse_request(line: &str) -> Result<Request, RequestError> {
    let words: Vec<&str> = line.split_whitespace().collect();
    let device = |w: Option<&&str>| -> Result<BenchDevice, RequestError> {
        let Some(w) = w else {
            return Err(RequestError::NoDevice);
        };
        BenchDevice::from_name(w).ok_or_else(|| RequestError::UnknownDevice(w.to_string()))
    };
    let number = |what: &'static str, w: &str, lo: f64, hi: f64| -> Result<f64, RequestError> {
        match w.parse::<f64>() {
            Ok(v) if v.is_finite() && (lo..=hi).contains(&v) => Ok(v),
            _ => Err(RequestError::Number {
                what,
                text: w.to_string(),
                lo,
                hi,
            }),
        }
    };
    let count = |w: &str| -> Result<u32, RequestError> {
        match w.parse::<u32>() {
            Ok(n) if (1..=1_000_000).contains(&n) => Ok(n),
            _ => Err(RequestError::Count(w.to_string())),
        }
    };
    match words.as_slice() {
        ["unplug", rest @ ..] if rest.len() <= 1 => device(rest.first()).map(Request::Unplug),
        ["replug", rest @ ..] if rest.len() <= 1 => device(rest.first()).map(Request::Replug),
        ["where"] => Ok(Request::Where),
        ["faults"] => Ok(Request::Faults),
        ["gps", "dropout", s] => number("SECONDS", s, 0.0, MAX_DROPOUT_S).map(Request::GpsDropout),
        ["compass", "spike", d, n] => Ok(Request::CompassSpike {
            deg: number("DEG", d, -360.0, 360.0)?,
            count: count(n)?,
        }),
        ["roboteq", "reject", n] => count(n).map(Request::RoboteqReject),
        ["gps", ..] => Err(RequestError::Usage("say gps dropout SECONDS")),
        ["compass", ..] => Err(RequestError::Usage("say compass spike DEG COUNT")),
        ["roboteq", ..] => Err(RequestError::Usage("say roboteq reject COUNT")),
        _ => Err(RequestError::Unknown(line.trim().to_string())),
    }
}

/// The faults injected into the GPS and compass feeds (the RoboteQ's are in the bench), and
/// what they did.
#[derive(Debug, Default)]
struct Faults {
    /// Epochs still to send without a fix (a dropout counts whole 10 Hz epochs, so that its
    /// length does not hang on the rounding of robot time).
    gps_dropout_epochs_left: u64,
    /// Degrees added to the next readings, and how many readings are left.
    compass_spike: (f64, u32),
    /// Epochs sent without a fix because of a dropout.
    gps_epochs_without_fix: u64,
    /// Readings sent off by the spike.
    compass_readings_spiked: u64,
}

/// Reads standard input on a thread of its own (a blocking read cannot be cancelled, so it
/// must not hold up the runtime's shutdown); the channel closes at end of input.
fn stdin_lines() -> mpsc::Receiver<String> {
    let (tx, rx) = mpsc::channel(16);
    std::thread::spawn(move || {
        for line in std::io::stdin().lock().lines() {
            let Ok(line) = line else { break };
            if tx.blocking_send(line).is_err() {
                break;
            }
        }
    });
    rx
}

fn say(line: &str) -> Result<()> {
    let mut out = std::io::stdout().lock();
    writeln!(out, "{line}")?;
    out.flush()?;
    Ok(())
}

async fn answer(
    line: &str,
    bench: &mut PtyBench,
    plant: &Plant,
    faults: &mut Faults,
    now_s: f64,
) -> String {
    if line.trim().is_empty() {
        return format!("error: empty command: {SAY}");
    }
    match parse_request(line) {
        Err(e) => format!("error: {e}"),
        Ok(Request::Unplug(d)) => match bench.unplug(d).await {
            Ok(()) => {
                eprintln!("{d} unplugged");
                format!("unplugged {d}")
            }
            Err(e) => format!("error: {e}"),
        },
        Ok(Request::Replug(d)) => match bench.replug(d) {
            Ok(path) => {
                eprintln!("{d} replugged on {}", path.display());
                format!("replugged {d} {}", path.display())
            }
            Err(e) => format!("error: {e}"),
        },
        Ok(Request::Where) => {
            let truth = plant.truth();
            let p = plant.frame().to_geodetic(truth.position);
            format!(
                "robot {:.8} {:.8} {:.2}",
                p.lat_deg, p.lon_deg, truth.heading_deg
            )
        }
        Ok(Request::GpsDropout(s)) => {
            // Whole epochs: `s` is at most a day, so the count fits.
            let epochs = (s / CONTROL_DT_S).round() as u64;
            faults.gps_dropout_epochs_left = faults.gps_dropout_epochs_left.max(epochs);
            eprintln!("GPS dropout of {s} s from robot time {now_s:.2} s");
            format!("injected gps dropout {s} at {now_s:.2}")
        }
        Ok(Request::CompassSpike { deg, count }) => {
            faults.compass_spike = (deg, count);
            eprintln!("compass spike of {deg} degrees on the next {count} readings");
            format!("injected compass spike {deg} {count} at {now_s:.2}")
        }
        Ok(Request::RoboteqReject(n)) => {
            bench.motor_faults().reject(n);
            eprintln!("RoboteQ rejects the next {n} motor commands");
            format!("injected roboteq reject {n} at {now_s:.2}")
        }
        Ok(Request::Faults) => {
            let m = bench.motor_faults();
            format!(
                "faults gps_epochs_without_fix {} compass_readings_spiked {} roboteq_rejected {} \
                 roboteq_pending {} at {now_s:.2}",
                faults.gps_epochs_without_fix,
                faults.compass_readings_spiked,
                m.rejected(),
                m.pending()
            )
        }
    }
}

async fn serve(
    mut plant: Plant,
    link_dir: Option<&Path>,
    clock: Clock,
    schedule: Vec<(f64, String)>,
) -> Result<()> {
    let mut schedule: std::collections::VecDeque<(f64, String)> = schedule.into();
    let mut bench = match PtyBench::open_scaled(SimOptions::default(), link_dir, clock.speedup()) {
        Ok(b) => b,
        // A file of ours in the way: the user's input, refused with exit status 2.
        Err(e) if e.kind() == std::io::ErrorKind::AlreadyExists => {
            return Err(InputError::Arg(format!("--link-dir: {e}")).into());
        }
        Err(e) => return Err(anyhow::Error::from(e).context("opening the pseudo-terminals")),
    };
    // The paths first, flushed, one per line: scripts read them from here.
    {
        let mut out = std::io::stdout().lock();
        for d in BenchDevice::ALL {
            if let Some(p) = bench.path(d) {
                writeln!(out, "{d} {}", p.display())?;
            }
        }
        out.flush()?;
    }
    let links = match link_dir {
        Some(dir) => format!(" (links {}/gps, compass, roboteq)", dir.display()),
        None => String::new(),
    };
    eprintln!(
        "the simulated robot's GPS (NMEA, 10 Hz), HMR3000 (silent until configured) and RoboteQ \
         are on those ports{links}; name them in robot.toml's [gps], [compass] and [motors] port \
         fields. Speedup {}. Standard input takes `unplug DEVICE`, `replug DEVICE`, `where`, and \
         faults (see --help). Ctrl-C stops.",
        clock.speedup()
    );
    let max_mps = plant.config().robot.max_wheel_speed_mps();
    use tokio::signal::unix::{SignalKind, signal};
    let mut sigterm = signal(SignalKind::terminate()).context("installing the SIGTERM handler")?;
    let mut sigint = signal(SignalKind::interrupt()).context("installing the SIGINT handler")?;
    let mut requests = stdin_lines();
    let mut requests_open = true;
    // 10 Hz of robot time: every 100 ms / speedup of wall time.
    let mut interval = tokio::time::interval(clock.control_period());
    let mut faults = Faults::default();
    interval.set_missed_tick_behavior(tokio::time::MissedTickBehavior::Delay);
    let mut step: u64 = 0;
    let result = loop {
        tokio::select! {
            _ = sigint.recv() => break Ok(()),
            _ = sigterm.recv() => break Ok(()),
            line = requests.recv(), if requests_open => match line {
                Some(line) => {
                    let now_s = step as f64 * CONTROL_DT_S;
                    let reply = answer(&line, &mut bench, &plant, &mut faults, now_s).await;
                    if let Err(e) = say(&reply) {
                        break Err(e);
                    }
                }
                None => requests_open = false,
            },
            _ = interval.tick() => {
                let now_s = step as f64 * CONTROL_DT_S;
                step += 1;
                if now_s > plant.time_s() {
                    let m = bench.motor_output();
                    let applied = WheelSpeeds::new(
                        f64::from(m.ch1) / 1000.0 * max_mps,
                        f64::from(m.ch2) / 1000.0 * max_mps,
                    );
                    // The plant refuses only non-finite or backward times, excluded here.
                    let _ = plant.advance(now_s, applied);
                }
                // The schedule's commands due by now, answered as if typed.
                let mut failed = None;
                while let Some((at_s, command)) = schedule.front().cloned()
                    && at_s <= now_s
                {
                    schedule.pop_front();
                    let reply = answer(&command, &mut bench, &plant, &mut faults, now_s).await;
                    if let Err(e) = say(&reply) {
                        failed = Some(e);
                        break;
                    }
                }
                if let Some(e) = failed {
                    break Err(e);
                }
                let utc_s = (UTC0_S + now_s).rem_euclid(86_400.0);
                let mut epoch = GpsEpoch::new(utc_s, plant.gps());
                if faults.gps_dropout_epochs_left > 0 {
                    // The dropout's time runs on while the port is unplugged, as it did.
                    faults.gps_dropout_epochs_left -= 1;
                    if bench.is_plugged(BenchDevice::Gps) {
                        epoch.fix = None;
                        faults.gps_epochs_without_fix += 1;
                    }
                }
                bench.send_gps(epoch);
                let mut reading = plant.compass();
                let (deg, left) = faults.compass_spike;
                if left > 0 && bench.is_plugged(BenchDevice::Compass) {
                    reading.heading_deg = (reading.heading_deg + deg).rem_euclid(360.0);
                    faults.compass_spike.1 = left - 1;
                    faults.compass_readings_spiked += 1;
                }
                bench.send_compass(CompassSample::new(reading, plant.compass_status()));
            }
        }
    };
    bench.close().await;
    result
}

/// UTC time of day at robot time 0, for the NMEA sentences (as in SITL).
const UTC0_S: f64 = 40_000.0;

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used)]

    use super::*;

    #[test]
    fn fault_commands_parse() {
        assert_eq!(
            parse_request("gps dropout 2.5"),
            Ok(Request::GpsDropout(2.5))
        );
        assert_eq!(
            parse_request("  compass spike -40 3 "),
            Ok(Request::CompassSpike {
                deg: -40.0,
                count: 3
            })
        );
        assert_eq!(
            parse_request("roboteq reject 2"),
            Ok(Request::RoboteqReject(2))
        );
        assert_eq!(parse_request("faults"), Ok(Request::Faults));
        assert_eq!(
            parse_request("unplug compass"),
            Ok(Request::Unplug(BenchDevice::Compass))
        );
    }

    #[test]
    fn bad_fault_commands_name_the_bad_input() {
        let e = parse_request("gps dropout soon").unwrap_err().to_string();
        assert!(e.contains("SECONDS \"soon\""), "{e}");
        let e = parse_request("gps dropout -1").unwrap_err().to_string();
        assert!(e.contains("from 0 to 86400"), "{e}");
        let e = parse_request("gps dropout NaN").unwrap_err().to_string();
        assert!(e.contains("SECONDS \"NaN\""), "{e}");
        let e = parse_request("compass spike 30 0").unwrap_err().to_string();
        assert!(e.contains("COUNT \"0\""), "{e}");
        let e = parse_request("compass spike 400 1")
            .unwrap_err()
            .to_string();
        assert!(e.contains("DEG \"400\""), "{e}");
        let e = parse_request("roboteq reject").unwrap_err().to_string();
        assert_eq!(e, "say roboteq reject COUNT");
        let e = parse_request("roboteq reject -3").unwrap_err().to_string();
        assert!(e.contains("COUNT \"-3\""), "{e}");
        let e = parse_request("jump").unwrap_err().to_string();
        assert!(
            e.contains("unknown command \"jump\"") && e.contains("gps dropout"),
            "{e}"
        );
    }
}
