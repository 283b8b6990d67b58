//! Unit tests of the engines' stages (the engines against the reference on random inputs are in
//! `tests/engines.rs`).

use super::mb::{mb_cell_upper, TANGENTS};
use super::naive::score_at;
use super::*;
use crate::metric::CellMetric;
use crate::testgrids::synthetic_pair;
use rand::{RngCore, SeedableRng};
use rand_chacha::ChaCha8Rng;

/// Takes the quintic MB bound whatever the number of candidates.
const QUINTIC_ALWAYS: Tuning = Tuning { quintic_min_candidates: 0 };

#[test]
fn the_mb_cell_bound_is_above_and_close() {
    let m = Metric::Mb;
    let mut probs: Vec<f64> = vec![0.0, 1.0, 0.5, 1e-300, 1.0 - 1e-16, 5e-324, 0.25, 0.75, 1.0 / 3.0];
    let mut x = ChaCha8Rng::seed_from_u64(0x2545_f491_4f6c_dd1d);
    for _ in 0..2000 {
        let bits = x.next_u64();
        let u = (bits >> 11) as f64 / (1u64 << 53) as f64;
        // Uniform, and crowding 0 and 1 as saturated grids do.
        probs.push(if bits.is_multiple_of(2) { u } else { u.powi(8) });
        probs.push(1.0 - u.powi(12));
    }
    for &a in &probs {
        for &b in probs.iter().step_by(7) {
            let (f, up) = (m.cell(a, b), mb_cell_upper(&TANGENTS, a, b));
            assert!(up >= f, "F({a}, {b}) = {f} > {up}");
            let v = a * b + (1.0 - a) * (1.0 - b);
            if v.is_normal() {
                assert!(up - f < 7e-4, "F({a}, {b}) = {f}, bound {up}");
            }
        }
    }
}

#[test]
fn hard_mismatches_keep_the_mb_bound_a_bound() {
    // The query matches two places of the stored grid: A exactly but for three hard cells of the
    // opposite sign, B with its hard cells right but eight strong (p = 0.97) cells flipped. A scores
    // a little higher, B's bound is higher (the bound is loose on strong mismatches), so B is
    // evaluated first and A must survive on its bound: one that over-credited the hard mismatches
    // would let B hide A.
    let n = 16;
    let mut x = ChaCha8Rng::seed_from_u64(0x9e37_79b9_7f4a_7c15);
    let mut soft = || {
        if x.next_u64().is_multiple_of(2) {
            0.2
        } else {
            0.8
        }
    };
    let mut q: Vec<f64> = (0..n * n).map(|_| soft()).collect();
    let (hard, strong) = ([17, 100, 201], [5, 40, 66, 90, 130, 170, 222, 250]);
    for &i in &hard {
        q[i] = 0.9996;
    }
    for &i in &strong {
        q[i] = 0.97;
    }
    let (cols, gap) = (3 * n, n);
    let mut s = vec![0.5; n * cols];
    for (i, &v) in q.iter().enumerate() {
        let (r, c) = (i / n, i % n);
        s[r * cols + c] = if hard.contains(&i) { 0.0004 } else { v };
        s[r * cols + c + gap + n / 2] = if strong.contains(&i) { 0.03 } else { v };
    }
    let geo = |c| evgrid::GridGeometry { rows: n, cols: c, cell_size_m: 0.1, origin_m: [0.0, 0.0] };
    let q = EvidenceGrid::from_probabilities(geo(n), &q).unwrap_or_else(|e| panic!("{e}"));
    let s = EvidenceGrid::from_probabilities(geo(cols), &s).unwrap_or_else(|e| panic!("{e}"));
    let opts = SearchOptions::default();
    let naive = register_naive(&q, &s, &Metric::Mb, &opts).unwrap_or_else(|e| panic!("{e}"));
    let (qp, sp) = (q.probabilities(), s.probabilities());
    let cells = super::domain::CellPair { q: &qp[..], q_size: (16, 16), s: &sp[..], s_size: (16, 48) };
    let b = score_at(&Metric::Mb, &cells, 24, 0);
    assert_eq!((naive.dx_cells, naive.dy_cells), (0, 0), "A wins");
    assert!(naive.score > b && naive.score - b < 2.0, "A {} just above B {b}", naive.score);
    for quintic in [false, true] {
        let tuning = if quintic { QUINTIC_ALWAYS } else { Tuning::default() };
        let (fast, _) = register_tuned(&q, &s, &Metric::Mb, None, &tuning).unwrap_or_else(|e| panic!("{e}"));
        assert_eq!(
            (fast.score, fast.dx_cells, fast.dy_cells),
            (naive.score, naive.dx_cells, naive.dy_cells),
            "quintic {quintic}"
        );
    }
}

