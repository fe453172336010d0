//! Prints, for seeded random JAKA Zu7 configurations, how many are free of self collision
//! under the capsule envelopes, which link pairs collide most, and how many are free under
//! the links' boxes behind the capsules (`CollisionWorld::with_geometry`, zero padding).
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic, missing_docs)]

use hct_geom::robot::Robot;
use hct_plan::world::segment_segment_distance;

fn main() {
    let robot = Robot::jaka_zu7().unwrap();
    let caps: Vec<_> = robot
        .envelopes()
        .iter()
        .enumerate()
        .flat_map(|(l, c)| c.iter().map(move |c| (l, *c)))
        .collect();
    let mut rng = hct_geom::rng::SplitMix64::new(1);
    let mut counts = std::collections::BTreeMap::new();
    let n = 2000;
    let mut free = 0;
    let boxes = hct_plan::CollisionWorld::with_geometry(robot.clone(), 0.0).unwrap();
    let mut free_boxes = 0;
    for _ in 0..n {
        let q: Vec<f64> = robot
            .active_joints()
            .map(|j| rng.range(j.limits.lower.max(-3.2), j.limits.upper.min(3.2)))
            .collect();
        free_boxes += usize::from(hct_plan::StateValidator::is_valid(&boxes, &q));
        let poses = robot.link_poses(&q).unwrap();
        let w: Vec<_> = caps
            .iter()
            .map(|(l, c)| (*l, c.transformed(&poses[*l])))
            .collect();
        let mut hit = false;
        for i in 0..w.len() {
            for j in i + 1..w.len() {
                let (la, a) = w[i];
                let (lb, b) = w[j];
                if robot.pair_checked(la, lb)
                    && segment_segment_distance(&a.a, &a.b, &b.a, &b.b) <= a.radius + b.radius
                {
                    *counts
                        .entry((
                            robot.links()[la].name.clone(),
                            robot.links()[lb].name.clone(),
                        ))
                        .or_insert(0) += 1;
                    hit = true;
                }
            }
        }
        free += usize::from(!hit);
    }
    println!("{free} of {n} random configurations free of self collision");
    for (k, v) in counts {
        println!("{k:?}: {v}");
    }
    println!("{free_boxes} of {n} free of self collision under the boxes");
}
