//! The transports. Each link is a task that decodes frames into [`Inbound`] messages for the
//! vehicle task and writes the frames the [`Router`] hands it.
//!
//! | URL | what |
//! |---|---|
//! | `udpout:HOST:PORT` | send to a ground station listening there (QGC 14550, MAVSDK 14540); answers come back on the same socket |
//! | `udpin:HOST:PORT` | listen; send to every peer heard in the last 30 s |
//! | `tcpin:HOST:PORT` | listen; every client that connects is its own link |
//! | `tcpout:HOST:PORT` | connect, and reconnect with backoff when the connection drops |
//! | `serial:/dev/X:BAUD` | a telemetry radio |
//!
//! With a signing key ([`super::signing`], docs/signing.md) every frame sent is signed with the
//! link's own link id, and every frame received is checked before it reaches the vehicle:
//! badly signed or replayed frames are rejected, unsigned ones too under `--require-signing`
//! unless they only read, each rejection counted and reported by a rate-limited STATUSTEXT.
//! SETUP_SIGNING is handled here, never by the vehicle: accepted on a trusted link only
//! (serial links by default, others with `--trusted-link`).
//!
//! Bad frames are skipped and counted; a burst the vehicle cannot keep up with is dropped at
//! the bounded inbound queue rather than queued without limit. Bulk frames (MAVLink FTP, whose
//! burst reads answer one request with up to 64 packets) are paced by the link itself: they
//! wait in the link's own backlog and enter its queue only while fewer than
//! [`BULK_IN_FLIGHT`] frames are waiting there, topped up by the link's task each time it has
//! written a frame. So a download runs at the speed the link drains (a 57600-baud radio as a
//! UDP socket), telemetry and answers pass it with at most that many bulk frames ahead of
//! them, and nothing of the download is dropped. This is ArduPilot's behaviour
//! (`GCS_FTP.cpp` sends a burst packet only when the channel has room for it); the `mavlink`
//! crate has no send queue, so the pacing is written here. I/O errors end a TCP client or
//! a serial port (tcpout reconnects); a UDP send to a peer that is not there is not an error.

use std::collections::{HashMap, VecDeque};
use std::net::SocketAddr;
use std::str::FromStr;
use std::sync::atomic::{AtomicU32, AtomicU64, Ordering};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use ::mavlink::error::MessageReadError;
use ::mavlink::{AsyncMavlinkReader, MAVLinkMessageRaw, MavHeader, Message as _};
use thiserror::Error;
use tokio::io::{AsyncRead, AsyncWrite, AsyncWriteExt};
use tokio::net::{TcpListener, TcpStream, UdpSocket};
use tokio::sync::{mpsc, watch};
use tokio::task::JoinHandle;

use super::codec::{self, DecodeStats, Decoded};
use super::dialect::{MavMessage, MavSeverity, STATUSTEXT_DATA};
use super::signing::{Admission, Signing};
use super::{Dest, LinkId, Out, Peer};

/// A link as given on the command line.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum LinkSpec {
    /// `udpout:HOST:PORT`.
    UdpOut(String),
    /// `udpin:HOST:PORT`.
    UdpIn(String),
    /// `tcpin:HOST:PORT`.
    TcpIn(String),
    /// `tcpout:HOST:PORT`.
    TcpOut(String),
    /// `serial:PATH:BAUD`.
    Serial {
        /// The device.
        path: String,
        /// Baud rate.
        baud: u32,
    },
}

/// Why a link URL was refused; each names the URL (`spec`) as given.
#[derive(Debug, Clone, PartialEq, Eq, Error)]
pub enum LinkError {
    /// No `KIND:`.
    #[error("'{spec}': expected KIND:ADDRESS, e.g. udpout:127.0.0.1:14550")]
    NoKind {
        /// The URL.
        spec: String,
    },
    /// No `HOST:PORT` after the kind.
    #[error("'{spec}': expected HOST:PORT after '{kind}:'")]
    NoPort {
        /// The URL.
        spec: String,
        /// Its kind.
        kind: String,
    },
    /// `:PORT` without a host.
    #[error("'{spec}': the host is empty")]
    EmptyHost {
        /// The URL.
        spec: String,
    },
    /// The port is not a number from 0 to 65535.
    #[error("'{spec}': '{port}' is not a port number")]
    Port {
        /// The URL.
        spec: String,
        /// The port as given.
        port: String,
        /// Why it is not a port number.
        source: std::num::ParseIntError,
    },
    /// A serial link without `:BAUD`.
    #[error("'{spec}': expected serial:PATH:BAUD")]
    NoBaud {
        /// The URL.
        spec: String,
    },
    /// The baud rate is not a positive number.
    #[error("'{spec}': '{baud}' is not a baud rate")]
    Baud {
        /// The URL.
        spec: String,
        /// The baud rate as given.
        baud: String,
    },
    /// A serial link without a device path.
    #[error("'{spec}': the device path is empty")]
    EmptyPath {
        /// The URL.
        spec: String,
    },
    /// A kind that is none of the known ones.
    #[error("'{spec}': unknown link kind '{kind}' (udpout, udpin, tcpin, tcpout, serial)")]
    UnknownKind {
        /// The URL.
        spec: String,
        /// Its kind.
        kind: String,
    },
}

