//! `modelDescription.xml` for FMI 2.0 and FMI 3.0, and the documentation page, generated from
//! the variable tables ([`crate::vars`]) and, for the controller's parameters, the core's table
//! of tunables ([`tramline_core::tunables`]: codes, ranges and the laws each applies to).

use std::borrow::Cow;
use std::fmt::Write as _;

use crate::model::Model;
use crate::structure::{self, List};
use crate::vars::{Causality, FAULT_CODES, STATE_CODES, UNITS, Var};

/// The FMI version of a description.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum FmiVersion {
    /// FMI 2.0 co-simulation.
    V2,
    /// FMI 3.0 co-simulation.
    V3,
}

/// The communication step of the default experiment, seconds (the paper's 10 Hz).
pub const DEFAULT_STEP_S: f64 = 0.1;
/// The stop time of the default experiment, seconds.
pub const DEFAULT_STOP_S: f64 = 60.0;

/// `s` with the five XML special characters escaped (for attribute values).
pub fn escape(s: &str) -> String {
    let mut out = String::with_capacity(s.len());
    for c in s.chars() {
        match c {
            '&' => out.push_str("&amp;"),
            '<' => out.push_str("&lt;"),
            '>' => out.push_str("&gt;"),
            '"' => out.push_str("&quot;"),
            '\'' => out.push_str("&apos;"),
            c => out.push(c),
        }
    }
    out
}

fn units(x: &mut String) {
    x.push_str("  <UnitDefinitions>\n");
    for (name, [m, s, rad], factor) in UNITS {
        let mut base = String::new();
        for (k, e) in [("m", m), ("s", s), ("rad", rad)] {
            if e != 0 {
                let _ = write!(base, " {k}=\"{e}\"");
            }
        }
        if factor != 1.0 {
            let _ = write!(base, " factor=\"{factor:?}\"");
        }
        let _ = writeln!(
            x,
            "    <Unit name=\"{}\">\n      <BaseUnit{base}/>\n    </Unit>",
            escape(name)
        );
    }
    x.push_str("  </UnitDefinitions>\n");
}

fn log_categories(x: &mut String) {
    x.push_str("  <LogCategories>\n");
    for (name, what) in [
        (
            "logEvents",
            "State changes of the instance (logged when debug logging is on)",
        ),
        ("logStatusWarning", "Calls that returned Warning"),
        (
            "logStatusError",
            "Calls that returned Error, with the reason",
        ),
    ] {
        let _ = writeln!(x, "    <Category name=\"{name}\" description=\"{what}\"/>");
    }
    x.push_str("  </LogCategories>\n");
}

/// The description of `v`: for a controller parameter, the tunable's doc with its codes and,
/// when it applies to some guidance laws only, which ("paper's law only (guidance 0)").
pub fn description(v: &Var) -> Cow<'static, str> {
    match crate::vars::tunable(v) {
        Some(t) => Cow::Owned(t.describe()),
        None => Cow::Borrowed(v.description),
    }
}

fn common_attrs(v: &Var) -> String {
    let mut a = format!(
        "name=\"{}\" valueReference=\"{}\" description=\"{}\" causality=\"{}\" variability=\"{}\"",
        escape(v.name),
        v.vr,
        escape(&description(v)),
        v.causality.as_str(),
        v.variability.as_str()
    );
    match v.causality {
        Causality::Parameter => a.push_str(" initial=\"exact\""),
        Causality::Output => a.push_str(" initial=\"calculated\""),
        Causality::Input | Causality::Independent => {}
    }
    a
}

fn type_attrs(v: &Var) -> String {
    let mut a = String::new();
    if let Some(u) = v.unit {
        let _ = write!(a, " unit=\"{}\"", escape(u));
    }
    if v.has_start() {
        let _ = write!(a, " start=\"{}\"", v.start.xml());
    }
    a
}

