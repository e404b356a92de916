//! MAVLink FTP (`FILE_TRANSFER_PROTOCOL`), read-only: the parameters as ArduPilot's packed
//! `@PARAM/param.pck`, and the flight logs under `logs/`, so that a ground station fetches the
//! parameters in one transfer (MAVProxy and QGroundControl try this first with an ArduPilot)
//! and downloads the robot's MCAP logs over its telemetry link (`ftp get logs/NAME`).
//!
//! The protocol is <https://mavlink.io/en/services/ftp.html>; where the page is silent this
//! follows ArduPilot's server (`libraries/GCS_MAVLink/GCS_FTP.cpp`): replies carry the request's
//! sequence number plus one and its session; the last single reply to a client's session is
//! sent again, not recomputed, when the same request comes back (its reply was lost); up to five
//! sessions, one open file each, a session idle for 3 s may be taken over and one idle for 20 s
//! is closed; a burst read ends with a short packet marked `burst_complete` and a NAK EOF.
//! The `mavlink` crate carries the message, but its payload is 251 opaque bytes: the header,
//! the opcodes and the directory and `param.pck` formats are written here.
//!
//! The server is sans-IO except for the log directory, which it reads directly: a listing, an
//! `open` and reads of at most [`BURST_PACKETS`] × 239 bytes per request (page-cache reads of a
//! few kilobytes, well inside a control step). Nothing is ever written, renamed or removed: the
//! write opcodes answer `FileProtected`. Paths cannot leave the root: `..`, `.`, empty and
//! NUL-bearing components are refused, and a resolved path (symbolic links followed) must lie
//! inside the log directory; only the log folder's own regular files are served (no sub-folders,
//! no FIFOs or devices), and `CalcFileCRC32` only hashes logs up to [`CRC_MAX_BYTES`].

use std::fs::File;
use std::os::unix::fs::FileExt as _;
use std::path::{Path, PathBuf};

use super::Peer;
use super::params::{PARAMS, ParamKind};

/// The payload's length (the message's `payload` field).
pub const PAYLOAD_LEN: usize = 251;
/// The data bytes of one packet.
pub const DATA_LEN: usize = 239;
const HEADER_LEN: usize = PAYLOAD_LEN - DATA_LEN;
/// The packets a burst-read request is answered with at first. ArduPilot sends up to 2000 from
/// a worker thread that waits for the link; here a burst joins its link's paced backlog
/// ([`super::link`]), and its length follows the link: each burst should be through it in
/// about [`BURST_TARGET_S`], because pymavlink's MAVFTP client gives up on a transfer after
/// 3.7 s without sending (`idle_detection_time`) and a burst that arrives without a pause of
/// 0.5 s makes it send nothing. The first burst of a session is this long (4.2 kB: 0.7 s at
/// 57600 baud, 1.6 s when telemetry and a radio's buffers leave FTP half the link); the next
/// ones are sized by the rate at which the
/// client came back for more (`burst_complete` on a full packet, as MAVProxy and QGC ask),
/// from [`MIN_BURST_PACKETS`] to [`MAX_BURST_PACKETS`].
pub const BURST_PACKETS: usize = 16;
/// The shortest burst (a link slower than 1.4 kB/s).
pub const MIN_BURST_PACKETS: usize = 8;
/// The longest burst (30 kB, the most a link's paced backlog holds twice).
pub const MAX_BURST_PACKETS: usize = 128;
/// A burst asked for again from the same place this long after its last progress was lost
/// on the way, seconds (wall).
const RESEND_AFTER_S: f64 = 2.0;
/// The time a burst should take to cross its link.
const BURST_TARGET_S: f64 = 1.5;
/// A burst packet on the wire: the 251-byte payload and MAVLink 2's 12 bytes around it.
const BURST_FRAME_BYTES: f64 = 263.0;
/// Sessions open at once (ArduPilot's `AP_MAVLINK_FTP_MAX_SESSIONS`).
const MAX_SESSIONS: usize = 5;
/// A session idle this long may be taken by a new one (ArduPilot's `FTP_SESSION_TIMEOUT`).
const SESSION_TAKEOVER_S: f64 = 3.0;
/// A session idle this long is closed (ArduPilot's `FTP_SESSION_KILL_TIMEOUT`).
const SESSION_KILL_S: f64 = 20.0;
/// Clients whose last reply is kept (a sender cycling through addresses cannot grow it).
const LAST_REPLIES: usize = 2 * MAX_SESSIONS;
/// The largest log file `CalcFileCRC32` reads (in the control step: 4 MB is a few ms).
pub const CRC_MAX_BYTES: u64 = 4_000_000;
/// The parameter file's name.
pub const PARAM_FILE: &str = "@PARAM/param.pck";
/// The folder the flight logs appear under.
pub const LOGS: &str = "logs";

