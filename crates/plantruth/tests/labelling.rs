//! Labelling a log with a plan's rooms, and cutting visits into cases.

use plantruth::align::PlanTransform;
use plantruth::labelling::{cut_cases, label_poses, segments, CaseWindow, Segment, SNAP_M};
use proptest::prelude::*;
use sensorlog::{Pose2, Vec2};
use std::path::PathBuf;

/// A 6 m x 3 m plan of two rooms (0.1 m pixels) split by a wall at x = 3.0 to 3.1 m with a door in
/// it; the ground truth closes the door. Written as map_server files in a fresh folder.
fn two_rooms() -> sonar_sim::World {
    let dir = std::env::temp_dir().join(format!("plantruth-two-rooms-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap_or_else(|e| panic!("{e}"));
    let (w, h) = (60usize, 30usize);
    let image = |door_open: bool| {
        let mut px = vec![254u8; w * h];
        for row in 0..h {
            for col in 0..w {
                let border = row == 0 || col == 0 || row == h - 1 || col == w - 1;
                let wall = col == 30 && !(door_open && (12..18).contains(&row));
                if border || wall {
                    px[row * w + col] = 0;
                }
            }
        }
        let mut bytes = format!("P5\n{w} {h}\n255\n").into_bytes();
        bytes.extend(px);
        bytes
    };
    let write = |name: &str, bytes: &[u8]| -> PathBuf {
        let p = dir.join(name);
        std::fs::write(&p, bytes).unwrap_or_else(|e| panic!("{}: {e}", p.display()));
        p
    };
    write("two.pgm", &image(true));
    let labels = write("two_labels.pgm", &image(false));
    let yaml = write(
        "two.yaml",
        b"image: two.pgm\nresolution: 0.1\norigin: [0.0, 0.0, 0.0]\nnegate: 0\noccupied_thresh: 0.65\nfree_thresh: 0.196\n",
    );
    sonar_sim::world_by_name(&yaml.to_string_lossy(), Some(&labels)).unwrap_or_else(|e| panic!("{e}"))
}

#[test]
fn labelling_a_synthetic_log_on_a_two_room_plan_gives_the_known_segments() {
    let world = two_rooms();
    assert_eq!(world.places.len(), 2, "{:?}", world.places);
    // The log frame: the plan turned by -90 degrees and moved; the robot drives along y = 1.5 m of
    // the plan from x = 0.5 to 5.5 m and back in 0.25 m steps, then is carried far outside.
    let truth = PlanTransform {
        scale: 1.0,
        rotation_rad: 0.5 * std::f64::consts::PI,
        mirrored: false,
        translation_m: [2.0, -1.0],
    };
    let to_log = |p: Vec2| (p - Vec2::new(2.0, -1.0)).rotated(-truth.rotation_rad);
    let mut xs: Vec<f64> = (0..=20).map(|k| 0.5 + 0.25 * f64::from(k)).collect();
    xs.extend((0..20).rev().map(|k| 0.5 + 0.25 * f64::from(k)));
    let mut poses: Vec<Pose2> = xs
        .iter()
        .map(|&x| {
            let q = to_log(Vec2::new(x, 1.5));
            Pose2::new(q.x, q.y, 0.0)
        })
        .collect();
    let far = to_log(Vec2::new(20.0, 20.0));
    poses.push(Pose2::new(far.x, far.y, 0.0));
    let labels = label_poses(&world, &poses, &truth, SNAP_M);
    // x = 3.0 m lies on the wall's pixels: the nearest room is the left one (0.05 m against 0.15 m).
    assert_eq!(
        segments(&labels),
        vec![
            Segment { room: Some(0), first: 0, end: 11 },
            Segment { room: Some(1), first: 11, end: 30 },
            Segment { room: Some(0), first: 30, end: 41 },
            Segment { room: None, first: 41, end: 42 },
        ]
    );
    assert_eq!(world.places[0].name, "room-01");
}

proptest! {
    #[test]
    fn cases_never_span_two_rooms_or_leave_their_visit(
        labels in proptest::collection::vec(proptest::option::of(0usize..3), 1..120),
        steps in proptest::collection::vec(0.0f64..0.8, 120),
        max_scans in 1usize..12,
        max_travel_m in 0.1f64..3.0,
        min_scans in 1usize..4,
    ) {
        let mut x = 0.0;
        let poses: Vec<Pose2> = labels.iter().zip(&steps).map(|(_, s)| { x += s; Pose2::new(x, 0.0, 0.0) }).collect();
        let segs = segments(&labels);
        let window = CaseWindow { max_scans, max_travel_m, min_scans };
        let cases = cut_cases(&segs, &poses, &window);
        let mut last_end = 0;
        for c in &cases {
            let seg = segs[c.visit];
            prop_assert_eq!(seg.room, Some(c.room));
            prop_assert!(seg.first <= c.first && c.end <= seg.end && c.first < c.end);
            prop_assert!(labels[c.first..c.end].iter().all(|&l| l == Some(c.room)), "{:?} spans two rooms", c);
            prop_assert!(c.end - c.first <= max_scans && c.end - c.first >= min_scans);
            let travel: f64 = (c.first + 1..c.end).map(|i| poses[i].x_m - poses[i - 1].x_m).sum();
            prop_assert!(travel <= max_travel_m + 1e-9, "{:?} travels {}", c, travel);
            prop_assert!(c.first >= last_end, "cases overlap");
            last_end = c.end;
        }
    }
}
