//! Pictures of worlds: the plan with places coloured, names written and poses marked, as PNG bytes.
//!
//! A small rasteriser of our own (filled polygons, thick lines, discs and a 5 x 7 bitmap font) so that
//! nothing depends on system fonts or a drawing library.

use crate::geom::{point_in_polygon, Pose2, Vec2};
use crate::world::{Geometry, ObstacleKind, RayCaster, Region, World};

/// An RGB image, row 0 at the top.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct RgbImage {
    /// Width, pixels.
    pub width: u32,
    /// Height, pixels.
    pub height: u32,
    /// Row-major RGB bytes.
    pub pixels: Vec<u8>,
}

impl RgbImage {
    /// A `width` x `height` image filled with `rgb`.
    pub fn new(width: u32, height: u32, rgb: [u8; 3]) -> Self {
        let mut pixels = Vec::with_capacity(width as usize * height as usize * 3);
        for _ in 0..width as usize * height as usize {
            pixels.extend_from_slice(&rgb);
        }
        Self { width, height, pixels }
    }
    /// Blends `rgb` into pixel (x, y) with opacity `alpha` (0..1); outside pixels are ignored.
    pub fn blend(&mut self, x: i64, y: i64, rgb: [u8; 3], alpha: f64) {
        if x < 0 || y < 0 || x >= i64::from(self.width) || y >= i64::from(self.height) {
            return;
        }
        let i = (y as usize * self.width as usize + x as usize) * 3;
        for (px, &c) in self.pixels[i..i + 3].iter_mut().zip(&rgb) {
            let old = f64::from(*px);
            *px = (old + (f64::from(c) - old) * alpha).round() as u8;
        }
    }
    /// Encodes as PNG.
    pub fn to_png(&self) -> Vec<u8> {
        let mut out = Vec::new();
        {
            let mut enc = png::Encoder::new(&mut out, self.width, self.height);
            enc.set_color(png::ColorType::Rgb);
            enc.set_depth(png::BitDepth::Eight);
            // Writing into a Vec cannot fail for a well-formed buffer.
            if let Ok(mut w) = enc.write_header() {
                let _ = w.write_image_data(&self.pixels);
            }
        }
        out
    }
    /// A line from `a` to `b` (pixel coordinates), `width_px` wide.
    pub fn line(&mut self, a: (f64, f64), b: (f64, f64), width_px: f64, rgb: [u8; 3]) {
        let len = (b.0 - a.0).hypot(b.1 - a.1);
        let steps = (len.ceil() as usize).max(1);
        // At least 0.75 px, so that a one-pixel line on whole coordinates still covers pixel centres.
        let r = (width_px * 0.5).max(0.75);
        for s in 0..=steps {
            let t = s as f64 / steps as f64;
            self.disc(a.0 + (b.0 - a.0) * t, a.1 + (b.1 - a.1) * t, r, rgb);
        }
    }

    /// A filled disc of radius `r` pixels at (cx, cy).
    pub fn disc(&mut self, cx: f64, cy: f64, r: f64, rgb: [u8; 3]) {
        let ri = r.ceil() as i64;
        for dy in -ri..=ri {
            for dx in -ri..=ri {
                let (x, y) = (cx.floor() as i64 + dx, cy.floor() as i64 + dy);
                let d = ((x as f64 + 0.5 - cx).powi(2) + (y as f64 + 0.5 - cy).powi(2)).sqrt();
                if d <= r {
                    self.blend(x, y, rgb, 1.0);
                }
            }
        }
    }

    /// Width in pixels of `text` drawn at `scale`.
    pub fn text_width(text: &str, scale: i64) -> i64 {
        text.chars().count() as i64 * 6 * scale
    }

    /// Draws `text` with the 5 x 7 font, `scale` pixels per font dot, top-left at (x, y).
    pub fn text(&mut self, x: i64, y: i64, text: &str, scale: i64, rgb: [u8; 3]) {
        let mut cx = x;
        for ch in text.chars() {
            if let Some(rows) = glyph(ch) {
                for (ry, row) in rows.iter().enumerate() {
                    for rx in 0..5 {
                        if row & (0x10 >> rx) != 0 {
                            for dy in 0..scale {
                                for dx in 0..scale {
                                    self.blend(cx + rx * scale + dx, y + ry as i64 * scale + dy, rgb, 1.0);
                                }
                            }
                        }
                    }
                }
            }
            cx += 6 * scale;
        }
    }
}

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
    pub fn to_px(&self, p: Vec2) -> (f64, f64) {
        ((p.x - self.lo.x) * self.px_per_m, f64::from(self.height) - (p.y - self.lo.y) * self.px_per_m)
    }
    /// World point at the centre of pixel (x, y).
    pub fn to_world(&self, x: i64, y: i64) -> Vec2 {
        Vec2::new(
            self.lo.x + (x as f64 + 0.5) / self.px_per_m,
            self.lo.y + (f64::from(self.height) - y as f64 - 0.5) / self.px_per_m,
        )
    }
}

