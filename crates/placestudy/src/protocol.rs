//! The protocol of the paper's simulated experiments, in one place: which conditions exist, how each
//! condition's grids are simulated, built and stored, which seed and random stream each part draws
//! from, how many runs a study replays, and how folds are laid out. The CLI only runs it, writes the
//! files and draws.
//!
//! Seeds: grid set `s` of a command seeded `seed` simulates from `seed + 1_000_003 s`; within it each
//! case draws from its own ChaCha stream chosen by (place, case index) (see `sonar_sim::simulate_case`).
//! The runs of a study replay from [`super::run_rng`]`(seed, stream, run)` with the stream named here.

use super::HistoryConfig;
use crate::error::Result;
use evgrid::{build_grid, Clamp, EvidenceGrid, GridConfig, SonarConeModel};
use rayon::prelude::*;
use sensorlog::Pose2;
use serde::{Deserialize, Serialize};
use sonar_sim::{simulate_case, NoiseModel, SensingStrategy, SimConfig, World};

/// The paper's grids per place (6 places x 6 grids = 36 grids).
pub const GRIDS_PER_PLACE: usize = 6;
/// The paper's runs per condition.
pub const PAPER_RUNS: usize = 400;
/// Runs per condition of a quick run (`--quick`), when no number is asked for.
pub const QUICK_RUNS: usize = 40;
/// Test grids per run of a learning curve (the paper's 33 / 3 split).
pub const CURVE_TEST_GRIDS: usize = 3;
/// Test grids per run of the number-of-places study (35 training + 1 test).
pub const PLACES_TEST_GRIDS: usize = 1;
/// Grid sets (independent position draws) of the learning-curve experiment.
pub const LEARNING_GRID_SETS: u64 = 3;

/// Random streams of the studies replayed from score matrices (the learning curve of grid set `s` uses
/// stream `s`; subsets of places use their place mask; see [`HISTORY_STREAM`] for the history study).
pub mod streams {
    /// The noise-by-strategy study.
    pub const NOISE: u64 = 100;
    /// The metric study.
    pub const METRIC: u64 = 200;
    /// The sensitivity study.
    pub const SENSITIVITY: u64 = 300;
}
pub use super::history::HISTORY_STREAM;

/// The runs a study replays: `requested`, else the paper's 400 (40 in a quick run).
pub fn runs(requested: Option<usize>, quick: bool) -> usize {
    requested.unwrap_or(if quick { QUICK_RUNS } else { PAPER_RUNS })
}

/// How the grids of a condition are stored.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Storage {
    /// f32 log-odds clamped to OctoMap's [-2, 3.5] (our default).
    Default,
    /// f32 log-odds clamped to [-10, 10].
    Wide,
    /// Unclamped log-odds stored in 8 bits (probabilities reach exactly 0 and 1).
    Saturated8Bit,
}

impl Storage {
    /// Every storage, in the order the metric study reports them.
    pub const ALL: [Storage; 3] = [Storage::Default, Storage::Wide, Storage::Saturated8Bit];

    /// A description for tables.
    pub fn name(self) -> &'static str {
        match self {
            Storage::Default => "clamp [-2, 3.5], f32",
            Storage::Wide => "clamp [-10, 10], f32",
            Storage::Saturated8Bit => "no clamp, 8-bit storage",
        }
    }

    /// A one-word name for legends.
    pub fn short(self) -> &'static str {
        match self {
            Storage::Default => "clamped",
            Storage::Wide => "wide",
            Storage::Saturated8Bit => "8-bit",
        }
    }

    /// The log-odds clamp the grid builder applies.
    pub fn clamp(self) -> Clamp {
        match self {
            Storage::Default => Clamp::default(),
            Storage::Wide => Clamp { min: -10.0, max: 10.0 },
            Storage::Saturated8Bit => Clamp::NONE,
        }
    }

    /// Probability levels the stored grid keeps (`None`: f32 log-odds as built).
    pub fn levels(self) -> Option<u32> {
        (self == Storage::Saturated8Bit).then_some(256)
    }
}