/// The opcodes (the spec's `MAV_FTP_OPCODE`, by its names).
#[allow(missing_docs)]
pub mod op {
    pub const NONE: u8 = 0;
    pub const TERMINATE_SESSION: u8 = 1;
    pub const RESET_SESSIONS: u8 = 2;
    pub const LIST_DIRECTORY: u8 = 3;
    pub const OPEN_FILE_RO: u8 = 4;
    pub const READ_FILE: u8 = 5;
    pub const CREATE_FILE: u8 = 6;
    pub const WRITE_FILE: u8 = 7;
    pub const REMOVE_FILE: u8 = 8;
    pub const CREATE_DIRECTORY: u8 = 9;
    pub const REMOVE_DIRECTORY: u8 = 10;
    pub const OPEN_FILE_WO: u8 = 11;
    pub const TRUNCATE_FILE: u8 = 12;
    pub const RENAME: u8 = 13;
    pub const CALC_FILE_CRC32: u8 = 14;
    pub const BURST_READ_FILE: u8 = 15;
    pub const LIST_DIRECTORY_WITH_TIME: u8 = 16;
    pub const ACK: u8 = 128;
    pub const NAK: u8 = 129;
}

/// The NAK error codes (the spec's `MAV_FTP_ERR`, by its names).
#[allow(missing_docs)]
pub mod err {
    pub const FAIL: u8 = 1;
    pub const INVALID_DATA_SIZE: u8 = 3;
    pub const INVALID_SESSION: u8 = 4;
    pub const NO_SESSIONS_AVAILABLE: u8 = 5;
    pub const EOF: u8 = 6;
    pub const UNKNOWN_COMMAND: u8 = 7;
    pub const FILE_PROTECTED: u8 = 9;
    pub const FILE_NOT_FOUND: u8 = 10;
}

/// One FTP packet: the payload's 12-byte little-endian header and its data.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Packet {
    /// Sequence number.
    pub seq: u16,
    /// Session id.
    pub session: u8,
    /// Opcode ([`op`]).
    pub opcode: u8,
    /// Data bytes used.
    pub size: u8,
    /// In a reply: the request's opcode.
    pub req_opcode: u8,
    /// The last packet of a burst.
    pub burst_complete: bool,
    /// Offset in the file, or the first directory entry.
    pub offset: u32,
    /// The data (`size` bytes of it are meaningful).
    pub data: [u8; DATA_LEN],
}

impl Packet {
    /// Reads a payload (MAVLink 2 trims its trailing zeros; the message is zero-filled).
    pub fn parse(p: &[u8; PAYLOAD_LEN]) -> Self {
        let mut data = [0; DATA_LEN];
        data.copy_from_slice(&p[HEADER_LEN..]);
        Self {
            seq: u16::from_le_bytes([p[0], p[1]]),
            session: p[2],
            opcode: p[3],
            size: p[4],
            req_opcode: p[5],
            burst_complete: p[6] != 0,
            offset: u32::from_le_bytes([p[8], p[9], p[10], p[11]]),
            data,
        }
    }

    /// The payload.
    pub fn encode(&self) -> [u8; PAYLOAD_LEN] {
        let mut p = [0; PAYLOAD_LEN];
        p[0..2].copy_from_slice(&self.seq.to_le_bytes());
        p[2] = self.session;
        p[3] = self.opcode;
        p[4] = self.size;
        p[5] = self.req_opcode;
        p[6] = u8::from(self.burst_complete);
        p[8..12].copy_from_slice(&self.offset.to_le_bytes());
        p[HEADER_LEN..].copy_from_slice(&self.data);
        p
    }

    /// The meaningful data (`size` bytes, at most [`DATA_LEN`]).
    pub fn body(&self) -> &[u8] {
        &self.data[..usize::from(self.size).min(DATA_LEN)]
    }

    /// A request (for clients and tests).
    pub fn request(seq: u16, session: u8, opcode: u8, offset: u32, body: &[u8]) -> Self {
        let mut p = Self {
            seq,
            session,
            opcode,
            size: 0,
            req_opcode: 0,
            burst_complete: false,
            offset,
            data: [0; DATA_LEN],
        };
        p.set_body(body);
        p
    }

    fn set_body(&mut self, body: &[u8]) {
        let n = body.len().min(DATA_LEN);
        self.data = [0; DATA_LEN];
        self.data[..n].copy_from_slice(&body[..n]);
        self.size = n as u8;
    }

    /// One line for a log: the header, not the data.
    pub fn summary(&self) -> String {
        format!(
            "FTP seq {} session {} opcode {} req_opcode {} size {} offset {}{}",
            self.seq,
            self.session,
            self.opcode,
            self.req_opcode,
            self.size,
            self.offset,
            if self.burst_complete {
                " burst complete"
            } else {
                ""
            }
        )
    }
}

