//! A transform buffer in the manner of tf2: stamped transforms between named frames, chained along the
//! frame tree, interpolated at the time asked for (linear translation, slerp rotation), static transforms
//! holding for all time.
//!
//! Where tf2 refuses any extrapolation, this buffer holds the nearest sample for up to a tolerance
//! before the first or after the last sample of an edge (so that a scan stamped a few milliseconds
//! before the first `/tf` is usable), and refuses to interpolate across a gap longer than `max_gap_ns`
//! (a recorder that dropped messages). Every refusal says which edge and which time.
//!
//! ```
//! use nalgebra::{Isometry3, Translation3, UnitQuaternion};
//! use sensorlog::tf::TransformBuffer;
//!
//! let mut tf = TransformBuffer::new(50_000_000, 1_000_000_000);
//! let at = |x: f64| Isometry3::from_parts(Translation3::new(x, 0.0, 0.0), UnitQuaternion::identity());
//! tf.push("odom", "base_footprint", 1_000_000_000, at(1.0))?;
//! tf.push("odom", "base_footprint", 1_100_000_000, at(2.0))?;
//! tf.set_static("base_footprint", "base_link", at(0.0))?;
//! tf.set_static("base_link", "laser", at(0.25))?;
//! let odom_from_laser = tf.lookup("odom", "laser", 1_050_000_000)?;
//! assert!((odom_from_laser.translation.x - 1.75).abs() < 1e-12);
//! # Ok::<(), sensorlog::tf::TfError>(())
//! ```

use nalgebra::Isometry3;
use std::collections::{HashMap, HashSet};

/// Why a transform could not be stored or looked up.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum TfError {
    /// A frame no transform mentions.
    #[error("frame '{0}' is not in the transform tree")]
    UnknownFrame(String),
    /// Two frames in different trees.
    #[error("frames '{target}' and '{from}' are not connected by transforms")]
    NotConnected {
        /// The frame asked for.
        target: String,
        /// The frame asked from.
        from: String,
    },
    /// A child that already has another parent (tf2 allows one).
    #[error("frame '{child}' already has parent '{existing}'; a transform from '{parent}' is refused")]
    TwoParents {
        /// The child frame.
        child: String,
        /// Its parent so far.
        existing: String,
        /// The parent of the refused transform.
        parent: String,
    },
    /// A transform whose parent and child are the same frame, or a loop in the tree.
    #[error("transform {parent} -> {child} would make a loop")]
    Loop {
        /// Parent frame.
        parent: String,
        /// Child frame.
        child: String,
    },
    /// A lookup earlier than an edge's first sample by more than the tolerance.
    #[error("{parent} -> {child} at {stamp_ns} ns: before its first transform ({first_ns} ns)")]
    BeforeFirst {
        /// Parent frame of the edge.
        parent: String,
        /// Child frame of the edge.
        child: String,
        /// The time asked for.
        stamp_ns: u64,
        /// The edge's first sample.
        first_ns: u64,
    },
    /// A lookup later than an edge's last sample by more than the tolerance.
    #[error("{parent} -> {child} at {stamp_ns} ns: after its last transform ({last_ns} ns)")]
    AfterLast {
        /// Parent frame of the edge.
        parent: String,
        /// Child frame of the edge.
        child: String,
        /// The time asked for.
        stamp_ns: u64,
        /// The edge's last sample.
        last_ns: u64,
    },
    /// A lookup between two samples farther apart than the buffer's largest gap.
    #[error("{parent} -> {child} at {stamp_ns} ns: in a gap of {gap_ns} ns between transforms")]
    Gap {
        /// Parent frame of the edge.
        parent: String,
        /// Child frame of the edge.
        child: String,
        /// The time asked for.
        stamp_ns: u64,
        /// The gap's length.
        gap_ns: u64,
    },
}

/// Shorthand for results of this module.
pub type Result<T, E = TfError> = std::result::Result<T, E>;

#[derive(Debug, Clone)]
enum Samples {
    Static(Isometry3<f64>),
    /// Sorted by time, one sample per time.
    Dynamic(Vec<(u64, Isometry3<f64>)>),
}

#[derive(Debug, Clone)]
struct Edge {
    parent: String,
    samples: Samples,
}

