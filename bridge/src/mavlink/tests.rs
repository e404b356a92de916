//! Tests of the vehicle state machine: identity, parameters, the mission protocol (also under
//! packet loss and duplication), and a mission driven to the end in SITL.

#![allow(clippy::unwrap_used, clippy::expect_used, deprecated)]

use tramline_core::autopilot::AutopilotConfig;
use tramline_core::geo::{EnuFrame, LatLon, distance_m};
use tramline_core::sim::SimConfig;

use super::dialect::*;
use super::mission::Item;
use super::mission::MavItem as _;
use super::params::Params;
use super::vehicle::{Mode, Now, Vehicle, VehicleConfig};
use super::{Dest, LinkId, Out, Peer};
use crate::devices::{CompassSource, GpsSource, MotorSink};
use crate::sitl::Sitl;
use tramline_core::mission::item::waypoint_items;

const HOME: (f64, f64) = (36.94, 30.84);
const GCS: Peer = Peer {
    link: LinkId(0),
    system: 255,
    component: 190,
};

/// The vehicle's address, as a ground station targets it.
const VEHICLE: Peer = Peer {
    link: LinkId(0),
    system: 1,
    component: 1,
};

fn vehicle() -> Vehicle {
    let cfg = VehicleConfig {
        autopilot: AutopilotConfig::default(),
        home: LatLon::new(HOME.0, HOME.1).unwrap(),
        version: (0, 1, 0),
    };
    Vehicle::new(cfg, Params::default(), None).unwrap()
}

fn at(t: f64) -> Now {
    Now {
        sim_s: t,
        wall_s: t,
    }
}

fn cmd(command: MavCmd, p: [f32; 7]) -> MavMessage {
    MavMessage::COMMAND_LONG(COMMAND_LONG_DATA {
        param1: p[0],
        param2: p[1],
        param3: p[2],
        param4: p[3],
        param5: p[4],
        param6: p[5],
        param7: p[6],
        command,
        target_system: 1,
        target_component: 1,
        confirmation: 0,
    })
}

fn acks(out: &[Out]) -> Vec<(MavCmd, MavResult)> {
    out.iter()
        .filter_map(|o| match &o.msg {
            MavMessage::COMMAND_ACK(a) => Some((a.command, a.result)),
            _ => None,
        })
        .collect()
}

/// A few north-going waypoints from home.
fn square_items() -> Vec<Item> {
    let f = EnuFrame::new(LatLon::new(HOME.0, HOME.1).unwrap()).unwrap();
    let p = |e: f64, n: f64| {
        let g = f.to_geodetic(tramline_core::geo::En {
            east_m: e,
            north_m: n,
        });
        (g.lat_deg, g.lon_deg)
    };
    waypoint_items(HOME, &[p(0.0, 8.0), p(3.0, 8.0), p(3.0, 0.0)])
}

#[test]
fn ftp_gives_the_parameters_as_they_are_now_to_who_asked() {
    use super::ftp::{self, Packet, op};
    let mut v = vehicle();
    let mut out = Vec::new();
    let set = MavMessage::PARAM_SET(PARAM_SET_DATA {
        param_value: 0.5,
        target_system: 1,
        target_component: 1,
        param_id: super::chars("WP_SPEED"),
        param_type: MavParamType::MAV_PARAM_TYPE_REAL32,
    });
    v.handle(at(0.0), GCS, &set, &mut out);
    let ftp_msg = |p: Packet, target_system: u8| {
        MavMessage::FILE_TRANSFER_PROTOCOL(FILE_TRANSFER_PROTOCOL_DATA {
            target_network: 0,
            target_system,
            target_component: 0,
            payload: p.encode(),
        })
    };
    let replies = |out: &[Out]| -> Vec<Packet> {
        out.iter()
            .filter_map(|o| match &o.msg {
                MavMessage::FILE_TRANSFER_PROTOCOL(f) => {
                    assert_eq!(o.to, Dest::Link(GCS.link));
                    assert_eq!((f.target_system, f.target_component), (255, 190));
                    Some(Packet::parse(&f.payload))
                }
                _ => None,
            })
            .collect()
    };
    // A request for another system is not ours.
    out.clear();
    let open = Packet::request(9, 2, op::OPEN_FILE_RO, 0, ftp::PARAM_FILE.as_bytes());
    v.handle(at(1.0), GCS, &ftp_msg(open.clone(), 7), &mut out);
    assert!(replies(&out).is_empty());
    // Broadcast (target 0, as MAVProxy asks before it has seen a heartbeat) is.
    out.clear();
    v.handle(at(1.0), GCS, &ftp_msg(open, 0), &mut out);
    let r = replies(&out);
    assert_eq!((r[0].opcode, r[0].seq, r[0].session), (op::ACK, 10, 2));
    out.clear();
    let burst = Packet::request(10, 2, op::BURST_READ_FILE, 0, &[]);
    v.handle(at(1.0), GCS, &ftp_msg(burst, 1), &mut out);
    let file: Vec<u8> = replies(&out)
        .iter()
        .filter(|p| p.opcode == op::ACK)
        .flat_map(|p| p.body().to_vec())
        .collect();
    let params = ftp::decode_param_pck(&file).unwrap();
    assert_eq!(params.len(), super::params::PARAMS.len());
    let wp = params.iter().find(|p| p.0 == "WP_SPEED").unwrap();
    assert_eq!(wp.1, 0.5);
}

#[test]
fn heartbeat_and_capabilities() {
    let mut v = vehicle();
    let mut out = Vec::new();
    v.tick(at(0.0), &mut out);
    let hb = out.iter().find_map(|o| match &o.msg {
        MavMessage::HEARTBEAT(h) => Some(h.clone()),
        _ => None,
    });
    let hb = hb.unwrap();
    assert_eq!(hb.mavtype, MavType::MAV_TYPE_GROUND_ROVER);
    assert_eq!(hb.autopilot, MavAutopilot::MAV_AUTOPILOT_ARDUPILOTMEGA);
    assert_eq!(hb.custom_mode, 4);
    assert!(
        hb.base_mode
            .contains(MavModeFlag::MAV_MODE_FLAG_CUSTOM_MODE_ENABLED)
    );
    out.clear();
    v.handle(
        at(0.0),
        GCS,
        &cmd(
            MavCmd::MAV_CMD_REQUEST_MESSAGE,
            [148.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0],
        ),
        &mut out,
    );
    let av = out.iter().find_map(|o| match &o.msg {
        MavMessage::AUTOPILOT_VERSION(a) => Some(a.clone()),
        _ => None,
    });
    let caps = av.unwrap().capabilities;
    assert!(caps.contains(MavProtocolCapability::MAV_PROTOCOL_CAPABILITY_MISSION_INT));
    assert!(caps.contains(MavProtocolCapability::MAV_PROTOCOL_CAPABILITY_MISSION_FENCE));
    assert!(caps.contains(MavProtocolCapability::MAV_PROTOCOL_CAPABILITY_PARAM_ENCODE_C_CAST));
    assert!(caps.contains(MavProtocolCapability::MAV_PROTOCOL_CAPABILITY_FTP));
    assert_eq!(
        acks(&out),
        vec![(
            MavCmd::MAV_CMD_REQUEST_MESSAGE,
            MavResult::MAV_RESULT_ACCEPTED
        )]
    );
    out.clear();
    v.handle(
        at(0.0),
        GCS,
        &cmd(MavCmd::MAV_CMD_NAV_TAKEOFF, [0.0; 7]),
        &mut out,
    );
    assert_eq!(
        acks(&out),
        vec![(
            MavCmd::MAV_CMD_NAV_TAKEOFF,
            MavResult::MAV_RESULT_UNSUPPORTED
        )]
    );
    // For another system: ignored.
    out.clear();
    let mut other = cmd(MavCmd::MAV_CMD_NAV_TAKEOFF, [0.0; 7]);
    if let MavMessage::COMMAND_LONG(c) = &mut other {
        c.target_system = 7;
    }
    v.handle(at(0.0), GCS, &other, &mut out);
    assert!(out.is_empty());
}

#[test]
fn parameters_list_and_set() {
    let mut v = vehicle();
    let mut out = Vec::new();
    v.handle(
        at(0.0),
        GCS,
        &MavMessage::PARAM_REQUEST_LIST(PARAM_REQUEST_LIST_DATA {
            target_system: 1,
            target_component: 1,
        }),
        &mut out,
    );
    let vals: Vec<PARAM_VALUE_DATA> = out
        .iter()
        .filter_map(|o| match &o.msg {
            MavMessage::PARAM_VALUE(p) => Some(p.clone()),
            _ => None,
        })
        .collect();
    assert_eq!(vals.len(), super::params::PARAMS.len());
    for (i, p) in vals.iter().enumerate() {
        assert_eq!(usize::from(p.param_index), i);
        assert_eq!(usize::from(p.param_count), vals.len());
    }
    out.clear();
    let set = |name: &str, value: f32| {
        MavMessage::PARAM_SET(PARAM_SET_DATA {
            param_value: value,
            target_system: 1,
            target_component: 1,
            param_id: super::chars(name),
            param_type: MavParamType::MAV_PARAM_TYPE_REAL32,
        })
    };
    v.handle(at(0.0), GCS, &set("TL_DEADBAND", 4.5), &mut out);
    let pv = out.iter().find_map(|o| match &o.msg {
        MavMessage::PARAM_VALUE(p) => Some(p.clone()),
        _ => None,
    });
    assert_eq!(pv.unwrap().param_value, 4.5);
    assert_eq!(v.params().get("TL_DEADBAND"), 4.5);
    out.clear();
    // Refused, and the old value re-sent.
    v.handle(at(0.0), GCS, &set("TL_DEADBAND", 400.0), &mut out);
    let pv = out.iter().find_map(|o| match &o.msg {
        MavMessage::PARAM_VALUE(p) => Some(p.clone()),
        _ => None,
    });
    assert_eq!(pv.unwrap().param_value, 4.5);
}

