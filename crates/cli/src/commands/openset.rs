//! `placelearn calibrate`, the "unknown place" answer of `recognize`, and `placelearn discover`.
//!
//! The open-set model is placelib's ([`placelib::openset`]): calibration samples from stored grids
//! registered against the library (each against the rest, known, and against the other places,
//! unknown), then a logistic fit to the prior. `calibrate` stores the samples in the library database
//! with the library's revision; `recognize` uses them while the library is unchanged and otherwise
//! fits from a fresh sample (saying so on stderr). A version-1 file is always calibrated afresh.

use super::library::{engine, metric, open_read, paths_from, search_options, store_error, Source};
use super::read_grid;
use crate::args::{CalibrateArgs, DiscoverArgs, OpenSetOptions};
use anyhow::{bail, Context, Result};
use evgrid::EvidenceGrid;
use placelib::discovery::{discover as discover_places, discovery_samples, DiscoveryConfig};
use placelib::openset::{self_score, similarity, Evidence, OpenSet, OpenSetSample};
use placelib::{Metric, Recognition, RecognizeConfig, Registration, Rule};
use placestore::{OpenOptions, Store};
use serde::{Deserialize, Serialize};
use serde_json::json;
use std::collections::HashMap;
use std::io::Write;
use std::path::Path;

/// The name of the open-set calibration in a library database.
pub const CALIBRATION_NAME: &str = "open-set";
const FORMAT: &str = "placelearn-open-set";
const VERSION: u32 = 1;

/// The stored calibration: the samples (so any prior can be fitted from them) and what they came from.
#[derive(Debug, Serialize, Deserialize)]
struct StoredCalibration {
    format: String,
    version: u32,
    /// The metric the scores were registered with.
    metric: String,
    /// Stored grids registered.
    grids: usize,
    samples: Vec<OpenSetSample>,
}

/// What recognition needs of the library to give P(unknown).
pub struct OpenSetContext {
    pub model: OpenSet,
    entries: SelfScores,
    places: usize,
    metric: Metric,
    /// The calibration samples the model was fitted on.
    pub samples: Vec<OpenSetSample>,
    /// How the model was had, for stderr.
    pub note: String,
}

impl OpenSetContext {
    /// The evidence of a query from its registrations against the library, skipping the entries
    /// `skip` says to.
    fn evidence(
        &self,
        query: &EvidenceGrid,
        matches: &[(u64, Registration)],
        skip: impl Fn(u64, usize) -> bool,
    ) -> Option<Evidence> {
        let sq = self_score(query, &self.metric);
        let sims = matches.iter().filter_map(|(id, reg)| {
            let &(place, ss) = self.entries.get(id)?;
            (!skip(*id, place)).then(|| (place, similarity(reg.score, sq, ss)))
        });
        Evidence::from_similarities(self.places, sims).map(|(_, e)| e)
    }

    /// P(unknown) of a recognised query.
    pub fn p_unknown(&self, query: &EvidenceGrid, r: &Recognition) -> Option<f64> {
        self.evidence(query, &r.matches, |_, _| false).map(|e| self.model.probability_unknown(&e))
    }
}

/// Stored grids for a calibration: the first of every place, then the second of every place, ...,
/// up to `limit`.
fn spread(ids: &[(u64, usize)], places: usize, limit: usize) -> Vec<u64> {
    let mut by_place: Vec<Vec<u64>> = vec![Vec::new(); places];
    for &(id, p) in ids {
        if let Some(v) = by_place.get_mut(p) {
            v.push(id);
        }
    }
    let mut out = Vec::new();
    let longest = by_place.iter().map(Vec::len).max().unwrap_or(0);
    'outer: for k in 0..longest {
        for v in &by_place {
            if let Some(&id) = v.get(k) {
                if out.len() == limit {
                    break 'outer;
                }
                out.push(id);
            }
        }
    }
    out.sort_unstable();
    out
}

/// Entry id -> (place index, self score).
type SelfScores = HashMap<u64, (usize, f64)>;

/// The library's entries with their self scores, its places and revision (`None` for a version-1 file).
fn entries(source: &Source, lib: &Path, m: &Metric) -> Result<(SelfScores, usize, Option<String>)> {
    Ok(match source {
        Source::Db(store) => {
            let snap = store.snapshot().map_err(|e| store_error(e, lib))?;
            let scores = snap.self_scores(m).map_err(|e| store_error(e, lib))?;
            let rev = snap.revision().map_err(|e| store_error(e, lib))?;
            (scores.into_iter().map(|(id, p, s)| (id, (p, s))).collect(), snap.places().len(), Some(rev))
        }
        Source::V1(l) => (
            l.entries().iter().map(|e| (e.id, (e.place, self_score(e.grid(), m)))).collect(),
            l.places().len(),
            None,
        ),
    })
}

