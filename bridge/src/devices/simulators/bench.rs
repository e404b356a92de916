//! The three device simulators started together, on in-memory streams (SITL) or on
//! pseudo-terminals (bench tests, other software): [`DeviceSims`] is the feeding side,
//! [`DuplexEnds`] / [`PtyPaths`] the drivers' side.
//!
//! ```no_run
//! # async fn demo() -> std::io::Result<()> {
//! use tramline_bridge::devices::simulators::bench::{self, SimOptions};
//! // Bench: expose the simulators on ptys; any program can open the printed paths.
//! let (sims, paths) = bench::spawn_pty(SimOptions::default())?;
//! println!("GPS {} compass {} RoboteQ {}", paths.gps.display(), paths.compass.display(),
//!          paths.motors.display());
//! # drop(sims); Ok(()) }
//! ```

use std::io;
use std::path::PathBuf;

use tokio::io::{DuplexStream, duplex};
use tokio::sync::{mpsc, watch};
use tokio::task::JoinSet;

use super::compass::{self, CompassSample};
use super::gps::{self, GpsEpoch, GpsSimConfig};
use super::roboteq::{self, MotorOutput, RoboteqFaults, RoboteqSimConfig, RoboteqSimExtras};
use crate::devices::driver::Once;
use crate::devices::port::Pty;

/// The simulators' figures.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct SimOptions {
    /// The GPS receiver's.
    pub gps: GpsSimConfig,
    /// The motor controller's.
    pub motors: RoboteqSimConfig,
}

/// The feeding side of the running simulators.
#[derive(Debug)]
pub struct DeviceSims {
    /// One epoch per GPS step.
    pub gps: mpsc::Sender<GpsEpoch>,
    /// One sample per compass step.
    pub compass: mpsc::Sender<CompassSample>,
    /// What the controller applies to the motors (watchdog included).
    pub motors: watch::Receiver<MotorOutput>,
    /// The simulator tasks; each ends with its stream or feeder.
    pub tasks: JoinSet<io::Result<()>>,
}

/// The drivers' ends of the in-memory streams, as connectors.
#[derive(Debug)]
pub struct DuplexEnds {
    /// For the GPS driver.
    pub gps: Once<DuplexStream>,
    /// For the compass driver.
    pub compass: Once<DuplexStream>,
    /// For the RoboteQ driver.
    pub motors: Once<DuplexStream>,
}

/// The ptys' slave paths, to open as serial ports.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct PtyPaths {
    /// The GPS.
    pub gps: PathBuf,
    /// The compass.
    pub compass: PathBuf,
    /// The motor controller.
    pub motors: PathBuf,
}

const DUPLEX_BUFFER: usize = 4096;

fn spawn_all<G, C, M>(opts: SimOptions, g: G, c: C, m: M) -> DeviceSims
where
    G: tokio::io::AsyncWrite + Unpin + Send + 'static,
    C: tokio::io::AsyncRead + tokio::io::AsyncWrite + Unpin + Send + 'static,
    M: tokio::io::AsyncRead + tokio::io::AsyncWrite + Unpin + Send + 'static,
{
    let (gps_tx, gps_rx) = mpsc::channel(16);
    let (compass_tx, compass_rx) = mpsc::channel(16);
    let (motors_tx, motors_rx) = watch::channel(MotorOutput::default());
    let mut tasks = JoinSet::new();
    tasks.spawn(gps::run(g, gps_rx, opts.gps));
    tasks.spawn(compass::run(c, compass_rx));
    tasks.spawn(roboteq::run(m, opts.motors, motors_tx));
    DeviceSims {
        gps: gps_tx,
        compass: compass_tx,
        motors: motors_rx,
        tasks,
    }
}

/// Starts the simulators on in-memory streams (SITL). Call inside a tokio runtime.
pub fn spawn_duplex(opts: SimOptions) -> (DeviceSims, DuplexEnds) {
    let (g_drv, g_sim) = duplex(DUPLEX_BUFFER);
    let (c_drv, c_sim) = duplex(DUPLEX_BUFFER);
    let (m_drv, m_sim) = duplex(DUPLEX_BUFFER);
    let sims = spawn_all(opts, g_sim, c_sim, m_sim);
    let ends = DuplexEnds {
        gps: Once::new("sim:gps", g_drv),
        compass: Once::new("sim:compass", c_drv),
        motors: Once::new("sim:roboteq", m_drv),
    };
    (sims, ends)
}