/// What an open session reads from.
#[derive(Debug)]
enum Content {
    /// A file made at open (`param.pck`).
    Bytes(Vec<u8>),
    /// A file in the log directory.
    File(File),
}

impl Content {
    /// Up to `max` bytes at `offset` (empty at or after the end).
    fn read(&self, offset: u64, max: usize) -> std::io::Result<Vec<u8>> {
        match self {
            Self::Bytes(b) => {
                let start = usize::try_from(offset).unwrap_or(usize::MAX).min(b.len());
                Ok(b[start..(start + max).min(b.len())].to_vec())
            }
            Self::File(f) => {
                let mut buf = vec![0; max];
                let mut n = 0;
                while n < max {
                    match f.read_at(&mut buf[n..], offset + n as u64) {
                        Ok(0) => break,
                        Ok(k) => n += k,
                        Err(e) if e.kind() == std::io::ErrorKind::Interrupted => {}
                        Err(e) => return Err(e),
                    }
                }
                buf.truncate(n);
                Ok(buf)
            }
        }
    }
}

#[derive(Debug)]
struct Session {
    client: Peer,
    id: u8,
    content: Option<Content>,
    last_used_s: f64,
}

/// The last single reply to a client's session, sent again for a repeated request.
#[derive(Debug)]
struct LastReply {
    at_s: f64,
    client: Peer,
    request: Packet,
    reply: Packet,
}

/// The last burst read answered, per client and session.
#[derive(Debug, Clone, Copy, PartialEq)]
struct LastBurst {
    client: Peer,
    session: u8,
    /// The request's sequence number.
    seq: u16,
    /// When it was answered, wall seconds.
    at_s: f64,
    /// The packets it was answered with (a continuation asks with seq + packets + 1).
    packets: usize,
    /// The offset just past the burst's data.
    end: u32,
    /// The furthest offset the client has asked this burst again from (its progress).
    progress: u32,
    /// When that progress was last seen (the burst's answer, or a retry from further on).
    progress_s: f64,
    /// The length of this client's bursts from now on.
    next_len: usize,
}

/// The server: its sessions and the directory the logs are read from.
#[derive(Debug, Default)]
pub struct FtpServer {
    logs: Option<PathBuf>,
    sessions: Vec<Session>,
    last: Vec<LastReply>,
    bursts: Vec<LastBurst>,
    /// Bulk frames still waiting for the link of the request being handled.
    waiting: usize,
}

/// What a path names in the server's tree.
enum Node {
    Root,
    ParamDir,
    ParamFile(ParamQuery),
    /// A path in the log directory (the directory itself when empty).
    Log(PathBuf),
}

/// `param.pck`'s query (`?withdefaults=1&start=N&count=N`, as ArduPilot reads it).
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct ParamQuery {
    /// Each value that differs from its default carries the default too (magic 0x671c).
    pub with_defaults: bool,
    /// The first parameter.
    pub start: usize,
    /// How many (0: all from `start`).
    pub count: usize,
}

impl FtpServer {
    /// A server whose `logs/` is `logs` (none: no logs to list).
    pub fn new(logs: Option<PathBuf>) -> Self {
        Self {
            logs,
            ..Self::default()
        }
    }

    /// Tells the server how many of its frames still wait for the link the next request came
    /// on (the link's paced backlog). A burst read repeated while frames wait is not answered
    /// again: the client timed out (pymavlink and MAVProxy ask again after 0.5 s without a
    /// packet, less than a slow radio may need to start delivering), the burst's packets are
    /// on their way, and a second copy would only double what the radio has to carry.
    pub fn set_waiting(&mut self, waiting: usize) {
        self.waiting = waiting;
    }

