//! The plant: robot, ground and sensors stepped together in time.
//!
//! [`Plant::advance`] integrates from the current time to a later one in equal steps of at
//! most [`SimConfig::plant_dt_s`]. In each step: the commands that have come through the latency
//! become active; the motors move towards the active command; the mean tyre speeds over the step
//! become ground speeds (gains, traction) and a body velocity (Eq. 2 with the skid-steer
//! effective track); the ground adds its yaw disturbance and slope slip; the pose moves along
//! the exact arc (Eq. 1, 4: [`integrate_arc`]); the compass filter follows the new heading.
//! The GPS is evaluated when sampled.

use serde::{Deserialize, Serialize};
use thiserror::Error;

use super::compass::{CompassModel, CompassStatus};
use super::config::SimConfig;
use super::gps::{GpsMode, GpsModel};
use super::latency::CommandQueue;
use super::robot::Drive;
use super::terrain::{Terrain, TerrainModel};
use crate::angle::wrap_360;
use crate::error::{InvalidValue, finite};
use crate::geo::{En, EnuFrame};
use crate::kinematics::{DiffDrive, KinematicsError, Pose, Twist, WheelSpeeds, integrate_arc};
use crate::sensors::{CompassReading, GpsFix};

/// What went wrong in the simulator.
#[derive(Debug, Clone, Copy, PartialEq, Error)]
pub enum SimError {
    /// A number (configuration, start pose, command, time) was NaN, infinite or out of range.
    #[error(transparent)]
    Invalid(#[from] InvalidValue),
    /// The drive geometry was rejected by the kinematics.
    #[error(transparent)]
    Kinematics(#[from] KinematicsError),
    /// [`Plant::advance`] was asked for a time before the current one.
    #[error("cannot advance backwards in time: now {now_s} s, asked for {until_s} s")]
    TimeBackwards {
        /// The plant's time, seconds.
        now_s: f64,
        /// The time asked for, seconds.
        until_s: f64,
    },
}

/// Steps of one `advance` are due when this close to the end (rounding in `Δt / dt`).
const STEP_SLACK: f64 = 1e-9;

/// The simulated robot in its field, with its sensors: seeded, deterministic, allocation-free
/// when stepped.
///
/// It serialises (serde) as its whole state, the position of every random stream included, in
/// a size that does not grow with time: a deserialised plant carries on bit-identically. What
/// is deserialised is not checked; for untrusted input, check [`Plant::config`] with
/// [`SimConfig::validate`].
///
/// ```
/// use tramline_core::geo::{En, EnuFrame, LatLon};
/// use tramline_core::kinematics::{Pose, WheelSpeeds};
/// use tramline_core::sim::{Plant, SimConfig};
///
/// let frame = EnuFrame::new(LatLon::new(36.94, 30.84)?)?;
/// let start = Pose { position: En::new(0.0, 0.0), heading_deg: 0.0 };
/// let mut plant = Plant::new(&SimConfig::default(), frame, start, 42)?;
/// for k in 1..=100 {
///     let fix = plant.gps();
///     let heading = plant.compass();
///     // ... the autopilot turns the samples into a command ...
///     plant.advance(k as f64 * 0.1, WheelSpeeds::new(1.08, 1.08))?;
/// }
/// assert!(plant.truth().position.north_m > 9.0);
/// # Ok::<(), Box<dyn std::error::Error>>(())
/// ```
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Plant {
    config: SimConfig,
    frame: EnuFrame,
    drive_geometry: DiffDrive,
    time_s: f64,
    pose: Pose,
    drive: Drive,
    ground: WheelSpeeds,
    queue: CommandQueue,
    terrain: TerrainModel,
    gps: GpsModel,
    compass: CompassModel,
}

impl Plant {
    /// A robot at rest at `start` (its turning centre, true heading) at time 0, on the
    /// configured initial terrain. `seed` fixes every random draw of the run.
    ///
    /// # Errors
    ///
    /// [`SimError::Invalid`] naming the first bad configuration field or start value.
    pub fn new(
        config: &SimConfig,
        frame: EnuFrame,
        start: Pose,
        seed: u64,
    ) -> Result<Self, SimError> {
        config.validate()?;
        finite("start.position.east_m", start.position.east_m)?;
        finite("start.position.north_m", start.position.north_m)?;
        let heading_deg = wrap_360(finite("start.heading_deg", start.heading_deg)?);
        let pose = Pose {
            position: start.position,
            heading_deg,
        };
        let drive_geometry = DiffDrive::new(config.robot.effective_track_m())?;
        let antenna = config.gps.antenna(pose.position, pose.heading_deg);
        Ok(Self {
            config: *config,
            frame,
            drive_geometry,
            time_s: 0.0,
            pose,
            drive: Drive::default(),
            ground: WheelSpeeds::STOP,
            queue: CommandQueue::new(WheelSpeeds::STOP),
            terrain: TerrainModel::new(&config.terrain, seed),
            gps: GpsModel::new(&config.gps, seed, 0.0, antenna),
            compass: CompassModel::new(&config.compass, seed, 0.0, heading_deg),
        })
    }

    /// Moves the robot onto other ground; its figures apply from the next step.
    pub fn set_terrain(&mut self, terrain: Terrain) {
        self.terrain.set_terrain(&self.config.terrain, terrain);
    }

    /// The ground the robot is on.
    pub fn terrain(&self) -> Terrain {
        self.terrain.terrain()
    }

    /// Integrates from the current time to `until_s` in equal steps of at most
    /// [`SimConfig::plant_dt_s`]. `command` is what the controller sent at the current time:
    /// quantised and clamped like a RoboteQ channel command, it reaches the motors after
    /// [`SimConfig::latency_s`] and stays until a later command does. `until_s` equal to the
    /// current time only sends the command.
    ///
    /// # Errors
    ///
    /// [`SimError::Invalid`] for a non-finite command or time, [`SimError::TimeBackwards`]
    /// for a time before the current one. The plant is unchanged on error.
    pub fn advance(&mut self, until_s: f64, command: WheelSpeeds) -> Result<(), SimError> {
        finite("until_s", until_s)?;
        finite("command.left_mps", command.left_mps)?;
        finite("command.right_mps", command.right_mps)?;
        if until_s < self.time_s {
            return Err(SimError::TimeBackwards {
                now_s: self.time_s,
                until_s,
            });
        }
        let quantised = self.config.robot.quantise_wheels(command);
        self.queue
            .push(self.time_s + self.config.latency_s, quantised);

        let t0 = self.time_s;
        let span = until_s - t0;
        if span <= 0.0 {
            return Ok(());
        }
        let steps = (span / self.config.plant_dt_s - STEP_SLACK).ceil().max(1.0);
        let h = span / steps;
        // `steps` is a positive whole number; the cast saturates for absurd spans.
        let n = steps as u64;
        for k in 0..n {
            let start = t0 + k as f64 * h;
            let end = if k + 1 == n {
                until_s
            } else {
                t0 + (k + 1) as f64 * h
            };
            self.step(start, end, h);
        }
        self.time_s = until_s;
        Ok(())
    }

    /// One plant step from `start_s` to `end_s` (`h_s` long).
    fn step(&mut self, start_s: f64, end_s: f64, h_s: f64) {
        let robot = &self.config.robot;
        let target = self.queue.update(start_s);
        let before = self.drive.wheels;
        self.drive.step(robot, target, h_s);
        let after = self.drive.wheels;
        let mean = WheelSpeeds::new(
            0.5 * (before.left_mps + after.left_mps),
            0.5 * (before.right_mps + after.right_mps),
        );
        self.ground = robot.ground_speeds(mean);
        let wheels = self.drive_geometry.forward(self.ground);
        let push = self.terrain.step(
            &self.config.terrain,
            self.pose.heading_deg,
            self.ground.left_mps,
            self.ground.right_mps,
            h_s,
        );
        let twist = Twist {
            v_mps: wheels.v_mps,
            yaw_rate_dps: wheels.yaw_rate_dps + push.yaw_rate_dps,
        };
        let mid_heading_deg = self.pose.heading_deg + 0.5 * twist.yaw_rate_dps * h_s;
        let mut next = integrate_arc(self.pose, twist, h_s);
        next.position = next
            .position
            .offset(mid_heading_deg + 90.0, push.lateral_mps * h_s);
        self.pose = next;
        self.compass
            .step(&self.config.compass, end_s, h_s, self.pose.heading_deg);
    }

    /// A GPS fix at the current time (the antenna, on its lever arm, with the receiver's
    /// errors and mode).
    pub fn gps(&mut self) -> GpsFix {
        let antenna = self
            .config
            .gps
            .antenna(self.pose.position, self.pose.heading_deg);
        self.gps
            .sample(&self.config.gps, &self.frame, self.time_s, antenna)
    }

    /// A compass reading at the current time.
    pub fn compass(&mut self) -> CompassReading {
        self.compass.sample(&self.config.compass)
    }

    /// The compass's magnetic status now.
    pub fn compass_status(&self) -> CompassStatus {
        self.compass.status()
    }

    /// The GPS receiver's mode at its last sample.
    pub fn gps_mode(&self) -> GpsMode {
        self.gps.mode()
    }

    /// The true pose: the turning centre and the true heading.
    pub fn truth(&self) -> Pose {
        self.pose
    }

    /// The true position of the GPS antenna.
    pub fn antenna_truth(&self) -> En {
        self.config
            .gps
            .antenna(self.pose.position, self.pose.heading_deg)
    }

    /// The plant's time, seconds since the start.
    pub fn time_s(&self) -> f64 {
        self.time_s
    }

    /// The speeds the motors deliver at the tyres now, m/s: the active command after
    /// quantisation, clamping and the motor lag, before the side gains and traction.
    pub fn applied_wheels(&self) -> WheelSpeeds {
        self.drive.wheels
    }

    /// The command the motors are following now (quantised, after the latency), m/s.
    pub fn active_command(&self) -> WheelSpeeds {
        self.queue.active()
    }

    /// The sides' speeds over the ground in the last step, m/s (delivered × gain × traction).
    pub fn ground_speeds(&self) -> WheelSpeeds {
        self.ground
    }

    /// The configuration the plant runs with.
    pub fn config(&self) -> &SimConfig {
        &self.config
    }

    /// The local frame of the field.
    pub fn frame(&self) -> &EnuFrame {
        &self.frame
    }
}
