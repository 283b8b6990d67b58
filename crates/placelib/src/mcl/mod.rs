//! Monte Carlo localisation over the places of one session: a particle is a place and where the robot
//! (the query grid's origin) stands in the session's frame.
//!
//! The map is topometric: every place map ([`crate::placemap`]) lies in the one session frame it was
//! learned in (`SessionMap::map_origin_in_session_m`). Each step takes one query grid and the odometry:
//! - **motion**: every particle moves by the odometry's displacement plus Gaussian noise of the
//!   [`OdometryModel`]'s drift (fixed, per metre travelled, heading);
//! - **measurement**: the query laid on its particle's place map at every shift within
//!   [`MclConfig::window_cells`] of the particle (the registration at and around the predicted pose: a
//!   local look, cached per cell) and scored cell by cell as the similarity on the query's footprint
//!   ([`crate::placemap::footprint_similarity`]'s normalisation); the particle moves to the best of
//!   those shifts and weighs `exp(beta * (similarity - best))`. Maps overlap (a room's map reaches
//!   through its doors), so a particle is looked at on its own map and on every map whose free floor
//!   it stands on, and takes the one that explains the query best (it went through a door);
//! - **mixture proposal** (after Thrun, Fox, Burgard and Dellaert): a share of the particles is drawn
//!   each step from the query's global registrations against every map, weighted as the others and also
//!   by the share of predicted particles near them (at least [`MclConfig::kidnap_prior`]): a global fix
//!   the odometry agrees with counts fully, one in a twin room the odometry rules out hardly, and a lost
//!   or kidnapped robot, which no predicted particle explains, is found again;
//! - systematic resampling, from a ChaCha stream of the configured seed (same seed, same particles,
//!   whatever the thread count: nothing here is parallel).
//!
//! Without any odometry (the first step, or `None`) the particles all come from the global proposal.
//!
//! ```
//! use evgrid::{EvidenceGrid, GridGeometry};
//! use placelib::mcl::{Mcl, MclConfig, SessionMap};
//!
//! // One room: a 2 m box of walls around free floor, 0.1 m cells, its map frame 5 m east of the session's.
//! let n = 20;
//! let cells: Vec<f64> = (0..n * n)
//!     .map(|i| if i / n == 0 || i / n == n - 1 || i % n == 0 || i % n == n - 1 { 0.9 } else { 0.2 })
//!     .collect();
//! let room = EvidenceGrid::from_probabilities(
//!     GridGeometry { rows: n, cols: n, cell_size_m: 0.1, origin_m: [-1.0, -1.0] },
//!     &cells,
//! )?;
//! let mut mcl = Mcl::new(vec![SessionMap::new(0, room.clone(), [5.0, 0.0])], MclConfig::default())?;
//! // The robot sees the whole room from its middle.
//! let e = mcl.update(&room, Some([0.0, 0.0]))?;
//! assert!(e.place_probabilities[0] > 0.99);
//! assert!((e.position_m[0] - 5.0).abs() < 0.1 && e.position_m[1].abs() < 0.1, "{:?}", e.position_m);
//! # Ok::<(), Box<dyn std::error::Error>>(())
//! ```

use crate::error::{PlaceError, Result};
use crate::filter::OdometryModel;
use crate::metric::Metric;
use crate::prepared::PreparedGrid;
use crate::register::{register_pair, Engine, Query, SearchOptions};
use evgrid::EvidenceGrid;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, Normal};
use std::collections::HashMap;
use std::sync::Arc;

mod measure;
use measure::TernaryQuery;

/// The largest odometry coordinate a step takes, metres (a building, not a planet).
pub const MAX_POSITION_M: f64 = 1e7;

/// A place's map in the session frame (its cells shared by clones).
#[derive(Debug, Clone)]
pub struct SessionMap {
    /// The place (an index into the caller's places).
    pub place: usize,
    /// Where the map grid's frame origin lies in the session frame, metres.
    pub map_origin_in_session_m: [f64; 2],
    grid: Arc<EvidenceGrid>,
    prepared: Arc<PreparedGrid>,
    probabilities: Arc<[f64]>,
    /// LPS ternary state of each cell (-1 free, 0 unknown, 1 occupied), row-major.
    ternary: Arc<[i8]>,
}

