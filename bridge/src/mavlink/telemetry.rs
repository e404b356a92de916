//! Telemetry, a component of the vehicle without IO: which messages stream, how often, when
//! each is next due (wall-clock seconds), and each message as ArduPilot Rover fills it, built
//! from a [`Snapshot`] of the vehicle's state (the vehicle owns that state; telemetry owns its
//! streams and the firmware version).
//!
//! Ground stations see the robot at a steady rate whatever `--speedup` is: the streams run on
//! the wall clock, the robot on the simulated one. `SET_MESSAGE_INTERVAL` changes a stream's
//! interval (−1 stops it, 0 restores the default).

use tramline_core::autopilot::{AutopilotOutput, WheelCommand};
use tramline_core::geo::LatLon;
use tramline_core::sensors::{CompassReading, FixQuality, GpsFix};

use super::dialect::{
    ATTITUDE_DATA, AUTOPILOT_VERSION_DATA, GLOBAL_POSITION_INT_DATA, GPS_RAW_INT_DATA, GpsFixType,
    HEARTBEAT_DATA, HOME_POSITION_DATA, MISSION_CURRENT_DATA, MavAutopilot, MavMessage,
    MavModeFlag, MavProtocolCapability, MavState, MavSysStatusSensor, MavType, MissionState,
    NAV_CONTROLLER_OUTPUT_DATA, SYS_STATUS_DATA, VFR_HUD_DATA,
};
use super::mode::Mode;
use crate::clock::Now;
use crate::devices::driver::roboteq::RoboteqStatus;

/// `HEARTBEAT`.
pub const HEARTBEAT: u32 = 0;
/// `SYS_STATUS`.
pub const SYS_STATUS: u32 = 1;
/// `GPS_RAW_INT`.
pub const GPS_RAW_INT: u32 = 24;
/// `ATTITUDE`.
pub const ATTITUDE: u32 = 30;
/// `GLOBAL_POSITION_INT`.
pub const GLOBAL_POSITION_INT: u32 = 33;
/// `MISSION_CURRENT`.
pub const MISSION_CURRENT: u32 = 42;
/// `NAV_CONTROLLER_OUTPUT` (only sent in AUTO, GUIDED and RTL).
pub const NAV_CONTROLLER_OUTPUT: u32 = 62;
/// `VFR_HUD`.
pub const VFR_HUD: u32 = 74;
/// `AUTOPILOT_VERSION` (on request only).
pub const AUTOPILOT_VERSION: u32 = 148;
/// `HOME_POSITION`.
pub const HOME_POSITION: u32 = 242;

/// The streams and their default intervals, seconds.
pub const DEFAULTS: [(u32, f64); 9] = [
    (HEARTBEAT, 1.0),
    (SYS_STATUS, 1.0),
    (GPS_RAW_INT, 0.2),
    (ATTITUDE, 0.2),
    (GLOBAL_POSITION_INT, 0.2),
    (MISSION_CURRENT, 1.0),
    (NAV_CONTROLLER_OUTPUT, 0.5),
    (VFR_HUD, 0.5),
    (HOME_POSITION, 5.0),
];

#[derive(Debug, Clone, Copy)]
struct Stream {
    id: u32,
    interval_s: Option<f64>,
    next_s: f64,
}

/// The stream scheduler.
#[derive(Debug, Clone)]
pub struct Rates {
    streams: Vec<Stream>,
}

impl Default for Rates {
    fn default() -> Self {
        Self {
            streams: DEFAULTS
                .iter()
                .map(|&(id, i)| Stream {
                    id,
                    interval_s: Some(i),
                    next_s: 0.0,
                })
                .collect(),
        }
    }
}

impl Rates {
    /// True when `id` is a stream this vehicle can send.
    pub fn knows(&self, id: u32) -> bool {
        self.streams.iter().any(|s| s.id == id)
    }

