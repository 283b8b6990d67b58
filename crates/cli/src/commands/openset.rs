//! `placelearn calibrate`, the "unknown place" answer of `recognize`, and `placelearn discover`.
//!
//! The open-set answer is placelib's ([`placelib::runtime::Recognizer`]): calibration samples from
//! stored grids registered against the library (each against the rest, known, and against the other
//! places, unknown), then a logistic fit to the prior. `calibrate` stores the samples in the library
//! database with the library's revision; `recognize` uses them while the library is unchanged and
//! otherwise fits from a fresh sample (saying so on stderr). A version-1 file is always calibrated
//! afresh.

use super::library::{on_library, open_read, paths_from, store_error, Source};
use super::read_grid;
use crate::args::{CalibrateArgs, DiscoverArgs, OpenSetOptions};
use crate::config::{open_set as options, recognize_config};
use anyhow::{bail, Context, Result};
use evgrid::EvidenceGrid;
use placelib::discovery::{
    discover as discover_places, discover_route, discovery_samples, DiscoveryConfig, Route,
};
use placelib::filter::OdometryModel;
use placelib::mcl::MAX_POSITION_M;
use placelib::openset::{self_score, OpenSet};
use placelib::runtime::{self, CalibrationRecord, FitNote, Recognizer, CALIBRATION_NAME};
use placelib::RecognizeConfig;
use placestore::{OpenOptions, Store};
use serde_json::json;
use std::io::Write;
use std::path::Path;

/// What `recognize` and `discover` say of how the model was had.
fn note(source: &Source, lib: &Path, how: &FitNote) -> String {
    match how.why_fitted {
        None => format!("open-set model: stored calibration of {} grids", how.grids),
        Some(why) => {
            let why =
                if matches!(source, Source::V1(_)) { "a version-1 file keeps no calibration" } else { why };
            format!(
                "open-set model: fitted now on {} stored grids ({why}; `placelearn calibrate {}` stores one)",
                how.grids,
                lib.display()
            )
        }
    }
}

/// The open-set model for `recognize`: `None`, with a note, for a library that cannot learn one (fewer
/// than two places, or no place with two grids), else the library's ([`context`]'s, with a note when
/// fitted now). One snapshot of the library for all of it.
pub fn for_recognize(
    source: &Source,
    lib: &Path,
    cfg: &RecognizeConfig,
    o: &OpenSetOptions,
    notes: &mut Vec<String>,
) -> Result<Option<Recognizer>> {
    let pb = crate::progress::bar(o.calibration_grids as u64, "calibrating the unknown-place model");
    let r = on_library!(source, lib, |l| learnable(l, cfg, &options(o), &|n| pb.set_position(n as u64)))
        .with_context(|| format!("fitting the open-set model of library {}", lib.display()));
    pb.finish_and_clear();
    match r? {
        None => {
            notes.push(format!(
                "library {}: no unknown-place check (learning it needs two places, one of them with two grids)",
                lib.display()
            ));
            Ok(None)
        }
        Some((r, how)) => {
            if how.why_fitted.is_some() {
                notes.push(note(source, lib, &how));
            }
            Ok(Some(r))
        }
    }
}

/// The library's recognizer, `None` when it cannot learn one ([`runtime::can_learn`]).
fn learnable<L: runtime::Library>(
    l: &L,
    cfg: &RecognizeConfig,
    o: &runtime::OpenSetOptions,
    progress: &dyn Fn(usize),
) -> std::result::Result<Option<(Recognizer, FitNote)>, L::Error> {
    if !runtime::can_learn(&runtime::Library::ids(l)) {
        return Ok(None);
    }
    Recognizer::for_library(l, cfg, o, progress).map(Some)
}

/// The library's open-set model: stored samples when the library is unchanged since `calibrate`,
/// else a fresh calibration of up to `--calibration-grids` stored grids (with a progress bar).
pub fn context(
    source: &Source,
    lib: &Path,
    cfg: &RecognizeConfig,
    o: &OpenSetOptions,
) -> Result<(Recognizer, FitNote)> {
    check_places(source, lib, " (or --unknown off)")?;
    let pb = crate::progress::bar(o.calibration_grids as u64, "calibrating the unknown-place model");
    let r = on_library!(source, lib, |l| Recognizer::for_library(l, cfg, &options(o), &|n| pb
        .set_position(n as u64)))
    .with_context(|| format!("fitting the open-set model of library {}", lib.display()));
    pb.finish_and_clear();
    r
}

