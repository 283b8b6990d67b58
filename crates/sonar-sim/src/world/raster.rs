//! Raster worlds from ROS map_server files (YAML + PGM or PNG, read by [`sensorlog::map_server`]), with
//! places from a label image.
//!
//! Unknown cells block rays and are never free for the robot (they are outside the mapped building).

use super::{normalise_adjacency, Geometry, Hit, Place, RayCaster, Region, World};
use crate::error::Result;
use sensorlog::input::Limit;
use sensorlog::map_server::{read_grey_image, GreyImage, MapYaml};
use sensorlog::{LogError, Vec2};
use std::collections::VecDeque;
use std::path::Path;

const FREE: u8 = 0;
const OCCUPIED: u8 = 1;
const UNKNOWN: u8 = 2;

/// An occupancy raster. Cell `(ix, iy)` covers `x in origin_x + [ix, ix+1) * res`,
/// `y in origin_y + [iy, iy+1) * res` (row 0 is the *bottom* here, unlike the image).
#[derive(Debug, Clone)]
pub struct RasterMap {
    width: usize,
    height: usize,
    resolution_m: f64,
    origin: Vec2,
    cells: Vec<u8>,
    labels: Vec<u32>,
}

impl RasterMap {
    /// Builds a map from an image (row 0 at the top) and the YAML semantics.
    pub(crate) fn from_image(img: &GreyImage, yaml: &MapYaml) -> Self {
        let (w, h) = (img.width as usize, img.height as usize);
        let mut cells = vec![UNKNOWN; w * h];
        for row in 0..h {
            for col in 0..w {
                let v = f64::from(img.pixels[row * w + col]);
                let p = if yaml.negate { v / 255.0 } else { (255.0 - v) / 255.0 };
                let c = if p > yaml.occupied_thresh {
                    OCCUPIED
                } else if p < yaml.free_thresh {
                    FREE
                } else {
                    UNKNOWN
                };
                cells[(h - 1 - row) * w + col] = c;
            }
        }
        Self {
            width: w,
            height: h,
            resolution_m: yaml.resolution_m,
            origin: Vec2::new(yaml.origin[0], yaml.origin[1]),
            cells,
            labels: vec![0; w * h],
        }
    }

    /// The same raster with metres multiplied by `factor` (resolution and origin): a plan whose stated
    /// resolution was found wrong, read at its true scale.
    pub fn scaled(&self, factor: f64) -> Self {
        Self { resolution_m: self.resolution_m * factor, origin: self.origin * factor, ..self.clone() }
    }

    /// Width and height in cells.
    pub fn size(&self) -> (usize, usize) {
        (self.width, self.height)
    }

    /// Metres per cell.
    pub fn resolution_m(&self) -> f64 {
        self.resolution_m
    }

    /// World position of the lower-left corner of cell (0, 0).
    pub fn origin(&self) -> Vec2 {
        self.origin
    }

    /// The smallest box, world metres, holding every known (free or occupied) cell: what a picture of
    /// the plan needs to show (a plan image is often mostly unknown margin); the whole map when no cell
    /// is known.
    pub fn known_bounds(&self) -> (Vec2, Vec2) {
        let (mut x0, mut y0, mut x1, mut y1) = (usize::MAX, usize::MAX, 0, 0);
        for (iy, row) in self.cells.chunks_exact(self.width.max(1)).enumerate() {
            let Some(first) = row.iter().position(|&c| c != UNKNOWN) else { continue };
            let last = row.iter().rposition(|&c| c != UNKNOWN).unwrap_or(first);
            (x0, x1) = (x0.min(first), x1.max(last));
            (y0, y1) = (y0.min(iy), y1.max(iy));
        }
        if x0 == usize::MAX {
            return self.bounds();
        }
        let at = |ix: usize, iy: usize| self.origin + Vec2::new(ix as f64, iy as f64) * self.resolution_m;
        (at(x0, y0), at(x1 + 1, y1 + 1))
    }

    /// Whether cell `(ix, iy)` is occupied (`Some(true)`), free (`Some(false)`) or unknown/outside (`None`).
    pub fn cell(&self, ix: i64, iy: i64) -> Option<bool> {
        if ix < 0 || iy < 0 || ix as usize >= self.width || iy as usize >= self.height {
            return None;
        }
        match self.cells[iy as usize * self.width + ix as usize] {
            FREE => Some(false),
            OCCUPIED => Some(true),
            _ => None,
        }
    }

    fn blocks(&self, ix: i64, iy: i64) -> bool {
        self.cell(ix, iy) != Some(false)
    }

