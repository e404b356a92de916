//! The driven tracks as files: `tracks.csv` (every control tick) and `tracks.geojson`
//! (reference lines and driven tracks, for QGIS or ArcGIS, where the paper did its analysis).
//!
//! Every file is written to a temporary name beside its target and renamed into place when
//! complete, so a failed run never leaves a partial file that looks whole.

use std::io::Write;
use std::path::Path;

use crate::error::FileError;
use serde_json::{Value, json};
use tramline_core::geo::EnuFrame;
use tramline_core::mission::Mission;
use tramline_core::trial::TrialRecord;

/// Writes `bytes` to `path` atomically (temporary file, fsync, rename).
pub fn write_atomic(path: &Path, bytes: &[u8]) -> Result<(), FileError> {
    let name = path
        .file_name()
        .map(|n| n.to_string_lossy().into_owned())
        .unwrap_or_else(|| "out".into());
    let tmp = path.with_file_name(format!(".{name}.tmp"));
    let write = || -> std::io::Result<()> {
        let mut f = std::fs::File::create(&tmp)?;
        f.write_all(bytes)?;
        f.sync_all()?;
        std::fs::rename(&tmp, path)
    };
    write()
        .inspect_err(|_| {
            let _ = std::fs::remove_file(&tmp);
        })
        .map_err(FileError::at("writing", path))
}

/// The column names of `tracks.csv`, in order.
pub const CSV_COLUMNS: [&str; 27] = [
    "time_s",
    "leg",
    "line",
    "state",
    "fault",
    "true_east_m",
    "true_north_m",
    "true_lat_deg",
    "true_lon_deg",
    "true_heading_deg",
    "est_east_m",
    "est_north_m",
    "est_heading_deg",
    "gps_lat_deg",
    "gps_lon_deg",
    "gps_quality",
    "compass_heading_deg",
    "compass_valid",
    "calibrated_heading_deg",
    "left_mps",
    "right_mps",
    "left_cmd",
    "right_cmd",
    "heading_error_deg",
    "xte_est_m",
    "xte_true_m",
    "xte_gps_m",
];

/// `tracks.csv`: one row per control tick. Empty cells where a value does not exist (no
/// estimate yet, no GPS fix).
pub fn csv_bytes(frame: &EnuFrame, records: &[TrialRecord]) -> Result<Vec<u8>, csv::Error> {
    let mut w = csv::Writer::from_writer(Vec::with_capacity(records.len() * 300));
    w.write_record(CSV_COLUMNS)?;
    let f = |v: f64| {
        if v.is_finite() {
            format!("{v:.6}")
        } else {
            String::new()
        }
    };
    let o = |v: Option<f64>| v.map_or(String::new(), f);
    for r in records {
        let out = &r.output;
        let truth_ll = frame.to_geodetic(r.truth.position);
        let est = out.estimate;
        let (lc, rc) = out.wheels.roboteq();
        w.write_record([
            format!("{:.2}", r.time_s),
            out.leg_index.to_string(),
            out.line.map_or(String::new(), |l| l.to_string()),
            out.state.code().to_string(),
            out.fault
                .map_or(String::new(), |x| format!("{x:?}").to_lowercase()),
            f(r.truth.position.east_m),
            f(r.truth.position.north_m),
            format!("{:.9}", truth_ll.lat_deg),
            format!("{:.9}", truth_ll.lon_deg),
            f(r.truth.heading_deg),
            o(est.map(|e| e.position.east_m)),
            o(est.map(|e| e.position.north_m)),
            o(est.map(|e| e.heading_deg)),
            format!("{:.9}", r.gps.position.lat_deg),
            format!("{:.9}", r.gps.position.lon_deg),
            r.gps.quality.gga_code().to_string(),
            f(r.compass.heading_deg),
            u8::from(r.compass.valid).to_string(),
            o(out.calibrated_heading_deg),
            f(out.wheels.left_mps),
            f(out.wheels.right_mps),
            lc.to_string(),
            rc.to_string(),
            o(out.tracking.map(|t| t.heading_error_deg)),
            o(out.tracking.map(|t| t.xte_m)),
            f(r.xte_true_m),
            f(r.xte_gps_m),
        ])?;
    }
    w.into_inner().map_err(|e| csv::Error::from(e.into_error()))
}

/// `tracks.geojson`: a FeatureCollection of the reference lines (`kind: "reference"`) and the
/// true tracks driven on each line (`kind: "track"`), in WGS84 longitude, latitude order.
///
/// GeoJSON is plain JSON with a fixed shape; `serde_json` writes it, no GIS crate is needed.
pub fn geojson(frame: &EnuFrame, mission: &Mission, records: &[TrialRecord]) -> Value {
    let mut features = Vec::new();
    for leg in mission.legs() {
        if let Some(line) = leg.line {
            features.push(json!({
                "type": "Feature",
                "properties": { "kind": "reference", "line": line },
                "geometry": { "type": "LineString", "coordinates": [
                    [leg.from.lon_deg, leg.from.lat_deg], [leg.to.lon_deg, leg.to.lat_deg]
                ]}
            }));
        }
    }
    let mut current: Option<(u32, usize, Vec<Value>)> = None;
    let flush = |c: Option<(u32, usize, Vec<Value>)>, features: &mut Vec<Value>| {
        if let Some((line, _, coords)) = c {
            features.push(json!({
                "type": "Feature",
                "properties": { "kind": "track", "line": line },
                "geometry": { "type": "LineString", "coordinates": coords }
            }));
        }
    };
    for r in records {
        let Some(line) = r.output.line else { continue };
        if current.as_ref().is_none_or(|c| c.1 != r.output.leg_index) {
            flush(current.take(), &mut features);
            current = Some((line, r.output.leg_index, Vec::new()));
        }
        if let Some(c) = current.as_mut() {
            let p = frame.to_geodetic(r.truth.position);
            c.2.push(json!([p.lon_deg, p.lat_deg]));
        }
    }
    flush(current.take(), &mut features);
    json!({ "type": "FeatureCollection", "features": features })
}