/// Keeps the library's open-set calibration current after `what` changed it (`train`, `forget`,
/// `library import`): the stored sample grids are registered against the new grids, grids that enter
/// the sample against the library (placestore's [`Store::update_calibration`]), with a bar and one line
/// saying what it cost. The change itself is already stored: a failure here says so.
pub fn keep_calibration(store: &mut Store, lib: &Path, what: &str) -> Result<()> {
    let started = std::time::Instant::now();
    let defaults = runtime::OpenSetOptions::default();
    let cfg = RecognizeConfig::default();
    let pb = crate::progress::bar(0, "unknown-place model");
    let r = store.update_calibration((&cfg, defaults.calibration_grids), &|done, total| {
        pb.set_length(total as u64);
        pb.set_position(done as u64);
    });
    pb.finish_and_clear();
    let u = r
        .map_err(|e| store_error(e, lib))
        .with_context(|| format!("{what}: done; updating the open-set calibration of library {} failed (`placelearn calibrate {}` makes it anew)", lib.display(), lib.display()))?;
    let c = u.cost;
    let how = if u.fresh { "made" } else { "updated" };
    let stale = if u.stored { "" } else { " (not stored: another writer changed the library meanwhile)" };
    let full = match c.full_searches {
        1 => "1 sample grid searched in full".to_string(),
        n => format!("{n} sample grids searched in full"),
    };
    say!(
        "library {}: open-set calibration {how} in {:.2} s: {} sample grids; {} registrations, {full}{stale}",
        lib.display(),
        started.elapsed().as_secs_f64(),
        c.samples,
        c.registrations,
    );
    Ok(())
}

/// Refuses a library of fewer than two places; `hint`: what the command can do instead.
fn check_places(source: &Source, lib: &Path, hint: &str) -> Result<()> {
    let places = match source {
        Source::Db(store) => store.snapshot().map_err(|e| store_error(e, lib))?.places().len(),
        Source::V1(l) => l.places().len(),
    };
    anyhow::ensure!(
        places >= 2,
        "library {} has {places} place(s): telling an unknown place needs at least two{hint}",
        lib.display()
    );
    Ok(())
}

pub fn calibrate(a: CalibrateArgs) -> Result<()> {
    let started = std::time::Instant::now();
    let source = open_read(&a.library)?;
    let Source::Db(_) = &source else {
        bail!(
            "library {} is a version-1 library file, which keeps no calibration: convert it with `placelearn library import {} NEW`",
            a.library.display(),
            a.library.display()
        );
    };
    let cfg = recognize_config(&a.register);
    check_places(&source, &a.library, "")?;
    drop(source);
    let limit = a.open_set.calibration_grids;
    let mut store = Store::open(
        &a.library,
        OpenOptions {
            busy_timeout: std::time::Duration::from_secs_f64(a.writer.busy_timeout),
            ..Default::default()
        },
    )
    .map_err(|e| store_error(e, &a.library))?;
    let pb = crate::progress::bar(0, "calibrating");
    let u = store.rebuild_calibration(&cfg, limit, &|done, total| {
        pb.set_length(total as u64);
        pb.set_position(done as u64);
    });
    pb.finish_and_clear();
    let u = u.map_err(|e| store_error(e, &a.library))?;
    anyhow::ensure!(
        u.stored,
        "library {}: another writer changed the library while it was calibrated; run calibrate again",
        a.library.display()
    );
    let record = {
        let snapshot = store.snapshot().map_err(|e| store_error(e, &a.library))?;
        let text = snapshot.calibration(CALIBRATION_NAME).map_err(|e| store_error(e, &a.library))?;
        let text = text.context("the calibration was just stored")?.1;
        CalibrationRecord::from_json(&text)?.context("the calibration was just stored")?
    };
    let model = OpenSet::fit(&record.samples, a.open_set.unknown_prior)
        .with_context(|| format!("fitting the open-set model of library {}", a.library.display()))?;
    say!(
        "library {}: open-set calibration of {} stored grids ({} known and {} unknown samples) stored in {:.2} s; at prior {}: weights {:.2?}, bias {:.2}; train and forget keep it current",
        a.library.display(),
        record.grids,
        model.samples[0],
        model.samples[1],
        started.elapsed().as_secs_f64(),
        a.open_set.unknown_prior,
        model.weights,
        model.bias
    );
    Ok(())
}

