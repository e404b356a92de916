//! `tramline replay LOG.mcap`: the autopilot step re-run on the logged inputs.
//!
//! A fresh mission runner takes the logged state (`/autopilot/state`: the whole state first,
//! then the fields the vehicle changed between steps), is stepped with every
//! `/autopilot/input`, and each output is compared with the logged `/autopilot/output` as JSON
//! (serde_json with `float_roundtrip`: equal text is equal bits). With `--guidance` (or
//! `--speed`) the changed autopilot is stepped instead: a sim log is re-run closed loop, the plant seeded as logged,
//! and the new XTE table printed beside the logged one. A field log's what-if drives the core
//! simulator's plant instead of the field: from the logged start pose, on the logged legs, fed
//! the plant's true pose plus the logged sensor errors (each fix's offset from the logged
//! estimate, along and across its heading; each reading's difference from the estimated
//! heading), once with the logged autopilot and once with the changed one, beside the logged
//! run's table; the open-loop comparison of the commands is printed too.

use anyhow::{Context as _, Result};
use serde::Serialize;
use tramline_core::angle::{wrap_180, wrap_360};
use tramline_core::autopilot::{AutopilotConfig, AutopilotInput, AutopilotOutput, AutopilotState};
use tramline_core::calibrate::{FiveCoefficient, HeadingAzimuth, difference_deg, fit_deviation};
use tramline_core::geo::{En, EnuFrame, LatLon, distance_m};
use tramline_core::guide::GuidanceKind;
use tramline_core::kinematics::Pose;
use tramline_core::mission::Mission;
use tramline_core::runner::{Directive, MissionRunner, Route, RunnerConfig, RunnerInput};
use tramline_core::sensors::{CompassReading, GpsFix};
use tramline_core::sim::{Plant, SimConfig, Terrain};
use tramline_core::trial::{LineBook, LineTick, TrialConfig};

use crate::cli::ReplayArgs;
use tramline_bridge::error::InputError;
use tramline_bridge::flightlog::Topic;
use tramline_bridge::flightlog::read::LogFile;
use tramline_bridge::mavlink::mission::Item;
use tramline_bridge::report::Report;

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

