//! Localisation against ground truth: where a registration puts the query's origin (the robot at the
//! start of its case) in the stored grid's frame, against where it truly is. The one place this is
//! computed, for the experiments' replays and for `recognize` on simulated grids alike.

use sensorlog::Pose2;

/// Where the query grid's origin truly lies in the stored grid's frame, metres, from both cases'
/// ground-truth start poses in the world: the translation of `stored_from_query =
/// world_from_stored^-1 * world_from_query`.
pub fn true_offset_m(query_start_in_world: &Pose2, stored_start_in_world: &Pose2) -> [f64; 2] {
    let stored_from_query = stored_start_in_world.inverse().compose(query_start_in_world);
    [stored_from_query.x_m, stored_from_query.y_m]
}

/// The localisation error, metres: the distance between a registration's `query_origin_in_stored_m` (the query's origin
/// in the stored grid's frame, see [`crate::Registration::query_origin_in_stored_m`]) and the true offset.
///
/// ```
/// use placelib::localisation_error_m;
/// use sensorlog::Pose2;
///
/// // The query's case started 1 m east of the stored one's, both facing east.
/// let (query, stored) = (Pose2::new(3.0, 2.0, 0.0), Pose2::new(2.0, 2.0, 0.0));
/// assert_eq!(localisation_error_m([1.0, 0.0], &query, &stored), 0.0);
/// assert!((localisation_error_m([1.0, 0.5], &query, &stored) - 0.5).abs() < 1e-12);
/// ```
pub fn localisation_error_m(
    offset_m: [f64; 2],
    query_start_in_world: &Pose2,
    stored_start_in_world: &Pose2,
) -> f64 {
    let want = true_offset_m(query_start_in_world, stored_start_in_world);
    (offset_m[0] - want[0]).hypot(offset_m[1] - want[1])
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_stored_frame_turns_with_its_heading() {
        // Stored case facing north at the origin; the query started 2 m north of it: 2 m ahead, along
        // the stored frame's x axis.
        let stored = Pose2::new(0.0, 0.0, std::f64::consts::FRAC_PI_2);
        let query = Pose2::new(0.0, 2.0, 0.3);
        let t = true_offset_m(&query, &stored);
        assert!((t[0] - 2.0).abs() < 1e-12 && t[1].abs() < 1e-12, "{t:?}");
    }

    #[test]
    fn unrotated_frames_subtract_exactly() {
        let (q, s) = (Pose2::new(0.1, 0.7, 0.0), Pose2::new(0.3, -0.2, 0.0));
        assert_eq!(true_offset_m(&q, &s), [0.1 - 0.3, 0.7 - -0.2]);
    }
}
