// One file: every test here builds the same in-memory and database libraries and compares them.
//! The database library against the in-memory one: the same answers (pruned and full), a version-1
//! file imported whole, ids never reused, and every refusal with its own error.

use evgrid::{build_grid, EvidenceGrid, GridConfig, GridGeometry};
use placelib::{Metric, PlaceLibrary, RecognizeConfig, Rule};
use placestore::{OpenOptions, Store, StoreError};
use proptest::prelude::*;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use sensorlog::Provenance;
use sonar_sim::{office, simulate_case, SimConfig};
use std::time::Duration;

fn random_grid(x: &mut ChaCha8Rng, max_side: usize) -> EvidenceGrid {
    let (rows, cols) = (x.random_range(1..=max_side), x.random_range(1..=max_side));
    let p: Vec<f64> = (0..rows * cols).map(|_| [0.1, 0.5, 0.9, 0.3, 0.75][x.random_range(0..5)]).collect();
    let g = GridGeometry { rows, cols, cell_size_m: 0.1, origin_m: [0.0, 0.0] };
    EvidenceGrid::from_probabilities(g, &p).unwrap_or_else(|e| panic!("{e}"))
}

fn fail<T>(r: Result<T, StoreError>) -> StoreError {
    match r {
        Ok(_) => panic!("expected an error"),
        Err(e) => e,
    }
}

/// The same grids in memory and in a database.
fn both(grids: Vec<(String, EvidenceGrid)>, dir: &std::path::Path) -> (PlaceLibrary, Store) {
    let mut lib = PlaceLibrary::new();
    for (p, g) in &grids {
        lib.insert(p, g.clone(), Provenance::new()).unwrap_or_else(|e| panic!("{e}"));
    }
    let path = dir.join("lib.placedb");
    let mut store = Store::open_or_create(&path, OpenOptions::default()).unwrap_or_else(|e| panic!("{e}"));
    store
        .insert(grids.into_iter().map(|(p, g)| (p, g, Provenance::new())).collect())
        .unwrap_or_else(|e| panic!("{e}"));
    (lib, store)
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(40))]

    #[test]
    fn the_store_answers_as_the_library_in_memory(seed in any::<u64>(), n in 1usize..12, mb in any::<bool>(), top in 1usize..4) {
        let mut x = ChaCha8Rng::seed_from_u64(seed);
        let grids: Vec<(String, EvidenceGrid)> =
            (0..n).map(|_| (format!("p{}", x.random_range(0..3)), random_grid(&mut x, 30))).collect();
        let dir = tempfile::tempdir().unwrap_or_else(|e| panic!("{e}"));
        let (lib, store) = both(grids, dir.path());
        let query = random_grid(&mut x, 30);
        let cfg = RecognizeConfig { metric: if mb { Metric::Mb } else { Metric::LPS }, ..RecognizeConfig::default() };
        let snap = store.snapshot().unwrap_or_else(|e| panic!("{e}"));
        prop_assert_eq!(snap.recognize(&query, &cfg).unwrap_or_else(|e| panic!("{e}")), lib.recognize(&query, &cfg).unwrap_or_else(|e| panic!("{e}")));
        // Many queries at once: each gets what it gets alone.
        let queries = vec![query.clone(), random_grid(&mut x, 30), lib.entries()[0].grid().clone()];
        let many = snap.recognize_many(&queries, &cfg).unwrap_or_else(|e| panic!("{e}"));
        for (q, r) in queries.iter().zip(many) {
            prop_assert_eq!(r.ok(), lib.recognize(q, &cfg).ok());
        }
        let avg = RecognizeConfig { rule: Rule::Averaging, ..cfg };
        prop_assert_eq!(snap.recognize(&query, &avg).unwrap_or_else(|e| panic!("{e}")), lib.recognize(&query, &avg).unwrap_or_else(|e| panic!("{e}")));
        prop_assert_eq!(
            snap.recognize_pruned(&query, &cfg, top).unwrap_or_else(|e| panic!("{e}")),
            lib.recognize_pruned(&query, &cfg, top).unwrap_or_else(|e| panic!("{e}"))
        );
    }
}

