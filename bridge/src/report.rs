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
    /// The paper's own summary, for comparison (left out of a field log's report when the
    /// run was not on the paper's field).
    #[serde(skip_serializing_if = "Option::is_none", default)]
    pub paper: Option<PaperSummary>,
    /// The mission's wheel commands pinned in one number: the lowercase hex SHA-256 of, for
    /// every control step from the one at which the mission (AUTO) started up to and including
    /// the one at which it completed, the left then the right wheel command in m/s as IEEE-754
    /// f64 little-endian ([`command_digest`]). Equal digests: the same commands, bit for bit.
    #[serde(skip_serializing_if = "Option::is_none", default)]
    pub command_digest: Option<String>,
}

/// The digest of a mission's wheel commands (see [`Summary::command_digest`]): SHA-256 over
/// 16 bytes a step, the left and then the right command, f64 little-endian.
pub fn command_digest(commands: impl IntoIterator<Item = (f64, f64)>) -> String {
    let mut h = CommandDigest::default();
    for (l, r) in commands {
        h.push(l, r);
    }
    h.finish()
}

/// [`command_digest`] step by step, in constant memory (a run loop feeds it as it steps).
#[derive(Clone, Default)]
pub struct CommandDigest(sha2::Sha256);

impl CommandDigest {
    /// One step's left and right wheel commands, m/s.
    pub fn push(&mut self, left_mps: f64, right_mps: f64) {
        use sha2::Digest as _;
        self.0.update(left_mps.to_le_bytes());
        self.0.update(right_mps.to_le_bytes());
    }

    /// The lowercase hex SHA-256 of the steps pushed.
    pub fn finish(self) -> String {
        use sha2::Digest as _;
        self.0
            .finalize()
            .iter()
            .map(|b| format!("{b:02x}"))
            .collect()
    }
}

/// The paper's summary figures.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct PaperSummary {
    /// 4.14 cm.
    pub mean_of_means_cm: f64,
    /// 0.990.
    pub mean_r2: f64,
}

/// Where a report's figures come from, and what they are set beside.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Measured {
    /// A field log (`tramline run`): XTE of the logged GPS fixes from the legs driven,
    /// compared with the paper's Table 2 only when the lines are the paper's field.
    FieldLog,
    /// The what-if of a field log (`tramline replay LOG --guidance …`): the true track of the
    /// simulated plant driven on the logged legs with the logged sensor errors.
    WhatIf,
}

