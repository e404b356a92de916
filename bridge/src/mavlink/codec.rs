//! Frames to bytes and back, without IO.
//!
//! Outgoing frames are MAVLink 2 from system [`SYSTEM_ID`], component [`COMPONENT_ID`]. Incoming
//! bytes go through the `mavlink` crate's frame decoder: a frame with a bad CRC, an unknown
//! message id or an enum value outside the dialect is skipped and counted by its reason; only
//! an I/O error ends a stream. MAVLink 1 frames are accepted too (old radios and tools).
//!
//! One exception to skipping: a COMMAND_LONG or COMMAND_INT whose command number the dialect
//! does not know still deserves its COMMAND_ACK (`MAV_RESULT_UNSUPPORTED`). Such a frame is
//! decoded as [`Decoded::UnknownCommand`], and [`encode_unsupported_ack`] answers it with the
//! command number echoed, which the typed dialect cannot represent.
//!
//! Frames are encoded unsigned; [`super::signing::Signing::sign`] signs a copy per link when a
//! key is set, and [`raw_frames`] keeps incoming frames raw so their signature can be checked.

use std::io::Cursor;

use ::mavlink::error::{MessageReadError, ParserError};
use ::mavlink::{MAVLinkMessageRaw, MavHeader, MavlinkReader, Message as _};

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

/// A command the dialect does not know, to be answered UNSUPPORTED.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct UnknownCommand {
    /// Who sent it.
    pub header: MavHeader,
    /// The command number.
    pub command: u16,
    /// Its target system.
    pub target_system: u8,
    /// Its target component.
    pub target_component: u8,
}

/// One decoded frame.
// Short-lived, moved once into the inbound queue: boxing the common case would cost more.
#[allow(clippy::large_enum_variant)]
#[derive(Debug, Clone, PartialEq)]
pub enum Decoded {
    /// A message of the dialect.
    Msg(MavHeader, MavMessage),
    /// A COMMAND_LONG / COMMAND_INT with a command number outside the dialect.
    UnknownCommand(UnknownCommand),
}

const COMMAND_INT_ID: u32 = 75;
const COMMAND_LONG_ID: u32 = 76;
const COMMAND_ACK_ID: u32 = 77;

/// Decodes a raw frame (CRC already checked by the frame decoder).
pub fn decode_raw(raw: &MAVLinkMessageRaw, stats: &mut DecodeStats) -> Option<Decoded> {
    let header = MavHeader {
        system_id: raw.system_id(),
        component_id: raw.component_id(),
        sequence: raw.sequence(),
    };
    let id = raw.message_id();
    match MavMessage::parse(raw.version(), id, raw.payload()) {
        Ok(m) => {
            stats.frames += 1;
            Some(Decoded::Msg(header, m))
        }
        Err(ParserError::InvalidEnum { .. }) if id == COMMAND_LONG_ID || id == COMMAND_INT_ID => {
            // Both messages carry the command at bytes 28–29 and the target at 30–31; MAVLink 2
            // trims trailing zeros, so missing bytes are zeros.
            let p = raw.payload();
            let b = |i: usize| p.get(i).copied().unwrap_or(0);
            stats.frames += 1;
            Some(Decoded::UnknownCommand(UnknownCommand {
                header,
                command: u16::from_le_bytes([b(28), b(29)]),
                target_system: b(30),
                target_component: b(31),
            }))
        }
        Err(e) => {
            stats.skip(&e);
            None
        }
    }
}

