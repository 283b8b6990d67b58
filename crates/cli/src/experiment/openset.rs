// One file: sections 9 and 10 share their worlds, the other worlds' models and the table helpers.
//! `experiment open-set` and `experiment discovery`: places the library has never seen, and places
//! formed without a teacher, on the office, the four-room world and the shared plans. The maths is
//! `placestudy::{open_set_study, discovery_study}`; the score matrices are the building
//! studies' (the same conditions, so `experiment all` computes each once).

use super::building::{check_world, condition, over_sets, pct, sensor_name, with_laser, BuildingSpec};
use super::{world_with, Output, Runner};
use crate::draw::chart::{Chart, Series};
use anyhow::{Context, Result};
use placelib::discovery::{discovery_samples, DiscoveryConfig};
use placelib::openset::{auroc, OpenSet, DEFAULT_PRIOR_UNKNOWN};
use placestudy::protocol::Condition;
use placestudy::{
    discovery_study, library_samples, open_set_study, DiscoveryPoint, OnlineNew, OpenSetResult,
    RouteDiscoveryPoint, OPEN_SET_FOLDS,
};
use serde_json::json;
use sonar_sim::SimConfig;
use std::fmt::Write;

/// Most visits per place of the discovery tours.
pub const MAX_VISITS: usize = 5;

/// One world of the open-set and discovery studies.
struct World {
    world: String,
    /// Its ground-truth image, when not the default.
    labels: Option<String>,
    /// Short name for tables and legends.
    name: String,
    sim: SimConfig,
}

/// The worlds: the office and the four-room world (sonar), the shared plans with sonar, and with
/// laser unless quick.
fn worlds(spec: &BuildingSpec, quick: bool) -> Result<Vec<World>> {
    let sonar = SimConfig { laser: None, ..spec.sim.clone() };
    let mut out: Vec<World> = ["office", "four-rooms"]
        .iter()
        .map(|w| World { world: (*w).into(), labels: None, name: (*w).into(), sim: sonar.clone() })
        .collect();
    let plans = spec.shared_plans()?;
    let mut sims = vec![sonar.clone()];
    if !quick {
        sims.push(with_laser(&sonar));
    }
    for sim in sims {
        for (yaml, stem) in &plans {
            out.push(World {
                world: yaml.clone(),
                labels: None,
                name: stem.trim_end_matches("_scan").to_string(),
                sim: sim.clone(),
            });
        }
    }
    Ok(out)
}

/// The score matrices the two studies need, in the order they ask.
pub fn conditions(spec: &BuildingSpec, quick: bool) -> Result<Vec<Condition>> {
    let mut out = Vec::new();
    for w in worlds(spec, quick)? {
        for set in 0..spec.sets(quick) {
            out.push(condition(&w.world, None, &w.sim, spec.cfg.cases, set, None));
        }
    }
    Ok(out)
}

/// A number with its 95% interval over grid sets.
fn num(v: &[f64]) -> String {
    let (m, [lo, hi]) = over_sets(v);
    if v.len() > 1 {
        format!("{m:.3} ({lo:.3} to {hi:.3})")
    } else {
        format!("{m:.3}")
    }
}

/// A curve of one world: `(name, laser, points, AUROC when a ROC)`.
type Curve = (String, bool, Vec<(f64, f64)>, f64);

/// One world's open-set results over its grid sets.
struct WorldOpenSet {
    row: String,
    auroc: f64,
    change_points: f64,
    roc: Curve,
    coverage: Curve,
    json: serde_json::Value,
    /// Seconds of the open-set replays (calibrations and scoring, matrices aside).
    seconds: f64,
}

const TABLE_HEAD: &str = "| world | sensor | rooms | queries known / new | AUROC | accuracy, closed set | accuracy, unknown on | change | new rooms answered unknown | ECE |\n| --- | --- | --- | --- | --- | --- | --- | --- | --- | --- |\n";

