//! The fast engines against the naive reference, on random grids, and the shift round trip.

use evgrid::{build_grid, EvidenceGrid, GridConfig, GridGeometry};
use placelib::{
    register, register_naive, register_pair, score_matrix, Engine, LpsCrop, Metric, PlaceError, PlaceLibrary,
    PreparedGrid, Query, RecognizeConfig, RotationSearch, SearchOptions,
};
use proptest::prelude::*;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use sonar_sim::{office, simulate_case, SimConfig};

/// A grid whose cells are drawn from a mixture: unknown, certain or nearly, near the LPS thresholds,
/// anything.
fn grid_strategy(max_side: usize) -> impl Strategy<Value = EvidenceGrid> {
    (1..=max_side, 1..=max_side, any::<u64>(), 0u8..4).prop_map(|(rows, cols, seed, style)| {
        let mut x = ChaCha8Rng::seed_from_u64(seed);
        let p: Vec<f64> = (0..rows * cols)
            .map(|_| {
                let u: f64 = x.random();
                match (style, x.random_range(0..8)) {
                    (_, 0) | (_, 1) => 0.5,
                    (1, 2) => 0.0,
                    (1, 3) => 1.0,
                    // Near-certain ("hard") cells, as a wide clamp leaves them.
                    (1, 4) => 1e-3 * u,
                    (1, 5) => 1.0 - 1e-3 * u,
                    (2, _) => [0.2, 0.33, 1.0 / 3.0, 0.34, 0.66, 2.0 / 3.0, 0.67, 0.9][x.random_range(0..8)],
                    (3, _) => 0.12 + 0.85 * u,
                    _ => u,
                }
            })
            .collect();
        let g = GridGeometry { rows, cols, cell_size_m: 0.1, origin_m: [0.0, 0.0] };
        EvidenceGrid::from_probabilities(g, &p).unwrap_or_else(|e| panic!("{e}"))
    })
}

/// A query cut from a random stored grid at a random offset, with a fraction of its cells redrawn: one
/// shift stands far above the rest, so the fast engines skip most of the correlation's rows.
fn peaked_pair(max_side: usize) -> impl Strategy<Value = (EvidenceGrid, EvidenceGrid)> {
    (grid_strategy(max_side), 0.0..0.4f64, any::<u64>()).prop_flat_map(move |(s, noise, seed)| {
        let (rows, cols) = (s.rows(), s.cols());
        (1..=rows, 1..=cols).prop_flat_map(move |(qr, qc)| {
            let s = s.clone();
            (0..=rows - qr, 0..=cols - qc).prop_map(move |(r0, c0)| {
                let mut x = ChaCha8Rng::seed_from_u64(seed);
                let p = s.probabilities();
                let cells: Vec<f64> = (0..qr * qc)
                    .map(|i| {
                        let u: f64 = x.random();
                        if u < noise {
                            1.0 - u / noise
                        } else {
                            p[(r0 + i / qc) * cols + c0 + i % qc]
                        }
                    })
                    .collect();
                let g = GridGeometry { rows: qr, cols: qc, cell_size_m: 0.1, origin_m: [0.0, 0.0] };
                (EvidenceGrid::from_probabilities(g, &cells).unwrap_or_else(|e| panic!("{e}")), s.clone())
            })
        })
    })
}

/// A small grid of few states (unknown mostly, then free or occupied, certain or not) at a random
/// origin: many shifts tie on score, overlap and distance, so the tie-break decides.
fn tied_grid() -> impl Strategy<Value = EvidenceGrid> {
    (1usize..=6, 1usize..=6, any::<u64>(), -3i32..=3, -3i32..=3).prop_map(|(rows, cols, seed, ox, oy)| {
        let mut x = ChaCha8Rng::seed_from_u64(seed);
        let p: Vec<f64> =
            (0..rows * cols).map(|_| [0.5, 0.5, 0.5, 0.9, 0.1, 1.0, 0.0][x.random_range(0..7)]).collect();
        let g = GridGeometry {
            rows,
            cols,
            cell_size_m: 0.1,
            origin_m: [f64::from(ox) * 0.1, f64::from(oy) * 0.3],
        };
        EvidenceGrid::from_probabilities(g, &p).unwrap_or_else(|e| panic!("{e}"))
    })
}

