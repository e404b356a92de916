//! Bytes from a GPS receiver into `NmeaDecoder::feed`, cut into chunks at places the input
//! chooses. The decoder must not panic, and the chunking must not change what it decodes.
#![no_main]

use libfuzzer_sys::fuzz_target;
use tramline_bridge::devices::nmea::NmeaDecoder;
use tramline_fuzz_common::check_chunking;

#[path = "common.rs"]
mod tramline_fuzz_common;

fuzz_target!(|data: &[u8]| {
    check_chunking(
        data,
        NmeaDecoder::new,
        NmeaDecoder::feed,
        NmeaDecoder::stats,
    );
});
