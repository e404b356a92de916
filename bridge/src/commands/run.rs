//! `tramline run`: the arguments turned into a [`RunConfig`], the library's
//! [`tramline_bridge::run::run`] on a tokio runtime until SIGINT or SIGTERM, and its
//! [`RunSummary`] printed.

use std::path::PathBuf;

use anyhow::Context as _;
use tramline_core::geo::LatLon;

use crate::cli::{RunArgs, SitlArg};
use tramline_bridge::clock::Clock;
use tramline_bridge::devices::config::RobotToml;
use tramline_bridge::error::InputError;
use tramline_bridge::flightlog::Rotation;
use tramline_bridge::input::parse_numbers;
use tramline_bridge::mavlink::link::{self, LinkSpec};
use tramline_bridge::mavlink::plan;
use tramline_bridge::mavlink::signing::Signing;
use tramline_bridge::run::{DeviceSetup, Links, LogSettings, MissionFile, RunConfig, RunSummary};

/// The links used when none is given: QGroundControl and MAVSDK on this machine.
pub const DEFAULT_LINKS: [&str; 2] = ["udpout:127.0.0.1:14550", "udpout:127.0.0.1:14540"];

/// The state directory when `--state-dir` is not given: `$XDG_STATE_HOME/tramline`, else
/// `$HOME/.local/state/tramline`, else `./tramline-state`.
pub fn default_state_dir() -> PathBuf {
    if let Some(x) = std::env::var_os("XDG_STATE_HOME").filter(|x| !x.is_empty()) {
        return PathBuf::from(x).join("tramline");
    }
    if let Some(h) = std::env::var_os("HOME").filter(|x| !x.is_empty()) {
        return PathBuf::from(h).join(".local/state/tramline");
    }
    PathBuf::from("tramline-state")
}

