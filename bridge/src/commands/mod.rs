//! One module per subcommand.

pub mod bench;
pub mod calibrate;
pub mod sim;
pub mod xte;
