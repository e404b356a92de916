//! The failsafes' bookkeeping and geometry, without IO: which are active, how long a condition
//! has lasted (debounce), the record of every trigger and clear (the flight log's
//! `/vehicle/event` records of kind `failsafe`), and the geofence.
//!
//! The vehicle ([`super::vehicle::Vehicle`]) decides and acts (mode changes, STATUSTEXT,
//! system_status CRITICAL); the table of failsafes, parameters, actions and recoveries is in
//! `docs/run.md`, section "Failsafes".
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

use tramline_core::geo::{En, EnuFrame, LatLon};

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
    since: [Option<f64>; ALL.len()],
    events: VecDeque<(u64, FailsafeEvent)>,
    next_seq: u64,
    /// The RoboteQ driver's failure count last seen, and when it last went up.
    pub(super) motor_failures: Option<u64>,
    pub(super) motor_failed_at: Option<f64>,
    /// The mode to resume when the motor controller is back (AUTO or RTL only).
    pub(super) motor_resume: Option<super::vehicle::Mode>,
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
    pub(super) fn present(&self, w: Which) -> bool {
        self.since[w.index()].is_some()
    }

    pub(super) fn set(&mut self, w: Which, on: bool) {
        self.active[w.index()] = on;
    }

    /// How long the condition of `w` has lasted at `t` (`None` when it is not present now);
    /// `bad` says whether it is present at `t`.
    pub(super) fn lasted(&mut self, w: Which, bad: bool, t: f64) -> Option<f64> {
        let s = &mut self.since[w.index()];
        if !bad {
            *s = None;
            return None;
        }
        let from = *s.get_or_insert(t);
        Some(t - from)
    }

    pub(super) fn record(&mut self, e: FailsafeEvent) {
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

/// One zone of a geofence.
#[derive(Debug, Clone, PartialEq)]
pub enum Zone {
    /// A polygon (at least 3 vertices, not closed: the last vertex joins the first).
    Polygon {
        /// True: the robot must stay inside; false: it must stay out.
        inclusion: bool,
        /// The vertices.
        points: Vec<LatLon>,
    },
    /// A circle.
    Circle {
        /// True: the robot must stay inside; false: it must stay out.
        inclusion: bool,
        /// The centre.
        centre: LatLon,
        /// The radius, metres.
        radius_m: f64,
    },
}

/// A geofence: the zones of a `.plan`'s `geoFence`.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Fence {
    /// The zones.
    pub zones: Vec<Zone>,
}

/// Distance from the origin to the segment `a`–`b`, metres.
fn segment_distance(a: En, b: En) -> f64 {
    let (dx, dy) = (b.east_m - a.east_m, b.north_m - a.north_m);
    let len2 = dx * dx + dy * dy;
    let t = if len2 > 0.0 {
        (-(a.east_m * dx + a.north_m * dy) / len2).clamp(0.0, 1.0)
    } else {
        0.0
    };
    let (x, y) = (a.east_m + t * dx, a.north_m + t * dy);
    x.hypot(y)
}

/// True when the origin is inside the polygon `pts` (even-odd rule).
fn contains_origin(pts: &[En]) -> bool {
    let mut inside = false;
    let n = pts.len();
    for i in 0..n {
        let (a, b) = (pts[i], pts[(i + 1) % n]);
        if (a.north_m > 0.0) != (b.north_m > 0.0) {
            let x = a.east_m + (0.0 - a.north_m) * (b.east_m - a.east_m) / (b.north_m - a.north_m);
            if x > 0.0 {
                inside = !inside;
            }
        }
    }
    inside
}

impl Fence {
    /// True when there are no zones.
    pub fn is_empty(&self) -> bool {
        self.zones.is_empty()
    }

