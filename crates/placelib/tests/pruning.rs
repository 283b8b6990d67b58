//! Pruned recognition gives exactly the full search's answer: on random libraries (grids of random sizes
//! and cells, several places, both metrics, other LPS thresholds, windows and rotations) and on a
//! simulated one, where it also registers fewer grids than it stores.

use evgrid::{build_grid, EvidenceGrid, GridConfig, GridGeometry};
use placelib::{Metric, PlaceLibrary, RecognizeConfig, RotationSearch, SearchOptions};
use proptest::prelude::*;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use sensorlog::Provenance;
use sonar_sim::{office, simulate_case, SimConfig};

/// A grid of random size whose cells mix unknown, certain, near-threshold and arbitrary values; some
/// grids are mostly one value (so that scores tie often).
fn random_grid(x: &mut ChaCha8Rng, max_side: usize) -> EvidenceGrid {
    let (rows, cols) = (x.random_range(1..=max_side), x.random_range(1..=max_side));
    let style = x.random_range(0..4);
    let p: Vec<f64> = (0..rows * cols)
        .map(|_| {
            let u: f64 = x.random();
            match (style, x.random_range(0..6)) {
                (_, 0) | (_, 1) => 0.5,
                (0, _) => [0.1, 0.5, 0.9][x.random_range(0..3)],
                (1, _) => [0.0, 1.0, 0.3, 1.0 / 3.0, 2.0 / 3.0, 0.7][x.random_range(0..6)],
                (2, _) => 0.12 + 0.85 * u,
                _ => u,
            }
        })
        .collect();
    let g = GridGeometry { rows, cols, cell_size_m: 0.1, origin_m: [0.0, 0.0] };
    EvidenceGrid::from_probabilities(g, &p).unwrap_or_else(|e| panic!("{e}"))
}

fn check(
    lib: &PlaceLibrary,
    query: &EvidenceGrid,
    cfg: &RecognizeConfig,
    top: usize,
) -> Result<usize, String> {
    let full = lib.recognize(query, cfg).map_err(|e| e.to_string())?;
    let pruned = lib.recognize_pruned(query, cfg, top).map_err(|e| e.to_string())?;
    let same_reg = |a: &placelib::Registration, b: &placelib::Registration| {
        (a.score, a.dx_cells, a.dy_cells, a.overlap, a.rotation_rad)
            == (b.score, b.dx_cells, b.dy_cells, b.overlap, b.rotation_rad)
    };
    if pruned.place != full.place
        || pruned.entry != full.entry
        || !same_reg(&pruned.registration, &full.registration)
    {
        return Err(format!(
            "pruned {pruned:?}\nfull {:?} {} {:?}",
            full.place, full.entry, full.registration
        ));
    }
    let want: Vec<(String, f64, u64)> =
        full.ranked.iter().take(top).map(|p| (p.place.clone(), p.best_score, p.best_entry)).collect();
    let got: Vec<(String, f64, u64)> =
        pruned.ranked.iter().map(|p| (p.place.clone(), p.best_score, p.best_entry)).collect();
    if want != got {
        return Err(format!("top {top}: pruned {got:?}, full {want:?}"));
    }
    // Every registration the pruned search made is the full search's.
    for (id, r) in &pruned.matches {
        let f = full.matches.iter().find(|(i, _)| i == id).map(|(_, r)| *r);
        if f.is_none_or(|f| !same_reg(&f, r)) {
            return Err(format!("entry {id}: pruned {r:?}, full {f:?}"));
        }
    }
    Ok(pruned.visited)
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(120))]

    #[test]
    fn every_bound_is_at_least_the_exact_best_score(
        seed in any::<u64>(),
        metric in 0u8..3,
        window in prop::option::of(0u32..12),
        copy in any::<bool>(),
    ) {
        let mut x = ChaCha8Rng::seed_from_u64(seed);
        let stored = random_grid(&mut x, 48);
        // A query of its own, or the stored grid itself (the tightest case: the bound meets the score).
        let query = if copy { stored.clone() } else { random_grid(&mut x, 48) };
        let metric = match metric {
            0 => Metric::LPS,
            1 => Metric::Mb,
            _ => Metric::Lps { lo: 0.2, hi: 0.6 },
        };
        let cfg = RecognizeConfig { metric, search: SearchOptions { window, rotation: None }, ..RecognizeConfig::default() };
        let exact = placelib::register_naive(&query, &stored, &metric, &cfg.search).unwrap_or_else(|e| panic!("{e}"));
        let bounds = placelib::prune::score_bounds(&query, &placelib::GridSummary::of(&stored), &cfg)
            .unwrap_or_else(|e| panic!("{e}"));
        for b in &bounds {
            prop_assert!(*b >= exact.score, "bounds {:?} below the exact score {}", bounds, exact.score);
        }
    }

    #[test]
    fn pruned_equals_full_on_random_libraries(
        seed in any::<u64>(),
        n in 1usize..14,
        places in 1usize..5,
        metric in 0u8..3,
        window in prop::option::of(0u32..12),
        rotate in any::<bool>(),
        top in 1usize..4,
    ) {
        let mut x = ChaCha8Rng::seed_from_u64(seed);
        let mut lib = PlaceLibrary::new();
        for _ in 0..n {
            let place = format!("p{}", x.random_range(0..places));
            lib.insert(&place, random_grid(&mut x, 40), Provenance::new()).unwrap_or_else(|e| panic!("{e}"));
        }
        let metric = match metric {
            0 => Metric::LPS,
            1 => Metric::Mb,
            _ => Metric::Lps { lo: 0.2, hi: 0.6 },
        };
        let rotation = rotate.then_some(RotationSearch { max_deg: 10.0, step_deg: 5.0 });
        let cfg = RecognizeConfig { metric, search: SearchOptions { window, rotation }, ..RecognizeConfig::default() };
        // A query of its own, or one cut from a stored grid (a clear winner).
        let query = if x.random_bool(0.5) {
            random_grid(&mut x, 40)
        } else {
            let e = &lib.entries()[x.random_range(0..n)];
            e.grid().clone()
        };
        if let Err(e) = check(&lib, &query, &cfg, top) {
            prop_assert!(false, "{}", e);
        }
    }
}

