//! Executing the stored mission in AUTO, one control step at a time.
//!
//! Item 0 is home and is not executed. Navigation items become legs of the core autopilot:
//! the first from where the robot is, each next one from the previous target, so the robot
//! drives the straight line between consecutive waypoints as in the paper. Executed:
//!
//! | command | what |
//! |---|---|
//! | `NAV_WAYPOINT` (16) | drive to the point; param1 = hold there, seconds |
//! | `NAV_RETURN_TO_LAUNCH` (20) | drive to home |
//! | `DO_CHANGE_SPEED` (178) | param2 = cruise speed, m/s (−2 or 0: back to WP_SPEED) |
//! | `DO_SET_HOME` (179) | param1 = 1: here; else the item's position |
//! | `CONDITION_DELAY` (112) | wait param1 seconds |
//!
//! Anything else is skipped with a STATUSTEXT. Waiting times run on the simulated clock.
//!
//! Where the robot must stop — the last waypoint, or one with a hold — it slows down over the
//! last `approach_m` (parameter `TL_APPROACH`) in proportion to the distance left, down to
//! [`MIN_APPROACH_SPEED_MPS`], so the motors' lag does not carry it past the waypoint radius.
//! There it also aims for the point itself: it counts as reached at half the radius, so that
//! it comes to rest well within WP_RADIUS rather than on its edge. (The core's guidance drives
//! at cruise speed to the arrival radius and stops there.)

use tramline_core::autopilot::{Autopilot, AutopilotOutput, AutopilotState, WheelCommand};
use tramline_core::geo::LatLon;
use tramline_core::mission::{Leg, Mission};

use super::mission::Item;

/// `MAV_CMD_NAV_WAYPOINT`.
pub const NAV_WAYPOINT: u16 = 16;
/// `MAV_CMD_NAV_RETURN_TO_LAUNCH`.
pub const NAV_RETURN_TO_LAUNCH: u16 = 20;
/// `MAV_CMD_CONDITION_DELAY`.
pub const CONDITION_DELAY: u16 = 112;
/// `MAV_CMD_DO_CHANGE_SPEED`.
pub const DO_CHANGE_SPEED: u16 = 178;
/// `MAV_CMD_DO_SET_HOME`.
pub const DO_SET_HOME: u16 = 179;

/// The slowest speed of the final approach, m/s.
pub const MIN_APPROACH_SPEED_MPS: f64 = 0.15;

/// Something the ground station should hear about.
#[derive(Debug, Clone, PartialEq)]
pub enum Event {
    /// Item `seq` was reached (MISSION_ITEM_REACHED, "Reached waypoint #seq").
    Reached(u16),
    /// The last item is done.
    Complete,
    /// A message for the operator.
    Text(String),
    /// Home moved.
    HomeChanged,
}

#[derive(Debug, Clone, Copy, PartialEq)]
enum State {
    /// Take the current item next step.
    Next,
    /// Driving to the target of item `seq` (the leg was set after the previous step, so the
    /// autopilot's output is always for this leg).
    Nav {
        seq: u16,
        target: LatLon,
        hold_s: f64,
        stop_there: bool,
    },
    /// Waiting at a waypoint or for a delay, until this simulated time.
    Wait { until_s: f64 },
    /// The mission is done.
    Complete,
}

/// The executor: which item is current and what it is doing.
#[derive(Debug, Clone)]
pub struct Executor {
    current: u16,
    state: State,
    /// Where the next leg starts (the previous target); `None`: from the robot's estimate.
    from: Option<LatLon>,
    started: bool,
    /// The speed set by DO_CHANGE_SPEED (`None`: WP_SPEED).
    speed: Option<f64>,
    /// Slow down over this distance before a waypoint where the robot stops, m (0: never).
    pub approach_m: f64,
}

impl Default for Executor {
    fn default() -> Self {
        Self {
            current: 1,
            state: State::Next,
            from: None,
            started: false,
            speed: None,
            approach_m: 1.5,
        }
    }
}

/// A leg from `from` to `to`, or `None` when they are closer than the shortest leg.
pub fn leg(from: LatLon, to: LatLon) -> Option<Mission> {
    Mission::from_legs(vec![Leg {
        from,
        to,
        line: Some(1),
    }])
    .ok()
}

/// Scales the autopilot's arrival radius by `factor` (keeping everything else).
fn set_radius_factor(ap: &mut Autopilot, factor: f64) {
    let mut c = *ap.config();
    c.guidance = c
        .guidance
        .with_arrival_radius(c.guidance.arrival_radius_m() * factor);
    let _ = ap.set_config(c);
}

impl Executor {
    /// The current item.
    pub fn current(&self) -> u16 {
        self.current
    }

    /// True once the last item is done.
    pub fn complete(&self) -> bool {
        self.state == State::Complete
    }

    /// True once AUTO has run this mission.
    pub fn started(&self) -> bool {
        self.started
    }

    /// Starts over at item 1 (a new mission).
    pub fn reset(&mut self) {
        *self = Self {
            approach_m: self.approach_m,
            ..Self::default()
        };
    }

    /// Makes `seq` current (MISSION_SET_CURRENT); the leg to it starts from the robot.
    pub fn set_current(&mut self, seq: u16) {
        self.current = seq.max(1);
        self.state = State::Next;
        self.from = None;
    }

    /// Entering AUTO: a completed mission starts again, else the current item resumes from
    /// where the robot is.
    pub fn resume(&mut self) {
        if self.state == State::Complete {
            self.current = 1;
        }
        self.state = State::Next;
        self.from = None;
        self.started = true;
    }

