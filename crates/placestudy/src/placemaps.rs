//! Sensing alone against place maps: each place's stored grids fused into one map at their known
//! poses ([`placelib::placemap`]), the test cases registered against the maps, beside best match and
//! averaging over the same stored grids.
//!
//! The stored grids of a simulated building study come from one session: their cases' ground-truth
//! poses are the route's frame, so a place's grids are placed exactly (the poses a robot's corrected
//! odometry gives within one route). Each place's frame is that of its first stored grid, so the
//! position a registration gives is checked against the ground truth as a grid's is.

use crate::error::Result;
use crate::protocol::GridSet;
use crate::ScoreMatrix;
use evgrid::Clamp;
use evgrid::EvidenceGrid;
use placelib::decision::{Match, Rule, Tally};
use placelib::placemap::{footprint_similarity, PlaceMap, PlacedGrid};
use placelib::{localisation_error_m, register_pair, true_offset_m, PreparedGrid, Query, RecognizeConfig};
use rayon::prelude::*;
use sensorlog::Pose2;
use serde::{Deserialize, Serialize};

/// Every test case registered against every place's map.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct PlaceMapTable {
    /// Places (maps), in place order.
    pub places: usize,
    /// Grids fused into each map: the first `stored` cases of every place.
    pub stored: usize,
    /// The test cases: grid indices of the set, in order.
    pub queries: Vec<usize>,
    /// The grid whose frame is each place map's frame (the place's first stored case).
    pub anchors: Vec<usize>,
    /// `scores[q * places + p]`: test case `queries[q]` against place `p`'s map.
    pub scores: Vec<f64>,
    /// Similarity on the query's footprint ([`footprint_similarity`]), same layout.
    pub similarities: Vec<f64>,
    /// Overlap at the best shift, same layout.
    pub overlaps: Vec<u64>,
    /// Where the query's origin lies in the place map's frame, metres, same layout.
    pub offsets_m: Vec<[f64; 2]>,
    /// The stored cases held out, for calibrating the maps' similarities: `held_out[j * places + p]`
    /// is stored case `j` (place `j / stored`, case `j % stored`) against place `p`'s map, its own
    /// place's map fused without it (minus infinity when it was its place's only stored case).
    pub held_out: Vec<f64>,
}

impl PlaceMapTable {
    /// The held-out stored cases as a calibration's samples (each case's place and its similarity to
    /// every place's map).
    pub fn held_out_samples(&self) -> Vec<placelib::filter::HeldOut> {
        self.held_out
            .chunks_exact(self.places.max(1))
            .enumerate()
            .map(|(j, scores)| placelib::filter::HeldOut {
                truth: j / self.stored.max(1),
                scores: scores.to_vec(),
            })
            .collect()
    }
}

/// Fuses the grids `members` (indices into `grids`) at their cases' start poses `starts` (one frame:
/// one session), the first member's frame the map's.
pub fn fuse_at_starts(
    grids: &[EvidenceGrid],
    starts: &[Pose2],
    members: &[usize],
    clamp: &Clamp,
) -> Result<PlaceMap> {
    let anchor = *members.first().ok_or_else(|| crate::error::invalid("place map", 0, "needs a grid"))?;
    let placed: Vec<PlacedGrid<'_>> = members
        .iter()
        .map(|&j| PlacedGrid::new(&grids[j], true_offset_m(&starts[j], &starts[anchor])))
        .collect();
    Ok(PlaceMap::fuse(&placed, clamp)?)
}

