// One file: the library commands share opening, reading grids, the search configuration and the answers'
// JSON.
//! `placelearn train`, `recognize`, `match`, `inspect`, `forget` and `library import`: the place library
//! on disk.
//!
//! A library is an SQLite database (placestore): `train` appends in one transaction, `forget` deletes,
//! readers see a consistent snapshot while a writer trains, and writers wait for each other up to
//! `--busy-timeout`. Version-1 library files (`.placelib`, one file rewritten whole on every change) are
//! still read by `recognize` and `inspect`; `library import` converts one for the commands that write.

use super::read_grid;
use crate::args::{
    ForgetArgs, InspectArgs, LibraryImportArgs, MatchArgs, OnOff, RecognizeArgs, RuleArg, TrainArgs,
    WriterOptions,
};
use crate::config::{engine, metric, search_options};
use crate::fsio::check_parent;
use anyhow::{bail, Context, Result};
use placelib::openset::answers_unknown;
use placelib::runtime::Recognizer;
use placelib::{PlaceLibrary, PrunedRecognition, Recognition, RecognizeConfig, Registration, Rule};
use placestore::{OpenOptions, Snapshot, Store, StoreError};
use sensorlog::input::Limit;
use sensorlog::Provenance;
use serde_json::{json, Value};
use std::io::Write;
use std::path::{Path, PathBuf};
use std::time::Duration;

fn open_options(w: Option<&WriterOptions>) -> OpenOptions {
    match w {
        Some(w) => {
            OpenOptions { busy_timeout: Duration::from_secs_f64(w.busy_timeout), ..Default::default() }
        }
        None => OpenOptions::default(),
    }
}

/// A store error with the library's path, and the command that fixes a version-1 file.
pub(super) fn store_error(e: StoreError, lib: &Path) -> anyhow::Error {
    match e {
        StoreError::LegacyFile => anyhow::anyhow!(
            "library {} is a version-1 library file, which only recognize and inspect read: convert it with `placelearn library import {} NEW`",
            lib.display(),
            lib.display()
        ),
        StoreError::Missing => {
            anyhow::anyhow!("library {}: no library there (train one first: `placelearn train`)", lib.display())
        }
        e => anyhow::Error::new(e).context(format!("library {}", lib.display())),
    }
}

/// A library for reading: a database, or a version-1 file read whole.
pub(super) enum Source {
    /// Through a reader, so that the snapshots of one command (the open-set model's, the search's)
    /// read the summaries once.
    Db(placestore::Reader),
    V1(PlaceLibrary),
}

/// Runs `$body` with `$l` bound to the library behind `$source` (a database's snapshot, or the
/// version-1 file in memory), each library's errors turned into the command's.
macro_rules! on_library {
    ($source:expr, $path:expr, |$l:ident| $body:expr) => {
        match $source {
            Source::Db(store) => {
                let snap = store.snapshot().map_err(|e| store_error(e, $path))?;
                let $l = &snap;
                $body.map_err(|e| store_error(e, $path))
            }
            Source::V1(lib) => {
                let $l = lib;
                $body.map_err(anyhow::Error::from)
            }
        }
    };
}
pub(super) use on_library;

pub(super) fn open_read(lib: &Path) -> Result<Source> {
    let ctx = || format!("reading library {}", lib.display());
    // Refuse a folder, a device or a FIFO before anything opens it.
    sensorlog::input::check_regular(lib, Limit::Database).with_context(ctx)?;
    if placestore::is_version_1_file(lib) {
        let bytes = sensorlog::input::read_file(lib, Limit::Library).with_context(ctx)?;
        return Ok(Source::V1(PlaceLibrary::from_bytes(&bytes).with_context(ctx)?));
    }
    Store::open(lib, OpenOptions::default())
        .map(|s| Source::Db(placestore::Reader::over(s)))
        .map_err(|e| store_error(e, lib))
}

