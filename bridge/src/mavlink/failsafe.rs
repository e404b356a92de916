//! The failsafes' bookkeeping and geometry, without IO: which are active, how long a condition
//! has lasted (debounce), the record of every trigger and clear (the flight log's
//! `/vehicle/event` records of kind `failsafe`), and the geofence.
//!
//! The vehicle's failsafe methods, which decide and act on this record (mode changes,
//! STATUSTEXT, system_status CRITICAL), are in `vehicle/failsafes.rs`; the table of
//! failsafes, parameters, actions and recoveries is in `docs/run.md`, section "Failsafes".
//!
//! # The geofence
//!
//! [`Fence`] holds QGroundControl's `.plan` `geoFence` zones (inclusion and exclusion polygons
//! and circles) and [`Fence::clearance`] gives how far a point is from leaving the allowed area:
//! the smallest, over every zone (and the `FENCE_RADIUS` circle around home when set), of the
//! distance to the zone's boundary, positive on the allowed side (inside an inclusion zone,
//! outside an exclusion zone), negative on the other. Every inclusion zone must contain the
//! robot (their intersection is the allowed area, as ArduPilot's polygon fence).

use std::collections::VecDeque;

/// The failsafes.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Which {
    /// No ground station heartbeat for `FS_TIMEOUT`.
    Gcs,
    /// GPS lost, or below the required fix quality for `TL_FS_GPS_S`.
    Gps,
    /// Compass lost, alarmed or rejected by the filter's gate for `TL_FS_CMP_S`.
    Compass,
    /// The estimator diverged, or there is no estimate.
    Estimator,
    /// RoboteQ fault flags, unacknowledged commands, or the controller not answering.
    Motors,
    /// Battery below `BATT_LOW_VOLT` for `BATT_LOW_TIMER`.
    BatteryLow,
    /// Battery below `BATT_CRT_VOLT` for `BATT_LOW_TIMER`.
    BatteryCritical,
    /// The robot would cross the geofence.
    Fence,
}

/// Every failsafe, in [`Which::index`] order.
pub const ALL: [Which; 8] = [
    Which::Gcs,
    Which::Gps,
    Which::Compass,
    Which::Estimator,
    Which::Motors,
    Which::BatteryLow,
    Which::BatteryCritical,
    Which::Fence,
];

impl Which {
    /// The name in the flight log.
    pub fn name(self) -> &'static str {
        match self {
            Self::Gcs => "gcs",
            Self::Gps => "gps",
            Self::Compass => "compass",
            Self::Estimator => "estimator",
            Self::Motors => "motors",
            Self::BatteryLow => "battery_low",
            Self::BatteryCritical => "battery_critical",
            Self::Fence => "fence",
        }
    }

    fn index(self) -> usize {
        self as usize
    }
}

/// What a failsafe does (ArduPilot Rover's numbers for `FS_ACTION`, `BATT_FS_*_ACT` and
/// `FENCE_ACTION`: 0 nothing but the report, 1 RTL, 2 HOLD).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Action {
    /// 0: the report only (CRITICAL and the STATUSTEXT).
    Report,
    /// 1: return to launch.
    Rtl,
    /// 2: stop and hold.
    Hold,
}

impl Action {
    /// The action of a parameter's value (out of range: HOLD, the safe one).
    pub fn from_param(v: f32) -> Self {
        match v as i64 {
            0 => Self::Report,
            1 => Self::Rtl,
            _ => Self::Hold,
        }
    }

    /// The name in texts and the log.
    pub fn name(self) -> &'static str {
        match self {
            Self::Report => "report",
            Self::Rtl => "RTL",
            Self::Hold => "HOLD",
        }
    }
}

/// One trigger or clear of a failsafe.
#[derive(Debug, Clone, PartialEq)]
pub struct FailsafeEvent {
    /// Robot time, seconds.
    pub time_s: f64,
    /// The failsafe.
    pub which: Which,
    /// What was done (`HOLD`, `RTL`, `report`) or `cleared`.
    pub action: &'static str,
    /// The value that tripped it: seconds without a heartbeat or with a bad sensor, volts,
    /// metres of fence clearance, the fault flags (0 when there is none to give).
    pub value: f64,
    /// The STATUSTEXT sent.
    pub text: String,
}

