//! Inverse sensor models: what one range reading says about the cells around the sensor.
//!
//! A model is apart from the grid (as Cartographer's range-data inserter is): it emits log-odds evidence
//! for cells, and the grid builder accumulates it.
//!
//! - [`SonarConeModel`], after Elfes (1989) and Moravec & Blackwell (1992): inside the cone, cells nearer
//!   than the reading minus a tolerance get *free* evidence, the arc within the tolerance of the reading
//!   gets *occupied* evidence, both weighted by the angular falloff `w = 1 - (theta / halfcone)^2`;
//!   the cell's probability is `0.5 + (peak - 0.5) w`. Cells behind the arc get nothing. A max-range reading
//!   gives no occupied arc, and free evidence only when asked.
//! - [`LaserBeamModel`]: a narrow beam: free in every cell the ray crosses before its end, occupied in the
//!   end cell.

use crate::error::{invalid, Result};
use crate::grid::GridGeometry;
use crate::prob::{LogOdds, Probability};
use sensorlog::Vec2;
use serde::{Deserialize, Serialize};

/// One beam in the grid's frame.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Beam {
    /// Sensor position, metres.
    pub origin: Vec2,
    /// Beam axis, radians.
    pub heading_rad: f64,
    /// Measured range, metres.
    pub range_m: f64,
    /// Half of the beam's angular width, radians.
    pub half_width_rad: f64,
    /// Whether the reading is max range (no echo).
    pub max_range: bool,
}

/// What one reading says about cells.
pub trait InverseSensorModel: Send + Sync + std::fmt::Debug {
    /// Farthest distance from the sensor at which this beam can add evidence, metres (0: none).
    fn reach_m(&self, beam: &Beam) -> f64;
    /// Calls `emit(row, col, evidence)` at most once per cell the beam tells about.
    fn evidence(&self, beam: &Beam, grid: &GridGeometry, emit: &mut dyn FnMut(usize, usize, LogOdds));
}

fn check_peak(name: &'static str, p: f64, above_half: bool) -> Result<()> {
    let ok = p.is_finite() && p > 0.0 && p < 1.0 && (p > 0.5) == above_half && p != 0.5;
    if ok {
        Ok(())
    } else {
        let side = if above_half { "above 0.5 and below 1" } else { "above 0 and below 0.5" };
        Err(invalid(name, p, format!("must be {side}")))
    }
}

/// Table size of the angular falloff lookup.
const TABLE: usize = 1024;

/// Falloff lookup tables for one halfcone: evidence indexed by `t = tan(theta)` over `[0, tan(halfcone)]`.
#[derive(Debug, Clone)]
struct Tables {
    half: f64,
    t_max: f64,
    free: Vec<f32>,
    occ: Vec<f32>,
}

/// The sonar cone model (see the module docs). Defaults: occupied peak 0.7, free peak 0.4, arc tolerance
/// 0.075 m, no free evidence from max-range readings. The angular falloff is looked up in a table of 1025
/// steps of `tan(theta)`, built on first use for the first halfcone seen.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct SonarConeModel {
    /// Probability at the centre of the occupied arc.
    pub occupied_peak: f64,
    /// Probability on the axis of the free region.
    pub free_peak: f64,
    /// Half-thickness of the occupied arc, metres.
    pub arc_tolerance_m: f64,
    /// Whether max-range readings mark their cone free (out to max range).
    pub free_on_max_range: bool,
    #[serde(skip)]
    tables: std::sync::OnceLock<Tables>,
}

impl PartialEq for SonarConeModel {
    fn eq(&self, o: &Self) -> bool {
        (self.occupied_peak, self.free_peak, self.arc_tolerance_m, self.free_on_max_range)
            == (o.occupied_peak, o.free_peak, o.arc_tolerance_m, o.free_on_max_range)
    }
}

impl Default for SonarConeModel {
    fn default() -> Self {
        Self {
            occupied_peak: 0.7,
            free_peak: 0.4,
            arc_tolerance_m: 0.075,
            free_on_max_range: false,
            tables: Default::default(),
        }
    }
}

impl SonarConeModel {
    /// A model with these parameters, validated.
    pub fn new(
        occupied_peak: f64,
        free_peak: f64,
        arc_tolerance_m: f64,
        free_on_max_range: bool,
    ) -> Result<Self> {
        check_peak("occupied peak", occupied_peak, true)?;
        check_peak("free peak", free_peak, false)?;
        if !arc_tolerance_m.is_finite() || !(0.0..=2.0).contains(&arc_tolerance_m) {
            return Err(invalid("arc tolerance", arc_tolerance_m, "must be 0 to 2 m"));
        }
        Ok(Self { occupied_peak, free_peak, arc_tolerance_m, free_on_max_range, tables: Default::default() })
    }

