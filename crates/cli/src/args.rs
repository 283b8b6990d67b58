// One file: clap's derive types of every subcommand side by side, so that option groups shared between
// commands are defined once and seen together.
//! Command-line arguments, stage one: values typed as they are parsed (`values`), defaults taken from
//! the libraries' own (`SonarConfig::default()` and friends), so `--help` shows the one true default.
//! `commands` turns them into the libraries' configurations, one function per configuration.

use crate::values::{self, ClampArg, Range};
use clap::{Args, Parser, Subcommand, ValueEnum};
use evgrid::{Clamp, Extent, GridConfig, SonarConeModel};
use placelib::RotationSearch;
use sonar_sim::{SimConfig, SonarConfig};
use std::path::PathBuf;

/// Learn and recognise the places of a building from range sensing (Langley, Pfleger & Sahami).
#[derive(Debug, Parser)]
#[command(name = "placelearn", version, about, propagate_version = true)]
pub struct Cli {
    /// What to do.
    #[command(subcommand)]
    pub command: Command,
}

/// The subcommands.
#[derive(Debug, Subcommand)]
pub enum Command {
    /// List the built-in worlds, or one world, with their places and which places connect.
    Worlds(WorldsArgs),
    /// Simulate sensing cases: one MCAP sensor log per case, plus manifest.json.
    Simulate(SimulateArgs),
    /// Draw a world's plan (`render plan`) or an evidence grid (`render grid`) as PNG.
    #[command(subcommand)]
    Render(RenderCommand),
    /// Build an evidence grid from a sensor log (MCAP), over all scans or a range of them.
    Grid(GridArgs),
    /// Import a log from another format into MCAP.
    #[command(subcommand)]
    Import(ImportCommand),
    /// Align a real log to its building's plan: the transform from the log's frame to the plan's.
    Align(AlignArgs),
    /// Label a log's scans with the plan's rooms (after `align`): the segments, runs of scans in one room.
    Label(LabelArgs),
    /// Cut a labelled log (after `label`) into cases: one grid per stretch of a visit, with its pose and
    /// room, a manifest for `train --manifest` and the route in log order for `recognize --tour`.
    Cases(CasesArgs),
    /// Export an evidence grid for other tools: a ROS map (YAML + PGM) or MCAP OccupancyGrid.
    Export(ExportArgs),
    /// Store labelled grids in a place library (creates it, or appends).
    Train(TrainArgs),
    /// Recognise the place of a grid against a library (or answer "unknown place").
    Recognize(RecognizeArgs),
    /// Fit the library's open-set model (P(unknown place)) and store it in the library.
    Calibrate(CalibrateArgs),
    /// Form places from a tour of unlabelled grids: a new library of place-001, place-002, ...
    Discover(DiscoverArgs),
    /// Register one grid against another: the best shift and its score.
    Match(MatchArgs),
    /// Show what a library holds.
    Inspect(InspectArgs),
    /// Remove a place's grids, or one entry, from a library.
    Forget(ForgetArgs),
    /// Library maintenance: convert a version-1 library file into a library database.
    #[command(subcommand)]
    Library(LibraryCommand),
    /// Reproduce the paper's experiments: JSON, CSV, plots and REPORT.md.
    Experiment(ExperimentArgs),
}

/// Which experiment.
#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum ExperimentKind {
    /// The learning curve, confusion matrix and localisation (office, one-position, error 0.15).
    LearningCurve,
    /// Noise 0, 0.15, 0.30, 0.45 x one-position, two-position, line.
    Noise,
    /// LPS against MB, under several storage conditions.
    Metric,
    /// Every subset of 2..6 places; training size to reach 90%.
    Places,
    /// Previous-place knowledge in the four-room worlds (Table 2), with the filters as rows.
    History,
    /// Any world with places (--world): learning curve, leave-one-out, confusions, tours with filters.
    Building,
    /// The four shared floor plans (--plans), sonar and laser side by side.
    Buildings,
    /// Inexact compass: accuracy and cost against the heading error, with rotation search.
    Compass,
    /// How the learning curve moves with the simulator and sensor-model parameters we chose.
    Sensitivity,
    /// Rooms held out of the library: AUROC of P(unknown), accuracy-coverage, calibration (office,
    /// four-rooms, the shared plans).
    OpenSet,
    /// Places formed from unlabelled tours: ARI, NMI and places found against tour length.
    Discovery,
    /// The shared real laser logs (--logs) aligned to their plans and labelled with the rooms:
    /// leave-one-visit-out recognition, the filters along the real route, open set, discovery.
    RealLog,
    /// All of them.
    All,
    /// Join the partial results of a sharded sweep (`--shard I/N`) into the files of the whole run.
    Merge,
}

