//! The RoboteQ simulator: reads commands like the controller (echoing every byte while echo
//! is on), answers `+`, `-` or `X=…`, applies `!G` / `!M`, `!EX` / `!MG`, and runs the serial
//! watchdog: when no `!` command came for `^RWD` ms the outputs drop to 0 until the next one.
//!
//! [`run_with`] adds what `tramline devices --pty` needs: a time scale (at `--speedup N` the
//! `^RWD` milliseconds are the robot's, so the watchdog fires after `ms / N` of wall time) and
//! injected rejections ([`RoboteqFaults::reject`]: the next motor commands answered `-` and not
//! applied).

use std::io;
use std::sync::Arc;
use std::sync::atomic::{AtomicU32, AtomicU64, Ordering};
use std::time::Duration;

use tokio::io::{AsyncRead, AsyncReadExt, AsyncWrite, AsyncWriteExt};
use tokio::sync::watch;
use tokio::time::Instant;

use crate::devices::roboteq::{Command, CrFramer, Frame, Query, Reply};

/// What the simulated controller applies to the motors.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct MotorOutput {
    /// Channel 1 (left), −1000..1000.
    pub ch1: i32,
    /// Channel 2 (right).
    pub ch2: i32,
    /// The serial watchdog fired and holds the motors at 0.
    pub watchdog_tripped: bool,
    /// `!EX` holds the motors at 0 until `!MG`.
    pub emergency_stop: bool,
}

/// The simulated controller's figures.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct RoboteqSimConfig {
    /// Echo on at power-up (the controller's default).
    pub echo: bool,
    /// `^RWD` at power-up, ms (the controller's default is 1000).
    pub watchdog_ms: u32,
    /// Battery volts ×10 reported by `?V`.
    pub battery_dv: i64,
    /// Fault flags reported by `?FF` (16, emergency stop, is added while `!EX` holds).
    pub fault_flags: u16,
}

impl Default for RoboteqSimConfig {
    fn default() -> Self {
        Self {
            echo: true,
            watchdog_ms: 1000,
            battery_dv: 245,
            fault_flags: 0,
        }
    }
}

/// Injected rejections, shared between the controller task and whoever injects them (it
/// survives a replug: the faults belong to the bench, not to one connection).
#[derive(Debug, Clone, Default)]
pub struct RoboteqFaults {
    inner: Arc<FaultCounts>,
}

#[derive(Debug, Default)]
struct FaultCounts {
    pending: AtomicU32,
    rejected: AtomicU64,
}

impl RoboteqFaults {
    /// The next `count` motor commands (`!G`, `!M`) are answered `-` and not applied (nor do
    /// they refresh the watchdog), as a controller refusing them would.
    pub fn reject(&self, count: u32) {
        let _ = self
            .inner
            .pending
            .fetch_update(Ordering::Relaxed, Ordering::Relaxed, |p| {
                Some(p.saturating_add(count))
            });
    }

    /// Rejections asked for and not yet made.
    pub fn pending(&self) -> u32 {
        self.inner.pending.load(Ordering::Relaxed)
    }

    /// Motor commands rejected so far.
    pub fn rejected(&self) -> u64 {
        self.inner.rejected.load(Ordering::Relaxed)
    }

    /// True (and one fewer pending) when this command is to be rejected.
    fn take(&self) -> bool {
        let took = self
            .inner
            .pending
            .fetch_update(Ordering::Relaxed, Ordering::Relaxed, |p| p.checked_sub(1))
            .is_ok();
        if took {
            self.inner.rejected.fetch_add(1, Ordering::Relaxed);
        }
        took
    }
}

/// The time scale and faults of [`run_with`].
#[derive(Debug, Clone)]
pub struct RoboteqSimExtras {
    /// Robot seconds per wall second (`--speedup`): the watchdog's `^RWD` ms are robot time.
    /// Must be positive and finite (1 if not).
    pub speedup: f64,
    /// Injected rejections.
    pub faults: RoboteqFaults,
}

impl Default for RoboteqSimExtras {
    fn default() -> Self {
        Self {
            speedup: 1.0,
            faults: RoboteqFaults::default(),
        }
    }
}

struct Controller {
    cfg: RoboteqSimConfig,
    commanded: (i32, i32),
    out: MotorOutput,
    last_refresh: Instant,
    speedup: f64,
    faults: RoboteqFaults,
}

