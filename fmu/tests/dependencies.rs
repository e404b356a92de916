//! The declared `<ModelStructure>` against the models' behaviour, through the FMI 2 C ABI:
//! every known is perturbed and the outputs that move are compared with the `dependencies`
//! of the FMI 2 `modelDescription.xml` (read back with the `fmi-schema` crate).
//!
//! - `InitialUnknowns` (FMI 2.0.4 §2.2.8, FMI 3.0 §2.4.8): the knowns are the inputs, the
//!   variables with `initial="exact"` (here every parameter) and the start time. Each known is
//!   set on a fresh instance before `fmi2EnterInitializationMode`, and the outputs are read in
//!   initialisation mode, where they are computed from the knowns.
//! - `Outputs`: the knowns at a communication point are the inputs. The FMU re-evaluates its
//!   outputs when an input is set at a communication point, without time advancing (the
//!   controller's outputs are the autopilot step of the inputs at that time; the plant's are
//!   its state there), so direct feedthrough is seen as it is: input set, outputs read again
//!   at the same time, then the FMU state from before the perturbation restored.
//!
//! A dependency holds in some states only (a turn-in-place step does not read the drive law's
//! band; a fix's standard deviation matters at the first step only above the filter's limit):
//! the moved sets are united over scenarios that reach every branch (whole runs for `Outputs`;
//! for the controller's `InitialUnknowns` a seeded search over 300 first steps plus the edges
//! no search hits), and the union must equal the declaration, both ways, for both models. The
//! few declared dependencies no scenario here shows are listed, each with the reason, in
//! [`NOT_SHOWN`].

#![allow(clippy::unwrap_used, clippy::expect_used)]

use std::collections::{BTreeMap, BTreeSet};
use std::ffi::{CStr, CString, c_char, c_int, c_void};

use tramline_fmu::fmi2::{self, CallbackFunctions};
use tramline_fmu::model::Model;
use tramline_fmu::vars::{Causality, Value, Var, vr_of};
use tramline_fmu::xml::{FmiVersion, model_description};

/// One FMI 2 instance driven through the exported C functions.
struct Fmu2 {
    c: *mut c_void,
    model: Model,
    _name: CString,
    _cb: Box<CallbackFunctions>,
}

impl Fmu2 {
    fn new(model: Model) -> Self {
        let cb = Box::new(CallbackFunctions {
            logger: None,
            allocate_memory: None,
            free_memory: None,
            step_finished: None,
            component_environment: std::ptr::null_mut(),
        });
        let name = CString::new(model.name()).unwrap();
        let guid = CString::new(model.guid()).unwrap();
        // SAFETY: valid strings and callbacks that outlive the instance.
        let c = unsafe {
            fmi2::fmi2Instantiate(
                name.as_ptr(),
                1,
                guid.as_ptr(),
                std::ptr::null(),
                &*cb,
                0,
                0,
            )
        };
        assert!(!c.is_null());
        Self {
            c,
            model,
            _name: name,
            _cb: cb,
        }
    }

