// One file: the forward filter, its calibration, the odometry model and smoothing share the filter's
// factors; a fifth of it is tests.
//! Recognition along a route: Bayes filters over the places of a building.
//!
//! A robot that senses one case in each room it enters can use where it has been. The state is the
//! place; the transitions come from the doorway graph (stay in the room with probability `stay`, else
//! go through one of its doors, each alike; a small `leak` to every place keeps a wrong graph from
//! ruling the truth out for ever); the observation is the query's registration against the library.
//!
//! - **Calibrated observation model** ([`Calibration`]), fitted on leave-one-out matches inside the
//!   library. Raw best scores grow with the size of the grids, so each place's support is first taken
//!   relative to the query's best place (`x_p = support_p / max_q support_q`). Each place's `x_p` is
//!   then modelled as normal with one mean when the place is the truth and another when it is not (a
//!   room among alike rooms scores high even when it is wrong; a corridor low even when it is right),
//!   giving each place a log likelihood ratio `s_p` linear in `x_p`; and each place gets an inverse
//!   temperature of its own (fitted jointly by maximum likelihood, shrunk toward a common one):
//!   `P(place = p | scores) = exp(beta_p s_p) / sum_q exp(beta_q s_q)`. Used as an HMM's emission (a
//!   hybrid model: with a uniform training prior the likelihood is proportional to this posterior).
//! - **HMM forward filter** ([`PlaceFilter`]) and **forward-backward smoothing** ([`smooth`]) for labelling
//!   a finished tour.
//! - **Odometry-aided filter**: the same filter with a pairwise factor. When the query is in place `p`,
//!   its registrations against `p`'s best grids say where the robot stands in the library's frame (each
//!   stored grid keeps its pose); the displacement between two such positions must agree with the
//!   robot's odometry between the two cases, within the odometry's drift ([`OdometryModel`]). Two
//!   identical offices on either side of a corridor are told apart by which way the robot went.
//! - The paper's Markov scheme ([`paper_markov_step`]) for comparison (its section 4).
//!
//! Frames: the library frame is the frame the stored grids' poses are given in (the world for simulated
//! grids, a log's fixed frame for real ones), compass-aligned, as grids are; odometry is the robot's
//! position in its own `odom` frame, also compass-aligned, so displacements compare directly.
//!
//! ```
//! use placelib::filter::{Observation, PlaceFilter, Transitions};
//!
//! // A corridor (0) with two doors, to rooms 1 and 2; the robot never stays.
//! let t = Transitions::new(3, &[(0, 1), (0, 2)], 0.0, 0.0)?;
//! let mut f = PlaceFilter::new(t, None);
//! // The sensor sees a corridor, then a room it cannot tell from the other.
//! f.update(&Observation::new(vec![0.8, 0.1, 0.1]));
//! let b = f.update(&Observation::new(vec![0.1, 0.45, 0.45])).to_vec();
//! // By hand: to the corridor 0.2 x 0.1, to each room 0.8 / 2 x 0.45; normalised.
//! assert!((b[0] - 0.02 / 0.38).abs() < 1e-12 && (b[1] - b[2]).abs() < 1e-12);
//! # Ok::<(), placelib::PlaceError>(())
//! ```

use crate::error::{invalid, Result};

/// Transition probabilities from a doorway graph.
///
/// The stay probability is `stay`, or, with room scales ([`Transitions::with_room_scales`]) at a step
/// whose odometry says how far the robot moved, `exp(-d / l_p)`: the robot leaves place `p` at a
/// constant rate per metre travelled, once per `l_p` metres on average, `l_p` the place's mean chord
/// ([`room_scale_m`]). A robot that moved a little between two stops is likely still in the room; one
/// that crossed several room lengths is likely not.
#[derive(Debug, Clone, PartialEq)]
pub struct Transitions {
    places: usize,
    neighbours: Vec<Vec<usize>>,
    stay: f64,
    leak: f64,
    /// Per place, the distance travelled per exit, metres (see above).
    room_scales_m: Option<Vec<f64>>,
}

/// The mean chord of a room of this free floor area, metres: `pi A / P` (Cauchy's formula for a convex
/// region) for a square of area `A`, `(pi / 4) sqrt(A)`: how far a robot crossing it in a random
/// direction goes on average before it meets a wall. Rooms of other shapes differ by a factor near 1
/// (a 1:4 rectangle by 0.8); a corridor's is its width's order, but a robot in a corridor meets doors
/// as often.
pub fn room_scale_m(free_area_m2: f64) -> f64 {
    std::f64::consts::FRAC_PI_4 * free_area_m2.max(0.0).sqrt()
}

/// Each place's room scale ([`room_scale_m`]) from its grids' free floor areas `(place, m^2)`: the
/// median area of its grids (a grid sees its room and a little through the doors); a place without
/// grids gets the median of the others' scales, and with none at all, `None`.
pub fn room_scales_m(places: usize, areas: impl IntoIterator<Item = (usize, f64)>) -> Option<Vec<f64>> {
    let mut by_place = vec![Vec::new(); places];
    for (p, a) in areas {
        if let Some(v) = by_place.get_mut(p) {
            if a.is_finite() && a > 0.0 {
                v.push(a);
            }
        }
    }
    let median = |v: &mut Vec<f64>| {
        v.sort_by(f64::total_cmp);
        (!v.is_empty()).then(|| v[v.len() / 2])
    };
    let mut scales: Vec<Option<f64>> = by_place.iter_mut().map(|v| median(v).map(room_scale_m)).collect();
    let mut known: Vec<f64> = scales.iter().flatten().copied().collect();
    let fill = median(&mut known)?;
    Some(scales.iter_mut().map(|s| s.unwrap_or(fill)).collect())
}

