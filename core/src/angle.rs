//! Angles in the compass convention: degrees clockwise from north.
//!
//! Headings and azimuths are kept in `[0, 360)`; differences in `[-180, 180)`. Radians appear only
//! inside the maths of other modules.

/// Wraps a heading to `[0, 360)` degrees. NaN stays NaN.
///
/// ```
/// use tramline_core::angle::wrap_360;
/// assert_eq!(wrap_360(-90.0), 270.0);
/// assert_eq!(wrap_360(720.5), 0.5);
/// ```
pub fn wrap_360(deg: f64) -> f64 {
    // Fast path: most angles are already in range, and `rem_euclid` goes through a slow `fmod`.
    // For these inputs the result is the same bit for bit.
    if (0.0..360.0).contains(&deg) {
        return deg;
    }
    let w = deg.rem_euclid(360.0);
    // rem_euclid can return exactly 360.0 for tiny negative inputs (rounding): fold it back.
    if w >= 360.0 { 0.0 } else { w }
}

/// Wraps an angle difference to `[-180, 180)` degrees. NaN stays NaN.
///
/// ```
/// use tramline_core::angle::wrap_180;
/// assert_eq!(wrap_180(190.0), -170.0);
/// assert_eq!(wrap_180(-190.0), 170.0);
/// ```
pub fn wrap_180(deg: f64) -> f64 {
    let w = wrap_360(deg + 180.0) - 180.0;
    if w >= 180.0 { w - 360.0 } else { w }
}

/// The signed smallest difference `a − b`, in `[-180, 180)` degrees.
///
/// Positive when `a` is clockwise of `b`: with `a` the heading and `b` the azimuth to the target,
/// positive means the robot points to the right of the target (the paper's "angle difference").
///
/// ```
/// use tramline_core::angle::diff_deg;
/// assert_eq!(diff_deg(2.0, 358.0), 4.0);
/// assert_eq!(diff_deg(358.0, 2.0), -4.0);
/// ```
pub fn diff_deg(a: f64, b: f64) -> f64 {
    wrap_180(a - b)
}

/// Wraps radians to `[-π, π)`.
pub fn wrap_pi(rad: f64) -> f64 {
    use core::f64::consts::{PI, TAU};
    let shifted = rad + PI;
    // Same fast path as `wrap_360`, bit-identical to the general one.
    let w = if (0.0..TAU).contains(&shifted) {
        shifted - PI
    } else {
        shifted.rem_euclid(TAU) - PI
    };
    if w >= PI { w - TAU } else { w }
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    #[test]
    fn edges() {
        assert_eq!(wrap_360(360.0), 0.0);
        assert_eq!(wrap_360(-1e-18), 0.0);
        assert_eq!(wrap_180(180.0), -180.0);
        assert_eq!(wrap_180(-180.0), -180.0);
        assert!(wrap_360(f64::NAN).is_nan());
        assert!((wrap_pi(3.0 * core::f64::consts::PI) + core::f64::consts::PI).abs() < 1e-12);
    }

    proptest! {
        #[test]
        fn wrap_360_range_and_congruence(x in -1e6f64..1e6) {
            let w = wrap_360(x);
            prop_assert!((0.0..360.0).contains(&w));
            let k = ((x - w) / 360.0).round();
            prop_assert!((x - w - k * 360.0).abs() < 1e-6);
        }

        #[test]
        fn wrap_180_range_and_congruence(x in -1e6f64..1e6) {
            let w = wrap_180(x);
            prop_assert!((-180.0..180.0).contains(&w));
            let k = ((x - w) / 360.0).round();
            prop_assert!((x - w - k * 360.0).abs() < 1e-6);
        }

        #[test]
        fn diff_is_antisymmetric_except_at_180(a in 0.0f64..360.0, b in 0.0f64..360.0) {
            let d = diff_deg(a, b);
            prop_assume!((d.abs() - 180.0).abs() > 1e-9);
            prop_assert!((d + diff_deg(b, a)).abs() < 1e-9);
            prop_assert!((wrap_360(b + d) - wrap_360(a)).abs() < 1e-9
                || (wrap_360(b + d) - wrap_360(a)).abs() > 360.0 - 1e-9);
        }

        #[test]
        fn wrap_pi_range(x in -1e4f64..1e4) {
            let w = wrap_pi(x);
            prop_assert!((-core::f64::consts::PI..core::f64::consts::PI).contains(&w));
        }
    }
}