/// The method paragraph.
fn method(spec: &BuildingSpec, sets: u64) -> String {
    let (cases, stored) = (spec.cfg.cases, spec.cfg.stored);
    format!(
        "Each world's rooms are split into {OPEN_SET_FOLDS} folds by index; in turn one fold is held out of the library ({stored} stored grids per room) and every test case of every room is a query ({} per room). \
P(unknown) is a logistic regression on three features of the query's matches: the best room's similarity (score over the geometric mean of the two grids' self scores), the margin to the runner-up room's, and the mean similarity of the best room's three best grids. \
It is fitted **on the library alone**: every stored grid is a query twice, against the rest of the library (known) and against the library without its room (unknown), weighted to the held-out fraction of rooms as the prior. \
A query is answered \"unknown\" when P(unknown) is above one half. \
Accuracy is on queries of known rooms (an \"unknown\" answer to one counts as wrong); ECE is that of P(unknown) (10 bins). Intervals are 95% over {sets} grid set(s).\n\n",
        cases - stored
    )
}

fn open_set_world(r: &mut Runner, w: &World) -> Result<WorldOpenSet> {
    let spec = r.spec.clone();
    let (cases, stored) = (spec.cfg.cases, spec.cfg.stored);
    let sets = spec.sets(r.quick);
    let world = world_with(&w.world, w.labels.as_deref())?;
    check_world(&world)?;
    let mut results: Vec<OpenSetResult> = Vec::new();
    let mut seconds = 0.0;
    for set in 0..sets {
        let m = r.matrix(&condition(&w.world, w.labels.as_deref(), &w.sim, cases, set, None))?;
        let started = std::time::Instant::now();
        results.push(
            open_set_study(&m, cases, stored).with_context(|| format!("open-set study of {}", world.name))?,
        );
        seconds += started.elapsed().as_secs_f64();
    }
    let pick = |f: &dyn Fn(&OpenSetResult) -> f64| results.iter().map(f).collect::<Vec<f64>>();
    let (au, closed, open) = (pick(&|x| x.auroc), pick(&|x| x.closed_accuracy), pick(&|x| x.open_accuracy));
    let change: Vec<f64> = closed.iter().zip(&open).map(|(c, o)| o - c).collect();
    // Pooled over grid sets: the ROC and the calibration.
    let pooled: Vec<(f64, bool)> = results.iter().flat_map(|x| x.predictions.clone()).collect();
    let pos: Vec<f64> = pooled.iter().filter(|p| p.1).map(|p| p.0).collect();
    let neg: Vec<f64> = pooled.iter().filter(|p| !p.1).map(|p| p.0).collect();
    let (ece, _) = placestudy::tours::calibration_error(&pooled, 10);
    let laser = w.sim.laser.is_some();
    let pooled_auroc = auroc(&pos, &neg);
    let row = format!(
        "| {} | {} | {} | {} / {} | {} | {} | {} | {:+.1} points | {} | {:.3} |\n",
        w.name,
        sensor_name(&w.sim),
        world.places.len(),
        results[0].queries[0],
        results[0].queries[1],
        num(&au),
        pct(over_sets(&closed).0),
        pct(over_sets(&open).0),
        100.0 * over_sets(&change).0,
        pct(over_sets(&pick(&|x| x.unknown_detected)).0),
        ece
    );
    let results_json: Vec<_> = results
        .iter()
        .map(|x| {
            json!({
                "queries": x.queries, "samples": x.samples, "auroc": x.auroc,
                "closed_accuracy": x.closed_accuracy, "open_accuracy": x.open_accuracy,
                "unknown_detected": x.unknown_detected, "ece": x.ece, "reliability": x.reliability,
            })
        })
        .collect();
    Ok(WorldOpenSet {
        row,
        auroc: over_sets(&au).0,
        change_points: 100.0 * over_sets(&change).0,
        roc: (w.name.clone(), laser, placelib::openset::roc_curve(&pos, &neg), pooled_auroc),
        // The accuracy-coverage curve of the first grid set (each set has its own thresholds).
        coverage: (w.name.clone(), laser, results[0].coverage.clone(), f64::NAN),
        json: json!({"world": w.world, "sensor": sensor_name(&w.sim), "rooms": world.places.len(), "sets": sets,
               "cases": cases, "stored": stored, "folds": OPEN_SET_FOLDS, "results": results_json,
               "pooled": {"auroc": pooled_auroc, "ece": ece}}),
        seconds,
    })
}

