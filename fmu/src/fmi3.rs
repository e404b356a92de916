//! The FMI 3.0 co-simulation C ABI: every `fmi3*` function fmpy's `FMU3Slave` resolves (75),
//! written by hand.
//!
//! Co-simulation without event mode is supported: instantiate, initialisation (which takes
//! the start and stop time), Float64 / Int32 / Boolean get and set, `fmi3DoStep`, get / set /
//! serialise FMU state. Model exchange, scheduled execution, clocks, configuration mode,
//! derivatives and the types the models do not use log and return `fmi3Error`.

#![allow(non_snake_case)]

use std::ffi::{CString, c_char, c_int, c_void};
use std::panic::{AssertUnwindSafe, catch_unwind};

use crate::ffi::{
    CallError, ERROR, Fmi3Logger, Logger, OK, Wrapper, c_str, call, free_state, load_state,
    restore, slice, slice_mut, store_state,
};
use crate::instance::Instance;
use crate::model::Model;
use crate::vars::Value;

/// `fmi3Instance`.
pub type Fmi3Instance = *mut c_void;
/// `fmi3FMUState`.
pub type FmuState = *mut c_void;
/// `fmi3ValueReference`.
pub type ValueRef = u32;
/// `fmi3Status`.
pub type Status = c_int;
/// `fmi3IntermediateUpdateCallback` (never called: no intermediate updates).
pub type IntermediateUpdate =
    Option<unsafe extern "C" fn(*mut c_void, f64, bool, bool, bool, bool, *mut bool, *mut f64)>;

/// `fmi3GetVersion`: "3.0".
#[unsafe(no_mangle)]
pub extern "C" fn fmi3GetVersion() -> *const c_char {
    c"3.0".as_ptr()
}

/// `fmi3InstantiateCoSimulation`: an instance of the model whose token is
/// `instantiation_token`, or NULL with a message for a wrong token or a missing name.
///
/// # Safety
///
/// Pointers are NULL or as the FMI 3.0 standard describes them.
#[unsafe(no_mangle)]
pub unsafe extern "C" fn fmi3InstantiateCoSimulation(
    instance_name: *const c_char,
    instantiation_token: *const c_char,
    _resource_path: *const c_char,
    _visible: bool,
    logging_on: bool,
    event_mode_used: bool,
    _early_return_allowed: bool,
    _required_intermediate_variables: *const ValueRef,
    _n_required_intermediate_variables: usize,
    instance_environment: *mut c_void,
    log_message: Option<Fmi3Logger>,
    _intermediate_update: IntermediateUpdate,
) -> Fmi3Instance {
    let r = catch_unwind(AssertUnwindSafe(|| {
        let logger = Logger::Fmi3(log_message, instance_environment);
        let fail = |m: String| {
            logger.log(c"", ERROR, "logStatusError", &m);
            std::ptr::null_mut()
        };
        // SAFETY: NULL or NUL-terminated per the standard.
        let name = match unsafe { c_str(instance_name, "instanceName") } {
            Ok(n) => n,
            Err(e) => return fail(format!("fmi3InstantiateCoSimulation: {e}")),
        };
        // SAFETY: as above.
        let token = match unsafe { c_str(instantiation_token, "instantiationToken") } {
            Ok(t) => t,
            Err(e) => return fail(format!("fmi3InstantiateCoSimulation: {e}")),
        };
        let Some(model) = Model::from_guid(token) else {
            return fail(format!(
                "fmi3InstantiateCoSimulation: instantiationToken {token} is not this FMU's (controller {}, plant {}): the modelDescription.xml is from another build",
                Model::Controller.guid(),
                Model::Plant.guid()
            ));
        };
        if event_mode_used {
            return fail(
                "fmi3InstantiateCoSimulation: event mode is not supported (hasEventMode=false)"
                    .into(),
            );
        }
        let w = Wrapper {
            inst: Instance::new(model),
            name: CString::new(name).unwrap_or_default(),
            logger,
            logging_on,
            strings: Vec::new(),
        };
        w.event(&format!("instantiated {} ({token})", model.identifier()));
        Box::into_raw(Box::new(w)).cast()
    }));
    r.unwrap_or(std::ptr::null_mut())
}

