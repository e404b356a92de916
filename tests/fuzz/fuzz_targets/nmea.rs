//! Bytes from a GPS receiver into `NmeaDecoder::feed`, cut into chunks at places the input
//! chooses. The decoder must not panic, and the chunking must not change what it decodes.
#![no_main]

use libfuzzer_sys::fuzz_target;
use tramline_bridge::devices::nmea::NmeaDecoder;

fuzz_target!(|data: &[u8]| {
    // The first byte seeds the chunk sizes; the rest is the stream.
    let Some((&seed, stream)) = data.split_first() else {
        return;
    };
    let mut whole = NmeaDecoder::new();
    let all = whole.feed(stream);
    let mut split = NmeaDecoder::new();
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

/// `stream` cut into chunks of 1..=16 bytes, sizes from a small generator seeded by `seed`.
fn chunks(stream: &[u8], seed: u8) -> impl Iterator<Item = &[u8]> {
    let mut state = u32::from(seed) | 1;
    let mut rest = stream;
    std::iter::from_fn(move || {
        if rest.is_empty() {
            return None;
        }
        state = state.wrapping_mul(1_103_515_245).wrapping_add(12_345);
        let n = (((state >> 16) % 16) as usize + 1).min(rest.len());
        let (a, b) = rest.split_at(n);
        rest = b;
        Some(a)
    })
}