/// The ROC and accuracy-coverage charts of some worlds sensed alike; returns the markdown that shows
/// them.
fn open_set_charts(
    out: &mut Output,
    stem: &str,
    what: &str,
    roc: &[&Curve],
    coverage: &[&Curve],
) -> Result<String> {
    let mut series: Vec<Series> = roc
        .iter()
        .map(|(name, _, pts, a)| Series {
            name: format!("{name}: {a:.2}"),
            points: pts.clone(),
            band: None,
            dashed: false,
        })
        .collect();
    series.push(Series {
        name: "chance".into(),
        points: vec![(0.0, 0.0), (1.0, 1.0)],
        band: None,
        dashed: true,
    });
    out.chart(
        &format!("{stem}-roc"),
        &Chart {
            title: format!("Unknown rooms, {what}: ROC of P(unknown)"),
            x_label: "known-room queries called unknown".into(),
            y_label: "new-room queries called unknown".into(),
            y_range: (0.0, 1.0),
            series,
        },
    )?;
    let series: Vec<Series> = coverage
        .iter()
        .map(|(name, _, pts, _)| Series {
            name: name.clone(),
            points: pts.clone(),
            band: None,
            dashed: false,
        })
        .collect();
    out.chart(
        &format!("{stem}-coverage"),
        &Chart {
            title: format!("Known rooms, {what}: accuracy against coverage"),
            x_label: "fraction of queries answered (lowest P(unknown) first)".into(),
            y_label: "accuracy of the answered".into(),
            y_range: (0.0, 1.0),
            series,
        },
    )?;
    Ok(format!("![ROC, {what}]({stem}-roc.png) ![accuracy-coverage, {what}]({stem}-coverage.png)\n\n(ROC legend: the AUROC pooled over grid sets. Accuracy-coverage: grid set 0.)\n\n"))
}

/// A COSTS.md row of replay seconds (left out of REPORT.md, which stays byte-identical).
fn cost(r: &Runner, out: &mut Output, what: &str, seconds: f64) {
    if !r.cached_only {
        out.costs.push(format!("| {what} | - | - | replay {seconds:.2} | - |\n"));
    }
}

/// `experiment open-set`: section 9.
pub fn open_set(r: &mut Runner, out: &mut Output) -> Result<()> {
    let spec = r.spec.clone();
    let sets = spec.sets(r.quick);
    let mut sec = String::from("## 9. Places never seen: calibrated \"unknown place\" answers\n\n");
    sec.push_str(&method(&spec, sets));
    sec.push_str(TABLE_HEAD);
    let mut all: Vec<WorldOpenSet> = Vec::new();
    let mut json_out = serde_json::Map::new();
    let mut goal_rows = Vec::new();
    for w in worlds(&spec, r.quick)? {
        let x = open_set_world(r, &w)?;
        sec.push_str(&x.row);
        if w.world.ends_with(".yaml") {
            goal_rows.push((w.name.clone(), sensor_name(&w.sim), x.auroc, x.change_points));
        }
        json_out.insert(format!("{}-{}", w.name, sensor_name(&w.sim)), x.json.clone());
        cost(r, out, &format!("open set: {} ({})", w.name, sensor_name(&w.sim)), x.seconds);
        all.push(x);
    }
    sec.push('\n');
    for laser in [false, true] {
        let roc: Vec<&Curve> = all.iter().map(|x| &x.roc).filter(|c| c.1 == laser).collect();
        let coverage: Vec<&Curve> = all.iter().map(|x| &x.coverage).filter(|c| c.1 == laser).collect();
        if !roc.is_empty() {
            let sensor = if laser { "laser" } else { "sonar" };
            sec.push_str(&open_set_charts(out, &format!("openset-{sensor}"), sensor, &roc, &coverage)?);
        }
    }
    let au_ok = goal_rows.iter().filter(|g| g.2 >= 0.9).count();
    let drop_ok = goal_rows.iter().filter(|g| g.3 > -2.0).count();
    writeln!(
        sec,
        "Against the goals (shared plans; computed from the numbers above): AUROC at least 0.9 on {au_ok} of {} plan rows ({}); known-room accuracy drops by under 2 points on {drop_ok} of {} ({}).\n",
        goal_rows.len(),
        goal_rows.iter().map(|g| format!("{} {} {:.2}", g.0, g.1, g.2)).collect::<Vec<_>>().join(", "),
        goal_rows.len(),
        goal_rows.iter().map(|g| format!("{} {} {:+.1}", g.0, g.1, g.3)).collect::<Vec<_>>().join(", "),
    )
    .ok();
    out.sections.push(sec);
    out.json.insert("open_set".into(), serde_json::Value::Object(json_out));
    Ok(())
}

