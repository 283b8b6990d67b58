// One file: the three building experiments share their conditions, the aggregation over grid sets, their
// pictures' data and their report sections.
//! The building experiments: any world with places (`experiment building --world`), the four shared
//! floor plans with sonar and laser (`experiment buildings`), and the inexact compass (`experiment
//! compass`). The maths is `placestudy::building_study` and `tours`; this module picks the
//! conditions, aggregates grid sets, draws and writes.

use super::{world_with, Output, Runner};
use crate::args::ExperimentArgs;
use crate::draw::chart::{Chart, Series};
use anyhow::{bail, Context, Result};
use placelib::{Metric, RotationSearch};
use placestudy::protocol::{Condition, Overrides, Storage};
use placestudy::tours::{Method, ReliabilityBin};
use placestudy::{building_study, BuildingConfig, BuildingResult};
use serde::{Deserialize, Serialize};
use serde_json::json;
use sonar_sim::{LaserConfig, SimConfig, World};
use std::fmt::Write;
use std::path::Path;

/// The shared floor plans of `experiment buildings`, fewest rooms first.
pub const SHARED_PLANS: [&str; 4] = ["Freiburg52_scan", "lab_c_scan", "Freiburg79_scan", "lab_intel"];

/// What the building experiments simulate: given on the command line, kept in a sharded sweep's
/// partial results so that the merge replays the same experiment.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct BuildingSpec {
    /// `experiment building`'s world.
    pub world: Option<String>,
    /// Its ground-truth image.
    pub labels: Option<String>,
    /// The simulator.
    pub sim: SimConfig,
    /// Cases, split and tours.
    pub cfg: BuildingConfig,
    /// Grid sets (`None`: 3, 1 in a quick run).
    pub sets: Option<u64>,
    /// The folder of the shared plans.
    pub plans: String,
    /// The folder of the shared real logs.
    #[serde(default = "default_logs")]
    pub logs: String,
    /// Also run the particle filter on the tours (`--particles`).
    #[serde(default)]
    pub particles: bool,
    /// Also sense the plans' furnished images (`--furniture`).
    #[serde(default)]
    pub furniture: bool,
}

fn default_logs() -> String {
    "../shared/data/carmen".into()
}

impl Default for BuildingSpec {
    fn default() -> Self {
        Self {
            world: None,
            labels: None,
            sim: SimConfig::default(),
            cfg: BuildingConfig::default(),
            sets: None,
            plans: "../shared/data/floorplans".into(),
            logs: default_logs(),
            particles: false,
            furniture: false,
        }
    }
}

impl BuildingSpec {
    /// The spec of the command line.
    pub fn from_args(a: &ExperimentArgs) -> Result<Self> {
        let b = &a.building;
        let sim = crate::config::sim_config(&a.sensor)?;
        let mut cfg = BuildingConfig { cases: b.cases, stored: b.stored, ..BuildingConfig::default() };
        cfg.tours.tours = b.tours;
        cfg.tours.length = b.tour_length;
        cfg.tours.stay = b.stay;
        cfg.tours.seed = a.seed;
        anyhow::ensure!(
            (0.0..1.0).contains(&b.stay),
            "--stay must be at least 0 and below 1, found {}",
            b.stay
        );
        anyhow::ensure!((2..=1000).contains(&b.cases), "--cases must be 2 to 1000, found {}", b.cases);
        anyhow::ensure!((1..=100_000).contains(&b.tours), "--tours must be 1 to 100000, found {}", b.tours);
        anyhow::ensure!(
            (1..=1000).contains(&b.tour_length),
            "--tour-length must be 1 to 1000, found {}",
            b.tour_length
        );
        if let Some(s) = b.sets {
            anyhow::ensure!((1..=100).contains(&s), "--sets must be 1 to 100, found {s}");
        }
        cfg.validate().context("--stored")?;
        Ok(Self {
            world: b.world.clone(),
            labels: b.labels.as_ref().map(|p| p.display().to_string()),
            sim,
            cfg,
            sets: b.sets,
            particles: b.particles,
            furniture: b.furniture,
            plans: b.plans.display().to_string(),
            logs: b.logs.display().to_string(),
        })
    }

    /// Whether the command line moved any building option from its default (paper experiments refuse).
    pub fn is_default(&self, seed: u64) -> bool {
        let mut d = Self::default();
        d.cfg.tours.seed = seed;
        // The particle filter adds a method, the furnished plans add studies; they move nothing the
        // other experiments compute.
        d.particles = self.particles;
        d.furniture = self.furniture;
        *self == d
    }

    pub(super) fn sets(&self, quick: bool) -> u64 {
        self.sets.unwrap_or(if quick { 1 } else { 3 })
    }

    /// The plan files of the shared plans: `(yaml path, stem)`, each checked to be there.
    pub(super) fn shared_plans(&self) -> Result<Vec<(String, &'static str)>> {
        let dir = Path::new(&self.plans);
        if !dir.is_dir() {
            bail!(
                "floor plans folder {} not found: the building experiments read the four shared plans from it (give --plans DIR)",
                dir.display()
            );
        }
        SHARED_PLANS
            .iter()
            .map(|stem| {
                let p = dir.join(format!("{stem}.yaml"));
                anyhow::ensure!(p.is_file(), "floor plan {} not found", p.display());
                Ok((p.display().to_string(), *stem))
            })
            .collect()
    }
}

/// The laser variant of a simulator configuration (same strategy, poses and seed).
pub(super) fn with_laser(sim: &SimConfig) -> SimConfig {
    SimConfig { laser: Some(LaserConfig::default()), ..sim.clone() }
}

pub(super) fn sensor_name(sim: &SimConfig) -> &'static str {
    if sim.laser.is_some() {
        "laser"
    } else {
        "sonar"
    }
}

pub(super) fn condition(
    world: &str,
    labels: Option<&str>,
    sim: &SimConfig,
    cases: usize,
    set: u64,
    rotation: Option<RotationSearch>,
) -> Condition {
    aligned_condition(world, labels, sim, cases, set, rotation, false)
}

