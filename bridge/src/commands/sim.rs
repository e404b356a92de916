//! `tramline sim`: the paper's field trial, replayed; the report, the tracks and the picture.

use std::cell::Cell;
use std::path::Path;

use anyhow::{Context, Result};
use indicatif::{ProgressBar, ProgressStyle};
use tramline_core::analysis::along_track_m;
use tramline_core::autopilot::{AutopilotConfig, WheelCommand};
use tramline_core::calibrate::{Calibration, fit_five_coefficient, paper_table1};
use tramline_core::geo::LatLon;
use tramline_core::guide::{GuidanceKind, UnknownLawName};
use tramline_core::kinematics::WheelSpeeds;
use tramline_core::mission::{FieldPattern, Mission, Side};
use tramline_core::paper;
use tramline_core::runner::{Directive, MissionRunner, RunnerInput};
use tramline_core::sensors::{CompassReading, GpsFix};
use tramline_core::sim::CompassStatus;
use tramline_core::trial::{
    Direct, TerrainPlan, TrialConfig, TrialIo, TrialRecord, TrialResult, run_trial_with,
};

use crate::cli::{CalibrationArg, SimArgs, TerrainArg};
use tramline_bridge::error::InputError;
use tramline_bridge::flightlog::{self, FlightLog, LogHandle, LogOptions, Topic};
use tramline_bridge::full_stack::FullStack;
use tramline_bridge::input::parse_numbers;
use tramline_bridge::plot::{PlotLine, render};
use tramline_bridge::report::Report;
use tramline_bridge::tracks::{csv_bytes, geojson, write_atomic};

/// The calibration the robot uses for a `--calibration` choice.
pub fn calibration(arg: CalibrationArg) -> Result<Calibration> {
    Ok(match arg {
        CalibrationArg::PaperOffset => Calibration::PAPER,
        CalibrationArg::FiveCoefficient => Calibration::FiveCoefficient(
            fit_five_coefficient(&paper_table1()).context("fitting the paper's Table 1")?,
        ),
        CalibrationArg::None => Calibration::None,
    })
}

/// The trial the arguments describe (checked).
pub fn trial_config(a: &SimArgs) -> Result<TrialConfig> {
    let [lat, lon] = parse_numbers::<2>("--home", &a.home)?;
    let home = LatLon::new(lat, lon).map_err(|e| InputError::Arg(format!("--home: {e}")))?;
    let kind: GuidanceKind = a
        .guidance
        .parse()
        .map_err(|e: UnknownLawName| InputError::Arg(format!("--guidance: {e}")))?;
    let mut cfg = match &a.mission {
        Some(path) => {
            let items = tramline_bridge::mavlink::plan::load(path)?;
            if items.first().and_then(|h| h.lat_lon()).is_none() {
                return Err(InputError::file(path, "item 0 (home) has no position").into());
            }
            if items.len() < 2 {
                return Err(InputError::file(path, "the mission has no items after home").into());
            }
            TrialConfig::for_mission(items)
        }
        None => {
            let pattern = FieldPattern {
                start: home,
                bearing_deg: a.bearing,
                lines: a.lines,
                length_m: a.length,
                spacing_m: a.spacing,
                side: Side::Right,
            };
            pattern.mission().map_err(|e| {
                InputError::Arg(format!(
                    "field pattern (--lines/--length/--spacing/--bearing): {e}"
                ))
            })?;
            TrialConfig::new(pattern)
        }
    };
    cfg.seed = a.seed;
    cfg.terrain = match (a.terrain, a.mission.is_some()) {
        (Some(TerrainArg::Paper), true) => {
            return Err(InputError::Arg(
                "--terrain paper is the paper's field's (lines 1-9 rough, the rest smooth); a \
                 --mission is driven on one ground: rough (the default) or smooth"
                    .into(),
            )
            .into());
        }
        (None, false) | (Some(TerrainArg::Paper), false) => TerrainPlan::Paper,
        (None, true) | (Some(TerrainArg::Rough), _) => TerrainPlan::Rough,
        (Some(TerrainArg::Smooth), _) => TerrainPlan::Smooth,
    };
    cfg.autopilot = AutopilotConfig::for_guidance(kind);
    cfg.autopilot.guidance = cfg.autopilot.guidance.with_cruise_speed(a.speed);
    cfg.autopilot.calibration = calibration(a.calibration)?;
    cfg.autopilot
        .validate()
        .map_err(|e| InputError::Arg(format!("--speed: {e}")))?;
    Ok(cfg)
}

