//! The run loop's clock: real time, or simulated time `--speedup N` times faster. Both go
//! through the same code: the control period on the wall clock is the robot's period / N.

use std::time::{Duration, Instant};

/// The robot's control period, seconds (10 Hz, as the paper's GPS and compass).
pub const CONTROL_DT_S: f64 = 0.1;

/// Wall and simulated time since start.
#[derive(Debug, Clone, Copy)]
pub struct Clock {
    start: Instant,
    speedup: f64,
}

impl Clock {
    /// A clock starting now, running robot time `speedup` times faster than the wall.
    ///
    /// # Errors
    ///
    /// A speedup that is not a positive finite number of at most 1000.
    pub fn new(speedup: f64) -> Result<Self, String> {
        if !(speedup.is_finite() && speedup > 0.0 && speedup <= 1000.0) {
            return Err(format!("--speedup must be in (0, 1000], got {speedup}"));
        }
        Ok(Self {
            start: Instant::now(),
            speedup,
        })
    }

    /// The wall-clock period between control steps.
    pub fn control_period(&self) -> Duration {
        Duration::from_secs_f64(CONTROL_DT_S / self.speedup)
    }

    /// Wall seconds since start.
    pub fn wall_s(&self) -> f64 {
        self.start.elapsed().as_secs_f64()
    }

    /// The speedup.
    pub fn speedup(&self) -> f64 {
        self.speedup
    }
}