    /// `SET_MESSAGE_INTERVAL`: `interval_us` −1 stops, 0 restores the default, else the
    /// interval in microseconds (at least 10 ms). False for a message that does not stream.
    pub fn set_interval(&mut self, id: u32, interval_us: f32, now_s: f64) -> bool {
        let Some(s) = self.streams.iter_mut().find(|s| s.id == id) else {
            return false;
        };
        if !interval_us.is_finite() {
            return false;
        }
        s.interval_s = if interval_us < 0.0 {
            None
        } else if interval_us == 0.0 {
            DEFAULTS.iter().find(|d| d.0 == id).map(|d| d.1)
        } else {
            Some((f64::from(interval_us) * 1e-6).max(0.01))
        };
        s.next_s = now_s;
        true
    }

    /// The interval of `id`, seconds (`None`: stopped or unknown).
    pub fn interval(&self, id: u32) -> Option<f64> {
        self.streams
            .iter()
            .find(|s| s.id == id)
            .and_then(|s| s.interval_s)
    }

    /// The streams due at `now_s`; each is then scheduled one interval on.
    pub fn due(&mut self, now_s: f64) -> Vec<u32> {
        let mut v = Vec::new();
        for s in &mut self.streams {
            if let Some(i) = s.interval_s
                && now_s >= s.next_s
            {
                v.push(s.id);
                // Never fall behind by more than one interval (a stalled loop does not burst).
                s.next_s = (s.next_s + i).max(now_s);
            }
        }
        v
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn intervals() {
        let mut r = Rates::default();
        assert!(r.due(0.0).contains(&HEARTBEAT));
        assert!(!r.due(0.5).contains(&HEARTBEAT));
        assert!(r.due(1.0).contains(&HEARTBEAT));
        assert!(r.set_interval(HEARTBEAT, -1.0, 1.0));
        assert!(!r.due(5.0).contains(&HEARTBEAT));
        assert!(r.set_interval(HEARTBEAT, 0.0, 5.0));
        assert_eq!(r.interval(HEARTBEAT), Some(1.0));
        assert!(!r.set_interval(9999, 1e6, 0.0));
    }
}

/// The vehicle's state as telemetry reports it, borrowed for the messages of one moment.
#[derive(Debug, Clone, Copy)]
pub struct Snapshot<'a> {
    /// The time.
    pub now: Now,
    /// The mode.
    pub mode: Mode,
    /// Armed.
    pub armed: bool,
    /// A failsafe is active or the robot holds for lost sensors (MAV_STATE_CRITICAL).
    pub critical: bool,
    /// The last fix and its robot time.
    pub last_fix: Option<(GpsFix, f64)>,
    /// The last compass reading and its robot time.
    pub last_compass: Option<(CompassReading, f64)>,
    /// The GPS timeout (`TL_GPS_TMO`), seconds.
    pub gps_timeout_s: f64,
    /// The compass timeout, seconds.
    pub compass_timeout_s: f64,
    /// The last step's output.
    pub last_out: Option<&'a AutopilotOutput>,
    /// The estimator failsafe is active.
    pub estimator_failsafe: bool,
    /// The motors answer.
    pub motors_ok: bool,
    /// The motor controller as last reported.
    pub motor_status: Option<RoboteqStatus>,
    /// A geofence is there (a zone or `FENCE_RADIUS`).
    pub fence_present: bool,
    /// It is enforced (`FENCE_ENABLE`).
    pub fence_enabled: bool,
    /// The fence failsafe is active.
    pub fence_breached: bool,
    /// The flight log: `None` when nothing is recorded, else whether it has dropped nothing.
    pub logging: Option<bool>,
    /// Frames decoded and skipped on all links.
    pub comm_errors: u64,
    /// The wheel command last sent.
    pub wheels: WheelCommand,
    /// The track width, metres (the yaw rate of the wheel speeds).
    pub track_width_m: f64,
    /// The wheel speed of a full command, m/s.
    pub max_wheel_speed_mps: f64,
    /// The estimated position.
    pub position: Option<LatLon>,
    /// Home.
    pub home: LatLon,
    /// Items of the stored mission, home included.
    pub mission_items: usize,
    /// The current item.
    pub current_item: u16,
    /// The mission's state.
    pub mission_state: MissionState,
    /// The mission's id (its CRC).
    pub mission_id: u32,
}

