//! Missions: waypoints, the legs between them, the sequencer, and the paper's field pattern.
//!
//! A mission is a list of legs, each a straight line from one waypoint to the next. The
//! sequencer walks them: idle → rotate → drive → arrived → (next leg: rotate …) → done. The
//! paper's trial (Section 2.4) drove 18 parallel lines about 30 m long and 0.70 m apart;
//! [`FieldPattern`] generates that serpentine, with the hop between line ends as a leg of its
//! own (not counted as a line).
//!
//! [`item`] has the mission items ground stations store (MAVLink's `MISSION_ITEM_INT` without the
//! wire); [`FieldPattern::items`] writes the field as such items, the form every face drives it
//! in (`tramline mission field`, `tramline sim`, the FMU's `mission_file`).

pub mod item;

use serde::{Deserialize, Serialize};
use thiserror::Error;

use crate::error::{InvalidValue, in_range, positive};
use crate::geo::{En, EnuFrame, GeoError, LatLon, distance_m};

/// Legs shorter than this are refused as zero-length, metres.
pub const MIN_LEG_LENGTH_M: f64 = 0.01;

/// Why a mission cannot be built.
#[derive(Debug, Clone, Copy, PartialEq, Error)]
pub enum MissionError {
    /// A number was NaN, infinite or out of range.
    #[error(transparent)]
    Invalid(#[from] InvalidValue),
    /// A waypoint was not a valid position.
    #[error("waypoint {index}: {source}")]
    BadWaypoint {
        /// Index of the waypoint (0-based).
        index: usize,
        /// What was wrong with it.
        source: GeoError,
    },
    /// Fewer than two waypoints: no leg to drive.
    #[error("a mission needs at least 2 waypoints, got {0}")]
    TooFewWaypoints(usize),
    /// Two consecutive waypoints at the same place.
    #[error("waypoints {index} and {next} are {length_m:.4} m apart: a leg must be at least {min} m long", next = index + 1, min = MIN_LEG_LENGTH_M)]
    ZeroLengthLeg {
        /// Index of the first waypoint of the leg.
        index: usize,
        /// The leg's length, metres.
        length_m: f64,
    },
    /// A leg index past the end of the mission.
    #[error("leg {index} does not exist: the mission has {count} legs")]
    NoSuchLeg {
        /// The index asked for.
        index: usize,
        /// How many legs there are.
        count: usize,
    },
}

/// One straight leg of a mission.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Leg {
    /// Where the leg starts.
    pub from: LatLon,
    /// The target point.
    pub to: LatLon,
    /// The line number (1-based) for the statistics, or `None` for a transit (the hop between
    /// lines of a field pattern).
    pub line: Option<u32>,
}

/// A validated mission: at least one leg, every leg at least [`MIN_LEG_LENGTH_M`] long.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Mission {
    legs: Vec<Leg>,
}

impl Mission {
    /// Legs between consecutive waypoints, each numbered as a line (1, 2, …).
    ///
    /// ```
    /// use tramline_core::geo::LatLon;
    /// use tramline_core::mission::Mission;
    /// let a = LatLon::new(36.94, 30.84).unwrap();
    /// let b = LatLon::new(36.9403, 30.84).unwrap();
    /// let m = Mission::from_waypoints(&[a, b]).unwrap();
    /// assert_eq!(m.legs().len(), 1);
    /// assert!(Mission::from_waypoints(&[a, a]).is_err()); // zero-length leg
    /// ```
    pub fn from_waypoints(waypoints: &[LatLon]) -> Result<Self, MissionError> {
        let legs = waypoints
            .windows(2)
            .enumerate()
            .map(|(i, w)| Leg {
                from: w[0],
                to: w[1],
                line: u32::try_from(i + 1).ok(),
            })
            .collect();
        Self::from_legs(legs).map_err(|e| match e {
            MissionError::TooFewWaypoints(_) => MissionError::TooFewWaypoints(waypoints.len()),
            other => other,
        })
    }