/// A ground station's upload, retrying like QGC, through a link that loses and duplicates.
fn upload_through(v: &mut Vehicle, items: &[Item], loss: f64, dup: f64, seed: u64) -> (bool, u32) {
    let mut rng = seed;
    let mut rand = move || {
        rng ^= rng << 13;
        rng ^= rng >> 7;
        rng ^= rng << 17;
        (rng >> 11) as f64 / (1u64 << 53) as f64
    };
    let count = MavMessage::MISSION_COUNT(MISSION_COUNT_DATA {
        count: items.len() as u16,
        target_system: 1,
        target_component: 1,
        mission_type: MavMissionType::MAV_MISSION_TYPE_MISSION,
        opaque_id: 0,
    });
    let mut to_vehicle: Vec<MavMessage> = Vec::new();
    let mut t = 0.0;
    let mut last_gcs_send = 0.0;
    let mut gcs_sent_count = false;
    let mut done = false;
    let mut rounds = 0;
    for _ in 0..20_000 {
        rounds += 1;
        t += 0.01;
        let mut out = Vec::new();
        // GCS → vehicle, lossy.
        if !gcs_sent_count || (t - last_gcs_send > 1.5 && !done) {
            to_vehicle.push(count.clone());
            gcs_sent_count = true;
            last_gcs_send = t;
        }
        for m in std::mem::take(&mut to_vehicle) {
            if rand() < loss {
                continue;
            }
            let copies = if rand() < dup { 2 } else { 1 };
            for _ in 0..copies {
                v.handle(at(t), GCS, &m, &mut out);
            }
        }
        v.tick(at(t), &mut out);
        // Vehicle → GCS, lossy; the GCS answers requests and watches for the ACK.
        for o in out {
            assert!(o.to == Dest::All || o.to == Dest::Link(GCS.link));
            if rand() < loss {
                continue;
            }
            match o.msg {
                MavMessage::MISSION_REQUEST_INT(r) => {
                    let it = items[usize::from(r.seq)];
                    let copies = if rand() < dup { 2 } else { 1 };
                    for _ in 0..copies {
                        to_vehicle.push(super::mission::item_message(&it, VEHICLE));
                    }
                    last_gcs_send = t;
                }
                MavMessage::MISSION_ACK(a) => {
                    assert_eq!(a.mavtype, MavMissionResult::MAV_MISSION_ACCEPTED, "{a:?}");
                    done = true;
                }
                _ => {}
            }
        }
        if done && !v.items().is_empty() {
            break;
        }
    }
    (done, rounds)
}

#[test]
fn upload_survives_loss_and_duplication() {
    let mut items = square_items();
    // A longer mission: 60 items.
    let extra = items[1];
    while items.len() < 60 {
        let mut e = extra;
        e.seq = items.len() as u16;
        e.x += items.len() as i32 * 10;
        items.push(e);
    }
    for seed in 1..=5u64 {
        let mut v = vehicle();
        let (done, _) = upload_through(&mut v, &items, 0.2, 0.2, seed * 7919);
        assert!(done, "seed {seed}: upload did not complete");
        assert_eq!(v.items(), &items[..], "seed {seed}");
    }
}

#[test]
fn invalid_item_is_refused_and_old_mission_kept() {
    let mut v = vehicle();
    let good = square_items();
    let (done, _) = upload_through(&mut v, &good, 0.0, 0.0, 1);
    assert!(done);
    let mut out = Vec::new();
    v.handle(
        at(100.0),
        GCS,
        &MavMessage::MISSION_COUNT(MISSION_COUNT_DATA {
            count: 2,
            target_system: 1,
            target_component: 1,
            mission_type: MavMissionType::MAV_MISSION_TYPE_MISSION,
            opaque_id: 0,
        }),
        &mut out,
    );
    let mut bad = good[1];
    bad.seq = 0;
    bad.x = 950_000_000; // 95° N
    out.clear();
    v.handle(
        at(100.1),
        GCS,
        &super::mission::item_message(&bad, VEHICLE),
        &mut out,
    );
    let ack = out.iter().find_map(|o| match &o.msg {
        MavMessage::MISSION_ACK(a) => Some(a.mavtype),
        _ => None,
    });
    assert_eq!(ack, Some(MavMissionResult::MAV_MISSION_INVALID_PARAM5_X));
    assert_eq!(v.items(), &good[..]);
    // Rally points are refused, the type echoed.
    out.clear();
    v.handle(
        at(101.0),
        GCS,
        &MavMessage::MISSION_COUNT(MISSION_COUNT_DATA {
            count: 2,
            target_system: 1,
            target_component: 1,
            mission_type: MavMissionType::MAV_MISSION_TYPE_RALLY,
            opaque_id: 0,
        }),
        &mut out,
    );
    let ack = out.iter().find_map(|o| match &o.msg {
        MavMessage::MISSION_ACK(a) => Some((a.mavtype, a.mission_type)),
        _ => None,
    });
    assert_eq!(
        ack,
        Some((
            MavMissionResult::MAV_MISSION_UNSUPPORTED,
            MavMissionType::MAV_MISSION_TYPE_RALLY
        ))
    );
    assert_eq!(v.items(), &good[..]);
}

#[test]
fn sitl_mission_runs_to_the_end() {
    let mut v = vehicle();
    let items = square_items();
    v.load_mission(items.clone()).unwrap();
    let mut sitl = Sitl::new(&SimConfig::paper(), v.home(), 0.0, 3).unwrap();
    let mut out = Vec::new();
    let mut reached = Vec::new();
    let mut complete = false;
    let mut armed_at = None;
    let mut done_at: Option<u64> = None;
    for k in 0..6000u64 {
        let t = at(k as f64 * 0.1);
        let g = sitl.take_fix(t.sim_s);
        let c = sitl.take_heading(t.sim_s);
        let w = v.control(t, g, c, sitl.answering(), &mut out);
        sitl.send(t.sim_s, w).unwrap();

        v.tick(t, &mut out);
        if k == 20 {
            v.handle(
                t,
                GCS,
                &cmd(
                    MavCmd::MAV_CMD_COMPONENT_ARM_DISARM,
                    [1.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0],
                ),
                &mut out,
            );
            v.handle(
                t,
                GCS,
                &cmd(
                    MavCmd::MAV_CMD_DO_SET_MODE,
                    [1.0, 10.0, 0.0, 0.0, 0.0, 0.0, 0.0],
                ),
                &mut out,
            );
            assert_eq!(
                acks(&out),
                vec![
                    (
                        MavCmd::MAV_CMD_COMPONENT_ARM_DISARM,
                        MavResult::MAV_RESULT_ACCEPTED
                    ),
                    (MavCmd::MAV_CMD_DO_SET_MODE, MavResult::MAV_RESULT_ACCEPTED)
                ]
            );
            armed_at = Some(k);
        }
        for o in out.drain(..) {
            match o.msg {
                MavMessage::MISSION_ITEM_REACHED(r) => reached.push(r.seq),
                MavMessage::STATUSTEXT(s) if super::text(&s.text) == "Mission complete" => {
                    complete = true
                }
                _ => {}
            }
        }
        if complete {
            if let Some(k0) = done_at {
                if k > k0 + 50 {
                    break;
                }
            } else {
                done_at = Some(k);
            }
        }
    }
    assert!(armed_at.is_some());
    assert_eq!(reached, vec![1, 2, 3]);
    assert!(complete);
    assert!(v.mission_complete());
    assert_eq!(v.mode(), Mode::Auto);
    let (lat, lon) = items[3].lat_lon().unwrap();
    let last = LatLon::new(lat, lon).unwrap();
    let f = EnuFrame::new(last).unwrap();
    let d = distance_m(f.to_local(sitl.truth()), f.to_local(last));
    let est = v.position().unwrap();
    let de = distance_m(f.to_local(est), f.to_local(last));
    eprintln!("final: truth {d:.3} m, estimate {de:.3} m from the last waypoint");
    // Five seconds after the end, the robot rests within WP_RADIUS (0.2 m) of the last point.
    assert!(d < 0.2 && de < 0.2, "stopped {d} m from the last waypoint");
}

#[test]
fn random_messages_never_panic() {
    use ::mavlink::{MavlinkVersion, Message as _};
    let mut v = vehicle();
    let mut x: u64 = 0x9e37_79b9_7f4a_7c15;
    let mut next = move || {
        x ^= x << 13;
        x ^= x >> 7;
        x ^= x << 17;
        x
    };
    let mut out = Vec::new();
    let mut parsed = 0;
    for round in 0..20 {
        for id in 0..13_000u32 {
            let mut payload = [0u8; 255];
            let n = (next() % 256) as usize;
            for b in payload.iter_mut().take(n) {
                *b = next() as u8;
            }
            // Address it to us half of the time, so it is not just ignored.
            if round % 2 == 0 && n > 31 {
                payload[30] = 1;
                payload[31] = 1;
            }
            if let Ok(m) = MavMessage::parse(MavlinkVersion::V2, id, &payload[..n]) {
                parsed += 1;
                v.handle(at(f64::from(round)), GCS, &m, &mut out);
            }
        }
        v.tick(at(f64::from(round)), &mut out);
        let _ = v.control(at(f64::from(round)), None, None, true, &mut out);
        out.clear();
    }
    assert!(parsed > 1000, "{parsed}");
    v.tick(at(100.0), &mut out);
    assert!(
        out.iter()
            .any(|o| matches!(o.msg, MavMessage::HEARTBEAT(_)))
    );
}

/// Runs the vehicle in SITL for `steps` control steps, calling `each(k, vehicle, out)` first.
fn drive(
    v: &mut Vehicle,
    sitl: &mut Sitl,
    from: u64,
    steps: u64,
    mut each: impl FnMut(u64, &mut Vehicle, &mut Vec<Out>),
) -> Vec<Out> {
    let mut all = Vec::new();
    let mut out = Vec::new();
    for k in from..from + steps {
        let t = at(k as f64 * 0.1);
        each(k, v, &mut out);
        let g = sitl.take_fix(t.sim_s);
        let c = sitl.take_heading(t.sim_s);
        let w = v.control(t, g, c, sitl.answering(), &mut out);
        sitl.send(t.sim_s, w).unwrap();
        v.tick(t, &mut out);
        all.append(&mut out);
    }
    all
}

fn set_mode(mode: f32) -> MavMessage {
    cmd(
        MavCmd::MAV_CMD_DO_SET_MODE,
        [1.0, mode, 0.0, 0.0, 0.0, 0.0, 0.0],
    )
}

fn arm() -> MavMessage {
    cmd(
        MavCmd::MAV_CMD_COMPONENT_ARM_DISARM,
        [1.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0],
    )
}

#[test]
fn manual_sticks_drive_and_stop_when_input_stops() {
    let mut v = vehicle();
    let mut sitl = Sitl::new(&SimConfig::paper(), v.home(), 0.0, 3).unwrap();
    drive(&mut v, &mut sitl, 0, 20, |_, _, _| {});
    let mut out = Vec::new();
    v.handle(at(2.0), GCS, &arm(), &mut out);
    v.handle(at(2.0), GCS, &set_mode(0.0), &mut out);
    assert_eq!(v.mode(), Mode::Manual);
    let sticks = MavMessage::MANUAL_CONTROL(MANUAL_CONTROL_DATA {
        x: 500,
        r: 0,
        target: 1,
        ..Default::default()
    });
    // Half stick forward for 2 s: both wheels at half TL_MAN_SPEED.
    drive(&mut v, &mut sitl, 20, 20, |k, v, out| {
        v.handle(at(k as f64 * 0.1), GCS, &sticks, out)
    });
    let w = v.wheels();
    assert!(
        (w.left_mps - 0.5).abs() < 1e-9 && (w.right_mps - 0.5).abs() < 1e-9,
        "{w:?}"
    );
    // Sticks stop coming: the wheels stop within the stick timeout.
    drive(&mut v, &mut sitl, 40, 10, |_, _, _| {});
    assert_eq!(v.wheels().left_mps, 0.0);
    let north = EnuFrame::new(v.home())
        .unwrap()
        .to_local(sitl.truth())
        .north_m;
    assert!(north > 0.5, "drove {north} m north");
}