impl Transitions {
    /// `places` places joined by `doors` (pairs of place indices); the robot stays with probability
    /// `stay`, else leaves through one of its doors (each alike; a place without doors keeps it); `leak`
    /// is the probability of a jump to any place (spread evenly over all of them), for a robot that is
    /// carried or a graph that misses a door.
    pub fn new(places: usize, doors: &[(usize, usize)], stay: f64, leak: f64) -> Result<Self> {
        if places == 0 {
            return Err(invalid("places", 0, "a filter needs at least one place"));
        }
        for (name, v) in [("stay probability", stay), ("leak probability", leak)] {
            if !(0.0..=1.0).contains(&v) {
                return Err(invalid(name, v, "must be 0 to 1"));
            }
        }
        let mut neighbours = vec![Vec::new(); places];
        for &(a, b) in doors {
            if a >= places || b >= places {
                return Err(invalid("door", format!("{a}-{b}"), format!("places are 0 to {}", places - 1)));
            }
            if a != b {
                neighbours[a].push(b);
                neighbours[b].push(a);
            }
        }
        for n in &mut neighbours {
            n.sort_unstable();
            n.dedup();
        }
        Ok(Self { places, neighbours, stay, leak, room_scales_m: None })
    }

    /// The same graph whose stay probability follows the distance travelled at steps that know it:
    /// `exp(-d / scales_m[p])` for place `p` (see [`Transitions`]); `stay` where the distance is not
    /// known. Each scale must be positive and finite, one per place.
    pub fn with_room_scales(self, scales_m: Vec<f64>) -> Result<Self> {
        if scales_m.len() != self.places {
            return Err(invalid(
                "room scales",
                scales_m.len(),
                format!("need one per place ({})", self.places),
            ));
        }
        if let Some(bad) = scales_m.iter().find(|v| !(v.is_finite() && **v > 0.0)) {
            return Err(invalid("room scale", bad, "must be a positive number of metres"));
        }
        Ok(Self { room_scales_m: Some(scales_m), ..self })
    }

    /// The room scales, metres, if the stay follows the distance travelled.
    pub fn room_scales_m(&self) -> Option<&[f64]> {
        self.room_scales_m.as_deref()
    }

    /// The probability of staying in `place` at a step that moved `distance_m` (unknown: `None`).
    pub fn stay_after(&self, place: usize, distance_m: Option<f64>) -> f64 {
        match (&self.room_scales_m, distance_m) {
            (Some(l), Some(d)) if d.is_finite() => (-d.max(0.0) / l[place]).exp(),
            _ => self.stay,
        }
    }

    /// Number of places.
    pub fn places(&self) -> usize {
        self.places
    }

    /// The places one door away from `place`.
    pub fn neighbours(&self, place: usize) -> &[usize] {
        &self.neighbours[place]
    }

    /// `P(next = to | now = from)` at a step whose distance is not known.
    pub fn probability(&self, from: usize, to: usize) -> f64 {
        self.probability_after(from, to, None)
    }

    /// `P(next = to | now = from)` at a step that moved `distance_m` ([`Transitions::stay_after`]).
    pub fn probability_after(&self, from: usize, to: usize, distance_m: Option<f64>) -> f64 {
        let n = &self.neighbours[from];
        let stay = self.stay_after(from, distance_m);
        let graph = if n.is_empty() {
            f64::from(u8::from(from == to))
        } else if from == to {
            stay
        } else if n.binary_search(&to).is_ok() {
            (1.0 - stay) / n.len() as f64
        } else {
            0.0
        };
        (1.0 - self.leak) * graph + self.leak / self.places as f64
    }

    /// The matrix `[from][to]` at a step whose distance is not known.
    pub fn matrix(&self) -> Vec<Vec<f64>> {
        self.matrix_after(None)
    }

    /// The matrix `[from][to]` at a step that moved `distance_m`.
    pub fn matrix_after(&self, distance_m: Option<f64>) -> Vec<Vec<f64>> {
        (0..self.places)
            .map(|i| (0..self.places).map(|j| self.probability_after(i, j, distance_m)).collect())
            .collect()
    }
}

/// How far the robot's odometry between two cases may be from the truth, and how far a registration's
/// position from where the robot stood.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct OdometryModel {
    /// Standard deviation of each axis of a displacement, metres, at any distance.
    pub sigma_fixed_m: f64,
    /// Growth of that standard deviation per metre travelled (drift), metres per metre.
    pub sigma_per_m: f64,
    /// Standard deviation of the heading drift over one displacement, radians (it turns the
    /// displacement; contributes `distance * sigma` sideways).
    pub sigma_heading_rad: f64,
    /// Standard deviation of a registration's position in each axis, metres.
    pub sigma_localisation_m: f64,
    /// Weight of a displacement that agrees with nothing (a wrong registration inside the right
    /// place), relative to a perfect agreement (1).
    pub outlier: f64,
}

impl Default for OdometryModel {
    /// Wheel odometry over a few rooms: 5 cm plus 5% of the distance, 2 degrees of heading drift;
    /// registrations good to 0.3 m; one displacement in a hundred agrees with nothing.
    fn default() -> Self {
        Self {
            sigma_fixed_m: 0.05,
            sigma_per_m: 0.05,
            sigma_heading_rad: 2f64.to_radians(),
            sigma_localisation_m: 0.3,
            outlier: 0.01,
        }
    }
}

impl OdometryModel {
    /// Checks every parameter.
    pub fn validate(&self) -> Result<()> {
        for (name, v) in [
            ("odometry sigma", self.sigma_fixed_m),
            ("odometry sigma per metre", self.sigma_per_m),
            ("odometry heading sigma", self.sigma_heading_rad),
            ("localisation sigma", self.sigma_localisation_m),
        ] {
            if !v.is_finite() || !(0.0..=100.0).contains(&v) {
                return Err(invalid(name, v, "must be 0 to 100"));
            }
        }
        if self.sigma_fixed_m + self.sigma_localisation_m <= 0.0 {
            return Err(invalid("odometry sigma", 0, "the fixed and localisation sigmas cannot both be 0"));
        }
        if !(0.0..=1.0).contains(&self.outlier) {
            return Err(invalid("outlier weight", self.outlier, "must be 0 to 1"));
        }
        Ok(())
    }

    /// Standard deviation of each axis of the measured displacement `d` (metres) against the
    /// displacement between two registrations.
    pub fn sigma_m(&self, distance_m: f64) -> f64 {
        let odo = self.sigma_fixed_m + self.sigma_per_m * distance_m;
        let turn = distance_m * self.sigma_heading_rad;
        (odo * odo + turn * turn + 2.0 * self.sigma_localisation_m.powi(2)).sqrt()
    }
}