/// The open-set subsection of `experiment building`'s one world.
pub fn building_open_set(
    r: &mut Runner,
    out: &mut Output,
    world: &str,
    labels: Option<&str>,
    sim: &SimConfig,
    stem: &str,
    number: &str,
) -> Result<()> {
    let name = std::path::Path::new(world)
        .file_stem()
        .map_or(world.to_string(), |s| s.to_string_lossy().into_owned());
    let w = World { world: world.into(), labels: labels.map(str::to_string), name, sim: sim.clone() };
    let x = open_set_world(r, &w)?;
    let spec = r.spec.clone();
    let mut sec = format!("### {number} Rooms never seen\n\n");
    sec.push_str(&method(&spec, spec.sets(r.quick)));
    sec.push_str(TABLE_HEAD);
    sec.push_str(&x.row);
    sec.push('\n');
    sec.push_str(&open_set_charts(out, &format!("{stem}-openset"), &w.name, &[&x.roc], &[&x.coverage])?);
    out.sections.push(sec);
    out.json.insert(format!("{stem}-open-set"), x.json);
    Ok(())
}

/// A world's figures against the discovery goals.
struct Goal {
    name: String,
    sensor: &'static str,
    rooms: usize,
    ari: f64,
    found: f64,
    route_ari: f64,
    route_found: f64,
}

/// `hits of total` as a percentage with its counts (a dash without any).
pub(super) fn pct_of([total, hits]: [usize; 2]) -> String {
    if total == 0 {
        "-".into()
    } else {
        format!("{:.0}% ({hits}/{total})", 100.0 * hits as f64 / total as f64)
    }
}