impl Snapshot<'_> {
    /// True while the last usable fix is younger than the GPS timeout (`TL_GPS_TMO`).
    fn fix_fresh(&self) -> bool {
        let timeout = self.gps_timeout_s;
        self.last_fix
            .is_some_and(|(f, at)| f.quality.is_measurement() && self.now.sim_s - at <= timeout)
    }

    fn time_boot_ms(&self) -> u32 {
        (self.now.wall_s * 1000.0) as u32
    }

    fn speed_mps(&self) -> f64 {
        let w = self.wheels;
        ((w.left_mps + w.right_mps) / 2.0).abs()
    }

    fn heading_deg(&self) -> Option<f64> {
        self.last_out
            .and_then(|o| o.estimate)
            .map(|e| e.heading_deg)
    }
}

/// The telemetry component: the streams, and the firmware version AUTOPILOT_VERSION reports.
#[derive(Debug, Clone)]
pub struct Telemetry {
    /// The streams and their intervals.
    pub rates: Rates,
    /// The firmware version (major, minor, patch).
    pub version: (u8, u8, u8),
}

impl Telemetry {
    /// The default streams, reporting `version`.
    pub fn new(version: (u8, u8, u8)) -> Self {
        Self {
            rates: Rates::default(),
            version,
        }
    }

    /// The message `id` as `s` stands, if this vehicle sends it.
    pub fn build(&self, id: u32, s: &Snapshot<'_>) -> Option<MavMessage> {
        Some(match id {
            HEARTBEAT => heartbeat(s),
            SYS_STATUS => sys_status(s),
            GPS_RAW_INT => gps_raw(s)?,
            ATTITUDE => attitude(s)?,
            GLOBAL_POSITION_INT => global_position(s)?,
            MISSION_CURRENT => mission_current(s),
            NAV_CONTROLLER_OUTPUT => nav_controller(s)?,
            VFR_HUD => vfr_hud(s),
            AUTOPILOT_VERSION => autopilot_version(self.version),
            HOME_POSITION => home_position(s),
            _ => return None,
        })
    }
}

/// HEARTBEAT as ArduPilot Rover.
pub fn heartbeat(s: &Snapshot<'_>) -> MavMessage {
    let mut base = MavModeFlag::MAV_MODE_FLAG_CUSTOM_MODE_ENABLED;
    if s.armed {
        base |= MavModeFlag::MAV_MODE_FLAG_SAFETY_ARMED;
    }
    match s.mode {
        Mode::Auto | Mode::Guided | Mode::Rtl => {
            base |= MavModeFlag::MAV_MODE_FLAG_GUIDED_ENABLED;
            if s.mode == Mode::Auto {
                base |= MavModeFlag::MAV_MODE_FLAG_AUTO_ENABLED;
            }
        }
        Mode::Manual => base |= MavModeFlag::MAV_MODE_FLAG_MANUAL_INPUT_ENABLED,
        Mode::Hold => {}
    }
    let status = if s.critical {
        MavState::MAV_STATE_CRITICAL
    } else if s.armed {
        MavState::MAV_STATE_ACTIVE
    } else {
        MavState::MAV_STATE_STANDBY
    };
    MavMessage::HEARTBEAT(HEARTBEAT_DATA {
        custom_mode: s.mode.number(),
        mavtype: MavType::MAV_TYPE_GROUND_ROVER,
        autopilot: MavAutopilot::MAV_AUTOPILOT_ARDUPILOTMEGA,
        base_mode: base,
        system_status: status,
        mavlink_version: 3,
    })
}

