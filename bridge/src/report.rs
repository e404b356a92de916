//! The field-trial report: `report.json` (its key names are a contract) and the table printed
//! beside the paper's Table 2.

use std::fmt::Write as _;

use serde::{Deserialize, Serialize};
use tramline_core::analysis::LineStats;
use tramline_core::paper::{self, Table2Row};
use tramline_core::trial::{LineResult, TrialResult};

/// One line of `report.json`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct LineReport {
    /// Line number, 1-based.
    pub line: u32,
    /// Number of XTE samples.
    pub n: usize,
    /// Largest |XTE|, cm.
    pub max_xte_cm: f64,
    /// Smallest |XTE|, cm.
    pub min_xte_cm: f64,
    /// Mean |XTE|, cm.
    pub mean_xte_cm: f64,
    /// Standard deviation of |XTE|, cm.
    pub sd_cm: f64,
    /// Standard error of the estimate of the fitted line, cm.
    pub se_cm: f64,
    /// R² of easting against northing.
    pub r2: f64,
    /// RMS of XTE, cm.
    pub rms_cm: f64,
    /// 95th percentile of |XTE|, cm.
    pub p95_cm: f64,
    /// Time to drive the line, seconds (`None` when the track had no times).
    pub duration_s: Option<f64>,
    /// Terrain profile the line was driven on (sim only).
    #[serde(skip_serializing_if = "Option::is_none", default)]
    pub terrain: Option<String>,
    /// The same statistics of the GPS fixes, as the robot saw them (sim only).
    #[serde(skip_serializing_if = "Option::is_none", default)]
    pub gps: Option<LineStats>,
}

impl LineReport {
    /// A line from its statistics.
    pub fn from_stats(line: u32, s: &LineStats, duration_s: Option<f64>) -> Self {
        Self {
            line,
            n: s.n,
            max_xte_cm: s.max_xte_cm,
            min_xte_cm: s.min_xte_cm,
            mean_xte_cm: s.mean_xte_cm,
            sd_cm: s.sd_cm,
            se_cm: s.se_cm,
            r2: s.r2,
            rms_cm: s.rms_cm,
            p95_cm: s.p95_cm,
            duration_s,
            terrain: None,
            gps: None,
        }
    }

    /// A line of a simulated trial.
    pub fn from_trial(l: &LineResult) -> Self {
        Self {
            terrain: Some(format!("{:?}", l.terrain).to_lowercase()),
            gps: l.gps_stats,
            ..Self::from_stats(l.line, &l.stats, Some(l.duration_s))
        }
    }
}

fn gps_mean_of_means_cm(r: &TrialResult) -> Option<f64> {
    let means: Vec<f64> = r
        .lines
        .iter()
        .filter_map(|l| l.gps_stats.map(|g| g.mean_xte_cm))
        .collect();
    (!means.is_empty()).then(|| means.iter().sum::<f64>() / means.len() as f64)
}

/// The summary of `report.json`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Summary {
    /// Mean of the per-line mean |XTE|, cm.
    pub mean_of_means_cm: f64,
    /// Mean of the per-line R².
    pub mean_r2: f64,
    /// Largest |XTE| of all lines, cm.
    pub max_xte_cm: f64,
    /// XTE samples over all lines.
    pub total_points: usize,
    /// Mean of the per-line mean |XTE| of the GPS fixes, as the robot saw them, cm (`None`
    /// when no line had fixes, as in a report from a recorded track).
    #[serde(skip_serializing_if = "Option::is_none", default)]
    pub gps_mean_of_means_cm: Option<f64>,
    /// Simulated (or logged) time of the whole run, seconds.
    pub duration_s: f64,
    /// True when every line was completed.
    pub completed: bool,
    /// Lines completed.
    pub lines_completed: usize,
    /// Distance of the robot from the last target at the end, metres.
    pub final_distance_to_target_m: f64,
    /// Ticks in which the autopilot stopped the robot for a fault.
    pub fault_ticks: u64,
    /// The paper's own summary, for comparison.
    pub paper: PaperSummary,
}

