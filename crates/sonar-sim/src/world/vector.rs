//! Vector worlds: wall segments, furniture polygons and doors, with a uniform grid for fast ray casts.

use super::{Hit, RayCaster};
use crate::geom::Segment;
use sensorlog::Vec2;
use serde::Serialize;

/// What an obstacle is, for drawing and for doors that open.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
pub enum ObstacleKind {
    /// A wall.
    Wall,
    /// Furniture (a table, a shelf, a desk).
    Furniture,
    /// A door leaf across a doorway: it blocks rays only when closed.
    Door {
        /// Whether the door is open.
        open: bool,
    },
}

/// One obstacle: a polyline (walls, doors) or a closed polygon (furniture).
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Obstacle {
    /// Kind.
    pub kind: ObstacleKind,
    /// Corners, metres.
    pub points: Vec<Vec2>,
    /// Whether the last point connects back to the first.
    pub closed: bool,
}

impl Obstacle {
    /// The segments of this obstacle.
    pub fn segments(&self) -> Vec<Segment> {
        let n = self.points.len();
        let mut v: Vec<Segment> = self.points.windows(2).map(|w| Segment::new(w[0], w[1])).collect();
        if self.closed && n > 2 {
            v.push(Segment::new(self.points[n - 1], self.points[0]));
        }
        v
    }
    /// Whether it blocks rays.
    pub fn blocks(&self) -> bool {
        !matches!(self.kind, ObstacleKind::Door { open: true })
    }
}

/// Cell size of the acceleration grid, metres.
const CELL_M: f64 = 1.0;

/// A vector world: obstacles plus a uniform grid of the blocking segments.
#[derive(Debug, Clone)]
pub struct VectorMap {
    obstacles: Vec<Obstacle>,
    segments: Vec<Segment>,
    normals: Vec<Vec2>,
    lo: Vec2,
    hi: Vec2,
    nx: usize,
    ny: usize,
    cells: Vec<Vec<u32>>,
}

impl VectorMap {
    /// Builds the map from its obstacles.
    pub fn new(obstacles: Vec<Obstacle>) -> Self {
        let segments: Vec<Segment> =
            obstacles.iter().filter(|o| o.blocks()).flat_map(|o| o.segments()).collect();
        let normals = segments.iter().map(|s| s.normal()).collect();
        let mut lo = Vec2::new(f64::INFINITY, f64::INFINITY);
        let mut hi = Vec2::new(f64::NEG_INFINITY, f64::NEG_INFINITY);
        for p in obstacles.iter().flat_map(|o| o.points.iter()) {
            lo = Vec2::new(lo.x.min(p.x), lo.y.min(p.y));
            hi = Vec2::new(hi.x.max(p.x), hi.y.max(p.y));
        }
        if !lo.x.is_finite() {
            lo = Vec2::new(0.0, 0.0);
            hi = Vec2::new(1.0, 1.0);
        }
        lo = lo - Vec2::new(CELL_M, CELL_M);
        hi = hi + Vec2::new(CELL_M, CELL_M);
        let nx = (((hi.x - lo.x) / CELL_M).ceil() as usize).max(1);
        let ny = (((hi.y - lo.y) / CELL_M).ceil() as usize).max(1);
        let mut cells = vec![Vec::new(); nx * ny];
        for (i, s) in segments.iter().enumerate() {
            // Conservative: every cell of the segment's bounding box that the segment passes near.
            let (x0, x1) = (s.a.x.min(s.b.x), s.a.x.max(s.b.x));
            let (y0, y1) = (s.a.y.min(s.b.y), s.a.y.max(s.b.y));
            let cx0 = ((x0 - lo.x) / CELL_M).floor().max(0.0) as usize;
            let cx1 = (((x1 - lo.x) / CELL_M).floor() as usize).min(nx - 1);
            let cy0 = ((y0 - lo.y) / CELL_M).floor().max(0.0) as usize;
            let cy1 = (((y1 - lo.y) / CELL_M).floor() as usize).min(ny - 1);
            for cy in cy0..=cy1 {
                for cx in cx0..=cx1 {
                    let c = lo + Vec2::new((cx as f64 + 0.5) * CELL_M, (cy as f64 + 0.5) * CELL_M);
                    if s.distance_to(c) <= CELL_M * std::f64::consts::FRAC_1_SQRT_2 + 1e-9 {
                        cells[cy * nx + cx].push(i as u32);
                    }
                }
            }
        }
        Self { obstacles, segments, normals, lo, hi, nx, ny, cells }
    }

