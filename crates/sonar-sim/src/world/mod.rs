//! Worlds: geometry that answers ray casts, and the labelled places inside it.
//!
//! Two kinds of geometry stand behind one [`RayCaster`] interface: [`VectorMap`] (wall segments,
//! furniture polygons, doors) and [`RasterMap`] (a ROS map_server occupancy image). A [`World`] adds
//! named [`Place`]s and which places connect through doors.

mod builtin;
mod raster;
mod vector;

pub use builtin::{building, builtin_names, four_rooms, office, world_by_name, MAX_BUILDING_ROOMS};
pub use raster::{load_furnished_map_world, load_map_world, RasterMap, MIN_PLACE_AREA_M2};
pub use vector::{Obstacle, ObstacleKind, VectorMap};

use crate::error::{Result, SimError};
use crate::geom::point_in_polygon;
use rand::Rng;
use sensorlog::Vec2;
use serde::Serialize;

/// Where a ray met a surface.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Hit {
    /// Distance from the ray origin, metres.
    pub distance_m: f64,
    /// Unit surface normal at the hit, facing the side the ray came from.
    pub normal: Vec2,
}

impl Hit {
    /// The angle between the ray and the surface, radians: pi/2 for a head-on hit, near 0 for a grazing one.
    pub fn grazing_angle_rad(&self, dir: Vec2) -> f64 {
        dir.dot(self.normal).abs().min(1.0).asin()
    }
}

/// Geometry that answers ray casts.
pub trait RayCaster: Send + Sync {
    /// The nearest surface along the ray from `origin` in unit direction `dir`, closer than `max_range_m`.
    fn cast(&self, origin: Vec2, dir: Vec2, max_range_m: f64) -> Option<Hit>;
    /// Whether a disc of `radius_m` around `p` is free of obstacles (and inside the known map).
    fn is_clear(&self, p: Vec2, radius_m: f64) -> bool;
    /// The axis-aligned bounds of the geometry, (min, max), metres.
    fn bounds(&self) -> (Vec2, Vec2);
}

/// The geometry of a world.
#[derive(Debug, Clone)]
pub enum Geometry {
    /// Segments and polygons.
    Vector(VectorMap),
    /// An occupancy image.
    Raster(RasterMap),
}

impl RayCaster for Geometry {
    fn cast(&self, origin: Vec2, dir: Vec2, max_range_m: f64) -> Option<Hit> {
        match self {
            Geometry::Vector(v) => v.cast(origin, dir, max_range_m),
            Geometry::Raster(r) => r.cast(origin, dir, max_range_m),
        }
    }
    fn is_clear(&self, p: Vec2, radius_m: f64) -> bool {
        match self {
            Geometry::Vector(v) => v.is_clear(p, radius_m),
            Geometry::Raster(r) => r.is_clear(p, radius_m),
        }
    }
    fn bounds(&self) -> (Vec2, Vec2) {
        match self {
            Geometry::Vector(v) => v.bounds(),
            Geometry::Raster(r) => r.bounds(),
        }
    }
}

impl Geometry {
    /// The part of the world a picture shows: a raster plan's known cells ([`RasterMap::known_bounds`]),
    /// a vector world's bounds.
    pub fn drawn_bounds(&self) -> (Vec2, Vec2) {
        match self {
            Geometry::Vector(v) => v.bounds(),
            Geometry::Raster(r) => r.known_bounds(),
        }
    }
}

/// The region a place covers.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub enum Region {
    /// A simple polygon, metres, counter-clockwise.
    Polygon(Vec<Vec2>),
    /// The cells of a raster map carrying this label (see [`RasterMap::label_at`]).
    Label(u32),
}

/// A named place: a contiguous set of positions.
#[derive(Debug, Clone, Serialize)]
pub struct Place {
    /// Short name, unique in the world (for example `a` or `room-07`).
    pub name: String,
    /// A longer human description.
    pub description: String,
    /// The region.
    pub region: Region,
    /// Bounding box of the region, (min, max), metres.
    pub bbox: (Vec2, Vec2),
    /// Area of the region, square metres.
    pub area_m2: f64,
}

/// A world: geometry, places and their adjacency.
#[derive(Debug, Clone)]
pub struct World {
    /// Name (built-in name, `building:N`, or the map file's stem).
    pub name: String,
    /// The geometry.
    pub geometry: Geometry,
    /// The places, in a fixed order.
    pub places: Vec<Place>,
    /// Pairs of place indices `(i, j)`, `i < j`, that connect through a door, sorted.
    pub adjacency: Vec<(usize, usize)>,
}

