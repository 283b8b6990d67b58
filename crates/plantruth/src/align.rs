// One file: the coarse-to-fine search, the scores that decide whether to trust it (walls, free space,
// margin, residual) and the transform are one method; a fifth of it is its documentation.
//! Aligning a whole log's evidence grid to a building plan: the transform that puts the robot's map
//! frame on the plan, found with the project's own registration, and the scores that say whether to
//! trust it.
//!
//! Method. The plan is an evidence grid too ([`plan_grid`]: walls occupied, free floor free, outside
//! unknown; the search takes its unknown cells as occupied). The log's grid is turned (over the full
//! circle), optionally mirrored (a plan image stored with its rows upside down, as image libraries do,
//! is the log's mirror image) and optionally scaled (a plan whose stated metres per pixel is not its true
//! scale), resampled on the plan's lattice, and registered against the plan over every translation with
//! the LPS metric (the paper's score: known cells that agree minus cells that disagree, only where both
//! grids know the cell). The search is coarse to fine: every angle and scale at
//! [`AlignConfig::coarse_cell_m`], then the best pose and its rivals again at half and a quarter of that
//! cell with finer steps around them, each within a short distance of where it was
//! ([`refine_shift_m`]), so that a rival stays a rival.
//!
//! [`align_from`] starts from a search, from a guess (a transform the user measured roughly: only poses
//! near it are the answer) or from a given transform (scored as it is); all three are scored alike.
//!
//! Trust ([`Alignment::doubts`]) rests on scores of the answer's pose, each against the plan as drawn
//! ([`evidence`]):
//! - *walls*: the share of the log's wall cells within [`WALL_TOLERANCE_M`] of a wall the plan draws
//!   (a wall landing on the floor, outside the building or off the plan is a miss): small on a wrong
//!   building, however open its plan;
//! - *free*: the share of the log's free cells on the plan's floor (or by its walls): a log spread
//!   outside the building or across its walls is small here;
//! - *margin*: one minus the ratio of the best LPS score of a clearly different pose (turned by more
//!   than [`DISTINCT_ANGLE_DEG`], or the other handedness, or more than [`DISTINCT_SHIFT_M`] away) to the
//!   answer's, both at the finest level, refined alike: small on a nearly symmetric building even when
//!   the pose is right;
//! - *residual*: the median distance, in log cells, from the log's wall cells to the nearest drawn plan
//!   wall, over those within [`INLIER_M`] of one (the outside of the building is no wall).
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
//! assert!(found.evidence.walls > 0.9 && found.evidence.free > 0.9, "{:?}", found.evidence);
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
use std::sync::atomic::{AtomicUsize, Ordering};

