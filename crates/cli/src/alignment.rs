//! A log aligned to its building's plan, shared by `align`, `label` and `experiment real-log`: reading
//! the log's scans and the plan, the search and its scores (plantruth's), and the alignment JSON
//! (docs/formats.md; this is the format's one home).

use crate::draw::overlay::raster;
use anyhow::{bail, Context, Result};
use evgrid::{EvidenceGrid, GridConfig};
use plantruth::align::{align_from, plan_grid, AlignConfig, Alignment, PlanTransform, Start};
use sensorlog::bag::ReadOptions;
use sensorlog::{Scan, Vec2};
use serde::{Deserialize, Serialize};
use sonar_sim::World;
use std::path::{Path, PathBuf};

/// Version of the alignment JSON written (version 1, without the scores and the log's identity, is still
/// read).
pub const ALIGNMENT_VERSION: u32 = 2;

/// The alignment JSON (docs/formats.md).
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct AlignmentFile {
    /// Format version.
    pub version: u32,
    /// The log, as given.
    #[serde(default)]
    pub log: String,
    /// The log's identity: its scans in the fixed frame, and the first one's stamp (ns); 0 when unknown
    /// (version 1).
    #[serde(default)]
    pub log_scans: usize,
    /// See `log_scans`.
    #[serde(default)]
    pub log_first_stamp_ns: u64,
    /// The plan's YAML, as given.
    pub plan: PathBuf,
    /// The log's frame the transform starts from.
    pub fixed_frame: String,
    /// `p_plan = translation + scale R(rotation) M p_fixed`.
    pub plan_from_fixed: TransformJson,
    /// The plan's stated metres per pixel and the one the scale implies.
    #[serde(default)]
    pub plan_resolution_m: f64,
    /// `plan_resolution_m / scale`.
    #[serde(default)]
    pub corrected_resolution_m: f64,
    /// `search`, `guess` or `given`: where the transform came from.
    #[serde(default)]
    pub source: String,
    /// The trust scores of the transform (absent in version 1).
    #[serde(default)]
    pub scores: Option<ScoresJson>,
}

/// A transform as written: degrees for people.
#[derive(Debug, Clone, Copy, Serialize, Deserialize)]
pub struct TransformJson {
    /// Plan metres per log metre.
    #[serde(default = "one")]
    pub scale: f64,
    /// Degrees, counter-clockwise.
    pub rotation_deg: f64,
    /// The log's y axis reflected first.
    #[serde(default)]
    pub mirrored: bool,
    /// Plan metres.
    pub translation_m: [f64; 2],
}

fn one() -> f64 {
    1.0
}

impl From<PlanTransform> for TransformJson {
    fn from(t: PlanTransform) -> Self {
        Self {
            scale: t.scale,
            rotation_deg: t.rotation_rad.to_degrees(),
            mirrored: t.mirrored,
            translation_m: t.translation_m,
        }
    }
}

impl From<TransformJson> for PlanTransform {
    fn from(t: TransformJson) -> Self {
        Self {
            scale: t.scale,
            rotation_rad: t.rotation_deg.to_radians(),
            mirrored: t.mirrored,
            translation_m: t.translation_m,
        }
    }
}

/// The trust scores (`plantruth::align::Alignment`).
#[derive(Debug, Clone, Copy, Serialize, Deserialize)]
pub struct ScoresJson {
    /// Share of the log's walls on the plan's walls.
    pub walls: f64,
    /// Share of the log's free cells on the plan's floor.
    pub free: f64,
    /// `1 - runner_up_score / score`.
    pub margin: f64,
    /// Share of the plan's walls in the log's sight that the log has a wall by.
    pub plan_walls: f64,
    /// Median distance from the log's walls to the plan's, log cells, over those within 1 m.
    pub residual_cells: f64,
    /// Share of the log's walls within 1 m of a plan wall.
    pub inlier_share: f64,
    /// LPS score at the finest level.
    pub score: f64,
    /// Best coarse score of the search.
    pub coarse_score: f64,
    /// The best clearly different pose's score.
    pub runner_up_score: f64,
    /// The runner-up's pose (from the fixed frame); absent when no clearly different pose scores.
    pub runner_up: Option<TransformJson>,
    /// Registrations done.
    pub registrations: usize,
}

/// A log's scans with their poses in the fixed frame.
pub struct LogPoses {
    /// Every scan, in log order.
    pub scans: Vec<Scan>,
    /// The frame.
    pub fixed_frame: String,
}

/// Reads every scan of a log, placed in `fixed_frame`.
pub fn read_log(path: &Path, fixed_frame: &str, base_frame: Option<&str>) -> Result<LogPoses> {
    let shown = path.display().to_string();
    let len = sensorlog::input::check_regular(path, sensorlog::input::Limit::SensorLog)
        .with_context(|| format!("reading log {shown}"))?;
    let file = std::fs::File::open(path).with_context(|| format!("reading log {shown}"))?;
    let options = ReadOptions {
        fixed_frame: Some(fixed_frame.to_string()),
        base_frame: base_frame.map(str::to_string),
        ..ReadOptions::default()
    };
    let (_, report, log) = sensorlog::bag::open_log(std::io::BufReader::new(file), len, &options)
        .with_context(|| format!("reading log {shown}"))?;
    // What the reader decided or left out (a no-return value found, a tilted sensor), as `grid` says it.
    for note in &report.notes {
        say!("warning: {shown}: {note}");
    }
    let scans: Vec<Scan> = log.scans().collect();
    if scans.is_empty() {
        bail!("{shown}: no scans with a pose in frame {fixed_frame}");
    }
    Ok(LogPoses { scans, fixed_frame: report.fixed_frame.clone() })
}

