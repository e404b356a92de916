//! `robot.toml`: the robot's hardware for `tramline run --config robot.toml` — which port each
//! device is on, at what baud, and the geometry the autopilot needs (antenna lever arm, track
//! width, compass mounting offset). The example for the paper's robot is `bridge/robot.toml`,
//! documented field by field.
//!
//! Every error names the file, the line and the field: a TOML syntax error, an unknown or
//! missing field, a wrong type, or a value out of range.

use std::fmt;
use std::path::{Path, PathBuf};
use std::time::Duration;

use serde::{Deserialize, Serialize};
use thiserror::Error;

use super::driver::Backoff;
use super::driver::roboteq::RoboteqConfig;
use super::port::SerialConnector;

/// The whole file.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RobotToml {
    /// The platform.
    pub robot: RobotSection,
    /// The RTK GPS receiver.
    pub gps: GpsSection,
    /// The HMR3000 compass.
    pub compass: CompassSection,
    /// The RoboteQ motor controller.
    pub motors: MotorsSection,
    /// Reopening vanished ports.
    #[serde(default)]
    pub reconnect: ReconnectSection,
    /// The flight log (docs/flightlog.md).
    #[serde(default)]
    pub log: LogSection,
}

/// `[log]`: where `tramline run` writes its flight logs and when it starts a new file.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct LogSection {
    /// The log directory (default: STATE_DIR/logs).
    pub dir: Option<std::path::PathBuf>,
    /// A new file after this many MB of messages (0: never).
    pub rotate_mb: f64,
    /// A new file after this many minutes (0: never).
    pub rotate_min: f64,
}

impl Default for LogSection {
    fn default() -> Self {
        Self {
            dir: None,
            rotate_mb: 256.0,
            rotate_min: 60.0,
        }
    }
}

/// `[robot]`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RobotSection {
    /// A name for logs.
    pub name: String,
    /// Distance between the left and right wheels' centres, m.
    pub track_width_m: f64,
    /// Wheel speed at full command (RoboteQ 1000), m/s.
    pub max_speed_mps: f64,
    /// The ports are simulators (`tramline devices --pty`), not hardware: only then does
    /// `tramline run --speedup` other than 1 go with this file.
    #[serde(default)]
    pub simulated: bool,
    /// Run the simulated robot (SITL, as `tramline run` without `--config`) and leave the
    /// ports below alone; the `[log]` section still applies. The Debian package's
    /// `/etc/tramline/robot.toml` ships with this true, so the service flies a simulated robot
    /// until the file is edited for the hardware.
    #[serde(default)]
    pub sitl: bool,
    /// Time from a motor command sent to the motors following it, s, as measured on this
    /// robot (the serial link and the RoboteQ's loop). Left out: each law's own assumption
    /// (0.05 s for the line-following laws, none for the paper's law).
    #[serde(default)]
    pub command_latency_s: Option<f64>,
    /// The fastest a wheel gains or loses speed, m/s² (the RoboteQ's acceleration setting,
    /// `MAC`/`MDEC`, turned into wheel speed; 0 for none). Left out: each law's own
    /// assumption (2 m/s² for the line-following laws, none for the paper's law).
    #[serde(default)]
    pub max_accel_mps2: Option<f64>,
}

/// `[gps]`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct GpsSection {
    /// Serial port path (prefer a stable `/dev/serial/by-id/…` link).
    pub port: PathBuf,
    /// Baud rate.
    #[serde(default = "default_gps_baud")]
    pub baud: u32,
    /// Antenna ahead of the turning centre, m.
    #[serde(default)]
    pub lever_forward_m: f64,
    /// Antenna right of the turning centre, m.
    #[serde(default)]
    pub lever_right_m: f64,
    /// The receiver's output rate, Hz.
    #[serde(default = "default_rate_hz")]
    pub rate_hz: f64,
}

