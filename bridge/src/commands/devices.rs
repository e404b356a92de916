//! `tramline devices --pty`: the GPS, HMR3000 and RoboteQ simulators on pseudo-terminals, fed
//! by the simulated robot in real time, so the real-port code path (and any other program) can
//! be tried without hardware.

use std::io::Write as _;

use anyhow::{Context, Result};
use tramline_core::geo::{EnuFrame, LatLon};
use tramline_core::kinematics::Pose;
use tramline_core::sim::{Plant, SimConfig};

use crate::cli::DevicesArgs;
use crate::error::InputError;
use crate::input::parse_numbers;
use crate::sitl::SimFeeder;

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
    rt.block_on(serve(plant))
}

async fn serve(plant: Plant) -> Result<()> {
    let (mut feeder, paths) =
        SimFeeder::with_plant_on_ptys(plant).context("opening the pseudo-terminals")?;
    // The paths first, flushed, one per line: scripts read them from here.
    let mut out = std::io::stdout().lock();
    writeln!(out, "gps {}", paths.gps.display())?;
    writeln!(out, "compass {}", paths.compass.display())?;
    writeln!(out, "roboteq {}", paths.motors.display())?;
    out.flush()?;
    drop(out);
    eprintln!(
        "the simulated robot's GPS (NMEA, 10 Hz), HMR3000 (silent until configured) and RoboteQ \
         are on those ports; name them in robot.toml's [gps], [compass] and [motors] port fields. \
         Ctrl-C stops."
    );
    use tokio::signal::unix::{SignalKind, signal};
    let mut sigterm = signal(SignalKind::terminate()).context("installing the SIGTERM handler")?;
    let mut sigint = signal(SignalKind::interrupt()).context("installing the SIGINT handler")?;
    let mut interval = tokio::time::interval(std::time::Duration::from_millis(100));
    interval.set_missed_tick_behavior(tokio::time::MissedTickBehavior::Delay);
    let mut step: u64 = 0;
    loop {
        tokio::select! {
            _ = sigint.recv() => break,
            _ = sigterm.recv() => break,
            _ = interval.tick() => {
                feeder.feed(step as f64 * 0.1).await;
                step += 1;
            }
        }
    }
    Ok(())
}
