//! The mesh narrow phase (parry3d) and certified motion checking: the narrow phase only
//! ever clears pairs the capsules flag (never the reverse), clears the ones whose geometry
//! is apart, and certified segments hold no colliding state at any resolution.
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic, missing_docs)]

use std::sync::Arc;

use hct_geom::rng::SplitMix64;
use hct_geom::robot::Robot;
use hct_plan::mesh::{audit_path, MeshModel};
use hct_plan::{
    Certified, CertifiedMotion, CollisionWorld, DiscreteMotion, MotionValidator, Obstacle,
    StateValidator,
};
use nalgebra::{Isometry3, Point3, Vector3};

fn jaka() -> (CollisionWorld, Arc<MeshModel>) {
    let robot = Robot::jaka_zu7().unwrap();
    let mesh = Arc::new(MeshModel::new(&robot).unwrap());
    (CollisionWorld::new(robot, 0.0).unwrap(), mesh)
}

/// A 1 mm plate across the path of the last link's middle as joint 1 turns through 0 at
/// `[0, 1.2, -1.0, 0.5, 1.57, 0]`, 6 cm square.
fn plate(world: &CollisionWorld) -> Obstacle {
    let q = [0.0, 1.2, -1.0, 0.5, 1.57, 0.0];
    let poses = world.robot().link_poses(&q).unwrap();
    let last = world.robot().links().len() - 1;
    let c = world.robot().envelopes()[last][0];
    let mid = poses[last] * Point3::from((c.a.coords + c.b.coords) * 0.5);
    let tangent = Vector3::z().cross(&mid.coords).normalize();
    let rot = nalgebra::UnitQuaternion::rotation_between(&Vector3::y(), &tangent).unwrap();
    Obstacle::Box {
        pose: Isometry3::from_parts(mid.coords.into(), rot),
        half: Vector3::new(0.03, 0.0005, 0.03),
    }
}

fn random_q(world: &CollisionWorld, rng: &mut SplitMix64) -> Vec<f64> {
    world
        .robot()
        .active_joints()
        .map(|j| rng.range(j.limits.lower.max(-3.0), j.limits.upper.min(3.0)))
        .collect()
}

#[test]
fn the_narrow_phase_only_clears_pairs_and_clears_some() {
    let (mut caps, mesh) = jaka();
    caps.add_obstacle(Obstacle::Box {
        pose: Isometry3::translation(0.45, 0.0, 0.3),
        half: Vector3::new(0.1, 0.3, 0.3),
    })
    .unwrap();
    let exact = mesh.exact(&caps);
    let mut rng = SplitMix64::new(3);
    let (mut both, mut cleared, mut n) = (0, 0, 0);
    for _ in 0..400 {
        let q = random_q(&caps, &mut rng);
        let (c, e) = (caps.is_valid(&q), exact.is_valid(&q));
        assert!(!c || e, "capsule-valid but mesh-invalid at {q:?}");
        both += usize::from(c);
        cleared += usize::from(e && !c);
        n += 1;
        // Contacts agree with validity.
        assert_eq!(exact.contacts(&q).unwrap().is_empty(), e, "{q:?}");
    }
    assert!(both > 20, "{both} of {n} capsule-valid");
    assert!(
        cleared > 10,
        "only {cleared} of {n} cleared by the boxes themselves"
    );
}

#[test]
fn a_ball_in_a_capsule_cap_but_clear_of_the_link_is_cleared() {
    let (mut caps, mesh) = jaka();
    let q = [0.0, 1.2, -1.0, 0.5, 1.57, 0.0];
    assert!(caps.is_valid(&q));
    // A 2 mm ball past the end of the last link's capsule axis: inside the capsule's cap.
    let poses = caps.robot().link_poses(&q).unwrap();
    let last = caps.robot().links().len() - 1;
    let env = caps.robot().envelopes()[last][0];
    let end = poses[last] * env.b;
    let out = (poses[last] * env.b - poses[last] * env.a).normalize();
    let centre = end + out * (0.5 * env.radius);
    let small = Obstacle::Sphere {
        centre,
        radius: 0.002,
    };
    caps.add_obstacle(small).unwrap();
    let exact = mesh.exact(&caps);
    assert!(!caps.is_valid(&q), "the capsule cap covers the sphere");
    // The exact answer follows the link's own boxes.
    let d = hct_plan::NarrowPhase::link_obstacle_distance(&*mesh, last, &poses[last], &small);
    assert_eq!(exact.is_valid(&q), d > 0.0, "distance {d}");
    assert!(d > 0.0, "the sphere sits in the cap, off the box: {d}");
}