/// Poses turned by more than this (degrees) from the best count as different for the margin.
pub const DISTINCT_ANGLE_DEG: f64 = 10.0;
/// Poses more than this far (metres, plan frame) from the best count as different for the margin.
pub const DISTINCT_SHIFT_M: f64 = 2.0;
/// A log wall cell this close (true metres) to a wall the plan draws agrees with it: the finest level's
/// cell (0.1 m) and a drawn wall's half thickness, with room for a plan drawn a little off.
pub const WALL_TOLERANCE_M: f64 = 0.3;
/// A guess is refined over turns of up to this (degrees) ...
pub const GUESS_TURN_DEG: f64 = 10.0;
/// ... shifts of up to this (metres, plan frame) ...
pub const GUESS_SHIFT_M: f64 = 3.0;
/// ... and scales within this share of the guessed one.
pub const GUESS_SCALE: f64 = 0.06;
/// Log-odds magnitude of a plan cell made into an evidence grid (a probability of 0.98).
pub const PLAN_LOG_ODDS: f32 = 4.0;
// The thresholds of the acceptance set (docs/alignment.md: the two shared real logs and twelve logs
// simulated in the four shared plans drawn with their furniture, each against every plan, 56 pairs).
// The right pairs of real logs are the hard ones (clutter no plan draws): walls 0.46-0.57, plan walls
// 0.78-0.82, free 0.87-0.99, residual 2.1-2.3 cells; simulated right pairs score walls 0.85, plan walls
// 0.94 and free 0.93 or better. Wrong pairs reach walls 0.57, free 0.91 and plan walls 0.71.
/// Least [`Evidence::walls`] for `placelearn align` to trust an alignment: a floor well below the real
/// logs' right pairs (0.46 and 0.57), for logs far more cluttered than their plan.
pub const MIN_WALLS: f64 = 0.35;
/// Least [`Evidence::plan_walls`] for `placelearn align` to trust an alignment: between the best wrong
/// pair (0.71) and the worst right pair (0.78); the narrowest gap of the set.
pub const MIN_PLAN_WALLS: f64 = 0.72;
/// Least [`Evidence::free`] for `placelearn align` to trust an alignment: the right pairs score 0.87 or
/// more (a real log's long rays through doors and windows reach past the plan).
pub const MIN_FREE: f64 = 0.85;
/// Least margin for `placelearn align` to trust an alignment (the real right pairs: 0.034 and 0.129; a
/// nearly symmetric building scores little even when right).
pub const MIN_MARGIN: f64 = 0.02;
/// Largest residual (log cells) for `placelearn align` to trust an alignment: a sanity bound (right
/// pairs 0.0-2.4), not a discriminator.
pub const MAX_RESIDUAL_CELLS: f64 = 4.0;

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
    /// How the plan as drawn explains the log under it (the trust scores but the margin).
    pub evidence: Evidence,
    /// LPS score at the finest level.
    pub score: f64,
    /// Best coarse score (of every pose searched).
    pub coarse_score: f64,
    /// Best score of a clearly different pose at the finest level, refined like the answer (0 when no
    /// such pose scores above 0).
    pub runner_up_score: f64,
    /// `1 - runner_up / score`, in 0..1 (0 when the runner-up scores as well or better).
    pub margin: f64,
    /// The runner-up's pose (`None` when no clearly different pose scores above 0).
    pub runner_up: Option<PlanTransform>,
    /// Registrations done.
    pub registrations: usize,
}

/// How well the plan, as drawn, explains a log under one transform ([`evidence`]).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Evidence {
    /// Share of the log's wall cells within [`WALL_TOLERANCE_M`] of a drawn plan wall (a wall on the
    /// floor, outside the building or off the plan is a miss).
    pub walls: f64,
    /// Share of the plan's walls the log saw (drawn wall cells within [`SEEN_M`] of the log's free
    /// space) that have a log wall within [`WALL_TOLERANCE_M`]: clutter in the log does not lower it.
    pub plan_walls: f64,
    /// Share of the log's free cells on the plan's floor or within [`WALL_TOLERANCE_M`] of a drawn wall
    /// (free space outside the building, off the plan or across a wall is a miss).
    pub free: f64,
    /// Median distance from the log's wall cells to the nearest drawn plan wall, log cells, over those
    /// within [`INLIER_M`] of one (infinite when none is).
    pub residual_cells: f64,
    /// Share of the log's wall cells within [`INLIER_M`] of a drawn plan wall.
    pub inlier_share: f64,
}

/// Least scores for trusting an alignment ([`Alignment::doubts`]).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Trust {
    /// Least [`Evidence::walls`].
    pub min_walls: f64,
    /// Least [`Evidence::plan_walls`].
    pub min_plan_walls: f64,
    /// Least [`Evidence::free`].
    pub min_free: f64,
    /// Least [`Alignment::margin`].
    pub min_margin: f64,
    /// Largest [`Evidence::residual_cells`].
    pub max_residual_cells: f64,
}

impl Default for Trust {
    fn default() -> Self {
        Self {
            min_walls: MIN_WALLS,
            min_plan_walls: MIN_PLAN_WALLS,
            min_free: MIN_FREE,
            min_margin: MIN_MARGIN,
            max_residual_cells: MAX_RESIDUAL_CELLS,
        }
    }
}

