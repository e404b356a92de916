//! The compass swing over MAVLink: `MAV_CMD_DO_START_MAG_CAL` (42424, ArduPilot's
//! "start compass calibration") drives the swing of [`tramline_core::swing`] from where the
//! robot is and fits the 5-coefficient model.
//!
//! ArduPilot calibrates its compass while the vehicle is turned by hand, disarmed. This
//! calibration drives, so it is accepted only **armed** (arming is the operator's consent to
//! motion; disarmed: `DENIED` with a STATUSTEXT saying so), with a position estimate and an
//! RTK-fixed GPS fix (else `FAILED`). Accepted, the vehicle shows GUIDED while it drives the
//! octagon (eight 10 m legs, 45° apart, clockwise from north); any mode change or a disarm
//! cancels it. At the end it sets `TL_DEV_A`..`TL_DEV_E` and `TL_CAL_MODE` = 2 (saved like any
//! parameter set), reports the coefficients and the residual by STATUSTEXT, and goes to HOLD.
//! If the fit is refused (too few headings covered) the parameters are left as they were.

use tramline_core::geo::{En, EnuFrame, LatLon};
use tramline_core::runner::Route;
use tramline_core::sensors::{CompassReading, FixQuality, GpsFix};
use tramline_core::swing::{SwingError, SwingFit, SwingParams, SwingPattern, feed};

/// A sample older than this is not fed to the fit, seconds (robot time).
pub const FRESH_S: f64 = 0.25;

/// A swing in progress.
#[derive(Debug, Clone)]
pub struct SwingRun {
    /// The legs.
    pub pattern: SwingPattern,
    /// The accumulator.
    pub fit: SwingFit,
    /// The legs being driven, one after the other.
    pub route: Route,
}

impl SwingRun {
    /// A swing from `start` with the default pattern and fit settings.
    ///
    /// # Errors
    ///
    /// The pattern's or the fit's settings refused, or a start that is not a position.
    pub fn new(start: LatLon) -> Result<Self, SwingError> {
        let pattern = SwingPattern::default();
        let route = Route::new(pattern.mission(start)?.legs().to_vec());
        Ok(Self {
            pattern,
            fit: SwingFit::new(SwingParams::default())?,
            route,
        })
    }

    /// Feeds one control step: the last fix and compass reading with their times, the
    /// estimate's heading, speed and yaw rate, the autopilot's frame and GPS lever arm.
    #[allow(clippy::too_many_arguments)]
    pub fn observe(
        &mut self,
        now_s: f64,
        fix: Option<(GpsFix, f64)>,
        compass: Option<(CompassReading, f64)>,
        estimate: Option<(f64, f64, f64)>,
        frame: &EnuFrame,
        lever_forward_m: f64,
        lever_right_m: f64,
    ) {
        let fresh = |at: f64| now_s - at <= FRESH_S;
        let rtk = match (fix, estimate) {
            (Some((f, at)), Some((heading_deg, _, _)))
                if fresh(at) && f.quality == FixQuality::RtkFixed =>
            {
                // The antenna's fix moved back to the turning centre.
                let p = frame.to_local(f.position);
                let c = p
                    .offset(heading_deg, -lever_forward_m)
                    .offset(heading_deg + 90.0, -lever_right_m);
                Some(En::new(c.east_m, c.north_m))
            }
            _ => None,
        };
        let raw = compass
            .filter(|(c, at)| c.valid && fresh(*at))
            .map(|(c, _)| c.heading_deg);
        feed(&mut self.fit, rtk, raw, estimate.map(|(_, v, w)| (v, w)));
    }
}