/// A link that could not be opened: its address did not resolve, its port could not be bound,
/// or its serial port could not be opened.
#[derive(Debug, Error)]
#[error("{spec}")]
pub struct OpenError {
    /// The URL.
    pub spec: String,
    /// The cause.
    #[source]
    pub source: std::io::Error,
}

impl FromStr for LinkSpec {
    type Err = LinkError;

    fn from_str(s: &str) -> Result<Self, Self::Err> {
        let spec = || s.to_string();
        let (kind, rest) = s
            .split_once(':')
            .ok_or_else(|| LinkError::NoKind { spec: spec() })?;
        let host_port = |r: &str| -> Result<String, LinkError> {
            let (h, p) = r.rsplit_once(':').ok_or_else(|| LinkError::NoPort {
                spec: spec(),
                kind: kind.to_string(),
            })?;
            if h.is_empty() {
                return Err(LinkError::EmptyHost { spec: spec() });
            }
            p.parse::<u16>().map_err(|source| LinkError::Port {
                spec: spec(),
                port: p.to_string(),
                source,
            })?;
            Ok(r.to_string())
        };
        Ok(match kind {
            "udpout" | "udp-out" => Self::UdpOut(host_port(rest)?),
            "udpin" | "udp-in" | "udp" => Self::UdpIn(host_port(rest)?),
            "tcpin" | "tcp-in" => Self::TcpIn(host_port(rest)?),
            "tcpout" | "tcp-out" | "tcp" => Self::TcpOut(host_port(rest)?),
            "serial" => {
                let (path, baud) = rest
                    .rsplit_once(':')
                    .ok_or_else(|| LinkError::NoBaud { spec: spec() })?;
                let baud =
                    baud.parse::<u32>()
                        .ok()
                        .filter(|b| *b > 0)
                        .ok_or_else(|| LinkError::Baud {
                            spec: spec(),
                            baud: baud.to_string(),
                        })?;
                if path.is_empty() {
                    return Err(LinkError::EmptyPath { spec: spec() });
                }
                Self::Serial {
                    path: path.to_string(),
                    baud,
                }
            }
            other => {
                return Err(LinkError::UnknownKind {
                    spec: spec(),
                    kind: other.to_string(),
                });
            }
        })
    }
}

impl std::fmt::Display for LinkSpec {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Self::UdpOut(a) => write!(f, "udpout:{a}"),
            Self::UdpIn(a) => write!(f, "udpin:{a}"),
            Self::TcpIn(a) => write!(f, "tcpin:{a}"),
            Self::TcpOut(a) => write!(f, "tcpout:{a}"),
            Self::Serial { path, baud } => write!(f, "serial:{path}:{baud}"),
        }
    }
}

/// A message from a ground station.
#[derive(Debug, Clone)]
pub struct Inbound {
    /// Who sent it, on which link.
    pub peer: Peer,
    /// The message.
    pub msg: MavMessage,
}

type Frame = Arc<Vec<u8>>;

/// Frames waiting for a link beyond this many are dropped (a link that cannot keep up).
const LINK_QUEUE: usize = 512;
/// Bulk frames let into a link's queue at once: a few, so that a frame sent after them waits
/// for at most this many (4 × 263 bytes: 0.18 s at 57600 baud).
pub const BULK_IN_FLIGHT: usize = 4;
/// Bulk messages a link's backlog holds (two of the longest bursts); more are dropped and
/// counted.
const BULK_BACKLOG: usize = 2 * super::ftp::MAX_BURST_PACKETS + 16;
/// The vehicle's inbound queue (a flood is dropped here).
pub const INBOUND_QUEUE: usize = 1024;

/// Counters shared by every link.
#[derive(Debug, Default)]
pub struct LinkStats {
    /// Frames decoded.
    pub frames: AtomicU64,
    /// Frames skipped (bad CRC is not counted: the decoder resynchronises silently).
    pub skipped: AtomicU64,
    /// Messages dropped because the vehicle's queue was full.
    pub dropped_in: AtomicU64,
    /// Frames dropped because a link's queue (or bulk backlog) was full.
    pub dropped_out: AtomicU64,
}