    /// Evidence at angular weight `w` for a cell at peak probability `peak`.
    fn weighted(peak: f64, w: f64) -> LogOdds {
        Probability::new(0.5 + (peak - 0.5) * w.clamp(0.0, 1.0))
            .map(|p| p.to_log_odds())
            .unwrap_or(LogOdds::ZERO)
    }

    fn tables_for(&self, half: f64) -> Tables {
        let t_max = half.tan();
        let mut free = Vec::with_capacity(TABLE + 1);
        let mut occ = Vec::with_capacity(TABLE + 1);
        for k in 0..=TABLE {
            let theta = (t_max * k as f64 / TABLE as f64).atan();
            let w = 1.0 - (theta / half).powi(2);
            free.push(Self::weighted(self.free_peak, w).0);
            occ.push(Self::weighted(self.occupied_peak, w).0);
        }
        Tables { half, t_max, free, occ }
    }
}

impl InverseSensorModel for SonarConeModel {
    fn reach_m(&self, beam: &Beam) -> f64 {
        if beam.max_range {
            if self.free_on_max_range {
                beam.range_m
            } else {
                0.0
            }
        } else {
            beam.range_m + self.arc_tolerance_m
        }
    }

    fn evidence(&self, beam: &Beam, grid: &GridGeometry, emit: &mut dyn FnMut(usize, usize, LogOdds)) {
        let reach = self.reach_m(beam);
        let half = beam.half_width_rad;
        if reach <= 0.0 || !(half > 0.0 && half < std::f64::consts::FRAC_PI_2) {
            return;
        }
        // Tables depend on the halfcone only; a beam with another halfcone gets its own (slower).
        let cached = self.tables.get_or_init(|| self.tables_for(half));
        let owned;
        let t = if cached.half == half {
            cached
        } else {
            owned = self.tables_for(half);
            &owned
        };
        let (free_t, occ_t, t_max) = (&t.free, &t.occ, t.t_max);
        let axis = Vec2::from_angle(beam.heading_rad);
        let (free_lim, occ_lo) = if beam.max_range {
            (reach, f64::INFINITY)
        } else {
            ((beam.range_m - self.arc_tolerance_m).max(0.0), beam.range_m - self.arc_tolerance_m)
        };
        let (free2, occ_lo2, reach2) = (free_lim * free_lim, occ_lo.max(0.0).powi(2), reach * reach);
        // Bounding box of the sector: the origin, the two edge points and any axis extreme inside the cone.
        let mut pts = vec![beam.origin];
        for a in [-half, half] {
            pts.push(beam.origin + Vec2::from_angle(beam.heading_rad + a) * reach);
        }
        for k in 0..4 {
            let a = k as f64 * std::f64::consts::FRAC_PI_2;
            if sensorlog::wrap_angle(a - beam.heading_rad).abs() <= half {
                pts.push(beam.origin + Vec2::from_angle(a) * reach);
            }
        }
        let cs = grid.cell_size_m;
        let (ox, oy) = (grid.origin_m[0], grid.origin_m[1]);
        let (mut x0, mut y0, mut x1, mut y1) = (f64::MAX, f64::MAX, f64::MIN, f64::MIN);
        for p in &pts {
            x0 = x0.min(p.x);
            x1 = x1.max(p.x);
            y0 = y0.min(p.y);
            y1 = y1.max(p.y);
        }
        let c0 = (((x0 - ox) / cs).floor().max(0.0)) as usize;
        let r0 = (((y0 - oy) / cs).floor().max(0.0)) as usize;
        let c1 = ((((x1 - ox) / cs).floor()) as i64).min(grid.cols as i64 - 1);
        let r1 = ((((y1 - oy) / cs).floor()) as i64).min(grid.rows as i64 - 1);
        if c1 < 0 || r1 < 0 {
            return;
        }
        let scale = TABLE as f64 / t_max;
        for r in r0..=r1 as usize {
            let vy = oy + (r as f64 + 0.5) * cs - beam.origin.y;
            for c in c0..=c1 as usize {
                let vx = ox + (c as f64 + 0.5) * cs - beam.origin.x;
                let d2 = vx * vx + vy * vy;
                if d2 > reach2 {
                    continue;
                }
                let along = vx * axis.x + vy * axis.y;
                if along <= 0.0 {
                    continue;
                }
                let across = (axis.x * vy - axis.y * vx).abs();
                if across > along * t_max {
                    continue;
                }
                let k = ((across / along) * scale).round() as usize;
                if d2 < free2 {
                    emit(r, c, LogOdds(free_t[k.min(TABLE)]));
                } else if d2 >= occ_lo2 {
                    emit(r, c, LogOdds(occ_t[k.min(TABLE)]));
                }
            }
        }
    }
}

