// One file: the coarse-to-fine search, its scores (agreement, margin, residual) and the transform are one
// method; a fifth of it is its documentation.
//! Aligning a whole log's evidence grid to a building plan: the transform that puts the robot's map
//! frame on the plan, found with the project's own registration.
//!
//! Method. The plan is an evidence grid too ([`plan_grid`]: walls occupied, free floor free, outside
//! unknown; the search takes its unknown cells as occupied, and the residual leaves them out). The log's
//! grid is turned (over the full circle), optionally mirrored (a plan image stored with its rows
//! upside down, as image libraries do, is the log's mirror image) and optionally scaled (a plan whose
//! stated metres per pixel is not its true scale), resampled on the plan's lattice, and registered
//! against the plan over every translation with the LPS metric (the paper's score: known cells that
//! agree minus cells that disagree, only where both grids know the cell). The search is coarse to fine:
//! every angle and scale at [`AlignConfig::coarse_cell_m`], then the best few poses again at half and a
//! quarter of that cell with finer steps around them. Pooling keeps thin walls when cells grow: a coarse
//! cell is occupied when any of its cells is, else free when any is free.
//!
//! Confidence is the *margin*: one minus the ratio of the best score of a clearly different pose (turned
//! by more than [`DISTINCT_ANGLE_DEG`], or the other handedness, or more than [`DISTINCT_SHIFT_M`] away)
//! to the best score, both refined alike from the best distinct coarse poses; on a nearly symmetric
//! building it is small even when the pose is right. The *agreement* (the score over the log's known
//! cells) says whether the plan explains the log at all: small on a wrong building. The *residual* is the
//! median distance, in log cells, from the log's wall cells to the plan's boundary (every cell that is
//! not floor), over the wall cells near it ([`residual`]).
//!
//! ```
//! use evgrid::{EvidenceGrid, GridGeometry};
//! use plantruth::align::{align, AlignConfig, PlanTransform};
//! use sensorlog::Vec2;
//!
//! // An L-shaped room as the plan (0.1 m cells), and the same room turned by 90 degrees and shifted as
//! // the "log".
//! let plan_geometry = GridGeometry { rows: 80, cols: 100, cell_size_m: 0.1, origin_m: [0.0, 0.0] };
//! let inside = |p: Vec2| p.x > 1.0 && p.x < 9.0 && p.y > 1.0 && p.y < 7.0 && !(p.x > 5.0 && p.y > 4.0);
//! let wall = |p: Vec2| !inside(p) && [(0.1, 0.0), (-0.1, 0.0), (0.0, 0.1), (0.0, -0.1)]
//!     .iter().any(|&(dx, dy)| inside(p + Vec2::new(dx, dy)));
//! let cell = |p: Vec2| if wall(p) { 4.0 } else if inside(p) { -4.0 } else { 0.0 };
//! let cells = (0..80).flat_map(|r| (0..100).map(move |c| (r, c)))
//!     .map(|(r, c)| cell(plan_geometry.cell_center(r, c)) as f32).collect();
//! let plan = EvidenceGrid::from_log_odds(plan_geometry, cells)?;
//! let truth = PlanTransform { scale: 1.0, rotation_rad: 0.5 * std::f64::consts::PI, mirrored: false,
//!     translation_m: [9.0, 1.5] };
//! let log_geometry = GridGeometry { rows: 100, cols: 80, cell_size_m: 0.1, origin_m: [-6.0, -1.0] };
//! let cells = (0..100).flat_map(|r| (0..80).map(move |c| (r, c)))
//!     .map(|(r, c)| cell(truth.apply(log_geometry.cell_center(r, c))) as f32).collect();
//! let log = EvidenceGrid::from_log_odds(log_geometry, cells)?;
//! let found = align(&log, &plan, &AlignConfig { coarse_cell_m: 0.4, ..AlignConfig::default() })?;
//! let err = found.plan_from_log.apply(Vec2::new(1.0, 2.0)) - truth.apply(Vec2::new(1.0, 2.0));
//! assert!(err.norm() < 0.2, "{err:?}");
//! # Ok::<(), Box<dyn std::error::Error>>(())
//! ```