/// The whole log's grid in its start frame, and that frame's origin in the fixed frame.
pub fn whole_grid(log: &LogPoses, shown: &str) -> Result<(EvidenceGrid, Vec2)> {
    let grid = evgrid::build_grid(&log.scans, &GridConfig::default())
        .with_context(|| format!("building the grid of {shown}"))?;
    let s = evgrid::start_in_fixed(&log.scans[0]);
    Ok((grid, Vec2::new(s.x_m, s.y_m)))
}

/// Loads a plan (map_server YAML, rooms from the ground-truth image beside it).
pub fn load_plan(path: &Path) -> Result<World> {
    let name = path.to_str().with_context(|| format!("plan {}: the path is not UTF-8", path.display()))?;
    if !(name.ends_with(".yaml") || name.ends_with(".yml")) {
        bail!("plan {name}: expected a map_server .yaml file");
    }
    sonar_sim::world_by_name(name, None).with_context(|| format!("loading plan {name}"))
}

/// A log aligned to a plan, with its scores.
pub struct Aligned {
    /// The file to write.
    pub file: AlignmentFile,
    /// The transform from the log's fixed frame to the plan.
    pub plan_from_fixed: PlanTransform,
    /// The search's answer and scores (transforms from the grid's frame).
    pub alignment: Alignment,
    /// The whole log's grid and its origin in the fixed frame.
    pub grid: EvidenceGrid,
    /// Origin of the grid frame in the fixed frame.
    pub grid_origin: Vec2,
}

/// Where [`align_log`]'s transform comes from; transforms from the log's fixed frame to the plan.
#[derive(Debug, Clone, Copy)]
pub enum Source {
    /// The search.
    Search,
    /// A rough transform, refined near where it is.
    Guess(PlanTransform),
    /// A transform used as it is.
    Given(PlanTransform),
}

/// Aligns `log`'s fixed frame to `world`'s plan from `source`, scored alike whatever the source;
/// `progress` hears the registrations done (of about `plantruth::align::planned_registrations`).
pub fn align_log(
    log: &LogPoses,
    log_name: &str,
    world: &World,
    plan_path: &Path,
    cfg: &AlignConfig,
    source: Source,
    progress: &(dyn Fn(usize) + Sync),
) -> Result<Aligned> {
    let (grid, origin) = whole_grid(log, log_name)?;
    let map = raster(world)?;
    let plan = plan_grid(map).with_context(|| format!("plan {}", plan_path.display()))?;
    // The search works from the grid's frame.
    let start = match source {
        Source::Search => Start::Search,
        Source::Guess(t) => Start::Guess(t.after_translation(origin)),
        Source::Given(t) => Start::Given(t.after_translation(origin)),
    };
    let a = align_from(&grid, &plan, cfg, start, progress)
        .with_context(|| format!("aligning {log_name} to {}", plan_path.display()))?;
    let plan_from_fixed = a.plan_from_log.after_translation(-origin);
    let e = &a.evidence;
    let file = AlignmentFile {
        version: ALIGNMENT_VERSION,
        log: log_name.to_string(),
        log_scans: log.scans.len(),
        log_first_stamp_ns: log.scans[0].stamp_ns,
        plan: plan_path.to_path_buf(),
        fixed_frame: log.fixed_frame.clone(),
        plan_from_fixed: plan_from_fixed.into(),
        plan_resolution_m: map.resolution_m(),
        corrected_resolution_m: map.resolution_m() / plan_from_fixed.scale,
        source: match source {
            Source::Search => "search",
            Source::Guess(_) => "guess",
            Source::Given(_) => "given",
        }
        .into(),
        scores: Some(ScoresJson {
            walls: e.walls,
            free: e.free,
            margin: a.margin,
            plan_walls: e.plan_walls,
            residual_cells: e.residual_cells,
            inlier_share: e.inlier_share,
            score: a.score,
            coarse_score: a.coarse_score,
            runner_up_score: a.runner_up_score,
            runner_up: a.runner_up.map(|r| r.after_translation(-origin).into()),
            registrations: a.registrations,
        }),
    };
    Ok(Aligned { file, plan_from_fixed, alignment: a, grid, grid_origin: origin })
}

/// Reads an alignment JSON.
pub fn read_alignment(path: &Path) -> Result<AlignmentFile> {
    let bytes = sensorlog::input::read_file(path, sensorlog::input::Limit::Json)
        .with_context(|| format!("reading alignment {}", path.display()))?;
    let f: AlignmentFile =
        serde_json::from_slice(&bytes).with_context(|| format!("reading alignment {}", path.display()))?;
    if !(1..=ALIGNMENT_VERSION).contains(&f.version) {
        bail!(
            "alignment {}: version {} (this build reads 1 to {ALIGNMENT_VERSION})",
            path.display(),
            f.version
        );
    }
    PlanTransform::from(f.plan_from_fixed)
        .validate()
        .with_context(|| format!("alignment {}", path.display()))?;
    Ok(f)
}

/// Checks that alignment `f` (read from `path`) was made for `log` (read from `shown`): the same scans
/// in the fixed frame from the same first stamp. A version 1 file names no log's identity and passes.
pub fn check_names_log(f: &AlignmentFile, path: &Path, log: &LogPoses, shown: &str) -> Result<()> {
    if f.log_scans == 0 {
        return Ok(());
    }
    let (scans, first) = (log.scans.len(), log.scans[0].stamp_ns);
    if f.log_scans != scans || f.log_first_stamp_ns != first {
        bail!(
            "alignment {}: made for log {} ({} scans from stamp {} ns), not {shown} ({scans} scans from stamp {first} ns)",
            path.display(),
            f.log,
            f.log_scans,
            f.log_first_stamp_ns
        );
    }
    Ok(())
}
