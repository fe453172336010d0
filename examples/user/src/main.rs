//! The user's pipeline against the paper's on the simulated cell, then the user's planner
//! swapped with RRT-Connect on a pose goal. `cargo run --release -p hct-user [-- --frames N]`.

use hct_core::body::BodyModel;
use hct_core::depth::{DepthSampler, DiscMean};
use hct_core::fusion::{ConfidenceWeightedFusion, KeypointFuser};
use hct_core::pipeline::{BodyPipeline, HeatmapDetector, KeypointEstimator, KeypointPipeline};
use hct_core::robot::Robot;
use hct_plan::prelude::*;
use hct_sim::{cell::Cell, detector::SimHeatmapModel, scene::Scene};
use hct_user::{MostConfident, NearQuartile, ViaPoint};
use nalgebra::{Isometry3, Translation3, UnitQuaternion, Vector3};

/// Any error of the stages, boxed.
type Out<T> = std::result::Result<T, Box<dyn std::error::Error>>;

/// Median fused and tree keypoint errors (m) over `frames` frames of scene 2.
fn errors<S: DepthSampler, F: KeypointFuser>(s: S, f: F, frames: usize) -> Out<[f64; 2]> {
    let mut scene = Scene::paper_scenes()?[1].clone();
    scene.resolution_scale = 0.5;
    let detector = HeatmapDetector {
        model: SimHeatmapModel::new(scene.detector, 4),
        decode: Default::default(),
    };
    let estimator = KeypointEstimator::new(scene.cameras.len(), Default::default(), s, f)?;
    let stages = KeypointPipeline::new(detector, estimator);
    let mut pipeline = BodyPipeline::new(stages, BodyModel::default(), Default::default())?;
    let (mut cell, mut fused, mut tree) = (Cell::new(&scene, 4)?, Vec::new(), Vec::new());
    for _ in 0..frames {
        let frame = cell.step(&[])?;
        pipeline.stages.detector.model.set_truth(&frame.truth);
        pipeline.process(&frame.frames, &frame.robot_envelopes)?;
        let truth = &frame.truth.pose.keypoints;
        for (k, t) in pipeline
            .keypoints()
            .iter()
            .flat_map(|k| k.fused.iter().zip(truth))
        {
            fused.extend(k.map(|k| (k.position - t).norm()));
        }
        for (k, t) in pipeline
            .pose()
            .iter()
            .flat_map(|p| p.keypoints.iter().zip(truth))
        {
            tree.push((k - t).norm());
        }
    }
    Ok([fused, tree].map(|mut v| {
        v.sort_by(f64::total_cmp);
        v.get(v.len() / 2).copied().unwrap_or(f64::NAN)
    }))
}

/// A user's pipeline: their own depth sampler and fuser beside the paper's.
#[derive(Debug, clap::Parser)]
struct Cli {
    /// Frames.
    #[arg(long, default_value_t = 60)]
    frames: usize,
}

fn main() -> Out<()> {
    let frames = <Cli as clap::Parser>::parse().frames;
    let paper = errors(DiscMean::default(), ConfidenceWeightedFusion, frames)?;
    let user = errors(NearQuartile { radius: 3.0 }, MostConfident, frames)?;
    println!("median keypoint error, scene 2, {frames} frames: fused / tree (mm)");
    println!(
        "  paper (disc mean, Eq. 9):        {:.1} / {:.1}",
        1e3 * paper[0],
        1e3 * paper[1]
    );
    println!(
        "  user (near quartile, best view): {:.1} / {:.1}",
        1e3 * user[0],
        1e3 * user[1]
    );

    // A pose goal for the JAKA's flange, pointing down beside a box, and two planners.
    let mut world = CollisionWorld::with_geometry(Robot::jaka_zu7()?, 0.01)?;
    let (pose, half) = (
        Isometry3::translation(0.45, 0.0, 0.3),
        Vector3::new(0.08, 0.2, 0.08),
    );
    world.add_obstacle(Obstacle::Box { pose, half })?;
    let down = UnitQuaternion::from_euler_angles(std::f64::consts::PI, 0.0, 0.0);
    let goal = PoseGoal {
        link: "Link_6".into(),
        pose: Isometry3::from_parts(Translation3::new(0.4, -0.45, 0.25), down),
    };
    // The start: the first collision-free configuration with the flange across the box.
    let across = Isometry3::from_parts(Translation3::new(0.4, 0.45, 0.25), down);
    let starts = solve_ik(
        world.robot(),
        &PoseGoal {
            link: "Link_6".into(),
            pose: across,
        },
        None,
        &IkSettings::default(),
    )?;
    let start = starts
        .into_iter()
        .find(|q| world.is_valid(q))
        .ok_or("no free start")?;
    let problem = Problem::to_pose(world.robot(), &start, &goal, &IkSettings::default())?;
    let motion = DiscreteMotion {
        state: &world,
        resolution: 0.02,
    };
    let validity = Validity {
        state: &world,
        motion: &motion,
    };
    println!("pose goal: {} configurations reach it", problem.goals.len());
    // The swap: the user's planner or one by name, behind the same trait.
    let planners: Vec<Box<dyn Planner>> = vec![
        Box::new(ViaPoint { seed: 3 }),
        planner_by_name("rrt_connect", &[("seed", 3u64.into())])?,
    ];
    for mut planner in planners {
        let r = planner.solve(&problem, &validity, &IterationLimit(20_000))?;
        if r.status != PlanStatus::ExactSolution {
            return Err(format!(
                "{} did not solve the pose goal: {:?}",
                planner.name(),
                r.status
            )
            .into());
        }
        let length = path_length(&r.path);
        println!(
            "  {:<12} {:?}, {} states, {length:.2} rad",
            planner.name(),
            r.status,
            r.path.len()
        );
    }
    Ok(())
}
