// One file: every library command end to end on the same simulated office and helpers; split by
// command, each part would simulate and train it again.
//! End-to-end runs of the binary on temporary folders: libraries (train, recognize, inspect, forget,
//! calibrate, discover, tours), damaged and concurrent.

use crate::common::*;
use std::path::Path;
use std::process::Output;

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
    // (Every train kept the open-set calibration current: recognition reads it.)
    let (known, note) = recognize(&g("c", 1), &[]);
    assert!(!note.contains("open-set model"), "{note}");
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
    // Another search than the kept calibration's: fitted now, saying why.
    let (_, note) = recognize(&foreign, &["--window", "40"]);
    assert!(
        note.contains(
            "fitted now on 18 stored grids (the stored one was registered with another metric or search"
        ),
        "{note}"
    );
    // `calibrate` makes it anew from the same grids: the same answer.
    let o = ok(&["calibrate", &lib_s]);
    assert!(stderr(&o).contains("open-set calibration of 18 stored grids"), "{}", stderr(&o));
    let (again, note) = recognize(&foreign, &[]);
    assert!(!note.contains("fitted now"), "{note}");
    assert_eq!(again["p_unknown"], new["p_unknown"], "a calibration made anew is the one kept");
    // A train registers its grid against the 18 sample grids, and it (now a sample) against the 19.
    let o = ok(&["train", "--library", &lib_s, "--place", "a", &g("a", 3)]);
    assert!(
        stderr(&o).contains("open-set calibration updated in")
            && stderr(&o).contains("19 sample grids; 37 registrations, 1 sample grid searched in full"),
        "{}",
        stderr(&o)
    );
    let (_, note) = recognize(&foreign, &[]);
    assert!(!note.contains("open-set model"), "{note}");
    // A stored calibration that does not read (damaged, or values no calibration writes) is fitted
    // again, saying so, not an error.
    let db = rusqlite::Connection::open(&lib).unwrap_or_else(|e| panic!("{e}"));
    db.execute("UPDATE calibrations SET value = replace(value, '\"features\":[0', '\"features\":[1e300') WHERE name = 'open-set'", [])
        .unwrap_or_else(|e| panic!("{e}"));
    drop(db);
    let (doctored, note) = recognize(&foreign, &[]);
    assert!(note.contains("fitted now on 19 stored grids (the stored one does not read"), "{note}");
    assert!(doctored["p_unknown"].as_f64().is_some_and(|p| p > 0.5), "{doctored}");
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
    // Simulated grids carry their start poses: the tour is discovered along its route, and the
    // three rooms are found as three places.
    assert_eq!(lines[6]["along_route"], true, "{}", lines[6]);
    assert_eq!(places, 3, "{lines:?}");
    assert!(stderr(&o).contains("along the route"), "{}", stderr(&o));
    // Without the poses, from the grids alone.
    let alone = dir.path().join("alone.placedb").to_string_lossy().into_owned();
    let mut args: Vec<&str> =
        vec!["discover", "--calibration", &lib_s, "--out", &alone, "--json", "--no-odometry", "--tour"];
    args.extend(tour.iter().map(String::as_str));
    let o = ok(&args);
    let last = String::from_utf8_lossy(&o.stdout)
        .lines()
        .last()
        .map(|l| json(l.as_bytes()))
        .unwrap_or_else(|| panic!("discover printed nothing"));
    assert_eq!(last["along_route"], false, "{last}");
    let inspect = json(&ok(&["inspect", &found_s, "--json"]).stdout);
    assert_eq!(inspect["grids"], 6);
    assert_eq!(inspect["places"].as_array().map(Vec::len), Some(places as usize));
    // Bad tours: one grid, none, an existing output, two cell sizes.
    let out2 = dir.path().join("again.placedb").to_string_lossy().into_owned();
    let refused = |grids: &[&str], words: &[&str]| {
        fails(&[&["discover", "--calibration", &lib_s, "--out", &out2, "--tour"][..], grids].concat(), words)
    };
    refused(&[&tour[0]], &["one grid", "at least two"]);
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
    let coarse_s = coarse_path.to_string_lossy().into_owned();
    refused(&[&tour[0], &coarse_s], &["coarse.grid.json", "cells of 0.2 m", "one cell size"]);
    // A whole tour at another cell size than the calibration library's: named, refused.
    let coarse2 = dir.path().join("coarse2.grid.json");
    write(&coarse2, evgrid::io::to_json(&coarse, &prov));
    refused(
        &[&coarse_s, &coarse2.to_string_lossy()],
        &["coarse.grid.json", "cells of 0.2 m", "calibration library", "0.1 m"],
    );
    // A pose far beyond any route: refused, named.
    let far = dir.path().join("far.grid.json");
    let mut far_prov = prov.clone();
    far_prov.start_in_world = Some(sensorlog::Pose2 { x_m: 1e300, y_m: 0.0, heading_rad: 0.0 });
    write(&far, evgrid::io::to_json(&grid, &far_prov));
    refused(&[&tour[0], &far.to_string_lossy()], &["far.grid.json", "beyond"]);
    // A grid of another world: its pose is in another frame, so the tour falls back to the grids alone
    // and says why.
    let elsewhere = dir.path().join("elsewhere.grid.json");
    let other_prov = sensorlog::Provenance { world: Some("four-rooms".into()), ..prov.clone() };
    write(&elsewhere, evgrid::io::to_json(&grid, &other_prov));
    let o = ok(&[
        "discover",
        "--calibration",
        &lib_s,
        "--out",
        &out2,
        "--json",
        "--tour",
        &tour[0],
        &elsewhere.to_string_lossy(),
    ]);
    let last = String::from_utf8_lossy(&o.stdout)
        .lines()
        .last()
        .map(|l| json(l.as_bytes()))
        .unwrap_or_else(|| panic!("discover printed nothing"));
    assert_eq!(last["along_route"], false, "{last}");
    let why = last["route"].as_str().unwrap_or_else(|| panic!("no route reason in {last}"));
    assert!(why.contains("elsewhere.grid.json") && why.contains("world four-rooms"), "{why}");
    assert!(!Path::new(&dir.path().join("never.placedb")).exists());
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
        let o =
            ok(&["train", "--library", &lib_s, "--place", p, &g0.to_string_lossy(), &g1.to_string_lossy()]);
        // What it did on standard output; standard error only for notes.
        let said = String::from_utf8_lossy(&o.stdout).into_owned();
        assert!(said.contains("office.placedb: ") && said.contains(" grids in "), "{said}");
        assert!(!stderr(&o).contains(" grids in "), "{}", stderr(&o));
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