#[test]
fn the_quintic_mb_bound_keeps_the_answer() {
    // Random grids with soft, hard, certain and unknown cells, the quintic bound taken every time.
    let mut x = ChaCha8Rng::seed_from_u64(0x2545_f491_4f6c_dd1d);
    let mut next = move || x.next_u64();
    for _ in 0..60 {
        let (rq, cq, rs, cs) = (
            1 + (next() % 14) as usize,
            1 + (next() % 14) as usize,
            1 + (next() % 14) as usize,
            1 + (next() % 14) as usize,
        );
        let mut grid = |rows: usize, cols: usize| {
            let p: Vec<f64> = (0..rows * cols)
                .map(|_| {
                    let u = (next() >> 11) as f64 / (1u64 << 53) as f64;
                    match next() % 7 {
                        0 => 0.5,
                        1 => 2e-4 * u,
                        2 => 1.0 - 2e-4 * u,
                        3 => [0.0, 1.0][(next() % 2) as usize],
                        _ => u,
                    }
                })
                .collect();
            let g = evgrid::GridGeometry { rows, cols, cell_size_m: 0.1, origin_m: [0.0, 0.0] };
            EvidenceGrid::from_probabilities(g, &p).unwrap_or_else(|e| panic!("{e}"))
        };
        let (q, s) = (grid(rq, cq), grid(rs, cs));
        let opts = SearchOptions::default();
        let naive = register_naive(&q, &s, &Metric::Mb, &opts).unwrap_or_else(|e| panic!("{e}"));
        let (fast, _) =
            register_tuned(&q, &s, &Metric::Mb, None, &QUINTIC_ALWAYS).unwrap_or_else(|e| panic!("{e}"));
        let same = fast.score == naive.score || (fast.score.is_nan() && naive.score.is_nan());
        assert!(
            same && (fast.dx_cells, fast.dy_cells) == (naive.dx_cells, naive.dy_cells),
            "fast {fast:?} naive {naive:?}"
        );
    }
}

#[test]
fn a_sharp_peak_leaves_one_tile_of_rows_to_invert() {
    for ternary in [true, false] {
        let metric = if ternary { Metric::LPS } else { Metric::Mb };
        let (q, s) = synthetic_pair(64, 7, ternary).unwrap_or_else(|e| panic!("{e}"));
        let opts = SearchOptions::default();
        let (fast, stats) =
            register_tuned(&q, &s, &metric, None, &Tuning::default()).unwrap_or_else(|e| panic!("{e}"));
        let rows = stats.rows_inverted;
        let naive = register_naive(&q, &s, &metric, &opts).unwrap_or_else(|e| panic!("{e}"));
        assert_eq!((fast.score, fast.dx_cells, fast.dy_cells), (naive.score, naive.dx_cells, naive.dy_cells));
        assert_eq!((fast.dx_cells, fast.dy_cells), (8, 8));
        // Of the 128 rows of the 128 x 128 correlation, the tile holding the peak's row.
        assert_eq!(rows, crate::fft2::TILE, "{metric:?}");
    }
}

#[test]
fn grids_too_different_in_shape_are_refused_before_anything_is_allocated() {
    use evgrid::GridGeometry;
    let line = |rows: usize, cols: usize| {
        let p: Vec<f64> = (0..rows * cols).map(|i| if i % 3 == 0 { 0.9 } else { 0.2 }).collect();
        EvidenceGrid::from_probabilities(
            GridGeometry { rows, cols, cell_size_m: 0.1, origin_m: [0.0, 0.0] },
            &p,
        )
        .unwrap_or_else(|e| panic!("{e}"))
    };
    let (wide, tall) = (line(1, 100_000), line(100_000, 1));
    let (lo, hi) = crate::metric::LPS_THRESHOLDS;
    for metric in [Metric::Mb, Metric::Lps { lo, hi }] {
        let e = register(&wide, &tall, &metric, Engine::Fast, &SearchOptions::default()).err();
        let text = e.map(|e| e.to_string()).unwrap_or_default();
        assert!(text.contains("1 x 100000 and 100000 x 1 cells are too different in shape"), "{text}");
    }
    // Thin grids of matching shape still register, and right: the two lines repeat with period 3, so
    // every shift by a multiple of 3 that keeps the shorter line inside the longer (overlap 90,000)
    // matches cell for cell, and the tie goes to the smallest shift.
    let short = line(1, 90_000);
    let r = register(&wide, &short, &Metric::Mb, Engine::Fast, &SearchOptions::default())
        .unwrap_or_else(|e| panic!("{e}"));
    let own: f64 = short.probabilities().iter().map(|&p| Metric::Mb.cell(p, p)).sum();
    assert_eq!((r.dx_cells, r.dy_cells, r.overlap), (0, 0, 90_000), "{r:?}");
    assert!((r.score - own).abs() < 1e-6 * own, "score {} against {own}", r.score);
}