impl SessionMap {
    /// Place `place`'s map `grid`, its frame's origin at `map_origin_in_session_m` in the session frame.
    pub fn new(place: usize, grid: EvidenceGrid, map_origin_in_session_m: [f64; 2]) -> Self {
        let probabilities = grid.probabilities();
        let (lo, hi) = crate::metric::LPS_THRESHOLDS;
        let ternary = probabilities.iter().map(|&p| crate::metric::ternary(p, lo, hi)).collect();
        Self {
            place,
            map_origin_in_session_m,
            prepared: Arc::new(PreparedGrid::new(grid.clone())),
            grid: Arc::new(grid),
            probabilities: probabilities.into(),
            ternary,
        }
    }

    /// The same place and frame with nothing known: every cell of the map's extent unknown (the map
    /// of a place whose grids are all held out, say).
    pub fn unknown(&self) -> Result<Self> {
        let g = *self.grid.geometry();
        let grid = EvidenceGrid::from_probabilities(g, &vec![0.5; g.rows * g.cols])?;
        Ok(Self::new(self.place, grid, self.map_origin_in_session_m))
    }

    /// The map grid.
    pub fn grid(&self) -> &EvidenceGrid {
        &self.grid
    }

    /// The probability of the map cell under session position `p`, if the map covers it.
    fn probability_at(&self, p: [f64; 2]) -> Option<f64> {
        let g = self.grid.geometry();
        let local = sensorlog::Vec2::new(
            p[0] - self.map_origin_in_session_m[0],
            p[1] - self.map_origin_in_session_m[1],
        );
        g.cell_at(local).map(|(r, c)| self.probabilities[r * g.cols + c])
    }
}

/// The filter's knobs.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MclConfig {
    /// Particles.
    pub particles: usize,
    /// Share of the particles drawn from the global registrations at each step.
    pub global_share: f64,
    /// Sharpness of the measurement: weight `exp(beta * (similarity - best))`.
    pub beta: f64,
    /// The odometry's drift (the motion noise).
    pub odometry: OdometryModel,
    /// A map cell counts as free floor below this probability (a particle standing on another map's
    /// free floor is weighed on that map too, and may change place).
    pub free_below: f64,
    /// Half-width of the local look around each predicted particle, cells: the particle moves to the
    /// best-scoring shift within it (the registration at and around the predicted pose).
    pub window_cells: i64,
    /// The prior a global proposal gets where no predicted particle is near (the belief in a kidnapping;
    /// near predicted particles it gets their share, so a global fix that agrees with the odometry
    /// counts more than one in a twin room the odometry rules out).
    pub kidnap_prior: f64,
    /// Seed of the particles' random stream.
    pub seed: u64,
}

impl Default for MclConfig {
    fn default() -> Self {
        Self {
            particles: 500,
            global_share: 0.1,
            beta: 20.0,
            odometry: OdometryModel::default(),
            free_below: 0.4,
            window_cells: 3,
            kidnap_prior: 0.02,
            seed: 1,
        }
    }
}

/// One particle.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Particle {
    /// Index into the filter's maps.
    pub map: usize,
    /// Where the query's origin (the robot) stands in the session frame, metres.
    pub position_m: [f64; 2],
}

/// What the filter believes after a step.
#[derive(Debug, Clone, PartialEq)]
pub struct MclEstimate {
    /// Probability of each place (indexed as the maps' `place`s, up to the largest).
    pub place_probabilities: Vec<f64>,
    /// The most probable place.
    pub place: usize,
    /// Weighted mean position of that place's particles in the session frame, metres.
    pub position_m: [f64; 2],
    /// Their weighted RMS distance from it, metres, where the motion and the proposals put them
    /// (before the measurement's local look moved each to its best shift).
    pub spread_m: f64,
    /// Whether the particles were carried over from the last step by the odometry. `false` on a
    /// first step or one without odometry: every particle then comes from the global registrations,
    /// one per map, and the spread is their one-cell jitter, not an uncertainty.
    pub tracked: bool,
}

/// The particle filter.
#[derive(Debug, Clone)]
pub struct Mcl {
    /// Shared by clones: a filter per tour costs its particles, not its maps.
    maps: Arc<[SessionMap]>,
    cfg: MclConfig,
    particles: Vec<Particle>,
    last_odometry_m: Option<[f64; 2]>,
    rng: ChaCha8Rng,
}

