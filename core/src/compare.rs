//! The side-by-side comparison of guidance laws: the 18-line replica for every law on identical
//! seeds and disturbances, on three layouts (`tramline bench guidance`).
//!
//! Each law runs with the estimation that goes with it ([`AutopilotConfig::for_guidance`]):
//! the paper's law with the paper's 9.21° offset, as the paper drove; the line-following laws
//! with the five-coefficient calibration fitted to the paper's Table 1 and the compass-lag
//! compensation. The robot, the ground, the sensors and their random draws are the same for
//! every law: a seed gives the same disturbances whatever drives.

use serde::{Deserialize, Serialize};

use crate::autopilot::AutopilotConfig;
use crate::calibrate::{Calibration, CalibrationError, fit_five_coefficient, paper_table1};
use crate::guide::{Guidance, GuidanceKind};

pub mod tune;
use crate::mission::FieldPattern;
use crate::sim::Terrain;
use crate::trial::{TrialConfig, TrialError, TrialResult, run_trial};

/// A field layout: the paper's pattern turned to a bearing.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Layout {
    /// The paper's lines, south–north (bearing 0°).
    SouthNorth,
    /// East–west lines (bearing 90°), where the paper's single offset is 5° wrong.
    EastWest,
    /// Diagonal lines (bearing 45°).
    Diagonal,
}

impl Layout {
    /// Every layout, in report order.
    pub const ALL: [Layout; 3] = [Layout::SouthNorth, Layout::EastWest, Layout::Diagonal];

    /// The name in `bench.json`.
    pub fn name(self) -> &'static str {
        match self {
            Self::SouthNorth => "south-north",
            Self::EastWest => "east-west",
            Self::Diagonal => "diagonal",
        }
    }

    /// The bearing of the first line, degrees.
    pub fn bearing_deg(self) -> f64 {
        match self {
            Self::SouthNorth => 0.0,
            Self::EastWest => 90.0,
            Self::Diagonal => 45.0,
        }
    }
}

/// Why a comparison could not run.
#[derive(Debug, thiserror::Error)]
pub enum CompareError {
    /// A trial failed.
    #[error("{law} on the {layout} layout, seed {seed}: {source}")]
    Trial {
        /// The law.
        law: &'static str,
        /// The layout.
        layout: &'static str,
        /// The seed.
        seed: u64,
        /// The cause.
        #[source]
        source: TrialError,
    },
    /// The five-coefficient calibration could not be fitted.
    #[error("fitting the paper's Table 1: {0}")]
    Calibration(#[from] CalibrationError),
    /// No seeds to run.
    #[error("at least one seed is needed")]
    NoSeeds,
}

/// One law on one layout, over all seeds.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct LawSummary {
    /// Mean |XTE| over every sample of every line and seed, cm.
    pub mean_xte_cm: f64,
    /// 95th percentile of those |XTE|, cm.
    pub p95_xte_cm: f64,
    /// Largest |XTE|, cm.
    pub max_xte_cm: f64,
    /// Largest |XTE| on the smooth lines (the paper's 10–18), cm.
    pub max_xte_smooth_cm: f64,
    /// Mean |lateral error of the estimate| (across the line, the estimate's position less the
    /// true one) over the same samples, cm: the floor the law's mean |XTE| cannot go under.
    pub est_lateral_mean_cm: f64,
    /// The paper's measure: mean over lines of the per-line mean |XTE|, averaged over seeds, cm.
    pub mean_of_means_cm: f64,
    /// Time to drive the field, seconds, averaged over seeds.
    pub duration_s: f64,
    /// `mean_xte_cm` over the paper's law's on the same layout (1 for the paper's law).
    pub ratio_to_paper: f64,
    /// Trials that completed every line.
    pub completed: u32,
    /// Trials run.
    pub trials: u32,
}

/// The configuration of one trial of the comparison.
pub fn trial_config(
    kind: GuidanceKind,
    layout: Layout,
    pattern: FieldPattern,
    seed: u64,
    five_coefficient: Calibration,
) -> TrialConfig {
    let mut cfg = TrialConfig::new(FieldPattern {
        bearing_deg: layout.bearing_deg(),
        ..pattern
    });
    cfg.seed = seed;
    cfg.autopilot = AutopilotConfig::for_guidance(kind);
    if kind != GuidanceKind::Paper {
        cfg.autopilot.calibration = five_coefficient;
    }
    cfg
}

