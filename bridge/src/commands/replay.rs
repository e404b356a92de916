//! `tramline replay LOG.mcap`: the autopilot step re-run on the logged inputs.
//!
//! A fresh autopilot takes the logged state (`/autopilot/state`: the whole state first, then
//! the fields the run loop changed between steps), is stepped with every `/autopilot/input`,
//! and each output is compared with the logged `/autopilot/output` as JSON (serde_json with
//! `float_roundtrip`: equal text is equal bits). With `--guidance` (or `--speed`) the changed
//! autopilot is stepped instead: a sim log is re-run closed loop, the plant seeded as logged,
//! and the new XTE table printed beside the logged one; a field log can only be re-run open
//! loop (the track is the one driven), so the commands are compared.

use anyhow::{Context as _, Result};
use serde::Serialize;
use tramline_core::autopilot::{Autopilot, AutopilotConfig, AutopilotInput, AutopilotOutput};
use tramline_core::guide::GuidanceKind;
use tramline_core::trial::TrialConfig;

use crate::cli::ReplayArgs;
use crate::error::InputError;
use crate::flightlog::Topic;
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
        if a.json {
            println!("{}", serde_json::to_string_pretty(&open)?);
            return Ok(());
        }
        println!(
            "open loop on the logged inputs (a field log: the track is the one driven): {} of {} steps command other wheel speeds (mean |Δ| {:.3} m/s)",
            open.commands_differing, open.steps, open.mean_abs_wheel_change_mps
        );
        let logged = crate::commands::report::from_log(&log)?.report;
        println!("the logged run's XTE table:");
        print!("{}", logged.table());
    }
    Ok(())
}
