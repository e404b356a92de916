//! `tramline report LOG.mcap --out DIR`: the report of `tramline sim` (the table, report.json,
//! tracks.csv, tracks.geojson, tracks.png) from a flight log, lines cut at waypoint boundaries.
//!
//! A `tramline sim` log carries the truth of each tick (`/sim/record`): its report equals the
//! run's own. A field log (`tramline run`) has no truth: XTE is measured from the GPS fixes
//! (the paper measured it from RTK fixes), and each leg the autopilot drove of at least
//! `--min-line-length` metres is a line, numbered in order (shorter legs are transits).

use anyhow::{Context as _, Result};
use tramline_core::analysis::signed_xte_m;
use tramline_core::autopilot::{AutopilotInput, AutopilotOutput};
use tramline_core::geo::{En, EnuFrame, LatLon, distance_m};
use tramline_core::kinematics::Pose;
use tramline_core::mission::{FieldPattern, Leg, Mission};
use tramline_core::runner::LegOfStep;
use tramline_core::sensors::{CompassReading, FixQuality, GpsFix};
use tramline_core::sim::Terrain;
use tramline_core::trial::{
    LineBook, LineTick, TrialConfig, TrialRecord, TrialResult, driven_legs,
};

use crate::cli::ReportArgs;
use tramline_bridge::flightlog::read::LogFile;
use tramline_bridge::report::Report;

/// A report made from a log, with what its files are drawn from.
#[derive(Debug, Clone)]
pub struct FromLog {
    /// The report.
    pub report: Report,
    /// The legs.
    pub mission: Mission,
    /// The picture's title.
    pub title: String,
    /// The lines.
    pub result: TrialResult,
    /// Every tick.
    pub records: Vec<TrialRecord>,
}

/// Shortest leg of a field log counted as a line, metres (the mission runner's rule).
pub const MIN_LINE_M: f64 = tramline_core::runner::MIN_LINE_M;

/// The legs a sim's records were driven on, as a mission (for the pictures): its frame is the
/// trial's home.
///
/// # Errors
///
/// A trial whose items have no home, or no leg driven.
pub fn driven_mission(cfg: &TrialConfig, records: &[TrialRecord]) -> Result<Mission> {
    let items = cfg.items()?;
    let home = items
        .first()
        .and_then(tramline_core::mission::item::Item::lat_lon)
        .context("the trial's mission has no home")?;
    let frame = EnuFrame::new(LatLon::new(home.0, home.1)?)?;
    let legs: Vec<Leg> = driven_legs(records)
        .iter()
        .map(|l| Leg {
            from: frame.to_geodetic(l.start),
            to: frame.to_geodetic(l.end),
            line: l.line,
        })
        .collect();
    Mission::from_legs(legs).context("the legs driven")
}

/// True when `lines` (local ends, in driving order) are the paper's field, so that its
/// Table 2 is the comparison: at most its 18 lines, each of its length (30 m, within 1 m),
/// each next one its spacing (0.70 m, within 0.10 m) from the last and driven the other way
/// ([`FieldPattern::paper`]'s serpentine).
pub fn is_paper_field(lines: &[(En, En)]) -> bool {
    // Only the pattern's shape is used, not where it starts.
    let p = FieldPattern::paper(LatLon {
        lat_deg: 0.0,
        lon_deg: 0.0,
    });
    if lines.is_empty() || lines.len() > p.lines as usize {
        return false;
    }
    let unit = |(a, b): (En, En)| {
        let d = distance_m(a, b);
        ((b.east_m - a.east_m) / d, (b.north_m - a.north_m) / d)
    };
    let lengths_fit = lines
        .iter()
        .all(|&(a, b)| (distance_m(a, b) - p.length_m).abs() <= 1.0);
    lengths_fit
        && lines.windows(2).all(|w| {
            let (u, v) = (unit(w[0]), unit(w[1]));
            let opposite = u.0 * v.0 + u.1 * v.1 < -0.99;
            let apart = signed_xte_m(w[1].0, w[0].0, w[0].1)
                .is_ok_and(|x| (x.abs() - p.spacing_m).abs() <= 0.10);
            opposite && apart
        })
}

/// The report of `log`.
///
/// # Errors
///
/// A log without the configuration metadata or the autopilot's topics, or a line whose
/// statistics cannot be computed.
pub fn from_log(log: &LogFile) -> Result<FromLog> {
    from_log_with(log, MIN_LINE_M)
}

/// [`from_log`] with another shortest line (field logs).
///
/// # Errors
///
/// As [`from_log`].
pub fn from_log_with(log: &LogFile, min_line_m: f64) -> Result<FromLog> {
    let conf = log.configuration()?;
    if conf.get("kind").and_then(serde_json::Value::as_str) == Some("sim") {
        sim(log, &conf)
    } else {
        field(log, min_line_m)
    }
}

