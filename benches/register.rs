//! Exhaustive registration per pair (fast vs naive, LPS and MB, on synthetic pairs and on simulated
//! office grids) and recognition against a library.
//! The peer comparison with OpenCV and scipy on the same inputs is `benches/peers.sh`.

use criterion::{criterion_group, criterion_main, BenchmarkId, Criterion};
use placelib::testgrids::synthetic_pair;
use placelib::{
    register, register_naive, register_pair, Engine, Metric, PlaceLibrary, PreparedGrid, Query,
    RecognizeConfig, SearchOptions,
};
use std::hint::black_box;

fn pair(n: usize, ternary: bool) -> (evgrid::EvidenceGrid, evgrid::EvidenceGrid) {
    synthetic_pair(n, n as u64, ternary).unwrap_or_else(|e| panic!("{e}"))
}

fn per_pair(c: &mut Criterion) {
    let opts = SearchOptions::default();
    let mut g = c.benchmark_group("register_pair");
    g.sample_size(20);
    for n in [32usize, 64, 128, 256] {
        let (q, s) = pair(n, true);
        let stored = PreparedGrid::new(s.clone());
        // Warm the stored grid's spectrum, as a library does at insert time.
        let _ = register_pair(&Query::new(q.clone()), &stored, &Metric::LPS, Engine::Fast, &opts);
        g.bench_with_input(BenchmarkId::new("lps_fast", n), &n, |b, _| {
            b.iter(|| register_pair(&Query::new(q.clone()), &stored, &Metric::LPS, Engine::Fast, &opts))
        });
        g.bench_with_input(BenchmarkId::new("lps_fast_cold", n), &n, |b, _| {
            b.iter(|| register(&q, &s, &Metric::LPS, Engine::Fast, &opts))
        });
        let (qm, sm) = pair(n, false);
        let stored_m = PreparedGrid::new(sm);
        let _ = register_pair(&Query::new(qm.clone()), &stored_m, &Metric::Mb, Engine::Fast, &opts);
        g.bench_with_input(BenchmarkId::new("mb_fast", n), &n, |b, _| {
            b.iter(|| register_pair(&Query::new(qm.clone()), &stored_m, &Metric::Mb, Engine::Fast, &opts))
        });
        if n <= 64 {
            g.bench_with_input(BenchmarkId::new("lps_naive", n), &n, |b, _| {
                b.iter(|| register_naive(&q, &s, &Metric::LPS, &opts))
            });
        }
    }
    g.finish();
}

/// Simulated office grids (one-position, error 0.15, about 90 x 90 cells): the grids the experiments
/// register, where correlation surfaces are smooth and MB meets clamped, near-certain cells.
fn office(c: &mut Criterion) {
    let w = sonar_sim::office();
    let grid = |place: usize, case: u64| {
        let case = sonar_sim::simulate_case(&w, place, &sonar_sim::SimConfig::default(), 5, case)
            .unwrap_or_else(|e| panic!("{e}"));
        evgrid::build_grid(&case.scans, &evgrid::GridConfig::default()).unwrap_or_else(|e| panic!("{e}"))
    };
    let opts = SearchOptions::default();
    let mut g = c.benchmark_group("office_pair");
    g.sample_size(20);
    for (name, q, s) in [("same_place", grid(0, 0), grid(0, 1)), ("other_place", grid(0, 0), grid(3, 1))] {
        let (query, stored) = (Query::new(q), PreparedGrid::new(s));
        for (mname, m) in [("lps", Metric::LPS), ("mb", Metric::Mb)] {
            // Warm both grids' spectra, as in a library.
            let _ = register_pair(&query, &stored, &m, Engine::Fast, &opts);
            g.bench_function(BenchmarkId::new(format!("{mname}_fast"), name), |b| {
                b.iter(|| register_pair(&query, &stored, &m, Engine::Fast, &opts))
            });
        }
    }
    g.finish();
}

fn library(c: &mut Criterion) {
    let mut lib = PlaceLibrary::new();
    for i in 0..1000u64 {
        let (_, s) = synthetic_pair(128, 1000 + i, true).unwrap_or_else(|e| panic!("{e}"));
        lib.insert(&format!("place-{}", i % 50), s, Default::default()).unwrap_or_else(|e| panic!("{e}"));
    }
    let (q, _) = pair(128, true);
    let cfg = RecognizeConfig::default();
    let _ = lib.recognize(&q, &cfg);
    let mut g = c.benchmark_group("recognize_1000x128");
    g.sample_size(10);
    g.bench_function("lps_fast_parallel", |b| b.iter(|| black_box(lib.recognize(&q, &cfg))));
    g.finish();
    eprintln!(
        "library of {} grids of 128 x 128: {:.1} MiB, {:.1} KiB per grid",
        lib.len(),
        lib.memory_bytes() as f64 / (1 << 20) as f64,
        lib.memory_bytes() as f64 / 1024.0 / lib.len() as f64
    );
}

criterion_group!(benches, per_pair, office, library);
criterion_main!(benches);