/// Stamped transforms between frames: each frame has at most one parent, by a static transform or by
/// a time series of them. `parent_from_child` everywhere: a transform maps the child's coordinates
/// into the parent's (a ROS `TransformStamped` with `header.frame_id` = parent).
#[derive(Debug, Clone)]
pub struct TransformBuffer {
    edges: HashMap<String, Edge>,
    /// Every frame that is some edge's parent, with how many children it has: a frame without children
    /// cannot close a loop, and [`TransformBuffer::has_frame`] is a lookup, not a scan of the edges.
    parents: HashMap<String, usize>,
    tolerance_ns: u64,
    max_gap_ns: u64,
}

impl TransformBuffer {
    /// An empty buffer holding the nearest sample for up to `tolerance_ns` outside an edge's samples, and
    /// interpolating across gaps of at most `max_gap_ns`.
    pub fn new(tolerance_ns: u64, max_gap_ns: u64) -> Self {
        Self { edges: HashMap::new(), parents: HashMap::new(), tolerance_ns, max_gap_ns }
    }

    fn edge_for(&mut self, parent: &str, child: &str, is_static: bool) -> Result<&mut Edge> {
        if parent == child {
            return Err(TfError::Loop { parent: parent.into(), child: child.into() });
        }
        let exists = self.edges.get(child).map(|e| e.parent == parent);
        // A new edge closes a loop only if `child` is above `parent`, which needs `child` to have
        // children: walking up is needed only then (an edge already there was checked when it came).
        if exists.is_none() && self.parents.contains_key(child) && self.is_ancestor(child, parent) {
            return Err(TfError::Loop { parent: parent.into(), child: child.into() });
        }
        if exists.is_none() {
            *self.parents.entry(parent.to_string()).or_insert(0) += 1;
        }
        let edge = self.edges.entry(child.to_string()).or_insert_with(|| Edge {
            parent: parent.to_string(),
            samples: if is_static {
                Samples::Static(Isometry3::identity())
            } else {
                Samples::Dynamic(Vec::new())
            },
        });
        if edge.parent != parent {
            return Err(TfError::TwoParents {
                child: child.into(),
                existing: edge.parent.clone(),
                parent: parent.into(),
            });
        }
        Ok(edge)
    }

    /// Whether `ancestor` is `frame` or above it in the tree.
    fn is_ancestor(&self, ancestor: &str, frame: &str) -> bool {
        let mut f = frame;
        for _ in 0..=self.edges.len() {
            if f == ancestor {
                return true;
            }
            match self.edges.get(f) {
                Some(e) => f = &e.parent,
                None => return false,
            }
        }
        false
    }

    /// Stores a static transform (holds for all time; a later one replaces it).
    pub fn set_static(&mut self, parent: &str, child: &str, parent_from_child: Isometry3<f64>) -> Result<()> {
        let edge = self.edge_for(parent, child, true)?;
        edge.samples = Samples::Static(parent_from_child);
        Ok(())
    }

    /// Stores a transform at `stamp_ns` (a later sample at the same time replaces the earlier; samples may
    /// arrive out of order). A dynamic sample on a static edge makes it dynamic from then on.
    pub fn push(
        &mut self,
        parent: &str,
        child: &str,
        stamp_ns: u64,
        parent_from_child: Isometry3<f64>,
    ) -> Result<()> {
        let edge = self.edge_for(parent, child, false)?;
        if let Samples::Static(_) = edge.samples {
            edge.samples = Samples::Dynamic(Vec::new());
        }
        let Samples::Dynamic(v) = &mut edge.samples else { unreachable!("made dynamic above") };
        match v.last() {
            Some(&(t, _)) if t < stamp_ns => v.push((stamp_ns, parent_from_child)),
            None => v.push((stamp_ns, parent_from_child)),
            _ => match v.binary_search_by_key(&stamp_ns, |s| s.0) {
                Ok(i) => v[i].1 = parent_from_child,
                Err(i) => v.insert(i, (stamp_ns, parent_from_child)),
            },
        }
        Ok(())
    }

    /// Whether any transform names `frame`, as parent or child.
    pub fn has_frame(&self, frame: &str) -> bool {
        self.edges.contains_key(frame) || self.parents.contains_key(frame)
    }

    /// The frames the buffer knows, sorted.
    pub fn frames(&self) -> Vec<String> {
        let mut v: Vec<String> = self.edges.iter().flat_map(|(c, e)| [c.clone(), e.parent.clone()]).collect();
        v.sort();
        v.dedup();
        v
    }

