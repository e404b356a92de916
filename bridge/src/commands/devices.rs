//! `tramline devices --pty`: the GPS, HMR3000 and RoboteQ simulators on pseudo-terminals, fed
//! by the simulated robot in real time, so the real-port code path (and any other program) can
//! be tried without hardware.

use std::io::{BufRead as _, Write as _};
use std::path::Path;

use anyhow::{Context, Result};
use tokio::sync::mpsc;
use tramline_core::geo::{EnuFrame, LatLon};
use tramline_core::kinematics::{Pose, WheelSpeeds};
use tramline_core::sim::{Plant, SimConfig};

use crate::cli::DevicesArgs;
use crate::devices::simulators::bench::{BenchDevice, PtyBench, SimOptions};
use crate::devices::simulators::compass::CompassSample;
use crate::devices::simulators::gps::GpsEpoch;
use crate::error::InputError;
use crate::input::parse_numbers;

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
    let frame = EnuFrame::new(home)?;
    let pose = Pose {
        position: frame.to_local(home),
        heading_deg: a.heading,
    };
    let plant = Plant::new(&SimConfig::default(), frame, pose, a.seed)?;
    let rt = tokio::runtime::Builder::new_current_thread()
        .enable_all()
        .build()
        .context("starting the runtime")?;
    rt.block_on(serve(plant, a.link_dir.as_deref()))
}

/// The `--help` text of `tramline devices`.
pub const ABOUT: &str = "\
The GPS, HMR3000 and RoboteQ simulators on pseudo-terminals, fed by the simulated robot in real
time (10 Hz): prints `gps /dev/pts/N`, `compass /dev/pts/N`, `roboteq /dev/pts/N`, then serves
until Ctrl-C or SIGTERM.

With --link-dir DIR, DIR/gps, DIR/compass and DIR/roboteq are symbolic links to the current
ptys (like udev's /dev/serial/by-id links): name them in robot.toml, and they survive an unplug.

Commands on standard input, one per line, each answered with one line on standard output:
  unplug DEVICE   close DEVICE's pty (the port the other program has open fails or hangs up,
                  as a pulled USB adapter does) and remove its link -> `unplugged DEVICE`
  replug DEVICE   a new pty for DEVICE, its simulator started afresh, its link pointed at
                  it -> `replugged DEVICE /dev/pts/M`
  where           the simulated robot's true position and heading
                  -> `robot LAT LON HEADING_DEG` (8 and 2 decimals)
DEVICE is gps, compass or roboteq. A refused command is answered `error: ...`.";

/// One line of standard input, parsed.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Request {
    Unplug(BenchDevice),
    Replug(BenchDevice),
    Where,
}

fn parse_request(line: &str) -> Result<Request, String> {
    let words: Vec<&str> = line.split_whitespace().collect();
    let device = |w: Option<&&str>| -> Result<BenchDevice, String> {
        let Some(w) = w else {
            return Err("name a device: gps, compass or roboteq".into());
        };
        BenchDevice::from_name(w)
            .ok_or_else(|| format!("no device {w:?}: say gps, compass or roboteq"))
    };
    match words.as_slice() {
        ["unplug", rest @ ..] if rest.len() <= 1 => device(rest.first()).map(Request::Unplug),
        ["replug", rest @ ..] if rest.len() <= 1 => device(rest.first()).map(Request::Replug),
        ["where"] => Ok(Request::Where),
        _ => Err(format!(
            "unknown command {:?}: say unplug DEVICE, replug DEVICE or where",
            line.trim()
        )),
    }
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

async fn answer(line: &str, bench: &mut PtyBench, plant: &Plant) -> String {
    if line.trim().is_empty() {
        return "error: empty command: say unplug DEVICE, replug DEVICE or where".into();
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
    }
}

async fn serve(mut plant: Plant, link_dir: Option<&Path>) -> Result<()> {
    let mut bench = match PtyBench::open(SimOptions::default(), link_dir) {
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
         fields. Standard input takes `unplug DEVICE`, `replug DEVICE`, `where`. Ctrl-C stops."
    );
    let max_mps = plant.config().robot.max_wheel_speed_mps();
    use tokio::signal::unix::{SignalKind, signal};
    let mut sigterm = signal(SignalKind::terminate()).context("installing the SIGTERM handler")?;
    let mut sigint = signal(SignalKind::interrupt()).context("installing the SIGINT handler")?;
    let mut requests = stdin_lines();
    let mut requests_open = true;
    let mut interval = tokio::time::interval(std::time::Duration::from_millis(100));
    interval.set_missed_tick_behavior(tokio::time::MissedTickBehavior::Delay);
    let mut step: u64 = 0;
    let result = loop {
        tokio::select! {
            _ = sigint.recv() => break Ok(()),
            _ = sigterm.recv() => break Ok(()),
            line = requests.recv(), if requests_open => match line {
                Some(line) => {
                    let reply = answer(&line, &mut bench, &plant).await;
                    if let Err(e) = say(&reply) {
                        break Err(e);
                    }
                }
                None => requests_open = false,
            },
            _ = interval.tick() => {
                let now_s = step as f64 * 0.1;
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
                let utc_s = (UTC0_S + now_s).rem_euclid(86_400.0);
                bench.send_gps(GpsEpoch::new(utc_s, plant.gps()));
                bench.send_compass(CompassSample::new(plant.compass(), plant.compass_status()));
            }
        }
    };
    bench.close().await;
    result
}

/// UTC time of day at robot time 0, for the NMEA sentences (as in SITL).
const UTC0_S: f64 = 40_000.0;
