//! The RTK GPS receiver (paper §2.2: Topcon AGI-4, 10 Hz, corrections from the CORS-TR network).
//!
//! The antenna sits on a lever arm from the turning centre. Its reported position carries
//! white noise, a slow Gauss–Markov multipath error, and, outside RTK fixed, a per-episode
//! offset. The receiver's mode is a continuous-time Markov chain:
//!
//! ```text
//!   RTK fixed ──(float rate)──► RTK float ──(mean float duration)──► RTK fixed
//!       └──────(loss rate)────► lost ──(mean loss duration)──► RTK float (re-converging)
//! ```
//!
//! A loss is either no fix at all (GGA quality 0) or autonomous GPS (quality 1, metres), split by
//! [`GpsConfig::loss_no_fix_fraction`]. The paper's trial saw "no missing data due to loss of
//! differential correction signal" (§3), so the default rates are low: a 15-minute replay is on
//! RTK fixed more than 99 % of the time.
//!
//! The model is evaluated when sampled: the chain is carried through its transitions up to the
//! sample time and the multipath process is propagated exactly over the time since the last
//! sample, so sampling is cheap and the plant's step does not touch it.

use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};

use super::noise::{
    GaussMarkov, Stream, exp_with_mean, mean_of_rate, never_as_null, normal, stream, uniform,
};
use crate::error::{InvalidValue, in_range, positive};
use crate::geo::{En, EnuFrame};
use crate::sensors::{FixQuality, GpsFix};

/// The GPS model's figures. Every default is from the paper or marked as an assumption.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct GpsConfig {
    /// The rate the simulation loop should sample at, Hz: 10 (paper §2.2). The model itself
    /// gives a sample whenever asked.
    pub update_rate_hz: f64,
    /// Antenna ahead of the turning centre, metres: 0.0 (assumption: the paper gives no
    /// antenna position, and neither its filter nor its controller compensates one; with the
    /// antenna off the centre, the paper's controller would start every line offset by the
    /// lever arm, which its 1–3 cm minimum XTE rules out). Set it to study a mast elsewhere.
    pub lever_forward_m: f64,
    /// Antenna to the right of the turning centre, metres: 0.0 (assumption: on the centre line).
    pub lever_right_m: f64,
    /// White noise per axis (east, north), 1σ, metres: 0.015 (assumption: RTK fixed is
    /// specified at about 1 cm + 1 ppm horizontal; 1.5 cm allows for a CORS baseline of some
    /// kilometres).
    pub white_sigma_m: f64,
    /// Multipath: stationary 1σ per axis of a Gauss–Markov error, metres: 0.01 (assumption).
    pub multipath_sigma_m: f64,
    /// Multipath correlation time, seconds: 30 (assumption: satellite geometry changes over
    /// tens of seconds).
    pub multipath_tau_s: f64,
    /// RTK float episodes starting from RTK fixed, per second: 1/1800, once in 30 minutes
    /// (assumption).
    pub float_rate_per_s: f64,
    /// Mean duration of an RTK float episode, seconds: 3 (assumption: a few seconds to fix the
    /// integers again).
    pub float_mean_s: f64,
    /// 1σ per axis of the offset held through one float episode, metres: 0.15 (assumption:
    /// float is decimetre-level).
    pub float_sigma_m: f64,
    /// Losses of the RTK solution starting from RTK fixed, per second: 1/7200, once in two
    /// hours (assumption).
    pub loss_rate_per_s: f64,
    /// Mean duration of a loss, seconds: 5 (assumption); it is followed by RTK float.
    pub loss_mean_s: f64,
    /// Fraction of losses that give no fix (quality 0) rather than autonomous GPS (quality 1):
    /// 0.5 (assumption).
    pub loss_no_fix_fraction: f64,
    /// 1σ per axis of the offset held through an autonomous-GPS episode, metres: 1.5
    /// (assumption: single-point positioning).
    pub autonomous_sigma_m: f64,
    /// HDOP reported on RTK fixed: 0.8 (assumption: an open field, 12 or more satellites).
    pub hdop_fixed: f64,
    /// HDOP reported on RTK float and autonomous GPS: 1.5 (assumption: fewer usable satellites).
    pub hdop_degraded: f64,
}

impl Default for GpsConfig {
    fn default() -> Self {
        Self {
            update_rate_hz: 10.0,
            lever_forward_m: 0.0,
            lever_right_m: 0.0,
            white_sigma_m: 0.015,
            multipath_sigma_m: 0.01,
            multipath_tau_s: 30.0,
            float_rate_per_s: 1.0 / 1800.0,
            float_mean_s: 3.0,
            float_sigma_m: 0.15,
            loss_rate_per_s: 1.0 / 7200.0,
            loss_mean_s: 5.0,
            loss_no_fix_fraction: 0.5,
            autonomous_sigma_m: 1.5,
            hdop_fixed: 0.8,
            hdop_degraded: 1.5,
        }
    }
}

