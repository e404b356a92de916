//! The Honeywell HMR3000 compass codec: `$PTNTHPR` (heading, pitch, roll with status letters),
//! `$HCHDG`, `$HCHDT` and the `#` configuration replies in; the configuration commands and
//! queries out. The simulator's side (commands in, sentences out) is here too.
//!
//! Checksums are NMEA's, also over `#` commands and replies (the XOR of the bytes between the
//! start byte and `*`). The HMR3000 enables no sentence by default: the driver writes the HPR
//! rate register (`#BAD`, 600 per minute = 10 Hz) and turns HDG and HDT off. The register
//! write syntax `#BAD=600` is an assumption from the user's guide's register list; the reply
//! `#!0000` is the one PROTOCOLS.md records. Check both against the device.

use thiserror::Error;
use tramline_core::sensors::CompassReading;
use tramline_core::sim::CompassStatus;

use super::DecodeStats;
use super::framing::{FrameError, Line, LineFramer, frame};

/// The longest line accepted, bytes.
pub const MAX_LINE_LEN: usize = 96;

/// Why a compass line was refused.
#[derive(Debug, Clone, PartialEq, Error)]
pub enum HmrError {
    /// Framing or checksum.
    #[error(transparent)]
    Frame(#[from] FrameError),
    /// A well-framed line this codec does not read.
    #[error("unsupported sentence {0:?}")]
    Unsupported(String),
    /// A field that does not parse.
    #[error("{sentence}: bad {field} {value:?}")]
    Field {
        /// The sentence, e.g. `PTNTHPR`.
        sentence: &'static str,
        /// The field's name.
        field: &'static str,
        /// What it held.
        value: String,
    },
    /// The wrong number of fields.
    #[error("{sentence}: {got} fields, expected {expected}")]
    FieldCount {
        /// The sentence.
        sentence: &'static str,
        /// Fields found.
        got: usize,
        /// Fields expected.
        expected: usize,
    },
}

/// A `$PTNTHPR` status letter.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum HprStatus {
    /// `L`: low alarm (no value).
    LowAlarm,
    /// `M`: low warning.
    LowWarning,
    /// `N`: normal.
    Normal,
    /// `O`: high warning.
    HighWarning,
    /// `P`: high alarm (no value).
    HighAlarm,
    /// `C`: tuning (calibration in progress).
    Tuning,
}

impl HprStatus {
    /// The status for a letter.
    pub fn from_letter(c: &str) -> Option<Self> {
        Some(match c {
            "L" => Self::LowAlarm,
            "M" => Self::LowWarning,
            "N" => Self::Normal,
            "O" => Self::HighWarning,
            "P" => Self::HighAlarm,
            "C" => Self::Tuning,
            _ => return None,
        })
    }

    /// The letter.
    pub fn letter(self) -> char {
        match self {
            Self::LowAlarm => 'L',
            Self::LowWarning => 'M',
            Self::Normal => 'N',
            Self::HighWarning => 'O',
            Self::HighAlarm => 'P',
            Self::Tuning => 'C',
        }
    }

    /// True for the two alarms.
    pub fn is_alarm(self) -> bool {
        matches!(self, Self::LowAlarm | Self::HighAlarm)
    }

    /// True for the two warnings (`M`, `O`): the value is sent but may be off.
    pub fn is_warning(self) -> bool {
        matches!(self, Self::LowWarning | Self::HighWarning)
    }

    /// The core's three-level status: alarms, warnings, the rest normal.
    pub fn compass_status(self) -> CompassStatus {
        match self {
            Self::LowAlarm | Self::HighAlarm => CompassStatus::Alarm,
            Self::LowWarning | Self::HighWarning => CompassStatus::Warning,
            Self::Normal | Self::Tuning => CompassStatus::Normal,
        }
    }

    /// The letter the simulator sends for a core status (high side, as the magnetic alarm).
    pub fn from_compass_status(s: CompassStatus) -> Self {
        match s {
            CompassStatus::Normal => Self::Normal,
            CompassStatus::Warning => Self::HighWarning,
            CompassStatus::Alarm => Self::HighAlarm,
        }
    }
}