/// True for the messages that are paced by their link rather than queued at once.
fn is_bulk(msg: &MavMessage) -> bool {
    matches!(msg, MavMessage::FILE_TRANSFER_PROTOCOL(_))
}

/// Hands the vehicle's messages to the links.
#[derive(Debug, Default)]
pub struct Router {
    links: Mutex<HashMap<LinkId, mpsc::Sender<Frame>>>,
    /// Per link, the bulk messages waiting for room in its queue, in order.
    bulk: Mutex<HashMap<LinkId, VecDeque<MavMessage>>>,
    next: AtomicU32,
    seq: AtomicU32,
    /// The counters.
    pub stats: LinkStats,
    /// The signing key and what the signature checks counted (no key: nothing signed).
    pub signing: Signing,
}

impl Router {
    /// A router that signs with `signing`'s key, if it has one.
    pub fn with_signing(signing: Signing) -> Self {
        Self {
            signing,
            ..Self::default()
        }
    }

    /// A new link's id and the queue it writes from.
    pub fn register(&self) -> (LinkId, mpsc::Receiver<Frame>) {
        let id = LinkId(self.next.fetch_add(1, Ordering::Relaxed));
        let (tx, rx) = mpsc::channel(LINK_QUEUE);
        if let Ok(mut m) = self.links.lock() {
            m.insert(id, tx);
        }
        (id, rx)
    }

    /// Forgets a link (a TCP client that left).
    pub fn unregister(&self, id: LinkId) {
        if let Ok(mut m) = self.links.lock() {
            m.remove(&id);
        }
        if let Ok(mut b) = self.bulk.lock() {
            b.remove(&id);
        }
    }

    /// Queues a frame built by `build` (given the sequence number) for `link`.
    pub fn send_raw(&self, link: LinkId, build: impl FnOnce(u8) -> Vec<u8>) {
        let seq = self.seq.fetch_add(1, Ordering::Relaxed) as u8;
        self.queue(Dest::Link(link), build(seq));
    }

    /// Encodes `out` once and queues it for its link or for all; a bulk message for one link
    /// joins that link's backlog instead (see the module documentation).
    pub fn send(&self, out: &Out) {
        if let (Dest::Link(link), true) = (out.to, is_bulk(&out.msg)) {
            let open = self.links.lock().is_ok_and(|m| m.contains_key(&link));
            if !open {
                return;
            }
            let kept = self.bulk.lock().is_ok_and(|mut b| {
                let q = b.entry(link).or_default();
                let room = q.len() < BULK_BACKLOG;
                if room {
                    q.push_back(out.msg.clone());
                }
                room
            });
            if !kept {
                self.stats.dropped_out.fetch_add(1, Ordering::Relaxed);
            }
            self.pump(link);
            return;
        }
        let seq = self.seq.fetch_add(1, Ordering::Relaxed) as u8;
        self.queue(out.to, codec::encode(seq, &out.msg));
    }

    /// Lets `link`'s waiting bulk messages into its queue while fewer than [`BULK_IN_FLIGHT`]
    /// frames wait there (the link's task calls this after each frame it writes). A message is
    /// numbered when it enters the queue, so that the sequence numbers a ground station sees
    /// stay in order.
    pub fn pump(&self, link: LinkId) {
        let Some(tx) = self.links.lock().ok().and_then(|m| m.get(&link).cloned()) else {
            return;
        };
        // The backlog stays locked while its messages are queued: the vehicle's task and the
        // link's may pump at once, and the order must hold.
        let Ok(mut bulk) = self.bulk.lock() else {
            return;
        };
        let Some(waiting) = bulk.get_mut(&link) else {
            return;
        };
        while tx.max_capacity() - tx.capacity() < BULK_IN_FLIGHT {
            let Some(msg) = waiting.pop_front() else {
                return;
            };
            let seq = self.seq.fetch_add(1, Ordering::Relaxed) as u8;
            self.queue(Dest::Link(link), codec::encode(seq, &msg));
        }
    }

    /// Bulk messages waiting in `link`'s backlog.
    pub fn bulk_waiting(&self, link: LinkId) -> usize {
        self.bulk
            .lock()
            .ok()
            .and_then(|b| b.get(&link).map(VecDeque::len))
            .unwrap_or(0)
    }