/// `placelearn experiment`.
#[derive(Debug, Args)]
pub struct ExperimentArgs {
    /// Which experiment.
    #[arg(value_enum)]
    pub which: ExperimentKind,
    /// Runs (random partitions) per condition [default: 400, the paper's; 40 with --quick].
    #[arg(long)]
    pub runs: Option<usize>,
    /// Seed.
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// Fewer runs (40 unless --runs is given), one grid set and fewer conditions: for CI.
    #[arg(long)]
    pub quick: bool,
    /// Output folder.
    #[arg(long)]
    pub out: PathBuf,
    /// Compute only shard I of N (0 <= I < N) of the experiment's simulated conditions and write them as
    /// OUT/partial-I-of-N.json; `experiment merge` joins the N partials into the whole run's files.
    #[arg(long, value_name = "I/N", value_parser = crate::experiment::parse_shard)]
    pub shard: Option<crate::experiment::Shard>,
    /// With merge: the shards' partial results (files, or folders holding them).
    pub partials: Vec<PathBuf>,
    /// The building experiment's world and protocol.
    #[command(flatten)]
    pub building: BuildingArgs,
    /// Simulator parameters of the building experiment.
    #[command(flatten)]
    pub sensor: SensorArgs,
}

/// The building experiment's options.
#[derive(Debug, Args, Clone)]
pub struct BuildingArgs {
    /// experiment building: the world (a built-in name, building:N, or a map_server .yaml plan).
    #[arg(long)]
    pub world: Option<String>,
    /// experiment building: the plan's ground-truth segmentation image (default: NAME_gt_segmentation.png
    /// beside the plan's image).
    #[arg(long)]
    pub labels: Option<PathBuf>,
    /// Cases simulated per place.
    #[arg(long, default_value_t = placestudy::BuildingConfig::default().cases)]
    pub cases: usize,
    /// Cases stored per place (the first ones); the rest are test cases.
    #[arg(long, default_value_t = placestudy::BuildingConfig::default().stored)]
    pub stored: usize,
    /// Grid sets (independent draws of every case) [default: 3; 1 with --quick].
    #[arg(long)]
    pub sets: Option<u64>,
    /// Tours replayed per grid set.
    #[arg(long, default_value_t = placestudy::tours::TourConfig::default().tours)]
    pub tours: usize,
    /// Rooms sensed per tour.
    #[arg(long, default_value_t = placestudy::tours::TourConfig::default().length)]
    pub tour_length: usize,
    /// Probability that the robot senses again in the same room instead of leaving it.
    #[arg(long, default_value_t = 0.0, value_parser = values::finite)]
    pub stay: f64,
    /// experiment building / buildings: also run the particle filter (Monte Carlo localisation over
    /// the rooms' place maps, placelib::mcl) on the same tours, beside the other methods. It senses
    /// every step anew: about 2,000 filter steps a grid set at a few milliseconds each.
    #[arg(long)]
    pub particles: bool,
    /// experiment building / buildings: also sense each map_server plan's furnished image
    /// (NAME_furnitures.png beside its image: furniture and clutter drawn in) with the bare plan's
    /// ground-truth rooms, reported beside the bare plan (twice the simulation and scoring).
    #[arg(long)]
    pub furniture: bool,
    /// experiment buildings / all: the folder of the shared floor plans.
    #[arg(long, default_value = "../shared/data/floorplans")]
    pub plans: PathBuf,
    /// experiment real-log / all: the folder of the shared CARMEN logs.
    #[arg(long, default_value = "../shared/data/carmen")]
    pub logs: PathBuf,
}

/// Cell metrics.
#[derive(Debug, Clone, Copy, ValueEnum)]
pub enum MetricArg {
    /// Langley, Pfleger and Sahami's ternary metric (thresholds 1/3, 2/3).
    Lps,
    /// Moravec and Blackwell's log metric.
    Mb,
}

/// Recognition rules.
#[derive(Debug, Clone, Copy, ValueEnum)]
pub enum RuleArg {
    /// The place of the single best-matching grid.
    BestMatch,
    /// The place whose grids' summed support is largest.
    Averaging,
}

/// Registration engines.
#[derive(Debug, Clone, Copy, ValueEnum)]
pub enum EngineArg {
    /// FFT bounds with exact rescoring.
    Fast,
    /// The reference loops (slow; for checking).
    Naive,
}

/// How grids are registered.
#[derive(Debug, Args, Clone)]
pub struct RegisterOptions {
    /// Cell metric.
    #[arg(long, value_enum, default_value = "lps")]
    pub metric: MetricArg,
    /// Only shifts of at most this many cells in x and in y.
    #[arg(long)]
    pub window: Option<u32>,
    /// Also search rotations MAX,STEP (degrees), for an inexact compass.
    #[arg(long, value_name = "MAX,STEP", value_parser = values::rotation)]
    pub rotate: Option<RotationSearch>,
    /// Registration engine.
    #[arg(long, value_enum, default_value = "fast")]
    pub engine: EngineArg,
}

/// How long a writer waits for another one (seconds).
#[derive(Debug, Args, Clone)]
pub struct WriterOptions {
    /// Seconds to wait while another process writes the library, before giving up.
    #[arg(long, value_name = "SECONDS", default_value_t = 30.0, value_parser = values::busy_timeout)]
    pub busy_timeout: f64,
}

