//! A real log as ground truth: every scan labelled with the plan's room at its pose, the log cut into
//! *segments* (maximal runs of scans in one room, each a visit) and each visit into *cases* (short local
//! looks, the paper's sensing-strategy spirit).
//!
//! A pose on a wall or a door line of the ground-truth image (the segmentation closes doorways with
//! lines) takes the room of the nearest labelled pixel within [`SNAP_M`]; a pose farther from every room
//! is in no room (`None`, written `none`): outside the plan, or in a region smaller than a place.
//!
//! ```
//! use plantruth::labelling::{cut_cases, segments, CaseWindow, Segment};
//! use sensorlog::Pose2;
//!
//! // Two scans in room 0, three in room 1, one back in room 0.
//! let labels = [Some(0), Some(0), Some(1), Some(1), Some(1), Some(0)];
//! let segs = segments(&labels);
//! assert_eq!(segs, vec![
//!     Segment { room: Some(0), first: 0, end: 2 },
//!     Segment { room: Some(1), first: 2, end: 5 },
//!     Segment { room: Some(0), first: 5, end: 6 },
//! ]);
//! let poses: Vec<Pose2> = (0..6).map(|i| Pose2::new(i as f64 * 0.5, 0.0, 0.0)).collect();
//! let cases = cut_cases(&segs, &poses, &CaseWindow { max_scans: 2, max_travel_m: 5.0, min_scans: 2 });
//! // Room 1's visit gives one case of two scans (the third is left alone); the one-scan visit none.
//! assert_eq!(cases.len(), 2);
//! assert_eq!((cases[1].room, cases[1].first, cases[1].end), (1, 2, 4));
//! ```

use crate::align::PlanTransform;
use sensorlog::{Pose2, Vec2};
use serde::{Deserialize, Serialize};
use sonar_sim::World;

/// How far (true metres) a pose on a wall or door line looks for a room.
pub const SNAP_M: f64 = 0.5;

/// The room (index into `world.places`) of every pose (fixed frame, mapped into the plan by
/// `plan_from_fixed`).
pub fn label_poses(
    world: &World,
    poses: &[Pose2],
    plan_from_fixed: &PlanTransform,
    snap_m: f64,
) -> Vec<Option<usize>> {
    poses
        .iter()
        .map(|p| room_near(world, plan_from_fixed.apply(p.position()), snap_m * plan_from_fixed.scale))
        .collect()
}

/// The place at `p` (plan metres), else the place of the nearest point within `snap_plan_m` on a grid
/// of a twentieth of it (rings of growing radius; the first ring with a place decides, ties to the
/// first found).
pub fn room_near(world: &World, p: Vec2, snap_plan_m: f64) -> Option<usize> {
    if let Some(i) = world.place_at(p) {
        return Some(i);
    }
    if snap_plan_m.is_nan() || snap_plan_m <= 0.0 {
        return None;
    }
    let step = snap_plan_m / 20.0;
    for ring in 1..=20i64 {
        let mut best: Option<(f64, usize)> = None;
        for dy in -ring..=ring {
            for dx in -ring..=ring {
                if dx.abs() != ring && dy.abs() != ring {
                    continue;
                }
                let d = Vec2::new(dx as f64, dy as f64) * step;
                if d.norm() > snap_plan_m {
                    continue;
                }
                if let Some(i) = world.place_at(p + d) {
                    if best.is_none_or(|(bd, _)| d.norm() < bd) {
                        best = Some((d.norm(), i));
                    }
                }
            }
        }
        if let Some((_, i)) = best {
            return Some(i);
        }
    }
    None
}

/// A maximal run of scans `first..end` in one room (or in none).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub struct Segment {
    /// The room, or `None`.
    pub room: Option<usize>,
    /// First scan.
    pub first: usize,
    /// One past the last scan.
    pub end: usize,
}

/// The maximal runs of equal labels, in order.
pub fn segments(labels: &[Option<usize>]) -> Vec<Segment> {
    let mut out: Vec<Segment> = Vec::new();
    for (i, &l) in labels.iter().enumerate() {
        match out.last_mut() {
            Some(s) if s.room == l => s.end = i + 1,
            _ => out.push(Segment { room: l, first: i, end: i + 1 }),
        }
    }
    out
}

/// How a visit is cut into cases.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct CaseWindow {
    /// Most scans in a case.
    pub max_scans: usize,
    /// Most distance travelled within a case, metres (the first scan to the last along the route).
    pub max_travel_m: f64,
    /// Fewest scans for a case; a shorter rest of a visit is left out.
    pub min_scans: usize,
}

impl Default for CaseWindow {
    /// Up to 20 scans within 1.5 m of travel, at least 3.
    fn default() -> Self {
        Self { max_scans: 20, max_travel_m: 1.5, min_scans: 3 }
    }
}

/// A case cut from a visit: scans `first..end`, all in `room`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub struct CaseSpan {
    /// The room.
    pub room: usize,
    /// The visit: index of the segment in the list given.
    pub visit: usize,
    /// First scan.
    pub first: usize,
    /// One past the last scan.
    pub end: usize,
}

/// Every room visit cut into consecutive cases of at most `window.max_scans` scans and
/// `window.max_travel_m` of travel; a case never leaves its segment, so never spans two rooms.
pub fn cut_cases(segments: &[Segment], poses: &[Pose2], window: &CaseWindow) -> Vec<CaseSpan> {
    let mut out = Vec::new();
    for (visit, s) in segments.iter().enumerate() {
        let Some(room) = s.room else { continue };
        let mut first = s.first;
        while first < s.end.min(poses.len()) {
            let mut end = first + 1;
            let mut travelled = 0.0;
            while end < s.end.min(poses.len()) && end - first < window.max_scans.max(1) {
                let step = poses[end].position() - poses[end - 1].position();
                if travelled + step.norm() > window.max_travel_m {
                    break;
                }
                travelled += step.norm();
                end += 1;
            }
            if end - first >= window.min_scans.max(1) {
                out.push(CaseSpan { room, visit, first, end });
            }
            first = end;
        }
    }
    out
}
