//! The bad-input corpus: for every format we read, files that are truncated, bit-flipped, of a wrong
//! version, with wrong sizes, NaN and infinity, negative and absurd dimensions, empty, of the wrong kind,
//! and a gzip bomb; every command that reads the format runs on every one of them and must fail with a
//! one-line message naming the file, without a panic and without leaving an output file behind. The corpus
//! is made from valid files at test time (so it follows the formats as they change), under a temp folder.
//! Also: `train` killed at random moments always leaves a loadable library with the old or the new content.

use rand::{Rng, SeedableRng};
use std::io::Write;
use std::path::{Path, PathBuf};
use std::process::Command;

fn bin() -> Command {
    Command::new(env!("CARGO_BIN_EXE_placelearn"))
}

fn shared(rel: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../../../shared").join(rel)
}

fn read(p: &Path) -> Vec<u8> {
    std::fs::read(p).unwrap_or_else(|e| panic!("{}: {e} (the shared data is required)", p.display()))
}

fn write(p: &Path, bytes: impl AsRef<[u8]>) {
    std::fs::write(p, bytes).unwrap_or_else(|e| panic!("{}: {e}", p.display()));
}

fn run(args: &[String]) -> std::process::Output {
    bin().args(args).output().unwrap_or_else(|e| panic!("{e}"))
}

fn ok(args: &[&str]) {
    let a: Vec<String> = args.iter().map(|s| s.to_string()).collect();
    let o = run(&a);
    assert!(o.status.success(), "{args:?}: {}", String::from_utf8_lossy(&o.stderr));
}

/// Variants of a valid file. Bit flips are only certain to break a checksummed format (a flipped digit in
/// JSON or text can be another valid number), so text formats get them only where `checksummed`.
fn variants(good: &[u8], checksummed: bool) -> Vec<(&'static str, Vec<u8>)> {
    let n = good.len();
    let mut flipped = good.to_vec();
    flipped[n / 2] ^= 0x5a;
    let mut flipped_head = good.to_vec();
    flipped_head[n.min(12) - 1] ^= 0x01;
    let mut v = vec![
        ("empty", Vec::new()),
        ("truncated-1", good[..n - 1].to_vec()),
        ("truncated-half", good[..n / 2].to_vec()),
        ("truncated-head", good[..n.min(10)].to_vec()),
        ("png", read(&shared("data/floorplans/Freiburg52_scan.png"))),
        ("text", b"hello, this is not the file you are looking for\n".to_vec()),
    ];
    if checksummed {
        v.push(("flipped", flipped));
        v.push(("flipped-head", flipped_head));
    }
    v
}

struct Corpus {
    dir: PathBuf,
    tried: usize,
}

impl Corpus {
    fn write(&self, name: &str, bytes: &[u8]) -> String {
        let p = self.dir.join(name);
        std::fs::write(&p, bytes).unwrap_or_else(|e| panic!("{e}"));
        p.to_string_lossy().into_owned()
    }

    /// Runs `args` (with `{}` replaced by the bad file) and checks the failure.
    fn fails(&mut self, bad: &str, args: &[&str], out: Option<&Path>) {
        let a: Vec<String> =
            args.iter().map(|s| if *s == "{}" { bad.to_string() } else { s.to_string() }).collect();
        let o = run(&a);
        let err = String::from_utf8_lossy(&o.stderr);
        let name = Path::new(bad)
            .file_name()
            .map(|n| n.to_string_lossy().into_owned())
            .unwrap_or_else(|| panic!("{bad}: no file name"));
        assert!(!o.status.success(), "{a:?} succeeded on {name}");
        assert!(!err.contains("panicked"), "{a:?} panicked: {err}");
        assert!(err.starts_with("error: ") && err.trim_end().lines().count() == 1, "{a:?}: {err}");
        assert!(err.contains(&name), "{a:?}: message does not name {name}: {err}");
        if let Some(p) = out {
            assert!(!p.exists(), "{a:?} left {}", p.display());
        }
        self.tried += 1;
    }
}