/// Runs `tramline run`.
///
/// # Errors
///
/// Bad arguments or files ([`InputError`]), a link that cannot be opened.
pub fn main(a: &RunArgs) -> anyhow::Result<()> {
    let level = if a.verbose { "debug" } else { "info" };
    use std::io::IsTerminal as _;
    let _ = tracing_subscriber::fmt()
        .with_writer(std::io::stderr)
        .with_ansi(std::io::stderr().is_terminal())
        .with_env_filter(tracing_subscriber::EnvFilter::new(format!(
            "tramline={level},tramline_bridge={level},warn"
        )))
        .try_init();
    let specs: Vec<LinkSpec> = if a.mavlink.is_empty() {
        DEFAULT_LINKS
            .iter()
            .map(|s| s.parse())
            .collect::<Result<Vec<LinkSpec>, _>>()
    } else {
        a.mavlink
            .iter()
            .map(|s| s.parse())
            .collect::<Result<Vec<LinkSpec>, _>>()
    }
    .map_err(|e: link::LinkError| InputError::Arg(format!("--mavlink {e}")))?;
    let clock = Clock::with(a.speedup);
    let items = a.mission.as_deref().map(plan::load).transpose()?;
    // The robot starts at --home, else at the mission's home (as the plant FMU and `tramline
    // sim --mission` start), else on the paper's field.
    let home = match &a.home {
        Some(h) => {
            let [lat, lon] = parse_numbers::<2>("--home", h)?;
            LatLon::new(lat, lon).map_err(|e| InputError::Arg(format!("--home: {e}")))?
        }
        None => items
            .as_ref()
            .and_then(|i| i.first())
            .and_then(tramline_bridge::mavlink::mission::Item::lat_lon)
            .and_then(|(lat, lon)| LatLon::new(lat, lon).ok())
            .unwrap_or(LatLon {
                lat_deg: DEFAULT_HOME.0,
                lon_deg: DEFAULT_HOME.1,
            }),
    };
    let heading = a
        .heading
        .unwrap_or(tramline_core::sim::DEFAULT_START_HEADING_DEG);
    if !heading.is_finite() {
        return Err(InputError::Arg("--heading must be a finite number".into()).into());
    }
    let defaults = a
        .defaults
        .as_deref()
        .map(|p| {
            std::fs::read_to_string(p)
                .map(|t| (p.to_path_buf(), t))
                .map_err(|e| InputError::file(p, e.to_string()))
        })
        .transpose()?;
    let state_dir = a.state_dir.clone().unwrap_or_else(default_state_dir);
    let robot = a
        .config
        .as_deref()
        .map(RobotToml::load)
        .transpose()
        .map_err(|e| InputError::Arg(e.to_string()))?;
    if let (Some(r), Some(path)) = (&robot, &a.config)
        && clock.factor() != Some(1.0)
        && !r.robot.simulated
        && !r.robot.sitl
    {
        return Err(InputError::Arg(format!(
            "--speedup {} with --config {}: real devices run in real time; a speedup needs \
             simulated ports (`tramline devices --pty --speedup N`) and `simulated = true` in \
             its [robot] section",
            a.speedup,
            path.display()
        ))
        .into());
    }
    // Signing (docs/signing.md): a bad key file stops the run here, before any device starts.
    let signing = Signing::from_args(a.signing_key.as_deref(), a.require_signing, &state_dir)
        .map_err(|e| InputError::Arg(e.to_string()))?;
    let trusted = link::trusted_links(&specs, &a.trusted_link, &a.untrusted_link)
        .map_err(|e| InputError::Arg(e.to_string()))?;
    // `sitl = true` in robot.toml: the simulated robot, as without --config (its [log] section
    // and name still apply).
    if robot.as_ref().is_some_and(|r| r.robot.sitl) {
        tracing::info!("robot.toml says sitl = true: the simulated robot, not the ports it names");
    }
    let section = robot.as_ref().map(|r| r.log.clone()).unwrap_or_default();
    let max_mb = a.log_rotate_mb.unwrap_or(section.rotate_mb);
    let max_min = a.log_rotate_min.unwrap_or(section.rotate_min);
    let config = RunConfig {
        home,
        heading_deg: heading,
        seed: a.seed,
        mission: a
            .mission
            .clone()
            .zip(items)
            .map(|(path, items)| MissionFile { path, items }),
        defaults,
        config_file: a.config.clone(),
        robot_toml: robot.clone(),
        log: LogSettings {
            dir: log_dir(a, robot.as_ref(), &state_dir),
            record: !a.no_log,
            rotation: Rotation {
                max_bytes: (max_mb > 0.0).then_some((max_mb * 1e6) as u64),
                max_age: (max_min > 0.0)
                    .then(|| std::time::Duration::from_secs_f64(max_min * 60.0)),
            },
            robot_id: robot
                .as_ref()
                .map_or_else(|| "sitl".to_string(), |r| r.robot.name.clone()),
        },
        state_dir,
        auto_start: a.auto_start,
        exit_on_complete: a.exit_on_complete,
        mavlink: a.mavlink.clone(),
    };
    let devices = match (robot, a.sitl) {
        (Some(r), _) if !r.robot.sitl => DeviceSetup::Robot(Box::new(r)),
        (_, SitlArg::Drivers) => DeviceSetup::SitlDrivers,
        (_, SitlArg::Direct) => DeviceSetup::SitlDirect,
    };
    let links = Links {
        specs,
        trusted,
        signing,
    };

    let rt = tokio::runtime::Builder::new_current_thread()
        .enable_all()
        .build()
        .context("starting the runtime")?;
    let summary = rt.block_on(async {
        use tokio::signal::unix::{SignalKind, signal};
        let mut sigterm =
            signal(SignalKind::terminate()).context("installing the SIGTERM handler")?;
        let mut sigint =
            signal(SignalKind::interrupt()).context("installing the SIGINT handler")?;
        let shutdown = async move {
            tokio::select! {
                _ = sigint.recv() => tracing::info!("SIGINT: stopping"),
                _ = sigterm.recv() => tracing::info!("SIGTERM: stopping"),
            }
        };
        match tramline_bridge::run::run(config, devices, links, clock, shutdown).await {
            Ok(s) => Ok(s),
            // A bad file or argument: status 2, one line.
            Err(e) if e.is_input() => {
                Err(InputError::Arg(tramline_bridge::error::chain(&e)).into())
            }
            Err(e) => Err(anyhow::Error::new(e)),
        }
    })?;
    print_summary(&summary);
    Ok(())
}

