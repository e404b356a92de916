//! `tramline bench guidance`: every guidance law on the 18-line replica, identical seeds and
//! disturbances, on three layouts; the table and `bench.json`.
//!
//! `bench.json` is shaped `{"config": {…}, "layouts": {LAYOUT: {LAW: {"mean_xte_cm",
//! "p95_xte_cm", "max_xte_cm", "max_xte_smooth_cm", "est_lateral_mean_cm", "mean_of_means_cm",
//! "duration_s", "ratio_to_paper", "completed", "trials", "gains"}}}}` with
//! LAYOUT one of `south-north`, `east-west`, `diagonal` and LAW one of `paper`,
//! `pure-pursuit`, `stanley`, `tramline` and the ported rivals `agopengps-stanley`,
//! `agopengps-pure-pursuit`, `pythonrobotics-stanley`, `pythonrobotics-pure-pursuit`,
//! `ardupilot-l1`. These names are a contract.

use std::collections::BTreeMap;
use std::fmt::Write as _;
use std::io::IsTerminal;

use anyhow::{Context, Result};
use indicatif::{ProgressBar, ProgressStyle};
use serde::Serialize;
use tramline_core::compare::tune::{Tuned, tune, values, with_values};
use tramline_core::compare::{LawSummary, Layout, run_guidance, set_ratios};
use tramline_core::geo::LatLon;
use tramline_core::guide::Guidance;
use tramline_core::guide::GuidanceKind;
use tramline_core::mission::{FieldPattern, Side};

use crate::cli::{BenchGuidanceArgs, BenchLatencyArgs};
use tramline_bridge::error::InputError;
use tramline_bridge::input::parse_numbers;
use tramline_bridge::tracks::write_atomic;

pub mod latency;

/// `bench.json`.
#[derive(Debug, Serialize)]
pub struct BenchReport {
    /// What was run.
    pub config: BenchConfig,
    /// Layout name → law name → figures, every law at its shipped defaults.
    pub layouts: BTreeMap<&'static str, BTreeMap<&'static str, LawEntry>>,
    /// With `--tune`: what tuning found per law, and the tuned laws' figures on the bench's
    /// seeds (layout → law → figures).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub tuned: Option<TunedReport>,
}

/// The tuned part of `bench.json`.
#[derive(Debug, Serialize)]
pub struct TunedReport {
    /// The search, its budget and its seeds.
    pub method: String,
    /// The tuning seeds.
    pub seeds: Vec<u64>,
    /// Law name → the gains at the start and at the end, and the objective.
    pub laws: BTreeMap<&'static str, Tuned>,
    /// Layout name → law name → figures of the tuned law on the bench's seeds.
    pub layouts: BTreeMap<&'static str, BTreeMap<&'static str, LawEntry>>,
}

/// One law's figures on one layout, and the gains it ran with.
#[derive(Debug, Serialize)]
pub struct LawEntry {
    /// The figures.
    #[serde(flatten)]
    pub figures: LawSummary,
    /// The law's tunable gains as run, by name (none for the paper's law).
    pub gains: BTreeMap<&'static str, f64>,
}

impl LawEntry {
    fn new(figures: LawSummary, guidance: &Guidance) -> Self {
        Self {
            figures,
            gains: values(guidance).into_iter().collect(),
        }
    }
}

/// The configuration part of `bench.json`.
#[derive(Debug, Serialize)]
pub struct BenchConfig {
    /// Seeds 1..=this.
    pub seeds: u64,
    /// The field pattern (its bearing is set per layout).
    pub pattern: FieldPattern,
    /// How each law was configured.
    pub estimation: &'static str,
    /// Every law's cruise speed, m/s (`--speed`; absent: each law's own).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub speed_mps: Option<f64>,
}

/// `kind` at its shipped defaults, cruising at `speed` when one is given.
fn law(kind: GuidanceKind, speed: Option<f64>) -> Guidance {
    let g = Guidance::with_defaults(kind);
    speed.map_or(g, |v| g.with_cruise_speed(v))
}