/// Registers a spread of stored grids against the library and makes the calibration samples.
fn fresh_samples(
    source: &Source,
    lib: &Path,
    cfg: &RecognizeConfig,
    ctx: &OpenSetContext,
    limit: usize,
) -> Result<(Vec<OpenSetSample>, usize)> {
    let ids: Vec<(u64, usize)> = match source {
        Source::Db(store) => store.snapshot().map_err(|e| store_error(e, lib))?.ids(),
        Source::V1(l) => l.entries().iter().map(|e| (e.id, e.place)).collect(),
    };
    let chosen = spread(&ids, ctx.places, limit);
    let grids: Vec<(u64, usize, EvidenceGrid)> = match source {
        Source::Db(store) => {
            store.snapshot().and_then(|s| s.grids_of(&chosen)).map_err(|e| store_error(e, lib))?
        }
        Source::V1(l) => l
            .entries()
            .iter()
            .filter(|e| chosen.binary_search(&e.id).is_ok())
            .map(|e| (e.id, e.place, e.grid().clone()))
            .collect(),
    };
    let queries: Vec<EvidenceGrid> = grids.iter().map(|g| g.2.clone()).collect();
    let pb = crate::progress::bar(queries.len() as u64, "calibrating");
    let recognitions: Vec<Recognition> = match source {
        Source::Db(store) => {
            let snap = store.snapshot().map_err(|e| store_error(e, lib))?;
            let mut out = Vec::with_capacity(queries.len());
            for chunk in queries.chunks(64) {
                for r in snap.recognize_many(chunk, cfg).map_err(|e| store_error(e, lib))? {
                    out.push(r.map_err(|e| store_error(e, lib))?);
                    pb.inc(1);
                }
            }
            out
        }
        Source::V1(l) => queries
            .iter()
            .map(|g| {
                pb.inc(1);
                l.recognize(g, cfg)
            })
            .collect::<placelib::Result<_>>()?,
    };
    pb.finish_and_clear();
    let mut samples = Vec::with_capacity(2 * grids.len());
    for ((id, place, g), r) in grids.iter().zip(&recognitions) {
        let own_others = ctx.entries.iter().any(|(j, e)| j != id && e.0 == *place);
        if own_others {
            if let Some(e) = ctx.evidence(g, &r.matches, |j, _| j == *id) {
                samples.push(OpenSetSample { features: e.features(), unknown: false });
            }
        }
        if let Some(e) = ctx.evidence(g, &r.matches, |_, p| p == *place) {
            samples.push(OpenSetSample { features: e.features(), unknown: true });
        }
    }
    Ok((samples, grids.len()))
}

fn metric_name(m: &Metric) -> String {
    format!("{m:?}")
}

/// The library's entries and places, without a model yet; and its revision.
fn unfitted(source: &Source, lib: &Path, cfg: &RecognizeConfig) -> Result<(OpenSetContext, Option<String>)> {
    let (entries, places, revision) = entries(source, lib, &cfg.metric)?;
    anyhow::ensure!(
        places >= 2,
        "library {} has {places} place(s): telling an unknown place needs at least two (or --unknown off)",
        lib.display()
    );
    let ctx = OpenSetContext {
        model: OpenSet { weights: [0.0; 3], bias: 0.0, prior_unknown: 0.5, samples: [0, 0] },
        entries,
        places,
        metric: cfg.metric,
        samples: Vec::new(),
        note: String::new(),
    };
    Ok((ctx, revision))
}

/// The open-set model for `recognize`: `None`, with a note, for a library that cannot learn one (fewer
/// than two places, or no place with two grids), else [`context`] (with a note when fitted now).
pub fn for_recognize(
    source: &Source,
    lib: &Path,
    cfg: &RecognizeConfig,
    o: &OpenSetOptions,
    notes: &mut Vec<String>,
) -> Result<Option<OpenSetContext>> {
    let ids: Vec<(u64, usize)> = match source {
        Source::Db(store) => store.snapshot().map_err(|e| store_error(e, lib))?.ids(),
        Source::V1(l) => l.entries().iter().map(|e| (e.id, e.place)).collect(),
    };
    let mut per_place: HashMap<usize, usize> = HashMap::new();
    for (_, p) in &ids {
        *per_place.entry(*p).or_default() += 1;
    }
    if per_place.len() < 2 || per_place.values().all(|&n| n < 2) {
        notes.push(format!(
            "library {}: no unknown-place check (learning it needs two places, one of them with two grids)",
            lib.display()
        ));
        return Ok(None);
    }
    let c = context(source, lib, cfg, o)?;
    if c.note.contains("fitted now") {
        notes.push(c.note.clone());
    }
    Ok(Some(c))
}

