//! The vehicle's parameters: ArduPilot names where ArduPilot has one, `TL_*` for Tramline's
//! own, mapped onto [`AutopilotConfig`] and a few bridge settings, and persisted in a text file.
//!
//! Values travel as `f32` with the C-cast encoding (`PARAM_ENCODE_C_CAST`): an integer
//! parameter's value is the integer converted to a float, never its bit pattern.
//!
//! # The file
//!
//! `params.parm` in the state directory, one `NAME VALUE` per line (a comma also separates, as
//! in ArduPilot's `.parm` files; `#` starts a comment). It is written whole on every change,
//! through a temporary file, `fsync` and `rename`, so a power cut leaves the old or the new
//! file, never half of one, and starts with a check line `# tramline v1 crc32 XXXXXXXX`
//! (see [`crate::persist`]). A file that does not parse or whose check does not match is
//! refused with the file and line (or reason) named, and moved aside (`params.parm.bad-N`)
//! rather than overwritten. A file without a check line (written or edited by hand) is used,
//! with a warning: after editing a saved file by hand, delete its check line.

use std::fmt::Write as _;
use std::path::{Path, PathBuf};

use crate::persist;
use tramline_core::autopilot::AutopilotConfig;
use tramline_core::calibrate::FiveCoefficient;
use tramline_core::guide::{Guidance, GuidanceKind};
use tramline_core::runner::RunnerConfig;
use tramline_core::tunables::{self, CalibrationMode, Kind, TUNABLES, Tunable};

/// How a parameter's value is typed on the wire.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ParamKind {
    /// A flag or small enumeration (`MAV_PARAM_TYPE_INT8`).
    Int8,
    /// An integer (`MAV_PARAM_TYPE_INT32`).
    Int32,
    /// A real number (`MAV_PARAM_TYPE_REAL32`).
    Real32,
}

impl ParamKind {
    /// The name MAVLink gives the type, without its prefix (`INT8`, `INT32`, `REAL32`).
    pub const fn name(self) -> &'static str {
        match self {
            Self::Int8 => "INT8",
            Self::Int32 => "INT32",
            Self::Real32 => "REAL32",
        }
    }
}

/// One parameter's definition: a row of core's [`TUNABLES`] that has a MAVLink id.
#[derive(Debug, Clone, Copy)]
pub struct ParamDef {
    /// The id as ground stations show it (at most 16 characters).
    pub name: &'static str,
    /// Wire type.
    pub kind: ParamKind,
    /// Lowest accepted value.
    pub min: f32,
    /// Highest accepted value.
    pub max: f32,
    /// The row of the table: unit, default, codes, laws, doc.
    pub tunable: &'static Tunable,
}

/// ArduPilot sends these ids as INT32 (its `AP_Int32`), so Tramline does too; every other
/// whole number or flag fits an INT8.
const INT32_IDS: &[&str] = &["ARMING_CHECK"];

const fn wire_kind(name: &str, t: &Tunable) -> ParamKind {
    let mut i = 0;
    while i < INT32_IDS.len() {
        if tramline_core::tunables::str_eq(INT32_IDS[i], name) {
            return ParamKind::Int32;
        }
        i += 1;
    }
    match t.kind {
        Kind::Real => ParamKind::Real32,
        Kind::Whole | Kind::Flag if t.min >= -128.0 && t.max <= 127.0 => ParamKind::Int8,
        Kind::Whole | Kind::Flag => ParamKind::Int32,
    }
}

const COUNT: usize = tunables::mavlink_count();

const fn build() -> [ParamDef; COUNT] {
    let first = &TUNABLES[0];
    let mut out = [ParamDef {
        name: "",
        kind: ParamKind::Real32,
        min: 0.0,
        max: 0.0,
        tunable: first,
    }; COUNT];
    let (mut i, mut k) = (0, 0);
    while i < TUNABLES.len() {
        let t = &TUNABLES[i];
        if let Some(name) = t.mavlink {
            out[k] = ParamDef {
                name,
                kind: wire_kind(name, t),
                min: t.min as f32,
                max: t.max as f32,
                tunable: t,
            };
            k += 1;
        }
        i += 1;
    }
    out
}