#[test]
fn guided_reposition_then_rtl_home_then_hold() {
    let mut v = vehicle();
    let mut sitl = Sitl::new(&SimConfig::paper(), v.home(), 0.0, 4).unwrap();
    drive(&mut v, &mut sitl, 0, 20, |_, _, _| {});
    let f = EnuFrame::new(v.home()).unwrap();
    let target = f.to_geodetic(tramline_core::geo::En {
        east_m: 4.0,
        north_m: 3.0,
    });
    let mut out = Vec::new();
    v.handle(at(2.0), GCS, &arm(), &mut out);
    let repo = cmd(
        MavCmd::MAV_CMD_DO_REPOSITION,
        [
            -1.0,
            1.0,
            0.0,
            f32::NAN,
            target.lat_deg as f32,
            target.lon_deg as f32,
            0.0,
        ],
    );
    out.clear();
    v.handle(at(2.0), GCS, &repo, &mut out);
    assert_eq!(
        acks(&out),
        vec![(
            MavCmd::MAV_CMD_DO_REPOSITION,
            MavResult::MAV_RESULT_ACCEPTED
        )]
    );
    assert_eq!(v.mode(), Mode::Guided);
    let outs = drive(&mut v, &mut sitl, 20, 600, |_, _, _| {});
    assert!(
        outs.iter()
            .any(|o| matches!(o.msg, MavMessage::NAV_CONTROLLER_OUTPUT(_)))
    );
    // float lat/lon in COMMAND_LONG: a few centimetres of rounding.
    let d = distance_m(f.to_local(sitl.truth()), f.to_local(target));
    assert!(d < 0.5, "{d} m from the GUIDED target");
    out.clear();
    v.handle(
        at(62.0),
        GCS,
        &cmd(MavCmd::MAV_CMD_NAV_RETURN_TO_LAUNCH, [0.0; 7]),
        &mut out,
    );
    assert_eq!(v.mode(), Mode::Rtl);
    drive(&mut v, &mut sitl, 620, 600, |_, _, _| {});
    assert_eq!(v.mode(), Mode::Hold);
    let d = distance_m(f.to_local(sitl.truth()), f.to_local(v.home()));
    assert!(d < 0.5, "{d} m from home after RTL");
}

#[test]
fn prearm_checks_refuse_without_a_fix_and_force_arms() {
    let mut v = vehicle();
    let mut out = Vec::new();
    v.handle(at(0.0), GCS, &arm(), &mut out);
    assert_eq!(
        acks(&out),
        vec![(
            MavCmd::MAV_CMD_COMPONENT_ARM_DISARM,
            MavResult::MAV_RESULT_FAILED
        )]
    );
    assert!(!v.armed());
    assert!(out.iter().any(|o| matches!(&o.msg, MavMessage::STATUSTEXT(s) if super::text(&s.text).starts_with("PreArm"))));
    out.clear();
    v.handle(
        at(0.0),
        GCS,
        &cmd(
            MavCmd::MAV_CMD_COMPONENT_ARM_DISARM,
            [1.0, 21196.0, 0.0, 0.0, 0.0, 0.0, 0.0],
        ),
        &mut out,
    );
    assert!(v.armed());
    // Armed without sensors: the wheels stay stopped (the autopilot faults).
    let w = v.control(at(0.1), None, None, true, &mut out);
    assert_eq!((w.left_mps, w.right_mps), (0.0, 0.0));
}

#[test]
fn mission_commands_hold_speed_delay_skip_home_and_rtl() {
    let mut v = vehicle();
    let f = EnuFrame::new(v.home()).unwrap();
    let p = |e: f64, n: f64| {
        let g = f.to_geodetic(tramline_core::geo::En {
            east_m: e,
            north_m: n,
        });
        (g.lat_deg, g.lon_deg)
    };
    let mut items = waypoint_items(HOME, &[p(0.0, 5.0), p(4.0, 5.0)]);
    items[1].params[0] = 3.0; // hold 3 s at the first waypoint
    let nav2 = items[2];
    let do_item = |command: u16, params: [f32; 4]| Item {
        seq: 0,
        frame: super::mission::FRAME_MISSION,
        command,
        current: 0,
        autocontinue: 1,
        params,
        x: 0,
        y: 0,
        z: 0.0,
    };
    let speed = do_item(178, [1.0, 0.5, -1.0, 0.0]);
    let delay = do_item(112, [2.0, 0.0, 0.0, 0.0]);
    let camera = do_item(203, [0.0; 4]);
    let set_home = do_item(179, [1.0, 0.0, 0.0, 0.0]);
    let rtl = do_item(20, [0.0; 4]);
    let items = vec![
        items[0], items[1], speed, delay, camera, set_home, nav2, rtl,
    ];
    v.load_mission(items).unwrap();
    let mut sitl = Sitl::new(&SimConfig::paper(), v.home(), 0.0, 5).unwrap();
    drive(&mut v, &mut sitl, 0, 20, |_, _, _| {});
    let mut out = Vec::new();
    v.handle(at(2.0), GCS, &arm(), &mut out);
    v.handle(at(2.0), GCS, &set_mode(10.0), &mut out);
    let mut reached = Vec::new();
    let mut texts = Vec::new();
    let mut max_speed_leg2: f64 = 0.0;
    let mut t_reached1 = None;
    let mut t_moving_again = None;
    let mut t_hold_over = None;
    let mut t_skipped4 = None;
    for k in 20..4000u64 {
        let outs = drive(&mut v, &mut sitl, k, 1, |_, _, _| {});
        let t = k as f64 * 0.1;
        for o in outs {
            match o.msg {
                MavMessage::MISSION_ITEM_REACHED(r) => {
                    reached.push(r.seq);
                    if r.seq == 1 {
                        t_reached1 = Some(t);
                    }
                }
                MavMessage::STATUSTEXT(s) => {
                    let text = super::text(&s.text);
                    if text.contains("#4") {
                        t_skipped4 = Some(t);
                    }
                    texts.push(text);
                }
                _ => {}
            }
        }
        let w = v.wheels();
        let moving = w.left_mps != 0.0 || w.right_mps != 0.0;
        if t_reached1.is_some() && t_hold_over.is_none() && t >= t_reached1.unwrap_or(0.0) + 3.0 {
            t_hold_over = Some(t);
        }
        if t_reached1.is_some() && t_moving_again.is_none() && moving {
            t_moving_again = Some(t);
        }
        if reached.len() == 1 && moving {
            max_speed_leg2 = max_speed_leg2.max(w.left_mps.abs()).max(w.right_mps.abs());
        }
        if v.mission_complete() {
            break;
        }
    }
    assert_eq!(reached, vec![1, 6, 7], "{texts:?}");
    assert!(
        texts.iter().any(|t| t.contains("#4") && t.contains("203")),
        "{texts:?}"
    );
    assert!(texts.contains(&"Mission complete".to_string()));
    // Held 3 s, then drove on at once: as in ArduPilot, CONDITION_DELAY holds back the DO
    // items after it (the camera item #4 and DO_SET_HOME), not the robot.
    let waited = t_moving_again.unwrap() - t_reached1.unwrap();
    assert!(
        (3.0 - 1e-9..4.0).contains(&waited),
        "moved again after {waited} s"
    );
    let delayed = t_skipped4.unwrap() - t_hold_over.unwrap();
    assert!(
        (2.0 - 0.15..2.3).contains(&delayed),
        "item #4 ran {delayed} s after the hold"
    );
    // DO_CHANGE_SPEED 0.5 m/s applies to the next leg.
    assert!(max_speed_leg2 <= 0.5 + 1e-9, "{max_speed_leg2}");
    // Home moved to the first waypoint; RTL went back there.
    let (lat1, lon1) = p(0.0, 5.0);
    let wp1 = LatLon::new(lat1, lon1).unwrap();
    assert!(distance_m(f.to_local(v.home()), f.to_local(wp1)) < 0.3);
    assert!(distance_m(f.to_local(sitl.truth()), f.to_local(v.home())) < 0.3);
}

#[test]
fn xtrack_error_is_positive_left_as_ardupilot() {
    let mut v = vehicle();
    let f = EnuFrame::new(v.home()).unwrap();
    // The robot starts 1 m east (right) of a south–north leg through x = 0.
    let start = f.to_geodetic(tramline_core::geo::En {
        east_m: 1.0,
        north_m: 0.0,
    });
    let p = |e: f64, n: f64| {
        let g = f.to_geodetic(tramline_core::geo::En {
            east_m: e,
            north_m: n,
        });
        (g.lat_deg, g.lon_deg)
    };
    v.load_mission(waypoint_items(HOME, &[p(0.0, 0.0), p(0.0, 30.0)]))
        .unwrap();
    let mut sitl = Sitl::new(&SimConfig::paper(), start, 0.0, 6).unwrap();
    drive(&mut v, &mut sitl, 0, 20, |_, _, _| {});
    let mut out = Vec::new();
    v.handle(at(2.0), GCS, &arm(), &mut out);
    v.handle(at(2.0), GCS, &set_mode(10.0), &mut out);
    // Drive to the first waypoint (0, 0), then a little way up the leg.
    let mut reached_first = false;
    for k in 20..2000u64 {
        let outs = drive(&mut v, &mut sitl, k, 1, |_, _, _| {});
        reached_first |= outs
            .iter()
            .any(|o| matches!(&o.msg, MavMessage::MISSION_ITEM_REACHED(r) if r.seq == 1));
        if reached_first {
            break;
        }
    }
    assert!(reached_first);
    let core_xte = v.last_output().and_then(|o| o.tracking).map(|t| t.xte_m);
    let Some(MavMessage::NAV_CONTROLLER_OUTPUT(n)) =
        v.build(super::telemetry::NAV_CONTROLLER_OUTPUT)
    else {
        panic!("no NAV_CONTROLLER_OUTPUT in AUTO");
    };
    let core_xte = core_xte.unwrap();
    assert!(
        (f64::from(n.xtrack_error) + core_xte).abs() < 1e-6,
        "{n:?} vs {core_xte}"
    );
}