/// A `$PTNTHPR` sentence: heading, pitch and roll, each with its status. A value is `None`
/// when its field is empty, as on an alarm.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Hpr {
    /// Heading, degrees (magnetic, uncalibrated).
    pub heading_deg: Option<f64>,
    /// The heading's (magnetic) status.
    pub heading_status: HprStatus,
    /// Pitch, degrees.
    pub pitch_deg: Option<f64>,
    /// Pitch status.
    pub pitch_status: HprStatus,
    /// Roll, degrees.
    pub roll_deg: Option<f64>,
    /// Roll status.
    pub roll_status: HprStatus,
}

impl Hpr {
    /// The reading as the autopilot takes it: valid only with a heading, no alarm on any of the
    /// three (a tilt alarm spoils the heading too) and not while tuning; a warning on any of the
    /// three marks it `warning`.
    pub fn reading(&self) -> CompassReading {
        let statuses = [self.heading_status, self.pitch_status, self.roll_status];
        let alarm = statuses.iter().any(|s| s.is_alarm());
        match self.heading_deg {
            Some(h) if !alarm && self.heading_status != HprStatus::Tuning => {
                if statuses.iter().any(|s| s.is_warning()) {
                    CompassReading::warned(h)
                } else {
                    CompassReading::new(h)
                }
            }
            _ => CompassReading::alarm(),
        }
    }

    /// The magnetic status as the core's simulator names it.
    pub fn status(&self) -> CompassStatus {
        self.heading_status.compass_status()
    }

    /// The sentence the simulator sends for a core reading and status, level (pitch and roll
    /// 0). An invalid reading or an alarm sends the empty heading field.
    pub fn from_reading(reading: CompassReading, status: CompassStatus) -> Self {
        let heading_status = HprStatus::from_compass_status(status);
        let heading_status = match heading_status {
            HprStatus::Normal if reading.warning => HprStatus::HighWarning,
            s => s,
        };
        let heading =
            (reading.valid && !heading_status.is_alarm() && reading.heading_deg.is_finite())
                .then_some(reading.heading_deg.rem_euclid(360.0));
        Self {
            heading_deg: heading,
            heading_status,
            pitch_deg: Some(0.0),
            pitch_status: HprStatus::Normal,
            roll_deg: Some(0.0),
            roll_status: HprStatus::Normal,
        }
    }
}

/// `$HCHDG`: magnetic heading with deviation and variation (east positive).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Hdg {
    /// Heading, degrees.
    pub heading_deg: Option<f64>,
    /// Deviation, degrees, east positive.
    pub deviation_deg: Option<f64>,
    /// Variation, degrees, east positive.
    pub variation_deg: Option<f64>,
}

/// `$HCHDT`: true heading; `None` when the variation is not programmed.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct HeadingTrue {
    /// Heading, degrees true.
    pub heading_deg: Option<f64>,
}

/// A `#` reply to a configuration command.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum ConfigReply {
    /// `#!0000`: accepted.
    Ok,
    /// `#!` with another code: refused, with the code.
    Error(String),
    /// A `#` line that is not a `!` reply (a register read-back): its body.
    Other(String),
}

/// One decoded compass line.
#[derive(Debug, Clone, PartialEq)]
pub enum CompassMessage {
    /// `$PTNTHPR`.
    Hpr(Hpr),
    /// `$HCHDG`.
    Hdg(Hdg),
    /// `$HCHDT`.
    Hdt(HeadingTrue),
    /// `#…`.
    Reply(ConfigReply),
}

/// The sentences whose output rate is configurable.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Sentence {
    /// `$HCHDG`, register `BAA`.
    Hdg,
    /// `$HCHDT`, register `BAB`.
    Hdt,
    /// `$PTNTHPR`, register `BAD`.
    Hpr,
}

impl Sentence {
    /// The rate register.
    pub fn register(self) -> &'static str {
        match self {
            Self::Hdg => "BAA",
            Self::Hdt => "BAB",
            Self::Hpr => "BAD",
        }
    }
}

/// A command to the compass.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Command {
    /// Set a sentence's output rate, sentences per minute (600 = 10 Hz, 0 = off).
    SetRate {
        /// Which sentence.
        sentence: Sentence,
        /// Per minute.
        per_minute: u16,
    },
    /// Ask for one sentence now (`$PTNT,HPR`, `$TNHCQ,HDG`, `$TNHCQ,HDT`).
    Query(Sentence),
}

