//! The simulated cell: rendered depth is the first surface along each ray (noise off),
//! visible ground-truth keypoints land on the person's pixels, the same seed gives the same
//! frames.
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic, missing_docs)]

use hct_sim::cell::{Cell, Visibility};
use hct_sim::render::{render, Surface};
use hct_sim::scene::Scene;
use nalgebra::Point2;
use proptest::prelude::*;

fn small(scene: usize) -> Scene {
    let mut s = Scene::paper_scenes().unwrap()[scene].clone();
    s.resolution_scale = 0.25;
    s
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 24, ..ProptestConfig::default() })]

    #[test]
    fn depth_is_the_first_surface_along_the_ray(
        scene in 0usize..3, seed in 0u64..1000, t in 0.0f64..25.0, pixels in prop::collection::vec((0.0f64..1.0, 0.0f64..1.0), 20)
    ) {
        let mut sc = small(scene);
        sc.depth.enabled = false;
        let cell = Cell::new(&sc, seed).unwrap();
        let state = cell.motion().state_at(t, 0.0).unwrap();
        let pose = cell.motion().model().forward_kinematics(&state).unwrap();
        let q = cell.robot_q(t);
        let world = cell.world(&q, &pose).unwrap();
        for (i, m) in cell.mounts().iter().enumerate() {
            let s = cell.mount_states()[i];
            let cam = m.camera(cell.intrinsics()[i], s.pan, s.tilt).unwrap();
            let r = render(&cam, &world, None).unwrap();
            let k = cam.intrinsics();
            for (fu, fv) in &pixels {
                let (u, v) = ((fu * (k.width - 1) as f64).round() as u32, (fv * (k.height - 1) as f64).round() as u32);
                let d = r.depth.depth(u, v).unwrap() as f64;
                prop_assert!(d > 0.0, "the room closes every ray");
                let px = Point2::new(u as f64, v as f64);
                let p = cam.back_project_world(&px, d).unwrap();
                // On a surface (f32 depth: about 1e-7 relative) ...
                prop_assert!(world.signed_distance(&p).abs() < 2e-6 * d.max(1.0), "{}", world.signed_distance(&p));
                // ... and nothing solid before it.
                let c = cam.center();
                for j in 1..200 {
                    let q = c + (p - c) * (j as f64 / 200.0) * (1.0 - 1e-5);
                    prop_assert!(world.signed_distance(&q) > -1e-9);
                }
            }
        }
    }

    #[test]
    fn visible_keypoints_land_on_person_pixels(scene in 0usize..3, seed in 0u64..1000, frames in 1usize..30) {
        let mut sc = small(scene);
        sc.resolution_scale = 0.5;
        let mut cell = Cell::new(&sc, seed).unwrap();
        let mut f = cell.step(&[]).unwrap();
        for _ in 1..frames {
            f = cell.step(&[]).unwrap();
        }
        let world = cell.world(&f.robot_q, &f.truth.pose).unwrap();
        for t in &f.truth.cameras {
            let r = render(&t.actual, &world, None).unwrap();
            let k = t.actual.intrinsics();
            for (px, vis) in t.pixels.iter().zip(&t.visibility) {
                if *vis != Visibility::Visible {
                    continue;
                }
                let p = px.unwrap();
                // The nearest pixel centre or one of its neighbours shows the person.
                let mut found = false;
                for dv in -1i64..=1 {
                    for du in -1i64..=1 {
                        let (u, v) = (p.x.round() as i64 + du, p.y.round() as i64 + dv);
                        if u >= 0 && v >= 0 && u < k.width as i64 && v < k.height as i64 {
                            found |= r.labels[v as usize * k.width as usize + u as usize] == Surface::Person as u8;
                        }
                    }
                }
                prop_assert!(found, "visible keypoint at {p} not on the person");
            }
        }
    }

    #[test]
    fn same_seed_same_frames(scene in 0usize..3, seed in 0u64..1000) {
        let sc = small(scene);
        let mut a = Cell::new(&sc, seed).unwrap();
        let mut b = Cell::new(&sc, seed).unwrap();
        for _ in 0..3 {
            let cmd = [Some((0.3, 0.4)), Some((-0.2, 0.3))];
            prop_assert_eq!(a.step(&cmd).unwrap(), b.step(&cmd).unwrap());
        }
    }
}
