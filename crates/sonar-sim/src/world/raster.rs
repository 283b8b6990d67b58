//! Raster worlds from ROS map_server files (YAML + PGM or PNG), with places from a label image.
//!
//! map_server semantics: with `negate: 0` a pixel value `v` (0..255) means occupancy
//! `p = (255 - v) / 255`; `p > occupied_thresh` is occupied, `p < free_thresh` is free, anything else
//! unknown. Image row 0 is the top of the map (largest y); `origin` is the pose of the lower-left pixel.
//! Unknown cells block rays and are never free for the robot (they are outside the mapped building).

use super::{normalise_adjacency, Geometry, Hit, Place, RayCaster, Region, World};
use crate::error::{Result, SimError};
use crate::geom::Vec2;
use std::collections::VecDeque;
use std::path::{Path, PathBuf};

/// Largest image side we accept, pixels (a 20 000 x 20 000 map is 400 MB of cells).
pub const MAX_IMAGE_SIDE: u32 = 20_000;

const FREE: u8 = 0;
const OCCUPIED: u8 = 1;
const UNKNOWN: u8 = 2;

/// The fields of a map_server YAML file.
#[derive(Debug, Clone, PartialEq)]
pub struct MapYaml {
    /// Image path, relative to the YAML file's folder unless absolute.
    pub image: PathBuf,
    /// Metres per pixel.
    pub resolution_m: f64,
    /// Pose of the lower-left pixel `[x, y, yaw]`.
    pub origin: [f64; 3],
    /// Whether black means free.
    pub negate: bool,
    /// Occupancy above which a pixel is occupied.
    pub occupied_thresh: f64,
    /// Occupancy below which a pixel is free.
    pub free_thresh: f64,
    /// `trinary`, `scale` or `raw`; only `trinary` and `scale` are read as occupancy.
    pub mode: String,
}

impl MapYaml {
    /// Parses the flat `key: value` subset of YAML that map_server files use.
    pub fn parse(text: &str, path: &Path) -> Result<Self> {
        let err = |line: usize, reason: String| SimError::MapYaml { path: path.to_path_buf(), line, reason };
        let mut image = None;
        let mut resolution = None;
        let mut origin = None;
        let mut negate = false;
        let mut occ = 0.65;
        let mut free = 0.196;
        let mut mode = "trinary".to_string();
        for (i, raw) in text.lines().enumerate() {
            let ln = i + 1;
            let line = strip_comment(raw).trim();
            if line.is_empty() || line == "---" {
                continue;
            }
            let (key, value) = line
                .split_once(':')
                .ok_or_else(|| err(ln, format!("expected 'key: value', found '{line}'")))?;
            let key = key.trim();
            let value = value.trim().trim_matches('"').trim_matches('\'');
            let num = |v: &str| -> Result<f64> {
                v.trim()
                    .parse::<f64>()
                    .ok()
                    .filter(|x| x.is_finite())
                    .ok_or_else(|| err(ln, format!("{key}: '{v}' is not a finite number")))
            };
            match key {
                "image" => {
                    if value.is_empty() {
                        return Err(err(ln, "image: empty path".into()));
                    }
                    image = Some(PathBuf::from(value));
                }
                "resolution" => {
                    let r = num(value)?;
                    if r <= 0.0 {
                        return Err(err(ln, format!("resolution must be positive, found {r}")));
                    }
                    resolution = Some(r);
                }
                "origin" => {
                    let inner = value
                        .strip_prefix('[')
                        .and_then(|v| v.strip_suffix(']'))
                        .ok_or_else(|| err(ln, format!("origin must be [x, y, yaw], found '{value}'")))?;
                    let parts: Vec<&str> = inner.split(',').collect();
                    if parts.len() != 3 {
                        return Err(err(ln, format!("origin needs 3 numbers, found {}", parts.len())));
                    }
                    origin = Some([num(parts[0])?, num(parts[1])?, num(parts[2])?]);
                }
                "negate" => {
                    negate = match value {
                        "0" | "false" | "False" => false,
                        "1" | "true" | "True" => true,
                        _ => return Err(err(ln, format!("negate must be 0 or 1, found '{value}'"))),
                    }
                }
                "occupied_thresh" => occ = num(value)?,
                "free_thresh" => free = num(value)?,
                "mode" => mode = value.to_string(),
                _ => {} // other keys are allowed and ignored, as map_server does
            }
        }
        let image = image.ok_or_else(|| err(0, "missing key 'image'".into()))?;
        let resolution_m = resolution.ok_or_else(|| err(0, "missing key 'resolution'".into()))?;
        let origin = origin.ok_or_else(|| err(0, "missing key 'origin'".into()))?;
        if !(0.0..=1.0).contains(&free) || !(0.0..=1.0).contains(&occ) || free >= occ {
            return Err(err(
                0,
                format!(
                    "thresholds must satisfy 0 <= free_thresh < occupied_thresh <= 1, found {free} and {occ}"
                ),
            ));
        }
        if !matches!(mode.as_str(), "trinary" | "scale" | "raw") {
            return Err(err(0, format!("mode must be trinary, scale or raw, found '{mode}'")));
        }
        if origin[2].abs() > 1e-9 {
            return Err(err(0, "a rotated origin (yaw != 0) is not supported".into()));
        }
        Ok(Self { image, resolution_m, origin, negate, occupied_thresh: occ, free_thresh: free, mode })
    }
}

