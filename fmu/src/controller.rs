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
use thiserror::Error;
use tramline_core::autopilot::{AutopilotConfig, AutopilotError, AutopilotState, Fault};
use tramline_core::calibrate::{CalibrationError, FiveCoefficient};
use tramline_core::estimate::FilterParams;
use tramline_core::geo::{GeoError, LatLon};
use tramline_core::guide::{
    AngularCorrection, AngularCorrectionParams, Guidance, GuidanceKind, GuideError,
};
use tramline_core::mission::MissionError;
use tramline_core::plan::PlanError;
use tramline_core::runner::{Directive, MissionRunner, RunnerConfig, RunnerError, RunnerInput};
use tramline_core::sensors::{CompassReading, FixQuality, GpsFix};
use tramline_core::tunables::{CalibrationMode, Laws, TunableError};

use crate::values::Values;
use crate::vars::Value;

macro_rules! c {
    ($n:literal) => {
        crate::vr!(CONTROLLER, $n)
    };
}

/// Why the controller could not be configured, built or stepped.
#[derive(Debug, Error)]
pub enum ControllerError {
    /// The `mission_file` cannot be read.
    #[error("mission_file '{path}': cannot read it: {source}")]
    MissionRead {
        /// The file.
        path: String,
        /// Why.
        source: std::io::Error,
    },
    /// The `mission_file` is not a mission file.
    #[error("mission_file '{path}': {source}")]
    MissionParse {
        /// The file.
        path: String,
        /// What is wrong with it.
        source: PlanError,
    },
    /// The `mission_file`'s mission has only its home.
    #[error("mission_file '{path}': the mission has no item after home")]
    MissionEmpty {
        /// The file.
        path: String,
    },
    /// The runner refused the `mission_file`'s mission.
    #[error("mission_file '{path}': {source}")]
    MissionRunner {
        /// The file.
        path: String,
        /// Why.
        source: RunnerError,
    },
    /// The `guidance` code is not a law.
    #[error("guidance: {0}")]
    Guidance(#[source] GuideError),
    /// A variable set away from its start under a law it does not apply to.
    #[error(
        "{name} is set to {} but applies to the {}, and guidance is {} ({}): leave it at {} or {}",
        .value.xml(),
        .laws.note(),
        .kind.number(),
        .kind.name(),
        .start.xml(),
        choose(*.laws)
    )]
    NotApplicable {
        /// The variable.
        name: &'static str,
        /// Its value.
        value: Value,
        /// The laws it applies to.
        laws: Laws,
        /// The law `guidance` selects.
        kind: GuidanceKind,
        /// Its start value.
        start: Value,
    },
    /// The paper's law refused its parameters.
    #[error(transparent)]
    Law(GuideError),
    /// The `calibration` code is not a calibration mode.
    #[error("calibration: {0}")]
    CalibrationMode(#[source] TunableError),
    /// The calibration's coefficients are out of range.
    #[error(transparent)]
    Calibration(#[from] CalibrationError),
    /// The autopilot's configuration is out of range.
    #[error(transparent)]
    Autopilot(#[from] AutopilotError),
    /// The leg's start is not a position.
    #[error("line_start_lat_deg / _lon_deg: {0}")]
    LegStart(#[source] GeoError),
    /// The leg's end is not a position.
    #[error("line_end_lat_deg / _lon_deg: {0}")]
    LegEnd(#[source] GeoError),
    /// The leg is not one the autopilot can drive.
    #[error("the leg (line_start_*, line_end_*): {0}")]
    Leg(#[source] MissionError),
    /// The leg inputs gave no leg (a bug).
    #[error("internal: the leg inputs give no leg")]
    NoLeg,
    /// The runner refused the configuration or the start.
    #[error(transparent)]
    Runner(RunnerError),
}

/// What to set `guidance` to for a variable of `laws`.
fn choose(laws: Laws) -> &'static str {
    match laws {
        Laws::Paper => "set guidance to 0",
        Laws::Lines => "set guidance to 1, 2 or 3",
        Laws::All => "",
    }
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
/// [`ControllerError`] naming the file and what is wrong with it.
fn mission_items(path: &str) -> Result<Vec<tramline_core::mission::item::Item>, ControllerError> {
    let file = || path.to_string();
    let text = std::fs::read_to_string(path).map_err(|source| ControllerError::MissionRead {
        path: file(),
        source,
    })?;
    let items =
        tramline_core::plan::parse(&text).map_err(|source| ControllerError::MissionParse {
            path: file(),
            source,
        })?;
    if items.len() < 2 {
        return Err(ControllerError::MissionEmpty { path: file() });
    }
    Ok(items)
}

/// The autopilot configuration the parameters describe.
///
/// # Errors
///
/// [`ControllerError`] naming the parameter that is out of range, or that was set away from
/// its start while `guidance` selects a law it does not apply to (the paper's band, ratio,
/// radius and turn under a line law): the FMU never ignores a variable silently.
pub fn config(v: &Values) -> Result<AutopilotConfig, ControllerError> {
    let kind = GuidanceKind::from_number(i64::from(v.int(c!("guidance"))))
        .map_err(ControllerError::Guidance)?;
    for var in crate::vars::CONTROLLER {
        let Some(t) = crate::vars::tunable(var) else {
            continue;
        };
        let value = v.0.get(var.vr as usize).copied().unwrap_or(var.start);
        if !t.laws.applies_to(kind) && value != var.start {
            return Err(ControllerError::NotApplicable {
                name: var.name,
                value,
                laws: t.laws,
                kind,
                start: var.start,
            });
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
            Guidance::Paper(AngularCorrection::new(params).map_err(ControllerError::Law)?)
        }
        // The paper's band, ratio and turn variables do not apply to the line laws (refused
        // above when set); their own defaults do, at the FMU's cruise speed.
        _ => base
            .guidance
            .with_cruise_speed(v.real(c!("cruise_speed_mps"))),
    };
    // The numbering of TL_CAL_MODE: 0 none, 1 the paper's offset, 2 five coefficients.
    let calibration = CalibrationMode::from_code(i64::from(v.int(c!("calibration"))))
        .map_err(ControllerError::CalibrationMode)?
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
    calibration.validate()?;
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
    .map_err(ControllerError::from)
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
fn leg_directive(leg: ([f64; 4], i32), check: bool) -> Result<Directive, ControllerError> {
    let ([a, b, c, d], n) = leg;
    let from = LatLon::new(a, b).map_err(ControllerError::LegStart)?;
    let to = LatLon::new(c, d).map_err(ControllerError::LegEnd)?;
    if check {
        tramline_core::mission::Mission::from_legs(vec![tramline_core::mission::Leg {
            from,
            to,
            line: None,
        }])
        .map_err(ControllerError::Leg)?;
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
/// [`ControllerError`] naming the bad parameter or leg.
pub fn build(v: &Values) -> Result<ControllerState, ControllerError> {
    let leg = leg_inputs(v);
    let config = RunnerConfig::with_autopilot(config(v)?);
    let path = v.text(c!("mission_file"));
    if !path.is_empty() {
        let items = mission_items(path)?;
        let runner = MissionRunner::for_items(config, items).map_err(|source| {
            ControllerError::MissionRunner {
                path: path.to_string(),
                source,
            }
        })?;
        return Ok(ControllerState {
            runner,
            leg,
            mission: true,
        });
    }
    let Directive::Leg { from, .. } = leg_directive(leg, true)? else {
        return Err(ControllerError::NoLeg);
    };
    let runner = MissionRunner::new(config, from).map_err(ControllerError::Runner)?;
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
/// [`ControllerError`] when a changed leg is not a valid one (the inputs are then not used).
pub fn evaluate(
    committed: &ControllerState,
    v: &mut Values,
    time_s: f64,
) -> Result<ControllerState, ControllerError> {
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