#[test]
fn certified_segments_have_no_colliding_state_and_catch_what_coarse_steps_miss() {
    let (mut caps, mesh) = jaka();
    // A thin plate the arm sweeps through.
    caps.add_obstacle(plate(&caps)).unwrap();
    let exact = mesh.exact(&caps);
    let a = [-0.5, 1.2, -1.0, 0.5, 1.57, 0.0];
    let b = [0.5, 1.2, -1.0, 0.5, 1.57, 0.0];
    assert!(
        exact.is_valid(&a) && exact.is_valid(&b),
        "{:?} {:?}",
        exact.contacts(&a).unwrap(),
        exact.contacts(&b).unwrap()
    );
    let fine = DiscreteMotion {
        state: &exact,
        resolution: 0.001,
    };
    let cert = CertifiedMotion {
        prefilter: 0.0,
        ..CertifiedMotion::new(&exact)
    };
    assert!(!fine.is_valid_motion(&a, &b), "the plate is in the way");
    // States 1/3 rad apart straddle the plate.
    let coarse = DiscreteMotion {
        state: &exact,
        resolution: 0.34,
    };
    assert!(
        coarse.is_valid_motion(&a, &b),
        "coarse steps straddle the plate"
    );
    // Approaching the plate the steps shrink towards zero: `Inconclusive`, i.e. invalid.
    assert_ne!(cert.check(&a, &b), Certified::Free);
    assert!(!cert.is_valid_motion(&a, &b));
    // Random short segments: whatever is certified free is free at 0.5 mrad.
    let mut rng = SplitMix64::new(11);
    let (mut free, mut n) = (0, 0);
    while n < 60 {
        let a = random_q(&exact, &mut rng);
        if !exact.is_valid(&a) {
            continue;
        }
        let b: Vec<f64> = a.iter().map(|x| x + rng.range(-0.4, 0.4)).collect();
        if !exact.robot().within_limits(&b) || !exact.is_valid(&b) {
            continue;
        }
        n += 1;
        // One answer whichever way the segment is given.
        assert_eq!(cert.check(&a, &b), cert.check(&b, &a));
        if cert.check(&a, &b) == Certified::Free {
            free += 1;
            let finer = DiscreteMotion {
                state: &exact,
                resolution: 0.0005,
            };
            assert!(finer.is_valid_motion(&a, &b), "{a:?} -> {b:?}");
        }
    }
    assert!(free > 20, "only {free} of {n} certified");
}

#[test]
fn the_audit_finds_a_path_through_an_obstacle_and_rejects_bad_input() {
    let (mut caps, mesh) = jaka();
    caps.add_obstacle(plate(&caps)).unwrap();
    let exact = mesh.exact(&caps);
    let path = vec![
        vec![-0.5, 1.2, -1.0, 0.5, 1.57, 0.0],
        vec![0.5, 1.2, -1.0, 0.5, 1.57, 0.0],
    ];
    assert_eq!(audit_path(&exact, &path[..1], 0.005).unwrap().colliding, 0);
    let r = audit_path(&exact, &path, 0.005).unwrap();
    assert!(r.colliding > 0 && r.states > 200, "{r:?}");
    let hit = r.first.unwrap();
    assert_eq!(hit.segment, 0);
    assert!(hit.contacts.iter().any(|(_, o)| o == "obstacle 0"));
    let free = vec![path[0].clone(), vec![-0.2, 1.2, -1.0, 0.5, 1.57, 0.0]];
    assert_eq!(audit_path(&exact, &free, 0.005).unwrap().colliding, 0);
    assert!(audit_path(&caps, &free, 0.005).is_err(), "no narrow phase");
    assert!(audit_path(&exact, &free, 0.0).is_err());
    assert!(audit_path(&exact, &[vec![0.0; 3]], 0.005).is_err());
}