fn strip_comment(line: &str) -> &str {
    match line.find('#') {
        Some(i) => &line[..i],
        None => line,
    }
}

/// An 8-bit grey image, row 0 at the top.
#[derive(Debug, Clone)]
pub(crate) struct GreyImage {
    pub width: u32,
    pub height: u32,
    pub pixels: Vec<u8>,
}

/// Reads an 8-bit grey image from PNG (any colour type, reduced to grey) or binary/ASCII PGM.
pub(crate) fn read_grey_image(bytes: &[u8], path: &Path) -> Result<GreyImage> {
    let err = |reason: String| SimError::Image { path: path.to_path_buf(), reason };
    if bytes.starts_with(b"\x89PNG") {
        let mut decoder = png::Decoder::new(std::io::Cursor::new(bytes));
        decoder.set_transformations(png::Transformations::EXPAND | png::Transformations::STRIP_16);
        let mut reader = decoder.read_info().map_err(|e| err(format!("PNG: {e}")))?;
        let info = reader.info();
        let (w, h) = (info.width, info.height);
        check_dims(w, h).map_err(err)?;
        let size = reader.output_buffer_size().ok_or_else(|| err("PNG: image too large".into()))?;
        let mut buf = vec![0; size];
        let frame = reader.next_frame(&mut buf).map_err(|e| err(format!("PNG: {e}")))?;
        let channels = frame.color_type.samples();
        let mut pixels = Vec::with_capacity((w * h) as usize);
        for row in 0..h as usize {
            let line = &buf[row * frame.line_size..(row + 1) * frame.line_size];
            for col in 0..w as usize {
                let px = &line[col * channels..(col + 1) * channels];
                let v = if channels >= 3 {
                    ((u32::from(px[0]) * 299 + u32::from(px[1]) * 587 + u32::from(px[2]) * 114) / 1000) as u8
                } else {
                    px[0]
                };
                pixels.push(v);
            }
        }
        Ok(GreyImage { width: w, height: h, pixels })
    } else if bytes.starts_with(b"P5") || bytes.starts_with(b"P2") {
        read_pgm(bytes).map_err(err)
    } else {
        Err(err("not a PNG or PGM image".into()))
    }
}

fn check_dims(w: u32, h: u32) -> std::result::Result<(), String> {
    if w == 0 || h == 0 {
        return Err(format!("empty image ({w} x {h})"));
    }
    if w > MAX_IMAGE_SIDE || h > MAX_IMAGE_SIDE {
        return Err(format!("image {w} x {h} exceeds the limit of {MAX_IMAGE_SIDE} pixels a side"));
    }
    Ok(())
}

