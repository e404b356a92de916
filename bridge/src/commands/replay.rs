//! `tramline replay LOG.mcap`: the autopilot step re-run on the logged inputs.
//!
//! A fresh autopilot takes the logged state (`/autopilot/state`: the whole state first, then
//! the fields the run loop changed between steps), is stepped with every `/autopilot/input`,
//! and each output is compared with the logged `/autopilot/output` as JSON (serde_json with
//! `float_roundtrip`: equal text is equal bits). With `--guidance` (or `--speed`) the changed
//! autopilot is stepped instead: a sim log is re-run closed loop, the plant seeded as logged,
//! and the new XTE table printed beside the logged one. A field log's what-if drives the core
//! simulator's plant instead of the field: from the logged start pose, on the logged legs, fed
//! the plant's true pose plus the logged sensor errors (each fix's offset from the logged
//! estimate, along and across its heading; each reading's difference from the estimated
//! heading), once with the logged autopilot and once with the changed one, beside the logged
//! run's table; the open-loop comparison of the commands is printed too.

use anyhow::{Context as _, Result};
use serde::Serialize;
use tramline_core::angle::{wrap_180, wrap_360};
use tramline_core::autopilot::{
    Autopilot, AutopilotConfig, AutopilotInput, AutopilotOutput, AutopilotState,
};
use tramline_core::geo::{En, EnuFrame, LatLon};
use tramline_core::guide::GuidanceKind;
use tramline_core::kinematics::Pose;
use tramline_core::mission::Mission;
use tramline_core::sensors::{CompassReading, GpsFix};
use tramline_core::sim::{Plant, SimConfig, Terrain};
use tramline_core::trial::TrialConfig;

use crate::cli::ReplayArgs;
use crate::error::InputError;
use crate::flightlog::Topic;
use crate::flightlog::lines::Tick;
use crate::flightlog::read::LogFile;
use crate::report::Report;

/// The outcome of a replay.
#[derive(Debug, Clone, Serialize)]
pub struct Replay {
    /// Steps replayed.
    pub steps: u64,
    /// Steps whose output was identical to the logged one, bit for bit.
    pub identical: u64,
    /// The first step that differed: its index and time.
    pub first_difference: Option<(u64, f64)>,
    /// Steps whose wheel command differed.
    pub commands_differing: u64,
    /// Mean |Δ| of the wheel speeds over the steps, m/s.
    pub mean_abs_wheel_change_mps: f64,
    /// `/autopilot/state` messages applied.
    pub states: u64,
}

fn apply(ap: &mut Option<Autopilot>, msg: &serde_json::Value) -> Result<()> {
    let full = msg.get("full").and_then(serde_json::Value::as_bool) == Some(true);
    let fields = msg
        .get("fields")
        .cloned()
        .context("an /autopilot/state without fields")?;
    let next = match (full, ap.as_ref()) {
        (true, _) | (false, None) => fields,
        (false, Some(a)) => {
            let mut v = serde_json::to_value(a)?;
            if let (Some(o), Some(f)) = (v.as_object_mut(), fields.as_object()) {
                for (k, x) in f {
                    o.insert(k.clone(), x.clone());
                }
            }
            v
        }
    };
    *ap = Some(serde_json::from_value(next).context("the logged autopilot state does not load")?);
    Ok(())
}

