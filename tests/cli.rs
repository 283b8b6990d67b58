//! End-to-end tests of the `placelearn` binary on temporary folders.

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

fn bin() -> Command {
    Command::new(env!("CARGO_BIN_EXE_placelearn"))
}

fn shared(rel: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../../../shared").join(rel)
}

fn run(args: &[&str]) -> Output {
    bin().args(args).output().unwrap_or_else(|e| panic!("running placelearn: {e}"))
}

fn stderr(o: &Output) -> String {
    String::from_utf8_lossy(&o.stderr).into_owned()
}

fn ok(args: &[&str]) -> Output {
    let o = run(args);
    assert!(o.status.success(), "placelearn {args:?} failed: {}", stderr(&o));
    o
}

/// A command that must fail with a one-line message containing every word of `words`.
fn fails(args: &[&str], words: &[&str]) {
    let o = run(args);
    let err = stderr(&o);
    assert!(!o.status.success(), "placelearn {args:?} succeeded");
    assert!(!err.contains("panicked"), "placelearn {args:?} panicked: {err}");
    assert!(err.starts_with("error: ") && err.trim_end().lines().count() == 1, "{args:?}: {err}");
    for w in words {
        assert!(err.contains(w), "placelearn {args:?}: message lacks '{w}': {err}");
    }
}

fn files_in(dir: &Path) -> Vec<String> {
    let rd = std::fs::read_dir(dir).unwrap_or_else(|e| panic!("{}: {e}", dir.display()));
    let mut v: Vec<String> = rd
        .map(|e| e.map(|e| e.file_name().to_string_lossy().into_owned()))
        .collect::<Result<_, _>>()
        .unwrap_or_else(|e| panic!("{}: {e}", dir.display()));
    v.sort();
    v
}

fn read(p: &Path) -> Vec<u8> {
    std::fs::read(p).unwrap_or_else(|e| panic!("{}: {e}", p.display()))
}

fn write(p: &Path, bytes: impl AsRef<[u8]>) {
    std::fs::write(p, bytes).unwrap_or_else(|e| panic!("{}: {e}", p.display()));
}

fn json(bytes: &[u8]) -> serde_json::Value {
    serde_json::from_slice(bytes).unwrap_or_else(|e| panic!("{e}: {}", String::from_utf8_lossy(bytes)))
}

fn grid_file(p: &Path) -> (evgrid::EvidenceGrid, sensorlog::Provenance) {
    evgrid::io::from_bytes(&read(p)).unwrap_or_else(|e| panic!("{}: {e}", p.display()))
}

/// A PNG's size, decoded (not just its magic bytes).
fn png_size(p: &Path) -> (u32, u32) {
    let img = image::load_from_memory(&read(p)).unwrap_or_else(|e| panic!("{}: {e}", p.display()));
    (img.width(), img.height())
}

#[test]
fn worlds_lists_the_paper_places() {
    let o = ok(&["worlds"]);
    let out = String::from_utf8_lossy(&o.stdout);
    for w in ["office", "four-rooms", "four-rooms-closed", "building:12"] {
        assert!(out.contains(w), "{out}");
    }
    assert!(out.contains("area left of the octagonal table"));
    let o = ok(&["worlds", "--world", "four-rooms", "--json"]);
    let v = json(&o.stdout);
    let a = &v[0]["places"][0];
    assert_eq!(a["name"], "A");
    assert_eq!(a["neighbours"], serde_json::json!(["B", "C"]));
}

#[test]
fn simulate_writes_logs_that_read_back() {
    let dir = tempfile::tempdir().unwrap_or_else(|e| panic!("{e}"));
    let out = dir.path().join("sim");
    let out_s = out.to_string_lossy().into_owned();
    ok(&[
        "simulate",
        "--world",
        "office",
        "--places",
        "a,e",
        "--cases",
        "2",
        "--strategy",
        "line",
        "--out",
        &out_s,
    ]);
    let files = files_in(&out);
    assert_eq!(
        files,
        [
            "a-000.grid.json",
            "a-000.mcap",
            "a-001.grid.json",
            "a-001.mcap",
            "e-000.grid.json",
            "e-000.mcap",
            "e-001.grid.json",
            "e-001.mcap",
            "manifest.json"
        ]
    );
    let manifest = json(&read(&out.join("manifest.json")));
    assert_eq!(manifest["cases"].as_array().map(Vec::len), Some(4));
    assert_eq!(manifest["config"]["strategy"]["strategy"], "line");
    let log = sensorlog::bag::read_log(&read(&out.join("e-001.mcap"))).unwrap_or_else(|e| panic!("{e}"));
    assert_eq!(log.scans.len(), 45);
    assert_eq!(log.provenance.place.as_deref(), Some("e"));
    assert_eq!(log.provenance.case_index, Some(1));
}

#[test]
fn simulation_is_identical_with_one_thread_and_two() {
    let dir = tempfile::tempdir().unwrap_or_else(|e| panic!("{e}"));
    let mut outs = Vec::new();
    for threads in ["1", "2"] {
        let out = dir.path().join(format!("t{threads}"));
        let o = bin()
            .env("RAYON_NUM_THREADS", threads)
            .args(["simulate", "--world", "four-rooms", "--cases", "3", "--seed", "9", "--out"])
            .arg(&out)
            .output()
            .unwrap_or_else(|e| panic!("{e}"));
        assert!(o.status.success(), "{}", stderr(&o));
        outs.push(out);
    }
    let names = files_in(&outs[0]);
    assert_eq!(names.len(), 25, "12 logs, 12 grids and the manifest");
    for n in &names {
        let (a, b) = (read(&outs[0].join(n)), read(&outs[1].join(n)));
        assert!(!a.is_empty() && a == b, "{n} differs between 1 and 2 threads");
    }
}

#[test]
fn render_writes_a_png() {
    let dir = tempfile::tempdir().unwrap_or_else(|e| panic!("{e}"));
    let png = dir.path().join("plan.png");
    ok(&["render", "plan", "--world", "office", "--size", "300", "--out", &png.to_string_lossy()]);
    // The office is 24 x 16 m (plus a margin): the longer side is the asked-for size.
    let (w, h) = png_size(&png);
    assert!(w == 300 && h < w && h > w / 2, "{w} x {h}");
    let yaml = shared("data/floorplans/Freiburg52_scan.yaml");
    ok(&[
        "render",
        "plan",
        "--world",
        &yaml.to_string_lossy(),
        "--size",
        "300",
        "--out",
        &png.to_string_lossy(),
    ]);
    assert_eq!(png_size(&png).0, 300);
}

