//! `placelearn recognize --tour`: the grids of one route, recognised with the place filter.
//!
//! The observation model is calibrated inside the library: on the sample grids of the open-set
//! calibration `train` keeps current (nothing registered), else on up to
//! [`placelib::runtime::CALIBRATION_GRIDS`] stored grids registered against the others now, saying so
//! ([`placelib::runtime::RouteTracker`]);
//! the doors come from a world (`--doors-from`)
//! or connect every place; a grid's pose is its provenance's (`start_in_fixed` for a grid from a log,
//! else the simulated `start_in_world`), for the stored grids and the route's alike.

use super::library::{open_read, query_paths, store_error, Source};
use super::read_grid;
use crate::args::{FilterArg, RecognizeArgs};
use crate::config::{engine, metric, search_options};
use anyhow::{bail, Context, Result};
use evgrid::Clamp;
use evgrid::EvidenceGrid;
use placelib::filter::most_probable;
use placelib::mcl::MclConfig;
use placelib::runtime::{pose_of, Library, ParticleTracker, RouteStep, RouteTracker, TrackerConfig};
use placelib::{RecognizeConfig, Rule};
use sensorlog::Pose2;
use serde_json::json;
use std::collections::HashMap;
use std::io::Write;
use std::path::PathBuf;

/// The doors between the library's places: from a world's adjacency by place name, else all pairs.
fn doors(a: &RecognizeArgs, places: &[String]) -> Result<(Vec<(usize, usize)>, String)> {
    let Some(w) = &a.doors_from else {
        let all = (0..places.len()).flat_map(|i| (i + 1..places.len()).map(move |j| (i, j))).collect();
        return Ok((all, "every place connects to every other (no --doors-from)".into()));
    };
    let world = sonar_sim::world_by_name(w, a.doors_labels.as_deref())
        .with_context(|| format!("reading doors from world {w}"))?;
    let index: HashMap<&str, usize> = places.iter().enumerate().map(|(i, p)| (p.as_str(), i)).collect();
    let mut out = Vec::new();
    for &(i, j) in &world.adjacency {
        if let (Some(&a), Some(&b)) =
            (index.get(world.places[i].name.as_str()), index.get(world.places[j].name.as_str()))
        {
            out.push((a, b));
        }
    }
    let named = places.iter().filter(|p| world.places.iter().any(|q| &q.name == *p)).count();
    if named == 0 {
        bail!(
            "world {} names none of the library's places ({}): its doors cannot be used",
            world.name,
            places.join(", ")
        );
    }
    let unknown: Vec<&str> =
        places.iter().filter(|p| !world.places.iter().any(|q| &q.name == *p)).map(String::as_str).collect();
    let note = if unknown.is_empty() {
        format!("doors of world {}", world.name)
    } else {
        format!("doors of world {}; places it lacks have no doors: {}", world.name, unknown.join(", "))
    };
    Ok((out, note))
}

