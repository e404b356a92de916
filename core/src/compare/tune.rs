//! One tuning procedure for every line law (`tramline bench guidance --tune`): the same
//! search with the same budget of evaluations on tuning seeds, each law from its shipped
//! defaults; the paper's law is not tuned (it is the paper's).
//!
//! The search is a **compass search** (a derivative-free pattern search): each gain is moved
//! up and down by a step in a normalised coordinate (logarithmic for gains that must stay
//! positive, linear for those that may be zero, such as the integrals), a move is kept when it
//! lowers the objective, and the step halves after a sweep that improves nothing; below 1/256
//! it starts again at 1/4 from the best point, so that every law spends the whole budget. It
//! was chosen because it needs no gradient (the objective is a closed-loop simulation), it is
//! deterministic (the same seeds give the same gains), it respects each gain's range, and the
//! same procedure runs for every law. What differs per law is what it may move: the gains and
//! ranges of [`gains`] (each rival's own tunable gains, the virtual wheelbase of the laws that
//! steer an axle, and ranges that hold each rival's own sliders).
//! The objective is the mean |XTE| over the three layouts on the tuning seeds; a trial that
//! does not finish the field makes a candidate infinitely bad.

use crate::math::Portable as _;
use serde::{Deserialize, Serialize};

use super::{CompareError, Layout, run_guidance};
use crate::guide::{Guidance, GuidanceKind};
use crate::mission::FieldPattern;

/// One gain the tuner may move: its name (the parameter's field) and range.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Gain {
    /// The field, as in the law's parameters.
    pub name: &'static str,
    /// Smallest value.
    pub min: f64,
    /// Largest value.
    pub max: f64,
}

const fn gain(name: &'static str, min: f64, max: f64) -> Gain {
    Gain { name, min, max }
}

const PURE_PURSUIT: &[Gain] = &[
    gain("lookahead_min_m", 0.2, 5.0),
    gain("lookahead_time_s", 0.0, 5.0),
];
const STANLEY: &[Gain] = &[
    gain("gain_per_s", 0.05, 20.0),
    gain("heading_time_constant_s", 0.05, 5.0),
];
const TRAMLINE: &[Gain] = &[
    gain("return_length_m", 0.2, 5.0),
    gain("damping", 0.3, 5.0),
    gain("integral_gain_per_m3", 0.0, 5.0),
];
const AGOPENGPS_STANLEY: &[Gain] = &[
    gain("distance_gain", 0.05, 20.0),
    gain("heading_gain", 0.05, 5.0),
    gain("integral_gain", 0.0, 1.0),
    gain("wheelbase_m", 0.3, 3.0),
];
const AGOPENGPS_PURE_PURSUIT: &[Gain] =
    &[gain("hold_m", 0.5, 7.0), gain("integral_gain", 0.0, 1.0)];
const PYTHONROBOTICS_STANLEY: &[Gain] = &[gain("k", 0.05, 20.0), gain("wheelbase_m", 0.3, 3.0)];
const PYTHONROBOTICS_PURE_PURSUIT: &[Gain] = &[gain("lfc_m", 0.2, 5.0), gain("k_s", 0.0, 2.0)];
const ARDUPILOT_L1: &[Gain] = &[
    gain("period_s", 1.0, 20.0),
    gain("damping", 0.6, 1.0),
    gain("l1_min_m", 0.1, 3.0),
    gain("xtrack_i", 0.0, 0.1),
];

/// The gains the tuner moves for `kind` (none for the paper's law), with the ranges it may
/// search: wide enough to hold each rival's own slider or default range and more.
pub fn gains(kind: GuidanceKind) -> &'static [Gain] {
    match kind {
        GuidanceKind::Paper => &[],
        GuidanceKind::PurePursuit => PURE_PURSUIT,
        GuidanceKind::Stanley => STANLEY,
        GuidanceKind::Tramline => TRAMLINE,
        GuidanceKind::AgOpenGpsStanley => AGOPENGPS_STANLEY,
        GuidanceKind::AgOpenGpsPurePursuit => AGOPENGPS_PURE_PURSUIT,
        GuidanceKind::PythonRoboticsStanley => PYTHONROBOTICS_STANLEY,
        GuidanceKind::PythonRoboticsPurePursuit => PYTHONROBOTICS_PURE_PURSUIT,
        GuidanceKind::ArduPilotL1 => ARDUPILOT_L1,
    }
}

