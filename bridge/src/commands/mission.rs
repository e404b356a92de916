//! `tramline mission field`: the paper's field pattern as a QGroundControl `.plan`.

use tramline_core::geo::LatLon;
use tramline_core::mission::{FieldPattern, Side};

use crate::cli::{FieldArgs, MissionCommand};
use crate::error::InputError;
use crate::input::parse_numbers;
use crate::mavlink::plan;
use crate::tracks::write_atomic;

/// Runs `tramline mission …`.
///
/// # Errors
///
/// Bad arguments ([`InputError`]) or a file that cannot be written.
pub fn main(c: &MissionCommand) -> anyhow::Result<()> {
    match c {
        MissionCommand::Field(a) => field(a),
    }
}

fn field(a: &FieldArgs) -> anyhow::Result<()> {
    let [lat, lon] = parse_numbers::<2>("--home", &a.home)?;
    let start = LatLon::new(lat, lon).map_err(|e| InputError::Arg(format!("--home: {e}")))?;
    let pattern = FieldPattern {
        start,
        bearing_deg: a.bearing,
        lines: a.lines,
        length_m: a.length,
        spacing_m: a.spacing,
        side: Side::default(),
    };
    let mission = pattern
        .mission()
        .map_err(|e| InputError::Arg(format!("field pattern: {e}")))?;
    let pts: Vec<(f64, f64)> = mission
        .waypoints()
        .iter()
        .map(|p| (p.lat_deg, p.lon_deg))
        .collect();
    let items = plan::waypoint_items((start.lat_deg, start.lon_deg), &pts);
    write_atomic(&a.out, plan::to_plan(&items).as_bytes())?;
    println!(
        "{}: {} lines of {} m, {} m apart, bearing {}°: {} waypoints (item 0 home)",
        a.out.display(),
        a.lines,
        a.length,
        a.spacing,
        a.bearing,
        pts.len()
    );
    Ok(())
}