#[test]
fn bad_input_fails_cleanly_and_writes_nothing() {
    let dir = tempfile::tempdir().unwrap_or_else(|e| panic!("{e}"));
    let out = dir.path().join("never");
    let out_s = out.to_string_lossy().into_owned();
    let sim = |extra: &[&str]| -> Vec<String> {
        let mut v: Vec<String> =
            vec!["simulate".into(), "--out".into(), out_s.clone(), "--cases".into(), "1".into()];
        v.extend(extra.iter().map(|s| s.to_string()));
        v
    };
    let cases: Vec<(Vec<String>, Vec<&str>)> = vec![
        (sim(&["--world", "atlantis"]), vec!["unknown world 'atlantis'"]),
        (sim(&["--places", "a,zz"]), vec!["no place \"zz\"", "a, b, c"]),
        (sim(&["--error=-0.1"]), vec!["error", "-0.1"]),
        (sim(&["--halfcone-deg", "90"]), vec!["halfcone", "90"]),
        (sim(&["--rays", "0"]), vec!["rays per cone", "0"]),
        (sim(&["--robot-radius", "4.9", "--places", "b"]), vec!["no free pose", "'b'"]),
    ];
    for (args, words) in &cases {
        let a: Vec<&str> = args.iter().map(String::as_str).collect();
        fails(&a, words);
        assert!(!out.exists(), "{args:?} left {out:?} behind");
    }
    // Malformed map files.
    let bad_yaml = dir.path().join("bad.yaml");
    write(&bad_yaml, "image: nothing.png\nresolution: fast\norigin: [0, 0, 0]\n");
    fails(
        &sim(&["--world", &bad_yaml.to_string_lossy()]).iter().map(String::as_str).collect::<Vec<_>>(),
        &["bad.yaml", "line 2", "resolution"],
    );
    let no_image = dir.path().join("noimg.yaml");
    write(&no_image, "image: missing.pgm\nresolution: 0.05\norigin: [0, 0, 0]\n");
    fails(
        &sim(&["--world", &no_image.to_string_lossy()]).iter().map(String::as_str).collect::<Vec<_>>(),
        &["missing.pgm"],
    );
    let garbage = dir.path().join("garbage.yaml");
    write(&dir.path().join("garbage.png"), b"\x89PNG\r\n\x1a\nnot really");
    write(&garbage, "image: garbage.png\nresolution: 0.05\norigin: [0, 0, 0]\n");
    fails(
        &sim(&["--world", &garbage.to_string_lossy()]).iter().map(String::as_str).collect::<Vec<_>>(),
        &["garbage.png", "PNG"],
    );
    let yaml = shared("data/floorplans/Freiburg52_scan.yaml");
    let labels = shared("data/floorplans/lab_intel_gt_segmentation.png");
    fails(
        &sim(&["--world", &yaml.to_string_lossy(), "--labels", &labels.to_string_lossy()])
            .iter()
            .map(String::as_str)
            .collect::<Vec<_>>(),
        &["label image is 763 x 708", "643 x 354"],
    );
    assert!(!out.exists());
    // Values typed by the argument parser: one line naming the flag, before anything is read.
    let never = dir.path().join("never.grid.json").to_string_lossy().into_owned();
    fails(&["grid", "missing.mcap", "--clamp", "1,2,3", "--out", &never], &["--clamp", "found 3"]);
    fails(&["grid", "missing.mcap", "--scans", "a..5", "--out", &never], &["--scans", "'a'"]);
    fails(&["grid", "missing.mcap", "--fixed", "0,0,1.5,2", "--out", &never], &["--fixed", "whole numbers"]);
    fails(&["match", &never, &never, "--rotate", "5"], &["--rotate", "2 comma-separated"]);
    fails(
        &["grid", "missing.mcap", "--pose-source", "gps", "--out", &never],
        &["--pose-source", "odometry:TOPIC"],
    );
    fails(
        &["grid", "missing.mcap", "--tf-tolerance", "-1", "--out", &never],
        &["--tf-tolerance", "0 to 60 s"],
    );
    fails(&["grid", "missing.mcap", "--max-range", "0", "--out", &never], &["--max-range", "positive"]);
    fails(
        &["import", "carmen", "x.log", "--pose-frame", "world", "--out", &never],
        &["--pose-frame", "world"],
    );
    // A render into a folder that does not exist.
    fails(
        &["render", "plan", "--out", &dir.path().join("no/such/dir/p.png").to_string_lossy()],
        &["does not exist"],
    );
    // No temporary files left anywhere.
    let leftovers: Vec<String> = files_in(dir.path()).into_iter().filter(|n| n.ends_with(".tmp")).collect();
    assert!(leftovers.is_empty(), "{leftovers:?}");
}

#[test]
fn grids_from_simulate_and_from_logs_agree() {
    let dir = tempfile::tempdir().unwrap_or_else(|e| panic!("{e}"));
    let out = dir.path().join("sim");
    ok(&["simulate", "--world", "office", "--places", "d", "--cases", "1", "--out", &out.to_string_lossy()]);
    let sim_grid = out.join("d-000.grid.json");
    let rebuilt = dir.path().join("d.grid.json");
    ok(&["grid", &out.join("d-000.mcap").to_string_lossy(), "--out", &rebuilt.to_string_lossy()]);
    let (a, sim_provenance) = grid_file(&sim_grid);
    let (b, rebuilt_provenance) = grid_file(&rebuilt);
    assert_eq!(sim_provenance.place.as_deref(), Some("d"));
    assert!(sim_provenance.start_in_world.is_some(), "ground truth travels with the grid");
    // The grid built from the log carries the log's provenance, and where it came from.
    assert_eq!(rebuilt_provenance.start_in_world, sim_provenance.start_in_world);
    assert_eq!(rebuilt_provenance.scans, Some(45));
    assert!(rebuilt_provenance.source_log.is_some_and(|s| s.ends_with("d-000.mcap")));
    assert_eq!(a.geometry(), b.geometry());
    // The log stores ranges as f32: cells may differ only in the last digits.
    let pa = a.probabilities();
    let pb = b.probabilities();
    let off = pa.iter().zip(&pb).filter(|(x, y)| (*x - *y).abs() > 1e-3).count();
    assert!(off * 1000 <= pa.len(), "{off} of {} cells differ", pa.len());
    // Binary form, render and both exports.
    let bin = dir.path().join("d.grid");
    ok(&[
        "grid",
        &out.join("d-000.mcap").to_string_lossy(),
        "--scans",
        "0..20",
        "--out",
        &bin.to_string_lossy(),
    ]);
    let (binary, _) = grid_file(&bin);
    assert!(binary.known_cells() > 0 && binary.known_cells() < a.known_cells(), "20 of 45 scans");
    let png = dir.path().join("d.png");
    ok(&[
        "render",
        "grid",
        &bin.to_string_lossy(),
        "--ternary",
        "--scale",
        "2",
        "--out",
        &png.to_string_lossy(),
    ]);
    assert_eq!(png_size(&png), (2 * binary.cols() as u32, 2 * binary.rows() as u32));
    let yaml = dir.path().join("d.yaml");
    ok(&["export", &sim_grid.to_string_lossy(), "--format", "ros-map", "--out", &yaml.to_string_lossy()]);
    let pgm = image::load_from_memory(&read(&dir.path().join("d.pgm"))).unwrap_or_else(|e| panic!("{e}"));
    assert_eq!((pgm.width(), pgm.height()), (a.cols() as u32, a.rows() as u32));
    ok(&["worlds", "--world", &yaml.to_string_lossy()]);
    let mcap = dir.path().join("d.map.mcap");
    ok(&["export", &sim_grid.to_string_lossy(), "--format", "mcap", "--out", &mcap.to_string_lossy()]);
    // One OccupancyGrid of the grid's size on /map (decoded by the mcap crate, not by our reader).
    let bytes = read(&mcap);
    let msgs: Vec<_> = mcap::MessageStream::new(&bytes)
        .unwrap_or_else(|e| panic!("{e}"))
        .collect::<Result<_, _>>()
        .unwrap_or_else(|e| panic!("{e}"));
    assert_eq!(msgs.len(), 1);
    assert_eq!(msgs[0].channel.topic, "/map");
    assert_eq!(msgs[0].channel.schema.as_ref().map(|s| s.name.as_str()), Some("nav_msgs/msg/OccupancyGrid"));
    // Its data is the last field: one byte a cell.
    assert!(msgs[0].data.len() > a.rows() * a.cols());
}

