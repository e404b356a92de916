//! The model structure: for every output, the knowns it is computed from. The one source of the
//! `<ModelStructure>` of both FMI versions ([`crate::xml`]); `fmu/tests/dependencies.rs`
//! checks it against the models' behaviour and `fmu/tests/model_description.rs` against the
//! standards' rules.
//!
//! What the standards call a known, and so what a dependency may name:
//!
//! - FMI 2.0.4 §2.2.8 (`fmi2VariableDependency`): for `<Outputs>` at a communication point the
//!   inputs, the continuous-time states and the independent variable; for `<InitialUnknowns>`
//!   the inputs, the variables with `initial="exact"` (here every parameter) and the
//!   independent variable. "For Co-Simulation, dependencies does not list the dependency on
//!   continuous-time, if the capability flag providesDirectionalDerivative has a value of
//!   false": these FMUs do not provide directional derivatives, so time is never listed.
//! - FMI 3.0 §2.4.8 (`<Output>`, `<InitialUnknown>`, attribute `dependencies`): for `<Output>`
//!   the inputs, the continuous and discrete-time states, the parameters and the independent
//!   variable; for `<InitialUnknown>` the inputs, the variables with `initial="exact"` and the
//!   independent variable. A known that is not listed is one the unknown does not depend on.
//!
//! So an output has three lists here: [`Structure::step`], the inputs it depends on directly at
//! a communication point (its direct feedthrough); [`Structure::init`], the inputs and
//! parameters its initial value is computed from (the first step's: it reads fewer knowns than
//! later steps, for the filter is seeded by its first fix and heading and the robot first turns
//! in place); and [`Structure::run`], the parameters its value
//! at later communication points depends on through the model's internal states, which are
//! not variables (FMI 3 lists them under `<Output>`). The start time is in none: the models'
//! initial outputs do not depend on it (`fmu/tests/dependencies.rs` checks this).
//!
//! `dependenciesKind` is written beside every `dependencies` (fmpy's validation wants both or
//! neither): `constant` where the known enters with a constant factor (the plant's initial
//! `true_east_m` is `start_east_m`), `dependent` everywhere else. `fixed`, `tunable` and
//! `discrete` (linear factors evaluated at communication points) fit none of these outputs.

use crate::model::Model;
use crate::vars::{Causality, Var};

/// How a known enters an unknown (the standards' `dependenciesKind`, as far as these models
/// need it).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum DependencyKind {
    /// No particular structure.
    Dependent,
    /// A constant factor times the known (only for real unknowns).
    Constant,
}

impl DependencyKind {
    /// The attribute value.
    pub fn as_str(self) -> &'static str {
        match self {
            Self::Dependent => "dependent",
            Self::Constant => "constant",
        }
    }
}