#[test]
fn speed_bounds_cover_the_motion_of_every_envelope_point() {
    let (world, _) = jaka();
    let bound = hct_plan::MotionBound::new(world.robot(), 0.0);
    let mut rng = SplitMix64::new(5);
    for _ in 0..200 {
        let a = random_q(&world, &mut rng);
        let b: Vec<f64> = a.iter().map(|x| x + rng.range(-0.5, 0.5)).collect();
        let dq: Vec<f64> = a.iter().zip(&b).map(|(x, y)| y - x).collect();
        let (pa, pb) = (
            world.robot().link_poses(&a).unwrap(),
            world.robot().link_poses(&b).unwrap(),
        );
        for (l, caps) in world.robot().envelopes().iter().enumerate() {
            let v = bound.link_speed(l, &dq);
            for c in caps {
                for p in [c.a, c.b] {
                    // The straight-line displacement is at most the path's length.
                    let moved = (pa[l] * p - pb[l] * p).norm();
                    assert!(moved <= v + 1e-9, "link {l}: moved {moved} > bound {v}");
                }
            }
        }
    }
}

/// The state's own levers ([`hct_plan::MotionBound::at_state`]) bound the motion as the
/// configuration-independent speeds do: from a random state of a random segment, over the
/// step `link_step` grants for a separation `d`, no point of a link's envelopes (axis ends
/// and a point on each capsule's surface) moves more than `d`, and over `pair_step`'s no
/// two points of a checked pair close by more than `d`. And the local step is longer than
/// the global one in most cases (else it would not pay).
#[test]
fn local_speed_bounds_cover_the_motion_and_step_further() {
    let (world, _) = jaka();
    let robot = world.robot();
    let bound = hct_plan::MotionBound::new(robot, 0.0);
    let mut rng = SplitMix64::new(11);
    let (mut longer, mut cases) = (0, 0);
    // Points of each link in its frame: capsule ends and a surface point beside each.
    let points: Vec<Vec<Point3<f64>>> = robot
        .envelopes()
        .iter()
        .map(|caps| {
            caps.iter()
                .flat_map(|c| {
                    let n = (c.b - c.a).cross(&Vector3::new(0.3, -0.5, 0.8));
                    let n = if n.norm() > 1e-9 {
                        n.normalize()
                    } else {
                        Vector3::x()
                    };
                    [c.a, c.b, c.a + n * c.radius, c.b - n * c.radius]
                })
                .collect()
        })
        .collect();
    for _ in 0..300 {
        let a = random_q(&world, &mut rng);
        let b: Vec<f64> = a.iter().map(|x| x + rng.range(-1.0, 1.0)).collect();
        let dq: Vec<f64> = a.iter().zip(&b).map(|(x, y)| y - x).collect();
        let t = rng.range(0.0, 0.9);
        let at = |s: f64| -> Vec<Isometry3<f64>> {
            let q: Vec<f64> = a.iter().zip(&dq).map(|(x, d)| x + d * s).collect();
            robot.link_poses(&q).unwrap()
        };
        let p0 = at(t);
        let qt: Vec<f64> = a.iter().zip(&dq).map(|(x, d)| x + d * t).collect();
        let caps = robot.world_envelopes(&qt, 0.0).unwrap();
        let local = bound.at_state(&p0, &caps, &dq).unwrap();
        let d = rng.range(0.002, 0.2);
        for l in 0..robot.links().len() {
            if points[l].is_empty() {
                continue;
            }
            let s = bound.link_step(&local, l, d).min(1.0 - t);
            let v = bound.link_speed(l, &dq);
            cases += 1;
            longer += usize::from(v > 0.0 && s > d / v * 1.05);
            for k in 1..=8 {
                let p1 = at(t + s * f64::from(k) / 8.0);
                for p in &points[l] {
                    let moved = (p0[l] * p - p1[l] * p).norm();
                    assert!(moved <= d + 1e-9, "link {l}: moved {moved} > {d}");
                }
            }
        }
        for (la, lb) in world.checked_link_pairs() {
            let s = bound.pair_step(&local, la, lb, d).min(1.0 - t);
            for k in 1..=8 {
                let p1 = at(t + s * f64::from(k) / 8.0);
                for x in &points[la] {
                    for y in &points[lb] {
                        let before = (p0[la] * x - p0[lb] * y).norm();
                        let after = (p1[la] * x - p1[lb] * y).norm();
                        assert!(
                            after >= before - d - 1e-9,
                            "{la}-{lb}: {before} -> {after}, d {d}"
                        );
                    }
                }
            }
        }
    }
    assert!(
        2 * longer > cases,
        "local step longer in {longer} of {cases}"
    );
}

