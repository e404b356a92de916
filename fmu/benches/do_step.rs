//! One controller `fmi2DoStep` through the C ABI (with the four `fmi2SetReal` inputs a master
//! sets before it): the cost an fmpy master pays per step, without Python. Target: < 2 µs.

use std::ffi::CString;
use std::hint::black_box;

use criterion::{Criterion, criterion_group, criterion_main};
use tramline_fmu::fmi2::{self, CallbackFunctions};
use tramline_fmu::model::Model;
use tramline_fmu::vars::{CONTROLLER, vr_of};

fn do_step(c: &mut Criterion) {
    let callbacks = CallbackFunctions {
        logger: None,
        allocate_memory: None,
        free_memory: None,
        step_finished: None,
        component_environment: std::ptr::null_mut(),
    };
    let name = CString::new("bench").unwrap_or_default();
    let guid = CString::new(Model::Controller.guid()).unwrap_or_default();
    let vr = |n: &str| vr_of(CONTROLLER, n).unwrap_or(u32::MAX);
    let inputs = [
        vr("gps_lat_deg"),
        vr("gps_lon_deg"),
        vr("compass_heading_deg"),
        vr("gps_reported_sigma_m"),
    ];
    // SAFETY: the arguments are valid for the duration of each call; the instance is freed
    // at the end and not used after.
    unsafe {
        let inst = fmi2::fmi2Instantiate(
            name.as_ptr(),
            1,
            guid.as_ptr(),
            std::ptr::null(),
            &callbacks,
            0,
            0,
        );
        assert!(!inst.is_null());
        assert_eq!(fmi2::fmi2SetupExperiment(inst, 0, 0.0, 0.0, 0, 0.0), 0);
        assert_eq!(fmi2::fmi2EnterInitializationMode(inst), 0);
        assert_eq!(fmi2::fmi2ExitInitializationMode(inst), 0);
        let mut t = 0.0;
        let mut k = 0u64;
        c.bench_function("controller fmi2SetReal(4 inputs) + fmi2DoStep", |b| {
            b.iter(|| {
                k += 1;
                // A slowly varying fix and heading, as a driving robot gives.
                let wobble = (k % 100) as f64 * 1e-8;
                let values = [36.94 + wobble, 30.84, 9.21 + wobble * 1e6, 0.018];
                let s = fmi2::fmi2SetReal(inst, inputs.as_ptr(), 4, values.as_ptr());
                let d = fmi2::fmi2DoStep(inst, t, 0.1, 1);
                t = (k as f64) * 0.1;
                black_box((s, d))
            })
        });
        fmi2::fmi2FreeInstance(inst);
    }
}

criterion_group!(benches, do_step);
criterion_main!(benches);