/// Starts the simulators on three pseudo-terminals and returns their paths.
///
/// # Errors
/// Opening a pty failed (or no tokio runtime).
pub fn spawn_pty(opts: SimOptions) -> io::Result<(DeviceSims, PtyPaths)> {
    let (g, c, m) = (Pty::open()?, Pty::open()?, Pty::open()?);
    let paths = PtyPaths {
        gps: g.path().to_path_buf(),
        compass: c.path().to_path_buf(),
        motors: m.path().to_path_buf(),
    };
    Ok((spawn_all(opts, g, c, m), paths))
}

/// One of the bench's three devices.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum BenchDevice {
    /// The RTK GPS receiver.
    Gps,
    /// The HMR3000 compass.
    Compass,
    /// The RoboteQ motor controller.
    Roboteq,
}

impl BenchDevice {
    /// The three, in the order `tramline devices --pty` prints them.
    pub const ALL: [Self; 3] = [Self::Gps, Self::Compass, Self::Roboteq];

    /// `gps`, `compass` or `roboteq`: the name printed, used for the stable link and in
    /// the `unplug` / `replug` commands.
    pub fn name(self) -> &'static str {
        match self {
            Self::Gps => "gps",
            Self::Compass => "compass",
            Self::Roboteq => "roboteq",
        }
    }

    /// The device called `name` (as [`BenchDevice::name`] spells it).
    pub fn from_name(name: &str) -> Option<Self> {
        Self::ALL.into_iter().find(|d| d.name() == name)
    }
}

impl std::fmt::Display for BenchDevice {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}

/// Why [`PtyBench::unplug`] or [`PtyBench::replug`] refused.
#[derive(Debug)]
pub enum PlugError {
    /// `unplug` of a device already unplugged.
    AlreadyUnplugged(BenchDevice),
    /// `replug` of a device that is plugged in.
    AlreadyPlugged(BenchDevice),
    /// Opening the new pty, or changing the link, failed.
    Io(BenchDevice, io::Error),
}

impl std::fmt::Display for PlugError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Self::AlreadyUnplugged(d) => write!(f, "{d} is already unplugged"),
            Self::AlreadyPlugged(d) => write!(f, "{d} is plugged in; unplug it first"),
            Self::Io(d, e) => write!(f, "{d}: {e}"),
        }
    }
}

impl std::error::Error for PlugError {}

/// A plugged-in simulator: its pty's slave path, its feeding side, and its task (which owns
/// the pty master).
#[derive(Debug)]
struct Plugged<F> {
    path: PathBuf,
    feed: F,
    task: tokio::task::JoinHandle<io::Result<()>>,
}

impl<F> Plugged<F> {
    /// Closes the pty master (the task owns it) and waits until it is closed.
    async fn pull(self) {
        self.task.abort();
        // Cancelled (or ended by itself): either way the pty is closed once this returns.
        let _ = self.task.await;
    }
}

/// The three simulators on pseudo-terminals, each of which can be unplugged (its pty master
/// closed: the program that has the slave open sees its port fail or hang up, as with a
/// pulled USB adapter) and plugged in again on a new pty. With a link directory, `DIR/gps`,
/// `DIR/compass` and `DIR/roboteq` are symbolic links to the current ptys, like udev's
/// `/dev/serial/by-id/…` links: removed on unplug, pointed at the new pty on replug.
///
/// A replugged simulator starts afresh: the HMR3000 silent until configured again, the
/// RoboteQ with its power-up settings (echo on, `^RWD` 1000 ms). While the RoboteQ is
/// unplugged its applied output is 0 (the controller's serial watchdog stops the motors).
#[derive(Debug)]
pub struct PtyBench {
    opts: SimOptions,
    link_dir: Option<PathBuf>,
    gps: Option<Plugged<mpsc::Sender<GpsEpoch>>>,
    compass: Option<Plugged<mpsc::Sender<CompassSample>>>,
    motors: Option<Plugged<watch::Receiver<MotorOutput>>>,
    /// Epochs and samples dropped because a simulator was behind (nobody reading its port).
    dropped: u64,
    /// Robot seconds per wall second, for the RoboteQ's watchdog.
    speedup: f64,
    /// Rejections injected into the RoboteQ (kept across replugs).
    motor_faults: RoboteqFaults,
}

