//! One autopilot step (filter predict + GPS and compass updates + sequencer + guidance), the
//! path that runs at 10 Hz on the robot. Target: under 1 µs median.
//!
//! The inputs are the sensor samples of a real simulated field trial (recorded once, outside the
//! timing), so every step sees what the robot sees: turns, straight driving, arrivals, noise.
//! Each timed batch replays them in order from a fresh copy of the autopilot: the paper's
//! configuration, and Tramline's law with its estimation (the compass lag, the command latency
//! with the Smith predictor's look-ahead, the wheels' acceleration limit, the bias learner).

use criterion::{Criterion, criterion_group, criterion_main};
use std::hint::black_box;
use std::time::{Duration, Instant};
use tramline_core::autopilot::{Autopilot, AutopilotConfig, AutopilotInput};
use tramline_core::geo::LatLon;
use tramline_core::mission::FieldPattern;
use tramline_core::trial::{TrialConfig, run_trial};

fn step(c: &mut Criterion) {
    let home = LatLon::new(36.94, 30.84).expect("valid");
    let pattern = FieldPattern::paper(home);
    let cfg = TrialConfig::new(pattern);
    let mut inputs: Vec<AutopilotInput> = Vec::new();
    run_trial(&cfg, |r| {
        inputs.push(AutopilotInput {
            time_s: r.time_s,
            gps: Some(r.gps),
            compass: Some(r.compass),
        })
    })
    .expect("the trial runs");
    let mission = pattern.mission().expect("valid");
    println!("replaying {} recorded inputs", inputs.len());
    let configs = [
        (
            "autopilot step (filter + mission + guide)",
            AutopilotConfig::default(),
        ),
        (
            "autopilot step, tramline law (delays modelled)",
            AutopilotConfig::for_guidance(tramline_core::guide::GuidanceKind::Tramline),
        ),
    ];
    for (name, config) in configs {
        let fresh = Autopilot::new(config, mission.clone()).expect("ok");
        c.bench_function(name, |b| {
            b.iter_custom(|iters| {
                let mut total = Duration::ZERO;
                let mut done = 0;
                while done < iters {
                    let mut ap = fresh.clone();
                    let n = (iters - done).min(inputs.len() as u64) as usize;
                    let t0 = Instant::now();
                    for input in &inputs[..n] {
                        black_box(ap.step(black_box(input)));
                    }
                    total += t0.elapsed();
                    done += n as u64;
                }
                total
            })
        });
    }
}

criterion_group!(benches, step);
criterion_main!(benches);
