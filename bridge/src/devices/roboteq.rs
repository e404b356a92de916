//! The RoboteQ motor controller codec: commands out (`!G`, `!M`, `!EX`, `!MG`, `^RWD`,
//! `^ECHOF`, queries `?FF`, `?A`, `?V`, `?S`), replies in (the echo, `+` / `-`, `X=…`); and the
//! reverse for the controller simulator.
//!
//! Every command ends with `\r`. By default the controller echoes each character, then
//! answers `+` (accepted) or `-` (rejected); a query answers `KEY=v1:v2…`. A 0x05 byte is
//! answered 0x06 (presence check). Lines are framed on `\r`; a stray `\n` is ignored.

use thiserror::Error;

use super::DecodeStats;

/// The longest reply line accepted, bytes.
pub const MAX_LINE_LEN: usize = 64;

/// Why a command could not be encoded, or a line was refused.
#[derive(Debug, Clone, PartialEq, Eq, Error)]
pub enum RoboteqError {
    /// A channel other than 1 or 2.
    #[error("channel must be 1 or 2, got {0}")]
    Channel(u8),
    /// A value outside −1000..1000 (or a negative watchdog).
    #[error("{what} must be within {min}..={max}, got {got}")]
    Range {
        /// Which value.
        what: &'static str,
        /// Lower bound.
        min: i64,
        /// Upper bound.
        max: i64,
        /// The value.
        got: i64,
    },
    /// A line longer than [`MAX_LINE_LEN`].
    #[error("line longer than {MAX_LINE_LEN} bytes")]
    Overlong,
    /// A non-printable byte inside a line.
    #[error("non-printable byte 0x{0:02x}")]
    Binary(u8),
    /// A line that is no reply or command this codec knows.
    #[error("unrecognised line {0:?}")]
    Unrecognised(String),
}

/// A query.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Query {
    /// `?FF`: fault flags.
    FaultFlags,
    /// `?A`: motor amps ×10, both channels.
    MotorAmps,
    /// `?V`: volts (internal ×10, battery ×10, 5 V output in mV).
    Volts,
    /// `?S` (both channels) or `?S cc`: speed, rpm.
    Speed(Option<u8>),
}

impl Query {
    /// The key of the answer (`FF`, `A`, `V`, `S`).
    pub fn key(self) -> &'static str {
        match self {
            Self::FaultFlags => "FF",
            Self::MotorAmps => "A",
            Self::Volts => "V",
            Self::Speed(_) => "S",
        }
    }
}

/// A command to the controller.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Command {
    /// `!G cc nn`: one channel, −1000..1000.
    Go {
        /// 1 or 2.
        channel: u8,
        /// −1000..1000.
        value: i32,
    },
    /// `!M nn mm`: both channels at once.
    Motors {
        /// Channel 1.
        ch1: i32,
        /// Channel 2.
        ch2: i32,
    },
    /// `!EX`: emergency stop.
    EmergencyStop,
    /// `!MG`: release the emergency stop.
    Release,
    /// `^RWD ms`: serial watchdog, 0 off.
    Watchdog {
        /// Milliseconds.
        ms: u32,
    },
    /// `^ECHOF n`: 1 turns the echo off, 0 on.
    EchoOff(bool),
    /// A query.
    Query(Query),
}

fn check_value(what: &'static str, v: i32) -> Result<(), RoboteqError> {
    if (-1000..=1000).contains(&v) {
        Ok(())
    } else {
        Err(RoboteqError::Range {
            what,
            min: -1000,
            max: 1000,
            got: i64::from(v),
        })
    }
}

fn check_channel(c: u8) -> Result<(), RoboteqError> {
    if c == 1 || c == 2 {
        Ok(())
    } else {
        Err(RoboteqError::Channel(c))
    }
}

impl Command {
    /// True for the `!` runtime commands, the only ones that refresh the serial watchdog.
    pub fn refreshes_watchdog(&self) -> bool {
        matches!(
            self,
            Self::Go { .. } | Self::Motors { .. } | Self::EmergencyStop | Self::Release
        )
    }

