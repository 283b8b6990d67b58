//! Simulating whole cases: the experiments simulate thousands per run.

use criterion::{criterion_group, criterion_main, Criterion};
use sonar_sim::{office, simulate_case, SensingStrategy, SimConfig};
use std::hint::black_box;

fn bench(c: &mut Criterion) {
    let world = office();
    let mut g = c.benchmark_group("simulate_case_office");
    for strategy in [SensingStrategy::one_position(), SensingStrategy::line()] {
        let cfg = SimConfig { strategy: strategy.clone(), ..SimConfig::default() };
        let mut i = 0u64;
        g.bench_function(strategy.name(), |b| {
            b.iter(|| {
                i += 1;
                black_box(simulate_case(&world, (i % 6) as usize, &cfg, 7, i))
            })
        });
    }
    g.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
