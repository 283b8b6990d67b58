//! Sweeps on a cluster: `experiment KIND --shard I/N` computes a deterministic 1/N of an experiment's
//! score matrices (the simulated conditions, the costly part) and writes them as a partial result;
//! `experiment merge PARTIAL...` joins the partials of all N shards and writes the same files, byte for
//! byte, as the unsharded run. The scheduler (a Slurm job array, a Kubernetes Indexed Job) is the
//! distributed engine; shards share nothing but the folder they write to.
//!
//! Which shard computes what: the experiment's conditions in the order it asks for them, without
//! repeats; condition `k` belongs to shard `k mod N`. A partial is JSON: the run's parameters, the
//! shard, and each of its conditions' score matrix, floats written as the hexadecimal of their IEEE-754
//! bits (exact, and minus infinity included, which JSON numbers cannot say).

use super::{execute, Runner};
use crate::args::ExperimentKind;
use crate::fsio::{create_dir, write_atomic};
use anyhow::{bail, ensure, Context, Result};
use placestudy::placemaps::PlaceMapTable;
use placestudy::protocol::Condition;
use placestudy::ScoreMatrix;
use sensorlog::Pose2;
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::sync::Arc;

/// Format tag of a partial result.
const FORMAT: &str = "placelearn-experiment-partial";
/// Version 2 added the digest, version 3 the building conditions' place maps, version 4 each grid's
/// extent (discovery along the route weighs a registration by it); an older partial is refused:
/// partials are a sweep's intermediate files, made again by running the shard.
const VERSION: u32 = 4;

/// Which slice of a sweep: shard `index` of `count` (0-based, as Kubernetes' `JOB_COMPLETION_INDEX`;
/// Slurm arrays can number from 0 too).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub struct Shard {
    pub index: usize,
    pub count: usize,
}

impl Shard {
    /// Parses `I/N`.
    pub fn parse(text: &str) -> Result<Shard, String> {
        let (i, n) = text.split_once('/').ok_or_else(|| format!("{text:?}: say I/N, for example 0/4"))?;
        let num =
            |s: &str| s.trim().parse::<usize>().map_err(|_| format!("{text:?}: {s:?} is not a whole number"));
        let (index, count) = (num(i)?, num(n)?);
        if count == 0 || count > 100_000 || index >= count {
            return Err(format!("{text:?}: need 0 <= I < N <= 100000"));
        }
        Ok(Shard { index, count })
    }
}

fn hex(values: impl Iterator<Item = f64>) -> String {
    values.map(|v| format!("{:016x}", v.to_bits())).collect()
}

fn unhex(text: &str, what: &str) -> Result<Vec<f64>> {
    ensure!(
        text.len().is_multiple_of(16) && text.is_ascii(),
        "{what}: not a whole number of 16-digit floats"
    );
    (0..text.len() / 16)
        .map(|k| {
            u64::from_str_radix(&text[k * 16..k * 16 + 16], 16)
                .map(f64::from_bits)
                .map_err(|_| anyhow::anyhow!("{what}: float {k} is not hexadecimal"))
        })
        .collect()
}

/// A score matrix with exact floats.
#[derive(Debug, Serialize, Deserialize)]
struct MatrixRecord {
    key: String,
    label: String,
    n: usize,
    labels: Vec<usize>,
    places: Vec<String>,
    scores: String,
    overlaps: Vec<u64>,
    offsets_m: String,
    start_in_world: Option<String>,
    /// Each grid's width and height, hex (absent when the matrix has none).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    extents_m: Option<String>,
    /// A building condition's test cases against its place maps.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    place_maps: Option<PlaceMapRecord>,
}

/// A place-map table with exact floats.
#[derive(Debug, Serialize, Deserialize)]
struct PlaceMapRecord {
    places: usize,
    stored: usize,
    queries: Vec<usize>,
    anchors: Vec<usize>,
    scores: String,
    similarities: String,
    overlaps: Vec<u64>,
    offsets_m: String,
    held_out: String,
}

impl PlaceMapRecord {
    fn new(t: &PlaceMapTable) -> Self {
        Self {
            places: t.places,
            stored: t.stored,
            queries: t.queries.clone(),
            anchors: t.anchors.clone(),
            scores: hex(t.scores.iter().copied()),
            similarities: hex(t.similarities.iter().copied()),
            overlaps: t.overlaps.clone(),
            offsets_m: hex(t.offsets_m.iter().flatten().copied()),
            held_out: hex(t.held_out.iter().copied()),
        }
    }

