//! A log aligned to its building's plan, shared by `align`, `label` and `experiment real-log`: reading
//! the log's scans and the plan, the search (plantruth's), and the alignment JSON (docs/formats.md; this
//! is the format's one home).

use crate::draw::overlay::raster;
use anyhow::{bail, Context, Result};
use evgrid::{EvidenceGrid, GridConfig};
use plantruth::align::{align, plan_grid, AlignConfig, PlanTransform};
use sensorlog::bag::ReadOptions;
use sensorlog::{Scan, Vec2};
use serde::{Deserialize, Serialize};
use sonar_sim::World;
use std::path::{Path, PathBuf};

/// Version of the alignment JSON.
pub const ALIGNMENT_VERSION: u32 = 1;

/// The alignment JSON (docs/formats.md).
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct AlignmentFile {
    /// Format version.
    pub version: u32,
    /// The log, as given.
    #[serde(default)]
    pub log: String,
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
    /// `search` or `given`.
    #[serde(default)]
    pub source: String,
    /// The search's figures (absent for a given transform).
    #[serde(default)]
    pub search: Option<SearchJson>,
    /// Median distance from the log's walls to the plan's, log cells, over the inliers.
    #[serde(default)]
    pub residual_cells: f64,
    /// Share of the log's wall cells on the plan within 1 m of a plan wall (the residual's inliers).
    #[serde(default)]
    pub inlier_share: f64,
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

/// What the search found.
#[derive(Debug, Clone, Copy, Serialize, Deserialize)]
pub struct SearchJson {
    /// LPS score at the finest level.
    pub score: f64,
    /// The score over the log's known cells (the share the plan explains).
    pub agreement: f64,
    /// Best coarse score and the best of a clearly different pose.
    pub coarse_score: f64,
    /// The runner-up's coarse score.
    pub runner_up_score: f64,
    /// The runner-up's pose (from the grid's frame).
    pub runner_up: TransformJson,
    /// `1 - runner_up / best`.
    pub margin: f64,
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

/// Aligns a log to a plan and checks the result against the thresholds.
pub struct Aligned {
    /// The file to write.
    pub file: AlignmentFile,
    /// The transform from the log's fixed frame to the plan.
    pub plan_from_fixed: PlanTransform,
    /// The whole log's grid and its origin in the fixed frame.
    pub grid: EvidenceGrid,
    /// Origin of the grid frame in the fixed frame.
    pub grid_origin: Vec2,
}

/// Searches (or takes `given`) the transform from `log`'s fixed frame to `world`'s plan.
pub fn align_log(
    log: &LogPoses,
    log_name: &str,
    world: &World,
    plan_path: &Path,
    cfg: &AlignConfig,
    given: Option<PlanTransform>,
) -> Result<Aligned> {
    let (grid, origin) = whole_grid(log, log_name)?;
    let map = raster(world)?;
    let plan = plan_grid(map).with_context(|| format!("plan {}", plan_path.display()))?;
    let (plan_from_grid, alignment) = match given {
        Some(t) => {
            t.validate().context("the given transform")?;
            (t.after_translation(origin), None)
        }
        None => {
            let a = align(&grid, &plan, cfg)
                .with_context(|| format!("aligning {log_name} to {}", plan_path.display()))?;
            (a.plan_from_log, Some(a))
        }
    };
    let plan_from_fixed = plan_from_grid.after_translation(-origin);
    // The search measured the residual; a given transform is measured here.
    let (residual_cells, inlier_share) = match &alignment {
        Some(a) => (a.residual_cells, a.inlier_share),
        None => plantruth::align::residual(&grid, &plan, &plan_from_grid),
    };
    let file = AlignmentFile {
        version: ALIGNMENT_VERSION,
        log: log_name.to_string(),
        plan: plan_path.to_path_buf(),
        fixed_frame: log.fixed_frame.clone(),
        plan_from_fixed: plan_from_fixed.into(),
        plan_resolution_m: map.resolution_m(),
        corrected_resolution_m: map.resolution_m() / plan_from_fixed.scale,
        source: if given.is_some() { "given" } else { "search" }.into(),
        search: alignment.map(|a| SearchJson {
            score: a.score,
            agreement: a.agreement,
            coarse_score: a.coarse_score,
            runner_up_score: a.runner_up_score,
            runner_up: a.runner_up.after_translation(-origin).into(),
            margin: a.margin,
            registrations: a.registrations,
        }),
        residual_cells,
        inlier_share,
    };
    Ok(Aligned { file, plan_from_fixed, grid, grid_origin: origin })
}

/// Reads an alignment JSON.
pub fn read_alignment(path: &Path) -> Result<AlignmentFile> {
    let bytes = sensorlog::input::read_file(path, sensorlog::input::Limit::Json)
        .with_context(|| format!("reading alignment {}", path.display()))?;
    let f: AlignmentFile =
        serde_json::from_slice(&bytes).with_context(|| format!("reading alignment {}", path.display()))?;
    if f.version != ALIGNMENT_VERSION {
        bail!("alignment {}: version {} (this build reads {ALIGNMENT_VERSION})", path.display(), f.version);
    }
    PlanTransform::from(f.plan_from_fixed)
        .validate()
        .with_context(|| format!("alignment {}", path.display()))?;
    Ok(f)
}