fn sim(log: &LogFile, conf: &serde_json::Value) -> Result<FromLog> {
    let cfg: TrialConfig = serde_json::from_value(
        conf.get("trial")
            .cloned()
            .context("the sim log's configuration has no trial")?,
    )
    .context("the sim log's trial configuration")?;
    let records: Vec<TrialRecord> = log.decode("/sim/record")?;
    if records.is_empty() {
        anyhow::bail!("the sim log has no /sim/record messages");
    }
    let mut book = LineBook::new(true);
    for r in &records {
        book.push(
            &LineTick {
                time_s: r.time_s,
                position: r.truth.position,
                gps: r.gps.quality.is_measurement().then_some(r.gps_local),
                estimate: r.output.estimate.map(|e| e.position),
                state: r.output.state,
                leg: r.leg,
                fault: r.output.fault.is_some(),
            },
            |l| cfg.terrain.terrain_of(l),
        )?;
    }
    // The trial ends at the step its mission completes: the last record's.
    if records.last().is_some_and(|r| r.complete) {
        book.complete();
    }
    let result = book.finish();
    let mission = driven_mission(&cfg, &records)?;
    let config = match log
        .metadata
        .get("report_config")
        .and_then(|m| m.get("json"))
    {
        Some(j) => serde_json::from_str(j).context("the log's report_config metadata")?,
        None => serde_json::to_value(&cfg)?,
    };
    let mut report = Report::from_trial(config, &result);
    report.summary.command_digest = Some(crate::commands::sim::command_digest(&records));
    crate::commands::sim::paper_only_on_its_field(&mut report, &records);
    let title = crate::commands::sim::title(&cfg, &report);
    Ok(FromLog {
        report,
        mission,
        title,
        result,
        records,
    })
}

#[derive(serde::Deserialize)]
struct GuidanceMsg {
    time_s: f64,
    leg_start: Option<LatLon>,
    leg_end: Option<LatLon>,
    #[serde(default)]
    leg: Option<LegOfStep>,
}

#[derive(serde::Deserialize)]
struct EstimateMsg {
    time_s: f64,
    position: LatLon,
}

#[derive(serde::Deserialize)]
struct TruthMsg {
    time_s: f64,
    east_m: f64,
    north_m: f64,
    heading_deg: f64,
    lat_deg: f64,
    lon_deg: f64,
}