/// Every parameter, in index order (the order `PARAM_REQUEST_LIST` sends them in): the rows of
/// [`TUNABLES`] with a MAVLink id, in the table's order. Nothing here is written twice: names,
/// ranges and defaults are the table's.
pub const PARAMS: [ParamDef; COUNT] = build();

/// The index of the parameter called `name`.
pub fn index_of(name: &str) -> Option<usize> {
    PARAMS.iter().position(|p| p.name == name)
}

/// Why a value or a file was refused.
#[derive(Debug, Clone, PartialEq)]
pub enum ParamError {
    /// No parameter of that name.
    Unknown(String),
    /// Outside the parameter's range, or not an integer for an integer parameter.
    OutOfRange {
        /// The parameter.
        name: &'static str,
        /// The value given.
        value: f32,
    },
    /// The autopilot refused the combination.
    Refused(String),
}

impl std::fmt::Display for ParamError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Self::Unknown(n) => write!(f, "unknown parameter '{}'", crate::input::printable(n)),
            Self::OutOfRange { name, value } => {
                let d = PARAMS.iter().find(|p| p.name == *name);
                match d {
                    Some(d) if d.kind != ParamKind::Real32 => write!(
                        f,
                        "{name} must be a whole number in [{}, {}], got {value}",
                        d.min, d.max
                    ),
                    Some(d) => write!(f, "{name} must be in [{}, {}], got {value}", d.min, d.max),
                    None => write!(f, "{name}: bad value {value}"),
                }
            }
            Self::Refused(m) => write!(f, "{m}"),
        }
    }
}

impl std::error::Error for ParamError {}

/// Why a `.parm` text was refused: the line (1-based) and what is wrong with it, or the
/// combination of its values.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum ParmFileError {
    /// A line that is not `NAME VALUE`.
    #[error("line {line}: expected 'NAME VALUE', got '{text}'")]
    Shape {
        /// The line.
        line: usize,
        /// Its text, comment removed.
        text: String,
    },
    /// A value that is not a number.
    #[error("line {line}: {name}: '{value}' is not a number")]
    NotANumber {
        /// The line.
        line: usize,
        /// The parameter.
        name: String,
        /// The value as written.
        value: String,
    },
    /// A parameter that is unknown or whose value is refused.
    #[error("line {line}: {source}")]
    Param {
        /// The line.
        line: usize,
        /// Why.
        source: ParamError,
    },
    /// The values together are refused (no one line is at fault).
    #[error(transparent)]
    Config(ParamError),
}

impl ParmFileError {
    /// The line at fault, if one is.
    pub fn line(&self) -> Option<usize> {
        match self {
            Self::Shape { line, .. } | Self::NotANumber { line, .. } | Self::Param { line, .. } => {
                Some(*line)
            }
            Self::Config(_) => None,
        }
    }
}

/// The values of every parameter, index-aligned with [`PARAMS`].
#[derive(Debug, Clone, PartialEq)]
pub struct Params {
    values: Vec<f32>,
}

/// The `f64` whose shortest decimal is the `f32`'s (0.2f32 gives 0.2, not 0.20000000298…), so
/// a value typed in a ground station reaches the autopilot as typed.
pub fn wide(v: f32) -> f64 {
    v.to_string().parse().unwrap_or(f64::from(v))
}

impl Default for Params {
    /// Every parameter at the table's default.
    fn default() -> Self {
        Self {
            values: PARAMS.iter().map(|d| d.tunable.default as f32).collect(),
        }
    }
}

impl Params {
    /// The value of `name` (0 for an unknown name).
    pub fn get(&self, name: &str) -> f32 {
        index_of(name).map_or(0.0, |i| self.values[i])
    }

    /// The value at `index`.
    pub fn at(&self, index: usize) -> Option<f32> {
        self.values.get(index).copied()
    }

    /// How many parameters there are.
    pub fn len(&self) -> usize {
        self.values.len()
    }

    /// Always false: there are parameters.
    pub fn is_empty(&self) -> bool {
        self.values.is_empty()
    }

