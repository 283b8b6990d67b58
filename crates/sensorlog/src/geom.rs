//! Planar geometry of sensor data: points and poses, in metres and radians, with their nalgebra
//! isometries (`Isometry2`, and `Isometry3` in the plane for the tf tree).
//!
//! `Vec2` and `Pose2` stay the value types the simulator and grid builder compute with (their arithmetic
//! fixes every simulated grid to the bit); transforms between frames go through nalgebra.

use nalgebra::{Isometry2, Isometry3, Translation3, UnitQuaternion, Vector2, Vector3};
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

    /// The pose as a planar isometry (`parent_from_child`).
    pub fn to_isometry2(&self) -> Isometry2<f64> {
        Isometry2::new(Vector2::new(self.x_m, self.y_m), self.heading_rad)
    }

    /// A planar isometry as a pose (heading in (-pi, pi]).
    pub fn from_isometry2(iso: &Isometry2<f64>) -> Self {
        let t = iso.translation.vector;
        Pose2::new(t.x, t.y, wrap_angle(iso.rotation.angle()))
    }

    /// The pose as a 3-D isometry in the plane z = 0: a rotation about z by the heading.
    pub fn to_isometry3(&self) -> Isometry3<f64> {
        let rotation = UnitQuaternion::from_axis_angle(&Vector3::z_axis(), self.heading_rad);
        Isometry3::from_parts(Translation3::new(self.x_m, self.y_m, 0.0), rotation)
    }

    /// The planar part of a 3-D isometry: its x and y, and its rotation's yaw (about z, after roll and
    /// pitch in the ZYX convention that ROS uses).
    pub fn from_isometry3(iso: &Isometry3<f64>) -> Self {
        let t = iso.translation.vector;
        let (_roll, _pitch, yaw) = iso.rotation.euler_angles();
        Pose2::new(t.x, t.y, yaw)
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

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn pose_compose_inverse_is_identity() {
        let p = Pose2::new(1.0, -2.0, 0.7);
        let q = p.compose(&p.inverse());
        assert!(q.x_m.abs() < 1e-12 && q.y_m.abs() < 1e-12 && q.heading_rad.abs() < 1e-12);
    }

    #[test]
    fn isometries_agree_with_the_pose_arithmetic() {
        let (a, b) = (Pose2::new(1.0, -2.0, 0.7), Pose2::new(-0.3, 0.5, -2.9));
        let close = |p: Pose2, q: Pose2| {
            (p.x_m - q.x_m).abs() < 1e-12
                && (p.y_m - q.y_m).abs() < 1e-12
                && wrap_angle(p.heading_rad - q.heading_rad).abs() < 1e-12
        };
        let by_iso2 = Pose2::from_isometry2(&(a.to_isometry2() * b.to_isometry2()));
        assert!(close(by_iso2, a.compose(&b)), "{by_iso2:?}");
        let by_iso3 = Pose2::from_isometry3(&(a.to_isometry3() * b.to_isometry3()));
        assert!(close(by_iso3, a.compose(&b)), "{by_iso3:?}");
        assert!(close(Pose2::from_isometry2(&a.to_isometry2().inverse()), a.inverse()));
        // A point through the isometry lands where transform_point puts it.
        let p = a.to_isometry2() * nalgebra::Point2::new(0.4, 0.9);
        let q = a.transform_point(Vec2::new(0.4, 0.9));
        assert!((p.x - q.x).abs() < 1e-12 && (p.y - q.y).abs() < 1e-12);
    }

    #[test]
    fn wrap_angle_lands_in_minus_pi_to_pi() {
        assert!((wrap_angle(3.0 * std::f64::consts::PI) - std::f64::consts::PI).abs() < 1e-12);
        assert!((wrap_angle(-std::f64::consts::PI) - std::f64::consts::PI).abs() < 1e-12);
        assert!((wrap_angle(0.5) - 0.5).abs() < 1e-15);
    }
}
