//! `placelearn grid`.

use super::{grid_config, write_grid};
use crate::args::GridArgs;
use crate::fsio::{check_not_input, check_parent};
use anyhow::{bail, Context, Result};
use sensorlog::bag::ReadOptions;
use sensorlog::Provenance;

pub fn run(a: GridArgs) -> Result<()> {
    let cfg = grid_config(&a.grid)?;
    check_parent(&a.out)?;
    check_not_input(&a.out, &a.log)?;
    let path = a.log.display().to_string();
    let len = sensorlog::input::check_regular(&a.log, sensorlog::input::Limit::SensorLog)
        .with_context(|| format!("reading log {path}"))?;
    let file = std::fs::File::open(&a.log).with_context(|| format!("reading log {path}"))?;
    let options = ReadOptions {
        fixed_frame: a.fixed_frame.clone(),
        base_frame: a.base_frame.clone(),
        pose_source: a.pose_source.clone(),
        topics: a.topics.clone(),
        tolerance_ns: a.tf_tolerance,
        max_gap_ns: a.tf_max_gap,
        max_range_m: a.max_range,
        strict: a.strict,
        ..ReadOptions::default()
    };
    let (log_provenance, report, log) =
        sensorlog::bag::open_log(std::io::BufReader::new(file), len, &options)
            .with_context(|| format!("reading log {path}"))?;
    // The chosen scans, made anew each time the grid builder walks them: a long log's scans are never
    // all held at once.
    let t0 = log.stamps().next().unwrap_or(0);
    let chosen: Vec<usize> = log
        .stamps()
        .enumerate()
        .filter(|(i, stamp)| {
            let secs = stamp.saturating_sub(t0) as f64 * 1e-9;
            a.scans.is_none_or(|r| r.contains(*i)) && a.time.is_none_or(|r| r.contains(secs))
        })
        .map(|(i, _)| i)
        .collect();
    let Some(first) = chosen.first().and_then(|&i| log.scan(i)) else {
        bail!("no scans of {path} ({} in all) fall in the chosen range", log.len());
    };
    let count = chosen.len();
    let grid = evgrid::build_grid_from(|| chosen.iter().filter_map(|&i| log.scan(i)), &cfg)
        .with_context(|| format!("building the grid from {path} (scan indices count the chosen scans)"))?;
    let provenance = Provenance {
        source_log: Some(path.clone()),
        scans: Some(count as u64),
        first_scan_stamp_ns: Some(first.stamp_ns),
        fixed_frame: Some(report.fixed_frame.clone()),
        start_in_fixed: Some(evgrid::start_in_fixed(&first)),
        ..log_provenance
    };
    write_grid(&a.out, &grid, &provenance)?;
    // What was skipped, once the grid is written (a failure is one error line).
    if let Some(cut) = &report.truncated {
        say!("warning: {path} is truncated: {cut}");
    }
    for note in &report.notes {
        say!("warning: {path}: {note}");
    }
    say!("{path}: {}", report.summary());
    let of = if count < log.len() { format!(" of the {} placed", log.len()) } else { String::new() };
    say!("wrote {} x {} grid from {count}{of} scans to {}", grid.rows(), grid.cols(), a.out.display());
    Ok(())
}
