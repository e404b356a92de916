//! Arbitrary call sequences on the FMU's exported C functions, in-process: FMI 2 and FMI 3,
//! both models, random values (NaN and infinities among them), wrong value references, wrong
//! order, FMU states saved, restored, serialised and deserialised from arbitrary bytes.
//!
//! The sequence keeps to the C contract a host must keep (live pointers, arrays as long as
//! their counts, no use after free); within it, anything goes. A panic anywhere, even one the
//! FMU's `catch_unwind` would turn into `fmi2Error`, is a crash here: libfuzzer's panic hook
//! aborts.
#![no_main]

use std::ffi::{CStr, c_char, c_int, c_void};
use std::ptr::{null, null_mut};

use libfuzzer_sys::fuzz_target;
use tramline_fmu::fmi2::{self, CallbackFunctions};
use tramline_fmu::fmi3;
use tramline_fmu::model::Model;

/// The bytes of the input, read as the sequence goes; zeros once they run out.
struct Input<'a>(&'a [u8]);

impl Input<'_> {
    fn u8(&mut self) -> u8 {
        match self.0.split_first() {
            Some((&b, rest)) => {
                self.0 = rest;
                b
            }
            None => 0,
        }
    }
    fn bool(&mut self) -> bool {
        self.u8() & 1 == 1
    }
    fn u32(&mut self) -> u32 {
        u32::from_le_bytes([self.u8(), self.u8(), self.u8(), self.u8()])
    }
    /// A value reference: mostly small (real ones and just past them), sometimes any u32.
    fn vr(&mut self) -> u32 {
        match self.u8() {
            0..=239 => u32::from(self.u8() % 64),
            240..=247 => u32::MAX,
            _ => self.u32(),
        }
    }
    /// A double: special values often, otherwise any bit pattern or a plausible magnitude.
    fn f64(&mut self) -> f64 {
        const SPECIAL: [f64; 12] = [
            0.0,
            -0.0,
            1.0,
            -1.0,
            0.1,
            1e-9,
            1e300,
            -1e300,
            f64::NAN,
            f64::INFINITY,
            f64::NEG_INFINITY,
            f64::MIN_POSITIVE,
        ];
        match self.u8() % 4 {
            0 => SPECIAL[usize::from(self.u8()) % SPECIAL.len()],
            1 => f64::from_bits(u64::from(self.u32()) << 32 | u64::from(self.u32())),
            _ => f64::from(self.u8() as i8) * 0.05,
        }
    }
    fn len(&mut self) -> usize {
        usize::from(self.u8() % 8)
    }
    fn bytes(&mut self, n: usize) -> Vec<u8> {
        (0..n).map(|_| self.u8()).collect()
    }
    fn is_empty(&self) -> bool {
        self.0.is_empty()
    }
}

/// The FMI 3 logger: reads the strings it is given (ASan checks they are valid).
unsafe extern "C" fn log3(
    env: *mut c_void,
    _status: c_int,
    cat: *const c_char,
    msg: *const c_char,
) {
    // SAFETY: the FMU passes NUL-terminated strings living across the call.
    let n = unsafe { CStr::from_ptr(cat).to_bytes().len() + CStr::from_ptr(msg).to_bytes().len() };
    // SAFETY: `env` is the `usize` counter given at instantiation.
    unsafe { *env.cast::<usize>() += n };
}

enum Version {
    Two,
    Three,
}

/// A live instance and the FMU states saved from it.
struct Live {
    version: Version,
    ptr: *mut c_void,
    states: Vec<*mut c_void>,
}

const MAX_LIVE: usize = 3;
const MAX_CALLS: usize = 400;

fn token(i: &mut Input) -> std::ffi::CString {
    let s = match i.u8() % 4 {
        0 | 1 => Model::Controller.guid(),
        2 => Model::Plant.guid(),
        _ => "{not-a-guid}".into(),
    };
    std::ffi::CString::new(s).expect("no NUL in a GUID")
}