#[test]
fn gcs_failsafe_holds_and_rc_override_drives() {
    let mut v = vehicle();
    let mut sitl = Sitl::new(&SimConfig::paper(), v.home(), 0.0, 7).unwrap();
    let mut out = Vec::new();
    let set = |name: &str, value: f32| {
        MavMessage::PARAM_SET(PARAM_SET_DATA {
            param_value: value,
            target_system: 1,
            target_component: 1,
            param_id: super::chars(name),
            param_type: MavParamType::MAV_PARAM_TYPE_INT8,
        })
    };
    v.handle(at(0.0), GCS, &set("FS_GCS_ENABLE", 1.0), &mut out);
    let hb = MavMessage::HEARTBEAT(HEARTBEAT_DATA {
        mavtype: MavType::MAV_TYPE_GCS,
        autopilot: MavAutopilot::MAV_AUTOPILOT_INVALID,
        ..Default::default()
    });
    let rc = MavMessage::RC_CHANNELS_OVERRIDE(RC_CHANNELS_OVERRIDE_DATA {
        chan1_raw: 1500,
        chan3_raw: 2000,
        target_system: 1,
        target_component: 1,
        ..Default::default()
    });
    drive(&mut v, &mut sitl, 0, 20, |k, v, out| {
        v.handle(at(k as f64 * 0.1), GCS, &hb, out)
    });
    v.handle(at(2.0), GCS, &arm(), &mut out);
    v.handle(at(2.0), GCS, &set_mode(0.0), &mut out);
    // Full throttle on channel 3 while the ground station's heartbeats come.
    drive(&mut v, &mut sitl, 20, 20, |k, v, out| {
        v.handle(at(k as f64 * 0.1), GCS, &hb, out);
        v.handle(at(k as f64 * 0.1), GCS, &rc, out);
    });
    assert!((v.wheels().left_mps - 1.0).abs() < 1e-9, "{:?}", v.wheels());
    assert_eq!(v.mode(), Mode::Manual);
    // The heartbeats stop: after FS_TIMEOUT (5 s) the vehicle holds.
    let outs = drive(&mut v, &mut sitl, 40, 70, |k, v, out| {
        v.handle(at(k as f64 * 0.1), GCS, &rc, out)
    });
    assert_eq!(v.mode(), Mode::Hold);
    assert_eq!(v.wheels().left_mps, 0.0);
    assert!(outs.iter().any(|o| matches!(&o.msg, MavMessage::HEARTBEAT(h) if h.system_status == MavState::MAV_STATE_CRITICAL)));
}

#[test]
fn message_intervals_are_honoured() {
    let mut v = vehicle();
    let mut out = Vec::new();
    let count = |out: &[Out]| {
        out.iter()
            .filter(|o| matches!(o.msg, MavMessage::SYS_STATUS(_)))
            .count()
    };
    v.handle(
        at(0.0),
        GCS,
        &cmd(
            MavCmd::MAV_CMD_SET_MESSAGE_INTERVAL,
            [1.0, 100_000.0, 0.0, 0.0, 0.0, 0.0, 0.0],
        ),
        &mut out,
    );
    assert_eq!(
        acks(&out),
        vec![(
            MavCmd::MAV_CMD_SET_MESSAGE_INTERVAL,
            MavResult::MAV_RESULT_ACCEPTED
        )]
    );
    out.clear();
    for k in 0..100 {
        v.tick(at(f64::from(k) * 0.01 + 0.001), &mut out);
    }
    // 10 Hz over one second of ticks every 10 ms.
    assert!((9..=11).contains(&count(&out)), "{}", count(&out));
    out.clear();
    v.handle(
        at(1.0),
        GCS,
        &cmd(
            MavCmd::MAV_CMD_SET_MESSAGE_INTERVAL,
            [1.0, -1.0, 0.0, 0.0, 0.0, 0.0, 0.0],
        ),
        &mut out,
    );
    out.clear();
    for k in 0..100 {
        v.tick(at(1.0 + f64::from(k) * 0.01), &mut out);
    }
    assert_eq!(count(&out), 0);
}

/// The paper's field (18 lines × 30 m, 0.7 m apart) as a MAVLink mission, driven in AUTO in
/// SITL: every waypoint reached in order, and the cross-track error of the true track on the
/// lines comparable to the core-only replay (`tramline sim`, the same plant and autopilot).
#[test]
fn the_paper_field_through_mavlink() {
    use tramline_core::analysis::signed_xte_m;
    use tramline_core::mission::{FieldPattern, Side};
    let mut v = vehicle();
    let start = v.home();
    let pattern = FieldPattern {
        start,
        bearing_deg: 0.0,
        lines: 18,
        length_m: 30.0,
        spacing_m: 0.7,
        side: Side::default(),
    };
    let wps: Vec<LatLon> = pattern.mission().unwrap().waypoints();
    let pts: Vec<(f64, f64)> = wps.iter().map(|p| (p.lat_deg, p.lon_deg)).collect();
    let items = waypoint_items(HOME, &pts);
    assert_eq!(items.len(), 37);
    v.load_mission(items).unwrap();
    let f = EnuFrame::new(start).unwrap();
    let local: Vec<_> = wps.iter().map(|p| f.to_local(*p)).collect();
    let mut sitl = Sitl::new(&SimConfig::paper(), start, 20.0, 1).unwrap();
    drive(&mut v, &mut sitl, 0, 20, |_, _, _| {});
    let mut out = Vec::new();
    v.handle(at(2.0), GCS, &arm(), &mut out);
    v.handle(at(2.0), GCS, &set_mode(10.0), &mut out);
    let mut reached: Vec<u16> = Vec::new();
    let mut xte_cm: Vec<f64> = Vec::new();
    for k in 20..20_000u64 {
        for o in drive(&mut v, &mut sitl, k, 1, |_, _, _| {}) {
            if let MavMessage::MISSION_ITEM_REACHED(r) = o.msg {
                reached.push(r.seq);
            }
        }
        // Driving line j (items 2j−1 → 2j, 1-based) once item 2j−1 is reached.
        let last = reached.last().copied().unwrap_or(0);
        let w = v.wheels();
        let driving = w.left_mps > 0.0 && w.right_mps > 0.0;
        if last % 2 == 1 && driving {
            let a = local[usize::from(last) - 1];
            let b = local[usize::from(last)];
            let p = f.to_local(sitl.truth());
            xte_cm.push(signed_xte_m(p, a, b).unwrap().abs() * 100.0);
        }
        if v.mission_complete() {
            break;
        }
    }
    assert_eq!(reached, (1..=36).collect::<Vec<u16>>());
    let mean = xte_cm.iter().sum::<f64>() / xte_cm.len() as f64;
    let max = xte_cm.iter().copied().fold(0.0, f64::max);
    eprintln!(
        "field through MAVLink: {} samples, mean |XTE| {mean:.2} cm, max {max:.2} cm",
        xte_cm.len()
    );
    assert!(xte_cm.len() > 4000, "{}", xte_cm.len());
    assert!(mean < 30.0 && max < 60.0, "mean {mean} cm, max {max} cm");
}

fn texts(out: &[Out]) -> Vec<String> {
    out.iter()
        .filter_map(|o| match &o.msg {
            MavMessage::STATUSTEXT(s) => Some(super::text(&s.text)),
            _ => None,
        })
        .collect()
}

#[test]
fn mag_cal_swing_denied_disarmed_cancelled_by_hold_then_fits() {
    let mut v = vehicle();
    let mut sitl = Sitl::new(&SimConfig::paper(), v.home(), 0.0, 5).unwrap();
    drive(&mut v, &mut sitl, 0, 20, |_, _, _| {});
    let mag_cal = cmd(MavCmd::MAV_CMD_DO_START_MAG_CAL, [0.0; 7]);
    let mut out = Vec::new();
    v.handle(at(2.0), GCS, &mag_cal, &mut out);
    assert_eq!(
        acks(&out),
        [(
            MavCmd::MAV_CMD_DO_START_MAG_CAL,
            MavResult::MAV_RESULT_DENIED
        )]
    );
    assert!(texts(&out).iter().any(|t| t.contains("arm first")));
    // Armed: accepted, GUIDED while it drives; HOLD cancels it.
    out.clear();
    v.handle(at(2.0), GCS, &arm(), &mut out);
    v.handle(at(2.0), GCS, &mag_cal, &mut out);
    assert_eq!(
        acks(&out)[1],
        (
            MavCmd::MAV_CMD_DO_START_MAG_CAL,
            MavResult::MAV_RESULT_ACCEPTED
        )
    );
    assert_eq!(v.mode(), Mode::Guided);
    drive(&mut v, &mut sitl, 20, 50, |_, _, _| {});
    assert!(v.wheels().left_mps.abs() + v.wheels().right_mps.abs() > 0.1);
    out.clear();
    v.handle(at(7.0), GCS, &set_mode(4.0), &mut out);
    assert!(texts(&out).contains(&"MagCal: cancelled".to_string()));
    drive(&mut v, &mut sitl, 70, 10, |_, _, _| {});
    assert_eq!(v.wheels().left_mps, 0.0);
    // Again, to the end: the model is fitted and set, and the vehicle holds.
    out.clear();
    v.handle(at(8.0), GCS, &mag_cal, &mut out);
    assert_eq!(v.mode(), Mode::Guided);
    let all = drive(&mut v, &mut sitl, 80, 3000, |_, _, _| {});
    let t = texts(&all);
    assert!(t.iter().any(|s| s.starts_with("MagCal A")), "{t:?}");
    assert!(t.iter().any(|s| s.starts_with("MagCal done")), "{t:?}");
    assert_eq!(v.mode(), Mode::Hold);
    assert_eq!(v.params().get("TL_CAL_MODE"), 2.0);
    let truth = tramline_core::sim::PAPER_TABLE1_DEVIATION.to_array();
    for (name, want) in ["TL_DEV_A", "TL_DEV_B", "TL_DEV_C", "TL_DEV_D", "TL_DEV_E"]
        .iter()
        .zip(truth)
    {
        let got = f64::from(v.params().get(name));
        assert!((got - want).abs() < 0.5, "{name}: {got} against {want}");
    }
}