impl Controller {
    fn apply(&mut self) -> MotorOutput {
        let hold = self.out.watchdog_tripped || self.out.emergency_stop;
        let (a, b) = if hold { (0, 0) } else { self.commanded };
        self.out.ch1 = a;
        self.out.ch2 = b;
        self.out
    }

    fn handle(&mut self, cmd: Command) -> Reply {
        if matches!(cmd, Command::Go { .. } | Command::Motors { .. }) && self.faults.take() {
            return Reply::Nack;
        }
        if cmd.refreshes_watchdog() {
            self.last_refresh = Instant::now();
            self.out.watchdog_tripped = false;
        }
        match cmd {
            Command::Go { channel: 1, value } => self.commanded.0 = value,
            Command::Go { value, .. } => self.commanded.1 = value,
            Command::Motors { ch1, ch2 } => self.commanded = (ch1, ch2),
            Command::EmergencyStop => self.out.emergency_stop = true,
            Command::Release => self.out.emergency_stop = false,
            Command::Watchdog { ms } => self.cfg.watchdog_ms = ms,
            Command::EchoOff(off) => self.cfg.echo = !off,
            Command::Query(q) => return self.answer(q),
        }
        Reply::Ack
    }

    fn answer(&self, q: Query) -> Reply {
        let (a, b) = (i64::from(self.out.ch1), i64::from(self.out.ch2));
        let values = match q {
            Query::FaultFlags => {
                let estop = if self.out.emergency_stop { 16 } else { 0 };
                vec![i64::from(self.cfg.fault_flags | estop)]
            }
            Query::Volts => vec![135, self.cfg.battery_dv, 4980],
            // Amps ×10: a load proportional to the command (an assumption of this simulator).
            Query::MotorAmps => vec![a.abs() / 5, b.abs() / 5],
            // Speed at 3 rpm per unit of command (3000 rpm at full power).
            Query::Speed(None) => vec![a * 3, b * 3],
            Query::Speed(Some(1)) => vec![a * 3],
            Query::Speed(Some(_)) => vec![b * 3],
        };
        Reply::Value {
            key: q.key().into(),
            values,
        }
    }

    fn watchdog_deadline(&self) -> Option<Instant> {
        let moving = self.commanded != (0, 0) && !self.out.watchdog_tripped;
        (moving && self.cfg.watchdog_ms > 0).then(|| {
            self.last_refresh
                + Duration::from_secs_f64(f64::from(self.cfg.watchdog_ms) / 1000.0 / self.speedup)
        })
    }
}

/// Runs the simulated controller on `stream`, publishing what it applies on `out`, until the
/// stream ends (then the outputs drop to 0, as the watchdog would make them).
///
/// # Errors
/// A read or write error on the stream.
pub async fn run<S: AsyncRead + AsyncWrite + Unpin>(
    stream: S,
    cfg: RoboteqSimConfig,
    out: watch::Sender<MotorOutput>,
) -> io::Result<()> {
    run_with(stream, cfg, out, RoboteqSimExtras::default()).await
}

/// [`run`] with a time scale and injected faults (see the [module docs](self)).
///
/// # Errors
/// A read or write error on the stream.
pub async fn run_with<S: AsyncRead + AsyncWrite + Unpin>(
    mut stream: S,
    cfg: RoboteqSimConfig,
    out: watch::Sender<MotorOutput>,
    extras: RoboteqSimExtras,
) -> io::Result<()> {
    let speedup = if extras.speedup.is_finite() && extras.speedup > 0.0 {
        extras.speedup
    } else {
        1.0
    };
    let mut c = Controller {
        cfg,
        commanded: (0, 0),
        out: MotorOutput::default(),
        last_refresh: Instant::now(),
        speedup,
        faults: extras.faults,
    };
    out.send_replace(c.apply());
    let mut framer = CrFramer::default();
    let mut buf = [0u8; 256];
    loop {
        let deadline = c.watchdog_deadline();
        let n = tokio::select! {
            n = stream.read(&mut buf) => n?,
            _ = sleep_until(deadline) => {
                c.out.watchdog_tripped = true;
                out.send_replace(c.apply());
                continue;
            }
        };
        if n == 0 {
            c.commanded = (0, 0);
            out.send_replace(c.apply());
            return Ok(());
        }
        let mut reply = Vec::new();
        for &b in &buf[..n] {
            if c.cfg.echo && b != 0x05 {
                reply.push(b);
            }
            match framer.push(b) {
                Some(Ok(Frame::Line(line))) => {
                    let r = Command::parse(&line).map_or(Reply::Nack, |cmd| c.handle(cmd));
                    reply.extend_from_slice(r.encode().as_bytes());
                }
                Some(Ok(Frame::Control(0x05))) => reply.push(0x06),
                _ => {}
            }
        }
        out.send_if_modified(|o| {
            let new = c.apply();
            let changed = *o != new;
            *o = new;
            changed
        });
        if !reply.is_empty() {
            stream.write_all(&reply).await?;
            stream.flush().await?;
        }
    }
}