/// The narrow laser beam model. Defaults: occupied 0.75 at the end cell, free 0.35 along the ray; max-range
/// beams add nothing unless `free_on_max_range`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct LaserBeamModel {
    /// Probability of the end cell.
    pub occupied: f64,
    /// Probability of the cells the ray crosses.
    pub free: f64,
    /// Whether max-range beams mark their ray free.
    pub free_on_max_range: bool,
}

impl Default for LaserBeamModel {
    fn default() -> Self {
        Self { occupied: 0.75, free: 0.35, free_on_max_range: false }
    }
}

impl LaserBeamModel {
    /// Checks the parameters.
    pub fn validate(&self) -> Result<()> {
        check_peak("laser occupied", self.occupied, true)?;
        check_peak("laser free", self.free, false)
    }
}

impl InverseSensorModel for LaserBeamModel {
    fn reach_m(&self, beam: &Beam) -> f64 {
        if beam.max_range && !self.free_on_max_range {
            0.0
        } else {
            beam.range_m
        }
    }

    fn evidence(&self, beam: &Beam, grid: &GridGeometry, emit: &mut dyn FnMut(usize, usize, LogOdds)) {
        if self.reach_m(beam) <= 0.0 {
            return;
        }
        let free = Probability::new(self.free).map(|p| p.to_log_odds()).unwrap_or(LogOdds::ZERO);
        let occ = Probability::new(self.occupied).map(|p| p.to_log_odds()).unwrap_or(LogOdds::ZERO);
        let end = beam.origin + Vec2::from_angle(beam.heading_rad) * beam.range_m;
        let cs = grid.cell_size_m;
        let to_cell = |p: Vec2| {
            (((p.x - grid.origin_m[0]) / cs).floor() as i64, ((p.y - grid.origin_m[1]) / cs).floor() as i64)
        };
        let (mut cx, mut cy) = to_cell(beam.origin);
        let (ex, ey) = to_cell(end);
        let dir = Vec2::from_angle(beam.heading_rad);
        let step_x: i64 = if dir.x >= 0.0 { 1 } else { -1 };
        let step_y: i64 = if dir.y >= 0.0 { 1 } else { -1 };
        let bx = grid.origin_m[0] + (cx + i64::from(step_x > 0)) as f64 * cs;
        let by = grid.origin_m[1] + (cy + i64::from(step_y > 0)) as f64 * cs;
        let mut t_max_x = if dir.x != 0.0 { (bx - beam.origin.x) / dir.x } else { f64::INFINITY };
        let mut t_max_y = if dir.y != 0.0 { (by - beam.origin.y) / dir.y } else { f64::INFINITY };
        let t_dx = if dir.x != 0.0 { cs / dir.x.abs() } else { f64::INFINITY };
        let t_dy = if dir.y != 0.0 { cs / dir.y.abs() } else { f64::INFINITY };
        let inside =
            |x: i64, y: i64| x >= 0 && y >= 0 && (x as usize) < grid.cols && (y as usize) < grid.rows;
        let max_steps = (grid.rows + grid.cols) * 2 + 4;
        for _ in 0..max_steps {
            if (cx, cy) == (ex, ey) {
                break;
            }
            if inside(cx, cy) {
                emit(cy as usize, cx as usize, free);
            }
            if t_max_x < t_max_y {
                if t_max_x > beam.range_m {
                    break;
                }
                cx += step_x;
                t_max_x += t_dx;
            } else {
                if t_max_y > beam.range_m {
                    break;
                }
                cy += step_y;
                t_max_y += t_dy;
            }
        }
        if inside(ex, ey) {
            emit(ey as usize, ex as usize, if beam.max_range { free } else { occ });
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;
    use std::collections::HashMap;

    fn geo() -> GridGeometry {
        GridGeometry { rows: 100, cols: 100, cell_size_m: 0.1, origin_m: [-5.0, -5.0] }
    }

    fn collect(m: &dyn InverseSensorModel, b: &Beam) -> HashMap<(usize, usize), f64> {
        let mut out = HashMap::new();
        m.evidence(b, &geo(), &mut |r, c, l| {
            assert!(out.insert((r, c), l.to_probability().get()).is_none(), "cell ({r}, {c}) twice");
        });
        out
    }

    fn cell_of(x: f64, y: f64) -> (usize, usize) {
        geo().cell_at(Vec2::new(x, y)).unwrap_or((usize::MAX, usize::MAX))
    }

    #[test]
    fn sonar_single_reading_by_hand() {
        let m = SonarConeModel::default();
        let b = Beam {
            origin: Vec2::new(0.0, 0.0),
            heading_rad: 0.0,
            range_m: 2.0,
            half_width_rad: 12.5f64.to_radians(),
            max_range: false,
        };
        let e = collect(&m, &b);
        // On the axis: free (0.4) before the arc, occupied (0.7) at it, nothing behind.
        let p = |x, y| e.get(&cell_of(x, y)).copied();
        assert!((p(1.05, 0.05).unwrap_or(0.0) - (0.5 - 0.1 * w(0.05f64.atan2(1.05)))).abs() < 1e-3);
        assert!((p(2.05, 0.05).unwrap_or(0.0) - (0.5 + 0.2 * w(0.05f64.atan2(2.05)))).abs() < 1e-3);
        assert_eq!(p(2.35, 0.05), None, "behind the arc");
        assert_eq!(p(-0.55, 0.05), None, "behind the sensor");
        // Half way to the cone edge: w = 1 - 0.5^2 = 0.75, free p = 0.5 - 0.1 * 0.75 = 0.425.
        let th = 6.25f64.to_radians();
        // The cell whose centre sits at angle th: pick the centre nearest (1.5 cos th, 1.5 sin th).
        let (r, c) = cell_of(1.5 * th.cos(), 1.5 * th.sin());
        let ctr = geo().cell_center(r, c);
        let want = 0.5 - 0.1 * w(ctr.y.atan2(ctr.x));
        assert!((e.get(&(r, c)).copied().unwrap_or(0.0) - want).abs() < 1e-3);
        assert!((w(th) - 0.75).abs() < 1e-12);
        // Outside the cone: nothing.
        assert_eq!(p(1.0, 0.5), None);
        // A max-range reading adds nothing by default.
        assert!(collect(&m, &Beam { max_range: true, range_m: 6.477, ..b }).is_empty());
        let lenient = SonarConeModel::new(0.7, 0.4, 0.075, true).unwrap_or_default();
        let e = collect(&lenient, &Beam { max_range: true, range_m: 3.0, ..b });
        assert!(e.values().all(|&p| p < 0.5) && !e.is_empty());
    }

    fn w(theta: f64) -> f64 {
        1.0 - (theta / 12.5f64.to_radians()).powi(2)
    }

    #[test]
    fn laser_single_reading_by_hand() {
        let m = LaserBeamModel::default();
        let b = Beam {
            origin: Vec2::new(0.05, 0.05),
            heading_rad: 0.0,
            range_m: 1.0,
            half_width_rad: 0.001,
            max_range: false,
        };
        let e = collect(&m, &b);
        assert_eq!(e.len(), 11, "10 cells crossed and the end cell");
        for k in 0..10 {
            let p = e.get(&cell_of(0.05 + 0.1 * k as f64, 0.05)).copied();
            assert!((p.unwrap_or(0.0) - 0.35).abs() < 1e-6, "cell {k}: {p:?}");
        }
        assert!((e.get(&cell_of(1.05, 0.05)).copied().unwrap_or(0.0) - 0.75).abs() < 1e-6);
    }

    proptest! {
        #[test]
        fn a_reading_changes_only_cells_inside_its_cone(
            x in -2.0f64..2.0, y in -2.0f64..2.0, h in -3.2f64..3.2, r in 0.15f64..3.0, hw_deg in 2.0f64..40.0
        ) {
            let m = SonarConeModel::default();
            let half = hw_deg.to_radians();
            let b = Beam { origin: Vec2::new(x, y), heading_rad: h, range_m: r, half_width_rad: half, max_range: false };
            let g = geo();
            let mut bad = None;
            m.evidence(&b, &g, &mut |row, col, _| {
                let v = g.cell_center(row, col) - b.origin;
                let ang = sensorlog::wrap_angle(v.y.atan2(v.x) - h).abs();
                if v.norm() > r + m.arc_tolerance_m + 1e-9 || ang > half + 1e-9 {
                    bad = Some((row, col));
                }
            });
            prop_assert!(bad.is_none(), "cell {:?} outside the cone", bad);
        }
    }
}