pub fn recognize_tour(a: &RecognizeArgs) -> Result<()> {
    if let Some(stay) = a.stay {
        anyhow::ensure!((0.0..1.0).contains(&stay), "--stay must be at least 0 and below 1, found {stay}");
    }
    let paths: Vec<PathBuf> = query_paths(a)?;
    anyhow::ensure!(!paths.is_empty(), "a tour needs at least one grid");
    // Every grid is read (and so checked) before anything is printed, and the route is streamed: the
    // first pass keeps each grid's pose only, the second recognises the grids a group at a time, so
    // memory grows by a few numbers a stop, not by the grids and their registrations.
    // (Each grid's pose and cell size: the particle filter checks both before it prints anything.)
    let read: Vec<(Option<Pose2>, f64)> = paths
        .iter()
        .map(|p| read_grid(p).map(|(g, prov)| (pose_of(&prov), g.cell_size_m())))
        .collect::<Result<_>>()?;
    let poses: Vec<Option<Pose2>> = read.iter().map(|r| r.0).collect();
    if a.filter == FilterArg::Places {
        anyhow::ensure!(
            a.particles.is_none() && a.particle_seed.is_none(),
            "--particles and --particle-seed are the particle filter's: add --filter particles"
        );
    }
    let source = open_read(&a.library)?;
    let places: Vec<String> = match &source {
        Source::Db(store) => store.snapshot().map_err(|e| store_error(e, &a.library))?.places().to_vec(),
        Source::V1(l) => l.places().to_vec(),
    };
    anyhow::ensure!(
        places.len() >= 2,
        "library {} has {} place(s): a route needs at least two to choose from",
        a.library.display(),
        places.len()
    );
    if a.filter == FilterArg::Places {
        // A grid of another cell size than the library's is named before anything is printed.
        let library_cell_m = match &source {
            Source::Db(reader) => reader.store().cell_size_m().map_err(|e| store_error(e, &a.library))?,
            Source::V1(l) => l.cell_size_m(),
        };
        if let Some(cell) = library_cell_m {
            if let Some((path, c)) = paths.iter().zip(read.iter().map(|r| r.1)).find(|(_, c)| *c != cell) {
                bail!(
                    "{}: cells of {c} m, the library's ({}) are {cell} m: a route is recognised at the library's cell size",
                    path.display(),
                    a.library.display()
                );
            }
        }
    }
    if a.filter == FilterArg::Particles {
        let cells: Vec<f64> = read.iter().map(|r| r.1).collect();
        return particles(a, &paths, &poses, &cells, &source, &places);
    }
    let cfg = RecognizeConfig {
        metric: metric(a.register.metric),
        rule: Rule::BestMatch,
        engine: engine(a.register.engine),
        search: search_options(&a.register),
        parallel: true,
    };
    let (doors, doors_note) = doors(a, &places)?;
    let route_poses = !a.no_odometry && poses.iter().all(Option::is_some);
    let tc = TrackerConfig {
        stay: a.stay.unwrap_or(TrackerConfig::default().stay),
        stay_from_odometry: a.stay.is_none() && route_poses,
        odometry: route_poses,
        ..TrackerConfig::default()
    };
    // The tracker calibrates on the library's own grids, then the route is recognised in groups.
    let lib_err = |e| store_error(e, &a.library);
    let (tracker, steps) = match &source {
        Source::Db(store) => {
            let snapshot = store.snapshot().map_err(lib_err)?;
            follow(&snapshot, &cfg, &doors, &tc, &paths, &poses, lib_err)
        }
        Source::V1(l) => follow(l, &cfg, &doors, &tc, &paths, &poses, anyhow::Error::from),
    }
    .with_context(|| format!("recognising against {}", a.library.display()))?;
    let smoothed = tracker.smoothed();
    let calibration = tracker.calibration();
    let mut out = std::io::stdout().lock();
    let stay_note = match (tracker.room_scales_m(), a.stay) {
        (Some(l), _) => {
            let mut l = l.to_vec();
            l.sort_by(f64::total_cmp);
            format!(
                "stay exp(-distance / room scale), room scales {:.1}-{:.1} m (median {:.1})",
                l[0],
                l[l.len() - 1],
                l[l.len() / 2]
            )
        }
        // (`+ 0.0` shows -0 as 0; a tiny value in exponent form, not 300 digits.)
        (None, Some(s)) if s != 0.0 && s.abs() < 1e-4 => format!("stay {s:e} (--stay)"),
        (None, Some(s)) => format!("stay {} (--stay)", s + 0.0),
        (None, None) => format!("stay {} (no route poses)", tc.stay),
    };
    let how = format!(
        "{}; {}; {stay_note}; calibration: {} held-out matches ({}), inverse temperature {:.2}",
        doors_note,
        if tracker.uses_odometry() {
            "odometry from the grids' poses"
        } else if a.no_odometry {
            "odometry off (--no-odometry)"
        } else {
            "no odometry (a grid lacks a pose)"
        },
        calibration.samples,
        if tracker.calibrated_now() { "registered now" } else { "kept with the library" },
        calibration.beta
    );
    if !a.json {
        tell!(out, "route of {} grids against {}: {how}", paths.len(), a.library.display())?;
    }
    // No answer states more than its calibration's held-out matches can support.
    let cap = calibration.probability_cap();
    if calibration.is_thin() {
        say!(
            "warning: the route filter's calibration rests on {} held-out matches{}: probabilities are \
             stated at most {cap:.3} (Laplace's rule of succession); store more grids per place",
            calibration.samples,
            if calibration.beta >= placelib::filter::MAX_BETA {
                " that its scores separate perfectly"
            } else {
                ""
            }
        );
    }
    for (t, path) in paths.iter().enumerate() {
        let (f, s) = (&steps[t].filtered, &smoothed[t]);
        let (fi, si, ei) = (most_probable(f), most_probable(s), most_probable(&steps[t].sensing));
        let sense_p = steps[t].sensing[ei].min(cap);
        let (f, s) = (|i: usize| f[i].min(cap), |i: usize| s[i].min(cap));
        if a.json {
            let v = json!({
                "step": t + 1, "grid": path.display().to_string(),
                "place": places[fi], "probability": f(fi),
                "smoothed": {"place": places[si], "probability": s(si)},
                "sensing": {"place": places[ei], "probability": sense_p},
                "odometry": tracker.uses_odometry(),
            });
            writeln!(out, "{}", serde_json::to_string(&v)?)?;
        } else {
            tell!(
                out,
                "step {:>3}  {}  {} (p {:.3})  smoothed {} (p {:.3})  sensing alone {} (p {:.3})",
                t + 1,
                path.display(),
                places[fi],
                f(fi),
                places[si],
                s(si),
                places[ei],
                sense_p
            )?;
        }
    }
    Ok(())
}