/// What a run did, on standard error.
fn print_summary(sum: &RunSummary) {
    for (device, stats) in &sum.device_lines {
        eprintln!("tramline run: {device} lines: {stats}");
    }
    for (path, total) in &sum.log_files {
        eprintln!(
            "tramline run: flight log {} ({total} messages)",
            path.display()
        );
    }
    if sum.log_dropped > 0 {
        eprintln!(
            "tramline run: flight log dropped {} messages",
            sum.log_dropped
        );
    }
    if let Some(e) = &sum.log_error {
        eprintln!("tramline run: flight log: {e}");
    }
    eprintln!(
        "tramline run: stopped after {:.1} s of robot time; frames in {}, skipped {}, dropped in {} out {}",
        sum.robot_time_s, sum.frames_in, sum.frames_skipped, sum.dropped_in, sum.dropped_out
    );
    eprintln!(
        "tramline run: control tick latency (due to motor command sent) p50 {} µs, p99 {} µs, max {} µs over {} ticks",
        sum.latency.quantile_us(0.5),
        sum.latency.quantile_us(0.99),
        sum.latency.max_us(),
        sum.latency.count()
    );
    if let Some(s) = &sum.signing {
        eprintln!("tramline run: {s}");
    }
}

/// Where SITL starts without `--home` or a `--mission`: the paper's field near Antalya.
pub const DEFAULT_HOME: (f64, f64) = (36.94, 30.84);

/// The log directory when neither `--log-dir` nor robot.toml's `[log] dir` names one.
pub fn default_log_dir(state_dir: &std::path::Path) -> PathBuf {
    state_dir.join("logs")
}

/// The flight logs' folder: --log-dir, else robot.toml's `[log] dir`, else STATE_DIR/logs.
fn log_dir(a: &RunArgs, robot: Option<&RobotToml>, state_dir: &std::path::Path) -> PathBuf {
    a.log_dir
        .clone()
        .or_else(|| robot.and_then(|r| r.log.dir.clone()))
        .unwrap_or_else(|| default_log_dir(state_dir))
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used)]

    use super::*;
    use tramline_bridge::run::autopilot_for;
    use tramline_core::autopilot::AutopilotConfig;

    #[test]
    fn robot_toml_geometry_goes_into_the_autopilot() {
        let text = std::fs::read_to_string(concat!(env!("CARGO_MANIFEST_DIR"), "/robot.toml"))
            .unwrap()
            .replace("lever_forward_m = 0.0", "lever_forward_m = 0.35")
            .replace("lever_right_m = 0.0", "lever_right_m = -0.1")
            .replace("track_width_m = 1.40", "track_width_m = 1.25");
        let r = RobotToml::parse(std::path::Path::new("robot.toml"), &text).unwrap();
        let c = autopilot_for(Some(&r));
        assert_eq!(c.gps_lever_forward_m, 0.35);
        assert_eq!(c.gps_lever_right_m, -0.1);
        assert_eq!(c.track_width_m, 1.25);
        assert_eq!(c.max_wheel_speed_mps, 1.508);
        assert!(c.validate().is_ok());
        // The example leaves the delays out: each law keeps its own assumption.
        assert_eq!(c.command_latency_s, None);
        assert_eq!(c.max_wheel_accel_mps2, None);
        let d = AutopilotConfig::default();
        let none = autopilot_for(None);
        assert_eq!(none.track_width_m, d.track_width_m);
        assert_eq!(none.gps_lever_forward_m, d.gps_lever_forward_m);
        // Measured ones go in, and a wrong one is named.
        let measured = text.replace(
            "sitl = false",
            "sitl = false\ncommand_latency_s = 0.02\nmax_accel_mps2 = 1.2",
        );
        let r = RobotToml::parse(std::path::Path::new("robot.toml"), &measured).unwrap();
        let c = autopilot_for(Some(&r));
        assert_eq!(c.command_latency(), 0.02);
        assert_eq!(c.wheel_accel_limit_mps2(), 1.2);
        let bad = text.replace("sitl = false", "sitl = false\ncommand_latency_s = -1");
        let e = RobotToml::parse(std::path::Path::new("robot.toml"), &bad).unwrap_err();
        assert!(e.to_string().contains("robot.command_latency_s"), "{e}");
    }
}