fn apply(ap: &mut Option<MissionRunner>, msg: &serde_json::Value) -> Result<()> {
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

/// The mission runner as the log's first `/autopilot/state` gives it (`None` without one).
///
/// # Errors
///
/// A state that does not decode.
pub fn first_state(log: &LogFile) -> Result<Option<MissionRunner>> {
    let Some(m) = log
        .messages
        .iter()
        .find(|m| m.topic == Topic::AutopilotState.name())
    else {
        return Ok(None);
    };
    let v: serde_json::Value = serde_json::from_slice(&m.data)
        .with_context(|| format!("/autopilot/state #{}", m.sequence))?;
    let mut r = None;
    apply(&mut r, &v)?;
    Ok(r)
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
    let mut ap: Option<MissionRunner> = None;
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
                        let c = *a.config();
                        a.set_config(RunnerConfig {
                            autopilot: f(c.autopilot),
                            ..c
                        })
                        .map_err(|e| InputError::Arg(format!("the changed autopilot: {e}")))?;
                    }
                }
            }
            Some(Topic::AutopilotInput) => {
                let input: RunnerInput = serde_json::from_slice(&m.data)
                    .with_context(|| format!("/autopilot/input #{}", m.sequence))?;
                let a = ap
                    .as_mut()
                    .context("the log has an /autopilot/input before any /autopilot/state")?;
                pending = Some(a.step(&input).autopilot);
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
        if a.out.is_some() {
            return Err(InputError::Arg(
                "--out writes a what-if: give the change with --guidance or --speed".into(),
            )
            .into());
        }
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
    let sim_log = conf.get("kind").and_then(serde_json::Value::as_str) == Some("sim");
    if sim_log && a.out.is_some() {
        return Err(InputError::Arg(
            "--out is for a field log's what-if; a sim log is re-run as a trial: run `tramline sim` with the changed options and its --out instead".into(),
        )
        .into());
    }
    if sim_log {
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
        let ground = match a.ground {
            crate::cli::GroundArg::Rough => Terrain::Rough,
            crate::cli::GroundArg::Smooth => Terrain::Smooth,
        };
        let w = field_what_if(&log, &change, a.grounds, ground)?;
        if let Some(dir) = &a.out {
            write_what_if(dir, &w, &a.file)?;
            eprintln!(
                "tramline replay: wrote {} and {}",
                dir.join("whatif.png").display(),
                dir.join("whatif.json").display()
            );
        }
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
        let d = &w.compass_error;
        println!(
            "\nwhat-if (simulated plant): the core simulator's plant on {}, from the logged start pose ({:.2} m E, {:.2} m N, heading {:.1}°), {}, fed its true pose plus the logged GPS and compass noise ({} ticks) and the compass error {}",
            ground_name(w.ground),
            w.start.position.east_m,
            w.start.position.north_m,
            w.start.heading_deg,
            if w.executor {
                "the logged AUTO mission run through tramline run's mission executor"
            } else {
                "the logged legs"
            },
            w.logged_ticks,
            if d.samples > 0 {
                format!(
                    "δ(θ) = {:.2}° {:+.2}° sin θ {:+.2}° cos θ {:+.2}° sin 2θ {:+.2}° cos 2θ fitted to the GPS course over {} straight-driving ticks (RMS {:.2}°)",
                    d.deviation.a_deg,
                    d.deviation.b_deg,
                    d.deviation.c_deg,
                    d.deviation.d_deg,
                    d.deviation.e_deg,
                    d.samples,
                    d.rms_deg
                )
            } else {
                format!(
                    "{:.2}° (the reading minus the estimate: too little straight driving to fit it to the GPS course)",
                    d.deviation.a_deg
                )
            }
        );
        println!(
            "what-if (simulated plant), the logged autopilot: {} guidance at {} m/s (ground 1 of {})",
            lc.kind().name(),
            lc.cruise_speed_mps(),
            w.grounds.len()
        );
        print!("{}", w.simulated_logged.table());
        println!(
            "\nwhat-if (simulated plant), the changed autopilot: {} guidance at {} m/s (ground 1 of {})",
            cc.kind().name(),
            cc.cruise_speed_mps(),
            w.grounds.len()
        );
        print!("{}", w.simulated_changed.table());
        let s = |r: &Report| (r.summary.mean_of_means_cm, r.summary.max_xte_cm);
        let (l, sl, sc) = (
            s(&w.logged),
            s(&w.simulated_logged),
            s(&w.simulated_changed),
        );
        println!(
            "\nmean of means: logged run {:.2} cm; what-if (simulated plant, ground 1): logged autopilot {:.2} cm, changed {:.2} cm",
            l.0, sl.0, sc.0
        );
        println!(
            "max XTE: logged run {:.2} cm; what-if (simulated plant, ground 1): logged autopilot {:.2} cm, changed {:.2} cm",
            l.1, sl.1, sc.1
        );
        let (ls, cs) = (&w.logged_spread, &w.changed_spread);
        println!(
            "over {} grounds, mean of means: logged autopilot {:.2} ± {:.2} cm ({:.2}–{:.2}), changed {:.2} ± {:.2} cm ({:.2}–{:.2}); the changed autopilot lower on {} of {}",
            w.grounds.len(),
            ls.mean,
            ls.sd,
            ls.min,
            ls.max,
            cs.mean,
            cs.sd,
            cs.min,
            cs.max,
            w.changed_better,
            w.grounds.len()
        );
        let z = if ls.sd > 0.0 {
            format!(", {:+.1} SD from their mean", (l.0 - ls.mean) / ls.sd)
        } else {
            String::new()
        };
        println!(
            "the logged run's {:.2} cm against the what-if with the logged autopilot: {}{z}",
            l.0,
            if (ls.min..=ls.max).contains(&l.0) {
                "within the grounds' range"
            } else {
                "outside the grounds' range"
            }
        );
        println!(
            "open loop on the logged inputs: {} of {} steps command other wheel speeds (mean |Δ| {:.3} m/s)",
            open.commands_differing, open.steps, open.mean_abs_wheel_change_mps
        );
    }
    Ok(())
}

/// Writes `whatif.json` and `whatif.png` of `w` into `dir` (each to a temporary name, then
/// renamed: no half-written file is left).
fn write_what_if(dir: &std::path::Path, w: &FieldWhatIf, log: &std::path::Path) -> Result<()> {
    std::fs::create_dir_all(dir).with_context(|| format!("creating {}", dir.display()))?;
    tramline_bridge::tracks::write_atomic(
        &dir.join("whatif.json"),
        &serde_json::to_vec_pretty(w).context("the what-if as JSON")?,
    )?;
    let name = log.file_name().map_or_else(
        || log.display().to_string(),
        |n| n.to_string_lossy().into_owned(),
    );
    tramline_bridge::plot::render_what_if(
        &dir.join("whatif.png"),
        &format!(
            "What-if of {name}: logged run {:.2} cm; over {} grounds {:.2} ± {:.2} cm ({}) and {:.2} ± {:.2} cm ({})",
            w.logged.summary.mean_of_means_cm,
            w.grounds.len(),
            w.logged_spread.mean,
            w.logged_spread.sd,
            w.logged_config.guidance.kind().name(),
            w.changed_spread.mean,
            w.changed_spread.sd,
            w.changed_config.guidance.kind().name(),
        ),
        &w.plot,
    )?;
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
    /// The mission the run loop executed in AUTO, when the log has one (`None`: the logged
    /// legs are driven by the core autopilot instead).
    auto: Option<AutoMission>,
    /// The compass's error as a function of the true heading.
    compass_error: CompassError,
}

