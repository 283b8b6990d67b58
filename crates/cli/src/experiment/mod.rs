// One file: the sweep's driver (conditions, one cached matrix per condition, progress) and the writers of
// the paper's experiments share the run's state.
//! `placelearn experiment`: the paper's experiments on simulated data, written as JSON, CSV, SVG/PNG
//! plots and one REPORT.md. The maths lives in `placestudy`; this module simulates the grid
//! sets, drives the conditions, and writes the files.

mod building;
mod openset;

mod reallog;
mod report;
mod shard;

pub use building::BuildingSpec;

pub use shard::Shard;

/// Parses `--shard I/N`.
pub fn parse_shard(text: &str) -> Result<Shard, String> {
    Shard::parse(text)
}

use crate::args::{ExperimentArgs, ExperimentKind};
use crate::draw::chart::{Chart, Series};
use crate::fsio::{create_dir, write_atomic};
use crate::progress::bar;
use anyhow::{Context, Result};
use evgrid::GridConfig;
use placelib::{Metric, RecognizeConfig, Rule};
use placestudy::placemaps::{place_map_table, PlaceMapTable};
use placestudy::protocol::{
    self, metric_storages, noise_levels, place_folds, sensitivity_variants, simulate_grid_set, streams,
    Condition, GridSet, STRATEGIES,
};
use placestudy::{
    confusion_leave_one_out, history_experiment, learning_curve, score_matrix, subset_curves, CurveConfig,
    CurvePoint, ScoreMatrix,
};
use serde_json::{json, Value};
use sonar_sim::{SimConfig, World};
use std::collections::BTreeMap;
use std::path::Path;
use std::sync::Arc;

/// Shared state of one `experiment` command.
struct Runner {
    seed: u64,
    runs: usize,
    quick: bool,
    per_place: usize,
    matrices: BTreeMap<String, Arc<ScoreMatrix>>,
    /// The building conditions' test cases against place maps of their stored cases, computed with
    /// their matrices (the grids are at hand then).
    place_maps: BTreeMap<String, Arc<PlaceMapTable>>,
    /// Merging shards: every matrix is given, none is computed.
    cached_only: bool,
    /// The building experiments' worlds and protocol.
    spec: BuildingSpec,
    /// Seconds spent simulating and building grids, and scoring, per computed condition.
    seconds: BTreeMap<String, (f64, f64)>,
    /// Seconds spent fusing place maps and registering the test cases against them, per condition.
    place_map_seconds: BTreeMap<String, f64>,
    /// The plans' ceilings of sensing alone (from the plan: computed in merges too), per world, with
    /// their seconds.
    ceilings: BTreeMap<String, (Arc<placestudy::ceiling::Ceiling>, f64)>,
    /// With `--particles`: the particle filter on each building condition's tours, with its seconds
    /// and filter steps (run where the grids are at hand, with the matrices).
    particle_tours: BTreeMap<String, (Arc<placestudy::particles::ParticleTours>, f64, usize)>,
}

fn world(name: &str) -> Result<World> {
    world_with(name, None)
}

fn world_with(name: &str, labels: Option<&str>) -> Result<World> {
    sonar_sim::world_by_name(name, labels.map(Path::new)).with_context(|| format!("world {name}"))
}

impl Runner {
    fn new(seed: u64, runs: usize, quick: bool, spec: BuildingSpec) -> Self {
        Self {
            seed,
            runs,
            quick,
            per_place: protocol::GRIDS_PER_PLACE,
            matrices: BTreeMap::new(),
            place_maps: BTreeMap::new(),
            cached_only: false,
            spec,
            seconds: BTreeMap::new(),
            place_map_seconds: BTreeMap::new(),
            ceilings: BTreeMap::new(),
            particle_tours: BTreeMap::new(),
        }
    }