/// `[compass]`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CompassSection {
    /// Serial port path.
    pub port: PathBuf,
    /// Baud rate (the HMR3000's default is 19200).
    #[serde(default = "default_compass_baud")]
    pub baud: u32,
    /// Degrees to subtract from the compass heading before the calibration (the sensor's
    /// mounting); the calibration (TL_CAL_MODE, TL_COMPASS_OFS) applies after.
    #[serde(default)]
    pub mounting_offset_deg: f64,
    /// Send the configuration that enables `$PTNTHPR` at 10 Hz on connection.
    #[serde(default = "yes")]
    pub configure: bool,
}

/// `[motors]`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct MotorsSection {
    /// Serial port path.
    pub port: PathBuf,
    /// Baud rate (the RoboteQ default is 115200).
    #[serde(default = "default_motors_baud")]
    pub baud: u32,
    /// Channel of the left side (the other is the right).
    #[serde(default = "one")]
    pub left_channel: u8,
    /// `^RWD`, ms.
    #[serde(default = "default_watchdog_ms")]
    pub watchdog_ms: u32,
    /// Reply timeout, ms.
    #[serde(default = "default_reply_timeout_ms")]
    pub reply_timeout_ms: u64,
    /// Retries after a `-` or a missing reply.
    #[serde(default = "one_u32")]
    pub retries: u32,
    /// `?FF` / `?V` polling period, ms.
    #[serde(default = "default_poll_ms")]
    pub poll_period_ms: u64,
    /// Send `^ECHOF 1` at start.
    #[serde(default)]
    pub echo_off: bool,
    /// Battery volts (`?V`) below which a low-battery WARNING goes to the ground station; 0
    /// turns it off.
    #[serde(default = "default_low_battery_v")]
    pub low_battery_v: f64,
}

/// `[reconnect]`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ReconnectSection {
    /// First delay, ms.
    #[serde(default = "default_initial_ms")]
    pub initial_ms: u64,
    /// Longest delay, ms.
    #[serde(default = "default_max_ms")]
    pub max_ms: u64,
}

impl Default for ReconnectSection {
    fn default() -> Self {
        Self {
            initial_ms: default_initial_ms(),
            max_ms: default_max_ms(),
        }
    }
}

fn default_gps_baud() -> u32 {
    115_200
}
fn default_compass_baud() -> u32 {
    19_200
}
fn default_motors_baud() -> u32 {
    115_200
}
fn default_rate_hz() -> f64 {
    10.0
}
fn yes() -> bool {
    true
}
fn one() -> u8 {
    1
}
fn one_u32() -> u32 {
    1
}
fn default_watchdog_ms() -> u32 {
    500
}
fn default_reply_timeout_ms() -> u64 {
    100
}
fn default_low_battery_v() -> f64 {
    crate::devices::driver::roboteq::DEFAULT_LOW_BATTERY_V
}
fn default_poll_ms() -> u64 {
    1000
}
fn default_initial_ms() -> u64 {
    100
}
fn default_max_ms() -> u64 {
    2000
}

/// A `robot.toml` that cannot be used.
#[derive(Debug, Clone, PartialEq, Eq, Error)]
pub struct ConfigError {
    /// The file.
    pub file: PathBuf,
    /// 1-based line, when known.
    pub line: Option<usize>,
    /// The field, dotted (`motors.watchdog_ms`), when known.
    pub field: Option<String>,
    /// What is wrong.
    pub message: String,
}

impl fmt::Display for ConfigError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{}", self.file.display())?;
        if let Some(l) = self.line {
            write!(f, ":{l}")?;
        }
        if let Some(field) = &self.field {
            write!(f, ": {field}")?;
        }
        write!(f, ": {}", self.message)
    }
}

/// A field whose value is out of its range (the file and line are added by
/// [`RobotToml::parse`]).
struct Invalid {
    field: String,
    message: String,
}

const BAUDS: [u32; 9] = [
    1200, 2400, 4800, 9600, 19_200, 38_400, 57_600, 115_200, 230_400,
];

impl RobotToml {
    /// Reads and checks a file.
    ///
    /// # Errors
    /// [`ConfigError`] naming the file, line and field.
    pub fn load(path: &Path) -> Result<Self, ConfigError> {
        let text = std::fs::read_to_string(path).map_err(|e| ConfigError {
            file: path.to_path_buf(),
            line: None,
            field: None,
            message: e.to_string(),
        })?;
        Self::parse(path, &text)
    }