    /// A note for the operator when `name` is a setting of another law than the one
    /// `TL_GUIDANCE` chooses: the value is kept (for when that law is chosen) but does nothing
    /// now. `None` when it applies.
    pub fn unused_note(&self, name: &str) -> Option<String> {
        let t = tunables::by_mavlink(name)?;
        let kind = GuidanceKind::from_number(self.get("TL_GUIDANCE") as i64).ok()?;
        // Short enough for one STATUSTEXT (50 bytes): "TL_CORR_RATIO kept, unused: paper's law only".
        (!t.laws.applies_to(kind)).then(|| format!("{name} kept, unused: {}", t.laws.label()))
    }

    /// The autopilot configuration these parameters give, starting from `base` for everything
    /// no parameter sets (the filter's tuning).
    ///
    /// # Errors
    ///
    /// [`ParamError::Refused`] when the autopilot refuses the combination.
    pub fn to_config(&self, base: &AutopilotConfig) -> Result<AutopilotConfig, ParamError> {
        // A parameter still at the f32 of the base value means the base value itself.
        let f = |n: &str| wide(self.get(n));
        let keep = |n: &str, b: f64| if self.get(n) == b as f32 { b } else { f(n) };
        let kind = GuidanceKind::from_number(self.get("TL_GUIDANCE") as i64)
            .map_err(|e| ParamError::Refused(e.to_string()))?;
        // A change of law brings the law's own configuration (the line-following laws come
        // with Tramline's estimation and their own arrival radius); otherwise the base's.
        let switched = base.guidance.kind() != kind;
        let preset = if switched {
            // What robot.toml says of the robot stays: the filter, the antenna's place and the
            // delays measured on it.
            AutopilotConfig {
                filter: base.filter,
                gps_lever_forward_m: base.gps_lever_forward_m,
                gps_lever_right_m: base.gps_lever_right_m,
                command_latency_s: base.command_latency_s,
                max_wheel_accel_mps2: base.max_wheel_accel_mps2,
                ..AutopilotConfig::for_guidance(kind)
            }
        } else {
            *base
        };
        let radius = if switched {
            preset.guidance.arrival_radius_m()
        } else {
            f("WP_RADIUS")
        };
        let mut guidance = preset
            .guidance
            .with_cruise_speed(f("WP_SPEED"))
            .with_arrival_radius(radius);
        if let Guidance::Paper(mut a) = guidance {
            a.params.deadband_deg = f("TL_DEADBAND");
            a.params.correction_ratio = f("TL_CORR_RATIO");
            a.params.turn_rate_dps = f("TL_TURN_RATE");
            a.params.facing_tolerance_deg = f("TL_FACE_TOL");
            a.params.min_turn_rate_dps = a.params.min_turn_rate_dps.min(a.params.turn_rate_dps);
            guidance = Guidance::Paper(a);
        }
        let mode = CalibrationMode::from_code(self.get("TL_CAL_MODE") as i64)
            .map_err(|e| ParamError::Refused(e.to_string()))?;
        let calibration = mode.calibration(
            f("TL_COMPASS_OFS"),
            FiveCoefficient {
                a_deg: f("TL_DEV_A"),
                b_deg: f("TL_DEV_B"),
                c_deg: f("TL_DEV_C"),
                d_deg: f("TL_DEV_D"),
                e_deg: f("TL_DEV_E"),
            },
        );
        let cfg = AutopilotConfig {
            guidance,
            calibration,
            track_width_m: f("TL_TRACK_W"),
            max_wheel_speed_mps: keep("TL_MAX_WHEEL", base.max_wheel_speed_mps),
            gps_timeout_s: f("TL_GPS_TMO"),
            compass_timeout_s: f("TL_CMP_TMO"),
            ..preset
        };
        calibration
            .validate()
            .map_err(|e| ParamError::Refused(e.to_string()))?;
        cfg.validate()
            .map_err(|e| ParamError::Refused(format!("autopilot refused it: {e}")))
    }

    /// The mission runner's configuration: [`Params::to_config`] and `TL_APPROACH`.
    ///
    /// # Errors
    ///
    /// As [`Params::to_config`].
    pub fn to_runner_config(&self, base: &AutopilotConfig) -> Result<RunnerConfig, ParamError> {
        Ok(RunnerConfig {
            autopilot: self.to_config(base)?,
            approach_m: wide(self.get("TL_APPROACH")),
            max_leg_m: wide(self.get("TL_MAX_LEG")),
        })
    }