/// Fuses the first `stored` of the `cases` grids of every place at their ground-truth start poses and
/// registers the remaining cases against every map, and each stored case against the maps with its own
/// place's fused without it (rayon-parallel over the queries; the result does not depend on the thread
/// count).
pub fn place_map_table(
    set: &GridSet,
    cases: usize,
    stored: usize,
    clamp: &Clamp,
    cfg: &RecognizeConfig,
) -> Result<PlaceMapTable> {
    let places = set.places.len();
    let at = |p: usize, c: usize| p * cases + c;
    // Each pair in its own FFT shape: maps differ in size far more than grids do, and a library's
    // shared shape (the largest rows by the largest columns) would make every pair pay for the largest.
    let maps: Vec<PreparedGrid> = (0..places)
        .into_par_iter()
        .map(|p| {
            let members: Vec<usize> = (0..stored).map(|c| at(p, c)).collect();
            Ok(PreparedGrid::new(
                fuse_at_starts(&set.grids, &set.start_in_world, &members, clamp)?.into_grid(),
            ))
        })
        .collect::<Result<_>>()?;
    let anchors: Vec<usize> = (0..places).map(|p| at(p, 0)).collect();
    let against = |grid: &EvidenceGrid, map: &PreparedGrid| -> Result<(placelib::Registration, f64)> {
        let r = register_pair(&Query::new(grid.clone()), map, &cfg.metric, cfg.engine, &cfg.search)?;
        let cells = map.grid().ok_or_else(|| crate::error::invalid("place map", 0, "has no cells"))?;
        Ok((r, footprint_similarity(grid, cells, &r, &cfg.metric)?))
    };
    let queries: Vec<usize> = (0..places).flat_map(|p| (stored..cases).map(move |c| at(p, c))).collect();
    let regs = queries
        .par_iter()
        .map(|&q| maps.iter().map(|map| against(&set.grids[q], map)).collect::<Result<Vec<_>>>())
        .collect::<Result<Vec<_>>>()?;
    let (regs, similarities): (Vec<_>, Vec<f64>) = regs.into_iter().flatten().unzip();
    let held_out = (0..places * stored)
        .into_par_iter()
        .map(|j| -> Result<Vec<f64>> {
            let (p, c) = (j / stored, j % stored);
            let grid = &set.grids[at(p, c)];
            let others: Vec<usize> = (0..stored).filter(|&x| x != c).map(|x| at(p, x)).collect();
            (0..places)
                .map(|x| {
                    if x != p {
                        return Ok(against(grid, &maps[x])?.1);
                    }
                    if others.is_empty() {
                        return Ok(f64::NEG_INFINITY);
                    }
                    let own = fuse_at_starts(&set.grids, &set.start_in_world, &others, clamp)?.into_grid();
                    Ok(against(grid, &PreparedGrid::new(own))?.1)
                })
                .collect()
        })
        .collect::<Result<Vec<_>>>()?
        .concat();
    Ok(PlaceMapTable {
        held_out,
        places,
        stored,
        queries,
        anchors,
        scores: regs.iter().map(|r| r.score).collect(),
        similarities,
        overlaps: regs.iter().map(|r| r.overlap).collect(),
        offsets_m: regs.iter().map(|r| r.query_origin_in_stored_m).collect(),
    })
}

/// One recognition rule on the test cases, sensing alone.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct RuleResult {
    /// Top-1 accuracy.
    pub accuracy: f64,
    /// Median localisation error of the right answers, metres.
    pub median_error_m: Option<f64>,
    /// 95th percentile of the localisation error of the right answers, metres.
    pub p95_error_m: Option<f64>,
}

/// Best match, averaging and place maps on the same test cases, the same stored grids.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SensingRules {
    /// Test cases.
    pub tests: usize,
    /// Best match over the stored grids.
    pub best_match: RuleResult,
    /// Averaging over the stored grids.
    pub averaging: RuleResult,
    /// The best place map by raw score.
    pub place_maps: RuleResult,
    /// The best place map by similarity on the query's footprint.
    pub place_maps_footprint: RuleResult,
}

fn quantile(sorted: &[f64], q: f64) -> Option<f64> {
    (!sorted.is_empty()).then(|| sorted[((sorted.len() - 1) as f64 * q).round() as usize])
}

fn rule_result(right: usize, total: usize, mut errors: Vec<f64>) -> RuleResult {
    errors.sort_by(f64::total_cmp);
    RuleResult {
        accuracy: right as f64 / total.max(1) as f64,
        median_error_m: quantile(&errors, 0.5),
        p95_error_m: quantile(&errors, 0.95),
    }
}