    fn table(&self, n: usize, what: &dyn Fn(&str) -> String) -> Result<PlaceMapTable> {
        let scores = unhex(&self.scores, &what("place-map scores"))?;
        let similarities = unhex(&self.similarities, &what("place-map similarities"))?;
        let held_out = unhex(&self.held_out, &what("place-map held-out similarities"))?;
        let offsets = unhex(&self.offsets_m, &what("place-map offsets"))?;
        let cells = self.queries.len().checked_mul(self.places).context("place-map table size overflows")?;
        ensure!(
            scores.len() == cells
                && similarities.len() == cells
                && Some(held_out.len())
                    == self.stored.checked_mul(self.places).and_then(|c| c.checked_mul(self.places))
                && self.stored > 0
                && self.overlaps.len() == cells
                && offsets.len() == 2 * cells
                && self.anchors.len() == self.places
                && self.queries.iter().chain(&self.anchors).all(|&i| i < n),
            "{}",
            what("place-map table sizes do not match its grids")
        );
        if let Some(k) = scores.iter().position(|v| v.is_nan() || *v == f64::INFINITY) {
            bail!("{}", what(&format!("place-map score {k} is {}, which no registration gives", scores[k])));
        }
        ensure!(
            offsets.iter().chain(&similarities).all(|v| v.is_finite())
                && held_out.iter().all(|v| v.is_finite() || *v == f64::NEG_INFINITY),
            "{}",
            what("a place-map offset or similarity is not finite")
        );
        Ok(PlaceMapTable {
            places: self.places,
            stored: self.stored,
            queries: self.queries.clone(),
            anchors: self.anchors.clone(),
            scores,
            similarities,
            overlaps: self.overlaps.clone(),
            offsets_m: offsets.chunks_exact(2).map(|p| [p[0], p[1]]).collect(),
            held_out,
        })
    }
}

impl MatrixRecord {
    fn new(c: &Condition, m: &ScoreMatrix, place_maps: Option<&PlaceMapTable>) -> Self {
        Self {
            place_maps: place_maps.map(PlaceMapRecord::new),
            key: c.key(),
            label: c.label(),
            n: m.n,
            labels: m.labels.clone(),
            places: m.places.clone(),
            scores: hex(m.scores.iter().copied()),
            overlaps: m.overlaps.clone(),
            offsets_m: hex(m.offsets_m.iter().flatten().copied()),
            start_in_world: m
                .start_in_world
                .as_ref()
                .map(|p| hex(p.iter().flat_map(|p| [p.x_m, p.y_m, p.heading_rad]))),
            extents_m: m.extents_m.as_ref().map(|e| hex(e.iter().flatten().copied())),
        }
    }

    /// The place-map table, if the condition has one.
    fn place_maps(&self) -> Result<Option<PlaceMapTable>> {
        let what = |f: &str| format!("condition {}: {f}", self.label);
        self.place_maps.as_ref().map(|r| r.table(self.n, &what)).transpose()
    }

    fn matrix(&self) -> Result<ScoreMatrix> {
        let what = |f: &str| format!("condition {}: {f}", self.label);
        let n = self.n;
        let cells = n.checked_mul(n).context("matrix size overflows")?;
        let scores = unhex(&self.scores, &what("scores"))?;
        let offsets = unhex(&self.offsets_m, &what("offsets"))?;
        ensure!(
            self.labels.len() == n
                && scores.len() == cells
                && self.overlaps.len() == cells
                && offsets.len() == 2 * cells,
            "{}",
            what("sizes do not match its number of grids")
        );
        ensure!(self.labels.iter().all(|&l| l < self.places.len()), "{}", what("a label names no place"));
        let start_in_world = match &self.start_in_world {
            None => None,
            Some(t) => {
                let v = unhex(t, &what("start poses"))?;
                ensure!(v.len() == 3 * n, "{}", what("start poses do not match its number of grids"));
                Some(v.chunks_exact(3).map(|p| Pose2 { x_m: p[0], y_m: p[1], heading_rad: p[2] }).collect())
            }
        };
        let extents_m = match &self.extents_m {
            None => None,
            Some(t) => {
                let v = unhex(t, &what("extents"))?;
                ensure!(v.len() == 2 * n, "{}", what("extents do not match its number of grids"));
                ensure!(
                    v.iter().all(|x| x.is_finite() && *x > 0.0),
                    "{}",
                    what("an extent is not a positive number")
                );
                Some(v.chunks_exact(2).map(|p| [p[0], p[1]]).collect())
            }
        };
        Ok(ScoreMatrix {
            n,
            labels: self.labels.clone(),
            places: self.places.clone(),
            scores,
            overlaps: self.overlaps.clone(),
            offsets_m: offsets.chunks_exact(2).map(|p| [p[0], p[1]]).collect(),
            start_in_world,
            extents_m,
        })
    }
}

