//! `placelearn grid`.

use super::{grid_config, write_grid};
use crate::args::GridArgs;
use crate::fsio::check_parent;
use anyhow::{bail, Context, Result};
use sensorlog::Provenance;

pub fn run(a: GridArgs) -> Result<()> {
    let cfg = grid_config(&a.grid)?;
    check_parent(&a.out)?;
    let bytes = std::fs::read(&a.log).with_context(|| format!("reading log {}", a.log.display()))?;
    let log = sensorlog::bag::read_log(&bytes).with_context(|| format!("reading log {}", a.log.display()))?;
    let total = log.scans.len();
    if total == 0 {
        bail!("log {} holds no scans", a.log.display());
    }
    let t0 = log.scans[0].stamp_ns;
    let secs = |x: &sensorlog::Scan| (x.stamp_ns - t0) as f64 * 1e-9;
    let selected: Vec<_> = log
        .scans
        .iter()
        .enumerate()
        .filter(|(i, x)| a.scans.is_none_or(|r| r.contains(*i)) && a.time.is_none_or(|r| r.contains(secs(x))))
        .map(|(_, x)| x.clone())
        .collect();
    if selected.is_empty() {
        bail!("no scans of {} ({} in all) fall in the chosen range", a.log.display(), total);
    }
    let grid = evgrid::build_grid(&selected, &cfg).context("building the grid")?;
    let provenance = Provenance {
        source_log: Some(a.log.display().to_string()),
        scans: Some(selected.len() as u64),
        first_scan_stamp_ns: Some(selected[0].stamp_ns),
        ..log.provenance
    };
    write_grid(&a.out, &grid, &provenance)?;
    eprintln!(
        "wrote {} x {} grid from {} scans to {}",
        grid.rows(),
        grid.cols(),
        selected.len(),
        a.out.display()
    );
    Ok(())
}
