//! `placelearn cases`: a labelled log cut into cases, each a grid with its pose and room, as
//! `experiment real-log` cuts the shared logs.

use super::align::{SegmentsFile, SEGMENTS_VERSION};
use super::{grid_config, write_grid};
use crate::alignment::read_log;
use crate::args::CasesArgs;
use crate::fsio::{create_dir, remove_if_present, write_atomic};
use crate::progress::bar;
use anyhow::{bail, Context, Result};
use plantruth::labelling::{cut_cases, CaseWindow, Segment};
use sensorlog::{Pose2, Provenance};
use serde::{Deserialize, Serialize};
use std::io::Write;
use std::path::Path;

/// One case in the cases manifest.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct CaseEntry {
    /// The grid file, relative to the manifest's folder.
    pub grid: String,
    /// The room.
    pub place: String,
    /// The visit (index of its segment in the segments file).
    pub visit: usize,
    /// First scan index.
    pub first_scan: usize,
    /// One past the last scan index.
    pub end_scan: usize,
    /// The robot at the case's first scan, in the log's fixed frame (the grid's frame is this
    /// position with the fixed frame's axes).
    pub start_in_fixed: Pose2,
}

/// manifest.json of `cases`.
#[derive(Debug, Serialize)]
struct Manifest<'a> {
    format: &'static str,
    version: u32,
    log: &'a str,
    segments: &'a str,
    fixed_frame: &'a str,
    max_scans: usize,
    max_travel_m: f64,
    min_scans: usize,
    case_range_m: f64,
    /// The share of successive cases in the same room along this route, `1 - visits / cases`: the stay
    /// probability a route filter takes for a route like it (as `experiment real-log` does).
    route_stay: f64,
    grid_config: &'a evgrid::GridConfig,
    cases: Vec<CaseEntry>,
}

/// Reads a segments file of `label`.
fn read_segments(path: &Path) -> Result<SegmentsFile> {
    let shown = path.display();
    let bytes = sensorlog::input::read_file(path, sensorlog::input::Limit::Json)
        .with_context(|| format!("reading segments {shown}"))?;
    let f: SegmentsFile = serde_json::from_slice(&bytes)
        .with_context(|| format!("segments {shown}: not a segments file of label"))?;
    if !(1..=SEGMENTS_VERSION).contains(&f.version) {
        bail!(
            "segments {shown}: version {} is not one this placelearn reads (1 to {SEGMENTS_VERSION})",
            f.version
        );
    }
    let mut next = 0;
    for (i, s) in f.segments.iter().enumerate() {
        if s.room != "none" {
            placelib::check_place_name(&s.room)
                .with_context(|| format!("segments {shown}: segment {i}'s room"))?;
        }
        if s.first_scan != next || s.end_scan <= s.first_scan || s.end_scan > f.scans {
            bail!(
                "segments {shown}: segment {i} covers scans {}..{}, expected a run from scan {next} within the {} scans",
                s.first_scan,
                s.end_scan,
                f.scans
            );
        }
        next = s.end_scan;
    }
    if next != f.scans {
        bail!("segments {shown}: the segments end at scan {next}, the log has {}", f.scans);
    }
    Ok(f)
}

