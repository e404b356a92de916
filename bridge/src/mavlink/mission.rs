//! The mission protocol, as a state machine: messages and the time in, messages out.
//!
//! Upload: `MISSION_COUNT` → `MISSION_REQUEST_INT(seq)` for each item → `MISSION_ACK`. An item
//! that does not come within [`ITEM_TIMEOUT_S`] is requested again, up to [`MAX_RETRIES`]
//! times, then the upload is cancelled. Duplicated or out-of-order items are ignored (the
//! missing one is requested again), and a repeated last item after the end is acknowledged
//! again (its first ACK was lost). The new mission replaces the stored one only when the last
//! item has arrived and every item is valid; on any refusal the stored mission stays as it was.
//!
//! Download: `MISSION_REQUEST_LIST` → `MISSION_COUNT`, then `MISSION_ITEM_INT` for each
//! `MISSION_REQUEST_INT` (and for the legacy `MISSION_REQUEST`).
//!
//! One [`MissionProtocol`] stores one type: the vehicle keeps one for `MAV_MISSION_TYPE_MISSION`
//! and one for `MAV_MISSION_TYPE_FENCE` (the geofence's polygon vertices and circles, as
//! QGroundControl uploads them; [`super::plan::fence_from_items`]); rally points are refused
//! with `MAV_MISSION_UNSUPPORTED`, the type echoed. As in ArduPilot, a mission's item 0 is the
//! home position; it is stored and sent back as uploaded, and execution starts at item 1. A
//! fence has no home item.

// Ground stations still send the legacy messages (MISSION_ITEM, MISSION_REQUEST, SET_MODE,
// MISSION_SET_CURRENT): they are answered, so their deprecation is allowed here.
#![allow(deprecated)]

use ::mavlink::MavlinkVersion;
use num_traits::{FromPrimitive, ToPrimitive};

use super::dialect::{
    MISSION_ACK_DATA, MISSION_COUNT_DATA, MISSION_ITEM_DATA, MISSION_ITEM_INT_DATA,
    MISSION_REQUEST_INT_DATA, MavCmd, MavFrame, MavMessage, MavMissionResult, MavMissionType,
};
use super::{Dest, Out, Peer};

/// An item that has not come within this long is requested again, seconds (wall clock).
pub const ITEM_TIMEOUT_S: f64 = 0.5;
/// Re-requests of one item before the upload is cancelled.
pub const MAX_RETRIES: u32 = 10;
/// The largest mission accepted, items.
pub const MAX_ITEMS: u16 = 10_000;

pub use tramline_core::mission::item::{
    FENCE_CIRCLE_EXCLUSION, FENCE_CIRCLE_INCLUSION, FENCE_RETURN_POINT, FENCE_VERTEX_EXCLUSION,
    FENCE_VERTEX_INCLUSION, FRAME_MISSION, GLOBAL_FRAMES, Item, NAV_WAYPOINT,
};

/// The item of a `MISSION_ITEM_INT`.
pub fn item_from_int(d: &MISSION_ITEM_INT_DATA) -> Item {
    Item {
        seq: d.seq,
        frame: d.frame.to_u8().unwrap_or(u8::MAX),
        command: d.command.to_u16().unwrap_or(u16::MAX),
        current: d.current,
        autocontinue: d.autocontinue,
        params: [d.param1, d.param2, d.param3, d.param4],
        x: d.x,
        y: d.y,
        z: d.z,
    }
}

/// The item of a legacy float `MISSION_ITEM` (degrees converted to ×1e7 in global frames).
pub fn item_from_float(d: &MISSION_ITEM_DATA) -> Item {
    let frame = d.frame.to_u8().unwrap_or(u8::MAX);
    let conv = |v: f32| {
        if GLOBAL_FRAMES.contains(&frame) {
            let e7 = (f64::from(v) * 1e7).round();
            if e7.is_finite() && e7.abs() < 2.1e9 {
                e7 as i32
            } else {
                i32::MAX
            }
        } else {
            v as i32
        }
    };
    Item {
        seq: d.seq,
        frame,
        command: d.command.to_u16().unwrap_or(u16::MAX),
        current: d.current,
        autocontinue: d.autocontinue,
        params: [d.param1, d.param2, d.param3, d.param4],
        x: conv(d.x),
        y: conv(d.y),
        z: d.z,
    }
}

