//! Sensor samples as the autopilot receives them: a GPS fix and a compass reading.
//!
//! These are the decoded values, independent of the wire format; the drivers in the bridge
//! produce them from NMEA and HMR3000 sentences, the simulator from its models.

use serde::{Deserialize, Serialize};

use crate::geo::LatLon;

/// GPS fix quality, as in the NMEA GGA sentence's field 6.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum FixQuality {
    /// 0: no fix.
    Invalid,
    /// 1: autonomous GPS (metres).
    Gps,
    /// 2: differential GPS (decimetres to a metre).
    Dgps,
    /// 3: PPS.
    Pps,
    /// 4: RTK with fixed integers (centimetres).
    RtkFixed,
    /// 5: RTK float (decimetres).
    RtkFloat,
    /// 6: dead reckoning (estimated).
    DeadReckoning,
    /// 7: manual input.
    Manual,
    /// 8: simulation.
    Simulation,
}

impl FixQuality {
    /// The quality for a GGA code; codes above 8 are `None`.
    ///
    /// ```
    /// use tramline_core::sensors::FixQuality;
    /// assert_eq!(FixQuality::from_gga(4), Some(FixQuality::RtkFixed));
    /// assert_eq!(FixQuality::from_gga(9), None);
    /// ```
    pub fn from_gga(code: u8) -> Option<Self> {
        Some(match code {
            0 => Self::Invalid,
            1 => Self::Gps,
            2 => Self::Dgps,
            3 => Self::Pps,
            4 => Self::RtkFixed,
            5 => Self::RtkFloat,
            6 => Self::DeadReckoning,
            7 => Self::Manual,
            8 => Self::Simulation,
            _ => return None,
        })
    }

    /// The GGA code of this quality.
    pub fn gga_code(self) -> u8 {
        match self {
            Self::Invalid => 0,
            Self::Gps => 1,
            Self::Dgps => 2,
            Self::Pps => 3,
            Self::RtkFixed => 4,
            Self::RtkFloat => 5,
            Self::DeadReckoning => 6,
            Self::Manual => 7,
            Self::Simulation => 8,
        }
    }

    /// True when the fix is a measured position the filter may use (1–5 and 8). Dead
    /// reckoning and manual input are not measurements; 0 is no fix.
    pub fn is_measurement(self) -> bool {
        matches!(
            self,
            Self::Gps | Self::Dgps | Self::Pps | Self::RtkFixed | Self::RtkFloat | Self::Simulation
        )
    }
}

/// One GPS fix.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct GpsFix {
    /// Antenna position.
    pub position: LatLon,
    /// Fix quality (GGA).
    pub quality: FixQuality,
    /// Horizontal dilution of precision, if the receiver sent it.
    pub hdop: Option<f64>,
    /// Horizontal position standard deviation, metres (from GST), if known.
    pub sigma_m: Option<f64>,
}

/// One compass reading (HMR3000 `$PTNTHPR` or `$HCHDG`).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct CompassReading {
    /// Heading as the compass reports it, degrees clockwise from north (uncalibrated).
    pub heading_deg: f64,
    /// False when the sensor flagged an alarm or sent no heading.
    pub valid: bool,
    /// True when the sensor flagged a magnetic or tilt warning (HMR3000 status `M` or `O`): the
    /// heading is sent but may carry an extra error, so the filter may trust it less.
    #[serde(default)]
    pub warning: bool,
}

impl CompassReading {
    /// A normal reading of `heading_deg`.
    pub fn new(heading_deg: f64) -> Self {
        Self {
            heading_deg,
            valid: true,
            warning: false,
        }
    }

    /// A reading of `heading_deg` sent under a warning.
    pub fn warned(heading_deg: f64) -> Self {
        Self {
            warning: true,
            ..Self::new(heading_deg)
        }
    }

    /// No heading: the sensor sent an alarm (its value field empty).
    pub fn alarm() -> Self {
        Self {
            heading_deg: 0.0,
            valid: false,
            warning: false,
        }
    }
}