/// Stops recognised together (the store's full search reads every stored grid once per group).
const ROUTE_GROUP: usize = 64;

/// The tracker over the route: each group of grids read again, recognised, stepped, dropped.
fn follow<L: Library>(
    lib: &L,
    cfg: &RecognizeConfig,
    doors: &[(usize, usize)],
    tc: &TrackerConfig,
    paths: &[PathBuf],
    poses: &[Option<Pose2>],
    lib_err: impl Fn(L::Error) -> anyhow::Error,
) -> Result<(RouteTracker, Vec<RouteStep>)> {
    if placelib::runtime::SampleBook::current(lib, cfg).map_err(&lib_err)?.is_none() {
        say!(
            "calibrating the route filter: up to {} stored grids registered against the library now (the library keeps no current calibration for this search)",
            tc.calibration_grids
        );
    }
    let mut tracker = RouteTracker::new(lib, cfg, doors, tc).map_err(&lib_err)?;
    let mut steps = Vec::with_capacity(paths.len());
    for (group, group_poses) in paths.chunks(ROUTE_GROUP).zip(poses.chunks(ROUTE_GROUP)) {
        let grids: Vec<EvidenceGrid> =
            group.iter().map(|p| read_grid(p).map(|g| g.0)).collect::<Result<_>>()?;
        for (r, pose) in lib.recognize_all(&grids, cfg).map_err(&lib_err)?.iter().zip(group_poses) {
            steps.push(tracker.step(r, *pose));
        }
    }
    Ok((tracker, steps))
}