fn same(a: &placelib::Registration, b: &placelib::Registration) -> bool {
    (a.score == b.score || (a.score.is_nan() && b.score.is_nan()))
        && (a.dx_cells, a.dy_cells, a.overlap) == (b.dx_cells, b.dy_cells, b.overlap)
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(300))]

    #[test]
    fn fast_lps_equals_naive(q in grid_strategy(24), s in grid_strategy(24), window in prop::option::of(0u32..8)) {
        let opts = SearchOptions { window, rotation: None };
        let m = Metric::LPS;
        let naive = register_naive(&q, &s, &m, &opts).unwrap_or_else(|e| panic!("{e}"));
        let fast = register(&q, &s, &m, Engine::Fast, &opts).unwrap_or_else(|e| panic!("{e}"));
        prop_assert!(same(&naive, &fast), "naive {:?} fast {:?}", naive, fast);
    }

    #[test]
    fn fast_mb_equals_naive(q in grid_strategy(20), s in grid_strategy(20), window in prop::option::of(0u32..8)) {
        let opts = SearchOptions { window, rotation: None };
        let m = Metric::Mb;
        let naive = register_naive(&q, &s, &m, &opts).unwrap_or_else(|e| panic!("{e}"));
        let fast = register(&q, &s, &m, Engine::Fast, &opts).unwrap_or_else(|e| panic!("{e}"));
        prop_assert!(same(&naive, &fast), "naive {:?} fast {:?}", naive, fast);
    }

    #[test]
    fn fast_equals_naive_on_peaked_pairs((q, s) in peaked_pair(40), window in prop::option::of(0u32..12)) {
        let opts = SearchOptions { window, rotation: None };
        for m in [Metric::LPS, Metric::Mb] {
            let naive = register_naive(&q, &s, &m, &opts).unwrap_or_else(|e| panic!("{e}"));
            let fast = register(&q, &s, &m, Engine::Fast, &opts).unwrap_or_else(|e| panic!("{e}"));
            prop_assert!(same(&naive, &fast), "{:?}: naive {:?} fast {:?}", m, naive, fast);
        }
    }

    #[test]
    fn a_score_matrix_searches_each_pair_once_and_answers_as_every_query_does(
        grids in prop::collection::vec(prop_oneof![tied_grid(), grid_strategy(14)], 1..7),
        window in prop::option::of(0u32..5),
    ) {
        let labels: Vec<usize> = (0..grids.len()).collect();
        let places: Vec<String> = labels.iter().map(|l| l.to_string()).collect();
        let mut lib = PlaceLibrary::new();
        for g in &grids {
            lib.insert("p", g.clone(), Default::default()).unwrap_or_else(|e| panic!("{e}"));
        }
        for metric in [Metric::LPS, Metric::Mb] {
            let cfg = RecognizeConfig { metric, search: SearchOptions { window, rotation: None }, ..RecognizeConfig::default() };
            let m = score_matrix(&grids, &labels, &places, None, &cfg, &|| {}).unwrap_or_else(|e| panic!("{e}"));
            for (i, q) in grids.iter().enumerate() {
                for (j, r) in lib.match_all(q, &cfg).unwrap_or_else(|e| panic!("{e}")).iter().enumerate() {
                    let k = i * grids.len() + j;
                    prop_assert!(
                        (m.scores[k] == r.score || (m.scores[k].is_nan() && r.score.is_nan()))
                            && m.overlaps[k] == r.overlap
                            && m.offsets_m[k] == r.query_origin_in_stored_m,
                        "{metric:?} {i} against {j}: matrix {} {} {:?}, query {r:?}",
                        m.scores[k], m.overlaps[k], m.offsets_m[k]
                    );
                }
            }
        }
    }

    #[test]
    fn a_rotation_search_skipping_what_cannot_beat_the_best_angle_equals_the_naive_one(
        q in prop_oneof![tied_grid(), grid_strategy(16)],
        s in prop_oneof![tied_grid(), grid_strategy(16)],
        window in prop::option::of(0u32..6),
    ) {
        let rotation = Some(placelib::RotationSearch { max_deg: 90.0, step_deg: 30.0 });
        let opts = SearchOptions { window, rotation };
        for m in [Metric::LPS, Metric::Mb] {
            let naive = register(&q, &s, &m, Engine::Naive, &opts).unwrap_or_else(|e| panic!("{e}"));
            let fast = register(&q, &s, &m, Engine::Fast, &opts).unwrap_or_else(|e| panic!("{e}"));
            prop_assert!(
                same(&naive, &fast) && naive.rotation_rad == fast.rotation_rad,
                "{m:?}: naive {naive:?} fast {fast:?}"
            );
        }
    }

    #[test]
    fn a_stored_grid_known_by_its_lps_crop_alone_registers_as_the_grid(
        q in grid_strategy(24),
        s in grid_strategy(24),
        window in prop::option::of(0u32..8),
        origin in (-5i32..5, -5i32..5),
        thresholds in prop::sample::select(vec![(1.0 / 3.0, 2.0 / 3.0), (0.2, 0.9), (0.5, 0.5)]),
        rotate in any::<bool>(),
    ) {
        // The stored grid somewhere else in the world, so the offset in metres depends on its origin.
        let g = s.geometry();
        let moved = GridGeometry { origin_m: [f64::from(origin.0) * 0.3, f64::from(origin.1) * 0.1], ..*g };
        let s = EvidenceGrid::from_log_odds(moved, s.log_odds_cells().to_vec()).unwrap_or_else(|e| panic!("{e}"));
        let m = Metric::Lps { lo: thresholds.0, hi: thresholds.1 };
        let rotation = rotate.then_some(RotationSearch { max_deg: 4.0, step_deg: 2.0 });
        let opts = SearchOptions { window, rotation };
        let crop = PreparedGrid::new(s.clone()).lps_crop(m).unwrap_or_else(|e| panic!("{e}"));
        let back = LpsCrop::from_bytes(&crop.to_bytes()).unwrap_or_else(|e| panic!("{e}"));
        prop_assert_eq!(&back, &crop);
        let stored = PreparedGrid::from_lps_crop(back);
        let query = Query::new(q.clone());
        let want = register(&q, &s, &m, Engine::Fast, &opts).unwrap_or_else(|e| panic!("{e}"));
        let got = register_pair(&query, &stored, &m, Engine::Fast, &opts).unwrap_or_else(|e| panic!("{e}"));
        prop_assert_eq!(got, want);
        // What needs the cells is refused, never answered from the crop.
        let other = Metric::Lps { lo: 0.1, hi: 0.95 };
        for (metric, engine) in [(Metric::Mb, Engine::Fast), (other, Engine::Fast), (m, Engine::Naive)] {
            let r = register_pair(&query, &stored, &metric, engine, &opts);
            prop_assert!(matches!(r, Err(PlaceError::OnlyLpsCrop { .. })), "{:?} {:?}: {:?}", metric, engine, r);
        }
    }

    #[test]
    fn lps_crop_bytes_that_are_not_one_are_refused(bytes in prop::collection::vec(any::<u8>(), 0..400), flips in prop::collection::vec((any::<prop::sample::Index>(), 0u8..8), 1..4)) {
        // Arbitrary bytes, and a real crop with a few bits flipped: an error or a crop, never a panic,
        // and a crop only when its bytes say exactly that crop.
        let _ = LpsCrop::from_bytes(&bytes);
        let g = GridGeometry { rows: 9, cols: 7, cell_size_m: 0.1, origin_m: [0.0, 0.0] };
        let p: Vec<f64> = (0..63).map(|i| [0.5, 0.9, 0.1, 0.5, 0.5][(i * 7 + i / 5) % 5]).collect();
        let grid = EvidenceGrid::from_probabilities(g, &p).unwrap_or_else(|e| panic!("{e}"));
        let mut b = PreparedGrid::new(grid).lps_crop(Metric::LPS).unwrap_or_else(|e| panic!("{e}")).to_bytes();
        for (i, bit) in flips {
            let k = i.index(b.len());
            b[k] ^= 1 << bit;
        }
        if let Ok(c) = LpsCrop::from_bytes(&b) {
            prop_assert_eq!(c.to_bytes(), b);
        }
    }

    #[test]
    fn lps_thresholds_are_honoured(q in grid_strategy(12), s in grid_strategy(12)) {
        let m = Metric::Lps { lo: 0.2, hi: 0.9 };
        let opts = SearchOptions::default();
        let naive = register_naive(&q, &s, &m, &opts).unwrap_or_else(|e| panic!("{e}"));
        let fast = register(&q, &s, &m, Engine::Fast, &opts).unwrap_or_else(|e| panic!("{e}"));
        prop_assert!(same(&naive, &fast));
    }
}

