//! A person stands between a depth sensor and a wall for a second, then walks away. The
//! occupancy map (OctoMap's semantics) is fed 30 scans a second; the arm's collision world
//! checks against it. Printed per scan: occupied cells, the state of a cell where the person
//! stood, and whether a JAKA Zu7 configuration reaching into that space is valid. Free-space
//! rays clear the cells through which the wall is seen again (9 scans); `max_age` (1 s)
//! clears the ones no ray crosses (here the cell at the person's knee, below every ray).
//!
//! ```text
//! cargo run --release -p hct-plan --example occupancy
//! ```
#![allow(clippy::unwrap_used, clippy::expect_used, missing_docs)]

use std::sync::Arc;

use hct_geom::robot::Robot;
use hct_plan::occupancy::{CellState, OccupancyMap, OccupancySettings};
use hct_plan::{CollisionWorld, StateValidator};
use nalgebra::Point3;

/// Points of a 40 × 160 cm slab (a person seen from the front) at `x`, or of the wall at
/// x = 3.
fn scan(person: bool, x: f64) -> Vec<Point3<f64>> {
    let mut pts = Vec::new();
    for i in -40..=40 {
        for j in 0..=160 {
            let (y, z) = (f64::from(i) * 0.01, f64::from(j) * 0.01);
            if person && y.abs() <= 0.2 {
                pts.push(Point3::new(x, y, z));
            } else {
                pts.push(Point3::new(3.0, 2.0 * y, z));
            }
        }
    }
    pts
}

fn main() {
    let sensor = Point3::new(-1.5, 0.0, 1.0);
    let settings = OccupancySettings {
        max_age: Some(1.0),
        ..Default::default()
    };
    let robot = Robot::jaka_zu7().unwrap();
    let mut world = CollisionWorld::new(robot, 0.0).unwrap();
    // The arm reaching forward; the person stands where its tool is.
    let q = [0.0, 1.2, -1.0, 0.5, 1.57, 0.0];
    assert!(world.is_valid(&q));
    let tool = world
        .robot()
        .world_envelopes(&q, 0.0)
        .unwrap()
        .last()
        .unwrap()
        .1
        .b;
    let mut map = OccupancyMap::new(settings).unwrap();
    let probe = Point3::new(tool.x, 0.0, 0.5);
    println!("scan | person | occupied cells | cell at the person | arm state valid");
    for k in 0..90u32 {
        let t = f64::from(k) / 30.0;
        let person = k < 30;
        map.insert_cloud(&sensor, &scan(person, tool.x), t).unwrap();
        let snapshot = Arc::new(map.clone());
        world.set_occupancy(Some(snapshot));
        if k % 6 == 0 || (29..40).contains(&k) || (58..62).contains(&k) {
            println!(
                "{k:4} | {:6} | {:14} | {:?} | {}",
                person,
                map.occupied().len(),
                map.state(&probe),
                world.is_valid(&q)
            );
        }
    }
    assert_eq!(map.state(&probe), CellState::Free);
    assert!(world.is_valid(&q), "{:?}", world.contacts(&q).unwrap());
}
