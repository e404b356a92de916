//! The run loop's clock: real time, simulated time `--speedup N` times faster, or `--speedup
//! max`. All go through the same code: the control period on the wall clock is the robot's
//! period / N; at `max` there is no period: the robot's clock advances one control step per
//! loop iteration, as fast as the CPU allows, so the run is the same whatever the machine's
//! load (telemetry rates and protocol timeouts stay on the wall clock).

use std::num::ParseFloatError;
use std::str::FromStr;
use std::time::Duration;

// tokio's Instant: the real clock, or a test's paused one (`start_paused`), so that a run in a
// test with paused time sees its telemetry and protocol timeouts on the same clock as its
// control interval.
use tokio::time::Instant;

use thiserror::Error;

/// The robot's control period, seconds (10 Hz, as the paper's GPS and compass).
pub const CONTROL_DT_S: f64 = 0.1;

/// The largest finite speedup.
pub const MAX_FINITE_SPEEDUP: f64 = 1000.0;

/// How fast the robot's clock runs against the wall's: `--speedup N` or `--speedup max`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Speedup {
    /// N times real time, N in (0, 1000].
    Times(f64),
    /// One control step per loop iteration, as fast as the CPU allows.
    Max,
}

/// Why a speedup was refused.
#[derive(Debug, Clone, PartialEq, Error)]
pub enum SpeedupError {
    /// `--speedup`'s text is neither a number nor `max`.
    #[error("'{text}' is neither a number nor 'max'")]
    NotANumber {
        /// The text given.
        text: String,
        /// Why it is not a number.
        source: ParseFloatError,
    },
    /// `--speedup`'s number is not in `(0, 1000]`.
    #[error("must be in (0, {MAX_FINITE_SPEEDUP}] or 'max', got {0}")]
    OutOfRange(String),
    /// A speedup factor not in `(0, 1000]` ([`Clock::new`]).
    #[error("--speedup must be in (0, {MAX_FINITE_SPEEDUP}], got {0}")]
    Factor(f64),
}

impl Default for Speedup {
    fn default() -> Self {
        Self::Times(1.0)
    }
}

impl FromStr for Speedup {
    type Err = SpeedupError;

    fn from_str(s: &str) -> Result<Self, SpeedupError> {
        if s.eq_ignore_ascii_case("max") {
            return Ok(Self::Max);
        }
        let n: f64 = s.parse().map_err(|source| SpeedupError::NotANumber {
            text: s.to_string(),
            source,
        })?;
        if !(n.is_finite() && n > 0.0 && n <= MAX_FINITE_SPEEDUP) {
            return Err(SpeedupError::OutOfRange(s.to_string()));
        }
        Ok(Self::Times(n))
    }
}

impl std::fmt::Display for Speedup {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Self::Times(n) => write!(f, "{n}"),
            Self::Max => f.write_str("max"),
        }
    }
}

/// Time as the vehicle sees it: the simulated (robot) clock and the wall clock, seconds from
/// start. In real time they advance together; with `--speedup N` the simulated one runs N×.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Now {
    /// Robot time: control, holds, delays, sensor timeouts.
    pub sim_s: f64,
    /// Wall time: telemetry rates, protocol timeouts, the GCS failsafe.
    pub wall_s: f64,
}

/// Wall and simulated time since start.
#[derive(Debug, Clone, Copy)]
pub struct Clock {
    start: Instant,
    speedup: Speedup,
}

impl Clock {
    /// A clock starting now, running robot time `speedup` times faster than the wall.
    ///
    /// # Errors
    ///
    /// [`SpeedupError::Factor`]: a speedup that is not a positive finite number of at most
    /// 1000.
    pub fn new(speedup: f64) -> Result<Self, SpeedupError> {
        if !(speedup.is_finite() && speedup > 0.0 && speedup <= MAX_FINITE_SPEEDUP) {
            return Err(SpeedupError::Factor(speedup));
        }
        Ok(Self::with(Speedup::Times(speedup)))
    }

    /// A clock starting now at `speedup` (checked when it was parsed).
    pub fn with(speedup: Speedup) -> Self {
        Self {
            start: Instant::now(),
            speedup,
        }
    }