fn aligned_condition(
    world: &str,
    labels: Option<&str>,
    sim: &SimConfig,
    cases: usize,
    set: u64,
    rotation: Option<RotationSearch>,
    align_walls: bool,
) -> Condition {
    let error = match sim.noise {
        sonar_sim::NoiseModel::UniformRelative { error } => error,
        sonar_sim::NoiseModel::GaussianRelative { sigma } => sigma,
    };
    Condition {
        world: world.into(),
        strategy: sim.strategy.name().into(),
        error,
        set,
        storage: Storage::Default,
        metric: Metric::LPS,
        overrides: Overrides { rotation, align_walls, ..Overrides::default() },
        labels: labels.map(str::to_string),
        sim: Some(sim.clone()),
        cases: Some(cases),
    }
}

/// One building study to run: a world, a simulator, and the file stem of its pictures.
struct Study {
    world: String,
    labels: Option<String>,
    sim: SimConfig,
    stem: String,
}

fn studies(kind: crate::args::ExperimentKind, spec: &BuildingSpec, quick: bool) -> Result<Vec<Study>> {
    let bare = bare_studies(kind, spec, quick)?;
    if !spec.furniture {
        return Ok(bare);
    }
    // Each plan's furnished twin right after it (built-in worlds have no furniture image, a furnished
    // world is its own twin), each loaded once now so that a missing image stops the run before any
    // study does.
    let mut out = Vec::with_capacity(2 * bare.len());
    for s in bare {
        let is_plan = s.world.ends_with(".yaml") || s.world.ends_with(".yml");
        let is_plan = is_plan && !s.world.starts_with("furnished:");
        if is_plan {
            world_with(&format!("furnished:{}", s.world), s.labels.as_deref())?;
        }
        let twin = is_plan.then(|| Study {
            world: format!("furnished:{}", s.world),
            labels: s.labels.clone(),
            sim: s.sim.clone(),
            stem: format!("{}-furnished", s.stem),
        });
        out.push(s);
        out.extend(twin);
    }
    Ok(out)
}

fn bare_studies(kind: crate::args::ExperimentKind, spec: &BuildingSpec, quick: bool) -> Result<Vec<Study>> {
    use crate::args::ExperimentKind as K;
    Ok(match kind {
        K::Building => {
            let world = spec.world.clone().context(
                "experiment building needs --world (a built-in name, building:N, or a map_server .yaml plan)",
            )?;
            let stem = Path::new(&world)
                .file_stem()
                .map(|s| s.to_string_lossy().replace(':', "-"))
                .unwrap_or_else(|| "building".into());
            // `furnished:PLAN.yaml`: the plan's stem, marked, so its files do not take the bare plan's.
            let stem = if world.starts_with("furnished:") {
                format!("{}-furnished", stem.trim_start_matches("furnished-"))
            } else {
                stem
            };
            vec![Study {
                world,
                labels: spec.labels.clone(),
                sim: spec.sim.clone(),
                stem: format!("building-{stem}"),
            }]
        }
        K::Buildings => spec
            .shared_plans()?
            .into_iter()
            .flat_map(|(yaml, stem)| {
                let sonar = SimConfig { laser: None, ..spec.sim.clone() };
                // A quick run leaves the laser out.
                let sims = if quick { vec![sonar] } else { vec![sonar.clone(), with_laser(&sonar)] };
                sims.into_iter()
                    .map(|sim| Study {
                        world: yaml.clone(),
                        labels: None,
                        stem: format!("building-{stem}-{}", sensor_name(&sim)),
                        sim,
                    })
                    .collect::<Vec<_>>()
            })
            .collect(),
        _ => Vec::new(),
    })
}

/// The conditions (score matrices) of the building experiments of `kind`, in the order they ask.
pub fn conditions(
    kind: crate::args::ExperimentKind,
    quick: bool,
    spec: &BuildingSpec,
) -> Result<Vec<Condition>> {
    let mut out = Vec::new();
    for s in studies(kind, spec, quick)? {
        for set in 0..spec.sets(quick) {
            out.push(condition(&s.world, s.labels.as_deref(), &s.sim, spec.cfg.cases, set, None));
        }
    }
    if kind == crate::args::ExperimentKind::Compass {
        for c in compass_cases(spec, quick)? {
            out.push(c.condition);
        }
    }
    Ok(out)
}

pub(super) fn pct(v: f64) -> String {
    if v.is_finite() {
        format!("{:.1}%", 100.0 * v)
    } else {
        "-".into()
    }
}

/// Mean and 95% interval over grid sets of one number (a fraction: clamped to 0..1).
pub(super) fn over_sets(v: &[f64]) -> (f64, [f64; 2]) {
    placestudy::stats::fraction_ci95(v)
}

pub(super) fn pm(v: &[f64]) -> String {
    let (m, ci) = over_sets(v);
    if v.len() > 1 {
        format!("{} ({} to {})", pct(m), pct(ci[0]), pct(ci[1]))
    } else {
        pct(m)
    }
}

/// A method's accuracy per grid set at step 1, at step 5 (or the last) and over every step.
type StepRow = (Method, Vec<f64>, Vec<f64>, Vec<f64>);
/// Stored grids per room, and the top-1 and top-5 accuracy of each grid set.
type CurveRow = (usize, Vec<f64>, Vec<f64>);

/// What a study reports upwards (for the summary table of several plans).
pub struct Summary {
    pub title: String,
    pub rooms: usize,
    pub loo_top1: Vec<f64>,
    /// Per method: accuracy at step 1, at step 5 (or the last), over all steps; per grid set.
    pub steps: Vec<StepRow>,
    pub ece: Vec<(Method, f64)>,
    /// Per method, the mean accuracy at every step.
    pub per_step: Vec<(Method, Vec<f64>)>,
    pub grids: usize,
    /// Sensing alone on the test cases, per grid set: best match, averaging, place maps (raw score,
    /// footprint similarity).
    pub rules: Vec<[f64; 4]>,
    /// The plan's ceiling: share of rooms with a twin, best accuracy sensing alone could reach.
    pub ceiling: (f64, f64),
    /// Kidnapped tours: accuracy in the third room after the carry (odometry-aided filter, place maps
    /// + odometry, sensing alone), means over grid sets.
    pub kidnapped: (f64, f64, f64),
}

impl Summary {
    fn at5(&self, m: Method) -> f64 {
        self.steps.iter().find(|s| s.0 == m).map_or(f64::NAN, |s| over_sets(&s.2).0)
    }
}

pub(super) fn check_world(w: &World) -> Result<()> {
    if w.places.is_empty() {
        bail!(
            "world {} has no places: a map_server plan needs its ground-truth rooms (--labels GT.png, a segmentation image whose white regions are the rooms; by default NAME_gt_segmentation.png beside the plan's image)",
            w.name
        );
    }
    if w.places.len() < 2 {
        bail!("world {} has one place ({}): recognising places needs at least two", w.name, w.places[0].name);
    }
    Ok(())
}