    /// A runner that only replays the given matrices (merging shards).
    fn cached(
        seed: u64,
        runs: usize,
        quick: bool,
        spec: BuildingSpec,
        matrices: BTreeMap<String, Arc<ScoreMatrix>>,
        place_maps: BTreeMap<String, Arc<PlaceMapTable>>,
    ) -> Self {
        Self { matrices, place_maps, cached_only: true, ..Self::new(seed, runs, quick, spec) }
    }

    /// Whether condition `c` is a building study's (its cases split into stored and tested as the
    /// building protocol says), which gets place maps beside its matrix.
    fn has_place_maps(&self, c: &Condition) -> bool {
        c.cases == Some(self.spec.cfg.cases)
            && self.spec.cfg.stored < self.spec.cfg.cases
            && c.overrides.rotation.is_none()
            && !c.overrides.align_walls
    }

    /// The ceiling of sensing alone on world `w` (named `key`), computed once per command.
    fn ceiling(&mut self, key: &str, w: &World) -> Result<Arc<placestudy::ceiling::Ceiling>> {
        if let Some(c) = self.ceilings.get(key) {
            return Ok(c.0.clone());
        }
        let started = std::time::Instant::now();
        let c = Arc::new(
            placestudy::ceiling::ceiling(w, &placestudy::ceiling::CeilingConfig::default())
                .with_context(|| format!("the ceiling of {}", w.name))?,
        );
        self.ceilings.insert(key.to_string(), (c.clone(), started.elapsed().as_secs_f64()));
        Ok(c)
    }

    /// The place-map table of a building condition, computed with its matrix ([`Runner::matrix`]).
    fn place_maps(&mut self, c: &Condition) -> Result<Option<Arc<PlaceMapTable>>> {
        if !self.has_place_maps(c) {
            return Ok(None);
        }
        self.matrix(c)?;
        Ok(self.place_maps.get(&c.key()).cloned())
    }

    /// The score matrix of a condition, computed once per command.
    fn matrix(&mut self, c: &Condition) -> Result<Arc<ScoreMatrix>> {
        if let Some(m) = self.matrices.get(&c.key()) {
            return Ok(m.clone());
        }
        anyhow::ensure!(!self.cached_only, "the partial results lack condition {}", c.label());
        let w = world_with(&c.world, c.labels.as_deref())?;
        let started = std::time::Instant::now();
        let GridSet { grids, labels, start_in_world, places } =
            simulate_grid_set(&w, c, self.seed, c.cases.unwrap_or(self.per_place))
                .with_context(|| format!("simulating {}", c.label()))?;
        let simulated = started.elapsed().as_secs_f64();
        let pb = bar(grids.len() as u64, &format!("{} {} {:.2}", w.name, c.strategy, c.error));
        let mut cfg = RecognizeConfig { metric: c.metric, ..RecognizeConfig::default() };
        cfg.search.rotation = c.overrides.rotation;
        let set = GridSet { grids, labels, start_in_world, places };
        if self.has_place_maps(c) {
            let started = std::time::Instant::now();
            let clamp = c.grid_config()?.clamp;
            let t = place_map_table(&set, self.spec.cfg.cases, self.spec.cfg.stored, &clamp, &cfg)
                .with_context(|| format!("place maps of {}", c.label()))?;
            self.place_maps.insert(c.key(), Arc::new(t));
            self.place_map_seconds.insert(c.key(), started.elapsed().as_secs_f64());
            if self.spec.particles {
                let started = std::time::Instant::now();
                let mut study = self.spec.cfg;
                study.tours.seed = self.seed.wrapping_add(c.set);
                let steps = 2 * study.tours.tours * study.tours.length;
                let spinner = bar(steps as u64, &format!("{} particle filter", w.name));
                let p = placestudy::particles::particle_tours(
                    &set,
                    &w.adjacency,
                    &study,
                    &placelib::mcl::MclConfig::default(),
                    &clamp,
                    &|| spinner.inc(1),
                )
                .with_context(|| format!("particle filter on the tours of {}", c.label()))?;
                spinner.finish_and_clear();
                self.particle_tours.insert(c.key(), (Arc::new(p), started.elapsed().as_secs_f64(), steps));
            }
        }
        let GridSet { grids, labels, start_in_world, places } = set;
        let m = score_matrix(&grids, &labels, &places, Some(start_in_world), &cfg, &|| pb.inc(1))
            .with_context(|| format!("scoring {}", c.label()))?;
        pb.finish_and_clear();
        let m = Arc::new(m);
        let fused = self.place_map_seconds.get(&c.key()).copied().unwrap_or(0.0);
        self.seconds.insert(c.key(), (simulated, started.elapsed().as_secs_f64() - simulated - fused));
        self.matrices.insert(c.key(), m.clone());
        Ok(m)
    }

