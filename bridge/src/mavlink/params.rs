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
use tramline_core::calibrate::{Calibration, FiveCoefficient, fit_five_coefficient, paper_table1};
use tramline_core::guide::{Guidance, GuidanceKind};
use tramline_core::runner::RunnerConfig;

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

/// One parameter's definition.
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
    /// What it does, with its unit.
    pub doc: &'static str,
}

const fn def(
    name: &'static str,
    kind: ParamKind,
    min: f32,
    max: f32,
    doc: &'static str,
) -> ParamDef {
    ParamDef {
        name,
        kind,
        min,
        max,
        doc,
    }
}

use ParamKind::{Int8, Int32, Real32};

/// Every parameter, in index order (the order `PARAM_REQUEST_LIST` sends them in).
pub const PARAMS: &[ParamDef] = &[
    def(
        "WP_SPEED",
        Real32,
        0.0,
        10.0,
        "cruise speed in AUTO, GUIDED and RTL, m/s",
    ),
    def(
        "WP_RADIUS",
        Real32,
        0.01,
        50.0,
        "a waypoint is reached within this distance, m",
    ),
    def(
        "FS_GCS_ENABLE",
        Int8,
        0.0,
        2.0,
        "ground station failsafe: 0 off, 1 FS_ACTION when no heartbeat for FS_TIMEOUT, 2 the same but AUTO continues its mission",
    ),
    def(
        "FS_TIMEOUT",
        Real32,
        0.5,
        120.0,
        "ground station failsafe timeout, s",
    ),
    def(
        "ARMING_CHECK",
        Int32,
        0.0,
        1.0,
        "1: run the pre-arm checks, 0: skip them",
    ),
    def(
        "TL_DEADBAND",
        Real32,
        0.0,
        45.0,
        "angular correction dead band, deg (paper: 3)",
    ),
    def(
        "TL_CORR_RATIO",
        Real32,
        0.0,
        1.0,
        "fraction the side towards the target slows (paper: 0.1)",
    ),
    def(
        "TL_GUIDANCE",
        Int8,
        0.0,
        3.0,
        "guidance law: 0 the paper's angular correction, 1 pure pursuit, 2 Stanley, 3 Tramline's line follower",
    ),
    def(
        "TL_TURN_RATE",
        Real32,
        0.1,
        360.0,
        "highest in-place turn rate, deg/s",
    ),
    def(
        "TL_FACE_TOL",
        Real32,
        0.01,
        45.0,
        "in-place turn ends within this heading error, deg",
    ),
    def(
        "TL_CAL_MODE",
        Int8,
        0.0,
        2.0,
        "compass calibration: 0 none, 1 single offset, 2 five coefficients",
    ),
    def(
        "TL_COMPASS_OFS",
        Real32,
        -180.0,
        180.0,
        "single offset subtracted from compass readings, deg (paper: 9.21)",
    ),
    def(
        "TL_DEV_A",
        Real32,
        -90.0,
        90.0,
        "deviation model A (constant), deg",
    ),
    def(
        "TL_DEV_B",
        Real32,
        -90.0,
        90.0,
        "deviation model B (sin h), deg",
    ),
    def(
        "TL_DEV_C",
        Real32,
        -90.0,
        90.0,
        "deviation model C (cos h), deg",
    ),
    def(
        "TL_DEV_D",
        Real32,
        -90.0,
        90.0,
        "deviation model D (sin 2h), deg",
    ),
    def(
        "TL_DEV_E",
        Real32,
        -90.0,
        90.0,
        "deviation model E (cos 2h), deg",
    ),
    def(
        "TL_TRACK_W",
        Real32,
        0.1,
        10.0,
        "distance between left and right wheels, m",
    ),
    def(
        "TL_MAX_WHEEL",
        Real32,
        0.1,
        20.0,
        "wheel speed at full motor command, m/s",
    ),
    def(
        "TL_GPS_TMO",
        Real32,
        0.1,
        60.0,
        "stop when no usable GPS fix for this long, s",
    ),
    def(
        "TL_CMP_TMO",
        Real32,
        0.1,
        60.0,
        "stop when no valid compass heading for this long, s",
    ),
    def(
        "TL_ARM_FIX",
        Int8,
        1.0,
        5.0,
        "least GGA fix quality to arm: 1 GPS, 2 DGPS, 4 RTK fixed, 5 RTK float or fixed",
    ),
    def(
        "TL_MAN_SPEED",
        Real32,
        0.0,
        5.0,
        "wheel speed at full stick in MANUAL, m/s",
    ),
    def(
        "TL_APPROACH",
        Real32,
        0.0,
        20.0,
        "slow down over this distance before a waypoint where the robot stops, m (0: off)",
    ),
    def(
        "FS_ACTION",
        Int8,
        0.0,
        2.0,
        "ground station failsafe action: 0 report only, 1 RTL, 2 HOLD",
    ),
    def(
        "TL_FS_GPS_S",
        Real32,
        0.0,
        60.0,
        "HOLD when the fix is below TL_ARM_FIX quality for this long, s (0: off)",
    ),
    def(
        "TL_FS_CMP_S",
        Real32,
        0.0,
        60.0,
        "HOLD when the compass alarms or the filter rejects it for this long, s (0: off)",
    ),
    def(
        "BATT_LOW_VOLT",
        Real32,
        0.0,
        100.0,
        "low battery failsafe below this, V (0: below robot.toml motors.low_battery_v)",
    ),
    def(
        "BATT_LOW_TIMER",
        Real32,
        0.0,
        120.0,
        "the battery must stay low this long to trigger, s",
    ),
    def(
        "BATT_FS_LOW_ACT",
        Int8,
        0.0,
        2.0,
        "low battery action: 0 report only, 1 RTL, 2 HOLD",
    ),
    def(
        "BATT_CRT_VOLT",
        Real32,
        0.0,
        100.0,
        "critical battery failsafe below this, V (0: off)",
    ),
    def(
        "BATT_FS_CRT_ACT",
        Int8,
        0.0,
        2.0,
        "critical battery action: 0 report only, 1 RTL, 2 HOLD",
    ),
    def(
        "FENCE_ENABLE",
        Int8,
        0.0,
        1.0,
        "1: the geofence (the mission's .plan geoFence, FENCE_RADIUS) is enforced",
    ),
    def(
        "FENCE_ACTION",
        Int8,
        0.0,
        2.0,
        "fence action: 0 report only, 1 RTL, 2 HOLD",
    ),
    def(
        "FENCE_MARGIN",
        Real32,
        0.0,
        100.0,
        "act when the robot, 1 s ahead, would be closer than this to the fence, m",
    ),
    def(
        "FENCE_RADIUS",
        Real32,
        0.0,
        10000.0,
        "a circle fence of this radius around home, m (0: none)",
    ),
];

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
            Self::Unknown(n) => write!(f, "unknown parameter '{n}'"),
            Self::OutOfRange { name, value } => {
                let d = PARAMS.iter().find(|p| p.name == *name);
                match d {
                    Some(d) if d.kind != Real32 => write!(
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

fn paper_five() -> FiveCoefficient {
    fit_five_coefficient(&paper_table1()).unwrap_or(FiveCoefficient {
        a_deg: 0.0,
        b_deg: 0.0,
        c_deg: 0.0,
        d_deg: 0.0,
        e_deg: 0.0,
    })
}

impl Default for Params {
    fn default() -> Self {
        let mut p = Self {
            values: vec![0.0; PARAMS.len()],
        };
        p.put("FS_GCS_ENABLE", 0.0);
        p.put("FS_TIMEOUT", 5.0);
        p.put("ARMING_CHECK", 1.0);
        p.put("TL_ARM_FIX", 5.0);
        p.put("TL_MAN_SPEED", 1.0);
        p.put("TL_APPROACH", 1.5);
        p.put("FS_ACTION", 2.0);
        p.put("TL_FS_GPS_S", 5.0);
        p.put("TL_FS_CMP_S", 3.0);
        p.put("BATT_LOW_TIMER", 10.0);
        p.put("FENCE_ACTION", 2.0);
        p.put("FENCE_MARGIN", 2.0);
        let five = paper_five();
        p.put("TL_DEV_A", five.a_deg as f32);
        p.put("TL_DEV_B", five.b_deg as f32);
        p.put("TL_DEV_C", five.c_deg as f32);
        p.put("TL_DEV_D", five.d_deg as f32);
        p.put("TL_DEV_E", five.e_deg as f32);
        p.put("TL_COMPASS_OFS", 9.21);
        p.absorb_config(&AutopilotConfig::default());
        p
    }
}

impl Params {
    fn put(&mut self, name: &str, v: f32) {
        if let Some(i) = index_of(name) {
            self.values[i] = v;
        }
    }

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

    /// Copies the autopilot configuration's values into the parameters.
    fn absorb_config(&mut self, c: &AutopilotConfig) {
        self.put("WP_SPEED", c.guidance.cruise_speed_mps() as f32);
        self.put("WP_RADIUS", c.guidance.arrival_radius_m() as f32);
        self.put("TL_GUIDANCE", c.guidance.kind().number() as f32);
        // The band, ratio and in-place turn are the paper's law's own; the line-following laws
        // leave them as they were.
        if let Guidance::Paper(a) = c.guidance {
            let g = a.params;
            self.put("TL_DEADBAND", g.deadband_deg as f32);
            self.put("TL_CORR_RATIO", g.correction_ratio as f32);
            self.put("TL_TURN_RATE", g.turn_rate_dps as f32);
            self.put("TL_FACE_TOL", g.facing_tolerance_deg as f32);
        }
        match c.calibration {
            Calibration::None => self.put("TL_CAL_MODE", 0.0),
            Calibration::PaperOffset { offset_deg } => {
                self.put("TL_CAL_MODE", 1.0);
                self.put("TL_COMPASS_OFS", offset_deg as f32);
            }
            Calibration::FiveCoefficient(m) => {
                self.put("TL_CAL_MODE", 2.0);
                self.put("TL_DEV_A", m.a_deg as f32);
                self.put("TL_DEV_B", m.b_deg as f32);
                self.put("TL_DEV_C", m.c_deg as f32);
                self.put("TL_DEV_D", m.d_deg as f32);
                self.put("TL_DEV_E", m.e_deg as f32);
            }
        }
        self.put("TL_TRACK_W", c.track_width_m as f32);
        self.put("TL_MAX_WHEEL", c.max_wheel_speed_mps as f32);
        self.put("TL_GPS_TMO", c.gps_timeout_s as f32);
        self.put("TL_CMP_TMO", c.compass_timeout_s as f32);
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
            AutopilotConfig {
                filter: base.filter,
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
        let calibration = match self.get("TL_CAL_MODE") as i64 {
            0 => Calibration::None,
            1 => Calibration::PaperOffset {
                offset_deg: f("TL_COMPASS_OFS"),
            },
            _ => Calibration::FiveCoefficient(FiveCoefficient {
                a_deg: f("TL_DEV_A"),
                b_deg: f("TL_DEV_B"),
                c_deg: f("TL_DEV_C"),
                d_deg: f("TL_DEV_D"),
                e_deg: f("TL_DEV_E"),
            }),
        };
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
        })
    }

    /// Checks `value` against `name`'s definition.
    fn check(index: usize, value: f32) -> Result<f32, ParamError> {
        let d = &PARAMS[index];
        let whole = d.kind == Real32 || value.fract() == 0.0;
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
    /// `(line, message)` of the first line that is wrong (1-based).
    pub fn apply_text(
        &mut self,
        text: &str,
        base: &AutopilotConfig,
    ) -> Result<usize, (usize, String)> {
        let mut next = self.clone();
        let mut n = 0;
        for (k, raw) in text.lines().enumerate() {
            let line = raw.split('#').next().unwrap_or("").trim();
            if line.is_empty() {
                continue;
            }
            let mut it = line
                .split(|c: char| c == ',' || c.is_whitespace())
                .filter(|t| !t.is_empty());
            let (Some(name), Some(value), None) = (it.next(), it.next(), it.next()) else {
                return Err((k + 1, format!("expected 'NAME VALUE', got '{line}'")));
            };
            let v: f32 = value
                .parse()
                .map_err(|_| (k + 1, format!("{name}: '{value}' is not a number")))?;
            next.set(name, v, base)
                .map_err(|e| (k + 1, e.to_string()))?;
            n += 1;
        }
        *self = next;
        Ok(n)
    }

    /// Parameters from a file's text: the defaults, overridden by every line.
    ///
    /// # Errors
    ///
    /// `(line, message)` of the first line that is wrong (1-based).
    pub fn from_text(text: &str, base: &AutopilotConfig) -> Result<Self, (usize, String)> {
        let mut p = Self::default();
        for (n, raw) in text.lines().enumerate() {
            let line = raw.split('#').next().unwrap_or("").trim();
            if line.is_empty() {
                continue;
            }
            let mut it = line
                .split(|c: char| c == ',' || c.is_whitespace())
                .filter(|t| !t.is_empty());
            let (Some(name), Some(value), None) = (it.next(), it.next(), it.next()) else {
                return Err((n + 1, format!("expected 'NAME VALUE', got '{line}'")));
            };
            let i = index_of(name).ok_or((n + 1, format!("unknown parameter '{name}'")))?;
            let v: f32 = value
                .parse()
                .map_err(|_| (n + 1, format!("{name}: '{value}' is not a number")))?;
            p.values[i] = Self::check(i, v).map_err(|e| (n + 1, e.to_string()))?;
        }
        p.to_config(base).map_err(|e| (0, e.to_string()))?;
        Ok(p)
    }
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
            Params::from_text(text, base).map_err(|(line, msg)| {
                if line == 0 {
                    msg
                } else {
                    format!("line {line}: {msg}")
                }
            })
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
            assert_eq!(
                cfg.guidance.arrival_radius_m(),
                preset.guidance.arrival_radius_m(),
                "{kind:?}"
            );
        }
        assert!(Params::default().set("TL_GUIDANCE", 4.0, &base).is_err());
    }

    #[test]
    fn text_round_trips_and_names_the_bad_line() {
        let base = AutopilotConfig::default();
        let mut p = Params::default();
        p.set("WP_SPEED", 0.5, &base).unwrap();
        let q = Params::from_text(&p.to_text(), &base).unwrap();
        assert_eq!(p, q);
        let err = Params::from_text("WP_SPEED 1\nWP_RADIUS abc\n", &base).unwrap_err();
        assert_eq!(err.0, 2);
        let err = Params::from_text("# c\n\nBOGUS 1\n", &base).unwrap_err();
        assert_eq!(err.0, 3);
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
