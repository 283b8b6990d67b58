//! `placelearn recognize --tour`: the grids of one route, recognised with the place filter.
//!
//! The observation model is calibrated inside the library (every stored grid, up to
//! [`CALIBRATION_GRIDS`], registered against the others); the doors come from a world (`--doors-from`)
//! or connect every place; a grid's pose is its provenance's (`start_in_fixed` for a grid from a log,
//! else the simulated `start_in_world`), for the stored grids and the route's alike.

use super::library::{engine, metric, open_read, query_paths, search_options, store_error, Source};
use super::read_grid;
use crate::args::RecognizeArgs;
use anyhow::{bail, Context, Result};
use evgrid::EvidenceGrid;
use placelib::filter::{
    most_probable, smooth, Calibration, HeldOut, Observation, OdometryModel, PlaceFilter, Transitions,
};
use placelib::{Recognition, RecognizeConfig, Rule};
use sensorlog::{Pose2, Provenance, Vec2};
use serde_json::json;
use std::collections::HashMap;
use std::io::Write;
use std::path::PathBuf;

/// Most stored grids registered against the library to calibrate the filter (the first ones stored).
pub const CALIBRATION_GRIDS: usize = 400;

/// The pose a grid's frame has in its fixed frame, from its provenance.
fn pose_of(p: &Provenance) -> Option<Pose2> {
    p.start_in_fixed.or(p.start_in_world)
}

/// The library in memory for the route: places, each entry's place and pose, and full recognition.
struct Library {
    places: Vec<String>,
    /// id -> (place index, pose).
    entries: HashMap<u64, (usize, Option<Pose2>)>,
    /// Stored grids for the calibration: (id, grid).
    calibration: Vec<(u64, EvidenceGrid)>,
}

fn recognize_all(
    source: &Source,
    grids: &[EvidenceGrid],
    cfg: &RecognizeConfig,
    lib: &std::path::Path,
) -> Result<Vec<Recognition>> {
    match source {
        Source::Db(store) => {
            let snap = store.snapshot().map_err(|e| store_error(e, lib))?;
            snap.recognize_many(grids, cfg)
                .map_err(|e| store_error(e, lib))?
                .into_iter()
                .map(|r| r.map_err(|e| store_error(e, lib)))
                .collect()
        }
        Source::V1(l) => grids.iter().map(|g| Ok(l.recognize(g, cfg)?)).collect(),
    }
}

fn library(source: &Source, lib: &std::path::Path) -> Result<Library> {
    match source {
        Source::Db(store) => {
            let snap = store.snapshot().map_err(|e| store_error(e, lib))?;
            let places = snap.places().to_vec();
            let index: HashMap<&str, usize> =
                places.iter().enumerate().map(|(i, p)| (p.as_str(), i)).collect();
            let mut entries = HashMap::new();
            for e in store.entries(None).map_err(|e| store_error(e, lib))? {
                let p = *index.get(e.place.as_str()).context("an entry names a place the library lacks")?;
                entries.insert(e.id, (p, pose_of(&e.provenance)));
            }
            let calibration = snap
                .grids(CALIBRATION_GRIDS)
                .map_err(|e| store_error(e, lib))?
                .into_iter()
                .map(|(id, _, g)| (id, g))
                .collect();
            Ok(Library { places, entries, calibration })
        }
        Source::V1(l) => Ok(Library {
            places: l.places().to_vec(),
            entries: l.entries().iter().map(|e| (e.id, (e.place, pose_of(&e.provenance)))).collect(),
            calibration: l
                .entries()
                .iter()
                .take(CALIBRATION_GRIDS)
                .map(|e| (e.id, e.grid().clone()))
                .collect(),
        }),
    }
}