    /// Queues an unsigned frame; with a key, each link gets its own copy signed with its link
    /// id (the low byte of its [`LinkId`]).
    fn queue(&self, to: Dest, plain: Vec<u8>) {
        let plain: Frame = Arc::new(plain);
        let Ok(m) = self.links.lock() else {
            return;
        };
        let push = |id: LinkId, tx: &mpsc::Sender<Frame>| {
            let f = self
                .signing
                .sign(&plain, id.0 as u8)
                .map_or_else(|| plain.clone(), Arc::new);
            if tx.try_send(f).is_err() {
                self.stats.dropped_out.fetch_add(1, Ordering::Relaxed);
            }
        };
        match to {
            Dest::All => m.iter().for_each(|(id, tx)| push(*id, tx)),
            Dest::Link(id) => {
                if let Some(tx) = m.get(&id) {
                    push(id, tx);
                }
            }
        }
    }
}

fn peer(link: LinkId, h: &MavHeader) -> Option<Peer> {
    Some(Peer {
        link,
        system: u8::try_from(h.system_id).ok()?,
        component: h.component_id,
    })
}

/// Everything a link task needs.
#[derive(Debug, Clone)]
pub struct LinkCtx {
    /// The router the link registers with.
    pub router: Arc<Router>,
    /// Where decoded messages go.
    pub inbound: mpsc::Sender<Inbound>,
    /// Becomes true at shutdown.
    pub shutdown: watch::Receiver<bool>,
    /// SETUP_SIGNING is accepted on this link (see [`trusted_links`]).
    pub trusted: bool,
}

impl LinkCtx {
    /// Decodes `raw`, checks its signature and hands it on (or answers or rejects it); false
    /// when it did not decode.
    fn deliver(&self, link: LinkId, raw: &MAVLinkMessageRaw, stats: &mut DecodeStats) -> bool {
        let Some(d) = codec::decode_raw(raw, stats) else {
            return false;
        };
        self.router.stats.frames.fetch_add(1, Ordering::Relaxed);
        let signing = &self.router.signing;
        let verdict = signing.verify(raw);
        match d {
            Decoded::Msg(h, MavMessage::SETUP_SIGNING(s)) => {
                if s.target_system == 0 || s.target_system == super::SYSTEM_ID {
                    let r = signing.setup(self.trusted, &s);
                    let (sev, text) = match r {
                        Ok(t) => (MavSeverity::MAV_SEVERITY_INFO, t),
                        Err(e) => (MavSeverity::MAV_SEVERITY_WARNING, e.to_string()),
                    };
                    tracing::warn!(
                        "link {}: SETUP_SIGNING from {}/{}: {text}",
                        link.0,
                        h.system_id,
                        h.component_id
                    );
                    self.statustext(sev, &text);
                }
            }
            Decoded::Msg(h, msg) => match signing.admit(verdict, Some(&msg), msg.message_name()) {
                Admission::Deliver => {
                    if let Some(peer) = peer(link, &h)
                        && self.inbound.try_send(Inbound { peer, msg }).is_err()
                    {
                        self.router.stats.dropped_in.fetch_add(1, Ordering::Relaxed);
                    }
                }
                Admission::Reject(text) => self.rejected(link, &h, text),
            },
            // Answered here: the vehicle's typed messages cannot carry the command number.
            Decoded::UnknownCommand(u) => {
                let name = if raw.message_id() == 75 {
                    "COMMAND_INT"
                } else {
                    "COMMAND_LONG"
                };
                if let Admission::Reject(text) = signing.admit(verdict, None, name) {
                    self.rejected(link, &u.header, text);
                    return true;
                }
                let ours = |t: u8, me: u8| t == 0 || t == me;
                if ours(u.target_system, super::SYSTEM_ID)
                    && ours(u.target_component, super::COMPONENT_ID)
                {
                    self.router
                        .send_raw(link, |seq| codec::encode_unsupported_ack(seq, &u));
                }
            }
        }
        true
    }

    fn rejected(&self, link: LinkId, h: &MavHeader, text: Option<String>) {
        if let Some(t) = text {
            tracing::warn!(
                "link {}: {t} (from {}/{})",
                link.0,
                h.system_id,
                h.component_id
            );
            self.statustext(MavSeverity::MAV_SEVERITY_WARNING, &t);
        }
    }

    fn statustext(&self, severity: MavSeverity, text: &str) {
        self.router.send(&Out {
            to: Dest::All,
            msg: MavMessage::STATUSTEXT(STATUSTEXT_DATA {
                severity,
                text: super::chars(text),
                id: 0,
                chunk_seq: 0,
            }),
        });
    }
}

/// Why `--trusted-link` / `--untrusted-link` were refused ([`trusted_links`]).
#[derive(Debug, Clone, PartialEq, Eq, Error)]
pub enum TrustError {
    /// A listed URL does not parse.
    #[error("{option} {source}")]
    Parse {
        /// The option, e.g. `"--trusted-link"`.
        option: &'static str,
        /// Why the URL does not parse.
        source: LinkError,
    },
    /// A listed URL is not one of the links.
    #[error("{option} '{url}' is not one of the links ({links})")]
    NotALink {
        /// The option.
        option: &'static str,
        /// The URL as given.
        url: String,
        /// The links there are, comma-separated.
        links: String,
    },
    /// A link listed as trusted and as untrusted.
    #[error("{0} is given both as --trusted-link and --untrusted-link")]
    Both(LinkSpec),
}