/// A shard's result.
#[derive(Debug, Serialize, Deserialize)]
struct Partial {
    format: String,
    version: u32,
    experiment: ExperimentKind,
    seed: u64,
    runs: usize,
    quick: bool,
    shard: Shard,
    /// Every condition of the sweep (its keys), so that a merge knows what it must have.
    planned: Vec<String>,
    matrices: Vec<MatrixRecord>,
    /// The building experiments' worlds and protocol (absent in partials of the paper's experiments).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    building: Option<super::BuildingSpec>,
    /// CRC-32 (hex) of everything above in canonical JSON ([`Partial::computed_digest`]), so that an
    /// altered partial is refused rather than merged (version 2; empty in version 1).
    #[serde(default)]
    digest: String,
}

impl Partial {
    /// The digest of the partial's content: CRC-32 of its fields but the digest, as canonical JSON
    /// (object keys sorted, floats as their bits in hex).
    fn computed_digest(&self) -> Result<String> {
        let content = serde_json::to_value((
            &self.format,
            self.version,
            self.experiment,
            self.seed,
            self.runs,
            self.quick,
            self.shard,
            &self.planned,
            &self.matrices,
            &self.building,
        ))?;
        Ok(format!("{:08x}", crc32fast::hash(&serde_json::to_vec(&content)?)))
    }
}

/// Checks that every value of a matrix is one a matrix can hold: scores finite or minus infinity (MB
/// can score that), offsets and poses finite.
fn check_values(m: &ScoreMatrix, label: &str) -> Result<()> {
    if let Some(k) = m.scores.iter().position(|v| v.is_nan() || *v == f64::INFINITY) {
        bail!("condition {label}: score {k} is {}, which no registration gives", m.scores[k]);
    }
    if let Some(k) = m.offsets_m.iter().position(|o| !o.iter().all(|v| v.is_finite())) {
        bail!("condition {label}: offset {k} is not finite");
    }
    if let Some(poses) = &m.start_in_world {
        if let Some(k) =
            poses.iter().position(|p| ![p.x_m, p.y_m, p.heading_rad].iter().all(|v| v.is_finite()))
        {
            bail!("condition {label}: start pose {k} is not finite");
        }
    }
    Ok(())
}

/// The file name of shard `s`'s partial result.
pub fn partial_name(s: Shard) -> String {
    format!("partial-{}-of-{}.json", s.index, s.count)
}

/// Computes shard `s` of the experiment and writes its partial result into `out`.
pub fn run_shard(kind: ExperimentKind, r: &mut Runner, s: Shard, out: &Path) -> Result<()> {
    let planned = super::conditions(kind, r.quick, &r.spec)?;
    let mine: Vec<&Condition> =
        planned.iter().enumerate().filter(|(k, _)| k % s.count == s.index).map(|(_, c)| c).collect();
    let mut matrices = Vec::with_capacity(mine.len());
    for c in &mine {
        let m = r.matrix(c)?;
        let maps = r.place_maps(c)?;
        matrices.push(MatrixRecord::new(c, &m, maps.as_deref()));
    }
    let mut partial = Partial {
        format: FORMAT.into(),
        version: VERSION,
        experiment: kind,
        seed: r.seed,
        runs: r.runs,
        quick: r.quick,
        shard: s,
        planned: planned.iter().map(Condition::key).collect(),
        matrices,
        building: Some(r.spec.clone()),
        digest: String::new(),
    };
    partial.digest = partial.computed_digest()?;
    create_dir(out)?;
    let path = out.join(partial_name(s));
    write_atomic(&path, serde_json::to_string(&partial)?.as_bytes())?;
    say!("wrote {}: {} of the {} conditions", path.display(), mine.len(), planned.len());
    Ok(())
}

/// The partial files named: files as they are, folders by their `partial-*-of-*.json` files.
fn partial_files(paths: &[PathBuf]) -> Result<Vec<PathBuf>> {
    let mut files = Vec::new();
    for p in paths {
        if p.is_dir() {
            let mut found: Vec<PathBuf> = std::fs::read_dir(p)
                .with_context(|| format!("reading folder {}", p.display()))?
                .flatten()
                .map(|e| e.path())
                .filter(|f| {
                    let n = f.file_name().map(|n| n.to_string_lossy().into_owned()).unwrap_or_default();
                    n.starts_with("partial-") && n.ends_with(".json")
                })
                .collect();
            found.sort();
            ensure!(!found.is_empty(), "{}: no partial-I-of-N.json files in this folder", p.display());
            files.extend(found);
        } else {
            files.push(p.clone());
        }
    }
    ensure!(!files.is_empty(), "no partial results to merge");
    Ok(files)
}

