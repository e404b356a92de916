//! What the FMI 2 and FMI 3 C ABIs share: the instance behind the opaque pointer, the host's
//! logger, [`CallError`], and [`call`], which every export goes through (null check,
//! `catch_unwind`, the error message to the logger, the status code).

use std::ffi::{CStr, CString, c_char, c_int, c_void};
use std::panic::{AssertUnwindSafe, catch_unwind};
use std::str::Utf8Error;

use thiserror::Error;

use crate::instance::{Instance, InstanceError};

/// Why an FMI call failed: its arguments, or the instance's refusal. [`call`] logs it as
/// `"{function}: {error}"` and returns Error.
#[derive(Debug, Error)]
pub enum CallError {
    /// The instance refused (the variable, the value or the state is wrong).
    #[error(transparent)]
    Instance(#[from] InstanceError),
    /// A string argument is NULL.
    #[error("{0} is NULL")]
    Null(&'static str),
    /// A string argument is not UTF-8.
    #[error("{what} is not UTF-8")]
    NotUtf8 {
        /// The argument.
        what: &'static str,
        /// Where the bytes stop being UTF-8.
        source: Utf8Error,
    },
    /// An array argument is NULL with elements.
    #[error("{what} is NULL with {n} elements")]
    NullArray {
        /// The argument.
        what: &'static str,
        /// The count given.
        n: usize,
    },
    /// A text of a set-String call is NULL.
    #[error("the text for value reference {0} is NULL")]
    NullText(u32),
    /// A text of a set-String call is not UTF-8.
    #[error("the text for value reference {vr} is not UTF-8")]
    TextNotUtf8 {
        /// The value reference.
        vr: u32,
        /// Where the bytes stop being UTF-8.
        source: Utf8Error,
    },
    /// The pointer to an FMU-state handle is NULL.
    #[error("the FMU state pointer is NULL")]
    NullStateSlot,
    /// An FMU-state handle is NULL.
    #[error("the FMU state is NULL")]
    NullState,
    /// An FMU state of the other model.
    #[error("the FMU state belongs to another model")]
    OtherModel,
    /// A getter of another type than the variable's.
    #[error("{name} is {is}, not {want}")]
    WrongType {
        /// The variable.
        name: &'static str,
        /// Its type in the standard of the call.
        is: &'static str,
        /// The getter's type.
        want: &'static str,
    },
    /// A value reference outside the model's table (FMI 3 getters of a type no variable has).
    #[error("value reference {0} does not exist")]
    NoSuchReference(u32),
    /// A serialisation buffer too small for the state.
    #[error("the buffer holds {size} bytes, the state needs {needed}")]
    BufferTooSmall {
        /// The buffer's size, bytes.
        size: usize,
        /// The state's size, bytes.
        needed: usize,
    },
    /// An FMI 2 function the FMUs do not support.
    #[error("{0} is not supported by this FMU")]
    Unsupported(&'static str),
    /// An FMI 3 function the FMUs do not support, and why.
    #[error("not supported by this FMU: {0}")]
    NotSupported(&'static str),
    /// FMI 3 counts of values and references that differ.
    #[error(
        "nValues ({n_values}) must equal nValueReferences ({nvr}): the models have only scalars"
    )]
    Counts {
        /// `nValueReferences`.
        nvr: usize,
        /// `nValues`.
        n_values: usize,
    },
    /// References to variables of a type the models do not have.
    #[error("the models have no {0} variables")]
    NoVariables(&'static str),
}

/// Status codes, equal in FMI 2 and FMI 3.
pub const OK: c_int = 0;
/// Warning.
pub const WARNING: c_int = 1;
/// Discard.
pub const DISCARD: c_int = 2;
/// Error.
pub const ERROR: c_int = 3;

/// The FMI 2 logger (variadic: the FMU passes "%s" and the message).
pub type Fmi2Logger = unsafe extern "C" fn(
    env: *mut c_void,
    instance_name: *const c_char,
    status: c_int,
    category: *const c_char,
    message: *const c_char,
    ...
);

/// The FMI 3 logger.
pub type Fmi3Logger = unsafe extern "C" fn(
    env: *mut c_void,
    status: c_int,
    category: *const c_char,
    message: *const c_char,
);

/// The host's logger of either version, with its environment pointer.
#[derive(Clone, Copy)]
pub enum Logger {
    /// FMI 2 `fmi2CallbackLogger`.
    Fmi2(Option<Fmi2Logger>, *mut c_void),
    /// FMI 3 `fmi3LogMessageCallback`.
    Fmi3(Option<Fmi3Logger>, *mut c_void),
}

fn c_string(s: &str) -> CString {
    CString::new(s.replace('\0', " ")).unwrap_or_default()
}

impl Logger {
    /// Sends `message` with `status` and `category` for instance `name`.
    pub fn log(&self, name: &CStr, status: c_int, category: &str, message: &str) {
        let category = c_string(category);
        let message = c_string(message);
        match *self {
            Self::Fmi2(Some(f), env) => {
                // SAFETY: `f` is the host's logger given at instantiation; every pointer
                // passed is a valid NUL-terminated string living across the call, and the
                // format is "%s" with exactly one string argument.
                unsafe {
                    f(
                        env,
                        name.as_ptr(),
                        status,
                        category.as_ptr(),
                        c"%s".as_ptr(),
                        message.as_ptr(),
                    );
                }
            }
            Self::Fmi3(Some(f), env) => {
                // SAFETY: as above; the FMI 3 logger takes the message itself.
                unsafe { f(env, status, category.as_ptr(), message.as_ptr()) }
            }
            _ => {}
        }
    }
}

/// An instance as the host holds it.
pub struct Wrapper {
    /// The version-independent instance.
    pub inst: Instance,
    /// Its name (for the FMI 2 logger and messages).
    pub name: CString,
    /// The host's logger.
    pub logger: Logger,
    /// Debug logging on (events are logged); warnings and errors are always logged.
    pub logging_on: bool,
    /// The texts last returned by a get-String call: their pointers stay valid until the
    /// next such call or the instance is freed (both standards).
    pub strings: Vec<CString>,
}

impl Wrapper {
    /// Get-String for both standards: each variable's text into `out`, as pointers into
    /// [`Wrapper::strings`].
    ///
    /// # Errors
    ///
    /// [`CallError::Instance`] when a variable is not a String or cannot be read now.
    pub fn get_strings(
        &mut self,
        vr: &[u32],
        out: &mut [*const c_char],
    ) -> Result<c_int, CallError> {
        let mut held = Vec::with_capacity(vr.len());
        for r in vr {
            held.push(c_string(self.inst.get_text(*r)?));
        }
        self.strings = held;
        for (o, s) in out.iter_mut().zip(&self.strings) {
            *o = s.as_ptr();
        }
        Ok(OK)
    }

    /// Set-String for both standards: each pointer a NUL-terminated UTF-8 text.
    ///
    /// # Safety
    ///
    /// Each non-null pointer of `vals` points to a NUL-terminated string.
    ///
    /// # Errors
    ///
    /// [`CallError`] for a NULL or non-UTF-8 text, or the instance's refusal.
    pub unsafe fn set_strings(
        &mut self,
        vr: &[u32],
        vals: &[*const c_char],
    ) -> Result<c_int, CallError> {
        for (&r, p) in vr.iter().zip(vals) {
            if p.is_null() {
                return Err(CallError::NullText(r));
            }
            // SAFETY: non-null, NUL-terminated per the contract.
            let text = unsafe { CStr::from_ptr(*p) }
                .to_str()
                .map_err(|source| CallError::TextNotUtf8 { vr: r, source })?;
            self.inst.set_text(r, text)?;
        }
        Ok(OK)
    }
    /// Logs `message` with `status` (category from the status).
    pub fn log(&self, status: c_int, message: &str) {
        let category = match status {
            OK => "logEvents",
            WARNING | DISCARD => "logStatusWarning",
            _ => "logStatusError",
        };
        if status != OK || self.logging_on {
            self.logger.log(&self.name, status, category, message);
        }
    }

    /// Logs an event when debug logging is on.
    pub fn event(&self, message: &str) {
        self.log(OK, message);
    }
}

/// The text of a panic payload.
pub fn panic_text(p: &(dyn std::any::Any + Send)) -> String {
    if let Some(s) = p.downcast_ref::<&str>() {
        (*s).to_string()
    } else if let Some(s) = p.downcast_ref::<String>() {
        s.clone()
    } else {
        "unknown panic".into()
    }
}

/// Runs `f` on the instance behind `ptr`: NULL gives Error; an `Err` or a panic is logged
/// as `"{function}: {message}"`, puts the instance into the error state and gives Error.
///
/// # Safety
///
/// `ptr` is NULL or a pointer returned by this library's instantiate and not yet freed.
pub unsafe fn call(
    ptr: *mut c_void,
    function: &str,
    f: impl FnOnce(&mut Wrapper) -> Result<c_int, CallError>,
) -> c_int {
    if ptr.is_null() {
        return ERROR;
    }
    // SAFETY: by the contract above, a non-null `ptr` is a live `Box<Wrapper>` that the host
    // does not use from another thread during the call (FMI: one thread per instance).
    let w = unsafe { &mut *ptr.cast::<Wrapper>() };
    let result = catch_unwind(AssertUnwindSafe(|| f(&mut *w)));
    let message = match result {
        Ok(Ok(status)) => return status,
        Ok(Err(e)) => e.to_string(),
        Err(p) => format!("internal error (please report): {}", panic_text(&*p)),
    };
    w.inst.fail();
    w.log(ERROR, &format!("{function}: {message}"));
    ERROR
}

/// `n` elements at `p` as a slice (empty when `n` is 0, whatever `p` is).
///
/// # Safety
///
/// When `n > 0`, `p` points to `n` readable elements.
pub unsafe fn slice<'a, T>(
    p: *const T,
    n: usize,
    what: &'static str,
) -> Result<&'a [T], CallError> {
    if n == 0 {
        return Ok(&[]);
    }
    if p.is_null() {
        return Err(CallError::NullArray { what, n });
    }
    // SAFETY: non-null and, by the caller's contract, `n` readable elements.
    Ok(unsafe { std::slice::from_raw_parts(p, n) })
}

/// `n` elements at `p` as a mutable slice.
///
/// # Safety
///
/// When `n > 0`, `p` points to `n` writable elements.
pub unsafe fn slice_mut<'a, T>(
    p: *mut T,
    n: usize,
    what: &'static str,
) -> Result<&'a mut [T], CallError> {
    if n == 0 {
        return Ok(&mut []);
    }
    if p.is_null() {
        return Err(CallError::NullArray { what, n });
    }
    // SAFETY: non-null and, by the caller's contract, `n` writable elements.
    Ok(unsafe { std::slice::from_raw_parts_mut(p, n) })
}

