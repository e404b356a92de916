//! One module per subcommand.

pub mod bench;
pub mod calibrate;
pub mod devices;
pub mod mission;
pub mod run;
pub mod sim;
pub mod xte;