/// What the MAVLink side needs of an [`Item`]: the message that carries it, and the checks an
/// arriving item gets, answered as `MAV_MISSION_RESULT`s.
pub trait MavItem {
    /// The `MISSION_ITEM_INT` that carries this item to `peer`.
    fn to_int(&self, peer: Peer) -> MISSION_ITEM_INT_DATA;
    /// Checks one geofence item as it arrives (`MAV_MISSION_TYPE_FENCE`).
    fn validate_fence(&self) -> Result<(), MavMissionResult>;
    /// Checks one item as it arrives; the error is the `MAV_MISSION_RESULT` to answer.
    fn validate(&self) -> Result<(), MavMissionResult>;
}

impl MavItem for Item {
    /// The `MISSION_ITEM_INT` that carries this item to `peer`.
    fn to_int(&self, peer: Peer) -> MISSION_ITEM_INT_DATA {
        MISSION_ITEM_INT_DATA {
            param1: self.params[0],
            param2: self.params[1],
            param3: self.params[2],
            param4: self.params[3],
            x: self.x,
            y: self.y,
            z: self.z,
            seq: self.seq,
            command: MavCmd::from_u16(self.command).unwrap_or(MavCmd::MAV_CMD_NAV_WAYPOINT),
            target_system: peer.system,
            target_component: peer.component,
            frame: MavFrame::from_u8(self.frame).unwrap_or(MavFrame::MAV_FRAME_GLOBAL),
            current: self.current,
            autocontinue: self.autocontinue,
            mission_type: MavMissionType::MAV_MISSION_TYPE_MISSION,
        }
    }

    /// Checks one geofence item as it arrives (`MAV_MISSION_TYPE_FENCE`): a polygon vertex
    /// (`MAV_CMD_NAV_FENCE_POLYGON_VERTEX_INCLUSION`/`_EXCLUSION`, param1 the polygon's
    /// vertex count, at least 3) or a circle (`MAV_CMD_NAV_FENCE_CIRCLE_INCLUSION`/
    /// `_EXCLUSION`, param1 its radius in metres), at a latitude and longitude; a return
    /// point (`MAV_CMD_NAV_FENCE_RETURN_POINT`) is taken and kept, not used.
    fn validate_fence(&self) -> Result<(), MavMissionResult> {
        if !GLOBAL_FRAMES.contains(&self.frame) {
            return Err(MavMissionResult::MAV_MISSION_UNSUPPORTED_FRAME);
        }
        if !(-900_000_000..=900_000_000).contains(&self.x) {
            return Err(MavMissionResult::MAV_MISSION_INVALID_PARAM5_X);
        }
        if !(-1_800_000_000..=1_800_000_000).contains(&self.y) {
            return Err(MavMissionResult::MAV_MISSION_INVALID_PARAM6_Y);
        }
        let p1 = self.params[0];
        match self.command {
            FENCE_VERTEX_INCLUSION | FENCE_VERTEX_EXCLUSION
                if !(p1.is_finite() && p1 >= 3.0 && p1.fract() == 0.0) =>
            {
                Err(MavMissionResult::MAV_MISSION_INVALID_PARAM1)
            }
            FENCE_CIRCLE_INCLUSION | FENCE_CIRCLE_EXCLUSION
                if !tramline_core::plan::fence_radius_ok(p1) =>
            {
                Err(MavMissionResult::MAV_MISSION_INVALID_PARAM1)
            }
            FENCE_RETURN_POINT
            | FENCE_VERTEX_INCLUSION
            | FENCE_VERTEX_EXCLUSION
            | FENCE_CIRCLE_INCLUSION
            | FENCE_CIRCLE_EXCLUSION => Ok(()),
            _ => Err(MavMissionResult::MAV_MISSION_UNSUPPORTED),
        }
    }