impl World {
    /// The world with every length multiplied by `factor` (raster resolution and origin, polygon
    /// corners, bounding boxes, areas): a plan read at a corrected scale.
    pub fn scaled(&self, factor: f64) -> Result<World> {
        if !(factor.is_finite() && factor > 0.0) {
            return Err(crate::error::invalid("plan scale", factor, "must be a positive number"));
        }
        let geometry = match &self.geometry {
            Geometry::Raster(r) => Geometry::Raster(r.scaled(factor)),
            Geometry::Vector(_) => {
                return Err(crate::error::invalid("plan scale", factor, "only a raster plan can be rescaled"))
            }
        };
        let places = self
            .places
            .iter()
            .map(|p| Place {
                bbox: (p.bbox.0 * factor, p.bbox.1 * factor),
                area_m2: p.area_m2 * factor * factor,
                ..p.clone()
            })
            .collect();
        Ok(World { name: self.name.clone(), geometry, places, adjacency: self.adjacency.clone() })
    }

    /// Whether position `p` lies inside place `index`.
    pub fn place_contains(&self, index: usize, p: Vec2) -> bool {
        let Some(place) = self.places.get(index) else {
            return false;
        };
        match (&place.region, &self.geometry) {
            (Region::Polygon(poly), _) => point_in_polygon(p, poly),
            (Region::Label(l), Geometry::Raster(r)) => r.label_at(p) == Some(*l),
            (Region::Label(_), Geometry::Vector(_)) => false,
        }
    }

    /// The index of the place named `name`.
    pub fn place_index(&self, name: &str) -> Result<usize> {
        self.places.iter().position(|p| p.name == name).ok_or_else(|| SimError::UnknownPlace {
            world: self.name.clone(),
            place: name.to_string(),
            known: self.places.iter().map(|p| p.name.as_str()).collect::<Vec<_>>().join(", "),
        })
    }

    /// The index of the place containing `p`, if any.
    pub fn place_at(&self, p: Vec2) -> Option<usize> {
        (0..self.places.len()).find(|&i| self.place_contains(i, p))
    }

    /// Places adjacent to place `index`, sorted.
    pub fn neighbours(&self, index: usize) -> Vec<usize> {
        let mut v: Vec<usize> = self
            .adjacency
            .iter()
            .filter_map(|&(a, b)| {
                if a == index {
                    Some(b)
                } else if b == index {
                    Some(a)
                } else {
                    None
                }
            })
            .collect();
        v.sort_unstable();
        v
    }

    /// Whether a robot of `radius_m` may stand at `p` in place `index`.
    pub fn is_free_in_place(&self, index: usize, p: Vec2, radius_m: f64) -> bool {
        self.place_contains(index, p) && self.geometry.is_clear(p, radius_m)
    }

    /// Draws a position uniformly from place `index` that keeps `radius_m` clear of every obstacle.
    ///
    /// Rejection sampling inside the place's bounding box, at most `max_attempts` tries.
    pub fn sample_position<R: Rng + ?Sized>(
        &self,
        index: usize,
        radius_m: f64,
        rng: &mut R,
        max_attempts: usize,
    ) -> Result<Vec2> {
        let place = self.places.get(index).ok_or_else(|| SimError::UnknownPlace {
            world: self.name.clone(),
            place: format!("#{index}"),
            known: format!("{} places", self.places.len()),
        })?;
        let (lo, hi) = place.bbox;
        for _ in 0..max_attempts {
            let p = Vec2::new(
                lo.x + (hi.x - lo.x) * rng.random::<f64>(),
                lo.y + (hi.y - lo.y) * rng.random::<f64>(),
            );
            if self.is_free_in_place(index, p, radius_m) {
                return Ok(p);
            }
        }
        Err(SimError::NoFreePose { place: place.name.clone(), clearance_m: radius_m, attempts: max_attempts })
    }
}

/// Sorted, deduplicated `(i, j)` pairs with `i < j`.
pub(crate) fn normalise_adjacency(pairs: impl IntoIterator<Item = (usize, usize)>) -> Vec<(usize, usize)> {
    let mut v: Vec<(usize, usize)> =
        pairs.into_iter().filter(|(a, b)| a != b).map(|(a, b)| (a.min(b), a.max(b))).collect();
    v.sort_unstable();
    v.dedup();
    v
}
