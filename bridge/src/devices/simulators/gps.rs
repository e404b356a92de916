//! The RTK GPS simulator: one epoch in, its NMEA sentences out (GST, GGA, RMC, VTG, in that
//! order, so the driver pairs each GGA with its own epoch's sigma).

use std::io;

use tokio::io::{AsyncWrite, AsyncWriteExt};
use tokio::sync::mpsc;
use tramline_core::sensors::{FixQuality, GpsFix};

use crate::devices::nmea::{Gga, Gst, Rmc, Vtg, encode_gga, encode_gst, encode_rmc, encode_vtg};

const KNOTS_PER_MPS: f64 = 3600.0 / 1852.0;

/// One receiver epoch.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct GpsEpoch {
    /// UTC time of day, s.
    pub utc_s: f64,
    /// The fix; `None` (or quality 0) sends a GGA without a position.
    pub fix: Option<GpsFix>,
    /// Speed over ground, m/s, for RMC and VTG.
    pub speed_mps: Option<f64>,
    /// Course over ground, degrees true.
    pub course_deg: Option<f64>,
}

impl GpsEpoch {
    /// An epoch with a fix and no velocity.
    pub fn new(utc_s: f64, fix: GpsFix) -> Self {
        Self {
            utc_s,
            fix: Some(fix),
            speed_mps: None,
            course_deg: None,
        }
    }
}

/// What the simulated receiver reports beyond the fix.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct GpsSimConfig {
    /// Satellites in use.
    pub satellites: u32,
    /// Altitude, m.
    pub altitude_m: f64,
    /// Geoid separation, m.
    pub geoid_separation_m: f64,
    /// Age of corrections in RTK modes, s.
    pub age_of_corrections_s: f64,
    /// Reference station id.
    pub station_id: u16,
    /// Send RMC and VTG too.
    pub send_velocity: bool,
}

impl Default for GpsSimConfig {
    fn default() -> Self {
        Self {
            satellites: 14,
            altitude_m: 40.0,
            geoid_separation_m: 30.0,
            age_of_corrections_s: 1.0,
            station_id: 1,
            send_velocity: true,
        }
    }
}

/// The bytes of one epoch.
pub fn epoch_sentences(e: &GpsEpoch, cfg: &GpsSimConfig) -> String {
    let fix = e.fix.filter(|f| f.quality != FixQuality::Invalid);
    let quality = fix.map_or(FixQuality::Invalid, |f| f.quality);
    let mut out = String::new();
    if let Some(sigma) = fix.and_then(|f| f.sigma_m) {
        out += &encode_gst(&Gst {
            utc_s: Some(e.utc_s),
            rms: Some(sigma),
            lat_sigma_m: Some(sigma),
            lon_sigma_m: Some(sigma),
            alt_sigma_m: Some(sigma * 2.0),
        });
    }
    let rtk = matches!(
        quality,
        FixQuality::RtkFixed | FixQuality::RtkFloat | FixQuality::Dgps
    );
    out += &encode_gga(&Gga {
        utc_s: Some(e.utc_s),
        position: fix.map(|f| f.position),
        quality,
        satellites: Some(if fix.is_some() { cfg.satellites } else { 0 }),
        hdop: fix.and_then(|f| f.hdop),
        altitude_m: fix.map(|_| cfg.altitude_m),
        geoid_separation_m: fix.map(|_| cfg.geoid_separation_m),
        age_of_corrections_s: rtk.then_some(cfg.age_of_corrections_s),
        station_id: rtk.then_some(cfg.station_id),
    });
    if cfg.send_velocity {
        let speed_knots = e.speed_mps.map(|v| v * KNOTS_PER_MPS);
        out += &encode_rmc(&Rmc {
            utc_s: Some(e.utc_s),
            valid: fix.is_some(),
            position: fix.map(|f| f.position),
            speed_knots,
            course_deg: e.course_deg,
            mode: Some(quality),
        });
        out += &encode_vtg(
            &Vtg {
                course_deg: e.course_deg,
                speed_knots,
            },
            quality,
        );
    }
    out
}

/// Writes each epoch received on `epochs` to `out`, until the sender is dropped.
///
/// # Errors
/// The write error (the driver side closed).
pub async fn run<W: AsyncWrite + Unpin>(
    mut out: W,
    mut epochs: mpsc::Receiver<GpsEpoch>,
    cfg: GpsSimConfig,
) -> io::Result<()> {
    while let Some(e) = epochs.recv().await {
        out.write_all(epoch_sentences(&e, &cfg).as_bytes()).await?;
        out.flush().await?;
    }
    Ok(())
}
