//! The subcommands: argument conversion (stage two), file I/O and output.

pub mod align;
mod export;
mod grid;
mod import;
mod library;
mod openset;
mod render;
mod simulate;
mod tour;
mod worlds;

use crate::args::{
    Cli, Command, GridOptions, NoiseArg, SensorArg, SensorArgs, SpecularArg, StrategyArg, WorldArgs,
};
use crate::fsio::write_atomic;
use anyhow::{Context, Result};
use evgrid::{EvidenceGrid, Extent, GridConfig, LaserBeamModel, SonarConeModel};
use sensorlog::Provenance;
use sonar_sim::{NoiseModel, SensingStrategy, SimConfig, SonarConfig, SpecularMode, World};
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

/// The grid configuration of the arguments, validated.
pub fn grid_config(a: &GridOptions) -> Result<GridConfig> {
    let cfg = GridConfig {
        cell_size_m: a.cell_size,
        clamp: a.clamp.0,
        extent: a.fixed.clone().unwrap_or(Extent::Touched),
        sonar: SonarConeModel::new(a.occupied, a.free, a.arc_tolerance, a.free_on_max_range)
            .context("sonar model")?,
        laser: LaserBeamModel { free_on_max_range: a.free_on_max_range, ..LaserBeamModel::default() },
    };
    cfg.validate().context("grid options")?;
    Ok(cfg)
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

/// The strategy of an argument.
pub fn strategy(s: StrategyArg) -> SensingStrategy {
    match s {
        StrategyArg::OnePosition => SensingStrategy::one_position(),
        StrategyArg::TwoPosition => SensingStrategy::two_position(),
        StrategyArg::Line => SensingStrategy::line(),
    }
}

/// The simulator configuration of the arguments, validated.
pub fn sim_config(a: &SensorArgs) -> Result<SimConfig> {
    let cfg = SimConfig {
        sonar: SonarConfig {
            count: a.sonars,
            ring_radius_m: a.ring_radius,
            min_range_m: a.min_range,
            max_range_m: a.max_range,
            half_cone_rad: a.halfcone_deg.to_radians(),
            critical_rad: a.critical_deg.to_radians(),
            rays_per_cone: a.rays,
            specular: match a.specular {
                SpecularArg::MaxRange => SpecularMode::MaxRange,
                SpecularArg::Bounce1 => SpecularMode::Bounces(1),
                SpecularArg::Bounce2 => SpecularMode::Bounces(2),
            },
            quantum_m: (!a.no_quantise).then_some(sonar_sim::sonar::INCH_M),
        },
        noise: match a.noise {
            NoiseArg::Uniform => NoiseModel::UniformRelative { error: a.error },
            NoiseArg::Gaussian => NoiseModel::GaussianRelative { sigma: a.error },
        },
        strategy: strategy(a.strategy),
        robot_radius_m: a.robot_radius,
        start_heading_rad: (!a.random_heading).then_some(0.0),
        heading_error_sd_rad: a.heading_error.to_radians(),
        laser: (a.sensor == SensorArg::Laser).then_some(sonar_sim::LaserConfig {
            fov_deg: a.laser_fov,
            resolution_deg: a.laser_resolution,
            max_range_m: a.laser_max_range,
            sigma_m: a.laser_sigma,
            ..sonar_sim::LaserConfig::default()
        }),
        ..SimConfig::default()
    };
    cfg.validate().context("simulator parameters")?;
    Ok(cfg)
}

/// Indices of the named places (all places when `names` is empty), checked before any work.
pub fn place_indices(world: &World, names: &[String]) -> Result<Vec<usize>> {
    if names.is_empty() {
        anyhow::ensure!(!world.places.is_empty(), "world '{}' has no places", world.name);
        return Ok((0..world.places.len()).collect());
    }
    names.iter().map(|n| Ok(world.place_index(n)?)).collect()
}