fuzz_target!(|data: &[u8]| {
    let mut i = Input(data);
    let mut live: Vec<Live> = Vec::new();
    let mut logged = 0usize;
    let env = (&raw mut logged).cast::<c_void>();
    let callbacks = CallbackFunctions {
        logger: None,
        allocate_memory: None,
        free_memory: None,
        step_finished: None,
        component_environment: null_mut(),
    };
    for _ in 0..MAX_CALLS {
        if i.is_empty() {
            break;
        }
        let op = i.u8();
        if live.is_empty() || op % 16 == 0 {
            if live.len() < MAX_LIVE {
                let tok = token(&mut i);
                let name = c"fuzz";
                let two = i.bool();
                // SAFETY: valid strings and a callback struct that outlives the instance.
                let ptr = unsafe {
                    if two {
                        let kind = c_int::from(i.u8() % 3);
                        let log = c_int::from(i.bool());
                        fmi2::fmi2Instantiate(
                            name.as_ptr(),
                            kind,
                            tok.as_ptr(),
                            null(),
                            &callbacks,
                            0,
                            log,
                        )
                    } else {
                        let (log, events) = (i.bool(), i.u8() % 8 == 0);
                        fmi3::fmi3InstantiateCoSimulation(
                            name.as_ptr(),
                            tok.as_ptr(),
                            null(),
                            false,
                            log,
                            events,
                            false,
                            null(),
                            0,
                            env,
                            Some(log3),
                            None,
                        )
                    }
                };
                if !ptr.is_null() {
                    let version = if two { Version::Two } else { Version::Three };
                    live.push(Live {
                        version,
                        ptr,
                        states: Vec::new(),
                    });
                }
            }
            continue;
        }
        let k = usize::from(i.u8()) % live.len();
        if op % 16 == 1 {
            let l = live.swap_remove(k);
            free(l);
            continue;
        }
        // SAFETY: `live[k]` is a live instance of its version; every array passed below is
        // as long as the count passed with it.
        unsafe {
            match live[k].version {
                Version::Two => call2(&mut live[k], op, &mut i),
                Version::Three => call3(&mut live[k], op, &mut i),
            }
        }
    }
    for l in live {
        free(l);
    }
});

/// Frees `l`'s states, then `l`.
fn free(mut l: Live) {
    // SAFETY: a live instance and states made by it, each freed once.
    unsafe {
        match l.version {
            Version::Two => {
                for s in &mut l.states {
                    assert_eq!(fmi2::fmi2FreeFMUstate(l.ptr, s), 0);
                }
                fmi2::fmi2FreeInstance(l.ptr);
            }
            Version::Three => {
                for s in &mut l.states {
                    assert_eq!(fmi3::fmi3FreeFMUState(l.ptr, s), 0);
                }
                fmi3::fmi3FreeInstance(l.ptr);
            }
        }
    }
}

/// A state of `l`'s to pass (NULL when it has none).
fn pick_state(l: &Live, i: &mut Input) -> *mut c_void {
    if l.states.is_empty() {
        null_mut()
    } else {
        l.states[usize::from(i.u8()) % l.states.len()]
    }
}

const MAX_STATES: usize = 4;

