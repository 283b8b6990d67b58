//! [`LpsCrop`]: a grid's LPS ternary crop with its geometry, in 2 bits a cell, as a library database
//! keeps it beside each grid ([`crate::PreparedGrid::from_lps_crop`] registers it).

use crate::error::{PlaceError, Result};
use crate::prepared::Rect;
use evgrid::GridGeometry;

/// A grid's LPS ternary crop at one pair of thresholds, with the grid's geometry: everything LPS
/// registration reads of a stored grid. Its bytes ([`LpsCrop::to_bytes`]) take 2 bits a cell of the
/// crop, about a sixteenth of the grid's own.
///
/// ```
/// use evgrid::{EvidenceGrid, GridGeometry};
/// use placelib::{LpsCrop, Metric, PreparedGrid};
///
/// let g = GridGeometry { rows: 4, cols: 4, cell_size_m: 0.1, origin_m: [0.0, 0.0] };
/// let mut p = [0.5; 16];
/// p[5] = 0.9;
/// p[10] = 0.1;
/// let grid = EvidenceGrid::from_probabilities(g, &p)?;
/// let crop = PreparedGrid::new(grid.clone()).lps_crop(Metric::LPS)?;
/// assert_eq!(crop.size(), (2, 2));
/// let back = LpsCrop::from_bytes(&crop.to_bytes())?;
/// assert_eq!(back, crop);
/// let stored = PreparedGrid::from_lps_crop(back);
/// assert!(stored.grid().is_none());
/// let r = placelib::register_pair(&placelib::Query::new(grid), &stored, &Metric::LPS, Default::default(), &Default::default())?;
/// assert_eq!((r.score, r.dx_cells, r.dy_cells), (2.0, 0, 0));
/// # Ok::<(), Box<dyn std::error::Error>>(())
/// ```
#[derive(Debug, Clone, PartialEq)]
pub struct LpsCrop {
    pub(crate) geometry: GridGeometry,
    pub(crate) lo: f64,
    pub(crate) hi: f64,
    pub(crate) rect: Rect,
    /// Ternary states inside `rect`, row-major.
    pub(crate) cells: Vec<i8>,
}

/// First bytes of [`LpsCrop::to_bytes`], with its version.
const CROP_MAGIC: &[u8; 8] = b"PLLPSC1\n";
/// Bytes of [`LpsCrop::to_bytes`] before the packed cells.
const CROP_HEADER: usize = 8 + 8 * 2 + 8 * 3 + 8 * 6;

impl LpsCrop {
    /// The thresholds `(lo, hi)` it was cut at.
    pub fn thresholds(&self) -> (f64, f64) {
        (self.lo, self.hi)
    }

    /// The geometry of the grid it was cut from.
    pub fn geometry(&self) -> &GridGeometry {
        &self.geometry
    }

    /// Rows and columns of the crop (0 x 0 when no cell is free or occupied).
    pub fn size(&self) -> (usize, usize) {
        (self.rect.rows, self.rect.cols)
    }

    /// The crop in bytes: a magic line, the thresholds, cell size and origin (f64), the grid's rows and
    /// columns and the crop's first row, first column, rows and columns (u64), all little-endian, then
    /// the cells row-major, four to a byte from the low bits up (`00` unknown, `01` occupied, `10` free).
    pub fn to_bytes(&self) -> Vec<u8> {
        let mut out = Vec::with_capacity(CROP_HEADER + self.cells.len().div_ceil(4));
        out.extend_from_slice(CROP_MAGIC);
        let g = &self.geometry;
        for v in [self.lo, self.hi, g.cell_size_m, g.origin_m[0], g.origin_m[1]] {
            out.extend_from_slice(&v.to_le_bytes());
        }
        let r = &self.rect;
        for v in [g.rows, g.cols, r.r0, r.c0, r.rows, r.cols] {
            out.extend_from_slice(&(v as u64).to_le_bytes());
        }
        for four in self.cells.chunks(4) {
            let mut b = 0u8;
            for (k, &t) in four.iter().enumerate() {
                let code = match t {
                    1 => 1u8,
                    -1 => 2,
                    _ => 0,
                };
                b |= code << (2 * k);
            }
            out.push(b);
        }
        out
    }

