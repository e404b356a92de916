//! The vehicle's failsafes: what each one watches, when it triggers and clears, and what it
//! does (mode changes, STATUSTEXT, system_status CRITICAL), called from the control step and
//! `tick`. The bookkeeping (which are active, debounce, the event record) is
//! [`crate::mavlink::failsafe`]'s; the table of failsafes, parameters, actions and recoveries
//! is in `docs/run.md`, section "Failsafes".

use tramline_core::fence::{FENCE_LOOKAHEAD_S, Zone, breach};
use tramline_core::geo::{En, EnuFrame, LatLon};

use super::{
    MOTOR_RECOVERY_S, Mode, Vehicle, out_all, quality_name, rank, required_rank, statustext,
};
use crate::mavlink::Out;
use crate::mavlink::dialect::MavSeverity;
use crate::mavlink::failsafe::{Action, FailsafeEvent, Which};
use crate::mavlink::params::wide;
use tramline_core::autopilot::{AutopilotOutput, Fault};
use tramline_core::estimate::UpdateOutcome;
use tramline_core::sensors::CompassReading;

impl Vehicle {
    /// The motor controller's and the battery's pre-arm checks.
    pub(super) fn device_prearm_failure(&self) -> Option<String> {
        let st = self.motor_status?;
        if let Some(f) = st.faults.filter(|f| f.0 != 0) {
            return Some(format!("PreArm: RoboteQ fault flags {}", f.0));
        }
        let crt = wide(self.params.get("BATT_CRT_VOLT"));
        if let Some(v) = st
            .battery_v
            .filter(|v| v.is_finite() && crt > 0.0 && *v < crt)
        {
            return Some(format!("PreArm: battery critical {v:.1} V"));
        }
        None
    }

    /// The sensor-loss policy. When the autopilot stops for a lost GPS fix or compass, no
    /// estimate or a diverged filter, or the fix stays below the `TL_ARM_FIX` quality for
    /// `TL_FS_GPS_S`, or the compass alarms (or the filter's gate rejects it) for `TL_FS_CMP_S`,
    /// while AUTO, RTL or GUIDED is driving, the vehicle switches to HOLD with a CRITICAL
    /// STATUSTEXT and reports system_status CRITICAL. When the sensors are good again and the
    /// vehicle is still in that HOLD (the operator has not chosen another mode, and no latched
    /// failsafe holds it), AUTO goes on with the leg it was driving (the runner paused it:
    /// [`tramline_core::runner::Directive::Pause`]) and RTL resumes going home, each with a
    /// STATUSTEXT; GUIDED stays in HOLD (its target is not kept), for the operator to send
    /// again. The failsafes look at the samples of the step and the estimate of the step
    /// before, so a HOLD they choose stops the motors at the step it is chosen.
    pub(super) fn sensor_failsafe(
        &mut self,
        o: &AutopilotOutput,
        compass: Option<CompassReading>,
        out: &mut Vec<Out>,
    ) {
        let t = self.now.sim_s;
        let need = required_rank(self.params.get("TL_ARM_FIX"));
        let poor = self.last_fix.is_some_and(|(f, _)| rank(f.quality) < need);
        let gps_s = self.fs.lasted(Which::Gps, poor, t);
        // A compass step without a reading keeps the condition as it was.
        let alarm = compass.map(|c| !c.valid);
        let gated = matches!(
            o.compass,
            UpdateOutcome::Rejected { .. } | UpdateOutcome::Reseeded { .. }
        );
        let cmp_bad = match alarm {
            Some(a) => a || gated,
            None => self.fs.present(Which::Compass),
        };
        let cmp_s = self.fs.lasted(Which::Compass, cmp_bad, t);
        let over =
            |lasted: Option<f64>, limit: f64| limit > 0.0 && lasted.is_some_and(|s| s >= limit);
        let gps_limit = wide(self.params.get("TL_FS_GPS_S"));
        let cmp_limit = wide(self.params.get("TL_FS_CMP_S"));
        // STATUSTEXT carries 50 characters: short names, and the policy on its own line.
        let lost: Option<(Which, String, f64)> = match o.fault {
            Some(Fault::GpsLost) => Some((Which::Gps, "GPS lost".into(), 0.0)),
            Some(Fault::CompassLost) => Some((Which::Compass, "compass lost".into(), 0.0)),
            Some(Fault::Diverged) => Some((Which::Estimator, "estimator diverged".into(), 0.0)),
            Some(Fault::NoEstimate) if self.had_estimate => {
                Some((Which::Estimator, "no estimate".into(), 0.0))
            }
            _ if over(gps_s, gps_limit) => Some((
                Which::Gps,
                format!("GPS below {}", quality_name(need)),
                gps_s.unwrap_or(0.0),
            )),
            _ if over(cmp_s, cmp_limit) => Some((
                Which::Compass,
                if self.last_compass.is_some_and(|(c, _)| !c.valid) {
                    "compass alarm".into()
                } else {
                    "compass rejected".into()
                },
                cmp_s.unwrap_or(0.0),
            )),
            _ => None,
        };
        match self.sensor_hold {
            None if self.armed
                && self.swing.is_none()
                && matches!(self.mode, Mode::Auto | Mode::Rtl | Mode::Guided) =>
            {
                let Some((which, why, value)) = lost else {
                    return;
                };
                let resume = self.mode;
                self.trigger(
                    which,
                    Action::Hold,
                    format!("Failsafe: {why}: HOLD"),
                    value,
                    out,
                );
                let then = match resume {
                    Mode::Guided => "GUIDED: send the target again".to_string(),
                    m => format!("{} resumes when it is back", m.name()),
                };
                out.push(statustext(MavSeverity::MAV_SEVERITY_WARNING, &then));
                self.sensor_hold = Some(resume);
            }
            Some(resume) if lost.is_none() => {
                self.sensor_hold = None;
                for w in [Which::Gps, Which::Compass, Which::Estimator] {
                    if self.fs.is_active(w) {
                        self.fs.set(w, false);
                        self.fs.record(FailsafeEvent {
                            time_s: t,
                            which: w,
                            action: "cleared",
                            value: 0.0,
                            text: "Sensors back".into(),
                        });
                    }
                }
                if self.mode == Mode::Hold
                    && self.armed
                    && resume != Mode::Guided
                    && !self.latched_hold()
                {
                    out.push(statustext(
                        MavSeverity::MAV_SEVERITY_INFO,
                        &format!("Sensors back: resuming {}", resume.name()),
                    ));
                    let _ = self.set_mode(resume, out);
                }
            }
            _ => {}
        }
    }