/// Opens a library for writing (created if missing); the path's folder and kind are checked first.
fn open_write(lib: &Path, w: &WriterOptions) -> Result<Store> {
    check_parent(lib)?;
    let store = Store::open_or_create(lib, open_options(Some(w))).map_err(|e| store_error(e, lib))?;
    let version = store.schema_version().map_err(|e| store_error(e, lib))?;
    if version < placestore::SCHEMA_VERSION {
        // The write upgrades it; on a large library that takes a while, once.
        let grids = store.len().map_err(|e| store_error(e, lib))?;
        say!(
            "library {}: schema version {version}; this write upgrades it to {} (the search data of its {}, once)",
            lib.display(),
            placestore::SCHEMA_VERSION,
            count(grids, "grid")
        );
    }
    Ok(store)
}

/// `n` and `noun`, plural when `n` is not 1 ("1 grid", "2 grids").
fn count(n: usize, noun: &str) -> String {
    if n == 1 {
        format!("1 {noun}")
    } else {
        format!("{n} {noun}s")
    }
}

fn json_num(v: f64) -> Value {
    serde_json::Number::from_f64(v).map(Value::Number).unwrap_or_else(|| Value::String(v.to_string()))
}

pub fn train(a: TrainArgs) -> Result<()> {
    // Every grid with its place: those named under --place, or those a manifest lists.
    let listed: Vec<(String, PathBuf)> = match (&a.manifest, &a.place) {
        (Some(m), _) => super::cases::manifest_grids(m)?,
        (None, Some(place)) => a.grids.iter().map(|p| (place.clone(), p.clone())).collect(),
        (None, None) => bail!("train needs --place with grid files, or --manifest"),
    };
    // Read and check every grid before touching the library.
    let grids = listed
        .iter()
        .map(|(place, p)| {
            let (g, extra) = read_grid(p)?;
            if let (Some(m), Some(own)) = (&a.manifest, &extra.place) {
                anyhow::ensure!(
                    own == place,
                    "manifest {}: lists {} under place {}, but the grid says it shows {}",
                    m.display(),
                    p.display(),
                    placelib::shown_name(place),
                    placelib::shown_name(own)
                );
            }
            let provenance = Provenance { source_grid: Some(p.display().to_string()), ..extra };
            Ok((place.clone(), g, provenance))
        })
        .collect::<Result<Vec<_>>>()?;
    // What the store would refuse among the grids themselves, refused before it is opened (which
    // creates a missing library): all the grids or none, and no empty library.
    for (place, _, _) in &grids {
        placelib::check_place_name(place).with_context(|| match &a.manifest {
            Some(m) => format!("manifest {}", m.display()),
            None => "--place".to_string(),
        })?;
    }
    if let Some((_, first, _)) = grids.first() {
        let cs = first.cell_size_m();
        if let Some((p, g)) = grids
            .iter()
            .zip(&listed)
            .map(|(g, l)| (&l.1, &g.1))
            .find(|(_, g)| (g.cell_size_m() - cs).abs() > 1e-9 * cs)
        {
            bail!(
                "{}: cells of {} m, the other grids' are {cs} m: a library holds one cell size",
                p.display(),
                g.cell_size_m()
            );
        }
    }
    let mut store = open_write(&a.library, &a.writer)?;
    let n = grids.len();
    if let Err(e) = store.insert(grids) {
        return Err(store_error(e, &a.library)).with_context(|| match &a.place {
            Some(place) => format!("adding {n} grids to place {}", placelib::shown_name(place)),
            None => {
                format!(
                    "adding the {n} grids of {}",
                    a.manifest.as_deref().unwrap_or(Path::new("")).display()
                )
            }
        });
    }
    let (len, places) = (store.len(), store.counts().map(|c| c.len()));
    let (len, places) =
        (len.map_err(|e| store_error(e, &a.library))?, places.map_err(|e| store_error(e, &a.library))?);
    // What the command did goes to standard output (notes and warnings to standard error).
    tell!(
        std::io::stdout().lock(),
        "library {}: {} in {}",
        a.library.display(),
        count(len, "grid"),
        count(places, "place")
    )?;
    super::openset::keep_calibration(&mut store, &a.library, &format!("storing {}", count(n, "grid")))
}

/// The query grids of `recognize`: those named, then those the `--queries` file lists.
pub(super) fn query_paths(a: &RecognizeArgs) -> Result<Vec<PathBuf>> {
    let paths = paths_from(&a.grids, a.queries.as_deref())?;
    anyhow::ensure!(!paths.is_empty(), "no grids to recognise");
    Ok(paths)
}

