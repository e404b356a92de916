//! One FMU instance, independent of the FMI version: its model, values, phase (the standard's
//! state machine), time and simulation state. The C ABI modules translate calls into these
//! methods and their `Err(message)` into a status and a logger message.
//!
//! Nothing here is global: two instances in one process share only the constant tables.

use serde::{Deserialize, Serialize};
use tramline_core::sim::Plant;

use crate::controller::{self, ControllerState};
use crate::model::Model;
use crate::plant::{self, PlantState};
use crate::values::Values;
use crate::vars::{Causality, Value, Var, Variability};

/// The longest communication step, seconds: the plant integrates in substeps of at most
/// `plant_dt_s`, so a step of 1e13 s would hang the host (found by the `fmu` fuzz target).
pub const MAX_STEP_S: f64 = 3_600.0;
/// Where the instance is in the standard's state machine (co-simulation).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub enum Phase {
    /// After instantiate (or reset): parameters and inputs may be set.
    Instantiated,
    /// Between enter and exit initialisation mode.
    InitializationMode,
    /// Initialised; between steps.
    StepComplete,
    /// After terminate.
    Terminated,
    /// A call returned Error: only getters, reset, set-state and free are allowed.
    Error,
}

impl Phase {
    /// The name the messages use.
    pub fn name(self) -> &'static str {
        match self {
            Self::Instantiated => "instantiated",
            Self::InitializationMode => "initialization mode",
            Self::StepComplete => "step complete",
            Self::Terminated => "terminated",
            Self::Error => "error (a call failed)",
        }
    }
}

/// The simulation state of either model.
// Both variants live once per instance; boxing the larger would cost an allocation per step.
#[allow(clippy::large_enum_variant)]
#[derive(Debug, Clone, PartialEq)]
pub enum Sim {
    /// The controller: the state before the current step and, once evaluated, after it.
    Controller {
        /// Before the step at the current time.
        committed: ControllerState,
        /// The step at the current time with the current inputs, once evaluated.
        evaluated: Option<ControllerState>,
    },
    /// The plant.
    Plant(PlantState),
}

/// The communication time as `anchor + n · h`, so equal steps from 0 give exactly the
/// `tick · dt` of the reference loop.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Clock {
    anchor_s: f64,
    step_s: f64,
    steps: u64,
}

impl Clock {
    fn at(t: f64) -> Self {
        Self {
            anchor_s: t,
            step_s: 0.0,
            steps: 0,
        }
    }

    /// The current time, seconds.
    pub fn now(&self) -> f64 {
        self.anchor_s + self.steps as f64 * self.step_s
    }

    fn after(&self, h: f64) -> Self {
        let mut next = if h == self.step_s {
            *self
        } else {
            Self {
                anchor_s: self.now(),
                step_s: h,
                steps: 0,
            }
        };
        next.steps += 1;
        next
    }
}

/// One instance.
#[derive(Debug, Clone, PartialEq)]
pub struct Instance {
    /// Which model it runs.
    pub model: Model,
    /// The standard's state.
    pub phase: Phase,
    /// The variables' values.
    pub values: Values,
    /// The communication time.
    pub clock: Clock,
    /// The stop time given at setup, if any.
    pub stop_time_s: Option<f64>,
    /// The simulation, once built (at the end of initialisation, or on the first read of an
    /// output in initialisation mode).
    pub sim: Option<Sim>,
}

/// What a serialised FMU state holds.
#[derive(Serialize, Deserialize)]
struct Serialised {
    model: String,
    phase: Phase,
    values: Values,
    clock: Clock,
    stop_time_s: Option<f64>,
    controller: Option<ControllerState>,
    plant: Option<Plant>,
}

type Res<T> = Result<T, String>;

impl Instance {
    /// A new instance of `model` with every variable at its start value.
    pub fn new(model: Model) -> Self {
        Self {
            model,
            phase: Phase::Instantiated,
            values: Values::new(model.table()),
            clock: Clock::at(0.0),
            stop_time_s: None,
            sim: None,
        }
    }