impl GpsConfig {
    /// Checks every field; the error names the first bad one.
    pub fn validate(&self) -> Result<(), InvalidValue> {
        in_range("gps.update_rate_hz", self.update_rate_hz, 0.1, 100.0)?;
        in_range("gps.lever_forward_m", self.lever_forward_m, -5.0, 5.0)?;
        in_range("gps.lever_right_m", self.lever_right_m, -5.0, 5.0)?;
        in_range("gps.white_sigma_m", self.white_sigma_m, 0.0, 100.0)?;
        in_range("gps.multipath_sigma_m", self.multipath_sigma_m, 0.0, 100.0)?;
        positive("gps.multipath_tau_s", self.multipath_tau_s)?;
        in_range("gps.float_rate_per_s", self.float_rate_per_s, 0.0, 100.0)?;
        positive("gps.float_mean_s", self.float_mean_s)?;
        in_range("gps.float_sigma_m", self.float_sigma_m, 0.0, 100.0)?;
        in_range("gps.loss_rate_per_s", self.loss_rate_per_s, 0.0, 100.0)?;
        positive("gps.loss_mean_s", self.loss_mean_s)?;
        in_range(
            "gps.loss_no_fix_fraction",
            self.loss_no_fix_fraction,
            0.0,
            1.0,
        )?;
        in_range(
            "gps.autonomous_sigma_m",
            self.autonomous_sigma_m,
            0.0,
            1000.0,
        )?;
        in_range("gps.hdop_fixed", self.hdop_fixed, 0.1, 100.0)?;
        in_range("gps.hdop_degraded", self.hdop_degraded, 0.1, 100.0)?;
        Ok(())
    }

    /// The antenna position of a robot whose turning centre is at `centre` facing
    /// `heading_deg`.
    pub fn antenna(&self, centre: En, heading_deg: f64) -> En {
        centre
            .offset(heading_deg, self.lever_forward_m)
            .offset(heading_deg + 90.0, self.lever_right_m)
    }
}

/// The receiver's solution mode.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum GpsMode {
    /// RTK with fixed integers (GGA quality 4).
    RtkFixed,
    /// RTK float (quality 5).
    RtkFloat,
    /// Corrections lost: autonomous GPS (quality 1).
    Autonomous,
    /// No fix (quality 0).
    NoFix,
}

impl GpsMode {
    /// The GGA quality reported in this mode.
    pub fn quality(self) -> FixQuality {
        match self {
            Self::RtkFixed => FixQuality::RtkFixed,
            Self::RtkFloat => FixQuality::RtkFloat,
            Self::Autonomous => FixQuality::Gps,
            Self::NoFix => FixQuality::Invalid,
        }
    }
}

/// The receiver's state.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub(crate) struct GpsModel {
    rng: ChaCha8Rng,
    mode: GpsMode,
    /// Infinite when the mode never changes (zero rates).
    #[serde(with = "never_as_null")]
    next_change_s: f64,
    /// Per-episode offset (east, north), metres.
    offset: [f64; 2],
    multipath: [GaussMarkov; 2],
    last_sample_s: f64,
    last_position: En,
}

impl GpsModel {
    /// A receiver on RTK fixed at `t0_s` whose antenna is at `antenna`.
    pub(crate) fn new(cfg: &GpsConfig, seed: u64, t0_s: f64, antenna: En) -> Self {
        let mut rng = stream(seed, Stream::Gps);
        let multipath = [
            GaussMarkov::stationary(&mut rng, cfg.multipath_sigma_m),
            GaussMarkov::stationary(&mut rng, cfg.multipath_sigma_m),
        ];
        let leave_fixed = mean_of_rate(cfg.float_rate_per_s + cfg.loss_rate_per_s);
        let next_change_s = t0_s + exp_with_mean(&mut rng, leave_fixed);
        Self {
            rng,
            mode: GpsMode::RtkFixed,
            next_change_s,
            offset: [0.0; 2],
            multipath,
            last_sample_s: t0_s,
            last_position: antenna,
        }
    }

    /// The mode at the last sample.
    pub(crate) fn mode(&self) -> GpsMode {
        self.mode
    }