/// What one output is computed from (variable names of its model).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Structure {
    /// The output.
    pub output: &'static str,
    /// The inputs it depends on directly at a communication point.
    pub step: &'static [&'static str],
    /// The inputs and parameters its initial value depends on (in initialisation mode, the
    /// first step's output).
    pub init: &'static [&'static [&'static str]],
    /// The parameters its value at later communication points depends on (groups of them).
    pub run: &'static [&'static [&'static str]],
    /// True when its value at a communication point is computed from that time (FMI 3 lists
    /// the independent variable then).
    pub time: bool,
}

// The controller's knowns, in groups.
/// The plant's sensor outputs, each the controller's input of the same name: what a master
/// copies from the plant to the controller at every communication point.
pub const GPS_COMPASS: &[&str] = &[
    "gps_lat_deg",
    "gps_lon_deg",
    "gps_fix_quality",
    "gps_reported_sigma_m",
    "compass_heading_deg",
    "compass_valid",
    "compass_warning",
];
/// The sensors and the leg: everything the autopilot step reads.
const ALL_INPUTS: &[&str] = &[
    "gps_lat_deg",
    "gps_lon_deg",
    "gps_fix_quality",
    "gps_reported_sigma_m",
    "compass_heading_deg",
    "compass_valid",
    "compass_warning",
    "line_start_lat_deg",
    "line_start_lon_deg",
    "line_end_lat_deg",
    "line_end_lon_deg",
    "line_number",
];
/// The sensors and the leg's ends (not its number, which only names the leg's line).
const SENSORS_AND_LEG_ENDS: &[&str] = &[
    "gps_lat_deg",
    "gps_lon_deg",
    "gps_fix_quality",
    "gps_reported_sigma_m",
    "compass_heading_deg",
    "compass_valid",
    "compass_warning",
    "line_start_lat_deg",
    "line_start_lon_deg",
    "line_end_lat_deg",
    "line_end_lon_deg",
];
/// The leg inputs (a changed one starts a new leg).
const LEG: &[&str] = &[
    "line_start_lat_deg",
    "line_start_lon_deg",
    "line_end_lat_deg",
    "line_end_lon_deg",
    "line_number",
];
const LEG_START: &[&str] = &["line_start_lat_deg", "line_start_lon_deg"];
const LEG_END: &[&str] = &["line_end_lat_deg", "line_end_lon_deg"];
/// The sensors and the leg's end (the distance to the target, the target from the origin).
const SENSORS_AND_LEG_END: &[&str] = &[
    "gps_lat_deg",
    "gps_lon_deg",
    "gps_fix_quality",
    "gps_reported_sigma_m",
    "compass_heading_deg",
    "compass_valid",
    "compass_warning",
    "line_end_lat_deg",
    "line_end_lon_deg",
];

// What the first step reads: the initial unknowns' knowns. The first step seeds the filter
// with the first fix and the first calibrated heading, so the estimate is the fix and that
// heading; the noise figures shape only its covariance, except that a seed whose standard
// deviation is above the filter's limit (50 m) is refused as diverged, and a position outside
// ±90°/±180° is refused as invalid. The compass warning only widens the heading's variance and
// keeps the reading from the bias learner; the learnt bias and the lag (yaw rate × delay) are
// zero at the first step. The timeouts cannot expire then. The first step's command is the
// turn in place towards the target, the facing check that ends it, or an arrival; the
// paper's band, ratio, reorientation and cruise speed are read only once the robot drives.

/// The first estimate exists: a fix the filter takes as its seed, and a valid heading.
const INIT_ESTIMATE: &[&str] = &[
    "gps_lat_deg",
    "gps_lon_deg",
    "gps_fix_quality",
    "gps_reported_sigma_m",
    "compass_valid",
    "gps_sigma_m",
    "use_receiver_sigma",
];
/// The calibrated compass reading, with or without an estimate.
const INIT_CALIBRATED: &[&str] = &[
    "compass_heading_deg",
    "compass_valid",
    "compass_offset_deg",
    "compass_deviation_a_deg",
    "compass_deviation_b_deg",
    "compass_deviation_c_deg",
    "compass_deviation_d_deg",
    "compass_deviation_e_deg",
    "calibration",
];
/// The first leg (the leg's start is the local frame's origin in one-leg mode; in
/// `mission_file` mode the legs are the plan's).
const INIT_LEG: &[&str] = &[
    "line_start_lat_deg",
    "line_start_lon_deg",
    "line_end_lat_deg",
    "line_end_lon_deg",
    "mission_file",
];
/// The first estimate's heading: the compass reading calibrated.
const INIT_HEADING: &[&[&str]] = &[INIT_ESTIMATE, INIT_CALIBRATED];
/// The first estimate against the first leg.
const INIT_TRACK: &[&[&str]] = &[INIT_ESTIMATE, INIT_LEG];
/// The heading error to the first leg: the law's own definition of it.
const INIT_HEADING_ERROR: &[&[&str]] = &[INIT_ESTIMATE, INIT_CALIBRATED, INIT_LEG, &["guidance"]];
/// An arrival at the first step: within the arrival radius of the target, or (line laws)
/// past the leg's finish line.
const INIT_ARRIVAL: &[&[&str]] = &[INIT_ESTIMATE, INIT_LEG, &["guidance", "arrival_radius_m"]];
/// The first step's state: an arrival, the facing check or the turn.
const INIT_STATE: &[&[&str]] = &[
    INIT_ESTIMATE,
    INIT_CALIBRATED,
    INIT_LEG,
    &["guidance", "arrival_radius_m", "facing_tolerance_deg"],
];
/// The first step's command: the state's knowns and the turn's rate and wheel geometry.
const INIT_COMMAND: &[&[&str]] = &[
    INIT_ESTIMATE,
    INIT_CALIBRATED,
    INIT_LEG,
    &["guidance", "arrival_radius_m", "facing_tolerance_deg"],
    &["turn_rate_dps", "track_width_m", "max_wheel_speed_mps"],
];
/// The mission's item after the first step: item 1, or the next one when the robot starts on
/// it (`mission_file` mode; one-leg mode leaves these at their starts).
const INIT_MISSION: &[&[&str]] = &[
    INIT_ESTIMATE,
    &["mission_file", "guidance", "arrival_radius_m"],
];
/// Every parameter of the controller: its state (filter, sequencer, last command) is internal,
/// and each parameter shapes it from the first step on.
const CONTROLLER_PARAMETERS: &[&str] = &[
    "deadband_deg",
    "correction_ratio",
    "arrival_radius_m",
    "cruise_speed_mps",
    "turn_rate_dps",
    "facing_tolerance_deg",
    "reorient_threshold_deg",
    "track_width_m",
    "max_wheel_speed_mps",
    "compass_offset_deg",
    "compass_deviation_a_deg",
    "compass_deviation_b_deg",
    "compass_deviation_c_deg",
    "compass_deviation_d_deg",
    "compass_deviation_e_deg",
    "calibration",
    "guidance",
    "gps_sigma_m",
    "compass_sigma_deg",
    "use_receiver_sigma",
    "gps_timeout_s",
    "compass_timeout_s",
    "mission_file",
];

const fn c(
    output: &'static str,
    step: &'static [&'static str],
    init: &'static [&'static [&'static str]],
) -> Structure {
    Structure {
        output,
        step,
        init,
        run: &[CONTROLLER_PARAMETERS],
        time: true,
    }
}

/// The controller's outputs. Its outputs at a communication point are the autopilot step of
/// its inputs there (`controller::evaluate`): direct feedthrough. In `mission_file` mode the
/// legs, the mission item and its end follow from the estimate, so from the sensors.
pub const CONTROLLER: &[Structure] = &[
    c("left_wheel_speed_mps", ALL_INPUTS, INIT_COMMAND),
    c("right_wheel_speed_mps", ALL_INPUTS, INIT_COMMAND),
    c("left_motor_cmd", ALL_INPUTS, INIT_COMMAND),
    c("right_motor_cmd", ALL_INPUTS, INIT_COMMAND),
    c("est_lat_deg", GPS_COMPASS, &[INIT_ESTIMATE]),
    c("est_lon_deg", GPS_COMPASS, &[INIT_ESTIMATE]),
    c("est_heading_deg", GPS_COMPASS, INIT_HEADING),
    // The compass reading calibrated, less the learnt bias, plus what the compass's lag still
    // owes (line laws): both follow from earlier steps, so of this step's inputs only the
    // compass moves it.
    c(
        "calibrated_heading_deg",
        &["compass_heading_deg", "compass_valid"],
        &[INIT_CALIBRATED],
    ),
    c(
        "heading_error_deg",
        SENSORS_AND_LEG_ENDS,
        INIT_HEADING_ERROR,
    ),
    c("xte_m", SENSORS_AND_LEG_ENDS, INIT_TRACK),
    // The leg's start sets the local frame when the controller is built (not later).
    c("distance_to_target_m", SENSORS_AND_LEG_END, INIT_TRACK),
    c("state", ALL_INPUTS, INIT_STATE),
    c("fault", GPS_COMPASS, &[INIT_ESTIMATE]),
    c("arrived", ALL_INPUTS, INIT_ARRIVAL),
    // The leg a step is driven on is chosen before the step reads the sensors (a reached
    // mission item starts the next leg at the next step): the legs' outputs follow the leg
    // inputs only, and in `mission_file` mode the committed state. At the first step it is
    // leg 1, from the origin of the local frame (the leg's start or the mission's home).
    c("leg_number", LEG, &[&["mission_file"]]),
    c("leg_line", LEG, &[&["line_number", "mission_file"]]),
    c("leg_start_east_m", LEG_START, &[]),
    c("leg_start_north_m", LEG_START, &[]),
    c("leg_end_east_m", LEG_END, &[INIT_LEG]),
    c("leg_end_north_m", LEG_END, &[INIT_LEG]),
    c("mission_item", GPS_COMPASS, INIT_MISSION),
    c("mission_complete", GPS_COMPASS, INIT_MISSION),
];

// The plant's parameters, in groups.
/// What moves the robot after the start: the drive, the latency, the ground (its random
/// disturbances are seeded) and the integration step.
const MOTION: &[&str] = &[
    "initial_heading_deg",
    "track_width_m",
    "skid_track_factor",
    "motor_time_constant_s",
    "left_gain",
    "right_gain",
    "latency_s",
    "plant_dt_s",
    "terrain",
    "seed",
];
const FRAME: &[&str] = &["origin_lat_deg", "origin_lon_deg"];
const START: &[&str] = &["start_east_m", "start_north_m"];
const GPS_MODEL: &[&str] = &[
    "gps_noise_m",
    "gps_multipath_m",
    "gps_lever_forward_m",
    "seed",
];
const COMPASS_MODEL: &[&str] = &["compass_noise_deg", "compass_deviation", "seed"];

const fn p(
    output: &'static str,
    init: &'static [&'static [&'static str]],
    run: &'static [&'static [&'static str]],
) -> Structure {
    Structure {
        output,
        step: &[],
        init,
        run,
        time: false,
    }
}

/// The plant's outputs. At a communication point they are its state sampled there: no input
/// reaches them before the next step (latency and motor lag), so `step` is empty throughout.
/// At the start (time 0) the receiver is on RTK fixed and the compass in its normal status by
/// construction, so the fix quality, HDOP and compass flags depend on no known then.
pub const PLANT: &[Structure] = &[
    p(
        "gps_lat_deg",
        &[&[
            "origin_lat_deg",
            "start_east_m",
            "start_north_m",
            "initial_heading_deg",
            "gps_noise_m",
            "gps_multipath_m",
            "gps_lever_forward_m",
            "seed",
        ]],
        &[FRAME, START, MOTION, GPS_MODEL],
    ),
    p(
        "gps_lon_deg",
        &[&[
            "origin_lat_deg",
            "origin_lon_deg",
            "start_east_m",
            "start_north_m",
            "initial_heading_deg",
            "gps_noise_m",
            "gps_multipath_m",
            "gps_lever_forward_m",
            "seed",
        ]],
        &[FRAME, START, MOTION, GPS_MODEL],
    ),
    p("gps_fix_quality", &[], &[&["seed"]]),
    p(
        "gps_reported_sigma_m",
        &[&["gps_noise_m", "gps_multipath_m"]],
        &[&["gps_noise_m", "gps_multipath_m", "seed"]],
    ),
    p("gps_hdop", &[], &[&["seed"]]),
    p(
        "compass_heading_deg",
        &[&[
            "initial_heading_deg",
            "compass_noise_deg",
            "compass_deviation",
            "seed",
        ]],
        &[MOTION, COMPASS_MODEL],
    ),
    p("compass_valid", &[], &[&["seed"]]),
    p("compass_warning", &[], &[&["seed"]]),
    p(
        "true_lat_deg",
        &[&["origin_lat_deg", "start_east_m", "start_north_m"]],
        &[FRAME, START, MOTION],
    ),
    p(
        "true_lon_deg",
        &[&[
            "origin_lat_deg",
            "origin_lon_deg",
            "start_east_m",
            "start_north_m",
        ]],
        &[FRAME, START, MOTION],
    ),
    p("true_heading_deg", &[&["initial_heading_deg"]], &[MOTION]),
    p("true_east_m", &[&["start_east_m"]], &[START, MOTION]),
    p("true_north_m", &[&["start_north_m"]], &[START, MOTION]),
];

/// Initial unknowns whose known enters with a constant factor: (output, known).
const CONSTANT_FACTOR: &[(&str, &str)] = &[
    ("true_east_m", "start_east_m"),
    ("true_north_m", "start_north_m"),
];

/// The structure of `output` of `model`.
///
/// # Panics
///
/// When `output` is not an output of `model` (the tests check that every output has one).
pub fn structure(model: Model, output: &str) -> &'static Structure {
    let list = match model {
        Model::Controller => CONTROLLER,
        Model::Plant => PLANT,
    };
    list.iter()
        .find(|s| s.output == output)
        .unwrap_or_else(|| panic!("{output} has no structure"))
}

/// Which list of the model structure.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum List {
    /// FMI 2 `<Outputs>`: the inputs at a communication point.
    Fmi2Outputs,
    /// FMI 3 `<Output>`: the inputs, the parameters and the time at a communication point.
    Fmi3Outputs,
    /// `<InitialUnknowns>` / `<InitialUnknown>`: the inputs and parameters at initialisation.
    InitialUnknowns,
}

/// The knowns `output` depends on in `list`, in value-reference order, with their kinds.
pub fn dependencies(model: Model, output: &Var, list: List) -> Vec<(&'static Var, DependencyKind)> {
    let s = structure(model, output.name);
    let table = model.table();
    table
        .iter()
        .filter(|k| {
            let n = &k.name;
            match (list, k.causality) {
                (List::Fmi2Outputs | List::Fmi3Outputs, Causality::Input) => s.step.contains(n),
                (List::Fmi3Outputs, Causality::Parameter) => s.run.iter().any(|g| g.contains(n)),
                (List::InitialUnknowns, Causality::Parameter | Causality::Input) => {
                    s.init.iter().any(|g| g.contains(n))
                }
                (List::Fmi3Outputs, Causality::Independent) => s.time,
                _ => false,
            }
        })
        .map(|k| {
            let constant =
                list == List::InitialUnknowns && CONSTANT_FACTOR.contains(&(output.name, k.name));
            let kind = if constant {
                DependencyKind::Constant
            } else {
                DependencyKind::Dependent
            };
            (k, kind)
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::vars::vr_of;

    /// Every output has one structure, and it names only knowns of its model: inputs in
    /// `step`, parameters in `init` and `run`.
    #[test]
    fn every_output_has_a_structure_of_knowns() {
        for model in Model::ALL {
            let table = model.table();
            let list = match model {
                Model::Controller => CONTROLLER,
                Model::Plant => PLANT,
            };
            let outputs: Vec<&str> = table
                .iter()
                .filter(|v| v.causality == Causality::Output)
                .map(|v| v.name)
                .collect();
            let listed: Vec<&str> = list.iter().map(|s| s.output).collect();
            assert_eq!(listed, outputs, "{}", model.name());
            let causality = |n: &str| {
                let vr = vr_of(table, n).unwrap_or_else(|| panic!("{n} is not a variable"));
                table[vr as usize].causality
            };
            for s in list {
                for n in s.step {
                    assert_eq!(causality(n), Causality::Input, "{}: {n}", s.output);
                }
                for n in s.run.iter().copied().flatten() {
                    assert_eq!(causality(n), Causality::Parameter, "{}: {n}", s.output);
                }
                for n in s.init.iter().copied().flatten() {
                    let k = causality(n);
                    assert!(matches!(k, Causality::Parameter | Causality::Input), "{n}");
                }
            }
        }
        // Variables the grouping would lose: the plant's tunable terrain moves the robot.
        assert!(
            structure(Model::Plant, "true_east_m")
                .run
                .iter()
                .any(|g| g.contains(&"terrain"))
        );
    }
}