/// Runs one building study over every grid set and writes its pictures, JSON and report section.
fn study(r: &mut Runner, out: &mut Output, s: &Study, number: &str) -> Result<Summary> {
    let w = world_with(&s.world, s.labels.as_deref())?;
    check_world(&w)?;
    let spec = r.spec.clone();
    let sets = spec.sets(r.quick);
    let mut results: Vec<BuildingResult> = Vec::new();
    let mut seconds = (0.0, 0.0, 0.0);
    let mut fusing = 0.0;
    let mut particles = Vec::new();
    for set in 0..sets {
        let c = condition(&s.world, s.labels.as_deref(), &s.sim, spec.cfg.cases, set, None);
        let m = r.matrix(&c)?;
        particles.extend(r.particle_tours.get(&c.key()).cloned());
        let maps = r.place_maps(&c)?;
        if let Some((a, b)) = r.seconds.get(&c.key()) {
            seconds.0 += a;
            seconds.1 += b;
        }
        fusing += r.place_map_seconds.get(&c.key()).copied().unwrap_or(0.0);
        let mut cfg = spec.cfg;
        cfg.tours.seed = r.seed.wrapping_add(set);
        let started = std::time::Instant::now();
        results.push(
            building_study(&m, &w.adjacency, &cfg, maps.as_deref())
                .with_context(|| format!("building study of {}", w.name))?,
        );
        seconds.2 += started.elapsed().as_secs_f64();
    }
    let k = w.places.len();
    let title = format!("{} ({} rooms, {})", w.name, k, sensor_name(&s.sim));
    let ceiling_key = format!("{}|{:?}", s.world, s.labels);
    let fresh = !r.ceilings.contains_key(&ceiling_key);
    let ceiling = r.ceiling(&ceiling_key, &w)?;
    if fresh {
        let secs = r.ceilings.get(&ceiling_key).map_or(0.0, |c| c.1);
        out.costs.push(format!(
            "| {}: ceiling of sensing alone (rooms' complete maps) | {} | {} | {secs:.1} | - |\n",
            w.name,
            ceiling.rooms,
            ceiling.rooms * ceiling.rooms
        ));
    }
    // Learning curve over stored grids per room.
    let curve_pts: Vec<CurveRow> = (0..spec.cfg.stored)
        .map(|i| {
            (
                i + 1,
                results.iter().map(|x| x.curve[i].accuracy).collect(),
                results.iter().map(|x| x.curve[i].top5).collect(),
            )
        })
        .collect();
    let band = |v: &[f64]| over_sets(v).1;
    let curve_series = |name: &str, pick: &dyn Fn(&CurveRow) -> &Vec<f64>| Series {
        name: name.into(),
        points: curve_pts.iter().map(|p| (p.0 as f64, over_sets(pick(p)).0)).collect(),
        band: (sets > 1).then(|| {
            curve_pts
                .iter()
                .map(|p| {
                    let b = band(pick(p));
                    (b[0], b[1])
                })
                .collect()
        }),
        dashed: false,
    };
    out.chart(
        &format!("{}-curve", s.stem),
        &Chart {
            title: format!("Learning: {title}"),
            x_label: "grids stored per room".into(),
            y_label: "accuracy on test cases".into(),
            y_range: (0.0, 1.0),
            series: vec![curve_series("top-1", &|p| &p.1), curve_series("top-5", &|p| &p.2)],
        },
    )?;
    // Tours: accuracy against the step.
    let methods: Vec<Method> = Method::ALL
        .iter()
        .copied()
        .filter(|m| results.iter().all(|x| x.tours.method(*m).is_some()))
        .collect();
    let len = spec.cfg.tours.length;
    let step_of = |m: Method, t: usize| -> Vec<f64> {
        results
            .iter()
            .filter_map(|x| x.tours.method(m).and_then(|r| r.per_step.get(t)).map(|p| p.accuracy))
            .collect()
    };
    let shown = [
        Method::Sensing,
        Method::PaperMarkov,
        Method::Hmm,
        Method::HmmSmoothed,
        Method::Odometry,
        Method::OdometrySmoothed,
        Method::PlaceMapsOdometry,
    ];
    let tour_series: Vec<Series> = shown
        .iter()
        .filter(|m| methods.contains(m))
        .map(|&m| Series {
            name: m.name().into(),
            points: (0..len).map(|t| ((t + 1) as f64, over_sets(&step_of(m, t)).0)).collect(),
            band: (sets > 1 && matches!(m, Method::Sensing | Method::Odometry)).then(|| {
                (0..len)
                    .map(|t| {
                        let b = band(&step_of(m, t));
                        (b[0], b[1])
                    })
                    .collect()
            }),
            dashed: false,
        })
        .collect();
    out.chart(
        &format!("{}-tours", s.stem),
        &Chart {
            title: format!("Tours: {title}"),
            x_label: "step along the tour (rooms sensed)".into(),
            y_label: "top-1 accuracy".into(),
            y_range: (0.0, 1.0),
            series: tour_series,
        },
    )?;
    // Reliability.
    let pooled: Vec<(Method, f64, Vec<ReliabilityBin>)> = methods
        .iter()
        .map(|&m| {
            let bins: Vec<&[ReliabilityBin]> =
                results.iter().filter_map(|x| x.tours.method(m)).map(|r| r.reliability.as_slice()).collect();
            let (ece, b) = placestudy::stats::pool_bins(&bins);
            (m, ece, b)
        })
        .collect();
    let mut rel_series: Vec<Series> = pooled
        .iter()
        .filter(|(m, _, _)| {
            matches!(
                m,
                Method::Sensing
                    | Method::SensingCalibrated
                    | Method::Hmm
                    | Method::Odometry
                    | Method::PlaceMapsOdometry
            )
        })
        .map(|(m, ece, bins)| Series {
            name: format!(
                "{}: ECE {:.3}",
                match m {
                    Method::Sensing => "sensing",
                    Method::SensingCalibrated => "calibrated",
                    Method::Hmm => "HMM",
                    Method::PlaceMapsOdometry => "place maps",
                    _ => "odometry-aided",
                },
                ece
            ),
            points: bins.iter().filter(|b| b.count >= 5).map(|b| (b.confidence, b.accuracy)).collect(),
            band: None,
            dashed: false,
        })
        .collect();
    rel_series.push(Series {
        name: "perfect calibration".into(),
        points: vec![(0.0, 0.0), (1.0, 1.0)],
        band: None,
        dashed: true,
    });
    out.chart(
        &format!("{}-reliability", s.stem),
        &Chart {
            title: format!("Reliability: {title}"),
            x_label: "stated probability of the answer (bins of 0.1, 5+ answers)".into(),
            y_label: "observed accuracy".into(),
            y_range: (0.0, 1.0),
            series: rel_series,
        },
    )?;
    // The plan coloured by accuracy, with the worst confusions.
    let per_place: Vec<f64> =
        (0..k).map(|p| results.iter().map(|x| x.per_place[p]).sum::<f64>() / results.len() as f64).collect();
    let mut confusion = vec![vec![0usize; k]; k];
    for x in &results {
        for (i, row) in x.confusion.iter().enumerate() {
            for (j, c) in row.iter().enumerate() {
                confusion[i][j] += c;
            }
        }
    }
    let mut worst: Vec<(usize, usize, f64)> = Vec::new();
    for (i, row) in confusion.iter().enumerate() {
        let total = row.iter().sum::<usize>().max(1) as f64;
        for (j, &c) in row.iter().enumerate() {
            if i != j && c > 0 {
                worst.push((i, j, c as f64 / total));
            }
        }
    }
    worst.sort_by(|a, b| b.2.total_cmp(&a.2).then(a.0.cmp(&b.0)).then(a.1.cmp(&b.1)));
    let arrows: Vec<(usize, usize, f64)> = worst.iter().copied().filter(|w| w.2 >= 0.25).take(8).collect();
    let png = crate::draw::plan::render_accuracy(&w, &per_place, &arrows, 1100)?.to_png()?;
    out.files.push((format!("{}-plan.png", s.stem), png));
    // Numbers.
    let loo1: Vec<f64> = results.iter().map(|x| x.loo_top1).collect();
    let loo5: Vec<f64> = results.iter().map(|x| x.loo_top5).collect();
    let loc: Vec<f64> = results.iter().filter_map(|x| x.localisation_error_m).collect();
    let grids = k * spec.cfg.cases * sets as usize;
    let registrations = (k * spec.cfg.cases).pow(2) * sets as usize;
    let at5 = 5.min(len) - 1;
    let steps: Vec<StepRow> = methods
        .iter()
        .map(|&m| {
            let all: Vec<f64> =
                results.iter().filter_map(|x| x.tours.method(m)).map(|r| r.accuracy).collect();
            (m, step_of(m, 0), step_of(m, at5), all)
        })
        .collect();
    let comps = &results[0].tours.components;
    let isolated: Vec<String> = results[0].tours.isolated.iter().map(|&p| w.places[p].name.clone()).collect();
    let mut sec = format!("### {number} {title}\n\n");
    writeln!(
        sec,
        "{} rooms, {} cases per room ({} stored, {} tested), {} grid set(s), {} tours of {} rooms per set; {} sensing, {}, error {:.2}. \
Leave-one-out over all cases: **top-1 {}**, top-5 {}; localisation error of the right answers {}. \
Cost: {} grids, {} registrations (the seconds are in COSTS.md).\n",
        k,
        spec.cfg.cases,
        spec.cfg.stored,
        spec.cfg.cases - spec.cfg.stored,
        sets,
        spec.cfg.tours.tours,
        len,
        sensor_name(&s.sim),
        s.sim.strategy.name(),
        match s.sim.noise { sonar_sim::NoiseModel::UniformRelative { error } => error, sonar_sim::NoiseModel::GaussianRelative { sigma } => sigma },
        pm(&loo1),
        pm(&loo5),
        if loc.is_empty() { "-".into() } else { format!("{:.2} m", loc.iter().sum::<f64>() / loc.len() as f64) },
        grids,
        registrations
    )
    .ok();
    out.costs.push(if r.cached_only {
        format!("| {title} | {grids} | {registrations} | computed in shards, not timed here | - |\n")
    } else {
        format!(
            "| {title} | {grids} | {registrations} | {:.1} / {:.1} / {:.2} | {fusing:.1} |\n",
            seconds.0, seconds.1, seconds.2
        )
    });
    if comps.len() > 1 {
        writeln!(
            sec,
            "The doorway graph has {} parts (largest {} rooms); tours stay in the part they start in. Rooms without a door, never toured: {}.\n",
            comps.len(),
            comps[0].len(),
            if isolated.is_empty() { "none".into() } else { isolated.join(", ") }
        )
        .ok();
    }
    writeln!(sec, "![learning]({0}-curve.png) ![tours]({0}-tours.png)\n\n![plan]({0}-plan.png) ![reliability]({0}-reliability.png)\n", s.stem).ok();
    sec.push_str("| method | step 1 | step 5 | every step | ECE |\n| --- | --- | --- | --- | --- |\n");
    for (m, s1, s5, all) in &steps {
        let ece = pooled.iter().find(|p| p.0 == *m).map_or(f64::NAN, |p| p.1);
        writeln!(sec, "| {} | {} | {} | {} | {:.3} |", m.name(), pm(s1), pm(s5), pm(all), ece).ok();
    }
    let particles_ran = spec.particles && particles.len() == results.len() && !particles.is_empty();
    if particles_ran {
        let at = |t: usize| -> Vec<f64> {
            particles.iter().filter_map(|p| p.0.per_step.get(t).map(|s| s.accuracy)).collect()
        };
        let all: Vec<f64> = particles.iter().map(|p| p.0.accuracy).collect();
        let bins: Vec<&[ReliabilityBin]> = particles.iter().map(|p| p.0.reliability.as_slice()).collect();
        let ece = placestudy::stats::pool_bins(&bins).0;
        writeln!(
            sec,
            "| particle filter (MCL) | {} | {} | {} | {ece:.3} |",
            pm(&at(0)),
            pm(&at(at5)),
            pm(&all)
        )
        .ok();
        let errors: Vec<f64> = {
            let mut v: Vec<f64> =
                particles.iter().flat_map(|p| p.0.position_errors_m.iter().copied()).collect();
            v.sort_by(f64::total_cmp);
            v
        };
        let q = |f: f64| errors.get(((errors.len().max(1) - 1) as f64 * f).round() as usize).copied();
        let (secs, steps) = particles.iter().fold((0.0, 0), |a, p| (a.0 + p.1, a.1 + p.2));
        writeln!(
            sec,
            "\nThe particle filter (`--particles`, placelib::mcl, {} particles): Monte Carlo localisation over (room, position in the world frame), the rooms' place maps fused from their stored cases at their true poses, moved by the same noisy odometry, weighed by the query's footprint similarity at the best shift within {} cells of each particle, a tenth of the particles drawn from the query's global registrations. Position error of its right answers over every step: median {}, 95th percentile {} (goals 0.10 m and 0.30 m); {steps} filter steps (their seconds are in COSTS.md).",
            placelib::mcl::MclConfig::default().particles,
            placelib::mcl::MclConfig::default().window_cells,
            q(0.5).map_or("-".into(), |v| format!("{v:.2} m")),
            q(0.95).map_or("-".into(), |v| format!("{v:.2} m")),
        )
        .ok();
        out.costs.push(format!(
            "| {title}: particle filter on the tours ({steps} steps, {:.1} ms a step, both cores) | - | - | {secs:.1} | - |\n",
            1000.0 * secs / steps.max(1) as f64
        ));
        if let (Some(first), sonar_sim::world::Geometry::Raster(_)) = (particles.first(), &w.geometry) {
            let shown: Vec<usize> =
                [0usize, 1, 2, 4].into_iter().filter(|&t| t < first.0.first_tour.len()).collect();
            let steps: Vec<crate::draw::overlay::TourStep> = shown
                .iter()
                .map(|&t| {
                    let s = &first.0.first_tour[t];
                    let v = |p: [f64; 2]| sensorlog::Vec2::new(p[0], p[1]);
                    crate::draw::overlay::TourStep {
                        truth_m: v(s.truth_m),
                        estimate_m: v(s.estimate_m),
                        particles_m: s.particles_m.iter().map(|&p| v(p)).collect(),
                        label: format!(
                            "step {}: in {}, named {} (p {:.2}), {:.2} m off",
                            t + 1,
                            w.places[s.room].name,
                            w.places[s.guess].name,
                            s.probability,
                            (s.estimate_m[0] - s.truth_m[0]).hypot(s.estimate_m[1] - s.truth_m[1])
                        ),
                    }
                })
                .collect();
            let img = crate::draw::overlay::tour_particles(
                &w,
                &steps,
                &format!("Particle filter along the first tour of set 1, the particles after each step drawn: {title}"),
            )?;
            out.files.push((format!("{}-particles.png", s.stem), img.to_png()?));
            writeln!(sec, "\n![particles]({}-particles.png)", s.stem).ok();
        }
    } else if spec.particles {
        sec.push_str("\nThe particle filter was asked for but did not run here: it needs the grids, which partial results of shards do not carry.\n");
    }
    let kid = |m: Method| -> Vec<Vec<f64>> {
        results
            .iter()
            .filter_map(|x| x.tours.kidnapped.iter().find(|k| k.method == m).map(|k| k.accuracy.clone()))
            .collect()
    };
    let kid_from = results.first().and_then(|x| x.tours.kidnapped.first()).map(|k| k.from_step);
    if let Some(from) = kid_from {
        writeln!(
            sec,
            "\nKidnapped: on {} more tours per set the robot is carried to a random room after step {} (its odometry sees no motion across the carry); accuracy in the rooms after ({}):\n\n| method | 1st room after | 2nd | 3rd |\n| --- | --- | --- | --- |",
            spec.cfg.tours.tours,
            from - 1,
            if results.len() > 1 { "means over sets, 95% intervals" } else { "one grid set: no interval" }
        )
        .ok();
        for m in [Method::Sensing, Method::Hmm, Method::Odometry, Method::PlaceMapsOdometry] {
            let v = kid(m);
            if v.len() != results.len() || v.iter().any(|a| a.len() < 3) {
                continue;
            }
            let at = |t: usize| pm(&v.iter().map(|a| a[t]).collect::<Vec<f64>>());
            writeln!(sec, "| {} | {} | {} | {} |", m.name(), at(0), at(1), at(2)).ok();
        }
        if particles_ran && particles.iter().all(|p| p.0.kidnapped.len() >= 3 && p.0.kidnap_from_step == from)
        {
            let at = |t: usize| pm(&particles.iter().map(|p| p.0.kidnapped[t]).collect::<Vec<f64>>());
            writeln!(sec, "| particle filter (MCL) | {} | {} | {} |", at(0), at(1), at(2)).ok();
        }
    }
    let rules: Vec<&placestudy::placemaps::SensingRules> =
        results.iter().filter_map(|x| x.sensing.as_ref()).collect();
    if rules.len() == results.len() && !rules.is_empty() {
        writeln!(
            sec,
            "\nSensing alone on the {} test cases of each set ({} stored per room), four rules over the same stored grids: \
best match and averaging register the query against each stored grid; **place maps** fuse each room's stored grids at their poses \
along the training route into one map and register the query against the maps (the position is in the room's map frame), rooms ranked by the raw score \
or by the similarity on the query's footprint (the score over the geometric mean of the query's self score and the map's on the cells the query knows).\n",
            rules[0].tests, spec.cfg.stored
        )
        .ok();
        sec.push_str("| rule | top-1 | median error of the right answers | 95th percentile |\n| --- | --- | --- | --- |\n");
        type Pick = fn(&placestudy::placemaps::SensingRules) -> &placestudy::placemaps::RuleResult;
        let pick: [(&str, Pick); 4] = [
            ("best match", |r| &r.best_match),
            ("averaging", |r| &r.averaging),
            ("place maps, raw score", |r| &r.place_maps),
            ("place maps, similarity on the query's footprint", |r| &r.place_maps_footprint),
        ];
        for (name, f) in pick {
            let acc: Vec<f64> = rules.iter().map(|r| f(r).accuracy).collect();
            let metres = |v: Vec<f64>| {
                if v.is_empty() {
                    "-".to_string()
                } else {
                    format!("{:.2} m", v.iter().sum::<f64>() / v.len() as f64)
                }
            };
            writeln!(
                sec,
                "| {name} | {} | {} | {} |",
                pm(&acc),
                metres(rules.iter().filter_map(|r| f(r).median_error_m).collect()),
                metres(rules.iter().filter_map(|r| f(r).p95_error_m).collect()),
            )
            .ok();
        }
    }
    {
        let named: Vec<String> = (0..k)
            .filter(|&p| !ceiling.twins[p].is_empty())
            .map(|p| {
                let t: Vec<&str> = ceiling.twins[p].iter().map(|&q| w.places[q].name.as_str()).collect();
                format!("{} ~ {}", w.places[p].name, t.join(", "))
            })
            .collect();
        writeln!(
            sec,
            "\n**The ceiling of sensing alone** (from the plan: each room's complete noise-free map, a 360-degree laser from every {:.1} m of its free floor, registered against every other room's; twins score at least {:.0}% of their own self score against each other both ways, identical up to the cells they fall on): {} of {} rooms have a twin{}; sensing alone can reach at most **{}** top-1 with every room queried equally often (the leave-one-out above: {}). Near twins are no bound (the sensor still tells many apart: sensing along the tours above can do better than their share would allow); to set beside the most confused pairs below: {}.\n",
            placestudy::ceiling::CeilingConfig::default().spacing_m,
            100.0 * placestudy::ceiling::CeilingConfig::default().twin_share,
            (ceiling.twin_share * ceiling.rooms as f64).round(),
            ceiling.rooms,
            if named.is_empty() { String::new() } else { format!(" ({})", named.join("; ")) },
            pct(ceiling.best_accuracy),
            pm(&loo1),
            ceiling
                .sensitivity
                .iter()
                .map(|x| format!("at {:.0}% of the self score, {} of the rooms have a near twin", 100.0 * x[0], pct(x[1])))
                .collect::<Vec<_>>()
                .join("; "),
        )
        .ok();
    }
    sec.push_str("\nMost confused (leave-one-out, all grid sets):\n\n| room | taken for | rate |\n| --- | --- | --- |\n");
    for (i, j, rate) in worst.iter().take(6) {
        writeln!(sec, "| {} | {} | {} |", w.places[*i].name, w.places[*j].name, pct(*rate)).ok();
    }
    sec.push('\n');
    out.sections.push(sec);
    if !r.cached_only {
        out.timings.insert(
            s.stem.clone(),
            json!({"simulate_and_build_s": seconds.0, "score_s": seconds.1, "replay_s": seconds.2, "place_maps_s": fusing}),
        );
    }
    out.json.insert(
        s.stem.clone(),
        json!({
            "world": w.name, "plan": s.world, "sensor": sensor_name(&s.sim), "simulator": s.sim,
            "protocol": spec.cfg, "sets": sets, "rooms": k, "places": w.places.iter().map(|p| &p.name).collect::<Vec<_>>(),
            "adjacency": w.adjacency,
            "registrations": registrations,
            "results": results,
            // Per grid set, with --particles (its first tour's particles too, for pictures of your own).
            "particle_filter": particles.iter().map(|p| &*p.0).collect::<Vec<_>>(),
        }),
    );
    Ok(Summary {
        title,
        rooms: k,
        loo_top1: loo1,
        steps,
        ece: pooled.iter().map(|p| (p.0, p.1)).collect(),
        per_step: methods
            .iter()
            .map(|&m| (m, (0..len).map(|t| over_sets(&step_of(m, t)).0).collect()))
            .collect(),
        grids,
        ceiling: (ceiling.twin_share, ceiling.best_accuracy),
        kidnapped: {
            let third = |m: Method| {
                let v: Vec<f64> = kid(m).iter().filter_map(|a| a.get(2).copied()).collect();
                if v.is_empty() {
                    f64::NAN
                } else {
                    v.iter().sum::<f64>() / v.len() as f64
                }
            };
            (third(Method::Odometry), third(Method::PlaceMapsOdometry), third(Method::Sensing))
        },
        rules: results
            .iter()
            .filter_map(|x| x.sensing.as_ref())
            .map(|r| {
                [
                    r.best_match.accuracy,
                    r.averaging.accuracy,
                    r.place_maps.accuracy,
                    r.place_maps_footprint.accuracy,
                ]
            })
            .collect(),
    })
}