/// The JAKA's sphere envelopes ([`hct_plan::spheres`]) hold every probe point of every
/// link's geometry, and the model with them in front never clears a state the model
/// without them rejects, nor the reverse (the JAKA's geometry is the elements
/// themselves, so the balls may only skip queries, not change answers).
#[test]
fn sphere_envelopes_hold_the_links_and_keep_the_answers() {
    use hct_plan::spheres::{check_containment, robot_balls, SphereSettings};
    let (mut caps, mesh) = jaka();
    let settings = SphereSettings::default();
    let balls = robot_balls(caps.robot().links(), &settings).unwrap();
    for (link, b) in caps.robot().links().iter().zip(&balls) {
        assert_eq!(check_containment(link, b, 6), None, "link {}", link.name);
        assert!(b.len() <= settings.max_per_link);
    }
    assert!(balls.iter().map(Vec::len).sum::<usize>() > caps.robot().links().len());
    let with = Arc::new(
        (*mesh)
            .clone()
            .with_spheres(caps.robot(), &settings, hct_plan::mesh::BallUse::Distances)
            .unwrap(),
    );
    assert!(with.balls().is_some());
    caps.add_obstacle(Obstacle::Box {
        pose: Isometry3::translation(0.45, 0.0, 0.3),
        half: Vector3::new(0.1, 0.3, 0.3),
    })
    .unwrap();
    caps.add_obstacle(plate(&caps)).unwrap();
    let (plain, balled) = (mesh.exact(&caps), with.exact(&caps));
    let mut rng = SplitMix64::new(21);
    let (mut free, mut n) = (0, 0);
    for _ in 0..600 {
        let q = random_q(&caps, &mut rng);
        let v = plain.is_valid(&q);
        assert_eq!(balled.is_valid(&q), v, "{q:?}");
        free += usize::from(v);
        n += 1;
    }
    assert!(free > 50 && free < n, "{free} of {n} free");
    // A model for another robot is an error, not a wrong fit.
    let other = Robot::from_urdf_str(
        r#"<robot name="one"><link name="a"><collision><geometry><sphere radius="0.1"/></geometry></collision></link></robot>"#,
        None,
    )
    .unwrap();
    assert!((*mesh)
        .clone()
        .with_spheres(&other, &settings, hct_plan::mesh::BallUse::Screen)
        .is_err());
}