/// A reader who cannot write the library (another user id: nobody, through `setpriv`; root only) sees
/// every commit: those a killed writer left in the journal, and not a writer's open transaction.
/// (Read immutable, as before, it saw 1 grid of 2 after the killed writer.)
#[cfg(feature = "fault-injection")]
#[test]
fn a_reader_without_write_access_sees_the_commits_of_a_killed_writer() {
    use std::os::unix::fs::PermissionsExt;
    let as_nobody = |args: &[&str]| {
        std::process::Command::new("setpriv")
            .args(["--reuid=65534", "--regid=65534", "--clear-groups", env!("CARGO_BIN_EXE_placelearn")])
            .args(args)
            .output()
    };
    if !nix_is_root() || as_nobody(&["--version"]).map_or(true, |o| !o.status.success()) {
        eprintln!("library: not root or no setpriv, so no second user to read as");
        return;
    }
    let dir = tempfile::tempdir().unwrap_or_else(|e| panic!("{e}"));
    std::fs::set_permissions(dir.path(), std::fs::Permissions::from_mode(0o755))
        .unwrap_or_else(|e| panic!("{e}"));
    let sim = office_grids(dir.path(), "1");
    let lib = dir.path().join("l.placedb");
    let lib_s = lib.to_string_lossy().into_owned();
    ok(&["train", "--library", &lib_s, "--place", "a", &sim.join("a-000.grid.json").to_string_lossy()]);
    let o = bin()
        .env("PLACELEARN_FAULT", "after-commit")
        .args(["train", "--library", &lib_s, "--place", "b", &sim.join("b-000.grid.json").to_string_lossy()])
        .output()
        .unwrap_or_else(|e| panic!("{e}"));
    assert!(!o.status.success(), "the fault hook should have killed the writer");
    let journal = dir.path().join("l.placedb-wal");
    assert!(std::fs::metadata(&journal).is_ok_and(|m| m.len() > 0), "the commit is in the journal");
    for f in ["l.placedb", "l.placedb-wal", "l.placedb-shm"] {
        let p = dir.path().join(f);
        if p.exists() {
            std::fs::set_permissions(&p, std::fs::Permissions::from_mode(0o644))
                .unwrap_or_else(|e| panic!("{e}"));
        }
    }
    let grids = |o: std::process::Output| -> Result<u64, String> {
        if o.status.success() {
            Ok(json(&o.stdout)["grids"].as_u64().unwrap_or(u64::MAX))
        } else {
            Err(stderr(&o))
        }
    };
    let read = || grids(as_nobody(&["inspect", &lib_s, "--json"]).unwrap_or_else(|e| panic!("{e}")));
    // Two grids, or one line saying the journal cannot be read: never one grid.
    match read() {
        Ok(n) => assert_eq!(n, 2, "a reader without write access lost the killed writer's commit"),
        Err(e) => assert!(e.contains("l.placedb-wal") && e.trim_end().lines().count() == 1, "{e}"),
    }
    // A writer's open transaction is not seen; its commit is.
    let holder = rusqlite::Connection::open(&lib).unwrap_or_else(|e| panic!("{e}"));
    holder
        .execute_batch("BEGIN IMMEDIATE; DELETE FROM search_data; DELETE FROM entries;")
        .unwrap_or_else(|e| panic!("{e}"));
    if let Ok(n) = read() {
        assert_eq!(n, 2, "a reader saw a transaction that has not committed");
    }
    holder.execute_batch("ROLLBACK").unwrap_or_else(|e| panic!("{e}"));
    drop(holder);
    ok(&["train", "--library", &lib_s, "--place", "c", &sim.join("c-000.grid.json").to_string_lossy()]);
    assert_eq!(grids(as_nobody(&["inspect", &lib_s, "--json"]).unwrap_or_else(|e| panic!("{e}"))), Ok(3));
    // A new library in a folder this user cannot write: the folder is named as the problem.
    let g = sim.join("a-000.grid.json").to_string_lossy().into_owned();
    let new = dir.path().join("new.placedb").to_string_lossy().into_owned();
    let o = as_nobody(&["train", "--library", &new, "--place", "a", &g]).unwrap_or_else(|e| panic!("{e}"));
    let err = stderr(&o);
    assert!(
        !o.status.success() && err.contains("new.placedb") && err.contains("folder cannot be written"),
        "{err}"
    );
}

