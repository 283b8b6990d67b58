//! End-to-end runs of the binary on temporary folders: the experiments (the suite's one quick sweep of
//! `experiment all`, the building experiment, a real log on its plan).

use crate::common::*;

/// The one quick sweep of the suite (`experiment all --quick`, every section, the Intel real log too),
/// shared by three checks: the report has every section, file and picture it shows; the same sweep in
/// three parallel shards, merged, gives every file byte for byte; and since the full sweep runs on two
/// threads and the shards on one each, that equality is also the thread-count determinism of every
/// section.
#[test]
fn one_quick_sweep_reports_shards_and_repeats_on_two_threads_or_one() {
    let dir = tempfile::tempdir().unwrap_or_else(|e| panic!("{e}"));
    let full = dir.path().join("full");
    let parts = dir.path().join("parts");
    let plans = shared("data/floorplans");
    let plans = plans.to_string_lossy();
    let logs = shared("data/carmen");
    let logs = logs.to_string_lossy();
    let sweep = ["experiment", "all", "--quick", "--plans", &plans, "--logs", &logs];
    let o = bin()
        .env("RAYON_NUM_THREADS", "2")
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

    // The same sweep in three shards on one thread each, merged.
    let shards: Vec<_> = (0..3)
        .map(|i| {
            bin()
                .env("RAYON_NUM_THREADS", "1")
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
    // A partial whose scores were altered (one score's bits changed: a moved accuracy), or whose score is
    // NaN with the digest made to match: refused, naming the file.
    let text = String::from_utf8(read(std::path::Path::new(&p(1)))).unwrap_or_else(|e| panic!("{e}"));
    let mut v: serde_json::Value = serde_json::from_str(&text).unwrap_or_else(|e| panic!("{e}"));
    let current = v["version"].as_u64().unwrap_or_else(|| panic!("no version in {}", p(1)));
    assert_eq!(current, 4, "docs/formats.md says version 4");
    let scores =
        v["matrices"][0]["scores"].as_str().unwrap_or_else(|| panic!("no scores in {}", p(1))).to_string();
    let altered = dir.path().join("altered");
    std::fs::create_dir_all(&altered).unwrap_or_else(|e| panic!("{e}"));
    let nudged = format!("{:016x}", 0.150f64.to_bits()) + &scores[16..];
    v["matrices"][0]["scores"] = serde_json::Value::String(nudged);
    let a = altered.join("partial-1-of-3.json");
    write(&a, serde_json::to_string(&v).unwrap_or_else(|e| panic!("{e}")));
    fails(
        &["experiment", "merge", &p(0), &a.to_string_lossy(), &p(2), "--out", &out_s],
        &["partial-1-of-3.json", "does not match its digest"],
    );
    // Set back to an older version (2: before the place maps; 3: before the grid extents): refused.
    for old in [2, 3] {
        v["version"] = serde_json::json!(old);
        write(&a, serde_json::to_string(&v).unwrap_or_else(|e| panic!("{e}")));
        fails(
            &["experiment", "merge", &p(0), &a.to_string_lossy(), &p(2), "--out", &out_s],
            &["partial-1-of-3.json", &format!("version {old} is from an older build")],
        );
    }
    // A NaN score with the digest made to match (docs/formats.md's canonical JSON): the value itself.
    let nan = format!("{:016x}", f64::NAN.to_bits()) + &scores[16..];
    v["matrices"][0]["scores"] = serde_json::Value::String(nan);
    v["version"] = serde_json::json!(current);
    let fields = [
        "format",
        "version",
        "experiment",
        "seed",
        "runs",
        "quick",
        "shard",
        "planned",
        "matrices",
        "building",
    ];
    let redigest = |v: &mut serde_json::Value| {
        let content: Vec<serde_json::Value> = fields.iter().map(|k| v[*k].clone()).collect();
        let canonical = serde_json::to_vec(&content).unwrap_or_else(|e| panic!("{e}"));
        v["digest"] = serde_json::Value::String(format!("{:08x}", crc32fast::hash(&canonical)));
    };
    redigest(&mut v);
    write(&a, serde_json::to_string(&v).unwrap_or_else(|e| panic!("{e}")));
    fails(
        &["experiment", "merge", &p(0), &a.to_string_lossy(), &p(2), "--out", &out_s],
        &["partial-1-of-3.json", "score 0 is NaN"],
    );
    // The building conditions' place maps travel in the partials: one with a NaN similarity (digest made
    // to match) is refused, as a NaN score is.
    let (shard, mut w) = (0..3)
        .map(|i| (i, json(&read(std::path::Path::new(&p(i))))))
        .find(|(_, w)| w["matrices"].as_array().into_iter().flatten().any(|m| m.get("place_maps").is_some()))
        .unwrap_or_else(|| panic!("no partial carries a building condition's place maps"));
    let at = w["matrices"]
        .as_array()
        .and_then(|ms| ms.iter().position(|m| m.get("place_maps").is_some()))
        .unwrap_or_else(|| panic!("no place maps in {}", p(shard)));
    let sims = w["matrices"][at]["place_maps"]["similarities"]
        .as_str()
        .unwrap_or_else(|| panic!("place maps without similarities in {}", p(shard)))
        .to_string();
    assert!(sims.len() >= 16, "no similarities in {}", p(shard));
    w["matrices"][at]["place_maps"]["similarities"] =
        serde_json::Value::String(format!("{:016x}", f64::NAN.to_bits()) + &sims[16..]);
    redigest(&mut w);
    let b = altered.join(format!("partial-{shard}-of-3.json"));
    write(&b, serde_json::to_string(&w).unwrap_or_else(|e| panic!("{e}")));
    let mut args: Vec<String> =
        (0..3).map(|i| if i == shard { b.to_string_lossy().into_owned() } else { p(i) }).collect();
    args.splice(0..0, ["experiment".to_string(), "merge".to_string()]);
    args.extend(["--out".to_string(), out_s.clone()]);
    let args: Vec<&str> = args.iter().map(String::as_str).collect();
    fails(&args, &[&format!("partial-{shard}-of-3.json"), "place-map offset or similarity is not finite"]);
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
        assert_eq!(methods, Some(9), "{}", r["tours"]);
        for m in r["tours"]["methods"].as_array().into_iter().flatten() {
            assert_eq!(m["per_step"].as_array().map(Vec::len), Some(5));
            // The stated ECE is the one of its own reliability bins: sum over bins of count / n times
            // |accuracy - confidence|, and the bins hold every step of every tour.
            let ece = m["ece"].as_f64().unwrap_or(f64::NAN);
            let bins =
                m["reliability"].as_array().cloned().unwrap_or_else(|| panic!("no reliability bins: {m}"));
            let count = |b: &serde_json::Value| b["count"].as_f64().unwrap_or(0.0);
            let n: f64 = bins.iter().map(count).sum();
            assert_eq!(n, 20.0 * 5.0, "20 tours of 5 steps: {m}");
            let by_hand: f64 = bins
                .iter()
                .filter(|b| count(b) > 0.0)
                .map(|b| {
                    let gap = b["accuracy"].as_f64().unwrap_or(f64::NAN)
                        - b["confidence"].as_f64().unwrap_or(f64::NAN);
                    count(b) / n * gap.abs()
                })
                .sum();
            assert!((ece - by_hand).abs() < 1e-9, "ECE {ece} against {by_hand} from the bins: {m}");
        }
        let top1 = r["loo_top1"].as_f64().unwrap_or(-1.0);
        assert!(top1 > 1.0 / places as f64, "leave-one-out top-1 {top1} is no better than chance");
        // The test cases against place maps of the stored ones: every test case counted, answers
        // better than chance (a map that dropped its grids or a wrong frame would not be).
        let sensing = &r["sensing"];
        assert_eq!(sensing["tests"].as_u64(), Some(places as u64), "one test case a room: {sensing}");
        for rule in ["best_match", "averaging", "place_maps", "place_maps_footprint"] {
            let a = sensing[rule]["accuracy"].as_f64().unwrap_or(-1.0);
            assert!((0.0..=1.0).contains(&a), "{rule}: {sensing}");
        }
        let maps = sensing["place_maps_footprint"]["accuracy"].as_f64().unwrap_or(-1.0);
        assert!(maps > 1.0 / places as f64, "place maps {maps} no better than chance: {sensing}");
        let report = String::from_utf8(read(&out.join("REPORT.md"))).unwrap_or_else(|e| panic!("{e}"));
        assert!(report.contains("| odometry-aided filter |"), "{report}");
        assert!(report.contains("| place maps, similarity on the query's footprint |"), "{report}");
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
    assert!(a["scores"]["walls"].as_f64().unwrap_or(0.0) > 0.5, "{a}");
    assert!(a["scores"]["plan_walls"].as_f64().unwrap_or(0.0) > 0.72, "{a}");
    assert_eq!(a["log_scans"], 910, "{a}");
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
        &["not trusted", "walls", "free"],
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
    // A given transform is scored and trusted as a searched one: the same scores.
    let out = String::from_utf8_lossy(&o.stdout);
    assert!(out.contains("given, not searched") && out.contains("walls") && out.contains("margin"), "{out}");
    let g = json(&read(&dir.path().join("g.json")));
    assert_eq!(g["source"], "given");
    for k in ["walls", "plan_walls", "free", "residual_cells"] {
        let (x, y) = (g["scores"][k].as_f64().unwrap_or(-1.0), a["scores"][k].as_f64().unwrap_or(-2.0));
        assert!((x - y).abs() < 0.01, "{k}: given {x}, searched {y}");
    }
    // A guess a few degrees and a metre off comes back to the searched transform.
    let guess = format!(
        "{},{},{},{},mirrored",
        t["translation_m"][0].as_f64().unwrap_or(0.0) + 1.0,
        t["translation_m"][1].as_f64().unwrap_or(0.0) - 0.5,
        turn + 4.0,
        scale
    );
    ok(&["align", &p("intel.mcap"), "--world", &plan, "--guess", &guess, "--out", &p("q.json")]);
    let q = json(&read(&dir.path().join("q.json")));
    assert_eq!(q["source"], "guess");
    let dt = (q["plan_from_fixed"]["rotation_deg"].as_f64().unwrap_or(0.0) - turn).abs();
    assert!(dt < 1.0, "{q}");
    fails(
        &["align", &p("intel.mcap"), "--world", &plan, "--guess", "-500,3,0", "--out", &p("q2.json")],
        &["outside the plan"],
    );
    assert!(!dir.path().join("q2.json").exists());
    // label refuses an alignment made for another log.
    let mut other = a.clone();
    other["log_first_stamp_ns"] = serde_json::json!(12345);
    write(&dir.path().join("other.json"), other.to_string().as_bytes());
    fails(
        &["label", &p("intel.mcap"), "--alignment", &p("other.json"), "--out", &p("s3.json")],
        &["other.json", "made for log", "12345"],
    );
    assert!(!dir.path().join("s3.json").exists());
    assert_eq!(g["plan_from_fixed"]["mirrored"], t["mirrored"]);
    let (gt, tt) = (&g["plan_from_fixed"], t);
    let close = |a: &serde_json::Value, b: &serde_json::Value| {
        (a.as_f64().unwrap_or(0.0) - b.as_f64().unwrap_or(1.0)).abs() < 1e-9
    };
    assert!(
        close(&gt["scale"], &tt["scale"]) && close(&gt["rotation_deg"], &tt["rotation_deg"]),
        "{gt} {tt}"
    );
    assert!((0..2).all(|i| close(&gt["translation_m"][i], &tt["translation_m"][i])), "{gt} {tt}");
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
