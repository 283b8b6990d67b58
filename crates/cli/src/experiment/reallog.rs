// One file: section 11 is one pass over the logs and sensors, its tables (alignment, recognition, stays,
// place maps) and pictures filled from the same matrices, study results and place maps of each log.
//! `experiment real-log`: the shared real laser logs aligned to their buildings' plans, labelled with the
//! plans' rooms, cut into cases, and recognised leave one visit out, alone and along the real route.
//! The maths is `plantruth::align`, `plantruth::labelling` and `placestudy::reallog`; this
//! module reads the logs, builds the grids, draws and writes.

use super::{Output, Runner};
use crate::alignment::{align_log, load_plan, LogPoses, Source};
use crate::draw::chart::{Chart, Series};
use crate::draw::overlay::{caption_bar, overlay, plan_image};
use crate::progress::bar;
use anyhow::{bail, Context, Result};
use evgrid::{EvidenceGrid, GridConfig, LaserBeamModel};
use placelib::mcl::MclConfig;
use placelib::openset::{OpenSet, OpenSetSample, DEFAULT_PRIOR_UNKNOWN};
use placelib::RecognizeConfig;
use placestudy::particles::particle_route;
use placestudy::placemaps::leave_one_visit_out;
use placestudy::reallog::{real_log_study, route_samples, RealLogConfig, RealLogResult};
use placestudy::score_matrix;
use placestudy::tours::Method;
use plantruth::align::{AlignConfig, PlanTransform, ScaleSearch, Trust};
use plantruth::labelling::{cut_cases, label_poses, segments, CaseSpan, CaseWindow, SNAP_M};
use sensorlog::{Pose2, Scan};
use serde_json::json;
use sonar_sim::{SimConfig, World};
use std::fmt::Write;
use std::path::Path;

/// Each grid's free floor area, square metres (its cells LPS calls free at the paper's thresholds), as
/// a library's summaries give it to the route tracker.
fn free_areas_m2(grids: &[EvidenceGrid]) -> Vec<f64> {
    grids
        .iter()
        .map(|g| placelib::GridSummary::of(g).lps_free_cells() as f64 * g.cell_size_m().powi(2))
        .collect()
}

/// The shared logs and their plans: (log file, plan stem, short name).
pub const REAL_LOGS: [(&str, &str, &str); 2] = [
    ("intel-corrected.log.gz", "lab_intel", "intel"),
    ("freiburg-079-corrected.log.gz", "Freiburg79_scan", "fr079"),
];

/// Scales searched: the shared plans' stated 0.05 m per pixel is not measured (their PROVENANCE).
pub const SCALES: ScaleSearch = ScaleSearch { min: 0.6, max: 1.5, step: 0.03 };

/// A case's laser range: a short local look (beams beyond it end there, as no-return beams, free).
pub const CASE_LASER_RANGE_M: f64 = 5.0;

/// How visits are cut.
pub const WINDOW: CaseWindow = CaseWindow { max_scans: 20, max_travel_m: 1.5, min_scans: 3 };

/// One log's prepared cases.
struct Prepared {
    name: &'static str,
    plan_stem: &'static str,
    world: World,
    transform: PlanTransform,
    align_json: serde_json::Value,
    overlay: Vec<u8>,
    cases: Vec<CaseSpan>,
    poses_in_fixed: Vec<Pose2>,
    labelled: (usize, usize, usize),
    grids: [Vec<EvidenceGrid>; 2],
    starts: [Vec<Pose2>; 2],
    seconds: f64,
}

