//! The honest ceiling of sensing alone, from the plan: each room's complete noise-free map registered
//! against every other room's. Rooms whose maps match each other's as well as their own (twins up to a
//! translation, the compass kept) cannot be told apart by any sensing alone; a group of `g` mutual
//! twins is right at best one time in `g`.
//!
//! A room's complete map: a noise-free 360-degree laser fired from a lattice of free positions inside
//! the room, fused into one evidence grid in the world's frame, and cut to the room (cells within
//! [`CeilingConfig::margin_m`] of it, so its walls stay and what the laser saw through its doors goes).

use crate::error::{invalid, Result};
use evgrid::{build_grid, EvidenceGrid, GridConfig};
use placelib::{score_matrix, RecognizeConfig, ScoreMatrix};
use rand::SeedableRng;
use rayon::prelude::*;
use sensorlog::{Pose2, Vec2};
use serde::{Deserialize, Serialize};
use sonar_sim::{fire_laser, LaserConfig, World};

/// How the rooms' complete maps are made and when two rooms are twins.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct CeilingConfig {
    /// Spacing of the sensing positions, metres (widened for large rooms so that a room has at most
    /// [`CeilingConfig::max_positions`]).
    pub spacing_m: f64,
    /// Most sensing positions a room.
    pub max_positions: usize,
    /// Clearance of a sensing position from every obstacle, metres.
    pub clearance_m: f64,
    /// Cells kept around the room, metres (its walls).
    pub margin_m: f64,
    /// Two rooms are twins when each one's map scores at least this share of its own self score against
    /// the other's (0.98: identical but for the cells a plan's pixels fall on; at 0.9 rooms that only
    /// look alike pair up, and the laser tells many of those apart, so a lower share is no bound).
    pub twin_share: f64,
}

impl Default for CeilingConfig {
    fn default() -> Self {
        Self { spacing_m: 0.5, max_positions: 300, clearance_m: 0.2, margin_m: 0.3, twin_share: 0.98 }
    }
}

/// The ceiling of one plan.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Ceiling {
    /// Rooms with a complete map (a free sensing position).
    pub rooms: usize,
    /// Each room's twins (other rooms), by room index; empty for a room without a map.
    pub twins: Vec<Vec<usize>>,
    /// Share of the mapped rooms with at least one twin.
    pub twin_share: f64,
    /// The best top-1 accuracy sensing alone could reach with every room equally often the query: the
    /// mean over mapped rooms of one over the size of its twin group.
    pub best_accuracy: f64,
    /// Each room's map against every other's: its share of its own self score, `[i][j]`.
    pub shares: Vec<Vec<f64>>,
    /// How the answer moves with the tolerance: `[twin share threshold, share of rooms with a twin,
    /// best accuracy]` at [`SENSITIVITY`]'s thresholds (near twins below the default).
    pub sensitivity: Vec<[f64; 3]>,
}

/// The twin thresholds the sensitivity is reported at.
pub const SENSITIVITY: [f64; 3] = [0.9, 0.95, 0.98];

/// Twins at `threshold` among the `mapped` rooms, the share of them with a twin, and the best accuracy.
fn twins_at(shares: &[Vec<f64>], mapped: &[usize], threshold: f64) -> (Vec<Vec<usize>>, f64, f64) {
    let k = shares.len();
    let mut twins = vec![Vec::new(); k];
    for &i in mapped {
        for &j in mapped {
            if i != j && shares[i][j] >= threshold && shares[j][i] >= threshold {
                twins[i].push(j);
            }
        }
    }
    // Twin groups: connected parts of the twin relation.
    let mut group = vec![usize::MAX; k];
    let mut sizes = Vec::new();
    for &start in mapped {
        if group[start] != usize::MAX {
            continue;
        }
        let id = sizes.len();
        let mut stack = vec![start];
        group[start] = id;
        let mut size = 0;
        while let Some(x) = stack.pop() {
            size += 1;
            for &y in &twins[x] {
                if group[y] == usize::MAX {
                    group[y] = id;
                    stack.push(y);
                }
            }
        }
        sizes.push(size);
    }
    let n = mapped.len().max(1) as f64;
    let with_twin = mapped.iter().filter(|&&p| !twins[p].is_empty()).count() as f64 / n;
    let best = mapped.iter().map(|&p| 1.0 / sizes[group[p]] as f64).sum::<f64>() / n;
    (twins, with_twin, best)
}

