//! Fixtures shared by hct's benchmarks: seeded synthetic inputs of the sizes the issues name.
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]

use hct_core::heatmap::Heatmaps;
use hct_core::rng::SplitMix64;
use nalgebra::Point2;

/// HRNet-W32's output size: 17 × 64 × 48.
pub const HEATMAP_SHAPE: (usize, usize, usize) = (17, 64, 48);

/// 17 × 64 × 48 heatmaps with one Gaussian peak (σ = 2 cells) per channel on low noise,
/// peaks drawn from `seed`.
pub fn hrnet_heatmaps(seed: u64) -> Heatmaps {
    let (k, h, w) = HEATMAP_SHAPE;
    let mut rng = SplitMix64::new(seed);
    let data = (0..k * h * w)
        .map(|_| (0.02 * rng.uniform()) as f32)
        .collect();
    let mut hm = Heatmaps::new(k, h, w, data).unwrap();
    for c in 0..k {
        let centre = Point2::new(
            rng.range(2.0, w as f64 - 2.0),
            rng.range(2.0, h as f64 - 2.0),
        );
        hm.splat_gaussian(c, centre, 2.0, rng.range(0.3, 0.95))
            .unwrap();
    }
    hm
}

/// The value after `name` in `args`, parsed, else `default` (examples' flag parsing).
///
/// # Panics
/// On a value that does not parse (examples only).
pub fn arg<T: std::str::FromStr>(args: &[String], name: &str, default: T) -> T {
    args.iter()
        .position(|a| a == name)
        .and_then(|i| args.get(i + 1))
        .map(|v| {
            v.parse()
                .unwrap_or_else(|_| panic!("bad value for {name}: {v}"))
        })
        .unwrap_or(default)
}

/// MotionBenchMaker problems (`../shared/data/mbm`, or `HCT_MBM_DIR`): robots, scene
/// families, and one problem's collision world, shared by the `mbm` and `planner_swap`
/// examples.
pub mod mbm {
    use std::path::{Path, PathBuf};
    use std::sync::Arc;

    use hct_core::robot::Robot;
    use hct_plan::mesh::MeshModel;
    use hct_plan::moveit::{load_request, load_scene};
    use hct_plan::{
        CertifiedMotion, CollisionWorld, DiscreteMotion, MotionValidator, Obstacle, PlanError,
        Problem,
    };
    use nalgebra::{Isometry3, Vector3};

    /// The checker the MotionBenchMaker examples plan with, from `--check meshes|capsules`
    /// (default meshes: the capsule envelopes with the collision meshes where they touch;
    /// capsules: the envelopes alone) and `--motion certified|discrete` (default certified:
    /// conservative advancement; discrete: states every 0.01 rad). Panics with the usage on
    /// another value (an example's argument error).
    #[derive(Debug, Clone)]
    pub struct Checker {
        /// `meshes` or `capsules`.
        pub check: String,
        /// `certified` or `discrete`.
        pub motion: String,
    }

    impl Checker {
        /// From the command line.
        pub fn from_args(args: &[String]) -> Checker {
            let check: String = crate::arg(args, "--check", "meshes".to_owned());
            let motion: String = crate::arg(args, "--motion", "certified".to_owned());
            assert!(
                check == "meshes" || check == "capsules",
                "--check meshes|capsules"
            );
            assert!(
                motion == "certified" || motion == "discrete",
                "--motion certified|discrete"
            );
            Checker { check, motion }
        }