/// `placelearn train`.
#[derive(Debug, Args)]
pub struct TrainArgs {
    /// The library (an SQLite database; created if missing).
    #[arg(long)]
    pub library: PathBuf,
    /// The place the grids show.
    #[arg(long, required_unless_present = "manifest")]
    pub place: Option<String>,
    /// Grid files.
    #[arg(required_unless_present = "manifest", conflicts_with = "manifest")]
    pub grids: Vec<PathBuf>,
    /// A manifest.json of `cases` or `simulate`: every grid it lists under its place, in one go.
    #[arg(long, value_name = "MANIFEST.json", conflicts_with = "place")]
    pub manifest: Option<PathBuf>,
    /// Waiting for other writers.
    #[command(flatten)]
    pub writer: WriterOptions,
}

/// `placelearn recognize`.
#[derive(Debug, Args)]
pub struct RecognizeArgs {
    /// The library file.
    #[arg(long)]
    pub library: PathBuf,
    /// The grids to recognise (the library is read and prepared once for all of them).
    #[arg(required_unless_present = "queries")]
    pub grids: Vec<PathBuf>,
    /// A file naming more grids to recognise, one path a line ("-": standard input).
    #[arg(long, value_name = "FILE")]
    pub queries: Option<PathBuf>,
    /// Registration options.
    #[command(flatten)]
    pub register: RegisterOptions,
    /// Recognition rule.
    #[arg(long, value_enum, default_value = "best-match")]
    pub rule: RuleArg,
    /// Places to list (best match: the search goes on until these are certain).
    #[arg(long, default_value_t = 3, value_parser = values::at_least_one)]
    pub top: usize,
    /// Best match only: register just the stored grids whose score bound can still reach the best
    /// (exact: the same place, grid and top places), without the probabilities, which need every score.
    #[arg(long, conflicts_with = "rule")]
    pub prune: bool,
    /// Print JSON: one line per query (JSON Lines), in the order given.
    #[arg(long)]
    pub json: bool,
    /// The grids are the successive stops of one route: print the filtered place at each stop (an HMM
    /// over the library's places, calibrated inside the library; odometry-aided when every grid
    /// carries a pose), then the smoothed labels of the whole route.
    #[arg(long, conflicts_with_all = ["prune", "rule"])]
    pub tour: bool,
    /// With --tour: the doors between places, from a world whose place names the library uses (a
    /// built-in name or a map_server .yaml plan); without it every place connects to every other.
    #[arg(long, requires = "tour")]
    pub doors_from: Option<String>,
    /// With --doors-from a .yaml plan: its ground-truth segmentation image.
    #[arg(long, requires = "doors_from")]
    pub doors_labels: Option<PathBuf>,
    /// With --tour: the probability that two successive grids were sensed in the same place. Without
    /// it, a step whose grids carry poses stays with exp(-d / l), d the distance moved and l the room's
    /// scale from its stored grids' free floor area (`cases` prints a route's own share as a guide);
    /// other steps stay with 0.05.
    #[arg(long, requires = "tour", value_parser = values::finite)]
    pub stay: Option<f64>,
    /// With --tour: ignore the grids' poses (the filter without odometry).
    #[arg(long, requires = "tour")]
    pub no_odometry: bool,
    /// With --tour: the route filter. `places`: the HMM over the library's places above. `particles`:
    /// Monte Carlo localisation over the library's place maps (each place's stored grids fused at their
    /// poses, which every stored grid needs, all in the route's frame), which says where the robot
    /// stands as well; it reads every stored grid once to fuse the maps.
    #[arg(long, value_enum, default_value = "places", requires = "tour")]
    pub filter: FilterArg,
    /// With --filter particles: the number of particles, 10 to 1000000 [default: 500].
    #[arg(long, requires = "filter", value_parser = values::particles)]
    pub particles: Option<usize>,
    /// With --filter particles: the seed of the particles' random stream (same seed, same answers)
    /// [default: 1].
    #[arg(long, requires = "filter")]
    pub particle_seed: Option<u64>,
    /// Answer "unknown place" when P(unknown) is above one half (`off`: always name a stored place, as
    /// before). Needs the full search: off with --prune and --tour.
    #[arg(long, value_enum, default_value = "on")]
    pub unknown: OnOff,
    /// Open-set options.
    #[command(flatten)]
    pub open_set: OpenSetOptions,
}

/// The route filter of `recognize --tour`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum FilterArg {
    /// The HMM over places (odometry-aided when the grids carry poses).
    Places,
    /// Monte Carlo localisation over place maps: the place and the pose.
    Particles,
}

/// On or off.
#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum OnOff {
    On,
    Off,
}