/// The compass's slow error as the what-if gives it to the plant's compass: its deviation
/// from the true heading, fitted to the GPS track's course where the robot drove straight.
#[derive(Debug, Clone, Copy, Serialize)]
pub struct CompassError {
    /// `δ(θ)`: what the compass adds to the true heading `θ`, as read (before the calibration).
    pub deviation: FiveCoefficient,
    /// Straight-driving samples the fit used (0: too few, and `deviation` is the mean reading
    /// minus the estimate, the calibration's view).
    pub samples: usize,
    /// The RMS of the samples about the fit, degrees (the course's own noise included).
    pub rms_deg: f64,
}

/// Least forward speed of both wheels for a straight-driving sample, m/s.
const STRAIGHT_MIN_SPEED_MPS: f64 = 0.3;
/// Largest estimated yaw rate for a straight-driving sample, °/s.
const STRAIGHT_MAX_YAW_DPS: f64 = 5.0;
/// Half the baseline of the GPS course, ticks (±0.3 s at 10 Hz: a 2 m headland has a few).
const COURSE_HALF_TICKS: usize = 3;
/// The shortest baseline of a GPS course, metres (2 cm of RTK noise: about 2°).
const COURSE_MIN_M: f64 = 0.4;
/// Fewer straight-driving samples than this and the course is not used.
const COURSE_MIN_SAMPLES: usize = 10;
/// Half the window of the high-pass filter on the logged errors, ticks (±1 s at 10 Hz).
const HIGH_PASS_HALF_TICKS: usize = 10;

/// The compass's slow error: the readings against the GPS track's course over ±0.3 s
/// ([`COURSE_HALF_TICKS`]) wherever the robot drove straight for that long, fitted by [`fit_deviation`] (as many
/// terms of the 5-coefficient model as the driven directions determine). The logged estimate
/// cannot give it: the estimate follows the compass, and its heading carries the same error
/// (which is why the logged reading minus the estimate is about the calibration offset
/// everywhere). Too few samples: the mean of the reading minus the estimate.
fn compass_error(track: &[(Option<En>, Option<f64>, bool)], errors: &[Errors]) -> CompassError {
    let k = COURSE_HALF_TICKS;
    let mut samples = Vec::new();
    for i in k..track.len().saturating_sub(k) {
        let (Some(a), Some(b), Some(reading)) = (track[i - k].0, track[i + k].0, track[i].1) else {
            continue;
        };
        if !track[i - k..=i + k].iter().all(|t| t.2) || distance_m(a, b) < COURSE_MIN_M {
            continue;
        }
        let course = wrap_360(
            (b.east_m - a.east_m)
                .atan2(b.north_m - a.north_m)
                .to_degrees(),
        );
        if let Ok(s) = HeadingAzimuth::new(reading, course) {
            samples.push(s);
        }
    }
    if samples.len() >= COURSE_MIN_SAMPLES
        && let Ok(deviation) = fit_deviation(&samples)
    {
        let rms_deg = (samples
            .iter()
            .map(|s| (difference_deg(*s) - deviation.deviation_deg(s.azimuth_deg)).powi(2))
            .sum::<f64>()
            / samples.len() as f64)
            .sqrt();
        return CompassError {
            deviation,
            samples: samples.len(),
            rms_deg,
        };
    }
    let d: Vec<f64> = errors
        .iter()
        .filter_map(|e| e.compass.map(|c| c.0))
        .collect();
    let a_deg = if d.is_empty() {
        0.0
    } else {
        d.iter().sum::<f64>() / d.len() as f64
    };
    let rms_deg =
        (d.iter().map(|x| (x - a_deg).powi(2)).sum::<f64>() / d.len().max(1) as f64).sqrt();
    CompassError {
        deviation: FiveCoefficient {
            a_deg,
            ..FiveCoefficient::default()
        },
        samples: 0,
        rms_deg,
    }
}

/// Keeps only the quick part of the logged errors: each minus its mean over ±1 s. What is
/// slow in "fix minus estimate" and "reading minus estimate" is mostly the estimate's own
/// error (its heading follows the compass's bias, its position drifts with it until a fix
/// pulls it back), which the what-if's own estimate makes again from the compass error it is
/// given; the receiver's and the compass's noise are quick.
fn high_pass(errors: &mut [Errors]) {
    let k = HIGH_PASS_HALF_TICKS;
    let n = errors.len();
    let mean = |f: &dyn Fn(&Errors) -> Option<f64>, i: usize| {
        let (sum, count) = errors[i.saturating_sub(k)..(i + k + 1).min(n)]
            .iter()
            .filter_map(f)
            .fold((0.0, 0usize), |(s, c), x| (s + x, c + 1));
        sum / count.max(1) as f64
    };
    let fwd = |e: &Errors| e.gps.filter(|g| g.2.quality.is_measurement()).map(|g| g.0);
    let right = |e: &Errors| e.gps.filter(|g| g.2.quality.is_measurement()).map(|g| g.1);
    let cmp = |e: &Errors| e.compass.map(|c| c.0);
    let means: Vec<(f64, f64, f64)> = (0..n)
        .map(|i| (mean(&fwd, i), mean(&right, i), mean(&cmp, i)))
        .collect();
    for (e, (f, r, c)) in errors.iter_mut().zip(means) {
        if let Some(g) = e.gps.as_mut()
            && g.2.quality.is_measurement()
        {
            g.0 -= f;
            g.1 -= r;
        }
        if let Some(x) = e.compass.as_mut() {
            x.0 -= c;
        }
    }
}