/// What the robot learned at one step of a route.
#[derive(Debug, Clone, PartialEq)]
pub struct Observation {
    /// `P(scores | place)` up to a constant, one value per place (a [`Calibration::likelihood`]).
    pub likelihood: Vec<f64>,
    /// Where the robot stood in the library's frame if it was in each place, metres: one candidate
    /// per well-matching grid of the place (its registration, best first); empty where the place gave
    /// no position. A displacement agrees with a pair of places by its best pair of candidates.
    pub position_by_place: Option<Vec<Vec<[f64; 2]>>>,
    /// The robot's position in its odometry frame at this step, metres.
    pub odometry_m: Option<[f64; 2]>,
}

impl Observation {
    /// An observation from the sensor alone.
    pub fn new(likelihood: Vec<f64>) -> Self {
        Self { likelihood, position_by_place: None, odometry_m: None }
    }
}

/// How many of a place's grids give candidate positions to the odometry-aided filter.
pub const POSITION_CANDIDATES: usize = 3;

/// Each place's best grids, up to [`POSITION_CANDIDATES`], best first (equal scores keep the order
/// given), from `(place index, score, grid)` triples; a place index out of range is skipped. The
/// odometry-aided filter's candidate positions come from these grids' registrations.
pub fn best_grids_per_place<K>(
    places: usize,
    matches: impl IntoIterator<Item = (usize, f64, K)>,
) -> Vec<Vec<K>> {
    let mut by_place: Vec<Vec<(f64, K)>> = (0..places).map(|_| Vec::new()).collect();
    for (place, score, key) in matches {
        if let Some(v) = by_place.get_mut(place) {
            v.push((score, key));
        }
    }
    by_place
        .into_iter()
        .map(|mut v| {
            // A stable sort: equal scores keep the order given.
            v.sort_by(|a, b| b.0.total_cmp(&a.0));
            v.into_iter().take(POSITION_CANDIDATES).map(|x| x.1).collect()
        })
        .collect()
}

/// The index of the largest value (the first of equal ones; 0 for an empty slice): the place a
/// posterior names.
pub fn most_probable(v: &[f64]) -> usize {
    let mut b = 0;
    for i in 1..v.len() {
        if v[i] > v[b] {
            b = i;
        }
    }
    b
}

/// Normalises `v` to sum 1 (uniform when it sums to 0 or is not finite).
fn normalise(v: &mut [f64]) {
    let s: f64 = v.iter().sum();
    if s > 0.0 && s.is_finite() {
        v.iter_mut().for_each(|x| *x /= s);
    } else {
        let u = 1.0 / v.len().max(1) as f64;
        v.iter_mut().for_each(|x| *x = u);
    }
}

fn checked_likelihood(obs: &Observation, places: usize) -> Vec<f64> {
    let mut l: Vec<f64> =
        obs.likelihood.iter().map(|&x| if x.is_finite() && x > 0.0 { x } else { 0.0 }).collect();
    l.resize(places, 0.0);
    l
}

/// Where the robot is believed to be under one place hypothesis: a position in the library's frame
/// and the distance travelled by odometry alone since a registration last fixed it.
#[derive(Debug, Clone, Copy, PartialEq)]
struct Fix {
    position_m: [f64; 2],
    dead_reckoned_m: f64,
}

/// The forward filter, fed one step at a time: a robot embeds one of these.
///
/// With an odometry model, each place hypothesis carries where the robot is under it. A step's
/// pairwise factor from place `i` to place `j` is `T(i, j)` times how well `j`'s registered positions
/// agree with `i`'s position moved by the odometry (the spread growing with the distance dead-reckoned
/// since `i`'s position was last fixed). Then `j` keeps its registered position where it agrees, or
/// the dead-reckoned one where it does not (a corridor whose registration slid along its length
/// does not lose the robot). Without positions or odometry the factor is `T(i, j)`: a plain HMM.
#[derive(Debug, Clone)]
pub struct PlaceFilter {
    transitions: Transitions,
    odometry: Option<OdometryModel>,
    belief: Vec<f64>,
    fixes: Vec<Option<Fix>>,
    last_odometry_m: Option<[f64; 2]>,
    started: bool,
}

impl PlaceFilter {
    /// A filter that starts knowing nothing (every place alike). With `odometry`, observations that
    /// carry positions and odometry are weighed by their agreement.
    pub fn new(transitions: Transitions, odometry: Option<OdometryModel>) -> Self {
        let k = transitions.places();
        Self {
            transitions,
            odometry,
            belief: vec![1.0 / k as f64; k],
            fixes: vec![None; k],
            last_odometry_m: None,
            started: false,
        }
    }

    /// Folds in one step and returns the posterior over places.
    pub fn update(&mut self, obs: &Observation) -> &[f64] {
        self.step(obs);
        &self.belief
    }

    /// The pairwise factor of this step, `psi[i][j]`, and each place's new fix.
    fn factor(&self, obs: &Observation) -> (Vec<Vec<f64>>, Vec<Option<Fix>>) {
        let k = self.transitions.places();
        // How far the robot moved since the last step, when the odometry says.
        let moved = match (self.last_odometry_m.filter(|_| self.started), obs.odometry_m) {
            (Some(a), Some(b)) => Some((b[0] - a[0]).hypot(b[1] - a[1])),
            _ => None,
        };
        let mut psi = self.transitions.matrix_after(moved);
        let candidates = |j: usize| -> &[[f64; 2]] {
            obs.position_by_place.as_ref().and_then(|p| p.get(j)).map_or(&[][..], Vec::as_slice)
        };
        let registered =
            |j: usize| candidates(j).first().map(|&p| Fix { position_m: p, dead_reckoned_m: 0.0 });
        let (Some(model), Some(o1)) = (self.odometry.as_ref(), obs.odometry_m) else {
            return (psi, (0..k).map(registered).collect());
        };
        let Some(o0) = self.last_odometry_m.filter(|_| self.started) else {
            return (psi, (0..k).map(registered).collect());
        };
        let d = [o1[0] - o0[0], o1[1] - o0[1]];
        let dist = d[0].hypot(d[1]);
        let floor = model.outlier.max(f64::MIN_POSITIVE);
        let mut fixes = vec![None; k];
        for (j, fix) in fixes.iter_mut().enumerate() {
            // The predecessor that carries most weight into j, and how j's fix follows from it.
            let mut best: Option<(f64, Fix)> = None;
            for (i, row) in psi.iter_mut().enumerate() {
                let Some(f) = self.fixes[i] else {
                    row[j] *= floor;
                    continue;
                };
                let predicted = [f.position_m[0] + d[0], f.position_m[1] + d[1]];
                let travelled = f.dead_reckoned_m + dist;
                let sigma = model.sigma_m(travelled);
                let mut agree = floor;
                let mut next = Fix { position_m: predicted, dead_reckoned_m: travelled };
                for c in candidates(j) {
                    let r2 = (c[0] - predicted[0]).powi(2) + (c[1] - predicted[1]).powi(2);
                    let kernel = (-r2 / (2.0 * sigma * sigma)).exp();
                    if kernel + model.outlier > agree {
                        agree = kernel + model.outlier;
                        // A registration within three standard deviations fixes the position.
                        if r2 <= 9.0 * sigma * sigma {
                            next = Fix { position_m: *c, dead_reckoned_m: 0.0 };
                        }
                    }
                }
                row[j] *= agree;
                let w = self.belief[i] * row[j];
                if best.is_none_or(|(bw, _)| w > bw) {
                    best = Some((w, next));
                }
            }
            *fix = best.map(|b| b.1).or_else(|| registered(j));
        }
        (psi, fixes)
    }