/// Grid paths: those named, then those a list file names, one a line (`-`: standard input; blank
/// lines and `#` comments skipped).
pub(super) fn paths_from(named: &[PathBuf], list: Option<&Path>) -> Result<Vec<PathBuf>> {
    let mut paths = named.to_vec();
    if let Some(list) = list {
        let text = if list.as_os_str() == "-" {
            let mut t = String::new();
            std::io::Read::read_to_string(&mut std::io::stdin(), &mut t)
                .context("reading queries from standard input")?;
            t
        } else {
            let bytes = sensorlog::input::read_file(list, Limit::FileList)
                .with_context(|| format!("reading the query list {}", list.display()))?;
            String::from_utf8(bytes)
                .map_err(|_| anyhow::anyhow!("query list {} is not UTF-8 text", list.display()))?
        };
        paths.extend(
            text.lines().map(str::trim).filter(|l| !l.is_empty() && !l.starts_with('#')).map(PathBuf::from),
        );
    }
    Ok(paths)
}

/// What `recognize` prints of one query, from the full or the pruned search.
struct Answer {
    place: String,
    /// The rule's probability (full search only).
    probability: Option<f64>,
    entry: u64,
    registration: Registration,
    /// `(place, probability, best score, best entry)`, best first.
    ranked: Vec<(String, Option<f64>, f64, u64)>,
    /// Grids registered, of those stored.
    visited: usize,
    stored: usize,
    /// P(unknown place), when the open-set check ran.
    p_unknown: Option<f64>,
}

impl From<Recognition> for Answer {
    fn from(r: Recognition) -> Self {
        Self {
            place: r.place,
            probability: Some(r.probability),
            entry: r.entry,
            registration: r.registration,
            ranked: r
                .ranked
                .into_iter()
                .map(|p| (p.place, Some(p.probability), p.best_score, p.best_entry))
                .collect(),
            visited: r.matches.len(),
            stored: r.matches.len(),
            p_unknown: None,
        }
    }
}

impl From<PrunedRecognition> for Answer {
    fn from(r: PrunedRecognition) -> Self {
        Self {
            place: r.place,
            probability: None,
            entry: r.entry,
            registration: r.registration,
            ranked: r.ranked.into_iter().map(|p| (p.place, None, p.best_score, p.best_entry)).collect(),
            visited: r.visited,
            stored: r.stored,
            p_unknown: None,
        }
    }
}

/// A library prepared for many queries.
enum Prepared<'a> {
    Db(Snapshot<'a>),
    V1(&'a PlaceLibrary),
}

impl Prepared<'_> {
    /// Recognises a group of queries: the database's full search reads every stored grid once for the
    /// whole group; the other searches go query by query.
    fn recognize(
        &self,
        grids: &[evgrid::EvidenceGrid],
        cfg: &RecognizeConfig,
        full: bool,
        top: usize,
        open_set: Option<&Recognizer>,
    ) -> Result<Vec<Result<Answer>>> {
        // A full recognition's answer, with P(unknown) when asked for.
        let answer = |g: &evgrid::EvidenceGrid, r: Recognition| -> Answer {
            let p = open_set.and_then(|c| c.p_unknown(g, &r));
            Answer { p_unknown: p, ..r.into() }
        };
        let one = |g: &evgrid::EvidenceGrid| -> Result<Answer> {
            Ok(match (self, full) {
                (Prepared::Db(s), true) => answer(g, s.recognize(g, cfg)?),
                (Prepared::Db(s), false) => s.recognize_pruned(g, cfg, top)?.into(),
                (Prepared::V1(l), true) => answer(g, l.recognize(g, cfg)?),
                (Prepared::V1(l), false) => l.recognize_pruned(g, cfg, top)?.into(),
            })
        };
        Ok(match (self, full) {
            (Prepared::Db(s), true) if grids.len() > 1 => s
                .recognize_many(grids, cfg)?
                .into_iter()
                .zip(grids)
                .map(|(r, g)| r.map(|r| answer(g, r)).map_err(anyhow::Error::new))
                .collect(),
            _ => grids.iter().map(one).collect(),
        })
    }

    fn provenance(&self, id: u64) -> Option<Provenance> {
        match self {
            Prepared::Db(s) => s.provenance(id).ok(),
            Prepared::V1(l) => l.entries().iter().find(|e| e.id == id).map(|e| e.provenance.clone()),
        }
    }
}

