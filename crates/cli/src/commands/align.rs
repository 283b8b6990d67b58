//! `placelearn align` and `placelearn label`: a real log on its building's plan, and its scans labelled
//! with the plan's rooms.

use crate::alignment::{align_log, load_plan, read_alignment, read_log, LogPoses};
use crate::args::{AlignArgs, LabelArgs};
use crate::config::align_config;
use crate::draw::overlay::overlay;
use crate::fsio::{check_parent, write_atomic};
use anyhow::{bail, Context, Result};
use plantruth::align::PlanTransform;
use plantruth::labelling::{label_poses, segments, Segment, SNAP_M};
use sensorlog::Pose2;
use serde::{Deserialize, Serialize};

use sonar_sim::World;
use std::io::Write;
use std::path::PathBuf;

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