#[test]
fn carmen_import_and_windowed_grids() {
    let dir = tempfile::tempdir().unwrap_or_else(|e| panic!("{e}"));
    let mcap = dir.path().join("intel.mcap");
    let log = shared("data/carmen/intel-corrected.log.gz");
    let o = ok(&["import", "carmen", &log.to_string_lossy(), "--out", &mcap.to_string_lossy()]);
    assert!(stderr(&o).contains("910 scans"), "{}", stderr(&o));
    let g = dir.path().join("w.grid.json");
    ok(&[
        "grid",
        &mcap.to_string_lossy(),
        "--time",
        "..30",
        "--cell-size",
        "0.2",
        "--out",
        &g.to_string_lossy(),
    ]);
    let (grid, provenance) = grid_file(&g);
    assert_eq!(grid.cell_size_m(), 0.2);
    assert_eq!(provenance.source_format.as_deref(), Some("carmen"));
    // Corrected poses are map poses; the grid frame starts at the window's first scan.
    assert_eq!(provenance.fixed_frame.as_deref(), Some("map"));
    let first =
        sensorlog::bag::read_log(&read(&mcap)).unwrap_or_else(|e| panic!("{e}")).scans[0].robot_in_fixed;
    assert_eq!(provenance.start_in_fixed, Some(sensorlog::Pose2::new(first.x_m, first.y_m, 0.0)));
    // Asked for a frame the log does not have: one line naming it and the frames there are.
    fails(
        &["grid", &mcap.to_string_lossy(), "--fixed-frame", "odom", "--out", &g.to_string_lossy()],
        &["fixed frame 'odom' is not in the log's transforms (frames: base_link, laser, map)"],
    );
    let n = provenance.scans.unwrap_or(0);
    assert!(n > 0 && n < 910, "{n} scans in the first 30 s");
    fails(
        &["grid", &mcap.to_string_lossy(), "--scans", "5000..", "--out", &g.to_string_lossy()],
        &["no scans"],
    );
}

#[test]
fn bad_grid_and_log_files_fail_cleanly() {
    let dir = tempfile::tempdir().unwrap_or_else(|e| panic!("{e}"));
    let good = r#"{"format":"placelearn-grid","version":1,"rows":1,"cols":2,"cell_size_m":0.1,"origin_m":[0,0],"probabilities":[0.5,0.9]}"#;
    let cases: Vec<(&str, String, Vec<&str>)> = vec![
        ("nan.grid.json", good.replace("0.9]", "NaN]"), vec!["nan.grid.json", "grid JSON"]),
        ("range.grid.json", good.replace("0.9]", "1.5]"), vec!["1.5", "[0, 1]"]),
        ("size.grid.json", good.replace("\"cols\":2", "\"cols\":3"), vec!["1 x 3 = 3 cells but holds 2"]),
        ("huge.grid.json", good.replace("\"rows\":1", "\"rows\":9999999999"), vec!["exceeds the limit"]),
        (
            "future.grid.json",
            good.replace("\"version\":1", "\"version\":2"),
            vec!["unsupported grid file version 2"],
        ),
        ("empty.grid.json", String::new(), vec!["empty.grid.json", "grid JSON"]),
        ("kind.grid.json", "{\"format\":\"geojson\"}".into(), vec!["not a placelearn grid file"]),
    ];
    let png = dir.path().join("out.png");
    for (name, text, words) in &cases {
        let p = dir.path().join(name);
        write(&p, text);
        fails(&["render", "grid", &p.to_string_lossy(), "--out", &png.to_string_lossy()], words);
        fails(&["export", &p.to_string_lossy(), "--format", "mcap", "--out", &png.to_string_lossy()], words);
    }
    assert!(!png.exists());
    // A binary grid with one flipped bit.
    let (grid, _) = evgrid::io::from_json(good).unwrap_or_else(|e| panic!("{e}"));
    let mut bin = evgrid::io::to_binary(&grid);
    bin[50] ^= 4;
    let bad_bin = dir.path().join("flip.grid");
    write(&bad_bin, &bin);
    fails(&["render", "grid", &bad_bin.to_string_lossy(), "--out", &png.to_string_lossy()], &["checksum"]);
    // CARMEN logs: a malformed line, a truncated gzip.
    let carmen = dir.path().join("bad.log");
    write(&carmen, "# x\nODOM 0 0 0 0 0 0 1 h 1\nFLASER 3 1.0 oops 3.0 0 0 0 0 0 0 1 h 1\n");
    let out = dir.path().join("o.mcap");
    fails(
        &["import", "carmen", &carmen.to_string_lossy(), "--out", &out.to_string_lossy()],
        &["line 3", "oops"],
    );
    let gz = read(&shared("data/carmen/intel-corrected.log.gz"));
    let cut = dir.path().join("cut.log.gz");
    write(&cut, &gz[..gz.len() / 3]);
    fails(&["import", "carmen", &cut.to_string_lossy(), "--out", &out.to_string_lossy()], &["gzip"]);
    // A log that is not MCAP.
    fails(&["grid", &carmen.to_string_lossy(), "--out", &out.to_string_lossy()], &["reading log", "bad.log"]);
    assert!(!out.exists());
    let leftovers: Vec<String> = files_in(dir.path()).into_iter().filter(|n| n.ends_with(".tmp")).collect();
    assert!(leftovers.is_empty(), "{leftovers:?}");
}

/// Simulated grids of the office world in `dir/sim`: `cases` per place.
fn office_grids(dir: &Path, cases: &str) -> PathBuf {
    let out = dir.join("sim");
    ok(&["simulate", "--world", "office", "--cases", cases, "--out", &out.to_string_lossy()]);
    out
}

