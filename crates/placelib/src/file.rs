//! Library files (`.placelib`), as bytes: versioned and checksummed, validated before anything is
//! allocated for them.
//!
//! Layout (little-endian): magic `PLACELIB`, `u32` version, `u32` flags (0), `u64` next id, `u32` place
//! count, then each place as `u32` length + UTF-8; `u32` entry count, then each entry as `u64` id, `u32`
//! place index, `u32` length + provenance UTF-8, `u32` length + the grid in evgrid's binary form; last a
//! `u32` CRC-32 of everything before it.

use crate::error::{PlaceError, Result};
use crate::library::PlaceLibrary;
use sensorlog::Provenance;

/// Magic bytes of a library file.
pub const LIBRARY_MAGIC: &[u8; 8] = b"PLACELIB";
/// The version this build writes and reads.
pub const LIBRARY_VERSION: u32 = 1;

struct Reader<'a> {
    b: &'a [u8],
    pos: usize,
}

impl<'a> Reader<'a> {
    fn take(&mut self, n: usize, what: &str) -> Result<&'a [u8]> {
        match self.pos.checked_add(n).filter(|&e| e <= self.b.len()) {
            Some(e) => {
                let s = &self.b[self.pos..e];
                self.pos = e;
                Ok(s)
            }
            None => Err(PlaceError::Malformed(format!(
                "{what} runs past the end of the file (offset {})",
                self.pos
            ))),
        }
    }
    fn u32(&mut self, what: &str) -> Result<u32> {
        let s = self.take(4, what)?;
        Ok(u32::from_le_bytes([s[0], s[1], s[2], s[3]]))
    }
    fn u64(&mut self, what: &str) -> Result<u64> {
        let s = self.take(8, what)?;
        let mut a = [0u8; 8];
        a.copy_from_slice(s);
        Ok(u64::from_le_bytes(a))
    }
    fn bytes(&mut self, what: &str) -> Result<&'a [u8]> {
        let n = self.u32(what)? as usize;
        self.take(n, what)
    }
    fn string(&mut self, what: &str) -> Result<String> {
        let s = self.bytes(what)?;
        String::from_utf8(s.to_vec()).map_err(|_| PlaceError::Malformed(format!("{what} is not UTF-8")))
    }
    /// A count of items of at least `min_size` bytes each, checked against the bytes left.
    fn count(&mut self, min_size: usize, what: &str) -> Result<usize> {
        let n = self.u32(what)? as usize;
        if n.saturating_mul(min_size) > self.b.len() - self.pos {
            return Err(PlaceError::Malformed(format!("{n} {what} cannot fit in the file")));
        }
        Ok(n)
    }
}

fn put_bytes(out: &mut Vec<u8>, b: &[u8]) {
    out.extend_from_slice(&(b.len() as u32).to_le_bytes());
    out.extend_from_slice(b);
}

impl PlaceLibrary {
    /// The library as file bytes.
    pub fn to_bytes(&self) -> Vec<u8> {
        let mut out = Vec::new();
        out.extend_from_slice(LIBRARY_MAGIC);
        out.extend_from_slice(&LIBRARY_VERSION.to_le_bytes());
        out.extend_from_slice(&0u32.to_le_bytes());
        // The next id, not one past the largest in use: an id forgotten stays used.
        let next = self.next_id().max(self.entries().iter().map(|e| e.id + 1).max().unwrap_or(0));
        out.extend_from_slice(&next.to_le_bytes());
        out.extend_from_slice(&(self.places().len() as u32).to_le_bytes());
        for p in self.places() {
            put_bytes(&mut out, p.as_bytes());
        }
        out.extend_from_slice(&(self.entries().len() as u32).to_le_bytes());
        for e in self.entries() {
            out.extend_from_slice(&e.id.to_le_bytes());
            out.extend_from_slice(&(e.place as u32).to_le_bytes());
            put_bytes(&mut out, e.provenance.to_json_text().as_bytes());
            put_bytes(&mut out, &evgrid::io::to_binary(e.grid()));
        }
        let crc = crc32fast::hash(&out);
        out.extend_from_slice(&crc.to_le_bytes());
        out
    }

