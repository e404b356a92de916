//! The variable tables: one per model, the single source of the FMI 2 and FMI 3
//! `modelDescription.xml`, the documentation page and the C ABI's value references.
//!
//! The controller's parameters are the core's tunables ([`tramline_core::tunables`]): their
//! names, types, starts, units and descriptions come from that table at compile time; only
//! their positions (the value references) are set here, and they never move.
//!
//! A variable's value reference is its position in its model's table (`time` is 0), so the
//! binary looks a variable up by indexing and the XML cannot name a reference the binary does
//! not know. Names are a contract: each output of one model feeds the input of the same name
//! of the other.

/// What a variable is for (FMI `causality`).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Causality {
    /// Set before initialisation (or, when tunable, between steps).
    Parameter,
    /// Set by the master before each step.
    Input,
    /// Computed by the FMU.
    Output,
    /// The simulation time.
    Independent,
}

impl Causality {
    /// The FMI attribute value.
    pub fn as_str(self) -> &'static str {
        match self {
            Self::Parameter => "parameter",
            Self::Input => "input",
            Self::Output => "output",
            Self::Independent => "independent",
        }
    }
}

/// When a variable may change (FMI `variability`).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Variability {
    /// Only before the end of initialisation.
    Fixed,
    /// Between steps too (parameters).
    Tunable,
    /// Only at communication points.
    Discrete,
    /// At any time.
    Continuous,
}

impl Variability {
    /// The FMI attribute value.
    pub fn as_str(self) -> &'static str {
        match self {
            Self::Fixed => "fixed",
            Self::Tunable => "tunable",
            Self::Discrete => "discrete",
            Self::Continuous => "continuous",
        }
    }
}

/// A value of one of the types the models use (FMI 2 Real, Integer, Boolean, String; FMI 3
/// Float64, Int32, Boolean, String).
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub enum Value {
    /// A real number.
    Real(f64),
    /// A 32-bit integer.
    Integer(i32),
    /// A boolean.
    Boolean(bool),
    /// A string: its text is kept beside the values ([`crate::values::Values::text`]); the
    /// start is the empty string.
    Text,
}

impl Value {
    /// The FMI 2 element name of the type.
    pub fn fmi2_type(&self) -> &'static str {
        match self {
            Self::Real(_) => "Real",
            Self::Integer(_) => "Integer",
            Self::Boolean(_) => "Boolean",
            Self::Text => "String",
        }
    }

    /// The FMI 3 element name of the type.
    pub fn fmi3_type(&self) -> &'static str {
        match self {
            Self::Real(_) => "Float64",
            Self::Integer(_) => "Int32",
            Self::Boolean(_) => "Boolean",
            Self::Text => "String",
        }
    }

    /// The value as an XML `start` attribute (reals round-trip exactly).
    pub fn xml(&self) -> String {
        match self {
            Self::Real(x) => format!("{x:?}"),
            Self::Integer(i) => i.to_string(),
            Self::Boolean(b) => b.to_string(),
            Self::Text => String::new(),
        }
    }
}

/// One variable of a model.
#[derive(Debug, Clone, PartialEq)]
pub struct Var {
    /// The name (the contract with masters and the other model).
    pub name: &'static str,
    /// Value reference: the position in the table.
    pub vr: u32,
    /// What it is for.
    pub causality: Causality,
    /// When it may change.
    pub variability: Variability,
    /// The type and start value (for outputs the value before the first computation; it is
    /// not written to the XML, where outputs are `initial="calculated"`).
    pub start: Value,
    /// The unit, one of [`UNITS`], if it has one.
    pub unit: Option<&'static str>,
    /// What it means.
    pub description: &'static str,
}

impl Var {
    /// True when the XML carries a `start` (parameters and inputs).
    pub fn has_start(&self) -> bool {
        matches!(self.causality, Causality::Parameter | Causality::Input)
    }
}