/// The model description of `model` for `version`.
pub fn model_description(model: Model, version: FmiVersion) -> String {
    let table = model.table();
    let id = model.identifier();
    let pkg = env!("CARGO_PKG_VERSION");
    let mut x = String::from("<?xml version=\"1.0\" encoding=\"UTF-8\"?>\n");
    let (fmi, guid_attr, state_caps) = match version {
        FmiVersion::V2 => (
            "2.0",
            "guid",
            "canGetAndSetFMUstate=\"true\" canSerializeFMUstate=\"true\" canNotUseMemoryManagementFunctions=\"true\"",
        ),
        FmiVersion::V3 => (
            "3.0",
            "instantiationToken",
            "canGetAndSetFMUState=\"true\" canSerializeFMUState=\"true\" hasEventMode=\"false\"",
        ),
    };
    let _ = writeln!(
        x,
        "<fmiModelDescription fmiVersion=\"{fmi}\" modelName=\"{id}\" {guid_attr}=\"{}\" description=\"{}\" author=\"Tramline developers\" version=\"{pkg}\" license=\"MIT OR Apache-2.0\" generationTool=\"tramline-fmu {pkg}\" variableNamingConvention=\"flat\"{}>",
        model.guid(),
        escape(model.description()),
        if version == FmiVersion::V2 {
            " numberOfEventIndicators=\"0\""
        } else {
            ""
        }
    );
    let _ = writeln!(
        x,
        "  <CoSimulation modelIdentifier=\"{id}\" canHandleVariableCommunicationStepSize=\"true\" {state_caps}/>"
    );
    units(&mut x);
    log_categories(&mut x);
    let _ = writeln!(
        x,
        "  <DefaultExperiment startTime=\"0.0\" stopTime=\"{DEFAULT_STOP_S:?}\" stepSize=\"{DEFAULT_STEP_S:?}\"/>"
    );
    x.push_str("  <ModelVariables>\n");
    for v in table {
        match version {
            FmiVersion::V2 => {
                let _ = writeln!(
                    x,
                    "    <ScalarVariable {}>\n      <{}{}/>\n    </ScalarVariable>",
                    common_attrs(v),
                    v.start.fmi2_type(),
                    type_attrs(v)
                );
            }
            // An FMI 3 String's start is a child element (strings may be arrays).
            FmiVersion::V3 if v.start == crate::vars::Value::Text => {
                let _ = writeln!(
                    x,
                    "    <String {}>\n      <Start value=\"{}\"/>\n    </String>",
                    common_attrs(v),
                    v.start.xml()
                );
            }
            FmiVersion::V3 => {
                let _ = writeln!(
                    x,
                    "    <{} {}{}/>",
                    v.start.fmi3_type(),
                    common_attrs(v),
                    type_attrs(v)
                );
            }
        }
    }
    x.push_str("  </ModelVariables>\n  <ModelStructure>\n");
    // Outputs: every output in value-reference order (FMI 2 §2.2.8, FMI 3 §2.4.8); the
    // initial unknowns are the same variables (outputs with initial="calculated"; no
    // calculated parameters, no states or derivatives in co-simulation). What each depends
    // on comes from `crate::structure` (which cites the standards' definitions of the knowns).
    let outputs: Vec<&Var> = table
        .iter()
        .filter(|v| v.causality == Causality::Output)
        .collect();
    let deps = |v: &Var, list: List| {
        let d = structure::dependencies(model, v, list);
        // FMI 2 names a variable by its index (value reference + 1), FMI 3 by its reference.
        let offset = u32::from(version == FmiVersion::V2);
        let refs: Vec<String> = d.iter().map(|(k, _)| (k.vr + offset).to_string()).collect();
        let kinds: Vec<&str> = d.iter().map(|(_, kind)| kind.as_str()).collect();
        format!(
            " dependencies=\"{}\" dependenciesKind=\"{}\"",
            refs.join(" "),
            kinds.join(" ")
        )
    };
    match version {
        FmiVersion::V2 => {
            x.push_str("    <Outputs>\n");
            for v in &outputs {
                let d = deps(v, List::Fmi2Outputs);
                let _ = writeln!(x, "      <Unknown index=\"{}\"{d}/>", v.vr + 1);
            }
            x.push_str("    </Outputs>\n    <InitialUnknowns>\n");
            for v in &outputs {
                let d = deps(v, List::InitialUnknowns);
                let _ = writeln!(x, "      <Unknown index=\"{}\"{d}/>", v.vr + 1);
            }
            x.push_str("    </InitialUnknowns>\n");
        }
        FmiVersion::V3 => {
            for v in &outputs {
                let d = deps(v, List::Fmi3Outputs);
                let _ = writeln!(x, "    <Output valueReference=\"{}\"{d}/>", v.vr);
            }
            for v in &outputs {
                let d = deps(v, List::InitialUnknowns);
                let _ = writeln!(x, "    <InitialUnknown valueReference=\"{}\"{d}/>", v.vr);
            }
        }
    }
    x.push_str("  </ModelStructure>\n</fmiModelDescription>\n");
    x
}

