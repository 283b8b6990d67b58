//! Same seed, same results, whatever the thread count: a building's grids simulated, their score
//! matrix computed and the building study (leave one out, learning curve, tours with every filter)
//! replayed with the place maps, and the particle filter on the same tours, inside rayon pools of one and of two threads
//! give the same values, bit for bit. (The CLI's
//! quick sweep checks the same of every report file, one thread against two.)

use placelib::{score_matrix, RecognizeConfig};
use placestudy::placemaps::place_map_table;
use placestudy::protocol::{simulate_grid_set, Condition};
use placestudy::tours::TourConfig;
use placestudy::{building_study, BuildingConfig};

fn run_on(threads: usize) -> String {
    let pool = rayon::ThreadPoolBuilder::new().num_threads(threads).build().unwrap_or_else(|e| panic!("{e}"));
    pool.install(|| {
        let world = sonar_sim::building(4, 3).unwrap_or_else(|e| panic!("{e}"));
        let cond = Condition { world: "building:4".into(), ..Condition::office("one-position", 0.15, 0) };
        let cfg = BuildingConfig {
            cases: 3,
            stored: 2,
            tours: TourConfig { tours: 8, length: 5, ..TourConfig::default() },
        };
        let set = simulate_grid_set(&world, &cond, 7, cfg.cases).unwrap_or_else(|e| panic!("{e}"));
        let maps = place_map_table(
            &set,
            cfg.cases,
            cfg.stored,
            &evgrid::Clamp::default(),
            &RecognizeConfig::default(),
        )
        .unwrap_or_else(|e| panic!("{e}"));
        let m = score_matrix(
            &set.grids,
            &set.labels,
            &set.places,
            Some(set.start_in_world.clone()),
            &RecognizeConfig::default(),
            &|| {},
        )
        .unwrap_or_else(|e| panic!("{e}"));
        let study = building_study(&m, &world.adjacency, &cfg, Some(&maps)).unwrap_or_else(|e| panic!("{e}"));
        let particles = placestudy::particles::particle_tours(
            &set,
            &world.adjacency,
            &cfg,
            &placelib::mcl::MclConfig { particles: 200, ..Default::default() },
            &evgrid::Clamp::default(),
            &|| {},
        )
        .unwrap_or_else(|e| panic!("{e}"));
        assert_eq!((particles.tours, particles.per_step.len(), particles.kidnapped.len()), (8, 5, 3));
        // serde_json writes every float exactly (shortest round-trip form), so equal text is equal bits.
        let text = serde_json::to_string(&(&m, &study, &particles)).unwrap_or_else(|e| panic!("{e}"));
        assert!(
            m.n == 3 * m.places.len() && m.places.len() >= 4,
            "{} grids of {} places",
            m.n,
            m.places.len()
        );
        assert!(study.sensing.is_some());
        text
    })
}

#[test]
fn the_building_study_is_the_same_on_one_thread_and_two() {
    let one = run_on(1);
    let two = run_on(2);
    assert!(one == two, "the score matrix or the study differs between one thread and two");
}