    fn curve_cfg(&self, test: usize, rule: Rule) -> CurveConfig {
        CurveConfig { runs: self.runs, test, rule, seed: self.seed }
    }
}

fn curve_json(c: &[CurvePoint]) -> Value {
    json!(c)
}

fn series(name: &str, c: &[CurvePoint], band: bool) -> Series {
    Series {
        name: name.to_string(),
        points: c.iter().map(|p| (p.train as f64, p.accuracy)).collect(),
        band: band.then(|| c.iter().map(|p| (p.ci95[0], p.ci95[1])).collect()),
        dashed: false,
    }
}

fn accuracy_chart(title: &str, series: Vec<Series>) -> Chart {
    Chart {
        title: title.into(),
        x_label: "training grids stored".into(),
        y_label: "accuracy".into(),
        y_range: (0.0, 1.0),
        series,
    }
}

/// Files of one experiment, collected before anything is written.
#[derive(Default)]
struct Output {
    files: Vec<(String, Vec<u8>)>,
    sections: Vec<String>,
    json: BTreeMap<String, Value>,
    /// Rows of COSTS.md (wall-clock times: they differ run to run, so they stay out of REPORT.md and
    /// results.json, which repeat byte for byte).
    costs: Vec<String>,
    /// The same times for timings.json.
    timings: BTreeMap<String, Value>,
}

impl Output {
    fn chart(&mut self, stem: &str, chart: &Chart) -> Result<()> {
        self.files.push((format!("{stem}.svg"), chart.svg()?.into_bytes()));
        self.files.push((format!("{stem}.png"), chart.png()?));
        Ok(())
    }
    fn csv(&mut self, name: &str, rows: &[(String, &[CurvePoint])]) {
        let mut s = String::from("condition,train,accuracy,se,ci95_low,ci95_high,position_error_m\n");
        for (cond, curve) in rows {
            for p in curve.iter() {
                s.push_str(&format!(
                    "\"{cond}\",{},{:.6},{:.6},{:.6},{:.6},{}\n",
                    p.train,
                    p.accuracy,
                    p.se,
                    p.ci95[0],
                    p.ci95[1],
                    p.position_error_m.map(|e| format!("{e:.4}")).unwrap_or_default()
                ));
            }
        }
        self.files.push((name.to_string(), s.into_bytes()));
    }
}

fn last(c: &[CurvePoint]) -> f64 {
    c.last().map_or(f64::NAN, |p| p.accuracy)
}

fn at(c: &[CurvePoint], train: usize) -> f64 {
    c.iter().find(|p| p.train == train).map_or(f64::NAN, |p| p.accuracy)
}