    /// Checks `value` against `name`'s definition.
    fn check(index: usize, value: f32) -> Result<f32, ParamError> {
        let d = &PARAMS[index];
        let whole = d.kind == ParamKind::Real32 || value.fract() == 0.0;
        if !value.is_finite() || value < d.min || value > d.max || !whole {
            return Err(ParamError::OutOfRange {
                name: d.name,
                value,
            });
        }
        Ok(value)
    }

    /// Sets `name` to `value` if the value is in range and the autopilot accepts the result;
    /// returns the parameter's index and the configuration it gives. Unchanged on error.
    ///
    /// # Errors
    ///
    /// [`ParamError`] naming what is wrong.
    pub fn set(
        &mut self,
        name: &str,
        value: f32,
        base: &AutopilotConfig,
    ) -> Result<(usize, RunnerConfig), ParamError> {
        let i = index_of(name).ok_or_else(|| ParamError::Unknown(name.to_string()))?;
        let value = Self::check(i, value)?;
        let mut next = self.clone();
        next.values[i] = value;
        let cfg = next.to_runner_config(base)?;
        *self = next;
        Ok((i, cfg))
    }

    /// The file's text: every parameter, one `NAME VALUE` a line.
    pub fn to_text(&self) -> String {
        let mut s = String::from("# tramline parameters: NAME VALUE (written by tramline run)\n");
        for (d, v) in PARAMS.iter().zip(&self.values) {
            let _ = writeln!(s, "{} {}", d.name, v);
        }
        s
    }

    /// Sets every `NAME VALUE` line of `text` (a `.parm` file, as `tramline run --defaults`
    /// takes) over these parameters, each checked as a PARAM_SET is; returns how many were
    /// set. Unchanged on error.
    ///
    /// # Errors
    ///
    /// [`ParmFileError`] naming the first line that is wrong.
    pub fn apply_text(
        &mut self,
        text: &str,
        base: &AutopilotConfig,
    ) -> Result<usize, ParmFileError> {
        let mut next = self.clone();
        let mut n = 0;
        for (line, name, v) in parm_lines(text) {
            next.set(name, v?, base)
                .map_err(|source| ParmFileError::Param { line, source })?;
            n += 1;
        }
        *self = next;
        Ok(n)
    }

    /// Parameters from a file's text: the defaults, overridden by every line.
    ///
    /// # Errors
    ///
    /// [`ParmFileError`] naming the first line that is wrong, or [`ParmFileError::Config`] when the
    /// values together are refused.
    pub fn from_text(text: &str, base: &AutopilotConfig) -> Result<Self, ParmFileError> {
        let mut p = Self::default();
        for (line, name, v) in parm_lines(text) {
            let v = v?;
            let i = index_of(name).ok_or_else(|| ParmFileError::Param {
                line,
                source: ParamError::Unknown(name.to_string()),
            })?;
            p.values[i] =
                Self::check(i, v).map_err(|source| ParmFileError::Param { line, source })?;
        }
        p.to_config(base).map_err(ParmFileError::Config)?;
        Ok(p)
    }
}

/// The `NAME VALUE` lines of a `.parm` text (a comma also separates; `#` starts a comment;
/// blank lines skipped), each with its 1-based line number and its value parsed; a line that
/// is not `NAME VALUE` comes with its name `""` and the error.
fn parm_lines(text: &str) -> impl Iterator<Item = (usize, &str, Result<f32, ParmFileError>)> + '_ {
    text.lines().enumerate().filter_map(|(k, raw)| {
        let n = k + 1;
        let line = raw.split('#').next().unwrap_or("").trim();
        if line.is_empty() {
            return None;
        }
        let mut it = line
            .split(|c: char| c == ',' || c.is_whitespace())
            .filter(|t| !t.is_empty());
        let (Some(name), Some(value), None) = (it.next(), it.next(), it.next()) else {
            return Some((
                n,
                "",
                Err(ParmFileError::Shape {
                    line: n,
                    text: line.to_string(),
                }),
            ));
        };
        let v = value.parse().map_err(|_| ParmFileError::NotANumber {
            line: n,
            name: name.to_string(),
            value: value.to_string(),
        });
        Some((n, name, v))
    })
}