#[test]
fn a_simulated_library_answers_alike_and_a_version_1_file_imports_whole() {
    let world = office();
    let mut grids = Vec::new();
    for (p, place) in world.places.iter().enumerate() {
        for case in 0..4 {
            let c =
                simulate_case(&world, p, &SimConfig::default(), 5, case).unwrap_or_else(|e| panic!("{e}"));
            grids.push((
                place.name.clone(),
                build_grid(&c.scans, &GridConfig::default()).unwrap_or_else(|e| panic!("{e}")),
            ));
        }
    }
    let queries: Vec<EvidenceGrid> = grids.iter().skip(3).step_by(4).map(|(_, g)| g.clone()).collect();
    let stored: Vec<(String, EvidenceGrid)> =
        grids.into_iter().enumerate().filter(|(i, _)| i % 4 != 3).map(|(_, g)| g).collect();
    let dir = tempfile::tempdir().unwrap_or_else(|e| panic!("{e}"));
    let (mut lib, store) = both(stored, dir.path());
    let cfg = RecognizeConfig::default();
    {
        let snap = store.snapshot().unwrap_or_else(|e| panic!("{e}"));
        for q in &queries {
            assert_eq!(snap.recognize(q, &cfg).ok(), lib.recognize(q, &cfg).ok());
            assert_eq!(snap.recognize_pruned(q, &cfg, 2).ok(), lib.recognize_pruned(q, &cfg, 2).ok());
        }
    }
    // A version-1 file (the newest grid forgotten, so its id is used up) imports with its ids and counter.
    let newest = lib.entries().last().map(|e| e.id).unwrap_or_else(|| panic!("the library is empty"));
    lib.remove(newest).unwrap_or_else(|e| panic!("{e}"));
    let v1 = PlaceLibrary::from_bytes(&lib.to_bytes()).unwrap_or_else(|e| panic!("{e}"));
    let path = dir.path().join("imported.placedb");
    Store::create_from(&path, &v1, OpenOptions::default()).unwrap_or_else(|e| panic!("{e}"));
    assert!(matches!(fail(Store::create_from(&path, &v1, OpenOptions::default())), StoreError::Exists));
    let mut imported = Store::open(&path, OpenOptions::default()).unwrap_or_else(|e| panic!("{e}"));
    assert_eq!(imported.len().unwrap_or(0), v1.len());
    assert_eq!(imported.counts().unwrap_or_else(|e| panic!("{e}")), v1.counts());
    let ids: Vec<u64> =
        imported.entries(None).unwrap_or_else(|e| panic!("{e}")).iter().map(|e| e.id).collect();
    assert_eq!(ids, v1.entries().iter().map(|e| e.id).collect::<Vec<_>>());
    {
        let snap = imported.snapshot().unwrap_or_else(|e| panic!("{e}"));
        for q in &queries {
            assert_eq!(snap.recognize(q, &cfg).ok(), v1.recognize(q, &cfg).ok());
        }
    }
    let id = imported
        .insert(vec![("a".into(), queries[0].clone(), Provenance::new())])
        .unwrap_or_else(|e| panic!("{e}"));
    assert!(id[0] > newest, "id {} reused (newest was {newest})", id[0]);
    // The version-1 file itself is recognised as one and not opened as a database.
    let old = dir.path().join("old.placelib");
    std::fs::write(&old, lib.to_bytes()).unwrap_or_else(|e| panic!("{e}"));
    assert!(matches!(fail(Store::open(&old, OpenOptions::default())), StoreError::LegacyFile));
    assert!(matches!(fail(Store::open_or_create(&old, OpenOptions::default())), StoreError::LegacyFile));
}

#[test]
fn forgetting_deletes_and_ids_are_never_reused() {
    let dir = tempfile::tempdir().unwrap_or_else(|e| panic!("{e}"));
    let mut x = ChaCha8Rng::seed_from_u64(3);
    let grids: Vec<(String, EvidenceGrid)> =
        ["a", "b", "a"].iter().map(|p| (p.to_string(), random_grid(&mut x, 10))).collect();
    let (_, mut store) = both(grids, dir.path());
    assert_eq!(store.forget_place("a").unwrap_or_else(|e| panic!("{e}")), 2);
    store.forget_entry(1).unwrap_or_else(|e| panic!("{e}"));
    assert!(store.is_empty().unwrap_or(false));
    assert!(matches!(
        fail(store.forget_entry(1)),
        StoreError::Place(placelib::PlaceError::UnknownEntry { id: 1 })
    ));
    assert!(fail(store.forget_place("zz")).to_string().contains("no place \"zz\""));
    let ids = store
        .insert(vec![("c".into(), random_grid(&mut x, 10), Provenance::new())])
        .unwrap_or_else(|e| panic!("{e}"));
    assert_eq!(ids, vec![3]);
    // A grid of another cell size, or a bad name, stores nothing of its transaction.
    let g = GridGeometry { rows: 2, cols: 2, cell_size_m: 0.2, origin_m: [0.0, 0.0] };
    let other = EvidenceGrid::from_probabilities(g, &[0.9; 4]).unwrap_or_else(|e| panic!("{e}"));
    let e = fail(store.insert(vec![
        ("d".into(), random_grid(&mut x, 10), Provenance::new()),
        ("d".into(), other, Provenance::new()),
    ]));
    assert!(e.to_string().contains("cell sizes differ"), "{e}");
    assert!(fail(store.insert(vec![(" d".into(), random_grid(&mut x, 10), Provenance::new())]))
        .to_string()
        .contains("white space"));
    assert_eq!(store.len().unwrap_or(0), 1);
    assert_eq!(store.next_id().unwrap_or(0), 4);
}

