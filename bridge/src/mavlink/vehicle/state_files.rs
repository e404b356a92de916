//! The vehicle's state files: where the stored mission (`mission.plan`, with the geofence) and
//! the vehicle's state (`vehicle.state`: the current item, completion, a moved home) are kept,
//! what the state file was last written with, and whether writes are handed to the caller.
//! Changes become [`Save`] effects; in `tramline run` the persistence thread performs them
//! ([`crate::saver`]) and sends what they promised once they are durable, so that the control
//! task never writes a file. Without [`StateFiles::defer`] (tests, tools) a save is written at
//! once; [`StateFiles::load_state`] reads the state file at start.

use std::path::PathBuf;

use thiserror::Error;
use tramline_core::fence::Fence;
use tramline_core::geo::{GeoError, LatLon};

use super::super::dialect::MavSeverity;
use super::super::mission::Item;
use super::super::{Out, plan, statustext};

/// A state file to write, atomically and fsynced ([`crate::persist::save`]), and what to send
/// once it is durable: "acknowledged means durable" (a PARAM_SET's PARAM_VALUE, an upload's
/// MISSION_ACK go out only after the write). With deferred saves
/// ([`super::Vehicle::defer_saves`]) the run loop hands these to the persistence thread and
/// sends `then` (or `failed`) when it reports; else the vehicle writes at once.
#[derive(Debug, Clone)]
pub struct Save {
    /// The file.
    pub path: std::path::PathBuf,
    /// Its check line's format.
    pub format: crate::persist::Format,
    /// The body to write; `None` removes the file.
    pub body: Option<String>,
    /// Sent once the write is durable.
    pub then: Vec<Out>,
    /// Sent instead when the write failed (the acknowledgement says so).
    pub failed: Vec<Out>,
    /// What the file holds, for the log line of a failure ("parameters", "mission", …).
    pub what: &'static str,
}

impl Save {
    /// Performs the save now; returns the messages to send (`then`, or `failed` after logging
    /// the error).
    pub fn perform(self) -> Vec<Out> {
        match self.write() {
            Ok(()) => self.then,
            Err(e) => {
                tracing::error!("saving the {} to {}: {e}", self.what, self.path.display());
                self.failed
            }
        }
    }

    /// The write alone.
    ///
    /// # Errors
    ///
    /// The I/O error; the old file is intact.
    pub fn write(&self) -> std::io::Result<()> {
        match &self.body {
            Some(b) => crate::persist::save(&self.path, self.format, b),
            None => match std::fs::remove_file(&self.path) {
                Err(e) if e.kind() != std::io::ErrorKind::NotFound => Err(e),
                _ => Ok(()),
            },
        }
    }
}

/// The state files and their writes.
#[derive(Debug, Default)]
pub struct StateFiles {
    /// Where the stored mission is kept (written on every change).
    mission: Option<PathBuf>,
    /// Where the current item and a moved home are kept (written when they change).
    state: Option<PathBuf>,
    /// What the state file was last written with.
    saved: Option<StateKey>,
    /// Saves handed to the caller instead of written here; `None`: written at once.
    deferred: Option<Vec<Save>>,
}

impl StateFiles {
    /// Keeps the stored mission in `path`.
    pub fn set_mission_file(&mut self, path: PathBuf) {
        self.mission = Some(path);
    }

    /// Keeps the vehicle's state in `path`.
    pub fn set_state_file(&mut self, path: PathBuf) {
        self.state = Some(path);
    }

    /// Hands the writes to the caller ([`StateFiles::take`]) from now on.
    pub fn defer(&mut self) {
        self.deferred.get_or_insert_with(Vec::new);
    }

    /// The saves waiting for the caller, in order (empty unless [`StateFiles::defer`]).
    pub fn take(&mut self) -> Vec<Save> {
        self.deferred
            .as_mut()
            .map(std::mem::take)
            .unwrap_or_default()
    }

    /// A save: deferred, or performed now with its messages into `out`.
    pub fn save(&mut self, s: Save, out: &mut Vec<Out>) {
        match self.deferred.as_mut() {
            Some(q) => q.push(s),
            None => out.extend(s.perform()),
        }
    }

    /// The save of the stored mission and fence: their `.plan` (a fence without a mission is
    /// kept in a plan of `home` alone), or the file's removal when both are empty; `None`
    /// without a mission file.
    pub fn mission_save(&self, items: &[Item], fence: &Fence, home: LatLon) -> Option<Save> {
        let path = self.mission.clone()?;
        let body = if items.is_empty() && fence.is_empty() {
            None
        } else {
            let home_only;
            let items = if items.is_empty() {
                home_only =
                    tramline_core::mission::item::waypoint_items((home.lat_deg, home.lon_deg), &[]);
                &home_only[..]
            } else {
                items
            };
            Some(plan::to_plan_with_fence(items, fence))
        };
        Some(Save {
            path,
            format: crate::persist::Format::Json,
            body,
            then: Vec::new(),
            failed: Vec::new(),
            what: "mission",
        })
    }

