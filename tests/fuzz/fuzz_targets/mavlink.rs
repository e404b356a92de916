//! Arbitrary bytes as MAVLink traffic into `Vehicle::handle`, with `Vehicle::tick` between
//! messages, the way the bridge's links drive the vehicle.
//!
//! The input is a sequence of records `[op, a, b, len, payload…]`:
//! - `op % 4 == 0`: `len` bytes of raw datagram through `codec::decode_datagram` (the frame
//!   decoder with its CRC check, as a UDP link does);
//! - `op % 4 == 1`: the payload parsed by the mavlink crate as the message `a` of the messages
//!   the vehicle handles (CRC skipped, so the fuzzer reaches the handler's every branch);
//! - `op % 4 == 2`: the payload parsed as any message id `a | b << 8`;
//! - `op % 4 == 3`: time moves on by `a` × 10 ms of robot time and `b` × 10 ms of wall time,
//!   then a tick.
//!
//! Every answer the vehicle produces is encoded as a link would send it.
#![no_main]

use libfuzzer_sys::fuzz_target;
use mavlink::{MavlinkVersion, Message};
use tramline_bridge::mavlink::codec::{DecodeStats, Decoded, decode_datagram, encode};
use tramline_bridge::mavlink::dialect::MavMessage;
use tramline_bridge::mavlink::vehicle::Now;
use tramline_bridge::mavlink::{LinkId, Out, Peer};
use tramline_fuzz_common::vehicle;

#[path = "common.rs"]
mod tramline_fuzz_common;

/// The ids of the messages `Vehicle::handle` acts on.
const HANDLED: [u32; 20] = [
    0, 11, 20, 21, 23, 39, 40, 41, 43, 44, 45, 47, 51, 69, 70, 73, 75, 76, 77, 86,
];

fuzz_target!(|data: &[u8]| {
    let mut v = vehicle();
    let mut now = Now::default();
    let mut out: Vec<Out> = Vec::new();
    let mut stats = DecodeStats::default();
    let mut rest = data;
    let mut seq = 0u8;
    while let [op, a, b, len, tail @ ..] = rest {
        let n = usize::from(*len).min(tail.len());
        let (payload, next) = tail.split_at(n);
        rest = next;
        let peer = Peer {
            link: LinkId(u32::from(op >> 7)),
            system: 255,
            component: 190,
        };
        let msgs: Vec<MavMessage> = match op % 4 {
            0 => decode_datagram(payload, &mut stats)
                .into_iter()
                .filter_map(|d| match d {
                    Decoded::Msg(_, m) => Some(m),
                    Decoded::UnknownCommand(_) => None,
                })
                .collect(),
            1 => {
                let id = HANDLED[usize::from(*a) % HANDLED.len()];
                MavMessage::parse(MavlinkVersion::V2, id, payload)
                    .into_iter()
                    .collect()
            }
            2 => {
                let id = u32::from(*a) | (u32::from(*b) << 8);
                MavMessage::parse(MavlinkVersion::V2, id, payload)
                    .into_iter()
                    .collect()
            }
            _ => {
                now.sim_s += f64::from(*a) * 0.01;
                now.wall_s += f64::from(*b) * 0.01;
                v.tick(now, &mut out);
                Vec::new()
            }
        };
        for m in &msgs {
            v.handle(now, peer, m, &mut out);
        }
        for o in out.drain(..) {
            seq = seq.wrapping_add(1);
            let frame = encode(seq, &o.msg);
            assert!(frame.len() >= 12, "{o:?} encoded to {} bytes", frame.len());
        }
    }
});