    /// Folds in one step; returns the pairwise factor used (`None` at the first step).
    fn step(&mut self, obs: &Observation) -> Option<Vec<Vec<f64>>> {
        let k = self.transitions.places();
        let l = checked_likelihood(obs, k);
        let (psi, fixes) = self.factor(obs);
        let mut next: Vec<f64> = if self.started {
            (0..k).map(|j| l[j] * (0..k).map(|i| self.belief[i] * psi[i][j]).sum::<f64>()).collect()
        } else {
            l.clone()
        };
        if next.iter().sum::<f64>() <= 0.0 {
            // Nothing this step agrees with the past: start again from the sensor.
            next = l;
        }
        normalise(&mut next);
        let used = self.started.then_some(psi);
        self.belief = next;
        self.fixes = fixes;
        self.last_odometry_m = obs.odometry_m;
        self.started = true;
        used
    }

    /// The current posterior over places.
    pub fn belief(&self) -> &[f64] {
        &self.belief
    }
}

/// Forward-backward smoothing of a finished route: the posterior of each step given every step (the
/// forward pass is [`PlaceFilter`]'s, and the backward pass reuses its pairwise factors).
pub fn smooth(
    transitions: &Transitions,
    odometry: Option<&OdometryModel>,
    obs: &[Observation],
) -> Vec<Vec<f64>> {
    let k = transitions.places();
    let n = obs.len();
    let mut f = PlaceFilter::new(transitions.clone(), odometry.copied());
    let mut alpha = Vec::with_capacity(n);
    let mut psis = Vec::with_capacity(n);
    for o in obs {
        psis.push(f.step(o));
        alpha.push(f.belief().to_vec());
    }
    let ls: Vec<Vec<f64>> = obs.iter().map(|o| checked_likelihood(o, k)).collect();
    let mut beta = vec![1.0 / k as f64; k];
    let mut out = vec![Vec::new(); n];
    for t in (0..n).rev() {
        let mut post: Vec<f64> = (0..k).map(|i| alpha[t][i] * beta[i]).collect();
        normalise(&mut post);
        out[t] = post;
        if let Some(psi) = psis[t].as_ref() {
            let mut b: Vec<f64> =
                (0..k).map(|i| (0..k).map(|j| psi[i][j] * ls[t][j] * beta[j]).sum::<f64>()).collect();
            normalise(&mut b);
            beta = b;
        }
    }
    out
}

/// One step of the paper's Markov update (its section 4): `R(C) = sum_B P(C|E,B) P(B)` with
/// `P(C|E,B) = P(C|E) P(B|C) / sum_C' P(C'|E) P(B|C')` and `P(B|C) = P(B) P(C|B) / sum_B' P(B') P(C|B')`.
/// Where a conditional is 0/0 it is 0; where no place is reachable at all, sensing alone decides.
pub fn paper_markov_step(p_ce: &[f64], p_b: &[f64], trans: &[Vec<f64>]) -> Vec<f64> {
    let k = p_ce.len();
    let p_b_given_c: Vec<Vec<f64>> = (0..k)
        .map(|c| {
            let z: f64 = (0..k).map(|b| p_b[b] * trans[b][c]).sum();
            (0..k).map(|b| if z > 0.0 { p_b[b] * trans[b][c] / z } else { 0.0 }).collect()
        })
        .collect();
    let mut r = vec![0.0; k];
    for b in 0..k {
        if p_b[b] == 0.0 {
            continue;
        }
        let z: f64 = (0..k).map(|c| p_ce[c] * p_b_given_c[c][b]).sum();
        for c in 0..k {
            let v = if z > 0.0 { p_ce[c] * p_b_given_c[c][b] / z } else { p_ce[c] };
            r[c] += v * p_b[b];
        }
    }
    r
}

/// A per-place calibration of scores into an observation likelihood (see the module docs).
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Calibration {
    /// Each place's mean feature when it is the true place (shrunk toward the mean over all places).
    pub true_mean: Vec<f64>,
    /// Each place's mean feature when it is not.
    pub false_mean: Vec<f64>,
    /// The pooled within-class standard deviation of the features.
    pub sigma: f64,
    /// The fitted inverse temperature on the log likelihood ratios, the same for every place.
    pub beta: f64,
    /// Each place's own inverse temperature (fitted jointly, shrunk toward `beta`).
    pub place_beta: Vec<f64>,
    /// Held-out matches the fit used.
    pub samples: usize,
}

/// Fewest held-out matches a calibration should rest on before its probabilities are taken at their
/// word (below it, [`Calibration::is_thin`]).
pub const MIN_CALIBRATION_SAMPLES: usize = 30;

impl Calibration {
    /// The most probability an answer calibrated on these held-out matches may state: Laplace's rule
    /// of succession, `(n + 1) / (n + 2)` after `n` matches (all right at best), so 0.8 after 3 and
    /// 0.998 after 400. A fit on matches the scores separate returns [`MAX_BETA`] and would state
    /// 1.000 for a wrong answer as readily as for a right one.
    ///
    /// ```
    /// use placelib::filter::Calibration;
    ///
    /// let c = Calibration { true_mean: vec![], false_mean: vec![], sigma: 0.1, beta: 1e4, place_beta: vec![], samples: 3 };
    /// assert_eq!(c.probability_cap(), 0.8);
    /// assert!(c.is_thin());
    /// ```
    pub fn probability_cap(&self) -> f64 {
        (self.samples as f64 + 1.0) / (self.samples as f64 + 2.0)
    }