/// Whether this process runs as root.
fn nix_is_root() -> bool {
    std::fs::read_to_string("/proc/self/status")
        .is_ok_and(|s| s.lines().any(|l| l.starts_with("Uid:") && l.split_whitespace().nth(1) == Some("0")))
}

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
        // Each probability is that of its posterior's most probable place among the six: at least 1/6.
        for p in [&l["probability"], &l["smoothed"]["probability"], &l["sensing"]["probability"]] {
            let p = p.as_f64().unwrap_or(-1.0);
            assert!((1.0 / 6.0 - 1e-12..=1.0).contains(&p), "{l}");
        }
    }
    let right =
        lines.iter().zip(["a", "e", "b", "e", "c"]).filter(|(l, p)| l["smoothed"]["place"] == *p).count();
    assert!(right >= 3, "smoothed labels {lines:?}");
    // The particle filter on the same route: the place and where the robot stands, from place maps
    // fused at the stored grids' poses; the same seed answers the same.
    let mut args = vec!["recognize", "--library", &lib_s, "--tour", "--filter", "particles", "--json"];
    args.extend(route.iter().map(String::as_str));
    let o = ok(&args);
    assert!(stderr(&o).contains("fused 6 place maps"), "{}", stderr(&o));
    assert_eq!(ok(&args).stdout, o.stdout, "same seed, same answers");
    let lines: Vec<serde_json::Value> =
        String::from_utf8_lossy(&o.stdout).lines().map(|l| json(l.as_bytes())).collect();
    assert_eq!(lines.len(), 5);
    let mut errors_m = Vec::new();
    for ((l, truth), path) in lines.iter().zip(["a", "e", "b", "e", "c"]).zip(&route) {
        assert_eq!(l["filter"], "particles");
        assert_eq!(l["odometry"], true);
        assert!(l["probability"].as_f64().is_some_and(|p| (0.0..=1.0).contains(&p)), "{l}");
        if l["place"] == truth {
            let (_, prov) = grid_file(Path::new(path));
            let at = prov.start_in_world.unwrap_or_else(|| panic!("{path} has no pose"));
            let e = |k: usize| l["position_m"][k].as_f64().unwrap_or(f64::NAN);
            errors_m.push((e(0) - at.x_m).hypot(e(1) - at.y_m));
        }
    }
    assert!(errors_m.len() >= 4, "particle filter places {lines:?}");
    // Sonar: the first step (global registrations alone) may be off by half a metre, the odometry
    // steps after it know better.
    errors_m.sort_by(f64::total_cmp);
    assert!(
        errors_m[errors_m.len() / 2] < 0.25 && errors_m[errors_m.len() - 1] < 1.0,
        "errors {errors_m:?} m"
    );
    fails(&[&args[..], &["--doors-from", "office"]].concat(), &["--doors-from", "the particle filter"]);
    // A stored grid without a pose: no place map can hold it.
    let (grid, mut prov) = grid_file(Path::new(&g("f", 0)));
    prov.start_in_world = None;
    let unplaced = dir.path().join("unplaced.grid.json");
    write(&unplaced, evgrid::io::to_json(&grid, &prov));
    let lib2 = dir.path().join("unplaced.db").to_string_lossy().into_owned();
    ok(&["train", "--library", &lib2, "--place", "a", &g("a", 0)]);
    ok(&["train", "--library", &lib2, "--place", "f", &unplaced.to_string_lossy()]);
    fails(
        &["recognize", "--library", &lib2, "--tour", "--filter", "particles", &route[0], &route[1]],
        &["unplaced.db", "entry 1 (place f) has no pose"],
    );
    // A place whose two grids lie 500 km apart: its map cannot be made, and the message names it.
    let (grid, mut prov) = grid_file(Path::new(&g("f", 0)));
    if let Some(p) = prov.start_in_world.as_mut() {
        p.x_m += 5e5;
    }
    let afar = dir.path().join("afar.grid.json");
    write(&afar, evgrid::io::to_json(&grid, &prov));
    let lib3 = dir.path().join("afar.db").to_string_lossy().into_owned();
    ok(&["train", "--library", &lib3, "--place", "a", &g("a", 0), &g("a", 1)]);
    ok(&["train", "--library", &lib3, "--place", "f", &g("f", 1), &afar.to_string_lossy()]);
    fails(
        &["recognize", "--library", &lib3, "--tour", "--filter", "particles", &route[0], &route[1]],
        &["afar.db", "place map of place = f", "do not fuse into one map"],
    );
    // Route grids are checked before anything is printed: a turned frame, another cell size.
    let (grid, mut prov) = grid_file(Path::new(&route[1]));
    if let Some(p) = prov.start_in_world.as_mut() {
        p.heading_rad = 0.5;
    }
    let turned = dir.path().join("turned.grid.json");
    write(&turned, evgrid::io::to_json(&grid, &prov));
    let turned_s = turned.to_string_lossy().into_owned();
    let particles = ["recognize", "--library", &lib_s, "--tour", "--filter", "particles"];
    let o = run(&[&particles[..], &[&route[0], &turned_s]].concat());
    assert!(!o.status.success() && o.stdout.is_empty(), "{}", stderr(&o));
    assert!(stderr(&o).contains("turned.grid.json: its pose heads 0.5 rad"), "{}", stderr(&o));
    let (grid, prov) = grid_file(Path::new(&route[1]));
    let geometry = evgrid::GridGeometry { cell_size_m: 0.2, ..*grid.geometry() };
    let coarse = evgrid::EvidenceGrid::from_log_odds(geometry, grid.log_odds_cells().to_vec())
        .unwrap_or_else(|e| panic!("{e}"));
    let coarse_path = dir.path().join("coarse.grid.json");
    write(&coarse_path, evgrid::io::to_json(&coarse, &prov));
    let coarse_s = coarse_path.to_string_lossy().into_owned();
    let o = run(&[&particles[..], &[&route[0], &coarse_s]].concat());
    assert!(!o.status.success() && o.stdout.is_empty(), "{}", stderr(&o));
    assert!(
        stderr(&o).contains("coarse.grid.json: cells of 0.2 m, the library's are 0.1 m"),
        "{}",
        stderr(&o)
    );
    // The places filter names the grid too, before it prints anything.
    let o = run(&["recognize", "--library", &lib_s, "--tour", &route[0], &coarse_s]);
    assert!(!o.status.success() && o.stdout.is_empty(), "{}", stderr(&o));
    assert!(stderr(&o).contains("coarse.grid.json: cells of 0.2 m, the library's ("), "{}", stderr(&o));
    // The particle filter's options without it, and counts it cannot honour.
    fails(
        &["recognize", "--library", &lib_s, "--tour", "--filter", "places", "--particles", "100", &route[0]],
        &["--filter particles"],
    );
    fails(
        &[&particles[..], &["--particles", "5", &route[0]]].concat(),
        &["5 particles: must be 10 to 1000000"],
    );
}