/// The units the variables use: name, SI base-unit exponents (m, s, rad) and factor.
pub const UNITS: [(&str, [i32; 3], f64); 5] = [
    ("m", [1, 0, 0], 1.0),
    ("m/s", [1, -1, 0], 1.0),
    ("deg", [0, 0, 1], std::f64::consts::PI / 180.0),
    ("deg/s", [0, -1, 1], std::f64::consts::PI / 180.0),
    ("s", [0, 1, 0], 1.0),
];

/// Codes of the controller's `state` output (the core's [`AutopilotState::code`]).
///
/// [`AutopilotState::code`]: tramline_core::autopilot::AutopilotState::code
pub const STATE_CODES: [(i32, &str, &str); 6] = [
    (0, "idle", "not started: no leg yet"),
    (
        1,
        "rotate",
        "turning in place towards the target (the start of every leg)",
    ),
    (2, "drive", "driving the leg with the angular correction"),
    (
        3,
        "arrived",
        "within the arrival radius of the target (this step)",
    ),
    (
        4,
        "done",
        "the leg is complete; stopped until the master gives the next one",
    ),
    (
        5,
        "fault",
        "stopped: no estimate yet, GPS or compass lost, filter reset, bad time (see `fault`)",
    ),
];

/// Codes of the controller's `fault` output.
pub const FAULT_CODES: [(i32, &str); 6] = [
    (0, "no fault"),
    (
        1,
        "no estimate yet (waiting for a GPS fix and a compass heading)",
    ),
    (2, "GPS lost (no usable fix for gps_timeout_s)"),
    (3, "compass lost (no valid heading for compass_timeout_s)"),
    (4, "estimator diverged and was reset"),
    (5, "time went backwards or was not finite"),
];

const fn v(
    name: &'static str,
    causality: Causality,
    variability: Variability,
    start: Value,
    unit: Option<&'static str>,
    description: &'static str,
) -> Var {
    Var {
        name,
        vr: 0,
        causality,
        variability,
        start,
        unit,
        description,
    }
}

const fn numbered<const N: usize>(mut vars: [Var; N]) -> [Var; N] {
    let mut i = 0;
    while i < N {
        // Tables have a few dozen entries.
        vars[i].vr = i as u32;
        i += 1;
    }
    vars
}

/// The value reference of `name` in `table`, at compile time (an unknown name does not
/// compile when used through [`vr!`](crate::vr)).
pub const fn index_of(table: &[Var], name: &str) -> usize {
    let mut i = 0;
    while i < table.len() {
        if tramline_core::tunables::str_eq(table[i].name, name) {
            return i;
        }
        i += 1;
    }
    panic!("no such variable")
}

/// The value reference (table index) of a variable, checked at compile time:
/// `vr!(CONTROLLER, "xte_m")`.
#[macro_export]
macro_rules! vr {
    ($table:ident, $name:literal) => {
        const { $crate::vars::index_of($crate::vars::$table, $name) }
    };
}

use Causality::{Independent, Input, Output, Parameter};
use Value::{Boolean as B, Integer as I, Real as R};
use Variability::{Continuous, Discrete, Fixed, Tunable};
use tramline_core::tunables::{self, Kind};

/// The controller's parameter of the core's tunable `name` (its FMU name): type and start
/// from the tunable's kind and default, its unit and its doc. An unknown name does not
/// compile.
const fn param(name: &'static str) -> Var {
    let Some(t) = tunables::by_fmu(name) else {
        panic!("no tunable has this FMU name")
    };
    let start = match t.kind {
        Kind::Real => R(t.default),
        Kind::Whole => I(t.default as i32),
        Kind::Flag => B(t.default != 0.0),
    };
    v(
        name,
        Parameter,
        Fixed,
        start,
        tunables::unit_symbol(t.unit),
        t.doc,
    )
}

/// The core's tunable behind `var`, when `var` is one of the controller's parameters.
pub fn tunable(var: &Var) -> Option<&'static tunables::Tunable> {
    let own = CONTROLLER.get(var.vr as usize) == Some(var) && var.causality == Parameter;
    if own {
        tunables::by_fmu(var.name)
    } else {
        None
    }
}