/// Experiment 1: the learning curve, the leave-one-out confusion matrix, localisation.
fn learning(r: &mut Runner, out: &mut Output) -> Result<()> {
    let sets = if r.quick { 1 } else { protocol::LEARNING_GRID_SETS };
    let mut curves = Vec::new();
    let mut confusions = Vec::new();
    for set in 0..sets {
        let m = r.matrix(&Condition::office("one-position", 0.15, set))?;
        curves.push(learning_curve(&m, None, &r.curve_cfg(protocol::CURVE_TEST_GRIDS, Rule::BestMatch), set));
        confusions.push(confusion_leave_one_out(&m, Rule::BestMatch));
    }
    let places = confusions[0].places.clone();
    let k = places.len();
    let mean_conf: Vec<Vec<f64>> = (0..k)
        .map(|i| (0..k).map(|j| confusions.iter().map(|c| c.rows[i][j]).sum::<f64>() / sets as f64).collect())
        .collect();
    let loo: Vec<f64> = confusions.iter().map(|c| c.accuracy).collect();
    let sets = sets as usize;
    let mut chart_series: Vec<Series> =
        curves.iter().enumerate().map(|(i, c)| series(&format!("grid set {i}"), c, i == 0)).collect();
    chart_series.push(Series {
        name: "paper: 87% at 33".into(),
        points: vec![(1.0, 0.87), (33.0, 0.87)],
        band: None,
        dashed: true,
    });
    out.chart(
        "learning-curve",
        &accuracy_chart("Learning curve: office, one-position, error 0.15", chart_series),
    )?;
    let loc: Vec<Series> = curves
        .iter()
        .enumerate()
        .map(|(i, c)| Series {
            name: format!("grid set {i}"),
            points: c.iter().filter_map(|p| p.position_error_m.map(|e| (p.train as f64, e))).collect(),
            band: None,
            dashed: false,
        })
        .collect();
    let max_err = loc.iter().flat_map(|s| s.points.iter().map(|p| p.1)).fold(0.5f64, f64::max);
    out.chart(
        "localisation",
        &Chart {
            title: "Localisation error of correct recognitions".into(),
            x_label: "training grids stored".into(),
            y_label: "error (m)".into(),
            y_range: (0.0, (max_err * 1.1).ceil()),
            series: loc,
        },
    )?;
    let rows: Vec<(String, &[CurvePoint])> =
        curves.iter().enumerate().map(|(i, c)| (format!("grid set {i}"), c.as_slice())).collect();
    out.csv("learning-curve.csv", &rows);
    out.json.insert(
        "learning-curve".into(),
        json!({
            "condition": {"world": "office", "strategy": "one-position", "error": 0.15, "grids_per_place": r.per_place,
                          "test_per_run": 3, "runs": r.runs, "grid_sets": sets},
            "curves": curves.iter().map(|c| curve_json(c)).collect::<Vec<_>>(),
            "confusion_leave_one_out": {"places": places, "rows": mean_conf, "accuracy_per_set": loo},
            "paper": {"accuracy_after_33": 0.87, "note": "Figure 5b (LPS, one-position, error 0.15); Table 1 simulated confusions mostly diagonal"},
        }),
    );
    out.sections.push(report::learning(&curves, &places, &mean_conf, &loo));
    Ok(())
}

/// Experiment 2: noise x sensing strategy.
fn noise(r: &mut Runner, out: &mut Output) -> Result<()> {
    let mut table = Vec::new();
    let mut rows_json = Vec::new();
    let mut csv_rows: Vec<(String, Vec<CurvePoint>)> = Vec::new();
    for s in STRATEGIES {
        let mut chart = Vec::new();
        for e in noise_levels(r.quick) {
            let m = r.matrix(&Condition::office(s, e, 0))?;
            let c = learning_curve(
                &m,
                None,
                &r.curve_cfg(protocol::CURVE_TEST_GRIDS, Rule::BestMatch),
                streams::NOISE,
            );
            chart.push(series(&format!("error {e:.2}"), &c, false));
            table.push((s, e, at(&c, 5), at(&c, 15), last(&c), c.last().map_or(0.0, |p| p.se)));
            rows_json.push(json!({"strategy": s, "error": e, "curve": curve_json(&c)}));
            csv_rows.push((format!("{s} error {e:.2}"), c));
        }
        out.chart(&format!("noise-{s}"), &accuracy_chart(&format!("Noise: {s}"), chart))?;
    }
    let rows: Vec<(String, &[CurvePoint])> =
        csv_rows.iter().map(|(n, c)| (n.clone(), c.as_slice())).collect();
    out.csv("noise.csv", &rows);
    out.json.insert(
        "noise".into(),
        json!({"runs": r.runs, "conditions": rows_json,
               "paper": "Figures 4 and 5a: noise lowers the one-position asymptote; two-position learns faster and noise slows it only; line ~ two-position without noise, worse with noise, better than one-position"}),
    );
    out.sections.push(report::noise(&table));
    Ok(())
}

