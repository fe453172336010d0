//! The JAKA Zu7 moves down past a person's forearm held still beside its path (no
//! perception: the estimate is given, tracked at rest): the speed and separation monitor
//! slows it as the separation shrinks towards the protective distance (with the forearm
//! 15 cm away the arm crawls at a few per cent of its planned speed), and it never enters
//! the padded forearm. Prints one line per 100 ms cycle.
//!
//! `cargo run --release -p hct-control --example avoid_box`

use hct_control::{Controller, ControllerSettings, PersonEstimate, PersonPart, SsmMonitor};
use hct_geom::robot::Robot;
use hct_geom::shape::Cylinder;
use hct_plan::{KinematicLimits, RrtConnect, SepticSmoother};
use nalgebra::{Isometry3, Point3, Vector3};

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let robot = Robot::jaka_zu7()?;
    let deg = |v: [f64; 6]| v.iter().map(|d| d.to_radians()).collect::<Vec<_>>();
    let (up, down) = (
        deg([25.0, 35.0, 0.0, 50.0, 90.0, 0.0]),
        deg([25.0, 15.0, 0.0, 30.0, 90.0, 0.0]),
    );
    let world = hct_control::world_at_rest(robot, Vec::new(), &up)?;
    let limits = KinematicLimits::uniform(6, 1.57, 6.0, 60.0);
    let settings = ControllerSettings::default();
    let mut c = Controller::new(
        world,
        Isometry3::identity(),
        limits,
        &up,
        RrtConnect::default(),
        SepticSmoother,
        SsmMonitor::new(settings.ssm)?,
        settings,
    )?;
    // A forearm held still beside the path, tracked (velocity zero).
    let links = c.links_at(&up)?;
    let ee = links.last().map_or(Point3::origin(), |l| l.a);
    let forearm = Cylinder {
        base: ee + Vector3::new(0.3, 0.32, -0.14),
        axis: -Vector3::x_axis(),
        radius: 0.04,
        length: 0.26,
    };
    let person = PersonEstimate {
        time: 0.0,
        parts: vec![PersonPart {
            cylinder: forearm,
            padding: 0.03,
            velocity: Some(Vector3::zeros()),
        }],
    };
    println!(
        "start free of the static world: {}",
        hct_plan::StateValidator::is_valid(c.world(), &up)
    );
    println!(
        "goal free of the static world: {} {:?}",
        hct_plan::StateValidator::is_valid(c.world(), &down),
        c.world().contacts(&down)?
    );
    c.set_goal(&down)?;
    for k in 0..60 {
        let r = c.cycle(&person, 0.1)?;
        let a = r.assessment.map(|a| (a.speed_scale, a.clearance));
        println!(
            "cycle {k:2}: {:?} blocked {} plan {:?} new {} scale/clearance {:?}",
            r.status, r.blocked, r.plan, r.new_trajectory, a
        );
        if c.done() {
            break;
        }
    }
    println!("replans {}, done {}", c.replans(), c.done());
    Ok(())
}