/// `experiment discovery`: section 10.
pub fn discovery(r: &mut Runner, out: &mut Output) -> Result<()> {
    let spec = r.spec.clone();
    let (cases, stored) = (spec.cfg.cases, spec.cfg.stored);
    let sets = spec.sets(r.quick);
    let visits = MAX_VISITS.min(cases);
    let list = worlds(&spec, r.quick)?;
    let cfg = DiscoveryConfig::default();
    let odometry = spec.cfg.tours.odometry;
    let mut sec = String::from("## 10. Places found without a teacher: discovery along a tour\n\n");
    writeln!(
        sec,
        "A tour is an exploring robot's walk through the doorways: from a random room it goes through a random door of the room it is in, again and again, and stops to sense wherever the room has had fewer than 2 to {visits} stops (a different case at each), passing through the others, until every room (of the doorway graph's largest connected part) has them; it gives the grids of its stops without labels. \
Each grid joins the place it matches best unless P(unknown) (section 9's model) exceeds {:.2}, when it starts a new place; a merge pass then joins a place whose grids, matched against the other places, look known and mostly name one place. \
The tour has no labels to learn P(unknown) from, so each world's model is fitted on the libraries ({stored} stored grids per room) of **the other worlds** sensed alike (prior {DEFAULT_PRIOR_UNKNOWN}). \
Scores against the true rooms: adjusted Rand index (ARI) and normalised mutual information (NMI); {sets} grid set(s).\n\n\
**Along the route.** The same walks discovered with the robot's odometry: every leg from room to room (a room passed through at its first case's start) blurred as the tours of section 7 blur it ({:.2} m plus {:.0}% of the distance, {:.1} degrees of heading drift), and the distance travelled between stops. A place is a candidate for a grid only when one of its grids lies where the route says (the registration's displacement inside the 99% ellipse of the odometry's and the registration's ({:.2} m) errors), and its odds are the sensor's times the mean, over its grids, of how much likelier the residual is for one room (a Gaussian for 80% of registrations, else anywhere) than for two (anywhere the two grids could be shifted over each other); each revisit measures the drift away (`placelib::discovery::discover_route`). Online answers: of the grids that enter a room for the first time (the tour's first aside), the share called new (P(unknown) above the threshold when it came); of the grids of a room seen before, the share called known. Nothing here uses the plan: the doorways are not known to the route.\n",
        cfg.threshold,
        odometry.sigma_fixed_m,
        100.0 * odometry.sigma_per_m,
        odometry.sigma_heading_rad.to_degrees(),
        odometry.sigma_localisation_m,
    )
    .ok();
    writeln!(
        sec,
        "| world | sensor | rooms | grids ({visits} visits) | ARI, 2 visits | ARI, {visits} visits | NMI, {visits} visits | places found, {visits} visits | first visits called new | revisits called known | along the route: ARI, 2 visits | ARI, {visits} visits | NMI, {visits} visits | places found, {visits} visits | first visits called new | revisits called known |\n|{}",
        " --- |".repeat(16)
    )
    .ok();
    let mut json_out = serde_json::Map::new();
    let mut charts: Vec<(bool, bool, Series)> = Vec::new();
    let mut goal = Vec::new();
    for (i, w) in list.iter().enumerate() {
        let world = world_with(&w.world, None)?;
        check_world(&world)?;
        let mut per_set: Vec<Vec<DiscoveryPoint>> = Vec::new();
        let mut seconds = 0.0;
        for set in 0..sets {
            // The model: every other world's library sensed alike, same grid set.
            let mut samples = Vec::new();
            for (j, o) in list.iter().enumerate() {
                if j != i && o.sim == w.sim {
                    let m = r.matrix(&condition(&o.world, None, &o.sim, cases, set, None))?;
                    samples.extend(library_samples(&m, cases, stored)?);
                }
            }
            let model = OpenSet::fit(&discovery_samples(&samples), DEFAULT_PRIOR_UNKNOWN)
                .with_context(|| format!("the discovery model for {}", world.name))?;
            let m = r.matrix(&condition(&w.world, None, &w.sim, cases, set, None))?;
            let seed = r.seed.wrapping_add(set);
            let started = std::time::Instant::now();
            per_set.push(
                discovery_study(&m, cases, visits, &world.adjacency, &model, &cfg, Some(&odometry), seed)
                    .with_context(|| format!("discovery on {}", world.name))?,
            );
            seconds += started.elapsed().as_secs_f64();
        }
        cost(
            r,
            out,
            &format!("discovery: {} ({}), tours of 2 to {visits} visits", w.name, sensor_name(&w.sim)),
            seconds,
        );
        let at = |v: usize, f: &dyn Fn(&DiscoveryPoint) -> f64| -> Vec<f64> {
            per_set.iter().map(|p| f(&p[v - 2])).collect()
        };
        let ari_last = at(visits, &|p| p.ari);
        let route = |f: fn(&RouteDiscoveryPoint) -> f64| {
            move |p: &DiscoveryPoint| p.route.as_ref().map_or(f64::NAN, f)
        };
        let route_last = at(visits, &route(|r| r.ari));
        // Online answers pooled over the grid sets at the most visits.
        let pooled = |online: &dyn Fn(&DiscoveryPoint) -> Option<OnlineNew>| -> String {
            let (mut first, mut again) = ([0, 0], [0, 0]);
            for o in per_set.iter().filter_map(|p| online(&p[visits - 2])) {
                for k in 0..2 {
                    first[k] += o.first_visits[k];
                    again[k] += o.revisits[k];
                }
            }
            let o = OnlineNew { first_visits: first, revisits: again };
            format!("{} | {}", pct_of(o.first_visits), pct_of(o.revisits))
        };
        writeln!(
            sec,
            "| {} | {} | {} | {} | {:.3} | {} | {:.3} | {:.1} | {} | {:.3} | {} | {:.3} | {:.1} | {} |",
            w.name,
            sensor_name(&w.sim),
            world.places.len(),
            per_set[0][visits - 2].grids,
            over_sets(&at(2, &|p| p.ari)).0,
            num(&ari_last),
            over_sets(&at(visits, &|p| p.nmi)).0,
            at(visits, &|p| p.found as f64).iter().sum::<f64>() / sets as f64,
            pooled(&|p| Some(p.online)),
            over_sets(&at(2, &route(|r| r.ari))).0,
            num(&route_last),
            over_sets(&at(visits, &route(|r| r.nmi))).0,
            at(visits, &route(|r| r.found as f64)).iter().sum::<f64>() / sets as f64,
            pooled(&|p| p.route.as_ref().map(|r| r.online)),
        )
        .ok();
        if w.world == "office" || w.world.ends_with(".yaml") {
            let found = |f: &dyn Fn(&DiscoveryPoint) -> f64| at(visits, f).iter().sum::<f64>() / sets as f64;
            goal.push(Goal {
                name: w.name.clone(),
                sensor: sensor_name(&w.sim),
                rooms: world.places.len(),
                ari: over_sets(&ari_last).0,
                found: found(&|p| p.found as f64),
                route_ari: over_sets(&route_last).0,
                route_found: found(&route(|r| r.found as f64)),
            });
        }
        for (along, f) in [
            (false, &(|p: &DiscoveryPoint| p.ari) as &dyn Fn(&DiscoveryPoint) -> f64),
            (true, &route(|r| r.ari)),
        ] {
            charts.push((
                w.sim.laser.is_some(),
                along,
                Series {
                    name: w.name.clone(),
                    points: (2..=visits).map(|v| (v as f64, over_sets(&at(v, f)).0)).collect(),
                    band: None,
                    dashed: false,
                },
            ));
        }
        json_out.insert(
            format!("{}-{}", w.name, sensor_name(&w.sim)),
            json!({"world": w.world, "sensor": sensor_name(&w.sim), "rooms": world.places.len(), "config": cfg, "sets": per_set}),
        );
    }
    sec.push('\n');
    for laser in [false, true] {
        for along in [false, true] {
            let series: Vec<Series> =
                charts.iter().filter(|c| c.0 == laser && c.1 == along).map(|c| c.2.clone()).collect();
            if series.is_empty() {
                continue;
            }
            let sensor = if laser { "laser" } else { "sonar" };
            let (stem, how) = if along {
                (format!("discovery-route-{sensor}"), " along the route")
            } else {
                (format!("discovery-{sensor}"), "")
            };
            out.chart(
                &stem,
                &Chart {
                    title: format!("Discovery{how}, {sensor}: agreement with the true rooms"),
                    x_label: "visits per room in the tour".into(),
                    y_label: "adjusted Rand index".into(),
                    y_range: (0.0, 1.0),
                    series,
                },
            )?;
            writeln!(sec, "![discovery{how}, {sensor}]({stem}.png)\n").ok();
        }
    }
    for (how, ari, found) in [
        (
            "sensing alone",
            &(|g: &Goal| g.ari) as &dyn Fn(&Goal) -> f64,
            &(|g: &Goal| g.found) as &dyn Fn(&Goal) -> f64,
        ),
        ("along the route", &|g: &Goal| g.route_ari, &|g: &Goal| g.route_found),
    ] {
        let ok = goal.iter().filter(|g| ari(g) >= 0.8).count();
        let near = goal.iter().filter(|g| (found(g) - g.rooms as f64).abs() <= 0.2 * g.rooms as f64).count();
        writeln!(
            sec,
            "Against the goals ({visits} visits, office and shared plans), {how}: ARI at least 0.8 on {ok} of {n} ({}); places found within 20% of the rooms on {near} of {n}.\n",
            goal.iter().map(|g| format!("{} {} {:.2}", g.name, g.sensor, ari(g))).collect::<Vec<_>>().join(", "),
            n = goal.len(),
        )
        .ok();
    }
    out.sections.push(sec);
    out.json.insert("discovery".into(), serde_json::Value::Object(json_out));
    Ok(())
}
