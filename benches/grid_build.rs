//! Building one evidence grid from a one-position case (45 ring readings = 720 sonar readings).

use criterion::{criterion_group, criterion_main, Criterion};
use evgrid::{build_grid, GridConfig};
use sonar_sim::{office, simulate_case, SimConfig};
use std::hint::black_box;

fn bench(c: &mut Criterion) {
    let world = office();
    let cases: Vec<_> =
        (0..6).filter_map(|p| simulate_case(&world, p, &SimConfig::default(), 3, 0).ok()).collect();
    let cfg = GridConfig::default();
    let mut i = 0;
    c.bench_function("build_grid_one_position_office", |b| {
        b.iter(|| {
            i = (i + 1) % cases.len();
            black_box(build_grid(&cases[i].scans, &cfg))
        })
    });
}

criterion_group!(benches, bench);
criterion_main!(benches);
