//! `placelearn grid`.

use super::{grid_config, write_grid};
use crate::args::GridArgs;
use crate::fsio::check_parent;
use anyhow::{bail, Context, Result};
use sensorlog::Provenance;

/// A half-open range `A..B` (either end optional) of `T`.
fn parse_range<T: std::str::FromStr + Copy>(text: &str, what: &str) -> Result<(Option<T>, Option<T>)> {
    let (a, b) = text.split_once("..").with_context(|| format!("{what} '{text}': expected A..B"))?;
    let part = |s: &str| -> Result<Option<T>> {
        if s.trim().is_empty() {
            return Ok(None);
        }
        s.trim()
            .parse::<T>()
            .map(Some)
            .map_err(|_| anyhow::anyhow!("{what} '{text}': '{s}' is not a valid bound"))
    };
    Ok((part(a)?, part(b)?))
}

pub fn run(a: GridArgs) -> Result<()> {
    let cfg = grid_config(&a.grid)?;
    check_parent(&a.out)?;
    let bytes = std::fs::read(&a.log).with_context(|| format!("reading log {}", a.log.display()))?;
    let log = sensorlog::bag::read_log(&bytes).with_context(|| format!("reading log {}", a.log.display()))?;
    let total = log.scans.len();
    if total == 0 {
        bail!("log {} holds no scans", a.log.display());
    }
    let (mut lo, mut hi) = (0usize, total);
    if let Some(r) = &a.scans {
        let (s, e) = parse_range::<usize>(r, "--scans")?;
        lo = s.unwrap_or(0);
        hi = e.unwrap_or(total).min(total);
    }
    let t0 = log.scans[0].stamp_ns;
    let selected: Vec<_> = log.scans[lo.min(hi)..hi].to_vec();
    let selected = match &a.time {
        None => selected,
        Some(r) => {
            let (s, e) = parse_range::<f64>(r, "--time")?;
            let secs = |x: &sensorlog::Scan| (x.stamp_ns - t0) as f64 * 1e-9;
            selected
                .into_iter()
                .filter(|x| s.is_none_or(|s| secs(x) >= s) && e.is_none_or(|e| secs(x) < e))
                .collect()
        }
    };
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
