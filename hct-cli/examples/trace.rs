//! Frame-by-frame trace of one trial: what each camera's detector reported, what was
//! recognised, and where the tree put the torso against the truth. For debugging a scene.
//!
//! ```text
//! cargo run --release -p hct-cli --example trace -- [SCENE 1|2|3] [SYSTEM] [FRAMES]
//! ```
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic, missing_docs)]

use hct_cli::experiment::{Perceived, Perception};
use hct_core::body::{BodyState, Keypart, Keypoint};
use hct_sim::cell::{Cell, Visibility};
use hct_sim::scene::Scene;

/// Frame-by-frame trace of one trial.
#[derive(Debug, clap::Parser)]
struct Cli {
    /// Paper scene (1, 2 or 3).
    #[arg(default_value_t = 1, value_parser = clap::value_parser!(u8).range(1..=3))]
    scene: u8,
    /// Visual system.
    #[arg(default_value = "single-fixed")]
    system: String,
    /// Frames.
    #[arg(default_value_t = 30)]
    frames: usize,
}

fn main() {
    let cli = <Cli as clap::Parser>::parse();
    let idx = usize::from(cli.scene);
    let scene = Scene::paper_scenes().unwrap()[idx - 1].clone();
    let sys = hct_cli::VisualSystem::by_name(&cli.system, &scene).unwrap();
    let frames = cli.frames;
    let scene = sys.scene_for(&scene).unwrap();
    let mut cell = Cell::new(&scene, 1000).unwrap();
    // The settings of `run_trial`, so the trace shows what the experiment runs.
    let mut perception = Perception::new(&scene, 1000, &Default::default()).unwrap();
    let mut prev = BodyState::default();
    for _ in 0..frames {
        let f = cell.step(&[]).unwrap();
        let Perceived {
            detections: dets,
            keypoints: kf,
            body,
            tentative,
            ..
        } = perception.step(&f, &prev).unwrap();
        // Fused keypoint error in mm, "-" when not fused.
        let fused_mm = |k: &Keypoint| {
            kf.fused[k.index()].map_or("-".into(), |x| {
                format!(
                    "{:.0}",
                    (x.position - f.truth.pose.keypoint(*k)).norm() * 1000.0
                )
            })
        };
        let vis: Vec<usize> = f
            .truth
            .cameras
            .iter()
            .map(|c| {
                c.visibility
                    .iter()
                    .filter(|v| **v == Visibility::Visible)
                    .count()
            })
            .collect();
        let conf: Vec<String> = dets
            .iter()
            .map(|d| format!("{:.2}", d.confidences().iter().sum::<f64>() / 17.0))
            .collect();
        let fused = kf.fused.iter().filter(|x| x.is_some()).count();
        let kerr: Vec<String> = [
            Keypoint::LeftShoulder,
            Keypoint::LeftHip,
            Keypoint::LeftWrist,
        ]
        .iter()
        .map(fused_mm)
        .collect();
        let torso = body.estimate.as_ref().map(|e| e.pose.cylinders[0].center());
        let tt = f.truth.pose.cylinders[0].center();
        println!(
            "t={:.1} visible/cam {:?} mean conf {:?} fused {fused} err(lsh,lhip,lwr) {:?} observed {} torso est {:?} truth ({:.2},{:.2},{:.2})",
            f.time, vis, conf, kerr, body.observed.iter().filter(|x| **x).count(),
            torso.map(|c| format!("({:.2},{:.2},{:.2})", c.x, c.y, c.z)), tt.x, tt.y, tt.z
        );
        if let Some(e) = &body.estimate {
            let errs: Vec<String> = Keypart::ALL
                .iter()
                .map(|p| {
                    let j = p.index();
                    let a = e.pose.cylinders[j]
                        .axis
                        .dot(&f.truth.pose.cylinders[j].axis)
                        .clamp(-1.0, 1.0)
                        .acos()
                        .to_degrees();
                    format!(
                        "{}:{:.0}/{:?}/{}",
                        &p.name()[..p.name().len().min(9)],
                        a,
                        e.parts[j].status,
                        e.parts[j].points
                    )
                })
                .collect();
            println!("   axis err {}", errs.join(" "));
            let ll = Keypart::LeftLowerLeg;
            let cl = body.clouds.get(ll);
            let cen = cl
                .iter()
                .fold(nalgebra::Vector3::zeros(), |a, p| a + p.coords)
                / cl.len().max(1) as f64;
            println!("   LLL est angles {:?} truth {:?} cloud centroid {:?} truth centre {:?} est centre {:?} n {}", e.state.angles(ll), f.truth.state.angles(ll), cen.as_slice(), f.truth.pose.cylinders[ll.index()].center().coords.as_slice(), e.pose.cylinders[ll.index()].center().coords.as_slice(), cl.len());
            let lul = Keypart::LeftUpperLeg;
            println!(
                "   LUL est angles {:?} truth {:?}; torso rot est {:?} truth {:?}",
                e.state.angles(lul),
                f.truth.state.angles(lul),
                e.state.torso_rotation.as_slice(),
                f.truth.state.torso_rotation.as_slice()
            );
            let lifted: Vec<String> = Keypoint::ALL.iter().map(fused_mm).collect();
            println!("   lifted mm {}", lifted.join(" "));
            if !tentative {
                prev = e.state.clone();
            }
        }
    }
}