/// Replays `log`; `change` (if any) replaces the configuration wherever the log sets it.
///
/// # Errors
///
/// A log without the autopilot's topics, or whose messages do not decode.
pub fn replay(
    log: &LogFile,
    change: Option<&dyn Fn(AutopilotConfig) -> AutopilotConfig>,
) -> Result<Replay> {
    let mut ap: Option<Autopilot> = None;
    let mut pending: Option<AutopilotOutput> = None;
    let mut r = Replay {
        steps: 0,
        identical: 0,
        first_difference: None,
        commands_differing: 0,
        mean_abs_wheel_change_mps: 0.0,
        states: 0,
    };
    let mut wheel_change = 0.0;
    for m in &log.messages {
        match Topic::from_name(&m.topic) {
            Some(Topic::AutopilotState) => {
                let v: serde_json::Value = serde_json::from_slice(&m.data)
                    .with_context(|| format!("/autopilot/state #{}", m.sequence))?;
                apply(&mut ap, &v)?;
                r.states += 1;
                if let (Some(f), Some(a)) = (change, ap.as_mut()) {
                    let touches = v.get("full").and_then(serde_json::Value::as_bool) == Some(true)
                        || v.get("fields").is_some_and(|x| {
                            x.get("config").is_some() || x.get("guidance").is_some()
                        });
                    if touches {
                        let c = f(*a.config());
                        a.set_config(c)
                            .map_err(|e| InputError::Arg(format!("the changed autopilot: {e}")))?;
                    }
                }
            }
            Some(Topic::AutopilotInput) => {
                let input: AutopilotInput = serde_json::from_slice(&m.data)
                    .with_context(|| format!("/autopilot/input #{}", m.sequence))?;
                let a = ap
                    .as_mut()
                    .context("the log has an /autopilot/input before any /autopilot/state")?;
                pending = Some(a.step(&input));
            }
            Some(Topic::AutopilotOutput) => {
                let Some(out) = pending.take() else { continue };
                let logged: AutopilotOutput = serde_json::from_slice(&m.data)
                    .with_context(|| format!("/autopilot/output #{}", m.sequence))?;
                let same = serde_json::to_vec(&out)? == m.data;
                if same {
                    r.identical += 1;
                } else if r.first_difference.is_none() {
                    r.first_difference = Some((r.steps, logged.time_s));
                }
                if out.wheels != logged.wheels {
                    r.commands_differing += 1;
                }
                wheel_change += (out.wheels.left_mps - logged.wheels.left_mps).abs()
                    + (out.wheels.right_mps - logged.wheels.right_mps).abs();
                r.steps += 1;
            }
            _ => {}
        }
    }
    if r.steps == 0 {
        anyhow::bail!("the log has no autopilot steps (/autopilot/input and /autopilot/output)");
    }
    r.mean_abs_wheel_change_mps = wheel_change / (2.0 * r.steps as f64);
    Ok(r)
}

/// The configuration `--guidance` and `--speed` make of `c` (arrival radius and, unless
/// given, the cruise speed kept).
pub fn changed(
    c: AutopilotConfig,
    kind: Option<GuidanceKind>,
    speed: Option<f64>,
) -> AutopilotConfig {
    let mut n = c;
    if let Some(k) = kind {
        n.guidance = AutopilotConfig::for_guidance(k)
            .guidance
            .with_cruise_speed(c.guidance.cruise_speed_mps())
            .with_arrival_radius(c.guidance.arrival_radius_m());
    }
    if let Some(v) = speed {
        n.guidance = n.guidance.with_cruise_speed(v);
    }
    n
}