fn field(log: &LogFile, min_line_m: f64) -> Result<FromLog> {
    let inputs: Vec<AutopilotInput> = log.decode("/autopilot/input")?;
    let outputs: Vec<AutopilotOutput> = log.decode("/autopilot/output")?;
    let guidance: Vec<GuidanceMsg> = log.decode("/guidance/command")?;
    if outputs.is_empty() {
        anyhow::bail!("the log has no autopilot steps (/autopilot/output)");
    }
    // The autopilot's frame, as the run's mission runner had it (else the first leg's start).
    let runner = crate::commands::replay::first_state(log)?;
    // The legs in the order driven, each exactly as the runner drove it when the log has them
    // (local frame), else from their logged latitudes and longitudes.
    let origin = runner
        .as_ref()
        .map(|r| r.autopilot().frame().origin())
        .or_else(|| guidance.iter().find_map(|g| g.leg_start))
        .context("the log's guidance has no legs")?;
    let frame = EnuFrame::new(origin)?;
    let mut legs: Vec<(En, En)> = Vec::new();
    let mut leg_of_step = Vec::with_capacity(outputs.len());
    let mut last_number = None;
    for (i, o) in outputs.iter().enumerate() {
        let g = guidance.get(i).filter(|g| g.time_s == o.time_s);
        let leg = match g.and_then(|g| g.leg) {
            Some(l) => {
                if last_number != Some(l.number) {
                    legs.push((l.start, l.end));
                    last_number = Some(l.number);
                }
                Some(legs.len() - 1)
            }
            None => match g.and_then(|g| g.leg_start.zip(g.leg_end)) {
                Some((a, b)) => {
                    let l = (frame.to_local(a), frame.to_local(b));
                    if legs.last() != Some(&l) {
                        legs.push(l);
                    }
                    Some(legs.len() - 1)
                }
                None => None,
            },
        };
        leg_of_step.push(leg);
    }
    if legs.is_empty() {
        anyhow::bail!("the log's guidance has no legs");
    }
    // Lines: the legs of at least `min_line_m`, numbered in the order driven (the mission
    // runner's own numbering at the default length).
    let mut n = 0u32;
    let numbered: Vec<LegOfStep> = legs
        .iter()
        .enumerate()
        .map(|(k, &(start, end))| LegOfStep {
            number: u32::try_from(k + 1).unwrap_or(u32::MAX),
            start,
            end,
            line: (distance_m(start, end) >= min_line_m).then(|| {
                n += 1;
                n
            }),
            item: None,
        })
        .collect();
    let mission = Mission::from_legs(
        numbered
            .iter()
            .map(|l| Leg {
                from: frame.to_geodetic(l.start),
                to: frame.to_geodetic(l.end),
                line: l.line,
            })
            .collect(),
    )
    .context("the logged legs")?;
    let estimates: std::collections::HashMap<u64, LatLon> = log
        .decode::<EstimateMsg>("/nav/estimate")?
        .into_iter()
        .map(|e| (e.time_s.to_bits(), e.position))
        .collect();
    // A SITL run's truth: XTE from the true position, as `tramline sim` measures it (the
    // plant's frame is the autopilot's when both are at the run's home).
    let same_frame = log
        .configuration()
        .ok()
        .and_then(|c| serde_json::from_value::<LatLon>(c.get("home")?.clone()).ok())
        == Some(origin);
    let truth: std::collections::HashMap<u64, Pose> = log
        .decode::<TruthMsg>("/sim/truth")?
        .into_iter()
        .map(|t| {
            let position = if same_frame {
                En::new(t.east_m, t.north_m)
            } else {
                frame.to_local(LatLon {
                    lat_deg: t.lat_deg,
                    lon_deg: t.lon_deg,
                })
            };
            (
                t.time_s.to_bits(),
                Pose {
                    position,
                    heading_deg: t.heading_deg,
                },
            )
        })
        .collect();
    let sitl = !truth.is_empty();
    let mut book = LineBook::new(false);
    let mut records = Vec::with_capacity(outputs.len());
    let mut last_fix: Option<GpsFix> = None;
    let mut last_compass: Option<CompassReading> = None;
    for (i, o) in outputs.iter().enumerate() {
        let input = inputs.get(i).filter(|x| x.time_s == o.time_s);
        if let Some(f) = input.and_then(|x| x.gps) {
            last_fix = Some(f);
        }
        if let Some(c) = input.and_then(|x| x.compass) {
            last_compass = Some(c);
        }
        let fix = input
            .and_then(|x| x.gps)
            .filter(|f| f.quality.is_measurement());
        let pose = match (truth.get(&o.time_s.to_bits()), fix, o.estimate) {
            (Some(t), _, _) => *t,
            (None, Some(f), _) => Pose {
                position: frame.to_local(f.position),
                heading_deg: o.estimate.map_or(0.0, |e| e.heading_deg),
            },
            // No fix this tick: the estimate (logged as latitude and longitude).
            (None, None, Some(e)) => match estimates.get(&o.time_s.to_bits()) {
                Some(p) => Pose {
                    position: frame.to_local(*p),
                    heading_deg: e.heading_deg,
                },
                None => continue,
            },
            (None, None, None) => continue,
        };
        let position = pose.position;
        let leg = leg_of_step[i].and_then(|k| numbered.get(k).copied());
        let mut output = *o;
        output.leg_index = leg.map_or(0, |l| l.number as usize);
        output.line = leg.and_then(|l| l.line);
        let gps_local = fix.map(|f| frame.to_local(f.position));
        let xte = |p: En| {
            leg.and_then(|l| signed_xte_m(p, l.start, l.end).ok())
                .unwrap_or(f64::NAN)
        };
        book.push(
            &LineTick {
                time_s: o.time_s,
                position,
                gps: gps_local,
                estimate: None,
                state: o.state,
                leg,
                fault: o.fault.is_some(),
            },
            |_| {
                if sitl {
                    Terrain::Rough
                } else {
                    Terrain::Smooth
                }
            },
        )?;
        let gps = last_fix.unwrap_or(GpsFix {
            position: frame.to_geodetic(position),
            quality: FixQuality::Invalid,
            hdop: None,
            sigma_m: None,
        });
        records.push(TrialRecord {
            time_s: o.time_s,
            truth: pose,
            gps,
            gps_local: frame.to_local(gps.position),
            compass: last_compass.unwrap_or(CompassReading::alarm()),
            output,
            leg,
            current: 0,
            complete: false,
            xte_true_m: xte(position),
            xte_gps_m: gps_local.map_or(f64::NAN, xte),
            covariance: None,
        });
    }
    let (digest, complete_at) = run_digest(log, &outputs)?;
    if let Some(t) = complete_at {
        // The mission completed: the steps after it (HOLD, --exit-on-complete) are not the run.
        records.retain(|r| r.time_s <= t);
        book.complete();
    }
    let result = book.finish();
    let driven: Vec<(En, En)> = numbered
        .iter()
        .filter(|l| l.line.is_some())
        .map(|l| (l.start, l.end))
        .collect();
    let paper_field = is_paper_field(&driven);
    let mut report = Report::from_trial(log.configuration()?, &result).field_log(paper_field);
    report.summary.command_digest = digest;
    if !sitl {
        for l in &mut report.lines {
            // The field's terrain is not known; what the robot's GPS saw is the measure itself.
            l.terrain = None;
            l.gps = None;
        }
        report.summary.gps_mean_of_means_cm = None;
    }
    let title = format!(
        "Tramline {} log: {} lines — mean of means {:.2} cm{}",
        if sitl { "SITL" } else { "field" },
        report.lines.len(),
        report.summary.mean_of_means_cm,
        report
            .summary
            .paper
            .as_ref()
            .map_or(String::new(), |p| format!(
                " (paper {:.2} cm)",
                p.mean_of_means_cm
            ))
    );
    Ok(FromLog {
        report,
        mission,
        title,
        result,
        records,
    })
}