pub fn recognize(a: RecognizeArgs) -> Result<()> {
    if a.tour {
        return super::tour::recognize_tour(&a);
    }
    let paths = query_paths(&a)?;
    let source = open_read(&a.library)?;
    let rule = match a.rule {
        RuleArg::BestMatch => Rule::BestMatch,
        RuleArg::Averaging => Rule::Averaging,
    };
    let cfg = RecognizeConfig {
        metric: metric(a.register.metric),
        rule,
        engine: engine(a.register.engine),
        search: search_options(&a.register),
        parallel: true,
    };
    // Probabilities normalise every place's weight (and averaging sums every grid's support): they need
    // every score. Pruned best match can stop early.
    let full = !a.prune;
    // The open-set model is had once the first queries are read (a bad query fails first) and before
    // the search's snapshot opens; how it was had is said after the answers (a failing command prints
    // its one error line only).
    let read_group = |group: &[PathBuf]| -> Result<(Vec<evgrid::EvidenceGrid>, Vec<Provenance>)> {
        let read = group.iter().map(|p| read_grid(p)).collect::<Result<Vec<_>>>()?;
        Ok(read.into_iter().unzip())
    };
    let mut groups = paths.chunks(QUERY_GROUP);
    let mut first = groups.next().map(|g| read_group(g).map(|r| (g, r))).transpose()?;
    let mut notes = Vec::new();
    let open_set = match (a.unknown, full) {
        (OnOff::On, true) => {
            super::openset::for_recognize(&source, &a.library, &cfg, &a.open_set, &mut notes)?
        }
        _ => None,
    };
    let prepared = match &source {
        Source::Db(store) => Prepared::Db(store.snapshot().map_err(|e| store_error(e, &a.library))?),
        Source::V1(lib) => Prepared::V1(lib),
    };
    let mut out = std::io::stdout().lock();
    // Queries go in groups: read (each checked first), recognised together, printed in order.
    loop {
        let (group, (grids, provenances)) = match first.take() {
            Some(f) => f,
            None => match groups.next() {
                Some(g) => (g, read_group(g)?),
                None => break,
            },
        };
        let answers = prepared
            .recognize(&grids, &cfg, full, a.top, open_set.as_ref())
            .with_context(|| format!("recognising against {}", a.library.display()))?;
        for ((path, query), r) in group.iter().zip(&provenances).zip(answers) {
            let r =
                r.with_context(|| format!("recognising {} against {}", path.display(), a.library.display()))?;
            write_answer(&mut out, &a, path, query, &r, &prepared, paths.len() > 1)?;
        }
    }
    for n in notes {
        say!("{n}");
    }
    Ok(())
}

/// Queries read and recognised together (the database's full search reads each stored grid once for a
/// group).
const QUERY_GROUP: usize = 64;

