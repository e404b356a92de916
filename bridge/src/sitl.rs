//! SITL: the simulated robot and sensors of `tramline_core::sim` behind the device traits.
//!
//! Each control tick the run loop takes the GPS fix and the compass reading at the tick's
//! time, steps the vehicle, and sends the wheel command; [`Sitl`] advances the plant to each
//! time it is asked about with the command last sent, as `run_trial` does.

use tramline_core::autopilot::WheelCommand;
use tramline_core::geo::{EnuFrame, LatLon};
use tramline_core::kinematics::{Pose, WheelSpeeds};
use tramline_core::sensors::{CompassReading, GpsFix};
use tramline_core::sim::{Plant, SimConfig};

use crate::devices::{CompassSource, DeviceError, GpsSource, MotorSink};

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
    ) -> anyhow::Result<Self> {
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