/// Which of `specs` are trusted (SETUP_SIGNING accepted): serial links unless listed in
/// `untrusted`, the others only if listed in `trusted`. A listed URL must be one of `specs`
/// (compared after parsing, so `udp:` and `udpin:` name the same link).
///
/// # Errors
///
/// [`TrustError`]: a listed URL that does not parse or is not one of the links, naming the
/// option.
pub fn trusted_links(
    specs: &[LinkSpec],
    trusted: &[String],
    untrusted: &[String],
) -> Result<Vec<bool>, TrustError> {
    let parse = |option: &'static str, list: &[String]| -> Result<Vec<LinkSpec>, TrustError> {
        list.iter()
            .map(|u| {
                let s: LinkSpec = u
                    .parse()
                    .map_err(|source| TrustError::Parse { option, source })?;
                if specs.contains(&s) {
                    Ok(s)
                } else {
                    Err(TrustError::NotALink {
                        option,
                        url: u.clone(),
                        links: specs
                            .iter()
                            .map(ToString::to_string)
                            .collect::<Vec<_>>()
                            .join(", "),
                    })
                }
            })
            .collect()
    };
    let yes = parse("--trusted-link", trusted)?;
    let no = parse("--untrusted-link", untrusted)?;
    if let Some(both) = yes.iter().find(|s| no.contains(s)) {
        return Err(TrustError::Both(both.clone()));
    }
    Ok(specs
        .iter()
        .map(|s| yes.contains(s) || (matches!(s, LinkSpec::Serial { .. }) && !no.contains(s)))
        .collect())
}

async fn resolve(addr: &str) -> std::io::Result<SocketAddr> {
    tokio::net::lookup_host(addr)
        .await?
        .next()
        .ok_or_else(|| std::io::Error::other(format!("{addr}: no address")))
}

/// Opens `spec` (binding or first connecting happens here, so a port in use is an error at
/// start) and spawns its task.
///
/// # Errors
///
/// The address does not resolve, the port cannot be bound, or the serial port cannot be opened.
pub async fn spawn(spec: &LinkSpec, ctx: LinkCtx) -> Result<JoinHandle<()>, OpenError> {
    let name = spec.to_string();
    let open = |source: std::io::Error| OpenError {
        spec: spec.to_string(),
        source,
    };
    Ok(match spec {
        LinkSpec::UdpOut(a) => {
            let target = resolve(a).await.map_err(open)?;
            let local: SocketAddr = if target.is_ipv4() {
                ([0, 0, 0, 0], 0).into()
            } else {
                (std::net::Ipv6Addr::UNSPECIFIED, 0).into()
            };
            let sock = UdpSocket::bind(local).await.map_err(open)?;
            tokio::spawn(udp_task(sock, Some(target), ctx, name))
        }
        LinkSpec::UdpIn(a) => {
            let addr = resolve(a).await.map_err(open)?;
            let sock = UdpSocket::bind(addr).await.map_err(open)?;
            tokio::spawn(udp_task(sock, None, ctx, name))
        }
        LinkSpec::TcpIn(a) => {
            let addr = resolve(a).await.map_err(open)?;
            let l = TcpListener::bind(addr).await.map_err(open)?;
            tokio::spawn(tcp_accept(l, ctx, name))
        }
        LinkSpec::TcpOut(a) => tokio::spawn(tcp_out(a.clone(), ctx, name)),
        LinkSpec::Serial { path, baud } => {
            use tokio_serial::SerialPortBuilderExt as _;
            let port = tokio_serial::new(path, *baud)
                .open_native_async()
                .map_err(|e| open(e.into()))?;
            let (id, rx) = ctx.router.register();
            let mut sd = ctx.shutdown.clone();
            tokio::spawn(async move {
                tokio::select! {
                    r = stream_session(port, id, rx, ctx.clone()) => {
                        if let Err(e) = r { tracing::error!("{name}: {e}"); }
                    }
                    _ = stopped(&mut sd) => {}
                }
                ctx.router.unregister(id);
            })
        }
    })
}

/// Resolves when shutdown is signalled (or its sender is gone).
async fn stopped(sd: &mut watch::Receiver<bool>) {
    while !*sd.borrow_and_update() {
        if sd.changed().await.is_err() {
            return;
        }
    }
}