/// The 15 x 15 cells at the centre of `g`: a grid with too few known cells to win against a whole room.
fn centre_cut(g: &EvidenceGrid) -> EvidenceGrid {
    let (r0, c0) = (g.rows().saturating_sub(15) / 2, g.cols().saturating_sub(15) / 2);
    let (rows, cols) = (15.min(g.rows()), 15.min(g.cols()));
    let cells: Vec<f32> = (r0..r0 + rows)
        .flat_map(|r| g.log_odds_cells()[r * g.cols() + c0..r * g.cols() + c0 + cols].to_vec())
        .collect();
    let geometry = GridGeometry { rows, cols, ..*g.geometry() };
    EvidenceGrid::from_log_odds(geometry, cells).unwrap_or_else(|e| panic!("{e}"))
}

/// The office's rooms, five cases each, and as many small cut-outs of them stored as places of their
/// own (a library of grids of very different extents): the full search's answers, and the cut-outs,
/// whose bounds cannot reach a whole room's score, left unregistered.
#[test]
fn pruned_equals_full_on_a_simulated_library_and_registers_fewer_grids() {
    let world = office();
    let sim = SimConfig::default();
    let mut lib = PlaceLibrary::new();
    let mut queries = Vec::new();
    for (p, place) in world.places.iter().enumerate() {
        for case in 0..6 {
            let c = simulate_case(&world, p, &sim, 11, case).unwrap_or_else(|e| panic!("{e}"));
            let g = build_grid(&c.scans, &GridConfig::default()).unwrap_or_else(|e| panic!("{e}"));
            if case < 5 {
                lib.insert(&format!("{} cut", place.name), centre_cut(&g), Provenance::new())
                    .unwrap_or_else(|e| panic!("{e}"));
                lib.insert(&place.name, g, Provenance::new()).unwrap_or_else(|e| panic!("{e}"));
            } else {
                queries.push(g);
            }
        }
    }
    let mut visited = 0;
    for metric in [Metric::LPS, Metric::Mb] {
        let cfg = RecognizeConfig { metric, ..RecognizeConfig::default() };
        for q in &queries {
            visited += check(&lib, q, &cfg, 1).unwrap_or_else(|e| panic!("{e}"));
            check(&lib, q, &cfg, 3).unwrap_or_else(|e| panic!("{e}"));
        }
    }
    let stored = 2 * queries.len() * lib.len();
    // At most the whole rooms: every cut-out is pruned.
    assert!(visited <= stored / 2, "pruning registered {visited} of {stored} pairs");
    eprintln!("registered {visited} of {stored} pairs");
}
