//! The lines of a run, cut from a log at waypoint boundaries, with the paper's Table 2
//! statistics: the same bookkeeping as `tramline_core::trial` (a line's points are its leg's
//! ticks from the in-place turn to the arrival; the arrival tick closes it), so the report of a
//! `tramline sim` log equals that run's own report.

use tramline_core::analysis::{line_stats, xte_m};
use tramline_core::autopilot::AutopilotState;
use tramline_core::geo::{En, distance_m};
use tramline_core::sim::Terrain;
use tramline_core::trial::{LineResult, TrialResult};

/// One control tick as the line bookkeeping needs it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Tick {
    /// Robot time, seconds.
    pub time_s: f64,
    /// The position XTE is measured from (the truth in a sim, the GPS fix in the field).
    pub position: En,
    /// The GPS fix, when it was a measurement (the "as the GPS saw it" statistics).
    pub gps: Option<En>,
    /// The autopilot's state after the step.
    pub state: AutopilotState,
    /// Its leg after the step.
    pub leg_index: usize,
    /// Its line number.
    pub line: Option<u32>,
    /// The leg's start and end, local frame (`None`: no leg).
    pub leg: Option<(En, En)>,
    /// True when the step reported a fault.
    pub fault: bool,
}

struct Open {
    line: u32,
    leg: usize,
    key: (En, En),
    start_s: f64,
    pos: Vec<En>,
    gps: Vec<En>,
}

/// The trial result of `ticks`: every completed line, the duration, the faults and the end.
///
/// # Errors
///
/// A line whose statistics cannot be computed (fewer than three points, a degenerate leg).
pub fn result(ticks: &[Tick], terrain_of: impl Fn(u32) -> Terrain) -> anyhow::Result<TrialResult> {
    result_with(ticks, terrain_of, true)
}

/// [`result`]; unless `strict`, a line whose statistics cannot be computed (a leg cut short)
/// is left out instead.
///
/// # Errors
///
/// As [`result`], when `strict`.
pub fn result_with(
    ticks: &[Tick],
    terrain_of: impl Fn(u32) -> Terrain,
    strict: bool,
) -> anyhow::Result<TrialResult> {
    let mut r = TrialResult {
        lines: Vec::new(),
        completed: false,
        duration_s: 0.0,
        final_position: En::default(),
        final_distance_to_target_m: f64::NAN,
        fault_ticks: 0,
    };
    let mut open: Option<Open> = None;
    for t in ticks {
        if t.fault {
            r.fault_ticks += 1;
        }
        let (start, end) = t.leg.unwrap_or_default();
        let on_leg = !matches!(t.state, AutopilotState::Idle | AutopilotState::Done);
        if let (Some(line), true) = (t.line, on_leg) {
            // A new leg: another index, or (in the field, one leg per waypoint) other ends.
            let same = open
                .as_ref()
                .is_some_and(|o| o.leg == t.leg_index && o.key == (start, end));
            if !same {
                open = Some(Open {
                    line,
                    leg: t.leg_index,
                    key: (start, end),
                    start_s: t.time_s,
                    pos: Vec::with_capacity(512),
                    gps: Vec::with_capacity(512),
                });
            }
            if let Some(o) = open.as_mut() {
                o.pos.push(t.position);
                if let Some(g) = t.gps {
                    o.gps.push(g);
                }
            }
        }
        let closes = matches!(t.state, AutopilotState::Arrived | AutopilotState::Done);
        if closes && let Some(o) = open.take() {
            match close(o, t.time_s, &terrain_of) {
                Ok(l) => r.lines.push(l),
                Err(e) if strict => return Err(e),
                Err(_) => {}
            }
        }
        r.duration_s = t.time_s;
        r.final_position = t.position;
        r.final_distance_to_target_m = distance_m(t.position, end);
        if t.state == AutopilotState::Done {
            r.completed = true;
            break;
        }
    }
    Ok(r)
}

fn close(o: Open, t: f64, terrain_of: &impl Fn(u32) -> Terrain) -> anyhow::Result<LineResult> {
    let (start, end) = o.key;
    let stats =
        line_stats(&o.pos, start, end).map_err(|e| anyhow::anyhow!("line {}: {e}", o.line))?;
    let gps_stats = line_stats(&o.gps, start, end).ok();
    let abs_xte_cm = o
        .pos
        .iter()
        .map(|p| xte_m(*p, start, end).map(|x| 100.0 * x))
        .collect::<Result<Vec<f64>, _>>()
        .map_err(|e| anyhow::anyhow!("line {}: {e}", o.line))?;
    Ok(LineResult {
        line: o.line,
        stats,
        gps_stats,
        duration_s: t - o.start_s,
        terrain: terrain_of(o.line),
        abs_xte_cm,
    })
}