#[test]
fn every_command_on_every_bad_file() {
    let tmp = tempfile::tempdir().unwrap_or_else(|e| panic!("{e}"));
    let mut c = Corpus { dir: tmp.path().join("corpus"), tried: 0 };
    std::fs::create_dir_all(&c.dir).unwrap_or_else(|e| panic!("{e}"));
    let work = tmp.path().join("work");
    ok(&[
        "simulate",
        "--world",
        "office",
        "--places",
        "a,b",
        "--cases",
        "1",
        "--out",
        &work.to_string_lossy(),
    ]);
    let good_grid = read(&work.join("a-000.grid.json"));
    let good_log = read(&work.join("a-000.mcap"));
    let lib = tmp.path().join("good.placedb");
    let lib_s = lib.to_string_lossy().into_owned();
    ok(&["train", "--library", &lib_s, "--place", "a", &work.join("a-000.grid.json").to_string_lossy()]);
    let good_lib = read(&lib);
    let out = tmp.path().join("out.file");
    let out_s = out.to_string_lossy().into_owned();
    let out_yaml = tmp.path().join("out.yaml");
    let out_yaml_s = out_yaml.to_string_lossy().into_owned();
    let g = work.join("b-000.grid.json").to_string_lossy().into_owned();

    // Grid files (JSON and binary).
    let text = String::from_utf8_lossy(&good_grid).into_owned();
    let mut grids: Vec<(String, Vec<u8>)> =
        variants(&good_grid, false).into_iter().map(|(n, b)| (format!("grid-{n}.grid.json"), b)).collect();
    let edits = [
        ("nan", "\"probabilities\":[", "\"probabilities\":[NaN,"),
        ("inf", "\"probabilities\":[", "\"probabilities\":[1e999,"),
        ("above-one", "\"probabilities\":[", "\"probabilities\":[1.5,"),
        ("negative-p", "\"probabilities\":[", "\"probabilities\":[-0.1,"),
        ("negative-rows", "\"rows\":", "\"rows\":-"),
        ("huge-rows", "\"rows\":", "\"rows\":99999999"),
        ("zero-cols", "\"cols\":", "\"cols\":0,\"x\":"),
        ("future", "\"version\":1", "\"version\":2"),
        ("other-format", "placelearn-grid", "placelearn-gird"),
        ("nan-cell-size", "\"cell_size_m\":0.1", "\"cell_size_m\":-0.1"),
    ];
    for (n, from, to) in edits {
        grids.push((format!("grid-{n}.grid.json"), text.replacen(from, to, 1).into_bytes()));
    }
    let (grid, _) = evgrid::io::from_bytes(&good_grid).unwrap_or_else(|e| panic!("{e}"));
    let bin_grid = evgrid::io::to_binary(&grid);
    for (n, b) in variants(&bin_grid, true) {
        if n != "empty" && n != "png" && n != "text" {
            grids.push((format!("grid-{n}.grid"), b));
        }
    }
    let mut huge = bin_grid.clone();
    huge[12..16].copy_from_slice(&u32::MAX.to_le_bytes());
    grids.push(("grid-huge-dims.grid".into(), huge));
    for (name, bytes) in &grids {
        let bad = c.write(name, bytes);
        c.fails(&bad, &["render", "grid", "{}", "--out", &out_s], Some(&out));
        c.fails(&bad, &["export", "{}", "--format", "mcap", "--out", &out_s], Some(&out));
        c.fails(&bad, &["export", "{}", "--format", "ros-map", "--out", &out_yaml_s], Some(&out_yaml));
        c.fails(&bad, &["match", "{}", &g], None);
        c.fails(&bad, &["match", &g, "{}"], None);
        c.fails(&bad, &["recognize", "--library", &lib_s, "{}"], None);
        c.fails(&bad, &["train", "--library", &lib_s, "--place", "z", "{}"], None);
        assert_eq!(read(&lib), good_lib, "library changed by a bad grid");
    }

    // Libraries. Version-1 files (written by placelib, as before the database): every variant, read by
    // recognize and inspect, refused by the writers (a good one with the command that converts it).
    let (grid_a, _) =
        evgrid::io::from_bytes(&read(&work.join("a-000.grid.json"))).unwrap_or_else(|e| panic!("{e}"));
    let mut v1 = placelib::PlaceLibrary::new();
    v1.insert("a", grid_a.clone(), sensorlog::Provenance::new()).unwrap_or_else(|e| panic!("{e}"));
    let v1_lib = v1.to_bytes();
    let mut libs: Vec<(String, Vec<u8>)> =
        variants(&v1_lib, true).into_iter().map(|(n, b)| (format!("lib-{n}.placelib"), b)).collect();
    let mut future = v1_lib.clone();
    future[8..12].copy_from_slice(&7u32.to_le_bytes());
    libs.push(("lib-future.placelib".into(), future));
    let mut count = v1_lib.clone();
    count[24..28].copy_from_slice(&u32::MAX.to_le_bytes());
    libs.push(("lib-absurd-count.placelib".into(), count));
    // Databases: cut at a page boundary or in half, a flipped bit in a stored grid (SQLite keeps no page
    // checksums; our per-row CRC finds it), the header damaged. (A database cut by a byte or a few
    // is not in the corpus: SQLite reads a short last page as zeros, so one whose cut-off bytes were
    // zeros reads back whole.)
    let page = 4096;
    let grid_at =
        good_lib.windows(16).position(|w| w == &bin_grid[bin_grid.len() / 2..bin_grid.len() / 2 + 16]);
    let grid_at = grid_at.unwrap_or_else(|| panic!("the stored grid's bytes are not in the database"));
    let mut flipped_grid = good_lib.clone();
    flipped_grid[grid_at] ^= 0x10;
    // The grid's LPS crop, which the default search reads instead of the grid.
    let crop = placelib::PreparedGrid::new(grid_a.clone())
        .lps_crop(placelib::Metric::LPS)
        .unwrap_or_else(|e| panic!("{e}"))
        .to_bytes();
    let crop_at = good_lib.windows(crop.len().min(64)).position(|w| w == &crop[..crop.len().min(64)]);
    let crop_at = crop_at.unwrap_or_else(|| panic!("the stored grid's crop is not in the database"));
    let mut flipped_crop = good_lib.clone();
    flipped_crop[crop_at + crop.len().min(64) - 1] ^= 0x10;
    let mut flipped_header = good_lib.clone();
    flipped_header[0] ^= 0x01;
    for (n, b) in [
        ("db-truncated-page", good_lib[..good_lib.len() - page].to_vec()),
        ("db-truncated-half", good_lib[..good_lib.len() / 2 / page * page].to_vec()),
        ("db-flipped-grid", flipped_grid),
        ("db-flipped-crop", flipped_crop),
        ("db-flipped-header", flipped_header),
        ("db-header-only", good_lib[..100].to_vec()),
    ] {
        libs.push((format!("{n}.placedb"), b));
    }
    for (name, bytes) in &libs {
        let bad = c.write(name, bytes);
        // inspect reads no grid, so a damaged grid is recognize's to find: under the default LPS it reads
        // the grid's crop, under MB the grid.
        if !name.contains("flipped-grid") && !name.contains("flipped-crop") {
            c.fails(&bad, &["inspect", "{}"], None);
        }
        if name.contains("flipped-grid") {
            c.fails(&bad, &["recognize", "--library", "{}", "--metric", "mb", &g], None);
        } else {
            c.fails(&bad, &["recognize", "--library", "{}", &g], None);
        }
        if name.ends_with(".placelib") || name.contains("header") {
            c.fails(&bad, &["train", "--library", "{}", "--place", "z", &g], None);
            c.fails(&bad, &["forget", "--library", "{}", "--place", "a"], None);
        }
        assert_eq!(&read(Path::new(&bad)), bytes, "{name} was changed");
    }

    // Sensor logs. A log cut off after its first chunk is read up to the cut, with a warning naming the
    // file (as `mcap recover` would); `--strict` refuses it.
    for (n, b) in variants(&good_log, true) {
        let bad = c.write(&format!("log-{n}.mcap"), &b);
        if n == "truncated-1" || n == "truncated-half" {
            // Read up to the cut with a warning, or (nothing complete before it) refused saying so.
            let o = run(&["grid".into(), bad.clone(), "--out".into(), out_s.clone()]);
            let err = String::from_utf8_lossy(&o.stderr);
            if o.status.success() {
                assert!(err.contains(&format!("warning: {bad} is truncated")), "{n}: {err}");
                std::fs::remove_file(&out).unwrap_or_else(|e| panic!("{e}"));
            } else {
                assert!(err.contains("truncated") && err.trim_end().lines().count() == 1, "{n}: {err}");
                assert!(!out.exists(), "{n}: refused but wrote {}", out.display());
            }
            c.fails(&bad, &["grid", "{}", "--strict", "--out", &out_s], Some(&out));
        } else {
            c.fails(&bad, &["grid", "{}", "--out", &out_s], Some(&out));
        }
    }

    // Map worlds: YAML and images.
    let yaml = "image: plan.png\nresolution: 0.05\norigin: [0.0, 0.0, 0.0]\nnegate: 0\noccupied_thresh: 0.65\nfree_thresh: 0.196\n";
    let plan = read(&shared("data/floorplans/Freiburg52_scan.png"));
    let labels = read(&shared("data/floorplans/lab_intel_gt_segmentation.png"));
    // (name, YAML text, files beside it)
    type MapCase<'a> = (String, String, Vec<(&'a str, Vec<u8>)>);
    let mut maps: Vec<MapCase> = Vec::new();
    for (n, y) in [
        ("map-bad-resolution", yaml.replace("0.05", "-1")),
        ("map-nan-origin", yaml.replace("[0.0, 0.0, 0.0]", "[nan, 0.0, 0.0]")),
        ("map-short-origin", yaml.replace("[0.0, 0.0, 0.0]", "[0.0, 0.0]")),
        ("map-no-image", yaml.replace("image: plan.png\n", "")),
        ("map-garbage", "{{{ not yaml at all".to_string()),
        ("map-thresholds", yaml.replace("0.65", "0.1")),
        ("map-missing-image", yaml.replace("plan.png", "nowhere.png")),
    ] {
        maps.push((n.into(), y, vec![("plan.png", plan.clone())]));
    }
    for (n, img) in variants(&plan, true) {
        // A PNG missing only the last byte of its end chunk still holds every pixel: not bad input.
        if n != "png" && n != "truncated-1" {
            maps.push((format!("map-image-{n}"), yaml.to_string(), vec![("plan.png", img)]));
        }
    }
    maps.push((
        "map-pgm-truncated".into(),
        yaml.replace("plan.png", "plan.pgm"),
        vec![("plan.pgm", b"P5\n100 100\n255\n\x00\x01".to_vec())],
    ));
    maps.push((
        "map-pgm-huge".into(),
        yaml.replace("plan.png", "plan.pgm"),
        vec![("plan.pgm", b"P5\n99999999 99999999\n255\n".to_vec())],
    ));
    maps.push((
        "map-labels-size".into(),
        yaml.to_string(),
        vec![("plan.png", plan.clone()), ("plan_gt_segmentation.png", labels.clone())],
    ));
    for (name, y, files) in &maps {
        let d = c.dir.join(name);
        std::fs::create_dir_all(&d).unwrap_or_else(|e| panic!("{e}"));
        for (f, b) in files {
            write(&d.join(f), b);
        }
        let yp = d.join(format!("{name}.yaml"));
        write(&yp, y);
        let bad = yp.to_string_lossy().into_owned();
        let sim_out = tmp.path().join("sim-out");
        // The message names the YAML or the image it points at; check the YAML's own folder name appears.
        let a: Vec<String> =
            ["simulate", "--world", &bad, "--cases", "1", "--out", &sim_out.to_string_lossy()]
                .iter()
                .map(|s| s.to_string())
                .collect();
        let o = run(&a);
        let err = String::from_utf8_lossy(&o.stderr);
        assert!(
            !o.status.success() && !err.contains("panicked") && err.contains(name.as_str()),
            "{name}: {err}"
        );
        assert!(!sim_out.exists());
        for cmd in [vec!["worlds", "--world", &bad], vec!["render", "plan", "--world", &bad, "--out", &out_s]]
        {
            let a: Vec<String> = cmd.iter().map(|s| s.to_string()).collect();
            let o = run(&a);
            let err = String::from_utf8_lossy(&o.stderr);
            assert!(
                !o.status.success() && !err.contains("panicked") && err.contains(name.as_str()),
                "{name}: {err}"
            );
            c.tried += 1;
        }
        assert!(!out.exists());
        c.tried += 1;
    }

    // CARMEN logs, including a gzip bomb (300 MB of zeros, past the 256 MiB limit).
    let good_carmen =
        b"ODOM 0 0 0 0 0 0 0.5 h 0.5\nFLASER 3 1.0 2.0 3.0 1.5 -2.0 0.25 1.5 -2.0 0.25 1.0 h 1.0\n".to_vec();
    let mut carmens: Vec<(String, Vec<u8>)> = variants(&good_carmen, false)
        .into_iter()
        .filter(|(n, _)| *n != "truncated-1")
        .map(|(n, b)| (format!("carmen-{n}.log"), b))
        .collect();
    carmens.push(("carmen-nan.log".into(), b"FLASER 2 nan 1.0 0 0 0 0 0 0 1.0 h 1\n".to_vec()));
    carmens.push(("carmen-count.log".into(), b"FLASER 99999999999 1.0\n".to_vec()));
    carmens.push(("carmen-negative.log".into(), b"FLASER 2 -1.0 1.0 0 0 0 0 0 0 1.0 h 1\n".to_vec()));
    let gz = read(&shared("data/carmen/intel-corrected.log.gz"));
    carmens.push(("carmen-cut.log.gz".into(), gz[..gz.len() / 2].to_vec()));
    let mut enc = flate2::write::GzEncoder::new(Vec::new(), flate2::Compression::fast());
    let zeros = vec![b' '; 1 << 20];
    for _ in 0..300 {
        enc.write_all(&zeros).unwrap_or_else(|e| panic!("{e}"));
    }
    carmens.push(("carmen-bomb.log.gz".into(), enc.finish().unwrap_or_else(|e| panic!("{e}"))));
    for (name, bytes) in &carmens {
        let bad = c.write(name, bytes);
        c.fails(&bad, &["import", "carmen", "{}", "--out", &out_s], Some(&out));
    }
    assert!(c.tried > 250, "only {} bad inputs tried", c.tried);
    eprintln!("bad inputs tried: {}", c.tried);
    let leftovers: Vec<String> = std::fs::read_dir(tmp.path())
        .unwrap_or_else(|e| panic!("{e}"))
        .map(|e| e.map(|e| e.file_name().to_string_lossy().into_owned()).unwrap_or_else(|e| panic!("{e}")))
        .filter(|n| n.ends_with(".tmp"))
        .collect();
    assert!(leftovers.is_empty(), "{leftovers:?}");
}