/// Peers a `udpin` link sends to: heard within this long.
const UDP_PEER_TTL: Duration = Duration::from_secs(30);

async fn udp_task(sock: UdpSocket, target: Option<SocketAddr>, ctx: LinkCtx, name: String) {
    let (id, mut rx) = ctx.router.register();
    tracing::info!("{name}: link {} open on {:?}", id.0, sock.local_addr().ok());
    let mut peers: Vec<(SocketAddr, Instant)> =
        target.iter().map(|t| (*t, Instant::now())).collect();
    let mut buf = vec![0u8; 65_536];
    let mut stats = DecodeStats::default();
    let mut sd = ctx.shutdown.clone();
    loop {
        tokio::select! {
            _ = stopped(&mut sd) => break,
            r = sock.recv_from(&mut buf) => match r {
                Ok((n, from)) => {
                    // A udpout link only listens to its ground station.
                    if target.is_some_and(|t| t != from) {
                        continue;
                    }
                    if target.is_none() {
                        if let Some(p) = peers.iter_mut().find(|p| p.0 == from) {
                            p.1 = Instant::now();
                        } else if peers.len() < 64 {
                            peers.push((from, Instant::now()));
                        }
                    }
                    let before = stats.skipped();
                    for raw in codec::raw_frames(&buf[..n], &mut stats) {
                        ctx.deliver(id, &raw, &mut stats);
                    }
                    ctx.router.stats.skipped.fetch_add(stats.skipped() - before, Ordering::Relaxed);
                }
                // ICMP "port unreachable" from an earlier send: nobody listens yet.
                Err(e) if e.kind() == std::io::ErrorKind::ConnectionRefused => {}
                Err(e) => {
                    tracing::warn!("{name}: receive: {e}");
                    tokio::time::sleep(Duration::from_millis(100)).await;
                }
            },
            f = rx.recv() => {
                let Some(f) = f else { break };
                if target.is_none() {
                    peers.retain(|p| p.1.elapsed() < UDP_PEER_TTL);
                }
                for (p, _) in &peers {
                    // A peer that is not there yet is not an error.
                    let _ = sock.send_to(&f, p).await;
                }
                ctx.router.pump(id);
            }
        }
    }
    ctx.router.unregister(id);
}

async fn tcp_accept(l: TcpListener, ctx: LinkCtx, name: String) {
    tracing::info!("{name}: listening on {:?}", l.local_addr().ok());
    let mut sd = ctx.shutdown.clone();
    loop {
        tokio::select! {
            _ = stopped(&mut sd) => break,
            r = l.accept() => match r {
                Ok((s, from)) => {
                    let _ = s.set_nodelay(true);
                    let (id, rx) = ctx.router.register();
                    tracing::info!("{name}: client {from} is link {}", id.0);
                    let c = ctx.clone();
                    let mut sd2 = ctx.shutdown.clone();
                    let name = name.clone();
                    tokio::spawn(async move {
                        tokio::select! {
                            r = stream_session(s, id, rx, c.clone()) => {
                                tracing::info!("{name}: client {from} left ({r:?})");
                            }
                            _ = stopped(&mut sd2) => {}
                        }
                        c.router.unregister(id);
                    });
                }
                Err(e) => {
                    // Too many open files and the like: wait, never spin.
                    tracing::warn!("{name}: accept: {e}");
                    tokio::time::sleep(Duration::from_millis(200)).await;
                }
            }
        }
    }
}

async fn tcp_out(addr: String, ctx: LinkCtx, name: String) {
    let mut sd = ctx.shutdown.clone();
    let mut backoff = Duration::from_millis(250);
    loop {
        let connect = async {
            let a = resolve(&addr).await?;
            TcpStream::connect(a).await
        };
        tokio::select! {
            _ = stopped(&mut sd) => return,
            r = connect => match r {
                Ok(s) => {
                    backoff = Duration::from_millis(250);
                    let _ = s.set_nodelay(true);
                    let (id, rx) = ctx.router.register();
                    tracing::info!("{name}: connected, link {}", id.0);
                    let mut sd2 = ctx.shutdown.clone();
                    let ended = tokio::select! {
                        r = stream_session(s, id, rx, ctx.clone()) => Some(r),
                        _ = stopped(&mut sd2) => None,
                    };
                    ctx.router.unregister(id);
                    match ended {
                        Some(r) => tracing::warn!("{name}: connection ended ({r:?}), reconnecting"),
                        None => return,
                    }
                }
                Err(e) => tracing::debug!("{name}: connect: {e}"),
            }
        }
        tokio::select! {
            _ = stopped(&mut sd) => return,
            _ = tokio::time::sleep(backoff) => {}
        }
        backoff = (backoff * 2).min(Duration::from_secs(5));
    }
}

