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