impl Command {
    /// The bytes to send.
    ///
    /// ```
    /// use tramline_bridge::devices::hmr3000::{Command, Sentence};
    /// assert_eq!(Command::Query(Sentence::Hpr).encode(), "$PTNT,HPR*78\r\n");
    /// ```
    pub fn encode(&self) -> String {
        match self {
            Self::SetRate {
                sentence,
                per_minute,
            } => frame('#', &format!("{}={per_minute}", sentence.register())),
            Self::Query(Sentence::Hpr) => frame('$', "PTNT,HPR"),
            Self::Query(Sentence::Hdg) => frame('$', "TNHCQ,HDG"),
            Self::Query(Sentence::Hdt) => frame('$', "TNHCQ,HDT"),
        }
    }

    /// Reads a command from a verified line (the simulator's side).
    ///
    /// # Errors
    /// [`HmrError::Unsupported`] for anything else.
    pub fn decode(line: &Line) -> Result<Self, HmrError> {
        let unsupported = || HmrError::Unsupported(line.body.clone());
        match (line.start, line.body.as_str()) {
            (b'$', "PTNT,HPR") => Ok(Self::Query(Sentence::Hpr)),
            (b'$', "TNHCQ,HDG") => Ok(Self::Query(Sentence::Hdg)),
            (b'$', "TNHCQ,HDT") => Ok(Self::Query(Sentence::Hdt)),
            (b'#', body) => {
                let (reg, value) = body.split_once('=').ok_or_else(unsupported)?;
                let sentence = [Sentence::Hdg, Sentence::Hdt, Sentence::Hpr]
                    .into_iter()
                    .find(|s| s.register() == reg)
                    .ok_or_else(unsupported)?;
                let per_minute = value.parse().map_err(|_| HmrError::Field {
                    sentence: "#",
                    field: "rate",
                    value: value.into(),
                })?;
                Ok(Self::SetRate {
                    sentence,
                    per_minute,
                })
            }
            _ => Err(unsupported()),
        }
    }
}

/// The commands that make the compass send `$PTNTHPR` at 10 Hz and nothing else.
pub fn hpr_10hz_commands() -> [Command; 3] {
    [
        Command::SetRate {
            sentence: Sentence::Hdg,
            per_minute: 0,
        },
        Command::SetRate {
            sentence: Sentence::Hdt,
            per_minute: 0,
        },
        Command::SetRate {
            sentence: Sentence::Hpr,
            per_minute: 600,
        },
    ]
}

/// Bytes in, [`CompassMessage`]s out.
#[derive(Debug, Clone)]
pub struct Hmr3000Decoder {
    framer: LineFramer,
    stats: DecodeStats,
}

impl Default for Hmr3000Decoder {
    fn default() -> Self {
        Self::new()
    }
}

impl Hmr3000Decoder {
    /// A decoder between lines.
    pub fn new() -> Self {
        Self {
            framer: LineFramer::new(b"$#", MAX_LINE_LEN),
            stats: DecodeStats::default(),
        }
    }

    /// Feeds a chunk; returns what completed in it, in order.
    pub fn feed(&mut self, chunk: &[u8]) -> Vec<Result<CompassMessage, HmrError>> {
        let mut out = Vec::new();
        for &b in chunk {
            if let Some(r) = self.framer.push(b) {
                let r = r.map_err(HmrError::from).and_then(|l| parse_line(&l));
                self.stats.count(&r);
                out.push(r);
            }
        }
        out
    }

    /// Counts so far.
    pub fn stats(&self) -> &DecodeStats {
        &self.stats
    }
}

