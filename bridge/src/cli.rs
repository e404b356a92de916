//! The command line: `tramline sim | calibrate | xte | bench | run | mission | devices | log |
//! replay | report | keygen | params | decode`.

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
    /// The robot's companion: the autopilot at 10 Hz, speaking MAVLink 2 to ground stations as
    /// an ArduPilot Rover. Without hardware configuration it runs in SITL (simulated robot).
    #[command(long_about = RUN_ABOUT)]
    Run(RunArgs),
    /// Mission files: write the paper's field pattern as a QGroundControl .plan.
    #[command(subcommand)]
    Mission(MissionCommand),
    /// Side-by-side benchmarks.
    #[command(subcommand)]
    Bench(BenchCommand),
    /// The GPS, HMR3000 and RoboteQ simulators on pseudo-terminals, fed by the simulated robot
    /// in real time: prints the three paths, then serves until Ctrl-C; `unplug gps` / `replug
    /// gps` on standard input pull and plug a device.
    #[command(long_about = DEVICES_ABOUT)]
    Devices(DevicesArgs),
    /// Flight logs (MCAP): what a file holds, and repairing an unfinished one.
    #[command(subcommand)]
    Log(LogCommand),
    /// Re-run the autopilot on a flight log's inputs: bit-identical unchanged, or with another
    /// guidance law or speed, what would have happened.
    Replay(ReplayArgs),
    /// The report of `tramline sim` (table, report.json, tracks, picture) from a flight log.
    Report(ReportArgs),
    /// Make a MAVLink 2 signing key file (32 bytes, mode 0600) for `tramline run
    /// --signing-key`: random, or from a passphrase the way MAVProxy does.
    #[command(long_about = KEYGEN_ABOUT)]
    Keygen(KeygenArgs),
    /// The MAVLink parameters of `tramline run`: id, type, unit, range, default and what each
    /// does (from core's one table of tunables, the same the FMU's variables come from).
    Params(ParamsArgs),
    /// Decode a capture of a receiver's (or an HMR3000's) output with the drivers' own codecs:
    /// what each line gave, or why it was refused, and the counts. How to check a new device
    /// before wiring it to the robot.
    #[command(long_about = DECODE_ABOUT)]
    Decode(DecodeArgs),
    /// Open each device's port of a robot.toml and wait for its first valid sentence or
    /// answer: per device, what it saw or why not. The first thing to run after wiring.
    #[command(long_about = CHECK_ABOUT)]
    Check(CheckArgs),
}

