//! The occupancy map: OctoMap's update rule value by value, bad input, the ghost a person
//! leaves (cleared by free-space rays, or aged out where no ray passes), and the collision
//! world seeing the map.
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic, missing_docs)]

use std::sync::Arc;

use hct_geom::robot::Robot;
use hct_plan::occupancy::{logit, CellState, OccupancyMap, OccupancySettings};
use hct_plan::{CollisionWorld, StateValidator};
use nalgebra::Point3;

fn p(x: f64, y: f64, z: f64) -> Point3<f64> {
    Point3::new(x, y, z)
}

#[test]
fn hits_and_misses_follow_octomaps_log_odds_with_clamping() {
    let s = OccupancySettings::default();
    let mut map = OccupancyMap::new(s).unwrap();
    let o = p(0.0, 0.0, 0.0);
    let target = p(1.0, 0.01, 0.01);
    let (hit, miss) = (logit(0.7) as f32, logit(0.4) as f32);
    let (lo, hi) = (logit(0.1192) as f32, logit(0.971) as f32);
    let mut want = 0.0f32;
    for t in 0..8 {
        // Many points in one cell: one update per scan.
        map.insert_cloud(&o, &[target, target, p(1.005, 0.012, 0.011)], f64::from(t))
            .unwrap();
        want = (want + hit).clamp(lo, hi);
        assert!((map.log_odds(&target).unwrap() - want).abs() < 1e-6);
    }
    assert!((want - hi).abs() < 1e-6, "clamped at the top");
    // A ray through the cell, ending behind it: misses down to the lower clamp.
    for t in 8..30 {
        map.insert_cloud(&o, &[p(2.0, 0.02, 0.02)], f64::from(t))
            .unwrap();
        want = (want + miss).clamp(lo, hi);
        assert!(
            (map.log_odds(&target).unwrap() - want).abs() < 1e-5,
            "scan {t}"
        );
    }
    assert!((want - lo).abs() < 1e-6);
    assert_eq!(map.state(&target), CellState::Free);
    assert_eq!(map.state(&p(3.0, 3.0, 3.0)), CellState::Unknown);
}

#[test]
fn an_end_point_wins_over_a_ray_in_the_same_scan() {
    let mut map = OccupancyMap::new(OccupancySettings::default()).unwrap();
    let o = p(0.0, 0.0, 0.0);
    let near = p(0.5, 0.01, 0.01);
    // The second ray passes through the first point's cell.
    let stats = map
        .insert_cloud(&o, &[near, p(1.0, 0.02, 0.02)], 0.0)
        .unwrap();
    assert_eq!(stats.hits, 2);
    assert!((map.log_odds(&near).unwrap() - logit(0.7) as f32).abs() < 1e-6);
    assert_eq!(map.state(&near), CellState::Occupied);
    assert_eq!(map.state(&p(0.25, 0.005, 0.005)), CellState::Free);
}

#[test]
fn max_range_cuts_rays_and_drops_their_hits() {
    let s = OccupancySettings {
        max_range: Some(1.0),
        ..Default::default()
    };
    let mut map = OccupancyMap::new(s).unwrap();
    map.insert_cloud(&p(0.0, 0.0, 0.0), &[p(3.0, 0.01, 0.01)], 0.0)
        .unwrap();
    assert_eq!(map.state(&p(3.0, 0.01, 0.01)), CellState::Unknown);
    assert_eq!(map.state(&p(0.9, 0.003, 0.003)), CellState::Free);
    assert_eq!(map.state(&p(1.1, 0.004, 0.004)), CellState::Unknown);
    assert!(map.occupied().is_empty());
}

#[test]
fn bad_input_is_an_error_or_a_counted_skip() {
    let mut map = OccupancyMap::new(OccupancySettings::default()).unwrap();
    let pts = [
        p(1.0, 0.0, 0.0),
        p(f64::NAN, 0.0, 0.0),
        p(0.0, f64::INFINITY, 1.0),
        p(1e9, 0.0, 0.0),
    ];
    let stats = map.insert_cloud(&p(0.0, 0.0, 0.0), &pts, 1.0).unwrap();
    assert_eq!((stats.points, stats.skipped, stats.hits), (4, 3, 1));
    assert!(map
        .insert_cloud(&p(f64::NAN, 0.0, 0.0), &pts[..1], 2.0)
        .is_err());
    assert!(map.insert_cloud(&p(0.0, 0.0, 0.0), &pts[..1], 0.5).is_err());
    assert!(map
        .insert_cloud(&p(0.0, 0.0, 0.0), &pts[..1], f64::NAN)
        .is_err());
    // An empty scan is fine.
    assert_eq!(
        map.insert_cloud(&p(0.0, 0.0, 0.0), &[], 3.0).unwrap().hits,
        0
    );
}

/// A wall at x = 3 m seen from the origin, with a "person" (a 40 cm square of points) at
/// x = 1.5 in front of it for the first scans, then gone.
fn scan(person: bool) -> Vec<Point3<f64>> {
    let mut pts = Vec::new();
    for i in -20..=20 {
        for j in -20..=20 {
            let (y, z) = (f64::from(i) * 0.01, f64::from(j) * 0.01);
            if person {
                pts.push(p(1.5, y, z));
            } else {
                pts.push(p(3.0, 2.0 * y, 2.0 * z));
            }
        }
    }
    pts
}

