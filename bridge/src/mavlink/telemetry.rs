//! Which messages stream, how often, and when each is next due (wall-clock seconds).
//!
//! Ground stations see the robot at a steady rate whatever `--speedup` is: the streams run on
//! the wall clock, the robot on the simulated one. `SET_MESSAGE_INTERVAL` changes a stream's
//! interval (−1 stops it, 0 restores the default).

/// `HEARTBEAT`.
pub const HEARTBEAT: u32 = 0;
/// `SYS_STATUS`.
pub const SYS_STATUS: u32 = 1;
/// `GPS_RAW_INT`.
pub const GPS_RAW_INT: u32 = 24;
/// `ATTITUDE`.
pub const ATTITUDE: u32 = 30;
/// `GLOBAL_POSITION_INT`.
pub const GLOBAL_POSITION_INT: u32 = 33;
/// `MISSION_CURRENT`.
pub const MISSION_CURRENT: u32 = 42;
/// `NAV_CONTROLLER_OUTPUT` (only sent in AUTO, GUIDED and RTL).
pub const NAV_CONTROLLER_OUTPUT: u32 = 62;
/// `VFR_HUD`.
pub const VFR_HUD: u32 = 74;
/// `AUTOPILOT_VERSION` (on request only).
pub const AUTOPILOT_VERSION: u32 = 148;
/// `HOME_POSITION`.
pub const HOME_POSITION: u32 = 242;

/// The streams and their default intervals, seconds.
pub const DEFAULTS: [(u32, f64); 9] = [
    (HEARTBEAT, 1.0),
    (SYS_STATUS, 1.0),
    (GPS_RAW_INT, 0.2),
    (ATTITUDE, 0.2),
    (GLOBAL_POSITION_INT, 0.2),
    (MISSION_CURRENT, 1.0),
    (NAV_CONTROLLER_OUTPUT, 0.5),
    (VFR_HUD, 0.5),
    (HOME_POSITION, 5.0),
];

#[derive(Debug, Clone, Copy)]
struct Stream {
    id: u32,
    interval_s: Option<f64>,
    next_s: f64,
}

/// The stream scheduler.
#[derive(Debug, Clone)]
pub struct Rates {
    streams: Vec<Stream>,
}

impl Default for Rates {
    fn default() -> Self {
        Self {
            streams: DEFAULTS
                .iter()
                .map(|&(id, i)| Stream {
                    id,
                    interval_s: Some(i),
                    next_s: 0.0,
                })
                .collect(),
        }
    }
}

impl Rates {
    /// True when `id` is a stream this vehicle can send.
    pub fn knows(&self, id: u32) -> bool {
        self.streams.iter().any(|s| s.id == id)
    }

    /// `SET_MESSAGE_INTERVAL`: `interval_us` −1 stops, 0 restores the default, else the
    /// interval in microseconds (at least 10 ms). False for a message that does not stream.
    pub fn set_interval(&mut self, id: u32, interval_us: f32, now_s: f64) -> bool {
        let Some(s) = self.streams.iter_mut().find(|s| s.id == id) else {
            return false;
        };
        if !interval_us.is_finite() {
            return false;
        }
        s.interval_s = if interval_us < 0.0 {
            None
        } else if interval_us == 0.0 {
            DEFAULTS.iter().find(|d| d.0 == id).map(|d| d.1)
        } else {
            Some((f64::from(interval_us) * 1e-6).max(0.01))
        };
        s.next_s = now_s;
        true
    }

    /// The interval of `id`, seconds (`None`: stopped or unknown).
    pub fn interval(&self, id: u32) -> Option<f64> {
        self.streams
            .iter()
            .find(|s| s.id == id)
            .and_then(|s| s.interval_s)
    }

    /// The streams due at `now_s`; each is then scheduled one interval on.
    pub fn due(&mut self, now_s: f64) -> Vec<u32> {
        let mut v = Vec::new();
        for s in &mut self.streams {
            if let Some(i) = s.interval_s
                && now_s >= s.next_s
            {
                v.push(s.id);
                // Never fall behind by more than one interval (a stalled loop does not burst).
                s.next_s = (s.next_s + i).max(now_s);
            }
        }
        v
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn intervals() {
        let mut r = Rates::default();
        assert!(r.due(0.0).contains(&HEARTBEAT));
        assert!(!r.due(0.5).contains(&HEARTBEAT));
        assert!(r.due(1.0).contains(&HEARTBEAT));
        assert!(r.set_interval(HEARTBEAT, -1.0, 1.0));
        assert!(!r.due(5.0).contains(&HEARTBEAT));
        assert!(r.set_interval(HEARTBEAT, 0.0, 5.0));
        assert_eq!(r.interval(HEARTBEAT), Some(1.0));
        assert!(!r.set_interval(9999, 1e6, 0.0));
    }
}