    fn cell_of(&self, p: Vec2) -> (i64, i64) {
        (
            ((p.x - self.origin.x) / self.resolution_m).floor() as i64,
            ((p.y - self.origin.y) / self.resolution_m).floor() as i64,
        )
    }

    /// The place label at `p` (0 = none).
    pub fn label_at(&self, p: Vec2) -> Option<u32> {
        let (ix, iy) = self.cell_of(p);
        if ix < 0 || iy < 0 || ix as usize >= self.width || iy as usize >= self.height {
            return None;
        }
        match self.labels[iy as usize * self.width + ix as usize] {
            0 => None,
            l => Some(l),
        }
    }

    /// Surface normal estimated from the occupancy of a 5 x 5 neighbourhood: the direction from the
    /// occupied mass toward free space. `None` where the neighbourhood is symmetric.
    fn estimate_normal(&self, ix: i64, iy: i64) -> Option<Vec2> {
        let mut g = Vec2::default();
        for dy in -2i64..=2 {
            for dx in -2i64..=2 {
                if (dx, dy) != (0, 0) && self.blocks(ix + dx, iy + dy) {
                    let w = 1.0 / ((dx * dx + dy * dy) as f64).sqrt();
                    g = g + Vec2::new(dx as f64, dy as f64) * w;
                }
            }
        }
        let n = -g;
        (n.norm() > 1e-6).then(|| n.normalized())
    }
}

impl RayCaster for RasterMap {
    fn cast(&self, origin: Vec2, dir: Vec2, max_range_m: f64) -> Option<Hit> {
        let res = self.resolution_m;
        let (mut cx, mut cy) = self.cell_of(origin);
        if self.blocks(cx, cy) {
            return Some(Hit { distance_m: 0.0, normal: -dir });
        }
        let step_x: i64 = if dir.x >= 0.0 { 1 } else { -1 };
        let step_y: i64 = if dir.y >= 0.0 { 1 } else { -1 };
        let bx = self.origin.x + (cx + i64::from(step_x > 0)) as f64 * res;
        let by = self.origin.y + (cy + i64::from(step_y > 0)) as f64 * res;
        let mut t_max_x = if dir.x != 0.0 { (bx - origin.x) / dir.x } else { f64::INFINITY };
        let mut t_max_y = if dir.y != 0.0 { (by - origin.y) / dir.y } else { f64::INFINITY };
        let t_dx = if dir.x != 0.0 { res / dir.x.abs() } else { f64::INFINITY };
        let t_dy = if dir.y != 0.0 { res / dir.y.abs() } else { f64::INFINITY };
        loop {
            let (t, face) = if t_max_x < t_max_y {
                cx += step_x;
                let t = t_max_x;
                t_max_x += t_dx;
                (t, Vec2::new(-step_x as f64, 0.0))
            } else {
                cy += step_y;
                let t = t_max_y;
                t_max_y += t_dy;
                (t, Vec2::new(0.0, -step_y as f64))
            };
            if t >= max_range_m {
                return None;
            }
            if self.blocks(cx, cy) {
                let normal = self.estimate_normal(cx, cy).filter(|n| n.dot(dir) < 0.0).unwrap_or(face);
                return Some(Hit { distance_m: t, normal });
            }
        }
    }

    fn is_clear(&self, p: Vec2, radius_m: f64) -> bool {
        let r_cells = (radius_m / self.resolution_m).ceil() as i64;
        let (cx, cy) = self.cell_of(p);
        let r2 = (radius_m / self.resolution_m).powi(2);
        for dy in -r_cells..=r_cells {
            for dx in -r_cells..=r_cells {
                if ((dx * dx + dy * dy) as f64) <= r2 && self.blocks(cx + dx, cy + dy) {
                    return false;
                }
            }
        }
        true
    }

    fn bounds(&self) -> (Vec2, Vec2) {
        (self.origin, self.origin + Vec2::new(self.width as f64, self.height as f64) * self.resolution_m)
    }
}

/// Minimum area of a labelled region to count as a place, square metres.
pub const MIN_PLACE_AREA_M2: f64 = 1.0;

fn read_file(path: &Path, limit: Limit) -> Result<Vec<u8>> {
    Ok(sensorlog::input::read_file(path, limit)?)
}

/// Loads a raster world from a map_server YAML file, with places from a ground-truth segmentation image
/// (each white connected region of at least [`MIN_PLACE_AREA_M2`] is one place).
///
/// `labels`: the segmentation image; `None` looks for `STEM_gt_segmentation.png` beside the map image,
/// and without one the world has no places.
pub fn load_map_world(yaml_path: &Path, labels: Option<&Path>) -> Result<World> {
    load_map_world_as(yaml_path, labels, false)
}

