//! ROS map_server maps: the YAML file (`image`, `resolution`, `origin`, `negate`, `occupied_thresh`,
//! `free_thresh`, `mode`) and its PGM or PNG image, read and written.
//!
//! map_server semantics: with `negate: 0` a pixel value `v` (0..255) means occupancy
//! `p = (255 - v) / 255`; `p > occupied_thresh` is occupied, `p < free_thresh` is free, anything else
//! unknown. Image row 0 is the top of the map (largest y); `origin` is the pose of the lower-left pixel.
//! This module only turns bytes into values and back; the caller reads and writes the files.

use crate::error::{LogError, Result};
use serde_saphyr::{MessageFormatter, Spanned};
use std::path::{Path, PathBuf};

/// map_server's default occupied threshold (also what exported YAML states).
pub const DEFAULT_OCCUPIED_THRESH: f64 = 0.65;
/// map_server's default free threshold (also what exported YAML states).
pub const DEFAULT_FREE_THRESH: f64 = 0.196;

/// Largest image side we accept, pixels (a 20 000 x 20 000 map is 400 MB of cells).
pub const MAX_IMAGE_SIDE: u32 = 20_000;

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

/// The file as YAML says it, each value with where it stands.
#[derive(serde::Deserialize)]
struct RawMapYaml {
    image: Spanned<String>,
    resolution: Spanned<f64>,
    origin: Spanned<Vec<f64>>,
    negate: Option<Spanned<Negate>>,
    occupied_thresh: Option<Spanned<f64>>,
    free_thresh: Option<Spanned<f64>>,
    mode: Option<Spanned<String>>,
}

/// map_server writes `negate` as 0 or 1; YAML's booleans mean the same.
#[derive(serde::Deserialize)]
#[serde(untagged)]
enum Negate {
    Flag(bool),
    Number(i64),
}

impl MapYaml {
    /// Parses a map_server YAML file (one document; keys other than map_server's are ignored, as
    /// map_server does). Errors name the file and, where the YAML tells, the line.
    pub fn parse(text: &str, path: &Path) -> Result<Self> {
        let err = |line: Option<u64>, reason: String| LogError::MapYaml {
            path: path.to_path_buf(),
            line: line.and_then(|l| usize::try_from(l).ok()).filter(|&l| l > 0),
            reason,
        };
        let at = |l: &serde_saphyr::Location| Some(l.line());
        let raw: RawMapYaml = serde_saphyr::from_str(text).map_err(|e| {
            let message = serde_saphyr::UserMessageFormatter.format_message(&e);
            let line = e.location().map(|l| l.line());
            // The line it is about, so that the message names the key, quoted and shortened.
            let source = line
                .and_then(|l| text.lines().nth(usize::try_from(l).ok()?.checked_sub(1)?))
                .map(|t| format!("'{}': ", t.trim().chars().take(60).collect::<String>()))
                .unwrap_or_default();
            // One line, whatever the message holds.
            let reason = format!("{source}{}", message.trim());
            err(line, reason.chars().map(|c| if c.is_control() { ' ' } else { c }).collect())
        })?;
        if raw.image.value.trim().is_empty() {
            return Err(err(at(&raw.image.referenced), "image: empty path".into()));
        }
        let finite = |v: &Spanned<f64>, key: &str| {
            if v.value.is_finite() {
                Ok(v.value)
            } else {
                Err(err(at(&v.referenced), format!("{key}: {} is not a finite number", v.value)))
            }
        };
        let resolution_m = finite(&raw.resolution, "resolution")?;
        // A micrometre to a kilometre a pixel: beyond either, areas and distances stop meaning anything.
        if !(1e-6..=1e3).contains(&resolution_m) {
            return Err(err(
                at(&raw.resolution.referenced),
                format!(
                    "resolution must be 1e-6 to 1000 m a pixel, found {}",
                    crate::shown_value(resolution_m.to_string())
                ),
            ));
        }
        let origin_line = at(&raw.origin.referenced);
        let origin: [f64; 3] = raw.origin.value.as_slice().try_into().map_err(|_| {
            err(origin_line, format!("origin must be [x, y, yaw], found {} numbers", raw.origin.value.len()))
        })?;
        if origin.iter().any(|v| !v.is_finite()) {
            return Err(err(origin_line, format!("origin {origin:?} is not finite")));
        }
        if origin[2].abs() > 1e-9 {
            return Err(err(origin_line, "a rotated origin (yaw != 0) is not supported".into()));
        }
        let negate = match &raw.negate {
            None => false,
            Some(Spanned { value: Negate::Flag(b), .. }) => *b,
            Some(Spanned { value: Negate::Number(n @ (0 | 1)), .. }) => *n == 1,
            Some(Spanned { value: Negate::Number(n), referenced, .. }) => {
                return Err(err(at(referenced), format!("negate must be 0 or 1, found {n}")))
            }
        };
        let occ = raw
            .occupied_thresh
            .as_ref()
            .map_or(Ok(DEFAULT_OCCUPIED_THRESH), |v| finite(v, "occupied_thresh"))?;
        let free = raw.free_thresh.as_ref().map_or(Ok(DEFAULT_FREE_THRESH), |v| finite(v, "free_thresh"))?;
        if !(0.0..=1.0).contains(&free) || !(0.0..=1.0).contains(&occ) || free >= occ {
            let line =
                raw.free_thresh.as_ref().or(raw.occupied_thresh.as_ref()).and_then(|v| at(&v.referenced));
            return Err(err(
                line,
                format!(
                    "thresholds must satisfy 0 <= free_thresh < occupied_thresh <= 1, found {free} and {occ}"
                ),
            ));
        }
        let mode = raw.mode.as_ref().map_or("trinary", |m| m.value.as_str()).to_string();
        if !matches!(mode.as_str(), "trinary" | "scale" | "raw") {
            let line = raw.mode.as_ref().and_then(|m| at(&m.referenced));
            return Err(err(line, format!("mode must be trinary, scale or raw, found '{mode}'")));
        }
        let image = PathBuf::from(raw.image.value);
        Ok(Self { image, resolution_m, origin, negate, occupied_thresh: occ, free_thresh: free, mode })
    }
}