/// `tramline replay`.
pub fn main(a: &ReplayArgs) -> Result<()> {
    let log = LogFile::read(&a.file)?;
    let kind = a
        .guidance
        .as_deref()
        .map(|g| {
            g.parse::<GuidanceKind>()
                .map_err(|e| InputError::Arg(format!("--guidance: {e}")))
        })
        .transpose()?;
    if let Some(v) = a.speed
        && !(v.is_finite() && v > 0.0)
    {
        return Err(InputError::Arg(format!("--speed must be a positive number, got {v}")).into());
    }
    if kind.is_none() && a.speed.is_none() {
        let r = replay(&log, None)?;
        if a.json {
            println!("{}", serde_json::to_string_pretty(&r)?);
        } else {
            println!(
                "bit-identical: {} of {} steps ({} logged states applied)",
                r.identical, r.steps, r.states
            );
        }
        if r.identical != r.steps {
            let (i, t) = r.first_difference.unwrap_or((0, 0.0));
            anyhow::bail!(
                "the replay differs from the log: {} of {} steps differ, the first at step {i} (t = {t} s)",
                r.steps - r.identical,
                r.steps
            );
        }
        return Ok(());
    }
    let change = move |c: AutopilotConfig| changed(c, kind, a.speed);
    let open = replay(&log, Some(&change))?;
    let conf = log.configuration()?;
    if conf.get("kind").and_then(serde_json::Value::as_str) == Some("sim") {
        let logged_cfg: TrialConfig = serde_json::from_value(
            conf.get("trial")
                .cloned()
                .context("the sim log's configuration has no trial")?,
        )
        .context("the sim log's trial configuration")?;
        let mut cfg = logged_cfg.clone();
        cfg.autopilot = change(cfg.autopilot);
        cfg.autopilot
            .validate()
            .map_err(|e| InputError::Arg(format!("the changed autopilot: {e}")))?;
        let (result, _) = crate::commands::sim::run(&cfg, false)?;
        let new = Report::from_trial(serde_json::to_value(&cfg)?, &result);
        let old = crate::commands::report::from_log(&log)?.report;
        if a.json {
            println!(
                "{}",
                serde_json::to_string_pretty(&serde_json::json!({
                    "open_loop": open, "logged": old, "replayed": new
                }))?
            );
            return Ok(());
        }
        println!(
            "what would have happened: {} guidance at {} m/s (logged: {} at {} m/s), closed loop on the logged trial (seed {}, same terrain)",
            cfg.autopilot.guidance.kind().name(),
            cfg.autopilot.guidance.cruise_speed_mps(),
            logged_cfg.autopilot.guidance.kind().name(),
            logged_cfg.autopilot.guidance.cruise_speed_mps(),
            cfg.seed
        );
        print!("{}", new.table());
        println!(
            "mean of means: logged {:.2} cm, replayed {:.2} cm; max XTE: logged {:.2} cm, replayed {:.2} cm",
            old.summary.mean_of_means_cm,
            new.summary.mean_of_means_cm,
            old.summary.max_xte_cm,
            new.summary.max_xte_cm
        );
        println!(
            "open loop on the logged inputs: {} of {} steps command other wheel speeds (mean |Δ| {:.3} m/s)",
            open.commands_differing, open.steps, open.mean_abs_wheel_change_mps
        );
    } else {
        let w = field_what_if(&log, &change)?;
        if a.json {
            println!(
                "{}",
                serde_json::to_string_pretty(&serde_json::json!({
                    "open_loop": open, "what_if": w
                }))?
            );
            return Ok(());
        }
        let (lc, cc) = (&w.logged_config.guidance, &w.changed_config.guidance);
        println!("the logged run (XTE of its GPS fixes):");
        print!("{}", w.logged.table());
        println!(
            "\nwhat-if (simulated plant): the core simulator's plant from the logged start pose ({:.2} m E, {:.2} m N, heading {:.1}°) on the logged legs, fed its true pose plus the logged GPS and compass errors ({} ticks, relative to the logged estimate)",
            w.start.position.east_m, w.start.position.north_m, w.start.heading_deg, w.logged_ticks
        );
        println!(
            "what-if (simulated plant), the logged autopilot: {} guidance at {} m/s",
            lc.kind().name(),
            lc.cruise_speed_mps()
        );
        print!("{}", w.simulated_logged.table());
        println!(
            "\nwhat-if (simulated plant), the changed autopilot: {} guidance at {} m/s",
            cc.kind().name(),
            cc.cruise_speed_mps()
        );
        print!("{}", w.simulated_changed.table());
        let s = |r: &Report| (r.summary.mean_of_means_cm, r.summary.max_xte_cm);
        let (l, sl, sc) = (
            s(&w.logged),
            s(&w.simulated_logged),
            s(&w.simulated_changed),
        );
        println!(
            "\nmean of means: logged run {:.2} cm; what-if (simulated plant): logged autopilot {:.2} cm, changed {:.2} cm",
            l.0, sl.0, sc.0
        );
        println!(
            "max XTE: logged run {:.2} cm; what-if (simulated plant): logged autopilot {:.2} cm, changed {:.2} cm",
            l.1, sl.1, sc.1
        );
        println!(
            "open loop on the logged inputs: {} of {} steps command other wheel speeds (mean |Δ| {:.3} m/s)",
            open.commands_differing, open.steps, open.mean_abs_wheel_change_mps
        );
    }
    Ok(())
}

/// A logged tick's sensor errors, relative to the logged estimate: what the what-if adds to
/// the simulated plant's true pose.
#[derive(Debug, Clone, Copy, PartialEq)]
struct Errors {
    /// The fix: its offset from the estimated position along and across the estimated
    /// heading (metres forward, metres right), quality, HDOP and σ; `None`: no fix that tick.
    gps: Option<(f64, f64, GpsFix)>,
    /// The reading: its difference from the estimated heading (degrees, as read, before the
    /// calibration), valid and warning flags; `None`: no reading that tick.
    compass: Option<(f64, CompassReading)>,
}