use crate::error::{invalid, Result};
use evgrid::{EvidenceGrid, GridGeometry};
use placelib::Metric;
use placelib::PreparedGrid;
use placelib::{register_pair, Engine, Query, SearchOptions};
use rayon::prelude::*;
use sensorlog::{wrap_angle, Pose2, Vec2};
use serde::{Deserialize, Serialize};

/// Poses turned by more than this (degrees) from the best count as different for the margin.
pub const DISTINCT_ANGLE_DEG: f64 = 10.0;
/// Poses more than this far (metres, plan frame) from the best count as different for the margin.
pub const DISTINCT_SHIFT_M: f64 = 2.0;
/// Least margin for `placelearn align` to trust an alignment (measured on the shared logs: 0.031 and
/// 0.129 on their own buildings, 0.010 on a wrong one that agreed best).
pub const MIN_MARGIN: f64 = 0.02;
/// Least agreement for `placelearn align` to trust an alignment (measured on the shared logs: 0.50 and
/// 0.69 on their own buildings, 0.19 to 0.36 on the wrong ones).
pub const MIN_AGREEMENT: f64 = 0.45;
/// Largest residual (log cells) for `placelearn align` to trust an alignment.
pub const MAX_RESIDUAL_CELLS: f64 = 5.0;
/// Log-odds magnitude of a plan cell made into an evidence grid (a probability of 0.98).
pub const PLAN_LOG_ODDS: f32 = 4.0;

/// A similarity transform with an optional reflection: `p_plan = t + s R(theta) M p_log`, where `M`
/// turns `(x, y)` into `(x, -y)` when `mirrored`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct PlanTransform {
    /// Plan metres per log metre (1 when the plan's stated resolution is its true scale).
    pub scale: f64,
    /// Rotation, radians, counter-clockwise, applied after the reflection.
    pub rotation_rad: f64,
    /// Whether the log's y axis is reflected first.
    pub mirrored: bool,
    /// Where the log frame's origin lies in the plan frame, plan metres.
    pub translation_m: [f64; 2],
}

impl PlanTransform {
    /// The identity.
    pub const IDENTITY: PlanTransform =
        PlanTransform { scale: 1.0, rotation_rad: 0.0, mirrored: false, translation_m: [0.0, 0.0] };

    /// A point of the log frame in the plan frame.
    pub fn apply(&self, p: Vec2) -> Vec2 {
        self.linear(p) + Vec2::new(self.translation_m[0], self.translation_m[1])
    }

    /// The transform without its translation.
    pub fn linear(&self, p: Vec2) -> Vec2 {
        let m = if self.mirrored { Vec2::new(p.x, -p.y) } else { p };
        m.rotated(self.rotation_rad) * self.scale
    }

    /// A pose of the log frame in the plan frame, with positions in *true* metres about the plan's
    /// origin (the plan frame divided by the scale, so that distances are the log's): the frame in which
    /// the plan, read at its corrected resolution, simulates sensing. A mirrored transform turns the
    /// heading the other way.
    pub fn apply_pose(&self, pose: &Pose2) -> Pose2 {
        let p = self.apply(Vec2::new(pose.x_m, pose.y_m)) * (1.0 / self.scale);
        let heading = if self.mirrored { -pose.heading_rad } else { pose.heading_rad };
        Pose2 { x_m: p.x, y_m: p.y, heading_rad: wrap_angle(heading + self.rotation_rad) }
    }

    /// This transform applied after moving log points by `first` (`p -> self(p + first)`): the transform
    /// of a frame whose origin sits at `first` in the log frame.
    pub fn after_translation(&self, first: Vec2) -> PlanTransform {
        let t = self.apply(first);
        PlanTransform { translation_m: [t.x, t.y], ..*self }
    }

    /// Checks that every field is finite and the scale positive.
    pub fn validate(&self) -> Result<()> {
        let finite = self.rotation_rad.is_finite() && self.translation_m.iter().all(|v| v.is_finite());
        if !(self.scale.is_finite() && self.scale > 0.0 && finite) {
            return Err(invalid(
                "plan transform",
                format!("{self:?}"),
                "needs finite values and a scale above 0",
            ));
        }
        Ok(())
    }
}