    /// The replies to one request. `values` gives the parameters' current values, in the order
    /// of [`PARAMS`], when `param.pck` is opened.
    pub fn handle(
        &mut self,
        now_s: f64,
        client: Peer,
        req: &Packet,
        values: &dyn Fn(usize) -> f32,
    ) -> Vec<Packet> {
        // Replies coming back (another server's, or an echo) are not requests.
        if req.opcode == op::ACK || req.opcode == op::NAK {
            return Vec::new();
        }
        // The cache of last replies: bounded, and as old as a session at most.
        self.last.retain(|l| now_s - l.at_s < SESSION_KILL_S);
        if let Some(l) = self
            .last
            .iter()
            .find(|l| l.client == client && l.request == *req)
        {
            return vec![l.reply.clone()];
        }
        self.sessions
            .retain(|s| now_s - s.last_used_s < SESSION_KILL_S);
        let mut reply = Packet {
            seq: req.seq.wrapping_add(1),
            session: req.session,
            opcode: op::ACK,
            size: 0,
            req_opcode: req.opcode,
            burst_complete: false,
            offset: req.offset,
            data: [0; DATA_LEN],
        };
        let result = match req.opcode {
            op::NONE => Ok(()),
            op::RESET_SESSIONS => {
                self.sessions.retain(|s| s.client != client);
                self.bursts.retain(|b| b.client != client);
                Ok(())
            }
            op::TERMINATE_SESSION => {
                self.forget_bursts(client, req.session);
                let before = self.sessions.len();
                self.sessions
                    .retain(|s| !(s.client == client && s.id == req.session));
                if self.sessions.len() == before {
                    Err(err::INVALID_SESSION)
                } else {
                    Ok(())
                }
            }
            op::LIST_DIRECTORY | op::LIST_DIRECTORY_WITH_TIME => {
                self.list(req, &mut reply, req.opcode == op::LIST_DIRECTORY_WITH_TIME)
            }
            op::OPEN_FILE_RO => self.open(now_s, client, req, &mut reply, values),
            op::READ_FILE => self.read(now_s, client, req, &mut reply),
            op::BURST_READ_FILE => return self.burst(now_s, client, req, reply),
            op::CALC_FILE_CRC32 => self.crc(req, &mut reply, values),
            op::CREATE_FILE
            | op::WRITE_FILE
            | op::REMOVE_FILE
            | op::CREATE_DIRECTORY
            | op::REMOVE_DIRECTORY
            | op::OPEN_FILE_WO
            | op::TRUNCATE_FILE
            | op::RENAME => Err(err::FILE_PROTECTED),
            _ => Err(err::UNKNOWN_COMMAND),
        };
        if let Err(e) = result {
            nak(&mut reply, e);
        }
        self.last.retain(|l| l.client != client);
        if self.last.len() >= LAST_REPLIES {
            self.last.remove(0);
        }
        self.last.push(LastReply {
            at_s: now_s,
            client,
            request: req.clone(),
            reply: reply.clone(),
        });
        vec![reply]
    }

    /// Sessions open now.
    pub fn open_sessions(&self) -> usize {
        self.sessions.len()
    }

    fn session(&mut self, now_s: f64, client: Peer, id: u8) -> Option<&mut Session> {
        let s = self
            .sessions
            .iter_mut()
            .find(|s| s.client == client && s.id == id)?;
        s.last_used_s = now_s;
        Some(s)
    }

    fn open(
        &mut self,
        now_s: f64,
        client: Peer,
        req: &Packet,
        reply: &mut Packet,
        values: &dyn Fn(usize) -> f32,
    ) -> Result<(), u8> {
        let path = request_path(req)?;
        if self
            .session(now_s, client, req.session)
            .is_some_and(|s| s.content.is_some())
        {
            // One open file per session (ArduPilot: "a file is already open").
            return Err(err::FAIL);
        }
        let content = match self.resolve(&path)? {
            Node::ParamFile(q) => Content::Bytes(param_pck(q, values).ok_or(err::FAIL)?),
            Node::Log(p) if !p.as_os_str().is_empty() => {
                let full = self.log_path(&p)?;
                // Only regular files: opening a FIFO would block the control step.
                if !std::fs::metadata(&full).map_err(io_err)?.is_file() {
                    return Err(err::FAIL);
                }
                Content::File(File::open(&full).map_err(io_err)?)
            }
            _ => return Err(err::FAIL),
        };
        let len = match &content {
            Content::Bytes(b) => b.len() as u64,
            Content::File(f) => f.metadata().map_err(io_err)?.len(),
        };
        // A new file: its bursts start afresh (a repeated sequence number is no retry of the
        // last file's).
        self.forget_bursts(client, req.session);
        if let Some(s) = self.session(now_s, client, req.session) {
            s.content = Some(content);
        } else {
            if self.sessions.len() >= MAX_SESSIONS {
                // The longest idle may be taken over once it has been idle long enough.
                let (k, idle) = self
                    .sessions
                    .iter()
                    .enumerate()
                    .map(|(k, s)| (k, now_s - s.last_used_s))
                    .max_by(|a, b| a.1.total_cmp(&b.1))
                    .unwrap_or((0, 0.0));
                if idle < SESSION_TAKEOVER_S {
                    return Err(err::NO_SESSIONS_AVAILABLE);
                }
                self.sessions.remove(k);
            }
            self.sessions.push(Session {
                client,
                id: req.session,
                content: Some(content),
                last_used_s: now_s,
            });
        }
        reply.offset = 0;
        reply.set_body(&u32::try_from(len).unwrap_or(u32::MAX).to_le_bytes());
        Ok(())
    }