/// Compares the rules on `table`'s test cases; `m` is the grid set's score matrix (the grid-by-grid
/// registrations best match and averaging replay).
pub fn compare_rules(m: &ScoreMatrix, table: &PlaceMapTable, cases: usize) -> SensingRules {
    let starts = m.start_in_world.as_deref();
    let stored: Vec<usize> =
        (0..table.places).flat_map(|p| (0..table.stored).map(move |c| p * cases + c)).collect();
    let grid_rule = |rule: Rule| {
        let (mut right, mut errors) = (0, Vec::new());
        for &q in &table.queries {
            let mut t = Tally::new(table.places, rule);
            for &j in &stored {
                t.add(Match { place: m.labels[j], score: m.score(q, j), overlap: m.overlaps[q * m.n + j] });
            }
            if t.predicted() == Some(m.labels[q]) {
                right += 1;
                let best = t.best()[m.labels[q]].map(|b| stored[b.index]);
                if let Some(e) = best.and_then(|j| m.position_error_m(q, j)) {
                    errors.push(e);
                }
            }
        }
        rule_result(right, table.queries.len(), errors)
    };
    let map_rule = |values: &[f64]| {
        let (mut right, mut errors) = (0, Vec::new());
        for (k, &q) in table.queries.iter().enumerate() {
            let mut t = Tally::new(table.places, Rule::BestMatch);
            for p in 0..table.places {
                let i = k * table.places + p;
                t.add(Match { place: p, score: values[i], overlap: table.overlaps[i] });
            }
            let truth = m.labels[q];
            if t.predicted() == Some(truth) {
                right += 1;
                if let Some(s) = starts {
                    let i = k * table.places + truth;
                    errors.push(localisation_error_m(table.offsets_m[i], &s[q], &s[table.anchors[truth]]));
                }
            }
        }
        rule_result(right, table.queries.len(), errors)
    };
    SensingRules {
        tests: table.queries.len(),
        best_match: grid_rule(Rule::BestMatch),
        averaging: grid_rule(Rule::Averaging),
        place_maps: map_rule(&table.scores),
        place_maps_footprint: map_rule(&table.similarities),
    }
}

/// A real log's cases against place maps, ranked two ways.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct VisitMaps {
    /// Queries counted (of rooms with cases in another visit).
    pub queries: usize,
    /// Rooms ranked by the raw score against their maps.
    pub raw: RuleResult,
    /// Rooms ranked by similarity on the query's footprint ([`footprint_similarity`]), as the real-log
    /// study ranks grids by similarity.
    pub similarity: RuleResult,
}

/// Every case of a real log against the place maps of the other visits (leave one visit out), for the
/// route filters: per case and room, the footprint similarity (minus infinity where the room has no
/// cases outside the case's visit) and where the registration puts the case's start in the log frame.
#[derive(Debug, Clone, PartialEq)]
pub struct RouteMaps {
    /// Rooms (the log's places).
    pub rooms: usize,
    /// `similarities[q * rooms + r]`.
    pub similarities: Vec<f64>,
    /// Raw scores, same layout.
    pub scores: Vec<f64>,
    /// The case's start as the room's map places it, in the log frame, metres, same layout.
    pub positions_m: Vec<[f64; 2]>,
    /// Position error of that placement in the case's own room, metres (`None` without its map).
    pub own_error_m: Vec<Option<f64>>,
}

impl RouteMaps {
    /// Case `q`'s similarities to every room.
    pub fn similarities_of(&self, q: usize) -> &[f64] {
        &self.similarities[q * self.rooms..(q + 1) * self.rooms]
    }

    /// Case `q`'s position in the log frame by every room's map (one candidate a room, none for a room
    /// without a map).
    pub fn positions_of(&self, q: usize) -> Vec<Vec<[f64; 2]>> {
        self.positions_m[q * self.rooms..(q + 1) * self.rooms]
            .iter()
            .map(|p| if p.iter().all(|v| v.is_finite()) { vec![*p] } else { Vec::new() })
            .collect()
    }

    /// Sensing alone on the known cases (those whose room has cases in another visit).
    pub fn summary(&self, labels: &[usize], visits: &[usize]) -> VisitMaps {
        let known: Vec<bool> = (0..labels.len())
            .map(|q| (0..labels.len()).any(|j| labels[j] == labels[q] && visits[j] != visits[q]))
            .collect();
        let rank = |values: &[f64], q: usize| {
            let mut t = Tally::new(self.rooms, Rule::BestMatch);
            for (r, &v) in values[q * self.rooms..(q + 1) * self.rooms].iter().enumerate() {
                if v != f64::NEG_INFINITY {
                    t.add(Match { place: r, score: v, overlap: 1 });
                }
            }
            t.predicted() == Some(labels[q])
        };
        let queries: Vec<usize> = (0..labels.len()).filter(|&q| known[q]).collect();
        let result = |values: &[f64]| {
            let right: Vec<usize> = queries.iter().copied().filter(|&q| rank(values, q)).collect();
            rule_result(
                right.len(),
                queries.len(),
                right.iter().filter_map(|&q| self.own_error_m[q]).collect(),
            )
        };
        VisitMaps {
            queries: queries.len(),
            raw: result(&self.scores),
            similarity: result(&self.similarities),
        }
    }
}

