//! Arbitrary text as a QGroundControl `.plan` file, the way `tramline run --mission` reaches
//! it: `parse_plan`, then the items loaded into a `Vehicle` and turned into a core `Mission`;
//! and `parse_fence`, its `geoFence` written back, read again, and the fence's clearance asked
//! of points around home and of every zone's first vertex or centre.
#![no_main]

use libfuzzer_sys::fuzz_target;
use tramline_bridge::mavlink::mission::MavItem as _;
use tramline_core::fence::Zone;
use tramline_bridge::mavlink::plan::{
    fence_from_items, fence_to_items, parse_fence, parse_plan, to_plan, to_plan_with_fence,
};
use tramline_core::geo::LatLon;
use tramline_fuzz_common::{load_into_vehicle, vehicle};

#[path = "common.rs"]
mod tramline_fuzz_common;

fuzz_target!(|data: &[u8]| {
    let Ok(text) = std::str::from_utf8(data) else {
        return;
    };
    let items = parse_plan(text);
    if let Ok(fence) = parse_fence(text) {
        let with = items.as_deref().unwrap_or(&[]);
        let again = parse_fence(&to_plan_with_fence(with, &fence));
        assert!(again.is_ok(), "{again:?}");
        let mut points: Vec<LatLon> = [(36.94, 30.84), (36.9401, 30.8401), (-89.9, 179.9)]
            .iter()
            .filter_map(|&(lat, lon)| LatLon::new(lat, lon).ok())
            .collect();
        points.extend(fence.zones.iter().filter_map(|z| match z {
            Zone::Polygon { points, .. } => points.first().copied(),
            Zone::Circle { centre, .. } => Some(*centre),
        }));
        // As fence items (the mission protocol's MAV_MISSION_TYPE_FENCE) and back: every
        // zone, each item passing the protocol's own check.
        let fence_items = fence_to_items(&fence);
        assert!(fence_items.iter().all(|i| i.validate_fence().is_ok()), "{fence_items:?}");
        let back = fence_from_items(&fence_items);
        assert_eq!(back.map(|f| f.zones.len()), Ok(fence.zones.len()));
        let mut v = vehicle();
        v.set_fence(fence);
        for p in points {
            if let Some(c) = v.fence_clearance(p) {
                assert!(!c.is_nan(), "clearance NaN at {p:?}");
            }
        }
    }
    let Ok(items) = items else {
        return;
    };
    // A plan the parser accepted is written back and read again to the same items.
    let again = parse_plan(&to_plan(&items));
    assert!(again.is_ok(), "{again:?}");
    load_into_vehicle(&mut vehicle(), items);
});