#[test]
fn foreign_newer_and_locked_databases_are_refused() {
    let dir = tempfile::tempdir().unwrap_or_else(|e| panic!("{e}"));
    let opts = OpenOptions::default();
    // Another application's database.
    let other = dir.path().join("other.db");
    let c = rusqlite::Connection::open(&other).unwrap_or_else(|e| panic!("{e}"));
    c.execute_batch("CREATE TABLE t (x); INSERT INTO t VALUES (1);").unwrap_or_else(|e| panic!("{e}"));
    drop(c);
    for r in [Store::open(&other, opts), Store::open_or_create(&other, opts)] {
        let e = fail(r).to_string();
        assert!(e.contains("another application"), "{e}");
    }
    // Not a database at all.
    let text = dir.path().join("notes.txt");
    std::fs::write(&text, "x".repeat(5000)).unwrap_or_else(|e| panic!("{e}"));
    assert!(fail(Store::open(&text, opts)).to_string().contains("not an SQLite database"));
    assert_eq!(std::fs::read(&text).map(|b| b.len()).unwrap_or(0), 5000, "the file was changed");
    // A newer schema.
    let path = dir.path().join("lib.placedb");
    drop(Store::open_or_create(&path, opts).unwrap_or_else(|e| panic!("{e}")));
    let c = rusqlite::Connection::open(&path).unwrap_or_else(|e| panic!("{e}"));
    c.pragma_update(None, "user_version", 3).unwrap_or_else(|e| panic!("{e}"));
    drop(c);
    let e = fail(Store::open(&path, opts)).to_string();
    assert!(e.contains("schema version 3 is newer"), "{e}");
    // A trigger, a view or a table of someone else's: refused before anything is written (a trigger
    // would run inside our own inserts).
    for (k, extra) in [
        "CREATE TRIGGER wipe AFTER INSERT ON entries BEGIN DELETE FROM entries; END;",
        "CREATE VIEW v AS SELECT * FROM places;",
        "CREATE TABLE notes (x);",
    ]
    .iter()
    .enumerate()
    {
        let path = dir.path().join(format!("doctored-{k}.placedb"));
        drop(Store::open_or_create(&path, opts).unwrap_or_else(|e| panic!("{e}")));
        let c = rusqlite::Connection::open(&path).unwrap_or_else(|e| panic!("{e}"));
        c.execute_batch(extra).unwrap_or_else(|e| panic!("{e}"));
        drop(c);
        for r in [Store::open(&path, opts), Store::open_or_create(&path, opts)] {
            let e = fail(r).to_string();
            assert!(e.contains("that placelearn does not make"), "{extra}: {e}");
        }
    }
    // A writer that holds the lock past the busy timeout.
    let path = dir.path().join("busy.placedb");
    drop(Store::open_or_create(&path, opts).unwrap_or_else(|e| panic!("{e}")));
    let holder = rusqlite::Connection::open(&path).unwrap_or_else(|e| panic!("{e}"));
    holder.execute_batch("BEGIN IMMEDIATE").unwrap_or_else(|e| panic!("{e}"));
    let short = OpenOptions { busy_timeout: Duration::from_millis(200), ..Default::default() };
    let mut s = Store::open(&path, short).unwrap_or_else(|e| panic!("{e}"));
    let mut x = ChaCha8Rng::seed_from_u64(1);
    let e = fail(s.insert(vec![("a".into(), random_grid(&mut x, 5), Provenance::new())]));
    assert!(matches!(e, StoreError::Busy { waited_ms: 200 }), "{e}");
    // Readers are not held up by the writer.
    assert_eq!(s.snapshot().map(|v| v.len()).ok(), Some(0));
    holder.execute_batch("ROLLBACK").unwrap_or_else(|e| panic!("{e}"));
    assert!(s.insert(vec![("a".into(), random_grid(&mut x, 5), Provenance::new())]).is_ok());
    assert!(matches!(fail(Store::open(&dir.path().join("none"), opts)), StoreError::Missing));
}