    /// A mission of the given legs, checked: positions valid, each leg long enough. Legs need
    /// not join (a mission may jump), but every face here builds joined ones.
    pub fn from_legs(legs: Vec<Leg>) -> Result<Self, MissionError> {
        if legs.is_empty() {
            return Err(MissionError::TooFewWaypoints(legs.len()));
        }
        let frame = EnuFrame::new(
            legs[0]
                .from
                .validate()
                .map_err(|source| MissionError::BadWaypoint { index: 0, source })?,
        )
        .map_err(|source| MissionError::BadWaypoint { index: 0, source })?;
        for (i, leg) in legs.iter().enumerate() {
            leg.from
                .validate()
                .map_err(|source| MissionError::BadWaypoint { index: i, source })?;
            leg.to
                .validate()
                .map_err(|source| MissionError::BadWaypoint {
                    index: i + 1,
                    source,
                })?;
            let length_m = distance_m(frame.to_local(leg.from), frame.to_local(leg.to));
            if length_m < MIN_LEG_LENGTH_M {
                return Err(MissionError::ZeroLengthLeg { index: i, length_m });
            }
        }
        Ok(Self { legs })
    }

    /// A mission of no legs (an autopilot that has not been given one yet).
    pub(crate) fn empty() -> Self {
        Self { legs: Vec::new() }
    }

    /// The legs, in order.
    pub fn legs(&self) -> &[Leg] {
        &self.legs
    }

    /// The leg at `index`.
    pub fn leg(&self, index: usize) -> Result<&Leg, MissionError> {
        self.legs.get(index).ok_or(MissionError::NoSuchLeg {
            index,
            count: self.legs.len(),
        })
    }

    /// Where the mission starts.
    pub fn start(&self) -> LatLon {
        // from_legs guarantees at least one leg.
        self.legs.first().map_or(
            LatLon {
                lat_deg: 0.0,
                lon_deg: 0.0,
            },
            |l| l.from,
        )
    }

    /// The waypoints: the first leg's start, then every leg's end.
    pub fn waypoints(&self) -> Vec<LatLon> {
        core::iter::once(self.start())
            .chain(self.legs.iter().map(|l| l.to))
            .collect()
    }

    /// How many legs are numbered lines.
    pub fn line_count(&self) -> usize {
        self.legs.iter().filter(|l| l.line.is_some()).count()
    }
}

/// Which side of the first line the following lines lie on.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Side {
    /// To the right of the first line's direction (clockwise).
    #[default]
    Right,
    /// To the left.
    Left,
}

/// The paper's field pattern: `lines` parallel lines of `length_m`, `spacing_m` apart, the
/// first from `start` along `bearing_deg`, driven serpentine.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct FieldPattern {
    /// Start of the first line.
    pub start: LatLon,
    /// True bearing of the first line, degrees clockwise from north.
    pub bearing_deg: f64,
    /// Number of lines (the paper: 18).
    pub lines: u32,
    /// Length of each line, metres (the paper: about 30 m).
    pub length_m: f64,
    /// Distance between neighbouring lines, metres (the paper: about 0.70 m).
    pub spacing_m: f64,
    /// The side the next lines lie on.
    pub side: Side,
}

impl FieldPattern {
    /// The paper's trial: 18 lines of 30 m, 0.70 m apart, heading north from `start`.
    pub fn paper(start: LatLon) -> Self {
        Self {
            start,
            bearing_deg: 0.0,
            lines: 18,
            length_m: 30.0,
            spacing_m: 0.70,
            side: Side::Right,
        }
    }

    /// The start and end of every line, in driving order (serpentine).
    pub fn line_ends(&self) -> Result<Vec<(LatLon, LatLon)>, MissionError> {
        let start = self
            .start
            .validate()
            .map_err(|source| MissionError::BadWaypoint { index: 0, source })?;
        in_range("bearing_deg", self.bearing_deg, -360.0, 360.0)?;
        in_range("lines", f64::from(self.lines), 1.0, 10_000.0)?;
        positive("length_m", self.length_m)?;
        in_range("spacing_m", self.spacing_m, MIN_LEG_LENGTH_M, 1.0e4)?;
        if self.length_m < MIN_LEG_LENGTH_M {
            return Err(MissionError::ZeroLengthLeg {
                index: 0,
                length_m: self.length_m,
            });
        }
        let frame = EnuFrame::new(start)
            .map_err(|source| MissionError::BadWaypoint { index: 0, source })?;
        let across = match self.side {
            Side::Right => self.bearing_deg + 90.0,
            Side::Left => self.bearing_deg - 90.0,
        };
        let mut ends = Vec::with_capacity(self.lines as usize);
        for k in 0..self.lines {
            let a = En::default().offset(across, f64::from(k) * self.spacing_m);
            let b = a.offset(self.bearing_deg, self.length_m);
            let (s, e) = if k % 2 == 0 { (a, b) } else { (b, a) };
            ends.push((frame.to_geodetic(s), frame.to_geodetic(e)));
        }
        Ok(ends)
    }