/// Runs the trial with a progress bar on standard error (hidden when it is not a terminal).
pub fn run(cfg: &TrialConfig, show_progress: bool) -> Result<(TrialResult, Vec<TrialRecord>)> {
    run_with(cfg, &mut Direct, show_progress)
}

/// [`run`] with the samples and commands going through `io` (`--full-stack`: the drivers and
/// the device simulators).
pub fn run_with(
    cfg: &TrialConfig,
    io: &mut impl TrialIo,
    show_progress: bool,
) -> Result<(TrialResult, Vec<TrialRecord>)> {
    run_logged(cfg, io, show_progress, &LogHandle::disabled())
}

/// A [`TrialIo`] that remembers what the autopilot was handed and what the plant was driven
/// with, for the flight log.
struct Recording<'a, I> {
    inner: &'a mut I,
    sensed: &'a Cell<(Option<GpsFix>, Option<CompassReading>)>,
    log: &'a LogHandle,
}

impl<I: TrialIo> TrialIo for Recording<'_, I> {
    fn sense(
        &mut self,
        time_s: f64,
        gps: GpsFix,
        compass: CompassReading,
        status: CompassStatus,
    ) -> (Option<GpsFix>, Option<CompassReading>) {
        let s = self.inner.sense(time_s, gps, compass, status);
        self.sensed.set(s);
        s
    }

    fn actuate(&mut self, time_s: f64, wheels: &WheelCommand) -> WheelSpeeds {
        let w = self.inner.actuate(time_s, wheels);
        flightlog::record_command(self.log, time_s, wheels);
        self.log.log(
            Topic::MotorsApplied,
            time_s,
            &serde_json::json!({"time_s": time_s, "left_mps": w.left_mps, "right_mps": w.right_mps}),
        );
        w
    }
}

/// The mission runner a trial starts with (as `run_trial` builds it), for the log's first
/// state.
pub fn initial_runner(cfg: &TrialConfig) -> Result<MissionRunner> {
    Ok(tramline_core::trial::initial_runner(cfg)?)
}

/// [`run_with`], every tick recorded to `log`.
pub fn run_logged(
    cfg: &TrialConfig,
    io: &mut impl TrialIo,
    show_progress: bool,
    log: &LogHandle,
) -> Result<(TrialResult, Vec<TrialRecord>)> {
    let first = initial_runner(cfg)?;
    let frame = *first.autopilot().frame();
    if log.enabled() {
        let ap = first;
        log.log(
            Topic::AutopilotState,
            0.0,
            &serde_json::json!({"time_s": 0.0, "step": 0, "full": true, "fields": ap}),
        );
        flightlog::record_text(log, 0.0, 2, "sim", "trial started");
    }
    let sensed = Cell::new((None, None));
    let mut io = Recording {
        inner: io,
        sensed: &sensed,
        log,
    };
    let last_item = u64::try_from(cfg.items()?.len().saturating_sub(1)).unwrap_or(u64::MAX);
    let bar = if show_progress {
        ProgressBar::new(last_item)
    } else {
        ProgressBar::hidden()
    };
    bar.set_style(
        ProgressStyle::with_template("{spinner} item {pos}/{len} [{bar:30}] {msg}")
            .unwrap_or_else(|_| ProgressStyle::default_bar())
            .progress_chars("=> "),
    );
    let mut records = Vec::with_capacity(8192);
    let result = run_trial_with(cfg, &mut io, |r| {
        if log.enabled() {
            let (gps, compass) = sensed.get();
            let input = RunnerInput {
                time_s: r.time_s,
                gps,
                compass,
                directive: Directive::Mission,
            };
            flightlog::record_step(
                log,
                &frame,
                &input,
                &r.output,
                r.leg.as_ref(),
                r.covariance.as_ref(),
            );
            log.log(Topic::SimRecord, r.time_s, r);
        }
        // The items done so far.
        bar.set_position(u64::from(r.current.saturating_sub(1)).min(last_item));
        if records.len() % 600 == 0 {
            bar.set_message(format!("{:.0} s simulated", r.time_s));
        }
        records.push(*r);
    })?;
    bar.finish_and_clear();
    Ok((result, records))
}

