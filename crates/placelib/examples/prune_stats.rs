//! How much exact library-level pruning saves on a simulated building: builds `building:N` with K cases
//! per room (one-position sonar, the default grid settings), stores all but the last case of each room,
//! and recognises Q of the held-out cases with the full search and with pruning, printing the grids
//! registered and the seconds of each.
//!
//! `cargo run --release -p placelib --example prune_stats -- [ROOMS] [CASES] [QUERIES]`
#![allow(clippy::print_stdout)]

use evgrid::{build_grid, GridConfig};
use placelib::{PlaceLibrary, RecognizeConfig};
use rayon::prelude::*;
use sensorlog::Provenance;
use sonar_sim::{building, simulate_case, SimConfig};
use std::time::Instant;

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let args: Vec<usize> = std::env::args().skip(1).map(|s| s.parse()).collect::<Result<_, _>>()?;
    let (rooms, cases, queries) =
        (*args.first().unwrap_or(&100), *args.get(1).unwrap_or(&6), *args.get(2).unwrap_or(&20));
    let world = building(rooms, 1)?;
    let sim = SimConfig::default();
    let t = Instant::now();
    let grids: Vec<(usize, usize, evgrid::EvidenceGrid)> = (0..world.places.len())
        .into_par_iter()
        .flat_map_iter(|p| (0..cases).map(move |c| (p, c)))
        .map(|(p, c)| {
            let case = simulate_case(&world, p, &sim, 7, c as u64).map_err(|e| e.to_string())?;
            Ok((p, c, build_grid(&case.scans, &GridConfig::default()).map_err(|e| e.to_string())?))
        })
        .collect::<Result<_, String>>()?;
    let mut lib = PlaceLibrary::new();
    let mut held = Vec::new();
    for (p, c, g) in grids {
        if c + 1 < cases {
            lib.insert(&world.places[p].name, g, Provenance::new())?;
        } else {
            held.push((p, g));
        }
    }
    println!(
        "{} grids stored in {} places ({:.1} s to simulate and store)",
        lib.len(),
        lib.places().len(),
        t.elapsed().as_secs_f64()
    );
    let cfg = RecognizeConfig::default();
    let step = (held.len() / queries.max(1)).max(1);
    let (mut visited, mut t_full, mut t_pruned, mut n, mut right) = (0, 0.0, 0.0, 0, 0);
    for (p, q) in held.iter().step_by(step).take(queries) {
        let s = Instant::now();
        let full = lib.recognize(q, &cfg)?;
        t_full += s.elapsed().as_secs_f64();
        let s = Instant::now();
        let pruned = lib.recognize_pruned(q, &cfg, 1)?;
        t_pruned += s.elapsed().as_secs_f64();
        assert_eq!((full.entry, full.registration), (pruned.entry, pruned.registration));
        if std::env::var_os("BOUNDS").is_some() {
            let mut rows: Vec<(f64, Vec<f64>)> = lib
                .entries()
                .iter()
                .zip(&full.matches)
                .map(|(e, (_, r))| Ok((r.score, placelib::prune::score_bounds(q, e.summary(), &cfg)?)))
                .collect::<Result<_, placelib::PlaceError>>()?;
            rows.sort_by(|a, b| b.0.total_cmp(&a.0));
            let best = rows[0].0;
            let above = |k: usize| rows.iter().filter(|r| r.1[k] >= best).count();
            println!(
                "best {best}: grids with bound >= best at 32/16/8: {} {} {}; top rows {:?}",
                above(0),
                above(1),
                above(2),
                &rows[..3]
            );
        }
        visited += pruned.visited;
        n += 1;
        right += usize::from(full.place == world.places[*p].name);
    }
    println!(
        "{n} queries: top-1 {:.0}%; registered {:.1}% of the stored grids; full {:.3} s, pruned {:.3} s per query",
        100.0 * right as f64 / n as f64,
        100.0 * visited as f64 / (n * lib.len()) as f64,
        t_full / n as f64,
        t_pruned / n as f64
    );
    Ok(())
}