/// The field `name` of `g`'s parameters.
fn field<'a>(g: &'a mut Guidance, name: &str) -> Option<&'a mut f64> {
    Some(match (g, name) {
        (Guidance::PurePursuit(l), "lookahead_min_m") => &mut l.params.lookahead_min_m,
        (Guidance::PurePursuit(l), "lookahead_time_s") => &mut l.params.lookahead_time_s,
        (Guidance::Stanley(l), "gain_per_s") => &mut l.params.gain_per_s,
        (Guidance::Stanley(l), "heading_time_constant_s") => &mut l.params.heading_time_constant_s,
        (Guidance::Tramline(l), "return_length_m") => &mut l.params.return_length_m,
        (Guidance::Tramline(l), "damping") => &mut l.params.damping,
        (Guidance::Tramline(l), "integral_gain_per_m3") => &mut l.params.integral_gain_per_m3,
        (Guidance::AgOpenGpsStanley(l), "distance_gain") => &mut l.params.distance_gain,
        (Guidance::AgOpenGpsStanley(l), "heading_gain") => &mut l.params.heading_gain,
        (Guidance::AgOpenGpsStanley(l), "integral_gain") => &mut l.params.integral_gain,
        (Guidance::AgOpenGpsStanley(l), "wheelbase_m") => &mut l.params.wheelbase_m,
        (Guidance::AgOpenGpsPurePursuit(l), "hold_m") => &mut l.params.hold_m,
        (Guidance::AgOpenGpsPurePursuit(l), "integral_gain") => &mut l.params.integral_gain,
        (Guidance::PythonRoboticsStanley(l), "k") => &mut l.params.k,
        (Guidance::PythonRoboticsStanley(l), "wheelbase_m") => &mut l.params.wheelbase_m,
        (Guidance::PythonRoboticsPurePursuit(l), "lfc_m") => &mut l.params.lfc_m,
        (Guidance::PythonRoboticsPurePursuit(l), "k_s") => &mut l.params.k_s,
        (Guidance::ArduPilotL1(l), "period_s") => &mut l.params.period_s,
        (Guidance::ArduPilotL1(l), "damping") => &mut l.params.damping,
        (Guidance::ArduPilotL1(l), "l1_min_m") => &mut l.params.l1_min_m,
        (Guidance::ArduPilotL1(l), "xtrack_i") => &mut l.params.xtrack_i,
        _ => return None,
    })
}

/// The values of `kind`'s gains in `g`, in [`gains`]' order.
pub fn values(g: &Guidance) -> Vec<(&'static str, f64)> {
    let mut g = *g;
    gains(g.kind())
        .iter()
        .map(|x| (x.name, field(&mut g, x.name).map_or(f64::NAN, |v| *v)))
        .collect()
}

/// `g` with its gains set to `values` (names as in [`gains`]); unknown names are ignored.
pub fn with_values(mut g: Guidance, values: &[(&str, f64)]) -> Guidance {
    for (name, v) in values {
        if let Some(f) = field(&mut g, name) {
            *f = *v;
        }
    }
    g
}

/// A gain's value as a coordinate in [0, 1]: logarithmic when its range is positive.
fn to_unit(x: &Gain, v: f64) -> f64 {
    if x.min > 0.0 {
        (v.ln_p() - x.min.ln_p()) / (x.max.ln_p() - x.min.ln_p())
    } else {
        (v - x.min) / (x.max - x.min)
    }
    .clamp(0.0, 1.0)
}

fn from_unit(x: &Gain, u: f64) -> f64 {
    let u = u.clamp(0.0, 1.0);
    if x.min > 0.0 {
        (x.min.ln_p() + u * (x.max.ln_p() - x.min.ln_p())).exp_p()
    } else {
        x.min + u * (x.max - x.min)
    }
}

/// What tuning found for one law.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Tuned {
    /// The law.
    pub law: String,
    /// The gains at the start (the shipped defaults).
    pub defaults: Vec<(String, f64)>,
    /// The gains tuning ended with.
    pub gains: Vec<(String, f64)>,
    /// The objective at the defaults: mean |XTE| over the layouts on the tuning seeds, cm.
    pub objective_defaults_cm: f64,
    /// The objective at the tuned gains, cm.
    pub objective_cm: f64,
    /// Evaluations spent (each: every layout × every tuning seed).
    pub evaluations: usize,
}

/// The objective of `g`: mean over the layouts of the mean |XTE| on `seeds` (∞ if a trial
/// does not finish the field).
///
/// # Errors
///
/// [`CompareError`] from a trial that cannot run.
pub fn objective(g: Guidance, pattern: FieldPattern, seeds: &[u64]) -> Result<f64, CompareError> {
    let mut sum = 0.0;
    for layout in Layout::ALL {
        let s = run_guidance(g, layout, pattern, seeds, |_| {})?;
        if s.completed < s.trials || !s.mean_xte_cm.is_finite() {
            return Ok(f64::INFINITY);
        }
        sum += s.mean_xte_cm;
    }
    Ok(sum / Layout::ALL.len() as f64)
}

