//! Validation of numbers that come from outside: the one error every module shares.
//!
//! Each module has its own small error enum; the value checks they all need live here so that
//! every message names the quantity and the value that was wrong in the same words.

use serde::Serialize;
use thiserror::Error;

/// A number that came from outside was not usable: not finite, or outside its range.
#[derive(Debug, Clone, Copy, PartialEq, Error, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum InvalidValue {
    /// NaN or infinite.
    #[error("{what} must be a finite number, got {value}")]
    NotFinite {
        /// The quantity, with its unit, e.g. `"latitude_deg"`.
        what: &'static str,
        /// The value that was given.
        value: f64,
    },
    /// Finite but outside `[min, max]`.
    #[error("{what} must be within [{min}, {max}], got {value}")]
    OutOfRange {
        /// The quantity, with its unit.
        what: &'static str,
        /// The value that was given.
        value: f64,
        /// Smallest allowed value.
        min: f64,
        /// Largest allowed value.
        max: f64,
    },
}

/// `value` if it is finite, else [`InvalidValue::NotFinite`].
///
/// ```
/// use tramline_core::error::finite;
/// assert_eq!(finite("speed_mps", 1.5), Ok(1.5));
/// assert!(finite("speed_mps", f64::NAN).is_err());
/// ```
pub fn finite(what: &'static str, value: f64) -> Result<f64, InvalidValue> {
    if value.is_finite() {
        Ok(value)
    } else {
        Err(InvalidValue::NotFinite { what, value })
    }
}

/// `value` if it is finite and within `[min, max]`.
///
/// ```
/// use tramline_core::error::in_range;
/// assert!(in_range("latitude_deg", 91.0, -90.0, 90.0).is_err());
/// ```
pub fn in_range(what: &'static str, value: f64, min: f64, max: f64) -> Result<f64, InvalidValue> {
    let value = finite(what, value)?;
    if value < min || value > max {
        Err(InvalidValue::OutOfRange {
            what,
            value,
            min,
            max,
        })
    } else {
        Ok(value)
    }
}

/// `value` if it is finite and strictly positive (reported as a range `[MIN_POSITIVE, MAX]`).
pub fn positive(what: &'static str, value: f64) -> Result<f64, InvalidValue> {
    in_range(what, value, f64::MIN_POSITIVE, f64::MAX)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn messages_name_the_quantity_and_value() {
        let e = in_range("latitude_deg", 91.5, -90.0, 90.0).unwrap_err();
        assert_eq!(
            e.to_string(),
            "latitude_deg must be within [-90, 90], got 91.5"
        );
        let e = finite("heading_deg", f64::INFINITY).unwrap_err();
        assert_eq!(
            e.to_string(),
            "heading_deg must be a finite number, got inf"
        );
        assert!(positive("length_m", 0.0).is_err());
        assert_eq!(positive("length_m", 2.0), Ok(2.0));
    }
}
