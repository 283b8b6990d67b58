//! Plans drawn for alignments: the plan cropped to its known cells with the rooms tinted, an aligned
//! log's walls over it, and a caption band.

use super::canvas::RgbImage;
use super::plan::{place_colour, View};
use anyhow::{bail, Result};
use evgrid::EvidenceGrid;
use plantruth::align::PlanTransform;
use sensorlog::Vec2;
use sonar_sim::world::{Geometry, RasterMap, World};

/// The plan's raster.
pub fn raster(world: &World) -> Result<&RasterMap> {
    match &world.geometry {
        Geometry::Raster(r) => Ok(r),
        Geometry::Vector(_) => bail!("world '{}' is not a map_server plan", world.name),
    }
}

/// Pixels a plan cell becomes in [`plan_image`].
pub const PLAN_PX: u32 = 2;
/// Cells of margin around the plan's known cells in [`plan_image`].
const MARGIN_CELLS: usize = 40;

/// The plan cropped to its known cells (walls and floor) and a margin: walls dark grey, rooms tinted
/// lightly in their colours, other floor white, outside grey; [`PLAN_PX`] pixels a cell.
pub fn plan_image(world: &World) -> Result<(RgbImage, View)> {
    let map = raster(world)?;
    let (w, h) = map.size();
    let res = map.resolution_m();
    let o = map.origin();
    let (mut x0, mut y0, mut x1, mut y1) = (w, h, 0, 0);
    for iy in 0..h {
        for ix in 0..w {
            if map.cell(ix as i64, iy as i64).is_some() {
                (x0, y0, x1, y1) = (x0.min(ix), y0.min(iy), x1.max(ix + 1), y1.max(iy + 1));
            }
        }
    }
    if x1 <= x0 || y1 <= y0 {
        bail!("plan '{}' has no known cells to draw", world.name);
    }
    let (x0, y0) = (x0.saturating_sub(MARGIN_CELLS), y0.saturating_sub(MARGIN_CELLS));
    let (x1, y1) = ((x1 + MARGIN_CELLS).min(w), (y1 + MARGIN_CELLS).min(h));
    let scale = PLAN_PX;
    let (cw, ch) = (x1 - x0, y1 - y0);
    let mut img = RgbImage::new(cw as u32 * scale, ch as u32 * scale, [255, 255, 255]);
    for iy in y0..y1 {
        for ix in x0..x1 {
            let c = match map.cell(ix as i64, iy as i64) {
                Some(true) => [60, 60, 60],
                Some(false) => {
                    let p = o + Vec2::new(ix as f64 + 0.5, iy as f64 + 0.5) * res;
                    match map.label_at(p) {
                        Some(l) => tint(place_colour(l as usize - 1)),
                        None => [255, 255, 255],
                    }
                }
                None => [205, 205, 205],
            };
            for dy in 0..scale {
                for dx in 0..scale {
                    let y = (y1 - 1 - iy) as u32 * scale + dy;
                    img.blend(i64::from((ix - x0) as u32 * scale + dx), i64::from(y), c, 1.0);
                }
            }
        }
    }
    let lo = o + Vec2::new(x0 as f64, y0 as f64) * res;
    Ok((img, View { lo, px_per_m: f64::from(scale) / res, height: ch as u32 * scale }))
}

/// The plan ([`plan_image`]) with the log's wall cells in red, transformed by `plan_from_grid`, the
/// rooms' names and a caption.
pub fn overlay(
    world: &World,
    grid: &EvidenceGrid,
    plan_from_grid: &PlanTransform,
    caption: &str,
) -> Result<RgbImage> {
    let (mut img, px) = plan_image(world)?;
    let g = *grid.geometry();
    let p = grid.probabilities();
    for r in 0..g.rows {
        for c in 0..g.cols {
            if p[r * g.cols + c] > 2.0 / 3.0 {
                let (x, y) = px.px_of_world(plan_from_grid.apply(g.cell_center(r, c)));
                img.disc(x, y, 1.2, [220, 20, 20]);
            }
        }
    }
    name_rooms(&mut img, world, &px)?;
    caption_bar(img, caption)
}

