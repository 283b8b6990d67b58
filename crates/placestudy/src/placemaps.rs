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
use placelib::{
    localisation_error_m, register_pair, true_offset_m, PlaceLibrary, PreparedGrid, Query, RecognizeConfig,
};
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
/// registers the remaining cases against every map (rayon-parallel over the queries; the result does not
/// depend on the thread count).
pub fn place_map_table(
    set: &GridSet,
    cases: usize,
    stored: usize,
    clamp: &Clamp,
    cfg: &RecognizeConfig,
) -> Result<PlaceMapTable> {
    let places = set.places.len();
    let at = |p: usize, c: usize| p * cases + c;
    let mut lib = PlaceLibrary::new();
    let mut anchors = Vec::with_capacity(places);
    for (p, name) in set.places.iter().enumerate() {
        let members: Vec<usize> = (0..stored).map(|c| at(p, c)).collect();
        let map = fuse_at_starts(&set.grids, &set.start_in_world, &members, clamp)?;
        lib.insert(name, map.into_grid(), Default::default())?;
        anchors.push(members[0]);
    }
    let queries: Vec<usize> = (0..places).flat_map(|p| (stored..cases).map(move |c| at(p, c))).collect();
    let one = RecognizeConfig { parallel: false, ..*cfg };
    let regs = queries
        .par_iter()
        .map(|&q| -> Result<Vec<(placelib::Registration, f64)>> {
            let regs = lib.match_all(&set.grids[q], &one)?;
            regs.into_iter()
                .zip(lib.entries())
                .map(|(r, e)| Ok((r, footprint_similarity(&set.grids[q], e.grid(), &r, &cfg.metric)?)))
                .collect()
        })
        .collect::<Result<Vec<_>>>()?;
    let (regs, similarities): (Vec<_>, Vec<f64>) = regs.into_iter().flatten().unzip();
    Ok(PlaceMapTable {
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

/// A real log's cases recognised against place maps, leave one visit out (as
/// [`crate::reallog::real_log_study`] recognises them against cases): each room's map fuses its cases
/// of every visit but the query's at their poses along the log (one session: the corrected log's
/// frame). `labels` are rooms, `visits` the visit of each case; only the queries of rooms with cases
/// in another visit are counted.
pub fn leave_one_visit_out(
    grids: &[EvidenceGrid],
    starts: &[Pose2],
    labels: &[usize],
    visits: &[usize],
    clamp: &Clamp,
    cfg: &RecognizeConfig,
) -> Result<VisitMaps> {
    let n = grids.len();
    if starts.len() != n || labels.len() != n || visits.len() != n {
        return Err(crate::error::invalid("cases", n, "need one start, label and visit per grid"));
    }
    let rooms = labels.iter().max().map_or(0, |m| m + 1);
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
    let queries: Vec<usize> = (0..n).filter(|&q| !of_room(labels[q], Some(visits[q])).is_empty()).collect();
    let mut visit_ids: Vec<usize> = queries.iter().map(|&q| visits[q]).collect();
    visit_ids.sort_unstable();
    visit_ids.dedup();
    let without: Vec<(usize, Target)> = visit_ids
        .par_iter()
        .map(|&v| {
            let room = labels[visits.iter().position(|&x| x == v).unwrap_or(0)];
            Ok((v, prepare(of_room(room, Some(v)))?))
        })
        .collect::<Result<_>>()?;
    // Per query: (right by raw score, right by similarity, position error in its room's map).
    let answers = queries
        .par_iter()
        .map(|&q| -> Result<(bool, bool, Option<f64>)> {
            let query = Query::new(grids[q].clone());
            let own = without.iter().find(|w| w.0 == visits[q]).and_then(|w| w.1.as_ref());
            let (mut raw, mut sim) = (Tally::new(rooms, Rule::BestMatch), Tally::new(rooms, Rule::BestMatch));
            let mut error = None;
            for (r, room_map) in full.iter().enumerate() {
                let target = if r == labels[q] { own } else { room_map.as_ref() };
                let Some((map, anchor)) = target else { continue };
                let reg = register_pair(&query, map, &cfg.metric, cfg.engine, &cfg.search)?;
                raw.add(Match { place: r, score: reg.score, overlap: reg.overlap });
                let cells =
                    map.grid().ok_or_else(|| crate::error::invalid("place map", r, "has no cells"))?;
                let fp = footprint_similarity(&grids[q], cells, &reg, &cfg.metric)?;
                sim.add(Match { place: r, score: fp, overlap: reg.overlap });
                if r == labels[q] {
                    error = Some(localisation_error_m(
                        reg.query_origin_in_stored_m,
                        &starts[q],
                        &starts[*anchor],
                    ));
                }
            }
            Ok((raw.predicted() == Some(labels[q]), sim.predicted() == Some(labels[q]), error))
        })
        .collect::<Result<Vec<_>>>()?;
    let result = |pick: fn(&(bool, bool, Option<f64>)) -> bool| {
        let right = answers.iter().filter(|a| pick(a)).count();
        rule_result(right, queries.len(), answers.iter().filter(|a| pick(a)).filter_map(|a| a.2).collect())
    };
    Ok(VisitMaps { queries: queries.len(), raw: result(|a| a.0), similarity: result(|a| a.1) })
}