    /// Parses and checks `text`, naming `file` in errors.
    ///
    /// # Errors
    /// [`ConfigError`] naming the file, line and field.
    pub fn parse(file: &Path, text: &str) -> Result<Self, ConfigError> {
        let cfg: Self = toml::from_str(text).map_err(|e| {
            let line = e.span().map(|s| line_of(text, s.start));
            let field = e
                .span()
                .and_then(|s| key_at(text, s.start))
                .or_else(|| field_in_message(e.message(), text, e.span().map(|s| s.start)));
            ConfigError {
                file: file.to_path_buf(),
                line,
                field,
                message: e.message().trim().to_string(),
            }
        })?;
        cfg.validate()
            .map_err(|Invalid { field, message }| ConfigError {
                file: file.to_path_buf(),
                line: locate(text, &field),
                field: Some(field),
                message,
            })?;
        Ok(cfg)
    }

    fn validate(&self) -> Result<(), Invalid> {
        let err = |f: &str, m: String| {
            Err(Invalid {
                field: f.to_string(),
                message: m,
            })
        };
        let positive = |f: &str, v: f64| {
            if v.is_finite() && v > 0.0 {
                Ok(())
            } else {
                err(f, format!("must be a positive number, got {v}"))
            }
        };
        let within = |f: &str, v: f64, lo: f64, hi: f64| {
            if v.is_finite() && (lo..=hi).contains(&v) {
                Ok(())
            } else {
                err(f, format!("must be within [{lo}, {hi}], got {v}"))
            }
        };
        let baud = |f: &str, b: u32| {
            if BAUDS.contains(&b) {
                Ok(())
            } else {
                err(f, format!("must be one of {BAUDS:?}, got {b}"))
            }
        };
        let port = |f: &str, p: &Path| {
            if p.as_os_str().is_empty() {
                err(f, "must name a serial port".into())
            } else {
                Ok(())
            }
        };
        within("robot.track_width_m", self.robot.track_width_m, 0.1, 10.0)?;
        positive("robot.max_speed_mps", self.robot.max_speed_mps)?;
        if let Some(l) = self.robot.command_latency_s {
            within("robot.command_latency_s", l, 0.0, 2.0)?;
        }
        if let Some(a) = self.robot.max_accel_mps2 {
            within("robot.max_accel_mps2", a, 0.0, 100.0)?;
        }
        port("gps.port", &self.gps.port)?;
        baud("gps.baud", self.gps.baud)?;
        within("gps.lever_forward_m", self.gps.lever_forward_m, -5.0, 5.0)?;
        within("gps.lever_right_m", self.gps.lever_right_m, -5.0, 5.0)?;
        within("gps.rate_hz", self.gps.rate_hz, 1.0, 50.0)?;
        port("compass.port", &self.compass.port)?;
        baud("compass.baud", self.compass.baud)?;
        within(
            "compass.mounting_offset_deg",
            self.compass.mounting_offset_deg,
            -180.0,
            360.0,
        )?;
        port("motors.port", &self.motors.port)?;
        baud("motors.baud", self.motors.baud)?;
        if !matches!(self.motors.left_channel, 1 | 2) {
            return err(
                "motors.left_channel",
                format!("must be 1 or 2, got {}", self.motors.left_channel),
            );
        }
        within(
            "motors.low_battery_v",
            self.motors.low_battery_v,
            0.0,
            100.0,
        )?;
        if self.motors.watchdog_ms > 65_000 {
            return err(
                "motors.watchdog_ms",
                format!("must be within [0, 65000], got {}", self.motors.watchdog_ms),
            );
        }
        if !(10..=5000).contains(&self.motors.reply_timeout_ms) {
            return err(
                "motors.reply_timeout_ms",
                format!(
                    "must be within [10, 5000], got {}",
                    self.motors.reply_timeout_ms
                ),
            );
        }
        if self.motors.poll_period_ms < 50 {
            return err(
                "motors.poll_period_ms",
                format!("must be at least 50, got {}", self.motors.poll_period_ms),
            );
        }
        if self.reconnect.initial_ms == 0 || self.reconnect.max_ms < self.reconnect.initial_ms {
            return err(
                "reconnect.max_ms",
                "initial_ms must be positive and max_ms at least initial_ms".into(),
            );
        }
        Ok(())
    }

