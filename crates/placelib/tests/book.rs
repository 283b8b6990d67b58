//! The open-set sample book kept up incrementally gives exactly the calibration a full refit gives on
//! the same library: after grids are stored, after grids and places are forgotten, with more places
//! than the book keeps per sample (so matches fall below its floor) and with ties.

use evgrid::{EvidenceGrid, GridGeometry};
use placelib::filter::features;
use placelib::runtime::{Recognizer, SampleBook};
use placelib::{PlaceLibrary, RecognizeConfig};
use proptest::prelude::*;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

/// A grid of place `template`: its cells with some redrawn, shifted by up to two cells; `dull` grids
/// are all one value (their similarities tie at 0).
fn grid_of(template: &[f64], side: usize, x: &mut ChaCha8Rng, dull: bool) -> EvidenceGrid {
    let (dr, dc) = (x.random_range(0..3), x.random_range(0..3));
    let p: Vec<f64> = (0..side * side)
        .map(|i| {
            let (r, c) = ((i / side + dr).min(side - 1), (i % side + dc).min(side - 1));
            if dull {
                0.5
            } else if x.random::<f64>() < 0.2 {
                [0.1, 0.5, 0.9][x.random_range(0..3)]
            } else {
                template[r * side + c]
            }
        })
        .collect();
    let g = GridGeometry { rows: side, cols: side, cell_size_m: 0.1, origin_m: [0.0, 0.0] };
    EvidenceGrid::from_probabilities(g, &p).unwrap_or_else(|e| panic!("{e}"))
}

/// Stores `n` grids of random places (of `places` templates) into `lib`.
fn store(lib: &mut PlaceLibrary, templates: &[Vec<f64>], side: usize, n: usize, x: &mut ChaCha8Rng) {
    for _ in 0..n {
        let p = x.random_range(0..templates.len());
        let dull = x.random_range(0..20) == 0;
        let g = grid_of(&templates[p], side, x, dull);
        lib.insert(&format!("p{p}"), g, Default::default()).unwrap_or_else(|e| panic!("{e}"));
    }
}

fn check(book: &SampleBook, lib: &PlaceLibrary, cfg: &RecognizeConfig, limit: usize) -> Result<(), String> {
    let (full, grids) =
        Recognizer::calibration_samples(lib, cfg, limit, &|_| {}).map_err(|e| e.to_string())?;
    let record = book.record();
    if record.grids != grids || record.samples != full {
        let differ: Vec<String> = record
            .samples
            .iter()
            .zip(&full)
            .enumerate()
            .filter(|(_, (a, b))| a != b)
            .map(|(k, (a, b))| format!("sample {k}: book {a:?}, full {b:?}"))
            .collect();
        return Err(format!(
            "{} grids and {} samples in the book, {grids} and {} in a full refit; {}",
            record.grids,
            record.samples.len(),
            full.len(),
            differ.join("; ")
        ));
    }
    // The route filter's held-out matches: each sample grid's best score per place, itself left out
    // (compared as the filter reads them: its features).
    let place_of: std::collections::HashMap<u64, usize> =
        lib.entries().iter().map(|e| (e.id, e.place)).collect();
    for (h, id) in book.held_out(lib).iter().zip(book.sample_ids()) {
        let entry = lib.entries().iter().find(|e| e.id == id).ok_or("a sample grid is not stored")?;
        let r = lib.recognize(entry.grid(), cfg).map_err(|e| e.to_string())?;
        let mut best = vec![f64::NEG_INFINITY; lib.places().len()];
        for (j, reg) in r.matches.iter().filter(|m| m.0 != id) {
            let b = &mut best[place_of[j]];
            *b = b.max(reg.score);
        }
        if (h.truth, features(&h.scores)) != (entry.place, features(&best)) {
            return Err(format!("sample {id}: held out {h:?}, full search {best:?}"));
        }
    }
    Ok(())
}

