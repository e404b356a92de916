//! The controller model: the core's mission runner ([`MissionRunner::step`], the step
//! `tramline run` and `tramline sim` call) behind the controller's variable table. With
//! `mission_file` set it drives that whole mission ([`Directive::Mission`], the same execution
//! as `tramline run`'s AUTO and `tramline sim --mission`); else the leg its `line_*` inputs
//! give ([`Directive::Leg`]).
//!
//! The controller is a sampled-data system with direct feedthrough: its outputs at a
//! communication point are the autopilot step of the inputs at that point. The state before
//! the step is `committed`; an evaluation steps a copy of it, so the master may read the
//! outputs, change an input and read them again at the same time without the step being
//! counted twice. `doStep` commits the last evaluation (evaluating first if the outputs were
//! never read) and moves the time on. That is the reference loop of `run_trial`: sample, step,
//! let the plant run with the command until the next tick.

use serde::{Deserialize, Serialize};
use tramline_core::autopilot::{AutopilotConfig, AutopilotState, Fault};
use tramline_core::calibrate::FiveCoefficient;
use tramline_core::estimate::FilterParams;
use tramline_core::geo::LatLon;
use tramline_core::guide::{AngularCorrection, AngularCorrectionParams, Guidance, GuidanceKind};
use tramline_core::runner::{Directive, MissionRunner, RunnerConfig, RunnerInput};
use tramline_core::sensors::{CompassReading, FixQuality, GpsFix};
use tramline_core::tunables::{CalibrationMode, Laws};

use crate::values::Values;

macro_rules! c {
    ($n:literal) => {
        crate::vr!(CONTROLLER, $n)
    };
}

/// Everything the controller carries from one step to the next.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ControllerState {
    /// The mission runner (the autopilot's configuration and filter, the leg).
    pub runner: MissionRunner,
    /// The leg it drives: start lat, lon, end lat, lon (degrees) and the line number.
    pub leg: ([f64; 4], i32),
    /// True when it drives the mission of `mission_file` (the `line_*` inputs unused).
    #[serde(default)]
    pub mission: bool,
}

/// The items of the `mission_file` parameter's file.
///
/// # Errors
///
/// A message naming the file and what is wrong with it.
fn mission_items(path: &str) -> Result<Vec<tramline_core::mission::item::Item>, String> {
    let text = std::fs::read_to_string(path)
        .map_err(|e| format!("mission_file '{path}': cannot read it: {e}"))?;
    let items =
        tramline_core::plan::parse(&text).map_err(|e| format!("mission_file '{path}': {e}"))?;
    if items.len() < 2 {
        return Err(format!(
            "mission_file '{path}': the mission has no item after home"
        ));
    }
    Ok(items)
}

