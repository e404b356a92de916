//! The simulator's configuration: every model's figures in one serialisable value whose
//! default is the paper's setup (§2.1, §2.2, §2.4).

use serde::{Deserialize, Serialize};

use super::compass::CompassConfig;
use super::gps::GpsConfig;
use super::robot::RobotConfig;
use super::terrain::TerrainConfig;
use crate::error::{InvalidValue, in_range};

/// All of the plant's and sensors' figures. Missing fields in serialised input take their
/// defaults; unknown fields are rejected.
///
/// ```
/// use tramline_core::sim::SimConfig;
/// let c: SimConfig = serde_json::from_str(r#"{ "latency_s": 0.1 }"#).unwrap();
/// assert_eq!(c.latency_s, 0.1);
/// assert_eq!(c.plant_dt_s, 0.01);
/// c.validate().unwrap();
/// ```
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct SimConfig {
    /// Integration step of the plant, seconds: 0.01 (assumption: ten steps per 10 Hz control
    /// period, a thirtieth of the motor time constant). Within [1e-4, 0.1].
    pub plant_dt_s: f64,
    /// Delay from a command being sent to it reaching the motors, seconds: 0.05 (assumption:
    /// serial write at 115200 baud, the RoboteQ's command loop, the computer's scheduling).
    /// Within [0, 2].
    pub latency_s: f64,
    /// The robot and its drive.
    pub robot: RobotConfig,
    /// The ground.
    pub terrain: TerrainConfig,
    /// The RTK GPS receiver.
    pub gps: GpsConfig,
    /// The HMR3000 compass.
    pub compass: CompassConfig,
}

impl Default for SimConfig {
    fn default() -> Self {
        Self::paper()
    }
}

impl SimConfig {
    /// The paper's setup: every model at its default.
    pub fn paper() -> Self {
        Self {
            plant_dt_s: 0.01,
            latency_s: 0.05,
            robot: RobotConfig::default(),
            terrain: TerrainConfig::default(),
            gps: GpsConfig::default(),
            compass: CompassConfig::default(),
        }
    }

    /// Checks every field; the error names the first bad one (e.g. `"gps.white_sigma_m"`).
    ///
    /// ```
    /// use tramline_core::sim::SimConfig;
    /// let mut c = SimConfig::default();
    /// c.gps.white_sigma_m = f64::NAN;
    /// let e = c.validate().unwrap_err();
    /// assert_eq!(e.to_string(), "gps.white_sigma_m must be a finite number, got NaN");
    /// ```
    pub fn validate(&self) -> Result<(), InvalidValue> {
        in_range("plant_dt_s", self.plant_dt_s, 1e-4, 0.1)?;
        in_range("latency_s", self.latency_s, 0.0, 2.0)?;
        self.robot.validate()?;
        self.terrain.validate()?;
        self.gps.validate()?;
        self.compass.validate()?;
        Ok(())
    }
}