/// A distinct colour for place `i`.
pub fn place_colour(i: usize) -> [u8; 3] {
    const C: [[u8; 3]; 12] = [
        [230, 97, 1],
        [94, 60, 153],
        [27, 158, 119],
        [217, 95, 2],
        [231, 41, 138],
        [102, 166, 30],
        [230, 171, 2],
        [31, 120, 180],
        [166, 118, 29],
        [251, 154, 153],
        [51, 160, 44],
        [177, 89, 40],
    ];
    C[i % C.len()]
}

fn draw_line(img: &mut RgbImage, view: &View, a: Vec2, b: Vec2, width_px: f64, rgb: [u8; 3]) {
    img.line(view.to_px(a), view.to_px(b), width_px, rgb);
}

fn fill_polygon(img: &mut RgbImage, view: &View, poly: &[Vec2], rgb: [u8; 3], alpha: f64) {
    let (mut x0, mut y0, mut x1, mut y1) = (f64::MAX, f64::MAX, f64::MIN, f64::MIN);
    for p in poly {
        let (x, y) = view.to_px(*p);
        x0 = x0.min(x);
        x1 = x1.max(x);
        y0 = y0.min(y);
        y1 = y1.max(y);
    }
    for y in (y0.floor() as i64)..=(y1.ceil() as i64) {
        for x in (x0.floor() as i64)..=(x1.ceil() as i64) {
            if point_in_polygon(view.to_world(x, y), poly) {
                img.blend(x, y, rgb, alpha);
            }
        }
    }
}

/// Draws the world: places tinted and named, walls black, furniture grey, doors (open: light, closed:
/// brown), and `poses` (world frame) as circles with a heading tick. The longer image side is at most
/// `max_side_px`.
pub fn render_world(world: &World, poses: &[Pose2], max_side_px: u32) -> RgbImage {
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
                    let p = view.to_world(x, y);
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
        let (cx, cy) = view.to_px(p.position());
        for k in 0..64 {
            let a = k as f64 * std::f64::consts::TAU / 64.0;
            img.disc(cx + r_px * a.cos(), cy - r_px * a.sin(), 0.8, [200, 0, 0]);
        }
        let tip = p.position() + Vec2::from_angle(p.heading_rad) * 0.4;
        draw_line(&mut img, &view, p.position(), tip, 1.5, [200, 0, 0]);
    }
    let scale = ((px_per_m / 20.0).round() as i64).clamp(1, 4);
    for (i, place) in world.places.iter().enumerate() {
        let c = (place.bbox.0 + place.bbox.1) * 0.5;
        let (x, y) = view.to_px(c);
        let label = &place.name;
        let tw = label.chars().count() as i64 * 6 * scale;
        let col = place_colour(i);
        let dark = [col[0] / 2, col[1] / 2, col[2] / 2];
        img.text(x as i64 - tw / 2, y as i64 - 3 * scale, label, scale, dark);
    }
    img
}