    /// The target of the current navigation item, if one is being driven to.
    pub fn target(&self) -> Option<LatLon> {
        match self.state {
            State::Nav { target, .. } => Some(target),
            _ => None,
        }
    }

    /// One control step in AUTO: `out` is what the autopilot's step returned for the leg set
    /// so far. Returns the wheel command; `events` gets what happened.
    #[allow(clippy::too_many_arguments)]
    pub fn step(
        &mut self,
        items: &[Item],
        ap: &mut Autopilot,
        out: &AutopilotOutput,
        now_s: f64,
        estimate: Option<LatLon>,
        home: &mut LatLon,
        events: &mut Vec<Event>,
    ) -> WheelCommand {
        // Bounded: each pass moves to the next item or returns.
        for _ in 0..=items.len() + 1 {
            match self.state {
                State::Complete => return WheelCommand::STOP,
                State::Wait { until_s } => {
                    if now_s < until_s {
                        return WheelCommand::STOP;
                    }
                    self.current = self.current.saturating_add(1);
                    self.state = State::Next;
                }
                State::Nav {
                    seq,
                    target,
                    hold_s,
                    stop_there,
                } => {
                    if matches!(out.state, AutopilotState::Arrived | AutopilotState::Done) {
                        let _ = ap.set_speed(self.speed);
                        if stop_there {
                            set_radius_factor(ap, 2.0);
                        }
                        self.reached(seq, target, hold_s, now_s, events);
                        continue;
                    }
                    if stop_there
                        && self.approach_m > 0.0
                        && let Some(t) = out.tracking
                    {
                        let cruise = self
                            .speed
                            .unwrap_or(ap.config().guidance.cruise_speed_mps());
                        let v = (cruise * t.distance_to_target_m / self.approach_m)
                            .clamp(MIN_APPROACH_SPEED_MPS.min(cruise), cruise);
                        let _ = ap.set_speed(Some(v));
                    }
                    return out.wheels;
                }
                State::Next => {
                    let Some(item) = items.get(usize::from(self.current)) else {
                        self.state = State::Complete;
                        events.push(Event::Complete);
                        return WheelCommand::STOP;
                    };
                    let seq = self.current;
                    match item.command {
                        NAV_WAYPOINT | NAV_RETURN_TO_LAUNCH => {
                            let target = if item.command == NAV_RETURN_TO_LAUNCH {
                                *home
                            } else {
                                match item.lat_lon().and_then(|(a, b)| LatLon::new(a, b).ok()) {
                                    Some(p) => p,
                                    None => {
                                        events.push(Event::Text(format!(
                                            "Skipping item #{seq}: no position"
                                        )));
                                        self.current += 1;
                                        continue;
                                    }
                                }
                            };
                            let hold_s = if item.command == NAV_WAYPOINT {
                                f64::from(item.params[0]).max(0.0)
                            } else {
                                0.0
                            };
                            let hold_s = if hold_s.is_finite() { hold_s } else { 0.0 };
                            let Some(from) = self.from.or(estimate) else {
                                // No position yet: wait for one.
                                return WheelCommand::STOP;
                            };
                            match leg(from, target) {
                                Some(m) => {
                                    ap.set_mission(m);
                                    let last_nav =
                                        !items.iter().skip(usize::from(seq) + 1).any(Item::is_nav);
                                    self.state = State::Nav {
                                        seq,
                                        target,
                                        hold_s,
                                        stop_there: hold_s > 0.0 || last_nav,
                                    };
                                    if hold_s > 0.0 || last_nav {
                                        set_radius_factor(ap, 0.5);
                                    }
                                    return WheelCommand::STOP;
                                }
                                None => {
                                    // Already there.
                                    self.reached(seq, target, hold_s, now_s, events);
                                }
                            }
                        }
                        DO_CHANGE_SPEED => {
                            let v = f64::from(item.params[1]);
                            let speed = if v > 0.0 && v.is_finite() {
                                Some(v)
                            } else {
                                None
                            };
                            if ap.set_speed(speed).is_err() {
                                events.push(Event::Text(format!(
                                    "Item #{seq}: speed {v} m/s refused"
                                )));
                            } else {
                                self.speed = speed;
                            }
                            self.current += 1;
                        }
                        DO_SET_HOME => {
                            let p = if item.params[0] >= 1.0 {
                                estimate
                            } else {
                                item.lat_lon().and_then(|(a, b)| LatLon::new(a, b).ok())
                            };
                            if let Some(p) = p {
                                *home = p;
                                events.push(Event::HomeChanged);
                            }
                            self.current += 1;
                        }
                        CONDITION_DELAY => {
                            let d = f64::from(item.params[0]);
                            let d = if d.is_finite() { d.max(0.0) } else { 0.0 };
                            self.state = State::Wait { until_s: now_s + d };
                            // The delay's item advances when the wait ends.
                            return WheelCommand::STOP;
                        }
                        other => {
                            events.push(Event::Text(format!(
                                "Skipping item #{seq}: command {other} not supported"
                            )));
                            self.current += 1;
                        }
                    }
                }
            }
        }
        WheelCommand::STOP
    }

    fn reached(
        &mut self,
        seq: u16,
        target: LatLon,
        hold_s: f64,
        now_s: f64,
        events: &mut Vec<Event>,
    ) {
        events.push(Event::Reached(seq));
        self.from = Some(target);
        if hold_s > 0.0 {
            self.state = State::Wait {
                until_s: now_s + hold_s,
            };
        } else {
            self.current = self.current.saturating_add(1);
            self.state = State::Next;
        }
    }
}