/// Scales tried: `min, min * (1 + step), ...` up to `max` (plan metres per log metre).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct ScaleSearch {
    /// Smallest scale.
    pub min: f64,
    /// Largest scale.
    pub max: f64,
    /// Relative step at the coarse level (0.03 = 3%).
    pub step: f64,
}

impl ScaleSearch {
    /// Only scale 1: the plan's resolution is trusted.
    pub const FIXED: ScaleSearch = ScaleSearch { min: 1.0, max: 1.0, step: 0.03 };

    fn values(&self) -> Vec<f64> {
        let mut v = vec![self.min];
        while let Some(&last) = v.last() {
            let next = last * (1.0 + self.step);
            if next > self.max * (1.0 + 1e-9) {
                break;
            }
            v.push(next);
        }
        v
    }

    fn validate(&self) -> Result<()> {
        let ok = self.min.is_finite()
            && self.max.is_finite()
            && self.min > 0.0
            && self.max >= self.min
            && self.max / self.min <= 8.0
            && self.step.is_finite()
            && (0.001..=0.5).contains(&self.step);
        if !ok {
            return Err(invalid(
                "scale search",
                format!("{} to {} by {}", self.min, self.max, self.step),
                "needs 0 < min <= max <= 8 min and a step of 0.001 to 0.5",
            ));
        }
        Ok(())
    }
}

/// What [`align`] searches.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct AlignConfig {
    /// Cell size of the coarse level, plan metres (then half and a quarter of it).
    pub coarse_cell_m: f64,
    /// Angle step of the coarse level over the full circle, degrees.
    pub coarse_step_deg: f64,
    /// Scales.
    pub scales: ScaleSearch,
    /// Whether the mirror image of the log is tried too.
    pub mirror: bool,
    /// Distinct coarse poses refined at the finer levels (the best and its rivals for the margin).
    pub candidates: usize,
}

impl Default for AlignConfig {
    fn default() -> Self {
        Self {
            coarse_cell_m: 0.4,
            coarse_step_deg: 2.0,
            scales: ScaleSearch::FIXED,
            mirror: false,
            candidates: 3,
        }
    }
}

/// What [`align`] found.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Alignment {
    /// The transform from the log grid's frame to the plan frame.
    pub plan_from_log: PlanTransform,
    /// LPS score at the finest level.
    pub score: f64,
    /// The score over the log's own (its known cells on the plan's lattice, at the finest level): the
    /// share of the log the plan explains, 1 when every known cell agrees, about 0 on a wrong building.
    pub agreement: f64,
    /// Best coarse score.
    pub coarse_score: f64,
    /// Best score of a clearly different pose, refined like the best.
    pub runner_up_score: f64,
    /// `1 - runner_up / best` (0 when the runner-up is as good).
    pub margin: f64,
    /// The runner-up's pose.
    pub runner_up: PlanTransform,
    /// Median distance from the log's wall cells to the nearest plan wall, log cells, over the inliers
    /// (see [`residual`]).
    pub residual_cells: f64,
    /// Share of the log's wall cells on the plan that are inliers.
    pub inlier_share: f64,
    /// Registrations done.
    pub registrations: usize,
}

#[derive(Debug, Clone, Copy)]
struct Pose {
    scale: f64,
    angle: f64,
    mirrored: bool,
    score: f64,
    /// Known cells of the transformed log (its LPS self score).
    known: f64,
    offset: [f64; 2],
}

impl Pose {
    fn transform(&self) -> PlanTransform {
        PlanTransform {
            scale: self.scale,
            rotation_rad: self.angle,
            mirrored: self.mirrored,
            translation_m: self.offset,
        }
    }
    fn distinct(&self, o: &Pose) -> bool {
        let turn = wrap_angle(self.angle - o.angle).abs().to_degrees();
        let shift = (self.offset[0] - o.offset[0]).hypot(self.offset[1] - o.offset[1]);
        self.mirrored != o.mirrored || turn > DISTINCT_ANGLE_DEG || shift > DISTINCT_SHIFT_M
    }
}