/// `experiment building`: one world.
pub fn building(r: &mut Runner, out: &mut Output) -> Result<()> {
    let list = studies(crate::args::ExperimentKind::Building, &r.spec, r.quick)?;
    out.sections.push("## 7. A building\n\n".into());
    // Two subsections a world (its study, its rooms never seen): the bare plan, then its furnished twin.
    for (i, s) in list.iter().enumerate() {
        study(r, out, s, &format!("7.{}", 2 * i + 1))?;
        let number = format!("7.{}", 2 * i + 2);
        super::openset::building_open_set(r, out, &s.world, s.labels.as_deref(), &s.sim, &s.stem, &number)?;
    }
    Ok(())
}

/// `experiment buildings`: the four shared plans, sonar and laser, and a summary against the goals.
pub fn buildings(r: &mut Runner, out: &mut Output) -> Result<()> {
    let list = studies(crate::args::ExperimentKind::Buildings, &r.spec, r.quick)?;
    let at = out.sections.len();
    let mut summaries = Vec::new();
    for (i, s) in list.iter().enumerate() {
        summaries.push(study(r, out, s, &format!("7.{}", i + 1))?);
    }
    let mut head =
        String::from("## 7. Real buildings: the shared floor plans, sensing alone and along tours\n\n");
    head.push_str("The IPA room-segmentation plans (../shared/data/floorplans; rooms from their ground-truth images, doors from where two rooms meet). \
Every case is sensed at a random free pose of its room; the first cases of every room are stored, the others are tested. \
A tour walks through doors at random and senses one test case in each room it enters; the odometry between successive cases has 5 cm + 5% drift and 2 degrees of heading drift. \
The HMM's likelihood is calibrated from leave-one-out matches among the stored grids only: each room's best score relative to the query's best room (raw scores grow with the size of the grids), through a softmax whose temperature is fitted by maximum likelihood. \
The odometry-aided filter keeps, for every room hypothesis, where the robot is (fixed by a registration that agrees with the odometry, else dead-reckoned) and weighs each door by how well the next registration agrees. \
Intervals are 95% over grid sets (independent draws of every case; Student's t, clamped to 0-100%; three sets make them wide). \
A tour never stays in a room, and most doors join a room to a corridor or hall, so odd and even steps alternate between rooms and the corridors that join them: the curves zigzag, and *every step* is the mean over all ten.\n\n");
    head.push_str("| plan | rooms | grids | leave-one-out top-1 | sensing, step 5 | paper's scheme, step 5 | HMM, step 5 | odometry-aided, step 5 | place maps + odometry, step 5 | ECE HMM | ECE odometry | ECE place maps + odometry |\n| --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- |\n");
    for s in &summaries {
        let ece = |m: Method| s.ece.iter().find(|e| e.0 == m).map_or("-".into(), |e| format!("{:.3}", e.1));
        writeln!(
            head,
            "| {} | {} | {} | {} | {} | {} | {} | {} | {} | {} | {} | {} |",
            s.title,
            s.rooms,
            s.grids,
            pm(&s.loo_top1),
            pct(s.at5(Method::Sensing)),
            pct(s.at5(Method::PaperMarkov)),
            pct(s.at5(Method::Hmm)),
            pct(s.at5(Method::Odometry)),
            pct(s.at5(Method::PlaceMapsOdometry)),
            ece(Method::Hmm),
            ece(Method::Odometry),
            ece(Method::PlaceMapsOdometry)
        )
        .ok();
    }
    head.push('\n');
    if summaries.iter().all(|s| !s.rules.is_empty()) {
        head.push_str("Sensing alone on the test cases, the same stored grids under four rules (best match, averaging, and the rooms' place maps ranked by raw score or by similarity on the query's footprint; sections below for each plan):\n\n| plan | best match | averaging | place maps, raw | place maps, footprint | best place-map rule - best match | rooms with a twin | ceiling of sensing alone |\n| --- | --- | --- | --- | --- | --- | --- | --- |\n");
        for s in &summaries {
            let col = |i: usize| s.rules.iter().map(|r| r[i]).collect::<Vec<f64>>();
            let mean = |v: Vec<f64>| v.iter().sum::<f64>() / v.len().max(1) as f64;
            let gain = mean(col(2)).max(mean(col(3))) - mean(col(0));
            writeln!(
                head,
                "| {} | {} | {} | {} | {} | {:+.1} points | {} | {} |",
                s.title,
                pm(&col(0)),
                pm(&col(1)),
                pm(&col(2)),
                pm(&col(3)),
                100.0 * gain,
                pct(s.ceiling.0),
                pct(s.ceiling.1)
            )
            .ok();
        }
        head.push('\n');
    }
    head.push_str(&goals(&summaries));
    out.sections.insert(at, head);
    Ok(())
}