    /// Checks one item as it arrives; the error is the `MAV_MISSION_RESULT` to answer.
    fn validate(&self) -> Result<(), MavMissionResult> {
        if !GLOBAL_FRAMES.contains(&self.frame) && self.frame != FRAME_MISSION {
            return Err(MavMissionResult::MAV_MISSION_UNSUPPORTED_FRAME);
        }
        if self.command == NAV_WAYPOINT && self.frame == FRAME_MISSION && self.seq != 0 {
            // A waypoint needs a position (RTL and the DO_ commands do not).
            return Err(MavMissionResult::MAV_MISSION_UNSUPPORTED_FRAME);
        }
        if GLOBAL_FRAMES.contains(&self.frame) {
            if !(-900_000_000..=900_000_000).contains(&self.x) {
                return Err(MavMissionResult::MAV_MISSION_INVALID_PARAM5_X);
            }
            if !(-1_800_000_000..=1_800_000_000).contains(&self.y) {
                return Err(MavMissionResult::MAV_MISSION_INVALID_PARAM6_Y);
            }
        }
        if !self.z.is_finite() && self.is_nav() {
            return Err(MavMissionResult::MAV_MISSION_INVALID_PARAM7);
        }
        Ok(())
    }
}

#[derive(Debug, Clone)]
struct Upload {
    peer: Peer,
    count: u16,
    items: Vec<Item>,
    last_request_s: f64,
    retries: u32,
}

/// What a message did to the stored mission.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Change {
    /// Nothing.
    None,
    /// A new mission was stored (it may be empty: a clear).
    Replaced,
}

/// The stored mission (or geofence) and the transfers in progress.
#[derive(Debug, Clone)]
pub struct MissionProtocol {
    /// `MAV_MISSION_TYPE_MISSION` or `MAV_MISSION_TYPE_FENCE`: the items this one stores;
    /// others are refused with `MAV_MISSION_UNSUPPORTED`.
    kind: MavMissionType,
    items: Vec<Item>,
    upload: Option<Upload>,
    /// The peer and count of the last completed upload, to re-ACK a repeated last item.
    finished: Option<(Peer, u16)>,
    /// Every mission ever stored gets a new id (MISSION_CURRENT.mission_id, opaque_id).
    id: u32,
}

fn ack(peer: Peer, result: MavMissionResult, mission_type: MavMissionType, id: u32) -> Out {
    Out {
        to: Dest::Link(peer.link),
        msg: MavMessage::MISSION_ACK(MISSION_ACK_DATA {
            target_system: peer.system,
            target_component: peer.component,
            mavtype: result,
            mission_type,
            opaque_id: id,
        }),
    }
}

fn request(peer: Peer, seq: u16, mission_type: MavMissionType) -> Out {
    Out {
        to: Dest::Link(peer.link),
        msg: MavMessage::MISSION_REQUEST_INT(MISSION_REQUEST_INT_DATA {
            seq,
            target_system: peer.system,
            target_component: peer.component,
            mission_type,
        }),
    }
}

const MISSION: MavMissionType = MavMissionType::MAV_MISSION_TYPE_MISSION;
/// `MAV_MISSION_TYPE_FENCE`.
pub const FENCE: MavMissionType = MavMissionType::MAV_MISSION_TYPE_FENCE;

/// Checks one item of a `kind` store.
fn check(kind: MavMissionType, item: &Item) -> Result<(), MavMissionResult> {
    if kind == FENCE {
        item.validate_fence()
    } else {
        item.validate()
    }
}

impl Default for MissionProtocol {
    fn default() -> Self {
        Self::new(MISSION)
    }
}

impl MissionProtocol {
    /// An empty store of `kind` items (`MAV_MISSION_TYPE_MISSION` or `_FENCE`).
    pub fn new(kind: MavMissionType) -> Self {
        Self {
            kind,
            items: Vec::new(),
            upload: None,
            finished: None,
            id: 0,
        }
    }

    /// Checks a whole upload before it replaces the stored items (a fence's polygons must
    /// have their vertices together and as many as they say).
    fn check_all(&self, items: &[Item]) -> Result<(), MavMissionResult> {
        if self.kind == FENCE {
            super::plan::fence_from_items(items)
                .map(|_| ())
                .map_err(|_| MavMissionResult::MAV_MISSION_INVALID_PARAM1)
        } else {
            Ok(())
        }
    }

    /// The stored items (item 0 is home).
    pub fn items(&self) -> &[Item] {
        &self.items
    }

    /// The id of the stored mission (changes with every upload or clear).
    pub fn id(&self) -> u32 {
        self.id
    }

