//! Mission files on disk: a `.plan` or `QGC WPL 110` file read into items (the formats are
//! [`tramline_core::plan`]'s; this module adds the file and names it in errors).

use std::path::Path;

use crate::error::InputError;
use tramline_core::fence::Fence;
use tramline_core::mission::item::Item;
pub use tramline_core::plan::{
    fence_from_items, fence_to_items, parse, parse_fence, parse_plan, parse_waypoints, to_plan,
    to_plan_with_fence, to_waypoints,
};

/// Reads a mission file: a `.plan` (by its extension, or text starting with `{`), else
/// `QGC WPL 110`.
///
/// # Errors
///
/// [`InputError`] naming the file (and line).
pub fn load(path: &Path) -> Result<Vec<Item>, InputError> {
    let text = std::fs::read_to_string(path).map_err(|e| InputError::file(path, e.to_string()))?;
    let ext = path.extension().and_then(|e| e.to_str()).unwrap_or("");
    let r = if ext == "plan" {
        parse_plan(&text)
    } else {
        parse(&text)
    };
    r.map_err(|e| InputError::file(path, e.to_string()))
}

/// The geofence of a mission file: a `.plan`'s `geoFence`; none for a `.waypoints` file.
///
/// # Errors
///
/// [`InputError`] naming the file and the zone.
pub fn load_fence(path: &Path) -> Result<Fence, InputError> {
    let text = std::fs::read_to_string(path).map_err(|e| InputError::file(path, e.to_string()))?;
    if !text.trim_start().starts_with('{') {
        return Ok(Fence::default());
    }
    parse_fence(&text).map_err(|e| InputError::file(path, e.to_string()))
}
