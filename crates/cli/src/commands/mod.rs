//! The subcommands: argument conversion (stage two), file I/O and output.

pub mod align;
mod cases;
mod export;
mod grid;
mod import;
mod library;
mod openset;
mod render;
mod simulate;
mod tour;
mod worlds;

use crate::args::{Cli, Command, WorldArgs};
pub use crate::config::{grid_config, sim_config};
use crate::fsio::write_atomic;
use anyhow::{Context, Result};
use evgrid::EvidenceGrid;
use sensorlog::Provenance;
use sonar_sim::World;
use std::path::Path;

/// Runs one command.
pub fn run(cli: Cli) -> Result<()> {
    match cli.command {
        Command::Worlds(a) => worlds::run(a),
        Command::Simulate(a) => simulate::run(a),
        Command::Render(a) => render::run(a),
        Command::Grid(a) => grid::run(a),
        Command::Import(a) => import::run(a),
        Command::Align(a) => align::run_align(a),
        Command::Label(a) => align::run_label(a),
        Command::Cases(a) => cases::run(a),
        Command::Export(a) => export::run(a),
        Command::Train(a) => library::train(a),
        Command::Recognize(a) => library::recognize(a),
        Command::Calibrate(a) => openset::calibrate(a),
        Command::Discover(a) => openset::discover(a),
        Command::Match(a) => library::match_grids(a),
        Command::Inspect(a) => library::inspect(a),
        Command::Forget(a) => library::forget(a),
        Command::Library(crate::args::LibraryCommand::Import(a)) => library::import(a),
        Command::Experiment(a) => crate::experiment::run(a),
    }
}

/// Reads a grid file (JSON or binary) with its provenance.
pub fn read_grid(path: &Path) -> Result<(EvidenceGrid, Provenance)> {
    let bytes = sensorlog::input::read_file(path, sensorlog::input::Limit::Grid)
        .with_context(|| format!("reading grid {}", path.display()))?;
    evgrid::io::from_bytes(&bytes).with_context(|| format!("reading grid {}", path.display()))
}

/// A grid file's bytes: JSON for `.json` paths, binary otherwise.
fn grid_bytes(path: &Path, grid: &EvidenceGrid, provenance: &Provenance) -> Vec<u8> {
    if path.extension().is_some_and(|e| e == "json") {
        evgrid::io::to_json(grid, provenance).into_bytes()
    } else {
        evgrid::io::to_binary(grid)
    }
}

/// Writes a grid atomically (see [`grid_bytes`]).
pub fn write_grid(path: &Path, grid: &EvidenceGrid, provenance: &Provenance) -> Result<()> {
    write_atomic(path, &grid_bytes(path, grid, provenance))
}

/// Loads the world named by the arguments.
pub fn load_world(w: &WorldArgs) -> Result<World> {
    sonar_sim::world_by_name(&w.world, w.labels.as_deref())
        .with_context(|| format!("loading world '{}'", w.world))
}

/// Indices of the named places (all places when `names` is empty), checked before any work.
pub fn place_indices(world: &World, names: &[String]) -> Result<Vec<usize>> {
    if names.is_empty() {
        anyhow::ensure!(!world.places.is_empty(), "world '{}' has no places", world.name);
        return Ok((0..world.places.len()).collect());
    }
    names.iter().map(|n| Ok(world.place_index(n)?)).collect()
}
