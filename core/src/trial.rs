//! The paper's field trial replayed in software: the simulated robot driven by the autopilot
//! step through a field pattern, and the paper's Table 2 statistics of every line.
//!
//! The field is driven as a mission of waypoints ([`FieldPattern::items`], the same items
//! `tramline mission field` writes), or any mission given as items. The loop runs the mission
//! runner at the control rate (10 Hz, as the paper's GPS and compass) and the plant at its
//! finer step: at each control tick it samples the GPS and the compass, calls
//! [`MissionRunner::step`] — the same step the FMU and the bridge call — and lets the plant run
//! with that command until the next tick. XTE is measured from the true position at every tick,
//! as the paper measured it from RTK fixes, and also from the GPS fixes as the robot saw them.
//!
//! # Lines
//!
//! [`LineBook`] cuts the ticks into lines: a line's points are its leg's ticks from the in-place
//! turn to the arrival, and the arrival tick closes it. The runner numbers a leg as a line when
//! it is at least [`crate::runner::MIN_LINE_M`] long (the paper's 30 m lines, not the 0.7 m
//! hops between them). The bridge's reports of flight logs cut their ticks with it too.

use serde::{Deserialize, Serialize};
use thiserror::Error;

use crate::analysis::{AnalysisError, LineStats, line_stats, signed_xte_m, xte_m};
use crate::autopilot::{
    AutopilotConfig, AutopilotError, AutopilotOutput, AutopilotState, WheelCommand,
};
use crate::error::{InvalidValue, in_range};
use crate::geo::{En, EnuFrame, GeoError, LatLon};
use crate::kinematics::{Pose, WheelSpeeds};
use crate::mission::item::Item;
use crate::mission::{FieldPattern, Mission, MissionError};
use crate::runner::{
    Directive, LegOfStep, MissionRunner, Route, RunnerConfig, RunnerError, RunnerInput,
};
use crate::sensors::{CompassReading, GpsFix};
use crate::sim::{CompassStatus, Plant, SimConfig, SimError, Terrain};