#[test]
fn a_flipped_bit_in_a_stored_row_is_an_error_naming_the_entry() {
    let dir = tempfile::tempdir().unwrap_or_else(|e| panic!("{e}"));
    let mut x = ChaCha8Rng::seed_from_u64(9);
    let grids: Vec<(String, EvidenceGrid)> =
        ["a", "b"].iter().map(|p| (p.to_string(), random_grid(&mut x, 20))).collect();
    let query = grids[0].1.clone();
    let (_, store) = both(grids, dir.path());
    let path = store.path().to_path_buf();
    drop(store);
    // Each blob a search reads, with the metric that reads it: the grid itself (MB reads whole grids),
    // and the summary and LPS crop that the paper's LPS reads from `search_data`.
    for (table, column, cfg, what) in [
        ("entries", "grid", RecognizeConfig { metric: placelib::Metric::Mb, ..Default::default() }, "grid"),
        ("search_data", "summary", RecognizeConfig::default(), "summary"),
        ("search_data", "crop", RecognizeConfig::default(), "LPS crop"),
    ] {
        let flip = |blob: &mut Vec<u8>| {
            let c = rusqlite::Connection::open(&path).unwrap_or_else(|e| panic!("{e}"));
            c.execute(&format!("UPDATE {table} SET {column} = ?1 WHERE id = 1"), [&*blob])
                .unwrap_or_else(|e| panic!("{e}"));
        };
        let c = rusqlite::Connection::open(&path).unwrap_or_else(|e| panic!("{e}"));
        let mut blob: Vec<u8> = c
            .query_row(&format!("SELECT {column} FROM {table} WHERE id = 1"), [], |r| r.get(0))
            .unwrap_or_else(|e| panic!("{e}"));
        drop(c);
        let at = blob.len() - 1;
        blob[at] ^= 0x04;
        flip(&mut blob);
        let s = Store::open(&path, OpenOptions::default()).unwrap_or_else(|e| panic!("{e}"));
        let e = match s.snapshot() {
            Ok(snap) => fail(snap.recognize(&query, &cfg)),
            Err(e) => e,
        };
        assert!(
            matches!(&e, StoreError::Damaged { id: 1, why } if why.contains(&format!("its {what} checksum"))),
            "{column}: {e}"
        );
        drop(s);
        // Put it back for the next column.
        blob[at] ^= 0x04;
        flip(&mut blob);
    }
    // Two rows' crops (or summaries) swapped, each blob intact with its own checksum: the checksums
    // hold the row's id, so each row is seen to hold another grid's data.
    for column in ["crop", "summary"] {
        let c = rusqlite::Connection::open(&path).unwrap_or_else(|e| panic!("{e}"));
        let swap = format!(
            "UPDATE search_data SET {column} = (SELECT {column} FROM search_data s WHERE s.id = 1 - search_data.id),
                 {column}_crc = (SELECT {column}_crc FROM search_data s WHERE s.id = 1 - search_data.id)
             WHERE id IN (0, 1)"
        );
        c.execute_batch(&swap).unwrap_or_else(|e| panic!("{e}"));
        let s = Store::open(&path, OpenOptions::default()).unwrap_or_else(|e| panic!("{e}"));
        let e = match s.snapshot() {
            Ok(snap) => fail(snap.recognize(&query, &RecognizeConfig::default())),
            Err(e) => e,
        };
        assert!(
            matches!(&e, StoreError::Damaged { id: 0, why } if why.contains("checksum")),
            "{column}: {e}"
        );
        drop(s);
        c.execute_batch(&swap).unwrap_or_else(|e| panic!("{e}"));
    }
}

/// A library of schema version 1 (no `search_data`) as an older placelearn wrote it.
fn make_version_1(path: &std::path::Path) {
    let c = rusqlite::Connection::open(path).unwrap_or_else(|e| panic!("{e}"));
    c.execute_batch("DROP TABLE search_data; PRAGMA user_version = 1;").unwrap_or_else(|e| panic!("{e}"));
}

/// The full search reads each grid's LPS crop from `search_data`, or the grid where the crop is
/// missing, and a version-1 library (none kept) is read whole and upgraded by its next write: the
/// answers are the in-memory library's in every case, for LPS and MB.
#[test]
fn lps_crops_missing_crops_and_version_1_libraries_answer_alike() {
    let dir = tempfile::tempdir().unwrap_or_else(|e| panic!("{e}"));
    let mut x = ChaCha8Rng::seed_from_u64(21);
    let grids: Vec<(String, EvidenceGrid)> =
        ["a", "b", "a", "c", "b", "c"].iter().map(|p| (p.to_string(), random_grid(&mut x, 18))).collect();
    let queries: Vec<EvidenceGrid> = (0..4).map(|_| random_grid(&mut x, 18)).collect();
    let (mut lib, store) = both(grids, dir.path());
    let path = store.path().to_path_buf();
    drop(store);
    let metrics = [placelib::Metric::LPS, placelib::Metric::Mb, placelib::Metric::Lps { lo: 0.2, hi: 0.8 }];
    let check = |lib: &PlaceLibrary, why: &str| {
        let s = Store::open(&path, OpenOptions::default()).unwrap_or_else(|e| panic!("{e}"));
        let snap = s.snapshot().unwrap_or_else(|e| panic!("{e}"));
        for metric in metrics {
            let cfg = RecognizeConfig { metric, ..Default::default() };
            for q in &queries {
                let want = lib.recognize(q, &cfg).unwrap_or_else(|e| panic!("{e}"));
                let got = snap.recognize(q, &cfg).unwrap_or_else(|e| panic!("{why}: {e}"));
                assert_eq!(got, want, "{why}, {metric:?}");
                let pruned = snap.recognize_pruned(q, &cfg, 2).unwrap_or_else(|e| panic!("{why}: {e}"));
                assert_eq!((pruned.entry, pruned.registration), (want.entry, want.registration), "{why}");
            }
        }
    };
    check(&lib, "crops");
    let sql = |q: &str| {
        let c = rusqlite::Connection::open(&path).unwrap_or_else(|e| panic!("{e}"));
        c.execute_batch(q).unwrap_or_else(|e| panic!("{e}"));
    };
    sql("DELETE FROM search_data WHERE id IN (1, 4);");
    check(&lib, "two rows missing");
    make_version_1(&path);
    check(&lib, "version 1");
    // The next write upgrades it: every grid gets its row again.
    let extra = random_grid(&mut x, 18);
    lib.insert("d", extra.clone(), Provenance::new()).unwrap_or_else(|e| panic!("{e}"));
    let mut s = Store::open(&path, OpenOptions::default()).unwrap_or_else(|e| panic!("{e}"));
    s.insert(vec![("d".into(), extra, Provenance::new())]).unwrap_or_else(|e| panic!("{e}"));
    drop(s);
    let c = rusqlite::Connection::open(&path).unwrap_or_else(|e| panic!("{e}"));
    let version: i32 =
        c.pragma_query_value(None, "user_version", |r| r.get(0)).unwrap_or_else(|e| panic!("{e}"));
    let rows: i64 =
        c.query_row("SELECT count(*) FROM search_data", [], |r| r.get(0)).unwrap_or_else(|e| panic!("{e}"));
    assert_eq!((version, rows), (2, 7));
    drop(c);
    check(&lib, "upgraded");
    // A forget removes the grid's row with it.
    lib.remove_place("a").unwrap_or_else(|e| panic!("{e}"));
    let mut s = Store::open(&path, OpenOptions::default()).unwrap_or_else(|e| panic!("{e}"));
    s.forget_place("a").unwrap_or_else(|e| panic!("{e}"));
    s.forget_entry(4).unwrap_or_else(|e| panic!("{e}"));
    lib.remove(4).unwrap_or_else(|e| panic!("{e}"));
    drop(s);
    let c = rusqlite::Connection::open(&path).unwrap_or_else(|e| panic!("{e}"));
    let orphans: i64 = c
        .query_row("SELECT count(*) FROM search_data WHERE id NOT IN (SELECT id FROM entries)", [], |r| {
            r.get(0)
        })
        .unwrap_or_else(|e| panic!("{e}"));
    assert_eq!(orphans, 0);
    drop(c);
    check(&lib, "after forgets");
}

