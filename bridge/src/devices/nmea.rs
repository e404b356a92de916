//! The GPS receiver's NMEA 0183 codec: GGA, RMC, VTG, GST and HDT sentences in, typed messages
//! out; and the same sentences written from typed messages (for the GPS simulator).
//!
//! Sans-IO: [`NmeaDecoder::feed`] takes whatever chunk the port delivered and returns the
//! messages and refusals that completed inside it. Framing and the checksum are
//! [`LineFramer`]'s; the fields are parsed by the `nmea` crate (0.8), which handles these five
//! sentences correctly, RTK fix types included. What it drops and we need we read ourselves
//! from the verified line: GGA's age of differential corrections and reference station id
//! (fields 13 and 14; `nmea::sentences::GgaData` ends at the geoid separation).

use nmea::ParseResult;
use nmea::sentences::{FaaMode, FixType};
use thiserror::Error;
use tramline_core::geo::{GeoError, LatLon};
use tramline_core::sensors::{FixQuality, GpsFix};

use super::DecodeStats;
use super::framing::{FrameError, Line, LineFramer, frame};

/// The longest line accepted, bytes. The standard's limit is 82; high-precision receivers
/// exceed it, and the `nmea` crate's own limit is 102.
pub const MAX_SENTENCE_LEN: usize = 128;

/// Why a GPS line was refused.
#[derive(Debug, Clone, PartialEq, Error)]
pub enum NmeaError {
    /// Framing or checksum.
    #[error(transparent)]
    Frame(#[from] FrameError),
    /// A well-framed sentence of a type this codec does not read (GSV, GSA, …). Counted,
    /// not an alarm: receivers send many.
    #[error("unsupported sentence {0}")]
    Unsupported(String),
    /// The `nmea` crate or our own field reader refused the fields.
    #[error("{sentence}: {reason}")]
    Fields {
        /// The sentence type, e.g. `GGA`.
        sentence: String,
        /// Why.
        reason: FieldError,
    },
}

/// Why the fields of a sentence were refused ([`NmeaError::Fields`]).
#[derive(Debug, Clone, PartialEq, Error)]
pub enum FieldError {
    /// The `nmea` crate refused them; its error borrows the line, so its text is kept.
    #[error("{0}")]
    Parser(String),
    /// A GGA without a fix quality.
    #[error("no fix quality")]
    NoFixQuality,
    /// The position is not one.
    #[error(transparent)]
    Position(#[from] GeoError),
    /// A field read by this codec that does not parse.
    #[error("bad {name} {text:?}")]
    Bad {
        /// The field, e.g. `"station id"`.
        name: &'static str,
        /// Its text.
        text: String,
    },
}

/// A GGA sentence: the fix.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Gga {
    /// UTC time of the fix, seconds since midnight.
    pub utc_s: Option<f64>,
    /// Antenna position; `None` without a fix.
    pub position: Option<LatLon>,
    /// Fix quality (field 6).
    pub quality: FixQuality,
    /// Satellites in use.
    pub satellites: Option<u32>,
    /// Horizontal dilution of precision.
    pub hdop: Option<f64>,
    /// Altitude above mean sea level, m.
    pub altitude_m: Option<f64>,
    /// Geoid separation, m.
    pub geoid_separation_m: Option<f64>,
    /// Age of differential corrections, s (read by this codec: the `nmea` crate drops it).
    pub age_of_corrections_s: Option<f64>,
    /// Reference station id, 0–1023 (read by this codec: the `nmea` crate drops it).
    pub station_id: Option<u16>,
}

impl Gga {
    /// The fix as the autopilot takes it, with the horizontal sigma from a GST if known;
    /// `None` when the sentence has no position.
    pub fn fix(&self, sigma_m: Option<f64>) -> Option<GpsFix> {
        Some(GpsFix {
            position: self.position?,
            quality: self.quality,
            hdop: self.hdop,
            sigma_m,
        })
    }
}

/// An RMC sentence: recommended minimum data.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Rmc {
    /// UTC time, seconds since midnight.
    pub utc_s: Option<f64>,
    /// Status `A` (valid) or `V`.
    pub valid: bool,
    /// Position.
    pub position: Option<LatLon>,
    /// Speed over ground, knots.
    pub speed_knots: Option<f64>,
    /// Course over ground, degrees true.
    pub course_deg: Option<f64>,
    /// The mode letter as a fix quality (`R` RTK fixed, `F` float, `A` autonomous, …).
    pub mode: Option<FixQuality>,
}