/// Simulator and grid parameters a condition moves away from the libraries' defaults (`None` keeps the
/// default, which lives in `SonarConfig`, `SonarConeModel` and `GridConfig`).
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct Overrides {
    /// Rays cast per sonar cone.
    pub rays_per_cone: Option<usize>,
    /// Grid cell size, metres.
    pub cell_size_m: Option<f64>,
    /// Sonar model peaks `(occupied, free)`.
    pub sonar_peaks: Option<(f64, f64)>,
    /// Sonar half-cone, degrees.
    pub half_cone_deg: Option<f64>,
    /// Specular threshold `critical`, degrees.
    pub critical_deg: Option<f64>,
    /// The registration's rotation search.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub rotation: Option<placelib::RotationSearch>,
    /// Every grid turned so that its walls lie along the axes ([`placelib::rotate::align_to_walls`]).
    #[serde(default, skip_serializing_if = "std::ops::Not::not")]
    pub align_walls: bool,
}

/// One simulated condition of the experiments.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Condition {
    /// World name (`office`, `four-rooms`, ...).
    pub world: String,
    /// Sensing strategy name (`one-position`, `two-position`, `line`).
    pub strategy: String,
    /// The simulator's `error` (relative uniform range noise).
    pub error: f64,
    /// Grid set: an independent draw of the case positions.
    pub set: u64,
    /// How grids are stored.
    pub storage: Storage,
    /// Cell metric of the score matrix.
    pub metric: placelib::Metric,
    /// Parameters moved from their defaults.
    pub overrides: Overrides,
    /// A map_server plan's ground-truth image (`world` is then the plan's YAML path).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub labels: Option<String>,
    /// The whole simulator configuration, when a command gives one (`strategy` and `error` then only
    /// name it); `None` builds it from `strategy`, `error` and the overrides.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub sim: Option<SimConfig>,
    /// Cases per place (`None`: the experiment's default, the paper's 6).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub cases: Option<usize>,
}

impl Condition {
    /// The paper's base condition in the office: `strategy`, noise `error`, grid set `set`, LPS, default
    /// storage and parameters.
    pub fn office(strategy: &str, error: f64, set: u64) -> Self {
        Self {
            world: "office".into(),
            strategy: strategy.into(),
            error,
            set,
            storage: Storage::Default,
            metric: placelib::Metric::LPS,
            overrides: Overrides::default(),
            labels: None,
            sim: None,
            cases: None,
        }
    }

    /// A key that tells conditions apart (for caching score matrices).
    pub fn key(&self) -> String {
        let mut key = format!(
            "{}|{}|{}|{}|{:?}|{:?}|{:?}",
            self.world, self.strategy, self.error, self.set, self.storage, self.metric, self.overrides
        );
        // The fields added later only when set, so that the paper's conditions keep their keys.
        if let Some(l) = &self.labels {
            key.push_str(&format!("|labels {l}"));
        }
        if let Some(sim) = &self.sim {
            key.push_str(&format!("|sim {}", serde_json::to_string(sim).unwrap_or_default()));
        }
        if let Some(c) = self.cases {
            key.push_str(&format!("|cases {c}"));
        }
        key
    }

    /// A description for progress and error messages.
    pub fn label(&self) -> String {
        format!(
            "{} {} error {:.2} set {} {} {}",
            self.world,
            self.strategy,
            self.error,
            self.set,
            self.storage.name(),
            self.metric.name()
        )
    }

    /// The simulator configuration of this condition.
    pub fn sim_config(&self) -> Result<SimConfig> {
        if let Some(sim) = &self.sim {
            sim.validate()?;
            return Ok(sim.clone());
        }
        let mut sim = SimConfig {
            strategy: SensingStrategy::from_name(&self.strategy)?,
            noise: NoiseModel::UniformRelative { error: self.error },
            ..SimConfig::default()
        };
        let o = &self.overrides;
        if let Some(v) = o.rays_per_cone {
            sim.sonar.rays_per_cone = v;
        }
        if let Some(v) = o.half_cone_deg {
            sim.sonar.half_cone_rad = v.to_radians();
        }
        if let Some(v) = o.critical_deg {
            sim.sonar.critical_rad = v.to_radians();
        }
        Ok(sim)
    }