/// Why a trial could not run.
#[derive(Debug, Error)]
pub enum TrialError {
    /// A configuration value was wrong.
    #[error(transparent)]
    Invalid(#[from] InvalidValue),
    /// The field pattern is not a valid mission.
    #[error("field pattern: {0}")]
    Mission(#[from] MissionError),
    /// The autopilot configuration is wrong.
    #[error("autopilot: {0}")]
    Autopilot(#[from] AutopilotError),
    /// The runner's configuration or the mission's home is wrong.
    #[error("mission runner: {0}")]
    Runner(#[from] RunnerError),
    /// The mission has no home item with a valid position.
    #[error("the mission has no home (item 0 with a latitude and longitude)")]
    NoHome,
    /// The simulator configuration is wrong.
    #[error("simulator: {0}")]
    Sim(#[from] SimError),
    /// A position was wrong.
    #[error(transparent)]
    Geo(#[from] GeoError),
    /// A line's statistics could not be computed.
    #[error("line {line}: {source}")]
    Analysis {
        /// The line number.
        line: u32,
        /// What went wrong.
        source: AnalysisError,
    },
}

/// Which terrain each line is driven on.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum TerrainPlan {
    /// The paper's trial: lines 1–9 rugged, the rest smoother.
    Paper,
    /// Every line rough.
    Rough,
    /// Every line smooth.
    Smooth,
}

impl TerrainPlan {
    /// The terrain of line `line` (1-based).
    pub fn terrain_of(self, line: u32) -> Terrain {
        match self {
            Self::Paper if line <= 9 => Terrain::Rough,
            Self::Paper | Self::Smooth => Terrain::Smooth,
            Self::Rough => Terrain::Rough,
        }
    }
}

/// A trial: the field, the autopilot, the simulator and the seed.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct TrialConfig {
    /// The lines to drive (as the mission of their waypoints), unless `mission` is given.
    pub pattern: FieldPattern,
    /// A mission to drive instead of the pattern: items, item 0 home; the robot starts at
    /// home. `None`: the pattern's items ([`FieldPattern::items`]).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub mission: Option<Vec<Item>>,
    /// The autopilot under test.
    pub autopilot: AutopilotConfig,
    /// The runner's approach: slow down over this distance before a stop, metres
    /// (`TL_APPROACH`).
    #[serde(default = "default_approach_m")]
    pub approach_m: f64,
    /// The simulated robot and sensors.
    pub sim: SimConfig,
    /// Terrain per line.
    pub terrain: TerrainPlan,
    /// The seed of every random process: the same seed gives a bit-identical run.
    pub seed: u64,
    /// The control period, seconds (the paper: 100 ms).
    pub control_dt_s: f64,
    /// The robot starts at home (the first line's start), turned this far from the first
    /// line's bearing, degrees, so that the first leg begins with the paper's in-place turn.
    pub start_heading_offset_deg: f64,
    /// The robot's true heading at the start, degrees, instead of the first line's bearing
    /// turned by `start_heading_offset_deg` (a mission starts as the plant FMU starts:
    /// [`crate::sim::DEFAULT_START_HEADING_DEG`]).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub start_heading_deg: Option<f64>,
    /// Give up after this much simulated time, seconds.
    pub time_limit_s: f64,
}

impl TrialConfig {
    /// The paper's trial from `pattern` with default models and autopilot.
    pub fn new(pattern: FieldPattern) -> Self {
        Self {
            pattern,
            mission: None,
            autopilot: AutopilotConfig::default(),
            approach_m: crate::runner::DEFAULT_APPROACH_M,
            sim: SimConfig::default(),
            terrain: TerrainPlan::Paper,
            seed: 1,
            control_dt_s: 0.1,
            start_heading_offset_deg: 20.0,
            start_heading_deg: None,
            time_limit_s: 7200.0,
        }
    }

    /// A trial of `items` (item 0 home): the robot starts at home facing
    /// [`crate::sim::DEFAULT_START_HEADING_DEG`], as the plant FMU does, on one terrain
    /// throughout (`terrain`, rough by default as the plant's).
    pub fn for_mission(items: Vec<Item>) -> Self {
        let home = items
            .first()
            .and_then(Item::lat_lon)
            .and_then(|(a, b)| LatLon::new(a, b).ok())
            .unwrap_or(LatLon {
                lat_deg: 0.0,
                lon_deg: 0.0,
            });
        Self {
            mission: Some(items),
            terrain: TerrainPlan::Rough,
            start_heading_deg: Some(crate::sim::DEFAULT_START_HEADING_DEG),
            ..Self::new(FieldPattern::paper(home))
        }
    }

    /// The runner's configuration.
    pub fn runner(&self) -> RunnerConfig {
        RunnerConfig {
            autopilot: self.autopilot,
            approach_m: self.approach_m,
            ..RunnerConfig::default()
        }
    }

    /// The items driven: the mission, else the pattern's.
    ///
    /// # Errors
    ///
    /// A pattern that is not a valid mission.
    pub fn items(&self) -> Result<Vec<Item>, TrialError> {
        match &self.mission {
            Some(m) => Ok(m.clone()),
            None => Ok(self.pattern.items()?),
        }
    }
}

fn default_approach_m() -> f64 {
    crate::runner::DEFAULT_APPROACH_M
}

/// One control tick of a trial: what was true, what was sensed, what was commanded.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct TrialRecord {
    /// Simulated time, seconds.
    pub time_s: f64,
    /// The true pose of the turning centre, local frame.
    pub truth: Pose,
    /// The GPS fix the autopilot received.
    pub gps: GpsFix,
    /// The GPS fix in the local frame.
    pub gps_local: En,
    /// The compass reading the autopilot received.
    pub compass: CompassReading,
    /// Everything the autopilot step returned, its wheel command the one the runner sent (the
    /// leg index is the runner's leg number, 1…).
    pub output: AutopilotOutput,
    /// The leg the step was driven on.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub leg: Option<LegOfStep>,
    /// The current mission item after the step.
    #[serde(default)]
    pub current: u16,
    /// True at the step the mission completed.
    #[serde(default, skip_serializing_if = "std::ops::Not::not")]
    pub complete: bool,
    /// Signed XTE of the true position to the current leg, metres (NaN before the first leg).
    #[serde(deserialize_with = "f64_or_nan")]
    pub xte_true_m: f64,
    /// Signed XTE of the GPS fix to the current leg, metres (NaN without a fix or a leg).
    #[serde(deserialize_with = "f64_or_nan")]
    pub xte_gps_m: f64,
    /// The filter's covariance after the step, row by row over east (m), north (m), heading
    /// (rad), speed (m/s) and yaw rate (rad/s); `None` where it is not known (the records a
    /// field log's report makes).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub covariance: Option<[f64; 25]>,
}

// JSON has no NaN: serde_json writes it as `null`, and this reads `null` back as NaN.
fn f64_or_nan<'de, D: serde::Deserializer<'de>>(d: D) -> Result<f64, D::Error> {
    Ok(<Option<f64> as Deserialize>::deserialize(d)?.unwrap_or(f64::NAN))
}

/// The statistics of one line.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct LineResult {
    /// Line number, 1-based.
    pub line: u32,
    /// XTE of the true positions (the paper's measure).
    pub stats: LineStats,
    /// XTE of the GPS fixes, as the robot saw them (`None` with fewer than 3 fixes).
    pub gps_stats: Option<LineStats>,
    /// Time from the start of the line's leg to its arrival, seconds.
    pub duration_s: f64,
    /// The terrain it was driven on.
    pub terrain: Terrain,
    /// Every |XTE| sample of the true positions, cm, in order (for pooled statistics; not in
    /// the serialised form).
    #[serde(skip)]
    pub abs_xte_cm: Vec<f64>,
    /// Every |lateral error of the estimate| (across the line, estimate less truth), cm, where
    /// there was an estimate (a simulation; not in the serialised form).
    #[serde(skip)]
    pub est_lateral_cm: Vec<f64>,
}

/// The outcome of a trial.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct TrialResult {
    /// Every line that was completed, in order.
    pub lines: Vec<LineResult>,
    /// True when the whole mission was completed within the time limit.
    pub completed: bool,
    /// Simulated time at the end, seconds.
    pub duration_s: f64,
    /// The true position at the end, local frame.
    pub final_position: En,
    /// Distance from the final true position to the last target, metres.
    pub final_distance_to_target_m: f64,
    /// Control ticks in which the autopilot reported a fault.
    pub fault_ticks: u64,
}

impl TrialResult {
    /// The mean of the per-line mean |XTE|, cm (the paper: 4.14 cm).
    pub fn mean_of_means_cm(&self) -> f64 {
        mean(self.lines.iter().map(|l| l.stats.mean_xte_cm))
    }