/// What `tramline run` executed in AUTO, as logged when the vehicle entered it: the what-if
/// runs the same mission runner ([`MissionRunner`]) on the same items, so each waypoint is its own leg
/// from the last target, with the run loop's arrival radii and final approach.
#[derive(Debug, Clone)]
struct AutoMission {
    /// The stored mission (`/mission`), item 0 home.
    items: Vec<Item>,
    /// Home (for RTL items).
    home: LatLon,
    /// The item AUTO started at.
    current: u16,
    /// `TL_APPROACH`, metres.
    approach_m: f64,
}

#[derive(serde::Deserialize)]
struct MissionMsg {
    time_s: f64,
    home: LatLon,
    current: u16,
    items: Vec<Item>,
}

#[derive(serde::Deserialize)]
struct EventMsg {
    time_s: f64,
    kind: String,
    to: String,
}

#[derive(serde::Deserialize)]
struct ParamsMsg {
    time_s: f64,
    values: std::collections::HashMap<String, f64>,
}

/// The AUTO the what-if starts from: the time the vehicle first entered AUTO with a stored
/// mission, and that mission; `None` when the log has none (a mission driven in GUIDED, a log
/// written before `/mission` was recorded).
fn auto_mission(log: &LogFile) -> Result<Option<(f64, AutoMission)>> {
    let missions: Vec<MissionMsg> = log.decode("/mission")?;
    let events: Vec<EventMsg> = log.decode("/vehicle/event")?;
    let params: Vec<ParamsMsg> = log.decode("/params")?;
    for e in events.iter().filter(|e| e.kind == "mode" && e.to == "AUTO") {
        let Some(m) = missions.iter().rev().find(|m| m.time_s <= e.time_s) else {
            continue;
        };
        if m.items.len() < 2 {
            continue;
        }
        let approach_m = params
            .iter()
            .rev()
            .find(|p| p.time_s <= e.time_s)
            .and_then(|p| p.values.get("TL_APPROACH").copied())
            .filter(|v| v.is_finite() && *v >= 0.0)
            .unwrap_or(tramline_core::runner::DEFAULT_APPROACH_M);
        return Ok(Some((
            e.time_s,
            AutoMission {
                items: m.items.clone(),
                home: m.home,
                current: m.current,
                approach_m,
            },
        )));
    }
    Ok(None)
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
    let auto = auto_mission(log)?;
    // The mission starts when the vehicle entered AUTO, or else at the first step on a leg;
    // at a step with an estimate.
    let first = outputs
        .iter()
        .position(|o| {
            let started = match &auto {
                // The mode event is stamped with the step it was seen after.
                Some((t, _)) => o.time_s >= t - 1e-6,
                None => matches!(
                    o.state,
                    AutopilotState::Rotate | AutopilotState::Drive | AutopilotState::Arrived
                ),
            };
            started && o.estimate.is_some() && estimates.contains_key(&o.time_s.to_bits())
        })
        .context("the log has no step on a leg with an estimate: no mission was driven")?;
    let t0 = outputs[first].time_s;
    let end = outputs[first..]
        .iter()
        .position(|o| o.state == AutopilotState::Done)
        .map_or(outputs.len() - 1, |k| first + k);
    // The configuration in force at the start: the logged states up to it.
    let mut ap: Option<MissionRunner> = None;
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
    let config = ap
        .as_ref()
        .context("the log has no /autopilot/state before its mission started")?
        .config()
        .autopilot;
    let mut errors = Vec::with_capacity(end + 1 - first);
    let mut est: Option<(En, f64)> = None;
    let mut steps = Vec::with_capacity(end + 1 - first);
    // Per kept tick: the fix (local), the raw reading, and whether the robot drove straight.
    let mut track: Vec<(Option<En>, Option<f64>, bool)> = Vec::with_capacity(end + 1 - first);
    for (i, o) in outputs.iter().enumerate().take(end + 1).skip(first) {
        if let (Some(e), Some(p)) = (o.estimate, estimates.get(&o.time_s.to_bits())) {
            est = Some((frame.to_local(*p), e.heading_deg));
        }
        let Some((p, h)) = est else { continue };
        let input = inputs.get(i).filter(|x| x.time_s == o.time_s);
        let (s, c) = (h.to_radians().sin(), h.to_radians().cos());
        let fix = input
            .and_then(|x| x.gps)
            .filter(|f| f.quality.is_measurement())
            .map(|f| frame.to_local(f.position));
        let gps = input.and_then(|x| x.gps).map(|f| {
            let d = match fix {
                Some(q) => (q.east_m - p.east_m, q.north_m - p.north_m),
                None => (0.0, 0.0),
            };
            (d.0 * s + d.1 * c, d.0 * c - d.1 * s, f)
        });
        let compass = input
            .and_then(|x| x.compass)
            .map(|r| (wrap_180(r.heading_deg - h), r));
        let straight = o.state == AutopilotState::Drive
            && o.wheels.left_mps.min(o.wheels.right_mps) >= STRAIGHT_MIN_SPEED_MPS
            && o.estimate
                .is_some_and(|e| e.yaw_rate_dps.abs() <= STRAIGHT_MAX_YAW_DPS);
        track.push((
            fix,
            input
                .and_then(|x| x.compass)
                .filter(|r| r.valid)
                .map(|r| r.heading_deg),
            straight,
        ));
        errors.push(Errors { gps, compass });
        steps.push(o.time_s);
    }
    let compass_error = compass_error(&track, &errors);
    high_pass(&mut errors);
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
        auto: auto.map(|(_, a)| a),
        compass_error,
    })
}

