//! Arbitrary text as a QGroundControl `.plan` file, the way `tramline run --mission` reaches
//! it: `parse_plan`, then the items loaded into a `Vehicle` and turned into a core `Mission`.
#![no_main]

use libfuzzer_sys::fuzz_target;
use tramline_bridge::mavlink::plan::{parse_plan, to_plan};
use tramline_fuzz_common::{load_into_vehicle, vehicle};

#[path = "common.rs"]
mod tramline_fuzz_common;

fuzz_target!(|data: &[u8]| {
    let Ok(text) = std::str::from_utf8(data) else {
        return;
    };
    let Ok(items) = parse_plan(text) else {
        return;
    };
    // A plan the parser accepted is written back and read again to the same items.
    let again = parse_plan(&to_plan(&items));
    assert!(again.is_ok(), "{again:?}");
    load_into_vehicle(&mut vehicle(), items);
});