/// Open-set answers, the stored calibration and its revision, and discovery, end to end.
#[test]
fn unknown_places_calibration_and_discovery() {
    let dir = tempfile::tempdir().unwrap_or_else(|e| panic!("{e}"));
    let sim = office_grids(dir.path(), "4");
    let other = dir.path().join("four");
    ok(&["simulate", "--world", "four-rooms", "--cases", "1", "--out", &other.to_string_lossy()]);
    let lib = dir.path().join("office.placedb");
    let lib_s = lib.to_string_lossy().into_owned();
    let g = |p: &str, c: usize| sim.join(format!("{p}-{c:03}.grid.json")).to_string_lossy().into_owned();
    for p in ["a", "b", "c", "d", "e", "f"] {
        ok(&["train", "--library", &lib_s, "--place", p, &g(p, 0), &g(p, 1), &g(p, 2)]);
    }
    let recognize = |grid: &str, extra: &[&str]| -> (serde_json::Value, String) {
        let mut args = vec!["recognize", "--library", &lib_s, "--json", grid];
        args.extend_from_slice(extra);
        let o = ok(&args);
        (json(&o.stdout), stderr(&o))
    };
    // A stored grid is known for certain; a grid of another building is not.
    let (known, note) = recognize(&g("c", 1), &[]);
    assert!(note.contains("fitted now on 18 stored grids (none stored"), "{note}");
    let p = known["p_unknown"].as_f64().unwrap_or(1.0);
    assert!(p < 0.05, "a stored grid: P(unknown) {p}");
    assert_eq!((known["answer"].as_str(), known["unknown"].as_bool()), (Some("c"), Some(false)));
    let foreign = other.join("A-000.grid.json").to_string_lossy().into_owned();
    let (new, _) = recognize(&foreign, &[]);
    let p = new["p_unknown"].as_f64().unwrap_or(0.0);
    assert!(p > 0.5, "another building's grid: P(unknown) {p}");
    assert_eq!(new["answer"], "unknown");
    assert!(new["place"].is_string(), "the best stored candidate is still named");
    let text = String::from_utf8(ok(&["recognize", "--library", &lib_s, &foreign]).stdout)
        .unwrap_or_else(|e| panic!("recognize printed non-UTF-8: {e}"));
    assert!(text.starts_with("unknown place  (P(unknown) = "), "{text}");
    // Off: today's answer, no P(unknown).
    let (off, _) = recognize(&foreign, &["--unknown", "off"]);
    assert!(off.get("p_unknown").is_none() && off.get("answer").is_none(), "{off}");
    assert_eq!(off["place"], new["place"]);
    // Stored, used while the library is unchanged, stale after a train.
    let o = ok(&["calibrate", &lib_s]);
    assert!(stderr(&o).contains("open-set calibration of 18 stored grids"), "{}", stderr(&o));
    let (again, note) = recognize(&foreign, &[]);
    assert!(!note.contains("fitted now"), "{note}");
    assert_eq!(again["p_unknown"], new["p_unknown"], "the stored calibration is the one fitted now");
    ok(&["train", "--library", &lib_s, "--place", "a", &g("a", 3)]);
    let (_, note) = recognize(&foreign, &[]);
    assert!(note.contains("the library changed since it was stored"), "{note}");
    // Discovery on a tour of the office's last cases, with the library as calibration.
    let tour: Vec<String> =
        ["a", "b", "c", "b", "a", "c"].iter().zip([3, 3, 3, 2, 2, 2]).map(|(p, c)| g(p, c)).collect();
    let found = dir.path().join("found.placedb");
    let mut args = vec!["discover", "--calibration", &lib_s, "--out"];
    let found_s = found.to_string_lossy().into_owned();
    args.push(&found_s);
    args.push("--json");
    args.push("--tour");
    args.extend(tour.iter().map(String::as_str));
    let o = ok(&args);
    let lines: Vec<serde_json::Value> =
        String::from_utf8_lossy(&o.stdout).lines().map(|l| json(l.as_bytes())).collect();
    assert_eq!(lines.len(), 7, "one line a grid and a summary");
    assert_eq!(lines[0]["place"], "place-001");
    assert_eq!(lines[0]["first_grid_of_place"], true);
    let places = lines[6]["places"].as_u64().unwrap_or(0);
    assert!((1..=6).contains(&places));
    let inspect = json(&ok(&["inspect", &found_s, "--json"]).stdout);
    assert_eq!(inspect["grids"], 6);
    assert_eq!(inspect["places"].as_array().map(Vec::len), Some(places as usize));
    // Bad tours: one grid, none, an existing output, two cell sizes.
    let out2 = dir.path().join("again.placedb").to_string_lossy().into_owned();
    fails(
        &["discover", "--calibration", &lib_s, "--out", &out2, "--tour", &tour[0]],
        &["one grid", "at least two"],
    );
    let empty = dir.path().join("empty.txt");
    write(&empty, "# nothing\n");
    fails(
        &["discover", "--calibration", &lib_s, "--out", &out2, "--queries", &empty.to_string_lossy()],
        &["no grids"],
    );
    fails(
        &["discover", "--calibration", &lib_s, "--out", &found_s, "--tour", &tour[0], &tour[1]],
        &["already exists"],
    );
    let (grid, prov) = grid_file(Path::new(&tour[1]));
    let geometry = evgrid::GridGeometry { cell_size_m: 0.2, ..*grid.geometry() };
    let coarse = evgrid::EvidenceGrid::from_log_odds(geometry, grid.log_odds_cells().to_vec())
        .unwrap_or_else(|e| panic!("{e}"));
    let coarse_path = dir.path().join("coarse.grid.json");
    write(&coarse_path, evgrid::io::to_json(&coarse, &prov));
    fails(
        &[
            "discover",
            "--calibration",
            &lib_s,
            "--out",
            &out2,
            "--tour",
            &tour[0],
            &coarse_path.to_string_lossy(),
        ],
        &["coarse.grid.json", "cells of 0.2 m", "one cell size"],
    );
    assert!(!Path::new(&out2).exists(), "a refused tour writes no library");
}

#[test]
fn train_recognize_match_inspect_forget() {
    let dir = tempfile::tempdir().unwrap_or_else(|e| panic!("{e}"));
    let sim = office_grids(dir.path(), "3");
    let lib = dir.path().join("office.placedb");
    let lib_s = lib.to_string_lossy().into_owned();
    for p in ["a", "b", "c", "d", "e", "f"] {
        let g0 = sim.join(format!("{p}-000.grid.json"));
        let g1 = sim.join(format!("{p}-001.grid.json"));
        ok(&["train", "--library", &lib_s, "--place", p, &g0.to_string_lossy(), &g1.to_string_lossy()]);
    }
    let o = ok(&["inspect", &lib_s, "--json"]);
    let v = json(&o.stdout);
    assert_eq!(v["grids"], 12);
    assert_eq!(v["places"].as_array().map(Vec::len), Some(6));
    // A query that is in no library: a stored grid of (d) cut down (rows 9.., columns 5..) in the same
    // frame, so it must register at shift (5, 9) with its origin where the stored one's is.
    let own = sim.join("d-001.grid.json");
    let (stored, provenance) = grid_file(&own);
    let (r0, c0) = (9usize, 5usize);
    let (rows, cols) = (stored.rows() - r0 - 4, stored.cols() - c0 - 3);
    let cells: Vec<f32> = (r0..r0 + rows)
        .flat_map(|r| stored.log_odds_cells()[r * stored.cols() + c0..r * stored.cols() + c0 + cols].to_vec())
        .collect();
    let g = stored.geometry();
    let origin_m = [g.origin_m[0] + c0 as f64 * g.cell_size_m, g.origin_m[1] + r0 as f64 * g.cell_size_m];
    let geometry = evgrid::GridGeometry { rows, cols, cell_size_m: g.cell_size_m, origin_m };
    let cut = evgrid::EvidenceGrid::from_log_odds(geometry, cells).unwrap_or_else(|e| panic!("{e}"));
    let query = dir.path().join("d-cut.grid.json");
    write(&query, evgrid::io::to_json(&cut, &provenance));
    let query_s = query.to_string_lossy().into_owned();
    for extra in [&[][..], &["--metric", "mb"][..], &["--rule", "averaging"][..]] {
        let mut args = vec!["recognize", "--library", &lib_s, "--json", "--top", "6", &query_s];
        args.extend_from_slice(extra);
        let r = json(&ok(&args).stdout);
        assert_eq!(r["registered"], 12, "{extra:?}: the full search registers every grid");
        // Best match without probabilities prunes: the same answer and ranking, no probabilities.
        if !extra.contains(&"averaging") {
            let mut pruned_args = args.clone();
            pruned_args.push("--prune");
            let p = json(&ok(&pruned_args).stdout);
            for k in ["place", "entry", "score", "dx", "dy", "overlap", "position_m"] {
                assert_eq!(p[k], r[k], "{extra:?} {k}: pruned {p}, full {r}");
            }
            let scores = |v: &serde_json::Value| -> Vec<(String, String)> {
                v["ranked"].as_array().map_or(vec![], |a| {
                    a.iter().map(|x| (x["place"].to_string(), x["best_score"].to_string())).collect()
                })
            };
            assert_eq!(scores(&p), scores(&r), "{extra:?}");
            assert!(
                p.get("probability").is_none() && p["registered"].as_u64().is_some_and(|n| n <= 12),
                "{p}"
            );
        }
        assert_eq!(r["place"], "d", "{extra:?}: {r}");
        assert_eq!((r["dx"].as_i64(), r["dy"].as_i64()), (Some(c0 as i64), Some(r0 as i64)), "{extra:?}");
        assert!(r["position_error_m"].as_f64().is_some_and(|e| e < 1e-9), "{r}");
        let ranked = r["ranked"].as_array().unwrap_or_else(|| panic!("no ranked list: {r}"));
        assert_eq!(ranked.len(), 6, "every place ranked");
        let probs: Vec<f64> = ranked.iter().filter_map(|p| p["probability"].as_f64()).collect();
        assert!((probs.iter().sum::<f64>() - 1.0).abs() < 1e-9, "{probs:?}");
        assert!(probs.windows(2).all(|w| w[0] >= w[1]), "most probable first: {probs:?}");
        assert_eq!(r["probability"].as_f64(), probs.first().copied());
    }
    // Several queries at once, named and listed (a file, standard input): one JSON line each, in order.
    let other_query = sim.join("e-002.grid.json").to_string_lossy().into_owned();
    let lines = |o: &Output| -> Vec<serde_json::Value> {
        String::from_utf8_lossy(&o.stdout).lines().map(|l| json(l.as_bytes())).collect()
    };
    let both = lines(&ok(&["recognize", "--library", &lib_s, "--json", &query_s, &other_query]));
    assert_eq!(both.len(), 2);
    assert_eq!((both[0]["grid"].as_str(), both[0]["place"].as_str()), (Some(query_s.as_str()), Some("d")));
    assert_eq!(both[1]["grid"].as_str(), Some(other_query.as_str()));
    let list = dir.path().join("queries.txt");
    write(&list, format!("# two grids\n{query_s}\n\n{other_query}\n"));
    let listed =
        lines(&ok(&["recognize", "--library", &lib_s, "--json", "--queries", &list.to_string_lossy()]));
    assert_eq!(listed, both);
    let mut child = bin()
        .args(["recognize", "--library", &lib_s, "--json", &query_s, "--queries", "-"])
        .stdin(std::process::Stdio::piped())
        .stdout(std::process::Stdio::piped())
        .spawn()
        .unwrap_or_else(|e| panic!("{e}"));
    use std::io::Write as _;
    if let Some(mut stdin) = child.stdin.take() {
        writeln!(stdin, "{other_query}").unwrap_or_else(|e| panic!("{e}"));
    }
    let piped = child.wait_with_output().unwrap_or_else(|e| panic!("{e}"));
    assert_eq!(lines(&piped), both);
    fails(&["recognize", "--library", &lib_s, &query_s, "nowhere.grid.json"], &["nowhere.grid.json"]);
    // match: JSON with DESIGN's convention.
    let m = json(&ok(&["match", &query_s, &own.to_string_lossy(), "--json"]).stdout);
    assert_eq!((m["dx"].as_i64(), m["dy"].as_i64()), (Some(c0 as i64), Some(r0 as i64)));
    let offset: Vec<f64> = m["offset_m"]
        .as_array()
        .unwrap_or_else(|| panic!("no offset_m: {m}"))
        .iter()
        .filter_map(|v| v.as_f64())
        .collect();
    assert!(offset.len() == 2 && offset.iter().all(|v| v.abs() < 1e-9), "{m}");
    assert!(m["score"].as_f64().is_some_and(|s| s > 100.0) && m["overlap"].as_u64().is_some());
    // naive and fast agree through the CLI too (with a window, to keep the naive quick).
    let other = sim.join("e-002.grid.json");
    let f = ok(&["match", &other.to_string_lossy(), &own.to_string_lossy(), "--json", "--window", "6"]);
    let n = ok(&[
        "match",
        &other.to_string_lossy(),
        &own.to_string_lossy(),
        "--json",
        "--window",
        "6",
        "--engine",
        "naive",
    ]);
    assert_eq!(f.stdout, n.stdout);
    // forget
    ok(&["forget", "--library", &lib_s, "--place", "f"]);
    let v = json(&ok(&["inspect", &lib_s, "--json"]).stdout);
    assert_eq!(v["grids"], 10);
    fails(&["forget", "--library", &lib_s, "--place", "nowhere"], &["no place \"nowhere\""]);
    fails(&["inspect", &lib_s, "--place", "nowhere"], &["no place \"nowhere\""]);
    fails(&["forget", "--library", &lib_s, "--entry", "999"], &["no entry 999"]);
}