/// Writes each room's name at its most interior point (the floor cell of the room farthest from the
/// room's edge), so that a ring corridor's name sits in the corridor, not in the room it surrounds.
fn name_rooms(img: &mut RgbImage, world: &World, view: &View) -> Result<()> {
    let map = raster(world)?;
    let (w, h) = map.size();
    let (res, o) = (map.resolution_m(), map.origin());
    let centre = |ix: usize, iy: usize| o + Vec2::new(ix as f64 + 0.5, iy as f64 + 0.5) * res;
    let labels: Vec<u32> = (0..h)
        .flat_map(|iy| (0..w).map(move |ix| (ix, iy)))
        .map(|(ix, iy)| map.label_at(centre(ix, iy)).unwrap_or(0))
        .collect();
    // Distance from every cell to the nearest cell of another label (rows are the map's y).
    let edge: Vec<bool> = (0..h * w)
        .map(|i| {
            let (iy, ix) = (i / w, i % w);
            labels[i] == 0
                || ix == 0
                || iy == 0
                || ix + 1 == w
                || iy + 1 == h
                || [i - 1, i + 1, i - w, i + w].iter().any(|&j| labels[j] != labels[i])
        })
        .collect();
    let depth = plantruth::align::distance_to(&edge, h, w);
    let mut best: Vec<Option<(f64, usize)>> = vec![None; world.places.len()];
    for (i, &l) in labels.iter().enumerate() {
        if let Some(b) = (l as usize).checked_sub(1).and_then(|k| best.get_mut(k)) {
            if b.is_none_or(|(d, _)| depth[i] > d) {
                *b = Some((depth[i], i));
            }
        }
    }
    for (k, b) in best.iter().enumerate() {
        if let Some((_, i)) = b {
            let (x, y) = view.px_of_world(centre(i % w, i / w));
            let col = place_colour(k);
            img.text_centred(x, y, &world.places[k].name, 13.0, [col[0] / 3, col[1] / 3, col[2] / 3])?;
        }
    }
    Ok(())
}

/// One step of a tour to draw: where the robot was, where the filter put it, its particles, and the
/// legend's line.
pub struct TourStep {
    pub truth_m: Vec2,
    pub estimate_m: Vec2,
    pub particles_m: Vec<Vec2>,
    pub label: String,
}

/// Colours of the drawn steps, in order (distinct from the rooms' light tints).
const STEP_COLOURS: [[u8; 3]; 4] = [[31, 119, 180], [230, 120, 0], [44, 160, 44], [148, 60, 170]];

/// The plan with a tour's steps: each step's particles as small dots in its colour, the true start as
/// a black ring, the estimate as a disc of the step's colour ringed in black, the true path as a grey
/// line, the rooms' names, a legend below the plan (one line a step) and a caption. At most four steps.
pub fn tour_particles(world: &World, steps: &[TourStep], caption: &str) -> Result<RgbImage> {
    let (mut img, view) = plan_image(world)?;
    name_rooms(&mut img, world, &view)?;
    let steps = &steps[..steps.len().min(STEP_COLOURS.len())];
    for w in steps.windows(2) {
        img.line(view.px_of_world(w[0].truth_m), view.px_of_world(w[1].truth_m), 2.0, [120, 120, 120]);
    }
    for (s, col) in steps.iter().zip(STEP_COLOURS) {
        for p in &s.particles_m {
            let (x, y) = view.px_of_world(*p);
            img.disc(x, y, 1.6, col);
        }
    }
    for (s, col) in steps.iter().zip(STEP_COLOURS) {
        let (x, y) = view.px_of_world(s.truth_m);
        img.disc(x, y, 7.0, [0, 0, 0]);
        img.disc(x, y, 5.0, [255, 255, 255]);
        let (x, y) = view.px_of_world(s.estimate_m);
        img.disc(x, y, 5.5, [0, 0, 0]);
        img.disc(x, y, 4.0, col);
    }
    // The legend below the plan (over it, it would hide rooms): one line a step, then the marks.
    let line_px = 22u32;
    let lines = steps.len() as u32 + 1;
    let mut out = RgbImage::new(img.width, img.height + line_px * lines + 8, [255, 255, 255]);
    out.pixels[..img.pixels.len()].copy_from_slice(&img.pixels);
    let centre = f64::from(img.width) / 2.0;
    for (k, (s, col)) in steps.iter().zip(STEP_COLOURS).enumerate() {
        let y = f64::from(img.height + 4 + line_px * k as u32) + f64::from(line_px) / 2.0;
        out.disc(centre - 230.0, y, 5.0, col);
        out.text_centred(centre, y, &s.label, 14.0, [0, 0, 0])?;
    }
    let y = f64::from(img.height + 4 + line_px * steps.len() as u32) + f64::from(line_px) / 2.0;
    out.disc(centre - 230.0, y, 7.0, [0, 0, 0]);
    out.disc(centre - 230.0, y, 5.0, [255, 255, 255]);
    out.text_centred(
        centre,
        y,
        "ring: true start; disc: the estimate; grey: the steps joined",
        14.0,
        [0, 0, 0],
    )?;
    caption_bar(out, caption)
}

/// The image with a white band below holding `text` (one line, centred).
pub fn caption_bar(img: RgbImage, text: &str) -> Result<RgbImage> {
    let band = 34u32;
    let mut out = RgbImage::new(img.width, img.height + band, [255, 255, 255]);
    let row = img.width as usize * 3;
    out.pixels[..img.pixels.len()].copy_from_slice(&img.pixels);
    debug_assert_eq!(img.pixels.len(), row * img.height as usize);
    out.text_centred(
        f64::from(img.width) / 2.0,
        f64::from(img.height) + f64::from(band) / 2.0,
        text,
        18.0,
        [0, 0, 0],
    )?;
    Ok(out)
}

fn tint(c: [u8; 3]) -> [u8; 3] {
    c.map(|v| (255.0 - (255.0 - f64::from(v)) * 0.25).round() as u8)
}