/// The steps (from 1) at which the accuracy `a` is below `b`.
fn steps_below(a: &[f64], b: &[f64]) -> Vec<String> {
    a.iter().zip(b).enumerate().filter(|(_, (x, y))| x < y).map(|(t, _)| (t + 1).to_string()).collect()
}

/// The goals, checked against the numbers.
fn goals(summaries: &[Summary]) -> String {
    let mut s =
        String::from("Against the goals (sonar rows; each sentence computed from the numbers above):\n\n");
    for x in summaries.iter().filter(|x| x.title.ends_with("sonar)")) {
        let (sense, hmm, odo) = (x.at5(Method::Sensing), x.at5(Method::Hmm), x.at5(Method::Odometry));
        let curve = |m: Method| x.per_step.iter().find(|p| p.0 == m).map(|p| p.1.clone()).unwrap_or_default();
        let (hs, ss) = (curve(Method::Hmm), curve(Method::Sensing));
        let below = steps_below(&hs, &ss);
        writeln!(
            s,
            "- {}: odometry-aided {} at step 5 ({} the 95% goal); HMM {} against sensing {} ({:+.1} points, goal +10); the HMM {}.",
            x.title,
            pct(odo),
            if odo >= 0.95 { "meets" } else { "misses" },
            pct(hmm),
            pct(sense),
            100.0 * (hmm - sense),
            if below.is_empty() { "is at no step below sensing alone".to_string() } else { format!("falls below sensing alone at step(s) {}", below.join(", ")) }
        )
        .ok();
    }
    s.push_str("\nPlace maps along tours (rooms that look alike, every row; goals: 95% by the fifth room, 99% by the tenth, never below sensing alone, ECE under 0.05):\n\n");
    for x in summaries {
        let curve = |m: Method| x.per_step.iter().find(|p| p.0 == m).map(|p| p.1.clone()).unwrap_or_default();
        let (pm_curve, ss) = (curve(Method::PlaceMapsOdometry), curve(Method::Sensing));
        if pm_curve.is_empty() {
            continue;
        }
        let at = |t: usize| pm_curve.get(t - 1).copied().unwrap_or(f64::NAN);
        let below = steps_below(&pm_curve, &ss);
        let ece = x.ece.iter().find(|e| e.0 == Method::PlaceMapsOdometry).map_or(f64::NAN, |e| e.1);
        writeln!(
            s,
            "- {}: place maps + odometry {} at step 5 ({}), {} at step 10 ({}), ECE {:.3} ({}); {}; kidnapped, {} in the third room after the carry ({} the 90% goal; the odometry-aided filter on grids {}, sensing alone {}).",
            x.title,
            pct(at(5)),
            if at(5) >= 0.95 { "meets" } else { "misses" },
            pct(at(10)),
            if at(10) >= 0.99 { "meets" } else { "misses" },
            ece,
            if ece < 0.05 { "meets" } else { "misses" },
            if below.is_empty() {
                "at no step below sensing alone on the tours without a carry".to_string()
            } else {
                format!("below sensing alone at step(s) {} of the tours without a carry", below.join(", "))
            },
            pct(x.kidnapped.1),
            if x.kidnapped.1 >= 0.9 { "meets" } else { "misses" },
            pct(x.kidnapped.0),
            pct(x.kidnapped.2),
        )
        .ok();
    }
    s.push('\n');
    s
}

