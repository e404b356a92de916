//! MAVLink 2 towards ground stations: `tramline run` behaves as an ArduPilot Rover.
//!
//! # Layout
//!
//! | module | what |
//! |---|---|
//! | [`codec`] | frames in and out of bytes (sans-IO; the `mavlink` crate's generated dialect) |
//! | [`link`] | the transports: `udpout`, `udpin`, `tcpin` (several clients), `tcpout`, `serial` |
//! | [`vehicle`] | the vehicle state machine: a message and the time in, messages out (sans-IO) |
//! | [`mode`] | the modes: Rover's numbers and names |
//! | [`mission`] | the mission protocol (upload with re-requests, download, clear, set current) |
//! | [`ftp`] | MAVLink FTP, read-only: `@PARAM/param.pck` (ArduPilot's packed parameters) and the flight logs |
//! | [`failsafe`] | the failsafes' state and event record (the geofence is `tramline_core::fence`) |
//! | [`params`] | the parameters and their file |
//! | [`telemetry`] | the streamed messages and their rates (`SET_MESSAGE_INTERVAL`) |
//! | [`plan`] | mission files on disk (the formats are `tramline_core::plan`'s) |
//! | [`signing`] | MAVLink 2 message signing: the key file, signing out, checking in, SETUP_SIGNING |
//!
//! The vehicle never touches a socket: [`link`] tasks decode frames and pass them, tagged with
//! the link they came on, to the one task that owns the [`vehicle::Vehicle`]; its answers go
//! back to that link and its telemetry to every link.

pub mod codec;
pub mod failsafe;
pub mod ftp;
pub mod link;
pub mod mission;
pub mod mode;
pub mod params;
pub mod plan;
pub mod signing;
pub mod swing;
pub mod telemetry;
pub mod vehicle;

/// The dialect every frame is decoded with (ArduPilot's, which includes `common`).
pub use ::mavlink::dialects::ardupilotmega as dialect;

/// Which link a message came on (one per UDP socket, per TCP client, per serial port).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub struct LinkId(pub u32);

/// Where a message goes.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Dest {
    /// Every link (telemetry, heartbeats, events).
    All,
    /// One link (the answer to a request that came on it).
    Link(LinkId),
}

/// A message the vehicle sends.
#[derive(Debug, Clone, PartialEq)]
pub struct Out {
    /// Where it goes.
    pub to: Dest,
    /// The message.
    pub msg: dialect::MavMessage,
}

/// Who sent a request: the link and the sender's MAVLink address (the reply's target).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Peer {
    /// The link it came on.
    pub link: LinkId,
    /// The sender's system id.
    pub system: u8,
    /// The sender's component id.
    pub component: u8,
}

/// The vehicle's system id (ArduPilot's default).
pub const SYSTEM_ID: u8 = 1;
/// The autopilot's component id (`MAV_COMP_ID_AUTOPILOT1`).
pub const COMPONENT_ID: u8 = 1;

/// A fixed-size MAVLink string (param ids, STATUSTEXT) from `s`, truncated to fit.
pub fn chars<const N: usize>(s: &str) -> ::mavlink::types::CharArray<N> {
    let mut b = [0u8; N];
    for (d, c) in b.iter_mut().zip(s.bytes()) {
        *d = c;
    }
    ::mavlink::types::CharArray::new(b)
}

/// The text of a fixed-size MAVLink string, up to its first NUL.
pub fn text<const N: usize>(c: &::mavlink::types::CharArray<N>) -> String {
    let b: &[u8] = &c[..];
    let end = b.iter().position(|&x| x == 0).unwrap_or(b.len());
    // Text from the wire reaches STATUSTEXTs and the log: no control characters.
    crate::input::printable(&String::from_utf8_lossy(&b[..end]))
}

#[cfg(test)]
mod tests;

/// `msg` to every link.
pub(crate) fn out_all(msg: dialect::MavMessage) -> Out {
    Out { to: Dest::All, msg }
}

/// A STATUSTEXT of severity `sev` to every link (one chunk: `s` is cut to 50 bytes).
pub(crate) fn statustext(sev: dialect::MavSeverity, s: &str) -> Out {
    out_all(dialect::MavMessage::STATUSTEXT(dialect::STATUSTEXT_DATA {
        severity: sev,
        text: chars(s),
        id: 0,
        chunk_seq: 0,
    }))
}