impl Alignment {
    /// Why this alignment is not to be trusted under `trust`, one reason each (empty: trusted).
    pub fn doubts(&self, trust: &Trust) -> Vec<String> {
        let e = &self.evidence;
        let checks = [
            (
                below(e.walls, trust.min_walls),
                format!(
                    "walls {:.3} below {} (few of the log's walls lie on the plan's: a wrong building, pose or scale?)",
                    e.walls, trust.min_walls
                ),
            ),
            (
                below(e.plan_walls, trust.min_plan_walls),
                format!(
                    "plan walls {:.3} below {} (the log misses walls the plan draws where it saw floor up to them)",
                    e.plan_walls, trust.min_plan_walls
                ),
            ),
            (
                below(e.free, trust.min_free),
                format!(
                    "free {:.3} below {} (the log's free space crosses the plan's walls or leaves the building)",
                    e.free, trust.min_free
                ),
            ),
            (
                below(self.margin, trust.min_margin),
                format!("margin {:.3} below {} (another pose scores almost as well)", self.margin, trust.min_margin),
            ),
            (
                below(-e.residual_cells, -trust.max_residual_cells),
                format!("residual {:.2} cells above {}", e.residual_cells, trust.max_residual_cells),
            ),
        ];
        checks.into_iter().filter(|(failed, _)| *failed).map(|(_, why)| why).collect()
    }
}

/// A number for a message: two decimals, or three significant digits when large.
fn short(v: f64) -> String {
    if v.abs() < 1e6 {
        format!("{v:.2}")
    } else {
        format!("{v:.2e}")
    }
}

/// Whether `v` falls short of `least` (a NaN always does).
fn below(v: f64, least: f64) -> bool {
    v.is_nan() || v < least
}

/// Where [`align_from`] starts.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Start {
    /// Every angle, scale and handedness of the [`AlignConfig`], over the whole plan.
    Search,
    /// Near this transform (from the log grid's frame): the answer is the best pose of its handedness
    /// turned by at most [`GUESS_TURN_DEG`], shifted by at most [`GUESS_SHIFT_M`] and scaled by at most
    /// [`GUESS_SCALE`], refined as a searched one.
    Guess(PlanTransform),
    /// This transform as it is (from the log grid's frame), scored at the finest level.
    Given(PlanTransform),
}