pub fn discover(a: DiscoverArgs) -> Result<()> {
    let paths = paths_from(&a.tour, a.queries.as_deref())?;
    match paths.len() {
        0 => bail!("the tour has no grids"),
        1 => bail!(
            "the tour has one grid ({}): discovery needs at least two (one grid is one place)",
            paths[0].display()
        ),
        _ => {}
    }
    if a.out.exists() {
        bail!("{}: already exists; discover writes a new library", a.out.display());
    }
    crate::fsio::check_parent(&a.out)?;
    let route: Vec<(EvidenceGrid, sensorlog::Provenance)> =
        paths.iter().map(|p| read_grid(p)).collect::<Result<_>>()?;
    let cell = route[0].0.cell_size_m();
    for (p, (g, _)) in paths.iter().zip(&route) {
        if (g.cell_size_m() - cell).abs() > 1e-9 * cell {
            bail!(
                "{}: cells of {} m, but the tour's first grid ({}) has {} m: one tour, one cell size",
                p.display(),
                g.cell_size_m(),
                paths[0].display(),
                cell
            );
        }
    }
    let (odometry, route_note) = route_of(&route, &paths, a.no_odometry)?;
    let cfg = recognize_config(&a.register);
    let source = open_read(&a.calibration)?;
    let calibration_cell_m = match &source {
        Source::Db(reader) => reader.store().cell_size_m().map_err(|e| store_error(e, &a.calibration))?,
        Source::V1(l) => l.cell_size_m(),
    };
    if let Some(c) = calibration_cell_m.filter(|&c| c != cell) {
        bail!(
            "{}: cells of {cell} m, the calibration library's ({}) are {c} m: discover with a library sensed alike",
            paths[0].display(),
            a.calibration.display()
        );
    }
    let (recognizer, how) = context(&source, &a.calibration, &cfg, &a.open_set)?;
    let how = note(&source, &a.calibration, &how);
    // The discovery model: the calibration's samples without the margin.
    let model = OpenSet::fit(&discovery_samples(recognizer.samples()), a.open_set.unknown_prior)
        .with_context(|| format!("fitting the discovery model from library {}", a.calibration.display()))?;
    drop(source);
    let grids: Vec<EvidenceGrid> = route.iter().map(|(g, _)| g.clone()).collect();
    let n = grids.len();
    let pb = crate::progress::bar(n as u64, "registering");
    let labels = vec![0; n];
    let m = placelib::score_matrix(&grids, &labels, &["tour".into()], None, &cfg, &|| pb.inc(1))
        .context("registering the tour's grids against each other")?;
    pb.finish_and_clear();
    let selfs: Vec<f64> = grids.iter().map(|g| self_score(g, &cfg.metric)).collect();
    let dcfg = DiscoveryConfig { threshold: a.threshold, merge: !a.no_merge };
    let score = |i: usize, j: usize| if i == j { selfs[i] } else { m.score(i, j) };
    let d = match &odometry {
        Some(odometry_m) => {
            let extents_m = m.extents_m.clone().unwrap_or_default();
            let along = Route {
                odometry_m,
                travelled_m: &[],
                extents_m: &extents_m,
                model: OdometryModel::default(),
            };
            discover_route(n, score, |i, j| m.offsets_m[i * n + j], &along, &model, &dcfg)?
        }
        None => discover_places(n, score, &model, &dcfg)?,
    };
    let name = |k: usize| format!("place-{:03}", k + 1);
    let mut store =
        Store::open_or_create(&a.out, OpenOptions::default()).map_err(|e| store_error(e, &a.out))?;
    store
        .insert(
            route
                .iter()
                .zip(&paths)
                .zip(&d.assignment)
                .map(|(((g, prov), p), &k)| {
                    (
                        name(k),
                        g.clone(),
                        sensorlog::Provenance { source_grid: Some(p.display().to_string()), ..prov.clone() },
                    )
                })
                .collect(),
        )
        .map_err(|e| store_error(e, &a.out))?;
    keep_calibration(&mut store, &a.out, "the discovered library")?;
    let mut out = std::io::stdout().lock();
    let mut seen = vec![false; d.places];
    for (t, (p, &k)) in paths.iter().zip(&d.assignment).enumerate() {
        let new = !seen[k];
        seen[k] = true;
        // Called new when it came, though the merge pass may have joined its place to an earlier one.
        let called_new = t == 0 || d.p_unknown[t] > a.threshold;
        if a.json {
            let v = json!({"step": t + 1, "grid": p.display().to_string(), "place": name(k), "first_grid_of_place": new, "called_new": called_new, "p_unknown": d.p_unknown[t]});
            writeln!(out, "{}", serde_json::to_string(&v)?)?;
        } else {
            tell!(
                out,
                "step {:>3}  {}  {}{}  (P(unknown) when it came {:.3})",
                t + 1,
                p.display(),
                name(k),
                match (called_new, new) {
                    (true, true) => " (new)",
                    (true, false) => " (new when it came; merged since)",
                    _ => "",
                },
                d.p_unknown[t]
            )?;
        }
    }
    if a.json {
        let v = json!({"grids": n, "places": d.places, "merges": d.merges, "along_route": odometry.is_some(), "route": route_note, "library": a.out.display().to_string()});
        writeln!(out, "{}", serde_json::to_string(&v)?)?;
    }
    say!(
        "{n} grids, {} places ({}), {route_note}; library {} written. {}",
        d.places,
        if a.no_merge {
            "no merge pass".to_string()
        } else {
            format!("{} joined by the merge pass", d.merges)
        },
        a.out.display(),
        how.replace("open-set model", "calibration")
    );
    Ok(())
}