/// The first line of the generated parameter table in docs/run.md.
pub const DOCS_BEGIN: &str = "<!-- parameters: generated by `tramline params --docs docs/run.md` from core/src/tunables.rs; do not edit -->";
/// The line after the generated parameter table.
pub const DOCS_END: &str = "<!-- end of parameters -->";

/// Why a documentation page could not take the parameter table.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum DocsError {
    /// The page lacks the begin or the end marker (or has them in the wrong order).
    #[error("the page has no '{DOCS_BEGIN}' ... '{DOCS_END}' section to replace")]
    NoSection,
}

/// The parameter table as documentation shows it (Markdown): id, wire type, unit, range,
/// default, and what it does with its codes and the laws it applies to.
pub fn markdown_table() -> String {
    let mut s = String::from(
        "| name | type | unit | range | default | what |\n|---|---|---|---|---|---|\n",
    );
    for d in &PARAMS {
        let t = d.tunable;
        let unit = tunables::unit_symbol(t.unit).unwrap_or("");
        let _ = writeln!(
            s,
            "| `{}` | {} | {} | {} … {} | {} | {} |",
            d.name,
            d.kind.name(),
            unit,
            d.min,
            d.max,
            t.default as f32,
            t.describe().replace('|', "\\|"),
        );
    }
    s
}

/// `page` with its generated parameter section (between [`DOCS_BEGIN`] and [`DOCS_END`])
/// replaced by [`markdown_table`].
///
/// # Errors
///
/// [`DocsError::NoSection`] when the markers are missing.
pub fn with_docs_table(page: &str) -> Result<String, DocsError> {
    let a = page.find(DOCS_BEGIN).ok_or(DocsError::NoSection)? + DOCS_BEGIN.len();
    let b = page[a..].find(DOCS_END).ok_or(DocsError::NoSection)? + a;
    Ok(format!(
        "{}\n\n{}\n{}",
        &page[..a],
        markdown_table(),
        &page[b..]
    ))
}

/// Where the parameters live, and what loading them found.
#[derive(Debug)]
pub struct ParamStore {
    path: PathBuf,
}

/// What [`ParamStore::load`] did.
#[derive(Debug)]
pub struct Loaded {
    /// The parameters (defaults when there was no file or it was refused).
    pub params: Params,
    /// A warning for the operator, when the file was refused or had no check line.
    pub warning: Option<String>,
    /// True when the file was refused (moved aside) and the defaults are in use.
    pub refused: bool,
}

impl ParamStore {
    /// The store in `state_dir` (created on the first save).
    pub fn new(state_dir: &Path) -> Self {
        Self {
            path: state_dir.join("params.parm"),
        }
    }

    /// The file's path.
    pub fn path(&self) -> &Path {
        &self.path
    }

    /// Reads the file (see [`crate::persist`]). A missing file gives the defaults; a file
    /// without a check line (edited by hand) is used, with a warning; a file whose check
    /// does not match or that does not parse is moved aside to `params.parm.bad-N` (never
    /// deleted) and the defaults are used, with a warning that names the file, the line or the
    /// reason, and where the file went.
    ///
    /// # Errors
    ///
    /// An I/O error reading the file or moving it aside.
    pub fn load(&self, base: &AutopilotConfig) -> std::io::Result<Loaded> {
        let outcome = persist::load(&self.path, persist::Format::Lines, |text| {
            Params::from_text(text, base)
        })?;
        let warning = outcome.warning().map(str::to_string);
        let refused = matches!(outcome, persist::Outcome::Refused(_));
        Ok(Loaded {
            params: outcome.value().unwrap_or_default(),
            warning,
            refused,
        })
    }