    /// The bytes to send, `\r` included.
    ///
    /// ```
    /// use tramline_bridge::devices::roboteq::Command;
    /// assert_eq!(Command::Go { channel: 1, value: -250 }.encode().unwrap(), "!G 1 -250\r");
    /// assert!(Command::Go { channel: 3, value: 0 }.encode().is_err());
    /// ```
    ///
    /// # Errors
    /// [`RoboteqError::Channel`] or [`RoboteqError::Range`] for a value the controller would
    /// refuse.
    pub fn encode(&self) -> Result<String, RoboteqError> {
        Ok(match *self {
            Self::Go { channel, value } => {
                check_channel(channel)?;
                check_value("power", value)?;
                format!("!G {channel} {value}\r")
            }
            Self::Motors { ch1, ch2 } => {
                check_value("channel 1 power", ch1)?;
                check_value("channel 2 power", ch2)?;
                format!("!M {ch1} {ch2}\r")
            }
            Self::EmergencyStop => "!EX\r".into(),
            Self::Release => "!MG\r".into(),
            Self::Watchdog { ms } => {
                if ms > 65_000 {
                    return Err(RoboteqError::Range {
                        what: "watchdog ms",
                        min: 0,
                        max: 65_000,
                        got: i64::from(ms),
                    });
                }
                format!("^RWD {ms}\r")
            }
            Self::EchoOff(off) => format!("^ECHOF {}\r", u8::from(off)),
            Self::Query(Query::Speed(Some(c))) => {
                check_channel(c)?;
                format!("?S {c}\r")
            }
            Self::Query(q) => format!("?{}\r", q.key()),
        })
    }

    /// Parses a command line (without `\r`), as the controller (simulator) reads it.
    /// Case-insensitive, spaces between arguments, like the controller.
    ///
    /// # Errors
    /// [`RoboteqError::Unrecognised`] for anything else, [`RoboteqError::Range`] or
    /// [`RoboteqError::Channel`] for a bad argument.
    pub fn parse(line: &str) -> Result<Self, RoboteqError> {
        let upper = line.trim().to_ascii_uppercase();
        let mut words = upper.split_ascii_whitespace();
        let head = words.next().unwrap_or_default();
        let args: Vec<&str> = words.collect();
        let bad = || RoboteqError::Unrecognised(line.to_string());
        let num = |i: usize| -> Result<i64, RoboteqError> {
            args.get(i).and_then(|s| s.parse().ok()).ok_or_else(bad)
        };
        let power = |i: usize, what| -> Result<i32, RoboteqError> {
            let v = num(i)?;
            let v = i32::try_from(v).map_err(|_| bad())?;
            check_value(what, v)?;
            Ok(v)
        };
        let channel = |i: usize| -> Result<u8, RoboteqError> {
            let c = u8::try_from(num(i)?).map_err(|_| bad())?;
            check_channel(c)?;
            Ok(c)
        };
        let cmd = match (head, args.len()) {
            ("!G", 2) => Self::Go {
                channel: channel(0)?,
                value: power(1, "power")?,
            },
            ("!M", 2) => Self::Motors {
                ch1: power(0, "channel 1 power")?,
                ch2: power(1, "channel 2 power")?,
            },
            ("!EX", 0) => Self::EmergencyStop,
            ("!MG", 0) => Self::Release,
            ("^RWD", 1) => Self::Watchdog {
                ms: u32::try_from(num(0)?)
                    .ok()
                    .filter(|&m| m <= 65_000)
                    .ok_or_else(bad)?,
            },
            ("^ECHOF", 1) => Self::EchoOff(num(0)? != 0),
            ("?FF", 0) => Self::Query(Query::FaultFlags),
            ("?A", 0) => Self::Query(Query::MotorAmps),
            ("?V", 0) => Self::Query(Query::Volts),
            ("?S", 0) => Self::Query(Query::Speed(None)),
            ("?S", 1) => Self::Query(Query::Speed(Some(channel(0)?))),
            _ => return Err(bad()),
        };
        Ok(cmd)
    }
}

/// Fault flags (`?FF`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Default)]
pub struct FaultFlags(pub u16);

impl FaultFlags {
    /// The names of the bits set, in bit order.
    pub fn names(self) -> Vec<&'static str> {
        const NAMES: [&str; 8] = [
            "overheat",
            "overvoltage",
            "undervoltage",
            "short circuit",
            "emergency stop",
            "sensor or script fault",
            "MOSFET failure",
            "default configuration loaded",
        ];
        NAMES
            .iter()
            .enumerate()
            .filter(|(i, _)| self.0 & (1 << i) != 0)
            .map(|(_, n)| *n)
            .collect()
    }

    /// True when no fault is set.
    pub fn is_clear(self) -> bool {
        self.0 == 0
    }
}