const CHECK_ABOUT: &str = "\
Opens the GPS's, the HMR3000's and the RoboteQ's ports as robot.toml names them (as `tramline run
--config` would), and waits for each device's first valid sentence or answer: a GGA from the
GPS, a $PTNTHPR from the HMR3000 (after the configuration commands `tramline run` sends, unless
configure = false), the RoboteQ's answer to ?V. Prints per device what it saw (the fix, the
heading, the battery) or why not (the port cannot be opened, no bytes, bytes but nothing valid
and the refusals by reason, with a hint at the baud rate).

Exit status: 0 when every device answered; else 16 plus 1 for the GPS, 2 for the compass and 4
for the RoboteQ (e.g. 18: the compass failed); 2 for a bad robot.toml or option.";

/// `tramline check`.
#[derive(Debug, Args)]
pub struct CheckArgs {
    /// The robot's robot.toml (its [gps], [compass] and [motors] ports).
    #[arg(long)]
    pub config: PathBuf,
    /// How long to wait for each device, seconds (they are checked at once).
    #[arg(long, default_value_t = 5.0)]
    pub timeout: f64,
}

const DECODE_ABOUT: &str = "\
Decode a capture file with the codecs `tramline run` drives the devices with: the GPS's NMEA
0183 (GGA, RMC, VTG, GST, HDT) or the HMR3000's ($PTNTHPR, $HCHDG, $HCHDT and its # replies).
Every line of the file is fed in order, as the serial port would deliver it; each decoded
sentence is printed with its line number, and every refusal with the reason the driver gives
(checksum mismatch, an unsupported sentence, garbage or binary between sentences, bad
fields). A summary counts what was decoded by sentence and what was refused by reason. Make a
capture with, for example, `cat /dev/ttyUSB0 > capture.nmea` (after `stty -F /dev/ttyUSB0
115200 raw`).";

/// Which device's codec `tramline decode` uses.
#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum DecodeDevice {
    /// The GPS receiver (NMEA 0183).
    Gps,
    /// The Honeywell HMR3000 compass.
    Compass,
}

/// `tramline decode`.
#[derive(Debug, Args)]
pub struct DecodeArgs {
    /// The capture: the bytes as the device sent them.
    #[arg(value_name = "FILE")]
    pub file: PathBuf,
    /// Whose codec to decode with.
    #[arg(long, value_enum, default_value_t = DecodeDevice::Gps)]
    pub device: DecodeDevice,
    /// Print the summary only, not every line.
    #[arg(long)]
    pub summary: bool,
}

/// `tramline params`.
#[derive(Debug, Args)]
pub struct ParamsArgs {
    /// Print the table as Markdown (the table of docs/run.md).
    #[arg(long, conflicts_with = "docs")]
    pub markdown: bool,
    /// Rewrite the generated parameter section of this Markdown page (docs/run.md) in place.
    #[arg(long, value_name = "FILE")]
    pub docs: Option<PathBuf>,
}

const KEYGEN_ABOUT: &str = "\
Make a MAVLink 2 signing key file for `tramline run --signing-key FILE`: 32 raw bytes, mode
0600, written atomically; an existing file is not replaced without --force. Prints the file and
the key's fingerprint (the first 8 bytes of SHA-256 of the key, in hex), never the key.

The key is random (the operating system's generator) unless --passphrase is given: then it is
SHA-256 of the passphrase, the key MAVProxy's `signing setup PASSPHRASE` and `signing key
PASSPHRASE` make from the same text, so the ground station and the robot agree. (For
QGroundControl, install the key over a trusted link and compare fingerprints: docs/signing.md.)

Without --out the file is STATE_DIR/signing.key (the default state directory of `tramline
run`), which `tramline run` loads by itself. See docs/signing.md.";

/// `tramline keygen`.
#[derive(Debug, Args)]
pub struct KeygenArgs {
    /// The key file to write (default: $XDG_STATE_HOME/tramline/signing.key, else
    /// ~/.local/state/tramline/signing.key).
    #[arg(long, value_name = "FILE")]
    pub out: Option<PathBuf>,
    /// Replace an existing key file.
    #[arg(long)]
    pub force: bool,
    /// Derive the key as SHA-256 of this passphrase (as MAVProxy does)
    /// instead of drawing a random one. `-` reads it from the first line of standard input
    /// (keeps it out of the shell history and the process list).
    #[arg(long, value_name = "TEXT", allow_hyphen_values = true)]
    pub passphrase: Option<String>,
}

/// `tramline log …`.
#[derive(Debug, Subcommand)]
pub enum LogCommand {
    /// Messages per topic, metadata, attachments, and whether the file was finished.
    Info(LogFileArgs),
    /// Re-index an unfinished log (after a crash or kill -9) into FILE.recovered.mcap next to
    /// it, keeping the original.
    Recover(LogFileArgs),
}

/// A flight log to read.
#[derive(Debug, Args)]
pub struct LogFileArgs {
    /// The .mcap file.
    pub file: PathBuf,
    /// Print JSON.
    #[arg(long)]
    pub json: bool,
}

/// `tramline replay`.
#[derive(Debug, Args)]
pub struct ReplayArgs {
    /// The .mcap flight log.
    pub file: PathBuf,
    /// Another guidance law (paper, tramline, pure-pursuit, stanley, or a ported rival: agopengps-stanley,
    /// agopengps-pure-pursuit, pythonrobotics-stanley, pythonrobotics-pure-pursuit, ardupilot-l1).
    #[arg(long)]
    pub guidance: Option<String>,
    /// Another cruise speed, m/s.
    #[arg(long)]
    pub speed: Option<f64>,
    /// Field logs: the what-if is driven on this many simulated grounds (seeds 1…N), and its
    /// spread printed beside the logged run.
    #[arg(long, default_value_t = 10, value_parser = clap::value_parser!(u32).range(1..=1000))]
    pub grounds: u32,
    /// Field logs: the simulated ground's roughness (the paper's profiles: rough as its
    /// lines 1–9, smooth as lines 10–18).
    #[arg(long, value_enum, default_value_t = GroundArg::Rough)]
    pub ground: GroundArg,
    /// Field logs: also write the what-if's whatif.png (the tracks, every ground's mean of
    /// means) and whatif.json into this directory.
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// Print JSON.
    #[arg(long)]
    pub json: bool,
}

/// `tramline report`.
#[derive(Debug, Args)]
pub struct ReportArgs {
    /// The .mcap flight log.
    pub file: PathBuf,
    /// Directory for report.json, tracks.csv, tracks.geojson and tracks.png.
    #[arg(long, default_value = "out/report")]
    pub out: PathBuf,
    /// Field logs: legs shorter than this are transits, not lines, metres.
    #[arg(long, default_value_t = 3.0)]
    pub min_line_length: f64,
    /// Print report.json to standard output instead of the table.
    #[arg(long)]
    pub json: bool,
}

/// `tramline devices`.
#[derive(Debug, Args)]
pub struct DevicesArgs {
    /// Expose the simulators on pseudo-terminals (the only mode).
    #[arg(long)]
    pub pty: bool,
    /// Where the simulated robot stands, `LAT,LON` in degrees.
    #[arg(long, default_value = "36.94,30.84", allow_hyphen_values = true)]
    pub home: String,
    /// Its initial true heading, degrees.
    #[arg(long, default_value_t = 0.0, allow_negative_numbers = true)]
    pub heading: f64,
    /// Seed of the simulator's random processes.
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// Keep DIR/gps, DIR/compass, DIR/roboteq as symbolic links to the current ptys (created
    /// if missing; links left by an earlier run are replaced).
    #[arg(long, value_name = "DIR")]
    pub link_dir: Option<PathBuf>,
    /// Run the simulated robot's clock this many times faster than the wall clock (sentences
    /// at N times their rate, the RoboteQ watchdog N times shorter); drive it with `tramline
    /// run --config robot.toml --speedup N` and `[robot] simulated = true`.
    #[arg(long, default_value_t = 1.0)]
    pub speedup: f64,
    /// A fault schedule: lines `AT_S COMMAND` (robot seconds, then any standard-input
    /// command, e.g. `12.5 gps dropout 3`), each run when the robot's clock reaches AT_S and
    /// answered on standard output as if typed; `#` starts a comment.
    #[arg(long, value_name = "FILE")]
    pub faults: Option<PathBuf>,
}