/// The furnished plan of a map_server plan: its geometry from `NAME_furnitures.png` beside the plan's
/// image `NAME.png` (the IPA plans' furniture and clutter drawn in; the same size), its rooms from the
/// bare plan's ground truth (`labels`, by default `NAME_gt_segmentation.png` beside the plan's image).
/// The world is named `NAME (furnished)`.
pub fn load_furnished_map_world(yaml_path: &Path, labels: Option<&Path>) -> Result<World> {
    load_map_world_as(yaml_path, labels, true)
}

fn load_map_world_as(yaml_path: &Path, labels: Option<&Path>, furnished: bool) -> Result<World> {
    let text = String::from_utf8(read_file(yaml_path, Limit::MapYaml)?).map_err(|_| LogError::MapYaml {
        path: yaml_path.to_path_buf(),
        line: None,
        reason: "not UTF-8 text".into(),
    })?;
    let yaml = MapYaml::parse(&text, yaml_path)?;
    let dir = yaml_path.parent().unwrap_or(Path::new("."));
    let image_path = if yaml.image.is_absolute() { yaml.image.clone() } else { dir.join(&yaml.image) };
    let stem = image_path.file_stem().and_then(|s| s.to_str()).unwrap_or("").to_string();
    let sensed_path = if furnished {
        image_path.with_file_name(format!("{stem}_furnitures.png"))
    } else {
        image_path.clone()
    };
    let img = read_grey_image(&read_file(&sensed_path, Limit::Image)?, &sensed_path)?;
    if furnished {
        // The bare plan's size is the rooms' frame: the furnished image must match it.
        let plan = read_grey_image(&read_file(&image_path, Limit::Image)?, &image_path)?;
        let bare = (plan.width, plan.height);
        if bare != (img.width, img.height) {
            return Err(LogError::Image {
                path: sensed_path,
                reason: format!(
                    "furnished image is {} x {} but the plan's image is {} x {}",
                    img.width, img.height, bare.0, bare.1
                ),
            }
            .into());
        }
    }
    let mut map = RasterMap::from_image(&img, &yaml);
    let label_path = match labels {
        Some(p) => Some(p.to_path_buf()),
        None => {
            let guess = image_path.with_file_name(format!("{stem}_gt_segmentation.png"));
            // A name that is there but cannot be followed (a symlink loop, a dangling link) is an error,
            // not "no places".
            std::fs::symlink_metadata(&guess).is_ok().then_some(guess)
        }
    };
    let mut places = Vec::new();
    let mut adjacency = Vec::new();
    if let Some(lp) = label_path {
        let limg = read_grey_image(&read_file(&lp, Limit::Image)?, &lp)?;
        if (limg.width, limg.height) != (img.width, img.height) {
            return Err(LogError::Image {
                path: lp,
                reason: format!(
                    "label image is {} x {} but the map is {} x {}",
                    limg.width, limg.height, img.width, img.height
                ),
            }
            .into());
        }
        (places, adjacency) = label_places(&mut map, &limg);
    }
    let mut name = yaml_path.file_stem().and_then(|s| s.to_str()).unwrap_or("map").to_string();
    if furnished {
        name.push_str(" (furnished)");
    }
    Ok(World { name, geometry: Geometry::Raster(map), places, adjacency })
}