    fn table(&self) -> &'static [Var] {
        self.model.table()
    }

    fn var(&self, vr: u32) -> Res<&'static Var> {
        self.table().get(vr as usize).ok_or_else(|| {
            format!(
                "value reference {vr} does not exist in {} (0..{})",
                self.model.name(),
                self.table().len()
            )
        })
    }

    fn require(&self, what: &str, allowed: &[Phase]) -> Res<()> {
        if allowed.contains(&self.phase) {
            Ok(())
        } else {
            Err(format!(
                "{what} is not allowed in state {}",
                self.phase.name()
            ))
        }
    }

    /// Sets variable `vr`. The type must match; outputs and the time cannot be set; a fixed
    /// parameter only before the end of initialisation; a real must be finite; integer
    /// codes must be known.
    pub fn set(&mut self, vr: u32, value: Value) -> Res<()> {
        self.require(
            "setting a variable",
            &[
                Phase::Instantiated,
                Phase::InitializationMode,
                Phase::StepComplete,
            ],
        )?;
        let var = self.var(vr)?;
        if std::mem::discriminant(&var.start) != std::mem::discriminant(&value) {
            return Err(format!(
                "{} is {} (FMI 2) / {} (FMI 3), not {}",
                var.name,
                var.start.fmi2_type(),
                var.start.fmi3_type(),
                value.fmi2_type()
            ));
        }
        match var.causality {
            Causality::Output | Causality::Independent => {
                return Err(format!(
                    "{} is {}: it cannot be set",
                    var.name,
                    var.causality.as_str()
                ));
            }
            Causality::Parameter
                if var.variability == Variability::Fixed && self.phase == Phase::StepComplete =>
            {
                return Err(format!(
                    "{} is a fixed parameter: it cannot be set after initialisation",
                    var.name
                ));
            }
            _ => {}
        }
        check(var, value)?;
        self.values.0[vr as usize] = value;
        match (&mut self.sim, self.phase) {
            // Before the end of initialisation everything is rebuilt from the values.
            (sim, Phase::Instantiated | Phase::InitializationMode) => *sim = None,
            (Some(Sim::Controller { evaluated, .. }), _) => *evaluated = None,
            _ => {}
        }
        Ok(())
    }

    /// Sets the String variable `vr` (as [`Instance::set`] checks a value: the phase, the
    /// causality, a fixed parameter only before the end of initialisation).
    pub fn set_text(&mut self, vr: u32, text: &str) -> Res<()> {
        self.require(
            "setting a variable",
            &[
                Phase::Instantiated,
                Phase::InitializationMode,
                Phase::StepComplete,
            ],
        )?;
        let var = self.var(vr)?;
        if var.start != Value::Text {
            return Err(format!(
                "{} is {} (FMI 2) / {} (FMI 3), not String",
                var.name,
                var.start.fmi2_type(),
                var.start.fmi3_type()
            ));
        }
        if var.causality == Causality::Parameter
            && var.variability == Variability::Fixed
            && self.phase == Phase::StepComplete
        {
            return Err(format!(
                "{} is a fixed parameter: it cannot be set after initialisation",
                var.name
            ));
        }
        if let Some(t) = self.values.1.get_mut(vr as usize) {
            text.clone_into(t);
        }
        if matches!(self.phase, Phase::Instantiated | Phase::InitializationMode) {
            self.sim = None;
        }
        Ok(())
    }

    /// The text of the String variable `vr`.
    pub fn get_text(&self, vr: u32) -> Res<&str> {
        self.require(
            "getting a variable",
            &[
                Phase::InitializationMode,
                Phase::StepComplete,
                Phase::Terminated,
                Phase::Error,
            ],
        )?;
        let var = self.var(vr)?;
        if var.start != Value::Text {
            return Err(format!(
                "{} is {} (FMI 2) / {} (FMI 3), not String",
                var.name,
                var.start.fmi2_type(),
                var.start.fmi3_type()
            ));
        }
        Ok(self.values.text(vr as usize))
    }

    /// Variable `vr`'s value (outputs computed for the current time and inputs).
    pub fn get(&mut self, vr: u32) -> Res<Value> {
        self.require(
            "getting a variable",
            &[
                Phase::InitializationMode,
                Phase::StepComplete,
                Phase::Terminated,
                Phase::Error,
            ],
        )?;
        let var = self.var(vr)?;
        if var.causality == Causality::Independent {
            return Ok(Value::Real(self.clock.now()));
        }
        if var.causality == Causality::Output && self.phase != Phase::Error {
            self.evaluate()?;
        }
        Ok(self.values.0[vr as usize])
    }

    fn build(&mut self) -> Res<()> {
        if self.sim.is_none() {
            self.sim = Some(match self.model {
                Model::Controller => Sim::Controller {
                    committed: controller::build(&self.values)?,
                    evaluated: None,
                },
                Model::Plant => Sim::Plant(plant::build(&mut self.values)?),
            });
        }
        Ok(())
    }

    /// Builds the simulation if needed and brings the outputs up to date.
    fn evaluate(&mut self) -> Res<()> {
        self.build()?;
        let t = self.clock.now();
        if let Some(Sim::Controller {
            committed,
            evaluated,
        }) = &mut self.sim
            && evaluated.is_none()
        {
            *evaluated = Some(controller::evaluate(committed, &mut self.values, t)?);
        }
        Ok(())
    }

    /// Start and stop time (FMI 2 setupExperiment; FMI 3 passes them to enter
    /// initialisation mode).
    pub fn setup(&mut self, start_s: f64, stop_s: Option<f64>) -> Res<()> {
        self.require(
            "setting up the experiment",
            &[Phase::Instantiated, Phase::InitializationMode],
        )?;
        if !start_s.is_finite() {
            return Err(format!("the start time must be finite, got {start_s}"));
        }
        if let Some(stop) = stop_s
            && (stop.is_nan() || stop < start_s)
        {
            return Err(format!(
                "the stop time {stop} must not be before the start time {start_s}"
            ));
        }
        self.clock = Clock::at(start_s);
        self.stop_time_s = stop_s;
        Ok(())
    }

    /// Enters initialisation mode.
    pub fn enter_initialization(&mut self) -> Res<()> {
        self.require("entering initialization mode", &[Phase::Instantiated])?;
        self.phase = Phase::InitializationMode;
        Ok(())
    }

    /// Leaves initialisation mode: the simulation is built from the parameters and inputs.
    pub fn exit_initialization(&mut self) -> Res<()> {
        self.require("exiting initialization mode", &[Phase::InitializationMode])?;
        self.build()?;
        self.phase = Phase::StepComplete;
        Ok(())
    }

    /// One communication step from `t` (which must be the instance's time) to `t + h`.
    pub fn do_step(&mut self, t: f64, h: f64) -> Res<()> {
        self.require("doStep", &[Phase::StepComplete])?;
        let now = self.clock.now();
        if !(h > 0.0 && h <= MAX_STEP_S) {
            return Err(format!(
                "the step size must be positive and at most {MAX_STEP_S} s, got {h}"
            ));
        }
        if !t.is_finite() || (t - now).abs() > 1e-9 * now.abs().max(1.0) {
            return Err(format!(
                "currentCommunicationPoint {t} is not the FMU's time {now}"
            ));
        }
        let next = self.clock.after(h);
        self.evaluate()?;
        match &mut self.sim {
            Some(Sim::Controller {
                committed,
                evaluated,
            }) => {
                if let Some(e) = evaluated.take() {
                    *committed = e;
                }
            }
            Some(Sim::Plant(p)) => plant::step(p, &mut self.values, next.now())?,
            None => return Err("internal: no simulation after initialisation".into()),
        }
        self.clock = next;
        Ok(())
    }

    /// Terminates.
    pub fn terminate(&mut self) -> Res<()> {
        self.require("terminate", &[Phase::StepComplete])?;
        self.phase = Phase::Terminated;
        Ok(())
    }

    /// Back to the state after instantiation, every variable at its start.
    pub fn reset(&mut self) {
        *self = Self::new(self.model);
    }

    /// The state serialised (JSON; reals round-trip exactly).
    pub fn serialise(&self) -> Res<Vec<u8>> {
        let (controller, plant) = match &self.sim {
            Some(Sim::Controller { committed, .. }) => (Some(committed.clone()), None),
            Some(Sim::Plant(p)) => (None, Some(p.plant.clone())),
            None => (None, None),
        };
        let s = Serialised {
            model: self.model.name().into(),
            phase: self.phase,
            values: self.values.clone(),
            clock: self.clock,
            stop_time_s: self.stop_time_s,
            controller,
            plant,
        };
        serde_json::to_vec(&s).map_err(|e| format!("serialising the state: {e}"))
    }

    /// The state from [`Instance::serialise`] bytes of the same model.
    pub fn deserialise(&self, bytes: &[u8]) -> Res<Self> {
        let s: Serialised = serde_json::from_slice(bytes)
            .map_err(|e| format!("not a serialised state of this FMU: {e}"))?;
        if s.model != self.model.name() {
            return Err(format!(
                "the state is of model {}, this instance is {}",
                s.model,
                self.model.name()
            ));
        }
        if s.values.0.len() != self.table().len() {
            return Err("the state has the wrong number of variables".into());
        }
        let mut s = s;
        // A state saved before the String variables had texts: empty ones.
        s.values.1.resize(self.table().len(), String::new());
        let sim = match (self.model, s.controller, s.plant) {
            (Model::Controller, Some(c), None) => Some(Sim::Controller {
                committed: c,
                evaluated: None,
            }),
            (Model::Plant, None, Some(p)) => Some(Sim::Plant(plant::restore(p, s.clock.now())?)),
            (_, None, None) => None,
            _ => {
                return Err(format!(
                    "the state's simulation is not one of model {}",
                    self.model.name()
                ));
            }
        };
        Ok(Self {
            model: self.model,
            phase: s.phase,
            values: s.values,
            clock: s.clock,
            stop_time_s: s.stop_time_s,
            sim,
        })
    }

    /// Marks the instance as failed (after a call returned Error).
    pub fn fail(&mut self) {
        self.phase = Phase::Error;
    }
}

