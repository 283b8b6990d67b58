//! Discovery along a route: the robot's odometry says where each grid was sensed, so two grids can be
//! one place only where their registration puts them where the route does.
//!
//! # The gate
//!
//! Grid `q` registered against grid `j` says where `q`'s origin lies in `j`'s frame (both compass
//! frames: the offset is the displacement between the two start positions *if* they are one place).
//! The route says the same displacement twice:
//! - by the raw odometry between them, whose error per axis has the variance of every step between
//!   them summed (each step's from [`OdometryModel`] over the distance travelled, [`Route::travelled_m`]:
//!   `sigma_fixed + sigma_per_m * d`, and the heading drift's `d * sigma_heading` sideways, taken in
//!   both axes);
//! - by the *corrected* positions: each grid's position dead-reckoned from the one before, and, when it
//!   joins a place, fused (inverse-variance, per axis) with where its registration against the place's
//!   best matching grid puts it. A revisit closes the loop: the drift since the last one is measured
//!   away, so a room seen again after a long walk is still found where it was.
//!
//! A wrong join corrects a position to the wrong room and misleads the corrected positions after it,
//! never the raw odometry; so each pair is weighed by whichever of the two agrees better. The residual
//! between the registration's displacement and the route's, with its variance plus the registration's
//! own (`sigma_localisation_m`), weighs the pair:
//! - *one place*: the registration found the room ([`REGISTRATION_INLIER`] of the time) and the
//!   residual is Gaussian with that variance, or it slid and the residual is anywhere;
//! - *two places*: the registration's displacement has nothing to do with the route's, and the residual
//!   is anywhere the registration could have put it: uniform over the shifts at which the two grids
//!   overlap, `A = (w_q + w_j)(h_q + h_j)` ([`Route::extents_m`]; without them, the bounding box of the
//!   route's odometry, at least 1 m^2). (Blurring `A` by the route's own error, as a residual between
//!   two places strictly is, made discovery join neighbouring rooms whose grids register where they
//!   lie: between two places the residual is not uniform, neighbours line up.)
//!
//! Their ratio, `REGISTRATION_INLIER * A * N(r) + (1 - REGISTRATION_INLIER)`, averaged over the place's
//! grids (`q` lies where one of them says), multiplies the odds the open-set model gives the place
//! from the similarities: a place whose grids lie where the route says is known even when the sensor
//! doubts it, and a twin room across the corridor, whose grids match as well but lie somewhere else,
//! is not. The pair is
//! *consistent* when the residual lies inside the 99% ellipse of that Gaussian ([`ROUTE_GATE_CHI2`]):
//! a place is a candidate for a grid only when one of its grids is consistent with it (however alike
//! they look, a room whose every view lies somewhere else is another room), and only a consistent grid
//! anchors a join.

use crate::filter::OdometryModel;

/// The share of registrations between two grids of one room that put them where they were, within the
/// gate: measured on the simulated shared plans with true poses, 0.67 to 0.95 (sonar lower, laser
/// higher); the rest slide along a wall.
pub const REGISTRATION_INLIER: f64 = 0.8;

/// The 99% quantile of the chi-squared distribution with two degrees of freedom: the gate on a 2-D
/// residual's squared Mahalanobis distance.
pub const ROUTE_GATE_CHI2: f64 = 9.21;

/// Where a route put its grids: each grid's position by odometry (metres, in the route's frame, in
/// the tour's order), and the odometry's error model.
#[derive(Debug, Clone, Copy)]
pub struct Route<'a> {
    /// Each grid's start position by odometry, metres.
    pub odometry_m: &'a [[f64; 2]],
    /// The distance the robot travelled to each grid from the one before, metres (the first's
    /// ignored): a detour through other rooms drifts more than the straight line between the two
    /// stops. Empty: the straight lines.
    pub travelled_m: &'a [f64],
    /// Each grid's width and height, metres: a registration against another place's grid lands
    /// anywhere the two overlap. Empty: anywhere the route went.
    pub extents_m: &'a [[f64; 2]],
    /// How far odometry and registrations may be off.
    pub model: OdometryModel,
}

/// What discovery asks of the route.
pub(super) trait Gate {
    /// Grid `t` arrives (after grid `t - 1`).
    fn arrive(&mut self, t: usize);
    /// Whether `q`'s registration against `j` lies where the route says.
    fn consistent(&self, q: usize, j: usize) -> bool;
    /// The natural log of how much likelier the route makes "`q` and `j` are one place" than "two".
    fn log_likelihood_ratio(&self, q: usize, j: usize) -> f64;
    /// `q` joined the place of `j`.
    fn join(&mut self, q: usize, j: usize);
}

/// Without a route every pair may be one place.
pub(super) struct NoRoute;

impl Gate for NoRoute {
    fn arrive(&mut self, _: usize) {}
    fn consistent(&self, _: usize, _: usize) -> bool {
        true
    }
    fn log_likelihood_ratio(&self, _: usize, _: usize) -> f64 {
        0.0
    }
    fn join(&mut self, _: usize, _: usize) {}
}