#[test]
fn a_lost_gps_holds_then_the_mission_resumes_when_the_fix_is_back() {
    let mut v = vehicle();
    v.load_mission(square_items()).unwrap();
    let mut sitl = Sitl::new(&SimConfig::paper(), v.home(), 0.0, 3).unwrap();
    // Arm and AUTO once the estimate is up, drive a while.
    let mut out = drive(&mut v, &mut sitl, 0, 300, |k, v, out| {
        if k == 20 {
            v.handle(at(k as f64 * 0.1), GCS, &arm(), out);
            v.handle(at(k as f64 * 0.1), GCS, &set_mode(10.0), out);
        }
    });
    assert_eq!(v.mode(), Mode::Auto);
    assert!(!texts(&out).iter().any(|t| t.starts_with("Failsafe")));
    // The GPS goes silent for 3 s (unplugged): the vehicle holds and says why.
    out.clear();
    let mut all = Vec::new();
    for k in 300..330u64 {
        let t = at(k as f64 * 0.1);
        let _ = sitl.take_fix(t.sim_s);
        let c = sitl.take_heading(t.sim_s);
        let w = v.control(t, None, c, sitl.answering(), &mut out);
        sitl.send(t.sim_s, w).unwrap();
        v.tick(t, &mut out);
        all.append(&mut out);
        if v.mode() == Mode::Hold {
            assert_eq!(
                w,
                tramline_core::autopilot::WheelCommand::STOP,
                "holding means stopped"
            );
        }
    }
    assert_eq!(v.mode(), Mode::Hold);
    let said = texts(&all);
    assert!(
        said.iter().any(|t| t == "Failsafe: GPS lost: HOLD"),
        "{said:?}"
    );
    assert!(
        said.iter().any(|t| t == "AUTO resumes when it is back"),
        "{said:?}"
    );
    let critical = all.iter().any(|o| {
        matches!(&o.msg, MavMessage::HEARTBEAT(h)
            if h.system_status == MavState::MAV_STATE_CRITICAL)
    });
    assert!(critical, "system_status CRITICAL while held");
    // The fix comes back: AUTO again, and the mission goes on to its end.
    let rest = drive(&mut v, &mut sitl, 330, 3000, |_, _, _| {});
    let said = texts(&rest);
    assert!(
        said.iter().any(|t| t == "Sensors back: resuming AUTO"),
        "{said:?}"
    );
    assert!(said.iter().any(|t| t == "Mission complete"), "{said:?}");
}

// ----- failsafes --------------------------------------------------------------------------------

fn set_param(v: &mut Vehicle, name: &str, value: f32) {
    let mut out = Vec::new();
    v.handle(
        at(0.0),
        GCS,
        &MavMessage::PARAM_SET(PARAM_SET_DATA {
            param_value: value,
            target_system: 1,
            target_component: 1,
            param_id: super::chars(name),
            param_type: MavParamType::MAV_PARAM_TYPE_REAL32,
        }),
        &mut out,
    );
    assert_eq!(v.params().get(name), value, "{name}: {:?}", texts(&out));
}

/// The CRITICAL STATUSTEXTs in `out`.
fn critical(out: &[Out]) -> Vec<String> {
    out.iter()
        .filter_map(|o| match &o.msg {
            MavMessage::STATUSTEXT(s) if s.severity == MavSeverity::MAV_SEVERITY_CRITICAL => {
                Some(super::text(&s.text))
            }
            _ => None,
        })
        .collect()
}

fn status(v: &Vehicle) -> MavState {
    match v.heartbeat() {
        MavMessage::HEARTBEAT(h) => h.system_status,
        _ => unreachable!(),
    }
}

fn gcs_heartbeat() -> MavMessage {
    MavMessage::HEARTBEAT(HEARTBEAT_DATA {
        mavtype: MavType::MAV_TYPE_GCS,
        autopilot: MavAutopilot::MAV_AUTOPILOT_INVALID,
        ..Default::default()
    })
}

/// The failsafe events recorded, as (which, action).
fn fs_events(v: &Vehicle) -> Vec<(&'static str, &'static str)> {
    v.failsafes()
        .events_since(0)
        .map(|(_, e)| (e.which.name(), e.action))
        .collect()
}

/// A vehicle in AUTO on `items` from step 20, driven to step 100 (10 s).
fn auto_running(items: Vec<Item>, seed: u64, setup: impl FnOnce(&mut Vehicle)) -> (Vehicle, Sitl) {
    let mut v = vehicle();
    setup(&mut v);
    v.load_mission(items).unwrap();
    let mut sitl = Sitl::new(&SimConfig::paper(), v.home(), 0.0, seed).unwrap();
    let out = drive(&mut v, &mut sitl, 0, 100, |k, v, out| {
        if k == 20 {
            v.handle(at(2.0), GCS, &arm(), out);
            v.handle(at(2.0), GCS, &set_mode(10.0), out);
        }
    });
    assert_eq!(v.mode(), Mode::Auto, "{:?}", texts(&out));
    assert!(critical(&out).is_empty(), "{:?}", critical(&out));
    (v, sitl)
}

/// Drives one step at a time until `stop` holds (at most `steps`); the step it held at.
fn drive_until(
    v: &mut Vehicle,
    sitl: &mut Sitl,
    from: u64,
    steps: u64,
    all: &mut Vec<Out>,
    mut each: impl FnMut(u64, &mut Vehicle, &mut Vec<Out>),
    stop: impl Fn(&Vehicle) -> bool,
) -> Option<u64> {
    for k in from..from + steps {
        all.extend(drive(v, sitl, k, 1, |k, v, out| each(k, v, out)));
        if stop(v) {
            return Some(k);
        }
    }
    None
}

#[test]
fn gcs_failsafe_rtl_after_fs_timeout_and_critical_clears_when_heartbeats_return() {
    let hb = gcs_heartbeat();
    let (mut v, mut sitl) = auto_running(square_items(), 11, |v| {
        set_param(v, "FS_GCS_ENABLE", 1.0);
        set_param(v, "FS_ACTION", 1.0);
    });
    // Heartbeats until 12.0 s, then silence.
    let mut all = Vec::new();
    drive_until(
        &mut v,
        &mut sitl,
        100,
        21,
        &mut all,
        |k, v, out| v.handle(at(k as f64 * 0.1), GCS, &hb, out),
        |_| false,
    );
    assert_eq!(v.mode(), Mode::Auto);
    let k = drive_until(
        &mut v,
        &mut sitl,
        121,
        100,
        &mut all,
        |_, _, _| {},
        |v| v.mode() == Mode::Rtl,
    )
    .expect("RTL after the heartbeats stop");
    let waited = k as f64 * 0.1 - 12.0;
    assert!(
        waited > 5.0 && waited <= 5.2,
        "RTL {waited:.1} s after the last heartbeat (FS_TIMEOUT 5)"
    );
    assert_eq!(critical(&all), ["Failsafe: GCS lost: RTL"]);
    assert_eq!(status(&v), MavState::MAV_STATE_CRITICAL);
    // The ground station is back: CRITICAL clears, the robot stays in RTL.
    let mut out = Vec::new();
    v.handle(at(k as f64 * 0.1 + 1.0), GCS, &hb, &mut out);
    assert!(texts(&out).contains(&"GCS heartbeat back".to_string()));
    assert_eq!(status(&v), MavState::MAV_STATE_ACTIVE);
    assert_eq!(v.mode(), Mode::Rtl);
    assert_eq!(fs_events(&v), [("gcs", "RTL"), ("gcs", "cleared")]);
}

#[test]
fn gps_below_rtk_float_holds_after_tl_fs_gps_s_then_the_mission_resumes() {
    let (mut v, mut sitl) = auto_running(square_items(), 12, |_| {});
    // The receiver falls back to an autonomous fix (quality 1) at 10 s.
    let mut all = Vec::new();
    let mut k_hold = None;
    for k in 100..200u64 {
        let t = at(k as f64 * 0.1);
        let g = sitl.take_fix(t.sim_s).map(|mut f| {
            f.quality = tramline_core::sensors::FixQuality::Gps;
            f
        });
        let c = sitl.take_heading(t.sim_s);
        let w = v.control(t, g, c, true, &mut all);
        sitl.send(t.sim_s, w).unwrap();
        v.tick(t, &mut all);
        if v.mode() == Mode::Hold {
            assert_eq!(w, tramline_core::autopilot::WheelCommand::STOP);
            k_hold.get_or_insert(k);
        }
    }
    let held = k_hold.expect("HOLD on a poor fix") as f64 * 0.1 - 10.0;
    assert!(
        (4.9..=5.3).contains(&held),
        "HOLD {held:.1} s after the fix fell to GPS (TL_FS_GPS_S 5)"
    );
    assert_eq!(critical(&all), ["Failsafe: GPS below RTK float: HOLD"]);
    assert_eq!(status(&v), MavState::MAV_STATE_CRITICAL);
    // RTK is back: the mission resumes and ends.
    let rest = drive(&mut v, &mut sitl, 200, 3000, |_, _, _| {});
    let said = texts(&rest);
    assert!(
        said.contains(&"Sensors back: resuming AUTO".to_string()),
        "{said:?}"
    );
    assert!(said.contains(&"Mission complete".to_string()), "{said:?}");
    // (The simulated receiver may lose its fix later on its own: only the first two count.)
    assert_eq!(fs_events(&v)[..2], [("gps", "HOLD"), ("gps", "cleared")]);
}

#[test]
fn compass_alarm_and_gate_rejections_hold_after_tl_fs_cmp_s() {
    // The core's own compass timeout set long, so the alarm is what trips.
    let (mut v, mut sitl) = auto_running(square_items(), 13, |v| set_param(v, "TL_CMP_TMO", 30.0));
    let mut all = Vec::new();
    let run = |v: &mut Vehicle,
               sitl: &mut Sitl,
               from: u64,
               bad: &dyn Fn(u64, CompassReading) -> CompassReading,
               all: &mut Vec<Out>| {
        for k in from..from + 60 {
            let t = at(k as f64 * 0.1);
            let g = sitl.take_fix(t.sim_s);
            let c = sitl.take_heading(t.sim_s).map(|c| bad(k, c));
            let w = v.control(t, g, c, true, all);
            sitl.send(t.sim_s, w).unwrap();
            v.tick(t, all);
            if v.mode() == Mode::Hold {
                return Some(k);
            }
        }
        None
    };
    use tramline_core::sensors::CompassReading;
    // HMR3000 alarm: readings without a valid heading from 10 s.
    let k = run(
        &mut v,
        &mut sitl,
        100,
        &|_, c| CompassReading { valid: false, ..c },
        &mut all,
    )
    .expect("HOLD on a compass alarm");
    let held = k as f64 * 0.1 - 10.0;
    assert!(
        (2.9..=3.3).contains(&held),
        "HOLD {held:.1} s into the alarm (TL_FS_CMP_S 3)"
    );
    assert_eq!(critical(&all), ["Failsafe: compass alarm: HOLD"]);
    let back = drive(&mut v, &mut sitl, k + 1, 30, |_, _, _| {});
    assert!(
        texts(&back).contains(&"Sensors back: resuming AUTO".to_string()),
        "{:?}",
        texts(&back)
    );
    // A spinning compass (37° more each reading): the gate rejects every one.
    all.clear();
    let from = k + 31;
    let k2 = run(
        &mut v,
        &mut sitl,
        from,
        &|k, c| CompassReading {
            heading_deg: (c.heading_deg + 37.0 * k as f64).rem_euclid(360.0),
            ..c
        },
        &mut all,
    )
    .expect("HOLD on rejected readings");
    let held = (k2 - from) as f64 * 0.1;
    assert!(
        (2.9..=3.3).contains(&held),
        "HOLD {held:.1} s into the rejections"
    );
    assert_eq!(critical(&all), ["Failsafe: compass rejected: HOLD"]);
    assert_eq!(status(&v), MavState::MAV_STATE_CRITICAL);
}

