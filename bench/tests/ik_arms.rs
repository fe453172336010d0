//! Pose goals on the MotionBenchMaker arms: on the UR5 (a 6-R arm of UR type) every
//! solution reaches the pose, the drawn configuration is among them, 64 starts find every
//! branch 1024 find, and generic poses have the eight branches of a UR-type arm; on the
//! Panda (7 joints) with its last joint held (the redundancy parameter) the same, except the
//! count. Skipped, saying so, without the data (`HCT_MBM_DIR`).
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic, missing_docs)]

use hct_bench::mbm::{data_dir_or_skip, load_suite};
use hct_core::rng::SplitMix64;
use hct_plan::{solve_ik, IkSettings, PoseGoal};

fn wrap(x: f64) -> f64 {
    let t = std::f64::consts::TAU;
    x - t * (x / t).round()
}

#[test]
fn pose_goals_on_the_ur5_and_the_panda() {
    let Some(dir) = data_dir_or_skip() else {
        return;
    };
    for (name, link, held) in [("ur5", "tool0", None), ("panda", "panda_hand", Some(6))] {
        let suite = load_suite(&dir, name).unwrap();
        let robot = &suite.robot;
        let li = robot.link_index(link).unwrap();
        let mut rng = SplitMix64::new(5);
        let mut eight = 0;
        for _ in 0..8 {
            let q: Vec<f64> = suite
                .bounds
                .iter()
                .map(|&(lo, hi)| rng.range(lo.max(-3.0), hi.min(3.0)))
                .collect();
            let goal = PoseGoal {
                link: link.to_owned(),
                pose: robot.link_poses(&q).unwrap()[li],
            };
            let settings = IkSettings {
                fixed: held.map(|j| (j, q[j])),
                ..IkSettings::default()
            };
            let few = solve_ik(robot, &goal, None, &settings).unwrap();
            let many = solve_ik(
                robot,
                &goal,
                None,
                &IkSettings {
                    starts: 1024,
                    seed: 77,
                    ..settings.clone()
                },
            )
            .unwrap();
            assert_eq!(few.len(), many.len(), "{name}: {few:?} vs {many:?}");
            for m in &many {
                assert!(
                    few.iter()
                        .any(|f| f.iter().zip(m).all(|(x, y)| wrap(x - y).abs() < 1e-3)),
                    "{name}: {m:?} not among {few:?}"
                );
            }
            for s in &few {
                assert!(robot.within_limits(s), "{name}: {s:?}");
                let at = robot.link_poses(s).unwrap()[li];
                let dp = (at.translation.vector - goal.pose.translation.vector).norm();
                let dr = (at.rotation * goal.pose.rotation.inverse()).angle();
                assert!(dp < 2e-6 && dr < 2e-6, "{name}: {dp} m, {dr} rad");
            }
            assert!(
                few.iter()
                    .any(|s| s.iter().zip(&q).all(|(a, b)| wrap(a - b).abs() < 1e-4)),
                "{name}: {q:?} not among {few:?}"
            );
            eight += usize::from(few.len() == 8);
        }
        eprintln!("{name}: {eight} of 8 poses with 8 branches");
        if name == "ur5" {
            assert!(eight >= 6, "only {eight} of 8 UR5 poses had 8 branches");
        }
    }
}