fn invalid(name: &'static str, value: impl std::fmt::Display, reason: &str) -> PlaceError {
    PlaceError::InvalidParameter { name, value: value.to_string(), reason: reason.into() }
}

impl Mcl {
    /// A filter over `maps` (at least one, one cell size).
    pub fn new(maps: Vec<SessionMap>, cfg: MclConfig) -> Result<Mcl> {
        if maps.is_empty() {
            return Err(PlaceError::EmptyLibrary);
        }
        if cfg.particles == 0 || cfg.particles > 1_000_000 {
            return Err(invalid("particles", cfg.particles, "must be 1 to 1000000"));
        }
        if !(0.0..=1.0).contains(&cfg.global_share) {
            return Err(invalid("global share", cfg.global_share, "must be 0 to 1"));
        }
        if !(cfg.beta.is_finite() && cfg.beta > 0.0) {
            return Err(invalid("beta", cfg.beta, "must be positive"));
        }
        if !(0..=50).contains(&cfg.window_cells) {
            return Err(invalid("window", cfg.window_cells, "must be 0 to 50 cells"));
        }
        if !(cfg.kidnap_prior.is_finite() && cfg.kidnap_prior > 0.0 && cfg.kidnap_prior <= 1.0) {
            return Err(invalid("kidnap prior", cfg.kidnap_prior, "must be in (0, 1]"));
        }
        cfg.odometry.validate()?;
        let cell = maps[0].grid.cell_size_m();
        if let Some(m) = maps.iter().find(|m| m.grid.cell_size_m() != cell) {
            return Err(PlaceError::CellSizeMismatch { query_m: m.grid.cell_size_m(), stored_m: cell });
        }
        let far = |m: &&SessionMap| {
            !m.map_origin_in_session_m.iter().all(|v| v.is_finite() && v.abs() <= MAX_POSITION_M)
        };
        if let Some(m) = maps.iter().find(far) {
            return Err(invalid(
                "map origin in the session",
                format!("{:?} (place {})", m.map_origin_in_session_m, m.place),
                "must be finite and within 10^7 m",
            ));
        }
        Ok(Mcl {
            maps: maps.into(),
            particles: Vec::new(),
            last_odometry_m: None,
            rng: ChaCha8Rng::seed_from_u64(cfg.seed),
            cfg,
        })
    }

    /// Forgets every particle and the last odometry, and restarts the random stream at `seed`: the
    /// filter as [`Mcl::new`] made it, over the same maps, for another route.
    pub fn reset(&mut self, seed: u64) {
        self.particles.clear();
        self.last_odometry_m = None;
        self.cfg.seed = seed;
        self.rng = ChaCha8Rng::seed_from_u64(seed);
    }

    /// Puts `maps` in place of the filter's, keeping the particles: the same places at the same
    /// indices in the same frame, each map's content free to differ (a route replayed leave one
    /// visit out swaps the maps at each visit).
    pub fn set_maps(&mut self, maps: Arc<[SessionMap]>) -> Result<()> {
        if maps.len() != self.maps.len() || maps.iter().zip(self.maps.iter()).any(|(a, b)| a.place != b.place)
        {
            return Err(invalid("maps", maps.len(), "must hold the same places at the same indices"));
        }
        let cell = self.maps[0].grid.cell_size_m();
        if let Some(m) = maps.iter().find(|m| m.grid.cell_size_m() != cell) {
            return Err(PlaceError::CellSizeMismatch { query_m: m.grid.cell_size_m(), stored_m: cell });
        }
        self.maps = maps;
        Ok(())
    }

    /// The particles after the last step (resampled: equal weights).
    pub fn particles(&self) -> &[Particle] {
        &self.particles
    }

    /// The maps.
    pub fn maps(&self) -> &[SessionMap] {
        &self.maps
    }