fn sim_grid(place: usize, case: u64) -> EvidenceGrid {
    let w = office();
    let c = simulate_case(&w, place, &SimConfig::default(), 5, case).unwrap_or_else(|e| panic!("{e}"));
    build_grid(&c.scans, &GridConfig::default()).unwrap_or_else(|e| panic!("{e}"))
}

/// A sub-grid of `g`: rows `r0..r0 + rows`, columns `c0..c0 + cols`.
fn cut(g: &EvidenceGrid, r0: usize, c0: usize, rows: usize, cols: usize) -> EvidenceGrid {
    let src = g.log_odds_cells();
    let mut cells = Vec::new();
    for r in r0..r0 + rows {
        cells.extend_from_slice(&src[r * g.cols() + c0..r * g.cols() + c0 + cols]);
    }
    // The cut keeps its cells but gets a frame of its own (origin at its first cell).
    let geo = GridGeometry { rows, cols, cell_size_m: g.cell_size_m(), origin_m: [0.0, 0.0] };
    EvidenceGrid::from_log_odds(geo, cells).unwrap_or_else(|e| panic!("{e}"))
}

#[test]
fn a_cut_and_shifted_grid_registers_back_to_its_offset() {
    // After Cartographer's matcher test: known offsets, both metrics, both engines.
    for (place, r0, c0) in [(0usize, 7usize, 11usize), (3, 15, 4), (4, 0, 9), (2, 12, 12)] {
        let g = sim_grid(place, 0);
        let (rows, cols) = (g.rows() - r0 - 3, g.cols() - c0 - 2);
        let q = cut(&g, r0, c0, rows, cols);
        for metric in [Metric::LPS, Metric::Mb] {
            let r = register(&q, &g, &metric, Engine::Fast, &SearchOptions::default())
                .unwrap_or_else(|e| panic!("{e}"));
            assert_eq!((r.dx_cells, r.dy_cells), (c0 as i64, r0 as i64), "place {place} {metric:?}");
            assert_eq!(r.overlap, (rows * cols) as u64);
        }
    }
}

