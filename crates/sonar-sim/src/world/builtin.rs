//! The built-in worlds: `office` (the paper's Figure 1), `four-rooms` / `four-rooms-closed` (Figure 7) and
//! `building:N` (a generated building for scaling studies).
//!
//! The paper gives no dimensions; these layouts are ours (inferred), drawn to reproduce what the paper says
//! of its worlds: six places (a)-(f) around a common area with an octagonal table, and four rooms connected
//! B - A - C - D with B and D identical.

use super::vector::{Obstacle, ObstacleKind, VectorMap};
use super::{normalise_adjacency, Geometry, Place, Region, World};
use crate::error::{Result, SimError};
use crate::geom::{polygon_area, rect, regular_polygon};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use sensorlog::Vec2;
use std::path::Path;

/// Largest room count for `building:N`.
pub const MAX_BUILDING_ROOMS: usize = 2000;

/// Names of the built-in worlds (`building` takes `:N`).
pub fn builtin_names() -> &'static [&'static str] {
    &["office", "four-rooms", "four-rooms-closed", "building:N"]
}

/// Resolves a world name: a built-in name, `building:N` (`building` alone is 40 rooms), or a path to a
/// map_server YAML file (places from `labels` or the `_gt_segmentation.png` beside it), or
/// `furnished:PLAN.yaml`, that plan's furnished image with the bare plan's rooms
/// ([`super::raster::load_furnished_map_world`]).
pub fn world_by_name(name: &str, labels: Option<&Path>) -> Result<World> {
    // `furnished:PLAN.yaml`: the plan's furnished image sensed, its bare plan's rooms.
    let (furnished, name) = match name.strip_prefix("furnished:") {
        Some(plan) => (true, plan),
        None => (false, name),
    };
    let is_map = name.ends_with(".yaml") || name.ends_with(".yml");
    if furnished && !is_map {
        return Err(crate::error::invalid(
            "world",
            format!("furnished:{name}"),
            "furnished: applies to a map_server plan (.yaml) with a NAME_furnitures.png beside its image",
        ));
    }
    if let (Some(l), false) = (labels, is_map) {
        return Err(crate::error::invalid(
            "labels",
            l.display(),
            format!(
                "a ground-truth image applies to a map_server plan (.yaml), not the built-in world '{name}'"
            ),
        ));
    }
    match name {
        "office" => Ok(office()),
        "four-rooms" => Ok(four_rooms(false)),
        "four-rooms-closed" => Ok(four_rooms(true)),
        "building" => building(40, 1),
        _ => {
            if let Some(n) = name.strip_prefix("building:") {
                let n: usize = n.parse().map_err(|_| {
                    crate::error::invalid("building rooms", n, "a whole number of rooms, as in building:40")
                })?;
                return building(n, 1);
            }
            if is_map && furnished {
                return super::raster::load_furnished_map_world(Path::new(name), labels);
            }
            if is_map {
                return super::raster::load_map_world(Path::new(name), labels);
            }
            Err(SimError::UnknownWorld {
                name: name.to_string(),
                known: format!("{}, or a map_server .yaml file", builtin_names().join(", ")),
            })
        }
    }
}

fn wall(points: Vec<Vec2>) -> Obstacle {
    Obstacle { kind: ObstacleKind::Wall, points, closed: false }
}

fn furniture(points: Vec<Vec2>) -> Obstacle {
    Obstacle { kind: ObstacleKind::Furniture, points, closed: true }
}

/// A straight wall from `a` to `b` with doorways at `(offset_m, width_m)` along it; each doorway gets a
/// door leaf that is open or closed.
fn wall_with_doors(a: Vec2, b: Vec2, doors: &[(f64, f64)], open: bool, out: &mut Vec<Obstacle>) {
    let len = (b - a).norm();
    let dir = (b - a).normalized();
    let mut sorted: Vec<(f64, f64)> = doors.to_vec();
    sorted.sort_by(|x, y| x.0.total_cmp(&y.0));
    let mut s = 0.0;
    for (off, w) in sorted {
        if off > s {
            out.push(wall(vec![a + dir * s, a + dir * off]));
        }
        out.push(Obstacle {
            kind: ObstacleKind::Door { open },
            points: vec![a + dir * off, a + dir * (off + w)],
            closed: false,
        });
        s = off + w;
    }
    if s < len {
        out.push(wall(vec![a + dir * s, b]));
    }
}