/// The complete noise-free map of room `place` (`None` when no position in it is free).
pub fn room_map(world: &World, place: usize, cfg: &CeilingConfig) -> Result<Option<EvidenceGrid>> {
    let p = world.places.get(place).ok_or_else(|| invalid("room", place, "not a place of the world"))?;
    let (lo, hi) = p.bbox;
    let spacing = cfg.spacing_m.max((p.area_m2 / cfg.max_positions.max(1) as f64).sqrt());
    let mut positions = Vec::new();
    let (nx, ny) = (((hi.x - lo.x) / spacing).ceil() as usize, ((hi.y - lo.y) / spacing).ceil() as usize);
    for i in 0..nx.max(1) {
        for j in 0..ny.max(1) {
            let at = Vec2::new(lo.x + (i as f64 + 0.5) * spacing, lo.y + (j as f64 + 0.5) * spacing);
            if world.is_free_in_place(place, at, cfg.clearance_m) {
                positions.push(at);
            }
        }
    }
    if positions.is_empty() {
        return Ok(None);
    }
    let laser = LaserConfig { fov_deg: 360.0, sigma_m: 0.0, ..LaserConfig::default() };
    // Noise-free: the generator is never drawn from with a zero sigma but the signature needs one.
    let mut rng = sonar_sim::sonar::CaseRng::seed_from_u64(0);
    let scans: Vec<_> = positions
        .iter()
        .enumerate()
        .map(|(k, at)| {
            let pose = Pose2::new(at.x, at.y, 0.0);
            fire_laser(&world.geometry, &laser, pose, pose, k as u64, &mut rng)
        })
        .collect();
    let grid = build_grid(&scans, &GridConfig::default())?;
    // Cut to the room: cells near one of its points (the grid frame is the first position's).
    let g = *grid.geometry();
    let origin = positions[0];
    let m = cfg.margin_m;
    let near = |c: Vec2| {
        [(0.0, 0.0), (m, 0.0), (-m, 0.0), (0.0, m), (0.0, -m), (m, m), (m, -m), (-m, m), (-m, -m)]
            .iter()
            .any(|&(dx, dy)| world.place_contains(place, Vec2::new(c.x + dx, c.y + dy)))
    };
    let cells: Vec<f32> = (0..g.rows)
        .flat_map(|r| (0..g.cols).map(move |c| (r, c)))
        .map(|(r, c)| {
            let centre = g.cell_center(r, c);
            if near(Vec2::new(centre.x + origin.x, centre.y + origin.y)) {
                grid.log_odds(r, c).0
            } else {
                0.0
            }
        })
        .collect();
    Ok(Some(EvidenceGrid::from_log_odds(g, cells)?))
}

