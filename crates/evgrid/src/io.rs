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

/// Most bytes the extra (provenance) fields of a grid file may take, in all: a simulated case's
/// provenance is about 2 KiB. Fields this version does not know are kept, so they travel into every
/// grid and library made from the file; this keeps them from growing without end.
pub const MAX_EXTRA_FIELD_BYTES: usize = 256 << 10;

/// A grid JSON object as read: the grid's own fields typed, the others kept as the text they are (so
/// that a huge unknown field is measured, not parsed).
#[derive(Default)]
struct GridJson<'a> {
    format: Option<String>,
    version: Option<u64>,
    rows: Option<u64>,
    cols: Option<u64>,
    cell_size_m: Option<f64>,
    origin_m: Option<[f64; 2]>,
    probabilities: Option<Vec<f64>>,
    extra: Vec<(String, &'a serde_json::value::RawValue)>,
}

/// The `probabilities` array, read with each bad value named by its cell.
struct Probabilities(Vec<f64>);

impl<'de> serde::Deserialize<'de> for Probabilities {
    fn deserialize<D: serde::Deserializer<'de>>(d: D) -> std::result::Result<Self, D::Error> {
        struct V;
        impl<'de> serde::de::Visitor<'de> for V {
            type Value = Probabilities;
            fn expecting(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
                f.write_str("an array of numbers")
            }
            fn visit_seq<A: serde::de::SeqAccess<'de>>(
                self,
                mut a: A,
            ) -> std::result::Result<Self::Value, A::Error> {
                use serde::de::Error;
                let mut v = Vec::with_capacity(a.size_hint().unwrap_or(0).min(1 << 20));
                loop {
                    let i = v.len();
                    match a.next_element::<f64>() {
                        Ok(Some(p)) => v.push(p),
                        Ok(None) => return Ok(Probabilities(v)),
                        Err(e) => {
                            let e = e.to_string();
                            let what = e.split(" at line").next().unwrap_or(&e);
                            return Err(A::Error::custom(format!("probability of cell {i}: {what}")));
                        }
                    }
                }
            }
        }
        d.deserialize_seq(V)
    }
}

impl<'de> serde::Deserialize<'de> for GridJson<'de> {
    fn deserialize<D: serde::Deserializer<'de>>(d: D) -> std::result::Result<Self, D::Error> {
        struct V;
        impl<'de> serde::de::Visitor<'de> for V {
            type Value = GridJson<'de>;
            fn expecting(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
                f.write_str("a JSON object")
            }
            fn visit_map<A: serde::de::MapAccess<'de>>(
                self,
                mut a: A,
            ) -> std::result::Result<Self::Value, A::Error> {
                use serde::de::Error;
                let mut g = GridJson::default();
                let mut extra_bytes = 0usize;
                while let Some(k) = a.next_key::<std::borrow::Cow<'de, str>>()? {
                    match k.as_ref() {
                        "format" => g.format = Some(a.next_value()?),
                        "version" => {
                            g.version = Some(a.next_value().map_err(|_| {
                                A::Error::custom("'version' must be a non-negative whole number")
                            })?)
                        }
                        "rows" => {
                            g.rows = Some(a.next_value().map_err(|_| {
                                A::Error::custom("'rows' must be a non-negative whole number")
                            })?)
                        }
                        "cols" => {
                            g.cols = Some(a.next_value().map_err(|_| {
                                A::Error::custom("'cols' must be a non-negative whole number")
                            })?)
                        }
                        "cell_size_m" => {
                            g.cell_size_m = Some(
                                a.next_value()
                                    .map_err(|_| A::Error::custom("'cell_size_m' must be a number"))?,
                            )
                        }
                        "origin_m" => {
                            g.origin_m = Some(
                                a.next_value().map_err(|_| A::Error::custom("'origin_m' must be [x, y]"))?,
                            )
                        }
                        "probabilities" => g.probabilities = Some(a.next_value::<Probabilities>()?.0),
                        _ => {
                            let raw: &'de serde_json::value::RawValue = a.next_value()?;
                            extra_bytes += k.len() + raw.get().len();
                            if extra_bytes > MAX_EXTRA_FIELD_BYTES {
                                return Err(A::Error::custom(format!(
                                    "its extra (provenance) fields take more than the limit of {MAX_EXTRA_FIELD_BYTES} bytes"
                                )));
                            }
                            g.extra.push((k.into_owned(), raw));
                        }
                    }
                }
                Ok(g)
            }
        }
        d.deserialize_map(V)
    }
}

