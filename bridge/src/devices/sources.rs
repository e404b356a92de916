//! (The interfaces the control loop polls; `crate::devices` re-exports them.)
//!
//! The robot's devices as the companion sees them: a GPS source, a compass source and a motor
//! sink. [`crate::devices::wired::DriverDevices`] implements them on top of the three drivers
//! (serial NMEA GPS, HMR3000, RoboteQ; in SITL the same drivers over in-memory streams to the
//! device simulators); [`crate::sitl::Sitl`] implements them straight from the simulator
//! (`tramline run --sitl direct`).
//!
//! All three are polled from the one control task at 10 Hz and must not block: a driver runs
//! its own IO and keeps the latest sample for [`GpsSource::take_fix`] to hand over.

use tramline_core::autopilot::WheelCommand;
use tramline_core::sensors::{CompassReading, GpsFix};

/// A device that failed.
#[derive(Debug, thiserror::Error)]
#[error("{device}: {message}")]
pub struct DeviceError {
    /// Which device.
    pub device: &'static str,
    /// What went wrong.
    pub message: String,
}

/// Where GPS fixes come from.
pub trait GpsSource {
    /// The fix that arrived since the last call, if any, at robot time `now_s`.
    fn take_fix(&mut self, now_s: f64) -> Option<GpsFix>;
}

/// Where compass readings come from.
pub trait CompassSource {
    /// The reading that arrived since the last call, if any, at robot time `now_s`.
    fn take_heading(&mut self, now_s: f64) -> Option<CompassReading>;
}

/// Where wheel commands go.
pub trait MotorSink {
    /// Sends `wheels` at robot time `now_s`.
    ///
    /// # Errors
    ///
    /// When the controller cannot be reached; the caller keeps commanding (a stop, disarmed).
    fn send(&mut self, now_s: f64, wheels: WheelCommand) -> Result<(), DeviceError>;

    /// True while the controller acknowledges commands (a pre-arm check).
    fn answering(&self) -> bool;

    /// Stops the motors (shutdown). Default: a stop command at `now_s`.
    ///
    /// # Errors
    ///
    /// As [`MotorSink::send`].
    fn stop(&mut self, now_s: f64) -> Result<(), DeviceError> {
        self.send(now_s, WheelCommand::STOP)
    }
}

/// The three together, as the run loop holds them.
pub trait Devices: GpsSource + CompassSource + MotorSink {}

impl<T: GpsSource + CompassSource + MotorSink> Devices for T {}
