//! Grid files: the JSON interchange format (version 1) and a compact, checksummed binary form.
//!
//! JSON, version 1 (other tools read it; keep it stable):
//! `{"format": "placelearn-grid", "version": 1, "rows": R, "cols": C, "cell_size_m": s,
//!   "origin_m": [x, y], "probabilities": [...]}` with `probabilities` row-major, row 0 first, `R * C` values
//! in [0, 1]. Extra fields (provenance) are kept.
//!
//! Binary, version 1, little-endian: magic `PLGRID\r\n`, `u32` version, `u32` rows, `u32` cols, `u32` 0,
//! `f64` cell size, `f64` origin x, `f64` origin y, `rows * cols` `f32` log-odds, `u32` CRC-32 of all that
//! precedes it.

use crate::error::{GridError, Result};
use crate::grid::{check_dims, EvidenceGrid, GridGeometry};
use sensorlog::Provenance;
use serde_json::{Map, Value};

/// The `format` field of grid JSON.
pub const JSON_FORMAT: &str = "placelearn-grid";
/// The version this build writes and reads.
pub const VERSION: u64 = 1;
/// Magic bytes of the binary form.
pub const BINARY_MAGIC: &[u8; 8] = b"PLGRID\r\n";
const HEADER: usize = 48;

/// Serialises a grid as version-1 JSON, its provenance's fields after the standard ones.
pub fn to_json(grid: &EvidenceGrid, provenance: &Provenance) -> String {
    let extra = provenance.to_json_map();
    let g = grid.geometry();
    let mut m = Map::new();
    m.insert("format".into(), JSON_FORMAT.into());
    m.insert("version".into(), VERSION.into());
    m.insert("rows".into(), g.rows.into());
    m.insert("cols".into(), g.cols.into());
    m.insert("cell_size_m".into(), g.cell_size_m.into());
    m.insert("origin_m".into(), Value::from(vec![g.origin_m[0], g.origin_m[1]]));
    for (k, v) in extra {
        if !m.contains_key(&k) && k != "probabilities" {
            m.insert(k, v);
        }
    }
    let mut text = serde_json::to_string(&Value::Object(m)).unwrap_or_default();
    // The (long) probabilities array goes last, each value in the shortest form that parses back to the
    // same f32: f32 precision is all a log-odds cell holds.
    text.pop();
    text.push_str(",\"probabilities\":[");
    for (i, p) in grid.probabilities().iter().enumerate() {
        if i > 0 {
            text.push(',');
        }
        text.push_str(&format_f32(*p as f32));
    }
    text.push_str("]}");
    text
}

fn format_f32(v: f32) -> String {
    // `{}` on f32 prints the shortest string that parses back to the same f32.
    let s = format!("{v}");
    if s.contains('.') || s.contains('e') {
        s
    } else {
        format!("{s}.0")
    }
}

fn field<'a>(m: &'a Map<String, Value>, k: &str) -> Result<&'a Value> {
    m.get(k).ok_or_else(|| GridError::Json(format!("missing field '{k}'")))
}

fn uint(m: &Map<String, Value>, k: &str) -> Result<u64> {
    field(m, k)?.as_u64().ok_or_else(|| GridError::Json(format!("'{k}' must be a non-negative whole number")))
}

fn num(v: &Value, k: &str) -> Result<f64> {
    v.as_f64().ok_or_else(|| GridError::Json(format!("'{k}' must be a number")))
}

