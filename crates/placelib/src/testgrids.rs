//! Synthetic grid pairs with a known best shift, shared by the benchmarks and the peer comparison
//! (`benches/peers.py` times the same pairs through `examples/time_pairs.rs`).

use evgrid::{EvidenceGrid, GridGeometry};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

/// One cell of a synthetic grid: 0.1, 0.5 or 0.9 when `ternary`, else a quarter unknown and the rest
/// uniform in (0.12, 0.97).
fn cell(rng: &mut ChaCha8Rng, ternary: bool) -> f64 {
    if ternary {
        [0.1, 0.5, 0.9][rng.random_range(0..3)]
    } else if rng.random::<f64>() < 0.25 {
        0.5
    } else {
        0.12 + 0.85 * rng.random::<f64>()
    }
}

/// `(query, stored)`: a stored `n x n` grid and a query of the same size cut from it at offset
/// `(n/8, n/8)` (fresh cells past the edge), with 10% of the query's cells redrawn. Cells are 0.1, 0.5
/// or 0.9 when `ternary`, else drawn from (0.12, 0.97) with a quarter unknown. The best shift is
/// `dx = dy = n / 8`.
pub fn synthetic_pair(n: usize, seed: u64, ternary: bool) -> evgrid::Result<(EvidenceGrid, EvidenceGrid)> {
    let mut u = ChaCha8Rng::seed_from_u64(seed);
    let stored: Vec<f64> = (0..n * n).map(|_| cell(&mut u, ternary)).collect();
    let k = n / 8;
    let query: Vec<f64> = (0..n * n)
        .map(|i| {
            let (r, c) = (i / n + k, i % n + k);
            if r < n && c < n && u.random::<f64>() >= 0.1 {
                stored[r * n + c]
            } else {
                cell(&mut u, ternary)
            }
        })
        .collect();
    let g = GridGeometry { rows: n, cols: n, cell_size_m: 0.1, origin_m: [0.0, 0.0] };
    Ok((EvidenceGrid::from_probabilities(g, &query)?, EvidenceGrid::from_probabilities(g, &stored)?))
}

/// Case `case` of room `room` of a synthetic building of `side x side` cell grids (0.1 m cells): a
/// rectangle of 3 to 12 m (fixed per room) with 2-cell walls and up to three pieces of furniture, placed
/// at a random offset in the grid per case with 10% of its cells redrawn; unknown outside. Rooms of alike
/// sizes look alike: the worst case for library-level pruning (`benches/scale.sh`, `benches/library.rs`).
pub fn random_room(room: usize, case: usize, side: usize) -> evgrid::Result<EvidenceGrid> {
    let mut r = ChaCha8Rng::seed_from_u64(room as u64);
    let max = side.clamp(16, 120);
    let (h, w) = (r.random_range(max / 4..max), r.random_range(max / 4..max));
    let furniture: Vec<(usize, usize, usize, usize)> = (0..r.random_range(0..4))
        .map(|_| {
            (r.random_range(2..h - 6), r.random_range(2..w - 6), r.random_range(2..6), r.random_range(2..6))
        })
        .collect();
    let mut c = ChaCha8Rng::seed_from_u64(((room as u64) << 20) | case as u64);
    let (r0, c0) = (c.random_range(0..=side - h), c.random_range(0..=side - w));
    let p: Vec<f64> = (0..side * side)
        .map(|k| {
            let (y, x) = (k / side, k % side);
            if y < r0 || x < c0 || y >= r0 + h || x >= c0 + w {
                return 0.5;
            }
            let (y, x) = (y - r0, x - c0);
            if c.random::<f64>() < 0.1 {
                return [0.5, 0.2, 0.85][c.random_range(0..3)];
            }
            let wall = y < 2 || x < 2 || y >= h - 2 || x >= w - 2;
            let block =
                furniture.iter().any(|&(fy, fx, fh, fw)| y >= fy && y < fy + fh && x >= fx && x < fx + fw);
            if wall || block {
                0.9
            } else {
                0.2
            }
        })
        .collect();
    let g = GridGeometry { rows: side, cols: side, cell_size_m: 0.1, origin_m: [0.0, 0.0] };
    EvidenceGrid::from_probabilities(g, &p)
}