    /// Whether the calibration rests on fewer than [`MIN_CALIBRATION_SAMPLES`] held-out matches, or on
    /// matches its scores separate perfectly (the fit ran to [`MAX_BETA`]).
    pub fn is_thin(&self) -> bool {
        self.samples < MIN_CALIBRATION_SAMPLES || self.beta >= MAX_BETA
    }
}

/// Pseudo-samples a place's true-place mean is shrunk by toward the mean over all places.
pub const SHRINK_SAMPLES: f64 = 2.0;

/// One held-out match for fitting a calibration: the query's true place and its best score (or the
/// rule's statistic) per place (`NEG_INFINITY` where a place had no grid to match).
#[derive(Debug, Clone, PartialEq)]
pub struct HeldOut {
    /// The true place.
    pub truth: usize,
    /// Score per place.
    pub scores: Vec<f64>,
}

/// The calibration's features of a query's per-place scores: each place's support (`max(score, 0)`,
/// as the recognition rules count it) over the best place's, so 1 for the best place and 0 for a
/// place with no support. Relative to the query because raw scores grow with the size of the grids
/// (a big room's true match outscores a small room's); when no place has support, every feature is 0.
pub fn features(scores: &[f64]) -> Vec<f64> {
    let support: Vec<f64> = scores.iter().map(|&s| if s.is_finite() { s.max(0.0) } else { 0.0 }).collect();
    let best = support.iter().copied().fold(0.0, f64::max);
    support.iter().map(|&s| if best > 0.0 { s / best } else { 0.0 }).collect()
}

/// Smallest spread of the features a calibration assumes.
pub const MIN_SIGMA: f64 = 0.01;

/// Largest inverse temperature a fit returns (the held-out matches are then separable).
pub const MAX_BETA: f64 = 1.0e4;

/// The softmax of `beta * x` (entries that are not finite get probability 0).
pub fn softmax(x: &[f64], beta: f64) -> Vec<f64> {
    let m = x.iter().copied().filter(|v| v.is_finite()).fold(f64::NEG_INFINITY, f64::max);
    let mut p: Vec<f64> = x
        .iter()
        .map(|&v| if v.is_finite() && m.is_finite() { (beta * (v - m)).exp() } else { 0.0 })
        .collect();
    normalise(&mut p);
    p
}

/// The maximum-likelihood inverse temperature of a softmax over feature vectors with known labels:
/// the log-likelihood is concave in `beta`, so its derivative `sum (x_truth - E_beta[x])` is found 0 by
/// bisection (on a log scale) in `[0, MAX_BETA]`.
pub fn fit_inverse_temperature(samples: &[(usize, Vec<f64>)]) -> f64 {
    let slope = |beta: f64| -> f64 {
        samples
            .iter()
            .filter(|(t, x)| x.get(*t).is_some_and(|v| v.is_finite()))
            .map(|(t, x)| {
                let p = softmax(x, beta);
                let e: f64 = x.iter().zip(&p).filter(|(v, _)| v.is_finite()).map(|(v, q)| v * q).sum();
                x[*t] - e
            })
            .sum()
    };
    if samples.is_empty() || slope(0.0) <= 0.0 {
        return 0.0;
    }
    if slope(MAX_BETA) >= 0.0 {
        return MAX_BETA;
    }
    let (mut lo, mut hi) = (1e-6f64.ln(), MAX_BETA.ln());
    if slope(lo.exp()) <= 0.0 {
        return lo.exp();
    }
    for _ in 0..100 {
        let mid = 0.5 * (lo + hi);
        if slope(mid.exp()) > 0.0 {
            lo = mid;
        } else {
            hi = mid;
        }
    }
    (0.5 * (lo + hi)).exp()
}

/// How strongly each place's temperature is held to the common one, in held-out matches: as strongly
/// as this many matches pull it, so a place with few stays near the common value.
pub const PLACE_BETA_SHRINK: f64 = 4.0;

/// Per-place inverse temperatures of a softmax over per-place features (`P(p|x) ∝ exp(beta_p x_p)`),
/// by penalised maximum likelihood: the log-likelihood is concave in the vector of temperatures, and
/// a penalty `lambda / 2 sum (beta_p - beta0)^2` (lambda: [`PLACE_BETA_SHRINK`] times the curvature
/// one held-out match gives on average at `beta0`) keeps each near the common `beta0`. Diagonal Newton steps, halved
/// until the objective rises, 100 at most; temperatures stay in `[0, MAX_BETA]`.
pub fn fit_place_temperatures(places: usize, samples: &[(usize, Vec<f64>)], beta0: f64) -> Vec<f64> {
    let usable: Vec<&(usize, Vec<f64>)> = samples
        .iter()
        .filter(|(t, x)| *t < places && x.len() == places && x.iter().all(|v| v.is_finite()))
        .collect();
    let mut beta = vec![beta0; places];
    if usable.is_empty() {
        return beta;
    }
    let probs = |b: &[f64], x: &[f64]| -> Vec<f64> {
        let f: Vec<f64> = x.iter().zip(b).map(|(v, b)| v * b).collect();
        softmax(&f, 1.0)
    };
    let grad_hess = |b: &[f64]| -> (Vec<f64>, Vec<f64>) {
        let (mut g, mut h) = (vec![0.0; places], vec![0.0; places]);
        for (t, x) in &usable {
            let p = probs(b, x);
            for q in 0..places {
                g[q] += x[q] * (f64::from(u8::from(q == *t)) - p[q]);
                h[q] += x[q] * x[q] * p[q] * (1.0 - p[q]);
            }
        }
        (g, h)
    };
    let lambda = PLACE_BETA_SHRINK * grad_hess(&beta).1.iter().sum::<f64>() / usable.len() as f64 + 1e-9;
    let objective = |b: &[f64]| -> f64 {
        let ll: f64 = usable.iter().map(|(t, x)| probs(b, x)[*t].max(f64::MIN_POSITIVE).ln()).sum();
        ll - lambda / 2.0 * b.iter().map(|v| (v - beta0).powi(2)).sum::<f64>()
    };
    let mut current = objective(&beta);
    for _ in 0..100 {
        let (g, h) = grad_hess(&beta);
        let step: Vec<f64> =
            (0..places).map(|q| (g[q] - lambda * (beta[q] - beta0)) / (h[q] + lambda)).collect();
        let mut scale = 1.0;
        let mut improved = false;
        for _ in 0..20 {
            let next: Vec<f64> =
                beta.iter().zip(&step).map(|(b, s)| (b + scale * s).clamp(0.0, MAX_BETA)).collect();
            let value = objective(&next);
            if value > current {
                improved = value - current > 1e-9;
                beta = next;
                current = value;
                break;
            }
            scale /= 2.0;
        }
        if !improved {
            break;
        }
    }
    beta
}