    fn read(
        &mut self,
        now_s: f64,
        client: Peer,
        req: &Packet,
        reply: &mut Packet,
    ) -> Result<(), u8> {
        let s = self
            .session(now_s, client, req.session)
            .ok_or(err::INVALID_SESSION)?;
        let c = s.content.as_ref().ok_or(err::FILE_NOT_FOUND)?;
        let max = if req.size == 0 {
            DATA_LEN
        } else {
            usize::from(req.size).min(DATA_LEN)
        };
        let bytes = c.read(u64::from(req.offset), max).map_err(io_err)?;
        if bytes.is_empty() {
            return Err(err::EOF);
        }
        reply.set_body(&bytes);
        Ok(())
    }

    fn forget_bursts(&mut self, client: Peer, session: u8) {
        self.bursts
            .retain(|b| !(b.client == client && b.session == session));
    }

    fn burst(&mut self, now_s: f64, client: Peer, req: &Packet, first: Packet) -> Vec<Packet> {
        let mine = |b: &LastBurst| b.client == client && b.session == req.session;
        let last = self.bursts.iter().copied().find(|b| mine(b));
        // The same request again: the client heard nothing for 0.5 s and asks again from what
        // it has. While the burst's frames still wait for the link, while what it has keeps
        // growing inside the burst (its packets are arriving, only slower than the client's
        // patience), or for [`RESEND_AFTER_S`] after the last sign of progress (a slow
        // radio's buffers hold about a second of the link), the rest is on its way: answering
        // again would put a second copy behind the first, whose sequence numbers the client
        // has moved past (pymavlink drops them as stale and gives up after 3.7 s without a
        // packet it wants). Asked again from the same place after that, the rest was lost,
        // and is sent again. The client's retries every 0.5 s keep its own transfer alive.
        // (From the burst's end on it asks for data not sent yet: answered.)
        if let Some(b) = last.filter(|b| b.seq == req.seq && req.offset < b.end) {
            let advanced = req.offset > b.progress;
            let patient = now_s - b.progress_s < RESEND_AFTER_S;
            if self.waiting > 0 || advanced || patient {
                if let Some(x) = self.bursts.iter_mut().find(|x| mine(x))
                    && advanced
                {
                    x.progress = req.offset;
                    x.progress_s = now_s;
                }
                return Vec::new();
            }
        }
        let len = match last {
            // The client came back for more: its last burst crossed the link in that time.
            Some(b) if usize::from(req.seq.wrapping_sub(b.seq)) == b.packets + 1 => {
                let rate = b.packets as f64 * BURST_FRAME_BYTES / (now_s - b.at_s).max(1e-3);
                ((rate * BURST_TARGET_S / BURST_FRAME_BYTES) as usize)
                    .clamp(MIN_BURST_PACKETS, MAX_BURST_PACKETS)
            }
            Some(b) => b.next_len,
            None => BURST_PACKETS,
        };
        let out = self.burst_of(now_s, client, req, first, len);
        let end = out
            .iter()
            .filter(|r| r.opcode == op::ACK)
            .map(|r| r.offset.saturating_add(u32::from(r.size)))
            .max()
            .unwrap_or(req.offset);
        self.bursts.retain(|b| !mine(b));
        self.bursts.push(LastBurst {
            client,
            session: req.session,
            seq: req.seq,
            at_s: now_s,
            packets: out.len(),
            end,
            progress: req.offset,
            progress_s: now_s,
            next_len: len,
        });
        if self.bursts.len() > LAST_REPLIES {
            self.bursts.remove(0);
        }
        out
    }

    /// A burst of at most `len` packets.
    fn burst_of(
        &mut self,
        now_s: f64,
        client: Peer,
        req: &Packet,
        first: Packet,
        len: usize,
    ) -> Vec<Packet> {
        let mut reply = first;
        let content = match self.session(now_s, client, req.session) {
            None => Err(err::INVALID_SESSION),
            Some(s) => s.content.as_ref().ok_or(err::FILE_NOT_FOUND),
        };
        let c = match content {
            Ok(c) => c,
            Err(e) => {
                nak(&mut reply, e);
                return vec![reply];
            }
        };
        let max = if req.size == 0 {
            DATA_LEN
        } else {
            usize::from(req.size).min(DATA_LEN)
        };
        let mut out = Vec::new();
        let mut offset = u64::from(req.offset);
        for i in 0..len {
            let bytes = match c.read(offset, max) {
                Ok(b) => b,
                Err(e) => {
                    nak(&mut reply, io_err(e));
                    out.push(reply);
                    return out;
                }
            };
            if bytes.is_empty() {
                break;
            }
            let short = bytes.len() < max;
            reply.offset = u32::try_from(offset).unwrap_or(u32::MAX);
            reply.set_body(&bytes);
            reply.burst_complete = short || i + 1 == len;
            offset += bytes.len() as u64;
            out.push(reply.clone());
            reply.seq = reply.seq.wrapping_add(1);
            if reply.burst_complete {
                if !short {
                    // A full burst: the client asks for more from `offset`.
                    return out;
                }
                break;
            }
        }
        // The end of the file: a NAK EOF at its end (after the short packet, if any).
        reply.offset = u32::try_from(offset).unwrap_or(u32::MAX);
        reply.burst_complete = true;
        nak(&mut reply, err::EOF);
        out.push(reply);
        out
    }