/// How the open-set model is fitted.
#[derive(Debug, Args, Clone)]
pub struct OpenSetOptions {
    /// Prior probability that a query comes from a place the library lacks (a smaller prior answers
    /// "unknown" less often).
    #[arg(long, default_value_t = placelib::openset::DEFAULT_PRIOR_UNKNOWN, value_parser = values::open_probability)]
    pub unknown_prior: f64,
    /// Most stored grids a calibration registers against the library (a fixed, uniform choice by
    /// their ids; `train` keeps a calibration of this size current).
    #[arg(long, default_value_t = placelib::runtime::CALIBRATION_SAMPLES, value_parser = values::at_least_two)]
    pub calibration_grids: usize,
}

/// `placelearn calibrate`.
#[derive(Debug, Args)]
pub struct CalibrateArgs {
    /// The library (a database).
    pub library: PathBuf,
    /// Registration options (as recognize will use them).
    #[command(flatten)]
    pub register: RegisterOptions,
    /// Open-set options.
    #[command(flatten)]
    pub open_set: OpenSetOptions,
    /// Waiting for other writers.
    #[command(flatten)]
    pub writer: WriterOptions,
}

/// `placelearn discover`.
#[derive(Debug, Args)]
pub struct DiscoverArgs {
    /// The tour's grids, in the order sensed.
    #[arg(long, num_args = 1.., required_unless_present = "queries")]
    pub tour: Vec<PathBuf>,
    /// A file naming more tour grids, one path a line ("-": standard input).
    #[arg(long, value_name = "FILE")]
    pub queries: Option<PathBuf>,
    /// A labelled library sensed alike (any building): its open-set model decides new places.
    #[arg(long)]
    pub calibration: PathBuf,
    /// The library to write (a new database; refused if it exists).
    #[arg(long)]
    pub out: PathBuf,
    /// P(unknown) above which a grid starts a new place.
    #[arg(long, default_value_t = 0.5, value_parser = values::open_probability)]
    pub threshold: f64,
    /// Skip the merge pass.
    #[arg(long)]
    pub no_merge: bool,
    /// Ignore the grids' poses: discover from the grids alone (by default a tour whose every grid has
    /// a compass pose in one frame is discovered along its route, the poses as the odometry).
    #[arg(long)]
    pub no_odometry: bool,
    /// Registration options.
    #[command(flatten)]
    pub register: RegisterOptions,
    /// Open-set options of the calibration library.
    #[command(flatten)]
    pub open_set: OpenSetOptions,
    /// Print JSON: one line per grid, then a summary line.
    #[arg(long)]
    pub json: bool,
}

/// `placelearn match`.
#[derive(Debug, Args)]
pub struct MatchArgs {
    /// The query grid.
    pub query: PathBuf,
    /// The stored grid.
    pub stored: PathBuf,
    /// Registration options.
    #[command(flatten)]
    pub register: RegisterOptions,
    /// Print JSON: {"score", "dx", "dy", "overlap", "offset_m"}.
    #[arg(long)]
    pub json: bool,
}

/// `placelearn inspect`.
#[derive(Debug, Args)]
pub struct InspectArgs {
    /// The library file.
    pub library: PathBuf,
    /// Only this place's entries.
    #[arg(long)]
    pub place: Option<String>,
    /// Print JSON.
    #[arg(long)]
    pub json: bool,
}

/// `placelearn forget`.
#[derive(Debug, Args)]
pub struct ForgetArgs {
    /// The library file.
    #[arg(long)]
    pub library: PathBuf,
    /// Remove every grid of this place.
    #[arg(long, conflicts_with = "entry", required_unless_present = "entry")]
    pub place: Option<String>,
    /// Remove the entry with this id.
    #[arg(long)]
    pub entry: Option<u64>,
    /// Waiting for other writers.
    #[command(flatten)]
    pub writer: WriterOptions,
}

/// `placelearn library`.
#[derive(Debug, Subcommand)]
pub enum LibraryCommand {
    /// Convert a version-1 library file (.placelib) into a library database, keeping its places, entry
    /// ids and order; the old file is left as it is.
    Import(LibraryImportArgs),
}

/// `placelearn library import`.
#[derive(Debug, Args)]
pub struct LibraryImportArgs {
    /// The version-1 library file.
    pub old: PathBuf,
    /// The library database to create (must not exist).
    pub new: PathBuf,
}

/// `placelearn import`.
#[derive(Debug, Subcommand)]
pub enum ImportCommand {
    /// A CARMEN laser log (FLASER and ODOM lines; plain or gzip) to MCAP LaserScan, /tf and /odom.
    Carmen(CarmenArgs),
}

/// The frame a CARMEN log's laser poses are in.
#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum PoseFrame {
    /// SLAM-corrected poses: `map -> base_link`.
    Map,
    /// Raw odometry: `odom -> base_link`.
    Odom,
}

/// `placelearn import carmen`.
#[derive(Debug, Args)]
pub struct CarmenArgs {
    /// The CARMEN log (.log or .log.gz).
    pub log: PathBuf,
    /// Readings at or beyond this range (metres) count as no return [default: the log's PARAM
    /// robot_front_laser_max, else the value of a spike of identical readings at the top of the log's
    /// ranges (a laser's no-return code, said on the terminal), else 80].
    #[arg(long, value_parser = values::sensor_range, allow_hyphen_values = true)]
    pub max_range: Option<f64>,
    /// What the laser lines' poses are [default: map if the file name says "corrected", else odom].
    #[arg(long, value_enum)]
    pub pose_frame: Option<PoseFrame>,
    /// Output MCAP file.
    #[arg(long)]
    pub out: PathBuf,
}

