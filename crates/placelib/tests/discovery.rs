//! Discovery along a route on hand-made rooms: two identical rooms are one place to the sensor and two
//! to the odometry.

use evgrid::{EvidenceGrid, GridGeometry};
use placelib::discovery::{
    adjusted_rand_index, discover, discover_route, discovery_samples, DiscoveryConfig, Route,
};
use placelib::filter::OdometryModel;
use placelib::openset::{Evidence, OpenSet, OpenSetSample};
use placelib::{score_matrix, RecognizeConfig};

/// A `w` x `h` metre room seen whole by a robot standing `at_m` from its centre: walls one cell thick
/// around free floor, the grid's frame origin at the robot.
fn view(w: f64, h: f64, at_m: [f64; 2]) -> EvidenceGrid {
    let cell = 0.1;
    let (cols, rows) = ((w / cell).round() as usize + 2, (h / cell).round() as usize + 2);
    let mut p = vec![0.5; rows * cols];
    for r in 0..rows {
        for c in 0..cols {
            let wall = r == 0 || r == rows - 1 || c == 0 || c == cols - 1;
            p[r * cols + c] = if wall { 0.9 } else { 0.2 };
        }
    }
    let origin = [-(cols as f64) * cell / 2.0 - at_m[0], -(rows as f64) * cell / 2.0 - at_m[1]];
    EvidenceGrid::from_probabilities(GridGeometry { rows, cols, cell_size_m: cell, origin_m: origin }, &p)
        .unwrap_or_else(|e| panic!("{e}"))
}

/// A model that calls similarities near 0.8 known and near 0.3 new.
fn model() -> OpenSet {
    let s = |x: f64, unknown| OpenSetSample {
        features: Evidence { similarity: x, runner_up: 0.0, support: x }.features(),
        unknown,
    };
    let samples: Vec<OpenSetSample> =
        (0..10).flat_map(|k| [s(0.7 + 0.02 * k as f64, false), s(0.2 + 0.02 * k as f64, true)]).collect();
    OpenSet::fit(&discovery_samples(&samples), 0.5).unwrap_or_else(|e| panic!("{e}"))
}

#[test]
fn identical_rooms_are_two_places_only_with_the_odometry() {
    // Rooms 0 and 1: the same 3 x 3 m box, centres at (0, 0) and (10, 0); room 2 a 7 x 1 m hall at (0, 8).
    let rooms = [(3.0, 3.0, [0.0, 0.0]), (3.0, 3.0, [10.0, 0.0]), (7.0, 1.0, [0.0, 8.0])];
    // The tour, and where in the room the robot stood at each stop (cell multiples: registration is exact).
    let truth = [0, 2, 1, 0, 2, 1, 1, 0];
    let in_room_m =
        [[0.0, 0.0], [0.5, 0.0], [-0.3, 0.2], [0.4, -0.3], [-1.0, 0.1], [0.2, 0.5], [0.0, -0.4], [-0.5, 0.5]];
    let grids: Vec<EvidenceGrid> =
        truth.iter().zip(&in_room_m).map(|(&r, at)| view(rooms[r].0, rooms[r].1, *at)).collect();
    let m = score_matrix(
        &grids,
        &truth,
        &["a".into(), "b".into(), "c".into()],
        None,
        &RecognizeConfig::default(),
        &|| {},
    )
    .unwrap_or_else(|e| panic!("{e}"));
    // Registration puts each twin's grid where the other's would be: the offsets are within the room.
    for i in 0..truth.len() {
        for j in 0..truth.len() {
            if rooms[truth[i]].0 == rooms[truth[j]].0 {
                let o = m.offsets_m[i * m.n + j];
                let want = [in_room_m[i][0] - in_room_m[j][0], in_room_m[i][1] - in_room_m[j][1]];
                assert!((o[0] - want[0]).abs() < 0.06 && (o[1] - want[1]).abs() < 0.06, "{i} in {j}: {o:?}");
            }
        }
    }
    let score = |i: usize, j: usize| m.score(i, j);
    let cfg = DiscoveryConfig::default();
    // The sensor alone: the twins are one place.
    let blind = discover(truth.len(), score, &model(), &cfg).unwrap_or_else(|e| panic!("{e}"));
    assert_eq!(blind.places, 2, "{:?}", blind.assignment);
    assert!(adjusted_rand_index(&truth, &blind.assignment) < 0.5);
    // With the odometry (true positions drifted by a few centimetres a stop): three places, right.
    let odometry_m: Vec<[f64; 2]> = truth
        .iter()
        .zip(&in_room_m)
        .enumerate()
        .map(|(t, (&r, at))| {
            let drift = 0.03 * t as f64;
            [rooms[r].2[0] + at[0] + drift, rooms[r].2[1] + at[1] - drift]
        })
        .collect();
    let route =
        Route { odometry_m: &odometry_m, travelled_m: &[], extents_m: &[], model: OdometryModel::default() };
    let offset = |i: usize, j: usize| m.offsets_m[i * m.n + j];
    let d =
        discover_route(truth.len(), score, offset, &route, &model(), &cfg).unwrap_or_else(|e| panic!("{e}"));
    assert_eq!(d.assignment, vec![0, 1, 2, 0, 1, 2, 2, 0]);
    // Online: each room called new on its first visit only.
    let new: Vec<bool> = d.p_unknown.iter().map(|&p| p > cfg.threshold).collect();
    assert_eq!(new, vec![true, true, true, false, false, false, false, false], "{:?}", d.p_unknown);
    // The same inputs, the same places.
    let again =
        discover_route(truth.len(), score, offset, &route, &model(), &cfg).unwrap_or_else(|e| panic!("{e}"));
    assert_eq!(d, again);
}

#[test]
fn a_route_of_the_wrong_length_or_not_finite_is_refused() {
    let score = |i: usize, j: usize| if i == j { 1.0 } else { 0.5 };
    let offset = |_: usize, _: usize| [0.0, 0.0];
    let short = [[0.0, 0.0]];
    let route =
        Route { odometry_m: &short, travelled_m: &[], extents_m: &[], model: OdometryModel::default() };
    let e = discover_route(2, score, offset, &route, &model(), &DiscoveryConfig::default());
    assert!(e.is_err_and(|e| e.to_string().contains("one per grid")));
    let nan = [[0.0, 0.0], [f64::NAN, 0.0]];
    let route = Route { odometry_m: &nan, travelled_m: &[], extents_m: &[], model: OdometryModel::default() };
    let e = discover_route(2, score, offset, &route, &model(), &DiscoveryConfig::default());
    assert!(e.is_err_and(|e| e.to_string().contains("not finite")));
}