/// The autopilot configuration the parameters describe.
///
/// # Errors
///
/// A message naming the parameter that is out of range, or that was set away from its start
/// while `guidance` selects a law it does not apply to (the paper's band, ratio, radius and
/// turn under a line law): the FMU never ignores a variable silently.
pub fn config(v: &Values) -> Result<AutopilotConfig, String> {
    let kind = GuidanceKind::from_number(i64::from(v.int(c!("guidance"))))
        .map_err(|e| format!("guidance: {e}"))?;
    for var in crate::vars::CONTROLLER {
        let Some(t) = crate::vars::tunable(var) else {
            continue;
        };
        let value = v.0.get(var.vr as usize).copied().unwrap_or(var.start);
        if !t.laws.applies_to(kind) && value != var.start {
            let choose = match t.laws {
                Laws::Paper => "set guidance to 0",
                Laws::Lines => "set guidance to 1, 2 or 3",
                Laws::All => "",
            };
            return Err(format!(
                "{} is set to {} but applies to the {}, and guidance is {} ({}): leave it at {} or {choose}",
                var.name,
                value.xml(),
                t.laws.note(),
                kind.number(),
                kind.name(),
                var.start.xml(),
            ));
        }
    }
    // The configuration that goes with the law (the line-following laws bring Tramline's
    // estimation); the FMU's variables then override what they name.
    let base = AutopilotConfig::for_guidance(kind);
    let guidance = match kind {
        GuidanceKind::Paper => {
            let defaults = AngularCorrectionParams::default();
            let turn_rate_dps = v.real(c!("turn_rate_dps"));
            let params = AngularCorrectionParams {
                deadband_deg: v.real(c!("deadband_deg")),
                correction_ratio: v.real(c!("correction_ratio")),
                arrival_radius_m: v.real(c!("arrival_radius_m")),
                cruise_speed_mps: v.real(c!("cruise_speed_mps")),
                turn_rate_dps,
                facing_tolerance_deg: v.real(c!("facing_tolerance_deg")),
                reorient_threshold_deg: v.real(c!("reorient_threshold_deg")),
                // As TL_TURN_RATE: a turn rate below the slowest one lowers the slowest.
                min_turn_rate_dps: defaults.min_turn_rate_dps.min(turn_rate_dps),
                ..defaults
            };
            Guidance::Paper(AngularCorrection::new(params).map_err(|e| e.to_string())?)
        }
        // The paper's band, ratio and turn variables do not apply to the line laws (refused
        // above when set); their own defaults do, at the FMU's cruise speed.
        _ => base
            .guidance
            .with_cruise_speed(v.real(c!("cruise_speed_mps"))),
    };
    // The numbering of TL_CAL_MODE: 0 none, 1 the paper's offset, 2 five coefficients.
    let calibration = CalibrationMode::from_code(i64::from(v.int(c!("calibration"))))
        .map_err(|e| format!("calibration: {e}"))?
        .calibration(
            v.real(c!("compass_offset_deg")),
            FiveCoefficient {
                a_deg: v.real(c!("compass_deviation_a_deg")),
                b_deg: v.real(c!("compass_deviation_b_deg")),
                c_deg: v.real(c!("compass_deviation_c_deg")),
                d_deg: v.real(c!("compass_deviation_d_deg")),
                e_deg: v.real(c!("compass_deviation_e_deg")),
            },
        );
    calibration.validate().map_err(|e| e.to_string())?;
    let filter = FilterParams {
        gps_sigma_rtk_fixed_m: v.real(c!("gps_sigma_m")),
        compass_sigma_deg: v.real(c!("compass_sigma_deg")),
        use_receiver_sigma: v.boolean(c!("use_receiver_sigma")),
        ..base.filter
    };
    AutopilotConfig {
        guidance,
        filter,
        calibration,
        track_width_m: v.real(c!("track_width_m")),
        max_wheel_speed_mps: v.real(c!("max_wheel_speed_mps")),
        gps_timeout_s: v.real(c!("gps_timeout_s")),
        compass_timeout_s: v.real(c!("compass_timeout_s")),
        ..base
    }
    .validate()
    .map_err(|e| e.to_string())
}

fn leg_inputs(v: &Values) -> ([f64; 4], i32) {
    (
        [
            v.real(c!("line_start_lat_deg")),
            v.real(c!("line_start_lon_deg")),
            v.real(c!("line_end_lat_deg")),
            v.real(c!("line_end_lon_deg")),
        ],
        v.int(c!("line_number")),
    )
}

/// The directive of the leg inputs: the leg from the start to the end, numbered as a line when
/// `line_number` is positive. `check`: the autopilot's own check of a leg (a new leg), whose
/// error names what is wrong.
fn leg_directive(leg: ([f64; 4], i32), check: bool) -> Result<Directive, String> {
    let ([a, b, c, d], n) = leg;
    let from = LatLon::new(a, b).map_err(|e| format!("line_start_lat_deg / _lon_deg: {e}"))?;
    let to = LatLon::new(c, d).map_err(|e| format!("line_end_lat_deg / _lon_deg: {e}"))?;
    if check {
        tramline_core::mission::Mission::from_legs(vec![tramline_core::mission::Leg {
            from,
            to,
            line: None,
        }])
        .map_err(|e| format!("the leg (line_start_*, line_end_*): {e}"))?;
    }
    Ok(Directive::Leg {
        from,
        to,
        line: u32::try_from(n).ok().filter(|&n| n > 0),
    })
}

/// A controller at rest for the parameters and the leg in `v`.
///
/// # Errors
///
/// A message naming the bad parameter or leg.
pub fn build(v: &Values) -> Result<ControllerState, String> {
    let leg = leg_inputs(v);
    let config = RunnerConfig::with_autopilot(config(v)?);
    let path = v.text(c!("mission_file"));
    if !path.is_empty() {
        let items = mission_items(path)?;
        let runner = MissionRunner::for_items(config, items)
            .map_err(|e| format!("mission_file '{path}': {e}"))?;
        return Ok(ControllerState {
            runner,
            leg,
            mission: true,
        });
    }
    let Directive::Leg { from, .. } = leg_directive(leg, true)? else {
        return Err("internal: the leg inputs give no leg".into());
    };
    let runner = MissionRunner::new(config, from).map_err(|e| e.to_string())?;
    Ok(ControllerState {
        runner,
        leg,
        mission: false,
    })
}

