//! SITL: the simulated robot and sensors of `tramline_core::sim`, either through the device
//! simulators and the real drivers ([`SimFeeder`], the default of `tramline run`) or behind the
//! device traits directly ([`Sitl`], `tramline run --sitl direct`).
//!
//! Each control tick the run loop takes the GPS fix and the compass reading at the tick's
//! time, steps the vehicle, and sends the wheel command; [`Sitl`] advances the plant to each
//! time it is asked about with the command last sent, as `run_trial` does.

use tramline_core::autopilot::WheelCommand;
use tramline_core::geo::GeoError;
use tramline_core::geo::{EnuFrame, LatLon};
use tramline_core::kinematics::{Pose, WheelSpeeds};
use tramline_core::sensors::{CompassReading, GpsFix};
use tramline_core::sim::{Plant, SimConfig, SimError};

use crate::devices::simulators::bench::{self, DeviceSims, DuplexEnds, SimOptions};
use crate::devices::simulators::compass::CompassSample;
use crate::devices::simulators::gps::GpsEpoch;
use crate::devices::{CompassSource, DeviceError, GpsSource, MotorSink};

/// Why the simulated robot could not be set up.
#[derive(Debug, thiserror::Error)]
pub enum SitlError {
    /// The start is not a position (`--home`).
    #[error("the SITL robot's start")]
    Start(#[from] GeoError),
    /// The simulator's configuration was refused.
    #[error("the SITL robot's configuration")]
    Plant(#[from] SimError),
}

/// The simulated robot.
#[derive(Debug)]
pub struct Sitl {
    plant: Plant,
    command: WheelSpeeds,
}

impl Sitl {
    /// A robot at rest at `start` facing `heading_deg` (true), seeded with `seed`.
    ///
    /// # Errors
    ///
    /// A bad configuration or position.
    pub fn new(
        config: &SimConfig,
        start: LatLon,
        heading_deg: f64,
        seed: u64,
    ) -> Result<Self, SitlError> {
        let frame = EnuFrame::new(start)?;
        let pose = Pose {
            position: frame.to_local(start),
            heading_deg,
        };
        Ok(Self {
            plant: Plant::new(config, frame, pose, seed)?,
            command: WheelSpeeds::STOP,
        })
    }

    fn advance_to(&mut self, now_s: f64) {
        if now_s > self.plant.time_s() {
            // The plant refuses only non-finite or backward times, excluded here.
            let _ = self.plant.advance(now_s, self.command);
        }
    }

    /// The true position of the robot.
    pub fn truth(&self) -> LatLon {
        self.plant.frame().to_geodetic(self.plant.truth().position)
    }

    /// The plant (its true pose, its frame).
    pub fn plant(&self) -> &Plant {
        &self.plant
    }
}

impl GpsSource for Sitl {
    fn take_fix(&mut self, now_s: f64) -> Option<GpsFix> {
        self.advance_to(now_s);
        Some(self.plant.gps())
    }
}

impl CompassSource for Sitl {
    fn take_heading(&mut self, now_s: f64) -> Option<CompassReading> {
        self.advance_to(now_s);
        Some(self.plant.compass())
    }
}

impl MotorSink for Sitl {
    fn send(&mut self, now_s: f64, wheels: WheelCommand) -> Result<(), DeviceError> {
        self.advance_to(now_s);
        self.command = wheels.speeds();
        if !self.command.is_finite() {
            self.command = WheelSpeeds::STOP;
        }
        self.plant
            .advance(self.plant.time_s(), self.command)
            .map_err(|e| DeviceError {
                device: "sitl motors",
                message: e.to_string(),
            })
    }

    fn answering(&self) -> bool {
        true
    }
}

/// SITL through the drivers: the core plant feeds the GPS and HMR3000 simulators, whose bytes
/// the drivers read over in-memory streams, and the RoboteQ simulator's applied output (what
/// the controller drives the motors with, watchdog included) moves the plant.
///
/// Each control tick the run loop calls [`SimFeeder::feed`] with the tick's time, then waits
/// for the drivers' samples ([`crate::devices::wired::DriverDevices::wait_samples`]).
#[derive(Debug)]
pub struct SimFeeder {
    plant: Plant,
    sims: DeviceSims,
    /// RoboteQ full command (1000) in m/s.
    max_mps: f64,
    /// UTC time of day at robot time 0, for the NMEA sentences.
    utc0_s: f64,
}

impl SimFeeder {
    /// Starts the device simulators on in-memory streams, with a robot at rest at `start`
    /// facing `heading_deg`; the drivers' ends of the streams are returned with it.
    ///
    /// # Errors
    ///
    /// A bad configuration or position.
    pub fn new(
        config: &SimConfig,
        start: LatLon,
        heading_deg: f64,
        seed: u64,
    ) -> Result<(Self, DuplexEnds), SitlError> {
        let frame = EnuFrame::new(start)?;
        let pose = Pose {
            position: frame.to_local(start),
            heading_deg,
        };
        let plant = Plant::new(config, frame, pose, seed)?;
        Ok(Self::with_plant(plant))
    }

    /// As [`SimFeeder::new`] around a plant already set up.
    pub fn with_plant(plant: Plant) -> (Self, DuplexEnds) {
        let (sims, ends) = bench::spawn_duplex(SimOptions::default());
        (Self::around(plant, sims), ends)
    }

    /// As [`SimFeeder::with_plant`], the simulators on three pseudo-terminals instead of
    /// in-memory streams (`tramline devices --pty`): any program can open the returned paths
    /// as serial ports. Call inside a tokio runtime.
    ///
    /// # Errors
    ///
    /// A pseudo-terminal could not be opened.
    pub fn with_plant_on_ptys(plant: Plant) -> std::io::Result<(Self, bench::PtyPaths)> {
        let (sims, paths) = bench::spawn_pty(SimOptions::default())?;
        Ok((Self::around(plant, sims), paths))
    }

    fn around(plant: Plant, sims: DeviceSims) -> Self {
        let max_mps = plant.config().robot.max_wheel_speed_mps();
        Self {
            plant,
            sims,
            max_mps,
            utc0_s: 40_000.0,
        }
    }

    /// The wheel speeds the simulated controller applies now.
    pub fn applied(&self) -> WheelSpeeds {
        let m = *self.sims.motors.borrow();
        WheelSpeeds::new(
            f64::from(m.ch1) / 1000.0 * self.max_mps,
            f64::from(m.ch2) / 1000.0 * self.max_mps,
        )
    }

    /// Waits until the simulated controller applies `(left, right)` (RoboteQ units), or
    /// `limit` has passed.
    pub async fn wait_applied(&mut self, left: i32, right: i32, limit: std::time::Duration) {
        let _ = tokio::time::timeout(
            limit,
            self.sims
                .motors
                .wait_for(|m| (m.ch1, m.ch2) == (left, right)),
        )
        .await;
    }

    /// Advances the plant to `now_s` with the applied output, then sends the simulators one
    /// GPS epoch and one compass sample.
    pub async fn feed(&mut self, now_s: f64) {
        if now_s > self.plant.time_s() {
            // The plant refuses only non-finite or backward times, excluded here.
            let _ = self.plant.advance(now_s, self.applied());
        }
        let epoch = GpsEpoch::new((self.utc0_s + now_s).rem_euclid(86_400.0), self.plant.gps());
        let sample = CompassSample::new(self.plant.compass(), self.plant.compass_status());
        // A simulator that ended (its stream closed) is a driver gone: the loop sees no fix.
        let _ = self.sims.gps.send(epoch).await;
        let _ = self.sims.compass.send(sample).await;
    }

    /// The plant.
    pub fn plant(&self) -> &Plant {
        &self.plant
    }

    /// The plant, to change its terrain.
    pub fn plant_mut(&mut self) -> &mut Plant {
        &mut self.plant
    }
}
