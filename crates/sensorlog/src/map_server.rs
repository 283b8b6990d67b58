//! ROS map_server maps: the YAML file (`image`, `resolution`, `origin`, `negate`, `occupied_thresh`,
//! `free_thresh`, `mode`) and its PGM or PNG image, read and written.
//!
//! map_server semantics: with `negate: 0` a pixel value `v` (0..255) means occupancy
//! `p = (255 - v) / 255`; `p > occupied_thresh` is occupied, `p < free_thresh` is free, anything else
//! unknown. Image row 0 is the top of the map (largest y); `origin` is the pose of the lower-left pixel.
//! This module only turns bytes into values and back; the caller reads and writes the files.

use crate::error::{LogError, Result};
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

impl MapYaml {
    /// Parses the flat `key: value` subset of YAML that map_server files use.
    pub fn parse(text: &str, path: &Path) -> Result<Self> {
        let err = |line: usize, reason: String| LogError::MapYaml { path: path.to_path_buf(), line, reason };
        let mut image = None;
        let mut resolution = None;
        let mut origin = None;
        let mut negate = false;
        let mut occ = DEFAULT_OCCUPIED_THRESH;
        let mut free = DEFAULT_FREE_THRESH;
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
pub struct GreyImage {
    /// Width, pixels.
    pub width: u32,
    /// Height, pixels.
    pub height: u32,
    /// Row-major grey levels, row 0 at the top.
    pub pixels: Vec<u8>,
}

/// Reads an 8-bit grey image from PNG (any colour type, reduced to grey) or binary/ASCII PGM.
pub fn read_grey_image(bytes: &[u8], path: &Path) -> Result<GreyImage> {
    let err = |reason: String| LogError::Image { path: path.to_path_buf(), reason };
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

/// Pixel value map_saver writes for an occupied cell (trinary mode).
pub const PIXEL_OCCUPIED: u8 = 0;
/// Pixel value map_saver writes for a free cell.
pub const PIXEL_FREE: u8 = 254;
/// Pixel value map_saver writes for an unknown cell.
pub const PIXEL_UNKNOWN: u8 = 205;

/// The YAML text of a trinary map whose lower-left pixel is at `origin_m` (yaw 0), with map_server's
/// default thresholds; `image_name` is written as given (relative to the YAML's folder).
pub fn map_yaml_text(image_name: &str, resolution_m: f64, origin_m: [f64; 2]) -> String {
    format!(
        "image: {image_name}\nmode: trinary\nresolution: {resolution_m}\norigin: [{}, {}, 0.0]\nnegate: 0\noccupied_thresh: {DEFAULT_OCCUPIED_THRESH}\nfree_thresh: {DEFAULT_FREE_THRESH}\n",
        origin_m[0], origin_m[1]
    )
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
        let img = read_pgm(&f).unwrap_or_else(|e| panic!("{e}"));
        assert_eq!((img.width, img.height), (3, 2));
        assert_eq!(img.pixels[1], 128);
        assert!(read_pgm(&f[..f.len() - 1]).is_err());
    }

    #[test]
    fn written_maps_read_back() {
        let img = GreyImage { width: 3, height: 2, pixels: vec![0, 254, 205, 254, 0, 0] };
        let back =
            read_grey_image(&write_pgm(&img, "test"), Path::new("t.pgm")).unwrap_or_else(|e| panic!("{e}"));
        assert_eq!((back.width, back.height, back.pixels), (3, 2, img.pixels));
        let yaml = MapYaml::parse(&map_yaml_text("t.pgm", 0.05, [-1.5, 2.0]), Path::new("t.yaml"))
            .unwrap_or_else(|e| panic!("{e}"));
        assert_eq!(yaml.image, PathBuf::from("t.pgm"));
        assert_eq!((yaml.resolution_m, yaml.origin), (0.05, [-1.5, 2.0, 0.0]));
        assert_eq!((yaml.occupied_thresh, yaml.free_thresh), (0.65, 0.196));
    }

    #[test]
    fn bad_yaml_names_the_line() {
        let e = MapYaml::parse("image: a.pgm\nresolution: -1\n", Path::new("m.yaml"))
            .err()
            .map(|e| e.to_string())
            .unwrap_or_default();
        assert!(e.contains("m.yaml: line 2") && e.contains("positive"), "{e}");
    }
}