    /// The mean of the per-line R² (the paper: 0.990).
    pub fn mean_r2(&self) -> f64 {
        mean(self.lines.iter().map(|l| l.stats.r2))
    }

    /// The largest |XTE| over all lines, cm.
    pub fn max_xte_cm(&self) -> f64 {
        self.lines
            .iter()
            .map(|l| l.stats.max_xte_cm)
            .fold(0.0, f64::max)
    }

    /// The number of XTE samples over all lines.
    pub fn total_points(&self) -> usize {
        self.lines.iter().map(|l| l.stats.n).sum()
    }
}

fn mean(it: impl Iterator<Item = f64>) -> f64 {
    let (s, n) = it.fold((0.0, 0u32), |(s, n), x| (s + x, n + 1));
    if n == 0 { 0.0 } else { s / f64::from(n) }
}

/// The path between the plant and the autopilot in a trial: how the plant's sensor samples
/// reach the autopilot, and how its wheel command reaches the plant. [`run_trial`] passes them
/// as values ([`Direct`]); a face can put its device layer in between (the bridge's
/// `tramline sim --full-stack` sends them through its drivers and device simulators as bytes).
pub trait TrialIo {
    /// The samples the autopilot gets at control time `time_s`, from the plant's GPS fix and
    /// compass reading (and the compass's magnetic status) at that time.
    fn sense(
        &mut self,
        time_s: f64,
        gps: GpsFix,
        compass: CompassReading,
        status: CompassStatus,
    ) -> (Option<GpsFix>, Option<CompassReading>);

