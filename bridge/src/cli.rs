//! The command line: `tramline sim | calibrate | xte | bench`.

use std::path::PathBuf;

use clap::{Args, Parser, Subcommand, ValueEnum};

/// Tramline drives field robots along straight lines with RTK GPS and a digital compass, after
/// the angular correction algorithm of Ünal, Kabaş and Eceoğlu.
#[derive(Debug, Parser)]
#[command(name = "tramline", version, about, long_about = None)]
pub struct Cli {
    /// What to do.
    #[command(subcommand)]
    pub command: Command,
}

/// The commands.
#[derive(Debug, Subcommand)]
pub enum Command {
    /// Replay the paper's 18-line field trial in simulation and compare with its Table 2.
    Sim(SimArgs),
    /// The paper's compass calibration (Section 2.3) and the 5-coefficient model from a CSV.
    Calibrate(CalibrateArgs),
    /// The paper's XTE analysis (Eq. 8, Table 2 columns) of a recorded track.
    Xte(XteArgs),
    /// Side-by-side benchmarks.
    #[command(subcommand)]
    Bench(BenchCommand),
}

/// `tramline bench …`.
#[derive(Debug, Subcommand)]
pub enum BenchCommand {
    /// Every guidance law on the 18-line replica, identical seeds and disturbances, on three
    /// layouts (south–north, east–west, diagonal); writes bench.json.
    Guidance(BenchGuidanceArgs),
}

/// `tramline bench guidance`.
#[derive(Debug, Args)]
pub struct BenchGuidanceArgs {
    /// Seeds per law and layout (1..=N).
    #[arg(long, default_value_t = 20, value_parser = clap::value_parser!(u64).range(1..=10_000))]
    pub seeds: u64,
    /// Number of parallel lines.
    #[arg(long, default_value_t = 18)]
    pub lines: u32,
    /// Length of each line, metres.
    #[arg(long, default_value_t = 30.0)]
    pub length: f64,
    /// Distance between lines, metres.
    #[arg(long, default_value_t = 0.70)]
    pub spacing: f64,
    /// Start of the first line, `LAT,LON` in degrees.
    #[arg(long, default_value = "36.94,30.84", allow_hyphen_values = true)]
    pub home: String,
    /// Directory for bench.json.
    #[arg(long, default_value = ".")]
    pub out: PathBuf,
    /// Print bench.json to standard output instead of the table.
    #[arg(long)]
    pub json: bool,
}

/// How compass readings are corrected.
#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum CalibrationArg {
    /// The paper's single offset, 9.21° (right facing north or south only).
    PaperOffset,
    /// The 5-coefficient deviation model fitted to the paper's Table 1.
    FiveCoefficient,
    /// No correction.
    None,
}

/// Terrain of the lines.
#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum TerrainArg {
    /// As in the paper: lines 1–9 rugged, the rest smoother.
    Paper,
    /// Every line rough.
    Rough,
    /// Every line smooth.
    Smooth,
}

/// `tramline sim`.
#[derive(Debug, Args)]
pub struct SimArgs {
    /// Number of parallel lines.
    #[arg(long, default_value_t = 18)]
    pub lines: u32,
    /// Length of each line, metres.
    #[arg(long, default_value_t = 30.0)]
    pub length: f64,
    /// Distance between lines, metres.
    #[arg(long, default_value_t = 0.70)]
    pub spacing: f64,
    /// Cruise speed, m/s.
    #[arg(long, default_value_t = 1.08)]
    pub speed: f64,
    /// True bearing of the first line, degrees clockwise from north (0: south–north lines).
    #[arg(long, default_value_t = 0.0, allow_negative_numbers = true)]
    pub bearing: f64,
    /// Start of the first line, `LAT,LON` in degrees (default: the paper's field near Antalya).
    #[arg(long, default_value = "36.94,30.84", allow_hyphen_values = true)]
    pub home: String,
    /// Terrain of the lines.
    #[arg(long, value_enum, default_value_t = TerrainArg::Paper)]
    pub terrain: TerrainArg,
    /// Seed of every random process: the same seed gives the same run, bit for bit.
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// Guidance law: paper, pure-pursuit, stanley or tramline.
    #[arg(long, default_value = "paper")]
    pub guidance: String,
    /// Compass calibration the robot uses.
    #[arg(long, value_enum, default_value_t = CalibrationArg::PaperOffset)]
    pub calibration: CalibrationArg,
    /// Directory for report.json, tracks.csv, tracks.geojson and tracks.png.
    #[arg(long, default_value = "out/sim")]
    pub out: PathBuf,
    /// Print report.json to standard output instead of the table.
    #[arg(long)]
    pub json: bool,
}

/// `tramline calibrate`.
#[derive(Debug, Args)]
pub struct CalibrateArgs {
    /// CSV of samples: columns `robot_lat_deg,robot_lon_deg,point_lat_deg,point_lon_deg,heading_deg`
    /// (surveyed points) or `heading_deg,azimuth_deg` (like the paper's Table 1).
    pub file: PathBuf,
    /// Also give the correction to use when driving towards this true direction, degrees.
    #[arg(long, allow_negative_numbers = true)]
    pub direction: Option<f64>,
    /// Print JSON instead of text.
    #[arg(long)]
    pub json: bool,
}

/// `tramline xte`.
#[derive(Debug, Args)]
pub struct XteArgs {
    /// The reference line, `LAT1,LON1,LAT2,LON2` in degrees.
    #[arg(long, allow_hyphen_values = true)]
    pub line: String,
    /// CSV with `lat_deg,lon_deg` columns (and optionally `time_s`).
    pub track: PathBuf,
    /// Print JSON instead of text.
    #[arg(long)]
    pub json: bool,
}