fn prepare(
    dir: &Path,
    plans: &Path,
    (file, stem, name): (&str, &'static str, &'static str),
    seed: u64,
) -> Result<Prepared> {
    let started = std::time::Instant::now();
    let path = dir.join(file);
    let shown = path.display().to_string();
    let bytes =
        sensorlog::input::read_file(&path, sensorlog::input::Limit::CarmenLog).with_context(|| {
            format!("reading {shown} (experiment real-log reads the shared logs from --logs)")
        })?;
    let log = sensorlog::carmen::parse_carmen(&bytes, None)
        .with_context(|| format!("reading CARMEN log {shown}"))?;
    let plan_path = plans.join(format!("{stem}.yaml"));
    let world = load_plan(&plan_path)?;
    let poses: Vec<Pose2> = log.scans.iter().map(|s| s.robot_in_fixed).collect();
    let lp = LogPoses { scans: log.scans, fixed_frame: "map".into() };
    let cfg = AlignConfig { scales: SCALES, mirror: true, ..AlignConfig::default() };
    let a = align_log(&lp, &shown, &world, &plan_path, &cfg, Source::Search, &|_| {})?;
    let why = a.alignment.doubts(&Trust::default());
    if !why.is_empty() {
        bail!("{shown} does not align to {}: {}", plan_path.display(), why.join("; "));
    }
    let t = a.plan_from_fixed;
    let caption = format!(
        "{name}: log walls (red) on {stem}; turn {:.1} deg{}, scale {:.3}",
        t.rotation_rad.to_degrees(),
        if t.mirrored { " mirrored" } else { "" },
        t.scale
    );
    let overlay = overlay(&world, &a.grid, &t.after_translation(a.grid_origin), &caption)?.to_png()?;
    let labels = label_poses(&world, &poses, &t, SNAP_M);
    let segs = segments(&labels);
    let cases = cut_cases(&segs, &poses, &WINDOW);
    let in_rooms = labels.iter().filter(|l| l.is_some()).count();
    // Laser: the real scans, ranges capped. Sonar: the ring simulated on the plan, read at its true
    // scale, at the same poses.
    let true_world = world.scaled(1.0 / t.scale).context("the plan at its true scale")?;
    let sim = SimConfig::default();
    let grid_cfg = GridConfig {
        laser: LaserBeamModel { free_on_max_range: true, ..LaserBeamModel::default() },
        ..GridConfig::default()
    };
    let pb = bar(cases.len() as u64, &format!("{name} cases"));
    let mut laser = Vec::new();
    let mut sonar = Vec::new();
    let (mut laser_starts, mut sonar_starts) = (Vec::new(), Vec::new());
    for (ci, c) in cases.iter().enumerate() {
        let scans = &lp.scans[c.first..c.end];
        laser.push(
            evgrid::build_grid(
                &scans.iter().map(|s| s.cut_at(CASE_LASER_RANGE_M)).collect::<Vec<_>>(),
                &grid_cfg,
            )
            .with_context(|| format!("{shown}: case {ci}"))?,
        );
        let first = scans[0].robot_in_fixed;
        laser_starts.push(Pose2::new(first.x_m, first.y_m, 0.0));
        let mut rng = sonar_sim::strategy::case_rng(seed, c.room, ci as u64);
        let ring: Vec<Scan> = scans
            .iter()
            .map(|s| {
                let p = t.apply_pose(&s.robot_in_fixed);
                sonar_sim::sonar::fire_ring(
                    &true_world.geometry,
                    &sim.sonar,
                    &sim.noise,
                    p,
                    p,
                    s.stamp_ns,
                    &mut rng,
                )
            })
            .collect();
        let p0 = ring[0].robot_in_fixed;
        sonar_starts.push(Pose2::new(p0.x_m, p0.y_m, 0.0));
        sonar.push(
            evgrid::build_grid(&ring, &GridConfig::default())
                .with_context(|| format!("{shown}: sonar case {ci}"))?,
        );
        pb.inc(1);
    }
    pb.finish_and_clear();
    Ok(Prepared {
        name,
        plan_stem: stem,
        world,
        transform: t,
        align_json: json!(a.file),
        overlay,
        cases,
        poses_in_fixed: poses,
        labelled: (lp.scans.len(), in_rooms, segs.len()),
        grids: [laser, sonar],
        starts: [laser_starts, sonar_starts],
        seconds: started.elapsed().as_secs_f64(),
    })
}