    /// The wheel speeds the plant is driven with until the next tick, from the autopilot's
    /// command at `time_s`.
    fn actuate(&mut self, time_s: f64, wheels: &WheelCommand) -> WheelSpeeds;
}

/// The samples and the command passed as values: the core-only trial.
#[derive(Debug, Clone, Copy, Default)]
pub struct Direct;

impl TrialIo for Direct {
    fn sense(
        &mut self,
        _time_s: f64,
        gps: GpsFix,
        compass: CompassReading,
        _status: CompassStatus,
    ) -> (Option<GpsFix>, Option<CompassReading>) {
        (Some(gps), Some(compass))
    }

    fn actuate(&mut self, _time_s: f64, wheels: &WheelCommand) -> WheelSpeeds {
        wheels.speeds()
    }
}

/// One control tick as the line bookkeeping needs it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LineTick {
    /// Time, seconds.
    pub time_s: f64,
    /// The position XTE is measured from (the truth in a simulation, the GPS fix in the
    /// field), local frame.
    pub position: En,
    /// The GPS fix, when it was a measurement (the "as the GPS saw it" statistics).
    pub gps: Option<En>,
    /// The estimate's position, when there is one and `position` is the truth (a simulation):
    /// the estimate's own lateral error, the floor under the XTE.
    pub estimate: Option<En>,
    /// The autopilot's state after the step.
    pub state: AutopilotState,
    /// The leg the step was driven on.
    pub leg: Option<LegOfStep>,
    /// True when the step reported a fault.
    pub fault: bool,
}

/// Points collected for the line being driven.
#[derive(Debug, Clone)]
struct OpenLine {
    line: u32,
    leg: u32,
    start_s: f64,
    truth: Vec<En>,
    gps: Vec<En>,
    est_lateral_cm: Vec<f64>,
    start: En,
    end: En,
}

/// The lines of a run, cut tick by tick: a line's points are its leg's ticks from the in-place
/// turn to the arrival; the arrival tick closes it. Shared by the trial and the reports of
/// flight logs, so that the report of a log equals the run's own.
#[derive(Debug, Clone)]
pub struct LineBook {
    strict: bool,
    open: Option<OpenLine>,
    result: TrialResult,
}

impl LineBook {
    /// An empty book. `strict`: a line whose statistics cannot be computed (fewer than three
    /// points) is an error; else it is left out (a field log's leg cut short).
    pub fn new(strict: bool) -> Self {
        Self {
            strict,
            open: None,
            result: TrialResult {
                lines: Vec::new(),
                completed: false,
                duration_s: 0.0,
                final_position: En::default(),
                final_distance_to_target_m: f64::NAN,
                fault_ticks: 0,
            },
        }
    }

    /// Takes one tick; returns the number of a line that opened with it.
    ///
    /// # Errors
    ///
    /// When strict, a closing line whose statistics cannot be computed.
    pub fn push(
        &mut self,
        t: &LineTick,
        terrain_of: impl Fn(u32) -> Terrain,
    ) -> Result<Option<u32>, TrialError> {
        if t.fault {
            self.result.fault_ticks += 1;
        }
        let mut opened = None;
        let on_leg = !matches!(t.state, AutopilotState::Idle | AutopilotState::Done);
        if let (Some(leg), true) = (t.leg, on_leg)
            && let Some(line) = leg.line
        {
            if self.open.as_ref().is_none_or(|o| o.leg != leg.number) {
                self.open = Some(OpenLine {
                    line,
                    leg: leg.number,
                    start_s: t.time_s,
                    truth: Vec::with_capacity(512),
                    gps: Vec::with_capacity(512),
                    est_lateral_cm: Vec::new(),
                    start: leg.start,
                    end: leg.end,
                });
                opened = Some(line);
            }
            if let Some(o) = self.open.as_mut() {
                o.truth.push(t.position);
                if let Some(g) = t.gps {
                    o.gps.push(g);
                }
                if let Some(e) = t.estimate {
                    // Across the line: the estimate's XTE less the truth's.
                    let across = |p| signed_xte_m(p, o.start, o.end);
                    if let (Ok(a), Ok(b)) = (across(e), across(t.position)) {
                        o.est_lateral_cm.push(100.0 * (a - b).abs());
                    }
                }
            }
        }
        let closes = matches!(t.state, AutopilotState::Arrived | AutopilotState::Done);
        if closes && let Some(o) = self.open.take() {
            let line = o.line;
            match close_line(o, t.time_s, terrain_of(line)) {
                Ok(l) => self.result.lines.push(l),
                Err(e) if self.strict => return Err(e),
                Err(_) => {}
            }
        }
        self.result.duration_s = t.time_s;
        self.result.final_position = t.position;
        if let Some(l) = t.leg {
            self.result.final_distance_to_target_m = crate::geo::distance_m(t.position, l.end);
        }
        Ok(opened)
    }