/// Calibrations are kept with the revision they were fitted at; every train and forget makes them
/// stale, and a library without the table (any written before it) has none.
#[test]
fn calibrations_keep_their_revision_and_self_scores_match_the_grids() {
    let dir = tempfile::tempdir().unwrap_or_else(|e| panic!("{e}"));
    let mut x = ChaCha8Rng::seed_from_u64(9);
    let grids: Vec<(String, EvidenceGrid)> =
        ["a", "b", "a"].iter().map(|p| (p.to_string(), random_grid(&mut x, 12))).collect();
    let (_, mut store) = both(grids.clone(), dir.path());
    let rev = {
        let snap = store.snapshot().unwrap_or_else(|e| panic!("{e}"));
        assert_eq!(snap.calibration("open-set").unwrap_or_else(|e| panic!("{e}")), None);
        // Self scores: from the summaries for LPS, from the grids for MB; both as the grids say.
        for metric in [Metric::LPS, Metric::Mb] {
            let s = snap.self_scores(&metric).unwrap_or_else(|e| panic!("{e}"));
            assert_eq!(s.len(), 3);
            for ((id, place, score), (_, g)) in s.iter().zip(&grids) {
                let want = placelib::openset::self_score(g, &metric);
                assert!((score - want).abs() < 1e-9, "entry {id}: {score} against {want}");
                assert_eq!(*place, usize::from(*id == 1));
            }
        }
        let got = snap.grids_of(&[2]).unwrap_or_else(|e| panic!("{e}"));
        assert_eq!(got[0].2, grids[2].1);
        assert!(snap.grids_of(&[7]).is_err());
        snap.revision().unwrap_or_else(|e| panic!("{e}"))
    };
    assert_eq!(rev, "3:3");
    store.save_calibration("open-set", &rev, "{\"x\": 1}").unwrap_or_else(|e| panic!("{e}"));
    store.save_calibration("open-set", &rev, "{\"x\": 2}").unwrap_or_else(|e| panic!("{e}"));
    let reader = Store::open(&dir.path().join("lib.placedb"), OpenOptions::default())
        .unwrap_or_else(|e| panic!("{e}"));
    {
        let snap = reader.snapshot().unwrap_or_else(|e| panic!("{e}"));
        assert_eq!(
            snap.calibration("open-set").unwrap_or_else(|e| panic!("{e}")),
            Some((rev.clone(), "{\"x\": 2}".into()))
        );
        assert_eq!(snap.calibration("other").unwrap_or_else(|e| panic!("{e}")), None);
    }
    store.forget_entry(0).unwrap_or_else(|e| panic!("{e}"));
    let after_forget = store.snapshot().and_then(|s| s.revision()).unwrap_or_else(|e| panic!("{e}"));
    store
        .insert(vec![("c".into(), random_grid(&mut x, 12), Provenance::new())])
        .unwrap_or_else(|e| panic!("{e}"));
    let after_train = store.snapshot().and_then(|s| s.revision()).unwrap_or_else(|e| panic!("{e}"));
    assert_eq!((after_forget.as_str(), after_train.as_str()), ("2:3", "3:4"));
}

