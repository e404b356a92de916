//! `tramline calibrate FILE.csv`: the paper's compass calibration (Section 2.3) and the
//! 5-coefficient deviation model, from a CSV of samples.

use anyhow::Result;
use serde::Serialize;
use tramline_core::angle::{wrap_180, wrap_360};
use tramline_core::calibrate::{
    Calibration, CalibrationError, HeadingAzimuth, SurveyedSample, correction_for_direction_deg,
    difference_deg, fit_five_coefficient, paper_offset, residuals,
};
use tramline_core::geo::LatLon;

use crate::cli::CalibrateArgs;
use tramline_bridge::error::InputError;
use tramline_bridge::input::Table;

mod swing;

const SURVEYED: [&str; 5] = [
    "robot_lat_deg",
    "robot_lon_deg",
    "point_lat_deg",
    "point_lon_deg",
    "heading_deg",
];
const TABLE1: [&str; 2] = ["heading_deg", "azimuth_deg"];

/// Residual RMS of each model, degrees.
#[derive(Debug, Serialize)]
pub struct ResidualRms {
    /// After the paper's single offset.
    pub offset: f64,
    /// After the 5-coefficient model.
    pub five_coefficient: f64,
}

/// The correction for one driving direction.
#[derive(Debug, Serialize)]
pub struct DirectionCorrection {
    /// The true direction asked for, degrees.
    pub direction_deg: f64,
    /// What to add to the compass reading with the paper's offset, degrees.
    pub offset_deg: f64,
    /// What to add to the compass reading with the 5-coefficient model, degrees.
    pub five_coefficient_deg: f64,
}

/// The output of `tramline calibrate` (its JSON keys are a contract).
#[derive(Debug, Serialize)]
pub struct CalibrationReport {
    /// Number of samples.
    pub samples: usize,
    /// Mean of the Eq. 7 differences, degrees.
    pub mean_difference_deg: f64,
    /// The paper's correction by its sign rule (−mean), degrees: add it to every reading.
    pub correction_deg: f64,
    /// The fitted deviation model.
    pub five_coefficient: tramline_core::calibrate::FiveCoefficient,
    /// Residual RMS of each model.
    pub residual_rms_deg: ResidualRms,
    /// Largest residual of each model, degrees.
    pub residual_max_deg: ResidualRms,
    /// The correction for `--direction`, when given.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub direction: Option<DirectionCorrection>,
}

/// Reads the samples of `table` in whichever of the two layouts it has, with warnings for
/// rows whose recorded `difference_deg` disagrees with their heading and azimuth.
///
/// Where a `difference_deg` column is present (as in the paper's Table 1) and disagrees with
/// `heading_deg − azimuth_deg` by more than 0.05°, the row is inconsistent: the recorded
/// difference is used (the heading taken as azimuth + difference) and a warning names the line.
/// The paper's own summary follows its difference column: its Table 1 prints headings 141.70 and
/// 141.71 at 135° where its differences (5.67, 5.68) and its 6.63° mean imply 140.70 and 140.71.
pub fn samples(table: &Table) -> Result<(Vec<HeadingAzimuth>, Vec<String>), InputError> {
    let mut warnings = Vec::new();
    if table.has_columns(&SURVEYED) {
        let c = table.require(&SURVEYED)?;
        table
            .rows()
            .iter()
            .map(|row| {
                let robot = LatLon::new(table.number(row, c[0])?, table.number(row, c[1])?)
                    .map_err(|e| table.cell_error(row, c[0], e.to_string()))?;
                let point = LatLon::new(table.number(row, c[2])?, table.number(row, c[3])?)
                    .map_err(|e| table.cell_error(row, c[2], e.to_string()))?;
                let s = SurveyedSample {
                    robot,
                    point,
                    heading_deg: table.number(row, c[4])?,
                };
                s.to_heading_azimuth()
                    .map_err(|e| table.cell_error(row, c[2], e.to_string()))
            })
            .collect::<Result<Vec<_>, _>>()
            .map(|s| (s, warnings))
    } else if table.has_columns(&TABLE1) {
        let c = table.require(&TABLE1)?;
        let diff = table.index("difference_deg");
        let mut out = Vec::with_capacity(table.rows().len());
        for row in table.rows() {
            let mut s = HeadingAzimuth {
                heading_deg: table.number(row, c[0])?,
                azimuth_deg: table.number(row, c[1])?,
            };
            if let Some(dc) = diff {
                let recorded = table.number(row, dc)?;
                let computed = difference_deg(s);
                if (wrap_180(computed - recorded)).abs() > 0.05 {
                    warnings.push(format!(
                        "{}:{}: heading_deg − azimuth_deg is {computed:.2}° but difference_deg says {recorded:.2}°; using difference_deg",
                        table.path().display(),
                        row.line
                    ));
                    s.heading_deg = wrap_360(s.azimuth_deg + recorded);
                }
            }
            out.push(s);
        }
        Ok((out, warnings))
    } else {
        Err(InputError::file(
            table.path(),
            format!(
                "needs the columns {} or {}",
                SURVEYED.join(","),
                TABLE1.join(",")
            ),
        ))
    }
}