    /// Folds in one query grid and the odometry position where it was sensed (metres, in a frame whose
    /// axes are the session's: compass frames).
    pub fn update(&mut self, query: &EvidenceGrid, odometry_m: Option<[f64; 2]>) -> Result<MclEstimate> {
        if query.cell_size_m() != self.maps[0].grid.cell_size_m() {
            return Err(PlaceError::CellSizeMismatch {
                query_m: query.cell_size_m(),
                stored_m: self.maps[0].grid.cell_size_m(),
            });
        }
        if let Some(o) = odometry_m.filter(|o| !o.iter().all(|v| v.is_finite() && v.abs() <= MAX_POSITION_M))
        {
            return Err(invalid("odometry position", format!("{o:?}"), "must be finite and within 10^7 m"));
        }
        let metric = Metric::LPS;
        let ternary = TernaryQuery::new(query);
        // Where the query lies best in each map: the global proposal.
        let q = Query::new(query.clone());
        let mut global = Vec::with_capacity(self.maps.len());
        for (i, m) in self.maps.iter().enumerate() {
            let r = register_pair(&q, &m.prepared, &metric, Engine::Fast, &SearchOptions::default())?;
            let o = r.query_origin_in_stored_m;
            let at = [m.map_origin_in_session_m[0] + o[0], m.map_origin_in_session_m[1] + o[1]];
            global.push(Particle { map: i, position_m: at });
        }
        // Motion.
        let moved = match (self.last_odometry_m, odometry_m) {
            (Some(a), Some(b)) if !self.particles.is_empty() => Some([b[0] - a[0], b[1] - a[1]]),
            _ => None,
        };
        if odometry_m.is_some() {
            self.last_odometry_m = odometry_m;
        }
        let n = self.cfg.particles;
        // At least one global proposal whenever there is a share, so a lost filter can be found again.
        let n_global = match moved {
            Some(_) if self.cfg.global_share > 0.0 => {
                (((n as f64) * self.cfg.global_share).round() as usize).max(1)
            }
            Some(_) => 0,
            None => n,
        };
        let mut particles: Vec<Particle> = Vec::with_capacity(n);
        let mut motion_sigma_m = 0.0;
        if let Some(d) = moved {
            let dist = d[0].hypot(d[1]);
            let o = &self.cfg.odometry;
            let sigma = ((o.sigma_fixed_m + o.sigma_per_m * dist).powi(2)
                + (dist * o.sigma_heading_rad).powi(2))
            .sqrt();
            motion_sigma_m = sigma;
            let noise = Normal::new(0.0, sigma.max(1e-9))
                .map_err(|e| invalid("motion noise", sigma, &e.to_string()))?;
            for p in self.particles.iter().take(n - n_global.min(n)) {
                let at = [
                    p.position_m[0] + d[0] + noise.sample(&mut self.rng),
                    p.position_m[1] + d[1] + noise.sample(&mut self.rng),
                ];
                particles.push(Particle { map: p.map, position_m: at });
            }
        }
        // The global share (all of them without motion), jittered by a cell.
        let similarity_of = |m: &SessionMap, at: [f64; 2]| ternary.similarity(m, at);
        let global_sims: Vec<f64> =
            global.iter().map(|g| similarity_of(&self.maps[g.map], g.position_m)).collect();
        let best_global = global_sims.iter().copied().fold(f64::NEG_INFINITY, f64::max);
        let global_w: Vec<f64> =
            global_sims.iter().map(|s| (self.cfg.beta * (s - best_global)).exp()).collect();
        let cell = self.maps[0].grid.cell_size_m();
        // A global proposal's prior: the share of predicted particles on its map within three motion
        // sigmas (half a metre at least), or the kidnap prior where none is; 1 without motion.
        let predicted = particles.len();
        let radius = (3.0 * motion_sigma_m).max(0.5);
        let priors: Vec<f64> = global
            .iter()
            .map(|g| {
                if predicted == 0 {
                    return 1.0;
                }
                let near = particles
                    .iter()
                    .filter(|p| {
                        p.map == g.map
                            && (p.position_m[0] - g.position_m[0]).hypot(p.position_m[1] - g.position_m[1])
                                <= radius
                    })
                    .count();
                (near as f64 / predicted as f64).max(self.cfg.kidnap_prior)
            })
            .collect();
        let jitter = Normal::new(0.0, cell).map_err(|e| invalid("jitter", cell, &e.to_string()))?;
        let mut prior_of = vec![1.0; particles.len()];
        while particles.len() < n {
            let k = pick(&global_w, self.rng.random::<f64>());
            let g = global[k];
            let at = [
                g.position_m[0] + jitter.sample(&mut self.rng),
                g.position_m[1] + jitter.sample(&mut self.rng),
            ];
            particles.push(Particle { map: g.map, position_m: at });
            prior_of.push(priors[k]);
        }
        // Measurement: the best shift within the window around each particle (cached per cell), on
        // its own map and on every other map whose free floor it stands on (maps overlap: a room's map
        // reaches through its doors); the particle takes the map and the shift that explain the query
        // best.
        let mut cache: HashMap<(usize, i64, i64), f64> = HashMap::new();
        let w = self.cfg.window_cells;
        let mut sims = Vec::with_capacity(particles.len());
        let mut candidates = Vec::with_capacity(self.maps.len());
        let proposed: Vec<[f64; 2]> = particles.iter().map(|p| p.position_m).collect();
        for p in &mut particles {
            let (cx, cy) = ((p.position_m[0] / cell).round() as i64, (p.position_m[1] / cell).round() as i64);
            candidates.clear();
            candidates.push(p.map);
            candidates.extend((0..self.maps.len()).filter(|&i| {
                i != p.map
                    && self.maps[i].probability_at(p.position_m).is_some_and(|v| v < self.cfg.free_below)
            }));
            let mut best: Option<(f64, usize, i64, i64)> = None;
            for &map in &candidates {
                for dy in -w..=w {
                    for dx in -w..=w {
                        let key = (map, cx + dx, cy + dy);
                        let s = *cache.entry(key).or_insert_with(|| {
                            similarity_of(&self.maps[map], [key.1 as f64 * cell, key.2 as f64 * cell])
                        });
                        if best.is_none_or(|b| s > b.0) {
                            best = Some((s, map, key.1, key.2));
                        }
                    }
                }
            }
            let (s, map, x, y) = best.unwrap_or((0.0, p.map, cx, cy));
            p.map = map;
            p.position_m = [x as f64 * cell, y as f64 * cell];
            sims.push(s);
        }
        let best = sims.iter().copied().fold(f64::NEG_INFINITY, f64::max);
        let weights: Vec<f64> =
            sims.iter().zip(&prior_of).map(|(s, prior)| prior * (self.cfg.beta * (s - best)).exp()).collect();
        let total: f64 = weights.iter().sum();
        let places = self.maps.iter().map(|m| m.place).max().unwrap_or(0) + 1;
        let mut place_probabilities = vec![0.0; places];
        for (p, w) in particles.iter().zip(&weights) {
            place_probabilities[self.maps[p.map].place] += w / total;
        }
        // (A sum of shares may pass 1 by a rounding.)
        place_probabilities.iter_mut().for_each(|p| *p = p.min(1.0));
        let place = crate::filter::most_probable(&place_probabilities);
        let (mut sw, mut mean) = (0.0, [0.0; 2]);
        for (p, w) in particles.iter().zip(&weights).filter(|(p, _)| self.maps[p.map].place == place) {
            sw += w;
            mean[0] += w * p.position_m[0];
            mean[1] += w * p.position_m[1];
        }
        let mean = [mean[0] / sw, mean[1] / sw];
        let spread = (particles
            .iter()
            .zip(&proposed)
            .zip(&weights)
            .filter(|((p, _), _)| self.maps[p.map].place == place)
            .map(|((_, at), w)| w * ((at[0] - mean[0]).powi(2) + (at[1] - mean[1]).powi(2)))
            .sum::<f64>()
            / sw)
            .sqrt();
        // Systematic resampling.
        let start = self.rng.random::<f64>() / n as f64;
        let mut resampled = Vec::with_capacity(n);
        let (mut acc, mut i) = (weights[0] / total, 0);
        for k in 0..n {
            let u = start + k as f64 / n as f64;
            while u > acc && i + 1 < particles.len() {
                i += 1;
                acc += weights[i] / total;
            }
            resampled.push(particles[i]);
        }
        self.particles = resampled;
        Ok(MclEstimate {
            place_probabilities,
            place,
            position_m: mean,
            spread_m: spread,
            tracked: moved.is_some(),
        })
    }
}

/// The index whose cumulative weight first reaches `u` times the total.
fn pick(weights: &[f64], u: f64) -> usize {
    let total: f64 = weights.iter().sum();
    let mut acc = 0.0;
    for (i, w) in weights.iter().enumerate() {
        acc += w;
        if acc >= u * total {
            return i;
        }
    }
    weights.len() - 1
}
