//! Seeded plant and sensor models, for replaying the paper's field trial (§2.4, §3) in software.
//!
//! The trial: 18 straight lines of about 30 m, 70 cm apart, driven north–south at 1.08 m/s
//! on a harvested wheat field near Antalya, lines 1–9 on rugged ground and 10–18 on smoother
//! ground, with an RTK GPS and an HMR3000 compass at 10 Hz. [`Plant`] models that robot
//! (§2.1), its ground and its sensors (§2.2); the autopilot closes the loop around it.
//!
//! # Layout
//!
//! | module | what |
//! |---|---|
//! | [`config`] | [`SimConfig`]: every figure, default = the paper's setup, `validate()` |
//! | [`robot`] | skid-steer drive: RoboteQ quantisation, motor lag, gains, traction, effective track |
//! | [`terrain`] | Gauss–Markov yaw disturbance, bumps, cross-slope slip; `Rough` / `Smooth` |
//! | [`gps`] | RTK GPS: lever arm, white noise, multipath, float and loss episodes |
//! | [`compass`] | HMR3000: deviation (Table 1 fit), filter, noise, resolution, interference |
//! | [`latency`] | the command delay line (fixed-size ring buffer) |
//! | `noise` | seeded streams, Gauss–Markov process |
//! | [`plant`] | [`Plant`]: everything stepped together |
//!
//! # Determinism
//!
//! A run is a function of the configuration, the start, the seed and the commands: the same
//! inputs give a bit-identical run. Each random model draws from its own ChaCha8 stream (same
//! key from the seed, its own stream number), so changing one model's figures or its sampling
//! never changes what another model draws. Nothing allocates once the plant is built.
//!
//! A [`Plant`] serialises (serde) as its state, the streams' positions included, so a saved and
//! restored plant goes on exactly as the original would.
//!
//! # Conventions
//!
//! Compass headings (degrees clockwise from north), yaw rate clockwise positive, positions in
//! metres east and north in the field's [`EnuFrame`](crate::geo::EnuFrame); radians only
//! inside the maths.

pub mod compass;
pub mod config;
pub mod gps;
pub mod latency;
mod noise;
pub mod plant;
pub mod robot;
pub mod terrain;

#[cfg(test)]
mod tests;

/// The robot's true heading when a simulation starts without one given (the plant FMU's
/// `initial_heading_deg`, `tramline run`'s SITL, `tramline sim --mission`), degrees: 20° off
/// the paper's north–south lines, so the first leg starts with the paper's in-place turn.
pub const DEFAULT_START_HEADING_DEG: f64 = 20.0;

pub use compass::{CompassConfig, CompassStatus, PAPER_TABLE1_DEVIATION};
pub use config::SimConfig;
pub use gps::{GpsConfig, GpsMode};
pub use plant::{Plant, SimError};
pub use robot::RobotConfig;
pub use terrain::{Terrain, TerrainConfig, TerrainProfile};