/// One line (or byte) from the controller.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum Reply {
    /// The echo of a command we sent.
    Echo(String),
    /// `+`: accepted.
    Ack,
    /// `-`: rejected.
    Nack,
    /// `KEY=v1:v2…`.
    Value {
        /// `FF`, `A`, `V`, `S`, …
        key: String,
        /// The colon-separated integers.
        values: Vec<i64>,
    },
    /// 0x06, the answer to a 0x05 presence check.
    Presence,
}

impl Reply {
    /// The bytes the controller (simulator) sends for this reply.
    pub fn encode(&self) -> String {
        match self {
            Self::Echo(s) => format!("{s}\r"),
            Self::Ack => "+\r".into(),
            Self::Nack => "-\r".into(),
            Self::Value { key, values } => {
                let v: Vec<String> = values.iter().map(i64::to_string).collect();
                format!("{key}={}\r", v.join(":"))
            }
            Self::Presence => "\x06".into(),
        }
    }
}

/// Cuts `\r`-terminated lines out of a byte stream (both directions use it).
#[derive(Debug, Clone, Default)]
pub struct CrFramer {
    buf: Vec<u8>,
    discarding: bool,
}

/// What the framer cut.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum Frame {
    /// A line, without its `\r`.
    Line(String),
    /// A control byte outside a line (0x05 or 0x06).
    Control(u8),
}

impl CrFramer {
    /// Feeds one byte.
    pub fn push(&mut self, b: u8) -> Option<Result<Frame, RoboteqError>> {
        match b {
            b'\r' => {
                let was_discarding = std::mem::take(&mut self.discarding);
                let line = std::mem::take(&mut self.buf);
                if was_discarding || line.is_empty() {
                    return None;
                }
                Some(Ok(Frame::Line(String::from_utf8_lossy(&line).into_owned())))
            }
            b'\n' => None,
            0x05 | 0x06 if self.buf.is_empty() => Some(Ok(Frame::Control(b))),
            _ if self.discarding => None,
            0x20..=0x7e => {
                if self.buf.len() >= MAX_LINE_LEN {
                    self.buf.clear();
                    self.discarding = true;
                    return Some(Err(RoboteqError::Overlong));
                }
                self.buf.push(b);
                None
            }
            _ => {
                self.buf.clear();
                self.discarding = true;
                Some(Err(RoboteqError::Binary(b)))
            }
        }
    }
}

/// Parses a reply line.
pub fn parse_reply(line: &str) -> Result<Reply, RoboteqError> {
    match line {
        "+" => return Ok(Reply::Ack),
        "-" => return Ok(Reply::Nack),
        _ => {}
    }
    if line.starts_with(['!', '?', '^', '%', '#', '~']) {
        return Ok(Reply::Echo(line.to_string()));
    }
    let bad = || RoboteqError::Unrecognised(line.to_string());
    let (key, rest) = line.split_once('=').ok_or_else(bad)?;
    if key.is_empty() || !key.bytes().all(|c| c.is_ascii_alphabetic()) {
        return Err(bad());
    }
    let values = rest
        .split(':')
        .map(|v| v.trim().parse::<i64>().map_err(|_| bad()))
        .collect::<Result<Vec<_>, _>>()?;
    Ok(Reply::Value {
        key: key.to_string(),
        values,
    })
}

/// Bytes from the controller in, [`Reply`]s out.
#[derive(Debug, Clone, Default)]
pub struct RoboteqDecoder {
    framer: CrFramer,
    stats: DecodeStats,
}

impl RoboteqDecoder {
    /// A decoder between lines.
    pub fn new() -> Self {
        Self::default()
    }

    /// Feeds a chunk; returns what completed in it.
    pub fn feed(&mut self, chunk: &[u8]) -> Vec<Result<Reply, RoboteqError>> {
        let mut out = Vec::new();
        for &b in chunk {
            let r = match self.framer.push(b) {
                None => continue,
                Some(Ok(Frame::Line(l))) => parse_reply(&l),
                Some(Ok(Frame::Control(0x06))) => Ok(Reply::Presence),
                Some(Ok(Frame::Control(c))) => Err(RoboteqError::Binary(c)),
                Some(Err(e)) => Err(e),
            };
            self.stats.count(&r);
            out.push(r);
        }
        out
    }

    /// Counts so far.
    pub fn stats(&self) -> &DecodeStats {
        &self.stats
    }
}

#[cfg(test)]
mod tests;