    /// Runs the mode chain through every transition up to `now_s`.
    fn run_chain(&mut self, cfg: &GpsConfig, now_s: f64) {
        while self.next_change_s <= now_s {
            let at = self.next_change_s;
            let (mode, mean) = match self.mode {
                GpsMode::RtkFixed => {
                    let total = cfg.float_rate_per_s + cfg.loss_rate_per_s;
                    if uniform(&mut self.rng) * total < cfg.float_rate_per_s {
                        (GpsMode::RtkFloat, cfg.float_mean_s)
                    } else if uniform(&mut self.rng) < cfg.loss_no_fix_fraction {
                        (GpsMode::NoFix, cfg.loss_mean_s)
                    } else {
                        (GpsMode::Autonomous, cfg.loss_mean_s)
                    }
                }
                GpsMode::Autonomous | GpsMode::NoFix => (GpsMode::RtkFloat, cfg.float_mean_s),
                GpsMode::RtkFloat => (
                    GpsMode::RtkFixed,
                    mean_of_rate(cfg.float_rate_per_s + cfg.loss_rate_per_s),
                ),
            };
            let sigma = match mode {
                GpsMode::RtkFixed | GpsMode::NoFix => 0.0,
                GpsMode::RtkFloat => cfg.float_sigma_m,
                GpsMode::Autonomous => cfg.autonomous_sigma_m,
            };
            self.offset = [sigma * normal(&mut self.rng), sigma * normal(&mut self.rng)];
            self.mode = mode;
            self.next_change_s = at + exp_with_mean(&mut self.rng, mean);
        }
    }

    /// The 1σ per axis of the reported position in the current mode, metres.
    fn sigma_m(&self, cfg: &GpsConfig) -> f64 {
        let base = cfg.white_sigma_m.powi(2) + cfg.multipath_sigma_m.powi(2);
        let extra = match self.mode {
            GpsMode::RtkFixed | GpsMode::NoFix => 0.0,
            GpsMode::RtkFloat => cfg.float_sigma_m.powi(2),
            GpsMode::Autonomous => cfg.autonomous_sigma_m.powi(2),
        };
        (base + extra).sqrt()
    }