/// Experiment 3: LPS against MB, under storage conditions.
fn metric(r: &mut Runner, out: &mut Output) -> Result<()> {
    let storages = metric_storages(r.quick);
    let mut table = Vec::new();
    let mut chart = Vec::new();
    let mut rows_json = Vec::new();
    let mut csv_rows = Vec::new();
    for st in storages {
        for m in [Metric::LPS, Metric::Mb] {
            let cond = Condition { storage: st, metric: m, ..Condition::office("one-position", 0.15, 0) };
            let mat = r.matrix(&cond)?;
            let c = learning_curve(
                &mat,
                None,
                &r.curve_cfg(protocol::CURVE_TEST_GRIDS, Rule::BestMatch),
                streams::METRIC,
            );
            chart.push(series(&format!("{} {}", m.name().to_uppercase(), st.short()), &c, false));
            table.push((st.name(), m.name(), last(&c), c.last().map_or(0.0, |p| p.se)));
            rows_json.push(json!({"storage": st.name(), "metric": m.name(), "curve": curve_json(&c)}));
            csv_rows.push((format!("{} {}", m.name(), st.name()), c));
        }
    }
    chart.push(Series {
        name: "paper LPS 87%".into(),
        points: vec![(1.0, 0.87), (33.0, 0.87)],
        band: None,
        dashed: true,
    });
    chart.push(Series {
        name: "paper MB 39%".into(),
        points: vec![(1.0, 0.39), (33.0, 0.39)],
        band: None,
        dashed: true,
    });
    out.chart("metric", &accuracy_chart("Metrics: LPS vs MB", chart))?;
    let rows: Vec<(String, &[CurvePoint])> =
        csv_rows.iter().map(|(n, c)| (n.clone(), c.as_slice())).collect();
    out.csv("metric.csv", &rows);
    out.json.insert("metric".into(), json!({"runs": r.runs, "conditions": rows_json, "paper": {"lps_after_33": 0.87, "mb_after_33": 0.39}}));
    out.sections.push(report::metric(&table));
    Ok(())
}

/// Experiment 4: number of places and the scaling curves.
fn places(r: &mut Runner, out: &mut Output) -> Result<()> {
    let mut scaling = Vec::new();
    let mut js = Vec::new();
    let mut csv_rows = Vec::new();
    let mut one_pos_chart = Vec::new();
    for s in STRATEGIES {
        let m = r.matrix(&Condition::office(s, 0.15, 0))?;
        let mut pts = Vec::new();
        for k in 2..=m.places.len() {
            let sc = subset_curves(&m, k, &r.curve_cfg(protocol::PLACES_TEST_GRIDS, Rule::BestMatch));
            if s == "one-position" {
                one_pos_chart.push(series(&format!("{k} places"), &sc.curve, false));
            }
            pts.push((k, sc.crossing_90, placestudy::crossing(&sc.curve, 0.7)));
            csv_rows.push((format!("{s} {k} places"), sc.curve.clone()));
            js.push(json!({"strategy": s, "places": k, "subsets": sc.subsets, "crossing_90": sc.crossing_90,
                "crossing_70": placestudy::crossing(&sc.curve, 0.7), "curve": curve_json(&sc.curve)}));
        }
        scaling.push((s, pts));
    }
    out.chart("places", &accuracy_chart("Number of places (one-position)", one_pos_chart))?;
    let max_y =
        scaling.iter().flat_map(|(_, p)| p.iter().flat_map(|x| [x.1, x.2]).flatten()).fold(10.0f64, f64::max);
    out.chart(
        "scaling",
        &Chart {
            title: "Training grids to reach 90% (solid) and 70% (dashed)".into(),
            x_label: "places".into(),
            y_label: "training grids".into(),
            y_range: (0.0, (max_y * 1.15).ceil()),
            series: scaling
                .iter()
                .flat_map(|(s, p)| {
                    [
                        Series {
                            name: format!("{s} 90%"),
                            points: p.iter().filter_map(|(k, c, _)| c.map(|c| (*k as f64, c))).collect(),
                            band: None,
                            dashed: false,
                        },
                        Series {
                            name: format!("{s} 70%"),
                            points: p.iter().filter_map(|(k, _, c)| c.map(|c| (*k as f64, c))).collect(),
                            band: None,
                            dashed: true,
                        },
                    ]
                })
                .collect(),
        },
    )?;
    let rows: Vec<(String, &[CurvePoint])> =
        csv_rows.iter().map(|(n, c)| (n.clone(), c.as_slice())).collect();
    out.csv("places.csv", &rows);
    out.json.insert(
        "places".into(),
        json!({"runs_per_subset": r.runs, "test_per_run": 1, "conditions": js,
        "paper": "Figure 6: training cases to reach 90% grow about linearly with the number of places"}),
    );
    out.sections.push(report::places(&scaling));
    Ok(())
}