#[derive(Debug, Clone, Copy)]
struct Pose {
    scale: f64,
    angle: f64,
    mirrored: bool,
    score: f64,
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

/// How far (metres) a pose may move when it is refined at a level of `cell_m` cells: two and a half
/// cells of the level before (the coarse pose's rounding and the drift a finer turn asks of it).
pub fn refine_shift_m(cell_m: f64) -> f64 {
    2.5 * cell_m
}

/// Registrations [`align_from`] does at least for `cfg` (the coarse search and the refinement of
/// `cfg.candidates` poses; a rival that collapses onto the answer adds some).
pub fn planned_registrations(cfg: &AlignConfig) -> usize {
    let steps = (360.0 / cfg.coarse_step_deg).round().max(1.0) as usize;
    let coarse = steps * cfg.scales.values().len() * if cfg.mirror { 2 } else { 1 };
    let fixed = cfg.scales.min == cfg.scales.max;
    // Each finer level tries 9 angles (and 9 scales) about each pose.
    let local = if fixed { 9 } else { 81 };
    coarse + 2 * local * cfg.candidates.max(2)
}

/// Finds the transform that puts `log` (a whole log's grid, its own frame) on `plan` (the plan as an
/// evidence grid, plan frame): [`align_from`] with a search and no progress.
pub fn align(log: &EvidenceGrid, plan: &EvidenceGrid, cfg: &AlignConfig) -> Result<Alignment> {
    align_from(log, plan, cfg, Start::Search, &|_| {})
}

/// [`align`] from `start`; `progress` is told how many registrations are done (of about
/// [`planned_registrations`]) as they finish.
pub fn align_from(
    log: &EvidenceGrid,
    plan: &EvidenceGrid,
    cfg: &AlignConfig,
    start: Start,
    progress: &(dyn Fn(usize) + Sync),
) -> Result<Alignment> {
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
    let mut range = (cfg.scales.min, cfg.scales.max);
    if let Start::Guess(t) | Start::Given(t) = start {
        t.validate()?;
        let g = plan.geometry();
        let (x, y) = (t.translation_m[0], t.translation_m[1]);
        if g.cell_at(Vec2::new(x, y)).is_none() {
            return Err(invalid(
                "transform",
                format!("translation ({}, {}) m", short(x), short(y)),
                format!(
                    "puts the log's start outside the plan ({:.1} to {:.1} m by {:.1} to {:.1} m)",
                    g.origin_m[0],
                    g.origin_m[0] + g.cols as f64 * g.cell_size_m,
                    g.origin_m[1],
                    g.origin_m[1] + g.rows as f64 * g.cell_size_m
                ),
            ));
        }
        let (lo, hi) = (t.scale * (1.0 - GUESS_SCALE), t.scale * (1.0 + GUESS_SCALE));
        if hi / range.0.min(lo) > 8.0 || range.1.max(hi) / lo > 8.0 {
            return Err(invalid(
                "scale",
                t.scale,
                format!("too far from the searched {} to {}", cfg.scales.min, cfg.scales.max),
            ));
        }
        range = (range.0.min(lo), range.1.max(hi));
    }
    let done = AtomicUsize::new(0);
    let tick = |n: usize| progress(done.fetch_add(n, Ordering::Relaxed) + n);
    // Coarse: every angle, scale and handedness, over every translation.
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
    // A guessed or given transform's rivals include every turn at its scale and handedness.
    if let Start::Guess(t) | Start::Given(t) = start {
        if !(mirrors.contains(&t.mirrored) && scales.contains(&t.scale)) {
            combos.extend(angles.iter().map(|&a| (t.scale, a, t.mirrored)));
        }
    }
    let walled = walled(plan)?;
    let coarse_level = Level::new(log, &walled, cfg.coarse_cell_m, range)?;
    let mut coarse: Vec<Pose> = combos
        .par_iter()
        .map(|&(s, a, m)| {
            let p = coarse_level.score(s, a, m, Area::Whole);
            tick(1);
            p
        })
        .collect::<Result<Vec<_>>>()?;
    coarse.sort_by(|a, b| b.score.total_cmp(&a.score));
    let coarse_score = coarse[0].score;
    let levels = [
        Level::new(log, &walled, cfg.coarse_cell_m / 2.0, range)?,
        Level::new(log, &walled, cfg.coarse_cell_m / 4.0, range)?,
    ];
    let refine = |seed: Pose| -> Result<Pose> { refine(seed, &levels, cfg, &tick) };
    // The answer's pose at the finest level.
    let answer = match start {
        Start::Search => refine(coarse[0])?,
        Start::Guess(t) => {
            let step = cfg.coarse_step_deg;
            let turns = (GUESS_TURN_DEG / step).floor() as i64;
            let local: Vec<(f64, f64)> = guess_scales(t.scale, cfg)
                .into_iter()
                .flat_map(|s| {
                    (-turns..=turns)
                        .map(move |k| (s, wrap_angle(t.rotation_rad + (k as f64 * step).to_radians())))
                })
                .collect();
            let around = Area::Around(t.translation_m, GUESS_SHIFT_M);
            let mut near: Vec<Pose> = local
                .par_iter()
                .map(|&(s, a)| coarse_level.score(s, a, t.mirrored, around))
                .collect::<Result<Vec<_>>>()?;
            tick(near.len());
            near.sort_by(|a, b| b.score.total_cmp(&a.score));
            refine(near[0])?
        }
        Start::Given(t) => {
            tick(1);
            // Scored on the finest lattice, kept as given.
            let p = levels[1].score(t.scale, t.rotation_rad, t.mirrored, Area::Exact(t.translation_m))?;
            Pose { offset: t.translation_m, ..p }
        }
    };
    // Its rivals: the best coarse poses clearly different from it and from each other, refined alike;
    // one that drifts onto the answer is no rival, and the next coarse pose is tried instead.
    let wanted = cfg.candidates.max(2) - 1;
    let mut rivals: Vec<Pose> = Vec::new();
    let mut tried: Vec<Pose> = Vec::new();
    for p in &coarse {
        if rivals.len() >= wanted || tried.len() >= 4 * wanted {
            break;
        }
        if !p.distinct(&answer) || !tried.iter().all(|s| s.distinct(p)) {
            continue;
        }
        tried.push(*p);
        let r = refine(*p)?;
        if r.distinct(&answer) {
            rivals.push(r);
        }
    }
    let mut answer = answer;
    // A searched answer is the best pose found, which may be a refined rival.
    if start == Start::Search {
        if let Some(i) = (0..rivals.len()).max_by(|&a, &b| rivals[a].score.total_cmp(&rivals[b].score)) {
            if rivals[i].score > answer.score {
                std::mem::swap(&mut answer, &mut rivals[i]);
                rivals.retain(|r| r.distinct(&answer));
            }
        }
    }
    let second = rivals.iter().filter(|r| r.score > 0.0).max_by(|a, b| a.score.total_cmp(&b.score)).copied();
    let runner_up_score = second.map_or(0.0, |p| p.score);
    let margin =
        if answer.score > 0.0 { (1.0 - runner_up_score / answer.score).clamp(0.0, 1.0) } else { 0.0 };
    let plan_from_log = answer.transform();
    let to_wall = distance_to(&drawn_walls(plan), plan.rows(), plan.cols());
    let evidence = evidence_with(log, plan, &to_wall, &plan_from_log);
    Ok(Alignment {
        plan_from_log,
        evidence,
        score: answer.score,
        coarse_score,
        runner_up_score,
        margin,
        runner_up: second.map(|p| p.transform()),
        registrations: done.load(Ordering::Relaxed),
    })
}

/// Scales tried about a guessed one at the coarse level: the guess, and steps of the configured
/// relative step within [`GUESS_SCALE`] when the configuration searches scales.
fn guess_scales(scale: f64, cfg: &AlignConfig) -> Vec<f64> {
    if cfg.scales.min == cfg.scales.max {
        return vec![scale];
    }
    let n = (GUESS_SCALE / cfg.scales.step).floor() as i64;
    (-n..=n).map(|k| scale * (1.0 + k as f64 * cfg.scales.step)).collect()
}

/// `seed` refined at the two finer levels: finer turns (and scales) about it, each within
/// [`refine_shift_m`] of where it was.
fn refine(seed: Pose, levels: &[Level; 2], cfg: &AlignConfig, tick: &(dyn Fn(usize) + Sync)) -> Result<Pose> {
    let mut angle_step = cfg.coarse_step_deg.to_radians();
    let mut scale_step = cfg.scales.step;
    let fixed_scale = cfg.scales.min == cfg.scales.max;
    let mut seed = seed;
    let mut previous_cell = cfg.coarse_cell_m;
    for level in levels {
        let (a_half, s_half) = (angle_step, scale_step);
        angle_step /= 4.0;
        scale_step /= 4.0;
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
        let around = Area::Around(seed.offset, refine_shift_m(previous_cell));
        let mut poses: Vec<Pose> = local
            .par_iter()
            .map(|&(s, a)| {
                let scale = if fixed_scale { seed.scale } else { seed.scale * s };
                level.score(scale, wrap_angle(seed.angle + a), seed.mirrored, around)
            })
            .collect::<Result<Vec<_>>>()?;
        tick(poses.len());
        poses.sort_by(|a, b| b.score.total_cmp(&a.score));
        seed = poses[0];
        previous_cell = level.cell;
    }
    Ok(seed)
}

/// The plan as the search scores against it: its unknown cells (outside the building) occupied. A robot
/// sees no floor beyond the building's walls, and an unknown outside would let a log scaled too large
/// spread its floor there at no cost.
fn walled(plan: &EvidenceGrid) -> Result<EvidenceGrid> {
    let cells = plan.log_odds_cells().iter().map(|&v| if v == 0.0 { PLAN_LOG_ODDS } else { v }).collect();
    Ok(EvidenceGrid::from_log_odds(*plan.geometry(), cells)?)
}

/// Which translations a pose is scored over.
#[derive(Debug, Clone, Copy)]
enum Area {
    /// Every translation over the plan.
    Whole,
    /// Translations within about this many metres of this one (the plan cut to the log's footprint
    /// there and as much around).
    Around([f64; 2], f64),
    /// This translation alone.
    Exact([f64; 2]),
}

/// One level of the search: the plan pooled to `cell` (and prepared once for searches over the whole
/// plan, its spectra cached per FFT shape), and the log pooled to about the cell in log metres, once for
/// each pooling factor the scales need.
struct Level {
    plan: EvidenceGrid,
    prepared: PreparedGrid,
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
        let cell = plan.cell_size_m();
        Ok(Self { prepared: PreparedGrid::new(plan.clone()), plan, cell, logs, log_cell: log.cell_size_m() })
    }

