//! One autopilot step (filter predict + GPS and compass updates + sequencer + guidance), the
//! path that runs at 10 Hz on the robot. Target: under 1 µs median.

use criterion::{Criterion, criterion_group, criterion_main};
use std::hint::black_box;
use tramline_core::autopilot::{Autopilot, AutopilotConfig, AutopilotInput};
use tramline_core::geo::{En, LatLon};
use tramline_core::mission::FieldPattern;
use tramline_core::sensors::{CompassReading, FixQuality, GpsFix};

fn step(c: &mut Criterion) {
    let home = LatLon::new(36.94, 30.84).expect("valid");
    let mission = FieldPattern::paper(home).mission().expect("valid");
    let mut ap = Autopilot::new(AutopilotConfig::default(), mission).expect("valid");
    let frame = *ap.frame();
    let mut k: u64 = 0;
    let input = move |k: u64| {
        // The robot creeping north along line 1 with a little noise-like wobble.
        let t = k as f64 * 0.1;
        let north = (t * 1.08) % 25.0;
        let east = 0.02 * (t * 1.7).sin();
        AutopilotInput {
            time_s: t,
            gps: Some(GpsFix {
                position: frame.to_geodetic(En::new(east, north)),
                quality: FixQuality::RtkFixed,
                hdop: Some(0.8),
                sigma_m: None,
            }),
            compass: Some(CompassReading {
                heading_deg: 9.21 + 1.5 * (t * 0.9).sin(),
                valid: true,
            }),
        }
    };
    for _ in 0..50 {
        k += 1;
        ap.step(&input(k));
    }
    c.bench_function("autopilot step (filter + mission + guide)", |b| {
        b.iter(|| {
            k += 1;
            black_box(ap.step(black_box(&input(k))))
        })
    });
}

criterion_group!(benches, step);
criterion_main!(benches);
