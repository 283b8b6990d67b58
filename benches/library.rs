//! Recognition against a library database of 1,000 and 10,000 random-room grids of 128 x 128 cells
//! (`placelib::testgrids::random_room`, five cases a room): the full search beside exact pruning, and
//! the fraction of stored grids pruning registers (printed once per size).
//!
//! Then one query against 200 stored grids with the open-set answer: off, on with the calibration
//! `train` keeps current, and on with one fitted now (what every query paid before it was kept).
//!
//! `cargo bench -p placelearn-benches --bench library` (about three minutes; the 10,000-grid database,
//! 660 MB, is made in a temporary folder first).

use criterion::{criterion_group, criterion_main, BenchmarkId, Criterion};
use placelib::runtime::{OpenSetOptions, Recognizer, CALIBRATION_SAMPLES};
use placelib::testgrids::random_room;
use placelib::RecognizeConfig;
use placestore::{OpenOptions, Store};
use std::hint::black_box;

fn library(c: &mut Criterion) {
    let mut g = c.benchmark_group("recognize_database_128");
    g.sample_size(10);
    for n in [1000usize, 10_000] {
        let dir = tempfile::tempdir().unwrap_or_else(|e| panic!("{e}"));
        let path = dir.path().join("lib.placedb");
        let mut store =
            Store::open_or_create(&path, OpenOptions::default()).unwrap_or_else(|e| panic!("{e}"));
        for chunk in (0..n).collect::<Vec<_>>().chunks(500) {
            let grids = chunk
                .iter()
                .map(|&i| {
                    let g = random_room(i / 5, i % 5, 128).unwrap_or_else(|e| panic!("{e}"));
                    (format!("room-{}", i / 5), g, Default::default())
                })
                .collect();
            store.insert(grids).unwrap_or_else(|e| panic!("{e}"));
        }
        let query = random_room(7, 9, 128).unwrap_or_else(|e| panic!("{e}"));
        let cfg = RecognizeConfig::default();
        let snap = store.snapshot().unwrap_or_else(|e| panic!("{e}"));
        let pruned = snap.recognize_pruned(&query, &cfg, 1).unwrap_or_else(|e| panic!("{e}"));
        eprintln!(
            "{n} grids: pruning registers {} of {} ({:.0}%)",
            pruned.visited,
            pruned.stored,
            100.0 * pruned.visited as f64 / pruned.stored as f64
        );
        g.bench_with_input(BenchmarkId::new("full", n), &n, |b, _| {
            b.iter(|| black_box(snap.recognize(&query, &cfg)))
        });
        g.bench_with_input(BenchmarkId::new("pruned", n), &n, |b, _| {
            b.iter(|| black_box(snap.recognize_pruned(&query, &cfg, 1)))
        });
    }
    g.finish();
}

fn open_set(c: &mut Criterion) {
    let mut g = c.benchmark_group("recognize_open_set_200_of_128");
    g.sample_size(10);
    let dir = tempfile::tempdir().unwrap_or_else(|e| panic!("{e}"));
    let store = |name: &str| {
        let mut s = Store::open_or_create(&dir.path().join(name), OpenOptions::default())
            .unwrap_or_else(|e| panic!("{e}"));
        let grids = (0..200)
            .map(|i| {
                let g = random_room(i / 5, i % 5, 128).unwrap_or_else(|e| panic!("{e}"));
                (format!("room-{}", i / 5), g, Default::default())
            })
            .collect();
        s.insert(grids).unwrap_or_else(|e| panic!("{e}"));
        s
    };
    let cfg = RecognizeConfig::default();
    let mut kept = store("kept.placedb");
    kept.update_calibration((&cfg, CALIBRATION_SAMPLES), &|_, _| {}).unwrap_or_else(|e| panic!("{e}"));
    let stale = store("stale.placedb");
    let query = random_room(7, 9, 128).unwrap_or_else(|e| panic!("{e}"));
    let o = OpenSetOptions::default();
    let answer = |s: &Store| {
        let snap = s.snapshot().unwrap_or_else(|e| panic!("{e}"));
        let (r, _) = Recognizer::for_library(&snap, &cfg, &o, &|_| {}).unwrap_or_else(|e| panic!("{e}"));
        let m = snap.recognize(&query, &cfg).unwrap_or_else(|e| panic!("{e}"));
        r.p_unknown(&query, &m)
    };
    g.bench_function("off", |b| {
        b.iter(|| black_box(kept.snapshot().and_then(|s| s.recognize(&query, &cfg))))
    });
    g.bench_function("on, kept calibration", |b| b.iter(|| black_box(answer(&kept))));
    g.bench_function("on, fitted now", |b| b.iter(|| black_box(answer(&stale))));
    g.finish();
}

criterion_group!(benches, library, open_set);
criterion_main!(benches);