pub fn run(a: CasesArgs) -> Result<()> {
    let f = read_segments(&a.segments)?;
    let shown = a.log.display().to_string();
    let log = read_log(&a.log, &f.fixed_frame, a.base_frame.as_deref()).with_context(|| {
        format!(
            "segments {} were made in frame {}",
            a.segments.display(),
            placelib::shown_name(&f.fixed_frame)
        )
    })?;
    let (scans, first) = (log.scans.len(), log.scans[0].stamp_ns);
    if f.scans != scans || (f.log_first_stamp_ns != 0 && f.log_first_stamp_ns != first) {
        bail!(
            "segments {}: made for log {} ({} scans from stamp {} ns), not {shown} ({scans} scans from stamp {first} ns)",
            a.segments.display(),
            f.log,
            f.scans,
            f.log_first_stamp_ns
        );
    }
    // Rooms by name, in order of first appearance.
    let mut rooms: Vec<String> = Vec::new();
    let segs: Vec<Segment> = f
        .segments
        .iter()
        .map(|s| {
            let room = (s.room != "none").then(|| match rooms.iter().position(|r| *r == s.room) {
                Some(i) => i,
                None => {
                    rooms.push(s.room.clone());
                    rooms.len() - 1
                }
            });
            Segment { room, first: s.first_scan, end: s.end_scan }
        })
        .collect();
    let poses: Vec<Pose2> = log.scans.iter().map(|s| s.robot_in_fixed).collect();
    let window = CaseWindow { max_scans: a.max_scans, max_travel_m: a.max_travel, min_scans: a.min_scans };
    let spans = cut_cases(&segs, &poses, &window);
    if spans.is_empty() {
        bail!(
            "{shown}: no visit to a room holds {} scans within {} m of travel: no cases (lower --min-scans)",
            a.min_scans,
            a.max_travel
        );
    }
    anyhow::ensure!(
        a.min_scans <= a.max_scans,
        "--min-scans {} is more than --max-scans {}: no case can be cut",
        a.min_scans,
        a.max_scans
    );
    let mut cfg = grid_config(&a.grid)?;
    cfg.laser.free_on_max_range = true;
    create_dir(&a.out)?;
    clear_previous_run(&a.out)?;
    // The tour lists absolute paths, so that it reads from any folder.
    let out_abs = std::fs::canonicalize(&a.out).with_context(|| format!("resolving {}", a.out.display()))?;
    let pb = bar(spans.len() as u64, "cases");
    let mut cases = Vec::with_capacity(spans.len());
    let mut tour = String::new();
    for (k, c) in spans.iter().enumerate() {
        let scans = &log.scans[c.first..c.end];
        let grid =
            evgrid::build_grid(&scans.iter().map(|s| s.cut_at(a.case_range)).collect::<Vec<_>>(), &cfg)
                .with_context(|| format!("{shown}: building case {k} (scans {}..{})", c.first, c.end))?;
        let file = format!("case-{k:04}.grid.json");
        let start = evgrid::start_in_fixed(&scans[0]);
        let provenance = Provenance {
            place: Some(rooms[c.room].clone()),
            source_log: Some(shown.clone()),
            scans: Some((c.end - c.first) as u64),
            first_scan_stamp_ns: Some(scans[0].stamp_ns),
            fixed_frame: Some(log.fixed_frame.clone()),
            start_in_fixed: Some(start),
            ..Provenance::new()
        };
        write_grid(&a.out.join(&file), &grid, &provenance)?;
        tour.push_str(&format!("{}\n", out_abs.join(&file).display()));
        cases.push(CaseEntry {
            grid: file,
            place: rooms[c.room].clone(),
            visit: c.visit,
            first_scan: c.first,
            end_scan: c.end,
            start_in_fixed: start,
        });
        pb.inc(1);
    }
    pb.finish_and_clear();
    let segments = a.segments.display().to_string();
    let visits: std::collections::BTreeSet<usize> = spans.iter().map(|c| c.visit).collect();
    let route_stay = 1.0 - visits.len() as f64 / spans.len() as f64;
    let manifest = Manifest {
        format: "placelearn-cases",
        version: 1,
        log: &shown,
        segments: &segments,
        fixed_frame: &log.fixed_frame,
        max_scans: a.max_scans,
        max_travel_m: a.max_travel,
        min_scans: a.min_scans,
        case_range_m: a.case_range,
        route_stay,
        grid_config: &cfg,
        cases,
    };
    write_atomic(&a.out.join("tour.txt"), tour.as_bytes())?;
    write_atomic(&a.out.join("manifest.json"), serde_json::to_string_pretty(&manifest)?.as_bytes())?;
    let used: std::collections::BTreeSet<usize> = spans.iter().map(|c| c.room).collect();
    tell!(
        std::io::stdout().lock(),
        "{shown}: {} cases from {} visits to {} rooms; successive cases in the same room: {route_stay:.2} \
         (a route like this one: recognize --tour --stay {route_stay:.2})",
        spans.len(),
        visits.len(),
        used.len()
    )?;
    say!(
        "wrote {} grids, manifest.json (for train --manifest) and tour.txt (for recognize --tour --queries) to {}",
        spans.len(),
        a.out.display()
    );
    Ok(())
}

/// Takes away what a previous run into `dir` left: its manifest and tour first (so that a run killed
/// midway leaves no manifest naming a mix of old and new grids: a manifest is written last), then its
/// case grids and our temporary files. Other files are left alone.
fn clear_previous_run(dir: &Path) -> Result<()> {
    for name in ["manifest.json", "tour.txt"] {
        remove_if_present(&dir.join(name))?;
    }
    let rd = std::fs::read_dir(dir).with_context(|| format!("reading folder {}", dir.display()))?;
    for e in rd.flatten() {
        let n = e.file_name().to_string_lossy().into_owned();
        let case = n.strip_prefix("case-").and_then(|r| r.strip_suffix(".grid.json"));
        let ours = case.is_some_and(|k| k.len() == 4 && k.bytes().all(|b| b.is_ascii_digit()));
        let temp = n.starts_with('.')
            && n.ends_with(".tmp")
            && [".grid.json.", "manifest.json.", "tour.txt."].iter().any(|k| n.contains(k));
        if ours || temp {
            std::fs::remove_file(e.path())
                .with_context(|| format!("removing the old {}", e.path().display()))?;
        }
    }
    Ok(())
}

/// The grids a manifest of `cases` or `simulate` lists, with their places: paths relative to the
/// manifest's folder.
pub fn manifest_grids(path: &Path) -> Result<Vec<(String, std::path::PathBuf)>> {
    #[derive(Deserialize)]
    struct Case {
        grid: String,
        place: String,
    }
    #[derive(Deserialize)]
    struct Listed {
        format: String,
        version: u32,
        cases: Vec<Case>,
    }
    let shown = path.display();
    let bytes = sensorlog::input::read_file(path, sensorlog::input::Limit::Json)
        .with_context(|| format!("reading manifest {shown}"))?;
    let m: Listed = serde_json::from_slice(&bytes)
        .with_context(|| format!("manifest {shown}: not a manifest of cases or simulate"))?;
    if !matches!(m.format.as_str(), "placelearn-cases" | "placelearn-simulation") {
        bail!("manifest {shown}: format {:?} is not a manifest of cases or simulate", m.format);
    }
    if m.version != 1 {
        bail!("manifest {shown}: version {} is not one this placelearn reads (1)", m.version);
    }
    if m.cases.is_empty() {
        bail!("manifest {shown}: lists no grids");
    }
    let mut seen = std::collections::HashSet::new();
    for c in &m.cases {
        // A grid of the manifest's own folder, named once.
        let plain = Path::new(&c.grid).components().all(|k| matches!(k, std::path::Component::Normal(_)));
        if c.grid.is_empty() || !plain {
            bail!(
                "manifest {shown}: grid {} is not a file of the manifest's folder",
                placelib::shown_name(&c.grid)
            );
        }
        if !seen.insert(c.grid.as_str()) {
            bail!("manifest {shown}: lists grid {} twice", placelib::shown_name(&c.grid));
        }
    }
    let dir = path.parent().unwrap_or(Path::new("."));
    Ok(m.cases.into_iter().map(|c| (c.place, dir.join(c.grid))).collect())
}
