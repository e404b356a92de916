//! A tap on a device's byte stream: the drivers read and write through it unchanged, and every
//! chunk of bytes read (`rx`) or written (`tx`) is recorded on the device's raw topic. It wraps
//! any [`Connector`] (a serial port, or SITL's in-memory stream), so the drivers need no hook.

use std::io;

use serde::Serialize;
use tokio_util::io::{InspectReader, InspectWriter};

use super::{LogHandle, Topic};
use crate::devices::driver::Connector;

/// Robot time now, for the bytes' log times.
pub type TimeFn = std::sync::Arc<dyn Fn() -> f64 + Send + Sync>;

/// One chunk of bytes, as recorded.
#[derive(Debug, Serialize)]
pub struct RawBytes<'a> {
    /// `rx`: from the device; `tx`: to it.
    pub direction: &'static str,
    /// The device (its port).
    pub device: &'a str,
    /// Number of bytes.
    pub len: usize,
    /// The bytes as text (the three devices speak ASCII; other bytes as U+FFFD).
    pub text: String,
}

/// A connector whose streams are tapped.
pub struct TapConnector<C> {
    inner: C,
    topic: Topic,
    log: LogHandle,
    now: TimeFn,
}

impl<C> std::fmt::Debug for TapConnector<C> {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("TapConnector")
            .field("topic", &self.topic)
            .finish_non_exhaustive()
    }
}

impl<C: Connector> TapConnector<C> {
    /// Taps `inner`'s streams onto `topic`.
    pub fn new(inner: C, topic: Topic, log: LogHandle, now: TimeFn) -> Self {
        Self {
            inner,
            topic,
            log,
            now,
        }
    }
}

impl<C: Connector> Connector for TapConnector<C> {
    type Stream = Tap<C::Stream>;

    async fn connect(&mut self) -> io::Result<Option<Self::Stream>> {
        let name = self.inner.name();
        let side = |direction| {
            recorder(
                direction,
                self.topic,
                self.log.clone(),
                self.now.clone(),
                name.clone(),
            )
        };
        let (rx, tx) = (side("rx"), side("tx"));
        Ok(self
            .inner
            .connect()
            .await?
            .map(|s| InspectReader::new(InspectWriter::new(s, tx), rx)))
    }

    fn name(&self) -> String {
        self.inner.name()
    }
}

/// What a tap calls with each chunk (an empty one, at the end of the stream, is not logged).
pub type Recorder = Box<dyn FnMut(&[u8]) + Send>;

/// A tapped stream: tokio-util's inspectors, one a direction (each passes the other
/// direction through).
pub type Tap<S> = InspectReader<InspectWriter<S, Recorder>, Recorder>;

/// The recorder of one direction of `name`'s bytes onto `topic`.
fn recorder(
    direction: &'static str,
    topic: Topic,
    log: LogHandle,
    now: TimeFn,
    name: String,
) -> Recorder {
    Box::new(move |bytes: &[u8]| {
        if bytes.is_empty() {
            return;
        }
        log.log(
            topic,
            now(),
            &RawBytes {
                direction,
                device: &name,
                len: bytes.len(),
                text: String::from_utf8_lossy(bytes).into_owned(),
            },
        );
    })
}
