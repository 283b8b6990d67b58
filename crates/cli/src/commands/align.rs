//! `placelearn align` and `placelearn label`: a real log on its building's plan, and its scans labelled
//! with the plan's rooms.

use crate::alignment::{align_log, check_names_log, load_plan, read_alignment, read_log, LogPoses, Source};
use crate::args::{AlignArgs, LabelArgs};
use crate::config::align_config;
use crate::draw::overlay::overlay;
use crate::fsio::{check_parent, write_atomic};
use crate::progress::bar;
use anyhow::{bail, Context, Result};
use plantruth::align::{planned_registrations, PlanTransform, Trust};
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
    let source = match (given, a.guess) {
        (Some(t), _) => Source::Given(t),
        (None, Some(t)) => Source::Guess(t),
        (None, None) => Source::Search,
    };
    let world = load_plan(&a.world)?;
    let shown = a.log.display().to_string();
    let log = read_log(&a.log, &a.frames.fixed_frame, a.frames.base_frame.as_deref())?;
    let cfg = align_config(&a);
    let pb = bar(planned_registrations(&cfg) as u64, "aligning");
    let aligned =
        align_log(&log, &shown, &world, &a.world, &cfg, source, &|done| pb.set_position(done as u64))?;
    pb.finish_and_clear();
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
    let al = &aligned.alignment;
    let e = &al.evidence;
    let mut out = std::io::stdout().lock();
    tell!(
        out,
        "{shown} -> {}: rotation {:.2} deg{}, scale {:.4} (plan {:.4} m per pixel, {:.4} m true), translation ({:.2}, {:.2}) m ({})",
        a.world.display(),
        t.rotation_deg,
        if t.mirrored { ", mirrored" } else { "" },
        t.scale,
        f.plan_resolution_m,
        f.corrected_resolution_m,
        t.translation_m[0],
        t.translation_m[1],
        match source {
            Source::Search => "searched",
            Source::Guess(_) => "refined from the guess",
            Source::Given(_) => "given, not searched",
        }
    )?;
    let runner_up = match &al.runner_up {
        Some(r) => format!(
            "runner-up at rotation {:.1} deg{} scale {:.3}",
            r.rotation_rad.to_degrees(),
            if r.mirrored { " mirrored" } else { "" },
            r.scale
        ),
        None => "no clearly different pose scores".to_string(),
    };
    tell!(
        out,
        "walls {:.3} (of the log's on the plan's), plan walls {:.3} (of the plan's in sight, by the log's), free {:.3}; margin {:.3} ({runner_up}); residual {:.2} cells",
        e.walls, e.plan_walls, e.free, al.margin, e.residual_cells
    )?;
    let trust = Trust {
        min_walls: a.min_walls,
        min_plan_walls: a.min_plan_walls,
        min_free: a.min_free,
        min_margin: a.min_margin,
        max_residual_cells: a.max_residual,
    };
    let why = al.doubts(&trust);
    if !why.is_empty() {
        bail!(
            "the alignment of {shown} to {} is not trusted: {}; no alignment written ({})",
            a.world.display(),
            why.join("; "),
            match source {
                Source::Search => "try --scale-search, --mirror, a --guess, or lower the threshold if the picture shows it right",
                _ => "look at --picture; lower the threshold if the picture shows it right",
            }
        );
    }
    write_atomic(&a.out, json.as_bytes())?;
    say!("wrote {}", a.out.display());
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
    /// The frame the scans were placed in (version 2; version 1 files read as `map`).
    #[serde(default = "map_frame")]
    pub fixed_frame: String,
    /// The stamp of the log's first scan, nanoseconds (version 2; 0 in a version 1 file: not checked).
    #[serde(default)]
    pub log_first_stamp_ns: u64,
    /// The segments in log order.
    pub segments: Vec<SegmentJson>,
}

fn map_frame() -> String {
    "map".into()
}

/// The newest segments file version written.
pub const SEGMENTS_VERSION: u32 = 2;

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
    check_names_log(&f, &a.alignment, &log, &shown)?;
    let t = PlanTransform::from(f.plan_from_fixed);
    let labels = label_poses(&world, &poses(&log), &t, SNAP_M);
    let segs = segments(&labels);
    let out = SegmentsFile {
        version: SEGMENTS_VERSION,
        log: shown.clone(),
        plan: f.plan.clone(),
        snap_m: SNAP_M,
        scans: log.scans.len(),
        fixed_frame: log.fixed_frame.clone(),
        log_first_stamp_ns: log.scans[0].stamp_ns,
        segments: segment_json(&world, &log, &segs),
    };
    write_atomic(&a.out, serde_json::to_string_pretty(&out).context("segments JSON")?.as_bytes())?;
    let rooms: std::collections::BTreeSet<usize> = segs.iter().filter_map(|s| s.room).collect();
    let none = labels.iter().filter(|l| l.is_none()).count();
    tell!(
        std::io::stdout().lock(),
        "{shown}: {} scans in {} segments over {} of {} rooms; {none} scans in no room",
        log.scans.len(),
        segs.len(),
        rooms.len(),
        world.places.len()
    )?;
    say!("wrote {}", a.out.display());
    Ok(())
}