#[derive(serde::Deserialize)]
struct EventMsg {
    time_s: f64,
    kind: String,
    #[serde(default)]
    from: String,
    to: String,
}

/// The command digest of a `tramline run` log's mission, over the steps from the first in
/// AUTO to the one at which the mission completed, and that step's time (`None`s when the log
/// has no completed mission).
fn run_digest(log: &LogFile, outputs: &[AutopilotOutput]) -> Result<(Option<String>, Option<f64>)> {
    let events: Vec<EventMsg> = log.decode("/vehicle/event")?;
    let Some(start) = events
        .iter()
        .find(|e| e.kind == "mode" && e.to == "AUTO")
        .map(|e| e.time_s)
    else {
        return Ok((None, None));
    };
    let Some(end) = events
        .iter()
        .find(|e| {
            e.kind == "mission" && e.from == "active" && e.to == "complete" && e.time_s >= start
        })
        .map(|e| e.time_s)
    else {
        return Ok((None, None));
    };
    let digest = tramline_bridge::report::command_digest(
        outputs
            .iter()
            .filter(|o| (start..=end).contains(&o.time_s))
            .map(|o| (o.wheels.left_mps, o.wheels.right_mps)),
    );
    Ok((Some(digest), Some(end)))
}

/// `tramline report`.
pub fn main(a: &ReportArgs) -> Result<()> {
    if !(a.min_line_length.is_finite() && a.min_line_length >= 0.0) {
        return Err(tramline_bridge::error::InputError::Arg(format!(
            "--min-line-length must be a non-negative number, got {}",
            a.min_line_length
        ))
        .into());
    }
    let log = LogFile::read(&a.file)?;
    let r = from_log_with(&log, a.min_line_length)?;
    crate::commands::sim::write_outputs_of(
        &a.out, &r.mission, &r.title, &r.report, &r.result, &r.records,
    )?;
    if a.json {
        println!("{}", serde_json::to_string_pretty(&r.report)?);
    } else {
        print!("{}", r.report.table());
        println!(
            "from {}{}; wrote {}/{{report.json,tracks.csv,tracks.geojson,tracks.png}}",
            a.file.display(),
            if log.finished {
                ""
            } else {
                " (unfinished: read up to its last complete chunk)"
            },
            a.out.display()
        );
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used)]

    use super::*;

    fn local(p: &FieldPattern) -> Vec<(En, En)> {
        let frame = EnuFrame::new(p.start).unwrap();
        p.line_ends()
            .unwrap()
            .into_iter()
            .map(|(a, b)| (frame.to_local(a), frame.to_local(b)))
            .collect()
    }

    #[test]
    fn the_papers_field_is_recognised_and_other_fields_are_not() {
        let home = LatLon::new(36.94, 30.84).unwrap();
        let paper = FieldPattern::paper(home);
        assert!(is_paper_field(&local(&paper)));
        // Its first three lines, at another bearing, still are.
        let mut part = paper;
        part.lines = 3;
        part.bearing_deg = 37.0;
        assert!(is_paper_field(&local(&part)));
        // 10 m lines, 1 m apart, or more lines than the paper drove, are not.
        let mut short = paper;
        short.length_m = 10.0;
        assert!(!is_paper_field(&local(&short)));
        let mut wide = paper;
        wide.spacing_m = 1.0;
        assert!(!is_paper_field(&local(&wide)));
        let mut many = paper;
        many.lines = 19;
        assert!(!is_paper_field(&local(&many)));
        // Two lines driven the same way are not the serpentine.
        let l = local(&paper);
        assert!(!is_paper_field(&[l[0], l[2]]));
        assert!(!is_paper_field(&[]));
    }
}
