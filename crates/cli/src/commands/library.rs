//! `placelearn train`, `recognize`, `match`, `inspect` and `forget`: the place library on disk.
//!
//! Library files are replaced atomically (temp file, fsync, rename); writers take an exclusive lock on
//! `LIB.lock` for the whole read-modify-write, so concurrent `train` runs lose no grid. Readers need no
//! lock: they always see a complete old or new file.

use super::read_grid;
use crate::args::{
    EngineArg, ForgetArgs, InspectArgs, MatchArgs, MetricArg, RecognizeArgs, RegisterOptions, RuleArg,
    TrainArgs,
};
use crate::fsio::{check_parent, temp_affixes, write_atomic};
use anyhow::{bail, Context, Result};
use placelib::{Engine, Metric, PlaceLibrary, RecognizeConfig, Rule, SearchOptions};
use sensorlog::input::Limit;
use sensorlog::Provenance;
use serde_json::{json, Value};
use std::fs::File;
use std::io::Write;
use std::path::{Path, PathBuf};

fn lock_path(lib: &Path) -> PathBuf {
    let name = lib.file_name().map(|n| n.to_string_lossy().into_owned()).unwrap_or_default();
    lib.with_file_name(format!("{name}.lock"))
}

/// Holds the library's writer lock until dropped.
struct WriteLock(#[allow(dead_code)] File);

/// Locks the library's real file (through a symlink), so that writers using different paths to one
/// library still exclude each other.
fn lock(lib: &Path) -> Result<WriteLock> {
    let real = crate::fsio::resolve_output(lib)?;
    let lib = real.as_path();
    let p = lock_path(lib);
    let f = File::options()
        .create(true)
        .truncate(false)
        .write(true)
        .open(&p)
        .with_context(|| format!("opening lock file {}", p.display()))?;
    f.lock().with_context(|| format!("locking {}", p.display()))?;
    // Every writer holds this lock while its temp file exists, so any temp file of this library seen
    // now was left by a writer that died: remove it.
    let (prefix, suffix) = temp_affixes(lib);
    let dir = lib.parent().filter(|d| !d.as_os_str().is_empty()).unwrap_or(Path::new("."));
    if let Ok(rd) = std::fs::read_dir(dir) {
        for e in rd.flatten() {
            let n = e.file_name().to_string_lossy().into_owned();
            if n.starts_with(&prefix) && n.ends_with(suffix) {
                // A leftover that cannot be removed only costs disk space.
                std::fs::remove_file(e.path()).ok();
            }
        }
    }
    Ok(WriteLock(f))
}

fn load(lib: &Path) -> Result<PlaceLibrary> {
    let ctx = || format!("reading library {}", lib.display());
    let bytes = sensorlog::input::read_file(lib, Limit::Library).with_context(ctx)?;
    PlaceLibrary::from_bytes(&bytes).with_context(ctx)
}

fn save(lib: &Path, l: &PlaceLibrary) -> Result<()> {
    write_atomic(lib, &l.to_bytes())
}

fn search_options(a: &RegisterOptions) -> Result<SearchOptions> {
    Ok(SearchOptions { window: a.window, rotation: a.rotate })
}

fn metric(m: MetricArg) -> Metric {
    match m {
        MetricArg::Lps => Metric::LPS,
        MetricArg::Mb => Metric::Mb,
    }
}

fn engine(e: EngineArg) -> Engine {
    match e {
        EngineArg::Fast => Engine::Fast,
        EngineArg::Naive => Engine::Naive,
    }
}

fn json_num(v: f64) -> Value {
    serde_json::Number::from_f64(v).map(Value::Number).unwrap_or_else(|| Value::String(v.to_string()))
}

pub fn train(a: TrainArgs) -> Result<()> {
    check_parent(&a.library)?;
    // Read and check every grid before touching the library.
    let grids =
        a.grids.iter().map(|p| read_grid(p).map(|(g, extra)| (p, g, extra))).collect::<Result<Vec<_>>>()?;
    let _lock = lock(&a.library)?;
    let mut lib = if a.library.exists() { load(&a.library)? } else { PlaceLibrary::new() };
    for (path, grid, provenance) in grids {
        let provenance = Provenance { source_grid: Some(path.display().to_string()), ..provenance };
        lib.insert(&a.place, grid, provenance).with_context(|| {
            format!("adding {} to place {}", path.display(), placelib::shown_name(&a.place))
        })?;
    }
    save(&a.library, &lib)?;
    eprintln!("library {}: {} grids in {} places", a.library.display(), lib.len(), lib.places().len());
    Ok(())
}

/// The query grids of `recognize`: those named, then those the `--queries` file lists.
fn query_paths(a: &RecognizeArgs) -> Result<Vec<PathBuf>> {
    let mut paths = a.grids.clone();
    if let Some(list) = &a.queries {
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
    anyhow::ensure!(!paths.is_empty(), "no grids to recognise");
    Ok(paths)
}

pub fn recognize(a: RecognizeArgs) -> Result<()> {
    let opts = search_options(&a.register)?;
    let paths = query_paths(&a)?;
    let lib = load(&a.library)?;
    let cfg = RecognizeConfig {
        metric: metric(a.register.metric),
        rule: match a.rule {
            RuleArg::BestMatch => Rule::BestMatch,
            RuleArg::Averaging => Rule::Averaging,
        },
        engine: engine(a.register.engine),
        search: opts,
        parallel: true,
    };
    let mut out = std::io::stdout().lock();
    for path in &paths {
        let (grid, query) = read_grid(path)?;
        let r = lib.recognize(&grid, &cfg).with_context(|| format!("recognising {}", path.display()))?;
        // With simulated ground truth on both sides (same world, and the right place), the localisation
        // error.
        let entry = lib.entries().iter().find(|e| e.id == r.entry);
        let error_m = entry.and_then(|e| {
            let stored = &e.provenance;
            let same_place =
                query.world.is_some() && query.world == stored.world && query.place == stored.place;
            let (q, s) = (query.start_in_world.as_ref()?, stored.start_in_world.as_ref()?);
            same_place.then(|| placelib::localisation_error_m(r.position_m, q, s))
        });
        if a.json {
            let v = json!({
                "grid": path.display().to_string(),
                "place": r.place,
                "probability": r.probability,
                "entry": r.entry,
                "score": json_num(r.registration.score),
                "dx": r.registration.dx,
                "dy": r.registration.dy,
                "overlap": r.registration.overlap,
                "rotation_deg": r.registration.rotation_rad.to_degrees(),
                "position_m": r.position_m,
                "position_error_m": error_m,
                "ranked": r.ranked.iter().take(a.top).map(|p| json!({
                    "place": p.place, "probability": p.probability, "best_score": json_num(p.best_score), "best_entry": p.best_entry,
                })).collect::<Vec<_>>(),
            });
            writeln!(out, "{}", serde_json::to_string(&v)?)?;
            continue;
        }
        if paths.len() > 1 {
            writeln!(out, "{}:", path.display())?;
        }
        writeln!(
            out,
            "{}  (p = {:.3}; entry {}, score {}, shift dx {} dy {}, position ({:.2}, {:.2}) m in its frame{})",
            r.place,
            r.probability,
            r.entry,
            r.registration.score,
            r.registration.dx,
            r.registration.dy,
            r.position_m[0],
            r.position_m[1],
            error_m.map(|e| format!(", error {e:.2} m")).unwrap_or_default()
        )?;
        for p in r.ranked.iter().take(a.top) {
            writeln!(out, "  {:<16} p = {:.3}  best score {}", p.place, p.probability, p.best_score)?;
        }
    }
    Ok(())
}

pub fn match_grids(a: MatchArgs) -> Result<()> {
    let opts = search_options(&a.register)?;
    let (q, _) = read_grid(&a.query)?;
    let (s, _) = read_grid(&a.stored)?;
    let r = placelib::register(&q, &s, &metric(a.register.metric), engine(a.register.engine), &opts)
        .with_context(|| format!("matching {} against {}", a.query.display(), a.stored.display()))?;
    let mut out = std::io::stdout().lock();
    if a.json {
        let mut v = json!({
            "score": json_num(r.score), "dx": r.dx, "dy": r.dy, "overlap": r.overlap, "offset_m": r.offset_m,
        });
        if r.rotation_rad != 0.0 || opts.rotation.is_some() {
            v["rotation_deg"] = json!(r.rotation_rad.to_degrees());
        }
        writeln!(out, "{v}")?;
    } else {
        writeln!(
            out,
            "score {}  dx {}  dy {}  overlap {} cells  offset ({:.2}, {:.2}) m{}",
            r.score,
            r.dx,
            r.dy,
            r.overlap,
            r.offset_m[0],
            r.offset_m[1],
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
    let lib = load(&a.library)?;
    let only = a.place.as_deref().map(|p| lib.place_index(p)).transpose()?;
    let entries: Vec<_> = lib.entries().iter().filter(|e| only.is_none_or(|p| e.place == p)).collect();
    let mut out = std::io::stdout().lock();
    if a.json {
        let v = json!({
            "grids": lib.len(),
            "cell_size_m": lib.cell_size_m(),
            "places": lib.counts().iter().map(|(p, n)| json!({"place": p, "grids": n})).collect::<Vec<_>>(),
            "entries": entries.iter().map(|e| json!({
                "id": e.id, "place": lib.places()[e.place], "rows": e.grid().rows(), "cols": e.grid().cols(),
                "provenance": e.provenance.to_json_map(),
            })).collect::<Vec<_>>(),
        });
        writeln!(out, "{}", serde_json::to_string_pretty(&v)?)?;
        return Ok(());
    }
    writeln!(
        out,
        "{}: {} grids, {} places, cell size {}",
        a.library.display(),
        lib.len(),
        lib.places().len(),
        lib.cell_size_m().map(|c| format!("{c} m")).unwrap_or_else(|| "-".into())
    )?;
    for (p, n) in lib.counts() {
        if a.place.as_deref().is_none_or(|q| q == p) {
            writeln!(out, "  {p:<16} {n} grids")?;
        }
    }
    for e in entries {
        writeln!(
            out,
            "  entry {:>4}  {:<16} {} x {} cells",
            e.id,
            lib.places()[e.place],
            e.grid().rows(),
            e.grid().cols()
        )?;
    }
    Ok(())
}

pub fn forget(a: ForgetArgs) -> Result<()> {
    let _lock = lock(&a.library)?;
    let mut lib = load(&a.library)?;
    let removed = match (&a.place, a.entry) {
        (Some(p), _) => lib.remove_place(p)?,
        (None, Some(id)) => {
            lib.remove(id)?;
            1
        }
        (None, None) => bail!("say --place or --entry"),
    };
    save(&a.library, &lib)?;
    eprintln!("removed {removed} grids; {} left", lib.len());
    Ok(())
}