/// Experiment 5: history (Table 2).
fn history(r: &mut Runner, out: &mut Output) -> Result<()> {
    let mut tables = Vec::new();
    let mut js = Vec::new();
    for w in ["four-rooms", "four-rooms-closed"] {
        let cond = Condition { world: w.into(), ..Condition::office("one-position", 0.15, 0) };
        let m = r.matrix(&cond)?;
        let wd = world(w)?;
        let folds = place_folds(r.per_place, wd.places.len());
        let rows = history_experiment(&m, &folds, &wd.adjacency, &protocol::history_config(r.seed));
        js.push(json!({"world": w, "rows": rows}));
        tables.push((w, rows));
    }
    out.json.insert("history".into(), json!({"worlds": js, "paper": report::PAPER_TABLE2_JSON}));
    out.sections.push(report::history(&tables));
    Ok(())
}

/// Experiment 6: how the learning curve moves with the parameters we chose (one at a time).
fn sensitivity(r: &mut Runner, out: &mut Output) -> Result<()> {
    let variants = sensitivity_variants(r.quick);
    let mut rows = Vec::new();
    let mut js = Vec::new();
    let mut csv_rows = Vec::new();
    for (name, overrides) in variants {
        let cond = Condition { overrides, ..Condition::office("one-position", 0.15, 0) };
        let m = r.matrix(&cond)?;
        let c = learning_curve(
            &m,
            None,
            &r.curve_cfg(protocol::CURVE_TEST_GRIDS, Rule::BestMatch),
            streams::SENSITIVITY,
        );
        rows.push((name.clone(), at(&c, 6), last(&c), c.last().map_or(0.0, |x| x.se)));
        js.push(json!({"variant": name, "curve": curve_json(&c)}));
        csv_rows.push((name, c));
    }
    let rows_csv: Vec<(String, &[CurvePoint])> =
        csv_rows.iter().map(|(n, c)| (n.clone(), c.as_slice())).collect();
    out.csv("sensitivity.csv", &rows_csv);
    out.json.insert("sensitivity".into(), json!({"runs": r.runs, "condition": "office, one-position, error 0.15, grid set 0, LPS", "variants": js}));
    out.sections.push(report::sensitivity(&rows));
    Ok(())
}

