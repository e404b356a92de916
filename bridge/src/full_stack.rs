//! `tramline sim --full-stack`: the field replica through the whole device layer.
//!
//! [`FullStack`] is the trial's [`TrialIo`]: each tick the plant's GPS fix and compass reading
//! go to the GPS and HMR3000 simulators, out as NMEA and `$PTNTHPR` bytes over in-memory
//! streams, back in through the GPS and compass drivers ([`DriverDevices`]); the autopilot's
//! command goes to the RoboteQ driver, over the wire as `!M` to the controller simulator, and
//! what that applies drives the plant. The runtime's clock is paused and advances only when
//! every task waits on a timer, so the replica runs as fast as the CPU allows with no
//! real-time clock, and the drivers' timeouts (reply, watchdog, polling) never fire on a
//! healthy stream.
//!
//! With a flight log, the drivers' three streams are tapped as in `tramline run`: every chunk
//! of bytes read or written goes to `/raw/gps`, `/raw/compass` and `/raw/motors`, at the trial
//! time of the tick that moved it.

use std::sync::Arc;
use std::sync::atomic::{AtomicU64, Ordering};
use std::time::Duration;

use thiserror::Error;
use tokio::runtime::Runtime;
use tramline_core::autopilot::WheelCommand;
use tramline_core::kinematics::WheelSpeeds;
use tramline_core::sensors::{CompassReading, GpsFix};
use tramline_core::sim::CompassStatus;
use tramline_core::trial::TrialIo;

use crate::devices::simulators::bench::{self, DeviceSims, SimOptions};
use crate::devices::simulators::compass::CompassSample;
use crate::devices::simulators::gps::GpsEpoch;
use crate::devices::wired::{DriverDevices, DriverOptions, spawn_drivers};
use crate::devices::{CompassSource, GpsSource, MotorSink};
use crate::flightlog::tap::{TapConnector, TimeFn};
use crate::flightlog::{LogHandle, Topic};

/// How long (paused-clock time) a tick waits for its bytes before going on without them.
const WAIT: Duration = Duration::from_secs(5);
/// UTC time of day at trial time 0, for the NMEA sentences.
const UTC0_S: f64 = 40_000.0;

/// Counts of what went missing on the way (zero on a healthy run).
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct WireStats {
    /// Ticks whose GPS fix did not come back through the driver.
    pub missing_fixes: u64,
    /// Ticks whose compass reading did not come back.
    pub missing_headings: u64,
    /// Commands the controller simulator did not apply in time.
    pub unapplied_commands: u64,
}

/// Why the full stack did not start.
#[derive(Debug, Error)]
pub enum FullStackError {
    /// The tokio runtime could not be built.
    #[error("full stack: starting the runtime")]
    Runtime(#[source] std::io::Error),
    /// The compass was not configured or the RoboteQ watchdog not set in time.
    #[error("full stack: the simulated devices did not get ready")]
    NotReady,
}

/// The trial's sensors and motors through the drivers and the device simulators.
#[derive(Debug)]
pub struct FullStack {
    rt: Runtime,
    sims: DeviceSims,
    devices: DriverDevices,
    max_mps: f64,
    /// The trial time of the tick under way (`f64` bits), for the raw bytes' log times.
    now: Arc<AtomicU64>,
    /// What went missing.
    pub stats: WireStats,
}

impl FullStack {
    /// Starts the simulators and the drivers on in-memory streams; `max_mps` is the wheel
    /// speed of a full RoboteQ command (1000).
    ///
    /// # Errors
    /// The runtime cannot start, or the devices do not get ready (compass configured,
    /// watchdog set).
    pub fn new(max_mps: f64) -> Result<Self, FullStackError> {
        Self::logged(max_mps, &LogHandle::disabled())
    }

    /// [`FullStack::new`], the drivers' bytes recorded to `log` (`/raw/gps`, `/raw/compass`,
    /// `/raw/motors`; nothing when the log is disabled).
    ///
    /// # Errors
    /// As [`FullStack::new`].
    pub fn logged(max_mps: f64, log: &LogHandle) -> Result<Self, FullStackError> {
        let now = Arc::new(AtomicU64::new(0f64.to_bits()));
        let time: TimeFn = {
            let now = now.clone();
            Arc::new(move || f64::from_bits(now.load(Ordering::Relaxed)))
        };
        let rt = tokio::runtime::Builder::new_current_thread()
            .enable_all()
            .start_paused(true)
            .build()
            .map_err(FullStackError::Runtime)?;
        let (sims, mut devices) = rt.block_on(async {
            let (sims, ends) = bench::spawn_duplex(SimOptions::default());
            let devices = spawn_drivers(
                TapConnector::new(ends.gps, Topic::RawGps, log.clone(), time.clone()),
                TapConnector::new(ends.compass, Topic::RawCompass, log.clone(), time.clone()),
                TapConnector::new(ends.motors, Topic::RawMotors, log.clone(), time),
                DriverOptions::default(),
            );
            (sims, devices)
        });
        if !rt.block_on(devices.wait_ready(WAIT)) {
            return Err(FullStackError::NotReady);
        }
        Ok(Self {
            rt,
            sims,
            devices,
            max_mps,
            now,
            stats: WireStats::default(),
        })
    }

    /// Stops the drivers (the RoboteQ driver commands a stop).
    pub fn shutdown(&mut self) {
        self.rt.block_on(self.devices.shutdown(WAIT));
    }
}

impl TrialIo for FullStack {
    fn sense(
        &mut self,
        time_s: f64,
        gps: GpsFix,
        compass: CompassReading,
        status: CompassStatus,
    ) -> (Option<GpsFix>, Option<CompassReading>) {
        self.now.store(time_s.to_bits(), Ordering::Relaxed);
        let epoch = GpsEpoch::new((UTC0_S + time_s).rem_euclid(86_400.0), gps);
        let sample = CompassSample::new(compass, status);
        let (sims, devices) = (&self.sims, &mut self.devices);
        self.rt.block_on(async {
            let _ = sims.gps.send(epoch).await;
            let _ = sims.compass.send(sample).await;
            devices.wait_samples(WAIT).await;
        });
        let fix = self.devices.take_fix(time_s);
        let heading = self.devices.take_heading(time_s);
        if fix.is_none() && gps.quality.is_measurement() {
            self.stats.missing_fixes += 1;
        }
        if heading.is_none() {
            self.stats.missing_headings += 1;
        }
        (fix, heading)
    }

    fn actuate(&mut self, time_s: f64, wheels: &WheelCommand) -> WheelSpeeds {
        self.now.store(time_s.to_bits(), Ordering::Relaxed);
        let _ = self.devices.send(time_s, *wheels);
        let want = if wheels.speeds().is_finite() {
            wheels.roboteq()
        } else {
            (0, 0)
        };
        let motors = &mut self.sims.motors;
        let applied = self.rt.block_on(async {
            tokio::time::timeout(WAIT, motors.wait_for(|m| (m.ch1, m.ch2) == want))
                .await
                .ok()
                .and_then(Result::ok)
                .map(|m| *m)
        });
        let m = match applied {
            Some(m) => m,
            None => {
                self.stats.unapplied_commands += 1;
                *self.sims.motors.borrow()
            }
        };
        WheelSpeeds::new(
            f64::from(m.ch1) / 1000.0 * self.max_mps,
            f64::from(m.ch2) / 1000.0 * self.max_mps,
        )
    }
}