/// Finds the transform that puts `log` (a whole log's grid, its own frame) on `plan` (the plan as an
/// evidence grid, plan frame).
pub fn align(log: &EvidenceGrid, plan: &EvidenceGrid, cfg: &AlignConfig) -> Result<Alignment> {
    cfg.scales.validate()?;
    // The finest level is a quarter of the coarse cell; finer than the grids' own cells buys nothing.
    let finest = 4.0 * log.cell_size_m().max(plan.cell_size_m());
    if !(cfg.coarse_cell_m.is_finite() && (finest..=5.0).contains(&cfg.coarse_cell_m)) {
        return Err(invalid(
            "coarse cell",
            cfg.coarse_cell_m,
            format!("must be {finest} to 5 m (four times the grids' cells)"),
        ));
    }
    if !(cfg.coarse_step_deg.is_finite() && (0.1..=45.0).contains(&cfg.coarse_step_deg)) {
        return Err(invalid("coarse angle step", cfg.coarse_step_deg, "must be 0.1 to 45 degrees"));
    }
    if log.known_cells() == 0 || plan.known_cells() == 0 {
        return Err(invalid("grids", "empty", "the log's grid and the plan both need known cells"));
    }
    let mut registrations = 0;
    // Coarse: every angle, scale and handedness.
    let steps = (360.0 / cfg.coarse_step_deg).round().max(1.0) as usize;
    let angles: Vec<f64> =
        (0..steps).map(|k| wrap_angle((k as f64 * 360.0 / steps as f64).to_radians())).collect();
    let mirrors: &[bool] = if cfg.mirror { &[false, true] } else { &[false] };
    let scales = cfg.scales.values();
    let mut combos: Vec<(f64, f64, bool)> = Vec::new();
    for &m in mirrors {
        for &s in &scales {
            combos.extend(angles.iter().map(|&a| (s, a, m)));
        }
    }
    let range = (cfg.scales.min, cfg.scales.max);
    let walled = walled(plan)?;
    let level = Level::new(log, &walled, cfg.coarse_cell_m, range)?;
    let mut coarse: Vec<Pose> =
        combos.par_iter().map(|&(s, a, m)| level.score(s, a, m)).collect::<Result<Vec<_>>>()?;
    registrations += coarse.len();
    coarse.sort_by(|a, b| b.score.total_cmp(&a.score));
    let best = coarse[0];
    let coarse_second = coarse.iter().find(|p| p.distinct(&best)).copied().unwrap_or(best);
    let coarse_runner_up = if coarse_second.distinct(&best) { coarse_second.score } else { 0.0 };
    // The best few distinct poses go on.
    let mut seeds: Vec<Pose> = Vec::new();
    for p in &coarse {
        if seeds.len() >= cfg.candidates.max(1) {
            break;
        }
        if seeds.iter().all(|s| s.distinct(p)) {
            seeds.push(*p);
        }
    }
    let mut angle_step = cfg.coarse_step_deg.to_radians();
    let mut scale_step = cfg.scales.step;
    let fixed_scale = cfg.scales.min == cfg.scales.max;
    let mut cell = cfg.coarse_cell_m;
    for _ in 0..2 {
        cell /= 2.0;
        let level = Level::new(log, &walled, cell, range)?;
        let (a_half, s_half) = (angle_step, scale_step);
        angle_step /= 4.0;
        scale_step /= 4.0;
        let mut refined = Vec::new();
        for seed in &seeds {
            let da: Vec<f64> =
                (-4..=4).map(|k| k as f64 * angle_step).filter(|d| d.abs() <= a_half + 1e-12).collect();
            let ds: Vec<f64> = if fixed_scale {
                vec![1.0]
            } else {
                (-4..=4)
                    .map(|k| 1.0 + k as f64 * scale_step)
                    .filter(|d| (d - 1.0).abs() <= s_half + 1e-12)
                    .collect()
            };
            let local: Vec<(f64, f64)> = ds.iter().flat_map(|&s| da.iter().map(move |&a| (s, a))).collect();
            let mut poses: Vec<Pose> = local
                .par_iter()
                .map(|&(s, a)| {
                    let scale = (seed.scale * s).clamp(cfg.scales.min, cfg.scales.max);
                    level.score(scale, wrap_angle(seed.angle + a), seed.mirrored)
                })
                .collect::<Result<Vec<_>>>()?;
            registrations += poses.len();
            poses.sort_by(|a, b| b.score.total_cmp(&a.score));
            refined.push(poses[0]);
        }
        refined.sort_by(|a, b| b.score.total_cmp(&a.score));
        seeds = refined;
    }
    let fine = seeds[0];
    // The margin at the finest level, between the best pose and the best clearly different one, each
    // refined alike; the coarse runner-up when no refined seed differs.
    let (runner_up, second) = match seeds.iter().skip(1).find(|p| p.distinct(&fine)) {
        Some(p) => (p.score, *p),
        None => (coarse_runner_up, coarse_second),
    };
    let margin = if fine.score > 0.0 { (1.0 - runner_up.max(0.0) / fine.score).clamp(0.0, 1.0) } else { 0.0 };
    let plan_from_log = fine.transform();
    let (residual_cells, inlier_share) = residual(log, plan, &plan_from_log);
    Ok(Alignment {
        plan_from_log,
        score: fine.score,
        agreement: if fine.known > 0.0 { fine.score / fine.known } else { 0.0 },
        coarse_score: best.score,
        runner_up_score: runner_up,
        margin,
        runner_up: second.transform(),
        residual_cells,
        inlier_share,
        registrations,
    })
}