/// What a byte stream's kernel side may hold of paced frames before more are let in: about
/// 0.2 s at 57600 baud. Without this a serial port's kernel buffer (a pty holds 20 kB, a
/// USB adapter several) would become the queue the telemetry waits in.
const KERNEL_OUTQ_LOW: usize = 1024;

nix::ioctl_read_bad!(
    /// `ioctl(fd, TIOCOUTQ, &mut n)`: the bytes in the kernel's output queue of `fd`.
    tiocoutq,
    nix::libc::TIOCOUTQ,
    nix::libc::c_int
);

/// Bytes the kernel still holds to send on `fd`: a tty's output queue, a TCP socket's unsent
/// bytes (`SIOCOUTQ` is the same request on Linux). `None` when it cannot tell.
fn kernel_outq(fd: std::os::fd::RawFd) -> Option<usize> {
    let mut n: nix::libc::c_int = 0;
    // SAFETY: TIOCOUTQ writes one int through the pointer, which outlives the call; `fd` is
    // the session's open descriptor.
    unsafe { tiocoutq(fd, &raw mut n) }.ok()?;
    usize::try_from(n).ok()
}

/// One byte stream (a TCP client, a serial port): frames in, frames out, until EOF or an I/O
/// error. Paced frames are let in as the kernel's side drains ([`KERNEL_OUTQ_LOW`]).
async fn stream_session<S>(
    s: S,
    id: LinkId,
    mut rx: mpsc::Receiver<Frame>,
    ctx: LinkCtx,
) -> std::io::Result<()>
where
    S: AsyncRead + AsyncWrite + std::os::fd::AsRawFd + Send + 'static,
{
    let fd = s.as_raw_fd();
    let (r, mut w) = tokio::io::split(s);
    let mut reader = AsyncMavlinkReader::new(r);
    let mut stats = DecodeStats::default();
    // The kernel held too much to let paced frames in after the last write: look again soon.
    let mut draining = false;
    let pump = |draining: &mut bool| {
        if kernel_outq(fd).is_none_or(|n| n <= KERNEL_OUTQ_LOW) {
            ctx.router.pump(id);
            *draining = false;
        } else {
            *draining = ctx.router.bulk_waiting(id) > 0;
        }
    };
    loop {
        tokio::select! {
            m = reader.read_any_raw_message::<MavMessage>() => match m {
                Ok(raw) => {
                    if !ctx.deliver(id, &raw, &mut stats) {
                        ctx.router.stats.skipped.fetch_add(1, Ordering::Relaxed);
                    }
                }
                Err(MessageReadError::Parse(e)) => {
                    stats.skip(&e);
                    ctx.router.stats.skipped.fetch_add(1, Ordering::Relaxed);
                }
                Err(MessageReadError::Io(e)) => return Err(e),
            },
            f = rx.recv() => {
                let Some(f) = f else { return Ok(()) };
                w.write_all(&f).await?;
                pump(&mut draining);
            }
            () = tokio::time::sleep(Duration::from_millis(10)), if draining => {
                pump(&mut draining);
            }
        }
    }
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used)]
    use super::*;

    #[test]
    fn urls() {
        assert_eq!(
            "udpout:127.0.0.1:14550".parse::<LinkSpec>().unwrap(),
            LinkSpec::UdpOut("127.0.0.1:14550".into())
        );
        assert_eq!(
            "serial:/dev/ttyUSB0:57600".parse::<LinkSpec>().unwrap(),
            LinkSpec::Serial {
                path: "/dev/ttyUSB0".into(),
                baud: 57600
            }
        );
        assert!("udpout:127.0.0.1".parse::<LinkSpec>().is_err());
        assert!("udpout:127.0.0.1:99999".parse::<LinkSpec>().is_err());
        assert!("carrier-pigeon:x:1".parse::<LinkSpec>().is_err());
        assert!("serial:/dev/x:fast".parse::<LinkSpec>().is_err());
        let s = "tcpin:0.0.0.0:5760";
        assert_eq!(s.parse::<LinkSpec>().unwrap().to_string(), s);
    }

    #[test]
    fn serial_links_are_trusted_by_default_and_others_when_listed() {
        let specs: Vec<LinkSpec> = [
            "udpin:127.0.0.1:14550",
            "serial:/dev/ttyACM0:115200",
            "tcpin:0.0.0.0:5760",
        ]
        .iter()
        .map(|s| s.parse().unwrap())
        .collect();
        assert_eq!(
            trusted_links(&specs, &[], &[]).unwrap(),
            [false, true, false]
        );
        let t = vec!["udp:127.0.0.1:14550".to_string()];
        let u = vec!["serial:/dev/ttyACM0:115200".to_string()];
        assert_eq!(trusted_links(&specs, &t, &u).unwrap(), [true, false, false]);
        let e = trusted_links(&specs, &["udpin:127.0.0.1:1".into()], &[]).unwrap_err();
        assert!(
            e.to_string()
                .contains("--trusted-link 'udpin:127.0.0.1:1' is not one of the links"),
            "{e}"
        );
        assert!(trusted_links(&specs, &t, &t).is_err());
    }

    fn ftp_out(link: LinkId, n: u16) -> Out {
        use crate::mavlink::dialect::FILE_TRANSFER_PROTOCOL_DATA;
        let mut payload = [0u8; 251];
        payload[..2].copy_from_slice(&n.to_le_bytes());
        Out {
            to: Dest::Link(link),
            msg: MavMessage::FILE_TRANSFER_PROTOCOL(FILE_TRANSFER_PROTOCOL_DATA {
                target_network: 0,
                target_system: 255,
                target_component: 190,
                payload,
            }),
        }
    }

    /// What a frame is: an FTP packet's number, or None for another message; and its seq.
    fn what(frame: &[u8]) -> (Option<u16>, u8) {
        let mut stats = DecodeStats::default();
        let raw = codec::raw_frames(frame, &mut stats);
        assert_eq!(raw.len(), 1);
        match codec::decode_raw(&raw[0], &mut stats) {
            Some(Decoded::Msg(h, MavMessage::FILE_TRANSFER_PROTOCOL(f))) => (
                Some(u16::from_le_bytes([f.payload[0], f.payload[1]])),
                h.sequence,
            ),
            Some(Decoded::Msg(h, _)) => (None, h.sequence),
            other => panic!("{other:?}"),
        }
    }

    /// A burst is paced by the link: four frames in its queue at a time, the rest waiting in
    /// its backlog; a message sent meanwhile passes the backlog; the link's task, writing one
    /// frame after another, gets every packet in order, numbered in order, nothing dropped.
    #[test]
    fn a_burst_waits_for_its_link_and_loses_nothing() {
        let router = Router::default();
        let (link, mut rx) = router.register();
        for n in 0..100 {
            router.send(&ftp_out(link, n));
        }
        assert_eq!(rx.len(), BULK_IN_FLIGHT);
        assert_eq!(router.bulk_waiting(link), 100 - BULK_IN_FLIGHT);
        router.send(&Out {
            to: Dest::Link(link),
            msg: MavMessage::HEARTBEAT(crate::mavlink::dialect::HEARTBEAT_DATA::default()),
        });
        assert_eq!(rx.len(), BULK_IN_FLIGHT + 1);
        let mut got = Vec::new();
        let mut seqs = Vec::new();
        while let Ok(f) = rx.try_recv() {
            // The link's task: write the frame, then let more in.
            let (n, seq) = what(&f);
            got.push(n);
            seqs.push(seq);
            router.pump(link);
            assert!(rx.len() <= BULK_IN_FLIGHT + 1);
        }
        let heartbeat = got.iter().position(Option::is_none).unwrap();
        assert_eq!(
            heartbeat, BULK_IN_FLIGHT,
            "it waited behind the frames already queued"
        );
        let ftp: Vec<u16> = got.iter().flatten().copied().collect();
        assert_eq!(ftp, (0..100).collect::<Vec<_>>());
        // Numbered as they entered the queue: one step each, the heartbeat's included.
        assert!(
            seqs.windows(2).all(|w| w[1] == w[0].wrapping_add(1)),
            "{seqs:?}"
        );
        assert_eq!(router.stats.dropped_out.load(Ordering::Relaxed), 0);
        assert_eq!(router.bulk_waiting(link), 0);
    }

    /// A backlog is bounded (a client that asks without reading cannot grow it): what does
    /// not fit is dropped and counted; a link that leaves takes its backlog with it.
    #[test]
    fn a_backlog_is_bounded_and_leaves_with_its_link() {
        let router = Router::default();
        let (link, rx) = router.register();
        let n = BULK_IN_FLIGHT + BULK_BACKLOG + 10;
        for k in 0..n {
            router.send(&ftp_out(link, u16::try_from(k).unwrap()));
        }
        assert_eq!(rx.len(), BULK_IN_FLIGHT);
        assert_eq!(router.bulk_waiting(link), BULK_BACKLOG);
        assert_eq!(router.stats.dropped_out.load(Ordering::Relaxed), 10);
        router.unregister(link);
        assert_eq!(router.bulk_waiting(link), 0);
        // An answer to it now (to a request it sent before it left) is not kept.
        router.send(&ftp_out(link, 0));
        assert_eq!(router.bulk_waiting(link), 0);
    }
}