/// A COMMAND_ACK frame answering `u` with `MAV_RESULT_UNSUPPORTED`.
pub fn encode_unsupported_ack(seq: u8, u: &UnknownCommand) -> Vec<u8> {
    use super::dialect::{COMMAND_ACK_DATA, MavCmd, MavResult};
    let ack = MavMessage::COMMAND_ACK(COMMAND_ACK_DATA {
        // A placeholder with non-zero bytes, so the payload keeps its first two bytes.
        command: MavCmd::MAV_CMD_NAV_WAYPOINT,
        result: MavResult::MAV_RESULT_UNSUPPORTED,
        progress: 0,
        result_param2: 0,
        target_system: u8::try_from(u.header.system_id).unwrap_or(0),
        target_component: u.header.component_id,
    });
    let mut f = encode(seq, &ack);
    // MAVLink 2: STX, len, incompat, compat, seq, sys, comp, id×3, payload, crc×2.
    let len = usize::from(f[1]);
    if f.len() == 10 + len + 2 && len >= 2 {
        f[10..12].copy_from_slice(&u.command.to_le_bytes());
        let crc = ::mavlink::calculate_crc(&f[1..10 + len], MavMessage::extra_crc(COMMAND_ACK_ID));
        f[10 + len..10 + len + 2].copy_from_slice(&crc.to_le_bytes());
    }
    f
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
pub fn decode_datagram(bytes: &[u8], stats: &mut DecodeStats) -> Vec<Decoded> {
    raw_frames(bytes, stats)
        .iter()
        .filter_map(|r| decode_raw(r, stats))
        .collect()
}

/// Every CRC-valid frame in one datagram, undecoded (the signature check needs the raw frame);
/// frames that fail to parse are counted in `stats` and skipped.
pub fn raw_frames(bytes: &[u8], stats: &mut DecodeStats) -> Vec<MAVLinkMessageRaw> {
    let mut reader = MavlinkReader::new(Cursor::new(bytes));
    let mut out = Vec::new();
    // Each successful or failed read consumes at least one byte, so this ends.
    for _ in 0..=bytes.len() {
        match reader.read_any_raw_message::<MavMessage>() {
            Ok(raw) => out.push(raw),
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
        let Decoded::Msg(h0, m0) = &got[0] else {
            panic!("{got:?}")
        };
        let Decoded::Msg(h1, _) = &got[1] else {
            panic!("{got:?}")
        };
        assert_eq!((h0.sequence, h1.sequence), (7, 9));
        assert_eq!(*m0, heartbeat());
    }

    #[test]
    fn an_unknown_command_number_is_answered_unsupported() {
        use crate::mavlink::dialect::{COMMAND_LONG_DATA, MavCmd, MavResult};
        let cmd = MavMessage::COMMAND_LONG(COMMAND_LONG_DATA {
            command: MavCmd::MAV_CMD_NAV_WAYPOINT,
            target_system: 1,
            target_component: 1,
            param1: 1.0,
            ..Default::default()
        });
        // Re-number the command to 31999 (not in the dialect), fixing the CRC.
        let mut f = encode(3, &cmd);
        let len = usize::from(f[1]);
        f[10 + 28..10 + 30].copy_from_slice(&31999u16.to_le_bytes());
        let crc = ::mavlink::calculate_crc(&f[1..10 + len], MavMessage::extra_crc(76));
        f[10 + len..].copy_from_slice(&crc.to_le_bytes());
        let mut st = DecodeStats::default();
        let got = decode_datagram(&f, &mut st);
        let [Decoded::UnknownCommand(u)] = got.as_slice() else {
            panic!("{got:?}")
        };
        assert_eq!(
            (u.command, u.target_system, u.target_component),
            (31999, 1, 1)
        );
        let ack = encode_unsupported_ack(0, u);
        let back = decode_datagram(&ack, &mut st);
        // The ACK for 31999 does not parse into the dialect either: it is itself an unknown
        // command number. Check its bytes instead.
        assert!(back.is_empty() || matches!(back[0], Decoded::Msg(..)));
        let len = usize::from(ack[1]);
        assert_eq!(u16::from_le_bytes([ack[10], ack[11]]), 31999);
        assert_eq!(ack[12], MavResult::MAV_RESULT_UNSUPPORTED as u8);
        let crc = ::mavlink::calculate_crc(&ack[1..10 + len], MavMessage::extra_crc(77));
        assert_eq!(&ack[10 + len..], &crc.to_le_bytes());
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