#[test]
fn bad_libraries_fail_cleanly_and_stay_unchanged() {
    let dir = tempfile::tempdir().unwrap_or_else(|e| panic!("{e}"));
    let sim = office_grids(dir.path(), "1");
    let lib = dir.path().join("l.placedb");
    let lib_s = lib.to_string_lossy().into_owned();
    let g = sim.join("a-000.grid.json").to_string_lossy().into_owned();
    ok(&["train", "--library", &lib_s, "--place", "a", &g]);
    let good = read(&lib);
    // A grid with another cell size: both sizes named, library unchanged.
    let coarse = dir.path().join("coarse.grid.json");
    ok(&[
        "grid",
        &sim.join("b-000.mcap").to_string_lossy(),
        "--cell-size",
        "0.2",
        "--out",
        &coarse.to_string_lossy(),
    ]);
    fails(&["train", "--library", &lib_s, "--place", "b", &coarse.to_string_lossy()], &["0.2", "0.1"]);
    fails(&["recognize", "--library", &lib_s, &coarse.to_string_lossy()], &["0.2", "0.1"]);
    assert_eq!(read(&lib), good, "library changed");
    fails(&["train", "--library", &lib_s, "--place", "", &g], &["place name"]);
    // Version-1 files (written by placelib as before the database): corrupt, truncated, future and
    // foreign ones are refused; a good one is read by recognize and inspect, and writers point to
    // `library import`.
    let (grid, _) = grid_file(Path::new(&g));
    let mut v1 = placelib::PlaceLibrary::new();
    v1.insert("a", grid, sensorlog::Provenance::new()).unwrap_or_else(|e| panic!("{e}"));
    let v1_bytes = v1.to_bytes();
    let mut flipped = v1_bytes.clone();
    flipped[v1_bytes.len() / 2] ^= 0x20;
    let mut future = v1_bytes.clone();
    future[8] = 9;
    let cases: Vec<(&str, Vec<u8>, &str)> = vec![
        ("flip.placelib", flipped, "checksum"),
        ("cut.placelib", v1_bytes[..v1_bytes.len() - 10].to_vec(), "checksum"),
        ("tiny.placelib", v1_bytes[..12].to_vec(), "too short"),
        ("future.placelib", future, "version 9"),
    ];
    for (name, bytes, word) in &cases {
        let p = dir.path().join(name);
        write(&p, bytes);
        let ps = p.to_string_lossy().into_owned();
        fails(&["inspect", &ps], &[name, word]);
        fails(&["recognize", "--library", &ps, &g], &[name, word]);
        fails(&["train", "--library", &ps, "--place", "x", &g], &[name, "library import"]);
        assert_eq!(&read(&p), bytes, "{name} changed");
    }
    let old = dir.path().join("old.placelib");
    write(&old, &v1_bytes);
    let old_s = old.to_string_lossy().into_owned();
    assert_eq!(json(&ok(&["inspect", &old_s, "--json"]).stdout)["format"], "version-1 file");
    assert_eq!(json(&ok(&["recognize", "--library", &old_s, "--json", &g]).stdout)["place"], "a");
    fails(&["forget", "--library", &old_s, "--place", "a"], &["old.placelib", "library import"]);
    // Imported: the same answer from the database, the old file untouched; an existing target refused.
    let new = dir.path().join("new.placedb");
    let new_s = new.to_string_lossy().into_owned();
    ok(&["library", "import", &old_s, &new_s]);
    assert_eq!(read(&old), v1_bytes);
    assert_eq!(
        json(&ok(&["recognize", "--library", &new_s, "--json", &g]).stdout),
        json(&ok(&["recognize", "--library", &old_s, "--json", &g]).stdout)
    );
    fails(&["library", "import", &old_s, &new_s], &["new.placedb", "path exists"]);
    fails(
        &["library", "import", &lib_s, &dir.path().join("x.placedb").to_string_lossy()],
        &["not a version-1"],
    );
    // Files that are not our databases: a grid, text, another program's SQLite database, a newer
    // schema; none is changed.
    let foreign = dir.path().join("foreign.db");
    let c = rusqlite::Connection::open(&foreign).unwrap_or_else(|e| panic!("{e}"));
    c.execute_batch("CREATE TABLE notes (t TEXT); INSERT INTO notes VALUES ('mine');")
        .unwrap_or_else(|e| panic!("{e}"));
    drop(c);
    let newer = dir.path().join("newer.placedb");
    write(&newer, &good);
    let c = rusqlite::Connection::open(&newer).unwrap_or_else(|e| panic!("{e}"));
    c.pragma_update(None, "user_version", 3).unwrap_or_else(|e| panic!("{e}"));
    drop(c);
    let others: Vec<(&str, Vec<u8>, &str)> = vec![
        ("grid.placedb", read(Path::new(&g)), "not an SQLite database"),
        (
            "text.placedb",
            b"just some text, long enough to look like a file header of something".repeat(20),
            "not an SQLite database",
        ),
        ("foreign.db", read(&foreign), "another application"),
        ("newer.placedb", read(&newer), "schema version 3 is newer"),
    ];
    for (name, bytes, word) in &others {
        let p = dir.path().join(name);
        write(&p, bytes);
        let ps = p.to_string_lossy().into_owned();
        fails(&["inspect", &ps], &[name, word]);
        fails(&["recognize", "--library", &ps, &g], &[name, word]);
        fails(&["train", "--library", &ps, "--place", "x", &g], &[name, word]);
        fails(&["forget", "--library", &ps, "--place", "x"], &[name, word]);
        assert_eq!(&read(&p), bytes, "{name} changed");
    }
    // An empty library.
    ok(&["forget", "--library", &lib_s, "--place", "a"]);
    fails(&["recognize", "--library", &lib_s, &g], &["library is empty"]);
    fails(
        &["recognize", "--library", &dir.path().join("none.placedb").to_string_lossy(), &g],
        &["none.placedb", "No such file"],
    );
}