    /// Reads library bytes: magic, version (a newer one is refused), checksum, then every size against
    /// the data before allocating, and every grid with evgrid's validation.
    pub fn from_bytes(b: &[u8]) -> Result<Self> {
        if b.len() < 8 || &b[..8] != LIBRARY_MAGIC {
            return Err(PlaceError::WrongFormat("no PLACELIB magic".into()));
        }
        if b.len() < 8 + 4 + 4 + 8 + 4 + 4 + 4 {
            return Err(PlaceError::Malformed(format!("{} bytes is too short for a library", b.len())));
        }
        let version = u32::from_le_bytes([b[8], b[9], b[10], b[11]]);
        if version > LIBRARY_VERSION {
            return Err(PlaceError::UnsupportedVersion { found: version, supported: LIBRARY_VERSION });
        }
        if version == 0 {
            return Err(PlaceError::Malformed("version 0".into()));
        }
        let body = &b[..b.len() - 4];
        let t = &b[b.len() - 4..];
        let stored = u32::from_le_bytes([t[0], t[1], t[2], t[3]]);
        let computed = crc32fast::hash(body);
        if stored != computed {
            return Err(PlaceError::Checksum { stored, computed });
        }
        let mut r = Reader { b: body, pos: 12 };
        let flags = r.u32("flags")?;
        if flags != 0 {
            return Err(PlaceError::Malformed(format!("unknown flags {flags:#x}")));
        }
        let next = r.u64("next id")?;
        let n_places = r.count(4, "places")?;
        let mut places = Vec::with_capacity(n_places);
        let mut seen = std::collections::HashSet::with_capacity(n_places);
        for _ in 0..n_places {
            let name = r.string("place name")?;
            if !seen.insert(name.clone()) {
                return Err(PlaceError::Malformed(format!("place {name:?} is listed twice")));
            }
            places.push(name);
        }
        let n_entries = r.count(8 + 4 + 4 + 4, "entries")?;
        let mut lib = PlaceLibrary::new();
        for _ in 0..n_entries {
            let id = r.u64("entry id")?;
            let place = r.u32("place index")? as usize;
            let name = places.get(place).ok_or_else(|| {
                PlaceError::Malformed(format!("entry {id} names place {place} of {n_places}"))
            })?;
            let provenance = Provenance::from_json_text(&r.string("provenance")?)
                .map_err(|e| PlaceError::Malformed(format!("entry {id}: {e}")))?;
            let grid = evgrid::io::from_binary(r.bytes("grid")?)?;
            lib.insert_with_id(name, grid, provenance, id)?;
        }
        if r.pos != body.len() {
            return Err(PlaceError::Malformed(format!("{} bytes after the last entry", body.len() - r.pos)));
        }
        lib.raise_next_id(next);
        Ok(lib)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use evgrid::{EvidenceGrid, GridGeometry};

    fn grid(v: f64) -> EvidenceGrid {
        let g = GridGeometry { rows: 3, cols: 4, cell_size_m: 0.1, origin_m: [-0.2, 0.1] };
        EvidenceGrid::from_probabilities(g, &[v; 12]).unwrap_or_else(|e| panic!("{e}"))
    }

    fn lib() -> PlaceLibrary {
        let mut l = PlaceLibrary::new();
        for (p, v) in [("a", 0.9), ("b", 0.1), ("a", 0.8)] {
            l.insert(p, grid(v), Provenance { source_grid: Some(format!("{v}.grid")), ..Provenance::new() })
                .unwrap_or_else(|e| panic!("{e}"));
        }
        l
    }

    #[test]
    fn an_id_forgotten_is_never_given_again_even_across_a_save() {
        let mut l = lib();
        let newest = l.entries().last().map(|e| e.id).unwrap_or_default();
        l.remove(newest).unwrap_or_else(|e| panic!("{e}"));
        let mut back = PlaceLibrary::from_bytes(&l.to_bytes()).unwrap_or_else(|e| panic!("{e}"));
        let id = back.insert("c", grid(0.5), Provenance::new()).unwrap_or_else(|e| panic!("{e}"));
        assert!(id > newest, "id {id} reused (newest was {newest})");
    }

    #[test]
    fn a_place_listed_twice_is_refused() {
        let mut l = PlaceLibrary::new();
        l.insert("a", grid(0.9), Provenance::new()).unwrap_or_else(|e| panic!("{e}"));
        l.insert("b", grid(0.9), Provenance::new()).unwrap_or_else(|e| panic!("{e}"));
        let mut b = l.to_bytes();
        // The two names are "a" and "b", one byte each: make the second "a" and fix the checksum.
        let at = b.windows(5).position(|w| w == [1, 0, 0, 0, b'b']).unwrap_or_else(|| panic!("no name"));
        b[at + 4] = b'a';
        let n = b.len() - 4;
        let crc = crc32fast::hash(&b[..n]);
        b[n..].copy_from_slice(&crc.to_le_bytes());
        let e = PlaceLibrary::from_bytes(&b).err().map(|e| e.to_string()).unwrap_or_default();
        assert!(e.contains("place \"a\" is listed twice"), "{e}");
    }

    #[test]
    fn round_trip() {
        let l = lib();
        let back = PlaceLibrary::from_bytes(&l.to_bytes()).unwrap_or_else(|e| panic!("{e}"));
        assert_eq!(back.places(), l.places());
        assert_eq!(back.len(), 3);
        for (a, b) in back.entries().iter().zip(l.entries()) {
            assert_eq!((a.id, a.place, &a.provenance), (b.id, b.place, &b.provenance));
            assert_eq!(a.grid(), b.grid());
        }
        assert_eq!(back.to_bytes(), l.to_bytes());
    }

    #[test]
    fn corruption_truncation_and_future_versions_are_refused() {
        let b = lib().to_bytes();
        for cut in [0, 7, 20, b.len() / 2, b.len() - 1] {
            assert!(PlaceLibrary::from_bytes(&b[..cut]).is_err(), "cut at {cut}");
        }
        for i in [9, 30, b.len() / 2, b.len() - 2] {
            let mut c = b.clone();
            c[i] ^= 0x10;
            assert!(PlaceLibrary::from_bytes(&c).is_err(), "flip at {i}");
        }
        let mut future = b.clone();
        future[8] = 2;
        let e = PlaceLibrary::from_bytes(&future).err().map(|e| e.to_string()).unwrap_or_default();
        assert!(e.contains("version 2"), "{e}");
    }
}