    /// How far `p` is from leaving the allowed area, metres (negative: outside it), over the
    /// zones and `extra` (e.g. the `FENCE_RADIUS` circle around home); `None` without any
    /// zone (or when `p` is not a valid position).
    pub fn clearance(&self, p: LatLon, extra: Option<&Zone>) -> Option<f64> {
        let frame = EnuFrame::new(p).ok()?;
        let mut best: Option<f64> = None;
        for z in self.zones.iter().chain(extra) {
            let c = match z {
                Zone::Polygon { inclusion, points } if points.len() >= 3 => {
                    let local: Vec<En> = points.iter().map(|q| frame.to_local(*q)).collect();
                    let n = local.len();
                    let d = (0..n)
                        .map(|i| segment_distance(local[i], local[(i + 1) % n]))
                        .fold(f64::INFINITY, f64::min);
                    let inside = contains_origin(&local);
                    if inside == *inclusion { d } else { -d }
                }
                Zone::Circle {
                    inclusion,
                    centre,
                    radius_m,
                } => {
                    let c = frame.to_local(*centre);
                    let r = c.east_m.hypot(c.north_m);
                    if *inclusion {
                        radius_m - r
                    } else {
                        r - radius_m
                    }
                }
                Zone::Polygon { .. } => continue,
            };
            if c.is_finite() {
                best = Some(best.map_or(c, |b: f64| b.min(c)));
            }
        }
        best
    }
}

/// How far ahead the fence looks, seconds of travel at the present speed: a control step, the
/// robot's stop and the estimate's lag, with room to spare.
pub const FENCE_LOOKAHEAD_S: f64 = 1.0;

/// True when driving from `now` (clearance, metres) to `predicted` (the clearance of the
/// point [`FENCE_LOOKAHEAD_S`] ahead) comes within `margin_m` of the boundary, or beyond it,
/// while getting closer to it. Moving away from the boundary (back inside) is never a breach.
pub fn breach(now: f64, predicted: f64, margin_m: f64) -> bool {
    predicted < margin_m && predicted < now - 1e-3
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used)]
    use super::*;

    fn square(frame: &EnuFrame, half: f64) -> Vec<LatLon> {
        [(-half, -half), (half, -half), (half, half), (-half, half)]
            .iter()
            .map(|&(e, n)| frame.to_geodetic(En::new(e, n)))
            .collect()
    }

    #[test]
    fn clearance_of_polygons_and_circles() {
        let home = LatLon::new(36.94, 30.84).unwrap();
        let f = EnuFrame::new(home).unwrap();
        let fence = Fence {
            zones: vec![Zone::Polygon {
                inclusion: true,
                points: square(&f, 10.0),
            }],
        };
        let at = |e: f64, n: f64| f.to_geodetic(En::new(e, n));
        let c = fence.clearance(at(0.0, 0.0), None).unwrap();
        assert!((c - 10.0).abs() < 0.01, "{c}");
        let c = fence.clearance(at(7.0, 0.0), None).unwrap();
        assert!((c - 3.0).abs() < 0.01, "{c}");
        let c = fence.clearance(at(0.0, 12.5), None).unwrap();
        assert!((c + 2.5).abs() < 0.01, "{c}");
        // An exclusion circle of 2 m at (5, 0): 1 m away from it at (2, 0).
        let hole = Zone::Circle {
            inclusion: false,
            centre: at(5.0, 0.0),
            radius_m: 2.0,
        };
        let c = fence.clearance(at(2.0, 0.0), Some(&hole)).unwrap();
        assert!((c - 1.0).abs() < 0.01, "{c}");
        let c = fence.clearance(at(5.0, 0.0), Some(&hole)).unwrap();
        assert!((c + 2.0).abs() < 0.01, "{c}");
        assert!(Fence::default().clearance(home, None).is_none());
    }

    #[test]
    fn breach_only_when_closing_in() {
        assert!(breach(3.0, 1.5, 2.0));
        assert!(breach(1.0, -0.5, 2.0));
        // Going back in from outside, or along the edge: no breach.
        assert!(!breach(-1.0, -0.2, 2.0));
        assert!(!breach(1.0, 1.0, 2.0));
        assert!(!breach(5.0, 4.0, 2.0));
    }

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