    /// The mission: line 1, hop, line 2, hop, …; lines numbered 1.., hops `None`.
    ///
    /// ```
    /// use tramline_core::geo::LatLon;
    /// use tramline_core::mission::FieldPattern;
    /// let m = FieldPattern::paper(LatLon::new(36.94, 30.84).unwrap()).mission().unwrap();
    /// assert_eq!(m.legs().len(), 18 + 17);
    /// assert_eq!(m.line_count(), 18);
    /// ```
    pub fn mission(&self) -> Result<Mission, MissionError> {
        let ends = self.line_ends()?;
        let mut legs = Vec::with_capacity(ends.len() * 2);
        for (k, &(s, e)) in ends.iter().enumerate() {
            if let Some(&(_, prev_end)) = k.checked_sub(1).and_then(|j| ends.get(j)) {
                legs.push(Leg {
                    from: prev_end,
                    to: s,
                    line: None,
                });
            }
            legs.push(Leg {
                from: s,
                to: e,
                line: u32::try_from(k + 1).ok(),
            });
        }
        Mission::from_legs(legs)
    }

    /// The field as mission items: item 0 home at the first line's start, then a
    /// `NAV_WAYPOINT` at every line end in driving order (the first line's start included, so
    /// a robot parked elsewhere drives to it first). The waypoints are carried as items carry
    /// them, to 1e-7°.
    ///
    /// ```
    /// use tramline_core::geo::LatLon;
    /// use tramline_core::mission::FieldPattern;
    /// let items = FieldPattern::paper(LatLon::new(36.94, 30.84).unwrap()).items().unwrap();
    /// assert_eq!(items.len(), 1 + 2 * 18);
    /// ```
    pub fn items(&self) -> Result<Vec<item::Item>, MissionError> {
        let pts: Vec<(f64, f64)> = self
            .mission()?
            .waypoints()
            .iter()
            .map(|p| (p.lat_deg, p.lon_deg))
            .collect();
        Ok(item::waypoint_items(
            (self.start.lat_deg, self.start.lon_deg),
            &pts,
        ))
    }
}

/// Where the sequencer is.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum SequencerState {
    /// Not started (waiting for a position and heading).
    Idle,
    /// Turning in place to face the current leg's target.
    Rotate,
    /// Driving the current leg.
    Drive,
    /// The current leg's target was reached this step; the next step starts the next leg.
    Arrived,
    /// Every leg is done.
    Done,
}

impl SequencerState {
    /// The number used by the FMU's `state` output and the flight log (fault is 5, set by the
    /// autopilot).
    pub fn code(self) -> i32 {
        match self {
            Self::Idle => 0,
            Self::Rotate => 1,
            Self::Drive => 2,
            Self::Arrived => 3,
            Self::Done => 4,
        }
    }
}

/// Walks a mission leg by leg.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Sequencer {
    leg: usize,
    legs: usize,
    state: SequencerState,
}

impl Sequencer {
    /// A sequencer for `legs` legs, idle at leg 0.
    pub fn new(legs: usize) -> Self {
        Self {
            leg: 0,
            legs,
            state: if legs == 0 {
                SequencerState::Done
            } else {
                SequencerState::Idle
            },
        }
    }

    /// The current leg's index.
    pub fn leg(&self) -> usize {
        self.leg
    }

    /// Where the sequencer is.
    pub fn state(&self) -> SequencerState {
        self.state
    }

    /// Starts the current leg (idle → rotate). Has no effect unless idle.
    pub fn start(&mut self) {
        if self.state == SequencerState::Idle {
            self.state = SequencerState::Rotate;
        }
    }

    /// The in-place turn is done: rotate → drive.
    pub fn facing(&mut self) {
        if self.state == SequencerState::Rotate {
            self.state = SequencerState::Drive;
        }
    }

    /// The target fell behind while driving: drive → rotate.
    pub fn reorient(&mut self) {
        if self.state == SequencerState::Drive {
            self.state = SequencerState::Rotate;
        }
    }

    /// The current target is reached: → arrived.
    pub fn arrived(&mut self) {
        if matches!(self.state, SequencerState::Rotate | SequencerState::Drive) {
            self.state = SequencerState::Arrived;
        }
    }

    /// After an arrival, moves to the next leg (rotate) or to done. Returns true when a new
    /// leg started.
    pub fn advance(&mut self) -> bool {
        if self.state != SequencerState::Arrived {
            return false;
        }
        if self.leg + 1 < self.legs {
            self.leg += 1;
            self.state = SequencerState::Rotate;
            true
        } else {
            self.state = SequencerState::Done;
            false
        }
    }