#[test]
fn free_space_rays_clear_a_person_who_left_within_nine_scans() {
    let mut map = OccupancyMap::new(OccupancySettings::default()).unwrap();
    let o = p(0.0, 0.0, 0.0);
    for t in 0..20 {
        map.insert_cloud(&o, &scan(true), f64::from(t) / 30.0)
            .unwrap();
    }
    let ghost = p(1.5, 0.0, 0.0);
    assert_eq!(map.state(&ghost), CellState::Occupied);
    let mut cleared = None;
    for t in 20..40 {
        map.insert_cloud(&o, &scan(false), f64::from(t) / 30.0)
            .unwrap();
        if cleared.is_none() && map.state(&ghost) == CellState::Free {
            cleared = Some(t - 19);
        }
    }
    // logit(0.971) / -logit(0.4) = 8.7: the ninth miss takes it below p = 0.5.
    assert_eq!(cleared, Some(9));
    assert!(map
        .occupied()
        .iter()
        .all(|k| (map.centre(*k).x - 3.0).abs() < 0.03));
}

#[test]
fn max_age_expires_a_ghost_no_ray_crosses() {
    let s = OccupancySettings {
        max_age: Some(0.5),
        ..Default::default()
    };
    let mut map = OccupancyMap::new(s).unwrap();
    let o = p(0.0, 0.0, 0.0);
    for t in 0..10 {
        map.insert_cloud(&o, &scan(true), f64::from(t) / 30.0)
            .unwrap();
    }
    let ghost = p(1.5, 0.0, 0.0);
    // Afterwards the sensor sees only something off to the side: no ray crosses the ghost.
    let side: Vec<_> = (0..50).map(|i| p(0.0, 2.0, f64::from(i) * 0.02)).collect();
    let mut last_occupied = 0.0;
    for t in 10..60 {
        let time = f64::from(t) / 30.0;
        map.insert_cloud(&o, &side, time).unwrap();
        if map.state(&ghost) == CellState::Occupied {
            last_occupied = time;
        }
    }
    let last_hit = 9.0 / 30.0;
    assert!(
        last_occupied - last_hit <= 0.5 + 1e-9 && last_occupied - last_hit > 0.45,
        "occupied until {last_occupied}"
    );
    assert_eq!(map.state(&ghost), CellState::Free);
    assert!(map.prune_expired() > 0);
    assert_eq!(map.state(&ghost), CellState::Unknown);
    // Without aging the ghost stays (OctoMap's behaviour).
    let mut plain = OccupancyMap::new(OccupancySettings::default()).unwrap();
    for t in 0..10 {
        plain
            .insert_cloud(&o, &scan(true), f64::from(t) / 30.0)
            .unwrap();
    }
    for t in 10..60 {
        plain.insert_cloud(&o, &side, f64::from(t) / 30.0).unwrap();
    }
    assert_eq!(plain.state(&ghost), CellState::Occupied);
}

#[test]
fn the_collision_world_sees_occupied_cells() {
    let robot = Robot::jaka_zu7().unwrap();
    let mut world = CollisionWorld::new(robot, 0.0).unwrap();
    let q = [0.0, 1.2, -1.0, 0.5, 1.57, 0.0];
    assert!(world.is_valid(&q));
    // Points on the tool flange's capsule.
    let poses = world.robot().link_poses(&q).unwrap();
    let env = world.robot().world_envelopes(&q, 0.0).unwrap();
    let (_, tool) = env.last().unwrap();
    let mid = Point3::from((tool.a.coords + tool.b.coords) * 0.5);
    let mut map = OccupancyMap::new(OccupancySettings::default()).unwrap();
    let sensor = poses[0] * Point3::new(2.0, 0.0, 1.5);
    map.insert_cloud(&sensor, &[mid], 0.0).unwrap();
    world.set_occupancy(Some(Arc::new(map)));
    assert!(!world.is_valid(&q));
    let contacts = world.contacts(&q).unwrap();
    assert!(contacts.iter().any(|(_, o, _)| o == "occupancy map"));
    assert!(world.clearance(&q).unwrap() <= 0.0);
    world.set_occupancy(None);
    assert!(world.is_valid(&q));
}

#[test]
fn the_person_becomes_padded_cylinders_the_arm_is_checked_against() {
    use hct_core::body::{BodyModel, BodyState};
    let model = BodyModel::default();
    // Standing 0.6 m in front of the JAKA's base.
    let state = BodyState {
        torso_position: nalgebra::Vector3::new(0.6, 0.0, 1.0),
        ..BodyState::default()
    };
    let pose = model.forward_kinematics(&state).unwrap();
    let obstacles = hct_plan::person_obstacles(&pose.cylinders, 0.05).unwrap();
    assert_eq!(obstacles.len(), 10);
    // Each cylinder's enclosing capsule contains the keypart's axis end points.
    for (o, c) in obstacles.iter().zip(&pose.cylinders) {
        let cap = o.broad_phase_capsule().unwrap();
        assert!(cap.contains(&c.base) && cap.contains(&(c.base + c.axis.into_inner() * c.length)));
    }
    let mut world = CollisionWorld::new(Robot::jaka_zu7().unwrap(), 0.0).unwrap();
    for o in obstacles {
        world.add_obstacle(o).unwrap();
    }
    // Reaching forward into the person is invalid; pointing away is fine.
    assert!(!world.is_valid(&[0.0, 1.2, -1.0, 0.5, 1.57, 0.0]));
    assert!(world.is_valid(&[3.0, 1.2, -1.0, 0.5, 1.57, 0.0]));
    assert!(hct_plan::person_obstacles(&pose.cylinders, -1.0).is_err());
}