impl Calibration {
    /// Fits a calibration from held-out matches of `places` places (see the module docs): each
    /// place's feature is modelled as normal, with a mean of its own when the place is the truth
    /// (shrunk toward the mean over all places by [`SHRINK_SAMPLES`]) and another when it is not,
    /// and one pooled spread; a place's log likelihood ratio is linear in its feature; one inverse
    /// temperature over those ratios is then fitted by maximum likelihood.
    pub fn fit(places: usize, held_out: &[HeldOut]) -> Result<Self> {
        if places == 0 {
            return Err(invalid("places", 0, "a calibration needs at least one place"));
        }
        for h in held_out {
            if h.truth >= places || h.scores.len() != places {
                return Err(invalid(
                    "held-out match",
                    h.truth,
                    format!("needs a place below {places} and {places} scores, found {}", h.scores.len()),
                ));
            }
        }
        let xs: Vec<(usize, Vec<f64>)> = held_out.iter().map(|h| (h.truth, features(&h.scores))).collect();
        let (mut pos, mut neg) = (vec![(0.0, 0usize); places], vec![(0.0, 0usize); places]);
        for (t, x) in &xs {
            for (p, &v) in x.iter().enumerate() {
                let acc = if p == *t { &mut pos[p] } else { &mut neg[p] };
                acc.0 += v;
                acc.1 += 1;
            }
        }
        let mean = |v: &[(f64, usize)], default: f64| {
            let (s, n) = v.iter().fold((0.0, 0usize), |a, b| (a.0 + b.0, a.1 + b.1));
            if n > 0 {
                s / n as f64
            } else {
                default
            }
        };
        let (all_pos, all_neg) = (mean(&pos, 1.0), mean(&neg, 0.0));
        let shrunk = |acc: &(f64, usize), prior: f64| {
            (acc.0 + SHRINK_SAMPLES * prior) / (acc.1 as f64 + SHRINK_SAMPLES)
        };
        let true_mean: Vec<f64> = pos.iter().map(|a| shrunk(a, all_pos)).collect();
        let false_mean: Vec<f64> = neg.iter().map(|a| shrunk(a, all_neg)).collect();
        let (mut ss, mut n) = (0.0, 0usize);
        for (t, x) in &xs {
            for (p, &v) in x.iter().enumerate() {
                let m = if p == *t { true_mean[p] } else { false_mean[p] };
                ss += (v - m).powi(2);
                n += 1;
            }
        }
        let sigma = (ss / n.max(1) as f64).sqrt().max(MIN_SIGMA);
        let cal = Self {
            true_mean,
            false_mean,
            sigma,
            beta: 1.0,
            place_beta: vec![1.0; places],
            samples: held_out.len(),
        };
        let samples: Vec<(usize, Vec<f64>)> =
            held_out.iter().map(|h| (h.truth, cal.features(&h.scores))).collect();
        let beta = fit_inverse_temperature(&samples);
        let place_beta = fit_place_temperatures(places, &samples, beta);
        Ok(Self { beta, place_beta, ..cal })
    }

    /// Each place's log likelihood ratio of being the truth, from its query-relative support (see
    /// [`features`]): `((m1 - m0) x - (m1^2 - m0^2) / 2) / sigma^2` with the place's true and false
    /// means `m1`, `m0`.
    pub fn features(&self, scores: &[f64]) -> Vec<f64> {
        let s2 = self.sigma * self.sigma;
        features(scores)
            .iter()
            .zip(self.true_mean.iter().zip(&self.false_mean))
            .map(|(x, (m1, m0))| ((m1 - m0) * x - (m1 * m1 - m0 * m0) / 2.0) / s2)
            .collect()
    }