    /// Writes `params` atomically with a check line (see [`crate::persist`]).
    ///
    /// # Errors
    ///
    /// The I/O error; the old file is intact on error.
    pub fn save(&self, params: &Params) -> std::io::Result<()> {
        persist::save(&self.path, persist::Format::Lines, &params.to_text())
    }
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used)]
    use super::*;

    #[test]
    fn ids_fit_sixteen_bytes_and_are_unique() {
        for (i, d) in PARAMS.iter().enumerate() {
            assert!(d.name.len() <= 16, "{}", d.name);
            assert_eq!(index_of(d.name), Some(i));
        }
    }

    #[test]
    fn defaults_give_the_default_config() {
        let base = AutopilotConfig::default();
        let p = Params::default();
        assert_eq!(p.to_config(&base).unwrap(), base);
        assert_eq!(p.get("TL_DEADBAND"), 3.0);
        assert_eq!(p.get("WP_RADIUS"), 0.2);
    }

    #[test]
    fn set_applies_and_refuses() {
        let base = AutopilotConfig::default();
        let mut p = Params::default();
        let (_, cfg) = p.set("TL_DEADBAND", 5.0, &base).unwrap();
        let Guidance::Paper(a) = cfg.autopilot.guidance else {
            panic!("the paper's law")
        };
        assert_eq!(a.params.deadband_deg, 5.0);
        assert!(p.set("TL_DEADBAND", 99.0, &base).is_err());
        assert!(p.set("TL_CAL_MODE", 1.5, &base).is_err());
        assert!(p.set("NOPE", 1.0, &base).is_err());
        assert_eq!(p.get("TL_DEADBAND"), 5.0);
    }

    #[test]
    fn tl_guidance_selects_every_law_with_its_own_configuration() {
        let base = AutopilotConfig::default();
        for kind in GuidanceKind::ALL {
            let mut p = Params::default();
            let (_, cfg) = p.set("TL_GUIDANCE", kind.number() as f32, &base).unwrap();
            let cfg = cfg.autopilot;
            assert_eq!(cfg.guidance.kind(), kind);
            let preset = AutopilotConfig::for_guidance(kind);
            assert_eq!(cfg.compass_bias, preset.compass_bias, "{kind:?}");
            assert_eq!(cfg.compass_lag_s, preset.compass_lag_s, "{kind:?}");
            assert_eq!(cfg.command_latency_s, preset.command_latency_s, "{kind:?}");
            assert_eq!(
                cfg.max_wheel_accel_mps2, preset.max_wheel_accel_mps2,
                "{kind:?}"
            );
            assert_eq!(
                cfg.guidance.arrival_radius_m(),
                preset.guidance.arrival_radius_m(),
                "{kind:?}"
            );
        }
        assert!(Params::default().set("TL_GUIDANCE", 9.0, &base).is_err());
        // A robot's GPS antenna 0.35 m ahead of the axle and 0.1 m right (robot.toml) is where
        // it is whichever law steers: switching the law used to put it back on the axle.
        let robot = AutopilotConfig {
            gps_lever_forward_m: 0.35,
            gps_lever_right_m: 0.1,
            command_latency_s: Some(0.02),
            max_wheel_accel_mps2: Some(1.0),
            ..AutopilotConfig::default()
        };
        let (_, cfg) = Params::default()
            .set(
                "TL_GUIDANCE",
                GuidanceKind::Tramline.number() as f32,
                &robot,
            )
            .unwrap();
        assert_eq!(cfg.autopilot.gps_lever_forward_m, 0.35);
        assert_eq!(cfg.autopilot.gps_lever_right_m, 0.1);
        assert_eq!(cfg.autopilot.command_latency(), 0.02);
        assert_eq!(cfg.autopilot.wheel_accel_limit_mps2(), 1.0);
        // Unless the robot says, each law keeps its own assumption.
        let (_, cfg) = Params::default()
            .set("TL_GUIDANCE", GuidanceKind::Stanley.number() as f32, &base)
            .unwrap();
        assert_eq!(
            cfg.autopilot.command_latency(),
            AutopilotConfig::COMMAND_LATENCY_S
        );
        assert_eq!(base.command_latency(), 0.0);
    }

    #[test]
    fn text_round_trips_and_names_the_bad_line() {
        let base = AutopilotConfig::default();
        let mut p = Params::default();
        p.set("WP_SPEED", 0.5, &base).unwrap();
        let q = Params::from_text(&p.to_text(), &base).unwrap();
        assert_eq!(p, q);
        let err = Params::from_text("WP_SPEED 1\nWP_RADIUS abc\n", &base).unwrap_err();
        assert_eq!(err.line(), Some(2));
        let err = Params::from_text("# c\n\nBOGUS 1\n", &base).unwrap_err();
        assert_eq!(err.line(), Some(3));
    }

    /// The MAVLink face is core's table: the ids in its order, its ranges and defaults, and
    /// each parameter that is part of the autopilot's configuration reaches it (set to another
    /// value, the configuration the table reads changes) under the laws it applies to, and is
    /// kept but reported unused under the others.
    #[test]
    fn the_mavlink_face_is_the_table() {
        let ids: Vec<_> = TUNABLES.iter().filter_map(|t| t.mavlink).collect();
        let names: Vec<_> = PARAMS.iter().map(|d| d.name).collect();
        assert_eq!(names, ids);
        let base = AutopilotConfig::default();
        let p = Params::default();
        let cfg = p.to_runner_config(&base).unwrap();
        for d in &PARAMS {
            let t = d.tunable;
            assert_eq!(p.get(d.name), t.default as f32, "{}", d.name);
            assert_eq!((d.min, d.max), (t.min as f32, t.max as f32), "{}", d.name);
            let Some(read) = t.config_value else { continue };
            let Some(now) = read(&cfg) else { continue };
            assert!(
                (now - t.default).abs() < 1e-6,
                "{}: {now} vs {}",
                d.name,
                t.default
            );
        }
        for kind in GuidanceKind::ALL {
            let mut under = Params::default();
            under
                .set("TL_GUIDANCE", kind.number() as f32, &base)
                .unwrap();
            for d in &PARAMS {
                let t = d.tunable;
                let Some(read) = t.config_value else { continue };
                if d.name == "TL_GUIDANCE" || d.kind != ParamKind::Real32 {
                    continue;
                }
                let before = under.to_runner_config(&base).unwrap();
                let v = (t.default + 0.25 * (t.max - t.default)) as f32;
                let mut next = under.clone();
                let Ok((_, after)) = next.set(d.name, v, &base) else {
                    continue; // a combination the autopilot refuses
                };
                let applies = t.laws.applies_to(kind);
                if read(&before).is_some() && applies {
                    assert_ne!(read(&after), read(&before), "{} under {kind:?}", d.name);
                }
                assert_eq!(
                    next.unused_note(d.name).is_none(),
                    applies,
                    "{} under {kind:?}",
                    d.name
                );
                if !applies {
                    assert_eq!(after, before, "{} changed {kind:?}'s configuration", d.name);
                }
            }
        }
    }

    #[test]
    fn the_calibration_codes_are_the_tables() {
        let base = AutopilotConfig::default();
        for mode in CalibrationMode::ALL {
            let mut p = Params::default();
            let (_, cfg) = p.set("TL_CAL_MODE", mode.code() as f32, &base).unwrap();
            assert_eq!(CalibrationMode::of(&cfg.autopilot.calibration), mode);
        }
        assert_eq!(
            Params::default().get("TL_COMPASS_OFS"),
            tramline_core::paper::COMPASS_OFFSET_DEG as f32
        );
    }

    #[test]
    fn the_committed_docs_table_is_the_generated_one() {
        let path = concat!(env!("CARGO_MANIFEST_DIR"), "/../docs/run.md");
        let page = std::fs::read_to_string(path).unwrap();
        assert!(
            with_docs_table(&page).unwrap() == page,
            "docs/run.md's parameter table is stale: run `cargo run -p tramline-bridge -- params --docs docs/run.md`"
        );
        assert_eq!(with_docs_table("no markers"), Err(DocsError::NoSection));
    }

    #[test]
    fn a_bad_file_is_moved_aside_not_lost() {
        let dir = tempfile::tempdir().unwrap();
        let store = ParamStore::new(dir.path());
        std::fs::write(store.path(), "WP_SPEED fast\n").unwrap();
        let l = store.load(&AutopilotConfig::default()).unwrap();
        let w = l.warning.unwrap();
        assert!(w.contains("params.parm: line 1"), "{w}");
        assert!(!store.path().exists());
        let aside = dir.path().join("params.parm.bad-1");
        assert_eq!(std::fs::read_to_string(aside).unwrap(), "WP_SPEED fast\n");
        store.save(&l.params).unwrap();
        assert!(
            store
                .load(&AutopilotConfig::default())
                .unwrap()
                .warning
                .is_none()
        );
    }
}