    fn crc(
        &self,
        req: &Packet,
        reply: &mut Packet,
        values: &dyn Fn(usize) -> f32,
    ) -> Result<(), u8> {
        let path = request_path(req)?;
        let bytes = match self.resolve(&path)? {
            Node::ParamFile(q) => param_pck(q, values).ok_or(err::FAIL)?,
            Node::Log(p) if !p.as_os_str().is_empty() => {
                let full = self.log_path(&p)?;
                let meta = std::fs::metadata(&full).map_err(io_err)?;
                // Regular files only (a FIFO blocks), and small enough to hash in a step.
                if !meta.is_file() || meta.len() > CRC_MAX_BYTES {
                    return Err(err::FAIL);
                }
                std::fs::read(&full).map_err(io_err)?
            }
            _ => return Err(err::FAIL),
        };
        reply.offset = 0;
        reply.set_body(&ardupilot_crc32(&bytes).to_le_bytes());
        Ok(())
    }

    fn list(&self, req: &Packet, reply: &mut Packet, with_time: bool) -> Result<(), u8> {
        let path = request_path(req)?;
        let entries = match self.resolve(&path)? {
            Node::Root => {
                let mut e = vec![Entry::dir("@PARAM")];
                if self.logs.is_some() {
                    e.push(Entry::dir(LOGS));
                }
                e
            }
            Node::ParamDir => {
                let size = param_pck(ParamQuery::default(), &|_| 0.0).map_or(0, |b| b.len());
                vec![Entry::file("param.pck", size as u64, 0)]
            }
            Node::Log(p) => self.log_entries(&p)?,
            Node::ParamFile(_) => return Err(err::FAIL),
        };
        let skip = usize::try_from(req.offset).unwrap_or(usize::MAX);
        if skip >= entries.len() {
            return Err(err::EOF);
        }
        // Whole entries, each NUL-terminated, while they fit.
        let mut body = Vec::new();
        for e in &entries[skip..] {
            let text = e.text(with_time);
            if body.len() + text.len() + 1 > DATA_LEN {
                break;
            }
            body.extend_from_slice(text.as_bytes());
            body.push(0);
        }
        if body.is_empty() {
            return Err(err::FAIL);
        }
        reply.set_body(&body);
        Ok(())
    }

    /// The entries of a folder in the log directory, by name; names that cannot go on the
    /// wire (not UTF-8, control characters, too long for a packet) are left out.
    fn log_entries(&self, rel: &Path) -> Result<Vec<Entry>, u8> {
        let dir = self.log_path(rel)?;
        let mut out = Vec::new();
        for e in std::fs::read_dir(&dir).map_err(io_err)? {
            let Ok(e) = e else { continue };
            let Some(name) = e.file_name().to_str().map(str::to_string) else {
                continue;
            };
            if name.chars().any(char::is_control) || name.len() > 200 {
                continue;
            }
            // What the entry itself is: a link is not followed (its target may lie outside).
            let Ok(meta) = std::fs::symlink_metadata(e.path()) else {
                continue;
            };
            let mtime = meta
                .modified()
                .ok()
                .and_then(|t| t.duration_since(std::time::UNIX_EPOCH).ok())
                .map_or(0, |d| d.as_secs());
            if meta.is_file() {
                out.push(Entry::file(&name, meta.len(), mtime));
            }
        }
        out.sort_by(|a, b| a.name.cmp(&b.name));
        Ok(out)
    }

    /// What `path` names: `/`, `@PARAM`, `@PARAM/param.pck[?query]`, `logs[/...]`.
    fn resolve(&self, path: &str) -> Result<Node, u8> {
        let trimmed = path.trim_start_matches('/');
        let (name, query) = trimmed.split_once('?').unwrap_or((trimmed, ""));
        let name = name.trim_end_matches('/');
        if name.is_empty() {
            return Ok(Node::Root);
        }
        if name == "@PARAM" {
            return Ok(Node::ParamDir);
        }
        if name == PARAM_FILE {
            return parse_query(query).map(Node::ParamFile);
        }
        if !query.is_empty() {
            return Err(err::FILE_NOT_FOUND);
        }
        let mut parts = name.split('/');
        if parts.next() != Some(LOGS) || self.logs.is_none() {
            return Err(err::FILE_NOT_FOUND);
        }
        // The log folder's own files only: one name, no sub-folders.
        let mut rel = PathBuf::new();
        for (k, c) in parts.enumerate() {
            if k > 0 || c.is_empty() || c == "." || c == ".." {
                return Err(err::FILE_NOT_FOUND);
            }
            rel.push(c);
        }
        Ok(Node::Log(rel))
    }