/// `fmi3InstantiateModelExchange`: not supported (logs, returns NULL).
///
/// # Safety
///
/// Pointers are NULL or as the standard describes them.
#[unsafe(no_mangle)]
pub unsafe extern "C" fn fmi3InstantiateModelExchange(
    _instance_name: *const c_char,
    _instantiation_token: *const c_char,
    _resource_path: *const c_char,
    _visible: bool,
    _logging_on: bool,
    instance_environment: *mut c_void,
    log_message: Option<Fmi3Logger>,
) -> Fmi3Instance {
    let _ = catch_unwind(AssertUnwindSafe(|| {
        Logger::Fmi3(log_message, instance_environment).log(
            c"",
            ERROR,
            "logStatusError",
            "fmi3InstantiateModelExchange: only co-simulation is supported",
        );
    }));
    std::ptr::null_mut()
}

/// `fmi3InstantiateScheduledExecution`: not supported (logs, returns NULL).
///
/// # Safety
///
/// Pointers are NULL or as the standard describes them.
#[unsafe(no_mangle)]
pub unsafe extern "C" fn fmi3InstantiateScheduledExecution(
    _instance_name: *const c_char,
    _instantiation_token: *const c_char,
    _resource_path: *const c_char,
    _visible: bool,
    _logging_on: bool,
    instance_environment: *mut c_void,
    log_message: Option<Fmi3Logger>,
    _clock_update: Option<unsafe extern "C" fn(*mut c_void)>,
    _lock_preemption: Option<unsafe extern "C" fn()>,
    _unlock_preemption: Option<unsafe extern "C" fn()>,
) -> Fmi3Instance {
    let _ = catch_unwind(AssertUnwindSafe(|| {
        Logger::Fmi3(log_message, instance_environment).log(
            c"",
            ERROR,
            "logStatusError",
            "fmi3InstantiateScheduledExecution: only co-simulation is supported",
        );
    }));
    std::ptr::null_mut()
}

/// `fmi3FreeInstance`.
///
/// # Safety
///
/// `inst` is NULL or a live instance; it must not be used afterwards.
#[unsafe(no_mangle)]
pub unsafe extern "C" fn fmi3FreeInstance(inst: Fmi3Instance) {
    if inst.is_null() {
        return;
    }
    let _ = catch_unwind(AssertUnwindSafe(|| {
        // SAFETY: a live `Box<Wrapper>` from instantiate, freed once.
        drop(unsafe { Box::from_raw(inst.cast::<Wrapper>()) });
    }));
}

/// `fmi3SetDebugLogging`.
///
/// # Safety
///
/// `inst` is NULL or a live instance.
#[unsafe(no_mangle)]
pub unsafe extern "C" fn fmi3SetDebugLogging(
    inst: Fmi3Instance,
    logging_on: bool,
    _n_categories: usize,
    _categories: *const *const c_char,
) -> Status {
    // SAFETY: per the contract.
    unsafe {
        call(inst, "fmi3SetDebugLogging", |w| {
            w.logging_on = logging_on;
            Ok(OK)
        })
    }
}

/// `fmi3EnterInitializationMode`: takes the start (and stop) time.
///
/// # Safety
///
/// `inst` is NULL or a live instance.
#[unsafe(no_mangle)]
pub unsafe extern "C" fn fmi3EnterInitializationMode(
    inst: Fmi3Instance,
    _tolerance_defined: bool,
    _tolerance: f64,
    start_time: f64,
    stop_time_defined: bool,
    stop_time: f64,
) -> Status {
    // SAFETY: per the contract.
    unsafe {
        call(inst, "fmi3EnterInitializationMode", |w| {
            w.inst
                .setup(start_time, stop_time_defined.then_some(stop_time))?;
            w.inst.enter_initialization()?;
            Ok(OK)
        })
    }
}

/// `fmi3ExitInitializationMode`: builds the model from the parameters and inputs.
///
/// # Safety
///
/// `inst` is NULL or a live instance.
#[unsafe(no_mangle)]
pub unsafe extern "C" fn fmi3ExitInitializationMode(inst: Fmi3Instance) -> Status {
    // SAFETY: per the contract.
    unsafe {
        call(inst, "fmi3ExitInitializationMode", |w| {
            w.inst.exit_initialization()?;
            w.event("initialised");
            Ok(OK)
        })
    }
}