/// The paper's summary figures.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct PaperSummary {
    /// 4.14 cm.
    pub mean_of_means_cm: f64,
    /// 0.990.
    pub mean_r2: f64,
}

/// The whole `report.json`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Report {
    /// Everything that configured the run.
    pub config: serde_json::Value,
    /// Per-line statistics.
    pub lines: Vec<LineReport>,
    /// The summary.
    pub summary: Summary,
}

impl Report {
    /// The report of a trial.
    pub fn from_trial(config: serde_json::Value, r: &TrialResult) -> Self {
        Self {
            config,
            lines: r.lines.iter().map(LineReport::from_trial).collect(),
            summary: Summary {
                mean_of_means_cm: r.mean_of_means_cm(),
                mean_r2: r.mean_r2(),
                max_xte_cm: r.max_xte_cm(),
                total_points: r.total_points(),
                gps_mean_of_means_cm: gps_mean_of_means_cm(r),
                duration_s: r.duration_s,
                completed: r.completed,
                lines_completed: r.lines.len(),
                final_distance_to_target_m: r.final_distance_to_target_m,
                fault_ticks: r.fault_ticks,
                paper: PaperSummary {
                    mean_of_means_cm: paper::MEAN_OF_MEANS_CM,
                    mean_r2: paper::MEAN_R2,
                },
            },
        }
    }

    /// The table a user reads: every line with the paper's value beside ours.
    pub fn table(&self) -> String {
        let paper = paper::table2();
        let mut s = String::new();
        let _ = writeln!(
            s,
            "{:>4} {:>7} | {:>15} {:>13} {:>13} {:>13} {:>13} {:>15} | {:>8} {:>8}",
            "line",
            "terrain",
            "max XTE cm",
            "min cm",
            "mean cm",
            "SD cm",
            "SE cm",
            "R²",
            "RMS cm",
            "p95 cm"
        );
        let _ = writeln!(
            s,
            "{:>4} {:>7} | {:>15} {:>13} {:>13} {:>13} {:>13} {:>15} |",
            "",
            "",
            "sim (paper)",
            "sim (paper)",
            "sim (paper)",
            "sim (paper)",
            "sim (paper)",
            "sim (paper)"
        );
        for l in &self.lines {
            let p: Option<&Table2Row> = paper.iter().find(|r| r.line == l.line);
            let pv = |f: fn(&Table2Row) -> f64| {
                p.map_or("     ".to_string(), |r| format!("{:5.2}", f(r)))
            };
            let _ = writeln!(
                s,
                "{:>4} {:>7} | {:>7.2} ({}) {:>6.2} ({}) {:>6.2} ({}) {:>6.2} ({}) {:>6.2} ({}) {:>6.3} ({}) | {:>8.2} {:>8.2}",
                l.line,
                l.terrain.as_deref().unwrap_or("-"),
                l.max_xte_cm,
                pv(|r| r.max_xte_cm),
                l.min_xte_cm,
                pv(|r| r.min_xte_cm),
                l.mean_xte_cm,
                pv(|r| r.mean_xte_cm),
                l.sd_cm,
                pv(|r| r.sd_cm),
                l.se_cm,
                pv(|r| r.se_cm),
                l.r2,
                p.map_or("     ".to_string(), |r| format!("{:.3}", r.r2)),
                l.rms_cm,
                l.p95_cm,
            );
        }
        let m = &self.summary;
        let _ = writeln!(
            s,
            "\nmean of means: {:.2} cm (paper {:.2} cm)   mean R²: {:.3} (paper {:.3})   max XTE: {:.2} cm",
            m.mean_of_means_cm, m.paper.mean_of_means_cm, m.mean_r2, m.paper.mean_r2, m.max_xte_cm
        );
        if let Some(g) = m.gps_mean_of_means_cm {
            let _ = writeln!(s, "as the GPS saw it: mean of means {g:.2} cm");
        }
        let _ = writeln!(
            s,
            "{} of the lines completed in {:.1} s, {} XTE samples; ended {:.3} m from the last target{}",
            m.lines_completed,
            m.duration_s,
            m.total_points,
            m.final_distance_to_target_m,
            if m.completed { "" } else { " — INCOMPLETE" }
        );
        s
    }
}