/// What a run of changes does.
struct Changes {
    /// Places (templates).
    places: usize,
    /// Most sample grids.
    limit: usize,
    /// Grids stored first.
    first: usize,
    /// Changes, each followed by an update and the check.
    steps: usize,
    /// Probability that a change forgets a place, and that it forgets a grid (else it stores 1 to 3).
    forget: (f64, f64),
    /// Other places a sample keeps.
    kept_places: usize,
}

/// Returns the updates that kept some sample's lists.
fn run(seed: u64, c: Changes) -> Result<usize, String> {
    let Changes { places, limit, first, steps, forget, kept_places } = c;
    let mut x = ChaCha8Rng::seed_from_u64(seed);
    let side = 10;
    let templates: Vec<Vec<f64>> = (0..places)
        .map(|_| (0..side * side).map(|_| [0.1, 0.5, 0.9][x.random_range(0..3)]).collect())
        .collect();
    let cfg = RecognizeConfig::default();
    let mut lib = PlaceLibrary::new();
    store(&mut lib, &templates, side, first, &mut x);
    let (mut book, _) = SampleBook::new(&cfg, limit)
        .keeping_places(kept_places)
        .update(&lib, &|_, _| {})
        .map_err(|e| e.to_string())?;
    check(&book, &lib, &cfg, limit)?;
    let mut partial = 0;
    for _ in 0..steps {
        // One change or two between updates (a grid forgotten and another stored, say).
        for _ in 0..x.random_range(1..=2) {
            let u: f64 = x.random();
            if u < forget.0 && lib.places().len() > 3 {
                let name = lib.places()[x.random_range(0..lib.places().len())].clone();
                lib.remove_place(&name).map_err(|e| e.to_string())?;
            } else if u < forget.0 + forget.1 && lib.len() > 4 {
                let ids: Vec<u64> = lib.entries().iter().map(|e| e.id).collect();
                lib.remove(ids[x.random_range(0..ids.len())]).map_err(|e| e.to_string())?;
            } else {
                store(&mut lib, &templates, side, x.random_range(1..4), &mut x);
            }
        }
        let (next, cost) = book.update(&lib, &|_, _| {}).map_err(|e| e.to_string())?;
        book = next;
        if cost.full_searches < cost.samples {
            partial += 1;
        }
        check(&book, &lib, &cfg, limit)?;
    }
    Ok(partial)
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 48, ..ProptestConfig::default() })]

    #[test]
    fn an_updated_book_is_a_full_refit(seed in any::<u64>(), places in 2usize..20, limit in 3usize..30) {
        let c = Changes { places, limit, first: 6, steps: 12, forget: (1.0 / 6.0, 1.0 / 6.0), kept_places: 8 };
        run(seed, c).map_err(TestCaseError::fail)?;
    }

    /// More places than a sample keeps, stored and forgotten: places dropped below the floor become
    /// the runner-up or the best.
    #[test]
    fn a_book_stays_exact_as_places_come_and_go(seed in any::<u64>(), places in 6usize..24, kept in 2usize..5) {
        let c = Changes { places, limit: 40, first: places, steps: 24, forget: (0.3, 0.25), kept_places: kept };
        run(seed, c).map_err(TestCaseError::fail)?;
    }

    /// Few places of many grids, grids forgotten: a place's best kept ones go while others dropped
    /// below them remain.
    #[test]
    fn a_book_stays_exact_as_grids_come_and_go(seed in any::<u64>(), places in 2usize..5) {
        let c = Changes { places, limit: 40, first: 12, steps: 30, forget: (0.0, 0.45), kept_places: 8 };
        run(seed, c).map_err(TestCaseError::fail)?;
    }
}

#[test]
fn most_updates_register_only_what_changed() {
    // Many places (more than the book keeps a sample), a sample smaller than the library.
    let c = Changes {
        places: 14,
        limit: 12,
        first: 6,
        steps: 30,
        forget: (1.0 / 6.0, 1.0 / 6.0),
        kept_places: 8,
    };
    let partial = run(7, c).unwrap_or_else(|e| panic!("{e}"));
    assert!(partial >= 20, "only {partial} of 30 updates kept their samples' searches");
}