/// Tunes `start`'s gains (its law's [`gains`]) from their values in `start` on `seeds` with
/// `budget` evaluations of [`objective`] (the first is `start` itself); `on_eval` is called
/// after each. Everything else of `start` (its cruise speed, say) stays as it is.
///
/// # Errors
///
/// [`CompareError`] from a trial that cannot run. A candidate whose parameters its law
/// refuses is skipped (it costs no evaluation).
pub fn tune(
    start: Guidance,
    pattern: FieldPattern,
    seeds: &[u64],
    budget: usize,
    mut on_eval: impl FnMut(usize, f64),
) -> Result<Tuned, CompareError> {
    let kind = start.kind();
    let list = gains(kind);
    let defaults = values(&start);
    let mut u: Vec<f64> = list
        .iter()
        .zip(&defaults)
        .map(|(x, (_, v))| to_unit(x, *v))
        .collect();
    let at = |u: &[f64]| {
        let vals: Vec<(&str, f64)> = list
            .iter()
            .zip(u)
            .map(|(x, &c)| (x.name, from_unit(x, c)))
            .collect();
        with_values(start, &vals)
    };
    let first = objective(start, pattern, seeds)?;
    let mut evals = 1;
    on_eval(evals, first);
    let (mut best, mut best_g) = (first, start);
    let mut step = 0.25;
    // Evaluations since the step last started at 1/4: a whole cycle without one means every
    // candidate is out of range or refused, and the search ends short of its budget.
    let mut cycle_evals = 0;
    'search: while evals < budget && !list.is_empty() {
        if step < 1.0 / 256.0 {
            if cycle_evals == 0 {
                break;
            }
            step = 0.25;
            cycle_evals = 0;
        }
        let mut improved = false;
        for i in 0..list.len() {
            for dir in [1.0, -1.0] {
                if evals >= budget {
                    break 'search;
                }
                let mut c = u.clone();
                c[i] = (c[i] + dir * step).clamp(0.0, 1.0);
                if c[i] == u[i] {
                    continue;
                }
                let Ok(g) = at(&c).validate() else {
                    continue;
                };
                let f = objective(g, pattern, seeds)?;
                evals += 1;
                cycle_evals += 1;
                on_eval(evals, f.min(best));
                if f < best {
                    (best, best_g, u) = (f, g, c);
                    improved = true;
                    break;
                }
            }
        }
        if !improved {
            step /= 2.0;
        }
    }
    let owned =
        |v: Vec<(&'static str, f64)>| v.into_iter().map(|(n, x)| (n.to_string(), x)).collect();
    Ok(Tuned {
        law: kind.name().to_string(),
        defaults: owned(defaults),
        gains: owned(values(&best_g)),
        objective_defaults_cm: first,
        objective_cm: best,
        evaluations: evals,
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::geo::LatLon;

    #[test]
    fn every_line_law_has_gains_that_exist_within_their_range_at_the_defaults() {
        for kind in GuidanceKind::ALL {
            let g = Guidance::with_defaults(kind);
            let vals = values(&g);
            assert_eq!(vals.len(), gains(kind).len());
            assert_eq!(gains(kind).is_empty(), kind == GuidanceKind::Paper);
            for (x, (_, v)) in gains(kind).iter().zip(&vals) {
                assert!(
                    (x.min..=x.max).contains(v),
                    "{} {}: {v} outside [{}, {}]",
                    kind.name(),
                    x.name,
                    x.min,
                    x.max
                );
                let u = to_unit(x, *v);
                assert!((from_unit(x, u) - v).abs() < 1e-9 * v.abs().max(1.0));
            }
        }
    }

    #[test]
    fn tuning_spends_its_budget_and_never_ends_worse_than_the_defaults() {
        let short = FieldPattern {
            lines: 2,
            length_m: 12.0,
            ..FieldPattern::paper(LatLon::new(36.94, 30.84).unwrap())
        };
        let mut seen = Vec::new();
        let t = tune(
            Guidance::with_defaults(GuidanceKind::PythonRoboticsStanley),
            short,
            &[7],
            // Beyond what one descent to the smallest step needs: spent all the same.
            60,
            |n, f| seen.push((n, f)),
        )
        .unwrap();
        assert_eq!(t.evaluations, 60);
        assert_eq!(seen.len(), 60);
        assert!(t.objective_cm <= t.objective_defaults_cm);
        assert!(seen.windows(2).all(|w| w[1].1 <= w[0].1), "{seen:?}");
        // The tuned gains give the objective reported.
        let g = with_values(
            Guidance::with_defaults(GuidanceKind::PythonRoboticsStanley),
            &t.gains
                .iter()
                .map(|(n, v)| (n.as_str(), *v))
                .collect::<Vec<_>>(),
        );
        assert_eq!(objective(g, short, &[7]).unwrap(), t.objective_cm);
    }
}
