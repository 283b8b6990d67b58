//! A robot's loop, end to end, on the libraries' public API alone (what `placelearn recognize --tour`
//! does, embedded):
//!
//! 1. a simulated robot drives a route through the office world, sensing a case at every stop, and its
//!    recorder writes one ROS 2 bag (sonar `Range` messages, poses on `/tf` in one odometry frame);
//! 2. the loop streams the bag back, cuts it into cases where the robot paused (a gap in the stamps),
//!    and builds each case's evidence grid as it arrives;
//! 3. on the teaching lap a teacher names the place of each case and it is stored in a library
//!    database; one room (`f`) is never taught;
//! 4. on the second lap each case is recognised, through an owned [`Reader`] of the library, with the
//!    "unknown place" answer and fed to the route tracker with its odometry pose.
//!
//! Run: `cargo run -p placestore --example robot_loop` (CI runs it). It exits non-zero when the
//! filtered answers are no better than chance or the untaught room is not the least familiar.

#![allow(clippy::print_stdout)] // An example shows what it does on stdout.

use evgrid::{build_grid, start_in_fixed, GridConfig};
use placelib::runtime::{Library, Recognizer, RouteTracker, TrackerConfig};
use placelib::RecognizeConfig;
use placestore::{Reader, Store};
use sensorlog::bag::{read_log_stream, write_log_bytes, ReadOptions};
use sensorlog::{Provenance, Scan};
use sonar_sim::{office, simulate_case, SimConfig};

/// Seconds between the robot's stops (the bag's stamps jump by this much between cases).
const STOP_GAP_S: u64 = 10;

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let world = office();
    let sim = SimConfig::default();
    // The teaching lap visits every taught room twice; the test lap walks through the doors.
    let taught = ["a", "b", "c", "d", "e"];
    let teaching: Vec<&str> = taught.iter().chain(taught.iter()).copied().collect();
    let test_route = ["a", "e", "f", "e", "b", "e", "c", "f", "d"];

    // 1. The robot's recorder: one bag of the whole drive, poses in one odometry frame.
    let mut scans: Vec<Scan> = Vec::new();
    let mut truth = Vec::new();
    for (k, place) in teaching.iter().chain(test_route.iter()).enumerate() {
        let case = simulate_case(&world, world.place_index(place)?, &sim, 11, k as u64)?;
        for s in &case.scans {
            let mut s = s.clone();
            s.robot_in_fixed = case.start_in_world.compose(&s.robot_in_fixed);
            s.stamp_ns += k as u64 * STOP_GAP_S * 1_000_000_000;
            scans.push(s);
        }
        truth.push(*place);
    }
    let dir = tempfile::tempdir()?;
    let bag = dir.path().join("drive.mcap");
    std::fs::write(&bag, write_log_bytes(&scans, &Provenance::new())?)?;

    // 2. Stream it back, cutting a case wherever the stamps pause.
    let mut cases: Vec<Vec<Scan>> = Vec::new();
    let file = std::fs::File::open(&bag)?;
    let len = file.metadata()?.len();
    read_log_stream(std::io::BufReader::new(file), len, &ReadOptions::default(), |s| {
        let pause = cases
            .last()
            .and_then(|c| c.last())
            .is_none_or(|last| s.stamp_ns.saturating_sub(last.stamp_ns) > STOP_GAP_S * 500_000_000);
        if pause {
            cases.push(Vec::new());
        }
        if let Some(c) = cases.last_mut() {
            c.push(s);
        }
    })?;
    assert_eq!(cases.len(), truth.len(), "one case a stop");
    let grids = cases
        .iter()
        .map(|c| {
            let g = build_grid(c, &GridConfig::default())?;
            let prov = Provenance { start_in_fixed: Some(start_in_fixed(&c[0])), ..Provenance::new() };
            Ok((g, prov))
        })
        .collect::<Result<Vec<_>, evgrid::GridError>>()?;

    // 3. The teaching lap, stored in one transaction, and the open-set calibration kept current with it
    // (as `placelearn train` does: only the change is registered).
    let library = dir.path().join("office.placedb");
    let mut store = Store::open_or_create(&library, Default::default())?;
    let lessons = teaching.iter().zip(&grids).map(|(p, (g, prov))| (p.to_string(), g.clone(), prov.clone()));
    store.insert(lessons.collect())?;
    let kept = store.update_calibration(
        (&RecognizeConfig::default(), placelib::runtime::CALIBRATION_SAMPLES),
        &|_, _| {},
    )?;
    assert!(kept.stored, "no other writer here");

    // 4. The test lap: recognition with the unknown answer, filtered along the route, through an owned
    // reader (it keeps the summaries between snapshots and reads only what a later train adds).
    let reader = Reader::open(&library, Default::default())?;
    let snapshot = reader.snapshot()?;
    let cfg = RecognizeConfig::default();
    let (recognizer, how) = Recognizer::for_library(&snapshot, &cfg, &Default::default(), &|_| {})?;
    let index = |name: &str| snapshot.places().iter().position(|p| p == name);
    let doors: Vec<(usize, usize)> = world
        .adjacency
        .iter()
        .filter_map(|&(i, j)| Some((index(&world.places[i].name)?, index(&world.places[j].name)?)))
        .collect();
    let mut tracker = RouteTracker::new(&snapshot, &cfg, &doors, &TrackerConfig::default())?;
    println!(
        "library of {} grids in {} places; unknown-place model of {} grids ({}); route filter calibrated {}; odometry {}",
        snapshot.ids().len(),
        snapshot.places().len(),
        how.grids,
        if how.stored { "kept with the library" } else { "fitted now" },
        if tracker.calibrated_now() { "now" } else { "on the kept samples" },
        if tracker.uses_odometry() { "on" } else { "off" }
    );
    assert!(how.stored && !tracker.calibrated_now(), "the calibration kept at the train is current");
    let mut right = 0;
    let (mut p_untaught, mut p_taught) = (Vec::new(), Vec::new());
    for (t, ((grid, prov), place)) in grids.iter().zip(&truth).skip(teaching.len()).enumerate() {
        let r = snapshot.recognize_all(std::slice::from_ref(grid), &cfg)?.remove(0);
        let p_unknown = recognizer.p_unknown(grid, &r).ok_or("a recognition without matches")?;
        let step = tracker.step(&r, prov.start_in_fixed);
        let best = placelib::filter::most_probable(&step.filtered);
        let named = &snapshot.places()[best];
        right += usize::from(named == place);
        if taught.contains(place) {
            p_taught.push(p_unknown)
        } else {
            p_untaught.push(p_unknown)
        }
        println!(
            "stop {:>2} in {place}: sensing {} (p {:.2}), filtered {named} (p {:.2}), P(unknown) {p_unknown:.2}",
            t + 1,
            r.place,
            r.probability,
            step.filtered[best]
        );
    }
    let taught_steps = test_route.iter().filter(|p| taught.contains(p)).count();
    let mean = |v: &[f64]| v.iter().sum::<f64>() / v.len().max(1) as f64;
    println!(
        "{right} of {taught_steps} taught stops named right; mean P(unknown) {:.2} in the untaught room, {:.2} elsewhere",
        mean(&p_untaught),
        mean(&p_taught)
    );
    if right * taught.len() <= taught_steps {
        return Err("the filtered answers are no better than chance".into());
    }
    if mean(&p_untaught) <= mean(&p_taught) {
        return Err("the untaught room is not the least familiar".into());
    }
    Ok(())
}