/// Runs the comparison and returns the report.
pub fn run(a: &BenchGuidanceArgs, show_progress: bool) -> Result<BenchReport> {
    let [lat, lon] = parse_numbers::<2>("--home", &a.home)?;
    let home = LatLon::new(lat, lon).map_err(|e| InputError::Arg(format!("--home: {e}")))?;
    let pattern = FieldPattern {
        start: home,
        bearing_deg: 0.0,
        lines: a.lines,
        length_m: a.length,
        spacing_m: a.spacing,
        side: Side::Right,
    };
    pattern
        .mission()
        .map_err(|e| InputError::Arg(format!("field pattern (--lines/--length/--spacing): {e}")))?;
    if let Some(v) = a.speed
        && !(v.is_finite() && (0.1..=5.0).contains(&v))
    {
        return Err(InputError::Arg(format!("--speed {v}: give 0.1 to 5 m/s")).into());
    }
    let seeds: Vec<u64> = (1..=a.seeds).collect();
    let total = (Layout::ALL.len() * GuidanceKind::ALL.len()) as u64 * a.seeds;
    let bar = if show_progress {
        ProgressBar::new(total)
    } else {
        ProgressBar::hidden()
    };
    bar.set_style(
        ProgressStyle::with_template("{spinner} {msg:28} [{bar:30}] {pos}/{len} trials, {eta}")
            .unwrap_or_else(|_| ProgressStyle::default_bar())
            .progress_chars("=> "),
    );
    let mut layouts = BTreeMap::new();
    for layout in Layout::ALL {
        let mut laws = Vec::new();
        for kind in GuidanceKind::ALL {
            bar.set_message(format!("{} {}", layout.name(), kind.name()));
            let s = run_guidance(law(kind, a.speed), layout, pattern, &seeds, |_| {
                bar.inc(1);
            })?;
            laws.push((kind, s));
        }
        set_ratios(&mut laws);
        layouts.insert(
            layout.name(),
            laws.into_iter()
                .map(|(k, s)| (k.name(), LawEntry::new(s, &law(k, a.speed))))
                .collect(),
        );
    }
    bar.finish_and_clear();
    let tuned = if a.tune {
        Some(tune_all(a, pattern, &seeds, show_progress)?)
    } else {
        None
    };
    Ok(BenchReport {
        config: BenchConfig {
            seeds: a.seeds,
            pattern,
            estimation: "paper: the paper's 9.21° offset, no compass-lag compensation; \
                         every line law (Tramline's and the ported rivals): five-coefficient \
                         calibration fitted to the paper's Table 1, compass-lag compensation",
            speed_mps: a.speed,
        },
        layouts,
        tuned,
    })
}

/// `--tune`: every line law tuned with the same search and budget on the tuning seeds, then
/// run on the bench's seeds.
fn tune_all(
    a: &BenchGuidanceArgs,
    pattern: FieldPattern,
    seeds: &[u64],
    show_progress: bool,
) -> Result<TunedReport> {
    // Above every bench seed, so that the figures are never on a tuning seed.
    let first = a.seeds.max(1000) + 1;
    let tune_seeds: Vec<u64> = (first..first + a.tune_seeds).collect();
    let laws: Vec<GuidanceKind> = GuidanceKind::ALL
        .into_iter()
        .filter(|k| *k != GuidanceKind::Paper)
        .collect();
    let bar = if show_progress {
        ProgressBar::new(laws.len() as u64 * a.tune_budget)
    } else {
        ProgressBar::hidden()
    };
    bar.set_style(
        ProgressStyle::with_template(
            "{spinner} tuning {msg:40} [{bar:30}] {pos}/{len} evaluations, {eta}",
        )
        .unwrap_or_else(|_| ProgressStyle::default_bar())
        .progress_chars("=> "),
    );
    let mut found = BTreeMap::new();
    for &kind in &laws {
        let done = bar.position();
        let t = tune(
            law(kind, a.speed),
            pattern,
            &tune_seeds,
            a.tune_budget as usize,
            |n, best| {
                bar.set_position(done + n as u64);
                bar.set_message(format!("{} (best {best:.2} cm)", kind.name()));
            },
        )?;
        bar.set_position(done + a.tune_budget);
        found.insert(kind.name(), t);
    }
    bar.finish_and_clear();
    let mut layouts = BTreeMap::new();
    for layout in Layout::ALL {
        let mut row = BTreeMap::new();
        for &kind in &laws {
            let t = &found[kind.name()];
            let vals: Vec<(&str, f64)> = t.gains.iter().map(|(n, v)| (n.as_str(), *v)).collect();
            let g = with_values(law(kind, a.speed), &vals);
            let figures = run_guidance(g, layout, pattern, seeds, |_| {})?;
            row.insert(kind.name(), LawEntry::new(figures, &g));
        }
        layouts.insert(layout.name(), row);
    }
    Ok(TunedReport {
        method: format!(
            "compass search from the shipped defaults, {} evaluations per law, each the mean \
             |XTE| over the three layouts on the tuning seeds",
            a.tune_budget
        ),
        seeds: tune_seeds,
        laws: found,
        layouts,
    })
}

