//! World geometry of the simulator: segments and polygons, in metres (points and poses are
//! [`sensorlog::geom`]'s).

use sensorlog::Vec2;
use serde::{Deserialize, Serialize};

/// A line segment between two points, metres.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Segment {
    /// Start point.
    pub a: Vec2,
    /// End point.
    pub b: Vec2,
}

impl Segment {
    /// A new segment.
    pub const fn new(a: Vec2, b: Vec2) -> Self {
        Self { a, b }
    }
    /// Ray parameter `t` (distance along the unit direction `dir`) where the ray from `origin` meets
    /// this segment, if it does with `t > 0`.
    pub fn ray_hit(&self, origin: Vec2, dir: Vec2) -> Option<f64> {
        let e = self.b - self.a;
        let denom = dir.cross(e);
        if denom.abs() < 1e-12 {
            return None;
        }
        let w = self.a - origin;
        let t = w.cross(e) / denom;
        let u = w.cross(dir) / denom;
        if t > 1e-9 && (-1e-9..=1.0 + 1e-9).contains(&u) {
            Some(t)
        } else {
            None
        }
    }
    /// Unit normal of the segment (left of a→b).
    pub fn normal(&self) -> Vec2 {
        (self.b - self.a).perp().normalized()
    }
    /// Distance from point `p` to the segment.
    pub fn distance_to(&self, p: Vec2) -> f64 {
        let e = self.b - self.a;
        let len2 = e.dot(e);
        let t = if len2 > 0.0 { ((p - self.a).dot(e) / len2).clamp(0.0, 1.0) } else { 0.0 };
        (p - (self.a + e * t)).norm()
    }
}

/// Whether `p` lies inside the simple polygon `poly` (even-odd rule).
pub fn point_in_polygon(p: Vec2, poly: &[Vec2]) -> bool {
    let mut inside = false;
    let n = poly.len();
    if n < 3 {
        return false;
    }
    let mut j = n - 1;
    for i in 0..n {
        let (pi, pj) = (poly[i], poly[j]);
        if (pi.y > p.y) != (pj.y > p.y) {
            let x = pj.x + (p.y - pj.y) * (pi.x - pj.x) / (pi.y - pj.y);
            if p.x < x {
                inside = !inside;
            }
        }
        j = i;
    }
    inside
}

/// Area of a simple polygon (absolute value of the shoelace sum), square metres.
pub fn polygon_area(poly: &[Vec2]) -> f64 {
    let n = poly.len();
    let mut s = 0.0;
    for i in 0..n {
        s += poly[i].cross(poly[(i + 1) % n]);
    }
    (s * 0.5).abs()
}

/// An axis-aligned rectangle as a polygon, counter-clockwise.
pub fn rect(x0: f64, y0: f64, x1: f64, y1: f64) -> Vec<Vec2> {
    vec![Vec2::new(x0, y0), Vec2::new(x1, y0), Vec2::new(x1, y1), Vec2::new(x0, y1)]
}

/// A regular polygon with `n` corners around `center` (the octagonal table is `regular_polygon(c, r, 8, pi/8)`).
pub fn regular_polygon(center: Vec2, radius_m: f64, n: usize, phase_rad: f64) -> Vec<Vec2> {
    (0..n)
        .map(|k| {
            center + Vec2::from_angle(phase_rad + k as f64 * std::f64::consts::TAU / n as f64) * radius_m
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn ray_hits_perpendicular_wall_at_distance() {
        let s = Segment::new(Vec2::new(2.0, -1.0), Vec2::new(2.0, 1.0));
        let t = s.ray_hit(Vec2::new(0.0, 0.0), Vec2::new(1.0, 0.0));
        assert!((t.unwrap_or(f64::NAN) - 2.0).abs() < 1e-12);
        assert!(s.ray_hit(Vec2::new(0.0, 0.0), Vec2::new(-1.0, 0.0)).is_none());
    }

    #[test]
    fn polygon_tests() {
        let r = rect(0.0, 0.0, 2.0, 1.0);
        assert!(point_in_polygon(Vec2::new(1.0, 0.5), &r));
        assert!(!point_in_polygon(Vec2::new(3.0, 0.5), &r));
        assert!((polygon_area(&r) - 2.0).abs() < 1e-12);
    }
}
