//! The FMI 2.0 co-simulation C ABI: all 34 `fmi2*` functions, written by hand.
//!
//! Every export goes through [`call`] (null check, `catch_unwind`, the message to the host's
//! logger with a "%s" format). The model is chosen by the GUID given to `fmi2Instantiate`.
//! Functions co-simulation does not need here (directional and input/output derivatives,
//! asynchronous steps) log and return `fmi2Error`.

#![allow(non_snake_case)]

use std::ffi::{CString, c_char, c_double, c_int, c_uint, c_void};
use std::panic::{AssertUnwindSafe, catch_unwind};

use crate::ffi::{
    CallError, DISCARD, ERROR, Fmi2Logger, Logger, OK, Wrapper, c_str, call, free_state,
    load_state, restore, slice, slice_mut, store_state,
};
use crate::instance::Instance;
use crate::model::Model;
use crate::vars::Value;

/// `fmi2Component`.
pub type Component = *mut c_void;
/// `fmi2FMUstate`.
pub type FmuState = *mut c_void;
/// `fmi2ValueReference`.
pub type ValueRef = c_uint;
/// `fmi2Boolean` (a 4-byte int).
pub type Fmi2Boolean = c_int;

/// `fmi2CallbackFunctions`.
#[repr(C)]
pub struct CallbackFunctions {
    /// The logger.
    pub logger: Option<Fmi2Logger>,
    /// Unused: the FMU manages its own memory.
    pub allocate_memory: Option<unsafe extern "C" fn(usize, usize) -> *mut c_void>,
    /// Unused.
    pub free_memory: Option<unsafe extern "C" fn(*mut c_void)>,
    /// Unused: steps are synchronous.
    pub step_finished: Option<unsafe extern "C" fn(*mut c_void, c_int)>,
    /// Passed back to the logger.
    pub component_environment: *mut c_void,
}

const CO_SIMULATION: c_int = 1;

/// `fmi2GetTypesPlatform`: "default".
#[unsafe(no_mangle)]
pub extern "C" fn fmi2GetTypesPlatform() -> *const c_char {
    c"default".as_ptr()
}

/// `fmi2GetVersion`: "2.0".
#[unsafe(no_mangle)]
pub extern "C" fn fmi2GetVersion() -> *const c_char {
    c"2.0".as_ptr()
}

/// `fmi2Instantiate`: a co-simulation instance of the model whose GUID is `fmu_guid`, or NULL
/// (with a message to the logger) for a wrong GUID, type or missing name.
///
/// # Safety
///
/// Pointers are NULL or as the FMI 2.0 standard describes them.
#[unsafe(no_mangle)]
pub unsafe extern "C" fn fmi2Instantiate(
    instance_name: *const c_char,
    fmu_type: c_int,
    fmu_guid: *const c_char,
    _resource_location: *const c_char,
    functions: *const CallbackFunctions,
    _visible: Fmi2Boolean,
    logging_on: Fmi2Boolean,
) -> Component {
    let r = catch_unwind(AssertUnwindSafe(|| {
        if functions.is_null() {
            return std::ptr::null_mut();
        }
        // SAFETY: non-null; the host's callback struct, read once and copied.
        let cb = unsafe { &*functions };
        let logger = Logger::Fmi2(cb.logger, cb.component_environment);
        // SAFETY: NULL or NUL-terminated per the standard.
        let name = unsafe { c_str(instance_name, "instanceName") };
        let fail = |n: &str, m: String| {
            logger.log(
                &CString::new(n).unwrap_or_default(),
                ERROR,
                "logStatusError",
                &m,
            );
            std::ptr::null_mut()
        };
        let name = match name {
            Ok(n) => n,
            Err(e) => return fail("", format!("fmi2Instantiate: {e}")),
        };
        if fmu_type != CO_SIMULATION {
            return fail(
                name,
                format!(
                    "fmi2Instantiate: only co-simulation (fmuType 1) is supported, got {fmu_type}"
                ),
            );
        }
        // SAFETY: NULL or NUL-terminated per the standard.
        let guid = match unsafe { c_str(fmu_guid, "fmuGUID") } {
            Ok(g) => g,
            Err(e) => return fail(name, format!("fmi2Instantiate: {e}")),
        };
        let Some(model) = Model::from_guid(guid) else {
            return fail(
                name,
                format!(
                    "fmi2Instantiate: GUID {guid} is not this FMU's (controller {}, plant {}): the modelDescription.xml is from another build",
                    Model::Controller.guid(),
                    Model::Plant.guid()
                ),
            );
        };
        let w = Wrapper {
            inst: Instance::new(model),
            name: CString::new(name).unwrap_or_default(),
            logger,
            logging_on: logging_on != 0,
            strings: Vec::new(),
        };
        w.event(&format!("instantiated {} ({})", model.identifier(), guid));
        Box::into_raw(Box::new(w)).cast()
    }));
    r.unwrap_or(std::ptr::null_mut())
}