/// Joins the partial results of every shard and writes the experiment's files into `out`.
pub fn merge(paths: &[PathBuf], out: &Path) -> Result<()> {
    let files = partial_files(paths)?;
    let mut first: Option<Partial> = None;
    let mut seen: BTreeMap<usize, PathBuf> = BTreeMap::new();
    let mut matrices: BTreeMap<String, Arc<ScoreMatrix>> = BTreeMap::new();
    let mut place_maps: BTreeMap<String, Arc<PlaceMapTable>> = BTreeMap::new();
    for f in &files {
        let ctx = || format!("reading partial result {}", f.display());
        let bytes = sensorlog::input::read_file(f, sensorlog::input::Limit::Grid).with_context(ctx)?;
        let p: Partial = serde_json::from_slice(&bytes).with_context(ctx)?;
        if p.format != FORMAT {
            bail!("{}: not a placelearn partial result (format {:?})", f.display(), p.format);
        }
        if p.version < VERSION {
            bail!(
                "{}: partial result version {} is from an older build (this one writes {VERSION}): run its shard again with this build",
                f.display(),
                p.version
            );
        }
        if p.version > VERSION {
            bail!(
                "{}: partial result version {} is newer than this build reads ({VERSION})",
                f.display(),
                p.version
            );
        }
        {
            let computed = p.computed_digest()?;
            if p.digest != computed {
                bail!(
                    "{}: its content does not match its digest (stored {:?}, computed {computed}): the partial was altered or damaged; run its shard again",
                    f.display(),
                    p.digest
                );
            }
        }
        if let Some(a) = &first {
            let same = (a.experiment, a.seed, a.runs, a.quick, a.shard.count, &a.planned)
                == (p.experiment, p.seed, p.runs, p.quick, p.shard.count, &p.planned);
            if !same {
                bail!(
                    "{}: from another sweep than {} (experiment, seed, runs, --quick, shard count or conditions differ)",
                    f.display(),
                    seen.values().next().map(|p| p.display().to_string()).unwrap_or_default()
                );
            }
        }
        if let Some(other) = seen.insert(p.shard.index, f.clone()) {
            bail!(
                "{} and {} are both shard {} of {}",
                other.display(),
                f.display(),
                p.shard.index,
                p.shard.count
            );
        }
        for rec in &p.matrices {
            let m = rec.matrix().with_context(ctx)?;
            check_values(&m, &rec.label).with_context(ctx)?;
            matrices.insert(rec.key.clone(), Arc::new(m));
            if let Some(t) = rec.place_maps().with_context(ctx)? {
                place_maps.insert(rec.key.clone(), Arc::new(t));
            }
        }
        if first.is_none() {
            first = Some(p);
        }
    }
    let p = first.context("no partial results")?;
    let missing: Vec<String> =
        (0..p.shard.count).filter(|i| !seen.contains_key(i)).map(|i| i.to_string()).collect();
    ensure!(
        missing.is_empty(),
        "shards {} of {} are missing (merge needs every shard's partial result)",
        missing.join(", "),
        p.shard.count
    );
    if let Some(k) = p.planned.iter().find(|k| !matrices.contains_key(*k)) {
        bail!("the partial results lack condition {k}");
    }
    let mut r =
        Runner::cached(p.seed, p.runs, p.quick, p.building.clone().unwrap_or_default(), matrices, place_maps);
    execute(p.experiment, &mut r, p.seed, p.runs, p.quick, out)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn shards_parse_and_floats_survive_the_hex() {
        assert_eq!(Shard::parse("2/3"), Ok(Shard { index: 2, count: 3 }));
        for bad in ["3/3", "1", "a/2", "0/0", "-1/2"] {
            assert!(Shard::parse(bad).is_err(), "{bad}");
        }
        let v = [0.1, -0.0, f64::NEG_INFINITY, 1e-308, 12345.678];
        let back = unhex(&hex(v.iter().copied()), "test").unwrap_or_default();
        assert_eq!(
            back.iter().map(|x| x.to_bits()).collect::<Vec<_>>(),
            v.iter().map(|x| x.to_bits()).collect::<Vec<_>>()
        );
        assert!(unhex("12", "x").is_err() && unhex(&"g".repeat(16), "x").is_err());
    }
}
