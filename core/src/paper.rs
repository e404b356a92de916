//! The paper's published figures, embedded so that every face can print them beside ours.
//!
//! Table 2 (field results of the 18 lines) comes from `core/data/paper_table2_field_results.csv`,
//! a copy of the paper's table; the paper's summary figures are constants here.

use serde::{Deserialize, Serialize};

/// The paper's mean of the 18 per-line mean XTE, cm.
pub const MEAN_OF_MEANS_CM: f64 = 4.14;
/// The paper's mean R².
pub const MEAN_R2: f64 = 0.990;
/// The compass offset the paper applied, degrees (mean of the north-facing pair of Table 1).
pub const COMPASS_OFFSET_DEG: f64 = 9.21;

const TABLE2_CSV: &str = include_str!("../data/paper_table2_field_results.csv");

/// One row of the paper's Table 2.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Table2Row {
    /// Line number, 1..=18.
    pub line: u32,
    /// Max. XTE, cm.
    pub max_xte_cm: f64,
    /// Min. XTE, cm.
    pub min_xte_cm: f64,
    /// Mean XTE, cm.
    pub mean_xte_cm: f64,
    /// Standard deviation, cm.
    pub sd_cm: f64,
    /// Standard error, cm.
    pub se_cm: f64,
    /// R².
    pub r2: f64,
}

/// The paper's Table 2, 18 rows. The embedded table is part of the build; a row that does not
/// parse is left out, and a test proves all 18 parse.
pub fn table2() -> Vec<Table2Row> {
    TABLE2_CSV
        .lines()
        .filter(|l| !l.starts_with('#') && !l.starts_with("line"))
        .filter_map(|l| {
            let f: Vec<f64> = l.split(',').filter_map(|x| x.trim().parse().ok()).collect();
            match f[..] {
                [line, max, min, mean, sd, se, r2] => Some(Table2Row {
                    line: line as u32,
                    max_xte_cm: max,
                    min_xte_cm: min,
                    mean_xte_cm: mean,
                    sd_cm: sd,
                    se_cm: se,
                    r2,
                }),
                _ => None,
            }
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn table2_has_18_rows_and_the_papers_summary() {
        let t = table2();
        assert_eq!(t.len(), 18);
        assert_eq!(t[0].max_xte_cm, 32.30);
        assert_eq!(t[17].r2, 0.9965);
        let mean: f64 = t.iter().map(|r| r.mean_xte_cm).sum::<f64>() / 18.0;
        assert!((mean - MEAN_OF_MEANS_CM).abs() < 0.005, "{mean}");
        // The paper states 0.990; its 18 values average 0.9913.
        let r2: f64 = t.iter().map(|r| r.r2).sum::<f64>() / 18.0;
        assert!((r2 - MEAN_R2).abs() < 0.002, "{r2}");
    }
}