/// What a field log gives the what-if.
#[derive(Debug, Clone)]
struct FieldRun {
    /// The logged legs (lines numbered as `tramline report` numbers them).
    mission: Mission,
    /// The autopilot's configuration when the mission started.
    config: AutopilotConfig,
    /// The estimate when the mission started: the plant's start pose (local frame of the
    /// mission's start).
    start: Pose,
    /// The control period, seconds (the median of the logged steps').
    dt_s: f64,
    /// The logged run's time from its start to its end (or the log's), seconds.
    duration_s: f64,
    /// Every logged tick's errors from the start on.
    errors: Vec<Errors>,
    /// True when the lines are the paper's field.
    paper_field: bool,
}

#[derive(serde::Deserialize)]
struct EstimateMsg {
    time_s: f64,
    position: LatLon,
}

/// Reads what the what-if of a field log needs: the legs, the configuration, the start pose
/// and the error series.
fn field_run(log: &LogFile, from: &crate::commands::report::FromLog) -> Result<FieldRun> {
    let inputs: Vec<AutopilotInput> = log.decode("/autopilot/input")?;
    let outputs: Vec<AutopilotOutput> = log.decode("/autopilot/output")?;
    let estimates: std::collections::HashMap<u64, LatLon> = log
        .decode::<EstimateMsg>("/nav/estimate")?
        .into_iter()
        .map(|e| (e.time_s.to_bits(), e.position))
        .collect();
    let frame = EnuFrame::new(from.mission.start())?;
    // The mission starts at the first step on a leg with an estimate.
    let first = outputs
        .iter()
        .position(|o| {
            matches!(
                o.state,
                AutopilotState::Rotate | AutopilotState::Drive | AutopilotState::Arrived
            ) && o.estimate.is_some()
                && estimates.contains_key(&o.time_s.to_bits())
        })
        .context("the log has no step on a leg with an estimate: no mission was driven")?;
    let t0 = outputs[first].time_s;
    let end = outputs[first..]
        .iter()
        .position(|o| o.state == AutopilotState::Done)
        .map_or(outputs.len() - 1, |k| first + k);
    // The configuration in force at the start: the logged states up to it.
    let mut ap: Option<Autopilot> = None;
    for m in log
        .messages
        .iter()
        .filter(|m| m.topic == "/autopilot/state")
    {
        let v: serde_json::Value = serde_json::from_slice(&m.data)
            .with_context(|| format!("/autopilot/state #{}", m.sequence))?;
        if v.get("time_s")
            .and_then(serde_json::Value::as_f64)
            .unwrap_or(0.0)
            > t0
        {
            break;
        }
        apply(&mut ap, &v)?;
    }
    let config = *ap
        .as_ref()
        .context("the log has no /autopilot/state before its mission started")?
        .config();
    let mut errors = Vec::with_capacity(end + 1 - first);
    let mut est: Option<(En, f64)> = None;
    let mut steps = Vec::with_capacity(end + 1 - first);
    for (i, o) in outputs.iter().enumerate().take(end + 1).skip(first) {
        if let (Some(e), Some(p)) = (o.estimate, estimates.get(&o.time_s.to_bits())) {
            est = Some((frame.to_local(*p), e.heading_deg));
        }
        let Some((p, h)) = est else { continue };
        let input = inputs.get(i).filter(|x| x.time_s == o.time_s);
        let (s, c) = (h.to_radians().sin(), h.to_radians().cos());
        let gps = input.and_then(|x| x.gps).map(|f| {
            let d = if f.quality.is_measurement() {
                let q = frame.to_local(f.position);
                (q.east_m - p.east_m, q.north_m - p.north_m)
            } else {
                (0.0, 0.0)
            };
            (d.0 * s + d.1 * c, d.0 * c - d.1 * s, f)
        });
        let compass = input
            .and_then(|x| x.compass)
            .map(|r| (wrap_180(r.heading_deg - h), r));
        errors.push(Errors { gps, compass });
        steps.push(o.time_s);
    }
    let (position, heading_deg) = est
        .map(|_| {
            let o = &outputs[first];
            let p = estimates[&o.time_s.to_bits()];
            (frame.to_local(p), o.estimate.map_or(0.0, |e| e.heading_deg))
        })
        .context("no estimate at the mission's start")?;
    let mut dts: Vec<f64> = steps.windows(2).map(|w| w[1] - w[0]).collect();
    dts.sort_by(f64::total_cmp);
    let dt_s = dts
        .get(dts.len() / 2)
        .copied()
        .unwrap_or(0.1)
        .clamp(0.01, 1.0);
    let driven: Vec<(En, En)> = from
        .mission
        .legs()
        .iter()
        .filter(|l| l.line.is_some())
        .map(|l| (frame.to_local(l.from), frame.to_local(l.to)))
        .collect();
    Ok(FieldRun {
        mission: from.mission.clone(),
        config,
        start: Pose {
            position,
            heading_deg: wrap_360(heading_deg),
        },
        dt_s,
        duration_s: outputs[end].time_s - t0,
        errors,
        paper_field: crate::commands::report::is_paper_field(&driven),
    })
}

