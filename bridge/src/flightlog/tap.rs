//! A tap on a device's byte stream: the drivers read and write through it unchanged, and every
//! chunk of bytes read (`rx`) or written (`tx`) is recorded on the device's raw topic. It wraps
//! any [`Connector`] (a serial port, or SITL's in-memory stream), so the drivers need no hook.

use std::io;
use std::pin::Pin;
use std::task::{Context, Poll};

use serde::Serialize;
use tokio::io::{AsyncRead, AsyncWrite, ReadBuf};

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
        Ok(self.inner.connect().await?.map(|s| Tap {
            inner: s,
            topic: self.topic,
            log: self.log.clone(),
            now: self.now.clone(),
            name,
        }))
    }

    fn name(&self) -> String {
        self.inner.name()
    }
}

/// A tapped stream.
pub struct Tap<S> {
    inner: S,
    topic: Topic,
    log: LogHandle,
    now: TimeFn,
    name: String,
}

impl<S> Tap<S> {
    fn record(&self, direction: &'static str, bytes: &[u8]) {
        if bytes.is_empty() {
            return;
        }
        self.log.log(
            self.topic,
            (self.now)(),
            &RawBytes {
                direction,
                device: &self.name,
                len: bytes.len(),
                text: String::from_utf8_lossy(bytes).into_owned(),
            },
        );
    }
}

impl<S: AsyncRead + Unpin> AsyncRead for Tap<S> {
    fn poll_read(
        mut self: Pin<&mut Self>,
        cx: &mut Context<'_>,
        buf: &mut ReadBuf<'_>,
    ) -> Poll<io::Result<()>> {
        let before = buf.filled().len();
        let r = Pin::new(&mut self.inner).poll_read(cx, buf);
        if let Poll::Ready(Ok(())) = r {
            let new = &buf.filled()[before..];
            self.record("rx", new);
        }
        r
    }
}

impl<S: AsyncWrite + Unpin> AsyncWrite for Tap<S> {
    fn poll_write(
        mut self: Pin<&mut Self>,
        cx: &mut Context<'_>,
        buf: &[u8],
    ) -> Poll<io::Result<usize>> {
        let r = Pin::new(&mut self.inner).poll_write(cx, buf);
        if let Poll::Ready(Ok(n)) = r {
            self.record("tx", &buf[..n.min(buf.len())]);
        }
        r
    }

    fn poll_flush(mut self: Pin<&mut Self>, cx: &mut Context<'_>) -> Poll<io::Result<()>> {
        Pin::new(&mut self.inner).poll_flush(cx)
    }

    fn poll_shutdown(mut self: Pin<&mut Self>, cx: &mut Context<'_>) -> Poll<io::Result<()>> {
        Pin::new(&mut self.inner).poll_shutdown(cx)
    }
}