#[cfg(feature = "fault-injection")]
#[test]
fn a_write_interrupted_at_each_crash_point_leaves_the_old_or_the_new_library() {
    let dir = tempfile::tempdir().unwrap_or_else(|e| panic!("{e}"));
    let sim = office_grids(dir.path(), "1");
    let lib = dir.path().join("l.placedb");
    let lib_s = lib.to_string_lossy().into_owned();
    ok(&["train", "--library", &lib_s, "--place", "a", &sim.join("a-000.grid.json").to_string_lossy()]);
    let grids = |lib: &str| json(&ok(&["inspect", lib, "--json"]).stdout)["grids"].as_u64();
    // (crash point, grids after the crash): the process aborts with its transaction open, or just
    // after it committed.
    for (point, want) in [("before-commit", 1), ("after-commit", 2)] {
        let o = bin()
            .env("PLACELEARN_FAULT", point)
            .args([
                "train",
                "--library",
                &lib_s,
                "--place",
                "b",
                &sim.join("b-000.grid.json").to_string_lossy(),
            ])
            .output()
            .unwrap_or_else(|e| panic!("{e}"));
        assert!(!o.status.success(), "{point}: the fault hook should have killed the writer");
        assert_eq!(grids(&lib_s), Some(want), "{point}");
        // The next writer succeeds.
        ok(&["train", "--library", &lib_s, "--place", "c", &sim.join("c-000.grid.json").to_string_lossy()]);
        assert_eq!(grids(&lib_s), Some(want + 1), "{point}");
        ok(&["forget", "--library", &lib_s, "--place", "c"]);
        if want == 2 {
            ok(&["forget", "--library", &lib_s, "--place", "b"]);
        }
    }
}

#[cfg(not(feature = "fault-injection"))]
#[test]
#[ignore = "needs the crash points: cargo test --workspace --all-features (the README's test command)"]
fn a_write_interrupted_at_each_crash_point_leaves_the_old_or_the_new_library() {}

#[test]
fn concurrent_trains_lose_no_grid() {
    let dir = tempfile::tempdir().unwrap_or_else(|e| panic!("{e}"));
    let sim = office_grids(dir.path(), "2");
    // 20 writers at once into a library that does not exist yet (so they also race to create it),
    // and readers beside them.
    let lib = dir.path().join("l.placedb");
    let places = ["a", "b", "c", "d", "e", "f"];
    let children: Vec<_> = (0..20)
        .map(|i| {
            let p = places[i % 6];
            bin()
                .args(["train", "--library", &lib.to_string_lossy(), "--place", p])
                .arg(sim.join(format!("{p}-000.grid.json")))
                .arg(sim.join(format!("{p}-001.grid.json")))
                .stderr(std::process::Stdio::piped())
                .spawn()
                .unwrap_or_else(|e| panic!("{e}"))
        })
        .collect();
    for _ in 0..5 {
        // A reader sees some whole number of trains (or no library yet), never half of one.
        let o = bin()
            .args(["inspect", &lib.to_string_lossy(), "--json"])
            .output()
            .unwrap_or_else(|e| panic!("{e}"));
        if o.status.success() {
            let n = json(&o.stdout)["grids"].as_u64().unwrap_or(1);
            assert_eq!(n % 2, 0, "a reader saw {n} grids");
        }
    }
    for c in children {
        let o = c.wait_with_output().unwrap_or_else(|e| panic!("{e}"));
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    }
    let v = json(&ok(&["inspect", &lib.to_string_lossy(), "--json"]).stdout);
    assert_eq!(v["grids"], 40, "{v}");
    assert_eq!(v["places"].as_array().map(Vec::len), Some(6));
    let ids: std::collections::BTreeSet<u64> = v["entries"]
        .as_array()
        .map_or(Default::default(), |a| a.iter().filter_map(|e| e["id"].as_u64()).collect());
    assert_eq!(ids, (0..40).collect(), "ids are unique and dense");
}

