//! Small 2-D geometry: points, poses and segments, in metres and radians.

use serde::{Deserialize, Serialize};

/// A point or vector in the plane, metres.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct Vec2 {
    /// x, metres.
    pub x: f64,
    /// y, metres.
    pub y: f64,
}

impl Vec2 {
    /// A new vector.
    pub const fn new(x: f64, y: f64) -> Self {
        Self { x, y }
    }
    /// The unit vector at `angle_rad` from the x axis (counter-clockwise).
    pub fn from_angle(angle_rad: f64) -> Self {
        let (s, c) = angle_rad.sin_cos();
        Self { x: c, y: s }
    }
    /// Dot product.
    pub fn dot(self, o: Self) -> f64 {
        self.x * o.x + self.y * o.y
    }
    /// z component of the 3-D cross product.
    pub fn cross(self, o: Self) -> f64 {
        self.x * o.y - self.y * o.x
    }
    /// Euclidean length.
    pub fn norm(self) -> f64 {
        self.x.hypot(self.y)
    }
    /// This vector scaled to unit length (zero stays zero).
    pub fn normalized(self) -> Self {
        let n = self.norm();
        if n > 0.0 {
            self * (1.0 / n)
        } else {
            self
        }
    }
    /// Rotated counter-clockwise by `angle_rad`.
    pub fn rotated(self, angle_rad: f64) -> Self {
        let (s, c) = angle_rad.sin_cos();
        Self::new(c * self.x - s * self.y, s * self.x + c * self.y)
    }
    /// The left-hand perpendicular (rotated by +90 degrees).
    pub fn perp(self) -> Self {
        Self::new(-self.y, self.x)
    }
}

impl std::ops::Add for Vec2 {
    type Output = Self;
    fn add(self, o: Self) -> Self {
        Self::new(self.x + o.x, self.y + o.y)
    }
}
impl std::ops::Sub for Vec2 {
    type Output = Self;
    fn sub(self, o: Self) -> Self {
        Self::new(self.x - o.x, self.y - o.y)
    }
}
impl std::ops::Mul<f64> for Vec2 {
    type Output = Self;
    fn mul(self, k: f64) -> Self {
        Self::new(self.x * k, self.y * k)
    }
}
impl std::ops::Neg for Vec2 {
    type Output = Self;
    fn neg(self) -> Self {
        Self::new(-self.x, -self.y)
    }
}

/// A planar pose: position in metres and heading in radians (counter-clockwise from x).
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct Pose2 {
    /// x, metres.
    pub x_m: f64,
    /// y, metres.
    pub y_m: f64,
    /// Heading, radians, counter-clockwise from the frame's x axis.
    pub heading_rad: f64,
}

impl Pose2 {
    /// A new pose.
    pub const fn new(x_m: f64, y_m: f64, heading_rad: f64) -> Self {
        Self { x_m, y_m, heading_rad }
    }
    /// The position part.
    pub fn position(&self) -> Vec2 {
        Vec2::new(self.x_m, self.y_m)
    }
    /// `frame_from_child * point_in_child`: maps a point given in this pose's frame into the parent frame.
    pub fn transform_point(&self, p: Vec2) -> Vec2 {
        self.position() + p.rotated(self.heading_rad)
    }
    /// Composition `self * other` (other expressed in self's frame).
    pub fn compose(&self, other: &Pose2) -> Pose2 {
        let p = self.transform_point(other.position());
        Pose2::new(p.x, p.y, wrap_angle(self.heading_rad + other.heading_rad))
    }
    /// The inverse transform.
    pub fn inverse(&self) -> Pose2 {
        let p = (-self.position()).rotated(-self.heading_rad);
        Pose2::new(p.x, p.y, wrap_angle(-self.heading_rad))
    }
}

/// Wraps an angle into (-pi, pi].
pub fn wrap_angle(a: f64) -> f64 {
    let two_pi = std::f64::consts::TAU;
    let mut r = a % two_pi;
    if r <= -std::f64::consts::PI {
        r += two_pi;
    } else if r > std::f64::consts::PI {
        r -= two_pi;
    }
    r
}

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
    fn pose_compose_inverse_is_identity() {
        let p = Pose2::new(1.0, -2.0, 0.7);
        let q = p.compose(&p.inverse());
        assert!(q.x_m.abs() < 1e-12 && q.y_m.abs() < 1e-12 && q.heading_rad.abs() < 1e-12);
    }

    #[test]
    fn polygon_tests() {
        let r = rect(0.0, 0.0, 2.0, 1.0);
        assert!(point_in_polygon(Vec2::new(1.0, 0.5), &r));
        assert!(!point_in_polygon(Vec2::new(3.0, 0.5), &r));
        assert!((polygon_area(&r) - 2.0).abs() < 1e-12);
        assert!((wrap_angle(3.0 * std::f64::consts::PI) - std::f64::consts::PI).abs() < 1e-12);
    }
}