/// The seed of the first what-if ground (the others count on from it).
pub const WHAT_IF_SEED: u64 = 1;

/// The what-if of a field run with autopilot `config`: the core simulator's plant from the
/// logged start pose, fed the plant's true pose plus the logged errors (repeated from the
/// start when the what-if outlasts the log). With the logged AUTO mission it is driven as the
/// run loop drove it, through the mission executor; else a fresh autopilot drives the logged
/// legs. XTE is the plant's true track's.
fn what_if(
    run: &FieldRun,
    config: AutopilotConfig,
    seed: u64,
    ground: Terrain,
) -> Result<(Report, Vec<En>)> {
    // As the vehicle starts: no leg until the runner takes the first item (or the first of
    // the logged legs, driven as given, when the log has no AUTO mission).
    let approach_m = run
        .auto
        .as_ref()
        .map_or(tramline_core::runner::DEFAULT_APPROACH_M, |a| a.approach_m);
    let mut runner = MissionRunner::new(
        RunnerConfig {
            autopilot: config,
            approach_m,
            ..RunnerConfig::default()
        },
        run.mission.start(),
    )
    .map_err(|e| InputError::Arg(format!("the changed autopilot: {e}")))?;
    let mut route = match &run.auto {
        Some(a) => {
            runner.set_items(a.items.clone());
            runner.set_home(a.home);
            // The item AUTO started at (item 1 when the log's is not in the mission).
            let _ = runner.set_current(a.current);
            None
        }
        None => Some(Route::new(run.mission.legs().to_vec())),
    };
    let frame = *runner.autopilot().frame();
    // The plant's compass: the simulator's HMR3000 (its heading filter's lag, its resolution)
    // with the deviation fitted from the log; its noise is the log's, its episodes of
    // warnings and alarms the log's flags.
    let mut sim = SimConfig::paper();
    sim.compass.deviation = run.compass_error.deviation;
    sim.compass.noise_sigma_deg = 0.0;
    sim.compass.warning_rate_per_s = 0.0;
    sim.terrain.initial = ground;
    let mut plant = Plant::new(&sim, frame, run.start, seed)?;
    // Twice the logged run and two minutes more: a slower law still finishes.
    let limit_s = 2.0 * run.duration_s + 120.0;
    let mut book = LineBook::new(false);
    let mut track = Vec::with_capacity(run.errors.len());
    let mut k: u64 = 0;
    loop {
        let t = k as f64 * run.dt_s;
        let e = run.errors[usize::try_from(k).unwrap_or(0) % run.errors.len()];
        let (gps, compass) = sensed(&mut plant, &e);
        let directive = match &route {
            Some(r) => r.directive().unwrap_or(Directive::Stop),
            None => Directive::Mission,
        };
        let out = runner.step(&RunnerInput {
            time_s: t,
            gps,
            compass,
            directive,
        });
        if let Some(r) = route.as_mut() {
            r.observe(&out);
        }
        let done = route.as_ref().map_or(out.complete, Route::done);
        let position = plant.truth().position;
        track.push(position);
        book.push(
            &LineTick {
                time_s: t,
                position,
                gps: gps
                    .filter(|f| f.quality.is_measurement())
                    .map(|f| frame.to_local(f.position)),
                estimate: out.autopilot.estimate.map(|e| e.position),
                state: out.autopilot.state,
                leg: out.leg,
                fault: out.autopilot.fault.is_some(),
            },
            |_| Terrain::Smooth,
        )?;
        if done {
            book.complete();
        }
        if done || t >= limit_s {
            break;
        }
        k += 1;
        plant.advance(k as f64 * run.dt_s, out.wheels.speeds())?;
    }
    let result = book.finish();
    let mut report = Report::from_trial(
        serde_json::json!({
            "kind": "what-if",
            "autopilot": config,
            "plant": "tramline_core::sim::SimConfig::paper()",
            "seed": seed,
            "ground": ground,
            "start": run.start,
            "logged_ticks": run.errors.len(),
            "executor": run.auto.is_some(),
        }),
        &result,
    )
    .what_if(run.paper_field);
    for l in &mut report.lines {
        l.terrain = None;
        l.gps = None;
    }
    report.summary.gps_mean_of_means_cm = None;
    Ok((report, track))
}