fn parse_line(line: &Line) -> Result<CompassMessage, HmrError> {
    if line.start == b'#' {
        let reply = match line.body.strip_prefix('!') {
            Some("0000") => ConfigReply::Ok,
            Some(code) => ConfigReply::Error(code.into()),
            None => ConfigReply::Other(line.body.clone()),
        };
        return Ok(CompassMessage::Reply(reply));
    }
    let fields: Vec<&str> = line.body.split(',').collect();
    match fields.first().copied().unwrap_or_default() {
        "PTNTHPR" => {
            let f = expect(&fields, "PTNTHPR", 7)?;
            Ok(CompassMessage::Hpr(Hpr {
                heading_deg: value(f[1], "PTNTHPR", "heading")?,
                heading_status: status(f[2], "heading status")?,
                pitch_deg: value(f[3], "PTNTHPR", "pitch")?,
                pitch_status: status(f[4], "pitch status")?,
                roll_deg: value(f[5], "PTNTHPR", "roll")?,
                roll_status: status(f[6], "roll status")?,
            }))
        }
        "HCHDG" => {
            let f = expect(&fields, "HCHDG", 6)?;
            Ok(CompassMessage::Hdg(Hdg {
                heading_deg: value(f[1], "HCHDG", "heading")?,
                deviation_deg: signed(f[2], f[3], "deviation")?,
                variation_deg: signed(f[4], f[5], "variation")?,
            }))
        }
        "HCHDT" => {
            let f = expect(&fields, "HCHDT", 3)?;
            if !matches!(f[2], "T" | "") {
                return Err(HmrError::Field {
                    sentence: "HCHDT",
                    field: "reference",
                    value: f[2].into(),
                });
            }
            Ok(CompassMessage::Hdt(HeadingTrue {
                heading_deg: value(f[1], "HCHDT", "heading")?,
            }))
        }
        other => Err(HmrError::Unsupported(other.into())),
    }
}

fn expect<'a, 'b>(
    fields: &'b [&'a str],
    sentence: &'static str,
    n: usize,
) -> Result<&'b [&'a str], HmrError> {
    if fields.len() == n {
        Ok(fields)
    } else {
        Err(HmrError::FieldCount {
            sentence,
            got: fields.len(),
            expected: n,
        })
    }
}

fn value(s: &str, sentence: &'static str, field: &'static str) -> Result<Option<f64>, HmrError> {
    if s.is_empty() {
        return Ok(None);
    }
    match s.parse::<f64>() {
        Ok(v) if v.is_finite() && v.abs() <= 360.0 => Ok(Some(v)),
        _ => Err(HmrError::Field {
            sentence,
            field,
            value: s.into(),
        }),
    }
}

fn status(s: &str, field: &'static str) -> Result<HprStatus, HmrError> {
    HprStatus::from_letter(s).ok_or_else(|| HmrError::Field {
        sentence: "PTNTHPR",
        field,
        value: s.into(),
    })
}

fn signed(v: &str, dir: &str, field: &'static str) -> Result<Option<f64>, HmrError> {
    let Some(x) = value(v, "HCHDG", field)? else {
        return Ok(None);
    };
    match dir {
        "E" => Ok(Some(x)),
        "W" => Ok(Some(-x)),
        _ => Err(HmrError::Field {
            sentence: "HCHDG",
            field,
            value: dir.into(),
        }),
    }
}

// ---------------------------------------------------------------------------------------------
// Encoding (the simulator's side).

fn opt1(x: Option<f64>) -> String {
    x.map(|v| format!("{v:.1}")).unwrap_or_default()
}

/// A `$PTNTHPR` sentence, values to 0.1° as the HMR3000 prints them.
pub fn encode_hpr(h: &Hpr) -> String {
    frame(
        '$',
        &format!(
            "PTNTHPR,{},{},{},{},{},{}",
            opt1(h.heading_deg),
            h.heading_status.letter(),
            opt1(h.pitch_deg),
            h.pitch_status.letter(),
            opt1(h.roll_deg),
            h.roll_status.letter()
        ),
    )
}

fn ew(x: Option<f64>) -> String {
    match x {
        Some(v) => format!("{:.1},{}", v.abs(), if v < 0.0 { 'W' } else { 'E' }),
        None => ",".into(),
    }
}

/// A `$HCHDG` sentence.
pub fn encode_hdg(h: &Hdg) -> String {
    frame(
        '$',
        &format!(
            "HCHDG,{},{},{}",
            opt1(h.heading_deg),
            ew(h.deviation_deg),
            ew(h.variation_deg)
        ),
    )
}

/// A `$HCHDT` sentence.
pub fn encode_hdt(h: &HeadingTrue) -> String {
    frame('$', &format!("HCHDT,{},T", opt1(h.heading_deg)))
}

/// A configuration reply.
pub fn encode_reply(r: &ConfigReply) -> String {
    match r {
        ConfigReply::Ok => frame('#', "!0000"),
        ConfigReply::Error(code) => frame('#', &format!("!{code}")),
        ConfigReply::Other(body) => frame('#', body),
    }
}

#[cfg(test)]
mod tests;