/// Each place's best score and its best entries (up to three, best first), skipping entry `skip`.
fn per_place(r: &Recognition, lib: &Library, skip: Option<u64>) -> (Vec<f64>, Vec<Vec<u64>>) {
    let k = lib.places.len();
    let mut best = vec![f64::NEG_INFINITY; k];
    let mut order: Vec<Vec<(f64, u64)>> = vec![Vec::new(); k];
    for (id, reg) in &r.matches {
        if Some(*id) == skip {
            continue;
        }
        if let Some(&(p, _)) = lib.entries.get(id) {
            if reg.score > best[p] {
                best[p] = reg.score;
            }
            order[p].push((reg.score, *id));
        }
    }
    let top = order
        .into_iter()
        .map(|mut v| {
            v.sort_by(|a, b| b.0.total_cmp(&a.0));
            v.into_iter().take(placestudy::tours::POSITION_CANDIDATES).map(|x| x.1).collect()
        })
        .collect();
    (best, top)
}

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
    anyhow::ensure!((0.0..1.0).contains(&a.stay), "--stay must be at least 0 and below 1, found {}", a.stay);
    let paths: Vec<PathBuf> = query_paths(a)?;
    anyhow::ensure!(!paths.is_empty(), "a tour needs at least one grid");
    // Every grid is read (and so checked) before anything is printed.
    let route: Vec<(EvidenceGrid, Provenance)> = paths.iter().map(|p| read_grid(p)).collect::<Result<_>>()?;
    let source = open_read(&a.library)?;
    let lib = library(&source, &a.library)?;
    anyhow::ensure!(
        lib.places.len() >= 2,
        "library {} has {} place(s): a route needs at least two to choose from",
        a.library.display(),
        lib.places.len()
    );
    let cfg = RecognizeConfig {
        metric: metric(a.register.metric),
        rule: Rule::BestMatch,
        engine: engine(a.register.engine),
        search: search_options(&a.register),
        parallel: true,
    };
    let ctx = || format!("recognising against {}", a.library.display());
    // Calibration: each stored grid against the others.
    let cal_grids: Vec<EvidenceGrid> = lib.calibration.iter().map(|(_, g)| g.clone()).collect();
    let held: Vec<HeldOut> = recognize_all(&source, &cal_grids, &cfg, &a.library)
        .with_context(ctx)?
        .iter()
        .zip(&lib.calibration)
        .filter_map(|(r, (id, _))| {
            let truth = lib.entries.get(id)?.0;
            Some(HeldOut { truth, scores: per_place(r, &lib, Some(*id)).0 })
        })
        .collect();
    let calibration = Calibration::fit(lib.places.len(), &held).context("calibrating the filter")?;
    let (doors, doors_note) = doors(a, &lib.places)?;
    let transitions = Transitions::new(lib.places.len(), &doors, a.stay, 0.01)?;
    let grids: Vec<EvidenceGrid> = route.iter().map(|(g, _)| g.clone()).collect();
    let answers = recognize_all(&source, &grids, &cfg, &a.library).with_context(ctx)?;
    let poses_known =
        route.iter().all(|(_, p)| pose_of(p).is_some()) && lib.entries.values().all(|e| e.1.is_some());
    let odometry = (!a.no_odometry && poses_known).then(OdometryModel::default);
    let observations: Vec<Observation> = answers
        .iter()
        .zip(&route)
        .map(|(r, (_, prov))| {
            let (scores, top) = per_place(r, &lib, None);
            let position_by_place = odometry.map(|_| {
                top.iter()
                    .map(|ids| {
                        ids.iter()
                            .filter_map(|id| {
                                let pose = lib.entries.get(id)?.1?;
                                let reg = r.matches.iter().find(|m| m.0 == *id)?.1;
                                let p = pose.transform_point(Vec2::new(reg.offset_m[0], reg.offset_m[1]));
                                Some([p.x, p.y])
                            })
                            .collect()
                    })
                    .collect()
            });
            let odometry_m = odometry.and_then(|_| pose_of(prov)).map(|p| [p.x_m, p.y_m]);
            Observation { likelihood: calibration.likelihood(&scores), position_by_place, odometry_m }
        })
        .collect();
    let mut filter = PlaceFilter::new(transitions.clone(), odometry);
    let filtered: Vec<Vec<f64>> = observations.iter().map(|o| filter.update(o).to_vec()).collect();
    let smoothed = smooth(&transitions, odometry.as_ref(), &observations);
    let mut out = std::io::stdout().lock();
    let how = format!(
        "{}; {}; calibration: {} held-out matches, inverse temperature {:.2}",
        doors_note,
        if odometry.is_some() {
            "odometry from the grids' poses"
        } else if a.no_odometry {
            "odometry off (--no-odometry)"
        } else {
            "no odometry (a grid lacks a pose)"
        },
        calibration.samples,
        calibration.beta
    );
    if !a.json {
        writeln!(out, "route of {} grids against {}: {how}", paths.len(), a.library.display())?;
    }
    for (t, path) in paths.iter().enumerate() {
        let (f, s) = (&filtered[t], &smoothed[t]);
        let (fi, si, ei) = (most_probable(f), most_probable(s), most_probable(&observations[t].likelihood));
        let sense_p = observations[t].likelihood[ei];
        if a.json {
            let v = json!({
                "step": t + 1, "grid": path.display().to_string(),
                "place": lib.places[fi], "probability": f[fi],
                "smoothed": {"place": lib.places[si], "probability": s[si]},
                "sensing": {"place": lib.places[ei], "probability": sense_p},
                "odometry": odometry.is_some(),
            });
            writeln!(out, "{}", serde_json::to_string(&v)?)?;
        } else {
            writeln!(
                out,
                "step {:>3}  {}  {} (p {:.3})  smoothed {} (p {:.3})  sensing alone {} (p {:.3})",
                t + 1,
                path.display(),
                lib.places[fi],
                f[fi],
                lib.places[si],
                s[si],
                lib.places[ei],
                sense_p
            )?;
        }
    }
    Ok(())
}