/// The swept check ([`CertifiedMotion::sweep`]) never certifies a segment on which the
/// meshes collide at 0.5 mrad steps, decides a good share of the free ones on its own, and
/// leaves the segment through the plate undecided.
#[test]
fn the_swept_check_never_certifies_a_colliding_segment() {
    use hct_plan::spheres::SphereSettings;
    let (mut caps, mesh) = jaka();
    caps.add_obstacle(plate(&caps)).unwrap();
    caps.add_obstacle(Obstacle::Box {
        pose: Isometry3::translation(0.45, 0.0, 0.3),
        half: Vector3::new(0.1, 0.3, 0.3),
    })
    .unwrap();
    for c in [
        [0.4, 0.3, 0.4],
        [-0.3, 0.4, 0.5],
        [0.0, -0.45, 0.3],
        [0.3, -0.3, 0.7],
    ] {
        caps.add_obstacle(Obstacle::Sphere {
            centre: Point3::from(c),
            radius: 0.12,
        })
        .unwrap();
    }
    let balled = Arc::new(
        (*mesh)
            .clone()
            .with_spheres(
                caps.robot(),
                &SphereSettings::default(),
                hct_plan::mesh::BallUse::Screen,
            )
            .unwrap(),
    );
    let exact = balled.exact(&caps);
    let swept = CertifiedMotion {
        prefilter: 0.0,
        sweep: 0.01,
        ..CertifiedMotion::new(&exact)
    };
    let off = CertifiedMotion {
        sweep: 0.0,
        ..swept
    };
    let a = [-0.5, 1.2, -1.0, 0.5, 1.57, 0.0];
    let b = [0.5, 1.2, -1.0, 0.5, 1.57, 0.0];
    assert!(!swept.swept(&a, &b), "through the plate");
    assert_ne!(swept.check(&a, &b), Certified::Free);
    // The oracle is the model without the balls, so a ball that failed to hold its link
    // would show.
    let plain = mesh.exact(&caps);
    let finer = DiscreteMotion {
        state: &plain,
        resolution: 0.0005,
    };
    let mut rng = SplitMix64::new(12);
    // A free state held still is swept free, with the sweep on and never with it off.
    let rest = loop {
        let q = random_q(&plain, &mut rng);
        if plain.is_valid(&q) {
            break q;
        }
    };
    assert!(swept.swept(&rest, &rest), "{rest:?}");
    assert!(!off.swept(&rest, &rest));
    let (mut by_sweep, mut colliding, mut n) = (0, 0, 0);
    while n < 120 {
        let a = random_q(&exact, &mut rng);
        if !exact.is_valid(&a) {
            continue;
        }
        // Short and long segments: the long ones often pass through an obstacle.
        let span = if n % 2 == 0 { 0.3 } else { 1.2 };
        let b: Vec<f64> = a.iter().map(|x| x + rng.range(-span, span)).collect();
        if !exact.robot().within_limits(&b) || !exact.is_valid(&b) {
            continue;
        }
        n += 1;
        let fine_free = finer.is_valid_motion(&a, &b);
        colliding += usize::from(!fine_free);
        if swept.swept(&a, &b) {
            by_sweep += 1;
            assert!(fine_free, "swept free but colliding: {a:?} -> {b:?}");
            assert_eq!(swept.check(&a, &b), Certified::Free);
        }
        if swept.check(&a, &b) == Certified::Free {
            assert!(fine_free, "{a:?} -> {b:?}");
        }
    }
    assert!(by_sweep > 30, "the sweep decided only {by_sweep} of {n}");
    assert!(colliding > 5, "only {colliding} of {n} segments collide");
    eprintln!("swept: {by_sweep} of {n} decided by the sweep, {colliding} collide");
}