/// Parses version-1 grid JSON; returns the grid and its provenance (the extra fields).
pub fn from_json(text: &str) -> Result<(EvidenceGrid, Provenance)> {
    let v: Value = serde_json::from_str(text).map_err(|e| GridError::Json(e.to_string()))?;
    let Value::Object(mut m) = v else {
        return Err(GridError::WrongFormat("the JSON is not an object".into()));
    };
    match m.get("format").and_then(Value::as_str) {
        Some(JSON_FORMAT) => {}
        Some(other) => {
            return Err(GridError::WrongFormat(format!("format is '{other}', want '{JSON_FORMAT}'")))
        }
        None => return Err(GridError::WrongFormat("no 'format' field".into())),
    }
    let version = uint(&m, "version")?;
    if version != VERSION {
        return Err(GridError::UnsupportedVersion { found: version, supported: VERSION });
    }
    let rows = uint(&m, "rows")?;
    let cols = uint(&m, "cols")?;
    check_dims(rows, cols)?;
    let cell_size_m = num(field(&m, "cell_size_m")?, "cell_size_m")?;
    let origin = field(&m, "origin_m")?
        .as_array()
        .filter(|a| a.len() == 2)
        .ok_or_else(|| GridError::Json("'origin_m' must be [x, y]".into()))?;
    let origin_m = [num(&origin[0], "origin_m")?, num(&origin[1], "origin_m")?];
    let probs = field(&m, "probabilities")?
        .as_array()
        .ok_or_else(|| GridError::Json("'probabilities' must be an array".into()))?;
    let expected = rows * cols;
    if probs.len() as u64 != expected {
        return Err(GridError::SizeMismatch { rows, cols, expected, got: probs.len() as u64 });
    }
    let values = probs
        .iter()
        .enumerate()
        .map(|(index, p)| p.as_f64().ok_or(GridError::BadProbability { index, value: f64::NAN }))
        .collect::<Result<Vec<f64>>>()?;
    let geometry = GridGeometry { rows: rows as usize, cols: cols as usize, cell_size_m, origin_m };
    let grid = EvidenceGrid::from_probabilities(geometry, &values)?;
    for k in ["format", "version", "rows", "cols", "cell_size_m", "origin_m", "probabilities"] {
        m.remove(k);
    }
    Ok((grid, Provenance::from_json_map(m)?))
}

/// Serialises a grid in the binary form.
pub fn to_binary(grid: &EvidenceGrid) -> Vec<u8> {
    let g = grid.geometry();
    let mut b = Vec::with_capacity(HEADER + 4 * g.len() + 4);
    b.extend_from_slice(BINARY_MAGIC);
    b.extend_from_slice(&(VERSION as u32).to_le_bytes());
    b.extend_from_slice(&(g.rows as u32).to_le_bytes());
    b.extend_from_slice(&(g.cols as u32).to_le_bytes());
    b.extend_from_slice(&0u32.to_le_bytes());
    b.extend_from_slice(&g.cell_size_m.to_le_bytes());
    b.extend_from_slice(&g.origin_m[0].to_le_bytes());
    b.extend_from_slice(&g.origin_m[1].to_le_bytes());
    for &l in grid.log_odds_cells() {
        b.extend_from_slice(&l.to_le_bytes());
    }
    let crc = crc32fast::hash(&b);
    b.extend_from_slice(&crc.to_le_bytes());
    b
}

fn u32_at(b: &[u8], at: usize) -> u32 {
    let mut a = [0u8; 4];
    a.copy_from_slice(&b[at..at + 4]);
    u32::from_le_bytes(a)
}

fn f64_at(b: &[u8], at: usize) -> f64 {
    let mut a = [0u8; 8];
    a.copy_from_slice(&b[at..at + 8]);
    f64::from_le_bytes(a)
}

/// Parses the binary form, checking magic, version, sizes and checksum before allocating the cells.
pub fn from_binary(b: &[u8]) -> Result<EvidenceGrid> {
    if b.len() < 8 || &b[..8] != BINARY_MAGIC {
        return Err(GridError::WrongFormat("no PLGRID magic".into()));
    }
    if b.len() < HEADER + 4 {
        return Err(GridError::Truncated(format!("{} bytes, the header alone is {HEADER}", b.len())));
    }
    let version = u64::from(u32_at(b, 8));
    if version != VERSION {
        return Err(GridError::UnsupportedVersion { found: version, supported: VERSION });
    }
    let rows = u64::from(u32_at(b, 12));
    let cols = u64::from(u32_at(b, 16));
    check_dims(rows, cols)?;
    let n = (rows * cols) as usize;
    let want = HEADER + 4 * n + 4;
    if b.len() != want {
        return Err(GridError::Truncated(format!("{} bytes, a {rows} x {cols} grid needs {want}", b.len())));
    }
    let stored = u32_at(b, want - 4);
    let computed = crc32fast::hash(&b[..want - 4]);
    if stored != computed {
        return Err(GridError::Checksum { stored, computed });
    }
    let geometry = GridGeometry {
        rows: rows as usize,
        cols: cols as usize,
        cell_size_m: f64_at(b, 24),
        origin_m: [f64_at(b, 32), f64_at(b, 40)],
    };
    let cells =
        b[HEADER..want - 4].chunks_exact(4).map(|c| f32::from_le_bytes([c[0], c[1], c[2], c[3]])).collect();
    EvidenceGrid::from_log_odds(geometry, cells)
}