/// The route's gate: raw and corrected positions with their variances.
pub(super) struct RouteGate<'a, O: Fn(usize, usize) -> [f64; 2]> {
    raw_m: &'a [[f64; 2]],
    offset_m: O,
    /// `chain_m2[t]`: the odometry variance per axis summed over steps `1..=t`.
    chain_m2: Vec<f64>,
    at_m: Vec<[f64; 2]>,
    var_m2: Vec<f64>,
    loc_m2: f64,
    /// The area a residual between two places spreads over without grid extents, square metres.
    area_m2: f64,
    extents_m: &'a [[f64; 2]],
}

/// One odometry step's variance per axis over `distance_m` (the registration's not included).
fn step_variance_m2(model: &OdometryModel, distance_m: f64) -> f64 {
    let odo = model.sigma_fixed_m + model.sigma_per_m * distance_m;
    let turn = distance_m * model.sigma_heading_rad;
    odo * odo + turn * turn
}

impl<'a, O: Fn(usize, usize) -> [f64; 2]> RouteGate<'a, O> {
    pub(super) fn new(route: &Route<'a>, offset_m: O) -> Self {
        let raw = route.odometry_m;
        let mut chain_m2 = vec![0.0; raw.len()];
        for t in 1..raw.len() {
            let straight = (raw[t][0] - raw[t - 1][0]).hypot(raw[t][1] - raw[t - 1][1]);
            let d = route.travelled_m.get(t).map_or(straight, |&path| path.max(straight));
            chain_m2[t] = chain_m2[t - 1] + step_variance_m2(&route.model, d);
        }
        let span = |k: usize| {
            let (lo, hi) = raw
                .iter()
                .fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), p| (lo.min(p[k]), hi.max(p[k])));
            if hi > lo {
                hi - lo
            } else {
                0.0
            }
        };
        Self {
            area_m2: (span(0) * span(1)).max(1.0),
            extents_m: route.extents_m,
            raw_m: raw,
            offset_m,
            chain_m2,
            at_m: vec![[0.0; 2]; raw.len()],
            var_m2: vec![0.0; raw.len()],
            loc_m2: route.model.sigma_localisation_m.powi(2),
        }
    }

    /// The squared residuals between `q`'s registration against `j` and the route's displacement, and
    /// their variances per axis: by the raw odometry, and by the corrected positions.
    fn residuals(&self, q: usize, j: usize) -> [(f64, f64); 2] {
        let off = (self.offset_m)(q, j);
        let (a, b) = (q.min(j), q.max(j));
        let one = |from: [[f64; 2]; 2], var: f64| {
            let r = [from[0][0] - from[1][0] - off[0], from[0][1] - from[1][1] - off[1]];
            (r[0] * r[0] + r[1] * r[1], var + self.loc_m2)
        };
        [
            one([self.raw_m[q], self.raw_m[j]], self.chain_m2[b] - self.chain_m2[a]),
            one([self.at_m[q], self.at_m[j]], self.var_m2[q] + self.var_m2[j]),
        ]
    }

    /// The corrected positions so far (metres, the route's frame).
    #[cfg(test)]
    fn positions_m(&self) -> &[[f64; 2]] {
        &self.at_m
    }
}