const M: Option<&str> = Some("m");
const MPS: Option<&str> = Some("m/s");
const DEG: Option<&str> = Some("deg");
const S: Option<&str> = Some("s");

const fn time() -> Var {
    v(
        "time",
        Independent,
        Continuous,
        R(0.0),
        S,
        "Simulation time",
    )
}

/// The controller's table: the autopilot step (calibration, Kalman filter, the paper's
/// angular correction) for one leg at a time.
pub const CONTROLLER: &[Var] = &numbered([
    time(),
    // Parameters: the tunables of the core's table, in value-reference order.
    param("deadband_deg"),
    param("correction_ratio"),
    param("arrival_radius_m"),
    param("cruise_speed_mps"),
    param("turn_rate_dps"),
    param("facing_tolerance_deg"),
    param("reorient_threshold_deg"),
    param("track_width_m"),
    param("max_wheel_speed_mps"),
    param("compass_offset_deg"),
    param("compass_deviation_a_deg"),
    param("compass_deviation_b_deg"),
    param("compass_deviation_c_deg"),
    param("compass_deviation_d_deg"),
    param("compass_deviation_e_deg"),
    param("calibration"),
    param("guidance"),
    param("gps_sigma_m"),
    param("compass_sigma_deg"),
    param("use_receiver_sigma"),
    param("gps_timeout_s"),
    param("compass_timeout_s"),
    // Inputs.
    v(
        "gps_lat_deg",
        Input,
        Discrete,
        R(36.94),
        DEG,
        "GPS fix: antenna latitude",
    ),
    v(
        "gps_lon_deg",
        Input,
        Discrete,
        R(30.84),
        DEG,
        "GPS fix: antenna longitude",
    ),
    v(
        "gps_fix_quality",
        Input,
        Discrete,
        I(4),
        None,
        "GPS fix quality, NMEA GGA code (0 no fix, 1 GPS, 2 DGPS, 4 RTK fixed, 5 RTK float, ...)",
    ),
    v(
        "gps_reported_sigma_m",
        Input,
        Discrete,
        R(0.0),
        M,
        "The receiver's own position standard deviation (GST); 0 when it reports none",
    ),
    v(
        "compass_heading_deg",
        Input,
        Discrete,
        R(0.0),
        DEG,
        "Compass heading as the compass reports it (uncalibrated), clockwise from north",
    ),
    v(
        "compass_valid",
        Input,
        Discrete,
        B(true),
        None,
        "False when the compass flagged an alarm or sent no heading",
    ),
    v(
        "compass_warning",
        Input,
        Discrete,
        B(false),
        None,
        "True when the compass flagged a warning (HMR3000 status M or O): the heading is used with a larger noise by the line laws",
    ),
    v(
        "line_start_lat_deg",
        Input,
        Discrete,
        R(36.94),
        DEG,
        "Start of the leg to drive: latitude (the master may change the leg between steps)",
    ),
    v(
        "line_start_lon_deg",
        Input,
        Discrete,
        R(30.84),
        DEG,
        "Start of the leg to drive: longitude",
    ),
    v(
        "line_end_lat_deg",
        Input,
        Discrete,
        R(36.940_27),
        DEG,
        "End (target) of the leg: latitude",
    ),
    v(
        "line_end_lon_deg",
        Input,
        Discrete,
        R(30.84),
        DEG,
        "End (target) of the leg: longitude",
    ),
    v(
        "line_number",
        Input,
        Discrete,
        I(1),
        None,
        "Line number of the leg for the records; 0 for a transit between lines",
    ),
    // Outputs.
    v(
        "left_wheel_speed_mps",
        Output,
        Discrete,
        R(0.0),
        MPS,
        "Left wheel speed command",
    ),
    v(
        "right_wheel_speed_mps",
        Output,
        Discrete,
        R(0.0),
        MPS,
        "Right wheel speed command",
    ),
    v(
        "left_motor_cmd",
        Output,
        Discrete,
        I(0),
        None,
        "Left motor command in RoboteQ units, -1000..1000 (!G 1 n)",
    ),
    v(
        "right_motor_cmd",
        Output,
        Discrete,
        I(0),
        None,
        "Right motor command in RoboteQ units, -1000..1000 (!G 2 n)",
    ),
    v(
        "est_lat_deg",
        Output,
        Discrete,
        R(0.0),
        DEG,
        "Kalman estimate of the turning centre: latitude (0 until the first estimate)",
    ),
    v(
        "est_lon_deg",
        Output,
        Discrete,
        R(0.0),
        DEG,
        "Kalman estimate of the turning centre: longitude (0 until the first estimate)",
    ),
    v(
        "est_heading_deg",
        Output,
        Discrete,
        R(0.0),
        DEG,
        "Kalman estimate of the true heading, clockwise from north",
    ),
    v(
        "calibrated_heading_deg",
        Output,
        Discrete,
        R(0.0),
        DEG,
        "The last valid compass reading after calibration",
    ),
    v(
        "heading_error_deg",
        Output,
        Discrete,
        R(0.0),
        DEG,
        "Estimated heading minus the azimuth to the target, in [-180, 180)",
    ),
    v(
        "xte_m",
        Output,
        Discrete,
        R(0.0),
        M,
        "Signed cross-track error of the estimate to the leg (positive right of the direction of travel)",
    ),
    v(
        "distance_to_target_m",
        Output,
        Discrete,
        R(0.0),
        M,
        "Distance from the estimate to the leg's end",
    ),
    v(
        "state",
        Output,
        Discrete,
        I(0),
        None,
        "0 idle, 1 rotate, 2 drive, 3 arrived, 4 done, 5 fault",
    ),
    v(
        "fault",
        Output,
        Discrete,
        I(0),
        None,
        "0 none, 1 no estimate yet, 2 GPS lost, 3 compass lost, 4 estimator reset, 5 bad time",
    ),
    v(
        "arrived",
        Output,
        Discrete,
        B(false),
        None,
        "True once the leg's end is reached (state 3 or 4): the master may give the next leg",
    ),
    v(
        "leg_number",
        Output,
        Discrete,
        I(0),
        None,
        "The leg this step was driven on: legs are numbered 1, 2, ... as they are started (0: none yet)",
    ),
    v(
        "leg_line",
        Output,
        Discrete,
        I(0),
        None,
        "The line number of this step's leg for the statistics (legs of 3 m and more, numbered in order; 0: a transit or no leg)",
    ),
    v(
        "leg_start_east_m",
        Output,
        Discrete,
        R(0.0),
        M,
        "This step's leg's start, east of the controller's origin (the mission's home; in one-leg mode the leg's start)",
    ),
    v(
        "leg_start_north_m",
        Output,
        Discrete,
        R(0.0),
        M,
        "This step's leg's start, north of the controller's origin",
    ),
    v(
        "leg_end_east_m",
        Output,
        Discrete,
        R(0.0),
        M,
        "This step's leg's target, east of the controller's origin",
    ),
    v(
        "leg_end_north_m",
        Output,
        Discrete,
        R(0.0),
        M,
        "This step's leg's target, north of the controller's origin",
    ),
    v(
        "mission_file",
        Parameter,
        Fixed,
        Value::Text,
        None,
        "A .plan or QGC WPL 110 mission (path, relative to the host's working directory): when set, the controller drives the whole mission from item 1 with tramline's mission runner, as tramline run's AUTO and tramline sim --mission do, and the line_* inputs are not used; empty: one leg, from the line_* inputs",
    ),
    v(
        "mission_item",
        Output,
        Discrete,
        I(0),
        None,
        "The current mission item's sequence number (mission_file mode; 0 in one-leg mode)",
    ),
    v(
        "mission_complete",
        Output,
        Discrete,
        B(false),
        None,
        "True from the step at which the mission's last item is done (mission_file mode)",
    ),
]);