/// `tramline bench …`.
#[derive(Debug, Subcommand)]
pub enum BenchCommand {
    /// Every guidance law on the 18-line replica, identical seeds and disturbances, on three
    /// layouts (south–north, east–west, diagonal); writes bench.json.
    Guidance(BenchGuidanceArgs),
    /// Latency in real-time SITL from the last byte of a GPS GGA or HMR3000 $PTNTHPR sentence
    /// to the first byte of the resulting RoboteQ motor command: p50, p99, max; writes
    /// latency.json. Build with --release for meaningful figures.
    Latency(BenchLatencyArgs),
}

/// `tramline bench latency`.
#[derive(Debug, Args)]
pub struct BenchLatencyArgs {
    /// Seconds of real time to measure (10 samples per second per sentence).
    #[arg(long, default_value_t = 60.0)]
    pub seconds: f64,
    /// Where the simulated robot starts, `LAT,LON` in degrees (it drives a line north).
    #[arg(long, default_value = "36.94,30.84", allow_hyphen_values = true)]
    pub home: String,
    /// Seed of the simulator's random processes.
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// Directory for latency.json.
    #[arg(long, default_value = ".")]
    pub out: PathBuf,
    /// Print latency.json to standard output instead of the table.
    #[arg(long)]
    pub json: bool,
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
    /// Also tune every line law's gains (the paper's law excepted) by one compass search with
    /// one budget on separate tuning seeds, then run the tuned laws on the bench's seeds: the
    /// table and bench.json give the defaults' and the tuned figures, and the gains.
    #[arg(long)]
    pub tune: bool,
    /// Evaluations per law when tuning (each: every layout × every tuning seed).
    #[arg(long, default_value_t = 40, value_parser = clap::value_parser!(u64).range(1..=10_000))]
    pub tune_budget: u64,
    /// Tuning seeds: N seeds from 1001 (or from just above --seeds when that is larger), so
    /// never one of the bench's own (fewer run faster, and the search follows more of their
    /// noise).
    #[arg(long, default_value_t = 10, value_parser = clap::value_parser!(u64).range(1..=1000))]
    pub tune_seeds: u64,
    /// Cruise speed of every law, m/s (default: each law's own, 1.08 m/s, the paper's); the
    /// tuning, with --tune, is done at this speed too.
    #[arg(long)]
    pub speed: Option<f64>,
}

