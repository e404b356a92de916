//! FMI 2.0 and 3.0 co-simulation FMUs of the Tramline autopilot and robot.
//!
//! Not built yet: this crate is a placeholder in the workspace until the FMU issue lands.