/// What the sensors report of the plant's true pose with the logged errors `e`: the fix
/// moved along and across the plant's heading; the plant's compass (deviation and filter lag)
/// plus the logged noise.
fn sensed(plant: &mut Plant, e: &Errors) -> (Option<GpsFix>, Option<CompassReading>) {
    let truth = plant.truth();
    let h = truth.heading_deg.to_radians();
    let gps = e.gps.map(|(fwd, right, f)| {
        let p = En::new(
            truth.position.east_m + fwd * h.sin() + right * h.cos(),
            truth.position.north_m + fwd * h.cos() - right * h.sin(),
        );
        GpsFix {
            position: plant.frame().to_geodetic(p),
            ..f
        }
    });
    let compass = e.compass.map(|(d, r)| CompassReading {
        heading_deg: wrap_360(plant.compass().heading_deg + d),
        ..r
    });
    (gps, compass)
}

/// The ground, for the what-if's header.
fn ground_name(t: Terrain) -> &'static str {
    match t {
        Terrain::Rough => "rough ground (the paper's lines 1–9)",
        Terrain::Smooth => "smooth ground (the paper's lines 10–18)",
    }
}

/// "the logged autopilot (paper at 1.08 m/s)".
fn describe(c: &AutopilotConfig, which: &str) -> String {
    format!(
        "the {which} autopilot ({} at {} m/s)",
        c.guidance.kind().name(),
        c.guidance.cruise_speed_mps()
    )
}

/// One simulated ground of the what-if: the mean of means and max XTE with each autopilot.
#[derive(Debug, Clone, Copy, Serialize)]
pub struct Ground {
    /// The plant's seed.
    pub seed: u64,
    /// With the logged autopilot: mean of means, max XTE (cm), the mission's duration (s).
    pub logged: (f64, f64, f64),
    /// With the changed autopilot: the same.
    pub changed: (f64, f64, f64),
    /// Both completed their lines.
    pub completed: bool,
}

/// Mean, SD, least and greatest of some figures.
#[derive(Debug, Clone, Copy, Serialize)]
pub struct Spread {
    /// Mean.
    pub mean: f64,
    /// Sample standard deviation (0 for one figure).
    pub sd: f64,
    /// Least.
    pub min: f64,
    /// Greatest.
    pub max: f64,
}

impl Spread {
    fn of(x: impl Iterator<Item = f64>) -> Self {
        let v: Vec<f64> = x.collect();
        let n = v.len().max(1) as f64;
        let mean = v.iter().sum::<f64>() / n;
        let sd = if v.len() > 1 {
            (v.iter().map(|a| (a - mean).powi(2)).sum::<f64>() / (n - 1.0)).sqrt()
        } else {
            0.0
        };
        Self {
            mean,
            sd,
            min: v.iter().copied().fold(f64::INFINITY, f64::min),
            max: v.iter().copied().fold(f64::NEG_INFINITY, f64::max),
        }
    }
}

/// The what-if of a field log: the logged run's report, and the simulated plant's with the
/// logged autopilot and with the changed one, on each of the simulated grounds.
#[derive(Debug, Clone, Serialize)]
pub struct FieldWhatIf {
    /// The logged run's report (XTE of its GPS fixes).
    pub logged: Report,
    /// The simulated plant driven by the logged autopilot on the first ground: how far the
    /// simulation is from the field.
    pub simulated_logged: Report,
    /// The simulated plant driven by the changed autopilot on the first ground.
    pub simulated_changed: Report,
    /// Every ground's figures (the first is the two reports').
    pub grounds: Vec<Ground>,
    /// The spread of the mean of means over the grounds, logged autopilot (cm).
    pub logged_spread: Spread,
    /// The same, changed autopilot (cm).
    pub changed_spread: Spread,
    /// Grounds on which the changed autopilot's mean of means was the lower.
    pub changed_better: usize,
    /// True when the mission was driven through the run loop's mission executor (the log has
    /// the AUTO mission); false: the logged legs by the core autopilot.
    pub executor: bool,
    /// The plant's start pose (the logged estimate when the mission started).
    pub start: Pose,
    /// Logged ticks whose errors fed the plant.
    pub logged_ticks: usize,
    /// The logged autopilot's configuration.
    pub logged_config: AutopilotConfig,
    /// The changed one.
    pub changed_config: AutopilotConfig,
    /// The compass error given to the plant's compass.
    pub compass_error: CompassError,
    /// The simulated ground's roughness.
    pub ground: Terrain,
    /// The picture's tracks and legs (local metres; not in the JSON).
    #[serde(skip)]
    pub plot: tramline_bridge::plot::WhatIfPlot,
}