/// The table a user reads.
pub fn table(r: &BenchReport) -> String {
    let mut s = String::new();
    let speed = r.config.speed_mps.map_or_else(
        || "each law's own speed".to_string(),
        |v| format!("{v} m/s"),
    );
    let _ = writeln!(
        s,
        "{} seeds × {} lines × {} m per law and layout at {speed}; |XTE| of the true position \
         every 100 ms\n",
        r.config.seeds, r.config.pattern.lines, r.config.pattern.length_m
    );
    let _ = writeln!(
        s,
        "{:<12} {:<28} {:>9} {:>9} {:>9} {:>12} {:>9} {:>10} {:>9} {:>8}",
        "layout",
        "law",
        "mean cm",
        "p95 cm",
        "max cm",
        "smooth max",
        "est lat",
        "mean/line",
        "time s",
        "÷ paper"
    );
    for layout in Layout::ALL {
        let Some(laws) = r.layouts.get(layout.name()) else {
            continue;
        };
        for kind in GuidanceKind::ALL {
            let Some(l) = laws.get(kind.name()).map(|e| &e.figures) else {
                continue;
            };
            let incomplete = if l.completed < l.trials {
                format!("  ({} of {} incomplete)", l.trials - l.completed, l.trials)
            } else {
                String::new()
            };
            let _ = writeln!(
                s,
                "{:<12} {:<28} {:>9.2} {:>9.2} {:>9.1} {:>12.1} {:>9.2} {:>10.2} {:>9.1} {:>8.3}{incomplete}",
                layout.name(),
                kind.name(),
                l.mean_xte_cm,
                l.p95_xte_cm,
                l.max_xte_cm,
                l.max_xte_smooth_cm,
                l.est_lateral_mean_cm,
                l.mean_of_means_cm,
                l.duration_s,
                l.ratio_to_paper
            );
        }
    }
    if let Some(t) = &r.tuned {
        tuned_table(&mut s, t, r);
    }
    s
}

/// The tuned laws' figures beside their defaults', and the gains.
fn tuned_table(s: &mut String, t: &TunedReport, r: &BenchReport) {
    let _ = writeln!(
        s,
        "\ntuned: {} (tuning seeds {}..{}); the same bench seeds as above\n",
        t.method,
        t.seeds.first().copied().unwrap_or(0),
        t.seeds.last().copied().unwrap_or(0)
    );
    let _ = writeln!(
        s,
        "{:<12} {:<28} {:>13} {:>9} {:>9} {:>9} {:>9}",
        "layout", "law", "default mean", "mean cm", "p95 cm", "max cm", "est lat"
    );
    for layout in Layout::ALL {
        let (Some(row), Some(base)) = (t.layouts.get(layout.name()), r.layouts.get(layout.name()))
        else {
            continue;
        };
        for kind in GuidanceKind::ALL {
            let (Some(l), Some(b)) = (
                row.get(kind.name()).map(|e| &e.figures),
                base.get(kind.name()).map(|e| &e.figures),
            ) else {
                continue;
            };
            let incomplete = if l.completed < l.trials {
                format!("  ({} of {} incomplete)", l.trials - l.completed, l.trials)
            } else {
                String::new()
            };
            let _ = writeln!(
                s,
                "{:<12} {:<28} {:>13.2} {:>9.2} {:>9.2} {:>9.1} {:>9.2}{incomplete}",
                layout.name(),
                kind.name(),
                b.mean_xte_cm,
                l.mean_xte_cm,
                l.p95_xte_cm,
                l.max_xte_cm,
                l.est_lateral_mean_cm
            );
        }
    }
    let _ = writeln!(
        s,
        "\ngains (default -> tuned; objective on the tuning seeds, cm):"
    );
    for kind in GuidanceKind::ALL {
        let Some(x) = t.laws.get(kind.name()) else {
            continue;
        };
        let g: Vec<String> = x
            .defaults
            .iter()
            .zip(&x.gains)
            .map(|((n, d), (_, v))| format!("{n} {d:.4} -> {v:.4}"))
            .collect();
        let _ = writeln!(
            s,
            "  {:<28} {:.2} -> {:.2}  {}",
            kind.name(),
            x.objective_defaults_cm,
            x.objective_cm,
            g.join(", ")
        );
    }
}