fn read_pgm(bytes: &[u8]) -> std::result::Result<GreyImage, String> {
    let binary = bytes.starts_with(b"P5");
    // Header tokens: magic, width, height, maxval, separated by whitespace and comments.
    let mut pos = 2;
    let mut fields = [0u32; 3];
    for f in fields.iter_mut() {
        loop {
            while pos < bytes.len() && bytes[pos].is_ascii_whitespace() {
                pos += 1;
            }
            if pos < bytes.len() && bytes[pos] == b'#' {
                while pos < bytes.len() && bytes[pos] != b'\n' {
                    pos += 1;
                }
                continue;
            }
            break;
        }
        let start = pos;
        while pos < bytes.len() && bytes[pos].is_ascii_digit() {
            pos += 1;
        }
        *f = std::str::from_utf8(&bytes[start..pos])
            .ok()
            .and_then(|s| s.parse().ok())
            .ok_or("PGM: malformed header")?;
    }
    let [w, h, maxval] = fields;
    check_dims(w, h)?;
    if maxval == 0 || maxval > 255 {
        return Err(format!("PGM: only 8-bit images are supported (maxval {maxval})"));
    }
    let n = w as usize * h as usize;
    let scale = |v: u32| ((v.min(maxval) * 255) / maxval) as u8;
    let pixels = if binary {
        pos += 1; // single whitespace after maxval
        let data = bytes.get(pos..pos + n).ok_or_else(|| {
            format!("PGM: truncated, {} of {n} pixel bytes", bytes.len().saturating_sub(pos))
        })?;
        data.iter().map(|&v| scale(u32::from(v))).collect()
    } else {
        let text = std::str::from_utf8(&bytes[pos..]).map_err(|_| "PGM: not ASCII")?;
        let v: Vec<u8> = text
            .split_ascii_whitespace()
            .take(n)
            .map(|t| t.parse::<u32>().map(scale).map_err(|_| format!("PGM: bad pixel '{t}'")))
            .collect::<std::result::Result<_, _>>()?;
        if v.len() != n {
            return Err(format!("PGM: truncated, {} of {n} pixels", v.len()));
        }
        v
    };
    Ok(GreyImage { width: w, height: h, pixels })
}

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

fn read_file(path: &Path) -> Result<Vec<u8>> {
    std::fs::read(path).map_err(|source| SimError::Io { path: path.to_path_buf(), source })
}

/// Loads a raster world from a map_server YAML file, with places from a ground-truth segmentation image
/// (each white connected region of at least [`MIN_PLACE_AREA_M2`] is one place).
///
/// `labels`: the segmentation image; `None` looks for `STEM_gt_segmentation.png` beside the map image,
/// and without one the world has no places.
pub fn load_map_world(yaml_path: &Path, labels: Option<&Path>) -> Result<World> {
    let text = String::from_utf8(read_file(yaml_path)?).map_err(|_| SimError::MapYaml {
        path: yaml_path.to_path_buf(),
        line: 0,
        reason: "not UTF-8 text".into(),
    })?;
    let yaml = MapYaml::parse(&text, yaml_path)?;
    let dir = yaml_path.parent().unwrap_or(Path::new("."));
    let image_path = if yaml.image.is_absolute() { yaml.image.clone() } else { dir.join(&yaml.image) };
    let img = read_grey_image(&read_file(&image_path)?, &image_path)?;
    let mut map = RasterMap::from_image(&img, &yaml);
    let label_path = match labels {
        Some(p) => Some(p.to_path_buf()),
        None => {
            let stem = image_path.file_stem().and_then(|s| s.to_str()).unwrap_or("");
            let guess = image_path.with_file_name(format!("{stem}_gt_segmentation.png"));
            guess.exists().then_some(guess)
        }
    };
    let mut places = Vec::new();
    let mut adjacency = Vec::new();
    if let Some(lp) = label_path {
        let limg = read_grey_image(&read_file(&lp)?, &lp)?;
        if (limg.width, limg.height) != (img.width, img.height) {
            return Err(SimError::Image {
                path: lp,
                reason: format!(
                    "label image is {} x {} but the map is {} x {}",
                    limg.width, limg.height, img.width, img.height
                ),
            });
        }
        (places, adjacency) = label_places(&mut map, &limg);
    }
    let name = yaml_path.file_stem().and_then(|s| s.to_str()).unwrap_or("map").to_string();
    Ok(World { name, geometry: Geometry::Raster(map), places, adjacency })
}

