//! `placelearn export`.

use super::read_grid;
use crate::args::{ExportArgs, ExportFormat};
use crate::fsio::{check_parent, write_all_atomic, write_atomic};
use anyhow::{Context, Result};
use sensorlog::Provenance;

pub fn run(a: ExportArgs) -> Result<()> {
    check_parent(&a.out)?;
    let (grid, provenance) = read_grid(&a.grid)?;
    match a.format {
        ExportFormat::RosMap => {
            anyhow::ensure!(
                a.out.extension().is_some_and(|e| e == "yaml"),
                "--out for a ROS map must name the .yaml file, found {}",
                a.out.display()
            );
            let pgm_path = a.out.with_extension("pgm");
            let name = pgm_path.file_name().map(|n| n.to_string_lossy().into_owned()).unwrap_or_default();
            anyhow::ensure!(
                !name.chars().any(char::is_control),
                "--out {:?}: a map image name with control characters cannot be written into YAML",
                a.out.display().to_string()
            );
            let (lo, hi) = placelib::LPS_THRESHOLDS;
            let (yaml, pgm) = evgrid::export::ros_map(&grid, &provenance, &name, lo, hi);
            // Both or neither: the YAML names the PGM.
            write_all_atomic(&[(&pgm_path, &pgm), (&a.out, yaml.as_bytes())])?;
        }
        ExportFormat::Mcap => {
            let provenance = Provenance { source_grid: Some(a.grid.display().to_string()), ..provenance };
            let bytes = evgrid::export::occupancy_grid_mcap(&grid, &provenance).context("encoding MCAP")?;
            write_atomic(&a.out, &bytes)?;
        }
    }
    Ok(())
}