/// The batched sphere screen ([`hct_plan::batch`]) against its `f64` reference and the
/// swept check without it, on the JAKA among every obstacle shape: a lane the batch clears
/// the reference clears (16 000 seeded states, random growths; they disagree the other
/// way on under 1 %, within the `f32` slack); with balls along the capsules the swept
/// check gives the same answer with the screen as without on 2000 segments, and what it
/// certifies is free at 0.5 mrad; bad batches are errors, a NaN lane is never cleared.
#[test]
fn the_batched_screen_agrees_with_its_reference_and_keeps_the_swept_answers() {
    use hct_plan::batch::{to_lanes, BallScreen, Scratch, LANES};
    let (mut caps, mesh) = jaka();
    caps.add_obstacle(plate(&caps)).unwrap();
    caps.add_obstacle(Obstacle::Box {
        pose: Isometry3::new(Vector3::new(0.45, 0.0, 0.3), Vector3::new(0.2, 0.4, 0.1)),
        half: Vector3::new(0.1, 0.3, 0.3),
    })
    .unwrap();
    caps.add_obstacle(Obstacle::Sphere {
        centre: Point3::new(-0.3, 0.4, 0.5),
        radius: 0.12,
    })
    .unwrap();
    caps.add_obstacle(Obstacle::Capsule(
        hct_geom::shape::Capsule::new(
            Point3::new(0.0, -0.45, 0.1),
            Point3::new(0.1, -0.4, 0.6),
            0.06,
        )
        .unwrap(),
    ))
    .unwrap();
    caps.add_obstacle(Obstacle::Cylinder {
        pose: Isometry3::new(Vector3::new(0.3, -0.3, 0.7), Vector3::new(0.5, 0.0, 0.0)),
        radius: 0.08,
        half_length: 0.15,
    })
    .unwrap();
    let exact = mesh.exact(&caps);
    let screen = Arc::new(BallScreen::from_capsules(exact.robot(), 0.5).unwrap());
    let scene = screen.scene(&exact).unwrap();
    let nl = exact.robot().links().len();
    let mut rng = SplitMix64::new(31);
    let mut scratch = Scratch::default();
    let (mut cleared, mut scalar_only, mut n) = (0, 0, 0);
    for _ in 0..2000 {
        let qs: Vec<Vec<f64>> = (0..LANES).map(|_| random_q(&exact, &mut rng)).collect();
        let refs: Vec<&[f64]> = qs.iter().map(Vec::as_slice).collect();
        let lanes = to_lanes(&refs, exact.robot().dof());
        let gl: Vec<f64> = (0..nl).map(|_| rng.range(0.0, 0.02)).collect();
        let gp: Vec<f64> = (0..scene.pairs().len())
            .map(|_| rng.range(0.0, 0.02))
            .collect();
        let (gl32, gp32): (Vec<f32>, Vec<f32>) = (
            gl.iter().map(|v| *v as f32).collect(),
            gp.iter().map(|v| *v as f32).collect(),
        );
        let m = screen
            .clear_lanes(&scene, &lanes, 0xFF, &gl32, &gp32, &mut scratch)
            .unwrap();
        for (l, q) in qs.iter().enumerate() {
            let b = m & (1 << l) != 0;
            let s = screen.clears_scalar(&scene, &exact, q, &gl, &gp);
            assert!(
                !b || s,
                "the batch clears what the reference does not: {q:?}"
            );
            cleared += usize::from(b);
            scalar_only += usize::from(s && !b);
            n += 1;
        }
    }
    assert!(cleared > n / 20, "{cleared} of {n} cleared");
    assert!(
        scalar_only * 100 < n,
        "{scalar_only} of {n} cleared by the reference only"
    );
    // A NaN lane is never cleared, a lane outside the mask neither; bad sizes are errors.
    let q0 = loop {
        let q = random_q(&exact, &mut rng);
        let (gl, gp) = (vec![0.01; nl], vec![0.01; scene.pairs().len()]);
        if screen.clears_scalar(&scene, &exact, &q, &gl, &gp) {
            break q;
        }
    };
    let mut bad = q0.clone();
    bad[2] = f64::NAN;
    let lanes = to_lanes(&[&bad, &q0], exact.robot().dof());
    let (gl, gp) = (vec![0.0f32; nl], vec![0.0f32; scene.pairs().len()]);
    let m = screen
        .clear_lanes(&scene, &lanes, 0xFF, &gl, &gp, &mut scratch)
        .unwrap();
    assert_eq!(m & 1, 0, "the NaN lane");
    assert_eq!(m, 0xFE, "the free lanes");
    let m = screen
        .clear_lanes(&scene, &lanes, 0b100, &gl, &gp, &mut scratch)
        .unwrap();
    assert_eq!(m, 0b100, "only the asked lane");
    let mut far = q0.clone();
    far[0] = 1e4;
    let lanes_far = to_lanes(&[&far, &q0], exact.robot().dof());
    let m = screen
        .clear_lanes(&scene, &lanes_far, 0b11, &gl, &gp, &mut scratch)
        .unwrap();
    assert_eq!(m, 0b10, "a joint value past MAX_ABS is undecided");
    assert!(screen
        .clear_lanes(&scene, &lanes[..2], 0xFF, &gl, &gp, &mut scratch)
        .is_err());
    assert!(screen
        .clear_lanes(&scene, &lanes, 0xFF, &gl[..1], &gp, &mut scratch)
        .is_err());
    // The swept check: the same answers with the screen as without.
    let plain = CertifiedMotion {
        prefilter: 0.0,
        sweep: 0.02,
        ..CertifiedMotion::new(&exact)
    };
    let with = plain.with_screen(&screen).unwrap();
    let finer = DiscreteMotion {
        state: &exact,
        resolution: 0.0005,
    };
    let (mut free, mut segs) = (0, 0);
    while segs < 2000 {
        let a = random_q(&exact, &mut rng);
        let span = if segs % 2 == 0 { 0.3 } else { 1.0 };
        let b: Vec<f64> = a.iter().map(|x| x + rng.range(-span, span)).collect();
        if !exact.robot().within_limits(&b) {
            continue;
        }
        segs += 1;
        let s = with.swept(&a, &b);
        assert_eq!(s, plain.swept(&a, &b), "{a:?} -> {b:?}");
        if s {
            free += 1;
            if free % 10 == 0 {
                assert!(finer.is_valid_motion(&a, &b), "{a:?} -> {b:?}");
            }
        }
    }
    eprintln!("screen: {cleared} of {n} states cleared ({scalar_only} by the reference only); {free} of {segs} segments swept free");
    assert!(free > 200, "{free} of {segs} swept free");
    // Another robot's world is an error.
    let other = Robot::from_urdf_str(
        r#"<robot name="one"><link name="a"><collision><geometry><sphere radius="0.1"/></geometry></collision></link></robot>"#,
        None,
    )
    .unwrap();
    let lone = CollisionWorld::new(other, 0.0).unwrap();
    assert!(CertifiedMotion::new(&lone).with_screen(&screen).is_err());
}

