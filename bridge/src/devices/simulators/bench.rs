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
use super::roboteq::{self, MotorOutput, RoboteqSimConfig};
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