/// AUTOPILOT_VERSION: MISSION_INT, COMMAND_INT, MAVLINK2, PARAM_ENCODE_C_CAST, FTP.
pub fn autopilot_version(version: (u8, u8, u8)) -> MavMessage {
    let (a, b, c) = version;
    MavMessage::AUTOPILOT_VERSION(AUTOPILOT_VERSION_DATA {
        capabilities: MavProtocolCapability::MAV_PROTOCOL_CAPABILITY_MISSION_INT
            | MavProtocolCapability::MAV_PROTOCOL_CAPABILITY_COMMAND_INT
            | MavProtocolCapability::MAV_PROTOCOL_CAPABILITY_MAVLINK2
            | MavProtocolCapability::MAV_PROTOCOL_CAPABILITY_PARAM_ENCODE_C_CAST
            | MavProtocolCapability::MAV_PROTOCOL_CAPABILITY_SET_POSITION_TARGET_GLOBAL_INT
            // QGroundControl offers its GeoFence editor's upload only with this bit.
            | MavProtocolCapability::MAV_PROTOCOL_CAPABILITY_MISSION_FENCE
            | MavProtocolCapability::MAV_PROTOCOL_CAPABILITY_FTP,
        uid: 0x7472_616d_6c69_6e65,
        // ArduPilot's layout: major, minor, patch, release type (255 = official).
        flight_sw_version: (u32::from(a) << 24) | (u32::from(b) << 16) | (u32::from(c) << 8) | 255,
        middleware_sw_version: 0,
        os_sw_version: 0,
        board_version: 0,
        vendor_id: 0,
        product_id: 0,
        flight_custom_version: *b"tramline",
        middleware_custom_version: [0; 8],
        os_custom_version: [0; 8],
        uid2: [0; 18],
    })
}

/// SYS_STATUS's present, enabled and health bits, as ArduPilot sets them: a sensor that is
/// there is present and enabled, and healthy while it works; the geofence is present
/// when there is one (a zone or `FENCE_RADIUS`), enabled with `FENCE_ENABLE`, and healthy
/// unless breached (a ground station such as MAVProxy says "fence breach" when the bit is
/// missing); the AHRS (the estimator) is healthy while it has an estimate without a fault;
/// logging is present when the flight log records, healthy while it drops nothing.
pub fn sensors(s: &Snapshot<'_>) -> (MavSysStatusSensor, MavSysStatusSensor, MavSysStatusSensor) {
    use MavSysStatusSensor as S;
    let mut present = S::MAV_SYS_STATUS_SENSOR_3D_MAG
        | S::MAV_SYS_STATUS_SENSOR_GPS
        | S::MAV_SYS_STATUS_SENSOR_MOTOR_OUTPUTS
        | S::MAV_SYS_STATUS_SENSOR_XY_POSITION_CONTROL
        | S::MAV_SYS_STATUS_AHRS;
    let mut health = S::MAV_SYS_STATUS_SENSOR_XY_POSITION_CONTROL;
    let t = s.now.sim_s;
    if s.fix_fresh() {
        health |= S::MAV_SYS_STATUS_SENSOR_GPS;
    }
    let compass_timeout = s.compass_timeout_s;
    if s.last_compass
        .is_some_and(|(c, at)| c.valid && t - at <= compass_timeout)
    {
        health |= S::MAV_SYS_STATUS_SENSOR_3D_MAG;
    }
    if s.last_out
        .is_some_and(|o| o.estimate.is_some() && o.fault.is_none())
        && !s.estimator_failsafe
    {
        health |= S::MAV_SYS_STATUS_AHRS;
    }
    let faults = s
        .motor_status
        .and_then(|s| s.faults)
        .is_some_and(|f| f.0 != 0);
    if s.motors_ok && !faults {
        health |= S::MAV_SYS_STATUS_SENSOR_MOTOR_OUTPUTS;
    }
    if let Some(s) = s.motor_status.filter(|s| s.battery_v.is_some()) {
        present |= S::MAV_SYS_STATUS_SENSOR_BATTERY;
        if !s.battery_low {
            health |= S::MAV_SYS_STATUS_SENSOR_BATTERY;
        }
    }
    let mut enabled = present;
    if s.fence_present {
        present |= S::MAV_SYS_STATUS_GEOFENCE;
        if s.fence_enabled {
            enabled |= S::MAV_SYS_STATUS_GEOFENCE;
        }
    }
    if !s.fence_breached {
        health |= S::MAV_SYS_STATUS_GEOFENCE;
    }
    if let Some(ok) = s.logging {
        present |= S::MAV_SYS_STATUS_LOGGING;
        enabled |= S::MAV_SYS_STATUS_LOGGING;
        if ok {
            health |= S::MAV_SYS_STATUS_LOGGING;
        }
    }
    (present, enabled, health)
}