#[test]
fn train_killed_at_random_moments_leaves_the_old_or_the_new_library() {
    let tmp = tempfile::tempdir().unwrap_or_else(|e| panic!("{e}"));
    let sim = tmp.path().join("sim");
    ok(&["simulate", "--world", "office", "--cases", "4", "--out", &sim.to_string_lossy()]);
    let lib = tmp.path().join("l.placedb");
    let lib_s = lib.to_string_lossy().into_owned();
    ok(&["train", "--library", &lib_s, "--place", "a", &sim.join("a-000.grid.json").to_string_lossy()]);
    let count = || -> u64 {
        let o = bin().args(["inspect", &lib_s, "--json"]).output().unwrap_or_else(|e| panic!("{e}"));
        assert!(o.status.success(), "library does not load: {}", String::from_utf8_lossy(&o.stderr));
        let v: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap_or_else(|e| panic!("{e}"));
        v["grids"].as_u64().unwrap_or(u64::MAX)
    };
    let places = ["a", "b", "c", "d", "e", "f"];
    // SIGKILL after a delay spread over a run's whole length (most runs take 10-40 ms here): wherever
    // it lands, the library holds the old or the new grids. Whether a given run is killed depends on the
    // machine's speed, so the crash points themselves are also hit deterministically in tests/cli.rs
    // (a_write_interrupted_at_each_crash_point_...); this test asserts only what holds at every moment.
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(0x5eed);
    let (mut killed, mut finished) = (0, 0);
    for i in 0..24 {
        let before = count();
        let p = places[i % 6];
        let mut child = bin()
            .args(["train", "--library", &lib_s, "--place", p])
            .args((0..4).map(|k| sim.join(format!("{p}-{k:03}.grid.json"))))
            .stdout(std::process::Stdio::null())
            .stderr(std::process::Stdio::null())
            .spawn()
            .unwrap_or_else(|e| panic!("{e}"));
        std::thread::sleep(std::time::Duration::from_micros(rng.random_range(0..60_000)));
        // A child that has already exited cannot be killed: that run finished.
        child.kill().ok(); // SIGKILL
        let status = child.wait().unwrap_or_else(|e| panic!("{e}"));
        if status.success() {
            finished += 1;
        } else {
            killed += 1;
        }
        let after = count();
        assert!(after == before || after == before + 4, "run {i}: {before} grids became {after}");
        if status.success() {
            assert_eq!(after, before + 4, "run {i} finished but lost its grids");
        }
    }
    eprintln!("train runs killed: {killed}, finished: {finished}");
}