/// A C string argument, or [`CallError::Null`] / [`CallError::NotUtf8`] naming it.
///
/// # Safety
///
/// `p` is NULL or a NUL-terminated string.
pub unsafe fn c_str<'a>(p: *const c_char, what: &'static str) -> Result<&'a str, CallError> {
    if p.is_null() {
        return Err(CallError::Null(what));
    }
    // SAFETY: non-null and NUL-terminated by the caller's contract.
    unsafe { CStr::from_ptr(p) }
        .to_str()
        .map_err(|source| CallError::NotUtf8 { what, source })
}

/// Moves `state` into a new FMU-state handle, or over the one `*slot` already holds.
///
/// # Safety
///
/// `*slot` is NULL or a handle from this function not yet freed.
pub unsafe fn store_state(slot: *mut *mut c_void, state: Instance) -> Result<(), CallError> {
    if slot.is_null() {
        return Err(CallError::NullStateSlot);
    }
    // SAFETY: `slot` is non-null and writable by the FMI contract.
    let current = unsafe { *slot };
    if current.is_null() {
        // SAFETY: as above.
        unsafe { *slot = Box::into_raw(Box::new(state)).cast() };
    } else {
        // SAFETY: a non-null handle is a live `Box<Instance>` made here.
        unsafe { *current.cast::<Instance>() = state };
    }
    Ok(())
}