/// Connected white regions of the label image become places; regions that meet through free map cells
/// within a short distance (a doorway) are adjacent.
fn label_places(map: &mut RasterMap, limg: &GreyImage) -> (Vec<Place>, Vec<(usize, usize)>) {
    let (w, h) = (map.width, map.height);
    // Label image in map orientation (row 0 at the bottom), white = candidate.
    let white = |ix: usize, iy: usize| limg.pixels[(h - 1 - iy) * w + ix] >= 250;
    let mut comp = vec![0u32; w * h];
    // Each region's component, cell count and bounding box (x0, y0, x1, y1): no list of its cells, so
    // memory stays a few bytes a pixel.
    let mut regions: Vec<(u32, usize, [usize; 4])> = Vec::new();
    let mut next = 0u32;
    // Scan in image order (top-left first) so place numbering reads like the picture.
    for row in 0..h {
        let iy = h - 1 - row;
        for ix in 0..w {
            let idx = iy * w + ix;
            if comp[idx] != 0 || !white(ix, iy) {
                continue;
            }
            next += 1;
            let (mut count, mut bbox) = (0usize, [ix, iy, ix, iy]);
            comp[idx] = next;
            let mut q = VecDeque::from([idx]);
            while let Some(i) = q.pop_front() {
                let (x, y) = (i % w, i / w);
                count += 1;
                bbox = [bbox[0].min(x), bbox[1].min(y), bbox[2].max(x), bbox[3].max(y)];
                let nbrs = [(x.wrapping_sub(1), y), (x + 1, y), (x, y.wrapping_sub(1)), (x, y + 1)];
                for (nx, ny) in nbrs {
                    if nx < w && ny < h {
                        let j = ny * w + nx;
                        if comp[j] == 0 && white(nx, ny) {
                            comp[j] = next;
                            q.push_back(j);
                        }
                    }
                }
            }
            regions.push((next, count, bbox));
        }
    }
    let cell_area = map.resolution_m * map.resolution_m;
    let mut places = Vec::new();
    let mut label_of_comp = vec![0u32; next as usize + 1];
    for &(c, count, [x0, y0, x1, y1]) in &regions {
        let area = count as f64 * cell_area;
        if area < MIN_PLACE_AREA_M2 {
            continue;
        }
        let label = places.len() as u32 + 1;
        label_of_comp[c as usize] = label;
        let lo = map.origin + Vec2::new(x0 as f64, y0 as f64) * map.resolution_m;
        let hi = map.origin + Vec2::new((x1 + 1) as f64, (y1 + 1) as f64) * map.resolution_m;
        places.push(Place {
            name: format!("room-{label:02}"),
            description: format!("ground-truth region {label} ({area:.1} m2)"),
            region: Region::Label(label),
            bbox: (lo, hi),
            area_m2: area,
        });
    }
    for (i, c) in comp.iter().enumerate() {
        map.labels[i] = label_of_comp[*c as usize];
    }
    // Adjacency: grow every place through free map cells for up to 0.5 m; where two fronts meet, the
    // places connect (the segmentation's door lines are free in the plan).
    let max_steps = (0.5 / map.resolution_m).ceil() as u32;
    let mut owner = map.labels.clone();
    let mut dist = vec![u32::MAX; w * h];
    let mut q = VecDeque::new();
    for (i, &l) in owner.iter().enumerate() {
        if l != 0 {
            dist[i] = 0;
            q.push_back(i);
        }
    }
    let mut pairs = Vec::new();
    while let Some(i) = q.pop_front() {
        let (x, y) = (i % w, i / w);
        let nbrs = [(x.wrapping_sub(1), y), (x + 1, y), (x, y.wrapping_sub(1)), (x, y + 1)];
        for (nx, ny) in nbrs {
            if nx >= w || ny >= h {
                continue;
            }
            let j = ny * w + nx;
            if map.cells[j] != FREE {
                continue;
            }
            if owner[j] == 0 {
                if dist[i] < max_steps {
                    owner[j] = owner[i];
                    dist[j] = dist[i] + 1;
                    q.push_back(j);
                }
            } else if owner[j] != owner[i] {
                pairs.push((owner[i] as usize - 1, owner[j] as usize - 1));
            }
        }
    }
    (places, normalise_adjacency(pairs))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn square_room(side_px: usize, res: f64) -> RasterMap {
        // A free square with a one-pixel occupied border.
        let mut pixels = vec![255u8; side_px * side_px];
        for i in 0..side_px {
            for j in [0, side_px - 1] {
                pixels[i * side_px + j] = 0;
                pixels[j * side_px + i] = 0;
            }
        }
        let img = GreyImage { width: side_px as u32, height: side_px as u32, pixels };
        let yaml = MapYaml {
            image: "x".into(),
            resolution_m: res,
            origin: [0.0, 0.0, 0.0],
            negate: false,
            occupied_thresh: 0.65,
            free_thresh: 0.196,
            mode: "trinary".into(),
        };
        RasterMap::from_image(&img, &yaml)
    }

    #[test]
    fn raster_cast_hits_wall_with_normal() {
        let m = square_room(100, 0.05); // 5 m room, inner wall faces at 0.05 and 4.95
        let h = m.cast(Vec2::new(2.5, 2.5), Vec2::new(1.0, 0.0), 10.0);
        let h = h.unwrap_or_else(|| panic!("no hit"));
        assert!((h.distance_m - 2.45).abs() < 1e-9, "{}", h.distance_m);
        assert!((h.normal.x + 1.0).abs() < 1e-6 && h.normal.y.abs() < 1e-6, "{:?}", h.normal);
        assert!(m.is_clear(Vec2::new(2.5, 2.5), 1.0));
        assert!(!m.is_clear(Vec2::new(0.2, 2.5), 0.3));
    }
}