    /// `P(place | scores)` under a uniform prior, which is the observation likelihood up to a constant.
    /// A query no place supports (no positive score: a grid with no evidence, say) carries no evidence:
    /// every place alike.
    pub fn likelihood(&self, scores: &[f64]) -> Vec<f64> {
        if !scores.iter().any(|&s| s > 0.0 && s.is_finite()) {
            return vec![1.0 / self.true_mean.len().max(1) as f64; self.true_mean.len()];
        }
        let f: Vec<f64> = self.features(scores).iter().zip(&self.place_beta).map(|(x, b)| x * b).collect();
        softmax(&f, 1.0)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::{Rng, SeedableRng};
    use rand_chacha::ChaCha8Rng;

    fn close(a: &[f64], b: &[f64]) -> bool {
        a.len() == b.len() && a.iter().zip(b).all(|(x, y)| (x - y).abs() < 1e-9)
    }

    fn corridor() -> Transitions {
        // Rooms 0 - 1 - 2 along a corridor: 1 is the middle.
        match Transitions::new(3, &[(0, 1), (1, 2)], 0.2, 0.0) {
            Ok(t) => t,
            Err(e) => panic!("{e}"),
        }
    }

    #[test]
    fn transitions_follow_doors_and_sum_to_one() {
        let t = corridor();
        assert!(close(&t.matrix()[0], &[0.2, 0.8, 0.0]));
        assert!(close(&t.matrix()[1], &[0.4, 0.2, 0.4]));
        let leaky = Transitions::new(3, &[(0, 1), (1, 2)], 0.2, 0.3).unwrap_or_else(|e| panic!("{e}"));
        for row in leaky.matrix() {
            assert!((row.iter().sum::<f64>() - 1.0).abs() < 1e-12);
        }
        assert!((leaky.probability(0, 2) - 0.1).abs() < 1e-12);
        assert!(Transitions::new(2, &[(0, 2)], 0.1, 0.0).is_err());
        assert!(Transitions::new(2, &[(0, 1)], 1.5, 0.0).is_err());
    }

    #[test]
    fn forward_filter_gives_the_hand_computed_posterior() {
        // Hand computation, three-room corridor 0 - 1 - 2, stay 0.2:
        // step 1: L = (0.5, 0.3, 0.2) -> belief (0.5, 0.3, 0.2).
        // step 2: L = (0.2, 0.2, 0.6); predicted = belief * T
        //   to 0: 0.5*0.2 + 0.3*0.4 = 0.22; to 1: 0.5*0.8 + 0.3*0.2 + 0.2*0.8 = 0.62;
        //   to 2: 0.3*0.4 + 0.2*0.2 = 0.16;
        //   times L: 0.044, 0.124, 0.096; sum 0.264 -> (1/6, 31/66, 4/11).
        let mut f = PlaceFilter::new(corridor(), None);
        assert!(close(f.update(&Observation::new(vec![0.5, 0.3, 0.2])), &[0.5, 0.3, 0.2]));
        let b = f.update(&Observation::new(vec![0.2, 0.2, 0.6])).to_vec();
        assert!(close(&b, &[1.0 / 6.0, 31.0 / 66.0, 4.0 / 11.0]), "{b:?}");
    }

    #[test]
    fn the_stay_follows_the_distance_moved_and_the_room_scale() {
        // Corridor 0 - 1 - 2 with room scales 2, 4 and 8 m; stay 0.2 where the distance is not known.
        let t = corridor().with_room_scales(vec![2.0, 4.0, 8.0]).unwrap_or_else(|e| panic!("{e}"));
        // Moved 2 m: stay e^-1 in room 0, e^-0.5 in 1, e^-0.25 in 2.
        let m = t.matrix_after(Some(2.0));
        let (a, b, c) = ((-1.0f64).exp(), (-0.5f64).exp(), (-0.25f64).exp());
        assert!(close(&m[0], &[a, 1.0 - a, 0.0]), "{:?}", m[0]);
        assert!(close(&m[1], &[(1.0 - b) / 2.0, b, (1.0 - b) / 2.0]), "{:?}", m[1]);
        assert!(close(&m[2], &[0.0, 1.0 - c, c]), "{:?}", m[2]);
        assert!(close(&t.matrix_after(None)[0], &[0.2, 0.8, 0.0]));
        assert!(close(&t.matrix_after(Some(0.0))[1], &[0.0, 1.0, 0.0]));
        // The filter takes the distance from the odometry of consecutive steps: 3-4-5, 5 m.
        // Step 2 from belief (0.5, 0.3, 0.2) with stays e^-2.5 (room 0), e^-1.25 (1), e^-0.625 (2).
        let mut f = PlaceFilter::new(t.clone(), None);
        let obs = |l: Vec<f64>, at: [f64; 2]| Observation { odometry_m: Some(at), ..Observation::new(l) };
        f.update(&obs(vec![0.5, 0.3, 0.2], [0.0, 0.0]));
        let got = f.update(&obs(vec![0.2, 0.2, 0.6], [3.0, 4.0])).to_vec();
        let m = t.matrix_after(Some(5.0));
        let belief = [0.5, 0.3, 0.2];
        let l2 = [0.2, 0.2, 0.6];
        let mut want: Vec<f64> =
            (0..3).map(|j| l2[j] * (0..3).map(|i| belief[i] * m[i][j]).sum::<f64>()).collect();
        let sum: f64 = want.iter().sum();
        want.iter_mut().for_each(|v| *v /= sum);
        assert!((m[0][0] - (-2.5f64).exp()).abs() < 1e-12 && (m[2][2] - (-0.625f64).exp()).abs() < 1e-12);
        assert!(close(&got, &want), "{got:?} {want:?}");
        // Scales: a square room of 16 m^2 is crossed in pi m on average; a place without grids gets
        // the median of the others'; bad scales are refused.
        assert!((room_scale_m(16.0) - std::f64::consts::PI).abs() < 1e-12);
        let s = room_scales_m(3, [(0, 16.0), (0, 4.0), (0, 100.0), (2, 64.0)]).unwrap_or_default();
        assert!(close(&s, &[room_scale_m(16.0), room_scale_m(64.0), room_scale_m(64.0)]), "{s:?}");
        assert!(room_scales_m(2, []).is_none());
        assert!(corridor().with_room_scales(vec![1.0, 0.0, 1.0]).is_err());
        assert!(corridor().with_room_scales(vec![1.0]).is_err());
    }

    #[test]
    fn smoothing_gives_the_hand_computed_posterior() {
        // Same two steps. The first step smoothed: alpha_1 (0.5, 0.3, 0.2) times
        // beta_1(i) = sum_j T(i,j) L_2(j): (0.2*0.2 + 0.8*0.2, 0.4*0.2 + 0.2*0.2 + 0.4*0.6, 0.8*0.2 + 0.2*0.6)
        //        = (0.2, 0.36, 0.28) -> (0.1, 0.108, 0.056) / 0.264.
        let obs = [Observation::new(vec![0.5, 0.3, 0.2]), Observation::new(vec![0.2, 0.2, 0.6])];
        let s = smooth(&corridor(), None, &obs);
        assert!(close(&s[0], &[0.1 / 0.264, 0.108 / 0.264, 0.056 / 0.264]), "{:?}", s[0]);
        assert!(close(&s[1], &[1.0 / 6.0, 31.0 / 66.0, 4.0 / 11.0]), "{:?}", s[1]);
        // The last step's smoothed posterior is the filter's.
        let mut f = PlaceFilter::new(corridor(), None);
        obs.iter().for_each(|o| {
            f.update(o);
        });
        assert!(close(&s[1], f.belief()));
    }

    #[test]
    fn odometry_tells_identical_rooms_apart() {
        // Corridor 0 at x = 0; room 1 at x = -5, room 2 at x = +5, identical to the sensor.
        let t = Transitions::new(3, &[(0, 1), (0, 2)], 0.0, 0.0).unwrap_or_else(|e| panic!("{e}"));
        let at = |x: f64| vec![[x, 0.0]];
        let first = Observation {
            likelihood: vec![0.98, 0.01, 0.01],
            position_by_place: Some(vec![at(0.0), at(-5.0), at(5.0)]),
            odometry_m: Some([10.0, 10.0]),
        };
        let second = Observation {
            likelihood: vec![0.02, 0.49, 0.49],
            position_by_place: Some(vec![at(0.0), at(-5.0), at(5.0)]),
            odometry_m: Some([15.0, 10.0]), // the robot went 5 m east
        };
        let mut plain = PlaceFilter::new(t.clone(), None);
        plain.update(&first);
        let b = plain.update(&second).to_vec();
        assert!((b[1] - b[2]).abs() < 1e-12);
        let mut odo = PlaceFilter::new(t, Some(OdometryModel::default()));
        odo.update(&first);
        let b = odo.update(&second).to_vec();
        assert!(b[2] > 0.95, "{b:?}");
    }

    #[test]
    fn calibration_recovers_a_known_temperature() {
        let mut rng = ChaCha8Rng::seed_from_u64(5);
        for beta in [0.5, 2.0, 8.0] {
            let samples: Vec<(usize, Vec<f64>)> = (0..4000)
                .map(|_| {
                    let x: Vec<f64> = (0..5).map(|_| rng.random::<f64>()).collect();
                    let p = softmax(&x, beta);
                    let u: f64 = rng.random();
                    let mut acc = 0.0;
                    let truth = p.iter().position(|q| {
                        acc += q;
                        u < acc
                    });
                    (truth.unwrap_or(4), x)
                })
                .collect();
            let fitted = fit_inverse_temperature(&samples);
            assert!((fitted - beta).abs() < 0.15 * beta + 0.2, "beta {beta}: fitted {fitted}");
        }
        // Two places with temperatures of their own: the joint fit finds them apart.
        let samples: Vec<(usize, Vec<f64>)> = (0..6000)
            .map(|_| {
                let x: Vec<f64> = (0..4).map(|_| rng.random::<f64>()).collect();
                let f: Vec<f64> = x.iter().zip([1.0, 1.0, 6.0, 6.0]).map(|(v, b)| v * b).collect();
                let p = softmax(&f, 1.0);
                let u: f64 = rng.random();
                let mut acc = 0.0;
                let truth = p.iter().position(|q| {
                    acc += q;
                    u < acc
                });
                (truth.unwrap_or(3), x)
            })
            .collect();
        let b = fit_place_temperatures(4, &samples, fit_inverse_temperature(&samples));
        assert!(b[0] < 2.5 && b[1] < 2.5 && b[2] > 4.0 && b[3] > 4.0, "{b:?}");
        // Separable data: the largest temperature; uninformative data: 0.
        assert_eq!(fit_inverse_temperature(&[(0, vec![1.0, 0.0])]), MAX_BETA);
        assert_eq!(fit_inverse_temperature(&[(1, vec![1.0, 0.0])]), 0.0);
    }

    #[test]
    fn calibration_features_are_relative_to_the_best_place() {
        assert!(close(&features(&[10.0, 5.0, -3.0]), &[1.0, 0.5, 0.0]));
        assert!(close(&features(&[-1.0, f64::NEG_INFINITY]), &[0.0, 0.0]));
        // Two places; place 1 is hard: its true matches reach only half the best.
        let held = vec![
            HeldOut { truth: 0, scores: vec![10.0, 8.0] },
            HeldOut { truth: 0, scores: vec![10.0, 6.0] },
            HeldOut { truth: 1, scores: vec![10.0, 5.0] },
            HeldOut { truth: 1, scores: vec![10.0, 10.0] },
        ];
        let c = Calibration::fit(2, &held).unwrap_or_else(|e| panic!("{e}"));
        // Means by hand: all true features (1, 1, 0.5, 1) average 0.875, all false (0.8, 0.6, 1, 1)
        // 0.85; place 0 true (1 + 1 + 2 * 0.875) / 4, place 1 true (0.5 + 1 + 1.75) / 4; place 0
        // false (1 + 1 + 1.7) / 4, place 1 false (0.8 + 0.6 + 1.7) / 4.
        assert!(close(&c.true_mean, &[0.9375, 0.8125]), "{:?}", c.true_mean);
        assert!(close(&c.false_mean, &[0.925, 0.775]), "{:?}", c.false_mean);
        assert!(c.sigma > MIN_SIGMA && c.beta >= 0.0);
        // A feature at a place's true mean is more likely true than one at its false mean.
        let f = |x: f64, p: usize| {
            let mut s = vec![0.0, 0.0];
            s[p] = x;
            s[1 - p] = 1.0;
            c.features(&s)[p]
        };
        assert!(f(0.8125, 1) > f(0.775, 1));
        assert!(Calibration::fit(2, &[HeldOut { truth: 2, scores: vec![1.0, 1.0] }]).is_err());
    }

    #[test]
    fn paper_step_with_a_known_previous_place_rules_out_unreachable_places() {
        let trans = corridor().matrix();
        let r = paper_markov_step(&[0.3, 0.3, 0.4], &[1.0, 0.0, 0.0], &trans);
        assert!(r[2] < 1e-12, "{r:?}");
        assert!((r.iter().sum::<f64>() - 1.0).abs() < 1e-9);
    }

    #[test]
    fn a_query_without_evidence_carries_none_into_the_filter() {
        // Three places whose true matches score clearly above the others.
        let held: Vec<HeldOut> = (0..30)
            .map(|i| {
                let truth = i % 3;
                let scores =
                    (0..3).map(|p| if p == truth { 50.0 + i as f64 } else { 5.0 + (i % 7) as f64 }).collect();
                HeldOut { truth, scores }
            })
            .collect();
        let cal = Calibration::fit(3, &held).unwrap_or_else(|e| panic!("{e}"));
        let some = cal.likelihood(&[60.0, 4.0, 6.0]);
        assert!(some[0] > 0.9, "{some:?}");
        // A grid with no evidence scores 0 against everything; a query no place supports is no better.
        for none in [[0.0, 0.0, 0.0], [-3.0, -1.0, f64::NEG_INFINITY]] {
            assert_eq!(cal.likelihood(&none), vec![1.0 / 3.0; 3], "{none:?}");
        }
    }
}
