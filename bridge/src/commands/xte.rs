//! `tramline xte --line LAT1,LON1,LAT2,LON2 TRACK.csv`: the paper's XTE analysis of a recorded
//! track. As in the paper, the points go to UTM (all in the zone of the line's start, so a
//! line across a zone boundary stays in one frame) and Eq. 8 is applied there.

use anyhow::Result;
use tramline_core::analysis::line_stats;
use tramline_core::geo::utm::{Hemisphere, to_utm, to_utm_in_zone};
use tramline_core::geo::{GeoError, LatLon};

use crate::cli::XteArgs;
use tramline_bridge::error::InputError;
use tramline_bridge::input::{Table, parse_numbers};
use tramline_bridge::report::LineReport;

/// The statistics of the track in `table` against the line `a`→`b`.
pub fn analyse(table: &Table, a: LatLon, b: LatLon) -> Result<LineReport, InputError> {
    let ua = to_utm(a).map_err(|e| InputError::Arg(format!("--line: {e}")))?;
    let project = |p: LatLon| -> Result<tramline_core::geo::En, GeoError> {
        let hemi: Hemisphere = ua.hemisphere;
        let u = to_utm_in_zone(p, ua.zone, hemi)?;
        Ok(tramline_core::geo::En::new(u.easting_m, u.northing_m))
    };
    let start = project(a).map_err(|e| InputError::Arg(format!("--line: {e}")))?;
    let end = project(b).map_err(|e| InputError::Arg(format!("--line: {e}")))?;
    let c = table.require(&["lat_deg", "lon_deg"])?;
    let time = table.index("time_s");
    let mut points = Vec::with_capacity(table.rows().len());
    let (mut t0, mut t1) = (f64::INFINITY, f64::NEG_INFINITY);
    for row in table.rows() {
        let p = LatLon::new(table.number(row, c[0])?, table.number(row, c[1])?)
            .map_err(|e| table.cell_error(row, c[0], e.to_string()))?;
        points.push(project(p).map_err(|e| table.cell_error(row, c[0], e.to_string()))?);
        if let Some(tc) = time {
            let t = table.number(row, tc)?;
            t0 = t0.min(t);
            t1 = t1.max(t);
        }
    }
    let stats = line_stats(&points, start, end)
        .map_err(|e| InputError::file(table.path(), e.to_string()))?;
    let duration = (time.is_some() && t1 >= t0).then_some(t1 - t0);
    Ok(LineReport::from_stats(1, &stats, duration))
}

/// `tramline xte`.
pub fn main(a: &XteArgs) -> Result<()> {
    let [la1, lo1, la2, lo2] = parse_numbers::<4>("--line", &a.line)?;
    let p1 = LatLon::new(la1, lo1).map_err(|e| InputError::Arg(format!("--line: {e}")))?;
    let p2 = LatLon::new(la2, lo2).map_err(|e| InputError::Arg(format!("--line: {e}")))?;
    let table = Table::read(&a.track)?;
    let r = analyse(&table, p1, p2)?;
    if a.json {
        println!("{}", serde_json::to_string_pretty(&r)?);
        return Ok(());
    }
    println!("{} points of {} against the line", r.n, a.track.display());
    println!(
        "max {:.2} cm  min {:.2} cm  mean {:.2} cm  SD {:.2} cm  SE {:.2} cm  R² {:.4}  RMS {:.2} cm  p95 {:.2} cm{}",
        r.max_xte_cm,
        r.min_xte_cm,
        r.mean_xte_cm,
        r.sd_cm,
        r.se_cm,
        r.r2,
        r.rms_cm,
        r.p95_cm,
        r.duration_s
            .map_or(String::new(), |d| format!("  over {d:.1} s"))
    );
    Ok(())
}
