//! The whole 18-line field replica (about 12 minutes of robot time): plant at 100 Hz, autopilot
//! at 10 Hz, statistics. Target: at least 10 000× faster than real time.

use criterion::{Criterion, criterion_group, criterion_main};
use std::hint::black_box;
use tramline_core::geo::LatLon;
use tramline_core::mission::FieldPattern;
use tramline_core::trial::{TrialConfig, run_trial};

fn trial(c: &mut Criterion) {
    let home = LatLon::new(36.94, 30.84).expect("valid");
    let cfg = TrialConfig::new(FieldPattern::paper(home));
    let simulated = run_trial(&cfg, |_| {}).expect("runs").duration_s;
    println!("the replica simulates {simulated:.0} s of robot time");
    let mut g = c.benchmark_group("field replica");
    g.sample_size(20);
    g.bench_function("18 lines, paper law", |b| {
        b.iter(|| black_box(run_trial(black_box(&cfg), |_| {}).expect("runs")))
    });
    g.finish();
}

criterion_group!(benches, trial);
criterion_main!(benches);
