//! The parameter protocol, a component of the vehicle without IO: the values (the rows of
//! core's table that have a MAVLink id, [`super::super::params`]), where they are stored, and
//! the configuration they are checked against. PARAM_REQUEST_LIST, PARAM_REQUEST_READ and
//! PARAM_SET go in; PARAM_VALUEs, STATUSTEXTs and a [`Save`] of the file come out, and a set
//! gives the runner configuration the vehicle applies. A PARAM_SET's PARAM_VALUE goes out once
//! the file is durable ("acknowledged means durable").

use tramline_core::autopilot::AutopilotConfig;
use tramline_core::runner::RunnerConfig;

use super::super::dialect::{MavMessage, MavParamType, MavSeverity, PARAM_VALUE_DATA};
use super::super::params::{PARAMS, ParamKind, ParamStore, Params, index_of};
use super::super::{Dest, Out, chars, statustext};
use super::state_files::Save;

/// The parameters and their file.
#[derive(Debug)]
pub struct Parameters {
    values: Params,
    store: Option<ParamStore>,
    base: AutopilotConfig,
}

/// What a PARAM_SET did.
#[derive(Debug)]
pub struct SetOutcome {
    /// The runner configuration the parameters now give (`None` when the set was refused).
    pub config: Option<RunnerConfig>,
    /// STATUSTEXTs about the set (a refusal, or that the law in use does not read it).
    pub notes: Vec<Out>,
    /// The confirmation: the PARAM_VALUE, sent at once or after the save of the file.
    pub confirm: Confirm,
}

/// How a PARAM_SET is confirmed.
#[derive(Debug)]
pub enum Confirm {
    /// Send this now (nothing to store, or the set was refused: the value as it stands).
    Send(Option<Out>),
    /// Save the file; its `then` is the PARAM_VALUE.
    Save(Save),
}

impl Parameters {
    /// `values`, stored to `store` on every change when given, checked against `base`.
    pub fn new(values: Params, store: Option<ParamStore>, base: AutopilotConfig) -> Self {
        Self {
            values,
            store,
            base,
        }
    }

    /// The values.
    pub fn values(&self) -> &Params {
        &self.values
    }

    /// A parameter's value by name (0 for an unknown name).
    pub fn get(&self, name: &str) -> f32 {
        self.values.get(name)
    }

    /// PARAM_VALUE of the parameter at `i`, to `to`.
    pub fn value(&self, i: usize, to: Dest) -> Out {
        let d = &PARAMS[i];
        let ty = match d.kind {
            ParamKind::Int8 => MavParamType::MAV_PARAM_TYPE_INT8,
            ParamKind::Int32 => MavParamType::MAV_PARAM_TYPE_INT32,
            ParamKind::Real32 => MavParamType::MAV_PARAM_TYPE_REAL32,
        };
        Out {
            to,
            msg: MavMessage::PARAM_VALUE(PARAM_VALUE_DATA {
                param_value: self.values.at(i).unwrap_or(0.0),
                param_count: PARAMS.len() as u16,
                param_index: i as u16,
                param_id: chars(d.name),
                param_type: ty,
            }),
        }
    }

    /// PARAM_REQUEST_LIST: every value, to `to`.
    pub fn list(&self, to: Dest) -> impl Iterator<Item = Out> + '_ {
        (0..PARAMS.len()).map(move |i| self.value(i, to))
    }

    /// PARAM_REQUEST_READ: the value at `index` (≥ 0), else the one named `name`; `None` for
    /// neither.
    pub fn read(&self, index: i16, name: &str, to: Dest) -> Option<Out> {
        let i = if index >= 0 {
            Some(index as usize).filter(|&i| i < PARAMS.len())
        } else {
            index_of(name)
        }?;
        Some(self.value(i, to))
    }

    /// PARAM_SET of `name` to `value`: checked as the table says; the new configuration, the
    /// notes and the confirmation (see [`SetOutcome`]).
    pub fn set(&mut self, name: &str, value: f32) -> SetOutcome {
        match self.values.set(name, value, &self.base) {
            Ok((i, config)) => {
                let notes = self
                    .values
                    .unused_note(name)
                    .map(|n| statustext(MavSeverity::MAV_SEVERITY_INFO, &n))
                    .into_iter()
                    .collect();
                let value = self.value(i, Dest::All);
                let confirm = match &self.store {
                    Some(store) => Confirm::Save(Save {
                        path: store.path().to_path_buf(),
                        format: crate::persist::Format::Lines,
                        body: Some(self.values.to_text()),
                        failed: vec![
                            statustext(MavSeverity::MAV_SEVERITY_ERROR, "parameters not saved"),
                            value.clone(),
                        ],
                        then: vec![value],
                        what: "parameters",
                    }),
                    None => Confirm::Send(Some(value)),
                };
                SetOutcome {
                    config: Some(config),
                    notes,
                    confirm,
                }
            }
            Err(e) => SetOutcome {
                config: None,
                notes: vec![statustext(
                    MavSeverity::MAV_SEVERITY_WARNING,
                    &e.to_string(),
                )],
                confirm: Confirm::Send(index_of(name).map(|i| self.value(i, Dest::All))),
            },
        }
    }
}
