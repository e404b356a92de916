//! # tramline-bridge
//!
//! The library of the `tramline` program: the robot's companion process (drivers, MAVLink,
//! flight log, SITL) and the simulator's and analysis tools' IO. Everything that steers is in
//! `tramline-core`; this crate is IO around it. The command line (clap) and the subcommands
//! live in the binary (`src/main.rs`, `src/cli.rs`, `src/commands/`), not here.
//!
//! # Layout
//!
//! | module | what |
//! |---|---|
//! | [`mavlink`] | MAVLink 2 towards ground stations: links, the vehicle state machine, mission and parameter protocols |
//! | [`sitl`] | the simulated robot behind those traits |
//! | [`clock`] | real time or `--speedup N` |
//! | [`flightlog`] | the MCAP flight log: writer thread, schemas, raw-byte taps, reading, recovery, lines from a log |
//! | [`report`] | `report.json` and the table beside the paper's Table 2 |
//! | [`tracks`] | `tracks.csv`, `tracks.geojson`, atomic file writes |
//! | [`run`] | `tramline run` as a function: `run(config, devices, links, clock, shutdown) -> RunSummary` |
//! | [`saver`] | the persistence thread of `tramline run`: state files written off the control task, acknowledgements after |
//! | [`persist`] | the state files of `tramline run`: atomic writes, CRC-32 and version checks, refused files kept aside |
//! | [`plot`] | `tracks.png` |
//! | [`input`] | users' CSV files, with errors naming file, line and column |
//! | [`error`] | the user-input error (exit status 2) |
//! | [`devices`] | GPS, HMR3000 and RoboteQ: codecs, drivers, device simulators, `robot.toml`; the source/sink traits the control loop polls |

pub mod clock;
pub mod devices;
pub mod error;
pub mod flightlog;
pub mod full_stack;
pub mod input;
pub mod mavlink;
pub mod persist;
pub mod plot;
pub mod report;
pub mod run;
pub mod saver;
pub mod sitl;
pub mod tracks;