fn place(name: &str, description: &str, poly: Vec<Vec2>) -> Place {
    let (mut lo, mut hi) = (poly[0], poly[0]);
    for p in &poly {
        lo = Vec2::new(lo.x.min(p.x), lo.y.min(p.y));
        hi = Vec2::new(hi.x.max(p.x), hi.y.max(p.y));
    }
    Place {
        name: name.to_string(),
        description: description.to_string(),
        area_m2: polygon_area(&poly),
        region: Region::Polygon(poly),
        bbox: (lo, hi),
    }
}

fn v(x: f64, y: f64) -> Vec2 {
    Vec2::new(x, y)
}

/// The office suite of the paper's Figure 1: 24 x 16 m, rooms on both sides of a common area with an
/// octagonal table, and the paper's six places:
/// (a) lower-left room, (b) lower-right room, (c) middle-right room, (d) upper-left room,
/// (e) the area left of the octagonal table, (f) the area right of it.
///
/// Rooms (a), (c) and (d) are furnished alike (a desk, a shelf, a cabinet; one door about 2-3 m up a side
/// wall) so that they are hard to tell apart, as in the paper's confusions.
pub fn office() -> World {
    let mut o = Vec::new();
    o.push(Obstacle { kind: ObstacleKind::Wall, points: rect(0.0, 0.0, 24.0, 16.0), closed: true });
    // Left and right room columns with their doors onto the common area.
    wall_with_doors(v(7.0, 0.0), v(7.0, 16.0), &[(2.0, 1.0), (7.5, 1.0), (12.5, 1.0)], true, &mut o);
    wall_with_doors(v(17.0, 0.0), v(17.0, 16.0), &[(3.0, 1.0), (7.5, 1.0), (12.5, 1.0)], true, &mut o);
    o.push(wall(vec![v(0.0, 6.0), v(7.0, 6.0)]));
    o.push(wall(vec![v(0.0, 10.0), v(7.0, 10.0)]));
    o.push(wall(vec![v(17.0, 5.5), v(24.0, 5.5)]));
    o.push(wall(vec![v(17.0, 10.5), v(24.0, 10.5)]));
    // Kitchenette at the top of the common area, open doorway at its front.
    o.push(wall(vec![v(9.5, 16.0), v(9.5, 13.5), v(11.4, 13.5)]));
    o.push(wall(vec![v(12.6, 13.5), v(14.5, 13.5), v(14.5, 16.0)]));
    o.push(furniture(rect(9.6, 15.3, 14.4, 15.9)));
    // Common area: the octagonal table, a counter, a pillar and a sofa (asymmetric on purpose).
    o.push(furniture(regular_polygon(v(12.0, 8.0), 1.1, 8, std::f64::consts::PI / 8.0)));
    o.push(furniture(rect(10.0, 1.0, 14.0, 1.6)));
    o.push(furniture(rect(8.8, 11.3, 9.2, 11.7)));
    o.push(furniture(rect(15.4, 4.0, 16.4, 6.0)));
    // (a) lower-left office: desk, shelf, cabinet.
    o.push(furniture(rect(0.3, 0.3, 2.3, 1.1)));
    o.push(furniture(rect(0.05, 2.5, 0.45, 5.5)));
    o.push(furniture(rect(5.5, 5.2, 6.9, 5.9)));
    // Store room (middle left, not a labelled place): shelving rows.
    o.push(furniture(rect(1.0, 6.8, 5.0, 7.2)));
    o.push(furniture(rect(1.0, 8.6, 5.0, 9.0)));
    // (d) upper-left office, furnished like (a).
    o.push(furniture(rect(0.3, 14.9, 2.3, 15.7)));
    o.push(furniture(rect(0.05, 10.5, 0.45, 13.5)));
    o.push(furniture(rect(5.5, 10.1, 6.9, 10.8)));
    // (b) lower-right meeting room: a large table.
    o.push(furniture(rect(19.0, 1.5, 22.5, 3.5)));
    // (c) middle-right office, furnished like (a) and (d).
    o.push(furniture(rect(21.7, 9.6, 23.7, 10.4)));
    o.push(furniture(rect(23.55, 6.0, 23.95, 9.0)));
    o.push(furniture(rect(17.1, 5.6, 18.5, 6.3)));
    // Upper-right lab (not a labelled place): benches.
    o.push(furniture(rect(18.5, 14.8, 23.5, 15.6)));
    o.push(furniture(rect(20.0, 12.0, 23.0, 12.8)));
    let places = vec![
        place("a", "lower-left room", rect(0.0, 0.0, 7.0, 6.0)),
        place("b", "lower-right room", rect(17.0, 0.0, 24.0, 5.5)),
        place("c", "middle-right room", rect(17.0, 5.5, 24.0, 10.5)),
        place("d", "upper-left room", rect(0.0, 10.0, 7.0, 16.0)),
        place("e", "area left of the octagonal table", rect(7.0, 4.0, 10.8, 12.0)),
        place("f", "area right of the octagonal table", rect(13.2, 4.0, 17.0, 12.0)),
    ];
    // Rooms open onto the common area; (e) and (f) meet around the table.
    let adjacency = normalise_adjacency([(0, 4), (3, 4), (1, 5), (2, 5), (4, 5)]);
    World { name: "office".into(), geometry: Geometry::Vector(VectorMap::new(o)), places, adjacency }
}

