//! `placelearn align` and `placelearn label`: a real log on its building's plan, and its scans labelled
//! with the plan's rooms.

use crate::args::{AlignArgs, LabelArgs};
use crate::draw::overlay::{overlay, raster};
use crate::fsio::{check_parent, write_atomic};
use anyhow::{bail, Context, Result};
use evgrid::{EvidenceGrid, GridConfig};
use plantruth::align::{align, plan_grid, AlignConfig, PlanTransform, ScaleSearch};
use plantruth::labelling::{label_poses, segments, Segment, SNAP_M};
use sensorlog::bag::ReadOptions;
use sensorlog::{Pose2, Scan, Vec2};
use serde::{Deserialize, Serialize};

use sonar_sim::World;
use std::io::Write;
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

/// The search configuration of the arguments.
fn align_config(a: &AlignArgs) -> AlignConfig {
    AlignConfig {
        coarse_cell_m: a.coarse_cell,
        coarse_step_deg: a.step_deg,
        scales: match a.scale_search {
            Some((min, max)) => ScaleSearch { min, max, ..ScaleSearch::FIXED },
            None => ScaleSearch::FIXED,
        },
        mirror: a.mirror,
        ..AlignConfig::default()
    }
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

/// `placelearn align`.
pub fn run_align(a: AlignArgs) -> Result<()> {
    check_parent(&a.out)?;
    if let Some(p) = &a.picture {
        check_parent(p)?;
    }
    let given = match &a.transform {
        Some(p) => {
            let f = read_alignment(p)?;
            if f.fixed_frame != a.frames.fixed_frame {
                bail!(
                    "alignment {}: its transform starts from frame {}, not --fixed-frame {}",
                    p.display(),
                    f.fixed_frame,
                    a.frames.fixed_frame
                );
            }
            Some(PlanTransform::from(f.plan_from_fixed))
        }
        None => None,
    };
    let world = load_plan(&a.world)?;
    let shown = a.log.display().to_string();
    let log = read_log(&a.log, &a.frames.fixed_frame, a.frames.base_frame.as_deref())?;
    // A given transform is from the fixed frame; the search works from the grid's frame.
    let aligned = align_log(&log, &shown, &world, &a.world, &align_config(&a), given)?;
    let f = &aligned.file;
    let t = f.plan_from_fixed;
    let json = serde_json::to_string_pretty(f).context("alignment JSON")?;
    if let Some(p) = &a.picture {
        let caption = format!("{}: the log's walls (red) on {}", shown, a.world.display());
        let img = overlay(
            &world,
            &aligned.grid,
            &aligned.plan_from_fixed.after_translation(aligned.grid_origin),
            &caption,
        )?;
        write_atomic(p, &img.to_png()?)?;
    }
    let mut out = std::io::stdout().lock();
    writeln!(
        out,
        "{shown} -> {}: rotation {:.2} deg{}, scale {:.4} (plan {:.4} m per pixel, {:.4} m true), translation ({:.2}, {:.2}) m",
        a.world.display(),
        t.rotation_deg,
        if t.mirrored { ", mirrored" } else { "" },
        t.scale,
        f.plan_resolution_m,
        f.corrected_resolution_m,
        t.translation_m[0],
        t.translation_m[1]
    )?;
    match &f.search {
        Some(s) => writeln!(
            out,
            "score {:.0} (agreement {:.3}), runner-up {:.0} at rotation {:.1} deg{} scale {:.3}, margin {:.3}; residual {:.2} cells ({:.0}% of the log's walls by the plan within 1 m of its walls)",
            s.score,
            s.agreement,
            s.runner_up_score,
            s.runner_up.rotation_deg,
            if s.runner_up.mirrored { " mirrored" } else { "" },
            s.runner_up.scale,
            s.margin,
            f.residual_cells,
            100.0 * f.inlier_share
        )?,
        None => writeln!(
            out,
            "transform given by hand (not searched); residual {:.2} cells ({:.0}% of the log's walls by the plan within 1 m of its walls)",
            f.residual_cells,
            100.0 * f.inlier_share
        )?,
    }
    if let Some(s) = &f.search {
        let mut why = Vec::new();
        if s.margin < a.min_margin {
            why.push(format!(
                "margin {:.3} below {} (another pose scores almost as well)",
                s.margin, a.min_margin
            ));
        }
        if s.agreement < a.min_agreement {
            why.push(format!(
                "agreement {:.3} below {} (the plan explains little of the log: a wrong building?)",
                s.agreement, a.min_agreement
            ));
        }
        if f.residual_cells.is_nan() || f.residual_cells > a.max_residual {
            why.push(format!("residual {:.2} cells above {}", f.residual_cells, a.max_residual));
        }
        if !why.is_empty() {
            bail!(
                "the alignment of {shown} to {} is not trusted: {}; no alignment written (try --scale-search, --mirror, \
                 or give the transform with --transform FILE)",
                a.world.display(),
                why.join("; ")
            );
        }
    } else if f.residual_cells.is_nan() || f.residual_cells > a.max_residual {
        eprintln!(
            "warning: the given transform leaves a residual of {:.2} cells (above {})",
            f.residual_cells, a.max_residual
        );
    }
    write_atomic(&a.out, json.as_bytes())?;
    eprintln!("wrote {}", a.out.display());
    Ok(())
}

/// The segments JSON (docs/formats.md).
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct SegmentsFile {
    /// Format version.
    pub version: u32,
    /// The log.
    pub log: String,
    /// The plan.
    pub plan: PathBuf,
    /// How a pose on a wall or door line was labelled.
    pub snap_m: f64,
    /// Scans in all.
    pub scans: usize,
    /// The segments in log order.
    pub segments: Vec<SegmentJson>,
}

/// One segment.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct SegmentJson {
    /// The room (the plan's place name), or `none` (outside every room).
    pub room: String,
    /// First scan index.
    pub first_scan: usize,
    /// One past the last scan index.
    pub end_scan: usize,
    /// Seconds since the log's first scan, at the first and the last scan.
    pub start_s: f64,
    /// End time.
    pub end_s: f64,
    /// Distance the robot travelled in it, metres (log frame).
    pub travelled_m: f64,
}

