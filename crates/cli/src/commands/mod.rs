//! The subcommands: argument conversion (stage two), file I/O and output.

mod render;
mod simulate;
mod worlds;

use crate::args::{Cli, Command, NoiseArg, SensorArgs, SpecularArg, StrategyArg, WorldArgs};
use anyhow::{Context, Result};
use sonar_sim::{NoiseModel, SensingStrategy, SimConfig, SonarConfig, SpecularMode, World};

/// Runs one command.
pub fn run(cli: Cli) -> Result<()> {
    match cli.command {
        Command::Worlds(a) => worlds::run(a),
        Command::Simulate(a) => simulate::run(a),
        Command::Render(a) => render::run(a),
    }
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
            quantum_m: (!a.no_quantise).then_some(0.0254),
        },
        noise: match a.noise {
            NoiseArg::Uniform => NoiseModel::UniformRelative { error: a.error },
            NoiseArg::Gaussian => NoiseModel::GaussianRelative { sigma: a.error },
        },
        strategy: strategy(a.strategy),
        robot_radius_m: a.robot_radius,
        start_heading_rad: (!a.random_heading).then_some(0.0),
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