/// A VTG sentence: course and speed over ground.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Vtg {
    /// Course over ground, degrees true.
    pub course_deg: Option<f64>,
    /// Speed over ground, knots.
    pub speed_knots: Option<f64>,
}

/// A GST sentence: pseudorange error statistics.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Gst {
    /// UTC time, seconds since midnight.
    pub utc_s: Option<f64>,
    /// RMS of the pseudorange residuals.
    pub rms: Option<f64>,
    /// Latitude error standard deviation, m.
    pub lat_sigma_m: Option<f64>,
    /// Longitude error standard deviation, m.
    pub lon_sigma_m: Option<f64>,
    /// Altitude error standard deviation, m.
    pub alt_sigma_m: Option<f64>,
}

impl Gst {
    /// The horizontal position standard deviation, m: the root mean square of the latitude
    /// and longitude sigmas (one number per axis, as the filter's isotropic GPS noise takes it).
    pub fn horizontal_sigma_m(&self) -> Option<f64> {
        let (a, b) = (self.lat_sigma_m?, self.lon_sigma_m?);
        Some(((a * a + b * b) / 2.0).sqrt())
    }
}

/// An HDT sentence: true heading (from a dual-antenna receiver).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Hdt {
    /// Heading, degrees true.
    pub heading_deg: Option<f64>,
}

/// One decoded GPS sentence.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum GpsMessage {
    /// Fix.
    Gga(Gga),
    /// Recommended minimum.
    Rmc(Rmc),
    /// Course and speed.
    Vtg(Vtg),
    /// Error statistics.
    Gst(Gst),
    /// True heading.
    Hdt(Hdt),
}

/// Bytes in, [`GpsMessage`]s out. See the [module docs](self).
#[derive(Debug, Clone)]
pub struct NmeaDecoder {
    framer: LineFramer,
    stats: DecodeStats,
}

impl Default for NmeaDecoder {
    fn default() -> Self {
        Self::new()
    }
}

impl NmeaDecoder {
    /// A decoder between sentences.
    pub fn new() -> Self {
        Self {
            framer: LineFramer::new(b"$", MAX_SENTENCE_LEN),
            stats: DecodeStats::default(),
        }
    }

    /// Feeds a chunk; returns what completed in it, in order.
    pub fn feed(&mut self, chunk: &[u8]) -> Vec<Result<GpsMessage, NmeaError>> {
        let mut out = Vec::new();
        for &b in chunk {
            if let Some(r) = self.framer.push(b) {
                let r = r.map_err(NmeaError::from).and_then(|l| parse_line(&l));
                self.stats.count(&r);
                out.push(r);
            }
        }
        out
    }

    /// Counts of messages and refusals so far.
    pub fn stats(&self) -> &DecodeStats {
        &self.stats
    }
}