/// With the balls used for distances ([`hct_plan::mesh::BallUse::Distances`]) or as the
/// whole model (`Only`), a distance is never more than the elements' own (the balls hold
/// the links) and never negative; `Only` never calls touching links apart.
#[test]
fn ball_distances_never_exceed_the_elements() {
    use hct_plan::mesh::BallUse;
    use hct_plan::spheres::SphereSettings;
    use hct_plan::NarrowPhase;
    let (caps, mesh) = jaka();
    let robot = caps.robot();
    let models: Vec<_> = [BallUse::Distances, BallUse::Only]
        .into_iter()
        .map(|u| {
            (*mesh)
                .clone()
                .with_spheres(robot, &SphereSettings::default(), u)
                .unwrap()
        })
        .collect();
    let obstacle = Obstacle::Box {
        pose: Isometry3::translation(0.4, 0.1, 0.4),
        half: Vector3::new(0.15, 0.1, 0.2),
    };
    let mut rng = SplitMix64::new(41);
    let nl = robot.links().len();
    let (mut smaller, mut n) = (0, 0);
    for _ in 0..200 {
        let q = random_q(&caps, &mut rng);
        let poses = robot.link_poses(&q).unwrap();
        for a in 0..nl {
            let d0 = mesh.link_obstacle_distance(a, &poses[a], &obstacle);
            let t0 = mesh.link_touches_obstacle(a, &poses[a], &obstacle, 0.0);
            for m in &models {
                let d = m.link_obstacle_distance(a, &poses[a], &obstacle);
                assert!(d <= d0 + 1e-9 && d >= 0.0, "link {a}: {d} against {d0}");
                assert!(!t0 || m.link_touches_obstacle(a, &poses[a], &obstacle, 0.0));
                smaller += usize::from(d < d0 - 1e-6);
                n += 1;
            }
            for b in a + 2..nl {
                let d0 = mesh.links_distance(a, &poses[a], b, &poses[b]);
                let t0 = mesh.links_touch(a, &poses[a], b, &poses[b], 0.0);
                for m in &models {
                    let d = m.links_distance(a, &poses[a], b, &poses[b]);
                    assert!(
                        d <= d0 + 1e-9 && d >= 0.0,
                        "links {a}-{b}: {d} against {d0}"
                    );
                    assert!(!t0 || m.links_touch(a, &poses[a], b, &poses[b], 0.0));
                }
            }
        }
    }
    assert!(
        smaller > n / 10,
        "the balls bound {smaller} of {n} below the elements"
    );
}