/// One FMI 2 call on `l`.
///
/// # Safety
///
/// `l.ptr` is a live FMI 2 instance.
unsafe fn call2(l: &mut Live, op: u8, i: &mut Input) {
    let c = l.ptr;
    // SAFETY: per the contract; arrays are built with the lengths passed.
    unsafe {
        match op % 16 {
            2 => {
                fmi2::fmi2SetupExperiment(
                    c,
                    i.bool().into(),
                    i.f64(),
                    i.f64(),
                    i.bool().into(),
                    i.f64(),
                );
            }
            3 => {
                fmi2::fmi2EnterInitializationMode(c);
            }
            4 => {
                fmi2::fmi2ExitInitializationMode(c);
            }
            5 => {
                let n = i.len();
                let vr: Vec<u32> = (0..n).map(|_| i.vr()).collect();
                match i.u8() % 3 {
                    0 => {
                        let v: Vec<f64> = (0..n).map(|_| i.f64()).collect();
                        fmi2::fmi2SetReal(c, vr.as_ptr(), n, v.as_ptr());
                    }
                    1 => {
                        let v: Vec<c_int> = (0..n).map(|_| i.u32() as c_int).collect();
                        fmi2::fmi2SetInteger(c, vr.as_ptr(), n, v.as_ptr());
                    }
                    _ => {
                        let v: Vec<c_int> = (0..n).map(|_| c_int::from(i.u8()) - 1).collect();
                        fmi2::fmi2SetBoolean(c, vr.as_ptr(), n, v.as_ptr());
                    }
                }
            }
            6 => {
                let n = i.len();
                let vr: Vec<u32> = (0..n).map(|_| i.vr()).collect();
                match i.u8() % 3 {
                    0 => {
                        let mut v = vec![0.0; n];
                        fmi2::fmi2GetReal(c, vr.as_ptr(), n, v.as_mut_ptr());
                    }
                    1 => {
                        let mut v = vec![0; n];
                        fmi2::fmi2GetInteger(c, vr.as_ptr(), n, v.as_mut_ptr());
                    }
                    _ => {
                        let mut v = vec![0; n];
                        fmi2::fmi2GetBoolean(c, vr.as_ptr(), n, v.as_mut_ptr());
                    }
                }
            }
            7 | 8 => {
                fmi2::fmi2DoStep(c, i.f64(), i.f64(), i.bool().into());
            }
            9 => {
                fmi2::fmi2Reset(c);
            }
            10 => {
                fmi2::fmi2Terminate(c);
            }
            11 => {
                if l.states.len() < MAX_STATES || i.bool() {
                    let mut s = if i.bool() {
                        pick_state(l, i)
                    } else {
                        null_mut()
                    };
                    let fresh = s.is_null();
                    if fmi2::fmi2GetFMUstate(c, &mut s) == 0 && fresh && !s.is_null() {
                        l.states.push(s);
                    }
                }
            }
            12 => {
                fmi2::fmi2SetFMUstate(c, pick_state(l, i));
            }
            13 => {
                // Serialise a state and read it back; the copy is a new state.
                let s = pick_state(l, i);
                let mut size = 0usize;
                if fmi2::fmi2SerializedFMUstateSize(c, s, &mut size) == 0 {
                    let mut buf = vec![0u8; size];
                    assert_eq!(fmi2::fmi2SerializeFMUstate(c, s, buf.as_mut_ptr(), size), 0);
                    if l.states.len() < MAX_STATES {
                        let mut copy = null_mut();
                        assert_eq!(
                            fmi2::fmi2DeSerializeFMUstate(c, buf.as_ptr(), size, &mut copy),
                            0
                        );
                        l.states.push(copy);
                    }
                }
            }
            14 => {
                // Arbitrary bytes as a serialised state.
                if l.states.len() < MAX_STATES {
                    let n = usize::from(i.u8());
                    let bytes = i.bytes(n);
                    let mut copy = null_mut();
                    if fmi2::fmi2DeSerializeFMUstate(c, bytes.as_ptr(), n, &mut copy) == 0 {
                        l.states.push(copy);
                    }
                }
            }
            _ => {
                let mut status = 0;
                fmi2::fmi2GetStatus(c, c_int::from(i.u8() % 6), &mut status);
                let mut r = 0.0;
                fmi2::fmi2GetRealStatus(c, c_int::from(i.u8() % 6), &mut r);
                fmi2::fmi2SetDebugLogging(c, i.bool().into(), 0, null());
                fmi2::fmi2CancelStep(c);
            }
        }
    }
}