    /// Reads [`LpsCrop::to_bytes`]; every size is checked against the bytes there are before anything is
    /// allocated, and the crop must lie inside a valid grid geometry.
    pub fn from_bytes(b: &[u8]) -> Result<Self> {
        let bad = |why: String| PlaceError::Malformed(format!("LPS crop: {why}"));
        if b.len() < CROP_HEADER || &b[..8] != CROP_MAGIC {
            return Err(bad(format!("not an LPS crop ({} bytes, no header)", b.len())));
        }
        let f = |i: usize| f64::from_le_bytes(b[8 + 8 * i..16 + 8 * i].try_into().unwrap_or_default());
        let u = |i: usize| u64::from_le_bytes(b[48 + 8 * i..56 + 8 * i].try_into().unwrap_or_default());
        let (lo, hi) = (f(0), f(1));
        crate::Metric::Lps { lo, hi }.validate()?;
        let geometry = GridGeometry {
            rows: usize::try_from(u(0)).map_err(|_| bad("rows out of range".into()))?,
            cols: usize::try_from(u(1)).map_err(|_| bad("columns out of range".into()))?,
            cell_size_m: f(2),
            origin_m: [f(3), f(4)],
        };
        geometry.validate()?;
        let (r0, c0, rows, cols) = (u(2), u(3), u(4), u(5));
        let inside =
            |start: u64, len: u64, all: usize| start.checked_add(len).is_some_and(|e| e <= all as u64);
        if !inside(r0, rows, geometry.rows) || !inside(c0, cols, geometry.cols) || (rows == 0) != (cols == 0)
        {
            return Err(bad(format!(
                "crop of {rows} x {cols} cells at ({r0}, {c0}) outside its {} x {} grid",
                geometry.rows, geometry.cols
            )));
        }
        let rect = Rect { r0: r0 as usize, c0: c0 as usize, rows: rows as usize, cols: cols as usize };
        let n = rect.rows * rect.cols;
        let packed = &b[CROP_HEADER..];
        if packed.len() != n.div_ceil(4) {
            return Err(bad(format!(
                "{} bytes of cells for {n} cells (want {})",
                packed.len(),
                n.div_ceil(4)
            )));
        }
        // A byte holds a code 3 when some pair of its bits is 11.
        if let Some(i) = packed.iter().position(|&b| b & (b >> 1) & 0x55 != 0) {
            return Err(bad(format!("byte {i} of the cells holds the unused code 3")));
        }
        let mut cells = Vec::with_capacity(packed.len() * 4);
        for &byte in packed {
            cells.extend_from_slice(&UNPACK[usize::from(byte)]);
        }
        cells.truncate(n);
        if !n.is_multiple_of(4) && packed.last().is_some_and(|&l| l >> (2 * (n % 4)) != 0) {
            return Err(bad("bits set past the last cell".into()));
        }
        if rect.rows > 0 && !crop_is_tight(&cells, rect.cols) {
            return Err(bad("the crop is not the bounding box of its free and occupied cells".into()));
        }
        Ok(LpsCrop { geometry, lo, hi, rect, cells })
    }
}

/// The four cells of each packed byte ([`LpsCrop::to_bytes`]; code 3 reads as 0, refused before).
const UNPACK: [[i8; 4]; 256] = {
    let mut t = [[0i8; 4]; 256];
    let mut b = 0;
    while b < 256 {
        let mut k = 0;
        while k < 4 {
            t[b][k] = match (b >> (2 * k)) & 3 {
                1 => 1,
                2 => -1,
                _ => 0,
            };
            k += 1;
        }
        b += 1;
    }
    t
};

/// Whether the first and last rows and columns of a crop each hold a non-zero cell (it is the bounding
/// box of its non-zero cells, as [`PreparedGrid::lps_crop`] cuts it).
fn crop_is_tight(cells: &[i8], cols: usize) -> bool {
    let rows = cells.len() / cols;
    let row_has = |r: usize| cells[r * cols..(r + 1) * cols].iter().any(|&v| v != 0);
    let col_has = |c: usize| (0..rows).any(|r| cells[r * cols + c] != 0);
    row_has(0) && row_has(rows - 1) && col_has(0) && col_has(cols - 1)
}