#[test]
fn estimator_divergence_holds_critical_and_is_logged() {
    let (mut v, mut sitl) = auto_running(square_items(), 14, |v| {
        set_param(v, "BATT_LOW_VOLT", 22.0);
        set_param(v, "BATT_LOW_TIMER", 0.0);
    });
    // A report-only low battery (BATT_FS_LOW_ACT 0) is active: CRITICAL, still in AUTO.
    v.set_motor_status(&roboteq(0, 0, 21.9));
    let out = drive(&mut v, &mut sitl, 100, 1, |_, _, _| {});
    assert_eq!(critical(&out), ["Failsafe: battery low 21.9 V: report"]);
    assert_eq!(v.mode(), Mode::Auto);
    let mut o = *v.last_output().unwrap();
    o.fault = Some(tramline_core::autopilot::Fault::Diverged);
    let mut out = Vec::new();
    v.sensor_policy_on(at(10.1), &o, &mut out);
    assert_eq!(v.mode(), Mode::Hold);
    assert_eq!(critical(&out), ["Failsafe: estimator diverged: HOLD"]);
    assert_eq!(status(&v), MavState::MAV_STATE_CRITICAL);
    o.fault = None;
    out.clear();
    // The report-only battery failsafe does not keep the sensor policy from resuming.
    v.sensor_policy_on(at(10.2), &o, &mut out);
    assert_eq!(v.mode(), Mode::Auto);
    assert_eq!(status(&v), MavState::MAV_STATE_CRITICAL);
    assert_eq!(
        fs_events(&v),
        [
            ("battery_low", "report"),
            ("estimator", "HOLD"),
            ("estimator", "cleared")
        ]
    );
}

fn roboteq(
    faults: u16,
    failures: u64,
    volts: f64,
) -> crate::devices::driver::roboteq::RoboteqStatus {
    crate::devices::driver::roboteq::RoboteqStatus {
        connected: true,
        watchdog_set: true,
        faults: Some(crate::devices::roboteq::FaultFlags(faults)),
        battery_v: Some(volts),
        failures,
        ..Default::default()
    }
}

#[test]
fn motor_faults_and_unacknowledged_commands_stop_then_resume() {
    let (mut v, mut sitl) = auto_running(square_items(), 15, |_| {});
    v.set_motor_status(&roboteq(0, 0, 24.5));
    let mut all = drive(&mut v, &mut sitl, 100, 5, |_, _, _| {});
    assert_eq!(v.mode(), Mode::Auto);
    // ?FF reports an overheat: HOLD, wheels stopped, for as long as the flag stays.
    v.set_motor_status(&roboteq(1, 0, 24.5));
    all.extend(drive(&mut v, &mut sitl, 105, 20, |_, _, _| {}));
    assert_eq!(v.mode(), Mode::Hold);
    assert_eq!(v.wheels(), tramline_core::autopilot::WheelCommand::STOP);
    assert_eq!(critical(&all), ["Failsafe: RoboteQ overheat: HOLD"]);
    assert_eq!(status(&v), MavState::MAV_STATE_CRITICAL);
    // The flag clears: the mission resumes.
    v.set_motor_status(&roboteq(0, 0, 24.5));
    let out = drive(&mut v, &mut sitl, 125, 2, |_, _, _| {});
    let said = texts(&out);
    assert!(
        said.contains(&"Motor controller OK".to_string()),
        "{said:?}"
    );
    assert!(
        said.contains(&"Motors back: resuming AUTO".to_string()),
        "{said:?}"
    );
    assert_eq!(v.mode(), Mode::Auto);
    // A command not acknowledged after its retries (the driver's failure count goes up):
    // HOLD, and AUTO again MOTOR_RECOVERY_S after the last failure.
    v.set_motor_status(&roboteq(0, 1, 24.5));
    let mut all = Vec::new();
    let k0 = 127;
    let k = drive_until(
        &mut v,
        &mut sitl,
        k0,
        60,
        &mut all,
        |_, _, _| {},
        |v| v.mode() == Mode::Auto && v.failsafes().active().is_empty(),
    )
    .expect("AUTO again");
    assert_eq!(
        critical(&all),
        ["Failsafe: RoboteQ not acknowledging: HOLD"]
    );
    let recovered = (k - k0) as f64 * 0.1;
    assert!(
        (1.9..=2.2).contains(&recovered),
        "recovered after {recovered:.1} s (MOTOR_RECOVERY_S 2)"
    );
    assert_eq!(
        fs_events(&v),
        [
            ("motors", "HOLD"),
            ("motors", "cleared"),
            ("motors", "HOLD"),
            ("motors", "cleared")
        ]
    );
}

#[test]
fn battery_low_then_critical_after_the_timer_latched_until_disarmed() {
    let (mut v, mut sitl) = auto_running(square_items(), 16, |v| {
        set_param(v, "BATT_LOW_VOLT", 22.0);
        set_param(v, "BATT_LOW_TIMER", 2.0);
        set_param(v, "BATT_FS_LOW_ACT", 1.0);
        set_param(v, "BATT_CRT_VOLT", 21.0);
        set_param(v, "BATT_FS_CRT_ACT", 2.0);
    });
    let mut all = Vec::new();
    // A 1 s sag to 21.8 V under load: shorter than BATT_LOW_TIMER, nothing.
    v.set_motor_status(&roboteq(0, 0, 21.8));
    all.extend(drive(&mut v, &mut sitl, 100, 10, |_, _, _| {}));
    v.set_motor_status(&roboteq(0, 0, 24.0));
    all.extend(drive(&mut v, &mut sitl, 110, 10, |_, _, _| {}));
    assert!(critical(&all).is_empty(), "{:?}", critical(&all));
    assert_eq!(v.mode(), Mode::Auto);
    // 21.8 V to stay: RTL after 2 s.
    v.set_motor_status(&roboteq(0, 0, 21.8));
    let k = drive_until(
        &mut v,
        &mut sitl,
        120,
        40,
        &mut all,
        |_, _, _| {},
        |v| v.mode() == Mode::Rtl,
    )
    .expect("RTL on a low battery");
    let after = (k - 120) as f64 * 0.1;
    assert!(
        (1.9..=2.1).contains(&after),
        "RTL {after:.1} s below 22 V (BATT_LOW_TIMER 2)"
    );
    assert_eq!(critical(&all), ["Failsafe: battery low 21.8 V: RTL"]);
    // 20.9 V: critical, HOLD.
    all.clear();
    v.set_motor_status(&roboteq(0, 0, 20.9));
    let k = drive_until(
        &mut v,
        &mut sitl,
        k + 1,
        40,
        &mut all,
        |_, _, _| {},
        |v| v.mode() == Mode::Hold,
    )
    .expect("HOLD on a critical battery");
    assert_eq!(critical(&all), ["Failsafe: battery critical 20.9 V: HOLD"]);
    // Resting, the voltage recovers: still latched (CRITICAL) until disarmed.
    v.set_motor_status(&roboteq(0, 0, 23.0));
    drive(&mut v, &mut sitl, k + 1, 30, |_, _, _| {});
    assert_eq!(status(&v), MavState::MAV_STATE_CRITICAL);
    assert_eq!(v.mode(), Mode::Hold);
    let t_now = (k + 30) as f64 * 0.1;
    let mut out = Vec::new();
    v.handle(
        at(t_now),
        GCS,
        &cmd(MavCmd::MAV_CMD_COMPONENT_ARM_DISARM, [0.0; 7]),
        &mut out,
    );
    assert_eq!(status(&v), MavState::MAV_STATE_STANDBY);
    // Below BATT_CRT_VOLT, arming is refused.
    v.set_motor_status(&roboteq(0, 0, 20.9));
    out.clear();
    v.handle(at(t_now), GCS, &arm(), &mut out);
    assert!(!v.armed());
    assert_eq!(critical(&out), ["PreArm: battery critical 20.9 V"]);
    assert_eq!(
        fs_events(&v),
        [
            ("battery_low", "RTL"),
            ("battery_critical", "HOLD"),
            ("battery_low", "cleared"),
            ("battery_critical", "cleared")
        ]
    );
}

/// A U-shaped inclusion fence around home (local metres): arms x ∈ [−5, 5] and [15, 25], the
/// notch between them from y = 5 up to y = 20.
fn u_fence() -> tramline_core::fence::Fence {
    let f = EnuFrame::new(LatLon::new(HOME.0, HOME.1).unwrap()).unwrap();
    let pts = [
        (-5.0, -5.0),
        (25.0, -5.0),
        (25.0, 20.0),
        (15.0, 20.0),
        (15.0, 5.0),
        (5.0, 5.0),
        (5.0, 20.0),
        (-5.0, 20.0),
    ];
    tramline_core::fence::Fence {
        zones: vec![tramline_core::fence::Zone::Polygon {
            inclusion: true,
            points: pts
                .iter()
                .map(|&(e, n)| {
                    f.to_geodetic(tramline_core::geo::En {
                        east_m: e,
                        north_m: n,
                    })
                })
                .collect(),
        }],
    }
}

fn local_items(pts: &[(f64, f64)]) -> Vec<Item> {
    let f = EnuFrame::new(LatLon::new(HOME.0, HOME.1).unwrap()).unwrap();
    let p: Vec<(f64, f64)> = pts
        .iter()
        .map(|&(e, n)| {
            let g = f.to_geodetic(tramline_core::geo::En {
                east_m: e,
                north_m: n,
            });
            (g.lat_deg, g.lon_deg)
        })
        .collect();
    waypoint_items(HOME, &p)
}

