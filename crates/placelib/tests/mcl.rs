//! The particle filter on hand-made rooms: two identical rooms told apart by the odometry alone, the pose
//! it converges to, and a kidnapped robot found again.

use evgrid::{EvidenceGrid, GridGeometry};
use placelib::mcl::{Mcl, MclConfig, SessionMap};

/// A `w` x `h` metre room seen whole from its middle: walls one cell thick around free floor, with a
/// 0.4 m door in the middle of its east wall; the grid's frame origin at the room's centre.
fn room(w: f64, h: f64) -> EvidenceGrid {
    let cell = 0.1;
    let (cols, rows) = ((w / cell).round() as usize + 2, (h / cell).round() as usize + 2);
    let mut p = vec![0.5; rows * cols];
    for r in 0..rows {
        for c in 0..cols {
            let wall = r == 0 || r == rows - 1 || c == 0 || c == cols - 1;
            let door = c == cols - 1 && (r as f64 - rows as f64 / 2.0).abs() < 2.0;
            p[r * cols + c] = if wall && !door { 0.9 } else { 0.2 };
        }
    }
    let origin = [-(cols as f64) * cell / 2.0, -(rows as f64) * cell / 2.0];
    EvidenceGrid::from_probabilities(GridGeometry { rows, cols, cell_size_m: cell, origin_m: origin }, &p)
        .unwrap_or_else(|e| panic!("{e}"))
}

fn filter(maps: Vec<SessionMap>) -> Mcl {
    Mcl::new(maps, MclConfig { particles: 400, ..MclConfig::default() }).unwrap_or_else(|e| panic!("{e}"))
}

#[test]
fn identical_rooms_are_told_apart_by_the_odometry_and_the_pose_converges() {
    // Rooms 0 and 1 are the same 3 x 3 m box, 10 m apart along the session's x axis.
    let view = room(3.0, 3.0);
    let maps =
        vec![SessionMap::new(0, view.clone(), [0.0, 0.0]), SessionMap::new(1, view.clone(), [10.0, 0.0])];
    let mut mcl = filter(maps);
    // In one of them, seen whole: either, alike.
    let e = mcl.update(&view, Some([0.0, 0.0])).unwrap_or_else(|e| panic!("{e}"));
    assert!((e.place_probabilities[0] - 0.5).abs() < 0.15, "{:?}", e.place_probabilities);
    // 10 m east by odometry, the same view: only the robot that started in room 0 is now in a room.
    let e = mcl.update(&view, Some([10.0, 0.0])).unwrap_or_else(|e| panic!("{e}"));
    assert_eq!(e.place, 1);
    assert!(e.place_probabilities[1] > 0.9, "{:?}", e.place_probabilities);
    // The pose by hand: the query's origin (the room's centre) at room 1's map origin, (10, 0).
    assert!((e.position_m[0] - 10.0).abs() < 0.1 && e.position_m[1].abs() < 0.1, "{:?}", e.position_m);
    // The spread is where the motion put the particles, narrowed by their weights: below the 2-D RMS
    // of the odometry's noise over 10 m, sqrt(2) * sqrt((0.05 + 0.05 * 10)^2 + (10 * 2 deg)^2) = 0.92 m.
    assert!(e.tracked && e.spread_m > 0.05 && e.spread_m < 0.92, "spread {}", e.spread_m);
    // Same seed, same particles.
    let mut again = filter(mcl.maps().to_vec());
    again.update(&view, Some([0.0, 0.0])).unwrap_or_else(|e| panic!("{e}"));
    let e2 = again.update(&view, Some([10.0, 0.0])).unwrap_or_else(|e| panic!("{e}"));
    assert_eq!(e, e2);
    assert_eq!(mcl.particles(), again.particles());
}

#[test]
fn a_kidnapped_robot_is_found_again() {
    // Rooms 0 and 1 the same 3 x 3 m box 10 m apart; room 2 a 5 x 2 m room elsewhere.
    let (square, long) = (room(3.0, 3.0), room(5.0, 2.0));
    let maps = vec![
        SessionMap::new(0, square.clone(), [0.0, 0.0]),
        SessionMap::new(1, square.clone(), [10.0, 0.0]),
        SessionMap::new(2, long.clone(), [0.0, 20.0]),
    ];
    let mut mcl = filter(maps);
    for odo in [[0.0, 0.0], [0.2, 0.0]] {
        let e = mcl.update(&long, Some(odo)).unwrap_or_else(|e| panic!("{e}"));
        assert_eq!(e.place, 2, "{:?}", e.place_probabilities);
        assert!(e.place_probabilities[2] > 0.95);
    }
    // Carried into room 0 without the odometry knowing: it sees the square room.
    let e = mcl.update(&square, Some([0.2, 0.0])).unwrap_or_else(|e| panic!("{e}"));
    // One step later most of the belief is on the two square rooms (either, alike: they are twins).
    assert!(e.place_probabilities[2] < 0.2, "still in the long room: {:?}", e.place_probabilities);
    assert!(e.place_probabilities[0] > 0.3 && e.place_probabilities[1] > 0.3, "{:?}", e.place_probabilities);
    // 10 m east: the twin it was in is told apart, and the pose is the hand-computed one.
    let e = mcl.update(&square, Some([10.2, 0.0])).unwrap_or_else(|e| panic!("{e}"));
    assert_eq!(e.place, 1, "{:?}", e.place_probabilities);
    assert!(e.place_probabilities[1] > 0.9, "{:?}", e.place_probabilities);
    assert!((e.position_m[0] - 10.0).abs() < 0.15 && e.position_m[1].abs() < 0.15, "{:?}", e.position_m);
}

#[test]
fn bad_settings_are_refused() {
    let view = room(3.0, 3.0);
    assert!(Mcl::new(Vec::new(), MclConfig::default()).is_err());
    for cfg in [
        MclConfig { particles: 0, ..MclConfig::default() },
        MclConfig { global_share: 1.5, ..MclConfig::default() },
        MclConfig { beta: f64::NAN, ..MclConfig::default() },
    ] {
        assert!(Mcl::new(vec![SessionMap::new(0, view.clone(), [0.0; 2])], cfg).is_err(), "{cfg:?}");
    }
    let coarse = EvidenceGrid::from_probabilities(
        GridGeometry { rows: 2, cols: 2, cell_size_m: 0.2, origin_m: [0.0; 2] },
        &[0.9, 0.2, 0.2, 0.9],
    )
    .unwrap_or_else(|e| panic!("{e}"));
    let mut mcl = filter(vec![SessionMap::new(0, view.clone(), [0.0; 2])]);
    assert!(mcl.update(&coarse, None).is_err());
    // Odometry off the planet or not a number: refused, not a particle at 10^300 m.
    for odometry in [[1e300, 0.0], [0.0, f64::NAN], [f64::INFINITY, 0.0]] {
        assert!(mcl.update(&view, Some(odometry)).is_err(), "{odometry:?}");
    }
    assert!(mcl.update(&view, Some([3.0, 4.0])).is_ok());
    // A map whose frame lies off the planet.
    assert!(Mcl::new(vec![SessionMap::new(0, view, [1e12, 0.0])], MclConfig::default()).is_err());
}