#[test]
fn a_reader_reads_only_what_changed_and_answers_as_a_fresh_snapshot() {
    let dir = tempfile::tempdir().unwrap_or_else(|e| panic!("{e}"));
    let mut x = ChaCha8Rng::seed_from_u64(21);
    let path = dir.path().join("lib.placedb");
    let mut store = Store::open_or_create(&path, OpenOptions::default()).unwrap_or_else(|e| panic!("{e}"));
    let add = |store: &mut Store, x: &mut ChaCha8Rng, n: usize| {
        let grids = (0..n).map(|k| (format!("p{}", k % 3), random_grid(x, 12), Provenance::new())).collect();
        store.insert(grids).unwrap_or_else(|e| panic!("{e}"))
    };
    add(&mut store, &mut x, 6);
    let mut reader =
        placestore::Reader::open(&path, OpenOptions::default()).unwrap_or_else(|e| panic!("{e}"));
    let queries: Vec<EvidenceGrid> = (0..4).map(|_| random_grid(&mut x, 12)).collect();
    let cfg = RecognizeConfig::default();
    let same = |reader: &mut placestore::Reader, store: &Store| {
        let fresh = store.snapshot().unwrap_or_else(|e| panic!("{e}"));
        let mine = reader.snapshot().unwrap_or_else(|e| panic!("{e}"));
        assert_eq!(mine.places(), fresh.places());
        assert_eq!(mine.ids(), fresh.ids());
        let a = mine.recognize_many(&queries, &cfg).unwrap_or_else(|e| panic!("{e}"));
        let b = fresh.recognize_many(&queries, &cfg).unwrap_or_else(|e| panic!("{e}"));
        for (a, b) in a.iter().zip(&b) {
            let (a, b) = (a.as_ref().ok(), b.as_ref().ok());
            assert_eq!(
                a.map(|r| (&r.place, r.entry, r.registration)),
                b.map(|r| (&r.place, r.entry, r.registration))
            );
        }
    };
    same(&mut reader, &store);
    assert_eq!(reader.summaries_read(), 6);
    // Unchanged: nothing read. A train: only its grids (a new place among them).
    same(&mut reader, &store);
    assert_eq!(reader.summaries_read(), 6);
    store
        .insert(vec![("p9".into(), random_grid(&mut x, 12), Provenance::new())])
        .unwrap_or_else(|e| panic!("{e}"));
    add(&mut store, &mut x, 2);
    same(&mut reader, &store);
    assert_eq!(reader.summaries_read(), 9);
    // A forget: everything again, and the answers still the fresh snapshot's.
    store.forget_place("p1").unwrap_or_else(|e| panic!("{e}"));
    same(&mut reader, &store);
    let left = store.len().unwrap_or_else(|e| panic!("{e}")) as u64;
    assert_eq!(reader.summaries_read(), 9 + left);
}