    fn score(&self, scale: f64, angle: f64, mirrored: bool, area: Area) -> Result<Pose> {
        let t = PlanTransform { scale, rotation_rad: angle, mirrored, translation_m: [0.0, 0.0] };
        let k = ((self.cell / scale / self.log_cell).round() as usize).max(1);
        let src = self
            .logs
            .iter()
            .find(|(f, _)| *f == k)
            .map(|(_, g)| g)
            .ok_or_else(|| invalid("scale", scale, "outside the searched range"))?;
        let q = transformed(src, &t, self.cell)?;
        let pose = |score: f64, offset: [f64; 2]| Pose { scale, angle, mirrored, score, offset };
        let options = SearchOptions::default();
        match area {
            Area::Whole => {
                let r = register_pair(&Query::new(q), &self.prepared, &Metric::LPS, Engine::Fast, &options)?;
                Ok(pose(r.score, r.query_origin_in_stored_m))
            }
            Area::Around(at, radius_m) => {
                // The query grown by `m` unknown cells a side against the plan cut to its footprint
                // grown alike, over shifts of at most `m`: the query never leaves the cut, so every
                // score is the whole plan's.
                let m = (radius_m / self.cell).ceil() as usize;
                let crop = PreparedGrid::new(self.crop(&q, at, m)?);
                let opts = SearchOptions { window: Some(m as u32), ..options };
                let r = register_pair(&Query::new(padded(&q, m)?), &crop, &Metric::LPS, Engine::Fast, &opts)?;
                Ok(pose(r.score, r.query_origin_in_stored_m))
            }
            // The registration's own score at one shift: a cut of the query's size, no shift but 0.
            Area::Exact(at) => self.score(scale, angle, mirrored, Area::Around(at, 0.0)),
        }
    }