/// `fmi3Terminate`.
///
/// # Safety
///
/// `inst` is NULL or a live instance.
#[unsafe(no_mangle)]
pub unsafe extern "C" fn fmi3Terminate(inst: Fmi3Instance) -> Status {
    // SAFETY: per the contract.
    unsafe {
        call(inst, "fmi3Terminate", |w| {
            w.inst.terminate()?;
            Ok(OK)
        })
    }
}

/// `fmi3Reset`.
///
/// # Safety
///
/// `inst` is NULL or a live instance.
#[unsafe(no_mangle)]
pub unsafe extern "C" fn fmi3Reset(inst: Fmi3Instance) -> Status {
    // SAFETY: per the contract.
    unsafe {
        call(inst, "fmi3Reset", |w| {
            w.inst.reset();
            Ok(OK)
        })
    }
}

/// `fmi3DoStep`: one communication step; never returns early, never asks to terminate.
///
/// # Safety
///
/// `inst` is NULL or a live instance; the out-pointers are NULL or writable.
#[unsafe(no_mangle)]
pub unsafe extern "C" fn fmi3DoStep(
    inst: Fmi3Instance,
    current: f64,
    h: f64,
    _no_set_prior: bool,
    event_handling_needed: *mut bool,
    terminate_simulation: *mut bool,
    early_return: *mut bool,
    last_successful_time: *mut f64,
) -> Status {
    // SAFETY: per the contract.
    unsafe {
        call(inst, "fmi3DoStep", |w| {
            w.inst.do_step(current, h)?;
            for p in [event_handling_needed, terminate_simulation, early_return] {
                if let Ok(s) = slice_mut(p, usize::from(!p.is_null()), "flag") {
                    s.iter_mut().for_each(|b| *b = false);
                }
            }
            if let Ok(s) = slice_mut(
                last_successful_time,
                usize::from(!last_successful_time.is_null()),
                "lastSuccessfulTime",
            ) {
                s.iter_mut().for_each(|t| *t = w.inst.clock.now());
            }
            Ok(OK)
        })
    }
}

fn check_counts(nvr: usize, n_values: usize) -> Result<(), CallError> {
    if nvr == n_values {
        Ok(())
    } else {
        Err(CallError::Counts { nvr, n_values })
    }
}

macro_rules! getter {
    ($name:ident, $t:ty, $want:literal, $conv:expr) => {
        #[doc = concat!("`", stringify!($name), "`.")]
        ///
        /// # Safety
        ///
        /// `inst` is NULL or a live instance; the arrays hold their counts.
        #[unsafe(no_mangle)]
        pub unsafe extern "C" fn $name(
            inst: Fmi3Instance,
            vr: *const ValueRef,
            nvr: usize,
            values: *mut $t,
            n_values: usize,
        ) -> Status {
            // SAFETY: per the contract.
            unsafe {
                call(inst, stringify!($name), |w| {
                    check_counts(nvr, n_values)?;
                    let vr = slice(vr, nvr, "valueReferences")?;
                    let out = slice_mut(values, n_values, "values")?;
                    for (r, o) in vr.iter().zip(out.iter_mut()) {
                        let v = w.inst.get(*r)?;
                        let conv: fn(Value) -> Option<$t> = $conv;
                        *o = conv(v).ok_or_else(|| CallError::WrongType {
                            name: w.inst.model.table()[*r as usize].name,
                            is: v.fmi3_type(),
                            want: $want,
                        })?;
                    }
                    Ok(OK)
                })
            }
        }
    };
}

