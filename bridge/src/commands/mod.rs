//! One module per subcommand.

pub mod calibrate;
pub mod mission;
pub mod run;
pub mod sim;
pub mod xte;