    /// The GPS port.
    pub fn gps_connector(&self) -> SerialConnector {
        SerialConnector::new(&self.gps.port, self.gps.baud)
    }

    /// The compass port.
    pub fn compass_connector(&self) -> SerialConnector {
        SerialConnector::new(&self.compass.port, self.compass.baud)
    }

    /// The motor controller port.
    pub fn motors_connector(&self) -> SerialConnector {
        SerialConnector::new(&self.motors.port, self.motors.baud)
    }

    /// The reconnection delays.
    pub fn backoff(&self) -> Backoff {
        Backoff {
            initial: Duration::from_millis(self.reconnect.initial_ms),
            max: Duration::from_millis(self.reconnect.max_ms),
        }
    }

    /// The RoboteQ driver's figures.
    pub fn roboteq_config(&self) -> RoboteqConfig {
        RoboteqConfig {
            watchdog_ms: self.motors.watchdog_ms,
            reply_timeout: Duration::from_millis(self.motors.reply_timeout_ms),
            retries: self.motors.retries,
            poll_period: Duration::from_millis(self.motors.poll_period_ms),
            echo_off: self.motors.echo_off,
            left_channel: self.motors.left_channel,
            backoff: self.backoff(),
            low_battery_v: self.motors.low_battery_v,
        }
    }
}

fn line_of(text: &str, offset: usize) -> usize {
    let end = offset.min(text.len());
    text.as_bytes()[..end]
        .iter()
        .filter(|&&b| b == b'\n')
        .count()
        + 1
}

/// The table header in force at `line_index` (0-based), e.g. `motors`.
fn table_at(lines: &[&str], line_index: usize) -> Option<String> {
    lines
        .iter()
        .take(line_index.saturating_add(1))
        .rev()
        .find_map(|l| {
            let t = l.trim();
            t.strip_prefix('[')
                .and_then(|r| r.split(']').next())
                .map(|s| s.trim().to_string())
        })
}

/// The dotted key of the `key = value` line holding `offset`.
fn key_at(text: &str, offset: usize) -> Option<String> {
    let lines: Vec<&str> = text.lines().collect();
    let i = line_of(text, offset).checked_sub(1)?;
    let line = lines.get(i)?;
    let (key, _) = line.split_once('=')?;
    let key = key.trim();
    if key.is_empty() || key.starts_with('[') {
        return None;
    }
    Some(match table_at(&lines, i) {
        Some(t) => format!("{t}.{key}"),
        None => key.to_string(),
    })
}

/// The field named in a serde message (``missing field `port` ``), qualified by the table
/// the error points into.
fn field_in_message(message: &str, text: &str, offset: Option<usize>) -> Option<String> {
    let start = message.find('`')? + 1;
    let len = message[start..].find('`')?;
    let name = &message[start..start + len];
    let lines: Vec<&str> = text.lines().collect();
    let table = offset.and_then(|o| table_at(&lines, line_of(text, o).checked_sub(1)?));
    Some(match table {
        Some(t) if !t.is_empty() => format!("{t}.{name}"),
        _ => name.to_string(),
    })
}

/// The line of `table.key` in `text`.
fn locate(text: &str, dotted: &str) -> Option<usize> {
    let (table, key) = dotted.rsplit_once('.')?;
    let mut current = String::new();
    for (i, l) in text.lines().enumerate() {
        let t = l.trim();
        if let Some(r) = t.strip_prefix('[') {
            current = r.split(']').next().unwrap_or_default().trim().to_string();
        } else if current == table {
            if let Some((k, _)) = t.split_once('=') {
                if k.trim() == key {
                    return Some(i + 1);
                }
            }
        }
    }
    None
}

#[cfg(test)]
mod tests;