/// The seed of the what-if plant's ground (its smooth terrain's disturbances).
pub const WHAT_IF_SEED: u64 = 1;

/// The what-if of a field run with autopilot `config`: the core simulator's plant from the
/// logged start pose, driven by a fresh autopilot on the logged legs, fed the plant's true
/// pose plus the logged errors (repeated from the start when the what-if outlasts the log).
/// XTE is the plant's true track's.
fn what_if(run: &FieldRun, config: AutopilotConfig) -> Result<Report> {
    let mut ap = Autopilot::new(config, run.mission.clone())
        .map_err(|e| InputError::Arg(format!("the changed autopilot: {e}")))?;
    let frame = *ap.frame();
    let mut plant = Plant::new(&SimConfig::paper(), frame, run.start, WHAT_IF_SEED)?;
    plant.set_terrain(Terrain::Smooth);
    // Twice the logged run and two minutes more: a slower law still finishes.
    let limit_s = 2.0 * run.duration_s + 120.0;
    let mut ticks = Vec::with_capacity(run.errors.len());
    let mut k: u64 = 0;
    loop {
        let t = k as f64 * run.dt_s;
        let e = run.errors[usize::try_from(k).unwrap_or(0) % run.errors.len()];
        let truth = plant.truth();
        let h = truth.heading_deg.to_radians();
        let gps = e.gps.map(|(fwd, right, f)| {
            let p = En::new(
                truth.position.east_m + fwd * h.sin() + right * h.cos(),
                truth.position.north_m + fwd * h.cos() - right * h.sin(),
            );
            GpsFix {
                position: frame.to_geodetic(p),
                ..f
            }
        });
        let compass = e.compass.map(|(d, r)| CompassReading {
            heading_deg: wrap_360(truth.heading_deg + d),
            ..r
        });
        let out = ap.step(&AutopilotInput {
            time_s: t,
            gps,
            compass,
        });
        let leg = ap.current_leg_local().map(|(a, b, _)| (a, b));
        ticks.push(Tick {
            time_s: t,
            position: truth.position,
            gps: gps
                .filter(|f| f.quality.is_measurement())
                .map(|f| frame.to_local(f.position)),
            state: out.state,
            leg_index: out.leg_index,
            line: out.line,
            leg,
            fault: out.fault.is_some(),
        });
        if out.state == AutopilotState::Done || t >= limit_s {
            break;
        }
        k += 1;
        plant.advance(k as f64 * run.dt_s, out.wheels.speeds())?;
    }
    let result = crate::flightlog::lines::result_with(&ticks, |_| Terrain::Smooth, false)?;
    let mut report = Report::from_trial(
        serde_json::json!({
            "kind": "what-if",
            "autopilot": config,
            "plant": "tramline_core::sim::SimConfig::paper()",
            "seed": WHAT_IF_SEED,
            "start": run.start,
            "logged_ticks": run.errors.len(),
        }),
        &result,
    )
    .what_if(run.paper_field);
    for l in &mut report.lines {
        l.terrain = None;
        l.gps = None;
    }
    report.summary.gps_mean_of_means_cm = None;
    Ok(report)
}

/// The what-if of a field log: the logged run's report, and the simulated plant's with the
/// logged autopilot and with the changed one.
#[derive(Debug, Clone, Serialize)]
pub struct FieldWhatIf {
    /// The logged run's report (XTE of its GPS fixes).
    pub logged: Report,
    /// The simulated plant driven by the logged autopilot: how far the simulation is from
    /// the field.
    pub simulated_logged: Report,
    /// The simulated plant driven by the changed autopilot.
    pub simulated_changed: Report,
    /// The plant's start pose (the logged estimate when the mission started).
    pub start: Pose,
    /// Logged ticks whose errors fed the plant.
    pub logged_ticks: usize,
    /// The logged autopilot's configuration.
    pub logged_config: AutopilotConfig,
    /// The changed one.
    pub changed_config: AutopilotConfig,
}

