//! What the targets share: a vehicle as the bridge builds one (mission and MAVLink targets) and
//! the chunking of a byte stream (the decoder targets).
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

/// `stream` cut into chunks of 1..=16 bytes, sizes from a small generator seeded by `seed`.
pub fn chunks(stream: &[u8], seed: u8) -> impl Iterator<Item = &[u8]> {
    let mut state = u32::from(seed) | 1;
    let mut rest = stream;
    std::iter::from_fn(move || {
        if rest.is_empty() {
            return None;
        }
        state = state.wrapping_mul(1_103_515_245).wrapping_add(12_345);
        let n = (((state >> 16) % 16) as usize + 1).min(rest.len());
        let (a, b) = rest.split_at(n);
        rest = b;
        Some(a)
    })
}

/// The decoder targets' check: `data`'s first byte seeds the chunk sizes and the rest is the
/// stream, fed to one decoder (`new`) whole and to another in [`chunks`]; the chunking must not
/// change what they decode nor what they count. Returns the stream (`None`: no data).
pub fn check_chunking<D, T: std::fmt::Debug, S: std::fmt::Debug>(
    data: &[u8],
    new: fn() -> D,
    feed: fn(&mut D, &[u8]) -> Vec<T>,
    stats: for<'a> fn(&'a D) -> &'a S,
) -> Option<&[u8]> {
    let (&seed, stream) = data.split_first()?;
    let mut whole = new();
    let all = feed(&mut whole, stream);
    let mut split = new();
    let mut got = Vec::new();
    for chunk in chunks(stream, seed) {
        got.extend(feed(&mut split, chunk));
    }
    assert_eq!(
        format!("{all:?}"),
        format!("{got:?}"),
        "chunking changed the result"
    );
    assert_eq!(
        format!("{:?}", stats(&whole)),
        format!("{:?}", stats(&split))
    );
    Some(stream)
}