#[test]
fn fast_equals_naive_on_simulated_grids() {
    // Grids of realistic size (about 90 x 90 cells): one full search per metric, of two places, and
    // every other pair within a window (the full naive search is O(N^4): a second each at this size).
    let grids: Vec<EvidenceGrid> = (0..3).map(|p| sim_grid(p, 1)).collect();
    for (metric, (a, b)) in [(Metric::LPS, (0, 1)), (Metric::Mb, (2, 0))] {
        let opts = SearchOptions::default();
        let n = register_naive(&grids[a], &grids[b], &metric, &opts).unwrap_or_else(|e| panic!("{e}"));
        let f =
            register(&grids[a], &grids[b], &metric, Engine::Fast, &opts).unwrap_or_else(|e| panic!("{e}"));
        assert!(same(&n, &f), "{metric:?}: naive {n:?} fast {f:?}");
    }
    for q in &grids {
        for s in &grids {
            for metric in [Metric::LPS, Metric::Mb] {
                let opts = SearchOptions { window: Some(6), rotation: None };
                let n = register_naive(q, s, &metric, &opts).unwrap_or_else(|e| panic!("{e}"));
                let f = register(q, s, &metric, Engine::Fast, &opts).unwrap_or_else(|e| panic!("{e}"));
                assert!(same(&n, &f), "{metric:?}: naive {n:?} fast {f:?}");
            }
        }
    }
}