impl PtyBench {
    /// Opens the three ptys and starts the simulators on them; with `link_dir` (created if
    /// missing), also the links `link_dir/gps`, `…/compass`, `…/roboteq` to them. A link left
    /// by an earlier run is replaced; any other file of those names is an error. Call inside
    /// a tokio runtime.
    ///
    /// # Errors
    /// Creating the directory, opening a pty, or making a link failed (the error names the
    /// path).
    pub fn open(opts: SimOptions, link_dir: Option<&std::path::Path>) -> io::Result<Self> {
        Self::open_scaled(opts, link_dir, 1.0)
    }

    /// [`PtyBench::open`] for a world whose clock runs `speedup` times faster than the wall
    /// (`tramline devices --speedup N`): the RoboteQ's watchdog (`^RWD`, robot milliseconds)
    /// then fires after `ms / speedup` of wall time. A speedup that is not positive and finite
    /// counts as 1.
    ///
    /// # Errors
    /// As [`PtyBench::open`].
    pub fn open_scaled(
        opts: SimOptions,
        link_dir: Option<&std::path::Path>,
        speedup: f64,
    ) -> io::Result<Self> {
        if let Some(dir) = link_dir {
            std::fs::create_dir_all(dir).map_err(|e| named(dir, e))?;
            for d in BenchDevice::ALL {
                let link = dir.join(d.name());
                match std::fs::symlink_metadata(&link) {
                    Ok(m) if !m.file_type().is_symlink() => {
                        return Err(io::Error::new(
                            io::ErrorKind::AlreadyExists,
                            format!(
                                "{}: exists and is not a symbolic link; not replacing it",
                                link.display()
                            ),
                        ));
                    }
                    _ => {}
                }
            }
        }
        let mut bench = Self {
            opts,
            link_dir: link_dir.map(std::path::Path::to_path_buf),
            gps: None,
            compass: None,
            motors: None,
            dropped: 0,
            speedup: if speedup.is_finite() && speedup > 0.0 {
                speedup
            } else {
                1.0
            },
            motor_faults: RoboteqFaults::default(),
        };
        for d in BenchDevice::ALL {
            bench.replug(d).map_err(|e| match e {
                PlugError::Io(_, e) => e,
                other => io::Error::other(other.to_string()),
            })?;
        }
        Ok(bench)
    }

    /// The current pty of `device` (`None` while unplugged).
    pub fn path(&self, device: BenchDevice) -> Option<&std::path::Path> {
        match device {
            BenchDevice::Gps => self.gps.as_ref().map(|p| p.path.as_path()),
            BenchDevice::Compass => self.compass.as_ref().map(|p| p.path.as_path()),
            BenchDevice::Roboteq => self.motors.as_ref().map(|p| p.path.as_path()),
        }
    }

    /// The stable link of `device`, with a link directory.
    pub fn link(&self, device: BenchDevice) -> Option<PathBuf> {
        self.link_dir.as_ref().map(|d| d.join(device.name()))
    }

    /// True while `device` is plugged in.
    pub fn is_plugged(&self, device: BenchDevice) -> bool {
        self.path(device).is_some()
    }

    /// Unplugs `device`: removes its link first (so nothing opens a reused pts number through
    /// it), then closes its pty. Returns once the pty is closed.
    ///
    /// # Errors
    /// [`PlugError::AlreadyUnplugged`]; [`PlugError::Io`] if the link could not be removed
    /// (the pty is closed anyway).
    pub async fn unplug(&mut self, device: BenchDevice) -> Result<(), PlugError> {
        if !self.is_plugged(device) {
            return Err(PlugError::AlreadyUnplugged(device));
        }
        let unlinked = match self.link(device) {
            Some(link) => match std::fs::remove_file(&link) {
                Err(e) if e.kind() != io::ErrorKind::NotFound => Err(named(&link, e)),
                _ => Ok(()),
            },
            None => Ok(()),
        };
        self.pull(device).await;
        unlinked.map_err(|e| PlugError::Io(device, e))
    }

