//! Arbitrary text as a `QGC WPL 110` `.waypoints` file, the way `tramline run --mission`
//! reaches it: `parse_waypoints`, then the items loaded into a `Vehicle` and turned into a
//! core `Mission`.
#![no_main]

use libfuzzer_sys::fuzz_target;
use tramline_bridge::mavlink::plan::parse_waypoints;
use tramline_fuzz_common::{load_into_vehicle, vehicle};

#[path = "common.rs"]
mod tramline_fuzz_common;

fuzz_target!(|data: &[u8]| {
    let Ok(text) = std::str::from_utf8(data) else {
        return;
    };
    if let Ok(items) = parse_waypoints(text) {
        load_into_vehicle(&mut vehicle(), items);
    }
});
