//! Device simulators that speak the real devices' bytes, fed from the core simulator.
//!
//! In SITL each driver talks to its simulator over a [`tokio::io::duplex`] stream (or a
//! [`Pty`](super::port::Pty), for other software and bench tests), so every line of the
//! drivers runs as on the robot. The feeding loop, per step of the core `Plant`:
//!
//! ```text
//! gps_tx.send(GpsEpoch::new(t, plant.gps()))              -> GGA, GST, RMC, VTG bytes
//! compass_tx.send(CompassSample::new(plant.compass(), plant.compass_status()))
//!                                                         -> $PTNTHPR bytes (once configured)
//! let m = motors_rx.borrow();                             <- what the RoboteQ simulator applies,
//!                                                            watchdog included
//! ```
//!
//! | simulator | reads | writes |
//! |---|---|---|
//! | [`gps::run`] | [`gps::GpsEpoch`]s | NMEA sentences |
//! | [`compass::run`] | [`compass::CompassSample`]s and `#` / query commands | `$PTNTHPR`, `#!0000` |
//! | [`roboteq::run`] | RoboteQ commands | echo, `+`/`-`, `X=…`; the applied [`roboteq::MotorOutput`] |
//!
//! [`bench`] starts all three at once, on duplex streams (SITL) or on ptys (bench tests).

pub mod bench;
pub mod compass;
pub mod gps;
pub mod roboteq;
