//! `tramline decode`: a device capture through the drivers' codecs, line by line.

use std::collections::BTreeMap;
use std::fmt::{Debug, Display};
use std::io::Write;

use anyhow::Context as _;

use crate::cli::{DecodeArgs, DecodeDevice};
use tramline_bridge::devices::hmr3000::Hmr3000Decoder;
use tramline_bridge::devices::nmea::{GpsMessage, NmeaDecoder};
use tramline_bridge::devices::reason_kind;

/// What one sentence was, for the counts: its type.
fn gps_kind(m: &GpsMessage) -> &'static str {
    match m {
        GpsMessage::Gga(_) => "GGA",
        GpsMessage::Rmc(_) => "RMC",
        GpsMessage::Vtg(_) => "VTG",
        GpsMessage::Gst(_) => "GST",
        GpsMessage::Hdt(_) => "HDT",
    }
}

#[derive(Default)]
struct Counts {
    lines: usize,
    decoded: BTreeMap<String, usize>,
    refused: BTreeMap<String, usize>,
}

impl Counts {
    fn take<T: Debug, E: Display>(
        &mut self,
        out: &mut impl Write,
        line: usize,
        results: Vec<Result<T, E>>,
        kind: impl Fn(&T) -> String,
        quiet: bool,
    ) -> std::io::Result<()> {
        for r in results {
            match r {
                Ok(m) => {
                    if !quiet {
                        writeln!(out, "{line:>6}  {m:?}")?;
                    }
                    *self.decoded.entry(kind(&m)).or_default() += 1;
                }
                Err(e) => {
                    if !quiet {
                        writeln!(
                            out,
                            "{line:>6}  refused: {}",
                            tramline_bridge::input::printable(&e.to_string())
                        )?;
                    }
                    *self.refused.entry(reason_kind(&e.to_string())).or_default() += 1;
                }
            }
        }
        Ok(())
    }

    fn print(&self, out: &mut impl Write) -> std::io::Result<()> {
        let decoded: usize = self.decoded.values().sum();
        let refused: usize = self.refused.values().sum();
        writeln!(
            out,
            "{} lines: {decoded} decoded, {refused} refused",
            self.lines
        )?;
        for (k, n) in &self.decoded {
            writeln!(out, "  decoded {k:<12} {n}")?;
        }
        for (k, n) in &self.refused {
            writeln!(out, "  refused {n:>6}  {k}")?;
        }
        Ok(())
    }
}

/// Runs `tramline decode`.
///
/// # Errors
///
/// The file cannot be read.
pub fn main(a: &DecodeArgs) -> anyhow::Result<()> {
    let bytes = std::fs::read(&a.file).with_context(|| format!("reading {}", a.file.display()))?;
    let stdout = std::io::stdout();
    let mut out = std::io::BufWriter::new(stdout.lock());
    match decode(&bytes, a, &mut out).and_then(|()| out.flush()) {
        // `tramline decode … | head` closes the pipe early: not an error.
        Err(e) if e.kind() == std::io::ErrorKind::BrokenPipe => Ok(()),
        r => r.context("writing the decoded lines"),
    }
}

fn decode(bytes: &[u8], a: &DecodeArgs, out: &mut impl Write) -> std::io::Result<()> {
    let mut counts = Counts::default();
    let mut gps = NmeaDecoder::new();
    let mut compass = Hmr3000Decoder::new();
    // Line by line, each with its line ending, as a port delivers them: every result is of
    // the line it completed on.
    for (i, line) in bytes.split_inclusive(|&b| b == b'\n').enumerate() {
        counts.lines = i + 1;
        match a.device {
            DecodeDevice::Gps => {
                let r = gps.feed(line);
                counts.take(out, i + 1, r, |m| gps_kind(m).to_string(), a.summary)?;
            }
            DecodeDevice::Compass => {
                let r = compass.feed(line);
                let kind = |m: &_| {
                    let d = format!("{m:?}");
                    d.split('(').next().unwrap_or("?").to_string()
                };
                counts.take(out, i + 1, r, kind, a.summary)?;
            }
        }
    }
    counts.print(out)
}