const RUN_ABOUT: &str = "\
The robot's companion process. It runs the autopilot step (the paper's angular correction) at
10 Hz and talks MAVLink 2 to ground stations (QGroundControl, MAVSDK, pymavlink, MAVProxy) as an
ArduPilot Rover: system 1, component 1, HEARTBEAT at 1 Hz, Rover modes MANUAL 0, HOLD 4, AUTO 10,
RTL 11, GUIDED 15, the mission and parameter protocols, telemetry.

Without --config the robot is simulated (SITL): `tramline run` alone is a vehicle
QGroundControl finds on UDP 14550, and MAVSDK on 14540. Plan a mission in QGC (or `tramline
mission field`), upload it, arm, and switch to AUTO. SITL runs the real drivers against device
simulators that speak the GPS's, the HMR3000's and the RoboteQ's bytes (--sitl direct skips
them). With --config robot.toml it opens the serial ports the file names instead.

Links (--mavlink, repeatable; requests are answered on the link they came on, telemetry goes
to all):
  udpout:HOST:PORT     send to a ground station listening there (default: 127.0.0.1:14550
                       and 127.0.0.1:14540)
  udpin:HOST:PORT      listen; answer every peer heard in the last 30 s
  tcpin:HOST:PORT      listen for TCP clients, several at once
  tcpout:HOST:PORT     connect (reconnects when the connection drops)
  serial:/dev/X:BAUD   a telemetry radio

Time: the robot's clock runs --speedup times faster than the wall clock (default 1, real
time); telemetry rates and protocol timeouts stay on the wall clock. With --config, a speedup
other than 1 needs `[robot] simulated = true` in robot.toml (the ports are `tramline devices
--pty --speedup N` run with the same N): real hardware runs in real time.

Parameters (ArduPilot names where they exist: WP_SPEED, WP_RADIUS, FS_GCS_ENABLE, FS_TIMEOUT,
ARMING_CHECK; TL_* for Tramline's: TL_DEADBAND, TL_CORR_RATIO, TL_CAL_MODE, TL_COMPASS_OFS,
TL_DEV_A..E, ...) persist in STATE_DIR/params.parm. A file that does not parse is refused with
its line named, moved aside to params.parm.bad-N, and the defaults are used. The mission
persists in STATE_DIR/mission.plan.

Signing (docs/signing.md): --signing-key FILE (made by `tramline keygen`; mode 0600 or it is
refused), else STATE_DIR/signing.key if it exists, signs every frame sent and rejects badly
signed or replayed frames received. --require-signing also rejects unsigned messages that change
state (commands other than requests, modes, mission and parameter writes, manual control,
position targets); reads stay open so a ground station without the key still sees the vehicle.
Rejections are counted, reported by STATUSTEXT and in the exit summary. SETUP_SIGNING installs
a key only on a trusted link: serial links (unless --untrusted-link), and those named by
--trusted-link.