    /// The plan cell (row, column) under the query's first cell when its frame's origin is at `at`.
    fn corner(&self, q: &EvidenceGrid, at: [f64; 2]) -> (i64, i64) {
        let (g, o) = (self.plan.origin_m(), q.origin_m());
        (
            ((at[1] + o[1] - g[1]) / self.cell).round() as i64,
            ((at[0] + o[0] - g[0]) / self.cell).round() as i64,
        )
    }

    /// The plan cut to the query's footprint with its origin at `at`, grown by `m` cells each way
    /// (unknown where that leaves the plan).
    fn crop(&self, q: &EvidenceGrid, at: [f64; 2], m: usize) -> Result<EvidenceGrid> {
        let g = *self.plan.geometry();
        let (r0, c0) = self.corner(q, at);
        let (ra, ca) = (r0 - m as i64, c0 - m as i64);
        let (rows, cols) = (q.rows() + 2 * m, q.cols() + 2 * m);
        evgrid::check_dims(rows as u64, cols as u64)?;
        let src = self.plan.log_odds_cells();
        let mut cells = vec![0.0f32; rows * cols];
        for (r, row) in cells.chunks_mut(cols).enumerate() {
            let pr = ra + r as i64;
            if pr < 0 || pr >= g.rows as i64 {
                continue;
            }
            for (c, v) in row.iter_mut().enumerate() {
                let pc = ca + c as i64;
                if pc >= 0 && pc < g.cols as i64 {
                    *v = src[pr as usize * g.cols + pc as usize];
                }
            }
        }
        let origin_m = [g.origin_m[0] + ca as f64 * self.cell, g.origin_m[1] + ra as f64 * self.cell];
        Ok(EvidenceGrid::from_log_odds(GridGeometry { rows, cols, cell_size_m: self.cell, origin_m }, cells)?)
    }
}