async fn sleep_until(deadline: Option<Instant>) {
    match deadline {
        Some(d) => tokio::time::sleep_until(d).await,
        None => std::future::pending().await,
    }
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used, clippy::expect_used)]

    use super::*;
    use tokio::io::{AsyncBufReadExt as _, BufReader};

    /// Sends `line` and returns the controller's reply line after the echo (echo off here).
    async fn ask<S: AsyncRead + AsyncWrite + Unpin>(s: &mut BufReader<S>, line: &str) -> String {
        s.get_mut().write_all(line.as_bytes()).await.unwrap();
        s.get_mut().flush().await.unwrap();
        let mut buf = Vec::new();
        tokio::time::timeout(Duration::from_secs(5), s.read_until(b'\r', &mut buf))
            .await
            .expect("a reply within 5 s")
            .unwrap();
        String::from_utf8(buf).unwrap()
    }

    fn quiet() -> RoboteqSimConfig {
        RoboteqSimConfig {
            echo: false,
            ..RoboteqSimConfig::default()
        }
    }

    #[tokio::test]
    async fn injected_rejections_answer_minus_and_leave_the_motors_alone() {
        let (drv, sim) = tokio::io::duplex(1024);
        let (tx, mut out) = watch::channel(MotorOutput::default());
        let faults = RoboteqFaults::default();
        let extras = RoboteqSimExtras {
            speedup: 1.0,
            faults: faults.clone(),
        };
        let task = tokio::spawn(run_with(sim, quiet(), tx, extras));
        let mut s = BufReader::new(drv);
        assert_eq!(ask(&mut s, "!M 100 200\r").await, "+\r");
        assert_eq!((out.borrow().ch1, out.borrow().ch2), (100, 200));
        faults.reject(2);
        assert_eq!(faults.pending(), 2);
        assert_eq!(ask(&mut s, "!M 300 300\r").await, "-\r");
        // A query is not a motor command: answered, and no rejection spent on it.
        assert_eq!(ask(&mut s, "?V\r").await, "V=135:245:4980\r");
        assert_eq!(ask(&mut s, "!G 1 500\r").await, "-\r");
        assert_eq!((out.borrow().ch1, out.borrow().ch2), (100, 200));
        assert_eq!((faults.pending(), faults.rejected()), (0, 2));
        assert_eq!(ask(&mut s, "!M -50 50\r").await, "+\r");
        let now = *out.wait_for(|o| o.ch1 == -50).await.unwrap();
        assert_eq!(now.ch2, 50);
        drop(s);
        task.await.unwrap().unwrap();
    }

    // Paused time: the clock jumps to each timer, so the figures are exact, not measured.
    #[tokio::test(start_paused = true)]
    async fn at_a_speedup_the_watchdog_fires_that_much_sooner() {
        let (drv, sim) = tokio::io::duplex(1024);
        let (tx, mut out) = watch::channel(MotorOutput::default());
        let extras = RoboteqSimExtras {
            speedup: 50.0,
            faults: RoboteqFaults::default(),
        };
        // ^RWD 1000 ms of robot time at 50x: 20 ms of wall time.
        let task = tokio::spawn(run_with(sim, quiet(), tx, extras));
        let mut s = BufReader::new(drv);
        let t0 = Instant::now();
        assert_eq!(ask(&mut s, "!M 400 400\r").await, "+\r");
        let tripped =
            tokio::time::timeout(Duration::from_secs(5), out.wait_for(|o| o.watchdog_tripped))
                .await
                .expect("the watchdog fires")
                .map(|o| *o)
                .unwrap();
        let waited = t0.elapsed();
        assert_eq!((tripped.ch1, tripped.ch2), (0, 0));
        // 20 ms of (paused) time, not the 1000 ms it takes at speedup 1.
        assert!(
            waited >= Duration::from_millis(20) && waited < Duration::from_millis(21),
            "{waited:?}"
        );
        drop(s);
        task.await.unwrap().unwrap();
    }
}