    /// The grid configuration of this condition.
    pub fn grid_config(&self) -> Result<GridConfig> {
        let mut cfg = GridConfig { clamp: self.storage.clamp(), ..GridConfig::default() };
        if let Some(v) = self.overrides.cell_size_m {
            cfg.cell_size_m = v;
        }
        if let Some((occupied, free)) = self.overrides.sonar_peaks {
            let d = SonarConeModel::default();
            cfg.sonar = SonarConeModel::new(occupied, free, d.arc_tolerance_m, d.free_on_max_range)?;
        }
        Ok(cfg)
    }
}

/// The seed grid set `set` simulates from, for a command seeded `seed`.
pub fn grid_set_seed(seed: u64, set: u64) -> u64 {
    seed.wrapping_add(set.wrapping_mul(1_000_003))
}

/// The grids of a condition with their places and ground-truth start positions, grids in place order
/// (`per_place` of each place, case index ascending).
#[derive(Debug, Clone)]
pub struct GridSet {
    /// The grids, each in its own case's start frame.
    pub grids: Vec<EvidenceGrid>,
    /// Place index of each grid.
    pub labels: Vec<usize>,
    /// Ground-truth start pose of each grid's case in the world.
    pub start_in_world: Vec<Pose2>,
    /// Place names.
    pub places: Vec<String>,
}

/// Simulates and builds the grids of `cond` in `world`: `per_place` cases of every place, stored as the
/// condition says (rayon-parallel; the same grids whatever the thread count).
pub fn simulate_grid_set(world: &World, cond: &Condition, seed: u64, per_place: usize) -> Result<GridSet> {
    let sim = cond.sim_config()?;
    let grid_cfg = cond.grid_config()?;
    let seed = grid_set_seed(seed, cond.set);
    let jobs: Vec<(usize, u64)> =
        (0..world.places.len()).flat_map(|p| (0..per_place as u64).map(move |k| (p, k))).collect();
    let built = jobs
        .par_iter()
        .map(|&(p, k)| -> Result<(EvidenceGrid, usize, Pose2)> {
            let case = simulate_case(world, p, &sim, seed, k)?;
            let mut g = build_grid(&case.scans, &grid_cfg)?;
            if cond.overrides.align_walls {
                g = placelib::rotate::align_to_walls(&g)?.0;
            }
            if let Some(levels) = cond.storage.levels() {
                g = quantize_grid(&g, levels)?;
            }
            Ok((g, p, case.start_in_world))
        })
        .collect::<Result<Vec<_>>>()?;
    let mut set = GridSet {
        grids: Vec::with_capacity(built.len()),
        labels: Vec::with_capacity(built.len()),
        start_in_world: Vec::with_capacity(built.len()),
        places: world.places.iter().map(|p| p.name.clone()).collect(),
    };
    for (g, l, t) in built {
        set.grids.push(g);
        set.labels.push(l);
        set.start_in_world.push(t);
    }
    Ok(set)
}

/// Folds of a grid set laid out as [`simulate_grid_set`] does (place order, `per_place` each): fold `f`
/// holds the `f`-th grid of every place.
pub fn place_folds(per_place: usize, places: usize) -> Vec<Vec<usize>> {
    (0..per_place).map(|f| (0..places).map(|p| p * per_place + f).collect()).collect()
}

/// The sensing strategies of the paper's section 3.3.
pub const STRATEGIES: [&str; 3] = ["one-position", "two-position", "line"];

/// The noise levels (`error`) studied: the paper's four, three in a quick run.
pub fn noise_levels(quick: bool) -> Vec<f64> {
    if quick {
        vec![0.0, 0.15, 0.45]
    } else {
        vec![0.0, 0.15, 0.30, 0.45]
    }
}