impl<O: Fn(usize, usize) -> [f64; 2]> Gate for RouteGate<'_, O> {
    fn arrive(&mut self, t: usize) {
        if t == 0 {
            self.at_m[0] = self.raw_m[0];
            self.var_m2[0] = 0.0;
            return;
        }
        let d = [self.raw_m[t][0] - self.raw_m[t - 1][0], self.raw_m[t][1] - self.raw_m[t - 1][1]];
        self.at_m[t] = [self.at_m[t - 1][0] + d[0], self.at_m[t - 1][1] + d[1]];
        self.var_m2[t] = self.var_m2[t - 1] + (self.chain_m2[t] - self.chain_m2[t - 1]);
    }

    fn consistent(&self, q: usize, j: usize) -> bool {
        self.residuals(q, j)
            .iter()
            .any(|&(r2, var)| if var > 0.0 { r2 / var <= ROUTE_GATE_CHI2 } else { r2 == 0.0 })
    }

    fn log_likelihood_ratio(&self, q: usize, j: usize) -> f64 {
        let ratio = |&(r2, var): &(f64, f64)| {
            let var = f64::max(var, 1e-12);
            let density = (-r2 / (2.0 * var)).exp() / (2.0 * std::f64::consts::PI * var);
            // Two places: anywhere the registration could have shifted one grid over the other.
            let area_m2 = match (self.extents_m.get(q), self.extents_m.get(j)) {
                (Some(a), Some(b)) => (a[0] + b[0]) * (a[1] + b[1]),
                _ => self.area_m2,
            };
            REGISTRATION_INLIER * area_m2 * density + (1.0 - REGISTRATION_INLIER)
        };
        self.residuals(q, j).iter().map(ratio).fold(0.0, f64::max).ln()
    }

    fn join(&mut self, q: usize, j: usize) {
        let off = (self.offset_m)(q, j);
        let seen = [self.at_m[j][0] + off[0], self.at_m[j][1] + off[1]];
        let seen_var = self.var_m2[j] + self.loc_m2;
        let prior_var = self.var_m2[q];
        let total = prior_var + seen_var;
        if total <= 0.0 {
            return;
        }
        // Inverse-variance fusion of the dead-reckoned position and the registration's.
        let w = seen_var / total;
        for (at, seen) in self.at_m[q].iter_mut().zip(seen) {
            *at = w * *at + (1.0 - w) * seen;
        }
        self.var_m2[q] = prior_var * seen_var / total;
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn model() -> OdometryModel {
        OdometryModel {
            sigma_fixed_m: 0.1,
            sigma_per_m: 0.0,
            sigma_heading_rad: 0.0,
            sigma_localisation_m: 0.2,
            outlier: 0.01,
        }
    }

    /// The gate by hand: steps of variance 0.01, registration 0.04; three steps apart the raw chain
    /// has 0.03 + 0.04 = 0.07, so a residual of r passes when r^2 <= 9.21 * 0.07 = 0.6447.
    #[test]
    fn the_gate_is_the_chi_squared_ellipse_of_the_chain() {
        let odo = [[0.0, 0.0], [1.0, 0.0], [2.0, 0.0], [3.0, 0.0]];
        let route = Route { odometry_m: &odo, travelled_m: &[], extents_m: &[], model: model() };
        // Registration says 3 is at (3 + e, 0) from 0.
        for (e, pass) in [(0.80, true), (0.81, false), (-0.80, true)] {
            let mut g = RouteGate::new(
                &route,
                move |q: usize, j: usize| {
                    if (q, j) == (3, 0) {
                        [3.0 + e, 0.0]
                    } else {
                        [0.0, 0.0]
                    }
                },
            );
            for t in 0..4 {
                g.arrive(t);
            }
            assert_eq!(g.consistent(3, 0), pass, "e = {e}");
        }
    }

    /// A join fuses the dead-reckoned position with the registration's: prior variance 0.03 at
    /// (3, 0), the registration's 0 + 0.04 at (2.3, 0): weights 0.04/0.07 and 0.03/0.07.
    #[test]
    fn a_join_fuses_by_inverse_variance() {
        let odo = [[0.0, 0.0], [1.0, 0.0], [2.0, 0.0], [3.0, 0.0]];
        let route = Route { odometry_m: &odo, travelled_m: &[], extents_m: &[], model: model() };
        let mut g = RouteGate::new(&route, |_: usize, _: usize| [2.3, 0.0]);
        for t in 0..4 {
            g.arrive(t);
        }
        g.join(3, 0);
        let want = (0.04 * 3.0 + 0.03 * 2.3) / 0.07;
        assert!((g.positions_m()[3][0] - want).abs() < 1e-12, "{:?}", g.positions_m()[3]);
        assert!((g.var_m2[3] - 0.03 * 0.04 / 0.07).abs() < 1e-15);
    }

    /// The ratio by hand: one step of variance 0.01 and the registration's 0.04 give 0.05 per axis;
    /// grids of 2 x 3 m shift over A = (2 + 2)(3 + 3) = 24 m^2.
    #[test]
    fn the_likelihood_ratio_by_hand() {
        let odo = [[0.0, 0.0], [1.0, 0.0]];
        let extents = [[2.0, 3.0], [2.0, 3.0]];
        let route = Route { odometry_m: &odo, travelled_m: &[], extents_m: &extents, model: model() };
        for (dx, want) in [
            (1.0, 0.8 * 24.0 / (2.0 * std::f64::consts::PI * 0.05) + 0.2),
            (1.5, 0.8 * 24.0 * (-0.25f64 / 0.1).exp() / (2.0 * std::f64::consts::PI * 0.05) + 0.2),
        ] {
            let mut g = RouteGate::new(&route, move |_: usize, _: usize| [dx, 0.0]);
            g.arrive(0);
            g.arrive(1);
            let got = g.log_likelihood_ratio(1, 0).exp();
            assert!((got - want).abs() < 1e-9 * want, "offset {dx}: {got} against {want}");
        }
        // Without extents, the route's bounding box: 1 m x 0 m, at least 1 m^2.
        let bare = Route { extents_m: &[], ..route };
        let mut g = RouteGate::new(&bare, |_: usize, _: usize| [1.0, 0.0]);
        g.arrive(0);
        g.arrive(1);
        let want = 0.8 / (2.0 * std::f64::consts::PI * 0.05) + 0.2;
        assert!((g.log_likelihood_ratio(1, 0).exp() - want).abs() < 1e-9);
    }
}