/// The batched screen on a small arm with a prismatic joint and links whose balls always
/// touch (so the screen defers them): the batch agrees with its reference, and the swept
/// check gives the same answers with the screen as without, deferred pairs included.
#[test]
fn the_screen_handles_prismatic_joints_and_deferred_pairs() {
    use hct_plan::batch::{to_lanes, BallScreen, Scratch, LANES};
    let urdf = r#"<robot name="slider">
      <link name="base"><collision><geometry><cylinder radius="0.08" length="0.2"/></geometry></collision></link>
      <link name="carriage"><collision><origin xyz="0 0 0.1"/><geometry><cylinder radius="0.06" length="0.2"/></geometry></collision></link>
      <link name="arm"><collision><origin xyz="0.2 0 0"/><geometry><box size="0.4 0.06 0.06"/></geometry></collision></link>
      <link name="hand"><collision><origin xyz="0.12 0 0"/><geometry><box size="0.2 0.05 0.05"/></geometry></collision></link>
      <joint name="lift" type="prismatic"><parent link="base"/><child link="carriage"/><origin xyz="0 0 0.1"/><axis xyz="0 0 1"/><limit lower="0" upper="0.5" effort="1" velocity="1"/></joint>
      <joint name="turn" type="revolute"><parent link="carriage"/><child link="arm"/><origin xyz="0 0 0.25" rpy="0 0 0.3"/><axis xyz="0 0 1"/><limit lower="-3" upper="3" effort="1" velocity="1"/></joint>
      <joint name="wrist" type="revolute"><parent link="arm"/><child link="hand"/><origin xyz="0.4 0 0"/><axis xyz="0 1 0"/><limit lower="-2.5" upper="2.5" effort="1" velocity="1"/></joint>
    </robot>"#;
    let robot = Robot::from_urdf_str(urdf, None).unwrap();
    let mesh = Arc::new(MeshModel::new(&robot).unwrap());
    let mut caps = CollisionWorld::new(robot, 0.0).unwrap();
    caps.add_obstacle(Obstacle::Box {
        pose: Isometry3::translation(0.45, 0.3, 0.45),
        half: Vector3::new(0.1, 0.1, 0.1),
    })
    .unwrap();
    caps.add_obstacle(Obstacle::Sphere {
        centre: Point3::new(-0.4, -0.2, 0.4),
        radius: 0.1,
    })
    .unwrap();
    let exact = mesh.exact(&caps);
    let screen = Arc::new(BallScreen::from_capsules(exact.robot(), 0.5).unwrap());
    let scene = screen.scene(&exact).unwrap();
    assert!(
        !scene.deferred().is_empty(),
        "adjacent links' balls always touch"
    );
    let nl = exact.robot().links().len();
    let mut rng = SplitMix64::new(8);
    let mut scratch = Scratch::default();
    let (mut cleared, mut n) = (0, 0);
    for _ in 0..500 {
        let qs: Vec<Vec<f64>> = (0..LANES).map(|_| random_q(&exact, &mut rng)).collect();
        let refs: Vec<&[f64]> = qs.iter().map(Vec::as_slice).collect();
        let lanes = to_lanes(&refs, exact.robot().dof());
        let (gl, gp) = (vec![0.0; nl], vec![0.0; scene.pairs().len()]);
        let (gl32, gp32) = (vec![0.0f32; nl], vec![0.0f32; scene.pairs().len()]);
        let m = screen
            .clear_lanes(&scene, &lanes, 0xFF, &gl32, &gp32, &mut scratch)
            .unwrap();
        for (l, q) in qs.iter().enumerate() {
            let b = m & (1 << l) != 0;
            assert!(
                !b || screen.clears_scalar(&scene, &exact, q, &gl, &gp),
                "{q:?}"
            );
            cleared += usize::from(b);
            n += 1;
        }
    }
    assert!(cleared > n / 10, "{cleared} of {n}");
    let plain = CertifiedMotion {
        prefilter: 0.0,
        sweep: 0.01,
        ..CertifiedMotion::new(&exact)
    };
    let with = plain.with_screen(&screen).unwrap();
    let finer = DiscreteMotion {
        state: &exact,
        resolution: 0.0005,
    };
    let (mut free, mut blocked) = (0, 0);
    let limits: Vec<(f64, f64)> = exact
        .robot()
        .active_joints()
        .map(|j| (j.limits.lower, j.limits.upper))
        .collect();
    for _ in 0..400 {
        let a = random_q(&exact, &mut rng);
        let b: Vec<f64> = a
            .iter()
            .zip(&limits)
            .map(|(x, &(lo, hi))| (x + rng.range(-0.4, 0.4)).clamp(lo, hi))
            .collect();
        let s = with.swept(&a, &b);
        assert_eq!(s, plain.swept(&a, &b), "{a:?} -> {b:?}");
        if s {
            free += 1;
            assert!(finer.is_valid_motion(&a, &b), "{a:?} -> {b:?}");
        } else {
            blocked += 1;
        }
    }
    assert!(free > 20 && blocked > 20, "{free} free, {blocked} not");
}
