//! One module per subcommand.

pub mod calibrate;
pub mod sim;
pub mod xte;