/// Uploads `items` of `mission_type` the way a ground station does (COUNT, then each item as
/// it is requested); returns the final MISSION_ACK's result and everything sent.
fn upload_typed(
    v: &mut Vehicle,
    items: &[Item],
    mission_type: MavMissionType,
) -> (Option<MavMissionResult>, Vec<Out>) {
    let mut all = Vec::new();
    let mut out = Vec::new();
    v.handle(
        at(1.0),
        GCS,
        &MavMessage::MISSION_COUNT(MISSION_COUNT_DATA {
            count: items.len() as u16,
            target_system: 1,
            target_component: 1,
            mission_type,
            opaque_id: 0,
        }),
        &mut out,
    );
    for _ in 0..=items.len() {
        let req = out.iter().find_map(|o| match &o.msg {
            MavMessage::MISSION_REQUEST_INT(r) => Some((r.seq, r.mission_type)),
            _ => None,
        });
        let ack = out.iter().find_map(|o| match &o.msg {
            MavMessage::MISSION_ACK(a) => Some(a.mavtype),
            _ => None,
        });
        all.append(&mut out);
        if let Some(a) = ack {
            return (Some(a), all);
        }
        let Some((seq, t)) = req else { break };
        assert_eq!(t, mission_type, "requested with the upload's type");
        let mut m = items[usize::from(seq)].to_int(VEHICLE);
        m.mission_type = mission_type;
        v.handle(at(1.0), GCS, &MavMessage::MISSION_ITEM_INT(m), &mut out);
    }
    (None, all)
}

#[test]
fn a_fence_uploaded_as_fence_items_is_stored_downloaded_saved_and_cleared() {
    let fence_type = MavMissionType::MAV_MISSION_TYPE_FENCE;
    let dir = tempfile::tempdir().unwrap();
    let mut v = vehicle();
    v.set_mission_file(dir.path().join("mission.plan"));
    // The U fence and an exclusion circle, as QGroundControl sends them: 8 vertices with
    // param1 = 8, then the circle with param1 = its radius.
    let mut fence = u_fence();
    let centre = EnuFrame::new(LatLon::new(HOME.0, HOME.1).unwrap())
        .unwrap()
        .to_geodetic(tramline_core::geo::En::new(20.0, 10.0));
    fence.zones.push(tramline_core::fence::Zone::Circle {
        inclusion: false,
        centre,
        radius_m: 2.5,
    });
    let items = super::plan::fence_to_items(&fence);
    assert_eq!(items.len(), 9);
    assert!(
        items[..8]
            .iter()
            .all(|i| i.command == 5001 && i.params[0] == 8.0)
    );
    assert_eq!((items[8].command, items[8].params[0]), (5004, 2.5));
    let (ack, out) = upload_typed(&mut v, &items, fence_type);
    assert_eq!(ack, Some(MavMissionResult::MAV_MISSION_ACCEPTED));
    assert!(
        texts(&out).contains(&"Fence: 2 zones stored".to_string()),
        "{:?}",
        texts(&out)
    );
    // Stored (to the 1e-7° of the items), the mission untouched.
    assert!(v.items().is_empty());
    assert_eq!(v.fence().zones.len(), 2);
    let close = |a: &LatLon, b: &LatLon| {
        (a.lat_deg - b.lat_deg).abs() < 1e-7 && (a.lon_deg - b.lon_deg).abs() < 1e-7
    };
    match (&v.fence().zones[0], &fence.zones[0]) {
        (
            tramline_core::fence::Zone::Polygon { inclusion, points },
            tramline_core::fence::Zone::Polygon { points: want, .. },
        ) => {
            assert!(*inclusion);
            assert!(points.iter().zip(want).all(|(a, b)| close(a, b)) && points.len() == 8);
        }
        z => panic!("{z:?}"),
    }
    // Downloaded as uploaded.
    let mut out = Vec::new();
    v.handle(
        at(2.0),
        GCS,
        &MavMessage::MISSION_REQUEST_LIST(MISSION_REQUEST_LIST_DATA {
            target_system: 1,
            target_component: 1,
            mission_type: fence_type,
        }),
        &mut out,
    );
    let count = out.iter().find_map(|o| match &o.msg {
        MavMessage::MISSION_COUNT(c) => Some((c.count, c.mission_type)),
        _ => None,
    });
    assert_eq!(count, Some((9, fence_type)));
    for (k, want) in items.iter().enumerate() {
        out.clear();
        v.handle(
            at(2.0),
            GCS,
            &MavMessage::MISSION_REQUEST_INT(MISSION_REQUEST_INT_DATA {
                seq: k as u16,
                target_system: 1,
                target_component: 1,
                mission_type: fence_type,
            }),
            &mut out,
        );
        let got = out.iter().find_map(|o| match &o.msg {
            MavMessage::MISSION_ITEM_INT(i) => Some(i.clone()),
            _ => None,
        });
        let got = got.unwrap();
        assert_eq!(got.mission_type, fence_type);
        assert_eq!((got.x, got.y, got.param1), (want.x, want.y, want.params[0]));
    }
    // Saved with the (empty) mission: the plan holds home and the fence's two zones.
    let text = std::fs::read_to_string(dir.path().join("mission.plan")).unwrap();
    assert_eq!(super::plan::parse_fence(&text).unwrap().zones.len(), 2);
    // A polygon cut short is refused whole, and the stored fence stays.
    let mut bad = items[..3].to_vec();
    for b in &mut bad {
        b.params[0] = 4.0;
    }
    bad.push(Item { seq: 3, ..items[8] });
    let (ack, _) = upload_typed(&mut v, &bad, fence_type);
    assert_eq!(ack, Some(MavMissionResult::MAV_MISSION_INVALID_PARAM1));
    assert_eq!(v.fence().zones.len(), 2);
    // A mission item in a fence upload is refused.
    let (ack, _) = upload_typed(&mut v, &square_items()[..2], fence_type);
    assert_eq!(ack, Some(MavMissionResult::MAV_MISSION_UNSUPPORTED));
    // Cleared: no zone, and the plan file goes with the (empty) mission.
    let mut out = Vec::new();
    v.handle(
        at(3.0),
        GCS,
        &MavMessage::MISSION_CLEAR_ALL(MISSION_CLEAR_ALL_DATA {
            target_system: 1,
            target_component: 1,
            mission_type: fence_type,
        }),
        &mut out,
    );
    assert!(v.fence().is_empty());
    assert!(texts(&out).contains(&"Fence cleared".to_string()));
    assert!(!dir.path().join("mission.plan").exists());
}

#[test]
fn fence_refuses_a_mission_outside_and_holds_before_the_robot_crosses() {
    let mut v = vehicle();
    v.set_fence(u_fence());
    set_param(&mut v, "FENCE_ENABLE", 1.0);
    // Item 2 is in the notch, outside: arming and AUTO are refused, naming it.
    v.load_mission(local_items(&[(0.0, 15.0), (10.0, 15.0)]))
        .unwrap();
    let mut sitl = Sitl::new(&SimConfig::paper(), v.home(), 0.0, 17).unwrap();
    drive(&mut v, &mut sitl, 0, 20, |_, _, _| {});
    let mut out = Vec::new();
    v.handle(at(2.0), GCS, &arm(), &mut out);
    assert!(!v.armed());
    assert_eq!(critical(&out), ["PreArm: item 2 outside the fence"]);
    set_param(&mut v, "FENCE_ENABLE", 0.0);
    v.handle(at(2.0), GCS, &arm(), &mut out);
    assert!(v.armed());
    set_param(&mut v, "FENCE_ENABLE", 1.0);
    out.clear();
    v.handle(at(2.0), GCS, &set_mode(10.0), &mut out);
    assert_eq!(
        acks(&out),
        [(MavCmd::MAV_CMD_DO_SET_MODE, MavResult::MAV_RESULT_FAILED)]
    );
    assert_eq!(critical(&out), ["AUTO: item 2 outside the fence"]);
    // Both waypoints inside, the leg between them across the notch: HOLD before the edge.
    v.load_mission(local_items(&[(0.0, 15.0), (20.0, 15.0)]))
        .unwrap();
    out.clear();
    v.handle(at(2.0), GCS, &set_mode(10.0), &mut out);
    assert_eq!(v.mode(), Mode::Auto, "{:?}", texts(&out));
    let mut all = Vec::new();
    let mut least = f64::INFINITY;
    let k = drive_until(
        &mut v,
        &mut sitl,
        20,
        900,
        &mut all,
        |_, _, _| {},
        |v| v.mode() == Mode::Hold,
    )
    .expect("HOLD at the fence");
    assert_eq!(critical(&all), ["Failsafe: fence: HOLD"]);
    assert_eq!(status(&v), MavState::MAV_STATE_CRITICAL);
    // It stops: the true position stays inside by at least 0 m (the margin is 2 m).
    for j in k + 1..k + 40 {
        drive(&mut v, &mut sitl, j, 1, |_, _, _| {});
        least = least.min(v.fence_clearance(sitl.truth()).unwrap());
    }
    let east = EnuFrame::new(v.home())
        .unwrap()
        .to_local(sitl.truth())
        .east_m;
    eprintln!("stopped at east {east:.2} m, {least:.2} m inside the fence (FENCE_MARGIN 2)");
    assert!(least >= 0.0, "{least:.2} m inside");
    assert!(east > 0.5 && east < 5.0, "stopped at east {east:.2} m");
    assert_eq!(v.wheels(), tramline_core::autopilot::WheelCommand::STOP);
    // AUTO again: cleared by the operator, and held again as it drives on, still inside.
    out.clear();
    v.handle(at(k as f64 * 0.1 + 4.0), GCS, &set_mode(10.0), &mut out);
    assert_eq!(v.mode(), Mode::Auto);
    assert!(texts(&out).contains(&"Fence: mode changed by the operator".to_string()));
    let k2 = k + 40;
    for j in k2..k2 + 100 {
        drive(&mut v, &mut sitl, j, 1, |_, _, _| {});
        least = least.min(v.fence_clearance(sitl.truth()).unwrap());
    }
    assert_eq!(v.mode(), Mode::Hold);
    assert!(least >= 0.0, "{least:.2} m inside");
    assert_eq!(
        fs_events(&v),
        [("fence", "HOLD"), ("fence", "cleared"), ("fence", "HOLD")]
    );
    // The fence is saved with the mission.
    let dir = tempfile::tempdir().unwrap();
    v.set_mission_file(dir.path().join("mission.plan"));
    v.save_mission().unwrap();
    let text = std::fs::read_to_string(dir.path().join("mission.plan")).unwrap();
    assert_eq!(super::plan::parse_fence(&text).unwrap(), u_fence());
}