macro_rules! setter {
    ($name:ident, $t:ty, $conv:expr) => {
        #[doc = concat!("`", stringify!($name), "`.")]
        ///
        /// # Safety
        ///
        /// `inst` is NULL or a live instance; the arrays hold their counts.
        #[unsafe(no_mangle)]
        pub unsafe extern "C" fn $name(
            inst: Fmi3Instance,
            vr: *const ValueRef,
            nvr: usize,
            values: *const $t,
            n_values: usize,
        ) -> Status {
            // SAFETY: per the contract.
            unsafe {
                call(inst, stringify!($name), |w| {
                    check_counts(nvr, n_values)?;
                    let vr = slice(vr, nvr, "valueReferences")?;
                    let vals = slice(values, n_values, "values")?;
                    let conv: fn($t) -> Value = $conv;
                    for (r, v) in vr.iter().zip(vals) {
                        w.inst.set(*r, conv(*v))?;
                    }
                    Ok(OK)
                })
            }
        }
    };
}

getter!(fmi3GetFloat64, f64, "Float64", |v| match v {
    Value::Real(x) => Some(x),
    _ => None,
});
getter!(fmi3GetInt32, i32, "Int32", |v| match v {
    Value::Integer(x) => Some(x),
    _ => None,
});
getter!(fmi3GetBoolean, bool, "Boolean", |v| match v {
    Value::Boolean(x) => Some(x),
    _ => None,
});
setter!(fmi3SetFloat64, f64, Value::Real);
setter!(fmi3SetInt32, i32, Value::Integer);
setter!(fmi3SetBoolean, bool, Value::Boolean);

/// Getters and setters of types the models have no variable of: zero references are fine,
/// any reference is an error that names the variable's real type.
macro_rules! no_such_type {
    ($($name:ident, $t:ty, $want:literal;)*) => {$(
        #[doc = concat!("`", stringify!($name), "`: the models have no ", $want, " variables.")]
        ///
        /// # Safety
        ///
        /// `inst` is NULL or a live instance; `vr` holds `nvr` references.
        #[unsafe(no_mangle)]
        pub unsafe extern "C" fn $name(
            inst: Fmi3Instance,
            vr: *const ValueRef,
            nvr: usize,
            _values: $t,
            _n_values: usize,
        ) -> Status {
            // SAFETY: per the contract.
            unsafe {
                call(inst, stringify!($name), |w| {
                    let vr = slice(vr, nvr, "valueReferences")?;
                    match vr.first() {
                        None => Ok(OK),
                        Some(r) => {
                            let table = w.inst.model.table();
                            Err(match table.get(*r as usize) {
                                Some(v) => CallError::WrongType {
                                    name: v.name,
                                    is: v.start.fmi3_type(),
                                    want: $want,
                                },
                                None => CallError::NoSuchReference(*r),
                            })
                        }
                    }
                })
            }
        }
    )*};
}

no_such_type! {
    fmi3GetFloat32, *mut f32, "Float32";
    fmi3GetInt8, *mut i8, "Int8";
    fmi3GetUInt8, *mut u8, "UInt8";
    fmi3GetInt16, *mut i16, "Int16";
    fmi3GetUInt16, *mut u16, "UInt16";
    fmi3GetUInt32, *mut u32, "UInt32";
    fmi3GetInt64, *mut i64, "Int64";
    fmi3GetUInt64, *mut u64, "UInt64";
    fmi3SetFloat32, *const f32, "Float32";
    fmi3SetInt8, *const i8, "Int8";
    fmi3SetUInt8, *const u8, "UInt8";
    fmi3SetInt16, *const i16, "Int16";
    fmi3SetUInt16, *const u16, "UInt16";
    fmi3SetUInt32, *const u32, "UInt32";
    fmi3SetInt64, *const i64, "Int64";
    fmi3SetUInt64, *const u64, "UInt64";
}

/// `fmi3GetString`: the texts of String variables (the controller's `mission_file`); the
/// pointers stay valid until the next `fmi3GetString` or `fmi3FreeInstance`.
///
/// # Safety
///
/// `inst` is NULL or a live instance; the arrays hold their counts.
#[unsafe(no_mangle)]
pub unsafe extern "C" fn fmi3GetString(
    inst: Fmi3Instance,
    vr: *const ValueRef,
    nvr: usize,
    values: *mut *const c_char,
    n_values: usize,
) -> Status {
    // SAFETY: per the contract.
    unsafe {
        call(inst, "fmi3GetString", |w| {
            check_counts(nvr, n_values)?;
            let vr = slice(vr, nvr, "valueReferences")?;
            let out = slice_mut(values, n_values, "values")?;
            w.get_strings(vr, out)
        })
    }
}