/// How evidence grids are built (shared by `simulate` and `grid`).
#[derive(Debug, Args, Clone)]
pub struct GridOptions {
    /// Cell side, metres.
    #[arg(long, default_value_t = GridConfig::default().cell_size_m, value_parser = values::finite)]
    pub cell_size: f64,
    /// Log-odds clamping bounds MIN,MAX (OctoMap's); "none" for no clamping.
    #[arg(long, value_name = "MIN,MAX|none", value_parser = values::clamp, allow_hyphen_values = true,
          default_value_t = ClampArg(Clamp::default()))]
    pub clamp: ClampArg,
    /// A fixed extent X0,Y0,ROWS,COLS (metres, metres, cells, cells) instead of the touched cells.
    #[arg(long, value_name = "X0,Y0,ROWS,COLS", value_parser = values::fixed_extent, allow_hyphen_values = true)]
    pub fixed: Option<Extent>,
    /// Sonar model: probability at the occupied arc.
    #[arg(long, default_value_t = SonarConeModel::default().occupied_peak, value_parser = values::finite)]
    pub occupied: f64,
    /// Sonar model: probability in the free region.
    #[arg(long, default_value_t = SonarConeModel::default().free_peak, value_parser = values::finite)]
    pub free: f64,
    /// Sonar model: half-thickness of the occupied arc, metres.
    #[arg(long, default_value_t = SonarConeModel::default().arc_tolerance_m, value_parser = values::finite)]
    pub arc_tolerance: f64,
    /// Let max-range readings mark their cone (or laser ray) free.
    #[arg(long)]
    pub free_on_max_range: bool,
}

/// `placelearn grid`.
#[derive(Debug, Args)]
pub struct GridArgs {
    /// The sensor log: a ROS 2 MCAP bag (from a robot, `simulate` or `import`; zstd, lz4 or none).
    pub log: PathBuf,
    /// The frame to build the grid in (REP 105: odom, or map) [default: odom if the log has it, else map].
    #[arg(long)]
    pub fixed_frame: Option<String>,
    /// The robot's body frame [default: base_link if the log has it, else base_footprint].
    #[arg(long)]
    pub base_frame: Option<String>,
    /// Where poses come from: tf (/tf and /tf_static), odometry or odometry:TOPIC (nav_msgs/msg/Odometry;
    /// TOPIC defaults to /odom).
    #[arg(long, value_name = "tf|odometry[:TOPIC]", value_parser = values::pose_source, default_value = "tf")]
    pub pose_source: sensorlog::bag::PoseSource,
    /// A LaserScan or Range topic to read (repeatable) [default: every one in the log].
    #[arg(long = "topic", value_name = "TOPIC")]
    pub topics: Vec<String>,
    /// How far (seconds) a scan may lie outside a transform's samples and still take the nearest one.
    #[arg(long, value_name = "SECONDS", value_parser = values::seconds_ns, allow_hyphen_values = true,
          default_value = "0.05")]
    pub tf_tolerance: u64,
    /// The longest gap (seconds) between two samples of a transform that is interpolated across (raise it
    /// for a map -> odom published only on each SLAM update).
    #[arg(long, value_name = "SECONDS", value_parser = values::seconds_ns, allow_hyphen_values = true,
          default_value = "1")]
    pub tf_max_gap: u64,
    /// Skip readings beyond this range (metres), whatever the messages' range_max [default: none; a
    /// spike of identical laser readings at the top of the log's ranges is taken as the laser's
    /// no-return value, said on the terminal].
    #[arg(long, value_parser = values::sensor_range, allow_hyphen_values = true)]
    pub max_range: Option<f64>,
    /// Refuse the log instead of skipping: a truncated file, any scan without a pose, an ignored topic
    /// or transform.
    #[arg(long)]
    pub strict: bool,
    /// Scans to use, as a half-open index range A..B (either end may be left out).
    #[arg(long, value_name = "A..B", value_parser = values::index_range)]
    pub scans: Option<Range<usize>>,
    /// Scans to use by time, seconds since the log's first scan, half-open A..B.
    #[arg(long, value_name = "A..B", value_parser = values::time_range)]
    pub time: Option<Range<f64>>,
    /// Grid options.
    #[command(flatten)]
    pub grid: GridOptions,
    /// Output grid: .grid.json (JSON, version 1) or .grid (compact binary).
    #[arg(long)]
    pub out: PathBuf,
}

/// Reading a log's scans and poses (shared by `align` and `label`).
#[derive(Debug, Args, Clone)]
pub struct LogFrames {
    /// The frame the log's poses are in (a SLAM-corrected log's `map`).
    #[arg(long, default_value = "map")]
    pub fixed_frame: String,
    /// The robot's body frame [default: base_link if the log has it, else base_footprint].
    #[arg(long)]
    pub base_frame: Option<String>,
}