/// `fmi2FreeInstance`.
///
/// # Safety
///
/// `c` is NULL or a live instance; it must not be used afterwards.
#[unsafe(no_mangle)]
pub unsafe extern "C" fn fmi2FreeInstance(c: Component) {
    if c.is_null() {
        return;
    }
    let _ = catch_unwind(AssertUnwindSafe(|| {
        // SAFETY: a live `Box<Wrapper>` from fmi2Instantiate, freed once.
        drop(unsafe { Box::from_raw(c.cast::<Wrapper>()) });
    }));
}

/// `fmi2SetDebugLogging`: switches the event messages on or off (errors are always logged).
///
/// # Safety
///
/// `c` is NULL or a live instance.
#[unsafe(no_mangle)]
pub unsafe extern "C" fn fmi2SetDebugLogging(
    c: Component,
    logging_on: Fmi2Boolean,
    _n_categories: usize,
    _categories: *const *const c_char,
) -> c_int {
    // SAFETY: `c` per the contract.
    unsafe {
        call(c, "fmi2SetDebugLogging", |w| {
            w.logging_on = logging_on != 0;
            Ok(OK)
        })
    }
}

/// `fmi2SetupExperiment`: the start time (and stop time) of the run.
///
/// # Safety
///
/// `c` is NULL or a live instance.
#[unsafe(no_mangle)]
pub unsafe extern "C" fn fmi2SetupExperiment(
    c: Component,
    _tolerance_defined: Fmi2Boolean,
    _tolerance: c_double,
    start_time: c_double,
    stop_time_defined: Fmi2Boolean,
    stop_time: c_double,
) -> c_int {
    // SAFETY: `c` per the contract.
    unsafe {
        call(c, "fmi2SetupExperiment", |w| {
            w.inst
                .setup(start_time, (stop_time_defined != 0).then_some(stop_time))?;
            Ok(OK)
        })
    }
}

/// `fmi2EnterInitializationMode`.
///
/// # Safety
///
/// `c` is NULL or a live instance.
#[unsafe(no_mangle)]
pub unsafe extern "C" fn fmi2EnterInitializationMode(c: Component) -> c_int {
    // SAFETY: `c` per the contract.
    unsafe {
        call(c, "fmi2EnterInitializationMode", |w| {
            w.inst.enter_initialization()?;
            Ok(OK)
        })
    }
}

/// `fmi2ExitInitializationMode`: builds the model from the parameters and inputs.
///
/// # Safety
///
/// `c` is NULL or a live instance.
#[unsafe(no_mangle)]
pub unsafe extern "C" fn fmi2ExitInitializationMode(c: Component) -> c_int {
    // SAFETY: `c` per the contract.
    unsafe {
        call(c, "fmi2ExitInitializationMode", |w| {
            w.inst.exit_initialization()?;
            w.event("initialised");
            Ok(OK)
        })
    }
}