/// The storages of the metric study (MB on saturated storage is the costliest matrix: a quick run keeps
/// the default storage only).
pub fn metric_storages(quick: bool) -> Vec<Storage> {
    if quick {
        vec![Storage::Default]
    } else {
        Storage::ALL.to_vec()
    }
}

/// The history protocol of Table 2: 10 test paths per fold, P(C|B) from 10 training paths.
pub fn history_config(seed: u64) -> HistoryConfig {
    HistoryConfig { paths_per_fold: 10, training_paths: 10, seed }
}

/// The sensitivity study: the defaults, then each chosen parameter moved alone.
pub fn sensitivity_variants(quick: bool) -> Vec<(String, Overrides)> {
    let d = Overrides::default();
    let mut v: Vec<(String, Overrides)> = vec![("defaults".into(), d)];
    let rays: &[usize] = if quick { &[1] } else { &[1, 5, 25] };
    for &r in rays {
        v.push((format!("rays per cone {r}"), Overrides { rays_per_cone: Some(r), ..d }));
    }
    if quick {
        return v;
    }
    for c in [0.15, 0.2] {
        v.push((format!("cell size {c} m"), Overrides { cell_size_m: Some(c), ..d }));
    }
    for (o, f) in [(0.6, 0.45), (0.8, 0.3)] {
        v.push((format!("sonar model occupied {o}, free {f}"), Overrides { sonar_peaks: Some((o, f)), ..d }));
    }
    for h in [7.5, 17.5] {
        v.push((format!("halfcone {h} deg"), Overrides { half_cone_deg: Some(h), ..d }));
    }
    for c in [15.0, 45.0] {
        v.push((format!("critical {c} deg"), Overrides { critical_deg: Some(c), ..d }));
    }
    v
}

/// The grid stored with `levels` probability levels (for example 256 for 8-bit storage): each probability
/// rounded to the nearest `k / (levels - 1)`, so that 0 and 1 become reachable. Unknown cells stay
/// exactly 0.5 (a reserved code), so that they still score nothing.
pub fn quantize_grid(grid: &EvidenceGrid, levels: u32) -> Result<EvidenceGrid> {
    let q = f64::from(levels.max(2) - 1);
    let p: Vec<f64> =
        grid.probabilities().iter().map(|&p| if p == 0.5 { 0.5 } else { (p * q).round() / q }).collect();
    Ok(EvidenceGrid::from_probabilities(*grid.geometry(), &p)?)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn runs_default_to_the_paper_and_quick() {
        assert_eq!(runs(None, false), 400);
        assert_eq!(runs(None, true), 40);
        // Asking for 400 in a quick run gets 400 (the old sentinel made it 40).
        assert_eq!(runs(Some(400), true), 400);
    }

    #[test]
    fn defaults_come_from_the_libraries() {
        let c = Condition::office("one-position", 0.15, 0);
        let sim = c.sim_config().unwrap_or_else(|e| panic!("{e}"));
        assert_eq!(sim.sonar, sonar_sim::SonarConfig::default());
        let g = c.grid_config().unwrap_or_else(|e| panic!("{e}"));
        assert_eq!(g.cell_size_m, GridConfig::default().cell_size_m);
        assert_eq!(g.clamp, Clamp::default());
        let moved =
            Condition { overrides: Overrides { critical_deg: Some(15.0), ..Overrides::default() }, ..c };
        let sim = moved.sim_config().unwrap_or_else(|e| panic!("{e}"));
        assert_eq!(sim.sonar.critical_rad, 15f64.to_radians());
    }

    #[test]
    fn folds_take_one_grid_of_every_place() {
        assert_eq!(place_folds(3, 2), vec![vec![0, 3], vec![1, 4], vec![2, 5]]);
        assert_eq!(grid_set_seed(7, 2), 7 + 2_000_006);
    }
}
