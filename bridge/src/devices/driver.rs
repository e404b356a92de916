//! Async drivers: a thin loop around each codec, over any byte stream.
//!
//! A device is anything [`Device`]: `AsyncRead + AsyncWrite + Unpin + Send`, so a serial port
//! ([`tokio_serial::SerialStream`], opened by [`super::port::SerialConnector`]) and an in-memory
//! [`tokio::io::duplex`] stream to a device simulator fit alike. A [`Connector`] opens the
//! stream; when it ends (EOF, an I/O error: a USB adapter unplugged) the driver reports
//! [`LinkEvent::Disconnected`] and asks the connector again, with exponential [`Backoff`],
//! until it comes back or [`Shutdown`] fires.
//!
//! | driver | reads | writes at start | outputs |
//! |---|---|---|---|
//! | [`gps::GpsDriver`] | GGA, RMC, VTG, GST, HDT | nothing | [`gps::GpsEvent`] |
//! | [`compass::CompassDriver`] | `$PTNTHPR`, `#` replies | HPR at 10 Hz, HDG and HDT off | [`compass::CompassEvent`] |
//! | [`roboteq::RoboteqDriver`] | `+`/`-`, `X=…` | `^RWD` (and `^ECHOF 1` if asked) | [`roboteq::MotorEvent`], [`roboteq::RoboteqStatus`] |

use std::future::Future;
use std::io;
use std::time::Duration;

use tokio::io::{AsyncRead, AsyncWrite};
use tokio::sync::watch;

pub mod compass;
pub mod gps;
pub mod roboteq;

/// A byte stream a driver can speak over: a serial port or an in-memory stream.
pub trait Device: AsyncRead + AsyncWrite + Unpin + Send + 'static {}

impl<T: AsyncRead + AsyncWrite + Unpin + Send + 'static> Device for T {}

/// Opens (and reopens) a driver's stream.
pub trait Connector: Send {
    /// The stream.
    type Stream: Device;

    /// Opens the stream. `Ok(None)` means the device is gone for good (an in-memory stream
    /// already handed out): the driver then stops.
    fn connect(&mut self) -> impl Future<Output = io::Result<Option<Self::Stream>>> + Send;

    /// A name for messages, e.g. the port path.
    fn name(&self) -> String;
}

/// A connector that hands out one stream, once (SITL and tests: a `duplex` half).
#[derive(Debug)]
pub struct Once<S> {
    stream: Option<S>,
    name: String,
}

impl<S> Once<S> {
    /// Wraps `stream`.
    pub fn new(name: impl Into<String>, stream: S) -> Self {
        Self {
            stream: Some(stream),
            name: name.into(),
        }
    }
}

impl<S: Device> Connector for Once<S> {
    type Stream = S;

    async fn connect(&mut self) -> io::Result<Option<S>> {
        Ok(self.stream.take())
    }

    fn name(&self) -> String {
        self.name.clone()
    }
}

/// Reconnection delays: `initial`, doubling up to `max`.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Backoff {
    /// The first delay after a failed open.
    pub initial: Duration,
    /// The longest delay.
    pub max: Duration,
}

impl Default for Backoff {
    fn default() -> Self {
        Self {
            initial: Duration::from_millis(100),
            max: Duration::from_secs(2),
        }
    }
}

/// What happened to the link.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum LinkEvent {
    /// The stream is open (again).
    Connected,
    /// The stream ended, with the reason.
    Disconnected(String),
    /// Opening failed; the driver retries after the backoff (reported once per outage).
    ConnectFailed(String),
}

/// The shutdown signal drivers watch; see [`shutdown_pair`].
#[derive(Debug, Clone)]
pub struct Shutdown(watch::Receiver<bool>);

/// Fires a [`Shutdown`] (on SIGINT or SIGTERM in `tramline run`; dropping it fires too).
#[derive(Debug)]
pub struct ShutdownTrigger(watch::Sender<bool>);

/// A trigger and the signal it fires.
pub fn shutdown_pair() -> (ShutdownTrigger, Shutdown) {
    let (tx, rx) = watch::channel(false);
    (ShutdownTrigger(tx), Shutdown(rx))
}

impl ShutdownTrigger {
    /// Fires the signal.
    pub fn fire(&self) {
        self.0.send_replace(true);
    }
}

impl Shutdown {
    /// Resolves once the signal has fired (or its trigger was dropped).
    pub async fn wait(&mut self) {
        // An error means the trigger is gone: that is a shutdown too.
        let _ = self.0.wait_for(|&fired| fired).await;
    }

    /// True once fired.
    pub fn is_fired(&self) -> bool {
        *self.0.borrow()
    }
}

/// Opens `connector`'s stream, retrying with `backoff` (reporting the first failure of an
/// outage through `report`). `None` on shutdown or when the connector is exhausted.
pub(crate) async fn connect<C: Connector>(
    connector: &mut C,
    backoff: Backoff,
    shutdown: &mut Shutdown,
    mut report: impl FnMut(LinkEvent),
) -> Option<C::Stream> {
    let mut delay = backoff.initial;
    let mut reported = false;
    loop {
        if shutdown.is_fired() {
            return None;
        }
        let r = tokio::select! {
            _ = shutdown.wait() => return None,
            r = connector.connect() => r,
        };
        match r {
            Ok(Some(s)) => return Some(s),
            Ok(None) => return None,
            Err(e) => {
                if !reported {
                    report(LinkEvent::ConnectFailed(format!(
                        "{}: {e}",
                        connector.name()
                    )));
                    reported = true;
                }
                tokio::select! {
                    _ = shutdown.wait() => return None,
                    _ = tokio::time::sleep(delay) => {}
                }
                delay = (delay * 2).min(backoff.max);
            }
        }
    }
}