fn md_table(out: &mut String, table: &[Var], causality: Causality) {
    // The controller's parameters also give their range (the core's table of tunables).
    let ranged = causality == Causality::Parameter
        && table.iter().any(|v| crate::vars::tunable(v).is_some());
    if ranged {
        out.push_str("| name | vr | type | variability | unit | start | range | meaning |\n");
        out.push_str("|---|---|---|---|---|---|---|---|\n");
    } else {
        out.push_str("| name | vr | type | variability | unit | start | meaning |\n");
        out.push_str("|---|---|---|---|---|---|---|\n");
    }
    for v in table.iter().filter(|v| v.causality == causality) {
        let start = if v.has_start() {
            v.start.xml()
        } else {
            String::from("(calculated)")
        };
        let range = if ranged {
            let r = crate::vars::tunable(v).map_or_else(String::new, |t| t.range_text());
            format!(" {r} |")
        } else {
            String::new()
        };
        let _ = writeln!(
            out,
            "| `{}` | {} | {} / {} | {} | {} | {} |{range} {} |",
            v.name,
            v.vr,
            v.start.fmi2_type(),
            v.start.fmi3_type(),
            v.variability.as_str(),
            v.unit.unwrap_or(""),
            start,
            description(v).replace('|', "\\|")
        );
    }
    out.push('\n');
}