/// `fmi2Terminate`.
///
/// # Safety
///
/// `c` is NULL or a live instance.
#[unsafe(no_mangle)]
pub unsafe extern "C" fn fmi2Terminate(c: Component) -> c_int {
    // SAFETY: `c` per the contract.
    unsafe {
        call(c, "fmi2Terminate", |w| {
            w.inst.terminate()?;
            Ok(OK)
        })
    }
}

/// `fmi2Reset`: back to the state after instantiation.
///
/// # Safety
///
/// `c` is NULL or a live instance.
#[unsafe(no_mangle)]
pub unsafe extern "C" fn fmi2Reset(c: Component) -> c_int {
    // SAFETY: `c` per the contract.
    unsafe {
        call(c, "fmi2Reset", |w| {
            w.inst.reset();
            Ok(OK)
        })
    }
}

/// Gets `vr.len()` values through `conv` into `out`.
fn get_all<T>(
    w: &mut Wrapper,
    vr: &[ValueRef],
    out: &mut [T],
    want: &'static str,
    conv: impl Fn(Value) -> Option<T>,
) -> Result<c_int, CallError> {
    for (r, o) in vr.iter().zip(out.iter_mut()) {
        let v = w.inst.get(*r)?;
        *o = conv(v).ok_or_else(|| CallError::WrongType {
            name: w.inst.model.table()[*r as usize].name,
            is: v.fmi2_type(),
            want,
        })?;
    }
    Ok(OK)
}

fn set_all<T: Copy>(
    w: &mut Wrapper,
    vr: &[ValueRef],
    vals: &[T],
    conv: impl Fn(T) -> Value,
) -> Result<c_int, CallError> {
    for (r, v) in vr.iter().zip(vals) {
        w.inst.set(*r, conv(*v))?;
    }
    Ok(OK)
}