/// Connected white regions of the label image become places; regions that meet through free map cells
/// within a short distance (a doorway) are adjacent.
fn label_places(map: &mut RasterMap, limg: &GreyImage) -> (Vec<Place>, Vec<(usize, usize)>) {
    let (w, h) = (map.width, map.height);
    // Label image in map orientation (row 0 at the bottom), white = candidate.
    let white = |ix: usize, iy: usize| limg.pixels[(h - 1 - iy) * w + ix] >= 250;
    let mut comp = vec![0u32; w * h];
    let mut regions: Vec<(u32, Vec<usize>)> = Vec::new();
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
            let mut members = vec![idx];
            comp[idx] = next;
            let mut q = VecDeque::from([idx]);
            while let Some(i) = q.pop_front() {
                let (x, y) = (i % w, i / w);
                let nbrs = [(x.wrapping_sub(1), y), (x + 1, y), (x, y.wrapping_sub(1)), (x, y + 1)];
                for (nx, ny) in nbrs {
                    if nx < w && ny < h {
                        let j = ny * w + nx;
                        if comp[j] == 0 && white(nx, ny) {
                            comp[j] = next;
                            members.push(j);
                            q.push_back(j);
                        }
                    }
                }
            }
            regions.push((next, members));
        }
    }
    let cell_area = map.resolution_m * map.resolution_m;
    let mut places = Vec::new();
    let mut label_of_comp = vec![0u32; next as usize + 1];
    for (c, members) in &regions {
        let area = members.len() as f64 * cell_area;
        if area < MIN_PLACE_AREA_M2 {
            continue;
        }
        let label = places.len() as u32 + 1;
        label_of_comp[*c as usize] = label;
        let (mut x0, mut y0, mut x1, mut y1) = (usize::MAX, usize::MAX, 0, 0);
        for &i in members {
            let (x, y) = (i % w, i / w);
            x0 = x0.min(x);
            x1 = x1.max(x);
            y0 = y0.min(y);
            y1 = y1.max(y);
        }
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

    #[test]
    fn yaml_parses_map_server_file() {
        let y = MapYaml::parse(
            "image: m.png\nresolution: 0.05  # c\norigin: [1.0, -2.5, 0.0]\nnegate: 0\noccupied_thresh: 0.65\nfree_thresh: 0.196\n",
            Path::new("m.yaml"),
        );
        let y = y.unwrap_or_else(|e| panic!("{e}"));
        assert_eq!(y.origin, [1.0, -2.5, 0.0]);
        assert_eq!(y.resolution_m, 0.05);
    }

    #[test]
    fn yaml_errors_name_the_problem() {
        let e = MapYaml::parse("image: m.png\nresolution: -1\norigin: [0,0,0]\n", Path::new("m.yaml"));
        let msg = e.err().map(|e| e.to_string()).unwrap_or_default();
        assert!(msg.contains("line 2") && msg.contains("resolution"), "{msg}");
        let e = MapYaml::parse("image: m.png\norigin: [0,0,0]\n", Path::new("m.yaml"));
        assert!(e.err().map(|e| e.to_string()).unwrap_or_default().contains("resolution"));
        let e = MapYaml::parse("just garbage", Path::new("m.yaml"));
        assert!(e.is_err());
    }

    #[test]
    fn pgm_reads_and_rejects_truncation() {
        let mut f = b"P5\n# c\n3 2\n255\n".to_vec();
        f.extend_from_slice(&[0, 128, 255, 255, 0, 10]);
        let img = read_pgm(&f).unwrap_or_else(|e| panic!("{e}"));
        assert_eq!((img.width, img.height), (3, 2));
        assert_eq!(img.pixels[1], 128);
        assert!(read_pgm(&f[..f.len() - 1]).is_err());
    }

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