/// `--filter particles`: Monte Carlo localisation over the library's place maps, one grid at a time.
fn particles(
    a: &RecognizeArgs,
    paths: &[PathBuf],
    poses: &[Option<Pose2>],
    cell_sizes_m: &[f64],
    source: &Source,
    places: &[String],
) -> Result<()> {
    anyhow::ensure!(
        a.doors_from.is_none() && a.stay.is_none(),
        "--doors-from and --stay are the place filter's: the particle filter moves by the odometry over \
         the place maps' floors"
    );
    anyhow::ensure!(
        matches!(a.register.metric, crate::args::MetricArg::Lps) && a.register.rotate.is_none(),
        "--metric and --rotate are the registration's: the particle filter scores LPS on compass grids"
    );
    let d = MclConfig::default();
    let cfg = MclConfig {
        particles: a.particles.unwrap_or(d.particles),
        seed: a.particle_seed.unwrap_or(d.seed),
        ..d
    };
    let odometry = !a.no_odometry && poses.iter().all(Option::is_some);
    // Every route grid checked before anything is printed: a compass frame, a pose in bounds.
    for (path, pose) in paths.iter().zip(poses) {
        let Some(p) = pose.filter(|_| odometry) else { continue };
        anyhow::ensure!(
            p.heading_rad.abs() <= placelib::runtime::COMPASS_RAD,
            "{}: its pose heads {} rad: the particle filter needs compass grids (heading 0)",
            path.display(),
            p.heading_rad
        );
        anyhow::ensure!(
            [p.x_m, p.y_m].iter().all(|v| v.is_finite() && v.abs() <= placelib::mcl::MAX_POSITION_M),
            "{}: its pose ({}, {}) m is not within 10^7 m of the frame's origin",
            path.display(),
            p.x_m,
            p.y_m
        );
    }
    let lib_err = |e| store_error(e, &a.library);
    let started = std::time::Instant::now();
    let mut tracker = match source {
        Source::Db(store) => {
            let snapshot = store.snapshot().map_err(lib_err)?;
            ParticleTracker::new(&snapshot, cfg, &Clamp::default()).map_err(lib_err)
        }
        Source::V1(l) => ParticleTracker::new(l, cfg, &Clamp::default()).map_err(anyhow::Error::from),
    }
    .with_context(|| format!("making the place maps of {}", a.library.display()))?;
    let maps = tracker.filter().maps().len();
    let library_cell_m = tracker.filter().maps()[0].grid().cell_size_m();
    if let Some((path, c)) = paths.iter().zip(cell_sizes_m).find(|(_, &c)| c != library_cell_m) {
        bail!(
            "{}: cells of {c} m, the library's are {library_cell_m} m: a route is recognised at the library's cell size",
            path.display()
        );
    }
    say!(
        "fused {maps} place maps from the library's stored grids at their poses in {:.1} s",
        started.elapsed().as_secs_f64()
    );
    let mut out = std::io::stdout().lock();
    if !a.json {
        tell!(
            out,
            "route of {} grids against {}: particle filter over {maps} place maps (each place's stored grids \
             fused at their poses), {} particles, seed {}; {}; positions in the library's frame; probabilities are the \
             particles' shares (not calibrated)",
            paths.len(),
            a.library.display(),
            cfg.particles,
            cfg.seed,
            if odometry {
                "odometry from the grids' poses"
            } else if a.no_odometry {
                "odometry off (--no-odometry)"
            } else {
                "no odometry (a grid lacks a pose)"
            },
        )?;
    }
    for (t, (path, pose)) in paths.iter().zip(poses).enumerate() {
        let (grid, _) = read_grid(path)?;
        let e = tracker
            .step(&grid, pose.filter(|_| odometry))
            .with_context(|| format!("recognising {} against {}", path.display(), a.library.display()))?;
        let p = e.place_probabilities[e.place];
        if a.json {
            let v = json!({
                "step": t + 1, "grid": path.display().to_string(), "filter": "particles",
                "place": places[e.place], "probability": p,
                "position_m": e.position_m, "spread_m": e.tracked.then_some(e.spread_m),
                "tracked": e.tracked, "odometry": odometry,
            });
            writeln!(out, "{}", serde_json::to_string(&v)?)?;
        } else {
            let spread = if e.tracked {
                format!("spread {:.2} m", e.spread_m)
            } else {
                "a fix from the registrations alone (the first step, or no odometry since the last)".into()
            };
            tell!(
                out,
                "step {:>3}  {}  {} (p {:.3})  at ({:.2}, {:.2}) m, {spread}",
                t + 1,
                path.display(),
                places[e.place],
                p,
                e.position_m[0],
                e.position_m[1],
            )?;
        }
    }
    Ok(())
}
