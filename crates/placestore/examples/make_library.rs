//! Makes the inputs of `benches/scale.sh`: a library of N stored 128 x 128 grids, both as a version-1
//! file (`v1.placelib`, what the code before the database wrote) and as a database (`lib.placedb`),
//! plus 100 more grids to train (`train/`) and 100 queries (`queries/`, listed in `queries.txt`).
//!
//! `cargo run --release -p placestore --example make_library -- random|building N OUT_DIR`
//!
//! - `random`: N / 5 rectangular rooms of random size (3 to 12 m, 0.1 m cells) with walls, furniture and
//!   unknown outside, each stored 5 times with its own shift and 10% of its cells redrawn; queries are
//!   fresh copies of random rooms. Rooms of alike sizes look alike: the worst case for pruning.
//! - `building`: the simulated `building:N/5` world, 5 one-position sonar cases per room (grids in a
//!   fixed 128 x 128 window around the start), queries a sixth case of random rooms.
#![allow(clippy::print_stdout)]

use evgrid::{build_grid, EvidenceGrid, Extent, GridConfig};
use placelib::PlaceLibrary;
use placestore::{OpenOptions, Store};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rayon::prelude::*;
use sensorlog::Provenance;
use std::path::Path;

const SIDE: usize = 128;
const CASES: usize = 5;

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let usage = "usage: make_library random|building N OUT_DIR";
    let (kind, n, out) = match &args[..] {
        [k, n, o] => (k.as_str(), n.parse::<usize>()?, Path::new(o)),
        _ => return Err(usage.into()),
    };
    let rooms = n.div_ceil(CASES);
    // (place, grid) for the library, the grids to train, the queries.
    let make: Box<dyn Fn(usize, usize) -> Result<EvidenceGrid, String> + Sync> = match kind {
        "random" => Box::new(|room, case| {
            placelib::testgrids::random_room(room, case, SIDE).map_err(|e| e.to_string())
        }),
        "building" => {
            let world = sonar_sim::building(rooms, 1).map_err(|e| e.to_string())?;
            let sim = sonar_sim::SimConfig::default();
            let cfg = GridConfig {
                extent: Extent::Fixed { origin_m: [-6.4, -6.4], rows: SIDE, cols: SIDE },
                ..GridConfig::default()
            };
            Box::new(move |room, case| {
                let place = room % world.places.len();
                let c = sonar_sim::simulate_case(&world, place, &sim, 7, case as u64)
                    .map_err(|e| e.to_string())?;
                build_grid(&c.scans, &cfg).map_err(|e| e.to_string())
            })
        }
        _ => return Err(usage.into()),
    };
    std::fs::create_dir_all(out.join("train"))?;
    std::fs::create_dir_all(out.join("queries"))?;
    let stored: Vec<(usize, EvidenceGrid)> = (0..n)
        .into_par_iter()
        .map(|i| make(i / CASES, i % CASES).map(|g| (i / CASES, g)))
        .collect::<Result<_, String>>()?;
    let mut v1 = PlaceLibrary::new();
    for (room, g) in &stored {
        v1.insert(&format!("room-{room:05}"), g.clone(), Provenance::new())?;
    }
    std::fs::write(out.join("v1.placelib"), v1.to_bytes())?;
    drop(v1);
    let db = out.join("lib.placedb");
    if db.exists() {
        std::fs::remove_file(&db)?;
    }
    let mut store = Store::open_or_create(&db, OpenOptions::default())?;
    for chunk in stored.chunks(1000) {
        store.insert(
            chunk.iter().map(|(room, g)| (format!("room-{room:05}"), g.clone(), Provenance::new())).collect(),
        )?;
    }
    // The open-set calibration `train` keeps current (made here in one go: every sample grid searched).
    let started = std::time::Instant::now();
    let cfg = placelib::RecognizeConfig::default();
    store.update_calibration((&cfg, placelib::runtime::CALIBRATION_SAMPLES), &|_, _| {})?;
    eprintln!("open-set calibration made in {:.1} s", started.elapsed().as_secs_f64());
    drop(store);
    // 100 more grids of new cases of the first rooms, and 100 queries of random rooms.
    let mut x = ChaCha8Rng::seed_from_u64(99);
    let mut list = String::new();
    for i in 0..100 {
        let g = make(i % rooms, CASES + 1)?;
        std::fs::write(out.join("train").join(format!("t{i:03}.grid")), evgrid::io::to_binary(&g))?;
        let q = make(x.random_range(0..rooms), CASES)?;
        let p = out.join("queries").join(format!("q{i:03}.grid"));
        std::fs::write(&p, evgrid::io::to_binary(&q))?;
        list.push_str(&format!("{}\n", p.display()));
    }
    std::fs::write(out.join("queries.txt"), list)?;
    std::fs::write(
        out.join("meta.json"),
        format!("{{\"kind\": \"{kind}\", \"grids\": {n}, \"rooms\": {rooms}}}\n"),
    )?;
    println!("{kind}: {n} grids in {rooms} rooms written to {}", out.display());
    Ok(())
}