Every run is recorded to an MCAP flight log in --log-dir (default STATE_DIR/logs): see
docs/flightlog.md, `tramline log`, `tramline replay` and `tramline report`.

Stop with Ctrl-C or SIGTERM: the motors are commanded to stop first. See docs/run.md.";

/// `tramline mission …`.
#[derive(Debug, Subcommand)]
pub enum MissionCommand {
    /// Write the paper's serpentine field (parallel lines joined by short transits) as a
    /// QGroundControl .plan of waypoints, item 0 home at the first line's start.
    Field(FieldArgs),
    /// Download the mission of a running `tramline run` (or any MAVLink vehicle) over UDP and
    /// write it as a .plan (or a QGC WPL 110 file when FILE ends in .waypoints or .txt).
    Export(ExportArgs),
}

/// `tramline mission export`.
#[derive(Debug, Args)]
pub struct ExportArgs {
    /// The file to write.
    pub file: PathBuf,
    /// How to reach the vehicle: `udpin:HOST:PORT` (listen where the vehicle sends, e.g. a
    /// `--mavlink udpout:127.0.0.1:14551` link of `tramline run`) or `udpout:HOST:PORT` (send to
    /// a vehicle's udpin link).
    #[arg(long, default_value = "udpin:127.0.0.1:14551")]
    pub from: String,
    /// Give up after this many seconds.
    #[arg(long, default_value_t = 20.0)]
    pub timeout: f64,
}

/// `tramline mission field`.
#[derive(Debug, Args)]
pub struct FieldArgs {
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
    /// True bearing of the first line, degrees clockwise from north.
    #[arg(long, default_value_t = 0.0, allow_negative_numbers = true)]
    pub bearing: f64,
    /// The .plan to write.
    #[arg(long, default_value = "field.plan")]
    pub out: PathBuf,
}