/// One condition of the compass study.
pub struct CompassCase {
    pub world: String,
    pub heading: &'static str,
    pub search: &'static str,
    pub condition: Condition,
}

/// Heading errors of the compass study: (name, standard deviation in degrees, `None` for unknown).
const HEADINGS: [(&str, Option<f64>); 5] =
    [("0", Some(0.0)), ("5", Some(5.0)), ("15", Some(15.0)), ("45", Some(45.0)), ("unknown", None)];

/// The compass study's conditions: the office and the smallest shared plan, every heading error, with
/// and without a rotation search wide enough for it.
pub fn compass_cases(spec: &BuildingSpec, quick: bool) -> Result<Vec<CompassCase>> {
    let mut worlds: Vec<(String, Option<String>)> = vec![("office".to_string(), None)];
    if !quick {
        let plans = spec.shared_plans()?;
        worlds.push((plans[0].0.clone(), None));
    }
    let cases = spec.cfg.cases;
    let mut out = Vec::new();
    for (world, labels) in &worlds {
        for (name, sd) in HEADINGS {
            // A quick run: the exact compass, 15 degrees and unknown.
            if quick && !matches!(name, "0" | "15" | "unknown") {
                continue;
            }
            let sim = SimConfig {
                start_heading_rad: sd.map(|_| 0.0),
                heading_error_sd_rad: sd.unwrap_or(0.0).to_radians(),
                laser: None,
                ..spec.sim.clone()
            };
            // Quarter turns: after aligning to the walls, a heading is only known up to 90 degrees.
            let quarters = RotationSearch { max_deg: 180.0, step_deg: 90.0 };
            let searches: Vec<(&'static str, Option<RotationSearch>, bool)> = match sd {
                Some(0.0) => vec![("none", None, false), ("walls", None, true)],
                Some(d) if d <= 15.0 => {
                    vec![
                        ("none", None, false),
                        ("search", Some(rotation_for(d)), false),
                        ("walls", None, true),
                    ]
                }
                Some(d) => vec![
                    ("none", None, false),
                    ("search", Some(rotation_for(d)), false),
                    ("walls", Some(quarters), true),
                ],
                None => vec![
                    ("none", None, false),
                    ("search", Some(RotationSearch { max_deg: 180.0, step_deg: 10.0 }), false),
                    ("walls", Some(quarters), true),
                ],
            };
            for (search, rot, walls) in searches {
                // A quick run searches a third of the angles (the search's cost, not its idea, is
                // what makes it slow).
                let rot = rot.map(|r| match quick {
                    true if r.step_deg < 90.0 => {
                        RotationSearch { step_deg: (3.0 * r.step_deg).min(90.0), ..r }
                    }
                    _ => r,
                });
                out.push(CompassCase {
                    world: world.clone(),
                    heading: name,
                    search,
                    condition: aligned_condition(world, labels.as_deref(), &sim, cases, 0, rot, walls),
                });
            }
        }
    }
    Ok(out)
}