/// The plan as the search scores against it: its unknown cells (outside the building) occupied. A robot
/// sees no floor beyond the building's walls, and an unknown outside would let a log scaled too large
/// spread its floor there at no cost.
fn walled(plan: &EvidenceGrid) -> Result<EvidenceGrid> {
    let cells = plan.log_odds_cells().iter().map(|&v| if v == 0.0 { PLAN_LOG_ODDS } else { v }).collect();
    Ok(EvidenceGrid::from_log_odds(*plan.geometry(), cells)?)
}

/// One level of the search: the plan pooled to `cell` and prepared once (its spectra cached per FFT
/// shape), and the log pooled to about the cell in log metres, once for each pooling factor the scales
/// need.
struct Level {
    plan: PreparedGrid,
    cell: f64,
    /// `(factor, the log pooled by it)`.
    logs: Vec<(usize, EvidenceGrid)>,
    /// The log's own cell, metres.
    log_cell: f64,
}

impl Level {
    fn new(log: &EvidenceGrid, plan: &EvidenceGrid, cell: f64, scales: (f64, f64)) -> Result<Self> {
        let plan = pooled(plan, cell)?;
        let factor = |scale: f64| ((cell / scale / log.cell_size_m()).round() as usize).max(1);
        let logs = (factor(scales.1)..=factor(scales.0))
            .map(|k| Ok((k, pool_by(log, k)?)))
            .collect::<Result<_>>()?;
        Ok(Self { plan: PreparedGrid::new(plan), cell, logs, log_cell: log.cell_size_m() })
    }

    fn score(&self, scale: f64, angle: f64, mirrored: bool) -> Result<Pose> {
        let t = PlanTransform { scale, rotation_rad: angle, mirrored, translation_m: [0.0, 0.0] };
        let k = ((self.cell / scale / self.log_cell).round() as usize).max(1);
        let src = self
            .logs
            .iter()
            .find(|(f, _)| *f == k)
            .map(|(_, g)| g)
            .ok_or_else(|| invalid("scale", scale, "outside the searched range"))?;
        let q = transformed(src, &t, self.cell)?;
        let (lo, hi) = placelib::LPS_THRESHOLDS;
        let known = (0..q.rows())
            .flat_map(|r| (0..q.cols()).map(move |c| (r, c)))
            .filter(|&(r, c)| q.ternary(r, c, lo, hi) != 0)
            .count() as f64;
        let r =
            register_pair(&Query::new(q), &self.plan, &Metric::LPS, Engine::Fast, &SearchOptions::default())?;
        Ok(Pose { scale, angle, mirrored, score: r.score, known, offset: r.query_origin_in_stored_m })
    }
}

/// `grid` on cells of about `cell_m` (a whole number of its cells, at least one): a pooled cell takes
/// the largest log-odds of its cells when any is positive (a wall survives), else the smallest.
pub fn pooled(grid: &EvidenceGrid, cell_m: f64) -> Result<EvidenceGrid> {
    pool_by(grid, ((cell_m / grid.cell_size_m()).round() as usize).max(1))
}

