//! `placelearn grid`.

use super::{grid_config, write_grid};
use crate::args::GridArgs;
use crate::fsio::check_parent;
use anyhow::{bail, Context, Result};
use sensorlog::bag::{read_log_stream, ReadOptions};
use sensorlog::Provenance;

pub fn run(a: GridArgs) -> Result<()> {
    let cfg = grid_config(&a.grid)?;
    check_parent(&a.out)?;
    let path = a.log.display().to_string();
    let file = std::fs::File::open(&a.log).with_context(|| format!("reading log {path}"))?;
    let len = file.metadata().with_context(|| format!("reading log {path}"))?.len();
    let options = ReadOptions {
        fixed_frame: a.fixed_frame.clone(),
        base_frame: a.base_frame.clone(),
        pose_source: a.pose_source.clone(),
        topics: a.topics.clone(),
        tolerance_ns: a.tf_tolerance,
        max_range_m: a.max_range,
        strict: a.strict,
        ..ReadOptions::default()
    };
    // Only the chosen scans are kept: the log itself is streamed, never held whole.
    let (mut index, mut t0) = (0usize, None);
    let mut selected = Vec::new();
    let (log_provenance, report) = read_log_stream(std::io::BufReader::new(file), len, &options, |scan| {
        let t0 = *t0.get_or_insert(scan.stamp_ns);
        let secs = scan.stamp_ns.saturating_sub(t0) as f64 * 1e-9;
        if a.scans.as_ref().is_none_or(|r| r.contains(index))
            && a.time.as_ref().is_none_or(|r| r.contains(secs))
        {
            selected.push(scan);
        }
        index += 1;
    })
    .with_context(|| format!("reading log {path}"))?;
    if selected.is_empty() {
        bail!("no scans of {path} ({index} in all) fall in the chosen range");
    }
    let grid = evgrid::build_grid(&selected, &cfg)
        .with_context(|| format!("building the grid from {path} (scan indices count the chosen scans)"))?;
    let provenance = Provenance {
        source_log: Some(path.clone()),
        scans: Some(selected.len() as u64),
        first_scan_stamp_ns: Some(selected[0].stamp_ns),
        fixed_frame: Some(report.fixed_frame.clone()),
        start_in_fixed: Some(evgrid::start_in_fixed(&selected[0])),
        ..log_provenance
    };
    write_grid(&a.out, &grid, &provenance)?;
    // What was skipped, once the grid is written (a failure is one error line).
    if let Some(cut) = &report.truncated {
        eprintln!("warning: {path} is truncated: {cut}");
    }
    for note in &report.notes {
        eprintln!("warning: {path}: {note}");
    }
    eprintln!("{path}: {}", report.summary());
    eprintln!(
        "wrote {} x {} grid from {} scans to {}",
        grid.rows(),
        grid.cols(),
        selected.len(),
        a.out.display()
    );
    Ok(())
}