    /// A fix at `now_s` (not before the last sample) for a true antenna position `antenna`.
    ///
    /// On no fix, the position is the last one reported (receivers send empty fields; the
    /// decoded fix must carry something) and `hdop`, `sigma_m` are `None`.
    pub(crate) fn sample(
        &mut self,
        cfg: &GpsConfig,
        frame: &EnuFrame,
        now_s: f64,
        antenna: En,
    ) -> GpsFix {
        self.run_chain(cfg, now_s);
        let dt = (now_s - self.last_sample_s).max(0.0);
        self.last_sample_s = now_s;
        for mp in &mut self.multipath {
            mp.step(
                &mut self.rng,
                cfg.multipath_sigma_m,
                cfg.multipath_tau_s,
                dt,
            );
        }
        let white = [
            cfg.white_sigma_m * normal(&mut self.rng),
            cfg.white_sigma_m * normal(&mut self.rng),
        ];
        let quality = self.mode.quality();
        let (hdop, sigma_m) = match self.mode {
            GpsMode::NoFix => (None, None),
            GpsMode::RtkFixed => (Some(cfg.hdop_fixed), Some(self.sigma_m(cfg))),
            GpsMode::RtkFloat | GpsMode::Autonomous => {
                (Some(cfg.hdop_degraded), Some(self.sigma_m(cfg)))
            }
        };
        if self.mode != GpsMode::NoFix {
            self.last_position = En::new(
                antenna.east_m + white[0] + self.multipath[0].value + self.offset[0],
                antenna.north_m + white[1] + self.multipath[1].value + self.offset[1],
            );
        }
        GpsFix {
            position: frame.to_geodetic(self.last_position),
            quality,
            hdop,
            sigma_m,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::geo::LatLon;

    fn frame() -> EnuFrame {
        EnuFrame::new(LatLon::new(36.94, 30.84).unwrap()).unwrap()
    }

    fn sd(x: &[f64]) -> f64 {
        let n = x.len() as f64;
        let m = x.iter().sum::<f64>() / n;
        (x.iter().map(|v| (v - m) * (v - m)).sum::<f64>() / (n - 1.0)).sqrt()
    }

    fn errors(cfg: &GpsConfig, seed: u64, n: usize, period_s: f64) -> (Vec<f64>, Vec<f64>) {
        let f = frame();
        let truth = En::new(12.0, -7.0);
        let mut g = GpsModel::new(cfg, seed, 0.0, truth);
        let mut e = Vec::with_capacity(n);
        let mut nn = Vec::with_capacity(n);
        for i in 0..n {
            let fix = g.sample(cfg, &f, (i + 1) as f64 * period_s, truth);
            assert_eq!(fix.quality, FixQuality::RtkFixed);
            let p = f.to_local(fix.position);
            e.push(p.east_m - truth.east_m);
            nn.push(p.north_m - truth.north_m);
        }
        (e, nn)
    }

    #[test]
    fn white_noise_sigma_from_successive_differences() {
        // At 10 Hz the multipath hardly moves between samples: differences are white × √2.
        let cfg = GpsConfig {
            float_rate_per_s: 0.0,
            loss_rate_per_s: 0.0,
            ..GpsConfig::default()
        };
        let (e, n) = errors(&cfg, 3, 20_000, 0.1);
        for x in [e, n] {
            let d: Vec<f64> = x.windows(2).map(|w| w[1] - w[0]).collect();
            let s = sd(&d) / 2f64.sqrt();
            assert!((s - 0.015).abs() < 0.2 * 0.015, "white σ {s}");
        }
    }

    #[test]
    fn multipath_sigma_from_decorrelated_samples() {
        // Only multipath, sampled every 10 τ: independent draws of its stationary law.
        let cfg = GpsConfig {
            white_sigma_m: 0.0,
            float_rate_per_s: 0.0,
            loss_rate_per_s: 0.0,
            ..GpsConfig::default()
        };
        let (e, n) = errors(&cfg, 4, 2_000, 300.0);
        for x in [e, n] {
            let s = sd(&x);
            assert!((s - 0.01).abs() < 0.2 * 0.01, "multipath σ {s}");
        }
        // And the total with defaults, sampled every 10 τ: √(1.5² + 1²) = 1.80 cm.
        let cfg = GpsConfig {
            float_rate_per_s: 0.0,
            loss_rate_per_s: 0.0,
            ..GpsConfig::default()
        };
        let (e, _) = errors(&cfg, 5, 2_000, 300.0);
        let s = sd(&e);
        assert!((s - 0.018).abs() < 0.2 * 0.018, "total σ {s}");
    }

    #[test]
    fn episodes_give_float_and_loss_qualities() {
        let cfg = GpsConfig {
            float_rate_per_s: 0.05,
            loss_rate_per_s: 0.05,
            loss_no_fix_fraction: 0.5,
            ..GpsConfig::default()
        };
        let f = frame();
        let truth = En::default();
        let mut g = GpsModel::new(&cfg, 9, 0.0, truth);
        let mut seen = [0usize; 9];
        let mut float_err = Vec::new();
        for i in 0..36_000 {
            let fix = g.sample(&cfg, &f, (i + 1) as f64 * 0.1, truth);
            seen[usize::from(fix.quality.gga_code())] += 1;
            match fix.quality {
                FixQuality::RtkFloat => {
                    assert_eq!(fix.hdop, Some(1.5));
                    float_err.push(f.to_local(fix.position).east_m);
                }
                FixQuality::Invalid => assert_eq!((fix.hdop, fix.sigma_m), (None, None)),
                FixQuality::RtkFixed => {
                    let s = fix.sigma_m.unwrap();
                    assert!((s - 0.018_03).abs() < 1e-4, "{s}");
                }
                _ => {}
            }
        }
        assert!(
            seen[4] > 0 && seen[5] > 0 && seen[0] > 0 && seen[1] > 0,
            "{seen:?}"
        );
        // Float errors are decimetres, not centimetres.
        let s = sd(&float_err);
        assert!((0.07..0.3).contains(&s), "float σ {s}");
    }

    #[test]
    fn default_rates_keep_rtk_fixed_almost_always() {
        // Ten hours at 10 Hz (the model is cheap to sample). Per hour: 2 float episodes of 3 s
        // and 0.5 losses of 5 s followed by 3 s of float, 10 s off RTK fixed (0.28 %).
        let cfg = GpsConfig::default();
        let f = frame();
        let truth = En::default();
        let mut g = GpsModel::new(&cfg, 21, 0.0, truth);
        let n = 360_000;
        let mut fixed = 0usize;
        let mut episodes = 0usize;
        let mut last = GpsMode::RtkFixed;
        for i in 0..n {
            let fix = g.sample(&cfg, &f, (i + 1) as f64 * 0.1, truth);
            if fix.quality == FixQuality::RtkFixed {
                fixed += 1;
            }
            if last == GpsMode::RtkFixed && g.mode() != GpsMode::RtkFixed {
                episodes += 1;
            }
            last = g.mode();
        }
        let share = fixed as f64 / n as f64;
        assert!(share > 0.99, "RTK fixed share {share}");
        // 10 h × (2 + 0.5) per hour = 25 expected.
        assert!((10..45).contains(&episodes), "{episodes} episodes");
    }
}