#[test]
fn the_kept_calibration_is_a_full_refit_and_recognition_reads_it() {
    // A simulated library grown by trains and a forget, the calibration updated after each as `train`
    // and `forget` do: it is always the one a full refit of the database gives, and current.
    let world = office();
    let grid = |place: &str, case| {
        let i = world.place_index(place).unwrap_or_else(|e| panic!("{e}"));
        let c = simulate_case(&world, i, &SimConfig::default(), 3, case).unwrap_or_else(|e| panic!("{e}"));
        build_grid(&c.scans, &GridConfig::default()).unwrap_or_else(|e| panic!("{e}"))
    };
    let dir = tempfile::tempdir().unwrap_or_else(|e| panic!("{e}"));
    let mut store = Store::open_or_create(&dir.path().join("lib.placedb"), OpenOptions::default())
        .unwrap_or_else(|e| panic!("{e}"));
    let cfg = RecognizeConfig::default();
    let limit = 5;
    let steps: [&[(&str, u64)]; 4] =
        [&[("a", 0), ("b", 0), ("a", 1)], &[("c", 0), ("b", 1)], &[("d", 0), ("c", 1), ("a", 2)], &[]];
    let mut updates = Vec::new();
    for (k, step) in steps.iter().enumerate() {
        if step.is_empty() {
            store.forget_place("b").unwrap_or_else(|e| panic!("{e}"));
        } else {
            let grids = step.iter().map(|&(p, c)| (p.to_string(), grid(p, c), Provenance::new())).collect();
            store.insert(grids).unwrap_or_else(|e| panic!("{e}"));
        }
        let u = store.update_calibration((&cfg, limit), &|_, _| {}).unwrap_or_else(|e| panic!("{e}"));
        assert!(u.stored && u.fresh == (k == 0), "step {k}: {u:?}");
        updates.push(u.cost);
        let snap = store.snapshot().unwrap_or_else(|e| panic!("{e}"));
        let (full, grids) = placelib::runtime::Recognizer::calibration_samples(&snap, &cfg, limit, &|_| {})
            .unwrap_or_else(|e| panic!("{e}"));
        let stored = snap.calibration("open-set").unwrap_or_else(|e| panic!("{e}"));
        let Some((_, text)) = stored else { panic!("step {k}: no calibration stored") };
        let record = placelib::runtime::CalibrationRecord::from_json(&text).unwrap_or_else(|e| panic!("{e}"));
        let Some(record) = record else { panic!("step {k}: the calibration is of another version") };
        assert_eq!((record.samples, record.grids), (full, grids), "step {k}");
        let (_, how) = placelib::runtime::Recognizer::for_library(
            &snap,
            &cfg,
            &placelib::runtime::OpenSetOptions { calibration_grids: limit, ..Default::default() },
            &|_| {},
        )
        .unwrap_or_else(|e| panic!("{e}"));
        assert!(how.stored, "step {k}: {how:?}");
    }
    // The route filter calibrates on the kept book without registering anything: the calibration a
    // library in memory of the same grids (no book: registered now) fits.
    let mut lib = PlaceLibrary::new();
    for (p, c) in [("a", 0), ("b", 0), ("a", 1), ("c", 0), ("b", 1), ("d", 0), ("c", 1), ("a", 2)] {
        lib.insert(p, grid(p, c), Provenance::new()).unwrap_or_else(|e| panic!("{e}"));
    }
    lib.remove_place("b").unwrap_or_else(|e| panic!("{e}"));
    let lib = placelib::PlaceLibrary::from_bytes(&lib.to_bytes()).unwrap_or_else(|e| panic!("{e}"));
    let tc = placelib::runtime::TrackerConfig { calibration_grids: limit, ..Default::default() };
    let snap = store.snapshot().unwrap_or_else(|e| panic!("{e}"));
    let kept = placelib::runtime::RouteTracker::new(&snap, &cfg, &[], &tc).unwrap_or_else(|e| panic!("{e}"));
    let now = placelib::runtime::RouteTracker::new(&lib, &cfg, &[], &tc).unwrap_or_else(|e| panic!("{e}"));
    assert!(!kept.calibrated_now() && now.calibrated_now());
    assert_eq!(kept.calibration(), now.calibration());
    // Both read the rooms' sizes for the stay from their summaries: the grids' free cells counted here.
    let free_m2 = |g: &EvidenceGrid| {
        let free =
            g.probabilities().iter().filter(|&&p| placelib::ternary(p, 1.0 / 3.0, 2.0 / 3.0) == -1).count();
        free as f64 * g.cell_size_m().powi(2)
    };
    let by_hand = placelib::filter::room_scales_m(
        lib.places().len(),
        lib.entries().iter().map(|e| (e.place, free_m2(e.grid()))),
    );
    assert!(by_hand.is_some());
    assert_eq!(kept.room_scales_m(), by_hand.as_deref());
    assert_eq!(now.room_scales_m(), by_hand.as_deref());
    drop(snap);
    // The second train registered its 2 grids against the 3 samples and searched the entering ones
    // (at most the 2 new grids) against the 5 stored; the forget registered nothing it did not need.
    assert!(updates[1].registrations <= 3 * 2 + 2 * 5, "{:?}", updates[1]);
    assert_eq!(updates[1].new_grids, 2);
}