/// `fmi3SetString`: sets String variables (the texts are copied).
///
/// # Safety
///
/// `inst` is NULL or a live instance; the arrays hold their counts, each text NUL-terminated.
#[unsafe(no_mangle)]
pub unsafe extern "C" fn fmi3SetString(
    inst: Fmi3Instance,
    vr: *const ValueRef,
    nvr: usize,
    values: *const *const c_char,
    n_values: usize,
) -> Status {
    // SAFETY: per the contract.
    unsafe {
        call(inst, "fmi3SetString", |w| {
            check_counts(nvr, n_values)?;
            let vr = slice(vr, nvr, "valueReferences")?;
            let vals = slice(values, n_values, "values")?;
            w.set_strings(vr, vals)
        })
    }
}

/// `fmi3GetBinary`: the models have no Binary variables.
///
/// # Safety
///
/// `inst` is NULL or a live instance.
#[unsafe(no_mangle)]
pub unsafe extern "C" fn fmi3GetBinary(
    inst: Fmi3Instance,
    _vr: *const ValueRef,
    nvr: usize,
    _value_sizes: *mut usize,
    _values: *mut *const u8,
    _n_values: usize,
) -> Status {
    // SAFETY: per the contract.
    unsafe { no_refs(inst, "fmi3GetBinary", nvr, "Binary") }
}

/// `fmi3SetBinary`: the models have no Binary variables.
///
/// # Safety
///
/// `inst` is NULL or a live instance.
#[unsafe(no_mangle)]
pub unsafe extern "C" fn fmi3SetBinary(
    inst: Fmi3Instance,
    _vr: *const ValueRef,
    nvr: usize,
    _value_sizes: *const usize,
    _values: *const *const u8,
    _n_values: usize,
) -> Status {
    // SAFETY: per the contract.
    unsafe { no_refs(inst, "fmi3SetBinary", nvr, "Binary") }
}

/// `fmi3GetClock`: the models have no clocks.
///
/// # Safety
///
/// `inst` is NULL or a live instance.
#[unsafe(no_mangle)]
pub unsafe extern "C" fn fmi3GetClock(
    inst: Fmi3Instance,
    _vr: *const ValueRef,
    nvr: usize,
    _values: *mut bool,
) -> Status {
    // SAFETY: per the contract.
    unsafe { no_refs(inst, "fmi3GetClock", nvr, "Clock") }
}

/// `fmi3SetClock`: the models have no clocks.
///
/// # Safety
///
/// `inst` is NULL or a live instance.
#[unsafe(no_mangle)]
pub unsafe extern "C" fn fmi3SetClock(
    inst: Fmi3Instance,
    _vr: *const ValueRef,
    nvr: usize,
    _values: *const bool,
) -> Status {
    // SAFETY: per the contract.
    unsafe { no_refs(inst, "fmi3SetClock", nvr, "Clock") }
}

/// OK for no references, else Error naming the missing type.
///
/// # Safety
///
/// `inst` is NULL or a live instance.
unsafe fn no_refs(inst: Fmi3Instance, function: &str, nvr: usize, what: &'static str) -> Status {
    // SAFETY: per the contract.
    unsafe {
        call(inst, function, |_| {
            if nvr == 0 {
                Ok(OK)
            } else {
                Err(CallError::NoVariables(what))
            }
        })
    }
}

/// `fmi3GetFMUState`.
///
/// # Safety
///
/// `inst` is NULL or a live instance; `state` points to NULL or a live FMU state.
#[unsafe(no_mangle)]
pub unsafe extern "C" fn fmi3GetFMUState(inst: Fmi3Instance, state: *mut FmuState) -> Status {
    // SAFETY: per the contract.
    unsafe {
        call(inst, "fmi3GetFMUState", |w| {
            store_state(state, w.inst.clone())?;
            Ok(OK)
        })
    }
}

/// `fmi3SetFMUState`.
///
/// # Safety
///
/// `inst` is NULL or a live instance; `state` NULL or a live FMU state.
#[unsafe(no_mangle)]
pub unsafe extern "C" fn fmi3SetFMUState(inst: Fmi3Instance, state: FmuState) -> Status {
    // SAFETY: per the contract.
    unsafe {
        call(inst, "fmi3SetFMUState", |w| {
            let s = load_state(state)?;
            restore(w, s)?;
            Ok(OK)
        })
    }
}