    fn var(&self, name: &str) -> &'static Var {
        let t = self.model.table();
        &t[vr_of(t, name).unwrap_or_else(|| panic!("no {name}")) as usize]
    }

    /// Sets `name`; the status (0 OK).
    fn set(&mut self, name: &str, v: &Known) -> c_int {
        let r = self.var(name).vr;
        // SAFETY: one reference and one value (a NUL-terminated text living across the call).
        unsafe {
            match v {
                Known::Value(Value::Real(x)) => fmi2::fmi2SetReal(self.c, &r, 1, x),
                Known::Value(Value::Integer(n)) => fmi2::fmi2SetInteger(self.c, &r, 1, n),
                Known::Value(Value::Boolean(b)) => {
                    fmi2::fmi2SetBoolean(self.c, &r, 1, &c_int::from(*b))
                }
                Known::Value(Value::Text) => unreachable!(),
                Known::Text(s) => {
                    let s = CString::new(s.as_str()).unwrap();
                    let p = s.as_ptr();
                    fmi2::fmi2SetString(self.c, &r, 1, &p)
                }
            }
        }
    }

    fn get(&mut self, name: &str) -> Known {
        let var = self.var(name);
        let r = var.vr;
        // SAFETY: one reference and one writable value; a text the FMU keeps until the next get.
        unsafe {
            match var.start {
                Value::Real(_) => {
                    let mut x = f64::NAN;
                    assert_eq!(fmi2::fmi2GetReal(self.c, &r, 1, &mut x), 0, "{name}");
                    Known::Value(Value::Real(x))
                }
                Value::Integer(_) => {
                    let mut n = 0;
                    assert_eq!(fmi2::fmi2GetInteger(self.c, &r, 1, &mut n), 0, "{name}");
                    Known::Value(Value::Integer(n))
                }
                Value::Boolean(_) => {
                    let mut b = 0;
                    assert_eq!(fmi2::fmi2GetBoolean(self.c, &r, 1, &mut b), 0, "{name}");
                    Known::Value(Value::Boolean(b != 0))
                }
                Value::Text => {
                    let mut p: *const c_char = std::ptr::null();
                    assert_eq!(fmi2::fmi2GetString(self.c, &r, 1, &mut p), 0, "{name}");
                    Known::Text(CStr::from_ptr(p).to_string_lossy().into_owned())
                }
            }
        }
    }

    /// Every output's value, by name; `None` when the FMU refuses to compute them (a
    /// combination of knowns it does not accept, such as a paper's-law variable under a line
    /// law).
    fn try_outputs(&mut self) -> Option<BTreeMap<&'static str, Known>> {
        let first = self
            .model
            .table()
            .iter()
            .find(|v| v.causality == Causality::Output)
            .unwrap();
        let mut x = f64::NAN;
        // SAFETY: one reference and one writable value.
        let status = unsafe { fmi2::fmi2GetReal(self.c, &first.vr, 1, &mut x) };
        (status == 0).then(|| self.outputs())
    }

    /// Every output's value, by name.
    fn outputs(&mut self) -> BTreeMap<&'static str, Known> {
        let names: Vec<&'static str> = self
            .model
            .table()
            .iter()
            .filter(|v| v.causality == Causality::Output)
            .map(|v| v.name)
            .collect();
        names.into_iter().map(|n| (n, self.get(n))).collect()
    }

    fn enter_init(&mut self, start_s: f64) {
        // SAFETY: a live instance.
        unsafe {
            assert_eq!(
                fmi2::fmi2SetupExperiment(self.c, 0, 0.0, start_s, 0, 0.0),
                0
            );
            assert_eq!(fmi2::fmi2EnterInitializationMode(self.c), 0);
        }
    }

    fn exit_init(&mut self) {
        // SAFETY: a live instance.
        assert_eq!(unsafe { fmi2::fmi2ExitInitializationMode(self.c) }, 0);
    }

    fn step(&mut self, t: f64, h: f64) {
        // SAFETY: a live instance.
        assert_eq!(unsafe { fmi2::fmi2DoStep(self.c, t, h, 1) }, 0);
    }

    fn save(&mut self) -> *mut c_void {
        let mut s: *mut c_void = std::ptr::null_mut();
        // SAFETY: a live instance; `s` receives a new FMU state.
        assert_eq!(unsafe { fmi2::fmi2GetFMUstate(self.c, &mut s) }, 0);
        s
    }

    fn restore(&mut self, s: *mut c_void) {
        // SAFETY: a live instance and a live state of it.
        assert_eq!(unsafe { fmi2::fmi2SetFMUstate(self.c, s) }, 0);
    }

    fn free_state(&mut self, mut s: *mut c_void) {
        // SAFETY: a live instance and a live state of it, freed once.
        assert_eq!(unsafe { fmi2::fmi2FreeFMUstate(self.c, &mut s) }, 0);
    }
}

impl Drop for Fmu2 {
    fn drop(&mut self) {
        // SAFETY: a live instance, freed once.
        unsafe { fmi2::fmi2FreeInstance(self.c) }
    }
}

/// A value to set or read: a number, code or flag, or a text.
#[derive(Debug, Clone, PartialEq)]
enum Known {
    Value(Value),
    Text(String),
}

