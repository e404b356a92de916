//! The vehicle's state files (docs/run.md, "State files"): `mission.plan` and `vehicle.state`
//! through the public API, as `tramline run` uses them: a restarted vehicle resumes at the
//! stored current item only for the same mission; a damaged file is refused, named, kept aside
//! byte for byte, and the defaults are used; a write that fails leaves the previous file.

#![allow(clippy::unwrap_used, deprecated)]

use std::path::Path;

use tramline_bridge::mavlink::dialect::*;
use tramline_bridge::mavlink::params::Params;
use tramline_bridge::mavlink::vehicle::{Now, Vehicle, VehicleConfig};
use tramline_bridge::mavlink::{LinkId, Peer};
use tramline_bridge::persist::Outcome;
use tramline_core::autopilot::AutopilotConfig;
use tramline_core::geo::LatLon;
use tramline_core::mission::item::waypoint_items;

const HOME: (f64, f64) = (36.94, 30.84);
const GCS: Peer = Peer {
    link: LinkId(0),
    system: 255,
    component: 190,
};
const NOW: Now = Now {
    sim_s: 1.0,
    wall_s: 1.0,
};

fn items(n: usize) -> Vec<tramline_bridge::mavlink::mission::Item> {
    let pts: Vec<(f64, f64)> = (1..=n)
        .map(|i| (HOME.0 + i as f64 * 2e-5, HOME.1))
        .collect();
    waypoint_items(HOME, &pts)
}

/// A vehicle as `tramline run` makes it on `dir`: the stored mission (else `fallback`), then
/// the state file. Returns it and the warnings.
fn start(
    dir: &Path,
    fallback: Option<Vec<tramline_bridge::mavlink::mission::Item>>,
) -> (Vehicle, Vec<String>) {
    let cfg = VehicleConfig {
        autopilot: AutopilotConfig::default(),
        home: LatLon::new(HOME.0, HOME.1).unwrap(),
        version: (0, 1, 0),
    };
    let mut v = Vehicle::new(cfg, Params::default(), None).unwrap();
    let mut warnings = Vec::new();
    let file = dir.join("mission.plan");
    let o = Vehicle::read_mission_file(&file).unwrap();
    if let Some(w) = o.warning() {
        warnings.push(w.to_string());
    }
    let from_state = o.value();
    let stored = from_state.is_some();
    if let Some(m) = from_state.or(fallback) {
        v.load_mission(m).unwrap();
    }
    v.set_mission_file(file);
    if !stored {
        v.save_mission().unwrap();
    }
    v.set_state_file(dir.join("vehicle.state"));
    if let Some((w, _)) = v.restore_state().unwrap() {
        warnings.push(w);
    }
    (v, warnings)
}

fn set_current(v: &mut Vehicle, seq: u16) {
    let mut out = Vec::new();
    let m = MavMessage::COMMAND_LONG(COMMAND_LONG_DATA {
        param1: f32::from(seq),
        command: MavCmd::MAV_CMD_DO_SET_MISSION_CURRENT,
        target_system: 1,
        target_component: 1,
        ..Default::default()
    });
    v.handle(NOW, GCS, &m, &mut out);
    v.tick(NOW, &mut out);
}

fn current(v: &mut Vehicle) -> u16 {
    let mut out = Vec::new();
    let m = MavMessage::COMMAND_LONG(COMMAND_LONG_DATA {
        param1: 42.0, // MISSION_CURRENT
        command: MavCmd::MAV_CMD_REQUEST_MESSAGE,
        target_system: 1,
        target_component: 1,
        ..Default::default()
    });
    v.handle(NOW, GCS, &m, &mut out);
    out.iter()
        .find_map(|o| match &o.msg {
            MavMessage::MISSION_CURRENT(c) => Some(c.seq),
            _ => None,
        })
        .unwrap()
}