/// The closed-loop what-if of field log `log` with the autopilot `change` makes of the
/// logged one, on `grounds` simulated grounds (seeds [`WHAT_IF_SEED`] on).
///
/// # Errors
///
/// A log without a driven mission, its configuration or estimates; a changed configuration
/// the autopilot refuses.
pub fn field_what_if(
    log: &LogFile,
    change: &dyn Fn(AutopilotConfig) -> AutopilotConfig,
    grounds: u32,
    ground: Terrain,
) -> Result<FieldWhatIf> {
    let from = crate::commands::report::from_log(log)?;
    let run = field_run(log, &from)?;
    let changed_config = change(run.config);
    changed_config
        .validate()
        .map_err(|e| InputError::Arg(format!("the changed autopilot: {e}")))?;
    let figures = |r: &Report| {
        (
            r.summary.mean_of_means_cm,
            r.summary.max_xte_cm,
            r.summary.duration_s,
        )
    };
    let mut first = None;
    let mut all = Vec::new();
    // On standard error, drawn only on a terminal (indicatif hides it elsewhere).
    let bar = indicatif::ProgressBar::new(u64::from(grounds.max(1)));
    bar.set_style(
        indicatif::ProgressStyle::with_template("{spinner} what-if ground {pos}/{len} [{bar:30}]")
            .unwrap_or_else(|_| indicatif::ProgressStyle::default_bar())
            .progress_chars("=> "),
    );
    for g in 0..u64::from(grounds.max(1)) {
        let seed = WHAT_IF_SEED + g;
        let (a, ta) = what_if(&run, run.config, seed, ground)?;
        let (b, tb) = what_if(&run, changed_config, seed, ground)?;
        all.push(Ground {
            seed,
            logged: figures(&a),
            changed: figures(&b),
            completed: a.summary.completed && b.summary.completed,
        });
        if first.is_none() {
            first = Some((a, b, ta, tb));
        }
        bar.inc(1);
    }
    bar.finish_and_clear();
    let (simulated_logged, simulated_changed, ta, tb) =
        first.context("no what-if ground was driven")?;
    let frame = EnuFrame::new(run.mission.start())?;
    let plot = tramline_bridge::plot::WhatIfPlot {
        legs: run
            .mission
            .legs()
            .iter()
            .map(|l| (frame.to_local(l.from), frame.to_local(l.to)))
            .collect(),
        logged: from.records.iter().map(|r| r.truth.position).collect(),
        simulated_logged: ta,
        simulated_changed: tb,
        grounds: all.iter().map(|g| (g.logged.0, g.changed.0)).collect(),
        logged_cm: from.report.summary.mean_of_means_cm,
        names: (
            describe(&run.config, "logged"),
            describe(&changed_config, "changed"),
        ),
    };
    Ok(FieldWhatIf {
        plot,
        logged: from.report,
        simulated_logged,
        simulated_changed,
        logged_spread: Spread::of(all.iter().map(|g| g.logged.0)),
        changed_spread: Spread::of(all.iter().map(|g| g.changed.0)),
        changed_better: all.iter().filter(|g| g.changed.0 < g.logged.0).count(),
        grounds: all,
        executor: run.auto.is_some(),
        start: run.start,
        logged_ticks: run.errors.len(),
        logged_config: run.config,
        changed_config,
        compass_error: run.compass_error,
        ground,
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
        let w = field_what_if(&log, &stanley, 3, Terrain::Rough).unwrap();
        assert!(w.logged_ticks > 100, "{} ticks", w.logged_ticks);
        // A sim log has no AUTO mission: the logged legs, on three grounds.
        assert!(!w.executor);
        assert_eq!(
            w.grounds.iter().map(|g| g.seed).collect::<Vec<_>>(),
            [1, 2, 3]
        );
        assert!(w.grounds.iter().all(|g| g.completed));
        assert_eq!(
            w.grounds[0].logged.0,
            w.simulated_logged.summary.mean_of_means_cm
        );
        for r in [&w.simulated_logged, &w.simulated_changed] {
            assert!(r.summary.completed);
            assert_eq!(r.lines.iter().map(|l| l.line).collect::<Vec<_>>(), [1, 2]);
            assert_eq!(r.measured, Some(tramline_bridge::report::Measured::WhatIf));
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
        // Another ground drives another track, and says so.
        let smooth = field_what_if(&log, &stanley, 3, Terrain::Smooth).unwrap();
        assert_eq!((w.ground, smooth.ground), (Terrain::Rough, Terrain::Smooth));
        assert_ne!(
            smooth.logged_spread.mean, w.logged_spread.mean,
            "the same what-if on smooth ground"
        );
        // Lines of 10 m are not the paper's field: no paper columns.
        assert!(w.simulated_changed.summary.paper.is_none());
        assert!(w.simulated_changed.table().contains("what-if"));
    }

    /// A track of `(direction, seconds)` legs driven straight at 1 m/s at 10 Hz, each ending
    /// with a second turning on the spot; readings are the true heading plus `dev`.
    fn straight_track(
        legs: &[(f64, usize)],
        dev: &FiveCoefficient,
    ) -> Vec<(Option<En>, Option<f64>, bool)> {
        let mut p = En::new(0.0, 0.0);
        let mut out = Vec::new();
        for &(dir, s) in legs {
            let (sn, cs) = dir.to_radians().sin_cos();
            for _ in 0..s * 10 {
                p = En::new(p.east_m + 0.1 * sn, p.north_m + 0.1 * cs);
                out.push((Some(p), Some(wrap_360(dir + dev.deviation_deg(dir))), true));
            }
            for _ in 0..10 {
                out.push((Some(p), Some(wrap_360(dir + dev.deviation_deg(dir))), false));
            }
        }
        out
    }

    #[test]
    fn the_compass_error_is_fitted_to_the_gps_course_where_the_robot_drove_straight() {
        let dev = tramline_core::sim::PAPER_TABLE1_DEVIATION;
        // Lines north and south, a 2 m headland east: the Table 1 deviation at those three
        // directions (9.2°, 4.1°, 9.2°), recovered from the course.
        let track = straight_track(&[(0.0, 6), (90.0, 2), (180.0, 6)], &dev);
        let none = Errors {
            gps: None,
            compass: None,
        };
        let e = compass_error(&track, &vec![none; track.len()]);
        assert!(e.samples > 50, "{e:?}");
        for dir in [0.0, 90.0, 180.0] {
            let err = e.deviation.deviation_deg(dir) - dev.deviation_deg(dir);
            assert!(err.abs() < 0.05, "{err}° at {dir}°: {e:?}");
        }
        // Turning on the spot only: no course; the reading minus the estimate instead.
        let turning: Vec<_> = track.iter().map(|t| (t.0, t.1, false)).collect();
        let errors: Vec<Errors> = [8.0, 10.0]
            .iter()
            .cycle()
            .take(track.len())
            .map(|&d| Errors {
                gps: None,
                compass: Some((d, CompassReading::new(d))),
            })
            .collect();
        let e = compass_error(&turning, &errors);
        assert_eq!(e.samples, 0);
        assert!((e.deviation.a_deg - 9.0).abs() < 1e-9 && e.deviation.b_deg == 0.0);
        assert!((e.rms_deg - 1.0).abs() < 1e-9);
    }

    #[test]
    fn the_high_pass_keeps_the_quick_errors_and_drops_the_slow_ones() {
        let fix = GpsFix {
            position: LatLon::new(36.94, 30.84).unwrap(),
            quality: tramline_core::sensors::FixQuality::RtkFixed,
            hdop: None,
            sigma_m: None,
        };
        // A slow 20 cm offset of the estimate and 9.2° of calibration offset, plus ±1 cm and
        // ±0.5° of alternating noise.
        let mut errors: Vec<Errors> = (0..200)
            .map(|i| {
                let q = if i % 2 == 0 { 1.0 } else { -1.0 };
                Errors {
                    gps: Some((0.2 + 0.01 * q, -0.2 - 0.01 * q, fix)),
                    compass: Some((9.2 + 0.5 * q, CompassReading::new(9.2))),
                }
            })
            .collect();
        high_pass(&mut errors);
        for e in &errors[20..180] {
            let (f, r, _) = e.gps.unwrap();
            let (c, _) = e.compass.unwrap();
            assert!(
                (f.abs() - 0.01).abs() < 1e-3 && (r.abs() - 0.01).abs() < 1e-3,
                "{f} {r}"
            );
            assert!((c.abs() - 0.5).abs() < 0.05, "{c}");
        }
    }

    #[test]
    fn a_log_without_a_driven_mission_is_refused_by_name() {
        let dir = tempfile::tempdir().unwrap();
        let (mut log, _) = sim_log(dir.path());
        log.messages.retain(|m| m.topic != "/nav/estimate");
        let same = |c: AutopilotConfig| c;
        let e = field_what_if(&log, &same, 1, Terrain::Rough).unwrap_err();
        assert!(format!("{e:#}").contains("no mission was driven"), "{e:#}");
    }
}