/// The experiments `kind` stands for, in the order they run.
fn kinds(kind: ExperimentKind) -> Vec<ExperimentKind> {
    match kind {
        ExperimentKind::All => vec![
            ExperimentKind::LearningCurve,
            ExperimentKind::Noise,
            ExperimentKind::Metric,
            ExperimentKind::Places,
            ExperimentKind::History,
            ExperimentKind::Sensitivity,
            ExperimentKind::Buildings,
            ExperimentKind::Compass,
            ExperimentKind::OpenSet,
            ExperimentKind::Discovery,
            ExperimentKind::RealLog,
        ],
        ExperimentKind::Merge => vec![],
        k => vec![k],
    }
}

/// The simulated conditions (score matrices) an experiment asks for, in the order it asks, without
/// repeats: what `--shard` divides. Each list follows its experiment's loops above; a condition missed
/// here is not computed by any shard, and the merge says which.
fn conditions(kind: ExperimentKind, quick: bool, spec: &BuildingSpec) -> Result<Vec<Condition>> {
    let base = || Condition::office("one-position", 0.15, 0);
    let mut all = Vec::new();
    for k in kinds(kind) {
        match k {
            ExperimentKind::LearningCurve => {
                let sets = if quick { 1 } else { protocol::LEARNING_GRID_SETS };
                all.extend((0..sets).map(|set| Condition::office("one-position", 0.15, set)));
            }
            ExperimentKind::Noise => {
                for s in STRATEGIES {
                    all.extend(noise_levels(quick).into_iter().map(|e| Condition::office(s, e, 0)));
                }
            }
            ExperimentKind::Metric => {
                for st in metric_storages(quick) {
                    for m in [Metric::LPS, Metric::Mb] {
                        all.push(Condition { storage: st, metric: m, ..base() });
                    }
                }
            }
            ExperimentKind::Places => all.extend(STRATEGIES.iter().map(|s| Condition::office(s, 0.15, 0))),
            ExperimentKind::History => all
                .extend(["four-rooms", "four-rooms-closed"].map(|w| Condition { world: w.into(), ..base() })),
            ExperimentKind::Sensitivity => all.extend(
                sensitivity_variants(quick)
                    .into_iter()
                    .map(|(_, overrides)| Condition { overrides, ..base() }),
            ),
            ExperimentKind::Building | ExperimentKind::Buildings | ExperimentKind::Compass => {
                all.extend(building::conditions(k, quick, spec)?)
            }
            ExperimentKind::OpenSet | ExperimentKind::Discovery => {
                all.extend(openset::conditions(spec, quick)?)
            }
            // The real logs are read, not simulated: nothing to shard (the merge runs them).
            ExperimentKind::RealLog => {}
            ExperimentKind::All | ExperimentKind::Merge => {}
        }
    }
    let mut seen = std::collections::HashSet::new();
    all.retain(|c| seen.insert(c.key()));
    Ok(all)
}

/// Runs the asked experiments (or one shard of them, or the merge of the shards) and writes every
/// file, only after all of them succeeded.
pub fn run(a: ExperimentArgs) -> Result<()> {
    if a.which == ExperimentKind::Merge {
        anyhow::ensure!(a.shard.is_none(), "merge joins shards: --shard is for the shards themselves");
        anyhow::ensure!(!a.partials.is_empty(), "merge needs the shards' partial results (files or folders)");
        anyhow::ensure!(
            a.runs.is_none() && !a.quick,
            "merge takes --runs, --quick and --seed from the partial results; give them to the shards"
        );
        return shard::merge(&a.partials, &a.out);
    }
    anyhow::ensure!(a.partials.is_empty(), "only merge takes partial results");
    let runs = protocol::runs(a.runs, a.quick);
    anyhow::ensure!((1..=100_000).contains(&runs), "--runs must be 1 to 100000, found {runs}");
    let spec = BuildingSpec::from_args(&a)?;
    let building = matches!(
        a.which,
        ExperimentKind::Building
            | ExperimentKind::Buildings
            | ExperimentKind::All
            | ExperimentKind::Compass
            | ExperimentKind::OpenSet
            | ExperimentKind::Discovery
            | ExperimentKind::RealLog
    );
    anyhow::ensure!(
        building || spec.is_default(a.seed),
        "the world, simulator and tour options are for experiment building, buildings, compass, open-set, discovery and all; the paper's experiments run as the paper did"
    );
    anyhow::ensure!(
        a.building.world.is_some() == (a.which == ExperimentKind::Building),
        "{}",
        if a.which == ExperimentKind::Building {
            "experiment building needs --world (a built-in name, building:N, or a map_server .yaml plan)"
        } else {
            "--world is for experiment building; buildings and all read the shared plans (--plans)"
        }
    );
    let mut r = Runner::new(a.seed, runs, a.quick, spec);
    if let Some(s) = a.shard {
        return shard::run_shard(a.which, &mut r, s, &a.out);
    }
    execute(a.which, &mut r, a.seed, runs, a.quick, &a.out)
}