    /// Runs the sensor policy on `o` as if the autopilot had returned it (tests: a diverged
    /// filter cannot be provoked from outside the core).
    #[cfg(test)]
    pub(crate) fn sensor_policy_on(
        &mut self,
        now: super::Now,
        o: &AutopilotOutput,
        out: &mut Vec<Out>,
    ) {
        self.now = now;
        self.sensor_failsafe(o, None, out);
    }

    /// True while a failsafe that keeps the robot in its failsafe mode until the operator
    /// acts (or the cause goes) is active: then the sensor policy does not resume.
    pub(super) fn latched_hold(&self) -> bool {
        [
            Which::Gcs,
            Which::Motors,
            Which::BatteryLow,
            Which::BatteryCritical,
            Which::Fence,
        ]
        .iter()
        .any(|w| self.fs.is_active(*w) && self.fs.acted(*w))
    }

    /// A failsafe triggers: active, logged, one CRITICAL STATUSTEXT (chunked past 50
    /// characters), and the action's mode.
    pub(super) fn trigger(
        &mut self,
        w: Which,
        action: Action,
        text: String,
        value: f64,
        out: &mut Vec<Out>,
    ) {
        self.fs.set(w, true);
        self.fs.mark_acted(w, action != Action::Report);
        self.fs.record(FailsafeEvent {
            time_s: self.now.sim_s,
            which: w,
            action: action.name(),
            value,
            text: text.clone(),
        });
        self.send_text(MavSeverity::MAV_SEVERITY_CRITICAL, &text, out);
        match action {
            Action::Hold => {
                let _ = self.set_mode(Mode::Hold, out);
            }
            Action::Rtl => {
                let _ = self.set_mode(Mode::Rtl, out);
            }
            Action::Report => out.push(out_all(self.heartbeat())),
        }
    }

    /// A failsafe ends: logged, and an INFO STATUSTEXT.
    pub(super) fn clear_failsafe(&mut self, w: Which, text: &str, out: &mut Vec<Out>) {
        self.fs.set(w, false);
        self.fs.record(FailsafeEvent {
            time_s: self.now.sim_s,
            which: w,
            action: "cleared",
            value: 0.0,
            text: text.to_string(),
        });
        self.send_text(MavSeverity::MAV_SEVERITY_INFO, text, out);
    }