    /// The save of the state file when `key` differs from what it was last written with (a
    /// failure is reported once per change, and tried again on the next change).
    pub fn state_if_changed(&mut self, key: StateKey, items: &[Item]) -> Option<Save> {
        let path = self.state.clone()?;
        if self.saved.as_ref() == Some(&key) {
            return None;
        }
        let body = state_text(&key, &mission_id(items));
        self.saved = Some(key);
        Some(Save {
            path,
            format: crate::persist::Format::Lines,
            body: Some(body),
            then: Vec::new(),
            failed: vec![statustext(
                MavSeverity::MAV_SEVERITY_ERROR,
                "vehicle state not saved",
            )],
            what: "vehicle state",
        })
    }

    /// Reads the state file (see [`crate::persist`]): `None` without one.
    ///
    /// # Errors
    ///
    /// An I/O error reading the file or moving a refused one aside.
    pub fn load_state(&self) -> std::io::Result<Option<crate::persist::Outcome<StoredState>>> {
        let Some(path) = &self.state else {
            return Ok(None);
        };
        crate::persist::load(path, crate::persist::Format::Lines, parse_state).map(Some)
    }

    /// The state as it stands was restored or written: nothing to write until it changes.
    pub fn mark_saved(&mut self, key: StateKey) {
        self.saved = Some(key);
    }
}

/// The stored mission's identity in the state file: the CRC-32 of its `.plan` text.
pub fn mission_id(items: &[Item]) -> String {
    format!("{:08x}", crc32fast::hash(plan::to_plan(items).as_bytes()))
}

/// The state file's body: `NAME VALUE` lines.
fn state_text(k: &StateKey, mission_id: &str) -> String {
    let mut s = String::from(
        "# tramline vehicle state: the mission's current item, and home when moved from the configured one\n",
    );
    s.push_str(&format!("MISSION_ID {mission_id}\n"));
    s.push_str(&format!("MISSION_CURRENT {}\n", k.current));
    s.push_str(&format!("MISSION_DONE {}\n", u8::from(k.done)));
    if let Some(h) = k.home {
        s.push_str(&format!("HOME {:.9} {:.9}\n", h.lat_deg, h.lon_deg));
    }
    s
}

/// What the state file holds, to compare before writing.
#[derive(Debug, Clone, PartialEq)]
pub struct StateKey {
    /// The mission's current item.
    pub current: u16,
    /// The mission is complete.
    pub done: bool,
    /// Home, when moved from the configured one.
    pub home: Option<LatLon>,
}

/// The state file, parsed.
#[derive(Debug, Default)]
pub struct StoredState {
    /// The CRC of the mission it was saved for.
    pub mission_id: Option<String>,
    /// The current item then.
    pub current: Option<u16>,
    /// The mission was complete.
    pub done: bool,
    /// Home, when it had moved.
    pub home: Option<LatLon>,
}

/// Why the state file was refused: the line, its text and what is wrong with it.
#[derive(Debug, Clone, PartialEq, Error)]
#[error("line {line}: {problem} in '{text}'")]
pub(crate) struct StateFileError {
    /// The line, 1-based.
    line: usize,
    /// Its text, comment and surrounding blanks removed.
    text: String,
    /// What is wrong with it.
    problem: StateProblem,
}

/// What is wrong with a line of the state file.
#[derive(Debug, Clone, PartialEq, Error)]
pub(crate) enum StateProblem {
    #[error("not an item number")]
    ItemNumber,
    #[error("not 0 or 1")]
    NotZeroOrOne,
    #[error("latitude not a number")]
    Latitude,
    #[error("longitude not a number")]
    Longitude,
    #[error(transparent)]
    Home(#[from] GeoError),
    #[error("unknown or malformed entry")]
    Entry,
}

/// Parses the state file's `NAME VALUE` lines (`#` starts a comment).
pub(crate) fn parse_state(text: &str) -> Result<StoredState, StateFileError> {
    let mut st = StoredState::default();
    for (n, raw) in text.lines().enumerate() {
        let line = raw.split('#').next().unwrap_or("").trim();
        if line.is_empty() {
            continue;
        }
        let bad = |problem: StateProblem| StateFileError {
            line: n + 1,
            text: line.to_string(),
            problem,
        };
        let mut it = line.split_whitespace();
        let name = it.next().unwrap_or("");
        let rest: Vec<&str> = it.collect();
        match (name, rest.as_slice()) {
            ("MISSION_ID", [id]) if id.len() == 8 && id.chars().all(|c| c.is_ascii_hexdigit()) => {
                st.mission_id = Some(id.to_ascii_lowercase());
            }
            ("MISSION_CURRENT", [c]) => {
                st.current = Some(c.parse().map_err(|_| bad(StateProblem::ItemNumber))?);
            }
            ("MISSION_DONE", [d]) => {
                st.done = match *d {
                    "0" => false,
                    "1" => true,
                    _ => return Err(bad(StateProblem::NotZeroOrOne)),
                };
            }
            ("HOME", [lat, lon]) => {
                let lat: f64 = lat.parse().map_err(|_| bad(StateProblem::Latitude))?;
                let lon: f64 = lon.parse().map_err(|_| bad(StateProblem::Longitude))?;
                st.home = Some(LatLon::new(lat, lon).map_err(|e| bad(e.into()))?);
            }
            _ => return Err(bad(StateProblem::Entry)),
        }
    }
    Ok(st)
}