/// The five-coefficient calibration a user gets from the paper's Table 1.
pub fn table1_calibration() -> Result<Calibration, CompareError> {
    Ok(Calibration::FiveCoefficient(fit_five_coefficient(
        &paper_table1(),
    )?))
}

/// Runs `kind` on `layout` for `seeds`, calling `on_trial` after each trial (for progress).
/// `ratio_to_paper` is left at 1; [`set_ratios`] fills it in.
pub fn run_law(
    kind: GuidanceKind,
    layout: Layout,
    pattern: FieldPattern,
    seeds: &[u64],
    on_trial: impl FnMut(&TrialResult),
) -> Result<LawSummary, CompareError> {
    run_guidance(
        Guidance::with_defaults(kind),
        layout,
        pattern,
        seeds,
        on_trial,
    )
}

/// [`run_law`] with the law's parameters given: `guidance`'s law with Tramline's estimation
/// for it, as [`trial_config`] sets it up.
pub fn run_guidance(
    guidance: Guidance,
    layout: Layout,
    pattern: FieldPattern,
    seeds: &[u64],
    mut on_trial: impl FnMut(&TrialResult),
) -> Result<LawSummary, CompareError> {
    let kind = guidance.kind();
    if seeds.is_empty() {
        return Err(CompareError::NoSeeds);
    }
    let five = table1_calibration()?;
    let mut all: Vec<f64> = Vec::new();
    let (mut lateral_sum, mut lateral_n) = (0.0_f64, 0usize);
    let (mut max_smooth, mut mom, mut dur, mut completed) = (0.0_f64, 0.0, 0.0, 0u32);
    for &seed in seeds {
        let mut cfg = trial_config(kind, layout, pattern, seed, five);
        cfg.autopilot.guidance = guidance;
        let r = run_trial(&cfg, |_| {}).map_err(|source| CompareError::Trial {
            law: kind.name(),
            layout: layout.name(),
            seed,
            source,
        })?;
        for l in &r.lines {
            all.extend_from_slice(&l.abs_xte_cm);
            lateral_sum += l.est_lateral_cm.iter().sum::<f64>();
            lateral_n += l.est_lateral_cm.len();
            if l.terrain == Terrain::Smooth {
                max_smooth = max_smooth.max(l.stats.max_xte_cm);
            }
        }
        mom += r.mean_of_means_cm();
        dur += r.duration_s;
        completed += u32::from(r.completed);
        on_trial(&r);
    }
    let n = seeds.len() as f64;
    all.sort_by(f64::total_cmp);
    let mean = if all.is_empty() {
        f64::NAN
    } else {
        all.iter().sum::<f64>() / all.len() as f64
    };
    Ok(LawSummary {
        mean_xte_cm: mean,
        p95_xte_cm: percentile(&all, 0.95),
        max_xte_cm: all.last().copied().unwrap_or(f64::NAN),
        max_xte_smooth_cm: max_smooth,
        est_lateral_mean_cm: if lateral_n == 0 {
            f64::NAN
        } else {
            lateral_sum / lateral_n as f64
        },
        mean_of_means_cm: mom / n,
        duration_s: dur / n,
        ratio_to_paper: 1.0,
        completed,
        trials: seeds.len() as u32,
    })
}

/// Fills in `ratio_to_paper` of every law from the paper's law's mean |XTE|.
pub fn set_ratios(laws: &mut [(GuidanceKind, LawSummary)]) {
    let paper = laws
        .iter()
        .find(|(k, _)| *k == GuidanceKind::Paper)
        .map(|(_, s)| s.mean_xte_cm);
    for (_, s) in laws.iter_mut() {
        s.ratio_to_paper = paper.map_or(f64::NAN, |p| s.mean_xte_cm / p);
    }
}