    /// Marks the run as completed (the mission's last item done).
    pub fn complete(&mut self) {
        self.result.completed = true;
    }

    /// The result so far.
    pub fn result(&self) -> &TrialResult {
        &self.result
    }

    /// The result.
    pub fn finish(self) -> TrialResult {
        self.result
    }
}

/// The legs the records were driven on, each once, in the order they were started.
pub fn driven_legs(records: &[TrialRecord]) -> Vec<LegOfStep> {
    let mut legs: Vec<LegOfStep> = Vec::new();
    for l in records.iter().filter_map(|r| r.leg) {
        if legs.last().is_none_or(|last| last.number != l.number) {
            legs.push(l);
        }
    }
    legs
}

/// Runs a trial, calling `on_tick` with every control tick (for tracks, progress and logs).
pub fn run_trial(
    cfg: &TrialConfig,
    on_tick: impl FnMut(&TrialRecord),
) -> Result<TrialResult, TrialError> {
    run_trial_with(cfg, &mut Direct, on_tick)
}

/// [`run_trial`] with the samples and the command going through `io`. The records and the
/// statistics are of the plant (its true position, its GPS fix); the autopilot sees what `io`
/// hands it.
pub fn run_trial_with(
    cfg: &TrialConfig,
    io: &mut impl TrialIo,
    on_tick: impl FnMut(&TrialRecord),
) -> Result<TrialResult, TrialError> {
    let runner = initial_runner(cfg)?;
    let home = runner.home();
    let heading = match cfg.start_heading_deg {
        Some(h) => h,
        None => cfg.pattern.bearing_deg + cfg.start_heading_offset_deg,
    };
    run(cfg, runner, None, home, heading, io, on_tick)
}

/// The mission runner a trial starts with: at the items' home, with the items stored (the
/// flight log's first state).
///
/// # Errors
///
/// A pattern that is not a mission, items without a home, a configuration refused.
pub fn initial_runner(cfg: &TrialConfig) -> Result<MissionRunner, TrialError> {
    let items = cfg.items()?;
    let home = items
        .first()
        .and_then(Item::lat_lon)
        .and_then(|(a, b)| LatLon::new(a, b).ok())
        .ok_or(TrialError::NoHome)?;
    let mut runner = MissionRunner::new(cfg.runner(), home)?;
    runner.set_items(items);
    Ok(runner)
}

/// Runs a trial that drives the legs of `mission` in turn (not as waypoints: each leg as
/// given, [`Directive::Leg`]) instead of `cfg`'s items: the robot starts at the first leg's
/// start turned `cfg.start_heading_offset_deg` from its bearing; every other setting of `cfg`
/// applies as in [`run_trial`]. Lines are the mission's numbered legs.
pub fn run_mission_trial(
    cfg: &TrialConfig,
    mission: Mission,
    on_tick: impl FnMut(&TrialRecord),
) -> Result<TrialResult, TrialError> {
    let first = *mission.leg(0)?;
    let frame = EnuFrame::new(first.from)?;
    let bearing_deg = crate::geo::azimuth_deg(frame.to_local(first.from), frame.to_local(first.to));
    let runner = MissionRunner::new(cfg.runner(), first.from)?;
    let route = Route::new(mission.legs().to_vec());
    run(
        cfg,
        runner,
        Some(route),
        first.from,
        bearing_deg + cfg.start_heading_offset_deg,
        &mut Direct,
        on_tick,
    )
}