/// The lines of the picture of `mission`'s legs (a trial's, or the legs a field log drove).
pub fn plot_lines_of(
    mission: &Mission,
    result: &TrialResult,
    records: &[TrialRecord],
) -> Result<Vec<PlotLine>> {
    let frame = tramline_core::geo::EnuFrame::new(mission.start())?;
    let table = paper::table2();
    let mut out = Vec::new();
    for (leg_index, leg) in mission.legs().iter().enumerate() {
        let Some(line) = leg.line else { continue };
        let (start, end) = (frame.to_local(leg.from), frame.to_local(leg.to));
        // The legs are in the order driven, numbered from 1.
        let number = u32::try_from(leg_index + 1).unwrap_or(u32::MAX);
        let ticks = records
            .iter()
            .filter(|r| r.leg.is_some_and(|l| l.number == number));
        let mut track = Vec::new();
        let mut xte = Vec::new();
        for r in ticks {
            track.push(r.truth.position);
            if let Ok(a) = along_track_m(r.truth.position, start, end) {
                xte.push((a, r.xte_true_m * 100.0));
            }
        }
        let mean_cm = result
            .lines
            .iter()
            .find(|l| l.line == line)
            .map_or(0.0, |l| l.stats.mean_xte_cm);
        out.push(PlotLine {
            line,
            start,
            end,
            track,
            xte,
            mean_cm,
            paper_mean_cm: table.iter().find(|r| r.line == line).map(|r| r.mean_xte_cm),
        });
    }
    Ok(out)
}

/// Writes report.json, tracks.csv, tracks.geojson and tracks.png into `dir`.
pub fn write_outputs(
    dir: &Path,
    cfg: &TrialConfig,
    report: &Report,
    result: &TrialResult,
    records: &[TrialRecord],
) -> Result<()> {
    write_outputs_of(
        dir,
        &crate::commands::report::driven_mission(cfg, records)?,
        &title(cfg, report),
        report,
        result,
        records,
    )
}

/// The picture's title for trial `cfg`.
pub fn title(cfg: &TrialConfig, report: &Report) -> String {
    if let Some(items) = &cfg.mission {
        return format!(
            "Tramline sim: a mission of {} items, {} guidance, seed {} — mean of means {:.2} cm",
            items.len().saturating_sub(1),
            cfg.autopilot.guidance.kind().name(),
            cfg.seed,
            report.summary.mean_of_means_cm
        );
    }
    format!(
        "Tramline sim: {} lines of {} m, bearing {}°, {} guidance, seed {} — mean of means {:.2} cm (paper 4.14 cm)",
        cfg.pattern.lines,
        cfg.pattern.length_m,
        cfg.pattern.bearing_deg,
        cfg.autopilot.guidance.kind().name(),
        cfg.seed,
        report.summary.mean_of_means_cm
    )
}

/// [`write_outputs`] for any mission, with the picture titled `title`.
pub fn write_outputs_of(
    dir: &Path,
    mission: &Mission,
    title: &str,
    report: &Report,
    result: &TrialResult,
    records: &[TrialRecord],
) -> Result<()> {
    std::fs::create_dir_all(dir).with_context(|| format!("creating {}", dir.display()))?;
    let mission = mission.clone();
    let frame = tramline_core::geo::EnuFrame::new(mission.start())?;
    write_atomic(&dir.join("tracks.csv"), &csv_bytes(&frame, records)?)?;
    let gj = geojson(&frame, &mission, records);
    write_atomic(
        &dir.join("tracks.geojson"),
        serde_json::to_string(&gj)?.as_bytes(),
    )?;
    render(
        &dir.join("tracks.png"),
        title,
        &plot_lines_of(&mission, result, records)?,
    )?;
    // The report last: its presence means every other file is complete.
    write_atomic(
        &dir.join("report.json"),
        serde_json::to_string_pretty(report)?.as_bytes(),
    )?;
    Ok(())
}

/// The digest of a trial's wheel commands ([`tramline_bridge::report::command_digest`]): every record is
/// a step of the mission, from t = 0 to the step that completed it.
pub fn command_digest(records: &[TrialRecord]) -> String {
    tramline_bridge::report::command_digest(
        records
            .iter()
            .map(|r| (r.output.wheels.left_mps, r.output.wheels.right_mps)),
    )
}

