//! Place maps against the grid built from all their scans at once.

use evgrid::{build_grid, Clamp, EvidenceGrid, GridConfig};
use placelib::placemap::{PlaceMap, PlacedGrid};
use sensorlog::{Pose2, Scan};
use sonar_sim::{office, simulate_case, SensingStrategy, SimConfig};

/// Cells of 1/8 m: the offsets below are exact in binary, so a beam starting at a cell corner starts in
/// the same cell of both lattices.
const CELL_M: f64 = 0.125;

/// One case sensed from two positions 0.625 m east and 0.375 m north apart (whole cells), split into the
/// two positions' scans: the second half's grid starts at its own first scan.
fn halves(laser: bool) -> (Vec<Scan>, Vec<Scan>, [f64; 2]) {
    let turn = |x: f64, y: f64| (0..12).map(move |k| Pose2::new(x, y, (k as f64 * 30.0 + 7.0).to_radians()));
    let poses: Vec<Pose2> = turn(0.0, 0.0).chain(turn(0.625, 0.375)).collect();
    let mut sim = SimConfig { strategy: SensingStrategy::Custom { poses }, ..SimConfig::default() };
    if laser {
        sim.laser = Some(Default::default());
    }
    let world = office();
    let case = simulate_case(&world, world.place_index("a").unwrap_or(0), &sim, 11, 0)
        .unwrap_or_else(|e| panic!("{e}"));
    let (a, b) = case.scans.split_at(12);
    (a.to_vec(), b.to_vec(), [0.625, 0.375])
}

fn built(scans: &[Scan], clamp: Clamp) -> EvidenceGrid {
    build_grid(scans, &GridConfig { clamp, cell_size_m: CELL_M, ..GridConfig::default() })
        .unwrap_or_else(|e| panic!("{e}"))
}

fn check(laser: bool) {
    let (a, b, b_in_a) = halves(laser);
    let all: Vec<Scan> = a.iter().chain(&b).cloned().collect();
    // Without clamping, fusing is building from every scan at once.
    let (ga, gb) = (built(&a, Clamp::NONE), built(&b, Clamp::NONE));
    let fused = PlaceMap::fuse(&[PlacedGrid::new(&ga, [0.0; 2]), PlacedGrid::new(&gb, b_in_a)], &Clamp::NONE)
        .unwrap_or_else(|e| panic!("{e}"));
    let whole = built(&all, Clamp::NONE);
    assert_eq!(fused.grid().geometry().rows, whole.rows());
    assert_eq!(fused.grid().geometry().cols, whole.cols());
    for axis in 0..2 {
        assert!((fused.grid().origin_m()[axis] - whole.origin_m()[axis]).abs() < 1e-9);
    }
    let known = whole.log_odds_cells().iter().filter(|v| **v != 0.0).count();
    assert!(known > 500, "too little sensed to compare: {known} cells");
    for (i, (f, w)) in fused.grid().log_odds_cells().iter().zip(whole.log_odds_cells()).enumerate() {
        assert!((f - w).abs() < 1e-4, "cell {i}: fused {f}, all at once {w}");
    }
    // Clamped as the grids are: equal wherever neither half reached the bounds.
    let clamp = Clamp::default();
    let (ca, cb) = (built(&a, clamp), built(&b, clamp));
    let fused = PlaceMap::fuse(&[PlacedGrid::new(&ca, [0.0; 2]), PlacedGrid::new(&cb, b_in_a)], &clamp)
        .unwrap_or_else(|e| panic!("{e}"));
    let whole = built(&all, clamp);
    let shifts = fused.shifts_cells().to_vec();
    let at = |g: &EvidenceGrid, s: [i64; 2], r: usize, c: usize| -> Option<f32> {
        let (rr, cc) = (r as i64 - s[1], c as i64 - s[0]);
        (rr >= 0 && cc >= 0 && (rr as usize) < g.rows() && (cc as usize) < g.cols())
            .then(|| g.log_odds(rr as usize, cc as usize).0)
    };
    let mut compared = 0;
    for r in 0..whole.rows() {
        for c in 0..whole.cols() {
            let unclamped = [
                (at(&ga, shifts[0], r, c), at(&ca, shifts[0], r, c)),
                (at(&gb, shifts[1], r, c), at(&cb, shifts[1], r, c)),
            ];
            if unclamped.iter().all(|(raw, kept)| raw == kept) {
                let (f, w) = (fused.grid().log_odds(r, c).0, whole.log_odds(r, c).0);
                assert!((f - w).abs() < 1e-4, "cell ({r}, {c}): fused {f}, all at once {w}");
                compared += 1;
            }
            let n = usize::from(at(&ca, shifts[0], r, c).is_some_and(|v| v != 0.0))
                + usize::from(at(&cb, shifts[1], r, c).is_some_and(|v| v != 0.0));
            assert_eq!(fused.counts()[r * whole.cols() + c] as usize, n);
        }
    }
    assert!(compared > 500, "{compared} cells compared");
    assert!(fused.grid().log_odds_cells().iter().all(|v| (clamp.min..=clamp.max).contains(v)));
}

#[test]
fn fusing_two_views_is_building_from_all_their_scans_sonar() {
    check(false);
}

#[test]
fn fusing_two_views_is_building_from_all_their_scans_laser() {
    check(true);
}