/// The plant's table: the simulated robot (skid-steer drive, terrain, latency) with its RTK
/// GPS and HMR3000 compass.
pub const PLANT: &[Var] = &numbered([
    time(),
    // Parameters.
    v(
        "origin_lat_deg",
        Parameter,
        Fixed,
        R(36.94),
        DEG,
        "Origin of the field's local frame: latitude",
    ),
    v(
        "origin_lon_deg",
        Parameter,
        Fixed,
        R(30.84),
        DEG,
        "Origin of the field's local frame: longitude",
    ),
    v(
        "start_east_m",
        Parameter,
        Fixed,
        R(0.0),
        M,
        "Start of the turning centre, east of the origin",
    ),
    v(
        "start_north_m",
        Parameter,
        Fixed,
        R(0.0),
        M,
        "Start of the turning centre, north of the origin",
    ),
    v(
        "initial_heading_deg",
        Parameter,
        Fixed,
        R(20.0),
        DEG,
        "True heading at the start, clockwise from north",
    ),
    v(
        "track_width_m",
        Parameter,
        Fixed,
        R(1.40),
        M,
        "Distance between the left and right tyre centres",
    ),
    v(
        "skid_track_factor",
        Parameter,
        Fixed,
        R(1.2),
        None,
        "Effective / geometric track width of the skid steer (1 = ideal differential drive)",
    ),
    v(
        "motor_time_constant_s",
        Parameter,
        Fixed,
        R(0.3),
        S,
        "Time constant of each motor's response to a speed step",
    ),
    v(
        "left_gain",
        Parameter,
        Fixed,
        R(1.005),
        None,
        "Ground speed / delivered speed, left",
    ),
    v(
        "right_gain",
        Parameter,
        Fixed,
        R(0.995),
        None,
        "Ground speed / delivered speed, right",
    ),
    v(
        "latency_s",
        Parameter,
        Fixed,
        R(0.05),
        S,
        "Delay from a wheel command to the motors",
    ),
    v(
        "plant_dt_s",
        Parameter,
        Fixed,
        R(0.01),
        S,
        "Integration step of the plant (at most this; a communication step is split evenly)",
    ),
    v(
        "terrain",
        Parameter,
        Tunable,
        I(0),
        None,
        "Ground profile: 0 rough (the paper's lines 1-9), 1 smooth (lines 10-18); may change between steps",
    ),
    v(
        "gps_noise_m",
        Parameter,
        Fixed,
        R(0.015),
        M,
        "GPS white noise per axis, 1 sigma",
    ),
    v(
        "gps_multipath_m",
        Parameter,
        Fixed,
        R(0.01),
        M,
        "GPS multipath (Gauss-Markov, 30 s) per axis, 1 sigma",
    ),
    v(
        "gps_lever_forward_m",
        Parameter,
        Fixed,
        R(0.0),
        M,
        "GPS antenna ahead of the turning centre",
    ),
    v(
        "compass_noise_deg",
        Parameter,
        Fixed,
        R(0.5),
        DEG,
        "Compass white noise, 1 sigma",
    ),
    v(
        "compass_deviation",
        Parameter,
        Fixed,
        B(true),
        None,
        "Apply the robot's own compass deviation (the paper's Table 1 fit)",
    ),
    v(
        "seed",
        Parameter,
        Fixed,
        I(1),
        None,
        "Seed of every random process: the same seed gives a bit-identical run",
    ),
    // Inputs.
    v(
        "left_wheel_speed_mps",
        Input,
        Discrete,
        R(0.0),
        MPS,
        "Left wheel speed command",
    ),
    v(
        "right_wheel_speed_mps",
        Input,
        Discrete,
        R(0.0),
        MPS,
        "Right wheel speed command",
    ),
    // Outputs.
    v(
        "gps_lat_deg",
        Output,
        Discrete,
        R(0.0),
        DEG,
        "GPS fix: antenna latitude",
    ),
    v(
        "gps_lon_deg",
        Output,
        Discrete,
        R(0.0),
        DEG,
        "GPS fix: antenna longitude",
    ),
    v(
        "gps_fix_quality",
        Output,
        Discrete,
        I(0),
        None,
        "GPS fix quality, NMEA GGA code (4 RTK fixed, 5 RTK float, 1 autonomous, 0 no fix)",
    ),
    v(
        "gps_reported_sigma_m",
        Output,
        Discrete,
        R(0.0),
        M,
        "The receiver's own position standard deviation (GST); 0 without a fix",
    ),
    v(
        "gps_hdop",
        Output,
        Discrete,
        R(0.0),
        None,
        "Horizontal dilution of precision; 0 without a fix",
    ),
    v(
        "compass_heading_deg",
        Output,
        Discrete,
        R(0.0),
        DEG,
        "Compass heading as the HMR3000 reports it (with its deviation), clockwise from north",
    ),
    v(
        "compass_valid",
        Output,
        Discrete,
        B(true),
        None,
        "False while the compass is in alarm",
    ),
    v(
        "compass_warning",
        Output,
        Discrete,
        B(false),
        None,
        "True while the compass is in a magnetic warning (its heading carries an extra error)",
    ),
    v(
        "true_lat_deg",
        Output,
        Continuous,
        R(0.0),
        DEG,
        "True position of the turning centre: latitude",
    ),
    v(
        "true_lon_deg",
        Output,
        Continuous,
        R(0.0),
        DEG,
        "True position of the turning centre: longitude",
    ),
    v(
        "true_heading_deg",
        Output,
        Continuous,
        R(0.0),
        DEG,
        "True heading, clockwise from north",
    ),
    v(
        "true_east_m",
        Output,
        Continuous,
        R(0.0),
        M,
        "True position east of the origin",
    ),
    v(
        "true_north_m",
        Output,
        Continuous,
        R(0.0),
        M,
        "True position north of the origin",
    ),
]);