/// 5 x 7 glyphs (bit 4 is the leftmost dot). Lower-case letters are drawn as capitals.
fn glyph(c: char) -> Option<[u8; 7]> {
    let g = match c.to_ascii_uppercase() {
        'A' => [0x0E, 0x11, 0x11, 0x1F, 0x11, 0x11, 0x11],
        'B' => [0x1E, 0x11, 0x11, 0x1E, 0x11, 0x11, 0x1E],
        'C' => [0x0E, 0x11, 0x10, 0x10, 0x10, 0x11, 0x0E],
        'D' => [0x1C, 0x12, 0x11, 0x11, 0x11, 0x12, 0x1C],
        'E' => [0x1F, 0x10, 0x10, 0x1E, 0x10, 0x10, 0x1F],
        'F' => [0x1F, 0x10, 0x10, 0x1E, 0x10, 0x10, 0x10],
        'G' => [0x0E, 0x11, 0x10, 0x17, 0x11, 0x11, 0x0F],
        'H' => [0x11, 0x11, 0x11, 0x1F, 0x11, 0x11, 0x11],
        'I' => [0x0E, 0x04, 0x04, 0x04, 0x04, 0x04, 0x0E],
        'J' => [0x07, 0x02, 0x02, 0x02, 0x02, 0x12, 0x0C],
        'K' => [0x11, 0x12, 0x14, 0x18, 0x14, 0x12, 0x11],
        'L' => [0x10, 0x10, 0x10, 0x10, 0x10, 0x10, 0x1F],
        'M' => [0x11, 0x1B, 0x15, 0x15, 0x11, 0x11, 0x11],
        'N' => [0x11, 0x11, 0x19, 0x15, 0x13, 0x11, 0x11],
        'O' => [0x0E, 0x11, 0x11, 0x11, 0x11, 0x11, 0x0E],
        'P' => [0x1E, 0x11, 0x11, 0x1E, 0x10, 0x10, 0x10],
        'Q' => [0x0E, 0x11, 0x11, 0x11, 0x15, 0x12, 0x0D],
        'R' => [0x1E, 0x11, 0x11, 0x1E, 0x14, 0x12, 0x11],
        'S' => [0x0F, 0x10, 0x10, 0x0E, 0x01, 0x01, 0x1E],
        'T' => [0x1F, 0x04, 0x04, 0x04, 0x04, 0x04, 0x04],
        'U' => [0x11, 0x11, 0x11, 0x11, 0x11, 0x11, 0x0E],
        'V' => [0x11, 0x11, 0x11, 0x11, 0x11, 0x0A, 0x04],
        'W' => [0x11, 0x11, 0x11, 0x15, 0x15, 0x15, 0x0A],
        'X' => [0x11, 0x11, 0x0A, 0x04, 0x0A, 0x11, 0x11],
        'Y' => [0x11, 0x11, 0x11, 0x0A, 0x04, 0x04, 0x04],
        'Z' => [0x1F, 0x01, 0x02, 0x04, 0x08, 0x10, 0x1F],
        '0' => [0x0E, 0x11, 0x13, 0x15, 0x19, 0x11, 0x0E],
        '1' => [0x04, 0x0C, 0x04, 0x04, 0x04, 0x04, 0x0E],
        '2' => [0x0E, 0x11, 0x01, 0x02, 0x04, 0x08, 0x1F],
        '3' => [0x1F, 0x02, 0x04, 0x02, 0x01, 0x11, 0x0E],
        '4' => [0x02, 0x06, 0x0A, 0x12, 0x1F, 0x02, 0x02],
        '5' => [0x1F, 0x10, 0x1E, 0x01, 0x01, 0x11, 0x0E],
        '6' => [0x06, 0x08, 0x10, 0x1E, 0x11, 0x11, 0x0E],
        '7' => [0x1F, 0x01, 0x02, 0x04, 0x08, 0x08, 0x08],
        '8' => [0x0E, 0x11, 0x11, 0x0E, 0x11, 0x11, 0x0E],
        '9' => [0x0E, 0x11, 0x11, 0x0F, 0x01, 0x02, 0x0C],
        '-' => [0x00, 0x00, 0x00, 0x1F, 0x00, 0x00, 0x00],
        '.' => [0x00, 0x00, 0x00, 0x00, 0x00, 0x0C, 0x0C],
        ':' => [0x00, 0x0C, 0x0C, 0x00, 0x0C, 0x0C, 0x00],
        '(' => [0x02, 0x04, 0x08, 0x08, 0x08, 0x04, 0x02],
        ')' => [0x08, 0x04, 0x02, 0x02, 0x02, 0x04, 0x08],
        '%' => [0x18, 0x19, 0x02, 0x04, 0x08, 0x13, 0x03],
        '/' => [0x00, 0x01, 0x02, 0x04, 0x08, 0x10, 0x00],
        ',' => [0x00, 0x00, 0x00, 0x00, 0x0C, 0x04, 0x08],
        '=' => [0x00, 0x00, 0x1F, 0x00, 0x1F, 0x00, 0x00],
        '+' => [0x00, 0x04, 0x04, 0x1F, 0x04, 0x04, 0x00],
        '_' => [0x00, 0x00, 0x00, 0x00, 0x00, 0x00, 0x1F],
        '[' => [0x0E, 0x08, 0x08, 0x08, 0x08, 0x08, 0x0E],
        ']' => [0x0E, 0x02, 0x02, 0x02, 0x02, 0x02, 0x0E],
        '\'' => [0x04, 0x04, 0x08, 0x00, 0x00, 0x00, 0x00],
        ' ' => [0; 7],
        _ => return None,
    };
    Some(g)
}
