//! The reference engine: every shift, every cell, the paper's formula as it is written.

use super::domain::{check_cells, Candidate, CellPair, Domain};
use super::{Registration, SearchOptions};
use crate::error::Result;
use crate::metric::CellMetric;
use evgrid::EvidenceGrid;

/// `M` at one shift: `F` summed over the overlap in row-major order (the reference's summation).
pub(crate) fn score_at<M: CellMetric + ?Sized>(
    metric: &M,
    cells: &CellPair<'_, f64>,
    dx: i64,
    dy: i64,
) -> f64 {
    let mut sum = 0.0;
    for (a, b) in cells.overlap_rows(dx, dy) {
        for (&x, &y) in a.iter().zip(b) {
            sum += metric.cell(x, y);
        }
    }
    sum
}

/// The reference engine: every shift, every cell, `F` from the metric.
pub fn register_naive(
    query: &EvidenceGrid,
    stored: &EvidenceGrid,
    metric: &dyn CellMetric,
    opts: &SearchOptions,
) -> Result<Registration> {
    check_cells(query.geometry(), stored.geometry())?;
    let d = Domain::new((query.rows(), query.cols()), (stored.rows(), stored.cols()), opts.window);
    let (q, s) = (query.probabilities(), stored.probabilities());
    let cells = CellPair { q: &q[..], q_size: (d.rq, d.cq), s: &s[..], s_size: (d.rs, d.cs) };
    let mut best: Option<Candidate> = None;
    let (y0, y1) = d.dy_range();
    let (x0, x1) = d.dx_range();
    for dy in y0..=y1 {
        for dx in x0..=x1 {
            let score = score_at(metric, &cells, dx, dy);
            let c = Candidate { score, overlap: d.overlap(dx, dy), dx, dy };
            if best.is_none_or(|b| c.beats(&b)) {
                best = Some(c);
            }
        }
    }
    let b =
        best.ok_or_else(|| crate::error::invalid("window", format!("{:?}", opts.window), "leaves no shift"))?;
    Ok(b.registration(query.geometry(), stored.geometry()))
}