    /// The wall-clock period between control steps (`None` at `max`: no wait).
    pub fn period(&self) -> Option<Duration> {
        match self.speedup {
            Speedup::Times(n) => Some(Duration::from_secs_f64(CONTROL_DT_S / n)),
            Speedup::Max => None,
        }
    }

    /// The wall-clock period between control steps (the shortest tokio takes at `max`).
    pub fn control_period(&self) -> Duration {
        self.period().unwrap_or(Duration::from_nanos(1))
    }

    /// Wall seconds since start.
    pub fn wall_s(&self) -> f64 {
        self.start.elapsed().as_secs_f64()
    }

    /// The speedup as a factor (`None` at `max`).
    pub fn factor(&self) -> Option<f64> {
        match self.speedup {
            Speedup::Times(n) => Some(n),
            Speedup::Max => None,
        }
    }

    /// The speedup (1.0 for real time; at `max`, the largest finite one, for code that scales
    /// waits by it).
    pub fn speedup(&self) -> f64 {
        self.factor().unwrap_or(MAX_FINITE_SPEEDUP)
    }

    /// The speedup as given.
    pub fn setting(&self) -> Speedup {
        self.speedup
    }
}

/// The control ticks' latency: from the instant a tick was due to the moment its wheel
/// command was handed to the motors, in a fixed histogram of 10 µs bins up to 1 s (the rest
/// counted in the last bin), so that a run of any length keeps constant memory.
#[derive(Debug, Clone)]
pub struct TickLatency {
    bins: Vec<u64>,
    count: u64,
    max_us: u64,
}

impl Default for TickLatency {
    fn default() -> Self {
        Self {
            bins: vec![0; Self::BINS],
            count: 0,
            max_us: 0,
        }
    }
}

impl TickLatency {
    const BIN_US: u64 = 10;
    const BINS: usize = 100_000;

    /// Records one tick's latency.
    pub fn record(&mut self, latency: Duration) {
        let us = u64::try_from(latency.as_micros()).unwrap_or(u64::MAX);
        let bin = usize::try_from(us / Self::BIN_US)
            .unwrap_or(usize::MAX)
            .min(Self::BINS - 1);
        self.bins[bin] += 1;
        self.count += 1;
        self.max_us = self.max_us.max(us);
    }

    /// Ticks recorded.
    pub fn count(&self) -> u64 {
        self.count
    }

    /// The `q` quantile (0..=1), microseconds: the upper edge of its bin.
    pub fn quantile_us(&self, q: f64) -> u64 {
        if self.count == 0 {
            return 0;
        }
        let rank = ((q.clamp(0.0, 1.0) * self.count as f64).ceil() as u64).max(1);
        let mut seen = 0;
        for (k, n) in self.bins.iter().enumerate() {
            seen += n;
            if seen >= rank {
                return ((k as u64 + 1) * Self::BIN_US).min(self.max_us.max(Self::BIN_US));
            }
        }
        self.max_us
    }

    /// The largest latency, microseconds.
    pub fn max_us(&self) -> u64 {
        self.max_us
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn speedups_parse_and_bad_ones_are_named() {
        assert_eq!("max".parse::<Speedup>(), Ok(Speedup::Max));
        assert_eq!("10".parse::<Speedup>(), Ok(Speedup::Times(10.0)));
        let e = "0".parse::<Speedup>().unwrap_err().to_string();
        assert!(e.contains("(0, 1000]"), "{e}");
        let e = "fast".parse::<Speedup>().unwrap_err().to_string();
        assert!(e.contains("'fast'"), "{e}");
        assert_eq!(Clock::with(Speedup::Max).period(), None);
        let p = Clock::with(Speedup::Times(10.0)).period();
        assert_eq!(p, Some(Duration::from_millis(10)));
    }

    #[test]
    fn tick_latency_quantiles() {
        let mut t = TickLatency::default();
        for us in 1..=1000u64 {
            t.record(Duration::from_micros(us));
        }
        t.record(Duration::from_secs(3));
        assert_eq!(t.count(), 1001);
        assert_eq!(t.quantile_us(0.5), 510);
        assert_eq!(t.quantile_us(0.99), 1000);
        assert_eq!(t.max_us(), 3_000_000);
        assert_eq!(TickLatency::default().quantile_us(0.99), 0);
    }
}