/// Parses one verified line.
fn parse_line(line: &Line) -> Result<GpsMessage, NmeaError> {
    let sentence = line.sentence();
    let kind = line.body.get(2..5).unwrap_or_default().to_string();
    let fields_err = |reason: FieldError| NmeaError::Fields {
        sentence: kind.clone(),
        reason,
    };
    let parsed = match nmea::parse_str(&sentence) {
        Ok(p) => p,
        Err(
            nmea::Error::Unknown(_) | nmea::Error::Unsupported(_) | nmea::Error::DisabledSentence,
        ) => {
            return Err(NmeaError::Unsupported(kind));
        }
        Err(e) => return Err(fields_err(FieldError::Parser(e.to_string()))),
    };
    Ok(match parsed {
        ParseResult::GGA(g) => {
            let fields: Vec<&str> = line.body.split(',').collect();
            let quality = match g.fix_type {
                Some(t) => fix_quality(t),
                None => return Err(fields_err(FieldError::NoFixQuality)),
            };
            let position = match (g.latitude, g.longitude) {
                (Some(lat), Some(lon)) => Some(latlon(lat, lon).map_err(fields_err)?),
                _ => None,
            };
            GpsMessage::Gga(Gga {
                utc_s: g.fix_time.map(seconds_of_day),
                position,
                quality,
                satellites: g.fix_satellites,
                hdop: g.hdop.map(widen),
                altitude_m: g.altitude.map(widen),
                geoid_separation_m: g.geoid_separation.map(widen),
                // Fields 13 and 14 by hand: `nmea::sentences::GgaData` ends at the geoid
                // separation, and the age of corrections tells a live RTK link from a stale one.
                age_of_corrections_s: optional_field(&fields, 13, "age of corrections")
                    .map_err(fields_err)?,
                station_id: optional_field::<u16>(&fields, 14, "station id")
                    .map_err(fields_err)?
                    .filter(|&id| id <= 1023),
            })
        }
        ParseResult::RMC(r) => {
            let position = match (r.lat, r.lon) {
                (Some(lat), Some(lon)) => Some(latlon(lat, lon).map_err(fields_err)?),
                _ => None,
            };
            GpsMessage::Rmc(Rmc {
                utc_s: r.fix_time.map(seconds_of_day),
                valid: r.status_of_fix != nmea::sentences::rmc::RmcStatusOfFix::Invalid,
                position,
                speed_knots: r.speed_over_ground.map(widen),
                course_deg: r.true_course.map(widen),
                mode: r.faa_mode.map(faa_quality),
            })
        }
        ParseResult::VTG(v) => GpsMessage::Vtg(Vtg {
            course_deg: v.true_course.map(widen),
            speed_knots: v.speed_over_ground.map(widen),
        }),
        ParseResult::GST(s) => GpsMessage::Gst(Gst {
            utc_s: s.time.map(seconds_of_day),
            rms: s.rms_sd.map(widen),
            lat_sigma_m: s.lat_sd.map(widen),
            lon_sigma_m: s.long_sd.map(widen),
            alt_sigma_m: s.alt_sd.map(widen),
        }),
        ParseResult::HDT(h) => GpsMessage::Hdt(Hdt {
            heading_deg: h.heading.map(widen),
        }),
        _ => return Err(NmeaError::Unsupported(kind)),
    })
}

fn latlon(lat: f64, lon: f64) -> Result<LatLon, FieldError> {
    Ok(LatLon::new(lat, lon)?)
}

fn optional_field<T: std::str::FromStr>(
    fields: &[&str],
    i: usize,
    name: &'static str,
) -> Result<Option<T>, FieldError> {
    match fields.get(i).copied() {
        None | Some("") => Ok(None),
        Some(s) => s.parse().map(Some).map_err(|_| FieldError::Bad {
            name,
            text: s.to_string(),
        }),
    }
}

/// The `nmea` crate reads most numbers as `f32`; widening through the shortest decimal that
/// prints the `f32` gives back the figure as sent (0.7, not 0.699999988…).
fn widen(x: f32) -> f64 {
    x.to_string().parse().unwrap_or(f64::from(x))
}

fn seconds_of_day(t: chrono::NaiveTime) -> f64 {
    use chrono::Timelike;
    f64::from(t.num_seconds_from_midnight()) + f64::from(t.nanosecond()) * 1e-9
}

fn fix_quality(t: FixType) -> FixQuality {
    match t {
        FixType::Invalid => FixQuality::Invalid,
        FixType::Gps => FixQuality::Gps,
        FixType::DGps => FixQuality::Dgps,
        FixType::Pps => FixQuality::Pps,
        FixType::Rtk => FixQuality::RtkFixed,
        FixType::FloatRtk => FixQuality::RtkFloat,
        FixType::Estimated => FixQuality::DeadReckoning,
        FixType::Manual => FixQuality::Manual,
        FixType::Simulation => FixQuality::Simulation,
    }
}

fn faa_quality(m: FaaMode) -> FixQuality {
    fix_quality(FixType::from(m))
}

// ---------------------------------------------------------------------------------------------
// Encoding (the GPS simulator's side).

/// `hhmmss.ss` for a time of day in seconds (wrapped into one day).
pub fn format_time(utc_s: f64) -> String {
    let cs = (utc_s.rem_euclid(86_400.0) * 100.0).round() as u64 % 8_640_000;
    let (h, m, s, c) = (cs / 360_000, cs / 6000 % 60, cs / 100 % 60, cs % 100);
    format!("{h:02}{m:02}{s:02}.{c:02}")
}

/// `ddmm.mmmmmmm,N` (or `dddmm…,E` when `lon`): degrees and minutes to 1e-7 minute.
fn format_angle(deg: f64, lon: bool) -> String {
    let hemi = match (lon, deg < 0.0) {
        (false, false) => 'N',
        (false, true) => 'S',
        (true, false) => 'E',
        (true, true) => 'W',
    };
    const UNITS_PER_DEG: u64 = 60 * 10_000_000;
    let total = (deg.abs() * UNITS_PER_DEG as f64).round() as u64;
    let (d, rem) = (total / UNITS_PER_DEG, total % UNITS_PER_DEG);
    let (mi, frac) = (rem / 10_000_000, rem % 10_000_000);
    if lon {
        format!("{d:03}{mi:02}.{frac:07},{hemi}")
    } else {
        format!("{d:02}{mi:02}.{frac:07},{hemi}")
    }
}

