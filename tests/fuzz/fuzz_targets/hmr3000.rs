//! Bytes from a HMR3000 compass into `Hmr3000Decoder::feed`, cut into chunks at places the input
//! chooses. The decoder must not panic, and the chunking must not change what it decodes.
#![no_main]

use libfuzzer_sys::fuzz_target;
use tramline_bridge::devices::hmr3000::Hmr3000Decoder;
use tramline_fuzz_common::check_chunking;

#[path = "common.rs"]
mod tramline_fuzz_common;

fuzz_target!(|data: &[u8]| {
    check_chunking(
        data,
        Hmr3000Decoder::new,
        Hmr3000Decoder::feed,
        Hmr3000Decoder::stats,
    );
});