/// The route picture: the plan, the route in thin grey, every case's stretch coloured by the
/// odometry-aided filter's answer (green right, red wrong; blue: a room seen in one visit only, which
/// no library holds).
fn route_picture(p: &Prepared, r: &RealLogResult, caption: &str) -> Result<Vec<u8>> {
    let (mut img, px) = plan_image(&p.world)?;
    let pts: Vec<(f64, f64)> =
        p.poses_in_fixed.iter().map(|q| px.px_of_world(p.transform.apply(q.position()))).collect();
    for w in pts.windows(2) {
        img.line(w[0], w[1], 1.0, [150, 150, 150]);
    }
    for (c, &(known, _, right)) in p.cases.iter().zip(&r.per_case) {
        let colour = match (known, right) {
            (false, _) => [40, 90, 220],
            (true, true) => [20, 160, 60],
            (true, false) => [220, 30, 30],
        };
        for i in c.first..c.end.saturating_sub(1) {
            img.line(pts[i], pts[i + 1], 4.0, colour);
        }
        img.disc(pts[c.first].0, pts[c.first].1, 3.0, colour);
    }
    caption_bar(img, caption)?.to_png()
}

fn method_accuracy(r: &RealLogResult, m: Method) -> f64 {
    r.route.iter().find(|x| x.method == m).map_or(f64::NAN, |x| x.accuracy)
}

/// Section 7's simulated figures for the same plans (leave-one-out top-1 and the odometry-aided filter,
/// means over grid sets), when this run computed them.
fn beside_simulated(out: &Output, prepared: &[Prepared]) -> String {
    let mut rows = String::new();
    for p in prepared {
        for sensor in ["sonar", "laser"] {
            let Some(v) = out.json.get(&format!("building-{}-{sensor}", p.plan_stem)) else { continue };
            let sets = v["results"].as_array().cloned().unwrap_or_default();
            let mean = |f: &dyn Fn(&serde_json::Value) -> Option<f64>| {
                let x: Vec<f64> = sets.iter().filter_map(f).collect();
                x.iter().sum::<f64>() / x.len().max(1) as f64
            };
            let loo = mean(&|r| r["loo_top1"].as_f64());
            let odo = mean(&|r| {
                r["tours"]["methods"]
                    .as_array()?
                    .iter()
                    .find(|m| m["method"] == "odometry")
                    .and_then(|m| m["accuracy"].as_f64())
            });
            writeln!(rows, "| {} | {sensor} | {:.0}% | {:.0}% |", p.plan_stem, 100.0 * loo, 100.0 * odo).ok();
        }
    }
    if rows.is_empty() {
        return String::new();
    }
    format!(
        "Beside the simulated cases of section 7 on the same plans (random free poses, a rotation in place, leave-one-out over stored cases, random tours through the doors):\n\n| plan | sensor | simulated leave-one-out top-1 | simulated odometry-aided filter, every step |\n| --- | --- | --- | --- |\n{rows}\n"
    )
}