fn write_answer(
    out: &mut impl Write,
    a: &RecognizeArgs,
    path: &Path,
    query: &Provenance,
    r: &Answer,
    prepared: &Prepared<'_>,
    many: bool,
) -> Result<()> {
    // With simulated ground truth on both sides (same world, and the right place), the localisation
    // error.
    let position_m = r.registration.query_origin_in_stored_m;
    let error_m = prepared.provenance(r.entry).and_then(|stored| {
        let same_place = query.world.is_some() && query.world == stored.world && query.place == stored.place;
        let (q, s) = (query.start_in_world.as_ref()?, stored.start_in_world.as_ref()?);
        same_place.then(|| placelib::localisation_error_m(position_m, q, s))
    });
    if a.json {
        let mut v = json!({
            "grid": path.display().to_string(),
            "place": r.place,
            "entry": r.entry,
            "score": json_num(r.registration.score),
            "dx": r.registration.dx_cells,
            "dy": r.registration.dy_cells,
            "overlap": r.registration.overlap,
            "rotation_deg": r.registration.rotation_rad.to_degrees(),
            "position_m": position_m,
            "position_error_m": error_m,
            "registered": r.visited,
            "stored": r.stored,
            "ranked": r.ranked.iter().take(a.top).map(|(place, p, score, entry)| {
                let mut v = json!({"place": place, "best_score": json_num(*score), "best_entry": entry});
                if let Some(p) = p {
                    v["probability"] = json!(p);
                }
                v
            }).collect::<Vec<_>>(),
        });
        if let Some(p) = r.probability {
            v["probability"] = json!(p);
        }
        if let Some(p) = r.p_unknown {
            v["p_unknown"] = json!(p);
            v["unknown"] = json!(answers_unknown(p));
            v["answer"] = json!(if answers_unknown(p) { "unknown" } else { r.place.as_str() });
        }
        writeln!(out, "{}", serde_json::to_string(&v)?)?;
        return Ok(());
    }
    if many {
        tell!(out, "{}:", path.display())?;
    }
    let unknown = r.p_unknown.is_some_and(answers_unknown);
    if let (true, Some(p)) = (unknown, r.p_unknown) {
        tell!(out, "unknown place  (P(unknown) = {p:.3}); best stored candidate:")?;
    }
    tell!(
        out,
        "{}{}  ({}{}entry {}, score {}, shift dx {} dy {}, position ({:.2}, {:.2}) m in its frame{}; {} of {} grids registered)",
        if unknown { "  " } else { "" },
        r.place,
        r.probability.map(|p| format!("p = {p:.3}; ")).unwrap_or_default(),
        match (unknown, r.p_unknown) {
            (false, Some(p)) => format!("P(unknown) = {p:.3}; "),
            _ => String::new(),
        },
        r.entry,
        r.registration.score,
        r.registration.dx_cells,
        r.registration.dy_cells,
        position_m[0],
        position_m[1],
        error_m.map(|e| format!(", error {e:.2} m")).unwrap_or_default(),
        r.visited,
        r.stored,
    )?;
    for (place, p, score, _) in r.ranked.iter().take(a.top) {
        match p {
            Some(p) => tell!(out, "  {place:<16} p = {p:.3}  best score {score}")?,
            None => tell!(out, "  {place:<16} best score {score}")?,
        }
    }
    Ok(())
}

pub fn match_grids(a: MatchArgs) -> Result<()> {
    let opts = search_options(&a.register);
    let (q, _) = read_grid(&a.query)?;
    let (s, _) = read_grid(&a.stored)?;
    let r = placelib::register(&q, &s, &metric(a.register.metric), engine(a.register.engine), &opts)
        .with_context(|| format!("matching {} against {}", a.query.display(), a.stored.display()))?;
    let mut out = std::io::stdout().lock();
    if a.json {
        let mut v = json!({
            "score": json_num(r.score), "dx": r.dx_cells, "dy": r.dy_cells, "overlap": r.overlap, "offset_m": r.query_origin_in_stored_m,
        });
        if r.rotation_rad != 0.0 || opts.rotation.is_some() {
            v["rotation_deg"] = json!(r.rotation_rad.to_degrees());
        }
        writeln!(out, "{v}")?;
    } else {
        tell!(
            out,
            "score {}  dx {}  dy {}  overlap {} cells  offset ({:.2}, {:.2}) m{}",
            r.score,
            r.dx_cells,
            r.dy_cells,
            r.overlap,
            r.query_origin_in_stored_m[0],
            r.query_origin_in_stored_m[1],
            if opts.rotation.is_some() {
                format!("  rotation {:.1} deg", r.rotation_rad.to_degrees())
            } else {
                String::new()
            }
        )?;
    }
    Ok(())
}

