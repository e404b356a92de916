//! The line framer shared by the NMEA and HMR3000 codecs: `$…*hh\r\n` sentences (and the
//! HMR3000's `#…*hh` configuration replies) cut out of a byte stream that arrives in arbitrary
//! chunks, with the checksum verified.
//!
//! The framer is sans-IO: [`LineFramer::push`] takes one byte and, when a line ends, returns
//! the line's body (between the start byte and `*`) or the reason the line was refused. Bytes
//! outside any line are counted as garbage and reported once per run.

use thiserror::Error;

/// Why a line was refused. Every variant is counted and skipped; the stream goes on.
#[derive(Debug, Clone, PartialEq, Eq, Error)]
pub enum FrameError {
    /// Bytes outside a sentence (line noise, a sentence cut at its start).
    #[error("{bytes} byte(s) of garbage outside a sentence")]
    Garbage {
        /// How many bytes were skipped.
        bytes: usize,
    },
    /// The line grew past the limit without a line end.
    #[error("line longer than {max} bytes")]
    Overlong {
        /// The limit.
        max: usize,
    },
    /// A byte that is not printable ASCII inside a sentence.
    #[error("non-printable byte 0x{byte:02x} inside a sentence")]
    Binary {
        /// The byte.
        byte: u8,
    },
    /// A new start byte arrived before the line ended.
    #[error("sentence cut short by a new start byte")]
    Truncated,
    /// No `*hh` at the end of the line.
    #[error("no checksum")]
    MissingChecksum,
    /// The two characters after `*` are not hex digits.
    #[error("malformed checksum field")]
    BadChecksumField,
    /// The checksum does not match the line.
    #[error("checksum mismatch: computed 0x{computed:02x}, sentence says 0x{found:02x}")]
    ChecksumMismatch {
        /// XOR of the bytes between the start byte and `*`.
        computed: u8,
        /// The value after `*`.
        found: u8,
    },
}

/// A complete, checksum-verified line.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Line {
    /// The start byte: `$` or `#`.
    pub start: u8,
    /// The bytes between the start byte and `*`, e.g. `GPGGA,123519.00,…`.
    pub body: String,
}

impl Line {
    /// The whole sentence as sent, without the line end: `$body*hh`.
    pub fn sentence(&self) -> String {
        format!(
            "{}{}*{:02X}",
            self.start as char,
            self.body,
            checksum(&self.body)
        )
    }
}

/// XOR of the bytes of `body` (the part of a sentence between its start byte and `*`).
///
/// ```
/// use tramline_bridge::devices::framing::checksum;
/// assert_eq!(checksum("!0000"), 0x21);
/// ```
pub fn checksum(body: &str) -> u8 {
    body.bytes().fold(0, |acc, b| acc ^ b)
}

/// `start`, `body`, `*hh` and `\r\n`: a sentence ready to send.
pub fn frame(start: char, body: &str) -> String {
    format!("{start}{body}*{:02X}\r\n", checksum(body))
}

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum State {
    /// Between sentences.
    Idle,
    /// Inside a sentence.
    InLine,
    /// Skipping the rest of a refused line.
    Discarding,
}

/// Cuts checksummed lines out of a byte stream. See the [module docs](self).
#[derive(Debug, Clone)]
pub struct LineFramer {
    starts: &'static [u8],
    max_len: usize,
    buf: Vec<u8>,
    start: u8,
    state: State,
    garbage: usize,
}

impl LineFramer {
    /// A framer accepting lines that begin with one of `starts` and are at most `max_len`
    /// bytes long, start byte and checksum included.
    pub fn new(starts: &'static [u8], max_len: usize) -> Self {
        Self {
            starts,
            max_len,
            buf: Vec::with_capacity(max_len),
            start: b'$',
            state: State::Idle,
            garbage: 0,
        }
    }

    /// Feeds one byte; returns a line or a refusal when one ends here.
    ///
    /// A garbage run is reported when the next sentence starts (or at a line end), so a
    /// noisy stream gives one error per run, not one per byte.
    pub fn push(&mut self, b: u8) -> Option<Result<Line, FrameError>> {
        let is_start = self.starts.contains(&b);
        let is_end = b == b'\r' || b == b'\n';
        match self.state {
            State::Idle => {
                if is_start {
                    self.begin(b);
                    return self.take_garbage();
                }
                if is_end {
                    return self.take_garbage();
                }
                self.garbage += 1;
                None
            }
            State::Discarding => {
                if is_start {
                    self.begin(b);
                } else if is_end {
                    self.state = State::Idle;
                }
                None
            }
            State::InLine => {
                if is_end {
                    self.state = State::Idle;
                    return Some(self.finish());
                }
                if is_start {
                    self.begin(b);
                    return Some(Err(FrameError::Truncated));
                }
                if !(0x20..=0x7e).contains(&b) {
                    self.state = State::Discarding;
                    return Some(Err(FrameError::Binary { byte: b }));
                }
                // The start byte counts towards the length.
                if self.buf.len() + 1 >= self.max_len {
                    self.state = State::Discarding;
                    return Some(Err(FrameError::Overlong { max: self.max_len }));
                }
                self.buf.push(b);
                None
            }
        }
    }

    /// Garbage bytes seen since the last report and not yet reported.
    pub fn pending_garbage(&self) -> usize {
        self.garbage
    }

    fn begin(&mut self, start: u8) {
        self.buf.clear();
        self.start = start;
        self.state = State::InLine;
    }