/// `experiment real-log`: section 11.
pub fn real_log(r: &mut Runner, out: &mut Output) -> Result<()> {
    let spec = r.spec.clone();
    let dir = Path::new(&spec.logs);
    if !dir.is_dir() {
        bail!("logs folder {} not found: experiment real-log reads the shared CARMEN logs from it (give --logs DIR)", dir.display());
    }
    let started = std::time::Instant::now();
    // A quick run (CI) reads the Intel log only.
    let logs = if r.quick { &REAL_LOGS[..1] } else { &REAL_LOGS[..] };
    let prepared: Vec<Prepared> =
        logs.iter().map(|&l| prepare(dir, Path::new(&spec.plans), l, r.seed)).collect::<Result<_>>()?;
    let rcfg = RealLogConfig { seed: r.seed, ..RealLogConfig::default() };
    // Score matrices, laser and sonar.
    let mut matrices = Vec::new();
    for p in &prepared {
        let places: Vec<String> = p.world.places.iter().map(|pl| pl.name.clone()).collect();
        let labels: Vec<usize> = p.cases.iter().map(|c| c.room).collect();
        let mut pair = Vec::new();
        for (s, sensor) in ["laser", "sonar"].iter().enumerate() {
            let t0 = std::time::Instant::now();
            let pb = bar(p.cases.len() as u64, &format!("{} {sensor}", p.name));
            let m = score_matrix(
                &p.grids[s],
                &labels,
                &places,
                Some(p.starts[s].clone()),
                &RecognizeConfig::default(),
                &|| pb.inc(1),
            )
            .with_context(|| format!("scoring the {} cases of {}", sensor, p.name))?;
            pb.finish_and_clear();
            out.costs.push(format!(
                "| real log {} ({sensor}) | {} | {} | {:.1} | - |\n",
                p.name,
                m.n,
                m.n * m.n,
                t0.elapsed().as_secs_f64()
            ));
            pair.push(m);
        }
        matrices.push(pair);
    }
    let visits_of = |p: &Prepared| -> Vec<usize> { p.cases.iter().map(|c| c.visit).collect() };
    // Discovery's model for a log is fitted on the other log's route (the tour itself has no labels).
    let samples: Vec<[Vec<OpenSetSample>; 2]> = prepared
        .iter()
        .zip(&matrices)
        .map(|(p, ms)| {
            let all: Vec<usize> = (0..p.cases.len()).collect();
            [route_samples(&ms[0], &visits_of(p), &all), route_samples(&ms[1], &visits_of(p), &all)]
        })
        .collect();
    let mut sec =
        String::from("## 11. Real logs as ground truth: the shared laser logs on their buildings' plans\n\n");
    writeln!(
        sec,
        "Each log's whole laser grid (every scan, corrected poses, 0.1 m cells) is aligned to its plan with the project's registration: the log's grid turned over the full circle in {}-degree steps, mirrored or not, scaled {:.2} to {:.2} (the shared plans' 0.05 m per pixel is not measured, PROVENANCE.md), registered over every translation with LPS against the plan as an evidence grid (walls and outside occupied, floor free) at 0.4 m cells, then the best {} distinct poses again at 0.2 and 0.1 m. \
*Walls*: the share of the log's wall cells within 0.3 m of a wall the plan draws (its black cells and the edge of its floor; the outside of the building is no wall). *Free*: the share of the log's free cells on the plan's floor. *Margin*: one minus the best clearly different pose's score over the answer's, both refined alike at the finest level (turned by over 10 degrees, other handedness, or over 2 m away). *Residual*: the median distance from the log's wall cells to the nearest drawn plan wall, over those within 1 m of one (the farther ones are furniture and clutter no plan draws). The thresholds and their acceptance test (every log against every plan, simulated logs too) are in docs/alignment.md. \
Each scan takes the room of its pose (a pose on a wall or door line: the nearest room within {SNAP_M} m; else none). A visit (a maximal run of scans in one room) is cut into cases of at most {} scans and {} m of travel (at least {}); each case's grid is built in its own start frame from its laser scans with the range cut at {CASE_LASER_RANGE_M} m, and from the Nomad ring ({}) simulated on the plan, at its true scale, at the same poses. \
Recognition is **leave one visit out**: a case against every case of the other visits. Rooms seen in one visit only are the open-set study's unknown places and are left out of the accuracies. The filters run along the real route (cases in log order) with the plan's doorway graph, a stay probability of one minus visits over cases, a jump probability of {}, and, for the odometry-aided filter, drift simulated on the corrected poses.\n",
        AlignConfig::default().coarse_step_deg,
        SCALES.min,
        SCALES.max,
        AlignConfig::default().candidates,
        WINDOW.max_scans,
        WINDOW.max_travel_m,
        WINDOW.min_scans,
        sonar_sim::sonar::SonarConfig::default().count,
        rcfg.leak,
    )
    .ok();
    sec.push_str("| log | plan | turn (deg) | mirrored | scale (true m per pixel) | walls | free | margin | residual (cells) |\n| --- | --- | --- | --- | --- | --- | --- | --- | --- |\n");
    for p in &prepared {
        let a = &p.align_json;
        let score = |k: &str| a["scores"][k].as_f64().unwrap_or(f64::NAN);
        writeln!(
            sec,
            "| {} | {} | {:.1} | {} | {:.3} ({:.4}) | {:.3} | {:.3} | {:.3} | {:.2} |",
            p.name,
            p.plan_stem,
            p.transform.rotation_rad.to_degrees(),
            if p.transform.mirrored { "yes" } else { "no" },
            p.transform.scale,
            a["corrected_resolution_m"].as_f64().unwrap_or(f64::NAN),
            score("walls"),
            score("free"),
            score("margin"),
            score("residual_cells"),
        )
        .ok();
    }
    sec.push('\n');
    for p in &prepared {
        let f = format!("reallog-{}-overlay.png", p.name);
        out.files.push((f.clone(), p.overlay.clone()));
        writeln!(sec, "![{} overlay]({f})", p.name).ok();
    }
    sec.push_str("\nRecognition ranks the rooms by their best grid's *similarity* (section 9: the LPS score over the geometric mean of the two grids' self scores); the paper's raw LPS score is given beside it for the full library: on real grids a large room's grids outscore a small room's own. Top-1 and top-5 count the queries of revisited rooms (known queries); the filters run on the similarities (the smoothed column is offline: forward-backward over the finished route). Open set: P(unknown) leave one room out (the model fitted on the other rooms' cases, section 9's features), the single-visit rooms' cases positive. Discovery: the whole route in log order without labels, with the open-set model of the other log (no labels of this building) and, for comparison, with this log's own (it has seen this building's labels); the rooms of the plan are the truth.\n\n| log | sensor | scans (in rooms) | segments | cases | visits | rooms (revisited) | known queries | top-1 raw LPS, all other visits | top-1, 1 stored a room | top-1, 4 stored | top-1 / top-5, all other visits | HMM filter | odometry-aided filter | odometry-aided, smoothed | localisation, median (m) | open-set AUROC | discovery ARI (places found), other log's model | discovery ARI (places found), this log's model |\n| --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- |\n");
    let mut json_out = serde_json::Map::new();
    let mut chart_series = Vec::new();
    let mut goal = Vec::new();
    let mut stay_rows = Vec::new();
    let mut map_rows = Vec::new();
    let mut discovery_rows = Vec::new();
    for (li, p) in prepared.iter().enumerate() {
        let visits = visits_of(p);
        for (s, sensor) in ["laser", "sonar"].iter().enumerate() {
            let other = match samples.get(1 - li) {
                Some(x) if prepared.len() > 1 => Some(
                    OpenSet::fit(&x[s], DEFAULT_PRIOR_UNKNOWN)
                        .with_context(|| format!("the open-set model of the other log ({sensor})"))?,
                ),
                _ => None,
            };
            let own = OpenSet::fit(&samples[li][s], DEFAULT_PRIOR_UNKNOWN)
                .with_context(|| format!("the open-set model of {} ({sensor})", p.name))?;
            let mut models = vec![("this log's labels", &own)];
            if let Some(o) = &other {
                models.insert(0, ("other log", o));
            }
            let t0 = std::time::Instant::now();
            let maps = leave_one_visit_out(
                matrices[li][s].places.len(),
                &p.grids[s],
                &p.starts[s],
                &matrices[li][s].labels,
                &visits,
                &evgrid::Clamp::default(),
                &RecognizeConfig::default(),
            )
            .with_context(|| format!("the place maps of {} ({sensor})", p.name))?;
            let maps_summary = maps.summary(&matrices[li][s].labels, &visits);
            out.costs.push(format!(
                "| real log {} ({sensor}): place maps, leave one visit out | {} | - | - | {:.1} |\n",
                p.name,
                p.grids[s].len(),
                t0.elapsed().as_secs_f64()
            ));
            let t0 = std::time::Instant::now();
            let particles = particle_route(
                matrices[li][s].places.len(),
                &p.grids[s],
                &p.starts[s],
                &matrices[li][s].labels,
                &visits,
                &rcfg,
                &MclConfig::default(),
                &evgrid::Clamp::default(),
            )
            .with_context(|| format!("the particle filter along {} ({sensor})", p.name))?;
            out.costs.push(format!(
                "| real log {} ({sensor}): particle filter along the route, leave one visit out | {} | - | - | {:.1} |\n",
                p.name,
                p.grids[s].len(),
                t0.elapsed().as_secs_f64()
            ));
            let quantile = |f: f64| {
                let v = &particles.position_errors_m;
                v.get(((v.len().max(1) - 1) as f64 * f).round() as usize)
                    .map_or("-".to_string(), |m| format!("{m:.2}"))
            };
            let raw = real_log_study(&matrices[li][s], &visits, &p.world.adjacency, &[], &[], None, &rcfg)
                .with_context(|| format!("the real-log study of {} ({sensor})", p.name))?;
            let res = real_log_study(
                &matrices[li][s].similarities(),
                &visits,
                &p.world.adjacency,
                &models,
                &free_areas_m2(&p.grids[s]),
                Some(&maps),
                &rcfg,
            )
            .with_context(|| format!("the real-log study of {} ({sensor})", p.name))?;
            let disc = |name: &str| {
                res.discovery
                    .iter()
                    .find(|d| d.model == name && !d.along_route)
                    .map_or("-".to_string(), |d| format!("{:.2} ({})", d.ari, d.found))
            };
            let raw_top1 = raw.curve.last().map_or(f64::NAN, |c| c.top1);
            let at =
                |k: Option<usize>| res.curve.iter().find(|c| c.per_room == k).map_or(f64::NAN, |c| c.top1);
            let full = res.curve.last().map_or((f64::NAN, f64::NAN), |c| (c.top1, c.top5));
            let odo = method_accuracy(&res, Method::Odometry);
            writeln!(
                sec,
                "| {} | {sensor} | {} ({}) | {} | {} | {} | {} ({}) | {} | {:.0}% | {:.0}% | {:.0}% | {:.0}% / {:.0}% | {:.0}% | {:.0}% | {:.0}% | {:.2} | {:.2} | {} | {} |",
                p.name,
                p.labelled.0,
                p.labelled.1,
                p.labelled.2,
                res.cases,
                res.visits,
                res.rooms,
                res.revisited,
                res.known_queries,
                100.0 * raw_top1,
                100.0 * at(Some(1)),
                100.0 * at(Some(4)),
                100.0 * full.0,
                100.0 * full.1,
                100.0 * method_accuracy(&res, Method::Hmm),
                100.0 * odo,
                100.0 * method_accuracy(&res, Method::OdometrySmoothed),
                res.localisation_median_m,
                res.open_set_auroc,
                disc("other log"),
                disc("this log's labels"),
            )
            .ok();
            let metres = |v: Option<f64>| v.map_or("-".to_string(), |m| format!("{m:.2}"));
            map_rows.push(format!(
                "| {} | {sensor} | {} | {:.0}% | {:.0}% | {:.0}% | {:.0}% | {:.2} | {} / {} | {:.0}% | {:.0}% | {:.0}% (ECE {:.2}) | {} / {} |",
                p.name,
                maps_summary.queries,
                100.0 * raw_top1,
                100.0 * full.0,
                100.0 * maps_summary.raw.accuracy,
                100.0 * maps_summary.similarity.accuracy,
                res.localisation_median_m,
                metres(maps_summary.similarity.median_error_m),
                metres(maps_summary.similarity.p95_error_m),
                100.0 * odo,
                100.0 * method_accuracy(&res, Method::PlaceMapsOdometry),
                100.0 * particles.accuracy,
                particles.ece,
                quantile(0.5),
                quantile(0.95),
            ));
            for d in res.discovery.iter().filter(|d| !d.along_route) {
                let along = res.discovery.iter().find(|r| r.model == d.model && r.along_route);
                let cells = |d: &placestudy::reallog::RouteDiscovery| {
                    format!(
                        "{:.2} | {:.2} | {} | {} | {}",
                        d.ari,
                        d.nmi,
                        d.found,
                        super::openset::pct_of(d.online.first_visits),
                        super::openset::pct_of(d.online.revisits)
                    )
                };
                discovery_rows.push(format!(
                    "| {} | {sensor} | {} | {} | {} | {} | {} |",
                    p.name,
                    res.rooms,
                    res.cases,
                    d.model,
                    cells(d),
                    along.map_or("- | - | - | - | -".to_string(), cells),
                ));
            }
            json_out
                .insert(format!("{}-{sensor}-particle-filter", p.name), serde_json::to_value(&particles)?);
            json_out.insert(format!("{}-{sensor}-place-maps", p.name), serde_json::to_value(&maps_summary)?);
            for c in &res.stay_choices {
                let what = match c.stay.as_str() {
                    "route" => "the route's share of successive cases in one room (from its labels)",
                    "fixed" => "fixed (the tracker's default without distances)",
                    _ => "from odometry: exp(-distance / room scale)",
                };
                stay_rows.push(format!(
                    "| {} | {sensor} | {what} | {:.2} | {:.0}% | {:.0}% |",
                    p.name,
                    c.mean_stay,
                    100.0 * c.hmm,
                    100.0 * c.odometry_aided
                ));
            }
            if s == 0 {
                let hmm = method_accuracy(&res, Method::Hmm);
                let best = if hmm > odo { (hmm, "HMM") } else { (odo, "odometry-aided") };
                goal.push((p.name, full.0, best));
            }
            chart_series.push(Series {
                name: format!("{} {sensor}", p.name),
                points: res.curve.iter().map(|c| (c.mean_stored, c.top1)).collect(),
                band: None,
                dashed: s == 1,
            });
            let caption = format!(
                "{} {sensor}: odometry-aided filter {:.0}% along the real route (green right, red wrong, blue: room seen once)",
                p.name,
                100.0 * odo
            );
            let f = format!("reallog-{}-{sensor}-route.png", p.name);
            out.files.push((f.clone(), route_picture(p, &res, &caption)?));
            json_out.insert(
                format!("{}-{sensor}", p.name),
                json!({"similarity": res, "raw_lps": raw, "route_picture": f}),
            );
        }
        json_out.insert(format!("{}-alignment", p.name), p.align_json.clone());
        out.costs.push(format!(
            "| real log {}: read, align, label, build grids | {} | - | {:.1} | - |\n",
            p.name,
            p.cases.len() * 2,
            p.seconds
        ));
    }
    sec.push('\n');
    sec.push_str(
        "The filters' stay probability, three ways (the table above uses the route's): the route's own share of successive cases in one room needs the route's labels, which a robot on a new route does not have; the route tracker's fixed default; and the one `recognize --tour` takes when the grids carry poses, exp(-d / l) for a step that moved d metres, l the room's mean chord from its grids' free floor area ((pi / 4) sqrt(A), the median over the room's grids; the mean over the route's steps of the true room's stay is given). Known queries, as above.\n\n| log | sensor | stay | mean stay | HMM filter | odometry-aided filter |\n| --- | --- | --- | --- | --- | --- |\n",
    );
    for r in &stay_rows {
        sec.push_str(r);
        sec.push('\n');
    }
    sec.push('\n');
    sec.push_str(
        "Sensing alone against **place maps**, leave one visit out: each room's cases of the other visits fused into one map at their poses along the log (one session: the corrected log's frame; log-odds summed, clamped as the grids are), the query registered against each room's map, rooms ranked by the raw score or by similarity on the query's footprint (the score over the geometric mean of the query's self score and the map's on the cells the query knows at the registered shift). Beside them the best grid of each room, as above. Position error: where the query's start lies in its room's map against its pose in the log (right answers by similarity). Along the route: the odometry-aided filter on the best grids (as above) and on the place maps (their footprint similarities calibrated as the grids' are, one position a room), the same transitions and odometry; and the particle filter (placelib::mcl, 500 particles: Monte Carlo localisation over room and position in the log's frame, the same drift, each case against the maps without its own visit, a room's map all unknown when it has no other visit), with the position error of its right answers against the case's pose.\n\n| log | sensor | known queries | best grid, raw LPS | best grid, similarity | place maps, raw LPS | place maps, footprint similarity | localisation median, best grid (m) | place maps, footprint: median / 95th percentile (m) | odometry-aided filter, best grids | place maps + odometry | particle filter | particle filter: median / 95th percentile (m) |\n| --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- |\n",
    );
    for r in &map_rows {
        sec.push_str(r);
        sec.push('\n');
    }
    sec.push('\n');
    sec.push_str(
        "**Discovery along the route**: the same discovery with the log's poses as the odometry (the odometry-aided filter's drift model, straight lines between cases): a room is a candidate for a case only where one of its cases registers where the poses put it, its odds weighed by how well the registrations and the poses agree, and each revisit measures the drift away (`placelib::discovery::discover_route`, section 10); beside discovery from the grids alone. Online answers: of the cases that enter a room for the first time along the log (its first case aside), the share called new when it came; of the cases of a room seen before, the share called known.\n\n| log | sensor | rooms | cases | model | grids alone: ARI | NMI | places | first visits called new | revisits called known | along the route: ARI | NMI | places | first visits called new | revisits called known |\n| --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- |\n",
    );
    for r in &discovery_rows {
        sec.push_str(r);
        sec.push('\n');
    }
    sec.push('\n');
    out.chart(
        "reallog-stored",
        &Chart {
            title: "Real logs, leave one visit out: top-1 against stored grids per room".into(),
            x_label: "stored grids of the true room (mean)".into(),
            y_label: "top-1 accuracy".into(),
            y_range: (0.0, 1.0),
            series: chart_series,
        },
    )?;
    sec.push_str("![stored](reallog-stored.png)\n\n");
    for p in &prepared {
        for sensor in ["laser", "sonar"] {
            writeln!(sec, "![{} {sensor} route](reallog-{}-{sensor}-route.png)", p.name, p.name).ok();
        }
    }
    writeln!(
        sec,
        "\nAgainst the goal (laser, at least 90% top-1 with the filter along the real route on both logs), the better forward filter: {}. Sensing alone (all other visits stored) beside it: {}.\n",
        goal.iter().map(|g| format!("{} {:.0}% ({})", g.0, 100.0 * g.2 .0, g.2 .1)).collect::<Vec<_>>().join(", "),
        goal.iter().map(|g| format!("{} {:.0}%", g.0, 100.0 * g.1)).collect::<Vec<_>>().join(", "),
    )
    .ok();
    sec.push_str(&beside_simulated(out, &prepared));
    out.sections.push(sec);
    out.json.insert("real_log".into(), serde_json::Value::Object(json_out));
    say!("real-log: {:.1} s", started.elapsed().as_secs_f64());
    Ok(())
}