/// The four-room world of the paper's Figure 7: A (6 x 5 m) and C (6 x 5 m) side by side at the bottom,
/// B (5 x 5 m) above A and D (5 x 5 m) above C, solid building between B and D. Doors connect
/// B - A - C - D. A (a large table and a row of cabinets) and C (a partition wall and an L-shaped counter)
/// are distinctive; B and D are identical (same size, same door position, same shelf). With `closed` every
/// door is shut, so no sonar sees into a neighbouring room.
pub fn four_rooms(closed: bool) -> World {
    let open = !closed;
    let mut o = Vec::new();
    // A | C along x = 6, door in the lower half.
    o.push(wall(vec![v(0.0, 5.0), v(0.0, 0.0), v(12.0, 0.0), v(12.0, 5.0)]));
    // The top walls of A and C outside B's and D's floors (which carry the doors).
    for (a, b) in [(0.0, 0.5), (5.5, 6.5), (11.5, 12.0)] {
        o.push(wall(vec![v(a, 5.0), v(b, 5.0)]));
    }
    wall_with_doors(v(6.0, 0.0), v(6.0, 5.0), &[(2.0, 1.0)], open, &mut o);
    // B over A and D over C: 5 x 5 m boxes, each with its door 2 m along its floor.
    for x0 in [0.5, 6.5] {
        o.push(wall(vec![v(x0, 5.0), v(x0, 10.0), v(x0 + 5.0, 10.0), v(x0 + 5.0, 5.0)]));
        wall_with_doors(v(x0, 5.0), v(x0 + 5.0, 5.0), &[(2.0, 1.0)], open, &mut o);
        // The same shelf against the top wall.
        o.push(furniture(rect(x0 + 1.0, 9.5, x0 + 3.0, 9.9)));
    }
    // A: a large table and a row of cabinets along the left wall.
    o.push(furniture(rect(2.2, 1.6, 4.2, 2.8)));
    o.push(furniture(rect(0.05, 0.5, 0.65, 4.0)));
    // C: a partition wall from the floor and an L-shaped counter in the lower-right corner.
    o.push(wall(vec![v(9.0, 0.0), v(9.0, 2.6)]));
    o.push(furniture(vec![
        v(10.2, 0.05),
        v(11.95, 0.05),
        v(11.95, 3.2),
        v(11.35, 3.2),
        v(11.35, 0.65),
        v(10.2, 0.65),
    ]));
    let places = vec![
        place("A", "lower-left room (table, cabinets)", rect(0.0, 0.0, 6.0, 5.0)),
        place("B", "upper-left room (same as D)", rect(0.5, 5.0, 5.5, 10.0)),
        place("C", "lower-right room (partition, L-shaped counter)", rect(6.0, 0.0, 12.0, 5.0)),
        place("D", "upper-right room (same as B)", rect(6.5, 5.0, 11.5, 10.0)),
    ];
    let adjacency = normalise_adjacency([(1, 0), (0, 2), (2, 3)]);
    World {
        name: if closed { "four-rooms-closed" } else { "four-rooms" }.into(),
        geometry: Geometry::Vector(VectorMap::new(o)),
        places,
        adjacency,
    }
}