/// `grid` grown by `m` unknown cells on every side (the same frame).
fn padded(grid: &EvidenceGrid, m: usize) -> Result<EvidenceGrid> {
    let g = *grid.geometry();
    let (rows, cols) = (g.rows + 2 * m, g.cols + 2 * m);
    evgrid::check_dims(rows as u64, cols as u64)?;
    let src = grid.log_odds_cells();
    let mut cells = vec![0.0f32; rows * cols];
    for r in 0..g.rows {
        cells[(r + m) * cols + m..(r + m) * cols + m + g.cols]
            .copy_from_slice(&src[r * g.cols..(r + 1) * g.cols]);
    }
    let origin_m = [g.origin_m[0] - m as f64 * g.cell_size_m, g.origin_m[1] - m as f64 * g.cell_size_m];
    Ok(EvidenceGrid::from_log_odds(GridGeometry { rows, cols, cell_size_m: g.cell_size_m, origin_m }, cells)?)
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

/// A log wall cell farther than this from every drawn plan wall (true metres) is not an inlier of the
/// residual.
pub const INLIER_M: f64 = 1.0;
/// A plan wall this close (true metres) to the log's free space was in the log's sight.
pub const SEEN_M: f64 = 0.2;
/// Occupancy above which a log cell is a wall for the scores.
pub const WALL_P: f64 = 2.0 / 3.0;
/// Occupancy below which a log cell is free for the scores.
pub const FREE_P: f64 = 1.0 / 3.0;

/// The walls a plan draws: its occupied cells, and its other cells that touch the floor (walls drawn
/// grey are unknown to the map's thresholds, but the floor's edge is a wall's face all the same). The
/// outside of the building, away from the floor, is no wall.
pub fn drawn_walls(plan: &EvidenceGrid) -> Vec<bool> {
    let g = *plan.geometry();
    let v = plan.log_odds_cells();
    let floor = |r: usize, c: usize| v[r * g.cols + c] < 0.0;
    let mut walls = vec![false; g.rows * g.cols];
    for r in 0..g.rows {
        for c in 0..g.cols {
            let i = r * g.cols + c;
            walls[i] = v[i] > 0.0
                || (!floor(r, c)
                    && (r.saturating_sub(1)..(r + 2).min(g.rows))
                        .any(|rr| (c.saturating_sub(1)..(c + 2).min(g.cols)).any(|cc| floor(rr, cc))));
        }
    }
    walls
}

/// How the plan as drawn explains `log` under `t` (from the log grid's frame): each of the log's wall
/// and free cells looked up on the plan (floor: cells with negative log-odds; walls: [`drawn_walls`]).
/// See [`Evidence`].
pub fn evidence(log: &EvidenceGrid, plan: &EvidenceGrid, t: &PlanTransform) -> Evidence {
    let to_wall = distance_to(&drawn_walls(plan), plan.rows(), plan.cols());
    evidence_with(log, plan, &to_wall, t)
}

/// [`evidence`] with the distance (plan cells) from every plan cell to the nearest drawn wall.
fn evidence_with(log: &EvidenceGrid, plan: &EvidenceGrid, to_wall: &[f64], t: &PlanTransform) -> Evidence {
    let pg = *plan.geometry();
    let pv = plan.log_odds_cells();
    let lg = *log.geometry();
    let lp = log.probabilities();
    // Plan cells to true metres: plan metres over the scale are log metres.
    let metres = pg.cell_size_m / t.scale;
    let (mut walls, mut wall_hits, mut free, mut free_hits) = (0usize, 0usize, 0usize, 0usize);
    let mut d = Vec::new();
    for r in 0..lg.rows {
        for c in 0..lg.cols {
            let p = lp[r * lg.cols + c];
            let is_wall = p > WALL_P;
            if !is_wall && p >= FREE_P {
                continue;
            }
            let at = pg.cell_at(t.apply(lg.cell_center(r, c))).map(|(pr, pc)| pr * pg.cols + pc);
            let near_wall = at.map(|i| to_wall[i] * metres);
            if is_wall {
                walls += 1;
                if let Some(m) = near_wall.filter(|&m| m <= INLIER_M) {
                    d.push(m / lg.cell_size_m);
                    wall_hits += usize::from(m <= WALL_TOLERANCE_M);
                }
            } else {
                free += 1;
                let on_floor = at.is_some_and(|i| pv[i] < 0.0);
                free_hits += usize::from(on_floor || near_wall.is_some_and(|m| m <= WALL_TOLERANCE_M));
            }
        }
    }
    // The plan's side: its walls where the log saw floor up to them, and how many of those the log
    // has a wall by. The log's cells drawn on the plan's lattice (a log cell covers a few plan cells).
    let (mut log_walls, mut log_free) = (vec![false; pg.rows * pg.cols], vec![false; pg.rows * pg.cols]);
    let spread = ((lg.cell_size_m * t.scale / pg.cell_size_m / 2.0).ceil() as i64).max(0);
    for r in 0..lg.rows {
        for c in 0..lg.cols {
            let p = lp[r * lg.cols + c];
            let mask = if p > WALL_P {
                &mut log_walls
            } else if p < FREE_P {
                &mut log_free
            } else {
                continue;
            };
            if let Some((pr, pc)) = pg.cell_at(t.apply(lg.cell_center(r, c))) {
                for rr in (pr as i64 - spread).max(0)..=(pr as i64 + spread).min(pg.rows as i64 - 1) {
                    for cc in (pc as i64 - spread).max(0)..=(pc as i64 + spread).min(pg.cols as i64 - 1) {
                        mask[rr as usize * pg.cols + cc as usize] = true;
                    }
                }
            }
        }
    }
    let to_log_wall = distance_to(&log_walls, pg.rows, pg.cols);
    let to_log_free = distance_to(&log_free, pg.rows, pg.cols);
    let (mut seen, mut explained) = (0usize, 0usize);
    for i in 0..pg.rows * pg.cols {
        if to_wall[i] == 0.0 && to_log_free[i] * metres <= SEEN_M {
            seen += 1;
            explained += usize::from(to_log_wall[i] * metres <= WALL_TOLERANCE_M);
        }
    }
    let share = |a: usize, b: usize| if b == 0 { 0.0 } else { a as f64 / b as f64 };
    let n = d.len();
    d.sort_by(f64::total_cmp);
    let residual_cells = match n {
        0 => f64::INFINITY,
        _ if n % 2 == 1 => d[n / 2],
        _ => 0.5 * (d[n / 2 - 1] + d[n / 2]),
    };
    Evidence {
        walls: share(wall_hits, walls),
        free: share(free_hits, free),
        plan_walls: share(explained, seen),
        residual_cells,
        inlier_share: share(n, walls),
    }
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