    /// The motor controller and the battery (from the RoboteQ status, see
    /// [`Vehicle::set_motor_status`]), while armed.
    ///
    /// * Motors: fault flags not 0, a command not acknowledged in the last
    ///   [`MOTOR_RECOVERY_S`] (the driver's failure count went up), or the controller not
    ///   answering → HOLD (wheels STOP). Clears when all three are gone; AUTO or RTL then
    ///   resume (if still in that HOLD), as for the sensors.
    /// * Battery: below `BATT_CRT_VOLT`, or below `BATT_LOW_VOLT` (0: the driver's
    ///   `motors.low_battery_v` flag) for `BATT_LOW_TIMER` → `BATT_FS_CRT_ACT` /
    ///   `BATT_FS_LOW_ACT`. Latched until disarmed (a battery does not recover by resting).
    pub(super) fn device_failsafes(&mut self, out: &mut Vec<Out>) {
        let t = self.now.sim_s;
        let st = self.motor_status;
        if let Some(s) = st {
            if self.fs.motor_failures.is_some_and(|seen| s.failures > seen) {
                self.fs.motor_failed_at = Some(t);
            }
            self.fs.motor_failures = Some(s.failures);
        }
        let flags = st.and_then(|s| s.faults).unwrap_or_default();
        let unacked = self
            .fs
            .motor_failed_at
            .is_some_and(|at| t - at < MOTOR_RECOVERY_S);
        let why = if !self.armed {
            None
        } else if flags.0 != 0 {
            let names = flags.names();
            Some(if names.is_empty() {
                format!("RoboteQ fault flags {}", flags.0)
            } else {
                format!("RoboteQ {}", names.join(", "))
            })
        } else if unacked {
            Some("RoboteQ not acknowledging".to_string())
        } else if !self.motors_ok {
            Some("RoboteQ not answering".to_string())
        } else {
            None
        };
        match (self.fs.is_active(Which::Motors), why) {
            (false, Some(why)) => {
                let resume = matches!(self.mode, Mode::Auto | Mode::Rtl).then_some(self.mode);
                self.trigger(
                    Which::Motors,
                    Action::Hold,
                    format!("Failsafe: {why}: HOLD"),
                    f64::from(flags.0),
                    out,
                );
                self.fs.motor_resume = resume;
            }
            (true, None) => {
                self.clear_failsafe(Which::Motors, "Motor controller OK", out);
                if let Some(m) = self.fs.motor_resume.take()
                    && self.mode == Mode::Hold
                    && self.armed
                    && self.sensor_hold.is_none()
                    && !self.latched_hold()
                {
                    out.push(statustext(
                        MavSeverity::MAV_SEVERITY_INFO,
                        &format!("Motors back: resuming {}", m.name()),
                    ));
                    let _ = self.set_mode(m, out);
                }
            }
            _ => {}
        }
        let v = st.and_then(|s| s.battery_v).filter(|v| v.is_finite());
        let low_v = wide(self.params.get("BATT_LOW_VOLT"));
        let crt_v = wide(self.params.get("BATT_CRT_VOLT"));
        let low = v.is_some_and(|v| {
            if low_v > 0.0 {
                v < low_v
            } else {
                st.is_some_and(|s| s.battery_low)
            }
        });
        let crt = crt_v > 0.0 && v.is_some_and(|v| v < crt_v);
        let timer = wide(self.params.get("BATT_LOW_TIMER"));
        let stages = [
            (Which::BatteryCritical, crt, "BATT_FS_CRT_ACT", "critical"),
            (Which::BatteryLow, low, "BATT_FS_LOW_ACT", "low"),
        ];
        for (w, bad, act, name) in stages {
            let lasted = self.fs.lasted(w, bad, t);
            if self.armed
                && !self.fs.is_active(w)
                && !(w == Which::BatteryLow && self.fs.is_active(Which::BatteryCritical))
                && lasted.is_some_and(|s| s >= timer)
                && let Some(v) = v
            {
                let action = Action::from_param(self.params.get(act));
                self.trigger(
                    w,
                    action,
                    format!("Failsafe: battery {name} {v:.1} V: {}", action.name()),
                    v,
                    out,
                );
            }
        }
    }