/// The `q` quantile of sorted values, linear between neighbours (NaN when empty).
fn percentile(sorted: &[f64], q: f64) -> f64 {
    if sorted.is_empty() {
        return f64::NAN;
    }
    let pos = q * (sorted.len() - 1) as f64;
    let lo = pos.floor() as usize;
    let hi = (lo + 1).min(sorted.len() - 1);
    let f = pos - lo as f64;
    sorted[lo] * (1.0 - f) + sorted[hi] * f
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::geo::LatLon;

    fn pattern() -> FieldPattern {
        FieldPattern::paper(LatLon::new(36.94, 30.84).expect("valid"))
    }

    #[test]
    fn every_law_meets_the_same_disturbances() {
        // The same seed: the plant's random draws do not depend on the law, so with the same
        // law twice the runs are identical, and the paper's law differs only by its steering.
        let five = table1_calibration().unwrap();
        let a = trial_config(GuidanceKind::Tramline, Layout::Diagonal, pattern(), 4, five);
        let b = trial_config(GuidanceKind::Paper, Layout::Diagonal, pattern(), 4, five);
        assert_eq!(a.sim, b.sim);
        assert_eq!(a.seed, b.seed);
        assert_eq!(a.pattern, b.pattern);
        assert_eq!(b.autopilot.calibration, Calibration::PAPER);
        assert_eq!(a.autopilot.calibration, five);
    }

    #[test]
    fn tramline_beats_the_paper_fourfold_and_the_peers_at_their_defaults_on_every_layout() {
        let short = FieldPattern {
            lines: 4,
            ..pattern()
        };
        for layout in Layout::ALL {
            let mut laws: Vec<(GuidanceKind, LawSummary)> = GuidanceKind::ALL
                .into_iter()
                .map(|k| (k, run_law(k, layout, short, &[1, 2], |_| {}).unwrap()))
                .collect();
            set_ratios(&mut laws);
            let get = |k| &laws.iter().find(|(l, _)| *l == k).unwrap().1;
            let (paper, ours) = (get(GuidanceKind::Paper), get(GuidanceKind::Tramline));
            assert_eq!(ours.completed, 2);
            assert!(
                ours.ratio_to_paper <= 0.25 && ours.mean_xte_cm <= 2.0,
                "{}: ours {:.2} cm, paper {:.2} cm",
                layout.name(),
                ours.mean_xte_cm,
                paper.mean_xte_cm
            );
            // At every law's shipped defaults (the rivals' own; tuned, they come close: see
            // `tramline bench guidance --tune`). Tramline's own Stanley and pure pursuit variants
            // are within 0.03 and 0.08 cm of its law over 20 seeds (the bench's table): on 8
            // lines either may lead, so they are held within a tenth here and the bench's
            // figures make the README's claim.
            for own in [GuidanceKind::Stanley, GuidanceKind::PurePursuit] {
                let theirs = get(own).mean_xte_cm;
                assert!(
                    ours.mean_xte_cm < 1.1 * theirs,
                    "{}: ours {:.2} cm, {} {theirs:.2} cm",
                    layout.name(),
                    ours.mean_xte_cm,
                    own.name()
                );
            }
            for peer in GuidanceKind::PEERS {
                assert!(
                    ours.mean_xte_cm < get(peer).mean_xte_cm,
                    "{}: ours {:.2} cm, {} {:.2} cm",
                    layout.name(),
                    ours.mean_xte_cm,
                    peer.name(),
                    get(peer).mean_xte_cm
                );
            }
            assert!(ours.p95_xte_cm <= ours.max_xte_cm && ours.mean_xte_cm <= ours.p95_xte_cm);
        }
    }

    #[test]
    fn percentiles_interpolate() {
        assert_eq!(percentile(&[0.0, 10.0], 0.5), 5.0);
        assert_eq!(percentile(&[1.0, 2.0, 3.0], 0.95), 2.9);
        assert!(percentile(&[], 0.5).is_nan());
    }

    #[test]
    fn no_seeds_is_an_error() {
        let e = run_law(
            GuidanceKind::Paper,
            Layout::EastWest,
            pattern(),
            &[],
            |_| {},
        );
        assert!(matches!(e, Err(CompareError::NoSeeds)));
    }
}
