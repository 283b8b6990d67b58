//! Synthetic grid pairs with a known best shift, shared by the benchmarks and the peer comparison
//! (`benches/peers.py` times the same pairs through `examples/time_pairs.rs`).

use evgrid::{EvidenceGrid, GridGeometry};

/// A deterministic xorshift64 stream, for synthetic grids in benchmarks and tests.
#[derive(Debug, Clone)]
pub struct Xorshift(u64);

impl Xorshift {
    /// A stream from `seed` (its lowest bit is set: the state must not be 0).
    pub fn new(seed: u64) -> Self {
        Self(seed | 1)
    }

    /// The next 64 random bits.
    pub fn next_u64(&mut self) -> u64 {
        let x = &mut self.0;
        *x ^= *x << 13;
        *x ^= *x >> 7;
        *x ^= *x << 17;
        *x
    }

    /// The next uniform in [0, 1).
    pub fn uniform(&mut self) -> f64 {
        (self.next_u64() >> 11) as f64 / (1u64 << 53) as f64
    }

    fn cell(&mut self, ternary: bool) -> f64 {
        if ternary {
            [0.1, 0.5, 0.9][((self.uniform() * 3.0) as usize).min(2)]
        } else if self.uniform() < 0.25 {
            0.5
        } else {
            0.12 + 0.85 * self.uniform()
        }
    }
}

/// `(query, stored)`: a stored `n x n` grid and a query of the same size cut from it at offset
/// `(n/8, n/8)` (fresh cells past the edge), with 10% of the query's cells redrawn. Cells are 0.1, 0.5
/// or 0.9 when `ternary`, else drawn from (0.12, 0.97) with a quarter unknown. The best shift is
/// `dx = dy = n / 8`.
pub fn synthetic_pair(n: usize, seed: u64, ternary: bool) -> evgrid::Result<(EvidenceGrid, EvidenceGrid)> {
    let mut u = Xorshift::new(seed.wrapping_mul(0x9E37_79B9_7F4A_7C15));
    let stored: Vec<f64> = (0..n * n).map(|_| u.cell(ternary)).collect();
    let k = n / 8;
    let query: Vec<f64> = (0..n * n)
        .map(|i| {
            let (r, c) = (i / n + k, i % n + k);
            if r < n && c < n && u.uniform() >= 0.1 {
                stored[r * n + c]
            } else {
                u.cell(ternary)
            }
        })
        .collect();
    let g = GridGeometry { rows: n, cols: n, cell_size_m: 0.1, origin_m: [0.0, 0.0] };
    Ok((EvidenceGrid::from_probabilities(g, &query)?, EvidenceGrid::from_probabilities(g, &stored)?))
}