/// `fmi3FreeFMUState`.
///
/// # Safety
///
/// `inst` is NULL or a live instance; `state` points to NULL or a live FMU state.
#[unsafe(no_mangle)]
pub unsafe extern "C" fn fmi3FreeFMUState(inst: Fmi3Instance, state: *mut FmuState) -> Status {
    // SAFETY: per the contract.
    unsafe {
        call(inst, "fmi3FreeFMUState", |_| {
            free_state(state);
            Ok(OK)
        })
    }
}

/// `fmi3SerializedFMUStateSize`.
///
/// # Safety
///
/// `inst` is NULL or a live instance; `state` a live FMU state; `size` writable.
#[unsafe(no_mangle)]
pub unsafe extern "C" fn fmi3SerializedFMUStateSize(
    inst: Fmi3Instance,
    state: FmuState,
    size: *mut usize,
) -> Status {
    // SAFETY: per the contract.
    unsafe {
        call(inst, "fmi3SerializedFMUStateSize", |_| {
            let s = load_state(state)?;
            let out = slice_mut(size, 1, "size")?;
            out[0] = s.serialise()?.len();
            Ok(OK)
        })
    }
}

/// `fmi3SerializeFMUState`.
///
/// # Safety
///
/// `inst` is NULL or a live instance; `state` a live FMU state; `bytes` holds `size` bytes.
#[unsafe(no_mangle)]
pub unsafe extern "C" fn fmi3SerializeFMUState(
    inst: Fmi3Instance,
    state: FmuState,
    bytes: *mut u8,
    size: usize,
) -> Status {
    // SAFETY: per the contract.
    unsafe {
        call(inst, "fmi3SerializeFMUState", |_| {
            let data = load_state(state)?.serialise()?;
            let out = slice_mut(bytes, size, "serializedState")?;
            if out.len() < data.len() {
                return Err(CallError::BufferTooSmall {
                    size,
                    needed: data.len(),
                });
            }
            out[..data.len()].copy_from_slice(&data);
            Ok(OK)
        })
    }
}

/// `fmi3DeserializeFMUState`.
///
/// # Safety
///
/// `inst` is NULL or a live instance; `bytes` holds `size` bytes; `state` points to NULL or
/// a live FMU state.
#[unsafe(no_mangle)]
pub unsafe extern "C" fn fmi3DeserializeFMUState(
    inst: Fmi3Instance,
    bytes: *const u8,
    size: usize,
    state: *mut FmuState,
) -> Status {
    // SAFETY: per the contract.
    unsafe {
        call(inst, "fmi3DeserializeFMUState", |w| {
            let data = slice(bytes, size, "serializedState")?;
            let s = w.inst.deserialise(data)?;
            store_state(state, s)?;
            Ok(OK)
        })
    }
}

/// Functions of interface types or features the FMUs do not have: they log the reason and
/// return Error. The arguments are declared exactly as the standard declares them.
macro_rules! unsupported {
    ($($name:ident ( $($arg:ident : $ty:ty),* ) => $why:literal;)*) => {$(
        #[doc = concat!("`", stringify!($name), "`: not supported (", $why, "); logs and returns Error.")]
        ///
        /// # Safety
        ///
        /// `inst` is NULL or a live instance.
        #[unsafe(no_mangle)]
        pub unsafe extern "C" fn $name(inst: Fmi3Instance, $($arg: $ty),*) -> Status {
            $(let _ = $arg;)*
            // SAFETY: per the contract.
            unsafe {
                call(inst, stringify!($name), |_| {
                    Err(CallError::NotSupported($why))
                })
            }
        }
    )*};
}

