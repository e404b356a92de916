//! The HMR3000 simulator: sends no sentence until configured (like the device), answers the
//! rate commands with `#!0000`, a query with one sentence, and writes one `$PTNTHPR` per
//! sample while HPR is enabled.

use std::io;

use tokio::io::{AsyncRead, AsyncReadExt, AsyncWrite, AsyncWriteExt};
use tokio::sync::mpsc;
use tramline_core::sensors::CompassReading;
use tramline_core::sim::CompassStatus;

use crate::devices::framing::LineFramer;
use crate::devices::hmr3000::{
    Command, ConfigReply, Hpr, MAX_LINE_LEN, Sentence, encode_hpr, encode_reply,
};

/// One compass sample from the core simulator.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CompassSample {
    /// The reading.
    pub reading: CompassReading,
    /// The magnetic status.
    pub status: CompassStatus,
}

impl CompassSample {
    /// A sample.
    pub fn new(reading: CompassReading, status: CompassStatus) -> Self {
        Self { reading, status }
    }
}

/// Runs the simulated compass on `stream` until the sample sender is dropped.
///
/// # Errors
/// A read or write error on the stream.
pub async fn run<S: AsyncRead + AsyncWrite + Unpin>(
    stream: S,
    mut samples: mpsc::Receiver<CompassSample>,
) -> io::Result<()> {
    let (mut rx, mut tx) = tokio::io::split(stream);
    let mut framer = LineFramer::new(b"$#", MAX_LINE_LEN);
    let mut hpr_per_minute: u16 = 0;
    let mut last: Option<CompassSample> = None;
    let mut buf = [0u8; 128];
    let mut reading_open = true;
    loop {
        tokio::select! {
            s = samples.recv() => {
                let Some(s) = s else { return Ok(()) };
                last = Some(s);
                if hpr_per_minute > 0 {
                    tx.write_all(sentence(s).as_bytes()).await?;
                    tx.flush().await?;
                }
            }
            n = rx.read(&mut buf), if reading_open => {
                let n = n?;
                if n == 0 {
                    // The driver closed its side: keep going until the feeder stops.
                    reading_open = false;
                    continue;
                }
                let mut reply = String::new();
                for line in buf[..n].iter().filter_map(|&b| framer.push(b)).flatten() {
                    match Command::decode(&line) {
                        Ok(Command::SetRate { sentence, per_minute }) => {
                            if sentence == Sentence::Hpr {
                                hpr_per_minute = per_minute;
                            }
                            reply += &encode_reply(&ConfigReply::Ok);
                        }
                        Ok(Command::Query(Sentence::Hpr)) => {
                            if let Some(s) = last {
                                reply += &sentence(s);
                            }
                        }
                        // HDG and HDT are not simulated: no answer, as with a sentence off.
                        Ok(Command::Query(_)) => {}
                        Err(_) if line.start == b'#' => {
                            reply += &encode_reply(&ConfigReply::Error("0001".into()));
                        }
                        Err(_) => {}
                    }
                }
                if !reply.is_empty() {
                    tx.write_all(reply.as_bytes()).await?;
                    tx.flush().await?;
                }
            }
        }
    }
}

fn sentence(s: CompassSample) -> String {
    encode_hpr(&Hpr::from_reading(s.reading, s.status))
}