/// The perturbed value of the known `var` whose value is `v`: a sensible step within its range.
fn perturbed(model: Model, var: &Var, v: &Known, plan: &str) -> Known {
    use Value::{Boolean, Integer, Real};
    let Known::Value(v) = v else {
        return Known::Text(plan.to_string());
    };
    if let Boolean(b) = v {
        return Known::Value(Boolean(!b));
    }
    // Codes: the next one within the range (no fix ↔ RTK fixed for the fix quality).
    if let (Integer(n), Model::Controller) = (v, model) {
        let next = match tramline_core::tunables::by_fmu(var.name) {
            Some(t) if f64::from(n + 1) <= t.max => n + 1,
            Some(t) => t.min as i32,
            None if var.name == "gps_fix_quality" => {
                if *n == 0 {
                    4
                } else {
                    0
                }
            }
            None => n + 1,
        };
        return Known::Value(Integer(next));
    }
    let step = match (model, var.name) {
        (_, n) if n.ends_with("_lat_deg") || n.ends_with("_lon_deg") => 2e-5,
        (Model::Plant, "start_east_m" | "start_north_m") => 5.0,
        (Model::Plant, "plant_dt_s") => -0.005,
        (Model::Plant, n) if n.ends_with("_deg") => 10.0,
        (Model::Plant, "seed") => 2.0,
        (Model::Plant, "terrain") => 1.0,
        (Model::Plant, _) => 0.05,
        (Model::Controller, "compass_heading_deg") => 20.0,
        (Model::Controller, "gps_reported_sigma_m") => 0.05,
        (Model::Controller, "gps_fix_quality") => -4.0,
        (Model::Controller, "line_number") => 1.0,
        (Model::Controller, "calibration") => 1.0,
        (Model::Controller, "guidance") => 3.0,
        (Model::Controller, n) => {
            let t = tramline_core::tunables::by_fmu(n).unwrap();
            let x = match v {
                Real(x) => *x,
                _ => 0.0,
            };
            let d = (0.2 * (t.max - t.min)).min(0.5 * x.abs().max(0.1));
            if x + d <= t.max { d } else { -d }
        }
    };
    Known::Value(match v {
        Real(x) => Real(x + step),
        Integer(n) => Integer(n + step as i32),
        Boolean(b) => Boolean(!b),
        Value::Text => unreachable!(),
    })
}

/// The declared dependencies (names) of every output in the FMI 2 description's `Outputs`
/// and `InitialUnknowns`.
fn declared(
    model: Model,
) -> (
    BTreeMap<String, BTreeSet<String>>,
    BTreeMap<String, BTreeSet<String>>,
) {
    use fmi_schema::fmi2::Fmi2ModelDescription;
    let md: Fmi2ModelDescription =
        fmi_schema::deserialize(&model_description(model, FmiVersion::V2)).unwrap();
    let table = model.table();
    let name = |index: u32| table[index as usize - 1].name.to_string();
    let read = |list: &[fmi_schema::fmi2::Fmi2VariableDependency]| {
        list.iter()
            .map(|u| {
                (
                    name(u.index),
                    u.dependencies.iter().map(|&i| name(i)).collect(),
                )
            })
            .collect()
    };
    (
        read(&md.model_structure.outputs.unknowns),
        read(&md.model_structure.initial_unknowns.unknowns),
    )
}

/// What moved: output → the knowns whose perturbation moved it.
type Moved = BTreeMap<String, BTreeSet<String>>;

/// True when `a` and `b` differ by more than rounding (a real by more than 1e-13 of its
/// size: the local frame's round trip moves a latitude by a few ulp).
fn differs(a: &Known, b: &Known) -> bool {
    match (a, b) {
        (Known::Value(Value::Real(x)), Known::Value(Value::Real(y))) => {
            (x - y).abs() > 1e-13 * x.abs().max(1.0)
        }
        _ => a != b,
    }
}

fn record(
    moved: &mut Moved,
    known: &str,
    before: &BTreeMap<&str, Known>,
    after: &BTreeMap<&str, Known>,
) {
    for (o, v) in before {
        if differs(&after[o], v) {
            moved
                .entry((*o).to_string())
                .or_default()
                .insert(known.to_string());
        }
    }
}