/// The library's open-set model: stored samples when the library is unchanged since `calibrate`,
/// else a fresh calibration of up to `--calibration-grids` stored grids.
pub fn context(
    source: &Source,
    lib: &Path,
    cfg: &RecognizeConfig,
    o: &OpenSetOptions,
) -> Result<OpenSetContext> {
    let (mut ctx, revision) = unfitted(source, lib, cfg)?;
    let mut stored = None;
    let mut why = "a version-1 file keeps no calibration";
    if let (Source::Db(store), Some(rev)) = (source, &revision) {
        let snap = store.snapshot().map_err(|e| store_error(e, lib))?;
        why = "none stored";
        if let Some((at, text)) = snap.calibration(CALIBRATION_NAME).map_err(|e| store_error(e, lib))? {
            let c: StoredCalibration = serde_json::from_str(&text)
                .with_context(|| format!("library {}: its open-set calibration is damaged", lib.display()))?;
            if c.format != FORMAT || c.version != VERSION {
                why = "the stored one is of another version";
            } else if &at != rev {
                why = "the library changed since it was stored";
            } else if c.metric != metric_name(&cfg.metric) {
                why = "the stored one is for another metric";
            } else {
                stored = Some(c);
            }
        }
    }
    let (samples, note) = match stored {
        Some(c) => {
            let note = format!("open-set model: stored calibration of {} grids", c.grids);
            (c.samples, note)
        }
        None => {
            let (s, n) = fresh_samples(source, lib, cfg, &ctx, o.calibration_grids)?;
            let note = format!(
                "open-set model: fitted now on {n} stored grids ({why}; `placelearn calibrate {}` stores one)",
                lib.display()
            );
            (s, note)
        }
    };
    ctx.model = OpenSet::fit(&samples, o.unknown_prior)
        .with_context(|| format!("fitting the open-set model of library {}", lib.display()))?;
    ctx.samples = samples;
    ctx.note = note;
    Ok(ctx)
}

fn recognize_config(r: &crate::args::RegisterOptions) -> RecognizeConfig {
    RecognizeConfig {
        metric: metric(r.metric),
        rule: Rule::BestMatch,
        engine: engine(r.engine),
        search: search_options(r),
        parallel: true,
    }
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
    let (ctx, revision) = unfitted(&source, &a.library, &cfg)?;
    let (samples, grids) = fresh_samples(&source, &a.library, &cfg, &ctx, a.open_set.calibration_grids)?;
    let model = OpenSet::fit(&samples, a.open_set.unknown_prior)
        .with_context(|| format!("fitting the open-set model of library {}", a.library.display()))?;
    let value = serde_json::to_string(&StoredCalibration {
        format: FORMAT.into(),
        version: VERSION,
        metric: metric_name(&cfg.metric),
        grids,
        samples,
    })?;
    let rev = revision.context("a database has a revision")?;
    drop(source);
    let mut store = Store::open(
        &a.library,
        OpenOptions { busy_timeout: std::time::Duration::from_secs_f64(a.writer.busy_timeout) },
    )
    .map_err(|e| store_error(e, &a.library))?;
    store.save_calibration(CALIBRATION_NAME, &rev, &value).map_err(|e| store_error(e, &a.library))?;
    drop(store);
    eprintln!(
        "library {}: open-set calibration of {grids} stored grids ({} known and {} unknown samples) stored in {:.2} s; at prior {}: weights {:.2?}, bias {:.2}",
        a.library.display(),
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
    let cfg = recognize_config(&a.register);
    let source = open_read(&a.calibration)?;
    let ctx = context(&source, &a.calibration, &cfg, &a.open_set)?;
    // The discovery model: the calibration's samples without the margin.
    let model = OpenSet::fit(&discovery_samples(&ctx.samples), a.open_set.unknown_prior)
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
    let d = discover_places(n, |i, j| if i == j { selfs[i] } else { m.score(i, j) }, &model, &dcfg)?;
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
    let mut out = std::io::stdout().lock();
    let mut seen = vec![false; d.places];
    for (t, (p, &k)) in paths.iter().zip(&d.assignment).enumerate() {
        let new = !seen[k];
        seen[k] = true;
        if a.json {
            let v = json!({"step": t + 1, "grid": p.display().to_string(), "place": name(k), "first_grid_of_place": new, "p_unknown": d.p_unknown[t]});
            writeln!(out, "{}", serde_json::to_string(&v)?)?;
        } else {
            writeln!(
                out,
                "step {:>3}  {}  {}{}  (P(unknown) when it came {:.3})",
                t + 1,
                p.display(),
                name(k),
                if new { " (new)" } else { "" },
                d.p_unknown[t]
            )?;
        }
    }
    if a.json {
        let v = json!({"grids": n, "places": d.places, "merges": d.merges, "library": a.out.display().to_string()});
        writeln!(out, "{}", serde_json::to_string(&v)?)?;
    }
    eprintln!(
        "{n} grids, {} places ({} joined by the merge pass); library {} written. {}",
        d.places,
        d.merges,
        a.out.display(),
        ctx.note.replace("open-set model", "calibration")
    );
    Ok(())
}