#[test]
fn serial_equals_parallel_and_runs_repeat() {
    let mut lib = PlaceLibrary::new();
    for p in 0..6 {
        for case in 0..2 {
            lib.insert(&format!("p{p}"), sim_grid(p, case), Default::default())
                .unwrap_or_else(|e| panic!("{e}"));
        }
    }
    let q = sim_grid(4, 7);
    for metric in [Metric::LPS, Metric::Mb] {
        let par = RecognizeConfig { metric, ..RecognizeConfig::default() };
        let ser = RecognizeConfig { parallel: false, ..par };
        let a = lib.recognize(&q, &par).unwrap_or_else(|e| panic!("{e}"));
        let b = lib.recognize(&q, &ser).unwrap_or_else(|e| panic!("{e}"));
        let c = lib.recognize(&q, &par).unwrap_or_else(|e| panic!("{e}"));
        assert_eq!(a, b);
        assert_eq!(a, c);
        // The naive engine through the whole library, within a window (the unwindowed pairs are checked
        // above and in the property tests).
        let search = SearchOptions { window: Some(5), rotation: None };
        let fast = RecognizeConfig { search, ..par };
        let naive = RecognizeConfig { engine: Engine::Naive, ..fast };
        let f = lib.recognize(&q, &fast).unwrap_or_else(|e| panic!("{e}"));
        let n = lib.recognize(&q, &naive).unwrap_or_else(|e| panic!("{e}"));
        assert_eq!(f, n, "{metric:?}");
    }
}

#[test]
fn ties_follow_the_rule() {
    // A single occupied cell against a grid with two equal matches: the smaller |dx| + |dy| wins, then the
    // smaller (dy, dx).
    let g = |rows, cols, p: &[f64]| {
        EvidenceGrid::from_probabilities(
            GridGeometry { rows, cols, cell_size_m: 0.1, origin_m: [0.0, 0.0] },
            p,
        )
        .unwrap_or_else(|e| panic!("{e}"))
    };
    let q = g(1, 1, &[0.9]);
    let s = g(1, 5, &[0.9, 0.5, 0.5, 0.5, 0.9]);
    for engine in [Engine::Naive, Engine::Fast] {
        let r = register(&q, &s, &Metric::LPS, engine, &SearchOptions::default())
            .unwrap_or_else(|e| panic!("{e}"));
        assert_eq!((r.score, r.dx_cells, r.dy_cells), (1.0, 0, 0), "{engine:?}");
    }
    let s = g(3, 3, &[0.5, 0.9, 0.5, 0.9, 0.5, 0.9, 0.5, 0.9, 0.5]);
    for engine in [Engine::Naive, Engine::Fast] {
        let r = register(&q, &s, &Metric::LPS, engine, &SearchOptions::default())
            .unwrap_or_else(|e| panic!("{e}"));
        // Candidates (1,0), (0,1), (2,1), (1,2) all score 1 with overlap 1; |dx|+|dy| = 1 for (1,0) and
        // (0,1); the smallest (dy, dx) is dy = 0, dx = 1.
        assert_eq!((r.dx_cells, r.dy_cells), (1, 0), "{engine:?}");
    }
    // Larger overlap wins among equal scores: nothing known at all, so every shift scores 0.
    let q = g(2, 2, &[0.5; 4]);
    let s = g(3, 3, &[0.5; 9]);
    for engine in [Engine::Naive, Engine::Fast] {
        let r = register(&q, &s, &Metric::LPS, engine, &SearchOptions::default())
            .unwrap_or_else(|e| panic!("{e}"));
        assert_eq!((r.score, r.overlap, r.dx_cells, r.dy_cells), (0.0, 4, 0, 0), "{engine:?}");
    }
}

#[test]
fn a_rotation_search_undoes_a_known_rotation() {
    let g = sim_grid(3, 0);
    let q = placelib::rotate::rotate(&g, 4f64.to_radians()).unwrap_or_else(|e| panic!("{e}"));
    let opts = SearchOptions {
        window: None,
        rotation: Some(placelib::RotationSearch { max_deg: 6.0, step_deg: 2.0 }),
    };
    let r = register(&q, &g, &Metric::LPS, Engine::Fast, &opts).unwrap_or_else(|e| panic!("{e}"));
    assert!((r.rotation_rad.to_degrees() + 4.0).abs() < 1e-9, "found {} deg", r.rotation_rad.to_degrees());
    // The robot (origin of the query frame) lies at the origin of the stored frame, to within a cell.
    assert!(
        r.query_origin_in_stored_m[0].hypot(r.query_origin_in_stored_m[1]) <= 0.15,
        "{:?}",
        r.query_origin_in_stored_m
    );
}
