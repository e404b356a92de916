//! Bytes from a HMR3000 compass into `Hmr3000Decoder::feed`, cut into chunks at places the input
//! chooses. The decoder must not panic, and the chunking must not change what it decodes.
#![no_main]

use libfuzzer_sys::fuzz_target;
use tramline_bridge::devices::hmr3000::Hmr3000Decoder;
use tramline_fuzz_common::chunks;

#[path = "common.rs"]
mod tramline_fuzz_common;

fuzz_target!(|data: &[u8]| {
    // The first byte seeds the chunk sizes; the rest is the stream.
    let Some((&seed, stream)) = data.split_first() else {
        return;
    };
    let mut whole = Hmr3000Decoder::new();
    let all = whole.feed(stream);
    let mut split = Hmr3000Decoder::new();
    let mut got = Vec::new();
    for chunk in chunks(stream, seed) {
        got.extend(split.feed(chunk));
    }
    assert_eq!(
        format!("{all:?}"),
        format!("{got:?}"),
        "chunking changed the result"
    );
    assert_eq!(
        format!("{:?}", whole.stats()),
        format!("{:?}", split.stats())
    );
});
