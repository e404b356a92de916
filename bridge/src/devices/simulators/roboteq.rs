//! The RoboteQ simulator: reads commands like the controller (echoing every byte while echo
//! is on), answers `+`, `-` or `X=…`, applies `!G` / `!M`, `!EX` / `!MG`, and runs the serial
//! watchdog: when no `!` command came for `^RWD` ms the outputs drop to 0 until the next one.

use std::io;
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

struct Controller {
    cfg: RoboteqSimConfig,
    commanded: (i32, i32),
    out: MotorOutput,
    last_refresh: Instant,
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
        (moving && self.cfg.watchdog_ms > 0)
            .then(|| self.last_refresh + Duration::from_millis(u64::from(self.cfg.watchdog_ms)))
    }
}

/// Runs the simulated controller on `stream`, publishing what it applies on `out`, until the
/// stream ends (then the outputs drop to 0, as the watchdog would make them).
///
/// # Errors
/// A read or write error on the stream.
pub async fn run<S: AsyncRead + AsyncWrite + Unpin>(
    mut stream: S,
    cfg: RoboteqSimConfig,
    out: watch::Sender<MotorOutput>,
) -> io::Result<()> {
    let mut c = Controller {
        cfg,
        commanded: (0, 0),
        out: MotorOutput::default(),
        last_refresh: Instant::now(),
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