macro_rules! getter {
    ($name:ident, $t:ty, $want:literal, $conv:expr) => {
        #[doc = concat!("`", stringify!($name), "`.")]
        ///
        /// # Safety
        ///
        /// `c` is NULL or a live instance; the arrays hold `nvr` elements.
        #[unsafe(no_mangle)]
        pub unsafe extern "C" fn $name(
            c: Component,
            vr: *const ValueRef,
            nvr: usize,
            value: *mut $t,
        ) -> c_int {
            // SAFETY: `c` and the arrays per the contract.
            unsafe {
                call(c, stringify!($name), |w| {
                    let vr = slice(vr, nvr, "vr")?;
                    let out = slice_mut(value, nvr, "value")?;
                    get_all(w, vr, out, $want, $conv)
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
        /// `c` is NULL or a live instance; the arrays hold `nvr` elements.
        #[unsafe(no_mangle)]
        pub unsafe extern "C" fn $name(
            c: Component,
            vr: *const ValueRef,
            nvr: usize,
            value: *const $t,
        ) -> c_int {
            // SAFETY: `c` and the arrays per the contract.
            unsafe {
                call(c, stringify!($name), |w| {
                    let vr = slice(vr, nvr, "vr")?;
                    let vals = slice(value, nvr, "value")?;
                    set_all(w, vr, vals, $conv)
                })
            }
        }
    };
}

getter!(fmi2GetReal, c_double, "Real", |v| match v {
    Value::Real(x) => Some(x),
    _ => None,
});
getter!(fmi2GetInteger, c_int, "Integer", |v| match v {
    Value::Integer(x) => Some(x),
    _ => None,
});
getter!(fmi2GetBoolean, Fmi2Boolean, "Boolean", |v| match v {
    Value::Boolean(x) => Some(Fmi2Boolean::from(x)),
    _ => None,
});
setter!(fmi2SetReal, c_double, Value::Real);
setter!(fmi2SetInteger, c_int, Value::Integer);
setter!(
    fmi2SetBoolean,
    Fmi2Boolean,
    |b: Fmi2Boolean| Value::Boolean(b != 0)
);

/// `fmi2GetString`: the texts of String variables (the controller's `mission_file`); the
/// pointers stay valid until the next `fmi2GetString` or `fmi2FreeInstance`.
///
/// # Safety
///
/// `c` is NULL or a live instance; the arrays hold `nvr` elements.
#[unsafe(no_mangle)]
pub unsafe extern "C" fn fmi2GetString(
    c: Component,
    vr: *const ValueRef,
    nvr: usize,
    value: *mut *const c_char,
) -> c_int {
    // SAFETY: `c` and the arrays per the contract.
    unsafe {
        call(c, "fmi2GetString", |w| {
            let vr = slice(vr, nvr, "vr")?;
            let out = slice_mut(value, nvr, "value")?;
            w.get_strings(vr, out)
        })
    }
}

/// `fmi2SetString`: sets String variables (the texts are copied).
///
/// # Safety
///
/// `c` is NULL or a live instance; the arrays hold `nvr` elements, each a NUL-terminated
/// string.
#[unsafe(no_mangle)]
pub unsafe extern "C" fn fmi2SetString(
    c: Component,
    vr: *const ValueRef,
    nvr: usize,
    value: *const *const c_char,
) -> c_int {
    // SAFETY: `c` and the arrays per the contract.
    unsafe {
        call(c, "fmi2SetString", |w| {
            let vr = slice(vr, nvr, "vr")?;
            let vals = slice(value, nvr, "value")?;
            w.set_strings(vr, vals)
        })
    }
}

/// `fmi2GetFMUstate`: a copy of the whole instance state.
///
/// # Safety
///
/// `c` is NULL or a live instance; `state` points to NULL or a live FMU state.
#[unsafe(no_mangle)]
pub unsafe extern "C" fn fmi2GetFMUstate(c: Component, state: *mut FmuState) -> c_int {
    // SAFETY: per the contract.
    unsafe {
        call(c, "fmi2GetFMUstate", |w| {
            store_state(state, w.inst.clone())?;
            Ok(OK)
        })
    }
}

/// `fmi2SetFMUstate`: back to a state from `fmi2GetFMUstate` or deserialisation.
///
/// # Safety
///
/// `c` is NULL or a live instance; `state` is NULL or a live FMU state.
#[unsafe(no_mangle)]
pub unsafe extern "C" fn fmi2SetFMUstate(c: Component, state: FmuState) -> c_int {
    // SAFETY: per the contract.
    unsafe {
        call(c, "fmi2SetFMUstate", |w| {
            let s = load_state(state)?;
            restore(w, s)?;
            Ok(OK)
        })
    }
}

/// `fmi2FreeFMUstate`.
///
/// # Safety
///
/// `c` is NULL or a live instance; `state` points to NULL or a live FMU state.
#[unsafe(no_mangle)]
pub unsafe extern "C" fn fmi2FreeFMUstate(c: Component, state: *mut FmuState) -> c_int {
    // SAFETY: per the contract.
    unsafe {
        call(c, "fmi2FreeFMUstate", |_| {
            free_state(state);
            Ok(OK)
        })
    }
}

/// `fmi2SerializedFMUstateSize`.
///
/// # Safety
///
/// `c` is NULL or a live instance; `state` a live FMU state; `size` writable.
#[unsafe(no_mangle)]
pub unsafe extern "C" fn fmi2SerializedFMUstateSize(
    c: Component,
    state: FmuState,
    size: *mut usize,
) -> c_int {
    // SAFETY: per the contract.
    unsafe {
        call(c, "fmi2SerializedFMUstateSize", |_| {
            let s = load_state(state)?;
            let out = slice_mut(size, 1, "size")?;
            out[0] = s.serialise()?.len();
            Ok(OK)
        })
    }
}

/// `fmi2SerializeFMUstate`.
///
/// # Safety
///
/// `c` is NULL or a live instance; `state` a live FMU state; `bytes` holds `size` bytes.
#[unsafe(no_mangle)]
pub unsafe extern "C" fn fmi2SerializeFMUstate(
    c: Component,
    state: FmuState,
    bytes: *mut u8,
    size: usize,
) -> c_int {
    // SAFETY: per the contract.
    unsafe {
        call(c, "fmi2SerializeFMUstate", |_| {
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

/// `fmi2DeSerializeFMUstate`.
///
/// # Safety
///
/// `c` is NULL or a live instance; `bytes` holds `size` bytes; `state` points to NULL or a
/// live FMU state.
#[unsafe(no_mangle)]
pub unsafe extern "C" fn fmi2DeSerializeFMUstate(
    c: Component,
    bytes: *const u8,
    size: usize,
    state: *mut FmuState,
) -> c_int {
    // SAFETY: per the contract.
    unsafe {
        call(c, "fmi2DeSerializeFMUstate", |w| {
            let data = slice(bytes, size, "serializedState")?;
            let s = w.inst.deserialise(data)?;
            store_state(state, s)?;
            Ok(OK)
        })
    }
}

fn unsupported(what: &'static str) -> Result<c_int, CallError> {
    Err(CallError::Unsupported(what))
}

/// `fmi2GetDirectionalDerivative`: not supported (Error).
///
/// # Safety
///
/// `c` is NULL or a live instance.
#[unsafe(no_mangle)]
pub unsafe extern "C" fn fmi2GetDirectionalDerivative(
    c: Component,
    _v_unknown_ref: *const ValueRef,
    _n_unknown: usize,
    _v_known_ref: *const ValueRef,
    _n_known: usize,
    _dv_known: *const c_double,
    _dv_unknown: *mut c_double,
) -> c_int {
    // SAFETY: `c` per the contract.
    unsafe {
        call(c, "fmi2GetDirectionalDerivative", |_| {
            unsupported("directional derivatives (providesDirectionalDerivative=false)")
        })
    }
}

/// `fmi2SetRealInputDerivatives`: not supported (Error; canInterpolateInputs=false).
///
/// # Safety
///
/// `c` is NULL or a live instance.
#[unsafe(no_mangle)]
pub unsafe extern "C" fn fmi2SetRealInputDerivatives(
    c: Component,
    _vr: *const ValueRef,
    _nvr: usize,
    _order: *const c_int,
    _value: *const c_double,
) -> c_int {
    // SAFETY: `c` per the contract.
    unsafe {
        call(c, "fmi2SetRealInputDerivatives", |_| {
            unsupported("input derivatives (canInterpolateInputs=false)")
        })
    }
}

/// `fmi2GetRealOutputDerivatives`: not supported (Error; maxOutputDerivativeOrder=0).
///
/// # Safety
///
/// `c` is NULL or a live instance.
#[unsafe(no_mangle)]
pub unsafe extern "C" fn fmi2GetRealOutputDerivatives(
    c: Component,
    _vr: *const ValueRef,
    _nvr: usize,
    _order: *const c_int,
    _value: *mut c_double,
) -> c_int {
    // SAFETY: `c` per the contract.
    unsafe {
        call(c, "fmi2GetRealOutputDerivatives", |_| {
            unsupported("output derivatives (maxOutputDerivativeOrder=0)")
        })
    }
}

/// `fmi2DoStep`: one communication step from `current` (the FMU's time) to `current + h`.
///
/// # Safety
///
/// `c` is NULL or a live instance.
#[unsafe(no_mangle)]
pub unsafe extern "C" fn fmi2DoStep(
    c: Component,
    current: c_double,
    h: c_double,
    _no_set_prior: Fmi2Boolean,
) -> c_int {
    // SAFETY: `c` per the contract.
    unsafe {
        call(c, "fmi2DoStep", |w| {
            w.inst.do_step(current, h)?;
            Ok(OK)
        })
    }
}

/// `fmi2CancelStep`: steps are synchronous; nothing to cancel (Error).
///
/// # Safety
///
/// `c` is NULL or a live instance.
#[unsafe(no_mangle)]
pub unsafe extern "C" fn fmi2CancelStep(c: Component) -> c_int {
    // SAFETY: `c` per the contract.
    unsafe {
        call(c, "fmi2CancelStep", |_| {
            unsupported("asynchronous steps (fmi2CancelStep)")
        })
    }
}

const DO_STEP_STATUS: c_int = 0;
const LAST_SUCCESSFUL_TIME: c_int = 2;
const TERMINATED: c_int = 3;

/// `fmi2GetStatus`: `fmi2DoStepStatus` is always OK (steps are synchronous).
///
/// # Safety
///
/// `c` is NULL or a live instance; `value` writable.
#[unsafe(no_mangle)]
pub unsafe extern "C" fn fmi2GetStatus(c: Component, kind: c_int, value: *mut c_int) -> c_int {
    // SAFETY: per the contract.
    unsafe {
        call(c, "fmi2GetStatus", |w| {
            let out = slice_mut(value, 1, "value")?;
            if kind == DO_STEP_STATUS {
                out[0] = OK;
                Ok(OK)
            } else {
                w.log(
                    DISCARD,
                    &format!("fmi2GetStatus: status kind {kind} is not available"),
                );
                Ok(DISCARD)
            }
        })
    }
}

/// `fmi2GetRealStatus`: `fmi2LastSuccessfulTime` is the FMU's time.
///
/// # Safety
///
/// `c` is NULL or a live instance; `value` writable.
#[unsafe(no_mangle)]
pub unsafe extern "C" fn fmi2GetRealStatus(
    c: Component,
    kind: c_int,
    value: *mut c_double,
) -> c_int {
    // SAFETY: per the contract.
    unsafe {
        call(c, "fmi2GetRealStatus", |w| {
            let out = slice_mut(value, 1, "value")?;
            if kind == LAST_SUCCESSFUL_TIME {
                out[0] = w.inst.clock.now();
                Ok(OK)
            } else {
                w.log(
                    DISCARD,
                    &format!("fmi2GetRealStatus: status kind {kind} is not available"),
                );
                Ok(DISCARD)
            }
        })
    }
}

/// `fmi2GetIntegerStatus`: no integer status is defined (Discard).
///
/// # Safety
///
/// `c` is NULL or a live instance.
#[unsafe(no_mangle)]
pub unsafe extern "C" fn fmi2GetIntegerStatus(
    c: Component,
    kind: c_int,
    _value: *mut c_int,
) -> c_int {
    // SAFETY: per the contract.
    unsafe {
        call(c, "fmi2GetIntegerStatus", |w| {
            w.log(
                DISCARD,
                &format!("fmi2GetIntegerStatus: status kind {kind} is not available"),
            );
            Ok(DISCARD)
        })
    }
}

/// `fmi2GetBooleanStatus`: `fmi2Terminated` is false (the FMU never asks to stop).
///
/// # Safety
///
/// `c` is NULL or a live instance; `value` writable.
#[unsafe(no_mangle)]
pub unsafe extern "C" fn fmi2GetBooleanStatus(
    c: Component,
    kind: c_int,
    value: *mut Fmi2Boolean,
) -> c_int {
    // SAFETY: per the contract.
    unsafe {
        call(c, "fmi2GetBooleanStatus", |w| {
            let out = slice_mut(value, 1, "value")?;
            if kind == TERMINATED {
                out[0] = 0;
                Ok(OK)
            } else {
                w.log(
                    DISCARD,
                    &format!("fmi2GetBooleanStatus: status kind {kind} is not available"),
                );
                Ok(DISCARD)
            }
        })
    }
}

/// `fmi2GetStringStatus`: no string status (Discard).
///
/// # Safety
///
/// `c` is NULL or a live instance.
#[unsafe(no_mangle)]
pub unsafe extern "C" fn fmi2GetStringStatus(
    c: Component,
    kind: c_int,
    _value: *mut *const c_char,
) -> c_int {
    // SAFETY: per the contract.
    unsafe {
        call(c, "fmi2GetStringStatus", |w| {
            w.log(
                DISCARD,
                &format!("fmi2GetStringStatus: status kind {kind} is not available"),
            );
            Ok(DISCARD)
        })
    }
}