        /// The world to check against: `exact` (with the narrow phase) or `capsules`.
        pub fn world<'a>(
            &self,
            capsules: &'a CollisionWorld,
            exact: &'a CollisionWorld,
        ) -> &'a CollisionWorld {
            if self.check == "meshes" {
                exact
            } else {
                capsules
            }
        }

        /// The motion validator on `world`.
        pub fn motion<'a>(&self, world: &'a CollisionWorld) -> Motion<'a> {
            if self.motion == "certified" {
                Motion::Certified(CertifiedMotion::new(world))
            } else {
                Motion::Discrete(DiscreteMotion {
                    state: world,
                    resolution: 0.01,
                })
            }
        }
    }

    /// [`Checker::motion`]'s validator.
    #[derive(Debug, Clone, Copy)]
    pub enum Motion<'a> {
        /// Conservative advancement.
        Certified(CertifiedMotion<'a>),
        /// States every 0.01 rad.
        Discrete(DiscreteMotion<&'a CollisionWorld>),
    }

    impl MotionValidator for Motion<'_> {
        fn is_valid_motion(&self, a: &[f64], b: &[f64]) -> bool {
            match self {
                Motion::Certified(m) => m.is_valid_motion(a, b),
                Motion::Discrete(m) => m.is_valid_motion(a, b),
            }
        }
    }

    /// The data folder: `HCT_MBM_DIR`, else `../shared/data/mbm` beside the workspace.
    pub fn data_dir() -> PathBuf {
        std::env::var_os("HCT_MBM_DIR").map_or_else(
            || PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../shared/data/mbm"),
            PathBuf::from,
        )
    }

    /// One robot's problems, extracted once into `bench/out/mbm/<robot>` with the system
    /// `tar` (bzip2).
    pub struct Suite {
        /// `ur5` or `panda`.
        pub robot_name: String,
        /// The robot with its SRDF.
        pub robot: Robot,
        /// Joint bounds.
        pub bounds: Vec<(f64, f64)>,
        /// Scene-family folders, sorted.
        pub families: Vec<PathBuf>,
        /// The robot's collision meshes and primitives (parry3d), for the exact narrow
        /// phase and the path audit.
        pub mesh: Arc<MeshModel>,
    }

    impl Suite {
        /// Loads `robot_name`'s suite from `dir`. Errors (as text) when the data is absent.
        pub fn load(dir: &Path, robot_name: &str) -> Result<Suite, String> {
            if !dir.is_dir() {
                return Err(format!(
                    "MotionBenchMaker data not found at {} (set HCT_MBM_DIR)",
                    dir.display()
                ));
            }
            let out = Path::new(env!("CARGO_MANIFEST_DIR"))
                .join("out/mbm")
                .join(robot_name);
            if !out.join("problems").is_dir() {
                std::fs::create_dir_all(&out).map_err(|e| e.to_string())?;
                let st = std::process::Command::new("tar")
                    .arg("xjf")
                    .arg(dir.join(robot_name).join("problems.tar.bz2"))
                    .arg("-C")
                    .arg(&out)
                    .status()
                    .map_err(|e| format!("cannot run tar: {e}"))?;
                if !st.success() {
                    return Err("tar could not extract the problems".into());
                }
            }
            let mut robot =
                Robot::from_urdf_file(&dir.join(robot_name).join(format!("{robot_name}.urdf")))
                    .map_err(|e| e.to_string())?;
            robot
                .apply_srdf_file(&dir.join(robot_name).join(format!("{robot_name}.srdf")))
                .map_err(|e| e.to_string())?;
            let bounds = robot
                .active_joints()
                .map(|j| (j.limits.lower, j.limits.upper))
                .collect();
            let mut families: Vec<_> = std::fs::read_dir(out.join("problems"))
                .map_err(|e| e.to_string())?
                .filter_map(|e| e.ok().map(|e| e.path()))
                .collect();
            families.sort();
            let mesh = Arc::new(MeshModel::new(&robot).map_err(|e| e.to_string())?);
            Ok(Suite {
                robot_name: robot_name.to_owned(),
                mesh,
                robot,
                bounds,
                families,
            })
        }

        /// Problem `k` (from 1) of `family`: its collision world and start/goal, or `None`
        /// past the family's last problem.
        pub fn problem(
            &self,
            family: &Path,
            k: usize,
        ) -> Result<Option<(CollisionWorld, Problem)>, PlanError> {
            let (scene, req) = (
                family.join(format!("scene{k:04}.yaml")),
                family.join(format!("request{k:04}.yaml")),
            );
            if !scene.exists() {
                return Ok(None);
            }
            let mut world = CollisionWorld::new(self.robot.clone(), 0.0)?;
            if self.robot_name == "ur5" {
                // The pedestal the UR5 stands on (not in its URDF; see the data's README).
                world.add_obstacle(Obstacle::Box {
                    pose: Isometry3::translation(0.0, 0.0, 0.4572),
                    half: Vector3::new(0.2, 0.2, 0.4572),
                })?;
                world.allow_contact("base_link", 0)?;
                world.allow_contact("shoulder_link", 0)?;
            }
            for (_, o) in load_scene(&scene)? {
                world.add_obstacle(o)?;
            }
            let (start, goal) = load_request(&req, &self.robot)?;
            Ok(Some((
                world,
                Problem {
                    bounds: self.bounds.clone(),
                    start,
                    goals: vec![goal],
                },
            )))
        }
    }

    /// The `p`-quantile (nearest rank) of `v`; NaN when empty.
    pub fn pct(v: &mut [f64], p: f64) -> f64 {
        if v.is_empty() {
            return f64::NAN;
        }
        v.sort_by(f64::total_cmp);
        v[((v.len() as f64 * p).ceil() as usize).clamp(1, v.len()) - 1]
    }
}