/// Reads either form, by its first bytes.
pub fn from_bytes(b: &[u8]) -> Result<(EvidenceGrid, Provenance)> {
    if b.starts_with(BINARY_MAGIC) {
        return Ok((from_binary(b)?, Provenance::new()));
    }
    let text = std::str::from_utf8(b)
        .map_err(|_| GridError::WrongFormat("neither grid JSON nor binary grid".into()))?;
    from_json(text)
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    fn grid(rows: usize, cols: usize, seed: u64) -> EvidenceGrid {
        let mut x = seed.wrapping_mul(6364136223846793005).wrapping_add(1);
        let p: Vec<f64> = (0..rows * cols)
            .map(|i| {
                x = x.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
                match i % 5 {
                    0 => 0.5,
                    1 => 0.0,
                    2 => 1.0,
                    _ => (x >> 11) as f64 / (1u64 << 53) as f64,
                }
            })
            .collect();
        let g = GridGeometry { rows, cols, cell_size_m: 0.1, origin_m: [-1.3, 0.7] };
        EvidenceGrid::from_probabilities(g, &p).unwrap_or_else(|e| panic!("{e}"))
    }

    proptest! {
        #[test]
        fn json_round_trip(rows in 1usize..20, cols in 1usize..20, seed in 0u64..1000) {
            let g = grid(rows, cols, seed);
            let provenance = Provenance { world: Some("office".into()), ..Provenance::new() };
            let text = to_json(&g, &provenance);
            let (back, provenance_back) = from_json(&text).unwrap_or_else(|e| panic!("{e}"));
            prop_assert_eq!(back.geometry(), g.geometry());
            prop_assert_eq!(provenance_back, provenance);
            for (a, b) in back.probabilities().iter().zip(g.probabilities()) {
                prop_assert!((a - b).abs() < 1e-6, "{} vs {}", a, b);
            }
        }

        #[test]
        fn binary_round_trip_is_exact(rows in 1usize..20, cols in 1usize..20, seed in 0u64..1000) {
            let g = grid(rows, cols, seed);
            let back = from_binary(&to_binary(&g)).unwrap_or_else(|e| panic!("{e}"));
            prop_assert!(back == g);
        }

        #[test]
        fn corrupted_binary_is_rejected(seed in 0u64..1000, at in 0usize..10_000, bit in 0u8..8) {
            let mut b = to_binary(&grid(7, 9, seed));
            let i = at % b.len();
            b[i] ^= 1 << bit;
            prop_assert!(from_binary(&b).is_err());
        }
    }

    #[test]
    fn json_errors_name_the_problem() {
        let ok = to_json(&grid(2, 2, 1), &Provenance::new());
        let cases = [
            (ok.replace("\"version\":1", "\"version\":7"), "version 7"),
            (ok.replace("\"rows\":2", "\"rows\":3"), "3 x 2 = 6 cells but holds 4"),
            (ok.replace("\"rows\":2", "\"rows\":4000000000"), "exceeds the limit"),
            (ok.replace("placelearn-grid", "something-else"), "something-else"),
            (ok.replace("\"probabilities\":[0.5", "\"probabilities\":[1.5"), "1.5"),
            (ok.replace("\"probabilities\":[0.5", "\"probabilities\":[NaN"), "grid JSON"),
            (ok.replace("\"probabilities\":[0.5", "\"probabilities\":[null"), "cell 0"),
            (ok[..ok.len() / 2].to_string(), "grid JSON"),
        ];
        for (text, want) in cases {
            let e = from_json(&text).err().map(|e| e.to_string()).unwrap_or_default();
            assert!(e.contains(want), "want '{want}' in '{e}'");
        }
    }
}
