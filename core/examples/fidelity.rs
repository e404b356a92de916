//! Why the replica shows more XTE than the paper: the field trial rerun with one assumption
//! taken away at a time, over several seeds. The README's fidelity section quotes this table.
//!
//! ```sh
//! cargo run --release -p tramline-core --example fidelity
//! ```

use tramline_core::autopilot::AutopilotConfig;
use tramline_core::calibrate::Calibration;
use tramline_core::geo::LatLon;
use tramline_core::guide::{AngularCorrection, AngularCorrectionParams, Guidance};
use tramline_core::mission::FieldPattern;
use tramline_core::sim::TerrainProfile;
use tramline_core::trial::{TrialConfig, run_trial};

const SEEDS: u64 = 5;

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let home = LatLon::new(36.94, 30.84)?;
    let base = TrialConfig::new(FieldPattern::paper(home));

    let no_mismatch = |mut c: TrialConfig| {
        c.sim.robot.left_gain = 1.0;
        c.sim.robot.right_gain = 1.0;
        c
    };
    let flat = |mut c: TrialConfig| {
        c.sim.terrain.rough = TerrainProfile::FLAT;
        c.sim.terrain.smooth = TerrainProfile::FLAT;
        c
    };
    let ideal_compass = |mut c: TrialConfig| {
        c.sim.compass.noise_sigma_deg = 0.0;
        c.sim.compass.warning_rate_per_s = 0.0;
        c.autopilot.calibration = Calibration::FiveCoefficient(c.sim.compass.deviation);
        c
    };
    let law = |deadband_deg: f64, arrival_radius_m: f64| {
        move |mut c: TrialConfig| -> Result<TrialConfig, Box<dyn std::error::Error>> {
            let params = AngularCorrectionParams {
                deadband_deg,
                arrival_radius_m,
                ..AngularCorrectionParams::default()
            };
            c.autopilot = AutopilotConfig {
                guidance: Guidance::Paper(AngularCorrection::new(params)?),
                ..c.autopilot
            };
            Ok(c)
        }
    };

    let variants: Vec<(&str, TrialConfig)> = vec![
        (
            "as shipped (paper law, 9.21° offset, models' defaults)",
            base.clone(),
        ),
        ("no left/right gain mismatch", no_mismatch(base.clone())),
        ("  … and flat ground", flat(no_mismatch(base.clone()))),
        (
            "  … and an ideal, perfectly calibrated compass",
            ideal_compass(flat(no_mismatch(base.clone()))),
        ),
        (
            "  … and arrival radius 5 cm instead of 20 cm",
            law(3.0, 0.05)(ideal_compass(flat(no_mismatch(base.clone()))))?,
        ),
        (
            "arrival radius 5 cm (everything else shipped)",
            law(3.0, 0.05)(base.clone())?,
        ),
        (
            "deadband 1° (everything else shipped)",
            law(1.0, 0.2)(base.clone())?,
        ),
        (
            "deadband 1°, arrival radius 5 cm",
            law(1.0, 0.05)(base.clone())?,
        ),
        ("east–west lines (bearing 90°)", {
            let mut c = base.clone();
            c.pattern.bearing_deg = 90.0;
            c
        }),
        ("east–west lines, five-coefficient calibration", {
            let mut c = base.clone();
            c.pattern.bearing_deg = 90.0;
            c.autopilot.calibration = Calibration::FiveCoefficient(c.sim.compass.deviation);
            c
        }),
    ];

    println!(
        "{:<56} {:>14} {:>12} {:>10}",
        "variant (18 lines × 30 m, seeds 1–5)", "mean of means", "max XTE", "lines"
    );
    println!(
        "{:<56} {:>14} {:>12} {:>10}",
        "the paper", "4.14 cm", "—", "18"
    );
    for (name, cfg) in variants {
        let (mut mean, mut max, mut lines) = (0.0, 0.0_f64, 0usize);
        for seed in 1..=SEEDS {
            let r = run_trial(
                &TrialConfig {
                    seed,
                    ..cfg.clone()
                },
                |_| {},
            )?;
            mean += r.mean_of_means_cm() / SEEDS as f64;
            max = max.max(r.max_xte_cm());
            lines += r.lines.len();
        }
        println!(
            "{name:<56} {:>11.2} cm {:>9.1} cm {:>10}",
            mean,
            max,
            format!("{}/{}", lines, 18 * SEEDS)
        );
    }
    Ok(())
}