fn run(
    cfg: &TrialConfig,
    mut runner: MissionRunner,
    mut route: Option<Route>,
    home: LatLon,
    start_heading_deg: f64,
    io: &mut impl TrialIo,
    mut on_tick: impl FnMut(&TrialRecord),
) -> Result<TrialResult, TrialError> {
    in_range("control_dt_s", cfg.control_dt_s, 1e-3, 10.0)?;
    in_range("time_limit_s", cfg.time_limit_s, 0.0, 1e7)?;
    in_range(
        "start_heading_offset_deg",
        cfg.start_heading_offset_deg,
        -180.0,
        180.0,
    )?;
    let frame: EnuFrame = *runner.autopilot().frame();
    let start = Pose {
        position: frame.to_local(home),
        heading_deg: crate::angle::wrap_360(crate::error::finite(
            "start_heading_deg",
            start_heading_deg,
        )?),
    };
    let mut plant = Plant::new(&cfg.sim, frame, start, cfg.seed)?;
    plant.set_terrain(cfg.terrain.terrain_of(1));
    let mut book = LineBook::new(true);
    let mut tick: u64 = 0;
    loop {
        // Integer ticks, so the times do not accumulate rounding.
        let t = tick as f64 * cfg.control_dt_s;
        let gps = plant.gps();
        let compass = plant.compass();
        let (gps_in, compass_in) = io.sense(t, gps, compass, plant.compass_status());
        let directive = match &route {
            Some(r) => r.directive().unwrap_or(Directive::Stop),
            None => Directive::Mission,
        };
        let out = runner.step(&RunnerInput {
            time_s: t,
            gps: gps_in,
            compass: compass_in,
            directive,
        });
        if let Some(r) = route.as_mut() {
            r.observe(&out);
        }
        let truth = plant.truth();
        let gps_local = frame.to_local(gps.position);
        let (leg_start, leg_end) = out
            .leg
            .map_or((En::default(), En::default()), |l| (l.start, l.end));
        let xte_true_m = signed_xte_m(truth.position, leg_start, leg_end).unwrap_or(f64::NAN);
        let xte_gps_m = if gps.quality.is_measurement() {
            signed_xte_m(gps_local, leg_start, leg_end).unwrap_or(f64::NAN)
        } else {
            f64::NAN
        };
        let opened = book.push(
            &LineTick {
                time_s: t,
                position: truth.position,
                gps: gps.quality.is_measurement().then_some(gps_local),
                estimate: out.autopilot.estimate.map(|e| e.position),
                state: out.autopilot.state,
                leg: out.leg,
                fault: out.autopilot.fault.is_some(),
            },
            |l| cfg.terrain.terrain_of(l),
        )?;
        if let Some(line) = opened {
            plant.set_terrain(cfg.terrain.terrain_of(line));
        }
        on_tick(&TrialRecord {
            time_s: t,
            truth,
            gps,
            gps_local,
            compass,
            output: out.autopilot,
            leg: out.leg,
            current: out.current,
            complete: out.complete,
            xte_true_m,
            xte_gps_m,
            covariance: Some(runner.autopilot().filter().covariance_row_major()),
        });
        let done = match &route {
            Some(r) => r.done(),
            None => out.complete,
        };
        if done {
            book.complete();
            break;
        }
        if t >= cfg.time_limit_s {
            break;
        }
        tick += 1;
        let speeds = io.actuate(t, &out.wheels);
        plant.advance(tick as f64 * cfg.control_dt_s, speeds)?;
    }
    Ok(book.finish())
}

