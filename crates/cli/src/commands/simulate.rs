//! `placelearn simulate`.

use super::{grid_config, load_world, place_indices, sim_config};
use crate::args::SimulateArgs;
use crate::fsio::{create_dir, write_atomic};
use crate::progress::bar;
use anyhow::{Context, Result};
use rayon::prelude::*;
use sensorlog::bag::write_log_bytes;
use sensorlog::{Pose2, Provenance};
use serde::Serialize;
use sonar_sim::{simulate_case, Case, SimConfig};

/// Largest number of cases one command simulates.
const MAX_CASES: u64 = 1_000_000;

/// One case in manifest.json.
#[derive(Debug, Serialize)]
struct ManifestCase {
    log: String,
    grid: String,
    place: String,
    case_index: u64,
    start_in_world: Pose2,
    scans: usize,
}

/// manifest.json: what was simulated, with what, and where each log is.
#[derive(Debug, Serialize)]
struct Manifest<'a> {
    format: &'static str,
    version: u32,
    world: &'a str,
    seed: u64,
    config: &'a SimConfig,
    grid_config: &'a evgrid::GridConfig,
    cases: Vec<ManifestCase>,
}

/// The provenance of a simulated case: enough to know where and how it was made.
pub fn case_provenance(case: &Case, cfg: &SimConfig) -> Result<Provenance> {
    Ok(Provenance {
        world: Some(case.world.clone()),
        place: Some(case.place.clone()),
        case_index: Some(case.case_index),
        seed: Some(case.seed),
        start_in_world: Some(case.start_in_world),
        config: Some(serde_json::to_value(cfg)?),
        ..Provenance::new()
    })
}

pub fn run(a: SimulateArgs) -> Result<()> {
    let cfg = sim_config(&a.sensor)?;
    let grid_cfg = grid_config(&a.grid)?;
    let world = load_world(&a.world)?;
    let places = place_indices(&world, &a.places)?;
    anyhow::ensure!(
        (1..=MAX_CASES).contains(&a.cases) && a.cases * places.len() as u64 <= MAX_CASES,
        "--cases must be at least 1 and at most {MAX_CASES} cases in all, found {} per place",
        a.cases
    );
    let jobs: Vec<(usize, u64)> = places.iter().flat_map(|&p| (0..a.cases).map(move |c| (p, c))).collect();
    let pb = bar(jobs.len() as u64, "simulating");
    // Cases are simulated a batch at a time and written as each batch is done, so memory holds one
    // batch, not the whole run.
    let batch = (4 * rayon::current_num_threads()).max(16);
    let mut cases = Vec::with_capacity(jobs.len());
    for chunk in jobs.chunks(batch) {
        let logs = chunk
            .par_iter()
            .map(|&(p, c)| {
                let case = simulate_case(&world, p, &cfg, a.seed, c)
                    .with_context(|| format!("simulating case {c} of place '{}'", world.places[p].name))?;
                let provenance = case_provenance(&case, &cfg)?;
                let bytes = write_log_bytes(&case.scans, &provenance).context("encoding MCAP log")?;
                let grid = evgrid::build_grid(&case.scans, &grid_cfg).context("building the grid")?;
                // The grid carries the log's provenance.
                let grid_json = evgrid::io::to_json(&grid, &provenance).into_bytes();
                pb.inc(1);
                Ok((case, bytes, grid_json))
            })
            .collect::<Result<Vec<_>>>()?;
        if cases.is_empty() {
            // The folder is made once the first batch is done (a run that fails at once leaves
            // nothing). It is complete when it has a manifest, which is written last: first take away
            // an old one (it would describe files about to be replaced) and the temporary files a killed
            // run left.
            create_dir(&a.out)?;
            clear_previous_run(&a.out)?;
        }
        for (case, bytes, grid_json) in &logs {
            let stem = format!("{}-{:03}", sanitise(&case.place), case.case_index);
            let name = format!("{stem}.mcap");
            let grid = format!("{stem}.grid.json");
            write_atomic(&a.out.join(&name), bytes)?;
            write_atomic(&a.out.join(&grid), grid_json)?;
            cases.push(ManifestCase {
                log: name,
                grid,
                place: case.place.clone(),
                case_index: case.case_index,
                start_in_world: case.start_in_world,
                scans: case.scans.len(),
            });
        }
    }
    pb.finish_and_clear();
    let written = cases.len();
    let manifest = Manifest {
        format: "placelearn-simulation",
        version: 1,
        world: &world.name,
        seed: a.seed,
        config: &cfg,
        grid_config: &grid_cfg,
        cases,
    };
    write_atomic(&a.out.join("manifest.json"), serde_json::to_string_pretty(&manifest)?.as_bytes())?;
    say!("wrote {written} logs, their grids and manifest.json to {}", a.out.display());
    Ok(())
}

/// Removes `dir`'s manifest and the temporary files of ours a killed run left there (`.NAME.*.tmp` for
/// a log, grid or manifest).
fn clear_previous_run(dir: &std::path::Path) -> Result<()> {
    crate::fsio::remove_if_present(&dir.join("manifest.json"))?;
    let rd = std::fs::read_dir(dir).with_context(|| format!("reading folder {}", dir.display()))?;
    for e in rd.flatten() {
        let n = e.file_name().to_string_lossy().into_owned();
        let ours = [".mcap.", ".grid.json.", "manifest.json."].iter().any(|k| n.contains(k));
        if n.starts_with('.') && n.ends_with(".tmp") && ours {
            // A leftover that cannot be removed only costs disk space.
            std::fs::remove_file(e.path()).ok();
        }
    }
    Ok(())
}

/// A place name safe to use in a file name.
fn sanitise(name: &str) -> String {
    name.chars().map(|c| if c.is_ascii_alphanumeric() || c == '-' || c == '_' { c } else { '_' }).collect()
}