#[test]
fn a_tour_against_a_thin_calibration_warns_and_states_no_more_than_it_supports() {
    // One stored grid a place: the held-out matches are few and their scores separate, so the fit runs
    // to its largest inverse temperature and would state p = 1.000 for any answer.
    let dir = tempfile::tempdir().unwrap_or_else(|e| panic!("{e}"));
    let grids = office_grids(dir.path(), "2");
    let lib = dir.path().join("lib.db");
    let lib_s = lib.to_string_lossy().into_owned();
    let g = |p: &str, k: usize| grids.join(format!("{p}-{k:03}.grid.json")).to_string_lossy().into_owned();
    for p in ["a", "b", "c"] {
        ok(&["train", "--library", &lib_s, "--place", p, &g(p, 0)]);
    }
    let route = [g("a", 1), g("b", 1), g("c", 1)];
    let mut args = vec!["recognize", "--library", &lib_s, "--tour", "--json"];
    args.extend(route.iter().map(String::as_str));
    let o = ok(&args);
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(err.contains("warning: the route filter's calibration rests on"), "{err}");
    let n: f64 = err
        .split("rests on ")
        .nth(1)
        .and_then(|t| t.split_whitespace().next())
        .and_then(|t| t.parse().ok())
        .unwrap_or_else(|| panic!("no count in {err}"));
    let cap = (n + 1.0) / (n + 2.0);
    for l in String::from_utf8_lossy(&o.stdout).lines().map(|l| json(l.as_bytes())) {
        for p in [&l["probability"], &l["smoothed"]["probability"], &l["sensing"]["probability"]] {
            assert!(p.as_f64().is_some_and(|p| p <= cap + 1e-12), "cap {cap}: {l}");
        }
    }
}

