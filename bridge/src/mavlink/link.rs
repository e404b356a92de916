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
//! Bad frames are skipped and counted; a burst the vehicle cannot keep up with is dropped at
//! the bounded inbound queue rather than queued without limit. I/O errors end a TCP client or
//! a serial port (tcpout reconnects); a UDP send to a peer that is not there is not an error.

use std::collections::HashMap;
use std::net::SocketAddr;
use std::str::FromStr;
use std::sync::atomic::{AtomicU32, AtomicU64, Ordering};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use ::mavlink::error::MessageReadError;
use ::mavlink::{AsyncMavlinkReader, MavHeader};
use tokio::io::{AsyncRead, AsyncWrite, AsyncWriteExt};
use tokio::net::{TcpListener, TcpStream, UdpSocket};
use tokio::sync::{mpsc, watch};
use tokio::task::JoinHandle;

use super::codec::{self, DecodeStats, Decoded};
use super::dialect::MavMessage;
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

impl FromStr for LinkSpec {
    type Err = String;

    fn from_str(s: &str) -> Result<Self, Self::Err> {
        let (kind, rest) = s
            .split_once(':')
            .ok_or_else(|| format!("'{s}': expected KIND:ADDRESS, e.g. udpout:127.0.0.1:14550"))?;
        let host_port = |r: &str| -> Result<String, String> {
            let (h, p) = r
                .rsplit_once(':')
                .ok_or_else(|| format!("'{s}': expected HOST:PORT after '{kind}:'"))?;
            if h.is_empty() {
                return Err(format!("'{s}': the host is empty"));
            }
            p.parse::<u16>()
                .map_err(|_| format!("'{s}': '{p}' is not a port number"))?;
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
                    .ok_or_else(|| format!("'{s}': expected serial:PATH:BAUD"))?;
                let baud = baud
                    .parse::<u32>()
                    .ok()
                    .filter(|b| *b > 0)
                    .ok_or_else(|| format!("'{s}': '{baud}' is not a baud rate"))?;
                if path.is_empty() {
                    return Err(format!("'{s}': the device path is empty"));
                }
                Self::Serial {
                    path: path.to_string(),
                    baud,
                }
            }
            other => {
                return Err(format!(
                    "'{s}': unknown link kind '{other}' (udpout, udpin, tcpin, tcpout, serial)"
                ));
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
    /// Frames dropped because a link's queue was full.
    pub dropped_out: AtomicU64,
}

/// Hands the vehicle's messages to the links.
#[derive(Debug, Default)]
pub struct Router {
    links: Mutex<HashMap<LinkId, mpsc::Sender<Frame>>>,
    next: AtomicU32,
    seq: AtomicU32,
    /// The counters.
    pub stats: LinkStats,
}

impl Router {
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
    }

    /// Queues a frame built by `build` (given the sequence number) for `link`.
    pub fn send_raw(&self, link: LinkId, build: impl FnOnce(u8) -> Vec<u8>) {
        let seq = self.seq.fetch_add(1, Ordering::Relaxed) as u8;
        let frame: Frame = Arc::new(build(seq));
        if let Ok(m) = self.links.lock()
            && let Some(tx) = m.get(&link)
            && tx.try_send(frame).is_err()
        {
            self.stats.dropped_out.fetch_add(1, Ordering::Relaxed);
        }
    }

    /// Encodes `out` once and queues it for its link or for all.
    pub fn send(&self, out: &Out) {
        let seq = self.seq.fetch_add(1, Ordering::Relaxed) as u8;
        let frame: Frame = Arc::new(codec::encode(seq, &out.msg));
        let Ok(m) = self.links.lock() else {
            return;
        };
        let mut push = |tx: &mpsc::Sender<Frame>| {
            if tx.try_send(frame.clone()).is_err() {
                self.stats.dropped_out.fetch_add(1, Ordering::Relaxed);
            }
        };
        match out.to {
            Dest::All => m.values().for_each(&mut push),
            Dest::Link(id) => {
                if let Some(tx) = m.get(&id) {
                    push(tx);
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
}

impl LinkCtx {
    fn deliver(&self, link: LinkId, d: Decoded) {
        self.router.stats.frames.fetch_add(1, Ordering::Relaxed);
        match d {
            Decoded::Msg(h, msg) => {
                if let Some(peer) = peer(link, &h)
                    && self.inbound.try_send(Inbound { peer, msg }).is_err()
                {
                    self.router.stats.dropped_in.fetch_add(1, Ordering::Relaxed);
                }
            }
            // Answered here: the vehicle's typed messages cannot carry the command number.
            Decoded::UnknownCommand(u) => {
                let ours = |t: u8, me: u8| t == 0 || t == me;
                if ours(u.target_system, super::SYSTEM_ID)
                    && ours(u.target_component, super::COMPONENT_ID)
                {
                    self.router
                        .send_raw(link, |seq| codec::encode_unsupported_ack(seq, &u));
                }
            }
        }
    }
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
pub async fn spawn(spec: &LinkSpec, ctx: LinkCtx) -> anyhow::Result<JoinHandle<()>> {
    use anyhow::Context as _;
    let name = spec.to_string();
    Ok(match spec {
        LinkSpec::UdpOut(a) => {
            let target = resolve(a).await.with_context(|| name.clone())?;
            let local: SocketAddr = if target.is_ipv4() {
                ([0, 0, 0, 0], 0).into()
            } else {
                (std::net::Ipv6Addr::UNSPECIFIED, 0).into()
            };
            let sock = UdpSocket::bind(local).await.with_context(|| name.clone())?;
            tokio::spawn(udp_task(sock, Some(target), ctx, name))
        }
        LinkSpec::UdpIn(a) => {
            let addr = resolve(a).await.with_context(|| name.clone())?;
            let sock = UdpSocket::bind(addr).await.with_context(|| name.clone())?;
            tokio::spawn(udp_task(sock, None, ctx, name))
        }
        LinkSpec::TcpIn(a) => {
            let addr = resolve(a).await.with_context(|| name.clone())?;
            let l = TcpListener::bind(addr)
                .await
                .with_context(|| name.clone())?;
            tokio::spawn(tcp_accept(l, ctx, name))
        }
        LinkSpec::TcpOut(a) => tokio::spawn(tcp_out(a.clone(), ctx, name)),
        LinkSpec::Serial { path, baud } => {
            use tokio_serial::SerialPortBuilderExt as _;
            let port = tokio_serial::new(path, *baud)
                .open_native_async()
                .with_context(|| name.clone())?;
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
                    for d in codec::decode_datagram(&buf[..n], &mut stats) {
                        ctx.deliver(id, d);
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

/// One byte stream (a TCP client, a serial port): frames in, frames out, until EOF or an I/O
/// error.
async fn stream_session<S>(
    s: S,
    id: LinkId,
    mut rx: mpsc::Receiver<Frame>,
    ctx: LinkCtx,
) -> std::io::Result<()>
where
    S: AsyncRead + AsyncWrite + Send + 'static,
{
    let (r, mut w) = tokio::io::split(s);
    let mut reader = AsyncMavlinkReader::new(r);
    let mut stats = DecodeStats::default();
    loop {
        tokio::select! {
            m = reader.read_any_raw_message::<MavMessage>() => match m {
                Ok(raw) => {
                    if let Some(d) = codec::decode_raw(&raw, &mut stats) {
                        ctx.deliver(id, d);
                    } else {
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
}