/// SYS_STATUS: the sensors' bits, the battery, the links' errors.
pub fn sys_status(s: &Snapshot<'_>) -> MavMessage {
    let (present, enabled, health) = sensors(s);
    MavMessage::SYS_STATUS(SYS_STATUS_DATA {
        onboard_control_sensors_present: present,
        onboard_control_sensors_enabled: enabled,
        onboard_control_sensors_health: health,
        load: 0,
        // mV; u16::MAX is "unknown" (no controller reading yet, or `--sitl direct`).
        voltage_battery: s
            .motor_status
            .and_then(|s| s.battery_v)
            .filter(|v| v.is_finite())
            .map_or(u16::MAX, |v| {
                (v * 1000.0).round().clamp(0.0, 65_534.0) as u16
            }),
        current_battery: -1,
        drop_rate_comm: 0,
        errors_comm: s.comm_errors.min(u64::from(u16::MAX)) as u16,
        errors_count1: 0,
        errors_count2: 0,
        errors_count3: 0,
        errors_count4: 0,
        battery_remaining: -1,
        ..Default::default()
    })
}

/// GPS_RAW_INT: the last fix, with its own time; once no usable fix has come within the
/// GPS timeout, NO_FIX (at the last position, as ArduPilot keeps it), so that no ground
/// station shows a fix the robot no longer has.
pub fn gps_raw(s: &Snapshot<'_>) -> Option<MavMessage> {
    let (f, at) = s.last_fix?;
    let fresh = s.fix_fresh();
    let fix_type = match f.quality {
        _ if !fresh => GpsFixType::GPS_FIX_TYPE_NO_FIX,
        FixQuality::RtkFixed => GpsFixType::GPS_FIX_TYPE_RTK_FIXED,
        FixQuality::RtkFloat => GpsFixType::GPS_FIX_TYPE_RTK_FLOAT,
        FixQuality::Dgps => GpsFixType::GPS_FIX_TYPE_DGPS,
        FixQuality::Gps | FixQuality::Pps | FixQuality::Simulation => {
            GpsFixType::GPS_FIX_TYPE_3D_FIX
        }
        _ => GpsFixType::GPS_FIX_TYPE_NO_FIX,
    };
    let hacc_mm = f
        .sigma_m
        .filter(|_| fresh)
        .map_or(0, |s| (s * 1000.0).clamp(0.0, 4e9) as u32);
    Some(MavMessage::GPS_RAW_INT(GPS_RAW_INT_DATA {
        // The fix's own time: its age shows against the vehicle's clock.
        time_usec: (at * 1e6) as u64,
        lat: (f.position.lat_deg * 1e7).round() as i32,
        lon: (f.position.lon_deg * 1e7).round() as i32,
        alt: 0,
        eph: f
            .hdop
            .filter(|_| fresh)
            .map_or(u16::MAX, |h| (h * 100.0).clamp(0.0, 65534.0) as u16),
        epv: u16::MAX,
        vel: (s.speed_mps() * 100.0).clamp(0.0, 65534.0) as u16,
        cog: u16::MAX,
        fix_type,
        satellites_visible: u8::MAX,
        h_acc: hacc_mm,
        ..Default::default()
    }))
}

/// ATTITUDE: the estimate's heading as yaw, the wheels' yaw rate (`None` without an estimate).
pub fn attitude(s: &Snapshot<'_>) -> Option<MavMessage> {
    let h = s.heading_deg()?;
    let yaw = if h > 180.0 { h - 360.0 } else { h };
    let track = s.track_width_m;
    let w = s.wheels;
    Some(MavMessage::ATTITUDE(ATTITUDE_DATA {
        time_boot_ms: s.time_boot_ms(),
        roll: 0.0,
        pitch: 0.0,
        yaw: yaw.to_radians() as f32,
        rollspeed: 0.0,
        pitchspeed: 0.0,
        yawspeed: ((w.left_mps - w.right_mps) / track) as f32,
    }))
}