    /// The file `rel` names in the log directory, if it lies inside it once links are followed.
    fn log_path(&self, rel: &Path) -> Result<PathBuf, u8> {
        let root = self.logs.as_ref().ok_or(err::FILE_NOT_FOUND)?;
        let root = root.canonicalize().map_err(io_err)?;
        let full = root.join(rel).canonicalize().map_err(io_err)?;
        if !full.starts_with(&root) {
            return Err(err::FILE_NOT_FOUND);
        }
        Ok(full)
    }
}

fn nak(reply: &mut Packet, e: u8) {
    reply.opcode = op::NAK;
    reply.set_body(&[e]);
}

fn io_err(e: std::io::Error) -> u8 {
    if e.kind() == std::io::ErrorKind::NotFound {
        err::FILE_NOT_FOUND
    } else {
        err::FAIL
    }
}

/// The path a request carries: `size` bytes (a trailing NUL allowed), UTF-8, no NUL inside.
fn request_path(req: &Packet) -> Result<String, u8> {
    let body = req.body();
    let body = body.strip_suffix(&[0]).unwrap_or(body);
    if body.contains(&0) || usize::from(req.size) > DATA_LEN {
        return Err(err::INVALID_DATA_SIZE);
    }
    std::str::from_utf8(body)
        .map(str::to_string)
        .map_err(|_| err::FILE_NOT_FOUND)
}

fn parse_query(q: &str) -> Result<ParamQuery, u8> {
    let mut out = ParamQuery::default();
    for kv in q.split('&').filter(|s| !s.is_empty()) {
        let (k, v) = kv.split_once('=').ok_or(err::FAIL)?;
        let n: usize = v.parse().map_err(|_| err::FAIL)?;
        match k {
            "withdefaults" if n <= 1 => out.with_defaults = n == 1,
            "start" if n < 65535 => out.start = n,
            "count" if n < 65535 => out.count = n,
            _ => return Err(err::FAIL),
        }
    }
    Ok(out)
}

struct Entry {
    name: String,
    /// `None` for a folder.
    size: Option<u64>,
    mtime: u64,
}

impl Entry {
    fn dir(name: &str) -> Self {
        Self {
            name: name.to_string(),
            size: None,
            mtime: 0,
        }
    }

    fn file(name: &str, size: u64, mtime: u64) -> Self {
        Self {
            name: name.to_string(),
            size: Some(size),
            mtime,
        }
    }

    /// `F<name>\t<size>` or `D<name>` (with the time: `F<name>\t<size>\t<unix s>`).
    fn text(&self, with_time: bool) -> String {
        match (self.size, with_time) {
            (None, _) => format!("D{}", self.name),
            (Some(s), false) => format!("F{}\t{s}", self.name),
            (Some(s), true) => format!("F{}\t{s}\t{}", self.name, self.mtime),
        }
    }
}

/// ArduPilot's FTP CRC: the reflected CRC-32 of zlib, but from a zero register and without the
/// final inversion (`crc_crc32(0, ...)`; MAVProxy's `crc` command expects it).
pub fn ardupilot_crc32(bytes: &[u8]) -> u32 {
    // crc32fast inverts on the way in and out: start from the inverted zero, invert the end.
    let mut h = crc32fast::Hasher::new_with_initial(!0);
    h.update(bytes);
    !h.finalize()
}

/// The magic of `param.pck`, without and with defaults.
pub const PCK_MAGIC: u16 = 0x671b;
/// The magic when each value that is not its default carries its default.
pub const PCK_MAGIC_DEFAULTS: u16 = 0x671c;

/// ArduPilot's type codes in `param.pck` (`AP_PARAM_INT8` = 1, `INT16` 2, `INT32` 3, `FLOAT` 4).
fn pck_type(kind: ParamKind) -> (u8, usize) {
    match kind {
        ParamKind::Int8 => (1, 1),
        ParamKind::Int32 => (3, 4),
        ParamKind::Real32 => (4, 4),
    }
}

fn pck_value(kind: ParamKind, v: f32) -> Vec<u8> {
    match kind {
        ParamKind::Int8 => vec![(v.round().clamp(-128.0, 127.0) as i8) as u8],
        ParamKind::Int32 => (v.round() as i32).to_le_bytes().to_vec(),
        ParamKind::Real32 => v.to_le_bytes().to_vec(),
    }
}