fn close_line(o: OpenLine, t: f64, terrain: Terrain) -> Result<LineResult, TrialError> {
    let stats = line_stats(&o.truth, o.start, o.end).map_err(|source| TrialError::Analysis {
        line: o.line,
        source,
    })?;
    let gps_stats = line_stats(&o.gps, o.start, o.end).ok();
    let abs_xte_cm = o
        .truth
        .iter()
        .map(|p| xte_m(*p, o.start, o.end).map(|x| 100.0 * x))
        .collect::<Result<Vec<f64>, _>>()
        .map_err(|source| TrialError::Analysis {
            line: o.line,
            source,
        })?;
    Ok(LineResult {
        abs_xte_cm,
        est_lateral_cm: o.est_lateral_cm,
        line: o.line,
        stats,
        gps_stats,
        duration_s: t - o.start_s,
        terrain,
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::angle::diff_deg;
    use crate::calibrate::Calibration;
    use crate::geo::LatLon;
    use crate::math::Portable as _;

    fn paper_field(bearing_deg: f64) -> FieldPattern {
        let home = LatLon::new(36.94, 30.84).expect("valid");
        FieldPattern {
            bearing_deg,
            ..FieldPattern::paper(home)
        }
    }

    /// The steady heading bias the calibration leaves on a line of bearing `bearing_deg`:
    /// the simulated compass adds its deviation, the autopilot takes its correction off.
    fn residual_bias_deg(cfg: &TrialConfig, bearing_deg: f64) -> f64 {
        let reading = bearing_deg + cfg.sim.compass.deviation.deviation_deg(bearing_deg);
        diff_deg(cfg.autopilot.calibration.correct(reading), bearing_deg)
    }

    /// The physical ceiling of a line's max |XTE|: aiming at the target with a steady angle α
    /// bends the path by up to about L·sin(α)/e; α is the deadband plus the calibration's
    /// residual bias plus 1° for the compass's noise and lag. Added to it is the reach of
    /// everything else: the start up to one arrival radius off the line (the previous leg ended
    /// anywhere inside it) and 10 cm for the cross-slope slip, the bumps and the GPS noise.
    fn xte_ceiling_m(cfg: &TrialConfig, bearing_deg: f64) -> f64 {
        let crate::guide::Guidance::Paper(g) = cfg.autopilot.guidance else {
            panic!("the ceiling is for the paper's law");
        };
        let g = g.params;
        let alpha_deg = g.deadband_deg + residual_bias_deg(cfg, bearing_deg).abs() + 1.0;
        let bend = cfg.pattern.length_m * alpha_deg.to_radians().sin_p() / std::f64::consts::E;
        bend + g.arrival_radius_m + 0.10
    }

    fn check_consistent(cfg: &TrialConfig) -> TrialResult {
        let r = run_trial(cfg, |_| {}).expect("the trial runs");
        assert!(
            r.completed,
            "the field was not completed in {} s",
            r.duration_s
        );
        assert_eq!(r.lines.len() as u32, cfg.pattern.lines);
        assert_eq!(
            r.fault_ticks, 0,
            "no fault is expected on the default field"
        );
        for l in &r.lines {
            // Odd lines are driven along the bearing, even lines back.
            let bearing = if l.line % 2 == 1 {
                cfg.pattern.bearing_deg
            } else {
                cfg.pattern.bearing_deg + 180.0
            };
            let ceiling_cm = 100.0 * xte_ceiling_m(cfg, bearing);
            assert!(
                l.stats.max_xte_cm <= ceiling_cm,
                "line {}: max XTE {:.1} cm beyond the physical ceiling {:.1} cm",
                l.line,
                l.stats.max_xte_cm,
                ceiling_cm
            );
        }
        r
    }

    #[test]
    fn the_paper_field_completes_within_the_physical_ceiling() {
        let cfg = TrialConfig::new(paper_field(0.0));
        let r = check_consistent(&cfg);
        assert!(r.final_distance_to_target_m <= 0.2 + 0.05);
        // The 9.21° offset is the north pair's mean: on south–north lines the bias is small.
        assert!(residual_bias_deg(&cfg, 0.0).abs() < 0.5);
    }

    #[test]
    fn east_west_lines_with_the_single_offset_stay_within_their_larger_ceiling() {
        let cfg = TrialConfig::new(paper_field(90.0));
        // Table 1's deviation leaves about 5° at east and west after the 9.21° offset.
        let bias = residual_bias_deg(&cfg, 90.0)
            .abs()
            .max(residual_bias_deg(&cfg, 270.0).abs());
        assert!(bias > 2.5, "bias {bias}");
        let offset = check_consistent(&cfg);
        let five = check_consistent(&TrialConfig {
            autopilot: AutopilotConfig {
                calibration: Calibration::FiveCoefficient(cfg.sim.compass.deviation),
                ..cfg.autopilot
            },
            ..cfg.clone()
        });
        // The bias shows: the single offset bends east–west lines more.
        assert!(
            offset.mean_of_means_cm() > 1.5 * five.mean_of_means_cm(),
            "offset {:.1} cm, five-coefficient {:.1} cm",
            offset.mean_of_means_cm(),
            five.mean_of_means_cm()
        );
    }

    #[test]
    fn the_antenna_lever_arm_is_taken_off_every_fix() {
        // A mast 60 cm ahead of the axle and 20 cm right of the centre line.
        let mut cfg = TrialConfig::new(FieldPattern {
            lines: 3,
            ..paper_field(0.0)
        });
        cfg.sim.gps.lever_forward_m = 0.6;
        cfg.sim.gps.lever_right_m = 0.2;
        cfg.autopilot = AutopilotConfig::for_guidance(crate::guide::GuidanceKind::Tramline);
        cfg.autopilot.calibration = Calibration::FiveCoefficient(cfg.sim.compass.deviation);
        let blind = run_trial(&cfg, |_| {}).expect("runs");
        cfg.autopilot.gps_lever_forward_m = 0.6;
        cfg.autopilot.gps_lever_right_m = 0.2;
        let told = run_trial(&cfg, |_| {}).expect("runs");
        assert!(blind.completed && told.completed);
        // Not told, the robot puts the antenna on the line: its centre runs 20 cm to the left.
        assert!(
            blind.mean_of_means_cm() > 15.0,
            "{}",
            blind.mean_of_means_cm()
        );
        assert!(told.mean_of_means_cm() < 3.0, "{}", told.mean_of_means_cm());
    }

    #[test]
    fn a_stale_calibration_heals_by_itself() {
        // The paper's 9.21° offset on east–west lines leaves about 5° of bias.
        let mut cfg = TrialConfig::new(FieldPattern {
            lines: 4,
            ..paper_field(90.0)
        });
        cfg.autopilot = AutopilotConfig::for_guidance(crate::guide::GuidanceKind::Tramline);
        assert_eq!(cfg.autopilot.calibration, Calibration::PAPER);
        let learning = run_trial(&cfg, |_| {}).expect("runs");
        cfg.autopilot.compass_bias.enabled = false;
        let trusting = run_trial(&cfg, |_| {}).expect("runs");
        assert!(learning.completed && trusting.completed);
        let (l, t) = (learning.mean_of_means_cm(), trusting.mean_of_means_cm());
        assert!(l < 0.7 * t, "learning {l:.2} cm, trusting {t:.2} cm");
    }

    #[test]
    fn the_same_seed_gives_the_same_trial() {
        let cfg = TrialConfig {
            pattern: FieldPattern {
                lines: 2,
                ..paper_field(0.0)
            },
            ..TrialConfig::new(paper_field(0.0))
        };
        let a = run_trial(&cfg, |_| {}).expect("runs");
        let b = run_trial(&cfg, |_| {}).expect("runs");
        assert_eq!(a, b);
        let c = run_trial(&TrialConfig { seed: 2, ..cfg }, |_| {}).expect("runs");
        assert_ne!(a, c);
    }

    #[test]
    fn bad_trial_settings_are_named() {
        let cfg = TrialConfig {
            control_dt_s: f64::NAN,
            ..TrialConfig::new(paper_field(0.0))
        };
        let e = run_trial(&cfg, |_| {}).expect_err("NaN period");
        assert!(e.to_string().contains("control_dt_s"), "{e}");
    }
}