/// How many events are kept for the recorder to read (older ones are dropped).
const KEPT: usize = 64;

/// The failsafes' state: which are active, their debounce timers and the event record.
#[derive(Debug, Clone, Default)]
pub struct Failsafes {
    active: [bool; ALL.len()],
    /// Whether the active failsafe changed the mode (not report-only).
    acted: [bool; ALL.len()],
    since: [Option<f64>; ALL.len()],
    events: VecDeque<(u64, FailsafeEvent)>,
    next_seq: u64,
    /// The RoboteQ driver's failure count last seen, and when it last went up.
    pub(super) motor_failures: Option<u64>,
    pub(super) motor_failed_at: Option<f64>,
    /// The mode to resume when the motor controller is back (AUTO or RTL only).
    pub(super) motor_resume: Option<super::mode::Mode>,
}

impl Failsafes {
    /// True while `w` is active.
    pub fn is_active(&self, w: Which) -> bool {
        self.active[w.index()]
    }

    /// True while any failsafe is active (HEARTBEAT system_status CRITICAL).
    pub fn any(&self) -> bool {
        self.active.iter().any(|&a| a)
    }

    /// The active failsafes.
    pub fn active(&self) -> Vec<Which> {
        ALL.into_iter().filter(|w| self.is_active(*w)).collect()
    }

    /// True while the condition of `w` is being timed (see [`Failsafes::lasted`]).
    pub(crate) fn present(&self, w: Which) -> bool {
        self.since[w.index()].is_some()
    }

    pub(crate) fn set(&mut self, w: Which, on: bool) {
        self.active[w.index()] = on;
        if !on {
            self.acted[w.index()] = false;
        }
    }

    /// True when `w`, active, changed the mode (its action was not report-only).
    pub(crate) fn acted(&self, w: Which) -> bool {
        self.acted[w.index()]
    }

    /// Notes that `w`'s action changed the mode (`true`), until it clears.
    pub(crate) fn mark_acted(&mut self, w: Which, acted: bool) {
        self.acted[w.index()] |= acted;
    }

    /// How long the condition of `w` has lasted at `t` (`None` when it is not present now);
    /// `bad` says whether it is present at `t`.
    pub(crate) fn lasted(&mut self, w: Which, bad: bool, t: f64) -> Option<f64> {
        let s = &mut self.since[w.index()];
        if !bad {
            *s = None;
            return None;
        }
        let from = *s.get_or_insert(t);
        Some(t - from)
    }

    pub(crate) fn record(&mut self, e: FailsafeEvent) {
        tracing::warn!(
            "failsafe {} {} ({}): {}",
            e.which.name(),
            e.action,
            e.value,
            e.text
        );
        if self.events.len() == KEPT {
            self.events.pop_front();
        }
        self.events.push_back((self.next_seq, e));
        self.next_seq += 1;
    }

    /// The events numbered `from` and later that are still kept, with their numbers.
    pub fn events_since(&self, from: u64) -> impl Iterator<Item = &(u64, FailsafeEvent)> {
        self.events.iter().filter(move |(n, _)| *n >= from)
    }

    /// The number the next event will get.
    pub fn next_seq(&self) -> u64 {
        self.next_seq
    }
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used)]
    use super::*;

    #[test]
    fn debounce_and_record() {
        let mut fs = Failsafes::default();
        assert_eq!(fs.lasted(Which::Gps, true, 1.0), Some(0.0));
        assert_eq!(fs.lasted(Which::Gps, true, 3.5), Some(2.5));
        assert_eq!(fs.lasted(Which::Gps, false, 4.0), None);
        assert_eq!(fs.lasted(Which::Gps, true, 5.0), Some(0.0));
        for i in 0..100 {
            fs.record(FailsafeEvent {
                time_s: f64::from(i),
                which: Which::Fence,
                action: "HOLD",
                value: 0.0,
                text: String::new(),
            });
        }
        assert_eq!(fs.next_seq(), 100);
        assert_eq!(fs.events_since(0).count(), KEPT);
        assert_eq!(fs.events_since(98).count(), 2);
        fs.set(Which::Motors, true);
        assert!(fs.any());
        assert_eq!(fs.active(), vec![Which::Motors]);
    }
}