/// Rotations registered per pair of grids under a condition's search (1 without one).
fn rotations(c: &Condition) -> usize {
    c.overrides.rotation.map_or(1, |r| r.angles_rad().len())
}

/// A rotation search for a compass error of standard deviation `sd_deg`: the relative rotation of
/// two grids has `sqrt(2) sd`; search two and a half of those, at steps of a third of `sd` (at least 2
/// degrees).
fn rotation_for(sd_deg: f64) -> RotationSearch {
    let max_deg = (2.5 * std::f64::consts::SQRT_2 * sd_deg).min(180.0);
    let step_deg = (sd_deg / 3.0).max(2.0);
    RotationSearch { max_deg, step_deg }
}

/// `experiment compass`: accuracy and cost against the heading error.
pub fn compass(r: &mut Runner, out: &mut Output) -> Result<()> {
    let cases = compass_cases(&r.spec, r.quick)?;
    let mut rows = Vec::new();
    let mut js = Vec::new();
    let mut timings = Vec::new();
    for c in &cases {
        let m = r.matrix(&c.condition)?;
        let conf = placestudy::confusion_leave_one_out(&m, placelib::Rule::BestMatch);
        let secs = r.seconds.get(&c.condition.key()).map(|s| s.1);
        let name = world_with(&c.world, None).map(|w| w.name).unwrap_or_else(|_| c.world.clone());
        js.push(json!({"world": name, "heading_error_deg": c.heading, "rotation_search": c.condition.overrides.rotation,
            "walls_aligned": c.condition.overrides.align_walls,
            "loo_top1": conf.accuracy, "rotations_per_pair": rotations(&c.condition), "grids": m.n}));
        if let Some(t) = secs {
            timings.push(
                json!({"world": name, "heading_error_deg": c.heading, "search": c.search, "score_s": t}),
            );
        }
        rows.push((
            name,
            c.heading,
            c.search,
            c.condition.overrides.rotation,
            conf.accuracy,
            secs,
            rotations(&c.condition),
        ));
    }
    let mut s = String::from("## 8. Inexact compass\n\nThe paper's robot knows its heading. Here every case starts with a compass error drawn from a normal distribution of the given standard deviation (\"unknown\": uniform), in training and in recognition alike, and the grid is built as if the compass were right; the relative rotation of two grids then has sqrt(2) times that deviation. Leave-one-out top-1 with the registration as it is; with a rotation search (the query rotated by nearest-neighbour resampling at each angle, every angle registered in full); and with every grid turned so that its walls lie along the axes (the angle at which the wall cells' projections pile up most sharply, modulo 90 degrees: a compass from the building, where walls meet at right angles), plus quarter turns where the error can exceed 45 degrees. The cost of a search is the rotations registered per pair of grids (its seconds, and their ratio to the exact compass's, are in COSTS.md).\n\n| world | heading error (sd, deg) | rotation search | leave-one-out top-1 | rotations per pair |\n| --- | --- | --- | --- | --- |\n");
    let mut costs = String::from("| world | heading error (sd, deg) | rotation search | score time | against the exact compass |\n| --- | --- | --- | --- | --- |\n");
    for (world, heading, search, rot, acc, secs, turns) in &rows {
        let base = rows.iter().find(|x| x.0 == *world && x.1 == "0" && x.2 == "none").and_then(|x| x.5);
        let how = match (*search, rot) {
            ("walls", None) => "walls aligned".to_string(),
            ("walls", Some(_)) => "walls aligned, quarter turns".to_string(),
            (_, r) => r.map_or("none".into(), |r| format!("+-{:.0} deg, step {:.1}", r.max_deg, r.step_deg)),
        };
        writeln!(s, "| {world} | {heading} | {how} | {} | {turns} |", pct(*acc)).ok();
        writeln!(
            costs,
            "| {world} | {heading} | {how} | {} | {} |",
            secs.map_or("not timed here".into(), |t| format!("{t:.1} s")),
            match (secs, base) {
                (Some(t), Some(b)) if b > 0.0 => format!("{:.1}x", t / b),
                _ => "-".into(),
            }
        )
        .ok();
    }
    out.costs.push(format!("\n## Inexact compass: seconds of each score matrix\n\n{costs}"));
    out.timings.insert("compass".into(), json!(timings));
    s.push('\n');
    out.sections.push(s);
    out.json.insert("compass".into(), json!({"rows": js}));
    Ok(())
}