/// `tramline run`.
#[derive(Debug, Args)]
pub struct RunArgs {
    /// A MAVLink link (repeatable): udpout:HOST:PORT, udpin:HOST:PORT, tcpin:HOST:PORT,
    /// tcpout:HOST:PORT, serial:/dev/X:BAUD. Default: udpout:127.0.0.1:14550 and
    /// udpout:127.0.0.1:14540.
    #[arg(long = "mavlink", value_name = "URL")]
    pub mavlink: Vec<String>,
    /// Run the robot's clock this many times faster than real time (SITL; with --config only
    /// for simulated devices: `[robot] simulated = true`, e.g. `tramline devices --speedup N`),
    /// or `max`: one control step per loop iteration, as fast as the CPU allows, so that a run
    /// is the same on any machine (telemetry and protocol timeouts stay on the wall clock).
    #[arg(long, default_value = "1")]
    pub speedup: tramline_bridge::clock::Speedup,
    /// A parameter file (`NAME VALUE` lines, `#` comments; ArduPilot's .parm format) applied
    /// at start over the stored parameters, like ArduPilot SITL's `--defaults`; an unknown name
    /// or a value out of range is refused with its line.
    #[arg(long, value_name = "FILE")]
    pub defaults: Option<PathBuf>,
    /// Arm and enter AUTO on the loaded mission at the first control step, with no ground
    /// station (SITL runs and tests; the pre-arm checks of the first samples are the mission
    /// runner's own wait for an estimate).
    #[arg(long)]
    pub auto_start: bool,
    /// Stop (as on SIGINT: motors stopped, logs finished) once the mission is complete.
    #[arg(long)]
    pub exit_on_complete: bool,
    /// Where parameters (params.parm) and the mission (mission.plan) are kept across restarts.
    /// Default: $XDG_STATE_HOME/tramline, else ~/.local/state/tramline.
    #[arg(long, value_name = "DIR")]
    pub state_dir: Option<PathBuf>,
    /// A mission to load at start: a QGroundControl .plan (surveys expanded) or a
    /// QGC WPL 110 .waypoints file.
    #[arg(long, value_name = "FILE")]
    pub mission: Option<PathBuf>,
    /// Where the simulated robot starts and home is, `LAT,LON` in degrees (default: the
    /// --mission file's home, else 36.94,30.84, the paper's field).
    #[arg(long, allow_hyphen_values = true)]
    pub home: Option<String>,
    /// The simulated robot's initial true heading, degrees (default 20, as the plant FMU's
    /// and `tramline sim --mission`'s).
    #[arg(long, allow_negative_numbers = true)]
    pub heading: Option<f64>,
    /// Seed of the simulator's random processes (the SITL world): the same seed, mission,
    /// parameters and `--speedup max` give the same run.
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// Log more (debug level) to standard error.
    #[arg(long, short)]
    pub verbose: bool,
    /// The robot's hardware (robot.toml: serial ports, bauds, lever arm, track width, compass
    /// mounting): drive the real GPS, HMR3000 and RoboteQ instead of SITL.
    #[arg(long, value_name = "FILE")]
    pub config: Option<PathBuf>,
    /// How SITL feeds the autopilot: through the drivers and the device simulators (the
    /// bytes of the real devices, over in-memory streams), or from the simulator directly.
    #[arg(long, value_enum, default_value_t = SitlArg::Drivers, conflicts_with = "config")]
    pub sitl: SitlArg,
    /// Where the flight logs go (default: robot.toml's `[log] dir`, else STATE_DIR/logs).
    #[arg(long, value_name = "DIR")]
    pub log_dir: Option<PathBuf>,
    /// Start a new log file after this many MB of messages (0: never; default 256).
    #[arg(long, value_name = "MB")]
    pub log_rotate_mb: Option<f64>,
    /// Start a new log file after this many minutes (0: never; default 60).
    #[arg(long, value_name = "MIN")]
    pub log_rotate_min: Option<f64>,
    /// Do not write a flight log.
    #[arg(long)]
    pub no_log: bool,
    /// The MAVLink 2 signing key (32 bytes or 64 hex digits, mode 0600; `tramline keygen`
    /// makes one). Default: STATE_DIR/signing.key if it exists. With a key every frame sent is
    /// signed and badly signed or replayed frames received are rejected.
    #[arg(long, value_name = "FILE")]
    pub signing_key: Option<PathBuf>,
    /// Reject unsigned messages that would change state (commands, SET_MODE, mission and
    /// parameter writes, manual control, position targets); reads stay allowed.
    #[arg(long)]
    pub require_signing: bool,
    /// Accept SETUP_SIGNING on this link (one of the --mavlink URLs; repeatable). Serial links
    /// are trusted without it.
    #[arg(long, value_name = "URL")]
    pub trusted_link: Vec<String>,
    /// Refuse SETUP_SIGNING on this serial link (e.g. a telemetry radio; repeatable).
    #[arg(long, value_name = "URL")]
    pub untrusted_link: Vec<String>,
}

/// `tramline run --sitl`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum SitlArg {
    /// Drivers ↔ device simulators over in-memory streams (every line of the drivers runs).
    Drivers,
    /// The simulator behind the device traits, no bytes.
    Direct,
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

