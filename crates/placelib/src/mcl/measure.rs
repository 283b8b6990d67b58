//! The measurement's inner loop: a query's LPS ternary cells laid on a map at a position.

use super::SessionMap;
use evgrid::EvidenceGrid;

/// A query's LPS ternary cells, row by row, with the span of each row that holds known cells.
pub(super) struct TernaryQuery {
    cols: usize,
    /// -1, 0, 1 per cell, row-major.
    cells: Vec<i8>,
    /// `[first, end)` columns of each row's known cells (empty when the row knows none).
    spans: Vec<(usize, usize)>,
    /// Where the query's frame origin lies in its own grid's frame (its geometry's origin), metres.
    origin_m: [f64; 2],
    /// Known cells: the query's LPS self score.
    known: i64,
}

impl TernaryQuery {
    pub(super) fn new(query: &EvidenceGrid) -> Self {
        let (lo, hi) = crate::metric::LPS_THRESHOLDS;
        let (rows, cols) = (query.rows(), query.cols());
        let cells: Vec<i8> =
            query.probabilities().iter().map(|&p| crate::metric::ternary(p, lo, hi)).collect();
        let spans = (0..rows)
            .map(|r| {
                let row = &cells[r * cols..(r + 1) * cols];
                match (row.iter().position(|&t| t != 0), row.iter().rposition(|&t| t != 0)) {
                    (Some(a), Some(b)) => (a, b + 1),
                    _ => (0, 0),
                }
            })
            .collect();
        let known = cells.iter().filter(|&&t| t != 0).count() as i64;
        Self { cols, cells, spans, origin_m: query.geometry().origin_m, known }
    }

    /// The similarity of the query standing at session position `at_m` on map `m`, on the query's
    /// footprint: its LPS score over the cells the map covers, normalised by the query's self score
    /// and the map's self score on those cells ([`crate::openset::similarity`]). Each query cell is
    /// the map cell under its centre.
    pub(super) fn similarity(&self, m: &SessionMap, at_m: [f64; 2]) -> f64 {
        let (score, self_map) = self.scores(m, at_m);
        crate::openset::similarity(score as f64, self.known as f64, self_map as f64)
    }

    /// The LPS score of the query standing at `at_m` on map `m`, and the map's self score on the
    /// cells under the query's known ones.
    fn scores(&self, m: &SessionMap, at_m: [f64; 2]) -> (i64, i64) {
        let g = m.grid.geometry();
        let cell = g.cell_size_m;
        // Map column of query column c: c + dc (the centre's floor, the same for every cell).
        let shift = |k: usize| {
            ((at_m[k] + self.origin_m[k] - m.map_origin_in_session_m[k] - g.origin_m[k]) / cell + 0.5).floor()
        };
        let (dc, dr) = (shift(0), shift(1));
        if !(dc.abs() < 1e9 && dr.abs() < 1e9) {
            return (0, 0);
        }
        let (dc, dr) = (dc as i64, dr as i64);
        let (mut score, mut self_map) = (0i64, 0i64);
        for (r, &(a, b)) in self.spans.iter().enumerate() {
            let mr = r as i64 + dr;
            if a >= b || mr < 0 || mr >= g.rows as i64 {
                continue;
            }
            // Query columns whose map column lies inside the map.
            let c0 = (a as i64).max(-dc);
            let c1 = (b as i64).min(g.cols as i64 - dc);
            if c0 >= c1 {
                continue;
            }
            let q = &self.cells[r * self.cols + c0 as usize..r * self.cols + c1 as usize];
            let start = mr as usize * g.cols + (c0 + dc) as usize;
            let t = &m.ternary[start..start + q.len()];
            let (s, n) = q.iter().zip(t).fold((0i32, 0i32), |(s, n), (&x, &y)| {
                (s + i32::from(x * y), n + i32::from((x * x) * (y * y)))
            });
            score += i64::from(s);
            self_map += i64::from(n);
        }
        (score, self_map)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::metric::{CellMetric, Metric};
    use evgrid::GridGeometry;
    use rand::Rng;
    use rand::SeedableRng;
    use rand_chacha::ChaCha8Rng;

    fn random_grid(rng: &mut ChaCha8Rng, rows: usize, cols: usize, origin_m: [f64; 2]) -> EvidenceGrid {
        let cells: Vec<f64> =
            (0..rows * cols).map(|_| [0.1, 0.5, 0.9, 0.3, 0.7][rng.random_range(0..5)]).collect();
        EvidenceGrid::from_probabilities(GridGeometry { rows, cols, cell_size_m: 0.1, origin_m }, &cells)
            .unwrap_or_else(|e| panic!("{e}"))
    }

    /// The naive footprint similarity: every known query cell's centre looked up in the map.
    fn naive(query: &EvidenceGrid, m: &SessionMap, at_m: [f64; 2]) -> (f64, usize) {
        let metric = Metric::LPS;
        let (mut score, mut self_query, mut self_map, mut covered) = (0.0, 0.0, 0.0, 0);
        for r in 0..query.rows() {
            for c in 0..query.cols() {
                let p = query.probability(r, c).get();
                if metric.cell(p, p) == 0.0 {
                    continue;
                }
                self_query += metric.cell(p, p);
                let centre = query.geometry().cell_center(r, c);
                if let Some(pm) = m.probability_at([at_m[0] + centre.x, at_m[1] + centre.y]) {
                    score += metric.cell(p, pm);
                    self_map += metric.cell(pm, pm);
                    covered += 1;
                }
            }
        }
        (crate::openset::similarity(score, self_query, self_map), covered)
    }

    #[test]
    fn the_ternary_footprint_equals_the_naive_one_on_random_grids() {
        let mut rng = ChaCha8Rng::seed_from_u64(7);
        let mut overlapping = 0;
        for _ in 0..200 {
            let (qr, qc) = (rng.random_range(1..12), rng.random_range(1..12));
            let (mr, mc) = (rng.random_range(1..20), rng.random_range(1..20));
            let q_origin = [rng.random_range(-1.0..1.0), rng.random_range(-1.0..1.0)];
            let m_origin = [rng.random_range(-1.0..1.0), rng.random_range(-1.0..1.0)];
            let query = random_grid(&mut rng, qr, qc, q_origin);
            let map = SessionMap::new(
                0,
                random_grid(&mut rng, mr, mc, m_origin),
                [rng.random_range(-3.0..3.0), rng.random_range(-3.0..3.0)],
            );
            let tq = TernaryQuery::new(&query);
            for _ in 0..10 {
                // Around the map, so most positions overlap it, some only in part, some not at all.
                let at: [f64; 2] = std::array::from_fn(|k| {
                    map.map_origin_in_session_m[k] + m_origin[k] - q_origin[k] + rng.random_range(-1.0..1.5)
                });
                let (fast, (slow, covered)) = (tq.similarity(&map, at), naive(&query, &map, at));
                assert!((fast - slow).abs() < 1e-12, "at {at:?}: {fast} against {slow}");
                overlapping += usize::from(covered > 0);
            }
        }
        assert!(overlapping > 500, "only {overlapping} of 2000 positions overlapped their map");
    }
}