/// `placelearn align`.
#[derive(Debug, Args)]
pub struct AlignArgs {
    /// The sensor log (MCAP; `import carmen` turns a CARMEN log into one).
    pub log: PathBuf,
    /// The building's plan: a map_server YAML (its `*_gt_segmentation.png` beside it names the rooms).
    #[arg(long, value_name = "PLAN.yaml")]
    pub world: PathBuf,
    /// Frames.
    #[command(flatten)]
    pub frames: LogFrames,
    /// Also search the plan's scale (plan metres per log metre), for a plan whose stated resolution is
    /// not its true scale; without it the YAML's resolution is trusted.
    #[arg(long, value_name = "MIN..MAX", value_parser = values::scale_range)]
    pub scale_search: Option<(f64, f64)>,
    /// Also try the log's mirror image (a plan image stored upside down).
    #[arg(long)]
    pub mirror: bool,
    /// Cell of the coarse search level, plan metres.
    #[arg(long, default_value_t = plantruth::align::AlignConfig::default().coarse_cell_m, value_parser = values::metres)]
    pub coarse_cell: f64,
    /// Angle step of the coarse level over the full circle, degrees.
    #[arg(long, default_value_t = plantruth::align::AlignConfig::default().coarse_step_deg, value_parser = values::finite)]
    pub step_deg: f64,
    /// Least margin (1 - runner-up / best score) to trust the alignment; below it the command fails.
    #[arg(long, default_value_t = plantruth::align::MIN_MARGIN, value_parser = values::finite)]
    pub min_margin: f64,
    /// Least share of the log's walls on the plan's walls to trust the alignment (below it the plan does
    /// not explain the log: a wrong building, pose or scale).
    #[arg(long, default_value_t = plantruth::align::MIN_WALLS, value_parser = values::finite)]
    pub min_walls: f64,
    /// Least share of the plan's walls in the log's sight that the log has a wall by.
    #[arg(long, default_value_t = plantruth::align::MIN_PLAN_WALLS, value_parser = values::finite)]
    pub min_plan_walls: f64,
    /// Least share of the log's free space on the plan's floor.
    #[arg(long, default_value_t = plantruth::align::MIN_FREE, value_parser = values::finite)]
    pub min_free: f64,
    /// Largest residual (median distance of the log's walls to the plan's, log cells) to trust the alignment.
    #[arg(long, default_value_t = plantruth::align::MAX_RESIDUAL_CELLS, value_parser = values::finite)]
    pub max_residual: f64,
    /// Start from this rough transform from the fixed frame to the plan instead of searching the whole
    /// plan: `X,Y,YAW_DEG[,SCALE[,mirrored]]` (plan metres, degrees; what RViz's pose estimate or two
    /// points read off the picture give). The answer is the best pose within 10 degrees, 3 m and 6% of
    /// it, refined and scored as a searched one (the margin still against the whole plan).
    #[arg(long, value_name = "X,Y,YAW[,SCALE[,mirrored]]", value_parser = values::guess, conflicts_with = "transform", allow_hyphen_values = true)]
    pub guess: Option<plantruth::align::PlanTransform>,
    /// Use this transform as it is (an alignment JSON, as `align` writes, or written by hand): scored and
    /// trusted or refused as a searched one.
    #[arg(long, value_name = "ALIGNMENT.json")]
    pub transform: Option<PathBuf>,
    /// The alignment JSON to write.
    #[arg(long)]
    pub out: PathBuf,
    /// A picture of the log's walls (red) on the plan (drawn also when the alignment is refused).
    #[arg(long, value_name = "PNG")]
    pub picture: Option<PathBuf>,
}

/// `placelearn label`.
#[derive(Debug, Args)]
pub struct LabelArgs {
    /// The sensor log (MCAP).
    pub log: PathBuf,
    /// The alignment JSON from `align` (it names the plan).
    #[arg(long, value_name = "ALIGNMENT.json")]
    pub alignment: PathBuf,
    /// The robot's body frame [default: base_link if the log has it, else base_footprint]; the fixed
    /// frame is the alignment's.
    #[arg(long)]
    pub base_frame: Option<String>,
    /// The segments JSON to write.
    #[arg(long)]
    pub out: PathBuf,
}