    /// The latest time at which every dynamic edge from `frame` up to its root has a sample (`None`
    /// when one has none; `u64::MAX` when the chain is static).
    pub fn latest_along(&self, frame: &str) -> Option<u64> {
        let mut latest = u64::MAX;
        let mut f = frame;
        for _ in 0..=self.edges.len() {
            let Some(e) = self.edges.get(f) else { return Some(latest) };
            if let Samples::Dynamic(v) = &e.samples {
                latest = latest.min(v.last()?.0);
            }
            f = &e.parent;
        }
        Some(latest)
    }

    /// Whether every edge between `target` and `source` is static (so a lookup between them is the same
    /// at every time). False when they are not connected.
    pub fn is_static_between(&self, target: &str, source: &str) -> bool {
        let (up_t, up_s) = (self.chain(target), self.chain(source));
        let above_t: HashSet<&str> = up_t.iter().copied().collect();
        let Some(common) = up_s.iter().position(|f| above_t.contains(f)) else { return false };
        let t_links = up_t.iter().position(|f| *f == up_s[common]).unwrap_or(0);
        up_s[..common]
            .iter()
            .chain(&up_t[..t_links])
            .all(|c| matches!(self.edges.get(*c).map(|e| &e.samples), Some(Samples::Static(_))))
    }

    /// `parent_from_child` of the edge above `child` at `stamp_ns`.
    fn edge_at(&self, child: &str, e: &Edge, stamp_ns: u64) -> Result<Isometry3<f64>> {
        let v = match &e.samples {
            Samples::Static(iso) => return Ok(*iso),
            Samples::Dynamic(v) => v,
        };
        let names = || (e.parent.clone(), child.to_string());
        let (first, last) = match (v.first(), v.last()) {
            (Some(f), Some(l)) => (f, l),
            _ => return Err(TfError::UnknownFrame(child.into())),
        };
        if stamp_ns <= first.0 {
            if first.0 - stamp_ns > self.tolerance_ns {
                let (parent, child) = names();
                return Err(TfError::BeforeFirst { parent, child, stamp_ns, first_ns: first.0 });
            }
            return Ok(first.1);
        }
        if stamp_ns >= last.0 {
            if stamp_ns - last.0 > self.tolerance_ns {
                let (parent, child) = names();
                return Err(TfError::AfterLast { parent, child, stamp_ns, last_ns: last.0 });
            }
            return Ok(last.1);
        }
        let i = v.partition_point(|s| s.0 <= stamp_ns);
        let ((t0, a), (t1, b)) = (v[i - 1], v[i]);
        if t0 == stamp_ns {
            return Ok(a);
        }
        if t1 - t0 > self.max_gap_ns {
            let (parent, child) = names();
            return Err(TfError::Gap { parent, child, stamp_ns, gap_ns: t1 - t0 });
        }
        let s = (stamp_ns - t0) as f64 / (t1 - t0) as f64;
        // Antipodal rotations (half a turn apart) have no unique slerp; hold the nearer sample.
        Ok(a.try_lerp_slerp(&b, s, 1e-9).unwrap_or(if s < 0.5 { a } else { b }))
    }

    /// The frames from `frame` up to its root, `frame` first.
    fn chain<'a>(&'a self, frame: &'a str) -> Vec<&'a str> {
        let mut out = vec![frame];
        let mut f = frame;
        while let Some(e) = self.edges.get(f) {
            if out.len() > self.edges.len() {
                break;
            }
            f = &e.parent;
            out.push(f);
        }
        out
    }

    /// `root_from_frame` for the first `n` links of `chain`.
    fn compose_up(&self, chain: &[&str], n: usize, stamp_ns: u64) -> Result<Isometry3<f64>> {
        let mut acc = Isometry3::identity();
        for child in &chain[..n] {
            let e = &self.edges[*child];
            acc = self.edge_at(child, e, stamp_ns)? * acc;
        }
        Ok(acc)
    }