/// The whole `report.json`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Report {
    /// Everything that configured the run.
    pub config: serde_json::Value,
    /// Where the figures come from: absent for a simulated trial (its true track), `field_log`
    /// for a field log's.
    #[serde(skip_serializing_if = "Option::is_none", default)]
    pub measured: Option<Measured>,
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
            measured: None,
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
                command_digest: None,
                paper: Some(PaperSummary {
                    mean_of_means_cm: paper::MEAN_OF_MEANS_CM,
                    mean_r2: paper::MEAN_R2,
                }),
            },
        }
    }

    /// The report of a field log: its figures measured from the logged GPS fixes, set beside
    /// the paper's only when `paper_field` (the lines are those of the paper's field).
    pub fn field_log(mut self, paper_field: bool) -> Self {
        self.measured = Some(Measured::FieldLog);
        if !paper_field {
            self.summary.paper = None;
        }
        self
    }

    /// The report of a field log's what-if; the paper's figures kept only when `paper_field`.
    pub fn what_if(self, paper_field: bool) -> Self {
        let mut r = self.field_log(paper_field);
        r.measured = Some(Measured::WhatIf);
        r
    }

    /// The label of the figures' columns: `sim (paper)` for a simulated trial, `log (paper)`
    /// for a field log on the paper's field, `log` for another field log (`what-if …` for a
    /// field log's what-if).
    pub fn column_label(&self) -> &'static str {
        match (self.measured, self.summary.paper.is_some()) {
            (None, _) => "sim (paper)",
            (Some(Measured::FieldLog), true) => "log (paper)",
            (Some(Measured::FieldLog), false) => "log",
            (Some(Measured::WhatIf), true) => "what-if (paper)",
            (Some(Measured::WhatIf), false) => "what-if",
        }
    }

    /// The table a user reads: every line, with the paper's value beside ours where the
    /// comparison holds (a simulated trial, or a field log of the paper's field).
    pub fn table(&self) -> String {
        let paper = if self.summary.paper.is_some() {
            paper::table2()
        } else {
            Vec::new()
        };
        let label = self.column_label();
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
            "", "", label, label, label, label, label, label
        );
        for l in &self.lines {
            let p: Option<&Table2Row> = paper.iter().find(|r| r.line == l.line);
            // "(paper)" beside each figure; blank without a comparison.
            let compare = !paper.is_empty();
            let cell = |v: Option<String>| match (compare, v) {
                (true, Some(v)) => format!("({v})"),
                (true, None) => "(     )".to_string(),
                (false, _) => "       ".to_string(),
            };
            let pv = |f: fn(&Table2Row) -> f64| cell(p.map(|r| format!("{:5.2}", f(r))));
            let _ = writeln!(
                s,
                "{:>4} {:>7} | {:>7.2} {} {:>6.2} {} {:>6.2} {} {:>6.2} {} {:>6.2} {} {:>6.3} {} | {:>8.2} {:>8.2}",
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
                cell(p.map(|r| format!("{:.3}", r.r2))),
                l.rms_cm,
                l.p95_cm,
            );
        }
        let m = &self.summary;
        match &m.paper {
            Some(p) => {
                let _ = writeln!(
                    s,
                    "\nmean of means: {:.2} cm (paper {:.2} cm)   mean R²: {:.3} (paper {:.3})   max XTE: {:.2} cm",
                    m.mean_of_means_cm, p.mean_of_means_cm, m.mean_r2, p.mean_r2, m.max_xte_cm
                );
            }
            None => {
                let _ = writeln!(
                    s,
                    "\nmean of means: {:.2} cm   mean R²: {:.3}   max XTE: {:.2} cm",
                    m.mean_of_means_cm, m.mean_r2, m.max_xte_cm
                );
            }
        }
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

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used)]

    use super::*;

    fn report() -> Report {
        let line = serde_json::json!({
            "line": 1, "n": 40, "max_xte_cm": 9.5, "min_xte_cm": 0.1, "mean_xte_cm": 3.2,
            "sd_cm": 2.0, "se_cm": 2.1, "r2": 0.95, "rms_cm": 3.9, "p95_cm": 8.0,
            "duration_s": 60.0
        });
        serde_json::from_value(serde_json::json!({
            "config": {"kind": "run"},
            "lines": [line],
            "summary": {
                "mean_of_means_cm": 3.2, "mean_r2": 0.95, "max_xte_cm": 9.5, "total_points": 40,
                "duration_s": 60.0, "completed": true, "lines_completed": 1,
                "final_distance_to_target_m": 0.1, "fault_ticks": 0,
                "paper": {"mean_of_means_cm": 4.14, "mean_r2": 0.99}
            }
        }))
        .unwrap()
    }

    #[test]
    fn a_field_log_off_the_papers_field_has_no_paper_columns() {
        let r = report().field_log(false);
        let t = r.table();
        assert!(!t.contains("sim") && !t.contains("paper"), "{t}");
        assert!(t.contains(" log "), "{t}");
        // Line 1's figures without the paper's 1.23-style values in brackets.
        assert!(!t.contains('('), "{t}");
        let j = serde_json::to_value(&r).unwrap();
        assert_eq!(j["measured"], "field_log");
        assert!(j["summary"].get("paper").is_none());
        // report.json reads back to the same report.
        assert_eq!(serde_json::from_value::<Report>(j).unwrap(), r);
    }

    #[test]
    fn a_field_log_of_the_papers_field_is_set_beside_table_2() {
        let r = report().field_log(true);
        let t = r.table();
        let row = paper::table2()[0];
        assert!(t.contains("log (paper)") && !t.contains("sim"), "{t}");
        assert!(t.contains(&format!("({:5.2})", row.mean_xte_cm)), "{t}");
        assert!(t.contains("(paper 4.14 cm)"), "{t}");
        let j = serde_json::to_value(&r).unwrap();
        assert_eq!(j["measured"], "field_log");
        assert_eq!(j["summary"]["paper"]["mean_of_means_cm"], 4.14);
    }

    #[test]
    fn a_sims_report_keeps_its_keys_and_labels() {
        let mut r = report();
        r.measured = None;
        let t = r.table();
        assert!(t.contains("sim (paper)"), "{t}");
        let j = serde_json::to_value(&r).unwrap();
        assert!(j.get("measured").is_none());
    }
}