fn position_fields(p: Option<LatLon>) -> String {
    match p {
        Some(p) => format!(
            "{},{}",
            format_angle(p.lat_deg, false),
            format_angle(p.lon_deg, true)
        ),
        None => ",,,".into(),
    }
}

fn opt(x: Option<f64>, decimals: usize) -> String {
    x.map(|v| format!("{v:.decimals$}")).unwrap_or_default()
}

/// The RMC / VTG mode letter for a fix quality.
pub fn mode_letter(q: FixQuality) -> char {
    match q {
        FixQuality::Invalid => 'N',
        FixQuality::Gps => 'A',
        FixQuality::Dgps | FixQuality::Pps => 'D',
        FixQuality::RtkFixed => 'R',
        FixQuality::RtkFloat => 'F',
        FixQuality::DeadReckoning => 'E',
        FixQuality::Manual => 'M',
        FixQuality::Simulation => 'S',
    }
}

/// A `$GPGGA` sentence with its checksum and `\r\n`.
pub fn encode_gga(g: &Gga) -> String {
    let body = format!(
        "GPGGA,{},{},{},{},{},{},M,{},M,{},{}",
        g.utc_s.map(format_time).unwrap_or_default(),
        position_fields(g.position),
        g.quality.gga_code(),
        g.satellites.map(|n| format!("{n:02}")).unwrap_or_default(),
        opt(g.hdop, 1),
        opt(g.altitude_m, 3),
        opt(g.geoid_separation_m, 1),
        opt(g.age_of_corrections_s, 1),
        g.station_id.map(|s| format!("{s:04}")).unwrap_or_default(),
    );
    frame('$', &body)
}

/// A `$GPRMC` sentence (date fixed at 15 June 2020, no magnetic variation).
pub fn encode_rmc(r: &Rmc) -> String {
    let body = format!(
        "GPRMC,{},{},{},{},{},150620,,,{}",
        r.utc_s.map(format_time).unwrap_or_default(),
        if r.valid { 'A' } else { 'V' },
        position_fields(r.position),
        opt(r.speed_knots, 2),
        opt(r.course_deg, 1),
        r.mode.map(mode_letter).unwrap_or('N'),
    );
    frame('$', &body)
}

/// A `$GPVTG` sentence (no magnetic course).
pub fn encode_vtg(v: &Vtg, mode: FixQuality) -> String {
    let body = format!(
        "GPVTG,{},T,,M,{},N,{},K,{}",
        opt(v.course_deg, 1),
        opt(v.speed_knots, 2),
        opt(v.speed_knots.map(|k| k * 1.852), 2),
        mode_letter(mode),
    );
    frame('$', &body)
}

/// A `$GPGST` sentence (the error ellipse taken as the circle of the two sigmas).
pub fn encode_gst(s: &Gst) -> String {
    let semi = match (s.lat_sigma_m, s.lon_sigma_m) {
        (Some(a), Some(b)) => Some(a.max(b)),
        _ => None,
    };
    let body = format!(
        "GPGST,{},{},{},{},0.0,{},{},{}",
        s.utc_s.map(format_time).unwrap_or_default(),
        opt(s.rms, 3),
        opt(semi, 3),
        opt(semi, 3),
        opt(s.lat_sigma_m, 3),
        opt(s.lon_sigma_m, 3),
        opt(s.alt_sigma_m, 3),
    );
    frame('$', &body)
}

/// A `$GPHDT` sentence.
pub fn encode_hdt(h: &Hdt) -> String {
    frame('$', &format!("GPHDT,{},T", opt(h.heading_deg, 2)))
}

/// Encodes any message.
pub fn encode(m: &GpsMessage) -> String {
    match m {
        GpsMessage::Gga(g) => encode_gga(g),
        GpsMessage::Rmc(r) => encode_rmc(r),
        GpsMessage::Vtg(v) => encode_vtg(v, FixQuality::RtkFixed),
        GpsMessage::Gst(s) => encode_gst(s),
        GpsMessage::Hdt(h) => encode_hdt(h),
    }
}

#[cfg(test)]
mod tests;