/// The ceiling of `world`'s rooms (rayon-parallel; the same whatever the thread count).
pub fn ceiling(world: &World, cfg: &CeilingConfig) -> Result<Ceiling> {
    if !(cfg.twin_share > 0.0 && cfg.twin_share <= 1.0) {
        return Err(invalid("twin share", cfg.twin_share, "must be in (0, 1]"));
    }
    let maps: Vec<Option<EvidenceGrid>> =
        (0..world.places.len()).into_par_iter().map(|p| room_map(world, p, cfg)).collect::<Result<_>>()?;
    let mapped: Vec<usize> = (0..maps.len()).filter(|&p| maps[p].is_some()).collect();
    let grids: Vec<EvidenceGrid> = mapped.iter().filter_map(|&p| maps[p].clone()).collect();
    let k = world.places.len();
    let mut shares = vec![vec![0.0; k]; k];
    if !grids.is_empty() {
        let labels: Vec<usize> = (0..grids.len()).collect();
        let names: Vec<String> = mapped.iter().map(|&p| world.places[p].name.clone()).collect();
        let m: ScoreMatrix =
            score_matrix(&grids, &labels, &names, None, &RecognizeConfig::default(), &|| {})?;
        for (a, &i) in mapped.iter().enumerate() {
            for (b, &j) in mapped.iter().enumerate() {
                let own = m.score(a, a);
                shares[i][j] = if own > 0.0 { m.score(a, b) / own } else { 0.0 };
            }
        }
    }
    let (twins, twin_share, best_accuracy) = twins_at(&shares, &mapped, cfg.twin_share);
    let sensitivity = SENSITIVITY
        .iter()
        .map(|&t| {
            let (_, share, best) = twins_at(&shares, &mapped, t);
            [t, share, best]
        })
        .collect();
    Ok(Ceiling { rooms: mapped.len(), twins, twin_share, best_accuracy, shares, sensitivity })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn identical_rooms_are_twins_and_the_others_are_not() {
        // four-rooms: B and D are the same 5 x 5 m box (door, shelf), A and C differ.
        for closed in [false, true] {
            let w = sonar_sim::four_rooms(closed);
            let c = ceiling(&w, &CeilingConfig::default()).unwrap_or_else(|e| panic!("{e}"));
            let at = |n: &str| w.place_index(n).unwrap_or_else(|e| panic!("{e}"));
            let (a, b, cc, d) = (at("A"), at("B"), at("C"), at("D"));
            assert_eq!(c.twins[b], vec![d], "shares {:?}", c.shares);
            assert_eq!(c.twins[d], vec![b]);
            assert!(c.twins[a].is_empty() && c.twins[cc].is_empty(), "shares {:?}", c.shares);
            assert_eq!(c.rooms, 4);
            assert!((c.twin_share - 0.5).abs() < 1e-12);
            assert!((c.best_accuracy - 0.75).abs() < 1e-12);
        }
    }

    #[test]
    fn twin_groups_join_by_hand() {
        // 0 ~ 1 and 1 ~ 2 both ways, 0 and 2 only one way; 3 alone; 4 has no map.
        let shares = vec![
            vec![1.0, 0.95, 0.92, 0.1, 0.0],
            vec![0.91, 1.0, 0.93, 0.1, 0.0],
            vec![0.5, 0.9, 1.0, 0.1, 0.0],
            vec![0.1, 0.1, 0.1, 1.0, 0.0],
            vec![0.0; 5],
        ];
        let (twins, share, best) = twins_at(&shares, &[0, 1, 2, 3], 0.9);
        assert_eq!(CeilingConfig::default().twin_share, 0.98);
        assert_eq!(twins, vec![vec![1], vec![0, 2], vec![1], vec![], vec![]]);
        assert!((share - 0.75).abs() < 1e-12);
        // Group {0, 1, 2}: a third each; 3: one.
        assert!((best - (3.0 / 3.0 + 1.0) / 4.0).abs() < 1e-12);
        let (_, share, best) = twins_at(&shares, &[0, 1, 2, 3], 0.95);
        assert_eq!((share, best), (0.0, 1.0));
    }

    #[test]
    fn rooms_that_differ_have_no_twin() {
        let w = sonar_sim::office();
        let c = ceiling(&w, &CeilingConfig::default()).unwrap_or_else(|e| panic!("{e}"));
        assert_eq!(c.rooms, w.places.len());
        assert!(c.twins.iter().all(Vec::is_empty), "{:?}", c.shares);
        assert_eq!(c.best_accuracy, 1.0);
        assert!(ceiling(&w, &CeilingConfig { twin_share: 0.0, ..CeilingConfig::default() }).is_err());
    }
}