    /// Plugs `device` in again: a new pty (usually under another pts number), its simulator
    /// started afresh, and its link pointed at it. Returns the new pty's path.
    ///
    /// # Errors
    /// [`PlugError::AlreadyPlugged`]; [`PlugError::Io`] if the pty could not be opened or the
    /// link made (the device then stays unplugged).
    pub fn replug(&mut self, device: BenchDevice) -> Result<PathBuf, PlugError> {
        if self.is_plugged(device) {
            return Err(PlugError::AlreadyPlugged(device));
        }
        let io_err = |e| PlugError::Io(device, e);
        let pty = Pty::open().map_err(io_err)?;
        let path = pty.path().to_path_buf();
        if let Some(link) = self.link(device) {
            point_link(&link, &path).map_err(io_err)?;
        }
        match device {
            BenchDevice::Gps => {
                let (tx, rx) = mpsc::channel(16);
                let task = tokio::spawn(gps::run(pty, rx, self.opts.gps));
                self.gps = Some(Plugged {
                    path: path.clone(),
                    feed: tx,
                    task,
                });
            }
            BenchDevice::Compass => {
                let (tx, rx) = mpsc::channel(16);
                let task = tokio::spawn(compass::run(pty, rx));
                self.compass = Some(Plugged {
                    path: path.clone(),
                    feed: tx,
                    task,
                });
            }
            BenchDevice::Roboteq => {
                let (tx, rx) = watch::channel(MotorOutput::default());
                let extras = RoboteqSimExtras {
                    speedup: self.speedup,
                    faults: self.motor_faults.clone(),
                };
                let task = tokio::spawn(roboteq::run_with(pty, self.opts.motors, tx, extras));
                self.motors = Some(Plugged {
                    path: path.clone(),
                    feed: rx,
                    task,
                });
            }
        }
        Ok(path)
    }

    /// Hands the GPS simulator one epoch (dropped while unplugged, or when the simulator is
    /// behind because nobody reads its port: a receiver does not wait for its listener).
    pub fn send_gps(&mut self, epoch: GpsEpoch) {
        if let Some(p) = &self.gps
            && p.feed.try_send(epoch).is_err()
        {
            self.dropped += 1;
        }
    }

    /// Hands the compass simulator one sample (dropped as [`PtyBench::send_gps`] drops).
    pub fn send_compass(&mut self, sample: CompassSample) {
        if let Some(p) = &self.compass
            && p.feed.try_send(sample).is_err()
        {
            self.dropped += 1;
        }
    }

    /// What the RoboteQ simulator applies to the motors now; all zero while it is unplugged.
    pub fn motor_output(&self) -> MotorOutput {
        self.motors
            .as_ref()
            .map_or_else(MotorOutput::default, |p| *p.feed.borrow())
    }

    /// The RoboteQ's injected rejections: [`RoboteqFaults::reject`] makes the next motor
    /// commands answered `-` (also after a replug).
    pub fn motor_faults(&self) -> &RoboteqFaults {
        &self.motor_faults
    }

    /// Epochs and samples dropped so far (a simulator behind, nobody reading its port).
    pub fn dropped(&self) -> u64 {
        self.dropped
    }

    /// Removes the links this bench made (those still pointing at its ptys) and closes the
    /// ptys.
    pub async fn close(mut self) {
        for d in BenchDevice::ALL {
            if let (Some(link), Some(path)) = (self.link(d), self.path(d))
                && std::fs::read_link(&link).is_ok_and(|to| to == path)
            {
                let _ = std::fs::remove_file(&link);
            }
        }
        for d in BenchDevice::ALL {
            self.pull(d).await;
        }
    }

    async fn pull(&mut self, device: BenchDevice) {
        match device {
            BenchDevice::Gps => {
                if let Some(p) = self.gps.take() {
                    p.pull().await;
                }
            }
            BenchDevice::Compass => {
                if let Some(p) = self.compass.take() {
                    p.pull().await;
                }
            }
            BenchDevice::Roboteq => {
                if let Some(p) = self.motors.take() {
                    p.pull().await;
                }
            }
        }
    }
}

fn named(path: &std::path::Path, e: io::Error) -> io::Error {
    io::Error::new(e.kind(), format!("{}: {e}", path.display()))
}

/// Points `link` at `target` atomically: a new link beside it, renamed over it.
fn point_link(link: &std::path::Path, target: &std::path::Path) -> io::Result<()> {
    let mut tmp = link.as_os_str().to_owned();
    tmp.push(".new");
    let tmp = PathBuf::from(tmp);
    let _ = std::fs::remove_file(&tmp);
    std::os::unix::fs::symlink(target, &tmp).map_err(|e| named(&tmp, e))?;
    std::fs::rename(&tmp, link).map_err(|e| {
        let _ = std::fs::remove_file(&tmp);
        named(link, e)
    })
}
