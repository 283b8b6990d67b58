//! Command-line arguments, stage two: the libraries' typed configurations built from the parsed
//! arguments, one function per configuration, each validated where the library can (ripgrep's second
//! stage). The commands and the experiments both take their configurations from here.

use crate::args::{
    AlignArgs, EngineArg, GridOptions, MetricArg, NoiseArg, OpenSetOptions, RegisterOptions, SensorArg,
    SensorArgs, SpecularArg, StrategyArg,
};
use anyhow::{Context, Result};
use evgrid::{Extent, GridConfig, LaserBeamModel, SonarConeModel};
use placelib::runtime::OpenSetOptions as OpenSet;
use placelib::{Engine, Metric, RecognizeConfig, Rule, SearchOptions};
use plantruth::align::{AlignConfig, ScaleSearch};
use sonar_sim::{NoiseModel, SensingStrategy, SimConfig, SonarConfig, SpecularMode};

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

/// The search options of the arguments.
pub fn search_options(a: &RegisterOptions) -> SearchOptions {
    SearchOptions { window: a.window, rotation: a.rotate }
}

/// The metric of an argument.
pub fn metric(m: MetricArg) -> Metric {
    match m {
        MetricArg::Lps => Metric::LPS,
        MetricArg::Mb => Metric::Mb,
    }
}

/// The engine of an argument.
pub fn engine(e: EngineArg) -> Engine {
    match e {
        EngineArg::Fast => Engine::Fast,
        EngineArg::Naive => Engine::Naive,
    }
}

/// Best-match recognition with the registration options of the arguments (the full search, in
/// parallel).
pub fn recognize_config(r: &RegisterOptions) -> RecognizeConfig {
    RecognizeConfig {
        metric: metric(r.metric),
        rule: Rule::BestMatch,
        engine: engine(r.engine),
        search: search_options(r),
        parallel: true,
    }
}

/// The open-set options of the arguments.
pub fn open_set(o: &OpenSetOptions) -> OpenSet {
    OpenSet { unknown_prior: o.unknown_prior, calibration_grids: o.calibration_grids }
}

/// The search configuration of the arguments.
pub fn align_config(a: &AlignArgs) -> AlignConfig {
    AlignConfig {
        coarse_cell_m: a.coarse_cell,
        coarse_step_deg: a.step_deg,
        scales: match a.scale_search {
            Some((min, max)) => ScaleSearch { min, max, ..ScaleSearch::FIXED },
            None => ScaleSearch::FIXED,
        },
        mirror: a.mirror,
        ..AlignConfig::default()
    }
}