/// The documentation page `docs/fmu.md`: how to build and couple the FMUs and every
/// variable (generated; the tests check that the committed page equals this).
pub fn docs_page() -> String {
    let mut o = String::new();
    o.push_str(
        "<!-- Generated by `cargo run -p tramline-fmu -- --docs docs/fmu.md` from fmu/src/vars.rs and core/src/tunables.rs: do not edit. -->\n\
# Tramline FMUs\n\n\
Two FMI co-simulation models, each as an FMI 2.0 and an FMI 3.0 FMU, built by\n\
`cargo run --release -p tramline-fmu` into `target/fmu/`:\n\n\
| file | FMI | model | binary |\n\
|---|---|---|---|\n\
| `tramline_controller.fmu` | 2.0 CS | the autopilot step | `binaries/linux64/tramline_controller.so` |\n\
| `tramline_plant.fmu` | 2.0 CS | the simulated robot and sensors | `binaries/linux64/tramline_plant.so` |\n\
| `tramline_controller_fmi3.fmu` | 3.0 CS | the autopilot step | `binaries/x86_64-linux/tramline_controller.so` |\n\
| `tramline_plant_fmi3.fmu` | 3.0 CS | the simulated robot and sensors | `binaries/x86_64-linux/tramline_plant.so` |\n\n\
`tests/dist.sh` writes the same four into `target/dist/` with a binary for every platform:\n\
also `binaries/win64/` (FMI 2) or `binaries/x86_64-windows/` (FMI 3) `….dll`, and\n\
`binaries/aarch64-linux/….so` (FMI 3's name; FMI 2 has none for ARM). All give the same\n\
results bit for bit: the core calls no platform maths library.\n\n\
The controller is the core's autopilot step (compass calibration, Kalman filter, the paper's\n\
angular correction) for one leg, which the master gives as the `line_*` inputs and may change\n\
between steps; the plant is the core's simulator (skid-steer drive, terrain, command latency,\n\
RTK GPS, HMR3000 compass), seeded. Each output of one feeds the input of the same name of\n\
the other. The default experiment steps 0.1 s (the paper's 10 Hz).\n\n\
## Coupling\n\n\
At each communication point `t`: read the plant's outputs, set them on the controller, read\n\
the controller's wheel speeds (its outputs are the autopilot step of its inputs at `t`:\n\
direct feedthrough), set them on the plant, then `doStep(t, h)` both. This is the reference\n\
loop of `tramline sim`, and with the same scenario, seed and step it gives the same\n\
trajectory (`tests/python/test_fmu_closed_loop.py`, `fmu/tests/closed_loop.rs`).\n\
`fmu/examples/field.py` drives the paper's 18-line field this way, leg by leg (line 1, the\n\
hop to line 2, line 2, ...), and writes the `report.json` of `tramline sim`, with the same\n\
numbers for the same seed (`tests/python/test_fmu_field_example.py`):\n\n\
```sh\n\
cargo run --release -p tramline-fmu                       # target/fmu/*.fmu\n\
target/pyenv/bin/python fmu/examples/field.py --out out/fmu-field   # --fmi 3, --lines, --seed, ...\n\
```\n\n\
`fmu/examples/tramline_master.py` is the small fmpy master both use (FMU2Slave or FMU3Slave,\n\
variables by name, the exchange above). `fmu/examples/container.py` wires the FMI 3.0 pair\n\
into one container FMU with `fmpy.container_fmu`, which a plain `fmpy simulate` runs closed\n\
loop on the same trajectory (`tests/python/test_fmu_container.py`); the leg, the plant's\n\
start and the seed are its parameters. (fmpy 0.3.32 cannot wire the FMI 2.0 pair: its\n\
container writer labels FMI 2 connections `Real`, which its container binary refuses.)\n\n\
`fmu/examples/sweep.py` is a parameter study on Dask: each point of a grid (`--deadband 1,2,3\n\
--speed 0.8,1.08,1.5 --seeds 1-4`) drives the whole field or `--mission` with `field.py`'s\n\
`run_mission` in a worker of its own FMU pair (a LocalCluster on 127.0.0.1, `--scheduler ADDRESS`,\n\
or `--serial`), and writes `sweep.csv` (`sweep.parquet` with pyarrow) and `sweep.png`; the rows\n\
are the same, bit for bit, in a cluster and serially (`tests/python/test_sweep.py`).\n\n\
## Model structure\n\n\
Every `Output` and `InitialUnknown` declares its `dependencies` and `dependenciesKind`, from\n\
one table (`fmu/src/structure.rs`: per output, the inputs it depends on at a communication\n\
point, the parameters its initial value reads, the parameters its later values read), as\n\
FMI 2.0.4 section 2.2.8 and FMI 3.0 section 2.4.8 define the knowns of each list:\n\n\
- The plant's outputs depend on no input, at a communication point or at initialisation (the\n\
  command reaches the motors after the latency), so the pair has no algebraic loop at\n\
  initialisation or in steps. Its initial outputs list the parameters they are computed from\n\
  (`true_east_m` is `start_east_m`: `dependenciesKind=\"constant\"`; the fix quality, HDOP and\n\
  compass flags depend on none: RTK fixed and no interference at the start).\n\
- The controller's outputs depend on its inputs directly (the autopilot step of the inputs at\n\
  that time): the wheel commands and state on every input, the estimate on the GPS and compass\n\
  inputs only, the legs' outputs on the `line_*` inputs only.\n\
- The controller's initial outputs are its first step's, which reads fewer knowns than later\n\
  steps: the filter is seeded with the first fix and calibrated heading (the noise figures and\n\
  the compass warning shape only its covariance; a fix whose standard deviation is above the\n\
  filter's 50 m limit, or outside ±90°/±180°, leaves it without an estimate), and the robot\n\
  first turns in place, arrives or faces the target (the paper's band, ratio and cruise speed\n\
  are read once it drives). The estimate's position depends on the fix only, its heading also\n\
  on the compass and calibration, the command on those, the leg, the law, the arrival radius,\n\
  the facing tolerance, the turn rate and the wheel geometry.\n\
- FMI 2 `Outputs` list inputs only (the time is not listed: co-simulation without directional\n\
  derivatives); FMI 3 `Output` also lists the parameters and, for the controller, the time, which\n\
  FMI 3 counts as knowns at communication points. No initial output depends on the start time.\n\n\
How it is checked: `fmu/tests/dependencies.rs` perturbs every input and parameter through the\n\
FMI 2 C functions, before initialisation and at communication points of whole runs, and\n\
requires that nothing moves that is not declared and that every declared dependency shows,\n\
for both lists of both models, or is listed with its reason (e.g. it shows only at the step\n\
that reaches a leg's end). The controller's first step is searched over 300 seeded states\n\
(every law, calibration, plan, fix and compass flag, legs and robot positions of all kinds)\n\
plus the edges no search hits (the fix's validity and standard-deviation limits, the facing\n\
tolerance's edge). `fmu/tests/model_description.rs`\n\
reads the four descriptions with quick-xml and applies the standards' rules (causality,\n\
variability and initial combinations, start values, unique value references, declared units,\n\
the exact `Outputs` and `InitialUnknowns` sets in order, dependencies naming knowns only).\n\
fmpy validates and runs the FMUs (`tests/python/test_fmu_*.py`). OMSimulator and the FMU\n\
Compliance Checker have not been run on them: OMSimulator's PyPI package (3.0.0.post198)\n\
fetches its binary from build.openmodelica.org when it installs, which this project's\n\
machines cannot reach, and no copy of the Compliance Checker's source was at hand to build;\n\
the rules test above stands in for them.\n\n\
## State and step size\n\n\
Both FMUs can get, set, serialise and deserialise their state, and take any\n\
communication step size (the plant integrates in equal sub-steps of at most `plant_dt_s`).\n\
The controller's serialised state is its autopilot (JSON, exact); the plant's is its\n\
parameters and the log of its steps, replayed on deserialisation (the same seed and\n\
commands give the bit-identical plant). FMI 3: co-simulation without event mode; model\n\
exchange, scheduled execution, clocks and derivatives log and return Error.\n\n\
## Errors\n\n\
Every call checks its arguments and the standard's state machine. A wrong call returns\n\
Error, logs the reason through the host's logger (category `logStatusError`), and leaves\n\
the instance in the error state, from which reset, set-state and free are allowed. A wrong\n\
GUID / instantiation token makes instantiate return NULL with a message. Reals set to NaN\n\
or infinity, unknown codes, a fixed parameter set after initialisation, a step from a time\n\
that is not the FMU's: all Error, never a crash of the host. A controller parameter set\n\
outside its range (the range column below) is refused when it is set.\n\n\
## The controller's parameters\n\n\
They are the tunables of the core's one table (`core/src/tunables.rs`), which also gives\n\
`tramline run`'s MAVLink parameters (`docs/run.md`, \"Parameters\") and `tramline sim`'s\n\
flags: the same default, unit, range and codes on every face.\n\n\
- `calibration` is numbered as `TL_CAL_MODE`: 0 none, 1 the paper's single offset (the\n\
  start), 2 the five-coefficient model. Earlier builds numbered it 0 the paper's offset,\n\
  1 five-coefficient, 2 none: a master that sets `calibration` by number must change its\n\
  numbers (`fmu/examples/field.py` maps `--calibration` names to the new ones).\n\
- The `compass_deviation_*_deg` start at the five-coefficient fit to the paper's Table 1, as\n\
  `TL_DEV_A`..`TL_DEV_E` do, so `calibration = 2` alone applies that fit.\n\
- The variables marked \"paper's law only (guidance 0)\" (`deadband_deg`, `correction_ratio`,\n\
  `arrival_radius_m`, `turn_rate_dps`, `facing_tolerance_deg`, `reorient_threshold_deg`)\n\
  are not used by the line laws (guidance 1-3), which end a leg at its finish line or within\n\
  1 cm and turn by their own pivot. Set away from its start while `guidance` is 1-3, such a\n\
  variable makes the end of initialisation return Error with a message naming it, rather\n\
  than be ignored. `cruise_speed_mps` applies to every law.\n\n",
    );
    o.push_str("## `state` codes (controller)\n\n| code | state | meaning |\n|---|---|---|\n");
    for (c, n, m) in STATE_CODES {
        let _ = writeln!(o, "| {c} | {n} | {m} |");
    }
    o.push_str("\n## `fault` codes (controller)\n\n| code | meaning |\n|---|---|\n");
    for (c, m) in FAULT_CODES {
        let _ = writeln!(o, "| {c} | {m} |");
    }
    o.push('\n');
    for model in Model::ALL {
        let _ = writeln!(o, "## {} (`{}`)\n", model.name(), model.identifier());
        let _ = writeln!(o, "{}.\n", model.description());
        for (title, c) in [
            ("Parameters", Causality::Parameter),
            ("Inputs", Causality::Input),
            ("Outputs", Causality::Output),
        ] {
            let _ = writeln!(o, "### {title}\n");
            md_table(&mut o, model.table(), c);
        }
    }
    let units: Vec<String> = UNITS.iter().map(|u| format!("`{}`", u.0)).collect();
    let _ = writeln!(
        o,
        "Value reference 0 of both models is `time` (independent). Units: {} (`deg`: degrees).",
        units.join(", ")
    );
    o
}