/// Computes the report of `samples`.
pub fn report(
    samples: &[HeadingAzimuth],
    direction: Option<f64>,
) -> Result<CalibrationReport, CalibrationError> {
    let offset = paper_offset(samples)?;
    let five = fit_five_coefficient(samples)?;
    let off_cal = Calibration::PaperOffset {
        offset_deg: offset.mean_difference_deg,
    };
    let five_cal = Calibration::FiveCoefficient(five);
    let r_off = residuals(samples, &off_cal)?;
    let r_five = residuals(samples, &five_cal)?;
    Ok(CalibrationReport {
        samples: samples.len(),
        mean_difference_deg: offset.mean_difference_deg,
        correction_deg: offset.correction_deg,
        five_coefficient: five,
        residual_rms_deg: ResidualRms {
            offset: r_off.rms_deg,
            five_coefficient: r_five.rms_deg,
        },
        residual_max_deg: ResidualRms {
            offset: r_off.max_abs_deg,
            five_coefficient: r_five.max_abs_deg,
        },
        direction: direction.map(|d| DirectionCorrection {
            direction_deg: d,
            offset_deg: correction_for_direction_deg(&off_cal, d),
            five_coefficient_deg: correction_for_direction_deg(&five_cal, d),
        }),
    })
}

/// `tramline calibrate`.
pub fn main(a: &CalibrateArgs) -> Result<()> {
    if let Some(d) = a.direction
        && !d.is_finite()
    {
        return Err(InputError::Arg(format!("--direction: '{d}' is not a finite number")).into());
    }
    let Some(file) = a.file.as_ref() else {
        return swing::main(a);
    };
    let table = Table::read(file)?;
    let (samples, warnings) = samples(&table)?;
    for w in &warnings {
        eprintln!("tramline: warning: {w}");
    }
    let r = report(&samples, a.direction).map_err(|e| InputError::file(file, e.to_string()))?;
    if a.json {
        println!("{}", serde_json::to_string_pretty(&r)?);
        return Ok(());
    }
    println!("{} samples from {}", r.samples, file.display());
    print_report(&r);
    Ok(())
}

/// Prints the lines every calibration report shares (after the line naming the samples).
pub(crate) fn print_report(r: &CalibrationReport) {
    let f = &r.five_coefficient;
    println!(
        "mean difference (Eq. 7, heading − azimuth): {:+.2}°",
        r.mean_difference_deg
    );
    println!(
        "the paper's correction (sign rule): {:+.2}° added to every reading",
        r.correction_deg
    );
    println!(
        "5-coefficient model δ(θ) = {:+.3} {:+.3}·sinθ {:+.3}·cosθ {:+.3}·sin2θ {:+.3}·cos2θ  (degrees)",
        f.a_deg, f.b_deg, f.c_deg, f.d_deg, f.e_deg
    );
    println!(
        "residual RMS: offset {:.2}° (max {:.2}°), 5-coefficient {:.3}° (max {:.3}°)",
        r.residual_rms_deg.offset,
        r.residual_max_deg.offset,
        r.residual_rms_deg.five_coefficient,
        r.residual_max_deg.five_coefficient
    );
    if let Some(d) = &r.direction {
        println!(
            "driving towards {:.1}°: add {:+.2}° (5-coefficient) or {:+.2}° (paper offset) to the reading",
            d.direction_deg, d.five_coefficient_deg, d.offset_deg
        );
    }
}