    /// Jumps to leg `index` and starts it (MISSION_SET_CURRENT).
    pub fn set_leg(&mut self, index: usize) -> Result<(), MissionError> {
        if index >= self.legs {
            return Err(MissionError::NoSuchLeg {
                index,
                count: self.legs,
            });
        }
        self.leg = index;
        self.state = SequencerState::Rotate;
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::geo::azimuth_deg;

    fn home() -> LatLon {
        LatLon::new(36.94, 30.84).unwrap()
    }

    #[test]
    fn bad_missions_are_refused_by_name() {
        assert_eq!(
            Mission::from_waypoints(&[home()]),
            Err(MissionError::TooFewWaypoints(1))
        );
        assert_eq!(
            Mission::from_waypoints(&[]),
            Err(MissionError::TooFewWaypoints(0))
        );
        let e = Mission::from_waypoints(&[home(), home()]).unwrap_err();
        assert!(
            matches!(e, MissionError::ZeroLengthLeg { index: 0, .. }),
            "{e}"
        );
        assert!(e.to_string().contains("waypoints 0 and 1"), "{e}");
        let bad = LatLon {
            lat_deg: 91.0,
            lon_deg: 30.0,
        };
        let e = Mission::from_waypoints(&[home(), bad]).unwrap_err();
        assert!(
            e.to_string().contains("waypoint 1") && e.to_string().contains("91"),
            "{e}"
        );
        let p = FieldPattern {
            spacing_m: f64::NAN,
            ..FieldPattern::paper(home())
        };
        assert!(p.mission().unwrap_err().to_string().contains("spacing_m"));
        let p = FieldPattern {
            lines: 0,
            ..FieldPattern::paper(home())
        };
        assert!(p.mission().unwrap_err().to_string().contains("lines"));
    }

    #[test]
    fn field_pattern_geometry() {
        let p = FieldPattern {
            lines: 3,
            bearing_deg: 30.0,
            ..FieldPattern::paper(home())
        };
        let m = p.mission().unwrap();
        let frame = EnuFrame::new(home()).unwrap();
        let legs: Vec<(En, En, Option<u32>)> = m
            .legs()
            .iter()
            .map(|l| (frame.to_local(l.from), frame.to_local(l.to), l.line))
            .collect();
        assert_eq!(legs.len(), 5);
        let lines: Vec<_> = legs.iter().map(|l| l.2).collect();
        assert_eq!(lines, [Some(1), None, Some(2), None, Some(3)]);
        for (k, (a, b, line)) in legs.iter().enumerate() {
            let len = distance_m(*a, *b);
            let az = azimuth_deg(*a, *b);
            match line {
                Some(n) => {
                    assert!((len - 30.0).abs() < 1e-6, "leg {k}: {len}");
                    let want = if n % 2 == 1 { 30.0 } else { 210.0 };
                    assert!((az - want).abs() < 1e-6, "leg {k}: {az}");
                }
                None => {
                    assert!((len - 0.70).abs() < 1e-6, "hop {k}: {len}");
                    assert!((az - 120.0).abs() < 1e-5, "hop {k}: {az}"); // to the right
                }
            }
            if let Some(next) = legs.get(k + 1) {
                assert!(distance_m(*b, next.0) < 1e-9, "legs join");
            }
        }
    }

    #[test]
    fn sequencer_walks_idle_rotate_drive_arrived_next_done() {
        let mut s = Sequencer::new(2);
        assert_eq!(s.state(), SequencerState::Idle);
        s.facing(); // ignored while idle
        assert_eq!(s.state(), SequencerState::Idle);
        s.start();
        assert_eq!(s.state(), SequencerState::Rotate);
        s.facing();
        assert_eq!(s.state(), SequencerState::Drive);
        s.arrived();
        assert_eq!(s.state(), SequencerState::Arrived);
        assert!(s.advance());
        assert_eq!((s.leg(), s.state()), (1, SequencerState::Rotate));
        s.arrived();
        assert!(!s.advance());
        assert_eq!(s.state(), SequencerState::Done);
        assert!(s.set_leg(2).is_err());
        s.set_leg(0).unwrap();
        assert_eq!((s.leg(), s.state()), (0, SequencerState::Rotate));
        assert_eq!(Sequencer::new(0).state(), SequencerState::Done);
    }
}