/// An 8-bit grey image, row 0 at the top.
#[derive(Debug, Clone)]
pub struct GreyImage {
    /// Width, pixels.
    pub width: u32,
    /// Height, pixels.
    pub height: u32,
    /// Row-major grey levels, row 0 at the top.
    pub pixels: Vec<u8>,
}

pub use crate::input::DEFAULT_MAX_PIXELS;

/// The pixel limit in force ([`crate::input::ReadLimits::current`]).
pub fn max_pixels() -> u64 {
    crate::input::ReadLimits::current().max_pixels
}

/// Reads an 8-bit grey image from PNG (grey, grey + alpha, RGB or RGBA, 8 or 16 bits; colour reduced to
/// grey as `(299 R + 587 G + 114 B) / 1000`, alpha ignored) or PGM (binary or ASCII, any maxval, scaled
/// to 0..255), refusing images over [`MAX_IMAGE_SIDE`] a side or [`max_pixels`] in all from their header,
/// before decoding them.
pub fn read_grey_image(bytes: &[u8], path: &Path) -> Result<GreyImage> {
    use image::{DynamicImage, ImageFormat, ImageReader};
    let err = |reason: String| LogError::Image { path: path.to_path_buf(), reason };
    let format = if bytes.starts_with(b"\x89PNG") {
        ImageFormat::Png
    } else if bytes.starts_with(b"P5") || bytes.starts_with(b"P2") {
        ImageFormat::Pnm
    } else {
        return Err(err("not a PNG or PGM image".into()));
    };
    let name = if format == ImageFormat::Png { "PNG" } else { "PGM" };
    let (w, h) = ImageReader::with_format(std::io::Cursor::new(bytes), format)
        .into_dimensions()
        .map_err(|e| err(format!("{name}: {e}")))?;
    let max = max_pixels();
    if w > MAX_IMAGE_SIDE || h > MAX_IMAGE_SIDE {
        return Err(err(format!(
            "{name}: {w} x {h} is larger than the limit of {MAX_IMAGE_SIDE} pixels a side"
        )));
    }
    if u64::from(w) * u64::from(h) > max {
        return Err(err(format!(
            "{name}: {w} x {h} = {} pixels is over the limit of {max} (PLACELEARN_MAX_PIXELS raises it)",
            u64::from(w) * u64::from(h)
        )));
    }
    let mut reader = ImageReader::with_format(std::io::Cursor::new(bytes), format);
    let mut limits = image::Limits::default();
    limits.max_image_width = Some(MAX_IMAGE_SIDE);
    limits.max_image_height = Some(MAX_IMAGE_SIDE);
    // The widest decode (16-bit RGBA) of the largest accepted image.
    limits.max_alloc = Some(8 * max);
    reader.limits(limits);
    let decoded = reader.decode().map_err(|e| match e {
        image::ImageError::Limits(_) => {
            err(format!("{name}: larger than the limit of {MAX_IMAGE_SIDE} pixels a side"))
        }
        e => err(format!("{name}: {e}")),
    })?;
    let (width, height) = (decoded.width(), decoded.height());
    check_dims(width, height).map_err(err)?;
    let pixels = match decoded {
        DynamicImage::ImageLuma8(g) => g.into_raw(),
        DynamicImage::ImageLumaA8(g) => g.into_raw().chunks_exact(2).map(|p| p[0]).collect(),
        DynamicImage::ImageLuma16(_) | DynamicImage::ImageLumaA16(_) => decoded.to_luma8().into_raw(),
        other => other
            .to_rgb8()
            .into_raw()
            .chunks_exact(3)
            .map(|p| ((u32::from(p[0]) * 299 + u32::from(p[1]) * 587 + u32::from(p[2]) * 114) / 1000) as u8)
            .collect(),
    };
    Ok(GreyImage { width, height, pixels })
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

/// Pixel value map_saver writes for an occupied cell (trinary mode).
pub const PIXEL_OCCUPIED: u8 = 0;
/// Pixel value map_saver writes for a free cell.
pub const PIXEL_FREE: u8 = 254;
/// Pixel value map_saver writes for an unknown cell.
pub const PIXEL_UNKNOWN: u8 = 205;

/// The YAML text of a trinary map whose lower-left pixel is at `origin_m` (rows turned by `yaw_rad`), with map_server's
/// default thresholds; `image_name` is written as given (relative to the YAML's folder).
pub fn map_yaml_text(image_name: &str, resolution_m: f64, origin_m: [f64; 2], yaw_rad: f64) -> String {
    format!(
        "image: {}\nmode: trinary\nresolution: {resolution_m}\norigin: [{}, {}, {yaw_rad:?}]\nnegate: 0\noccupied_thresh: {DEFAULT_OCCUPIED_THRESH}\nfree_thresh: {DEFAULT_FREE_THRESH}\n",
        yaml_quoted(image_name),
        origin_m[0],
        origin_m[1]
    )
}

/// `text` as a YAML single-quoted scalar (a `'` doubled), so that `#`, `:` and the like stay part of it.
fn yaml_quoted(text: &str) -> String {
    format!("'{}'", text.replace('\'', "''"))
}

/// A binary (P5) PGM of `image`, row 0 at the top, with `comment` in its header.
pub fn write_pgm(image: &GreyImage, comment: &str) -> Vec<u8> {
    let mut pgm = format!("P5\n# {comment}\n{} {}\n255\n", image.width, image.height).into_bytes();
    pgm.extend_from_slice(&image.pixels);
    pgm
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
        let p = Path::new("t.pgm");
        let img = read_grey_image(&f, p).unwrap_or_else(|e| panic!("{e}"));
        assert_eq!((img.width, img.height), (3, 2));
        assert_eq!(img.pixels, [0, 128, 255, 255, 0, 10]);
        assert!(read_grey_image(&f[..f.len() - 1], p).is_err());
        // ASCII, maxval 15: scaled to 0..255.
        let img = read_grey_image(b"P2\n2 1\n15\n0 15\n", p).unwrap_or_else(|e| panic!("{e}"));
        assert_eq!(img.pixels, [0, 255]);
    }

    #[test]
    fn oversized_images_are_refused_before_decoding() {
        let side = MAX_IMAGE_SIDE + 1;
        let f = format!("P5\n{side} 1\n255\n").into_bytes();
        let e = read_grey_image(&f, Path::new("big.pgm")).err().map(|e| e.to_string()).unwrap_or_default();
        assert!(e.starts_with("image big.pgm: ") && e.contains("limit"), "{e}");
    }

    #[test]
    fn written_maps_read_back() {
        let img = GreyImage { width: 3, height: 2, pixels: vec![0, 254, 205, 254, 0, 0] };
        let back =
            read_grey_image(&write_pgm(&img, "test"), Path::new("t.pgm")).unwrap_or_else(|e| panic!("{e}"));
        assert_eq!((back.width, back.height, back.pixels), (3, 2, img.pixels));
        let yaml = MapYaml::parse(&map_yaml_text("t.pgm", 0.05, [-1.5, 2.0], 0.0), Path::new("t.yaml"))
            .unwrap_or_else(|e| panic!("{e}"));
        assert_eq!(yaml.image, PathBuf::from("t.pgm"));
        assert_eq!((yaml.resolution_m, yaml.origin), (0.05, [-1.5, 2.0, 0.0]));
        assert_eq!((yaml.occupied_thresh, yaml.free_thresh), (0.65, 0.196));
        // One document only: a second could say another image.
        let two = format!("{}---\nimage: /dev/zero\n", map_yaml_text("t.pgm", 0.05, [0.0, 0.0], 0.0));
        let e = MapYaml::parse(&two, Path::new("t.yaml")).err().map(|e| e.to_string()).unwrap_or_default();
        assert!(e.contains("document"), "{e}");
        // A name that YAML would read otherwise (a comment, a key, a quote) stays the name.
        for name in ["a#b.pgm", "x: y.pgm", "it's.pgm", "- [z].pgm"] {
            let yaml = MapYaml::parse(&map_yaml_text(name, 0.05, [0.0, 0.0], 0.0), Path::new("t.yaml"))
                .unwrap_or_else(|e| panic!("{name}: {e}"));
            assert_eq!(yaml.image, PathBuf::from(name));
        }
    }

    #[test]
    fn bad_yaml_names_the_line() {
        let e = MapYaml::parse("image: a.pgm\nresolution: -1\norigin: [0, 0, 0]\n", Path::new("m.yaml"))
            .err()
            .map(|e| e.to_string())
            .unwrap_or_default();
        assert!(e.contains("m.yaml: line 2") && e.contains("1e-6 to 1000 m"), "{e}");
    }
}