/// `placelearn cases`.
#[derive(Debug, Args)]
pub struct CasesArgs {
    /// The sensor log (MCAP) that `label` labelled.
    pub log: PathBuf,
    /// The segments JSON from `label` (it names the log, the fixed frame and each segment's room).
    #[arg(long, value_name = "SEGMENTS.json")]
    pub segments: PathBuf,
    /// The robot's body frame [default: base_link if the log has it, else base_footprint].
    #[arg(long)]
    pub base_frame: Option<String>,
    /// Most scans in a case.
    #[arg(long, default_value_t = plantruth::labelling::CaseWindow::default().max_scans,
          value_parser = values::at_least_one)]
    pub max_scans: usize,
    /// Most travel within a case, metres (along the route, first scan to last).
    #[arg(long, default_value_t = plantruth::labelling::CaseWindow::default().max_travel_m,
          value_parser = values::metres)]
    pub max_travel: f64,
    /// Fewest scans in a case (a shorter rest of a visit is left out).
    #[arg(long, default_value_t = plantruth::labelling::CaseWindow::default().min_scans,
          value_parser = values::at_least_one)]
    pub min_scans: usize,
    /// Laser ranges are cut at this distance (metres; a cut or no-return ray clears free space up to
    /// it), so a case's grid shows its room rather than the corridors seen through its door, as in
    /// `experiment real-log`.
    #[arg(long, default_value_t = 5.0, value_parser = values::metres)]
    pub case_range: f64,
    /// Grid options.
    #[command(flatten)]
    pub grid: GridOptions,
    /// The folder to write: one grid per case, manifest.json and tour.txt.
    #[arg(long)]
    pub out: PathBuf,
}

/// Export formats.
#[derive(Debug, Clone, Copy, ValueEnum)]
pub enum ExportFormat {
    /// ROS map_server YAML + PGM (trinary at 1/3 and 2/3); --out names the YAML.
    RosMap,
    /// MCAP with one nav_msgs/msg/OccupancyGrid on /map.
    Mcap,
}

/// `placelearn export`.
#[derive(Debug, Args)]
pub struct ExportArgs {
    /// The grid (.grid.json or .grid).
    pub grid: PathBuf,
    /// Format.
    #[arg(long, value_enum)]
    pub format: ExportFormat,
    /// Output path (for ros-map, the .yaml; the .pgm goes beside it).
    #[arg(long)]
    pub out: PathBuf,
}

/// Which world, shared by several commands.
#[derive(Debug, Args, Clone)]
pub struct WorldArgs {
    /// A built-in world (office, four-rooms, four-rooms-closed, building:N) or a map_server .yaml file.
    #[arg(long, default_value = "office")]
    pub world: String,
    /// For a .yaml world: the ground-truth segmentation image whose white regions are the places
    /// (default: NAME_gt_segmentation.png beside the map image).
    #[arg(long)]
    pub labels: Option<PathBuf>,
}

/// `placelearn worlds`.
#[derive(Debug, Args)]
pub struct WorldsArgs {
    /// Show only this world (built-in name or .yaml file).
    #[arg(long)]
    pub world: Option<String>,
    /// Ground-truth segmentation image for a .yaml world.
    #[arg(long)]
    pub labels: Option<PathBuf>,
    /// Print JSON instead of text.
    #[arg(long)]
    pub json: bool,
}

/// The sensing strategy names.
#[derive(Debug, Clone, Copy, ValueEnum)]
pub enum StrategyArg {
    /// 45 ring readings at one position, 1 degree apart.
    OnePosition,
    /// 45 readings at each of two nearby positions.
    TwoPosition,
    /// 15 stops along a line, 3 readings 7.5 degrees apart at each.
    Line,
}

/// What a beam that grazes every surface reports.
#[derive(Debug, Clone, Copy, ValueEnum)]
pub enum SpecularArg {
    /// Max range (the beam is lost).
    MaxRange,
    /// Follow one mirror bounce.
    Bounce1,
    /// Follow up to two mirror bounces.
    Bounce2,
}

/// Range noise models.
#[derive(Debug, Clone, Copy, ValueEnum)]
pub enum NoiseArg {
    /// The paper's: z (1 + error u), u uniform in [-1, 1].
    Uniform,
    /// z (1 + error n), n standard normal.
    Gaussian,
}

