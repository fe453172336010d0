//! Projection and back-projection (Eq. 7) and the field-of-view test.
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic, missing_docs)]

use hct_core::camera::Camera;
use hct_proptests::{camera, point};
use nalgebra::Point2;
use proptest::prelude::*;

fn pixel_in(cam: &Camera) -> impl Strategy<Value = Point2<f64>> {
    let k = *cam.intrinsics();
    (
        -0.5..f64::from(k.width) - 0.5,
        -0.5..f64::from(k.height) - 0.5,
    )
        .prop_map(|(u, v)| Point2::new(u, v))
}

proptest! {
    /// project(back_project(p, d)) = p, and the back-projected point has camera depth d.
    #[test]
    fn back_projection_then_projection_is_identity(
        (cam, px) in camera().prop_flat_map(|c| { let s = pixel_in(&c); (Just(c), s) }),
        depth in 0.05f64..20.0,
    ) {
        let world = cam.back_project_world(&px, depth).unwrap();
        let back = cam.project(&world).unwrap();
        prop_assert!((back - px).norm() < 1e-6 * (1.0 + px.coords.norm()));
        prop_assert!((cam.world_to_camera(&world).z - depth).abs() < 1e-9 * (1.0 + depth));
        prop_assert!(cam.in_fov(&world));
    }

    /// back_project(project(P), z_P) = P for any point in front of the camera.
    #[test]
    fn projection_then_back_projection_is_identity(cam in camera(), p in point(10.0)) {
        let pc = cam.world_to_camera(&p);
        prop_assume!(pc.z > 0.05);
        let px = cam.project(&p).unwrap();
        let back = cam.back_project_world(&px, pc.z).unwrap();
        prop_assert!((back - p).norm() < 1e-8 * (1.0 + p.coords.norm()));
        prop_assert_eq!(cam.in_fov(&p), cam.intrinsics().contains(&px));
    }

    /// Points behind the camera never project and are never in view.
    #[test]
    fn behind_the_camera_is_out_of_view(cam in camera(), p in point(10.0)) {
        let pc = cam.world_to_camera(&p);
        prop_assume!(pc.z <= 0.0);
        prop_assert!(cam.project(&p).is_none());
        prop_assert!(!cam.in_fov(&p));
    }
}