/// `tramline bench guidance`.
pub fn guidance(a: &BenchGuidanceArgs) -> Result<()> {
    let report = run(a, std::io::stderr().is_terminal())?;
    let json = serde_json::to_string_pretty(&report).context("serialising bench.json")?;
    std::fs::create_dir_all(&a.out)
        .with_context(|| format!("creating the output directory {}", a.out.display()))?;
    let path = a.out.join("bench.json");
    write_atomic(&path, json.as_bytes())?;
    if a.json {
        println!("{json}");
    } else {
        print!("{}", table(&report));
        println!("\nwrote {}", path.display());
    }
    Ok(())
}

/// The latency table a user reads.
pub fn latency_table(r: &latency::LatencyReport) -> String {
    let c = &r.config;
    let mut s = String::new();
    let load = |l: Option<f64>| l.map_or("?".to_string(), |l| format!("{l:.2}"));
    let _ = writeln!(
        s,
        "last sentence byte -> first motor command byte, real-time SITL, {} Hz, {:.0} s \
         ({} ticks, {} commands), {} build, load {} -> {} on {} CPUs\n",
        c.control_hz,
        c.seconds,
        c.ticks,
        c.commands,
        c.build,
        load(c.load_1m_start),
        load(c.load_1m_end),
        c.cpus
    );
    let _ = writeln!(
        s,
        "{:<18} {:>6} {:>10} {:>10} {:>10} {:>10}",
        "sentence", "n", "p50 us", "p99 us", "max us", "mean us"
    );
    for (key, name) in [("gga", "GPS GGA"), ("ptnthpr", "HMR3000 $PTNTHPR")] {
        match r.sources.get(key) {
            Some(x) => {
                let _ = writeln!(
                    s,
                    "{:<18} {:>6} {:>10.0} {:>10.0} {:>10.0} {:>10.0}",
                    name, x.n, x.p50_us, x.p99_us, x.max_us, x.mean_us
                );
            }
            None => {
                let _ = writeln!(s, "{name:<18} {:>6}", 0);
            }
        }
    }
    s
}

/// `tramline bench latency`.
pub fn latency(a: &BenchLatencyArgs) -> Result<()> {
    if !(a.seconds.is_finite() && (1.0..=86_400.0).contains(&a.seconds)) {
        return Err(InputError::Arg(format!(
            "--seconds must be within [1, 86400], got {}",
            a.seconds
        ))
        .into());
    }
    let [lat, lon] = parse_numbers::<2>("--home", &a.home)?;
    let home = LatLon::new(lat, lon).map_err(|e| InputError::Arg(format!("--home: {e}")))?;
    if std::io::stderr().is_terminal() {
        eprintln!("measuring for {} s of real time…", a.seconds);
    }
    let report = latency::measure(a.seconds, home, a.seed)?;
    let json = serde_json::to_string_pretty(&report).context("serialising latency.json")?;
    std::fs::create_dir_all(&a.out)
        .with_context(|| format!("creating the output directory {}", a.out.display()))?;
    let path = a.out.join("latency.json");
    write_atomic(&path, json.as_bytes())?;
    if a.json {
        println!("{json}");
    } else {
        print!("{}", latency_table(&report));
        println!("\nwrote {}", path.display());
    }
    Ok(())
}
