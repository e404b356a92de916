//! Serial ports: the [`Connector`] that opens a real port with tokio-serial (serialport
//! underneath), and pseudo-terminals for bench tests and for exposing the device simulators
//! to other software.
//!
//! A USB serial adapter that is unplugged makes reads fail (or end); its device node vanishes
//! and comes back, possibly under another number, when it is plugged in again. Name ports by
//! a stable path (`/dev/serial/by-id/…`, a udev symlink): [`SerialConnector::connect`] opens
//! that path afresh on every attempt, and the driver retries with backoff until it exists.

use std::io;
use std::os::fd::OwnedFd;
use std::path::{Path, PathBuf};
use std::pin::Pin;
use std::task::{Context, Poll, ready};

use nix::fcntl::{FcntlArg, OFlag, fcntl};
use nix::pty::{PtyMaster, grantpt, posix_openpt, ptsname_r, unlockpt};
use nix::sys::termios::{SetArg, cfmakeraw, tcgetattr, tcsetattr};
use tokio::io::unix::AsyncFd;
use tokio::io::{AsyncRead, AsyncWrite, ReadBuf};
use tokio_serial::SerialPortBuilderExt;

use super::driver::Connector;

/// Opens a serial port by path at a baud rate, 8N1, no flow control.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct SerialConnector {
    /// The device path.
    pub path: PathBuf,
    /// Baud rate.
    pub baud: u32,
}

impl SerialConnector {
    /// A connector for `path` at `baud`.
    pub fn new(path: impl Into<PathBuf>, baud: u32) -> Self {
        Self {
            path: path.into(),
            baud,
        }
    }
}

impl Connector for SerialConnector {
    type Stream = tokio_serial::SerialStream;

    async fn connect(&mut self) -> io::Result<Option<Self::Stream>> {
        let path = self.path.to_string_lossy().into_owned();
        let port = tokio_serial::new(path, self.baud)
            .data_bits(tokio_serial::DataBits::Eight)
            .parity(tokio_serial::Parity::None)
            .stop_bits(tokio_serial::StopBits::One)
            .flow_control(tokio_serial::FlowControl::None)
            .open_native_async()
            .map_err(io::Error::from)?;
        Ok(Some(port))
    }

    fn name(&self) -> String {
        self.path.display().to_string()
    }
}

/// The master side of a pseudo-terminal, as an async stream; the slave side is a path
/// ([`Pty::path`]) that any program, our [`SerialConnector`] included, opens as a serial port.
/// Dropping it hangs the slave up, as unplugging a USB adapter does.
#[derive(Debug)]
pub struct Pty {
    master: AsyncFd<OwnedFd>,
    path: PathBuf,
    /// A slave descriptor held open for the pty's life, so the master does not see a hang-up
    /// (and reads do not fail) while no program has the port open.
    _slave: std::fs::File,
}

impl Pty {
    /// Opens a new pseudo-terminal in raw mode (no echo, no line editing, bytes as sent).
    ///
    /// # Errors
    /// The OS error of `posix_openpt`, `grantpt`, `unlockpt`, `ptsname`, the termios calls, or
    /// registering the master with the tokio reactor; an error outside a tokio runtime.
    pub fn open() -> io::Result<Self> {
        let master: PtyMaster = posix_openpt(OFlag::O_RDWR | OFlag::O_NOCTTY)?;
        grantpt(&master)?;
        unlockpt(&master)?;
        let path = PathBuf::from(ptsname_r(&master)?);
        // Raw mode on the slave before anyone opens it, so bytes written now are not echoed
        // or translated (the serial driver sets raw mode too when it opens the port).
        let slave = std::fs::OpenOptions::new()
            .read(true)
            .write(true)
            .custom_flags_noctty()
            .open(&path)?;
        let mut t = tcgetattr(&slave)?;
        cfmakeraw(&mut t);
        tcsetattr(&slave, SetArg::TCSANOW, &t)?;
        let fd: OwnedFd = master.into();
        let flags = OFlag::from_bits_truncate(fcntl(&fd, FcntlArg::F_GETFL)?);
        fcntl(&fd, FcntlArg::F_SETFL(flags | OFlag::O_NONBLOCK))?;
        if tokio::runtime::Handle::try_current().is_err() {
            return Err(io::Error::other("Pty::open needs a tokio runtime"));
        }
        // SAFETY: `fd` is an open descriptor owned by the `OwnedFd` that the `AsyncFd` takes
        // ownership of; it stays open, and `as_raw_fd` returns the same number, until the
        // `AsyncFd` is dropped.
        let master = unsafe { AsyncFd::register(fd) }.map_err(io::Error::from)?;
        Ok(Self {
            master,
            path,
            _slave: slave,
        })
    }

    /// The slave's path, e.g. `/dev/pts/7`.
    pub fn path(&self) -> &Path {
        &self.path
    }
}

trait NoCtty {
    fn custom_flags_noctty(&mut self) -> &mut Self;
}

impl NoCtty for std::fs::OpenOptions {
    fn custom_flags_noctty(&mut self) -> &mut Self {
        use std::os::unix::fs::OpenOptionsExt;
        self.custom_flags(libc_o_noctty())
    }
}

fn libc_o_noctty() -> i32 {
    OFlag::O_NOCTTY.bits()
}

impl AsyncRead for Pty {
    fn poll_read(
        self: Pin<&mut Self>,
        cx: &mut Context<'_>,
        buf: &mut ReadBuf<'_>,
    ) -> Poll<io::Result<()>> {
        loop {
            let mut guard = ready!(self.master.poll_read_ready(cx))?;
            let unfilled = buf.initialize_unfilled();
            match guard
                .try_io(|fd| nix::unistd::read(fd.get_ref(), unfilled).map_err(io::Error::from))
            {
                Ok(Ok(n)) => {
                    buf.advance(n);
                    return Poll::Ready(Ok(()));
                }
                // EIO: the slave side hung up; read it as the end of the stream.
                Ok(Err(e)) if e.raw_os_error() == Some(nix::libc::EIO) => {
                    return Poll::Ready(Ok(()));
                }
                Ok(Err(e)) => return Poll::Ready(Err(e)),
                Err(_would_block) => continue,
            }
        }
    }
}

impl AsyncWrite for Pty {
    fn poll_write(
        self: Pin<&mut Self>,
        cx: &mut Context<'_>,
        data: &[u8],
    ) -> Poll<io::Result<usize>> {
        loop {
            let mut guard = ready!(self.master.poll_write_ready(cx))?;
            match guard.try_io(|fd| nix::unistd::write(fd.get_ref(), data).map_err(io::Error::from))
            {
                Ok(r) => return Poll::Ready(r),
                Err(_would_block) => continue,
            }
        }
    }

    fn poll_flush(self: Pin<&mut Self>, _cx: &mut Context<'_>) -> Poll<io::Result<()>> {
        Poll::Ready(Ok(()))
    }

    fn poll_shutdown(self: Pin<&mut Self>, _cx: &mut Context<'_>) -> Poll<io::Result<()>> {
        Poll::Ready(Ok(()))
    }
}