#[test]
fn a_restart_resumes_at_the_stored_item_of_the_same_mission_only() {
    let dir = tempfile::tempdir().unwrap();
    let (mut v, w) = start(dir.path(), Some(items(5)));
    assert!(w.is_empty(), "{w:?}");
    set_current(&mut v, 4);
    assert_eq!(current(&mut v), 4);
    let state = std::fs::read_to_string(dir.path().join("vehicle.state")).unwrap();
    assert!(state.contains("\nMISSION_CURRENT 4\n"), "{state}");
    drop(v);

    let (mut v, w) = start(dir.path(), None);
    assert!(w.is_empty(), "{w:?}");
    assert_eq!(current(&mut v), 4);
    drop(v);

    // Another mission: the stored item does not apply.
    std::fs::remove_file(dir.path().join("mission.plan")).unwrap();
    let (mut v, w) = start(dir.path(), Some(items(6)));
    assert!(w.is_empty(), "{w:?}");
    assert_eq!(current(&mut v), 1);
}

#[test]
fn a_damaged_state_file_is_refused_kept_and_the_mission_starts_over() {
    let dir = tempfile::tempdir().unwrap();
    let (mut v, _) = start(dir.path(), Some(items(5)));
    set_current(&mut v, 3);
    drop(v);
    let path = dir.path().join("vehicle.state");
    let text = std::fs::read_to_string(&path).unwrap();
    let damaged = text.replace("MISSION_CURRENT 3", "MISSION_CURRENT 4");
    assert_ne!(damaged, text);
    std::fs::write(&path, &damaged).unwrap();

    let (mut v, w) = start(dir.path(), None);
    assert_eq!(w.len(), 1, "{w:?}");
    assert!(
        w[0].contains("vehicle.state: checksum mismatch") && w[0].contains("vehicle.state.bad-1"),
        "{}",
        w[0]
    );
    assert_eq!(
        std::fs::read_to_string(dir.path().join("vehicle.state.bad-1")).unwrap(),
        damaged
    );
    assert_eq!(current(&mut v), 1);
    assert_eq!(v.home(), LatLon::new(HOME.0, HOME.1).unwrap());
}

#[test]
fn a_truncated_mission_is_refused_kept_and_a_failed_save_keeps_the_old_one() {
    let dir = tempfile::tempdir().unwrap();
    let (v, _) = start(dir.path(), Some(items(3)));
    drop(v);
    let plan = dir.path().join("mission.plan");
    let good = std::fs::read(&plan).unwrap();
    assert!(matches!(
        Vehicle::read_mission_file(&plan).unwrap(),
        Outcome::Loaded(ref m) if m.len() == 4
    ));

    // A save that fails half way (after the temporary file is written: the rename cannot
    // replace a non-empty directory) leaves the old mission.
    let mut v = start(dir.path(), None).0;
    let blocked = dir.path().join("blocked");
    std::fs::create_dir(&blocked).unwrap();
    std::fs::write(blocked.join("x"), "x").unwrap();
    v.set_mission_file(blocked.clone());
    assert!(v.save_mission().is_err());
    assert_eq!(std::fs::read(&plan).unwrap(), good);

    std::fs::write(&plan, &good[..good.len() / 2]).unwrap();
    let (mut v, w) = start(dir.path(), Some(items(2)));
    assert_eq!(w.len(), 1, "{w:?}");
    // The check field is at the end, so it went with the cut: the JSON does not parse.
    assert!(
        w[0].contains("mission.plan: line ") && w[0].contains("EOF while parsing"),
        "{}",
        w[0]
    );
    assert_eq!(
        std::fs::read(dir.path().join("mission.plan.bad-1")).unwrap(),
        &good[..good.len() / 2]
    );
    // The fallback mission (here: as if --mission were given) is stored afresh.
    assert!(matches!(
        Vehicle::read_mission_file(&plan).unwrap(),
        Outcome::Loaded(ref m) if m.len() == 3
    ));
    assert_eq!(current(&mut v), 1);
}