/// The instance state behind an FMU-state handle.
///
/// # Safety
///
/// `state` is NULL or a live handle from [`store_state`].
pub unsafe fn load_state<'a>(state: *const c_void) -> Result<&'a Instance, CallError> {
    if state.is_null() {
        return Err(CallError::NullState);
    }
    // SAFETY: a non-null handle is a live `Box<Instance>` made by `store_state`.
    Ok(unsafe { &*state.cast::<Instance>() })
}

/// Frees an FMU-state handle and sets `*slot` to NULL (NULL handles are fine).
///
/// # Safety
///
/// `slot` is NULL or points to NULL or a live handle from [`store_state`].
pub unsafe fn free_state(slot: *mut *mut c_void) {
    if slot.is_null() {
        return;
    }
    // SAFETY: `slot` is non-null and readable/writable.
    let p = unsafe { *slot };
    if !p.is_null() {
        // SAFETY: a live `Box<Instance>` made by `store_state`, freed once: the slot is cleared.
        drop(unsafe { Box::from_raw(p.cast::<Instance>()) });
        // SAFETY: as above.
        unsafe { *slot = std::ptr::null_mut() };
    }
}

/// Copies a model's state into another instance of the same model.
///
/// # Errors
///
/// [`CallError::OtherModel`] for a state of the other model.
pub fn restore(w: &mut Wrapper, s: &Instance) -> Result<(), CallError> {
    if s.model != w.inst.model {
        return Err(CallError::OtherModel);
    }
    w.inst = s.clone();
    Ok(())
}
