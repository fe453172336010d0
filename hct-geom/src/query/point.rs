//! Point queries.

use nalgebra::Vector3;

/// Signed distance from a point `q`, given in a box's own frame (origin at its centre, axes
/// along its edges), to the surface of the box with half extents `half`: positive outside,
/// negative inside (the depth to the nearest face).
pub fn point_box_signed_distance(q: &Vector3<f64>, half: &Vector3<f64>) -> f64 {
    let e = q.abs() - half;
    let outside = e.map(|v| v.max(0.0)).norm();
    outside + e.max().min(0.0)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn outside_inside_and_on_the_faces() {
        let half = Vector3::new(1.0, 2.0, 3.0);
        // Beyond a face, an edge and a corner.
        assert!(
            (point_box_signed_distance(&Vector3::new(1.5, 0.0, 0.0), &half) - 0.5).abs() < 1e-15
        );
        let edge = point_box_signed_distance(&Vector3::new(2.0, 3.0, 0.0), &half);
        assert!((edge - 2f64.sqrt()).abs() < 1e-15);
        let corner = point_box_signed_distance(&Vector3::new(-2.0, -3.0, 4.0), &half);
        assert!((corner - 3f64.sqrt()).abs() < 1e-15);
        // Inside: the depth to the nearest face, negative; on a face, zero.
        assert!(
            (point_box_signed_distance(&Vector3::new(0.5, 0.0, 0.0), &half) + 0.5).abs() < 1e-15
        );
        assert_eq!(
            point_box_signed_distance(&Vector3::new(0.0, 2.0, 0.0), &half),
            0.0
        );
    }
}