/// Index of `name` in `table` (the value reference); `None` if it is not there.
pub fn vr_of(table: &[Var], name: &str) -> Option<u32> {
    table.iter().find(|v| v.name == name).map(|v| v.vr)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn value_references_are_positions_and_names_unique() {
        assert_eq!(
            crate::vr!(CONTROLLER, "xte_m"),
            vr_of(CONTROLLER, "xte_m").unwrap() as usize
        );
        for table in [CONTROLLER, PLANT] {
            for (i, v) in table.iter().enumerate() {
                assert_eq!(v.vr as usize, i);
                assert_eq!(vr_of(table, v.name), Some(v.vr), "{} is not unique", v.name);
                if let Some(u) = v.unit {
                    assert!(UNITS.iter().any(|x| x.0 == u), "{u}");
                }
            }
            assert_eq!(table[0].name, "time");
        }
    }

    /// The controller's parameters are the core's tunables: every tunable with an FMU name is
    /// a parameter whose type, start, unit and description are the table's, and every
    /// parameter but the mission file is a tunable.
    #[test]
    fn controller_parameters_are_the_core_tunables() {
        use tramline_core::tunables::TUNABLES;
        for t in TUNABLES {
            let Some(name) = t.fmu else { continue };
            let vr = vr_of(CONTROLLER, name).unwrap_or_else(|| panic!("no variable {name}"));
            let var = &CONTROLLER[vr as usize];
            assert_eq!(var.causality, Parameter, "{name}");
            let start = match var.start {
                Value::Real(x) => x,
                Value::Integer(n) => f64::from(n),
                Value::Boolean(b) => f64::from(u8::from(b)),
                Value::Text => f64::NAN,
            };
            assert_eq!(
                start, t.default,
                "{name}: start {start}, table {}",
                t.default
            );
            assert_eq!(var.unit, tunables::unit_symbol(t.unit), "{name}");
            assert_eq!(var.description, t.doc, "{name}");
            assert!(tunable(var).is_some(), "{name}");
        }
        for var in CONTROLLER.iter().filter(|v| v.causality == Parameter) {
            assert!(
                tunable(var).is_some() || var.name == "mission_file",
                "{} is not in the core's table",
                var.name
            );
        }
        // The plant's track width is the plant's, not the controller's tunable.
        let plant_track = &PLANT[vr_of(PLANT, "track_width_m").unwrap() as usize];
        assert!(tunable(plant_track).is_none());
        assert_eq!(
            CONTROLLER[vr_of(CONTROLLER, "turn_rate_dps").unwrap() as usize].unit,
            Some("deg/s")
        );
        assert!(UNITS.contains(&("deg/s", [0, -1, 1], std::f64::consts::PI / 180.0)));
    }

    /// Value references never move: the parameters keep the positions they had when the
    /// table moved to the core (masters and saved FMU states use them).
    #[test]
    fn parameter_value_references_are_unchanged() {
        let names: Vec<&str> = CONTROLLER[1..=23].iter().map(|v| v.name).collect();
        assert_eq!(
            names,
            [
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
                "gps_lat_deg",
            ]
        );
        assert_eq!(vr_of(CONTROLLER, "mission_file"), Some(55));
        assert_eq!(CONTROLLER.len(), 58);
    }

    #[test]
    fn every_plant_output_feeds_a_controller_input_of_the_same_name_and_back() {
        let find = |t: &[Var], n: &str, c: Causality| {
            t.iter().find(|v| v.name == n && v.causality == c).cloned()
        };
        let mut coupled = 0;
        for o in PLANT.iter().filter(|v| v.causality == Output) {
            if let Some(i) = find(CONTROLLER, o.name, Input) {
                assert_eq!(i.start.fmi2_type(), o.start.fmi2_type());
                assert_eq!(i.unit, o.unit);
                coupled += 1;
            }
        }
        assert_eq!(
            coupled, 7,
            "gps lat, lon, quality, sigma; compass heading, valid, warning"
        );
        for name in ["left_wheel_speed_mps", "right_wheel_speed_mps"] {
            assert!(find(CONTROLLER, name, Output).is_some());
            assert!(find(PLANT, name, Input).is_some());
        }
    }

    #[test]
    fn the_issue_s_names_are_all_there() {
        let c = [
            "deadband_deg",
            "correction_ratio",
            "arrival_radius_m",
            "cruise_speed_mps",
            "track_width_m",
            "compass_offset_deg",
            "compass_deviation_a_deg",
            "compass_deviation_e_deg",
            "calibration",
            "guidance",
            "gps_sigma_m",
            "compass_sigma_deg",
            "gps_lat_deg",
            "gps_lon_deg",
            "gps_fix_quality",
            "compass_heading_deg",
            "compass_valid",
            "line_start_lat_deg",
            "line_start_lon_deg",
            "line_end_lat_deg",
            "line_end_lon_deg",
            "left_wheel_speed_mps",
            "right_wheel_speed_mps",
            "left_motor_cmd",
            "right_motor_cmd",
            "est_lat_deg",
            "est_lon_deg",
            "est_heading_deg",
            "heading_error_deg",
            "xte_m",
            "distance_to_target_m",
            "state",
            "arrived",
        ];
        let p = [
            "origin_lat_deg",
            "origin_lon_deg",
            "initial_heading_deg",
            "track_width_m",
            "terrain",
            "gps_noise_m",
            "compass_noise_deg",
            "seed",
            "left_wheel_speed_mps",
            "right_wheel_speed_mps",
            "gps_lat_deg",
            "gps_lon_deg",
            "gps_fix_quality",
            "compass_heading_deg",
            "compass_valid",
            "true_lat_deg",
            "true_lon_deg",
            "true_heading_deg",
            "true_east_m",
            "true_north_m",
        ];
        for n in c {
            assert!(vr_of(CONTROLLER, n).is_some(), "controller {n}");
        }
        for n in p {
            assert!(vr_of(PLANT, n).is_some(), "plant {n}");
        }
    }
}