/// The poses of a log's scans.
pub fn poses(log: &LogPoses) -> Vec<Pose2> {
    log.scans.iter().map(|s| s.robot_in_fixed).collect()
}

/// The segments of a labelled log as written.
pub fn segment_json(world: &World, log: &LogPoses, segs: &[Segment]) -> Vec<SegmentJson> {
    let t0 = log.scans[0].stamp_ns;
    let secs = |i: usize| log.scans[i].stamp_ns.saturating_sub(t0) as f64 * 1e-9;
    segs.iter()
        .map(|s| {
            let travelled = (s.first + 1..s.end)
                .map(|i| {
                    let (a, b) = (log.scans[i - 1].robot_in_fixed, log.scans[i].robot_in_fixed);
                    (b.x_m - a.x_m).hypot(b.y_m - a.y_m)
                })
                .sum();
            SegmentJson {
                room: s.room.map_or_else(|| "none".to_string(), |r| world.places[r].name.clone()),
                first_scan: s.first,
                end_scan: s.end,
                start_s: secs(s.first),
                end_s: secs(s.end - 1),
                travelled_m: travelled,
            }
        })
        .collect()
}

/// `placelearn label`.
pub fn run_label(a: LabelArgs) -> Result<()> {
    check_parent(&a.out)?;
    let f = read_alignment(&a.alignment)?;
    let world = load_plan(&f.plan)?;
    anyhow::ensure!(
        !world.places.is_empty(),
        "plan {} has no rooms (no ground-truth image)",
        f.plan.display()
    );
    let shown = a.log.display().to_string();
    let log = read_log(&a.log, &f.fixed_frame, a.base_frame.as_deref())?;
    let t = PlanTransform::from(f.plan_from_fixed);
    let labels = label_poses(&world, &poses(&log), &t, SNAP_M);
    let segs = segments(&labels);
    let out = SegmentsFile {
        version: 1,
        log: shown.clone(),
        plan: f.plan.clone(),
        snap_m: SNAP_M,
        scans: log.scans.len(),
        segments: segment_json(&world, &log, &segs),
    };
    write_atomic(&a.out, serde_json::to_string_pretty(&out).context("segments JSON")?.as_bytes())?;
    let rooms: std::collections::BTreeSet<usize> = segs.iter().filter_map(|s| s.room).collect();
    let none = labels.iter().filter(|l| l.is_none()).count();
    writeln!(
        std::io::stdout().lock(),
        "{shown}: {} scans in {} segments over {} of {} rooms; {none} scans in no room",
        log.scans.len(),
        segs.len(),
        rooms.len(),
        world.places.len()
    )?;
    eprintln!("wrote {}", a.out.display());
    Ok(())
}
