//! What the mission and MAVLink targets share: a vehicle as the bridge builds one.
#![allow(dead_code)]

use tramline_bridge::mavlink::mission::Item;
use tramline_bridge::mavlink::params::Params;
use tramline_bridge::mavlink::vehicle::{Vehicle, VehicleConfig, waypoints_mission};
use tramline_core::autopilot::AutopilotConfig;
use tramline_core::geo::LatLon;

/// A vehicle at the test suite's home with default parameters and no files.
pub fn vehicle() -> Vehicle {
    let home = LatLon::new(36.94, 30.84).expect("a valid home");
    let cfg = VehicleConfig {
        autopilot: AutopilotConfig::default(),
        home,
        version: (0, 1, 0),
    };
    Vehicle::new(cfg, Params::default(), None).expect("the default vehicle")
}

/// Loads parsed items as `tramline run --mission` does; refusals are fine, panics are not.
pub fn load_into_vehicle(v: &mut Vehicle, items: Vec<Item>) {
    let _ = waypoints_mission(&items);
    if v.load_mission(items.clone()).is_ok() {
        assert_eq!(v.items().len(), items.len());
    }
}