/// The closed-loop what-if of field log `log` with the autopilot `change` makes of the
/// logged one.
///
/// # Errors
///
/// A log without a driven mission, its configuration or estimates; a changed configuration
/// the autopilot refuses.
pub fn field_what_if(
    log: &LogFile,
    change: &dyn Fn(AutopilotConfig) -> AutopilotConfig,
) -> Result<FieldWhatIf> {
    let from = crate::commands::report::from_log(log)?;
    let run = field_run(log, &from)?;
    let changed_config = change(run.config);
    changed_config
        .validate()
        .map_err(|e| InputError::Arg(format!("the changed autopilot: {e}")))?;
    Ok(FieldWhatIf {
        logged: from.report,
        simulated_logged: what_if(&run, run.config)?,
        simulated_changed: what_if(&run, changed_config)?,
        start: run.start,
        logged_ticks: run.errors.len(),
        logged_config: run.config,
        changed_config,
    })
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used)]

    use super::*;
    use tramline_core::mission::FieldPattern;
    use tramline_core::trial::Direct;

    /// A two-line sim log (its configuration says `sim`, but the what-if reads only what a
    /// field log has too: the legs, the states, inputs, outputs and estimates).
    fn sim_log(dir: &std::path::Path) -> (LogFile, f64) {
        let home = LatLon::new(36.94, 30.84).unwrap();
        let mut pattern = FieldPattern::paper(home);
        pattern.lines = 2;
        pattern.length_m = 10.0;
        let cfg = TrialConfig::new(pattern);
        let path = dir.join("flight.mcap");
        let log = crate::commands::sim::start_log(&path, &cfg).unwrap();
        let (result, _) =
            crate::commands::sim::run_logged(&cfg, &mut Direct, false, &log.handle()).unwrap();
        log.finish().unwrap();
        (LogFile::read(&path).unwrap(), result.mean_of_means_cm())
    }

    #[test]
    fn the_what_if_drives_the_logged_legs_closed_loop_with_the_logged_errors() {
        let dir = tempfile::tempdir().unwrap();
        let (log, logged_mean_cm) = sim_log(dir.path());
        let stanley = |c: AutopilotConfig| changed(c, Some(GuidanceKind::Stanley), None);
        let w = field_what_if(&log, &stanley).unwrap();
        assert!(w.logged_ticks > 100, "{} ticks", w.logged_ticks);
        for r in [&w.simulated_logged, &w.simulated_changed] {
            assert!(r.summary.completed);
            assert_eq!(r.lines.iter().map(|l| l.line).collect::<Vec<_>>(), [1, 2]);
            assert_eq!(r.measured, Some(crate::report::Measured::WhatIf));
        }
        // The simulated plant with the logged law and the logged errors drives about as the
        // logged run did (the same plant model, other ground disturbances): within 3 cm.
        let sim = w.simulated_logged.summary.mean_of_means_cm;
        assert!(
            (sim - logged_mean_cm).abs() < 3.0,
            "logged {logged_mean_cm:.2} cm, what-if with the logged law {sim:.2} cm"
        );
        // Another law drives another track.
        assert_eq!(
            w.changed_config.guidance.kind(),
            GuidanceKind::Stanley,
            "{:?}",
            w.changed_config
        );
        assert_ne!(
            w.simulated_changed.summary.mean_of_means_cm, sim,
            "stanley drove the very same track"
        );
        // Lines of 10 m are not the paper's field: no paper columns.
        assert!(w.simulated_changed.summary.paper.is_none());
        assert!(w.simulated_changed.table().contains("what-if"));
    }

    #[test]
    fn a_log_without_a_driven_mission_is_refused_by_name() {
        let dir = tempfile::tempdir().unwrap();
        let (mut log, _) = sim_log(dir.path());
        log.messages.retain(|m| m.topic != "/nav/estimate");
        let same = |c: AutopilotConfig| c;
        let e = field_what_if(&log, &same).unwrap_err();
        assert!(format!("{e:#}").contains("no mission was driven"), "{e:#}");
    }
}
