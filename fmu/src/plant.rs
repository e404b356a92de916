//! The plant model: the core's simulated robot and sensors ([`Plant`]) behind the plant's
//! variable table.
//!
//! The outputs at a communication point are the GPS fix and compass reading sampled there
//! (once: sampling draws from the seeded noise streams, as `run_trial` does once per tick) and
//! the true pose. `doStep` sends the wheel command of the inputs, integrates to the end of the
//! step and samples again.
//!
//! A serialised FMU state holds the [`Plant`] itself (its serde form: the whole simulator
//! state, random streams included, of a size that does not grow with time); a deserialised
//! plant carries on bit-identically.

use thiserror::Error;
use tramline_core::calibrate::FiveCoefficient;
use tramline_core::error::InvalidValue;
use tramline_core::geo::{En, EnuFrame, GeoError, LatLon};
use tramline_core::kinematics::{Pose, WheelSpeeds};
use tramline_core::sim::{Plant, SimConfig, SimError, Terrain};

use crate::values::Values;

/// Why the plant could not be built, stepped or restored.
#[derive(Debug, Clone, PartialEq, Error)]
pub enum PlantError {
    /// A `terrain` code other than 0 and 1.
    #[error("terrain must be 0 (rough) or 1 (smooth), got {0}")]
    Terrain(i32),
    /// A parameter of the simulator is out of range.
    #[error(transparent)]
    Config(InvalidValue),
    /// The origin is not a position.
    #[error("origin_lat_deg / origin_lon_deg: {0}")]
    Origin(#[source] GeoError),
    /// No local frame at the origin.
    #[error(transparent)]
    Frame(GeoError),
    /// A negative `seed`.
    #[error("seed must not be negative, got {0}")]
    Seed(i32),
    /// The simulator refused the start or a step.
    #[error(transparent)]
    Sim(#[from] SimError),
    /// A serialised state's plant has a configuration that is not valid.
    #[error("the state's plant configuration is not valid: {0}")]
    StateConfig(#[source] InvalidValue),
    /// A serialised state's plant is at another time than the state.
    #[error("the state's plant is at {plant_s} s, its communication time is {now_s} s")]
    StateTime {
        /// The plant's time, seconds.
        plant_s: f64,
        /// The state's communication time, seconds.
        now_s: f64,
    },
}

macro_rules! p {
    ($n:literal) => {
        crate::vr!(PLANT, $n)
    };
}

/// The plant model's simulation state.
#[derive(Debug, Clone, PartialEq)]
pub struct PlantState {
    /// The simulated robot and sensors.
    pub plant: Plant,
}

/// The terrain of a `terrain` code.
///
/// # Errors
///
/// [`PlantError::Terrain`] for a code other than 0 and 1.
pub fn terrain(code: i32) -> Result<Terrain, PlantError> {
    match code {
        0 => Ok(Terrain::Rough),
        1 => Ok(Terrain::Smooth),
        n => Err(PlantError::Terrain(n)),
    }
}

/// The simulator configuration the parameters describe.
///
/// # Errors
///
/// [`PlantError`] naming the parameter that is out of range.
pub fn sim_config(v: &Values) -> Result<SimConfig, PlantError> {
    let mut c = SimConfig::paper();
    c.robot.track_width_m = v.real(p!("track_width_m"));
    c.robot.skid_track_factor = v.real(p!("skid_track_factor"));
    c.robot.motor_time_constant_s = v.real(p!("motor_time_constant_s"));
    c.robot.left_gain = v.real(p!("left_gain"));
    c.robot.right_gain = v.real(p!("right_gain"));
    c.latency_s = v.real(p!("latency_s"));
    c.plant_dt_s = v.real(p!("plant_dt_s"));
    c.terrain.initial = terrain(v.int(p!("terrain")))?;
    c.gps.white_sigma_m = v.real(p!("gps_noise_m"));
    c.gps.multipath_sigma_m = v.real(p!("gps_multipath_m"));
    c.gps.lever_forward_m = v.real(p!("gps_lever_forward_m"));
    c.compass.noise_sigma_deg = v.real(p!("compass_noise_deg"));
    if !v.boolean(p!("compass_deviation")) {
        c.compass.deviation = FiveCoefficient::default();
    }
    c.validate().map_err(PlantError::Config)?;
    Ok(c)
}

fn sample(plant: &mut Plant, v: &mut Values) {
    let gps = plant.gps();
    let compass = plant.compass();
    v.set_real(p!("gps_lat_deg"), gps.position.lat_deg);
    v.set_real(p!("gps_lon_deg"), gps.position.lon_deg);
    v.set_int(p!("gps_fix_quality"), i32::from(gps.quality.gga_code()));
    v.set_real(p!("gps_reported_sigma_m"), gps.sigma_m.unwrap_or(0.0));
    v.set_real(p!("gps_hdop"), gps.hdop.unwrap_or(0.0));
    v.set_real(p!("compass_heading_deg"), compass.heading_deg);
    v.set_bool(p!("compass_valid"), compass.valid);
    v.set_bool(p!("compass_warning"), compass.warning);
    let truth = plant.truth();
    let ll = plant.frame().to_geodetic(truth.position);
    v.set_real(p!("true_lat_deg"), ll.lat_deg);
    v.set_real(p!("true_lon_deg"), ll.lon_deg);
    v.set_real(p!("true_heading_deg"), truth.heading_deg);
    v.set_real(p!("true_east_m"), truth.position.east_m);
    v.set_real(p!("true_north_m"), truth.position.north_m);
}

/// A plant at rest at its start for the parameters in `v`, sampled at time 0 (the outputs in
/// `v` are written).
///
/// # Errors
///
/// [`PlantError`] naming the bad parameter.
pub fn build(v: &mut Values) -> Result<PlantState, PlantError> {
    let config = sim_config(v)?;
    let origin = LatLon::new(v.real(p!("origin_lat_deg")), v.real(p!("origin_lon_deg")))
        .map_err(PlantError::Origin)?;
    let frame = EnuFrame::new(origin).map_err(PlantError::Frame)?;
    let start = Pose {
        position: En::new(v.real(p!("start_east_m")), v.real(p!("start_north_m"))),
        heading_deg: v.real(p!("initial_heading_deg")),
    };
    let seed = u64::try_from(v.int(p!("seed"))).map_err(|_| PlantError::Seed(v.int(p!("seed"))))?;
    let mut plant = Plant::new(&config, frame, start, seed)?;
    plant.set_terrain(config.terrain.initial);
    sample(&mut plant, v);
    Ok(PlantState { plant })
}

/// Runs the plant to `until_s` with the wheel command and terrain in `v`, then samples.
///
/// # Errors
///
/// [`PlantError`] when the terrain code is unknown, the command is not finite or the time goes
/// backwards (nothing changed).
pub fn step(state: &mut PlantState, v: &mut Values, until_s: f64) -> Result<(), PlantError> {
    state.plant.set_terrain(terrain(v.int(p!("terrain")))?);
    let command = WheelSpeeds::new(
        v.real(p!("left_wheel_speed_mps")),
        v.real(p!("right_wheel_speed_mps")),
    );
    state.plant.advance(until_s, command)?;
    sample(&mut state.plant, v);
    Ok(())
}

/// The plant of a serialised FMU state whose time is `now_s`, checked: its configuration must
/// be valid and its time `now_s` (or 0, before the first step).
///
/// # Errors
///
/// [`PlantError::StateConfig`] or [`PlantError::StateTime`].
pub fn restore(plant: Plant, now_s: f64) -> Result<PlantState, PlantError> {
    plant.config().validate().map_err(PlantError::StateConfig)?;
    let t = plant.time_s();
    if t != 0.0 && t != now_s {
        return Err(PlantError::StateTime { plant_s: t, now_s });
    }
    Ok(PlantState { plant })
}