/// `grid` pooled by `k` cells a side (see [`pooled`]).
fn pool_by(grid: &EvidenceGrid, k: usize) -> Result<EvidenceGrid> {
    let g = *grid.geometry();
    if k <= 1 {
        return Ok(grid.clone());
    }
    let (rows, cols) = (g.rows.div_ceil(k), g.cols.div_ceil(k));
    let out = GridGeometry { rows, cols, cell_size_m: g.cell_size_m * k as f64, origin_m: g.origin_m };
    let src = grid.log_odds_cells();
    let mut cells = vec![0.0f32; rows * cols];
    for (r, row) in cells.chunks_mut(cols).enumerate() {
        for (c, v) in row.iter_mut().enumerate() {
            let (mut hi, mut lo) = (0.0f32, 0.0f32);
            for sr in r * k..((r + 1) * k).min(g.rows) {
                for &x in &src[sr * g.cols + c * k..sr * g.cols + ((c + 1) * k).min(g.cols)] {
                    hi = hi.max(x);
                    lo = lo.min(x);
                }
            }
            *v = if hi > 0.0 { hi } else { lo };
        }
    }
    Ok(EvidenceGrid::from_log_odds(out, cells)?)
}

/// `grid` under the linear part of `t` (its translation is ignored), resampled nearest-neighbour on
/// cells of `cell_m` aligned with the frame's origin; cells from outside the input are unknown.
pub fn transformed(grid: &EvidenceGrid, t: &PlanTransform, cell_m: f64) -> Result<EvidenceGrid> {
    let g = *grid.geometry();
    let cs = g.cell_size_m;
    let (x0, y0) = (g.origin_m[0], g.origin_m[1]);
    let (x1, y1) = (x0 + g.cols as f64 * cs, y0 + g.rows as f64 * cs);
    let (mut lo, mut hi) = (Vec2::new(f64::MAX, f64::MAX), Vec2::new(f64::MIN, f64::MIN));
    for c in [Vec2::new(x0, y0), Vec2::new(x1, y0), Vec2::new(x0, y1), Vec2::new(x1, y1)] {
        let p = t.linear(c);
        lo = Vec2::new(lo.x.min(p.x), lo.y.min(p.y));
        hi = Vec2::new(hi.x.max(p.x), hi.y.max(p.y));
    }
    let c0 = (lo.x / cell_m).floor();
    let r0 = (lo.y / cell_m).floor();
    let cols = ((hi.x / cell_m).ceil() - c0).max(1.0) as usize;
    let rows = ((hi.y / cell_m).ceil() - r0).max(1.0) as usize;
    evgrid::check_dims(rows as u64, cols as u64)?;
    let out = GridGeometry { rows, cols, cell_size_m: cell_m, origin_m: [c0 * cell_m, r0 * cell_m] };
    let inverse = |p: Vec2| {
        let q = (p * (1.0 / t.scale)).rotated(-t.rotation_rad);
        if t.mirrored {
            Vec2::new(q.x, -q.y)
        } else {
            q
        }
    };
    let src = grid.log_odds_cells();
    let mut cells = vec![0.0f32; rows * cols];
    for (r, row) in cells.chunks_mut(cols).enumerate() {
        for (c, v) in row.iter_mut().enumerate() {
            if let Some((sr, sc)) = g.cell_at(inverse(out.cell_center(r, c))) {
                *v = src[sr * g.cols + sc];
            }
        }
    }
    Ok(EvidenceGrid::from_log_odds(out, cells)?)
}

/// A log wall cell farther than this from every plan wall (true metres) is not an inlier of the
/// residual.
pub const INLIER_M: f64 = 1.0;
/// Occupancy above which a log cell is a wall for the residual.
pub const WALL_P: f64 = 2.0 / 3.0;

