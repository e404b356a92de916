//! The flight log's cost (docs/flightlog.md). Targets: logging adds under 5 % to the 10 Hz
//! cycle (100 ms) and the writer sustains over 100 000 messages per second.
//!
//! - `flightlog/per cycle`: everything `tramline run` does for the log in one control tick —
//!   the replica's clone and step, the step's messages (input, output, fix, Map-panel fix,
//!   heading, estimate, pose, guidance), the command — into a live writer; each sample has a
//!   log of its own with room for all its messages, so none is dropped (criterion runs the
//!   cycles back to back, faster than the writer drains them; the 10 Hz loop does not).
//! - `flightlog/throughput`: 200 000 messages (a real step's output, about 700 bytes of JSON)
//!   through `LogHandle::log`, the channel and the writer thread into zstd chunks on disk,
//!   from opening the file to finishing it (index, sidecar, fsync) — the path `tramline run`
//!   takes, with its flush and fsync every 500 ms. 200 000 messages take seconds, so the
//!   fsyncs of opening and finishing weigh on the figure no more than they would on a run.
//! - `flightlog/throughput, a tick's mix`: the same for 20 000 ticks of a step's ten messages
//!   (input, output, fix, Map-panel fix, heading, estimate, its Map-panel fix, pose, guidance,
//!   command: 200 000 messages of 100–700 bytes).

use criterion::{Criterion, Throughput, criterion_group, criterion_main};
use std::hint::black_box;
use std::time::Duration;

use tramline_bridge::flightlog::writer::Naming;
use tramline_bridge::flightlog::{FlightLog, LogOptions, Topic, record_command, record_step};
use tramline_core::autopilot::AutopilotOutput;
use tramline_core::geo::{EnuFrame, LatLon};
use tramline_core::mission::FieldPattern;
use tramline_core::runner::{Directive, MissionRunner, RunnerInput};
use tramline_core::trial::{TrialConfig, initial_runner, run_trial};

fn inputs() -> (Vec<RunnerInput>, Vec<AutopilotOutput>, MissionRunner) {
    let home = LatLon::new(36.94, 30.84).expect("valid");
    let mut cfg = TrialConfig::new(FieldPattern::paper(home));
    cfg.pattern.lines = 2;
    let mut i = Vec::new();
    let mut o = Vec::new();
    run_trial(&cfg, |r| {
        i.push(RunnerInput {
            time_s: r.time_s,
            gps: Some(r.gps),
            compass: Some(r.compass),
            directive: Directive::Mission,
        });
        o.push(r.output);
    })
    .expect("the trial runs");
    let ap = initial_runner(&cfg).expect("ok");
    (i, o, ap)
}

fn bench(c: &mut Criterion) {
    let (ins, outs, ap) = inputs();
    let dir = tempfile::tempdir().expect("tempdir");
    let frame = EnuFrame::new(LatLon::new(36.94, 30.84).expect("valid")).expect("frame");
    let mut g = c.benchmark_group("flightlog");
    g.measurement_time(Duration::from_secs(5));
    {
        // Criterion runs the cycles back to back, faster than the writer drains them; a
        // 10 Hz loop does not. So each sample gets its own log with room for all its messages
        // (opening and finishing it untimed), and every message is written: none dropped.
        let mut k = 0usize;
        let mut replica = ap.clone();
        let mut file = 0u32;
        let (mut written, mut dropped) = (0u64, 0u64);
        g.bench_function("per cycle", |b| {
            b.iter_custom(|iters| {
                file += 1;
                let mut opts = LogOptions::new("bench", serde_json::json!({}));
                opts.queue = usize::try_from(iters).unwrap_or(usize::MAX / 16) * 10 + 1024;
                let path = dir.path().join(format!("cycle{file}.mcap"));
                let log = FlightLog::start(Naming::Single(path.clone()), opts).expect("log");
                let h = log.handle();
                let start = std::time::Instant::now();
                for _ in 0..iters {
                    let n = k % ins.len();
                    k += 1;
                    // The replica: a clone and a step, as the run loop's recorder does.
                    let mut r = black_box(&replica).clone();
                    let _ = r.step(&ins[n]);
                    if n == 0 {
                        replica = ap.clone();
                    }
                    let p = r.autopilot().filter().covariance_row_major();
                    record_step(&h, &frame, &ins[n], &outs[n], None, Some(&p));
                    record_command(&h, ins[n].time_s, &outs[n].wheels);
                }
                let t = start.elapsed();
                let s = log.finish().expect("finish");
                written += s.files.iter().map(|f| f.total).sum::<u64>();
                dropped += s.dropped;
                let _ = std::fs::remove_file(path);
                t
            });
        });
        println!("per cycle: {written} messages written, {dropped} dropped");
        assert_eq!(dropped, 0);
    }
    const N: u64 = 200_000;
    g.throughput(Throughput::Elements(N));
    g.sample_size(10);
    g.measurement_time(Duration::from_secs(20));
    let mut file = 0;
    g.bench_function("throughput", |b| {
        b.iter(|| {
            file += 1;
            let mut opts = LogOptions::new("bench", serde_json::json!({}));
            opts.queue = 1 << 20;
            let log = FlightLog::start(
                Naming::Single(dir.path().join(format!("t{file}.mcap"))),
                opts,
            )
            .expect("log");
            let h = log.handle();
            for i in 0..N {
                let o = &outs[i as usize % outs.len()];
                h.log(Topic::AutopilotOutput, o.time_s, o);
            }
            let s = log.finish().expect("finish");
            assert_eq!(s.dropped, 0);
            let _ = std::fs::remove_file(dir.path().join(format!("t{file}.mcap")));
        });
    });
    // The mix of a real tick: the ten messages of a step with an estimate.
    let ticks: Vec<usize> = (0..ins.len())
        .filter(|&i| outs[i].estimate.is_some())
        .cycle()
        .take((N / 10) as usize)
        .collect();
    g.bench_function("throughput, a tick's mix", |b| {
        b.iter(|| {
            file += 1;
            let mut opts = LogOptions::new("bench", serde_json::json!({}));
            opts.queue = 1 << 20;
            let path = dir.path().join(format!("m{file}.mcap"));
            let log = FlightLog::start(Naming::Single(path.clone()), opts).expect("log");
            let h = log.handle();
            let p = ap.autopilot().filter().covariance_row_major();
            for &n in &ticks {
                record_step(&h, &frame, &ins[n], &outs[n], None, Some(&p));
                record_command(&h, ins[n].time_s, &outs[n].wheels);
            }
            let s = log.finish().expect("finish");
            assert_eq!(s.dropped, 0);
            assert_eq!(s.files[0].total, N);
            let _ = std::fs::remove_file(path);
        });
    });
    g.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
