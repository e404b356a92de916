//! Bytes from a RoboteQ motor controller into `RoboteqDecoder::feed`, cut into chunks at places the input
//! chooses, and each line into `parse_reply`. The decoder must not panic, and the chunking must not change what it decodes.
#![no_main]

use libfuzzer_sys::fuzz_target;
use tramline_bridge::devices::roboteq::{Reply, RoboteqDecoder, parse_reply};
use tramline_fuzz_common::check_chunking;

#[path = "common.rs"]
mod tramline_fuzz_common;

fuzz_target!(|data: &[u8]| {
    let Some(stream) = check_chunking(
        data,
        RoboteqDecoder::new,
        RoboteqDecoder::feed,
        RoboteqDecoder::stats,
    ) else {
        return;
    };
    // Each line of the input straight into `parse_reply` too (the decoder only passes it
    // printable lines; the parser is public and takes any text).
    for line in String::from_utf8_lossy(stream).split('\r') {
        if let Ok(r @ Reply::Value { .. }) = parse_reply(line) {
            // What the simulator would send for it parses back to the same reply.
            let text = r.encode();
            let back = parse_reply(text.trim_end_matches('\r'));
            assert_eq!(back.as_ref(), Ok(&r), "{line:?} -> {text:?}");
        }
    }
});