    /// The obstacles, as given.
    pub fn obstacles(&self) -> &[Obstacle] {
        &self.obstacles
    }

    /// The blocking segments.
    pub fn segments(&self) -> &[Segment] {
        &self.segments
    }

    fn cell_of(&self, p: Vec2) -> (i64, i64) {
        (((p.x - self.lo.x) / CELL_M).floor() as i64, ((p.y - self.lo.y) / CELL_M).floor() as i64)
    }
}

/// [`Segment::ray_hit`] restricted to hits closer than `best_t`, dividing only for accepted hits.
#[inline]
fn closer_hit(s: &Segment, origin: Vec2, dir: Vec2, best_t: f64) -> Option<f64> {
    let e = s.b - s.a;
    let denom = dir.cross(e);
    if denom.abs() < 1e-12 {
        return None;
    }
    let w = s.a - origin;
    // t = w x e / denom, u = w x dir / denom; compare numerators against denom's sign first.
    let (tn, un) = if denom > 0.0 { (w.cross(e), w.cross(dir)) } else { (-w.cross(e), -w.cross(dir)) };
    let d = denom.abs();
    if tn <= 1e-9 * d || tn >= best_t * d || un < -1e-9 * d || un > (1.0 + 1e-9) * d {
        return None;
    }
    Some(tn / d)
}

impl RayCaster for VectorMap {
    fn cast(&self, origin: Vec2, dir: Vec2, max_range_m: f64) -> Option<Hit> {
        // Amanatides & Woo traversal of the acceleration grid; stop once the best hit lies inside the
        // cells already visited.
        let (mut cx, mut cy) = self.cell_of(origin);
        let step_x: i64 = if dir.x >= 0.0 { 1 } else { -1 };
        let step_y: i64 = if dir.y >= 0.0 { 1 } else { -1 };
        let next_bx = self.lo.x + (cx + i64::from(step_x > 0)) as f64 * CELL_M;
        let next_by = self.lo.y + (cy + i64::from(step_y > 0)) as f64 * CELL_M;
        let mut t_max_x = if dir.x != 0.0 { (next_bx - origin.x) / dir.x } else { f64::INFINITY };
        let mut t_max_y = if dir.y != 0.0 { (next_by - origin.y) / dir.y } else { f64::INFINITY };
        let t_dx = if dir.x != 0.0 { CELL_M / dir.x.abs() } else { f64::INFINITY };
        let t_dy = if dir.y != 0.0 { CELL_M / dir.y.abs() } else { f64::INFINITY };
        let mut best_t = max_range_m;
        let mut best: Option<usize> = None;
        let mut t_enter = 0.0;
        loop {
            if cx >= 0 && cy >= 0 && (cx as usize) < self.nx && (cy as usize) < self.ny {
                for &si in &self.cells[cy as usize * self.nx + cx as usize] {
                    let si = si as usize;
                    if let Some(t) = closer_hit(&self.segments[si], origin, dir, best_t) {
                        best_t = t;
                        best = Some(si);
                    }
                }
            } else if t_enter > 0.0 {
                // Left the grid: nothing further can be hit.
                let outside_x = (cx < 0 && step_x < 0) || (cx >= self.nx as i64 && step_x > 0);
                let outside_y = (cy < 0 && step_y < 0) || (cy >= self.ny as i64 && step_y > 0);
                if outside_x || outside_y {
                    break;
                }
            }
            let t_exit = t_max_x.min(t_max_y);
            if best.is_some() && best_t <= t_exit {
                break;
            }
            if t_exit > max_range_m {
                break;
            }
            t_enter = t_exit;
            if t_max_x < t_max_y {
                cx += step_x;
                t_max_x += t_dx;
            } else {
                cy += step_y;
                t_max_y += t_dy;
            }
        }
        best.map(|si| {
            let n = self.normals[si];
            Hit { distance_m: best_t, normal: if n.dot(dir) > 0.0 { -n } else { n } }
        })
    }