/// The one quick sweep of the suite (`experiment all --quick`, every section, the Intel real log too),
/// shared by three checks: the report has every section, file and picture it shows; the same sweep in
/// three parallel shards, merged, gives every file byte for byte; and since the full sweep runs on one
/// thread and the shards on two, that equality is also the thread-count determinism of every section.
#[test]
fn one_quick_sweep_reports_shards_and_repeats_on_one_or_two_threads() {
    let dir = tempfile::tempdir().unwrap_or_else(|e| panic!("{e}"));
    let full = dir.path().join("full");
    let parts = dir.path().join("parts");
    let plans = shared("data/floorplans");
    let plans = plans.to_string_lossy();
    let logs = shared("data/carmen");
    let logs = logs.to_string_lossy();
    let sweep = ["experiment", "all", "--quick", "--plans", &plans, "--logs", &logs];
    let o = bin()
        .env("RAYON_NUM_THREADS", "1")
        .args(sweep)
        .arg("--out")
        .arg(&full)
        .output()
        .unwrap_or_else(|e| panic!("{e}"));
    assert!(o.status.success(), "{}", stderr(&o));
    let out = full.clone();
    let files = files_in(&out);
    for f in [
        "REPORT.md",
        "results.json",
        "learning-curve.csv",
        "learning-curve.svg",
        "learning-curve.png",
        "metric.png",
        "scaling.svg",
        "reallog-intel-overlay.png",
        "reallog-intel-laser-route.png",
        "reallog-stored.png",
        "COSTS.md",
        "timings.json",
    ] {
        assert!(files.contains(&f.to_string()), "{f} missing from {files:?}");
    }
    let report = String::from_utf8(read(&out.join("REPORT.md"))).unwrap_or_else(|e| panic!("{e}"));
    for section in [
        "## 1. Learning curve",
        "## 2. Sensor noise",
        "## 3. Similarity metric",
        "## 4. Number of places",
        "## 5. History",
        "## 6. The parameters we chose",
        "## 7. Real buildings",
        "### 7.4 lab_intel (26 rooms, sonar)",
        "## 8. Inexact compass",
        "## 9. Places never seen",
        "## 10. Places found without a teacher",
        "## 11. Real logs as ground truth",
        // Freiburg79 has rooms without a door: the report names them.
        "Rooms without a door, never toured: room-09, room-18",
    ] {
        assert!(report.contains(section), "REPORT.md lacks {section}");
    }
    // Every image the report shows exists.
    for line in report.lines().filter(|l| l.starts_with("![")) {
        let name = line.split('(').nth(1).and_then(|s| s.strip_suffix(')')).unwrap_or("");
        assert!(out.join(name).exists(), "{name} is shown but not written");
    }
    for png in ["learning-curve.png", "metric.png"] {
        assert_eq!(png_size(&out.join(png)), (800, 460), "{png}");
    }
    let v = json(&read(&out.join("results.json")));
    let curve = &v["experiments"]["learning-curve"]["curves"][0];
    assert_eq!(curve.as_array().map(Vec::len), Some(33), "33 training sizes");
    let rows = v["experiments"]["history"]["worlds"][0]["rows"].as_array().map(Vec::len);
    assert_eq!(rows, Some(12), "6 knowledge conditions x 2 rules");

    // The same sweep in three shards on two threads each, merged.
    let shards: Vec<_> = (0..3)
        .map(|i| {
            bin()
                .env("RAYON_NUM_THREADS", "2")
                .args(sweep)
                .args(["--shard", &format!("{i}/3"), "--out"])
                .arg(&parts)
                .stderr(std::process::Stdio::piped())
                .spawn()
                .unwrap_or_else(|e| panic!("{e}"))
        })
        .collect();
    for s in shards {
        let o = s.wait_with_output().unwrap_or_else(|e| panic!("{e}"));
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    }
    assert_eq!(files_in(&parts), ["partial-0-of-3.json", "partial-1-of-3.json", "partial-2-of-3.json"]);
    let merged = dir.path().join("merged");
    ok(&["experiment", "merge", &parts.to_string_lossy(), "--out", &merged.to_string_lossy()]);
    let names = files_in(&full);
    assert_eq!(files_in(&merged), names);
    // Wall-clock times are the one thing that differs run to run: they live in COSTS.md and
    // timings.json only.
    for n in names.iter().filter(|n| !["COSTS.md", "timings.json"].contains(&n.as_str())) {
        assert!(
            read(&full.join(n)) == read(&merged.join(n)),
            "{n} differs between the sharded and unsharded runs"
        );
    }
    // A shard missing, a shard twice, a shard of another sweep: refused, nothing written.
    let p = |i: usize| parts.join(format!("partial-{i}-of-3.json")).to_string_lossy().into_owned();
    let out = dir.path().join("bad");
    let out_s = out.to_string_lossy().into_owned();
    fails(&["experiment", "merge", &p(0), &p(1), "--out", &out_s], &["shards 2 of 3 are missing"]);
    fails(&["experiment", "merge", &p(0), &p(1), &p(1), "--out", &out_s], &["both shard 1 of 3"]);
    let other = dir.path().join("other");
    ok(&[
        "experiment",
        "history",
        "--quick",
        "--seed",
        "5",
        "--shard",
        "2/3",
        "--out",
        &other.to_string_lossy(),
    ]);
    let o = other.join("partial-2-of-3.json").to_string_lossy().into_owned();
    fails(&["experiment", "merge", &p(0), &p(1), &o, "--out", &out_s], &["another sweep"]);
    fails(&["experiment", "merge", "--out", &out_s], &["partial results"]);
    fails(&["experiment", "merge", &p(0), "--runs", "3", "--out", &out_s], &["from the partial results"]);
    fails(&["experiment", "all", "--shard", "3/3", "--out", &out_s], &["0 <= I < N"]);
    assert!(!out.exists(), "a refused merge wrote {}", out.display());
}

#[test]
fn building_experiment_runs_end_to_end_on_a_generated_and_a_shared_plan() {
    let dir = tempfile::tempdir().unwrap_or_else(|e| panic!("{e}"));
    let small = ["--cases", "3", "--stored", "2", "--sets", "1", "--tours", "20", "--tour-length", "5"];
    let yaml = shared("data/floorplans/Freiburg52_scan.yaml");
    for (world, sensor, stem, rooms) in [
        ("building:6".to_string(), "sonar", "building-building-6", 6),
        (yaml.to_string_lossy().into_owned(), "laser", "building-Freiburg52_scan", 10),
    ] {
        let out = dir.path().join(stem);
        let mut args = vec!["experiment", "building", "--world", &world, "--sensor", sensor];
        args.extend(small);
        let out_s = out.to_string_lossy().into_owned();
        args.extend(["--out", &out_s]);
        ok(&args);
        for suffix in ["-curve.png", "-curve.svg", "-tours.png", "-reliability.png", "-plan.png"] {
            let f = out.join(format!("{stem}{suffix}"));
            assert!(f.exists(), "{} missing", f.display());
            if suffix.ends_with("png") {
                let (w, h) = png_size(&f);
                assert!(w >= 400 && h >= 300, "{suffix}: {w} x {h}");
            }
        }
        let v = json(&read(&out.join("results.json")));
        let e = &v["experiments"][stem];
        // building:N has N rooms and the corridors between them.
        let places = e["places"].as_array().map_or(0, Vec::len);
        assert!(places >= rooms && e["rooms"] == places, "{} places", places);
        assert_eq!(e["sensor"], sensor);
        let r = &e["results"][0];
        assert_eq!(r["curve"].as_array().map(Vec::len), Some(2), "one point per stored grid per room");
        // Simulated grids carry their poses: every method ran, the odometry-aided filter too.
        let methods = r["tours"]["methods"].as_array().map(Vec::len);
        assert_eq!(methods, Some(7), "{}", r["tours"]);
        for m in r["tours"]["methods"].as_array().into_iter().flatten() {
            assert_eq!(m["per_step"].as_array().map(Vec::len), Some(5));
            let ece = m["ece"].as_f64().unwrap_or(-1.0);
            assert!((0.0..=1.0).contains(&ece), "{m}");
        }
        let top1 = r["loo_top1"].as_f64().unwrap_or(-1.0);
        assert!(top1 > 1.0 / places as f64, "leave-one-out top-1 {top1} is no better than chance");
        let report = String::from_utf8(read(&out.join("REPORT.md"))).unwrap_or_else(|e| panic!("{e}"));
        assert!(report.contains("| odometry-aided filter |"), "{report}");
    }
}

#[test]
fn bad_building_inputs_fail_cleanly_and_write_nothing() {
    let dir = tempfile::tempdir().unwrap_or_else(|e| panic!("{e}"));
    let out = dir.path().join("out");
    let out_s = out.to_string_lossy().into_owned();
    // A plan without its ground-truth image beside it.
    let plan = dir.path().join("plan");
    std::fs::create_dir(&plan).unwrap_or_else(|e| panic!("{e}"));
    for f in ["Freiburg52_scan.yaml", "Freiburg52_scan.png"] {
        write(&plan.join(f), read(&shared(&format!("data/floorplans/{f}"))));
    }
    let lone = plan.join("Freiburg52_scan.yaml").to_string_lossy().into_owned();
    fails(
        &["experiment", "building", "--world", &lone, "--out", &out_s],
        &["Freiburg52_scan", "no places", "--labels"],
    );
    // A ground-truth image of another size.
    let wrong = shared("data/floorplans/lab_intel_gt_segmentation.png").to_string_lossy().into_owned();
    fails(
        &["experiment", "building", "--world", &lone, "--labels", &wrong, "--out", &out_s],
        &["lab_intel_gt_segmentation.png", "label image is 763 x 708 but the map is 643 x 354"],
    );
    // A plan with one room.
    let mut img = image::GrayImage::from_pixel(80, 80, image::Luma([255u8]));
    for i in 0..80 {
        for j in [0, 79] {
            img.put_pixel(i, j, image::Luma([0]));
            img.put_pixel(j, i, image::Luma([0]));
        }
    }
    img.save(plan.join("one.png")).unwrap_or_else(|e| panic!("{e}"));
    img.save(plan.join("one_gt_segmentation.png")).unwrap_or_else(|e| panic!("{e}"));
    write(&plan.join("one.yaml"), "image: one.png\nresolution: 0.05\norigin: [0, 0, 0]\nnegate: 0\noccupied_thresh: 0.65\nfree_thresh: 0.196\n");
    let one = plan.join("one.yaml").to_string_lossy().into_owned();
    fails(
        &["experiment", "building", "--world", &one, "--out", &out_s],
        &["one place", "room-01", "at least two"],
    );
    // The protocol's own limits.
    fails(&["experiment", "building", "--out", &out_s], &["--world"]);
    fails(
        &["experiment", "building", "--world", "office", "--cases", "4", "--stored", "4", "--out", &out_s],
        &["stored", "1 to 3"],
    );
    fails(&["experiment", "noise", "--cases", "12", "--out", &out_s], &["experiment building"]);
    assert!(!out.exists(), "a failed experiment wrote {}", out.display());
    // A tour naming a grid that is not there: nothing printed.
    let grids = office_grids(dir.path(), "2");
    let lib = dir.path().join("lib.db");
    let lib_s = lib.to_string_lossy().into_owned();
    let a0 = grids.join("a-000.grid.json").to_string_lossy().into_owned();
    let b0 = grids.join("b-000.grid.json").to_string_lossy().into_owned();
    ok(&["train", "--library", &lib_s, "--place", "a", &a0]);
    ok(&["train", "--library", &lib_s, "--place", "b", &b0]);
    let missing = grids.join("z-009.grid.json").to_string_lossy().into_owned();
    let o = run(&["recognize", "--library", &lib_s, "--tour", &a0, &missing]);
    assert!(!o.status.success() && o.stdout.is_empty(), "{}", String::from_utf8_lossy(&o.stdout));
    assert!(stderr(&o).contains("z-009.grid.json"), "{}", stderr(&o));
    fails(
        &["recognize", "--library", &lib_s, "--tour", "--doors-from", "four-rooms", &a0],
        &["names none of the library's places"],
    );
}