/// GLOBAL_POSITION_INT: the estimated position, heading and velocity (`None` without one).
pub fn global_position(s: &Snapshot<'_>) -> Option<MavMessage> {
    let p = s.position?;
    let h = s.heading_deg().unwrap_or(0.0);
    let v = (s.wheels.left_mps + s.wheels.right_mps) / 2.0;
    let (sin, cos) = h.to_radians().sin_cos();
    Some(MavMessage::GLOBAL_POSITION_INT(GLOBAL_POSITION_INT_DATA {
        time_boot_ms: s.time_boot_ms(),
        lat: (p.lat_deg * 1e7).round() as i32,
        lon: (p.lon_deg * 1e7).round() as i32,
        alt: 0,
        relative_alt: 0,
        vx: (v * cos * 100.0) as i16,
        vy: (v * sin * 100.0) as i16,
        vz: 0,
        hdg: ((h * 100.0).round() as u16) % 36000,
    }))
}

/// VFR_HUD: ground speed, heading, throttle.
pub fn vfr_hud(s: &Snapshot<'_>) -> MavMessage {
    let max = s.max_wheel_speed_mps;
    MavMessage::VFR_HUD(VFR_HUD_DATA {
        airspeed: 0.0,
        groundspeed: s.speed_mps() as f32,
        alt: 0.0,
        climb: 0.0,
        heading: s.heading_deg().map_or(0, |h| h.round() as i16 % 360),
        throttle: ((s.speed_mps() / max) * 100.0).clamp(0.0, 100.0) as u16,
    })
}

/// MISSION_CURRENT: the current item, the total, the mission's state and id.
pub fn mission_current(s: &Snapshot<'_>) -> MavMessage {
    let n = s.mission_items;
    MavMessage::MISSION_CURRENT(MISSION_CURRENT_DATA {
        seq: if n == 0 {
            0
        } else {
            s.current_item.min((n - 1) as u16)
        },
        total: if n == 0 { u16::MAX } else { (n - 1) as u16 },
        mission_state: s.mission_state,
        mission_mode: u8::from(s.mode == Mode::Auto),
        mission_id: s.mission_id,
        fence_id: 0,
        rally_points_id: 0,
    })
}

/// NAV_CONTROLLER_OUTPUT in AUTO, GUIDED and RTL: XTE (ArduPilot's sign), bearings, distance.
pub fn nav_controller(s: &Snapshot<'_>) -> Option<MavMessage> {
    if !matches!(s.mode, Mode::Auto | Mode::Guided | Mode::Rtl) {
        return None;
    }
    let o = s.last_out?;
    let t = o.tracking?;
    let h = o.estimate.map_or(0.0, |e| e.heading_deg);
    let b = |x: f64| {
        let x = x.rem_euclid(360.0);
        (if x > 180.0 { x - 360.0 } else { x }).round() as i16
    };
    Some(MavMessage::NAV_CONTROLLER_OUTPUT(
        NAV_CONTROLLER_OUTPUT_DATA {
            nav_roll: 0.0,
            nav_pitch: 0.0,
            alt_error: 0.0,
            aspd_error: 0.0,
            // The core's XTE is positive right of the leg; ArduPilot's xtrack_error is positive
            // left, so the sign is flipped here.
            xtrack_error: (-t.xte_m) as f32,
            nav_bearing: b(h - t.heading_error_deg),
            target_bearing: b(t.azimuth_deg),
            wp_dist: t.distance_to_target_m.clamp(0.0, 65535.0) as u16,
        },
    ))
}

/// HOME_POSITION.
pub fn home_position(s: &Snapshot<'_>) -> MavMessage {
    MavMessage::HOME_POSITION(HOME_POSITION_DATA {
        latitude: (s.home.lat_deg * 1e7).round() as i32,
        longitude: (s.home.lon_deg * 1e7).round() as i32,
        altitude: 0,
        q: [1.0, 0.0, 0.0, 0.0],
        time_usec: (s.now.sim_s * 1e6) as u64,
        ..Default::default()
    })
}