    fn is_clear(&self, p: Vec2, radius_m: f64) -> bool {
        let r = radius_m.max(0.0);
        let (cx0, cy0) = self.cell_of(p - Vec2::new(r, r));
        let (cx1, cy1) = self.cell_of(p + Vec2::new(r, r));
        for cy in cy0.max(0)..=cy1.min(self.ny as i64 - 1) {
            for cx in cx0.max(0)..=cx1.min(self.nx as i64 - 1) {
                for &si in &self.cells[cy as usize * self.nx + cx as usize] {
                    if self.segments[si as usize].distance_to(p) < r {
                        return false;
                    }
                }
            }
        }
        // Furniture interiors are not free either.
        !self.obstacles.iter().any(|o| {
            o.closed && o.kind == ObstacleKind::Furniture && crate::geom::point_in_polygon(p, &o.points)
        })
    }

    fn bounds(&self) -> (Vec2, Vec2) {
        (self.lo + Vec2::new(CELL_M, CELL_M), self.hi - Vec2::new(CELL_M, CELL_M))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::geom::rect;

    fn brute(map: &VectorMap, o: Vec2, d: Vec2, max: f64) -> Option<f64> {
        map.segments()
            .iter()
            .filter_map(|s| s.ray_hit(o, d))
            .filter(|&t| t < max)
            .fold(None, |m: Option<f64>, t| Some(m.map_or(t, |m| m.min(t))))
    }

    #[test]
    fn grid_cast_equals_brute_force() {
        let mut obs =
            vec![Obstacle { kind: ObstacleKind::Wall, points: rect(0.0, 0.0, 10.0, 7.0), closed: true }];
        obs.push(Obstacle {
            kind: ObstacleKind::Furniture,
            points: crate::geom::regular_polygon(Vec2::new(5.0, 3.5), 1.0, 8, 0.3),
            closed: true,
        });
        obs.push(Obstacle {
            kind: ObstacleKind::Wall,
            points: vec![Vec2::new(2.0, 1.0), Vec2::new(2.3, 6.1)],
            closed: false,
        });
        let map = VectorMap::new(obs);
        let mut k = 0u64;
        for ix in 0..9 {
            for iy in 0..6 {
                let o = Vec2::new(0.55 + ix as f64 * 1.07, 0.45 + iy as f64 * 1.03);
                for a in 0..72 {
                    k += 1;
                    let d = Vec2::from_angle(a as f64 * 0.0873 + 0.01 * (k % 7) as f64);
                    for max in [1.5, 6.477, 30.0] {
                        let g = map.cast(o, d, max).map(|h| h.distance_m);
                        let b = brute(&map, o, d, max);
                        match (g, b) {
                            (Some(g), Some(b)) => assert!((g - b).abs() < 1e-9, "{o:?} {d:?} {g} {b}"),
                            (None, None) => {}
                            other => panic!("{o:?} {d:?} {max}: {other:?}"),
                        }
                    }
                }
            }
        }
    }

    #[test]
    fn open_doors_do_not_block() {
        let door = |open| Obstacle {
            kind: ObstacleKind::Door { open },
            points: vec![Vec2::new(1.0, -1.0), Vec2::new(1.0, 1.0)],
            closed: false,
        };
        let open = VectorMap::new(vec![door(true)]);
        let shut = VectorMap::new(vec![door(false)]);
        let (o, d) = (Vec2::new(0.0, 0.0), Vec2::new(1.0, 0.0));
        assert!(open.cast(o, d, 5.0).is_none());
        let h = shut.cast(o, d, 5.0).map(|h| h.distance_m);
        assert!((h.unwrap_or(0.0) - 1.0).abs() < 1e-12);
    }
}
