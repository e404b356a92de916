//! Compass calibration: the paper's Section 2.3 (Eq. 5–7, Table 1), and the classic
//! 5-coefficient deviation model.
//!
//! Convention: the deviation `δ(θ)` is a function of the true heading `θ` (the azimuth the
//! robot really faces), and the compass reads `θ + δ(θ)`. The paper's Eq. 7 difference,
//! `heading − azimuth`, is one sample of `δ`.

use serde::{Deserialize, Serialize};

/// The classic 5-coefficient deviation model,
/// `δ(θ) = A + B sin θ + C cos θ + D sin 2θ + E cos 2θ` (degrees, θ the true heading).
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct FiveCoefficient {
    /// Constant term A, degrees (mounting offset, declination error).
    pub a_deg: f64,
    /// B, degrees: coefficient of sin θ (hard iron, fore–aft).
    pub b_deg: f64,
    /// C, degrees: coefficient of cos θ (hard iron, athwartships).
    pub c_deg: f64,
    /// D, degrees: coefficient of sin 2θ (soft iron).
    pub d_deg: f64,
    /// E, degrees: coefficient of cos 2θ (soft iron).
    pub e_deg: f64,
}

impl FiveCoefficient {
    /// The deviation at true heading `heading_deg`: what the compass adds to it, degrees.
    pub fn deviation_deg(&self, heading_deg: f64) -> f64 {
        let t = heading_deg.to_radians();
        let (s1, c1) = t.sin_cos();
        let (s2, c2) = (2.0 * t).sin_cos();
        self.a_deg + self.b_deg * s1 + self.c_deg * c1 + self.d_deg * s2 + self.e_deg * c2
    }

    /// The true heading for a compass `reading_deg`: solves `θ + δ(θ) = reading` by fixed-point
    /// iteration (it contracts while |dδ/dθ| < 1, i.e. for any real compass), in `[0, 360)`.
    pub fn correct(&self, reading_deg: f64) -> f64 {
        let mut theta = reading_deg - self.a_deg;
        for _ in 0..8 {
            theta = reading_deg - self.deviation_deg(theta);
        }
        crate::angle::wrap_360(theta)
    }
}