/// A scenario at initialisation: a base of knowns set on every fresh instance.
type Base<'a> = &'a [(&'a str, Known)];
/// An owned [`Base`].
type Scenario = Vec<(&'static str, Known)>;

/// The outputs in initialisation mode of a fresh instance with `base` and then `extra` set.
fn initial_outputs(
    model: Model,
    base: Base,
    extra: Option<(&str, &Known)>,
    start_s: f64,
) -> Option<BTreeMap<&'static str, Known>> {
    let mut f = Fmu2::new(model);
    for (n, v) in base {
        assert_eq!(f.set(n, v), 0, "{n}");
    }
    if let Some((n, v)) = extra {
        assert_eq!(f.set(n, v), 0, "{n} = {v:?}");
    }
    f.enter_init(start_s);
    f.try_outputs()
}

/// Every known of `model` perturbed at initialisation in scenario `base`.
fn initial_moves(model: Model, base: Base, plan: &str, moved: &mut Moved) {
    initial_moves_of(model, base, plan, &[], moved);
}

/// The knowns `only` (every known when empty) of `model` perturbed at initialisation in
/// scenario `base`.
fn initial_moves_of(model: Model, base: Base, plan: &str, only: &[&str], moved: &mut Moved) {
    let before = initial_outputs(model, base, None, 0.0).unwrap();
    let later = initial_outputs(model, base, None, 5.0).unwrap();
    record(moved, "time", &before, &later);
    for var in model.table() {
        if !matches!(var.causality, Causality::Parameter | Causality::Input)
            || !(only.is_empty() || only.contains(&var.name))
        {
            continue;
        }
        let mut f = Fmu2::new(model);
        for (n, v) in base {
            assert_eq!(f.set(n, v), 0, "{n}");
        }
        let v = f.get_start(var, base);
        let p = perturbed(model, var, &v, plan);
        if let Some(after) = initial_outputs(model, base, Some((var.name, &p)), 0.0) {
            record(moved, var.name, &before, &after);
        }
    }
}

impl Fmu2 {
    /// The value of `var` in `base`, else its start.
    fn get_start(&mut self, var: &Var, base: Base) -> Known {
        base.iter()
            .find(|(n, _)| *n == var.name)
            .map(|(_, v)| v.clone())
            .unwrap_or(match var.start {
                Value::Text => Known::Text(String::new()),
                v => Known::Value(v),
            })
    }
}

fn plan_file() -> String {
    let dir = std::env::temp_dir().join(format!("tramline-fmu-deps-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let items = tramline_core::mission::FieldPattern {
        lines: 2,
        length_m: 10.0,
        ..tramline_core::mission::FieldPattern::paper(
            tramline_core::geo::LatLon::new(36.94, 30.84).unwrap(),
        )
    }
    .items()
    .unwrap();
    let path = dir.join("two.plan");
    std::fs::write(&path, tramline_core::plan::to_plan(&items)).unwrap();
    path.to_str().unwrap().to_string()
}

fn r(x: f64) -> Known {
    Known::Value(Value::Real(x))
}
fn i(n: i32) -> Known {
    Known::Value(Value::Integer(n))
}

/// The controller and a plant coupled for `ticks` steps from `base` (the controller's knowns);
/// at every communication point, after the exchange (the controller's inputs are the plant's
/// outputs there), `at` sees the controller. During `blind` the compass is reported invalid.
fn coupled(base: Base, ticks: usize, blind: std::ops::Range<usize>, mut at: impl FnMut(&mut Fmu2)) {
    let mut c = Fmu2::new(Model::Controller);
    let mut p = Fmu2::new(Model::Plant);
    for (n, v) in base {
        assert_eq!(c.set(n, v), 0, "{n}");
    }
    assert_eq!(p.set("initial_heading_deg", &r(0.0)), 0);
    c.enter_init(0.0);
    p.enter_init(0.0);
    c.exit_init();
    p.exit_init();
    let sensors = [
        "gps_lat_deg",
        "gps_lon_deg",
        "gps_fix_quality",
        "gps_reported_sigma_m",
        "compass_heading_deg",
        "compass_valid",
        "compass_warning",
    ];
    for k in 0..ticks {
        for n in sensors {
            let v = p.get(n);
            assert_eq!(c.set(n, &v), 0);
        }
        if blind.contains(&k) {
            assert_eq!(
                c.set("compass_valid", &Known::Value(Value::Boolean(false))),
                0
            );
        }
        at(&mut c);
        for n in ["left_wheel_speed_mps", "right_wheel_speed_mps"] {
            let v = c.get(n);
            assert_eq!(p.set(n, &v), 0);
        }
        let t = k as f64 * 0.1;
        c.step(t, 0.1);
        p.step(t, 0.1);
    }
}

/// Every input of `f` perturbed at its current communication point (no time advancing).
fn step_moves(f: &mut Fmu2, plan: &str, moved: &mut Moved) {
    let s = f.save();
    let before = f.outputs();
    for var in f.model.table() {
        if var.causality != Causality::Input {
            continue;
        }
        let v = f.get(var.name);
        let p = perturbed(f.model, var, &v, plan);
        assert_eq!(f.set(var.name, &p), 0, "{}", var.name);
        let after = f.outputs();
        record(moved, var.name, &before, &after);
        f.restore(s);
        assert_eq!(f.outputs(), before);
    }
    f.free_state(s);
}

/// Declared dependencies of `Outputs` (list "step") and the plant's `InitialUnknowns` ("init")
/// that no scenario here shows, with the reason each is declared: (list, output, known, why).
const NOT_SHOWN: &[(&str, &str, &str, &str)] = &[
    // `arrived` is `state` 3 or 4: the sensors move it at the step that reaches the leg's end
    // (the leg inputs move it here, a new leg clearing it); no perturbation in these runs
    // falls on that step.
    ("step", "arrived", "compass_heading_deg", ARRIVAL),
    ("step", "arrived", "compass_valid", ARRIVAL),
    ("step", "arrived", "compass_warning", ARRIVAL),
    ("step", "arrived", "gps_fix_quality", ARRIVAL),
    ("step", "arrived", "gps_lat_deg", ARRIVAL),
    ("step", "arrived", "gps_lon_deg", ARRIVAL),
    ("step", "arrived", "gps_reported_sigma_m", ARRIVAL),
    ("step", "state", "compass_warning", ARRIVAL),
    ("step", "state", "gps_lat_deg", ARRIVAL),
    ("step", "state", "gps_reported_sigma_m", ARRIVAL),
    ("step", "mission_complete", "compass_heading_deg", ARRIVAL),
    ("step", "mission_complete", "compass_valid", ARRIVAL),
    ("step", "mission_complete", "compass_warning", ARRIVAL),
    ("step", "mission_complete", "gps_fix_quality", ARRIVAL),
    ("step", "mission_complete", "gps_lat_deg", ARRIVAL),
    ("step", "mission_complete", "gps_lon_deg", ARRIVAL),
    ("step", "mission_complete", "gps_reported_sigma_m", ARRIVAL),
    ("step", "mission_item", "compass_heading_deg", ARRIVAL),
    ("step", "mission_item", "compass_warning", ARRIVAL),
    ("step", "mission_item", "gps_reported_sigma_m", ARRIVAL),
    // Fault 4: a fix or heading the filter rejects as diverged resets it; no run diverges.
    ("step", "fault", "compass_heading_deg", DIVERGED),
    ("step", "fault", "compass_warning", DIVERGED),
    ("step", "fault", "gps_lat_deg", DIVERGED),
    ("step", "fault", "gps_lon_deg", DIVERGED),
    ("step", "fault", "gps_reported_sigma_m", DIVERGED),
    // A leg shorter than 3 m is not numbered as a line (leg_line 0); the perturbation (2 m)
    // of a 30 m leg's ends does not cross that.
    ("step", "leg_line", "line_end_lat_deg", SHORT_LEG),
    ("step", "leg_line", "line_end_lon_deg", SHORT_LEG),
    ("step", "leg_line", "line_start_lat_deg", SHORT_LEG),
    ("step", "leg_line", "line_start_lon_deg", SHORT_LEG),
    // The first command turns at a rate the heading error sets; the leg's start is the local
    // frame's origin, so it moves the bearing to the target by ~1e-7 of a degree per metre:
    // the wheel speeds show it, the motor commands' 1/1000 of full scale does not.
    ("init", "left_motor_cmd", "line_start_lat_deg", QUANTUM),
    ("init", "left_motor_cmd", "line_start_lon_deg", QUANTUM),
    ("init", "right_motor_cmd", "line_start_lat_deg", QUANTUM),
    ("init", "right_motor_cmd", "line_start_lon_deg", QUANTUM),
];
const QUANTUM: &str = "below the motor command's quantum";
const ARRIVAL: &str =
    "decided at the step an end or item is reached, which no perturbation here falls on";
const DIVERGED: &str = "only when the filter diverges and resets";
const SHORT_LEG: &str = "only across the 3 m length below which a leg is not a line";

/// Compares what moved with what is declared: nothing may move that is not declared, and
/// (`exact`) what is declared but did not move must be in [`NOT_SHOWN`]. Returns the declared
/// dependencies that did not show.
fn compare(
    list: &str,
    model: Model,
    moved: &Moved,
    declared: &BTreeMap<String, BTreeSet<String>>,
    exact: bool,
) -> Vec<String> {
    let mut unexplained = Vec::new();
    let mut undeclared = Vec::new();
    for (o, d) in declared {
        let m = moved.get(o).cloned().unwrap_or_default();
        for k in m.difference(d) {
            undeclared.push(format!("{o} moved with {k}"));
        }
        for k in d.difference(&m) {
            let known = NOT_SHOWN
                .iter()
                .any(|(l, out, kn, _)| *l == list && out == o && kn == k);
            if !known {
                unexplained.push(format!("(\"{list}\", \"{o}\", \"{k}\", \"\"),"));
            }
        }
    }
    assert!(
        undeclared.is_empty(),
        "{} {list}: moved without being declared:\n{}",
        model.name(),
        undeclared.join("\n")
    );
    assert!(
        !exact || unexplained.is_empty(),
        "{}: declared but not shown, and not in NOT_SHOWN:\n{}",
        model.name(),
        unexplained.join("\n")
    );
    unexplained
}

/// Every known perturbed before initialisation, over scenarios that between them reach every
/// branch of the first step: what moves the initial outputs is what `InitialUnknowns` declares.
/// The start time moves nothing (it is declared nowhere).
#[test]
fn the_initial_unknowns_move_with_the_declared_knowns_only() {
    let plan = plan_file();
    let mut moved = Moved::new();
    // The lever arm off zero, so that the heading moves the antenna; the start off the
    // origin, so that the origin's latitude scales the longitude.
    let base = [
        ("gps_lever_forward_m", r(0.3)),
        ("start_east_m", r(30.0)),
        ("start_north_m", r(20.0)),
    ];
    initial_moves(Model::Plant, &base, &plan, &mut moved);
    assert!(moved.values().all(|k| !k.contains("time")), "{moved:?}");
    compare(
        "init",
        Model::Plant,
        &moved,
        &declared(Model::Plant).1,
        true,
    );

    let mut moved = Moved::new();
    let one = one_waypoint_file();
    // A seeded search over the states the first step can meet (every law, calibration, plan,
    // fix, compass flag, leg and robot position, and the parameters that shape the turn).
    let mut rng = Lcg(17);
    let mut searched = 0;
    while searched < 300 {
        let base = random_scenario(&mut rng, &plan, &one);
        if initial_outputs_checked(Model::Controller, &base).is_none() {
            continue; // a combination the FMU refuses (a paper's-law variable under a line law)
        }
        searched += 1;
        initial_moves(Model::Controller, &base, &plan, &mut moved);
    }
    // The edges the search cannot hit: a fix outside ±90° or ±180° is refused (the frame's
    // origin near it, so that its round trip stays exact), and a seed whose standard deviation
    // is above the filter's 50 m limit is refused as diverged, with the robot off the line and
    // at its end, and on a one-waypoint mission's waypoint, so that every output of the estimate shows it.
    let m = 1.0 / 111_000.0;
    let edges: [(Scenario, &[&str]); 5] = [
        (
            vec![
                ("line_start_lat_deg", r(89.999_97)),
                ("line_end_lat_deg", r(89.9999)),
                ("gps_lat_deg", r(89.999_99)),
            ],
            &["gps_lat_deg"],
        ),
        (
            vec![
                ("line_start_lon_deg", r(179.999_97)),
                ("line_end_lon_deg", r(179.9997)),
                ("gps_lon_deg", r(179.999_99)),
            ],
            &["gps_lon_deg"],
        ),
        (
            vec![
                ("gps_lon_deg", r(30.84 + 1.0 * m)),
                ("line_end_lat_deg", r(36.94 + 10.0 * m)),
            ],
            SIGMAS,
        ),
        (
            vec![
                ("gps_lat_deg", r(36.94 + 10.0 * m)),
                ("line_end_lat_deg", r(36.94 + 10.0 * m)),
            ],
            SIGMAS,
        ),
        (
            vec![
                ("mission_file", Known::Text(one.clone())),
                ("gps_lat_deg", r(36.940_003)),
            ],
            SIGMAS,
        ),
    ];
    for (edge, only) in &edges {
        for sigmas in [
            vec![("gps_reported_sigma_m", r(49.99))],
            vec![("gps_reported_sigma_m", r(60.0))],
            vec![("gps_sigma_m", r(49.99))],
        ] {
            let base: Vec<_> = edge.iter().cloned().chain(sigmas).collect();
            initial_moves_of(Model::Controller, &base, &plan, only, &mut moved);
        }
    }
    // The facing check at its edge under each calibration: the heading error 0.01° inside and
    // outside the tolerance, on either side, on a leg whose bearing (30°) makes every
    // five-coefficient term large.
    for calibration in [1, 2] {
        let leg = [
            (
                "line_end_lat_deg",
                r(36.94 + 10.0 * 30f64.to_radians().cos() * m),
            ),
            (
                "line_end_lon_deg",
                r(30.84 + 10.0 * 30f64.to_radians().sin() * m / 36.94f64.to_radians().cos()),
            ),
            ("calibration", i(calibration)),
        ];
        for error in [0.99, 1.01, -0.99, -1.01] {
            let mut base: Vec<_> = leg.to_vec();
            base.push((
                "compass_heading_deg",
                r(raw_heading_for_error(&base, error)),
            ));
            initial_moves(Model::Controller, &base, &plan, &mut moved);
        }
    }
    assert!(moved.values().all(|k| !k.contains("time")), "{moved:?}");
    compare(
        "init",
        Model::Controller,
        &moved,
        &declared(Model::Controller).1,
        true,
    );
}

/// The variables that set the first fix's standard deviation.
const SIGMAS: &[&str] = &["gps_reported_sigma_m", "gps_sigma_m", "use_receiver_sigma"];

/// A small seeded generator (the scenarios only need to be spread and repeatable).
struct Lcg(u64);

impl Lcg {
    fn next(&mut self) -> f64 {
        self.0 = self
            .0
            .wrapping_mul(6_364_136_223_846_793_005)
            .wrapping_add(1_442_695_040_888_963_407);
        (self.0 >> 11) as f64 / (1u64 << 53) as f64
    }

    fn pick<T: Copy>(&mut self, xs: &[T]) -> T {
        xs[((self.next() * xs.len() as f64) as usize).min(xs.len() - 1)]
    }

    fn chance(&mut self, p: f64) -> bool {
        self.next() < p
    }
}

/// One state the first step may meet: a law, a calibration, a plan or a leg of 0.2–40 m in any
/// direction, the robot on, beside or beyond it, a fix of any quality, a compass flagged or not.
fn random_scenario(rng: &mut Lcg, plan: &str, one: &str) -> Scenario {
    let m = 1.0 / 111_000.0;
    let mut base = vec![
        ("guidance", i(rng.pick(&[0, 0, 0, 1, 2, 3, 4, 5, 6, 7, 8]))),
        ("calibration", i(rng.pick(&[0, 1, 1, 2]))),
    ];
    if rng.chance(0.25) {
        base.push(("mission_file", Known::Text(plan.to_string())));
    } else if rng.chance(0.15) {
        base.push(("mission_file", Known::Text(one.to_string())));
    }
    base.push(("compass_heading_deg", r(rng.next() * 360.0)));
    let d = rng.pick(&[0.2, 0.6, 1.0, 1.5, 3.0, 4.0, 10.0, 40.0]);
    let b = rng.next() * std::f64::consts::TAU;
    base.push(("line_end_lat_deg", r(36.94 + d * b.cos() * m)));
    base.push(("line_end_lon_deg", r(30.84 + d * b.sin() * m / 0.8)));
    if rng.chance(0.7) {
        let spread = rng.pick(&[0.5, 2.0, 2.0 * d + 4.0]);
        base.push(("gps_lat_deg", r(36.94 + (rng.next() - 0.5) * spread * m)));
        base.push(("gps_lon_deg", r(30.84 + (rng.next() - 0.5) * spread * m)));
    }
    if rng.chance(0.4) {
        base.push((
            "line_start_lat_deg",
            r(36.94 + (rng.next() - 0.5) * 4.0 * m),
        ));
        base.push((
            "line_start_lon_deg",
            r(30.84 + (rng.next() - 0.5) * 4.0 * m),
        ));
    }
    let optional: [(&str, &[f64]); 5] = [
        ("arrival_radius_m", &[0.3, 0.5, 1.0, 2.0]),
        ("facing_tolerance_deg", &[1.0, 3.0, 10.0, 20.0]),
        ("turn_rate_dps", &[5.0, 10.0, 30.0, 60.0]),
        ("max_wheel_speed_mps", &[0.1, 0.2, 0.5, 1.0, 2.0]),
        ("track_width_m", &[0.5, 1.0, 1.4, 2.5]),
    ];
    for (name, values) in optional {
        if rng.chance(0.3) {
            base.push((name, r(rng.pick(values))));
        }
    }
    base.push(("gps_fix_quality", i(rng.pick(&[0, 1, 2, 4, 4, 4, 5]))));
    base.push((
        "compass_valid",
        Known::Value(Value::Boolean(rng.chance(0.85))),
    ));
    base.push((
        "compass_warning",
        Known::Value(Value::Boolean(rng.chance(0.3))),
    ));
    base.push(("gps_reported_sigma_m", r(rng.pick(&[0.0, 0.02, 0.5]))));
    if rng.chance(0.3) {
        base.push(("line_number", i(rng.pick(&[0, 2, 7]))));
    }
    base
}

/// A mission of one waypoint 0.33 m north of its home (QGC WPL 110).
fn one_waypoint_file() -> String {
    let dir = std::env::temp_dir().join(format!("tramline-fmu-deps-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let path = dir.join("one.waypoints");
    std::fs::write(
        &path,
        "QGC WPL 110\n\
         0\t1\t0\t16\t0\t0\t0\t0\t36.94\t30.84\t0\t1\n\
         1\t0\t3\t16\t0\t0\t0\t0\t36.940003\t30.84\t0\t1\n",
    )
    .unwrap();
    path.to_str().unwrap().to_string()
}

/// The initial outputs of `base`, or `None` when the FMU refuses the combination.
fn initial_outputs_checked(model: Model, base: Base) -> Option<BTreeMap<&'static str, Known>> {
    let mut f = Fmu2::new(model);
    if base.iter().any(|(n, v)| f.set(n, v) != 0) {
        return None;
    }
    f.enter_init(0.0);
    f.try_outputs()
}

/// The raw compass heading for which the controller's initial heading error in `base` is
/// `error` degrees (bisection on the FMU's own `heading_error_deg`, which rises with the
/// heading near the target's bearing).
fn raw_heading_for_error(base: Base, error: f64) -> f64 {
    let error_at = |h: f64| {
        let with: Vec<_> = base
            .iter()
            .cloned()
            .chain([("compass_heading_deg", r(h))])
            .collect();
        match initial_outputs(Model::Controller, &with, None, 0.0).unwrap()["heading_error_deg"] {
            Known::Value(Value::Real(e)) => e,
            ref k => panic!("{k:?}"),
        }
    };
    // The raw heading that faces the target, then bisect around it.
    let facing = {
        let e0 = error_at(30.0);
        30.0 - e0
    };
    let (mut lo, mut hi) = (facing - 5.0, facing + 5.0);
    for _ in 0..60 {
        let mid = 0.5 * (lo + hi);
        if error_at(mid) < error {
            lo = mid;
        } else {
            hi = mid;
        }
    }
    let h = 0.5 * (lo + hi);
    assert!((error_at(h) - error).abs() < 1e-6, "{h}: {}", error_at(h));
    h
}

/// Every input perturbed at a communication point, the time not advancing: what moves is what
/// `Outputs` declares. The plant's outputs move with no input (they are its state).
#[test]
fn the_outputs_move_with_the_declared_inputs_only() {
    let plan = plan_file();
    let mut p = Fmu2::new(Model::Plant);
    p.enter_init(0.0);
    p.exit_init();
    p.step(0.0, 0.1);
    let mut moved = Moved::new();
    step_moves(&mut p, &plan, &mut moved);
    assert!(moved.is_empty(), "{moved:?}");
    compare(
        "step",
        Model::Plant,
        &moved,
        &declared(Model::Plant).0,
        true,
    );

    // Every input perturbed at every communication point of whole runs: one leg to its end
    // under the paper's law and a line law, a plan's mission, and a run whose compass goes
    // blind for 1.5 s (the compass times out).
    let mut moved = Moved::new();
    for (base, ticks, blind) in [
        (vec![], 420usize, 0..0),
        (vec![("guidance", i(3))], 420, 0..0),
        (vec![("mission_file", Known::Text(plan.clone()))], 800, 0..0),
        (vec![], 60, 30..45),
    ] {
        coupled(&base, ticks, blind, |c| step_moves(c, &plan, &mut moved));
    }
    compare(
        "step",
        Model::Controller,
        &moved,
        &declared(Model::Controller).0,
        true,
    );
}