/// Simulator parameters.
#[derive(Debug, Args, Clone)]
pub struct SensorArgs {
    /// Sensing strategy.
    #[arg(long, value_enum, default_value = "one-position")]
    pub strategy: StrategyArg,
    /// The paper's `error`: relative range noise (0, 0.15, 0.30, 0.45 in the paper).
    #[arg(long, default_value_t = sonar_sim::strategy::DEFAULT_ERROR, value_parser = values::finite)]
    pub error: f64,
    /// Noise model.
    #[arg(long, value_enum, default_value = "uniform")]
    pub noise: NoiseArg,
    /// The paper's `critical`: grazing angle (degrees) at or below which surfaces reflect specularly.
    #[arg(long, default_value_t = sonar_sim::sonar::DEFAULT_CRITICAL_DEG, value_parser = values::finite)]
    pub critical_deg: f64,
    /// The paper's `halfcone`: half of each sonar's field of view, degrees.
    #[arg(long, default_value_t = sonar_sim::sonar::DEFAULT_HALF_CONE_DEG, value_parser = values::finite)]
    pub halfcone_deg: f64,
    /// Rays cast per sonar cone.
    #[arg(long, default_value_t = SonarConfig::default().rays_per_cone)]
    pub rays: usize,
    /// Number of sonars on the ring.
    #[arg(long, default_value_t = SonarConfig::default().count)]
    pub sonars: usize,
    /// Ring radius, metres.
    #[arg(long, default_value_t = SonarConfig::default().ring_radius_m, value_parser = values::finite)]
    pub ring_radius: f64,
    /// Minimum range, metres.
    #[arg(long, default_value_t = SonarConfig::default().min_range_m, value_parser = values::finite)]
    pub min_range: f64,
    /// Maximum range, metres (255 inches).
    #[arg(long, default_value_t = SonarConfig::default().max_range_m, value_parser = values::finite)]
    pub max_range: f64,
    /// Specular reflection mode.
    #[arg(long, value_enum, default_value = "max-range")]
    pub specular: SpecularArg,
    /// Report exact ranges instead of whole inches.
    #[arg(long)]
    pub no_quantise: bool,
    /// Robot radius for keeping clear of walls, metres.
    #[arg(long, default_value_t = SimConfig::default().robot_radius_m, value_parser = values::finite)]
    pub robot_radius: f64,
    /// Draw each case's start heading at random instead of facing the world's x axis.
    #[arg(long)]
    pub random_heading: bool,
    /// Compass error: standard deviation of each case's start heading, degrees (0: exact, as in the
    /// paper); grids are built as if the compass were right.
    #[arg(long, default_value_t = 0.0, value_parser = values::finite)]
    pub heading_error: f64,
    /// The range sensor: the sonar ring, or a 2-D laser scanner fired at the same poses.
    #[arg(long, value_enum, default_value = "sonar")]
    pub sensor: SensorArg,
    /// Laser field of view, degrees (270; 360 for a spinning scanner).
    #[arg(long, default_value_t = sonar_sim::LaserConfig::default().fov_deg, value_parser = values::finite)]
    pub laser_fov: f64,
    /// Degrees between laser beams.
    #[arg(long, default_value_t = sonar_sim::LaserConfig::default().resolution_deg, value_parser = values::finite)]
    pub laser_resolution: f64,
    /// Laser maximum range, metres.
    #[arg(long, default_value_t = sonar_sim::LaserConfig::default().max_range_m, value_parser = values::finite)]
    pub laser_max_range: f64,
    /// Standard deviation of the laser's range noise, metres.
    #[arg(long, default_value_t = sonar_sim::LaserConfig::default().sigma_m, value_parser = values::finite)]
    pub laser_sigma: f64,
}

/// Range sensors the simulator has.
#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum SensorArg {
    /// The Nomad 200's 16-sonar ring (the paper's).
    Sonar,
    /// A 2-D laser scanner (Hokuyo UST-10LX class by default).
    Laser,
}

/// `placelearn simulate`.
#[derive(Debug, Args)]
pub struct SimulateArgs {
    /// The world.
    #[command(flatten)]
    pub world: WorldArgs,
    /// Places to simulate, comma separated (default: every place).
    #[arg(long, value_delimiter = ',')]
    pub places: Vec<String>,
    /// Cases per place (the paper's number by default).
    #[arg(long, default_value_t = placestudy::protocol::GRIDS_PER_PLACE as u64)]
    pub cases: u64,
    /// Master seed.
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// Simulator parameters.
    #[command(flatten)]
    pub sensor: SensorArgs,
    /// How each case's evidence grid is built.
    #[command(flatten)]
    pub grid: GridOptions,
    /// Output folder (created if missing).
    #[arg(long)]
    pub out: PathBuf,
}

/// `placelearn render`: what it draws.
#[derive(Debug, Subcommand)]
pub enum RenderCommand {
    /// A world's plan: places coloured and named, walls, furniture, doors, and sampled start poses.
    Plan(PlanArgs),
    /// An evidence grid: white free, black occupied, grey unknown.
    Grid(GridRenderArgs),
}

/// `placelearn render plan`.
#[derive(Debug, Args)]
pub struct PlanArgs {
    /// The world.
    #[command(flatten)]
    pub world: WorldArgs,
    /// Sampled cases to mark per place (their poses, as `simulate` with the same seed draws them).
    #[arg(long, default_value_t = placestudy::protocol::GRIDS_PER_PLACE as u64)]
    pub poses: u64,
    /// Seed for the sampled poses.
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// Sensing strategy whose poses to mark.
    #[arg(long, value_enum, default_value = "one-position")]
    pub strategy: StrategyArg,
    /// Longer image side, pixels.
    #[arg(long, default_value_t = 1200)]
    pub size: u32,
    /// Output PNG.
    #[arg(long)]
    pub out: PathBuf,
}

/// `placelearn render grid`.
#[derive(Debug, Args)]
pub struct GridRenderArgs {
    /// The evidence grid (.grid.json or .grid).
    pub grid: PathBuf,
    /// Three levels at the LPS thresholds (1/3 and 2/3): the metric's view.
    #[arg(long)]
    pub ternary: bool,
    /// Pixels per cell.
    #[arg(long, default_value_t = 4)]
    pub scale: u32,
    /// Output PNG.
    #[arg(long)]
    pub out: PathBuf,
}
