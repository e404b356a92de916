//! `tramline calibrate --swing`: the compass swing (issue 8) on the simulated robot, fitted
//! and set beside the simulator's true deviation.

use anyhow::Result;
use serde::Serialize;
use tramline_core::calibrate::FiveCoefficient;
use tramline_core::swing::{SECTORS, SwingPattern, SwingSimConfig, simulate};

use super::{CalibrationReport, print_report, report};
use crate::cli::CalibrateArgs;
use tramline_bridge::error::InputError;

/// The output of `tramline calibrate --swing`: every key of `tramline calibrate FILE` (fitted
/// on the swing's stretches), and what the swing adds.
#[derive(Debug, Serialize)]
pub struct SwingReport {
    /// The calibration report of the swing's stretches, keys as `tramline calibrate FILE`.
    #[serde(flatten)]
    pub report: CalibrationReport,
    /// The seed of the simulated swing.
    pub seed: u64,
    /// The length of each leg, metres.
    pub leg_length_m: f64,
    /// Heading sectors (of 8) with at least one straight stretch.
    pub headings: usize,
    /// Stretches per sector, sector k centred on 45°·k.
    pub sector_counts: [usize; SECTORS],
    /// The simulator's true deviation.
    pub true_five_coefficient: FiveCoefficient,
    /// The largest difference between the fitted and the true deviation over the circle
    /// (every whole degree), degrees.
    pub model_error_max_deg: f64,
    /// True when every leg was driven.
    pub completed: bool,
    /// Simulated time of the swing, seconds.
    pub duration_s: f64,
}

/// `tramline calibrate --swing`.
pub fn main(a: &CalibrateArgs) -> Result<()> {
    if !a.leg_length.is_finite() {
        return Err(InputError::Arg(format!(
            "--leg-length: '{}' is not a finite number",
            a.leg_length
        ))
        .into());
    }
    let mut cfg = SwingSimConfig::new(a.seed)?;
    cfg.pattern = SwingPattern {
        leg_length_m: a.leg_length,
        ..cfg.pattern
    };
    let sim = simulate(&cfg)?;
    let r = report(&sim.samples, a.direction)?;
    let model_error_max_deg = (0..360)
        .map(|h| {
            let h = f64::from(h);
            (sim.fit.model.deviation_deg(h) - sim.truth.deviation_deg(h)).abs()
        })
        .fold(0.0, f64::max);
    let out = SwingReport {
        report: r,
        seed: a.seed,
        leg_length_m: cfg.pattern.leg_length_m,
        headings: sim.fit.headings,
        sector_counts: sim.fit.sector_counts,
        true_five_coefficient: sim.truth,
        model_error_max_deg,
        completed: sim.completed,
        duration_s: sim.duration_s,
    };
    if a.json {
        println!("{}", serde_json::to_string_pretty(&out)?);
        return Ok(());
    }
    println!(
        "{} straight stretches from a simulated compass swing (seed {}, 8 legs of {} m, {:.0} s), {} of 8 headings covered",
        out.report.samples, out.seed, out.leg_length_m, out.duration_s, out.headings
    );
    print_report(&out.report);
    let t = &out.true_five_coefficient;
    println!(
        "simulator's true  δ(θ) = {:+.3} {:+.3}·sinθ {:+.3}·cosθ {:+.3}·sin2θ {:+.3}·cos2θ  (degrees)",
        t.a_deg, t.b_deg, t.c_deg, t.d_deg, t.e_deg
    );
    println!(
        "fitted against true: at most {:.3}° apart over the circle",
        out.model_error_max_deg
    );
    Ok(())
}
