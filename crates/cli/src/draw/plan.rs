//! Pictures of worlds: the plan with places coloured, names written and poses marked.

use super::canvas::RgbImage;
use anyhow::Result;
use sensorlog::{Pose2, Vec2};
use sonar_sim::geom::point_in_polygon;
use sonar_sim::world::{Geometry, ObstacleKind, Region, World};
use sonar_sim::RayCaster;

/// Maps world metres to image pixels.
#[derive(Debug, Clone, Copy)]
pub struct View {
    /// World point at the image's lower-left corner.
    pub lo: Vec2,
    /// Pixels per metre.
    pub px_per_m: f64,
    /// Image height, pixels.
    pub height: u32,
}

impl View {
    /// Pixel coordinates (x right, y down) of a world point.
    pub fn px_of_world(self, p: Vec2) -> (f64, f64) {
        ((p.x - self.lo.x) * self.px_per_m, f64::from(self.height) - (p.y - self.lo.y) * self.px_per_m)
    }
    /// World point at the centre of pixel (x, y).
    pub fn world_of_px(self, x: i64, y: i64) -> Vec2 {
        Vec2::new(
            self.lo.x + (x as f64 + 0.5) / self.px_per_m,
            self.lo.y + (f64::from(self.height) - y as f64 - 0.5) / self.px_per_m,
        )
    }
}

/// A distinct colour for place `i`.
pub fn place_colour(i: usize) -> [u8; 3] {
    // Tableau's 10 categorical colours and two light ones: neighbours in the list are far apart.
    const C: [[u8; 3]; 12] = [
        [31, 119, 180],
        [255, 127, 14],
        [44, 160, 44],
        [214, 39, 40],
        [148, 103, 189],
        [140, 86, 75],
        [227, 119, 194],
        [127, 127, 127],
        [188, 189, 34],
        [23, 190, 207],
        [174, 199, 232],
        [255, 187, 120],
    ];
    C[i % C.len()]
}

fn draw_line(img: &mut RgbImage, view: &View, a: Vec2, b: Vec2, width_px: f64, rgb: [u8; 3]) {
    img.line(view.px_of_world(a), view.px_of_world(b), width_px, rgb);
}

fn fill_polygon(img: &mut RgbImage, view: &View, poly: &[Vec2], rgb: [u8; 3], alpha: f64) {
    let (mut x0, mut y0, mut x1, mut y1) = (f64::MAX, f64::MAX, f64::MIN, f64::MIN);
    for p in poly {
        let (x, y) = view.px_of_world(*p);
        x0 = x0.min(x);
        x1 = x1.max(x);
        y0 = y0.min(y);
        y1 = y1.max(y);
    }
    for y in (y0.floor() as i64)..=(y1.ceil() as i64) {
        for x in (x0.floor() as i64)..=(x1.ceil() as i64) {
            if point_in_polygon(view.world_of_px(x, y), poly) {
                img.blend(x, y, rgb, alpha);
            }
        }
    }
}

/// Draws the world: places tinted and named, walls black, furniture grey, doors (open: light, closed:
/// brown), and `poses` (world frame) as circles with a heading tick. The longer image side is at most
/// `max_side_px`.
pub fn render_world(world: &World, poses: &[Pose2], max_side_px: u32) -> Result<RgbImage> {
    let (lo, hi) = world.geometry.bounds();
    let margin = 0.5;
    let lo = lo - Vec2::new(margin, margin);
    let hi = hi + Vec2::new(margin, margin);
    let span = (hi.x - lo.x).max(hi.y - lo.y).max(1e-3);
    let px_per_m = (f64::from(max_side_px.max(64)) / span).min(60.0);
    let w = ((hi.x - lo.x) * px_per_m).ceil().max(1.0) as u32;
    let h = ((hi.y - lo.y) * px_per_m).ceil().max(1.0) as u32;
    let view = View { lo, px_per_m, height: h };
    let mut img = RgbImage::new(w, h, [255, 255, 255]);
    match &world.geometry {
        Geometry::Raster(r) => {
            let res = r.resolution_m();
            let origin = r.origin();
            for y in 0..i64::from(h) {
                for x in 0..i64::from(w) {
                    let p = view.world_of_px(x, y);
                    let ix = ((p.x - origin.x) / res).floor() as i64;
                    let iy = ((p.y - origin.y) / res).floor() as i64;
                    match r.cell(ix, iy) {
                        Some(true) => img.blend(x, y, [0, 0, 0], 1.0),
                        Some(false) => {
                            if let Some(l) = r.label_at(p) {
                                img.blend(x, y, place_colour(l as usize - 1), 0.35);
                            }
                        }
                        None => img.blend(x, y, [200, 200, 200], 1.0),
                    }
                }
            }
        }
        Geometry::Vector(v) => {
            for (i, place) in world.places.iter().enumerate() {
                if let Region::Polygon(poly) = &place.region {
                    fill_polygon(&mut img, &view, poly, place_colour(i), 0.3);
                }
            }
            let wall_px = (0.12 * px_per_m).max(2.0);
            for o in v.obstacles() {
                match o.kind {
                    ObstacleKind::Furniture => {
                        fill_polygon(&mut img, &view, &o.points, [140, 140, 140], 1.0);
                        for s in o.segments() {
                            draw_line(&mut img, &view, s.a, s.b, 1.0, [60, 60, 60]);
                        }
                    }
                    ObstacleKind::Wall => {
                        for s in o.segments() {
                            draw_line(&mut img, &view, s.a, s.b, wall_px, [0, 0, 0]);
                        }
                    }
                    ObstacleKind::Door { open } => {
                        let (rgb, wpx) = if open { ([190, 190, 190], 1.0) } else { ([139, 69, 19], wall_px) };
                        for s in o.segments() {
                            draw_line(&mut img, &view, s.a, s.b, wpx, rgb);
                        }
                    }
                }
            }
        }
    }
    let r_px = (0.27 * px_per_m).max(3.0);
    for p in poses {
        let (cx, cy) = view.px_of_world(p.position());
        for k in 0..64 {
            let a = k as f64 * std::f64::consts::TAU / 64.0;
            img.disc(cx + r_px * a.cos(), cy - r_px * a.sin(), 0.8, [200, 0, 0]);
        }
        let tip = p.position() + Vec2::from_angle(p.heading_rad) * 0.4;
        draw_line(&mut img, &view, p.position(), tip, 1.5, [200, 0, 0]);
    }
    let size_px = (px_per_m * 0.7).clamp(12.0, 48.0);
    for (i, place) in world.places.iter().enumerate() {
        let c = (place.bbox.0 + place.bbox.1) * 0.5;
        let (x, y) = view.px_of_world(c);
        let col = place_colour(i);
        let dark = [col[0] / 3, col[1] / 3, col[2] / 3];
        img.text_centred(x, y, &place.name, size_px, dark)?;
    }
    Ok(img)
}