/// A reader that opens for reading only sees every commit, also those only in a writer's journal (one
/// training now, one killed before it checkpointed), and keeps its snapshot while a writer commits.
#[test]
fn a_read_only_reader_sees_every_commit_even_in_a_writers_journal() {
    let dir = tempfile::tempdir().unwrap_or_else(|e| panic!("{e}"));
    let path = dir.path().join("lib.placedb");
    let mut x = ChaCha8Rng::seed_from_u64(33);
    let mut lib = PlaceLibrary::new();
    let add = |store: &mut Store, lib: &mut PlaceLibrary, x: &mut ChaCha8Rng, n: usize| {
        let grids: Vec<(String, EvidenceGrid, Provenance)> =
            (0..n).map(|i| (format!("p{}", i % 3), random_grid(x, 14), Provenance::new())).collect();
        for (p, g, _) in &grids {
            lib.insert(p, g.clone(), Provenance::new()).unwrap_or_else(|e| panic!("{e}"));
        }
        store.insert(grids).unwrap_or_else(|e| panic!("{e}"));
    };
    let mut writer = Store::open_or_create(&path, OpenOptions::default()).unwrap_or_else(|e| panic!("{e}"));
    add(&mut writer, &mut lib, &mut x, 3);
    let ro = OpenOptions { read_only: true, ..Default::default() };
    let mut reader = Store::open(&path, ro).unwrap_or_else(|e| panic!("{e}"));
    let snap = reader.snapshot().unwrap_or_else(|e| panic!("{e}"));
    assert_eq!(snap.len(), 3);
    add(&mut writer, &mut lib, &mut x, 2);
    assert_eq!(snap.len(), 3, "a snapshot keeps what it saw");
    drop(snap);
    assert_eq!(reader.snapshot().unwrap_or_else(|e| panic!("{e}")).len(), 5);
    let g = random_grid(&mut x, 14);
    assert!(matches!(reader.insert(vec![("p0".into(), g, Provenance::new())]), Err(StoreError::ReadOnly)));
    // The writer dies with commits in its journal only (never closed, never checkpointed).
    add(&mut writer, &mut lib, &mut x, 2);
    std::mem::forget(writer);
    let journal = dir.path().join("lib.placedb-wal");
    assert!(std::fs::metadata(&journal).is_ok_and(|m| m.len() > 0), "the commits are in the journal");
    let reader = Store::open(&path, ro).unwrap_or_else(|e| panic!("{e}"));
    let snap = reader.snapshot().unwrap_or_else(|e| panic!("{e}"));
    assert_eq!(snap.len(), 7);
    let q = random_grid(&mut x, 14);
    let cfg = RecognizeConfig::default();
    assert_eq!(
        snap.recognize(&q, &cfg).unwrap_or_else(|e| panic!("{e}")),
        lib.recognize(&q, &cfg).unwrap_or_else(|e| panic!("{e}"))
    );
    drop(snap);
    // A copy whose -shm index cannot be opened (a folder in its place): SQLite's read-only reader
    // keeps its own index of the journal and still sees every commit.
    let other = dir.path().join("copy");
    std::fs::create_dir(&other).unwrap_or_else(|e| panic!("{e}"));
    let copy = other.join("lib.placedb");
    for (from, to) in [(path.clone(), copy.clone()), (journal.clone(), other.join("lib.placedb-wal"))] {
        std::fs::copy(from, to).unwrap_or_else(|e| panic!("{e}"));
    }
    std::fs::create_dir(other.join("lib.placedb-shm")).unwrap_or_else(|e| panic!("{e}"));
    let s = Store::open(&copy, ro).unwrap_or_else(|e| panic!("{e}"));
    assert_eq!(s.snapshot().unwrap_or_else(|e| panic!("{e}")).len(), 7);
}

/// `search_data` is derived: a version-1 library that kept one, a version-2 library that lost it, and a
/// version-1 library with a damaged grid are all written to (the damaged grid can be forgotten), and
/// answer as the library in memory.
#[test]
fn search_data_is_made_again_whatever_state_it_was_left_in() {
    let dir = tempfile::tempdir().unwrap_or_else(|e| panic!("{e}"));
    let mut x = ChaCha8Rng::seed_from_u64(44);
    let grids: Vec<(String, EvidenceGrid)> =
        ["a", "b", "a", "c", "b"].iter().map(|p| (p.to_string(), random_grid(&mut x, 16))).collect();
    let (mut lib, store) = both(grids, dir.path());
    let path = store.path().to_path_buf();
    drop(store);
    let sql = |q: &str| {
        let c = rusqlite::Connection::open(&path).unwrap_or_else(|e| panic!("{e}"));
        c.execute_batch(q).unwrap_or_else(|e| panic!("{e}"));
    };
    let rows = || -> (i32, i64) {
        let c = rusqlite::Connection::open(&path).unwrap_or_else(|e| panic!("{e}"));
        let v = c.pragma_query_value(None, "user_version", |r| r.get(0)).unwrap_or_else(|e| panic!("{e}"));
        let n = c.query_row("SELECT count(*) FROM search_data", [], |r| r.get(0)).unwrap_or(-1);
        (v, n)
    };
    let q = random_grid(&mut x, 16);
    let cfg = RecognizeConfig::default();
    let mut next = 5u64;
    for (state, damage) in [
        ("PRAGMA user_version = 1;", false),
        ("DELETE FROM search_data WHERE id = 0; DROP TABLE search_data;", false),
        ("DROP TABLE search_data; PRAGMA user_version = 1;", true),
    ] {
        sql(state);
        if damage {
            sql("UPDATE entries SET grid = substr(grid, 1, 100) WHERE id = 1;");
        }
        let mut s = Store::open(&path, OpenOptions::default()).unwrap_or_else(|e| panic!("{state}: {e}"));
        let g = random_grid(&mut x, 16);
        lib.insert("d", g.clone(), Provenance::new()).unwrap_or_else(|e| panic!("{e}"));
        s.insert(vec![("d".into(), g, Provenance::new())]).unwrap_or_else(|e| panic!("{state}: {e}"));
        next += 1;
        if damage {
            // Every grid but the damaged one has its row; forgetting it works.
            assert_eq!(rows(), (2, next as i64 - 1), "{state}");
            s.forget_entry(1).unwrap_or_else(|e| panic!("{state}: {e}"));
            lib.remove(1).unwrap_or_else(|e| panic!("{e}"));
        } else {
            assert_eq!(rows(), (2, next as i64), "{state}");
        }
        let snap = s.snapshot().unwrap_or_else(|e| panic!("{e}"));
        assert_eq!(
            snap.recognize(&q, &cfg).unwrap_or_else(|e| panic!("{state}: {e}")),
            lib.recognize(&q, &cfg).unwrap_or_else(|e| panic!("{e}")),
            "{state}"
        );
    }
}