    /// `target_from_source` at `stamp_ns`: maps coordinates in `source` into `target`.
    pub fn lookup(&self, target: &str, source: &str, stamp_ns: u64) -> Result<Isometry3<f64>> {
        for f in [target, source] {
            if !self.has_frame(f) {
                return Err(TfError::UnknownFrame(f.into()));
            }
        }
        let up_t = self.chain(target);
        let up_s = self.chain(source);
        // A set, so that two deep chains meet in linear time.
        let above_t: HashSet<&str> = up_t.iter().copied().collect();
        let common = up_s
            .iter()
            .position(|f| above_t.contains(f))
            .ok_or_else(|| TfError::NotConnected { target: target.into(), from: source.into() })?;
        let ancestor = up_s[common];
        let t_links = up_t.iter().position(|f| *f == ancestor).unwrap_or(0);
        let ancestor_from_source = self.compose_up(&up_s, common, stamp_ns)?;
        let ancestor_from_target = self.compose_up(&up_t, t_links, stamp_ns)?;
        Ok(ancestor_from_target.inverse() * ancestor_from_source)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::{Translation3, UnitQuaternion, Vector3};
    use std::f64::consts::{FRAC_PI_2, PI};

    fn iso(x: f64, y: f64, yaw: f64) -> Isometry3<f64> {
        Isometry3::from_parts(Translation3::new(x, y, 0.0), UnitQuaternion::from_euler_angles(0.0, 0.0, yaw))
    }

    fn ok<T, E: std::fmt::Display>(r: std::result::Result<T, E>) -> T {
        r.unwrap_or_else(|e| panic!("{e}"))
    }

    #[test]
    fn deep_chains_compose_and_still_refuse_loops() {
        // 50,000 frames in a line, each 1 cm beyond its parent, added from the root down and a second
        // branch from the leaf up: every lookup composes the whole chain (this was quadratic: the two
        // chains met by a linear search of one inside the other, and every push walked to the root).
        let n = 50_000;
        let mut tf = TransformBuffer::new(0, 1_000);
        for i in 0..n {
            ok(tf.set_static(&format!("f{i}"), &format!("f{}", i + 1), iso(0.01, 0.0, 0.0)));
        }
        for i in (0..n).rev() {
            ok(tf.push(&format!("g{}", i + 1), &format!("g{i}"), 5, iso(0.0, 0.02, 0.0)));
        }
        ok(tf.set_static("f0", &format!("g{n}"), iso(0.0, 0.0, 0.0)));
        assert!(tf.has_frame("f0") && tf.has_frame(&format!("f{n}")) && !tf.has_frame("h"));
        let m = ok(tf.lookup(&format!("f{n}"), "g0", 5));
        // g0 is n * 2 cm up from the root in y; the leaf f_n is n cm along x.
        let expect = Vector3::new(-0.01 * n as f64, 0.02 * n as f64, 0.0);
        assert!((m.translation.vector - expect).norm() < 1e-6, "{:?}", m.translation);
        assert!(
            !tf.is_static_between(&format!("f{n}"), "g0") && tf.is_static_between("f0", &format!("f{n}"))
        );
        // Closing the line into a loop is refused at either end, and a second parent too.
        assert!(matches!(
            tf.set_static(&format!("f{n}"), "f0", iso(0.0, 0.0, 0.0)),
            Err(TfError::Loop { .. })
        ));
        assert!(matches!(tf.push("g0", "f0", 5, iso(0.0, 0.0, 0.0)), Err(TfError::Loop { .. })));
        assert!(matches!(tf.set_static("f7", "f3", iso(0.0, 0.0, 0.0)), Err(TfError::TwoParents { .. })));
    }

    #[test]
    fn interpolates_translation_linearly_and_rotation_by_slerp() {
        let mut tf = TransformBuffer::new(0, 1_000);
        ok(tf.push("odom", "base", 100, iso(0.0, 0.0, 0.0)));
        ok(tf.push("odom", "base", 200, iso(2.0, 4.0, FRAC_PI_2)));
        let m = ok(tf.lookup("odom", "base", 125));
        // A quarter of the way: (0.5, 1.0), a quarter of 90 degrees.
        assert!((m.translation.vector - Vector3::new(0.5, 1.0, 0.0)).norm() < 1e-12);
        assert!((m.rotation.euler_angles().2 - FRAC_PI_2 / 4.0).abs() < 1e-12);
        // The inverse lookup is the inverse.
        let inv = ok(tf.lookup("base", "odom", 125));
        assert!((inv * m).translation.vector.norm() < 1e-12);
    }

    #[test]
    fn chains_through_static_and_dynamic_edges_to_a_common_ancestor() {
        let mut tf = TransformBuffer::new(0, 1_000);
        ok(tf.push("odom", "base_footprint", 10, iso(1.0, 0.0, FRAC_PI_2)));
        ok(tf.set_static("base_footprint", "base_link", iso(0.0, 0.0, 0.0)));
        ok(tf.set_static("base_link", "laser", iso(0.5, 0.0, 0.0)));
        ok(tf.set_static("base_link", "sonar", iso(0.0, 0.3, PI)));
        // The laser half a metre ahead of a robot at (1, 0) facing +y: at (1, 0.5).
        let l = ok(tf.lookup("odom", "laser", 10));
        assert!((l.translation.vector - Vector3::new(1.0, 0.5, 0.0)).norm() < 1e-12);
        // Laser to sonar through base_link: the sonar at (-0.5, 0.3) in the laser frame, facing back.
        let s = ok(tf.lookup("laser", "sonar", 10));
        assert!((s.translation.vector - Vector3::new(-0.5, 0.3, 0.0)).norm() < 1e-12);
        assert!((s.rotation.angle() - PI).abs() < 1e-12);
        assert!(tf.is_static_between("base_footprint", "laser") && tf.is_static_between("laser", "sonar"));
        assert!(!tf.is_static_between("odom", "laser") && !tf.is_static_between("laser", "nowhere"));
    }

    #[test]
    fn holds_the_nearest_sample_within_the_tolerance_and_refuses_beyond() {
        let mut tf = TransformBuffer::new(10, 50);
        ok(tf.push("odom", "base", 100, iso(1.0, 0.0, 0.0)));
        ok(tf.push("odom", "base", 140, iso(2.0, 0.0, 0.0)));
        ok(tf.push("odom", "base", 300, iso(3.0, 0.0, 0.0)));
        assert!((ok(tf.lookup("odom", "base", 90)).translation.x - 1.0).abs() < 1e-12);
        assert!((ok(tf.lookup("odom", "base", 310)).translation.x - 3.0).abs() < 1e-12);
        assert!(matches!(tf.lookup("odom", "base", 89), Err(TfError::BeforeFirst { first_ns: 100, .. })));
        assert!(matches!(tf.lookup("odom", "base", 311), Err(TfError::AfterLast { last_ns: 300, .. })));
        assert!(matches!(tf.lookup("odom", "base", 200), Err(TfError::Gap { gap_ns: 160, .. })));
        // An exact sample is good whatever the gaps around it.
        assert!((ok(tf.lookup("odom", "base", 300)).translation.x - 3.0).abs() < 1e-12);
    }

    #[test]
    fn out_of_order_samples_are_sorted_and_repeats_replace() {
        let mut tf = TransformBuffer::new(0, 1_000);
        ok(tf.push("odom", "base", 200, iso(2.0, 0.0, 0.0)));
        ok(tf.push("odom", "base", 100, iso(0.0, 0.0, 0.0)));
        ok(tf.push("odom", "base", 200, iso(4.0, 0.0, 0.0)));
        assert!((ok(tf.lookup("odom", "base", 150)).translation.x - 2.0).abs() < 1e-12);
        assert_eq!(tf.latest_along("base"), Some(200));
    }

    #[test]
    fn refuses_second_parents_loops_and_strangers() {
        let mut tf = TransformBuffer::new(0, 1_000);
        ok(tf.push("odom", "base", 1, iso(0.0, 0.0, 0.0)));
        ok(tf.set_static("base", "laser", iso(0.0, 0.0, 0.0)));
        assert!(matches!(tf.push("map", "base", 1, iso(0.0, 0.0, 0.0)), Err(TfError::TwoParents { .. })));
        assert!(matches!(tf.set_static("laser", "odom", iso(0.0, 0.0, 0.0)), Err(TfError::Loop { .. })));
        assert!(matches!(tf.lookup("odom", "camera", 1), Err(TfError::UnknownFrame(f)) if f == "camera"));
        ok(tf.set_static("world", "marker", iso(0.0, 0.0, 0.0)));
        assert!(matches!(tf.lookup("odom", "marker", 1), Err(TfError::NotConnected { .. })));
        assert_eq!(tf.frames(), ["base", "laser", "marker", "odom", "world"]);
    }
}