/// Leaves the paper's summary out of a report whose lines are not the paper's field (a
/// `--mission` elsewhere): the comparison would mean nothing.
pub fn paper_only_on_its_field(report: &mut Report, records: &[TrialRecord]) {
    let lines: Vec<(tramline_core::geo::En, tramline_core::geo::En)> =
        tramline_core::trial::driven_legs(records)
            .iter()
            .filter(|l| l.line.is_some())
            .map(|l| (l.start, l.end))
            .collect();
    if !crate::commands::report::is_paper_field(&lines) {
        report.summary.paper = None;
    }
}

/// The flight log's name in `--out`.
pub const LOG_NAME: &str = "flight.mcap";

/// Starts the flight log of trial `cfg` at `path`: the trial as configuration and as an
/// attachment, with its mission.
///
/// # Errors
///
/// The file cannot be created.
pub fn start_log(path: &Path, cfg: &TrialConfig) -> Result<FlightLog> {
    let mut opts = LogOptions::new("sim", serde_json::json!({"kind": "sim", "trial": cfg}));
    opts.attachments.push((
        "trial.json".into(),
        "application/json".into(),
        serde_json::to_vec_pretty(cfg)?,
    ));
    opts.attachments.push((
        "mission.plan".into(),
        "application/json".into(),
        tramline_core::plan::to_plan(&cfg.items()?).into_bytes(),
    ));
    Ok(FlightLog::start(
        flightlog::writer::Naming::Single(path.to_path_buf()),
        opts,
    )?)
}

/// `tramline sim`.
pub fn main(a: &SimArgs) -> Result<()> {
    let cfg = trial_config(a)?;
    let flight = if a.no_log {
        None
    } else {
        std::fs::create_dir_all(&a.out).with_context(|| format!("creating {}", a.out.display()))?;
        Some(start_log(&a.out.join(LOG_NAME), &cfg)?)
    };
    let log = flight
        .as_ref()
        .map_or_else(LogHandle::disabled, FlightLog::handle);
    let started = std::time::Instant::now();
    let (result, records, wire) = if a.full_stack {
        let mut io = FullStack::logged(cfg.autopilot.max_wheel_speed_mps, &log)?;
        let (result, records) = run_logged(&cfg, &mut io, !a.json, &log)?;
        io.shutdown();
        (result, records, Some(io.stats))
    } else {
        let (result, records) = run_logged(&cfg, &mut Direct, !a.json, &log)?;
        (result, records, None)
    };
    let wall = started.elapsed().as_secs_f64();
    let mut config = serde_json::to_value(&cfg)?;
    if let (Some(w), Some(obj)) = (wire, config.as_object_mut()) {
        obj.insert(
            "full_stack".into(),
            serde_json::json!({
                "missing_fixes": w.missing_fixes,
                "missing_headings": w.missing_headings,
                "unapplied_commands": w.unapplied_commands,
            }),
        );
    }
    log.metadata_json("report_config", &config);
    flightlog::record_text(&log, result.duration_s, 2, "sim", "trial ended");
    let mut report = Report::from_trial(config, &result);
    report.summary.command_digest = Some(command_digest(&records));
    paper_only_on_its_field(&mut report, &records);
    let logged = flight.map(FlightLog::finish).transpose()?;
    write_outputs(&a.out, &cfg, &report, &result, &records)?;
    if a.json {
        println!("{}", serde_json::to_string_pretty(&report)?);
    } else {
        print!("{}", report.table());
        if let Some(w) = wire {
            println!(
                "full stack: every sample and command through the drivers and device simulators as bytes; {} fixes, {} headings and {} commands went missing",
                w.missing_fixes, w.missing_headings, w.unapplied_commands
            );
        }
        println!(
            "simulated {:.0} s in {:.3} s of wall time ({:.0}× real time); wrote {}/{{report.json,tracks.csv,tracks.geojson,tracks.png}}",
            result.duration_s,
            wall,
            result.duration_s / wall.max(1e-9),
            a.out.display()
        );
        if let Some(l) = &logged {
            for f in &l.files {
                println!(
                    "flight log: {} ({} messages on {} topics, {} dropped)",
                    f.path.display(),
                    f.total,
                    f.messages.len(),
                    l.dropped
                );
            }
        }
    }
    if !result.completed {
        anyhow::bail!(
            "the mission did not complete within {} s of simulated time ({} of {} lines)",
            cfg.time_limit_s,
            result.lines.len(),
            cfg.pattern.lines
        );
    }
    Ok(())
}
