//! `placelearn import`.

use crate::args::ImportCommand;
use crate::fsio::{check_parent, write_atomic};
use anyhow::{Context, Result};
use sensorlog::Provenance;

pub fn run(cmd: ImportCommand) -> Result<()> {
    match cmd {
        ImportCommand::Carmen(a) => {
            check_parent(&a.out)?;
            let bytes = std::fs::read(&a.log).with_context(|| format!("reading {}", a.log.display()))?;
            let log = sensorlog::carmen::parse_carmen(&bytes, a.max_range)
                .with_context(|| format!("reading CARMEN log {}", a.log.display()))?;
            let provenance = Provenance {
                source: Some(a.log.display().to_string()),
                source_format: Some("carmen".into()),
                max_range_m: Some(a.max_range),
                ..Provenance::new()
            };
            let out = sensorlog::bag::write_log_with_odometry(&log.scans, &log.odometry, &provenance)
                .context("encoding MCAP log")?;
            write_atomic(&a.out, &out)?;
            eprintln!(
                "imported {} scans and {} odometry poses to {}",
                log.scans.len(),
                log.odometry.len(),
                a.out.display()
            );
            Ok(())
        }
    }
}