/// Range checks done when a value is set: a controller parameter against its range in the
/// core's table of tunables ([`tramline_core::tunables`]), the other integer codes against
/// their own.
fn check(var: &Var, value: Value) -> Res<()> {
    let range = crate::vars::tunable(var).map(|t| (t.min, t.max, t.unit));
    match value {
        Value::Real(x) if !x.is_finite() => Err(format!(
            "{} must be a finite number, got {x}; the value was not changed",
            var.name
        )),
        Value::Real(x) => match range {
            Some((lo, hi, unit)) if !(lo..=hi).contains(&x) => Err(format!(
                "{} must be within {lo}..{hi}{}, got {x}; the value was not changed",
                var.name,
                tramline_core::tunables::unit_symbol(unit)
                    .map(|u| format!(" {u}"))
                    .unwrap_or_default()
            )),
            _ => Ok(()),
        },
        Value::Integer(n) => {
            let range = match (range, var.name) {
                (Some((lo, hi, _)), _) => Some((lo as i32, hi as i32)),
                (None, "gps_fix_quality") => Some((0, 8)),
                (None, "terrain") => Some((0, 1)),
                (None, "seed") => Some((0, i32::MAX)),
                _ => None,
            };
            match range {
                Some((lo, hi)) if !(lo..=hi).contains(&n) => Err(format!(
                    "{} must be within {lo}..{hi}, got {n}; the value was not changed",
                    var.name
                )),
                _ => Ok(()),
            }
        }
        _ => Ok(()),
    }
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used)]
    use super::*;

    /// The `fmu` fuzz target's hang: a plant step of ~1.7e13 s integrated for minutes.
    #[test]
    fn a_huge_step_is_refused_at_once() {
        let mut p = Instance::new(Model::Plant);
        p.setup(0.0, None).unwrap();
        p.enter_initialization().unwrap();
        p.exit_initialization().unwrap();
        let e = p.do_step(0.0, 1.7e13).unwrap_err();
        assert!(e.contains("at most 3600 s, got 17000000000000"), "{e}");
        // The instance still steps normally afterwards.
        p.do_step(0.0, 0.1).unwrap();
        assert!((p.clock.now() - 0.1).abs() < 1e-12);
    }

    /// A plant instance driven at 1.0 / 1.05 m/s for `steps` steps of 0.1 s.
    fn plant_after(steps: u64) -> Instance {
        let mut p = Instance::new(Model::Plant);
        p.setup(0.0, None).unwrap();
        p.enter_initialization().unwrap();
        p.set(
            crate::vr!(PLANT, "left_wheel_speed_mps") as u32,
            Value::Real(1.0),
        )
        .unwrap();
        p.set(
            crate::vr!(PLANT, "right_wheel_speed_mps") as u32,
            Value::Real(1.05),
        )
        .unwrap();
        p.exit_initialization().unwrap();
        for _ in 0..steps {
            step(&mut p);
        }
        p
    }

    /// One 0.1 s step from the instance's time.
    fn step(p: &mut Instance) {
        let t = p.clock.now();
        p.do_step(t, 0.1).unwrap();
    }

    /// The serialised plant is its state, not its history: the same size after 100 s and
    /// after 10 000 s, and it resumes exactly.
    #[test]
    fn the_serialised_plant_does_not_grow_and_resumes_exactly() {
        let short = plant_after(1_000).serialise().unwrap();
        let mut long = plant_after(100_000);
        let bytes = long.serialise().unwrap();
        eprintln!(
            "serialised plant state: {} bytes at 100 s, {} bytes at 10 000 s",
            short.len(),
            bytes.len()
        );
        assert!(
            short.len().abs_diff(bytes.len()) < 64,
            "{} vs {} bytes",
            short.len(),
            bytes.len()
        );
        let mut restored = Instance::new(Model::Plant).deserialise(&bytes).unwrap();
        assert_eq!(restored, long);
        for _ in 0..100 {
            step(&mut long);
            step(&mut restored);
            assert_eq!(restored.values, long.values);
        }
        assert_eq!(restored, long);
    }

    /// A state whose plant has a bad configuration, is at another time than the state or
    /// belongs to the other model is refused with a message.
    #[test]
    fn a_doctored_plant_state_is_refused() {
        let p = plant_after(10);
        let good: serde_json::Value = serde_json::from_slice(&p.serialise().unwrap()).unwrap();
        let refused = |edit: &dyn Fn(&mut serde_json::Value)| {
            let mut s = good.clone();
            edit(&mut s);
            let bytes = serde_json::to_vec(&s).unwrap();
            Instance::new(Model::Plant).deserialise(&bytes).unwrap_err()
        };
        let e = refused(&|s| s["plant"]["config"]["latency_s"] = 5.0.into());
        assert!(e.contains("configuration is not valid: latency_s"), "{e}");
        let e = refused(&|s| s["plant"]["config"]["compass"]["alarm_mean_s"] = 0.0.into());
        assert!(e.contains("compass.alarm_mean_s"), "{e}");
        let e = refused(&|s| s["plant"]["time_s"] = 1e12.into());
        assert!(e.contains("is at 1000000000000 s"), "{e}");
        let command = serde_json::json!([0.0, {"left_mps": 1.0, "right_mps": 1.0}]);
        let e = refused(&|s| s["plant"]["queue"]["pending"] = vec![command.clone(); 65].into());
        assert!(e.contains("at most 64 pending commands, got 65"), "{e}");
        let e = refused(&|s| s["controller"] = s["plant"].clone());
        assert!(e.starts_with("not a serialised state"), "{e}");
        // The plant's state in a controller instance.
        let mut s = good.clone();
        s["model"] = Model::Controller.name().into();
        s["values"] = serde_json::to_value(Values::new(Model::Controller.table())).unwrap();
        let e = Instance::new(Model::Controller)
            .deserialise(&serde_json::to_vec(&s).unwrap())
            .unwrap_err();
        assert!(e.contains("not one of model"), "{e}");
        // Unchanged, it is accepted.
        let bytes = serde_json::to_vec(&good).unwrap();
        assert_eq!(Instance::new(Model::Plant).deserialise(&bytes).unwrap(), p);
    }
}