unsupported! {
    fmi3EnterEventMode() => "hasEventMode=false";
    fmi3EnterStepMode() => "only used with event mode, hasEventMode=false";
    fmi3EnterConfigurationMode() => "no structural parameters";
    fmi3ExitConfigurationMode() => "no structural parameters";
    fmi3EvaluateDiscreteStates() => "model exchange only";
    fmi3UpdateDiscreteStates(
        discrete_states_need_update: *mut bool,
        terminate_simulation: *mut bool,
        nominals_changed: *mut bool,
        values_changed: *mut bool,
        next_event_time_defined: *mut bool,
        next_event_time: *mut f64
    ) => "only used with event mode, hasEventMode=false";
    fmi3GetNumberOfVariableDependencies(
        vr: ValueRef,
        n_dependencies: *mut usize
    ) => "variable dependencies are in the modelDescription.xml";
    fmi3GetVariableDependencies(
        dependent: ValueRef,
        element_indices_of_dependent: *mut usize,
        independents: *mut ValueRef,
        element_indices_of_independents: *mut usize,
        dependency_kinds: *mut c_int,
        n_dependencies: usize
    ) => "variable dependencies are in the modelDescription.xml";
    fmi3GetDirectionalDerivative(
        unknowns: *const ValueRef,
        n_unknowns: usize,
        knowns: *const ValueRef,
        n_knowns: usize,
        seed: *const f64,
        n_seed: usize,
        sensitivity: *mut f64,
        n_sensitivity: usize
    ) => "providesDirectionalDerivatives=false";
    fmi3GetAdjointDerivative(
        unknowns: *const ValueRef,
        n_unknowns: usize,
        knowns: *const ValueRef,
        n_knowns: usize,
        seed: *const f64,
        n_seed: usize,
        sensitivity: *mut f64,
        n_sensitivity: usize
    ) => "providesAdjointDerivatives=false";
    fmi3GetOutputDerivatives(
        vr: *const ValueRef,
        nvr: usize,
        orders: *const i32,
        values: *mut f64,
        n_values: usize
    ) => "maxOutputDerivativeOrder=0";
    fmi3GetIntervalDecimal(
        vr: *const ValueRef,
        nvr: usize,
        intervals: *mut f64,
        qualifiers: *mut c_int
    ) => "no clocks";
    fmi3GetIntervalFraction(
        vr: *const ValueRef,
        nvr: usize,
        counters: *mut u64,
        resolutions: *mut u64,
        qualifiers: *mut c_int
    ) => "no clocks";
    fmi3GetShiftDecimal(vr: *const ValueRef, nvr: usize, shifts: *mut f64) => "no clocks";
    fmi3GetShiftFraction(
        vr: *const ValueRef,
        nvr: usize,
        counters: *mut u64,
        resolutions: *mut u64
    ) => "no clocks";
    fmi3SetIntervalDecimal(vr: *const ValueRef, nvr: usize, intervals: *const f64) => "no clocks";
    fmi3SetIntervalFraction(
        vr: *const ValueRef,
        nvr: usize,
        counters: *const u64,
        resolutions: *const u64
    ) => "no clocks";
    fmi3SetShiftDecimal(vr: *const ValueRef, nvr: usize, shifts: *const f64) => "no clocks";
    fmi3SetShiftFraction(
        vr: *const ValueRef,
        nvr: usize,
        counters: *const u64,
        resolutions: *const u64
    ) => "no clocks";
    fmi3EnterContinuousTimeMode() => "model exchange only";
    fmi3CompletedIntegratorStep(
        no_set_fmu_state_prior: bool,
        enter_event_mode: *mut bool,
        terminate_simulation: *mut bool
    ) => "model exchange only";
    fmi3SetTime(time: f64) => "model exchange only";
    fmi3SetContinuousStates(states: *const f64, n: usize) => "model exchange only";
    fmi3GetContinuousStateDerivatives(derivatives: *mut f64, n: usize) => "model exchange only";
    fmi3GetEventIndicators(indicators: *mut f64, n: usize) => "model exchange only";
    fmi3GetContinuousStates(states: *mut f64, n: usize) => "model exchange only";
    fmi3GetNominalsOfContinuousStates(nominals: *mut f64, n: usize) => "model exchange only";
    fmi3GetNumberOfEventIndicators(n: *mut usize) => "model exchange only";
    fmi3GetNumberOfContinuousStates(n: *mut usize) => "model exchange only";
    fmi3ActivateModelPartition(clock_reference: ValueRef, activation_time: f64) => "scheduled execution only";
}
