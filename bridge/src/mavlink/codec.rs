//! Frames to bytes and back, without IO.
//!
//! Outgoing frames are MAVLink 2 from system [`SYSTEM_ID`], component [`COMPONENT_ID`]. Incoming
//! bytes go through the `mavlink` crate's frame decoder: a frame with a bad CRC, an unknown
//! message id or an enum value outside the dialect is skipped and counted by its reason; only
//! an I/O error ends a stream. MAVLink 1 frames are accepted too (old radios and tools).

use std::io::Cursor;

use ::mavlink::error::{MessageReadError, ParserError};
use ::mavlink::{MavHeader, MavlinkReader};

use super::dialect::MavMessage;
use super::{COMPONENT_ID, SYSTEM_ID};

/// Counts of what was skipped while decoding.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct DecodeStats {
    /// Frames decoded.
    pub frames: u64,
    /// Frames whose message id the dialect does not know.
    pub unknown_id: u64,
    /// Frames with a field value the dialect does not define (an enum out of range).
    pub invalid_enum: u64,
    /// Frames that failed otherwise (a payload too long, bad bytes).
    pub bad: u64,
}

impl DecodeStats {
    /// Records a parser error.
    pub fn skip(&mut self, e: &ParserError) {
        match e {
            ParserError::UnknownMessage { .. } => self.unknown_id += 1,
            ParserError::InvalidEnum { .. } => self.invalid_enum += 1,
            _ => self.bad += 1,
        }
    }

    /// Everything that was skipped.
    pub fn skipped(&self) -> u64 {
        self.unknown_id + self.invalid_enum + self.bad
    }
}

/// Encodes `msg` as a MAVLink 2 frame with sequence number `seq`.
pub fn encode(seq: u8, msg: &MavMessage) -> Vec<u8> {
    let header = MavHeader {
        system_id: u32::from(SYSTEM_ID),
        component_id: COMPONENT_ID,
        sequence: seq,
    };
    let mut buf = Vec::with_capacity(64);
    // Writing into a Vec cannot fail.
    let _ = ::mavlink::write_v2_msg(&mut buf, header, msg);
    buf
}

/// Every frame in one datagram (a UDP packet may carry several), skipping bad ones.
pub fn decode_datagram(bytes: &[u8], stats: &mut DecodeStats) -> Vec<(MavHeader, MavMessage)> {
    let mut reader = MavlinkReader::new(Cursor::new(bytes));
    let mut out = Vec::new();
    // Each successful or failed read consumes at least one byte, so this ends.
    for _ in 0..=bytes.len() {
        match reader.read_any_message::<MavMessage>() {
            Ok(m) => {
                stats.frames += 1;
                out.push(m);
            }
            Err(MessageReadError::Parse(e)) => stats.skip(&e),
            Err(MessageReadError::Io(_)) => break,
        }
    }
    out
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used)]
    use super::*;
    use crate::mavlink::dialect::{HEARTBEAT_DATA, MavAutopilot, MavModeFlag, MavState, MavType};

    fn heartbeat() -> MavMessage {
        MavMessage::HEARTBEAT(HEARTBEAT_DATA {
            custom_mode: 10,
            mavtype: MavType::MAV_TYPE_GROUND_ROVER,
            autopilot: MavAutopilot::MAV_AUTOPILOT_ARDUPILOTMEGA,
            base_mode: MavModeFlag::MAV_MODE_FLAG_CUSTOM_MODE_ENABLED,
            system_status: MavState::MAV_STATE_STANDBY,
            mavlink_version: 3,
        })
    }

    #[test]
    fn round_trip_and_garbage_is_skipped() {
        let mut bytes = vec![0x00, 0xfd, 0x55];
        bytes.extend(encode(7, &heartbeat()));
        let mut corrupt = encode(8, &heartbeat());
        let n = corrupt.len();
        corrupt[n - 3] ^= 0xff;
        bytes.extend(corrupt);
        bytes.extend(encode(9, &heartbeat()));
        let mut st = DecodeStats::default();
        let got = decode_datagram(&bytes, &mut st);
        assert_eq!(got.len(), 2);
        assert_eq!(got[0].0.sequence, 7);
        assert_eq!(got[1].0.sequence, 9);
        assert_eq!(got[0].1, heartbeat());
    }

    #[test]
    fn random_bytes_never_panic() {
        let mut x: u32 = 12345;
        for _ in 0..200 {
            let mut b = Vec::new();
            for _ in 0..300 {
                x = x.wrapping_mul(1_103_515_245).wrapping_add(12345);
                b.push((x >> 16) as u8);
            }
            let mut st = DecodeStats::default();
            let _ = decode_datagram(&b, &mut st);
        }
    }
}