/// The parameters as ArduPilot packs `@PARAM/param.pck` (`AP_Filesystem_Param.cpp`): a header
/// of magic, the entries in the file and all parameters; per entry a byte of type and flags,
/// a byte of the name's length in common with the previous name and the rest's length − 1, the
/// rest of the name, the value and (flag 1) the default. Zero bytes before an entry keep its
/// value inside one 239-byte read, as ArduPilot pads. `None` when `start` is past the end.
pub fn param_pck(q: ParamQuery, values: &dyn Fn(usize) -> f32) -> Option<Vec<u8>> {
    let total = PARAMS.len();
    if q.start >= total && total > 0 {
        return None;
    }
    let end = if q.count == 0 {
        total
    } else {
        (q.start + q.count).min(total)
    };
    let n = end - q.start;
    let mut out = Vec::with_capacity(6 + n * 14);
    let magic = if q.with_defaults {
        PCK_MAGIC_DEFAULTS
    } else {
        PCK_MAGIC
    };
    out.extend_from_slice(&magic.to_le_bytes());
    out.extend_from_slice(&(n as u16).to_le_bytes());
    out.extend_from_slice(&(total as u16).to_le_bytes());
    let mut last: &[u8] = &[];
    for (i, d) in PARAMS.iter().enumerate().take(end).skip(q.start) {
        let name = d.name.as_bytes();
        let mut common = name
            .iter()
            .zip(last)
            .take_while(|(a, b)| a == b)
            .count()
            .min(15);
        if common == name.len() {
            common -= 1;
        }
        let rest = &name[common..];
        let (code, len) = pck_type(d.kind);
        let value = values(i);
        let default = d.tunable.default as f32;
        let with_default =
            q.with_defaults && pck_value(d.kind, value) != pck_value(d.kind, default);
        let entry_len = 2 + rest.len() + len * (1 + usize::from(with_default));
        // ArduPilot's rule: the (last) value must not straddle a read boundary.
        let end_ofs = out.len() + entry_len;
        let ofs_mod = end_ofs % DATA_LEN;
        if len > 1 && ofs_mod > 0 && ofs_mod < len {
            out.extend(std::iter::repeat_n(0, len - ofs_mod));
        }
        out.push(code | (u8::from(with_default) << 4));
        out.push(common as u8 | (((rest.len() - 1) as u8) << 4));
        out.extend_from_slice(rest);
        out.extend(pck_value(d.kind, value));
        if with_default {
            out.extend(pck_value(d.kind, default));
        }
        last = name;
    }
    Some(out)
}

/// Decodes `param.pck` as MAVProxy's `param_ftp.py` does: `(name, value, default)` per entry,
/// after the header's magic and counts are checked.
///
/// # Errors
///
/// What is wrong with the file.
pub fn decode_param_pck(b: &[u8]) -> Result<Vec<(String, f32, Option<f32>)>, String> {
    if b.len() < 6 {
        return Err("shorter than its header".into());
    }
    let magic = u16::from_le_bytes([b[0], b[1]]);
    let total = u16::from_le_bytes([b[4], b[5]]);
    let count = u16::from_le_bytes([b[2], b[3]]);
    if magic != PCK_MAGIC && magic != PCK_MAGIC_DEFAULTS {
        return Err(format!("bad magic {magic:#06x}"));
    }
    let mut rest = &b[6..];
    let mut last = Vec::new();
    let mut out = Vec::new();
    loop {
        while rest.first() == Some(&0) {
            rest = &rest[1..];
        }
        if rest.is_empty() {
            break;
        }
        if rest.len() < 2 {
            return Err("an entry cut short".into());
        }
        let (ty, flags) = (rest[0] & 0x0f, rest[0] >> 4);
        let common = usize::from(rest[1] & 0x0f);
        let name_len = usize::from(rest[1] >> 4) + 1;
        let len = match ty {
            1 => 1,
            2 => 2,
            3 | 4 => 4,
            t => return Err(format!("bad type {t}")),
        };
        let has_default = magic == PCK_MAGIC_DEFAULTS && flags & 1 != 0;
        let need = 2 + name_len + len * (1 + usize::from(has_default));
        if rest.len() < need || common > last.len() {
            return Err("an entry cut short".into());
        }
        let mut name = last[..common].to_vec();
        name.extend_from_slice(&rest[2..2 + name_len]);
        let v = |d: &[u8]| match ty {
            1 => f32::from(d[0] as i8),
            2 => f32::from(i16::from_le_bytes([d[0], d[1]])),
            3 => i32::from_le_bytes([d[0], d[1], d[2], d[3]]) as f32,
            _ => f32::from_le_bytes([d[0], d[1], d[2], d[3]]),
        };
        let at = 2 + name_len;
        let value = v(&rest[at..at + len]);
        let default = has_default.then(|| v(&rest[at + len..at + 2 * len]));
        out.push((String::from_utf8_lossy(&name).into_owned(), value, default));
        last = name;
        rest = &rest[need..];
    }
    if out.len() != usize::from(count) || (count == total && out.len() != usize::from(total)) {
        return Err(format!(
            "{} entries, the header says {count} of {total}",
            out.len()
        ));
    }
    Ok(out)
}

#[cfg(test)]
mod tests;