fn fault_code(f: Option<Fault>) -> i32 {
    match f {
        None => 0,
        Some(Fault::NoEstimate) => 1,
        Some(Fault::GpsLost) => 2,
        Some(Fault::CompassLost) => 3,
        Some(Fault::Diverged) => 4,
        Some(Fault::BadTime) => 5,
    }
}

/// One autopilot step at `time_s` from `committed` with the inputs in `v`; writes the
/// outputs into `v` and returns the state after the step. A changed leg replaces the mission
/// first (the filter and the local frame are kept).
///
/// # Errors
///
/// A message when a changed leg is not a valid one (the inputs are then not used).
pub fn evaluate(
    committed: &ControllerState,
    v: &mut Values,
    time_s: f64,
) -> Result<ControllerState, String> {
    let mut next = committed.clone();
    let leg = leg_inputs(v);
    // A changed leg replaces the one driven at this step (the runner keeps the filter).
    let directive = if next.mission {
        Directive::Mission
    } else {
        leg_directive(leg, leg != committed.leg)?
    };
    next.leg = leg;
    let quality = u8::try_from(v.int(c!("gps_fix_quality")))
        .ok()
        .and_then(FixQuality::from_gga)
        .unwrap_or(FixQuality::Invalid);
    let sigma = v.real(c!("gps_reported_sigma_m"));
    let input = RunnerInput {
        directive,
        time_s,
        gps: Some(GpsFix {
            position: LatLon {
                lat_deg: v.real(c!("gps_lat_deg")),
                lon_deg: v.real(c!("gps_lon_deg")),
            },
            quality,
            hdop: None,
            sigma_m: (sigma > 0.0).then_some(sigma),
        }),
        compass: Some(CompassReading {
            heading_deg: v.real(c!("compass_heading_deg")),
            valid: v.boolean(c!("compass_valid")),
            warning: v.boolean(c!("compass_warning")),
        }),
    };
    let step = next.runner.step(&input);
    let out = step.autopilot;
    let (lc, rc) = out.wheels.roboteq();
    v.set_real(c!("left_wheel_speed_mps"), out.wheels.left_mps);
    v.set_real(c!("right_wheel_speed_mps"), out.wheels.right_mps);
    v.set_int(c!("left_motor_cmd"), lc);
    v.set_int(c!("right_motor_cmd"), rc);
    if let (Some(e), Some(ll)) = (out.estimate, next.runner.position()) {
        v.set_real(c!("est_lat_deg"), ll.lat_deg);
        v.set_real(c!("est_lon_deg"), ll.lon_deg);
        v.set_real(c!("est_heading_deg"), e.heading_deg);
    }
    if let Some(h) = out.calibrated_heading_deg {
        v.set_real(c!("calibrated_heading_deg"), h);
    }
    if let Some(t) = out.tracking {
        v.set_real(c!("heading_error_deg"), t.heading_error_deg);
        v.set_real(c!("xte_m"), t.xte_m);
        v.set_real(c!("distance_to_target_m"), t.distance_to_target_m);
    }
    v.set_int(c!("state"), out.state.code());
    if let Some(l) = step.leg {
        v.set_int(
            c!("leg_number"),
            i32::try_from(l.number).unwrap_or(i32::MAX),
        );
        v.set_int(
            c!("leg_line"),
            l.line.and_then(|n| i32::try_from(n).ok()).unwrap_or(0),
        );
        v.set_real(c!("leg_start_east_m"), l.start.east_m);
        v.set_real(c!("leg_start_north_m"), l.start.north_m);
        v.set_real(c!("leg_end_east_m"), l.end.east_m);
        v.set_real(c!("leg_end_north_m"), l.end.north_m);
    }
    if next.mission {
        v.set_int(c!("mission_item"), i32::from(step.current));
        v.set_bool(c!("mission_complete"), step.complete);
    }
    v.set_int(c!("fault"), fault_code(out.fault));
    v.set_bool(
        c!("arrived"),
        matches!(out.state, AutopilotState::Arrived | AutopilotState::Done),
    );
    Ok(next)
}