/// Median distance (log cells) from the log's wall cells to the nearest plan boundary under `t` (from
/// the log grid's frame), over the *inliers*; and the share of the log's wall cells near the plan's floor
/// that are inliers. A plan's boundary is every cell that is not floor (walls drawn black, grey or
/// antialiased, and the outside alike); a log wall cell counts when it lands within [`INLIER_M`] of the
/// plan's floor (farther is outside the plan's extent), and is an inlier within [`INLIER_M`] of the
/// boundary (furniture and clutter, which no plan draws, lie farther inside).
pub fn residual(log: &EvidenceGrid, plan: &EvidenceGrid, t: &PlanTransform) -> (f64, f64) {
    let pg = *plan.geometry();
    let pp = plan.probabilities();
    let (lo, _) = placelib::LPS_THRESHOLDS;
    let floor: Vec<bool> = pp.iter().map(|&v| v < lo).collect();
    let to_boundary = distance_to(&floor.iter().map(|f| !f).collect::<Vec<_>>(), pg.rows, pg.cols);
    let to_floor = distance_to(&floor, pg.rows, pg.cols);
    let lg = *log.geometry();
    let lp = log.probabilities();
    // Plan cells to true metres: plan metres over the scale are log metres.
    let metres = pg.cell_size_m / t.scale;
    let mut d = Vec::new();
    let mut near = 0usize;
    for r in 0..lg.rows {
        for c in 0..lg.cols {
            if lp[r * lg.cols + c] <= WALL_P {
                continue;
            }
            if let Some((pr, pc)) = pg.cell_at(t.apply(lg.cell_center(r, c))) {
                let i = pr * pg.cols + pc;
                if to_floor[i] * metres <= INLIER_M {
                    near += 1;
                    if to_boundary[i] * metres <= INLIER_M {
                        d.push(to_boundary[i] * metres / lg.cell_size_m);
                    }
                }
            }
        }
    }
    if d.is_empty() {
        return (f64::INFINITY, 0.0);
    }
    let n = d.len();
    d.sort_by(f64::total_cmp);
    let median = if n % 2 == 1 { d[n / 2] } else { 0.5 * (d[n / 2 - 1] + d[n / 2]) };
    (median, n as f64 / near as f64)
}

/// Distance in cells from every cell to the nearest cell of `mask` (two-pass chamfer with weights 1 and
/// sqrt 2; infinite when the mask is empty).
pub fn distance_to(mask: &[bool], rows: usize, cols: usize) -> Vec<f64> {
    let mut d: Vec<f64> = mask.iter().map(|&m| if m { 0.0 } else { f64::INFINITY }).collect();
    let s2 = std::f64::consts::SQRT_2;
    for r in 0..rows {
        for c in 0..cols {
            let mut v = d[r * cols + c];
            if c > 0 {
                v = v.min(d[r * cols + c - 1] + 1.0);
            }
            if r > 0 {
                v = v.min(d[(r - 1) * cols + c] + 1.0);
                if c > 0 {
                    v = v.min(d[(r - 1) * cols + c - 1] + s2);
                }
                if c + 1 < cols {
                    v = v.min(d[(r - 1) * cols + c + 1] + s2);
                }
            }
            d[r * cols + c] = v;
        }
    }
    for r in (0..rows).rev() {
        for c in (0..cols).rev() {
            let mut v = d[r * cols + c];
            if c + 1 < cols {
                v = v.min(d[r * cols + c + 1] + 1.0);
            }
            if r + 1 < rows {
                v = v.min(d[(r + 1) * cols + c] + 1.0);
                if c + 1 < cols {
                    v = v.min(d[(r + 1) * cols + c + 1] + s2);
                }
                if c > 0 {
                    v = v.min(d[(r + 1) * cols + c - 1] + s2);
                }
            }
            d[r * cols + c] = v;
        }
    }
    d
}

/// A raster plan as an evidence grid on its own lattice: walls occupied, free floor free, unknown and
/// outside cells unknown (log-odds +-[`PLAN_LOG_ODDS`]).
pub fn plan_grid(map: &sonar_sim::world::RasterMap) -> Result<EvidenceGrid> {
    let (w, h) = map.size();
    evgrid::check_dims(h as u64, w as u64)?;
    let o = map.origin();
    let g = GridGeometry { rows: h, cols: w, cell_size_m: map.resolution_m(), origin_m: [o.x, o.y] };
    let mut cells = vec![0.0f32; w * h];
    for (iy, row) in cells.chunks_mut(w).enumerate() {
        for (ix, v) in row.iter_mut().enumerate() {
            *v = match map.cell(ix as i64, iy as i64) {
                Some(true) => PLAN_LOG_ODDS,
                Some(false) => -PLAN_LOG_ODDS,
                None => 0.0,
            };
        }
    }
    Ok(EvidenceGrid::from_log_odds(g, cells)?)
}
