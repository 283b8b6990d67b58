//! End-to-end runs of the binary on temporary folders: worlds, simulation, logs, grids and pictures.

use crate::common::*;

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
    // A reader that went away (`placelearn worlds | head -0`): a quiet stop, as grep's, no error line.
    let (reader, writer) = std::io::pipe().unwrap_or_else(|e| panic!("{e}"));
    drop(reader);
    let o = bin().arg("worlds").stdout(writer).output().unwrap_or_else(|e| panic!("{e}"));
    assert_eq!(o.status.code(), Some(141), "{}", stderr(&o));
    assert!(o.stderr.is_empty(), "{}", stderr(&o));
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
    // NaN and infinity are refused wherever a number is asked for (a NaN threshold would compare false
    // with everything and turn a check off).
    for (option, value) in [("--min-walls", "nan"), ("--max-residual", "inf"), ("--stay", "NaN")] {
        let args = ["align", "x.mcap", "--world", "office", option, value, "--out", "a.json"];
        let args = if option == "--stay" {
            vec!["recognize", "--library", "l.db", "--tour", "--stay", value, "g"]
        } else {
            args.to_vec()
        };
        let o = run(&args);
        assert_eq!(o.status.code(), Some(2), "{args:?}: {}", stderr(&o));
        assert!(stderr(&o).contains("not a finite number"), "{args:?}: {}", stderr(&o));
    }
    // A missing argument is named on the one line.
    let o = run(&["train", "--library", "l.db"]);
    assert_eq!(o.status.code(), Some(2));
    assert!(stderr(&o).contains("not provided: --place <PLACE>, <GRIDS>..."), "{}", stderr(&o));
    assert_eq!(stderr(&o).trim_end().lines().count(), 1, "{}", stderr(&o));
    // The read limits come from the environment: a limit is used, a value that is no number refused.
    let plan = ["render", "plan", "--world", &yaml.to_string_lossy(), "--out", &png.to_string_lossy()];
    let o = bin().env("PLACELEARN_MAX_PIXELS", "1000").args(plan).output().unwrap_or_else(|e| panic!("{e}"));
    assert!(!o.status.success() && stderr(&o).contains("over the limit of 1000"), "{}", stderr(&o));
    for (var, value) in [("PLACELEARN_MAX_INPUT_MB", "lots"), ("PLACELEARN_MAX_PIXELS", "0")] {
        let o = bin().env(var, value).args(plan).output().unwrap_or_else(|e| panic!("{e}"));
        let err = stderr(&o);
        assert!(
            !o.status.success() && err.contains(&format!("{var}={value} is not a positive whole number")),
            "{err}"
        );
    }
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