#[test]
fn a_tour_is_filtered_with_the_doors_of_its_world() {
    let dir = tempfile::tempdir().unwrap_or_else(|e| panic!("{e}"));
    let grids = office_grids(dir.path(), "4");
    let lib = dir.path().join("lib.db");
    let lib_s = lib.to_string_lossy().into_owned();
    let g = |p: &str, k: usize| grids.join(format!("{p}-{k:03}.grid.json")).to_string_lossy().into_owned();
    for p in ["a", "b", "c", "d", "e", "f"] {
        let stored: Vec<String> = (0..3).map(|k| g(p, k)).collect();
        let mut args = vec!["train", "--library", &lib_s, "--place", p];
        args.extend(stored.iter().map(String::as_str));
        ok(&args);
    }
    let route: Vec<String> = ["a", "e", "b", "e", "c"].iter().map(|p| g(p, 3)).collect();
    let mut args = vec!["recognize", "--library", &lib_s, "--tour", "--doors-from", "office", "--json"];
    args.extend(route.iter().map(String::as_str));
    let o = ok(&args);
    let lines: Vec<serde_json::Value> =
        String::from_utf8_lossy(&o.stdout).lines().map(|l| json(l.as_bytes())).collect();
    assert_eq!(lines.len(), 5);
    for (t, l) in lines.iter().enumerate() {
        assert_eq!(l["step"], t + 1);
        assert_eq!(l["odometry"], true, "simulated grids carry their poses");
        let p = l["probability"].as_f64().unwrap_or(-1.0);
        assert!((0.0..=1.0).contains(&p), "{l}");
    }
    let right =
        lines.iter().zip(["a", "e", "b", "e", "c"]).filter(|(l, p)| l["smoothed"]["place"] == *p).count();
    assert!(right >= 3, "smoothed labels {lines:?}");
}

#[test]
fn a_real_log_aligns_to_its_plan_labels_by_room_and_refuses_the_wrong_building() {
    let dir = tempfile::tempdir().unwrap_or_else(|e| panic!("{e}"));
    let p = |name: &str| dir.path().join(name).to_string_lossy().into_owned();
    let log = shared("data/carmen/intel-corrected.log.gz");
    let plan = shared("data/floorplans/lab_intel.yaml").to_string_lossy().into_owned();
    let wrong = shared("data/floorplans/Freiburg79_scan.yaml").to_string_lossy().into_owned();
    ok(&["import", "carmen", &log.to_string_lossy(), "--out", &p("intel.mcap")]);
    // The shared plans' stated 0.05 m per pixel is not their scale, and lab_intel's image is the
    // log's mirror image: both are searched (a narrow scale range keeps the test short).
    let search = ["--scale-search", "1.1..1.25", "--mirror"];
    let o = ok(&[
        &["align", &p("intel.mcap"), "--world", &plan][..],
        &search,
        &["--out", &p("a.json"), "--picture", &p("a.png")],
    ]
    .concat());
    let out = String::from_utf8_lossy(&o.stdout);
    assert!(out.contains("mirrored") && out.contains("margin"), "{out}");
    let a = json(&read(&dir.path().join("a.json")));
    let t = &a["plan_from_fixed"];
    assert_eq!(t["mirrored"], true, "{a}");
    let scale = t["scale"].as_f64().unwrap_or(0.0);
    assert!((1.14..1.20).contains(&scale), "scale {scale}");
    let turn = t["rotation_deg"].as_f64().unwrap_or(0.0);
    assert!((turn + 88.0).abs() < 3.0, "rotation {turn}");
    assert!(a["search"]["agreement"].as_f64().unwrap_or(0.0) > 0.6, "{a}");
    assert_eq!(png_size(&dir.path().join("a.png")).0 % 2, 0);
    // Every scan in exactly one segment, in order, each segment one room of the plan.
    ok(&["label", &p("intel.mcap"), "--alignment", &p("a.json"), "--out", &p("seg.json")]);
    let s = json(&read(&dir.path().join("seg.json")));
    let segs = s["segments"].as_array().cloned().unwrap_or_else(|| panic!("no segments: {s}"));
    assert!(segs.len() > 25, "{} segments", segs.len());
    let mut next = 0;
    let mut rooms = std::collections::BTreeSet::new();
    for g in &segs {
        assert_eq!(g["first_scan"].as_u64(), Some(next), "{g}");
        next = g["end_scan"].as_u64().unwrap_or(0);
        rooms.insert(g["room"].as_str().unwrap_or("").to_string());
    }
    assert_eq!(next, 910);
    assert!(rooms.len() >= 20 && rooms.iter().all(|r| r.starts_with("room-") || r == "none"), "{rooms:?}");
    // The wrong building: refused with the reason, nothing written.
    fails(
        &[&["align", &p("intel.mcap"), "--world", &wrong][..], &search, &["--out", &p("w.json")]].concat(),
        &["not trusted", "agreement"],
    );
    assert!(!dir.path().join("w.json").exists());
    // The fallback: a transform given by hand is used as it is, and said so.
    let o = ok(&[
        "align",
        &p("intel.mcap"),
        "--world",
        &plan,
        "--transform",
        &p("a.json"),
        "--out",
        &p("g.json"),
    ]);
    assert!(String::from_utf8_lossy(&o.stdout).contains("given by hand"));
    let g = json(&read(&dir.path().join("g.json")));
    assert_eq!(g["source"], "given");
    for k in ["scale", "rotation_deg", "mirrored", "translation_m"] {
        assert_eq!(g["plan_from_fixed"][k], t[k], "{k}");
    }
    write(&dir.path().join("bad.json"), br#"{"version": 1, "plan": "x.yaml", "fixed_frame": "map", "plan_from_fixed": {"scale": -1, "rotation_deg": 0, "translation_m": [0, 0]}}"#);
    fails(
        &["align", &p("intel.mcap"), "--world", &plan, "--transform", &p("bad.json"), "--out", &p("b.json")],
        &["bad.json", "scale"],
    );
    fails(
        &["label", &p("intel.mcap"), "--alignment", &p("missing.json"), "--out", &p("s2.json")],
        &["missing.json"],
    );
    let o = p("o.json");
    let args =
        ["align", &p("intel.mcap"), "--world", &plan, "--transform", &p("a.json"), "--fixed-frame", "odom"];
    fails(&[&args[..], &["--out", &o]].concat(), &["a.json", "frame map", "odom"]);
}