/// Parses version-1 grid JSON; returns the grid and its provenance (the extra fields, at most
/// [`MAX_EXTRA_FIELD_BYTES`]). Memory: the text, plus 8 bytes a cell while the grid is built.
pub fn from_json(text: &str) -> Result<(EvidenceGrid, Provenance)> {
    let g: GridJson<'_> = serde_json::from_str(text).map_err(|e| {
        if e.is_data() && e.to_string().contains("a JSON object") {
            GridError::WrongFormat("the JSON is not an object".into())
        } else {
            GridError::Json(e.to_string())
        }
    })?;
    match g.format.as_deref() {
        Some(JSON_FORMAT) => {}
        Some(other) => {
            return Err(GridError::WrongFormat(format!("format is '{other}', want '{JSON_FORMAT}'")))
        }
        None => return Err(GridError::WrongFormat("no 'format' field".into())),
    }
    let missing = |k: &str| GridError::Json(format!("missing field '{k}'"));
    let version = g.version.ok_or_else(|| missing("version"))?;
    if version != VERSION {
        return Err(GridError::UnsupportedVersion { found: version, supported: VERSION });
    }
    let rows = g.rows.ok_or_else(|| missing("rows"))?;
    let cols = g.cols.ok_or_else(|| missing("cols"))?;
    check_dims(rows, cols)?;
    let cell_size_m = g.cell_size_m.ok_or_else(|| missing("cell_size_m"))?;
    let origin_m = g.origin_m.ok_or_else(|| missing("origin_m"))?;
    let values = g.probabilities.ok_or_else(|| missing("probabilities"))?;
    let expected = rows * cols;
    if values.len() as u64 != expected {
        return Err(GridError::SizeMismatch { rows, cols, expected, got: values.len() as u64 });
    }
    let geometry = GridGeometry { rows: rows as usize, cols: cols as usize, cell_size_m, origin_m };
    let grid = EvidenceGrid::from_probabilities(geometry, &values)?;
    drop(values);
    let mut m = Map::new();
    for (k, raw) in g.extra {
        let v: Value = serde_json::from_str(raw.get()).map_err(|e| GridError::Json(e.to_string()))?;
        m.insert(k, v);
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
    if b.len() < want {
        return Err(GridError::Truncated(format!("{} bytes, a {rows} x {cols} grid needs {want}", b.len())));
    }
    if b.len() > want {
        return Err(GridError::WrongFormat(format!(
            "{} bytes after the end of a {rows} x {cols} grid",
            b.len() - want
        )));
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
            (
                ok.replace("\"probabilities\":[0.5", "\"probabilities\":[true"),
                "probability of cell 0: invalid type: boolean",
            ),
            (ok.replace("\"cell_size_m\":0.1", "\"cell_size_m\":5e-324"), "must be 0.001 to 100 m"),
            (
                ok.replacen("{", &format!("{{\"junk\":\"{}\",", "x".repeat(MAX_EXTRA_FIELD_BYTES)), 1),
                "more than the limit",
            ),
            (ok[..ok.len() / 2].to_string(), "grid JSON"),
        ];
        for (text, want) in cases {
            let e = from_json(&text).err().map(|e| e.to_string()).unwrap_or_default();
            assert!(e.contains(want), "want '{want}' in '{e}'");
        }
    }
}
