//! Times exhaustive LPS registration per pair on the synthetic pairs of `placelib::testgrids` (and against
//! a stored grid the query does not match), and writes the pairs' ternary images for `benches/peers.py`
//! to time OpenCV and scipy on the same inputs.
//!
//! `cargo run --release -p placelib --example time_pairs -- OUT_DIR [REPEATS]`; prints one JSON object a
//! line: size, our best score and shift, and median seconds per pair for each way of running it.
#![allow(clippy::print_stdout)]

use placelib::testgrids::synthetic_pair;
use placelib::{register_naive, register_pair, ternary, Engine, Metric, PreparedGrid, Query, SearchOptions};
use std::time::Instant;

fn median_s(mut f: impl FnMut(), repeats: usize) -> f64 {
    f();
    let mut t: Vec<f64> = (0..repeats)
        .map(|_| {
            let s = Instant::now();
            f();
            s.elapsed().as_secs_f64()
        })
        .collect();
    t.sort_by(f64::total_cmp);
    t[t.len() / 2]
}

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let args: Vec<String> = std::env::args().collect();
    let out = std::path::PathBuf::from(args.get(1).ok_or("usage: time_pairs OUT_DIR [REPEATS]")?);
    let repeats: usize = args.get(2).map(|s| s.parse()).transpose()?.unwrap_or(30);
    std::fs::create_dir_all(&out)?;
    let opts = SearchOptions::default();
    let lps = Metric::LPS;
    for n in [32usize, 64, 128, 256] {
        let (q, s) = synthetic_pair(n, n as u64, true)?;
        for (name, g) in [("q", &q), ("s", &s)] {
            let t: Vec<u8> =
                g.probabilities().iter().map(|&p| ternary(p, 1.0 / 3.0, 2.0 / 3.0) as u8).collect();
            std::fs::write(out.join(format!("{name}{n}.i8")), t)?;
        }
        let stored = PreparedGrid::new(s.clone());
        let query = Query::new(q.clone());
        let r = register_pair(&query, &stored, &lps, Engine::Fast, &opts)?;
        let in_library =
            median_s(|| drop(register_pair(&query, &stored, &lps, Engine::Fast, &opts)), repeats);
        let with_query = median_s(
            || drop(register_pair(&Query::new(q.clone()), &stored, &lps, Engine::Fast, &opts)),
            repeats,
        );
        let cold = median_s(
            || {
                drop(register_pair(
                    &Query::new(q.clone()),
                    &PreparedGrid::new(s.clone()),
                    &lps,
                    Engine::Fast,
                    &opts,
                ))
            },
            repeats,
        );
        // A stored grid the query does not match (another seed): a flat correlation, little to prune.
        let other = PreparedGrid::new(synthetic_pair(n, n as u64 + 1000, true)?.1);
        std::hint::black_box(register_pair(&query, &other, &lps, Engine::Fast, &opts)?);
        let no_match = median_s(|| drop(register_pair(&query, &other, &lps, Engine::Fast, &opts)), repeats);
        let qm = Query::new(synthetic_pair(n, n as u64, false)?.0);
        let sm = PreparedGrid::new(synthetic_pair(n, n as u64, false)?.1);
        let mb_in_library =
            median_s(|| drop(register_pair(&qm, &sm, &Metric::Mb, Engine::Fast, &opts)), repeats);
        let naive = if n <= 64 {
            let t = Instant::now();
            let nr = register_naive(&q, &s, &lps, &opts)?;
            assert_eq!(
                (nr.score, nr.dx_cells, nr.dy_cells),
                (r.score, r.dx_cells, r.dy_cells),
                "fast and naive disagree at {n}"
            );
            Some(t.elapsed().as_secs_f64())
        } else {
            None
        };
        println!(
            "{}",
            serde_json::json!({
                "n": n, "score": r.score, "dx": r.dx_cells, "dy": r.dy_cells,
                "ours_in_library_s": in_library, "ours_with_query_s": with_query, "ours_cold_s": cold,
                "ours_no_match_s": no_match,
                "ours_mb_in_library_s": mb_in_library, "naive_s": naive,
            })
        );
    }
    Ok(())
}