/// Runs the experiments of `kind` with `r` and writes their files into `out`.
fn execute(
    kind: ExperimentKind,
    r: &mut Runner,
    seed: u64,
    runs: usize,
    quick: bool,
    out_dir: &Path,
) -> Result<()> {
    let mut out = Output::default();
    let started = std::time::Instant::now();
    let paper = kinds(kind).iter().any(|k| {
        use ExperimentKind::*;
        matches!(k, LearningCurve | Noise | Metric | Places | History | Sensitivity)
    });
    for k in kinds(kind) {
        match k {
            ExperimentKind::LearningCurve => learning(r, &mut out)?,
            ExperimentKind::Noise => noise(r, &mut out)?,
            ExperimentKind::Metric => metric(r, &mut out)?,
            ExperimentKind::Places => places(r, &mut out)?,
            ExperimentKind::History => history(r, &mut out)?,
            ExperimentKind::Sensitivity => sensitivity(r, &mut out)?,
            ExperimentKind::Building => building::building(r, &mut out)?,
            ExperimentKind::Buildings => building::buildings(r, &mut out)?,
            ExperimentKind::Compass => building::compass(r, &mut out)?,
            ExperimentKind::OpenSet => openset::open_set(r, &mut out)?,
            ExperimentKind::Discovery => openset::discovery(r, &mut out)?,
            ExperimentKind::RealLog => reallog::real_log(r, &mut out)?,
            ExperimentKind::All | ExperimentKind::Merge => {}
        }
    }
    let results = json!({
        "format": "placelearn-experiments",
        "version": 1,
        "seed": seed,
        "runs": runs,
        "quick": quick,
        "grids_per_place": r.per_place,
        "building": r.spec,
        "simulator": SimConfig::default(),
        "grid": GridConfig::default(),
        "experiments": out.json,
    });
    create_dir(out_dir)?;
    for (name, bytes) in &out.files {
        write_atomic(&out_dir.join(name), bytes)?;
    }
    write_atomic(&out_dir.join("results.json"), serde_json::to_string_pretty(&results)?.as_bytes())?;
    write_atomic(
        &out_dir.join("REPORT.md"),
        report::document(&out.sections, seed, runs, quick, r.per_place, paper).as_bytes(),
    )?;
    if !out.costs.is_empty() {
        let mut costs = String::from("# Costs: wall-clock seconds of this run\n\nThese differ from run to run and machine to machine (REPORT.md and results.json do not). Building studies: simulating and building the grids / computing the score matrices / replaying the protocol, over all grid sets, and fusing the place maps and registering the test cases against them.\n\n| study | grids | registrations | seconds | place maps, seconds |\n| --- | --- | --- | --- | --- |\n");
        for c in &out.costs {
            costs.push_str(c);
        }
        write_atomic(&out_dir.join("COSTS.md"), costs.as_bytes())?;
        write_atomic(&out_dir.join("timings.json"), serde_json::to_string_pretty(&out.timings)?.as_bytes())?;
    }
    say!("wrote {} in {:.1} s", out_dir.join("REPORT.md").display(), started.elapsed().as_secs_f64());
    Ok(())
}