/// A generated building of `rooms` rooms (1 to [`MAX_BUILDING_ROOMS`]) in rows on both sides of
/// horizontal corridors, all corridors joined by a hall on the left. Room sizes (3-6 m wide, 4-6 m deep),
/// door positions and furniture vary with `seed`. Places: `room-001`... then `corridor-1`... and `hall`.
pub fn building(rooms: usize, seed: u64) -> Result<World> {
    if rooms == 0 || rooms > MAX_BUILDING_ROOMS {
        return Err(crate::error::invalid(
            "building rooms",
            rooms,
            format!("must be 1 to {MAX_BUILDING_ROOMS}"),
        ));
    }
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let per_row = ((rooms as f64).sqrt().ceil() as usize).clamp(1, 30);
    let rows = rooms.div_ceil(per_row);
    let corridor_w = 2.0;
    let hall_w = 2.5;
    let mut o = Vec::new();
    let mut places = Vec::new();
    let mut room_corridor = Vec::new();
    let mut corridors: Vec<(f64, f64, f64)> = Vec::new(); // (y0, y1, x_end)
    let mut y = 0.0;
    for c in 0..rows.div_ceil(2) {
        // The row below the corridor (doors in its top wall), the corridor, the row above.
        let depth_below = rng.random_range(4.0..6.0);
        let depth_above = rng.random_range(4.0..6.0);
        let y_cor = y + depth_below;
        let y_above = y_cor + corridor_w;
        let mut row_ends = [0.0_f64; 2];
        for (side, y0, depth) in [(0usize, y, depth_below), (1, y_above, depth_above)] {
            if 2 * c + side >= rows {
                continue;
            }
            let n_here = per_row.min(rooms - room_corridor.len());
            let mut x = 0.0;
            for _ in 0..n_here {
                let w: f64 = rng.random_range(3.0..6.0);
                let (x0, x1, y1) = (x, x + w, y0 + depth);
                let door_off = rng.random_range(0.3..(w - 1.3));
                let (corr_y, back_y) = if side == 0 { (y1, y0) } else { (y0, y1) };
                wall_with_doors(v(x0, corr_y), v(x1, corr_y), &[(door_off, 1.0)], true, &mut o);
                o.push(wall(vec![v(x0, back_y), v(x1, back_y)]));
                o.push(wall(vec![v(x0, y0), v(x0, y1)]));
                o.push(wall(vec![v(x1, y0), v(x1, y1)]));
                // A desk against the back wall, and sometimes a shelf on a side wall.
                let dw = rng.random_range(1.0..2.0_f64).min(w - 1.0);
                let dd = rng.random_range(0.6..0.8);
                let dx = rng.random_range((x0 + 0.1)..(x1 - dw - 0.1));
                let (dy0, dy1) = if side == 0 {
                    (back_y + 0.05, back_y + 0.05 + dd)
                } else {
                    (back_y - 0.05 - dd, back_y - 0.05)
                };
                o.push(furniture(rect(dx, dy0, dx + dw, dy1)));
                if rng.random_bool(0.5) {
                    let sx = if rng.random_bool(0.5) { x0 + 0.05 } else { x1 - 0.45 };
                    o.push(furniture(rect(sx, y0 + depth * 0.3, sx + 0.4, y0 + depth * 0.7)));
                }
                let no = room_corridor.len() + 1;
                places.push(place(
                    &format!("room-{no:03}"),
                    &format!("generated room {no} ({w:.1} x {depth:.1} m)"),
                    rect(x0, y0, x1, y1),
                ));
                room_corridor.push(c);
                x = x1;
            }
            row_ends[side] = x;
        }
        let x_end = row_ends[0].max(row_ends[1]).max(3.0);
        // Close the corridor beyond the shorter row, and at its far end.
        for (end, wy) in [(row_ends[0], y_cor), (row_ends[1], y_above)] {
            if end < x_end {
                o.push(wall(vec![v(end, wy), v(x_end, wy)]));
            }
        }
        o.push(wall(vec![v(x_end, y_cor), v(x_end, y_above)]));
        corridors.push((y_cor, y_above, x_end));
        y = if 2 * c + 1 < rows { y_above + depth_above } else { y_above };
    }
    // The hall on the left joins every corridor: x = 0 is solid except at the corridor mouths.
    let total_h = y;
    let mut s = 0.0;
    for &(y0, y1, _) in &corridors {
        if y0 > s {
            o.push(wall(vec![v(0.0, s), v(0.0, y0)]));
        }
        s = y1;
    }
    if s < total_h {
        o.push(wall(vec![v(0.0, s), v(0.0, total_h)]));
    }
    o.push(wall(vec![v(0.0, 0.0), v(-hall_w, 0.0), v(-hall_w, total_h), v(0.0, total_h)]));
    let n_rooms = places.len();
    for (c, &(y0, y1, x_end)) in corridors.iter().enumerate() {
        places.push(place(&format!("corridor-{}", c + 1), "corridor", rect(0.0, y0, x_end, y1)));
    }
    let hall = places.len();
    places.push(place("hall", "hall joining the corridors", rect(-hall_w, 0.0, 0.0, total_h)));
    let adjacency = room_corridor
        .iter()
        .enumerate()
        .map(|(r, &c)| (r, n_rooms + c))
        .chain((0..corridors.len()).map(|c| (n_rooms + c, hall)));
    Ok(World {
        name: format!("building:{rooms}"),
        geometry: Geometry::Vector(VectorMap::new(o)),
        places,
        adjacency: normalise_adjacency(adjacency),
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn builtins_have_their_places() {
        assert_eq!(office().places.len(), 6);
        let f = four_rooms(false);
        let names: Vec<&str> = f.places.iter().map(|p| p.name.as_str()).collect();
        assert_eq!(names, ["A", "B", "C", "D"]);
        // B - A - C - D
        assert_eq!(f.adjacency, vec![(0, 1), (0, 2), (2, 3)]);
    }

    #[test]
    fn building_has_n_rooms_and_connected_topology() {
        for n in [1, 7, 40, 300] {
            let w = building(n, 3).unwrap_or_else(|e| panic!("{e}"));
            let rooms = w.places.iter().filter(|p| p.name.starts_with("room-")).count();
            assert_eq!(rooms, n);
            // Every place reaches the hall.
            let mut seen = vec![false; w.places.len()];
            let mut stack = vec![w.places.len() - 1];
            while let Some(i) = stack.pop() {
                if !std::mem::replace(&mut seen[i], true) {
                    stack.extend(w.neighbours(i));
                }
            }
            assert!(seen.iter().all(|&s| s), "building:{n} is not connected");
        }
        assert!(building(0, 1).is_err());
    }

    #[test]
    fn unknown_world_names_the_known_ones() {
        let e = world_by_name("offfice", None).err().map(|e| e.to_string()).unwrap_or_default();
        assert!(e.contains("offfice") && e.contains("four-rooms"), "{e}");
    }
}