    /// True while an upload is in progress.
    pub fn uploading(&self) -> bool {
        self.upload.is_some()
    }

    /// Stores `items` directly (a mission file at start). Every item is checked.
    ///
    /// # Errors
    ///
    /// The index of the first bad item and the reason.
    pub fn load(&mut self, items: Vec<Item>) -> Result<(), (usize, MavMissionResult)> {
        if items.len() > usize::from(MAX_ITEMS) {
            return Err((items.len(), MavMissionResult::MAV_MISSION_NO_SPACE));
        }
        let items: Vec<Item> = items
            .into_iter()
            .enumerate()
            .map(|(i, it)| Item {
                seq: i as u16,
                ..it
            })
            .collect();
        for (i, it) in items.iter().enumerate() {
            check(self.kind, it).map_err(|e| (i, e))?;
        }
        self.check_all(&items).map_err(|e| (0, e))?;
        self.items = items;
        self.id = self.id.wrapping_add(1);
        Ok(())
    }

    /// `MISSION_COUNT`: starts an upload (0 clears).
    pub fn on_count(
        &mut self,
        now_s: f64,
        peer: Peer,
        d: &MISSION_COUNT_DATA,
        out: &mut Vec<Out>,
    ) -> Change {
        if d.mission_type != self.kind {
            out.push(ack(
                peer,
                MavMissionResult::MAV_MISSION_UNSUPPORTED,
                d.mission_type,
                0,
            ));
            return Change::None;
        }
        self.finished = None;
        if d.count == 0 {
            self.upload = None;
            self.items.clear();
            self.id = self.id.wrapping_add(1);
            self.finished = Some((peer, 0));
            out.push(ack(
                peer,
                MavMissionResult::MAV_MISSION_ACCEPTED,
                self.kind,
                self.id,
            ));
            return Change::Replaced;
        }
        if d.count > MAX_ITEMS {
            self.upload = None;
            out.push(ack(
                peer,
                MavMissionResult::MAV_MISSION_NO_SPACE,
                self.kind,
                0,
            ));
            return Change::None;
        }
        self.upload = Some(Upload {
            peer,
            count: d.count,
            items: Vec::with_capacity(usize::from(d.count)),
            last_request_s: now_s,
            retries: 0,
        });
        out.push(request(peer, 0, self.kind));
        Change::None
    }

    /// `MISSION_ITEM_INT` or `MISSION_ITEM` during an upload.
    pub fn on_item(
        &mut self,
        now_s: f64,
        peer: Peer,
        item: Item,
        mission_type: MavMissionType,
        out: &mut Vec<Out>,
    ) -> Change {
        if mission_type != self.kind {
            out.push(ack(
                peer,
                MavMissionResult::MAV_MISSION_UNSUPPORTED,
                mission_type,
                0,
            ));
            return Change::None;
        }
        let Some(up) = self.upload.as_mut() else {
            // The ACK of a finished upload was lost and the last item came again.
            if let Some((p, count)) = self.finished
                && p == peer
                && count > 0
                && item.seq + 1 == count
            {
                out.push(ack(
                    peer,
                    MavMissionResult::MAV_MISSION_ACCEPTED,
                    self.kind,
                    self.id,
                ));
            }
            return Change::None;
        };
        if up.peer != peer {
            // Another ground station while one uploads: ArduPilot says it is busy.
            out.push(ack(
                peer,
                MavMissionResult::MAV_MISSION_DENIED,
                self.kind,
                0,
            ));
            return Change::None;
        }
        let next = up.items.len() as u16;
        if item.seq >= up.count {
            self.upload = None;
            out.push(ack(
                peer,
                MavMissionResult::MAV_MISSION_INVALID_SEQUENCE,
                self.kind,
                0,
            ));
            return Change::None;
        }
        if item.seq != next {
            // A duplicate or one out of order: ask again for the one we need.
            if item.seq > next {
                out.push(request(peer, next, self.kind));
                up.last_request_s = now_s;
            }
            return Change::None;
        }
        if let Err(result) = check(self.kind, &item) {
            self.upload = None;
            out.push(ack(peer, result, self.kind, 0));
            return Change::None;
        }
        up.items.push(item);
        up.retries = 0;
        up.last_request_s = now_s;
        if up.items.len() == usize::from(up.count) {
            let done = self.upload.take().map(|u| u.items).unwrap_or_default();
            if let Err(result) = self.check_all(&done) {
                out.push(ack(peer, result, self.kind, 0));
                return Change::None;
            }
            self.items = done;
            self.id = self.id.wrapping_add(1);
            self.finished = Some((peer, next + 1));
            out.push(ack(
                peer,
                MavMissionResult::MAV_MISSION_ACCEPTED,
                self.kind,
                self.id,
            ));
            return Change::Replaced;
        }
        out.push(request(peer, next + 1, self.kind));
        Change::None
    }

