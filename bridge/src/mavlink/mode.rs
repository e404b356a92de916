//! The vehicle's modes: ArduPilot Rover's custom_mode numbers and names.

/// Rover flight modes (custom_mode numbers).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Mode {
    /// 0: sticks drive the wheels.
    Manual,
    /// 4: stopped.
    Hold,
    /// 10: the mission.
    Auto,
    /// 11: straight line home, then HOLD.
    Rtl,
    /// 15: to a point given by the ground station.
    Guided,
}

impl Mode {
    /// The Rover custom_mode number.
    pub fn number(self) -> u32 {
        match self {
            Self::Manual => 0,
            Self::Hold => 4,
            Self::Auto => 10,
            Self::Rtl => 11,
            Self::Guided => 15,
        }
    }

    /// The mode of a Rover custom_mode number (only those this vehicle has).
    pub fn from_number(n: u32) -> Option<Self> {
        Some(match n {
            0 => Self::Manual,
            4 => Self::Hold,
            10 => Self::Auto,
            11 => Self::Rtl,
            15 => Self::Guided,
            _ => return None,
        })
    }

    /// The name ArduPilot shows.
    pub fn name(self) -> &'static str {
        match self {
            Self::Manual => "MANUAL",
            Self::Hold => "HOLD",
            Self::Auto => "AUTO",
            Self::Rtl => "RTL",
            Self::Guided => "GUIDED",
        }
    }
}