/// The route's odometry for discovery: every grid's pose (a compass pose, all in one frame: one log's
/// fixed frame or one simulated world's), or `None` and why not. A pose beyond 10^7 m is refused.
fn route_of(
    route: &[(EvidenceGrid, sensorlog::Provenance)],
    paths: &[std::path::PathBuf],
    ignore: bool,
) -> Result<(Option<Vec<[f64; 2]>>, String)> {
    if ignore {
        return Ok((None, "from the grids alone (--no-odometry)".into()));
    }
    let frame = |p: &sensorlog::Provenance| match &p.start_in_fixed {
        Some(_) => format!(
            "the {} frame of log {}",
            p.fixed_frame.as_deref().unwrap_or("(unnamed)"),
            p.source_log.as_deref().unwrap_or("(unnamed)")
        ),
        None => format!("world {}", p.world.as_deref().unwrap_or("(unnamed)")),
    };
    for (path, (_, prov)) in paths.iter().zip(route) {
        if let Some(p) = runtime::pose_of(prov) {
            if !(p.x_m.abs() <= MAX_POSITION_M && p.y_m.abs() <= MAX_POSITION_M) {
                bail!(
                    "{}: pose ({}, {}) m is beyond {MAX_POSITION_M:e} m of its frame's origin: not a position along a route",
                    path.display(),
                    p.x_m,
                    p.y_m
                );
            }
        }
    }
    let first = frame(&route[0].1);
    let mut at = Vec::with_capacity(route.len());
    for ((_, prov), path) in route.iter().zip(paths) {
        let why = match runtime::pose_of(prov) {
            None => "has no pose".to_string(),
            Some(p) if p.heading_rad.abs() > runtime::COMPASS_RAD => format!(
                "has a turned pose (heading {} rad; discovery along a route registers compass grids, heading 0)",
                p.heading_rad
            ),
            Some(_) if frame(prov) != first => format!("has its pose in {}, the first grid's in {first}", frame(prov)),
            Some(p) => {
                at.push([p.x_m, p.y_m]);
                continue;
            }
        };
        return Ok((None, format!("from the grids alone ({} {why})", path.display())));
    }
    Ok((Some(at), format!("along the route (the grids' poses in {first} as the odometry)")))
}