/// The what-if's ground.
#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum GroundArg {
    /// The paper's rugged lines 1–9: a yaw-rate disturbance of 1°/s, a bump every 5 m.
    Rough,
    /// The paper's smoother lines 10–18: 0.3°/s, a bump every 20 m.
    Smooth,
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
    /// Drive this mission instead of the paper's field: a QGroundControl .plan or a
    /// QGC WPL 110 file. The robot starts at its home (item 0), facing 20°, as the plant FMU
    /// starts, on one ground throughout (--terrain rough, the default, or smooth).
    #[arg(long, value_name = "FILE", conflicts_with_all = ["lines", "length", "spacing", "bearing", "home"])]
    pub mission: Option<PathBuf>,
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
    /// Terrain of the lines (default: paper for the field, rough for a --mission).
    #[arg(long, value_enum)]
    pub terrain: Option<TerrainArg>,
    /// Seed of every random process: the same seed gives the same run, bit for bit.
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// Guidance law: paper, tramline, pure-pursuit, stanley, or a ported rival:
    /// agopengps-stanley, agopengps-pure-pursuit, pythonrobotics-stanley,
    /// pythonrobotics-pure-pursuit, ardupilot-l1.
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
    /// Run the replica through the whole stack: the samples go through the GPS and HMR3000
    /// simulators as bytes and back through the drivers, the commands through the RoboteQ
    /// driver to the controller simulator (in-memory streams, as fast as the CPU allows).
    #[arg(long)]
    pub full_stack: bool,
    /// Do not write the flight log (OUT/flight.mcap; see docs/flightlog.md).
    #[arg(long)]
    pub no_log: bool,
}

/// `tramline calibrate`.
#[derive(Debug, Args)]
pub struct CalibrateArgs {
    /// CSV of samples: columns `robot_lat_deg,robot_lon_deg,point_lat_deg,point_lon_deg,heading_deg`
    /// (surveyed points) or `heading_deg,azimuth_deg` (like the paper's Table 1).
    #[arg(required_unless_present = "swing", conflicts_with = "swing")]
    pub file: Option<PathBuf>,
    /// Instead of a file: drive the compass swing (eight 10 m legs, 45° apart) on the simulated
    /// robot, fit the model from GPS course against the raw compass, and compare it with the
    /// simulator's true deviation.
    #[arg(long)]
    pub swing: bool,
    /// The seed of the simulated swing.
    #[arg(long, default_value_t = 1, requires = "swing")]
    pub seed: u64,
    /// Length of each swing leg, metres.
    #[arg(long, default_value_t = 10.0, requires = "swing")]
    pub leg_length: f64,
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

/// The `--help` text of `tramline devices`.
pub const DEVICES_ABOUT: &str = "\
The GPS, HMR3000 and RoboteQ simulators on pseudo-terminals, fed by the simulated robot (10 Hz
of robot time; --speedup N runs the robot's clock N times faster than the wall, for `tramline run
--config robot.toml --speedup N` with `[robot] simulated = true`): prints `gps /dev/pts/N`,
`compass /dev/pts/N`, `roboteq /dev/pts/N`, then serves until Ctrl-C or SIGTERM.

With --link-dir DIR, DIR/gps, DIR/compass and DIR/roboteq are symbolic links to the current
ptys (like udev's /dev/serial/by-id links): name them in robot.toml, and they survive an unplug.

Commands on standard input, one per line, each answered with one line on standard output:
  unplug DEVICE   close DEVICE's pty (the port the other program has open fails or hangs up,
                  as a pulled USB adapter does) and remove its link -> `unplugged DEVICE`
  replug DEVICE   a new pty for DEVICE, its simulator started afresh, its link pointed at
                  it -> `replugged DEVICE /dev/pts/M`
  where           the simulated robot's true position and heading
                  -> `robot LAT LON HEADING_DEG` (8 and 2 decimals)
Faults (T is the world's robot time, seconds, when the fault was taken):
  gps dropout SECONDS      no fix for SECONDS of robot time (whole 10 Hz epochs): GGA quality 0
                           -> `injected gps dropout SECONDS at T`
  compass spike DEG COUNT  the next COUNT HMR3000 readings off by DEG degrees
                           -> `injected compass spike DEG COUNT at T`
  roboteq reject COUNT     the next COUNT motor commands (!G, !M) answered `-`, not applied
                           -> `injected roboteq reject COUNT at T`
  faults                   what the faults did so far -> `faults gps_epochs_without_fix N
                           compass_readings_spiked N roboteq_rejected N roboteq_pending N at T`
--faults FILE runs such commands by robot time: lines `AT_S COMMAND` (e.g. `12.5 gps dropout
3`), each answered as if typed when the clock reaches AT_S.
DEVICE is gps, compass or roboteq. A refused command is answered `error: ...`.";
