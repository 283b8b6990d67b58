//! Pictures of worlds: the plan with places coloured, names written and poses marked.

use super::canvas::RgbImage;
use anyhow::Result;
use sensorlog::{Pose2, Vec2};
use sonar_sim::geom::point_in_polygon;
use sonar_sim::world::{Geometry, ObstacleKind, Region, World};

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

/// The view of a world's plan (its known part, half a metre of margin) whose longer side is at most
/// `max_side_px` pixels, and the plan's width and height in pixels.
fn plan_view(world: &World, max_side_px: u32) -> (View, u32, u32) {
    let (lo, hi) = world.geometry.drawn_bounds();
    let margin = 0.5;
    let lo = lo - Vec2::new(margin, margin);
    let hi = hi + Vec2::new(margin, margin);
    let span = (hi.x - lo.x).max(hi.y - lo.y).max(1e-3);
    let px_per_m = (f64::from(max_side_px) / span).min(60.0);
    let w = ((hi.x - lo.x) * px_per_m).ceil().max(1.0) as u32;
    let h = ((hi.y - lo.y) * px_per_m).ceil().max(1.0) as u32;
    (View { lo, px_per_m, height: h }, w, h)
}

/// Paints a raster plan into the `w` x `h` pixels of `view`: occupied black, unknown `unknown_rgb`,
/// free cells of place `i` blended with `fill(i)` (colour, opacity).
fn paint_raster(
    img: &mut RgbImage,
    view: &View,
    r: &sonar_sim::world::RasterMap,
    (w, h): (u32, u32),
    unknown_rgb: [u8; 3],
    fill: &dyn Fn(usize) -> ([u8; 3], f64),
) {
    let (res, origin) = (r.resolution_m(), r.origin());
    for y in 0..i64::from(h) {
        for x in 0..i64::from(w) {
            let p = view.world_of_px(x, y);
            let ix = ((p.x - origin.x) / res).floor() as i64;
            let iy = ((p.y - origin.y) / res).floor() as i64;
            match r.cell(ix, iy) {
                Some(true) => img.blend(x, y, [0, 0, 0], 1.0),
                Some(false) => {
                    if let Some(l) = r.label_at(p) {
                        let (rgb, alpha) = fill(l as usize - 1);
                        img.blend(x, y, rgb, alpha);
                    }
                }
                None => img.blend(x, y, unknown_rgb, 1.0),
            }
        }
    }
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
    let (view, w, h) = plan_view(world, max_side_px.max(64));
    let px_per_m = view.px_per_m;
    let mut img = RgbImage::new(w, h, [255, 255, 255]);
    match &world.geometry {
        Geometry::Raster(r) => {
            paint_raster(&mut img, &view, r, (w, h), [200, 200, 200], &|i| (place_colour(i), 0.35))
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

/// The colour of an accuracy from 0 (red) through 0.5 (yellow) to 1 (green).
pub fn accuracy_colour(a: f64) -> [u8; 3] {
    let a = if a.is_finite() { a.clamp(0.0, 1.0) } else { 0.0 };
    let lerp = |x: [f64; 3], y: [f64; 3], t: f64| -> [u8; 3] {
        [0, 1, 2].map(|i| (x[i] + (y[i] - x[i]) * t).round() as u8)
    };
    let (red, yellow, green) = ([215.0, 48.0, 39.0], [254.0, 224.0, 100.0], [26.0, 152.0, 80.0]);
    if a < 0.5 {
        lerp(red, yellow, a / 0.5)
    } else {
        lerp(yellow, green, (a - 0.5) / 0.5)
    }
}

/// Each place's centre: the mean of the plan's pixels inside it, moved to the nearest of its pixels
/// when the mean lies outside (a ring-shaped corridor's mean is in its hole), else its bounding box's
/// centre.
fn place_centres(world: &World, view: &View, w: u32, h: u32) -> Vec<Vec2> {
    let Geometry::Raster(r) = &world.geometry else {
        return world.places.iter().map(|pl| (pl.bbox.0 + pl.bbox.1) * 0.5).collect();
    };
    let label_of = |x: i64, y: i64| r.label_at(view.world_of_px(x, y)).map(|l| l as usize - 1);
    let mut sum = vec![(Vec2::default(), 0usize); world.places.len()];
    for y in 0..i64::from(h) {
        for x in 0..i64::from(w) {
            if let Some(s) = label_of(x, y).and_then(|l| sum.get_mut(l)) {
                s.0 = s.0 + view.world_of_px(x, y);
                s.1 += 1;
            }
        }
    }
    let mut centres: Vec<Vec2> = world
        .places
        .iter()
        .zip(&sum)
        .map(|(pl, (s, n))| if *n > 0 { *s * (1.0 / *n as f64) } else { (pl.bbox.0 + pl.bbox.1) * 0.5 })
        .collect();
    let outside: Vec<usize> = (0..centres.len())
        .filter(|&i| sum[i].1 > 0 && r.label_at(centres[i]).map(|l| l as usize - 1) != Some(i))
        .collect();
    if !outside.is_empty() {
        let mut nearest: Vec<(f64, Vec2)> = vec![(f64::INFINITY, Vec2::default()); centres.len()];
        for y in 0..i64::from(h) {
            for x in 0..i64::from(w) {
                let Some(l) = label_of(x, y) else { continue };
                if outside.contains(&l) {
                    let p = view.world_of_px(x, y);
                    let d = (p.x - centres[l].x).hypot(p.y - centres[l].y);
                    if d < nearest[l].0 {
                        nearest[l] = (d, p);
                    }
                }
            }
        }
        for &i in &outside {
            centres[i] = nearest[i].1;
        }
    }
    centres
}

/// The plan with every place coloured by its accuracy (red 0% to green 100%, a colour key at the
/// bottom), its name and accuracy written in it, and arrows from a place to the place it is most
/// mistaken for (`arrows`: true place, predicted place, rate; the line grows with the rate).
pub fn render_accuracy(
    world: &World,
    accuracy: &[f64],
    arrows: &[(usize, usize, f64)],
    max_side_px: u32,
) -> Result<RgbImage> {
    let (view, w, plan_h) = plan_view(world, max_side_px.max(200));
    let px_per_m = view.px_per_m;
    let key_h = 56;
    let h = plan_h + key_h;
    let mut img = RgbImage::new(w.max(420), h, [255, 255, 255]);
    let colour_of = |i: usize| accuracy_colour(accuracy.get(i).copied().unwrap_or(f64::NAN));
    match &world.geometry {
        Geometry::Raster(r) => {
            paint_raster(&mut img, &view, r, (w, plan_h), [215, 215, 215], &|i| (colour_of(i), 0.75))
        }
        Geometry::Vector(v) => {
            for (i, place) in world.places.iter().enumerate() {
                if let Region::Polygon(poly) = &place.region {
                    fill_polygon(&mut img, &view, poly, colour_of(i), 0.75);
                }
            }
            let wall_px = (0.12 * px_per_m).max(2.0);
            for o in v.obstacles() {
                let (rgb, wpx) = match o.kind {
                    ObstacleKind::Furniture => ([90, 90, 90], 1.0),
                    ObstacleKind::Wall => ([0, 0, 0], wall_px),
                    ObstacleKind::Door { open: true } => continue,
                    ObstacleKind::Door { open: false } => ([139, 69, 19], wall_px),
                };
                for s in o.segments() {
                    draw_line(&mut img, &view, s.a, s.b, wpx, rgb);
                }
            }
        }
    }
    let centres = place_centres(world, &view, w, plan_h);
    let ink = [20, 20, 90];
    for &(from, to, rate) in arrows {
        let (Some(&a), Some(&b)) = (centres.get(from), centres.get(to)) else { continue };
        let (pa, pb) = (view.px_of_world(a), view.px_of_world(b));
        let len = (pb.0 - pa.0).hypot(pb.1 - pa.1);
        if len < 1.0 {
            continue;
        }
        let (ux, uy) = ((pb.0 - pa.0) / len, (pb.1 - pa.1) / len);
        // Stop short of the names written at both centres.
        let inset = (0.25 * len).min(18.0);
        let start = (pa.0 + ux * inset, pa.1 + uy * inset);
        let tip = (pb.0 - ux * inset, pb.1 - uy * inset);
        let width = 1.5 + 4.0 * rate.clamp(0.0, 1.0);
        img.line(start, tip, width, ink);
        let head = 6.0 + 2.0 * width;
        for side in [-1.0, 1.0] {
            let (c, s) = ((0.45f64).cos(), side * (0.45f64).sin());
            let back = (tip.0 - head * (ux * c - uy * s), tip.1 - head * (uy * c + ux * s));
            img.line(tip, back, width, ink);
        }
    }
    let size_px = (px_per_m * 0.6).clamp(11.0, 18.0);
    for (i, c) in centres.iter().enumerate() {
        let (x, y) = view.px_of_world(*c);
        let name = world.places[i].name.trim_start_matches("room-");
        let a = accuracy.get(i).copied().unwrap_or(f64::NAN);
        img.text_centred(x, y - 0.55 * size_px, name, size_px, [0, 0, 0])?;
        img.text_centred(x, y + 0.55 * size_px, &format!("{:.0}%", 100.0 * a), size_px * 0.9, [0, 0, 0])?;
    }
    // The colour key.
    let (kx0, kx1, ky) = (60.0, 360.0, f64::from(plan_h) + 14.0);
    for x in kx0 as i64..kx1 as i64 {
        let c = accuracy_colour((x as f64 - kx0) / (kx1 - kx0));
        for y in ky as i64..ky as i64 + 14 {
            img.blend(x, y, c, 0.75);
        }
    }
    img.text_centred(kx0 - 28.0, ky + 7.0, "0%", 13.0, [0, 0, 0])?;
    img.text_centred(kx1 + 32.0, ky + 7.0, "100%", 13.0, [0, 0, 0])?;
    img.text_centred(
        (kx0 + kx1) / 2.0,
        ky + 30.0,
        "leave-one-out top-1 per room; arrow: mistaken for",
        13.0,
        [0, 0, 0],
    )?;
    Ok(img)
}