#[test]
fn gcs_failsafe_enable_2_lets_auto_continue_its_mission() {
    let hb = gcs_heartbeat();
    let (mut v, mut sitl) =
        auto_running(square_items(), 18, |v| set_param(v, "FS_GCS_ENABLE", 2.0));
    let mut all = Vec::new();
    drive_until(
        &mut v,
        &mut sitl,
        100,
        10,
        &mut all,
        |k, v, out| v.handle(at(k as f64 * 0.1), GCS, &hb, out),
        |_| false,
    );
    // Silent from 10.9 s: reported at about 16 s, and the mission goes on in AUTO.
    let k = drive_until(
        &mut v,
        &mut sitl,
        110,
        80,
        &mut all,
        |_, _, _| {},
        |v| v.failsafes().is_active(super::failsafe::Which::Gcs),
    )
    .expect("the ground station failsafe");
    let waited = k as f64 * 0.1 - 10.9;
    assert!(waited > 5.0 && waited <= 5.2, "{waited:.1} s");
    assert_eq!(critical(&all), ["Failsafe: GCS lost: AUTO continues"]);
    assert_eq!(v.mode(), Mode::Auto);
    assert_eq!(status(&v), MavState::MAV_STATE_CRITICAL);
    let rest = drive(&mut v, &mut sitl, k + 1, 3000, |_, _, _| {});
    assert!(texts(&rest).contains(&"Mission complete".to_string()));
}

#[test]
fn fence_rtl_goes_home_without_crossing() {
    let mut v = vehicle();
    v.set_fence(u_fence());
    set_param(&mut v, "FENCE_ENABLE", 1.0);
    set_param(&mut v, "FENCE_ACTION", 1.0);
    v.load_mission(local_items(&[(0.0, 15.0), (20.0, 15.0)]))
        .unwrap();
    let mut sitl = Sitl::new(&SimConfig::paper(), v.home(), 0.0, 19).unwrap();
    drive(&mut v, &mut sitl, 0, 20, |k, v, out| {
        if k == 19 {
            v.handle(at(1.9), GCS, &arm(), out);
            v.handle(at(1.9), GCS, &set_mode(10.0), out);
        }
    });
    assert_eq!(v.mode(), Mode::Auto);
    let mut least = f64::INFINITY;
    let mut all = Vec::new();
    for k in 20..1500 {
        all.extend(drive(&mut v, &mut sitl, k, 1, |_, _, _| {}));
        least = least.min(v.fence_clearance(sitl.truth()).unwrap());
        if texts(&all).iter().any(|t| t == "Reached home") {
            break;
        }
    }
    let said = texts(&all);
    assert!(
        said.contains(&"Failsafe: fence: RTL".to_string()),
        "{said:?}"
    );
    assert!(said.contains(&"Reached home".to_string()), "{said:?}");
    assert_eq!(v.mode(), Mode::Hold);
    let home = EnuFrame::new(v.home()).unwrap().to_local(sitl.truth());
    eprintln!(
        "home again at ({:.2}, {:.2}) m, at least {least:.2} m inside all the way",
        home.east_m, home.north_m
    );
    assert!(least >= 0.0, "{least:.2} m inside");
}

/// A waypoint far off (a mistyped coordinate) is refused by name and the robot holds; one at
/// 0,0 is where the robot is, and NAV_CONTROLLER_OUTPUT never shows the distance to 0° N 0° E.
#[test]
fn a_far_waypoint_is_refused_and_zero_zero_is_here() {
    let mut v = vehicle();
    let f = EnuFrame::new(v.home()).unwrap();
    let p = |e: f64, n: f64| {
        let g = f.to_geodetic(tramline_core::geo::En {
            east_m: e,
            north_m: n,
        });
        (g.lat_deg, g.lon_deg)
    };
    let mut items = waypoint_items(HOME, &[p(0.0, 4.0), p(0.0, 0.0), p(0.0, 8.0)]);
    items[2].x = 0;
    items[2].y = 0;
    items[3].x += 100_000_000; // 10° further north: about 1100 km
    v.load_mission(items).unwrap();
    let mut sitl = Sitl::new(&SimConfig::paper(), v.home(), 0.0, 5).unwrap();
    drive(&mut v, &mut sitl, 0, 20, |_, _, _| {});
    let mut out = Vec::new();
    v.handle(at(2.0), GCS, &arm(), &mut out);
    v.handle(at(2.0), GCS, &set_mode(10.0), &mut out);
    let mut texts = Vec::new();
    let mut max_wp_dist = 0u16;
    for k in 20..1500u64 {
        for o in drive(&mut v, &mut sitl, k, 1, |_, _, _| {}) {
            match o.msg {
                MavMessage::STATUSTEXT(s) => texts.push(super::text(&s.text)),
                MavMessage::NAV_CONTROLLER_OUTPUT(n) => max_wp_dist = max_wp_dist.max(n.wp_dist),
                _ => {}
            }
        }
        if v.mode() == Mode::Hold {
            break;
        }
    }
    assert!(
        texts.contains(&"Item #2 at 0,0: the current position".to_string()),
        "{texts:?}"
    );
    let refusal = texts.iter().find(|t| t.starts_with("Item #3: ")).unwrap();
    assert!(refusal.ends_with("m leg > TL_MAX_LEG 3000"), "{refusal}");
    assert_eq!(v.mode(), Mode::Hold);
    assert!(max_wp_dist < 10, "wp_dist {max_wp_dist} m");
    let w = v.wheels();
    assert_eq!((w.left_mps, w.right_mps), (0.0, 0.0));
    assert!(distance_m(f.to_local(sitl.truth()), f.to_local(v.home())) < 5.0);
}

/// SYS_STATUS as ArduPilot sets it, and GPS_RAW_INT that never reports a fix that is gone.
#[test]
fn sensor_health_and_a_lost_fix_are_reported_as_ardupilot_does() {
    use MavSysStatusSensor as S;
    let mut v = vehicle();
    let mut sitl = Sitl::new(&SimConfig::paper(), v.home(), 0.0, 5).unwrap();
    let outs = drive(&mut v, &mut sitl, 0, 30, |_, _, _| {});
    let last_status = |outs: &[Out]| {
        outs.iter()
            .rev()
            .find_map(|o| match &o.msg {
                MavMessage::SYS_STATUS(s) => Some(s.clone()),
                _ => None,
            })
            .unwrap()
    };
    let last_gps = |outs: &[Out]| {
        outs.iter()
            .rev()
            .find_map(|o| match &o.msg {
                MavMessage::GPS_RAW_INT(g) => Some(g.clone()),
                _ => None,
            })
            .unwrap()
    };
    let s = last_status(&outs);
    // No fence: not present, but healthy (MAVProxy says "fence breach" when the bit is clear).
    assert!(
        !s.onboard_control_sensors_present
            .contains(S::MAV_SYS_STATUS_GEOFENCE)
    );
    assert!(
        s.onboard_control_sensors_health
            .contains(S::MAV_SYS_STATUS_GEOFENCE)
    );
    for b in [
        S::MAV_SYS_STATUS_SENSOR_GPS,
        S::MAV_SYS_STATUS_SENSOR_3D_MAG,
        S::MAV_SYS_STATUS_AHRS,
        S::MAV_SYS_STATUS_SENSOR_MOTOR_OUTPUTS,
    ] {
        assert!(s.onboard_control_sensors_present.contains(b), "{b:?}");
        assert!(s.onboard_control_sensors_enabled.contains(b), "{b:?}");
        assert!(s.onboard_control_sensors_health.contains(b), "{b:?}");
    }
    assert!(
        !s.onboard_control_sensors_present
            .contains(S::MAV_SYS_STATUS_LOGGING)
    );
    let g = last_gps(&outs);
    assert_eq!(g.fix_type, GpsFixType::GPS_FIX_TYPE_RTK_FIXED);
    // A fence radius: present; enabled once FENCE_ENABLE is 1; healthy inside it.
    let mut out = Vec::new();
    for (name, value) in [("FENCE_RADIUS", 50.0), ("FENCE_ENABLE", 1.0)] {
        let mut id = [0u8; 16];
        id[..name.len()].copy_from_slice(name.as_bytes());
        v.handle(
            at(3.0),
            GCS,
            &MavMessage::PARAM_SET(PARAM_SET_DATA {
                param_value: value,
                target_system: 1,
                target_component: 1,
                param_id: id.into(),
                param_type: MavParamType::MAV_PARAM_TYPE_REAL32,
            }),
            &mut out,
        );
    }
    v.set_logging(Some(true));
    let outs = drive(&mut v, &mut sitl, 30, 15, |_, _, _| {});
    let s = last_status(&outs);
    for b in [S::MAV_SYS_STATUS_GEOFENCE, S::MAV_SYS_STATUS_LOGGING] {
        assert!(s.onboard_control_sensors_present.contains(b), "{b:?}");
        assert!(s.onboard_control_sensors_enabled.contains(b), "{b:?}");
        assert!(s.onboard_control_sensors_health.contains(b), "{b:?}");
    }
    // The receiver goes quiet: within the GPS timeout (1 s) the fix is still reported; after
    // it, NO_FIX with the last fix's time, and the GPS and AHRS health bits clear.
    let mut all = Vec::new();
    let mut out = Vec::new();
    for k in 45..75u64 {
        let t = at(k as f64 * 0.1);
        let c = sitl.take_heading(t.sim_s);
        let _ = sitl.take_fix(t.sim_s);
        let w = v.control(t, None, c, sitl.answering(), &mut out);
        sitl.send(t.sim_s, w).unwrap();
        v.tick(t, &mut out);
        all.append(&mut out);
    }
    let g = last_gps(&all);
    assert_eq!(g.fix_type, GpsFixType::GPS_FIX_TYPE_NO_FIX);
    assert!(g.time_usec <= 4_500_000, "{}", g.time_usec);
    assert_eq!(g.eph, u16::MAX);
    let s = last_status(&all);
    assert!(
        !s.onboard_control_sensors_health
            .contains(S::MAV_SYS_STATUS_SENSOR_GPS)
    );
    assert!(
        s.onboard_control_sensors_present
            .contains(S::MAV_SYS_STATUS_SENSOR_GPS)
    );
    assert!(
        s.onboard_control_sensors_health
            .contains(S::MAV_SYS_STATUS_SENSOR_3D_MAG)
    );
}

/// A PARAM_SET whose id holds a newline cannot forge a line: the STATUSTEXT (and so the log)
/// carries it escaped.
#[test]
fn text_from_the_wire_is_escaped() {
    let mut v = vehicle();
    let mut out = Vec::new();
    let mut id = [0u8; 16];
    id[..15].copy_from_slice(b"X\nERROR forged!");
    v.handle(
        at(0.0),
        GCS,
        &MavMessage::PARAM_SET(PARAM_SET_DATA {
            param_value: 1.0,
            target_system: 1,
            target_component: 1,
            param_id: id.into(),
            param_type: MavParamType::MAV_PARAM_TYPE_REAL32,
        }),
        &mut out,
    );
    let texts: Vec<String> = out
        .iter()
        .filter_map(|o| match &o.msg {
            MavMessage::STATUSTEXT(s) => Some(super::text(&s.text)),
            _ => None,
        })
        .collect();
    assert_eq!(
        texts,
        vec!["unknown parameter 'X\\nERROR forged!'".to_string()]
    );
    assert!(!texts[0].contains('\n'));
}