/// A real log's cases recognised against place maps, leave one visit out (as
/// [`crate::reallog::real_log_study`] recognises them against cases): each room's map fuses its cases
/// of every visit but the query's at their poses along the log (one session: the corrected log's
/// frame). `labels` are rooms (of `rooms`), `visits` the visit of each case. Every case is registered
/// (the route filters need them all); [`RouteMaps::summary`] counts the known ones.
pub fn leave_one_visit_out(
    rooms: usize,
    grids: &[EvidenceGrid],
    starts: &[Pose2],
    labels: &[usize],
    visits: &[usize],
    clamp: &Clamp,
    cfg: &RecognizeConfig,
) -> Result<RouteMaps> {
    let n = grids.len();
    if starts.len() != n || labels.len() != n || visits.len() != n {
        return Err(crate::error::invalid("cases", n, "need one start, label and visit per grid"));
    }
    if labels.iter().any(|&l| l >= rooms) {
        return Err(crate::error::invalid("room labels", rooms, "a label is not one of the rooms"));
    }
    let of_room = |r: usize, skip: Option<usize>| -> Vec<usize> {
        (0..n).filter(|&j| labels[j] == r && Some(visits[j]) != skip).collect()
    };
    // A map, prepared, and its anchor case.
    type Target = Option<(PreparedGrid, usize)>;
    let prepare = |members: Vec<usize>| -> Result<Target> {
        if members.is_empty() {
            return Ok(None);
        }
        let map = fuse_at_starts(grids, starts, &members, clamp)?.into_grid();
        Ok(Some((PreparedGrid::new(map), members[0])))
    };
    let full: Vec<Target> =
        (0..rooms).into_par_iter().map(|r| prepare(of_room(r, None))).collect::<Result<_>>()?;
    let mut visit_ids: Vec<usize> = visits.to_vec();
    visit_ids.sort_unstable();
    visit_ids.dedup();
    let without: Vec<(usize, Target)> = visit_ids
        .par_iter()
        .map(|&v| {
            let room = labels[visits.iter().position(|&x| x == v).unwrap_or(0)];
            Ok((v, prepare(of_room(room, Some(v)))?))
        })
        .collect::<Result<_>>()?;
    // Per case: per room (raw score, footprint similarity, position in the log frame), and the error in
    // its own room's map.
    type Row = (Vec<(f64, f64, [f64; 2])>, Option<f64>);
    let rows = (0..n)
        .into_par_iter()
        .map(|q| -> Result<Row> {
            let query = Query::new(grids[q].clone());
            let own = without.iter().find(|w| w.0 == visits[q]).and_then(|w| w.1.as_ref());
            let mut row = Vec::with_capacity(rooms);
            let mut error = None;
            for (r, room_map) in full.iter().enumerate() {
                let target = if r == labels[q] { own } else { room_map.as_ref() };
                let Some((map, anchor)) = target else {
                    row.push((f64::NEG_INFINITY, f64::NEG_INFINITY, [f64::NAN; 2]));
                    continue;
                };
                let reg = register_pair(&query, map, &cfg.metric, cfg.engine, &cfg.search)?;
                let cells =
                    map.grid().ok_or_else(|| crate::error::invalid("place map", r, "has no cells"))?;
                let fp = footprint_similarity(&grids[q], cells, &reg, &cfg.metric)?;
                let o = reg.query_origin_in_stored_m;
                let at = starts[*anchor].transform_point(sensorlog::Vec2::new(o[0], o[1]));
                if r == labels[q] {
                    error = Some(localisation_error_m(o, &starts[q], &starts[*anchor]));
                }
                row.push((reg.score, fp, [at.x, at.y]));
            }
            Ok((row, error))
        })
        .collect::<Result<Vec<_>>>()?;
    let mut out = RouteMaps {
        rooms,
        similarities: Vec::with_capacity(n * rooms),
        scores: Vec::with_capacity(n * rooms),
        positions_m: Vec::with_capacity(n * rooms),
        own_error_m: Vec::with_capacity(n),
    };
    for (row, error) in rows {
        for (score, fp, at) in row {
            out.scores.push(score);
            out.similarities.push(fp);
            out.positions_m.push(at);
        }
        out.own_error_m.push(error);
    }
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::tours::{observe_place_maps, run_place_map_methods, Method};
    use placelib::filter::{Calibration, OdometryModel, Transitions};

    /// Two places, one stored case each fused (stored = 2: cases 0-1 of place 0, 2-3 of place 1 in a
    /// set of 3 cases a place), one test case a place.
    fn table() -> PlaceMapTable {
        PlaceMapTable {
            places: 2,
            stored: 2,
            queries: vec![2, 5],
            anchors: vec![0, 3],
            scores: vec![10.0, 2.0, 1.0, 8.0],
            similarities: vec![0.9, 0.2, 0.1, 0.7],
            overlaps: vec![1; 4],
            offsets_m: vec![[0.5, 0.0], [9.0, 9.0], [9.0, 9.0], [0.0, -1.0]],
            held_out: vec![0.8, 0.1, 0.7, 0.3, 0.2, 0.9, f64::NEG_INFINITY, 0.5],
        }
    }

    #[test]
    fn held_out_rows_are_stored_cases_in_place_order() {
        let h = table().held_out_samples();
        assert_eq!(h.len(), 4);
        assert_eq!(h.iter().map(|x| x.truth).collect::<Vec<_>>(), vec![0, 0, 1, 1]);
        assert_eq!(h[2].scores, vec![0.2, 0.9]);
        assert_eq!(h[3].scores[0], f64::NEG_INFINITY);
    }

    #[test]
    fn a_test_case_lies_where_its_room_map_places_it() {
        let t = table();
        let poses = [sensorlog::Pose2::new(1.0, 2.0, 0.0), sensorlog::Pose2::new(0.0, 0.0, 0.0)];
        let starts = [poses[0], poses[1], poses[1], sensorlog::Pose2::new(5.0, 5.0, 0.0), poses[1], poses[1]];
        let cal = Calibration::fit(2, &t.held_out_samples()).unwrap_or_else(|e| panic!("{e}"));
        let o = observe_place_maps(&t, 1, &cal, Some(&starts), Some([5.0, 4.0]));
        // Test case 5 against place 0's map (anchor 0 at (1, 2)) and place 1's (anchor 3 at (5, 5)).
        assert_eq!(o.position_by_place, Some(vec![vec![[10.0, 11.0]], vec![[5.0, 4.0]]]));
        assert!(o.likelihood[1] > o.likelihood[0], "{:?}", o.likelihood);
        // Both place-map methods run; the odometry-aided one only with poses.
        let tr = Transitions::new(2, &[(0, 1)], 0.5, 0.02).unwrap_or_else(|e| panic!("{e}"));
        let posts = run_place_map_methods(std::slice::from_ref(&o), &tr, &OdometryModel::default());
        for (m, p) in Method::ALL.iter().zip(&posts) {
            assert_eq!(p.is_some(), m.needs_place_maps(), "{m:?}");
        }
        let no_poses = placelib::filter::Observation { position_by_place: None, ..o };
        let posts = run_place_map_methods(&[no_poses], &tr, &OdometryModel::default());
        assert!(posts.iter().zip(Method::ALL).all(|(p, m)| p.is_some() == (m == Method::PlaceMaps)));
    }

    #[test]
    fn route_summary_counts_the_known_cases_by_hand() {
        // Three cases: room 0 in visits 0 and 2, room 1 once (unknown, not counted).
        let labels = [0, 1, 0];
        let visits = [0, 1, 2];
        let maps = RouteMaps {
            rooms: 2,
            similarities: vec![0.9, 0.1, 0.5, 0.6, 0.2, 0.4],
            scores: vec![1.0, 5.0, 0.0, 0.0, 9.0, 1.0],
            positions_m: vec![[0.0; 2]; 6],
            own_error_m: vec![Some(0.1), None, Some(0.3)],
        };
        let s = maps.summary(&labels, &visits);
        assert_eq!(s.queries, 2);
        // By similarity case 0 is right, case 2 wrong; by raw score the other way round.
        assert_eq!(s.similarity.accuracy, 0.5);
        assert_eq!(s.similarity.median_error_m, Some(0.1));
        assert_eq!(s.raw.accuracy, 0.5);
        assert_eq!(s.raw.median_error_m, Some(0.3));
    }
}