pub fn inspect(a: InspectArgs) -> Result<()> {
    let source = open_read(&a.library)?;
    let ctx = |e| store_error(e, &a.library);
    // (places with counts, cell size, entries as (id, place, rows, cols, provenance), format)
    let (counts, cell, entries, format) = match &source {
        Source::Db(reader) => {
            let s = reader.store();
            let counts = s.counts().map_err(ctx)?;
            if let Some(p) = &a.place {
                if !counts.iter().any(|(n, _)| n == p) {
                    let known: Vec<&str> = counts.iter().map(|(n, _)| n.as_str()).collect();
                    return Err(placelib::PlaceError::UnknownPlace {
                        place: placelib::shown_name(p),
                        known: if known.is_empty() { "none".into() } else { known.join(", ") },
                    }
                    .into());
                }
            }
            let entries = s
                .entries(a.place.as_deref())
                .map_err(ctx)?
                .into_iter()
                .map(|e| (e.id, e.place, e.size.0, e.size.1, e.provenance))
                .collect::<Vec<_>>();
            (counts, s.cell_size_m().map_err(ctx)?, entries, "database")
        }
        Source::V1(lib) => {
            let only = a.place.as_deref().map(|p| lib.place_index(p)).transpose()?;
            let entries = lib
                .entries()
                .iter()
                .filter(|e| only.is_none_or(|p| e.place == p))
                .map(|e| {
                    (
                        e.id,
                        lib.places()[e.place].clone(),
                        e.grid().rows(),
                        e.grid().cols(),
                        e.provenance.clone(),
                    )
                })
                .collect::<Vec<_>>();
            (lib.counts(), lib.cell_size_m(), entries, "version-1 file")
        }
    };
    let grids: usize = counts.iter().map(|(_, n)| n).sum();
    let mut out = std::io::stdout().lock();
    if a.json {
        let v = json!({
            "format": format,
            "grids": grids,
            "cell_size_m": cell,
            "places": counts.iter().map(|(p, n)| json!({"place": p, "grids": n})).collect::<Vec<_>>(),
            "entries": entries.iter().map(|(id, place, rows, cols, prov)| json!({
                "id": id, "place": place, "rows": rows, "cols": cols, "provenance": prov.to_json_map(),
            })).collect::<Vec<_>>(),
        });
        writeln!(out, "{}", serde_json::to_string_pretty(&v)?)?;
        return Ok(());
    }
    tell!(
        out,
        "{} ({format}): {grids} grids, {} places, cell size {}",
        a.library.display(),
        counts.len(),
        cell.map(|c| format!("{c} m")).unwrap_or_else(|| "-".into())
    )?;
    for (p, n) in &counts {
        if a.place.as_deref().is_none_or(|q| q == p) {
            tell!(out, "  {p:<16} {n} grids")?;
        }
    }
    for (id, place, rows, cols, _) in entries {
        tell!(out, "  entry {id:>4}  {place:<16} {rows} x {cols} cells")?;
    }
    Ok(())
}

pub fn forget(a: ForgetArgs) -> Result<()> {
    if !a.library.exists() {
        bail!("library {}: no library there", a.library.display());
    }
    let mut store = open_write(&a.library, &a.writer)?;
    let removed = match (&a.place, a.entry) {
        (Some(p), _) => store.forget_place(p).map_err(|e| store_error(e, &a.library))?,
        (None, Some(id)) => {
            store.forget_entry(id).map_err(|e| store_error(e, &a.library))?;
            1
        }
        (None, None) => bail!("say --place or --entry"),
    };
    let left = store.len().map_err(|e| store_error(e, &a.library))?;
    tell!(
        std::io::stdout().lock(),
        "library {}: removed {}; {left} left",
        a.library.display(),
        count(removed, "grid")
    )?;
    if left == 0 {
        return Ok(());
    }
    super::openset::keep_calibration(&mut store, &a.library, "the removal")
}

pub fn import(a: LibraryImportArgs) -> Result<()> {
    let ctx = || format!("reading library {}", a.old.display());
    if !placestore::is_version_1_file(&a.old) {
        sensorlog::input::check_regular(&a.old, Limit::Library).with_context(ctx)?;
        bail!("{}: not a version-1 library file (no PLACELIB magic)", a.old.display());
    }
    let bytes = sensorlog::input::read_file(&a.old, Limit::Library).with_context(ctx)?;
    let lib = PlaceLibrary::from_bytes(&bytes).with_context(ctx)?;
    check_parent(&a.new)?;
    Store::create_from(&a.new, &lib, OpenOptions::default()).map_err(|e| store_error(e, &a.new))?;
    tell!(
        std::io::stdout().lock(),
        "library {}: {} grids in {} places imported from {}",
        a.new.display(),
        lib.len(),
        lib.places().len(),
        a.old.display()
    )?;
    if lib.is_empty() {
        return Ok(());
    }
    let mut store = Store::open(&a.new, OpenOptions::default()).map_err(|e| store_error(e, &a.new))?;
    super::openset::keep_calibration(&mut store, &a.new, "the imported library")
}
