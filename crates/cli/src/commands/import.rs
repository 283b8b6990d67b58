//! `placelearn import`.

use crate::args::{ImportCommand, PoseFrame};
use crate::fsio::{check_not_input, check_parent, write_atomic};
use anyhow::{Context, Result};
use sensorlog::bag::LogOptions;
use sensorlog::carmen::MaxRangeSource;
use sensorlog::Provenance;

pub fn run(cmd: ImportCommand) -> Result<()> {
    match cmd {
        ImportCommand::Carmen(a) => {
            check_parent(&a.out)?;
            check_not_input(&a.out, &a.log)?;
            let path = a.log.display().to_string();
            let bytes = sensorlog::input::read_file(&a.log, sensorlog::input::Limit::CarmenLog)
                .with_context(|| format!("reading {path}"))?;
            let log = sensorlog::carmen::parse_carmen(&bytes, a.max_range)
                .with_context(|| format!("reading CARMEN log {path}"))?;
            let corrected = a.log.file_name().is_some_and(|n| n.to_string_lossy().contains("corrected"));
            let frame = match a.pose_frame {
                Some(PoseFrame::Map) => "map",
                Some(PoseFrame::Odom) => "odom",
                None if corrected => "map",
                None => "odom",
            };
            let provenance = Provenance {
                source: Some(path.clone()),
                source_format: Some("carmen".into()),
                max_range_m: Some(log.max_range_m),
                fixed_frame: Some(frame.into()),
                ..Provenance::new()
            };
            let options = LogOptions { fixed_frame: frame.into(), ..LogOptions::default() };
            let out =
                sensorlog::bag::write_log_with_odometry(&log.scans, &log.odometry, &provenance, &options)
                    .context("encoding MCAP log")?;
            if log.restamped_scans + log.restamped_odometry > 0 {
                say!(
                    "warning: {path}: the times of {} laser and {} odometry lines did not increase (printed \
                     with too few digits, or jumping back): spread evenly in file order; each scan keeps its \
                     own pose",
                    log.restamped_scans,
                    log.restamped_odometry
                );
            }
            let max_from = match (log.max_range_source, &log.no_return) {
                (MaxRangeSource::Caller, _) => "--max-range".to_string(),
                (MaxRangeSource::Param, _) => "the log's PARAM".to_string(),
                (MaxRangeSource::Detected, Some(n)) => format!("no PARAM line; {}", n.describe()),
                (MaxRangeSource::Detected | MaxRangeSource::Default, _) => {
                    "the default; the log has no PARAM robot_front_laser_max and no spike of identical \
                     readings at the top of its ranges"
                        .to_string()
                }
            };
            write_atomic(&a.out, &out)?;
            say!(
                "imported {} scans ({frame} -> base_link) and {} odometry poses to {}; no return at {} m ({max_from})",
                log.scans.len(),
                log.odometry.len(),
                a.out.display(),
                log.max_range_m
            );
            Ok(())
        }
    }
}