/// Text from files we did not write reaches the terminal escaped: a path with an escape sequence in
/// an error line, a place name another program wrote into a library.
#[test]
fn untrusted_text_reaches_the_terminal_escaped() {
    let dir = tempfile::tempdir().unwrap_or_else(|e| panic!("{e}"));
    let raw = |o: &Output| stderr(o).contains('\u{1b}') || stderr(o).contains('\u{7}');
    // An OSC title change and a line break in a file name.
    let evil = dir.path().join("\u{1b}]0;owned\u{7}\nerror: fake.mcap");
    let o = run(&["grid", &evil.to_string_lossy(), "--out", &dir.path().join("g.grid").to_string_lossy()]);
    assert!(!o.status.success() && !raw(&o), "{:?}", stderr(&o));
    assert!(
        stderr(&o).contains("\\u{1b}]0;owned\\u{7}\\u{a}error: fake.mcap") && stderr(&o).lines().count() == 1
    );
    // The same name on a log that reads: the success lines name it escaped too.
    let sim = office_grids(dir.path(), "1");
    std::fs::copy(sim.join("a-000.mcap"), &evil).unwrap_or_else(|e| panic!("{e}"));
    let out = dir.path().join("\u{1b}[2Jg.grid");
    let o = run(&["grid", &evil.to_string_lossy(), "--out", &out.to_string_lossy()]);
    assert!(o.status.success() && !raw(&o), "{:?}", stderr(&o));
    assert!(stderr(&o).contains("\\u{1b}[2Jg.grid"), "{}", stderr(&o));
    // A library whose place name holds an escape sequence (written by another program).
    let lib = dir.path().join("lib.placedb");
    let lib_s = lib.to_string_lossy().into_owned();
    let g = sim.join("a-000.grid.json").to_string_lossy().into_owned();
    ok(&["train", "--library", &lib_s, "--place", "a", &g]);
    let db = rusqlite::Connection::open(&lib).unwrap_or_else(|e| panic!("{e}"));
    db.execute("UPDATE places SET name = 'a' || char(27) || '[2J'", []).unwrap_or_else(|e| panic!("{e}"));
    drop(db);
    for args in [vec!["recognize", "--library", &lib_s, &g], vec!["inspect", &lib_s]] {
        let o = run(&args);
        assert!(!o.status.success() && !raw(&o), "{args:?}: {:?}", stderr(&o));
        assert!(
            stderr(&o).contains("place name \"a\\u{1b}[2J\" is not printable"),
            "{args:?}: {}",
            stderr(&o)
        );
    }
}