    /// The `FENCE_RADIUS` circle around home, when set.
    pub(super) fn home_circle(&self) -> Option<Zone> {
        let r = wide(self.params.get("FENCE_RADIUS"));
        (r > 0.0).then_some(Zone::Circle {
            inclusion: true,
            centre: self.home(),
            radius_m: r,
        })
    }

    /// True when `FENCE_ENABLE` is 1 and there is a fence (a zone or `FENCE_RADIUS`).
    pub(super) fn fence_enabled(&self) -> bool {
        self.params.get("FENCE_ENABLE") >= 1.0
            && (!self.fence.is_empty() || self.params.get("FENCE_RADIUS") > 0.0)
    }

    /// The fence's clearance at `p`, metres (negative: outside).
    pub fn fence_clearance(&self, p: LatLon) -> Option<f64> {
        self.fence.clearance(p, self.home_circle().as_ref())
    }

    /// Why arming or AUTO is refused by the fence: the robot or a mission position outside it.
    pub(super) fn fence_refusal(&self) -> Option<String> {
        if !self.fence_enabled() {
            return None;
        }
        if let Some(p) = self.position()
            && self.fence_clearance(p).is_some_and(|c| c < 0.0)
        {
            return Some("robot outside the fence".into());
        }
        for it in self.mission.items().iter().skip(1) {
            if !it.is_nav()
                || it.command == tramline_core::mission::item::NAV_RETURN_TO_LAUNCH
                || (it.x, it.y) == (0, 0)
            {
                continue;
            }
            if let Some((a, b)) = it.lat_lon()
                && let Ok(p) = LatLon::new(a, b)
                && self.fence_clearance(p).is_some_and(|c| c < 0.0)
            {
                return Some(format!("item {} outside the fence", it.seq));
            }
        }
        None
    }

    /// The geofence: stops the robot *before* it crosses. The point [`FENCE_LOOKAHEAD_S`]
    /// ahead at the present speed (the larger of the estimate's and the command's) must stay
    /// `FENCE_MARGIN` inside; when it would not while getting closer to the boundary,
    /// `FENCE_ACTION` (HOLD by default) this very step. The failsafe stays active until the
    /// operator selects a mode (or disarms); with action 0 (report) it clears once the robot
    /// is back `FENCE_MARGIN` inside. In the RTL it started (action 1) the check goes on, and
    /// holds if the way home would cross the fence.
    pub(super) fn fence_failsafe(&mut self, o: &AutopilotOutput, out: &mut Vec<Out>) {
        if !self.fence_enabled() || !self.armed {
            return;
        }
        let (Some(e), Some(at)) = (o.estimate, self.position()) else {
            return;
        };
        // The estimate is the step before's: where the robot is now, moved on by its speed.
        // Going home from the fence, the braking that follows the trigger is expected: only
        // what RTL commands counts.
        let cmd = (self.wheels.left_mps + self.wheels.right_mps) / 2.0;
        let v = if e.speed_mps.abs() > cmd.abs() && !self.fs.is_active(Which::Fence) {
            e.speed_mps
        } else {
            cmd
        };
        let since = (self.now.sim_s - o.time_s).clamp(0.0, 1.0);
        let Ok(frame) = EnuFrame::new(at) else {
            return;
        };
        let pos = frame.to_geodetic(En::new(0.0, 0.0).offset(e.heading_deg, v * since));
        let Some(now_c) = self.fence_clearance(pos) else {
            return;
        };
        let margin = wide(self.params.get("FENCE_MARGIN"));
        let mut action = Action::from_param(self.params.get("FENCE_ACTION"));
        if self.fs.is_active(Which::Fence) {
            if action == Action::Report {
                if now_c >= margin {
                    self.clear_failsafe(Which::Fence, "Fence: back inside", out);
                }
                return;
            }
            // Going home from the fence (FENCE_ACTION 1): never across it either.
            if self.mode != Mode::Rtl {
                return;
            }
            action = Action::Hold;
        }
        if self.mode == Mode::Hold {
            return;
        }
        let ahead = frame
            .to_geodetic(En::new(0.0, 0.0).offset(e.heading_deg, v * (since + FENCE_LOOKAHEAD_S)));
        let Some(pred_c) = self.fence_clearance(ahead) else {
            return;
        };
        if breach(now_c, pred_c, margin) {
            self.trigger(
                Which::Fence,
                action,
                format!("Failsafe: fence: {}", action.name()),
                now_c,
                out,
            );
        }
    }
}