/// One FMI 3 call on `l`.
///
/// # Safety
///
/// `l.ptr` is a live FMI 3 instance.
unsafe fn call3(l: &mut Live, op: u8, i: &mut Input) {
    let c = l.ptr;
    // SAFETY: per the contract; arrays are built with the lengths passed.
    unsafe {
        match op % 16 {
            2 | 3 => {
                fmi3::fmi3EnterInitializationMode(c, i.bool(), i.f64(), i.f64(), i.bool(), i.f64());
            }
            4 => {
                fmi3::fmi3ExitInitializationMode(c);
            }
            5 => {
                let n = i.len();
                // Counts that disagree sometimes (the FMU must refuse, not read past).
                let nv = if i.u8() % 8 == 0 { i.len().min(n) } else { n };
                let vr: Vec<u32> = (0..n).map(|_| i.vr()).collect();
                match i.u8() % 3 {
                    0 => {
                        let v: Vec<f64> = (0..nv).map(|_| i.f64()).collect();
                        fmi3::fmi3SetFloat64(c, vr.as_ptr(), n, v.as_ptr(), nv);
                    }
                    1 => {
                        let v: Vec<i32> = (0..nv).map(|_| i.u32() as i32).collect();
                        fmi3::fmi3SetInt32(c, vr.as_ptr(), n, v.as_ptr(), nv);
                    }
                    _ => {
                        let v: Vec<bool> = (0..nv).map(|_| i.bool()).collect();
                        fmi3::fmi3SetBoolean(c, vr.as_ptr(), n, v.as_ptr(), nv);
                    }
                }
            }
            6 => {
                let n = i.len();
                let nv = if i.u8() % 8 == 0 { i.len().min(n) } else { n };
                let vr: Vec<u32> = (0..n).map(|_| i.vr()).collect();
                match i.u8() % 3 {
                    0 => {
                        let mut v = vec![0.0; nv];
                        fmi3::fmi3GetFloat64(c, vr.as_ptr(), n, v.as_mut_ptr(), nv);
                    }
                    1 => {
                        let mut v = vec![0; nv];
                        fmi3::fmi3GetInt32(c, vr.as_ptr(), n, v.as_mut_ptr(), nv);
                    }
                    _ => {
                        let mut v = vec![false; nv];
                        fmi3::fmi3GetBoolean(c, vr.as_ptr(), n, v.as_mut_ptr(), nv);
                    }
                }
            }
            7 | 8 => {
                let (mut ev, mut term, mut early, mut last) = (false, false, false, 0.0);
                fmi3::fmi3DoStep(
                    c,
                    i.f64(),
                    i.f64(),
                    i.bool(),
                    &mut ev,
                    &mut term,
                    &mut early,
                    &mut last,
                );
            }
            9 => {
                fmi3::fmi3Reset(c);
            }
            10 => {
                fmi3::fmi3Terminate(c);
            }
            11 => {
                if l.states.len() < MAX_STATES || i.bool() {
                    let mut s = if i.bool() {
                        pick_state(l, i)
                    } else {
                        null_mut()
                    };
                    let fresh = s.is_null();
                    if fmi3::fmi3GetFMUState(c, &mut s) == 0 && fresh && !s.is_null() {
                        l.states.push(s);
                    }
                }
            }
            12 => {
                fmi3::fmi3SetFMUState(c, pick_state(l, i));
            }
            13 => {
                let s = pick_state(l, i);
                let mut size = 0usize;
                if fmi3::fmi3SerializedFMUStateSize(c, s, &mut size) == 0 {
                    let mut buf = vec![0u8; size];
                    assert_eq!(fmi3::fmi3SerializeFMUState(c, s, buf.as_mut_ptr(), size), 0);
                    if l.states.len() < MAX_STATES {
                        let mut copy = null_mut();
                        assert_eq!(
                            fmi3::fmi3DeserializeFMUState(c, buf.as_ptr(), size, &mut copy),
                            0
                        );
                        l.states.push(copy);
                    }
                }
            }
            14 => {
                if l.states.len() < MAX_STATES {
                    let n = usize::from(i.u8());
                    let bytes = i.bytes(n);
                    let mut copy = null_mut();
                    if fmi3::fmi3DeserializeFMUState(c, bytes.as_ptr(), n, &mut copy) == 0 {
                        l.states.push(copy);
                    }
                }
            }
            _ => {
                fmi3::fmi3SetDebugLogging(c, i.bool(), 0, null());
                let vr = [i.vr()];
                let mut b = [false];
                fmi3::fmi3GetClock(c, vr.as_ptr(), 1, b.as_mut_ptr());
            }
        }
    }
}