    /// `MISSION_REQUEST_LIST`: the count, or a refusal for other mission types.
    pub fn on_request_list(
        &mut self,
        peer: Peer,
        mission_type: MavMissionType,
        out: &mut Vec<Out>,
    ) {
        if mission_type != self.kind {
            out.push(ack(
                peer,
                MavMissionResult::MAV_MISSION_UNSUPPORTED,
                mission_type,
                0,
            ));
            return;
        }
        out.push(Out {
            to: Dest::Link(peer.link),
            msg: MavMessage::MISSION_COUNT(MISSION_COUNT_DATA {
                count: self.items.len() as u16,
                target_system: peer.system,
                target_component: peer.component,
                mission_type: self.kind,
                opaque_id: self.id,
            }),
        });
    }

    /// `MISSION_REQUEST_INT` or `MISSION_REQUEST` for a download: the item as `MISSION_ITEM_INT`.
    pub fn on_request(
        &mut self,
        peer: Peer,
        seq: u16,
        mission_type: MavMissionType,
        out: &mut Vec<Out>,
    ) {
        if mission_type != self.kind {
            out.push(ack(
                peer,
                MavMissionResult::MAV_MISSION_UNSUPPORTED,
                mission_type,
                0,
            ));
            return;
        }
        match self.items.get(usize::from(seq)) {
            Some(it) => out.push(Out {
                to: Dest::Link(peer.link),
                msg: MavMessage::MISSION_ITEM_INT(MISSION_ITEM_INT_DATA {
                    mission_type: self.kind,
                    ..it.to_int(peer)
                }),
            }),
            None => out.push(ack(
                peer,
                MavMissionResult::MAV_MISSION_INVALID_SEQUENCE,
                self.kind,
                0,
            )),
        }
    }

    /// `MISSION_CLEAR_ALL`.
    pub fn on_clear(
        &mut self,
        peer: Peer,
        mission_type: MavMissionType,
        out: &mut Vec<Out>,
    ) -> Change {
        if mission_type != self.kind {
            out.push(ack(
                peer,
                MavMissionResult::MAV_MISSION_UNSUPPORTED,
                mission_type,
                0,
            ));
            return Change::None;
        }
        self.upload = None;
        self.items.clear();
        self.id = self.id.wrapping_add(1);
        out.push(ack(
            peer,
            MavMissionResult::MAV_MISSION_ACCEPTED,
            self.kind,
            self.id,
        ));
        Change::Replaced
    }

    /// Re-requests an item that did not come in time; cancels after [`MAX_RETRIES`].
    pub fn tick(&mut self, now_s: f64, out: &mut Vec<Out>) {
        let Some(up) = self.upload.as_mut() else {
            return;
        };
        if now_s - up.last_request_s < ITEM_TIMEOUT_S {
            return;
        }
        if up.retries >= MAX_RETRIES {
            let peer = up.peer;
            self.upload = None;
            out.push(ack(
                peer,
                MavMissionResult::MAV_MISSION_OPERATION_CANCELLED,
                self.kind,
                0,
            ));
            return;
        }
        up.retries += 1;
        up.last_request_s = now_s;
        out.push(request(up.peer, up.items.len() as u16, self.kind));
    }
}

/// A `MISSION_ITEM_INT` as a message, for tests and tools.
pub fn item_message(item: &Item, target: Peer) -> MavMessage {
    MavMessage::MISSION_ITEM_INT(item.to_int(target))
}

/// The version frames are encoded with (for tests that round-trip through bytes).
pub const VERSION: MavlinkVersion = MavlinkVersion::V2;
