//! One step of the particle filter (`placelib::mcl`) on a 26-room building: place maps fused from five
//! simulated laser cases a room at their true poses, 500 particles, one query and an odometry reading a
//! step, on one core once warmed (issue 25's goal: under 10 ms a step).
//!
//! `cargo bench -p placelearn-benches --bench mcl`

use criterion::{criterion_group, criterion_main, Criterion};
use evgrid::{build_grid, Clamp, GridConfig};
use placelib::mcl::{Mcl, MclConfig, SessionMap};
use placelib::placemap::{PlaceMap, PlacedGrid};
use sonar_sim::{building, simulate_case, LaserConfig, SimConfig};
use std::hint::black_box;

fn mcl(c: &mut Criterion) {
    let world = building(26, 1).unwrap_or_else(|e| panic!("{e}"));
    let sim = SimConfig { laser: Some(LaserConfig::default()), ..SimConfig::default() };
    let pool = rayon::ThreadPoolBuilder::new().num_threads(1).build().unwrap_or_else(|e| panic!("{e}"));
    let mut maps = Vec::new();
    for p in 0..world.places.len() {
        let cases: Vec<_> =
            (0..5).map(|k| simulate_case(&world, p, &sim, 3, k).unwrap_or_else(|e| panic!("{e}"))).collect();
        let grids: Vec<_> = cases
            .iter()
            .map(|c| build_grid(&c.scans, &GridConfig::default()).unwrap_or_else(|e| panic!("{e}")))
            .collect();
        let anchor = cases[0].start_in_world;
        let placed: Vec<PlacedGrid<'_>> = grids
            .iter()
            .zip(&cases)
            .map(|(g, c)| {
                PlacedGrid::new(g, [c.start_in_world.x_m - anchor.x_m, c.start_in_world.y_m - anchor.y_m])
            })
            .collect();
        let map = PlaceMap::fuse(&placed, &Clamp::default()).unwrap_or_else(|e| panic!("{e}"));
        maps.push(SessionMap::new(p, map.into_grid(), [anchor.x_m, anchor.y_m]));
    }
    let query_case = simulate_case(&world, 3, &sim, 3, 9).unwrap_or_else(|e| panic!("{e}"));
    let query = build_grid(&query_case.scans, &GridConfig::default()).unwrap_or_else(|e| panic!("{e}"));
    let at = [query_case.start_in_world.x_m, query_case.start_in_world.y_m];
    eprintln!("{} place maps", maps.len());
    let mut filter = Mcl::new(maps, MclConfig::default()).unwrap_or_else(|e| panic!("{e}"));
    pool.install(|| {
        filter.update(&query, Some(at)).unwrap_or_else(|e| panic!("{e}"));
    });
    let mut step = 0u32;
    c.bench_function("mcl_step_26_rooms_500_particles_one_core", |b| {
        b.iter(|| {
            step += 1;
            // Small moves to and fro in the room.
            let odo = [at[0] + 0.05 * f64::from(step % 2), at[1]];
            pool.install(|| black_box(filter.update(&query, Some(odo)).unwrap_or_else(|e| panic!("{e}"))))
        })
    });
}

criterion_group!(benches, mcl);
criterion_main!(benches);