    fn take_garbage(&mut self) -> Option<Result<Line, FrameError>> {
        if self.garbage == 0 {
            return None;
        }
        let bytes = std::mem::take(&mut self.garbage);
        Some(Err(FrameError::Garbage { bytes }))
    }

    fn finish(&mut self) -> Result<Line, FrameError> {
        let buf = std::mem::take(&mut self.buf);
        let star = buf
            .iter()
            .rposition(|&c| c == b'*')
            .ok_or(FrameError::MissingChecksum)?;
        let (body, tail) = buf.split_at(star);
        let hex = tail.get(1..).unwrap_or_default();
        let found = parse_hex2(hex).ok_or(FrameError::BadChecksumField)?;
        let computed = body.iter().fold(0, |acc, b| acc ^ b);
        if computed != found {
            return Err(FrameError::ChecksumMismatch { computed, found });
        }
        // Every byte was checked printable ASCII on the way in.
        let body = String::from_utf8_lossy(body).into_owned();
        Ok(Line {
            start: self.start,
            body,
        })
    }
}

fn parse_hex2(hex: &[u8]) -> Option<u8> {
    if hex.len() != 2 {
        return None;
    }
    let s = std::str::from_utf8(hex).ok()?;
    u8::from_str_radix(s, 16).ok()
}

#[cfg(test)]
mod tests {
    use super::*;

    fn run(framer: &mut LineFramer, bytes: &[u8]) -> Vec<Result<Line, FrameError>> {
        bytes.iter().filter_map(|&b| framer.push(b)).collect()
    }

    #[test]
    fn protocol_checksums_are_right() {
        // The vectors of PROTOCOLS.md.
        for s in [
            "$GPGGA,123519.00,3852.1234567,N,03512.7654321,E,4,14,0.7,1075.123,M,36.5,M,1.0,0001*72",
            // PROTOCOLS.md says this one ends `*7A`; the XOR is 0x7B (see the test below).
            "$GPGGA,123519.00,3852.1234567,N,03512.7654321,E,5,12,0.9,1075.123,M,36.5,M,1.0,0001*7B",
            "$HCHDG,85.8,0.0,E,0.0,E*77",
            "$HCHDT,86.2,T*15",
            "$PTNTHPR,85.9,N,-0.9,N,0.8,N*2C",
            "$PTNTHPR,,N,-1.5,N,,P*03",
            "$PTNTHPR,,P,0.3,N,0.1,N*06",
            "$PTNTHPR,72.9,N,-1.6,N,-29.6,O*33",
            "$PTNT,HPR*78",
            "$TNHCQ,HDG*27",
            "$TNHCQ,HDT*34",
            "#!0000*21",
        ] {
            let mut f = LineFramer::new(b"$#", 120);
            let out = run(&mut f, format!("{s}\r\n").as_bytes());
            assert_eq!(out.len(), 1, "{s}");
            let line = out[0].clone().expect(s);
            assert_eq!(line.sentence(), s);
        }
    }

    /// Two claims of PROTOCOLS.md that the XOR contradicts, kept as tests so the next reader
    /// does not trust either: the float GGA's checksum is 0x7B (not 0x7A), and the widely
    /// copied `…545.4,M,46.9,M,,*47` example is right as printed (0x47, not 0x42).
    #[test]
    fn protocol_doc_checksum_claims_checked() {
        let mut f = LineFramer::new(b"$", 120);
        let float = b"$GPGGA,123519.00,3852.1234567,N,03512.7654321,E,5,12,0.9,1075.123,M,36.5,M,1.0,0001*7A\r\n";
        assert_eq!(
            run(&mut f, float),
            vec![Err(FrameError::ChecksumMismatch {
                computed: 0x7b,
                found: 0x7a
            })]
        );
        let classic = b"$GPGGA,123519,4807.038,N,01131.000,E,1,08,0.9,545.4,M,46.9,M,,*47\r\n";
        assert!(run(&mut f, classic)[0].is_ok());
        let wrong = b"$GPGGA,123519,4807.038,N,01131.000,E,1,08,0.9,545.4,M,46.9,M,,*42\r\n";
        assert_eq!(
            run(&mut f, wrong),
            vec![Err(FrameError::ChecksumMismatch {
                computed: 0x47,
                found: 0x42
            })]
        );
    }

    #[test]
    fn garbage_overlong_binary_truncated_and_missing_checksum() {
        let mut f = LineFramer::new(b"$", 20);
        let out = run(
            &mut f,
            b"xx\r\n$AAAAAAAAAAAAAAAAAAAAAAAAA*00\r\n$A\x01B*00\r\n$AB$AB*03\r\n$AB\r\n$AB*G1\r\n",
        );
        assert_eq!(
            out,
            vec![
                Err(FrameError::Garbage { bytes: 2 }),
                Err(FrameError::Overlong { max: 20 }),
                Err(FrameError::Binary { byte: 1 }),
                Err(FrameError::Truncated),
                Ok(Line {
                    start: b'$',
                    body: "AB".into()
                }),
                Err(FrameError::MissingChecksum),
                Err(FrameError::BadChecksumField),
            ]
        );
    }

    #[test]
    fn frame_round_trips() {
        let mut f = LineFramer::new(b"#", 40);
        let out = run(&mut f, frame('#', "BAD=600").as_bytes());
        assert_eq!(out.len(), 1);
        assert_eq!(out[0].clone().unwrap().body, "BAD=600");
    }
}
