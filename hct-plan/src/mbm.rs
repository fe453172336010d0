//! MotionBenchMaker problem suites (feature `mesh`): a robot's URDF and SRDF, its scene
//! families, and each problem as a [`CollisionWorld`] with its [`Problem`], loaded from the
//! suite's folder layout (`<data>/<robot>/<robot>.urdf`, `.srdf`, `problems.tar.bz2` holding
//! `problems/<family>/scene0001.yaml` and `request0001.yaml`, MoveIt's YAML).
//!
//! The archive is extracted once, with the system's `tar` (bzip2), into the folder the
//! caller names; an extracted folder is reused.
//!
//! ```no_run
//! use hct_plan::mbm::MbmSuite;
//! let suite = MbmSuite::load("../shared/data/mbm".as_ref(), "panda", "target/mbm".as_ref())?;
//! for family in &suite.families {
//!     if let Some((world, problem)) = suite.problem(family, 1)? {
//!         println!("{}: {} obstacles, {} joints", family.display(), world.obstacles().len(), problem.dim());
//!     }
//! }
//! # Ok::<(), hct_plan::PlanError>(())
//! ```

use std::path::{Path, PathBuf};
use std::sync::Arc;

use hct_geom::robot::Robot;
use nalgebra::{Isometry3, Vector3};

use crate::error::{PlanError, Result};
use crate::mesh::MeshModel;
use crate::moveit::{load_request, load_scene};
use crate::pairs::PairSweep;
use crate::problem::Problem;
use crate::world::{CollisionWorld, Obstacle};

/// One robot's MotionBenchMaker suite.
pub struct MbmSuite {
    /// The robot's name in the data (`ur5`, `panda`).
    pub robot_name: String,
    /// The robot with its SRDF applied.
    pub robot: Robot,
    /// Its joint bounds.
    pub bounds: Vec<(f64, f64)>,
    /// The scene-family folders, sorted.
    pub families: Vec<PathBuf>,
    /// The robot's collision meshes and primitives (parry3d), for the exact narrow phase
    /// and the path audit.
    pub mesh: Arc<MeshModel>,
    /// The same model ending at its convex pieces ([`MeshModel::conservative`]): a
    /// narrow phase for planning that never says "free" where the meshes touch.
    pub pieces: Arc<MeshModel>,
    /// Self-collision link pairs whose collision geometry is certified never to touch
    /// ([`CollisionWorld::never_touching_pairs`] on the meshes, no padding): the problems'
    /// worlds do not check them.
    pub never_touching: Vec<(usize, usize)>,
    /// The batched sphere screen ([`MbmSuite::with_screen`] builds it;
    /// [`crate::CertifiedMotion::with_screen`] has the swept check ask it).
    pub screen: Option<Arc<crate::batch::BallScreen>>,
}

fn load_error(file: &Path, reason: impl std::fmt::Display) -> PlanError {
    PlanError::Load {
        file: file.display().to_string(),
        reason: reason.to_string(),
    }
}

impl MbmSuite {
    /// Loads `robot_name`'s suite from `data`, its problems extracted into
    /// `extract_to/<robot_name>` (kept for the next load). Errors ([`PlanError::Load`]) when
    /// the data is absent, `tar` cannot extract it, or a file does not parse.
    pub fn load(data: &Path, robot_name: &str, extract_to: &Path) -> Result<MbmSuite> {
        let robot_dir = data.join(robot_name);
        if !robot_dir.is_dir() {
            return Err(load_error(
                &robot_dir,
                "MotionBenchMaker data not found (a folder per robot with its URDF, SRDF and problems.tar.bz2)",
            ));
        }
        let out = extract_to.join(robot_name);
        if !out.join("problems").is_dir() {
            std::fs::create_dir_all(&out).map_err(|e| load_error(&out, e))?;
            let archive = robot_dir.join("problems.tar.bz2");
            let st = std::process::Command::new("tar")
                .arg("xjf")
                .arg(&archive)
                .arg("-C")
                .arg(&out)
                .status()
                .map_err(|e| load_error(&archive, format!("cannot run tar: {e}")))?;
            if !st.success() {
                return Err(load_error(&archive, "tar could not extract it"));
            }
        }
        let mut robot = Robot::from_urdf_file(&robot_dir.join(format!("{robot_name}.urdf")))?;
        robot.apply_srdf_file(&robot_dir.join(format!("{robot_name}.srdf")))?;
        // Finite bounds also for a continuous joint (two turns either side of zero).
        let bounds = Problem::joint_bounds(&robot);
        let problems = out.join("problems");
        let mut families: Vec<_> = std::fs::read_dir(&problems)
            .map_err(|e| load_error(&problems, e))?
            .filter_map(|e| e.ok().map(|e| e.path()))
            .filter(|p| p.is_dir())
            .collect();
        families.sort();
        let mesh = Arc::new(MeshModel::new(&robot)?);
        let never_touching = mesh
            .exact(&CollisionWorld::new(robot.clone(), 0.0)?)
            .never_touching_pairs(&PairSweep::default())?;
        let pieces = Arc::new(mesh.conservative());
        Ok(MbmSuite {
            robot_name: robot_name.to_owned(),
            robot,
            bounds,
            families,
            mesh,
            pieces,
            never_touching,
            screen: None,
        })
    }

    /// Puts sphere envelopes in front of the planning model [`MbmSuite::pieces`]
    /// ([`MeshModel::with_spheres`], used as `usage` says); the meshes the audit uses stay
    /// as they are. Errors as [`MeshModel::with_spheres`] does.
    pub fn with_spheres(
        &mut self,
        settings: &crate::spheres::SphereSettings,
        usage: crate::mesh::BallUse,
    ) -> Result<()> {
        let pieces = (*self.pieces)
            .clone()
            .with_spheres(&self.robot, settings, usage)?;
        self.pieces = Arc::new(pieces);
        Ok(())
    }

    /// Builds the batched sphere screen [`MbmSuite::screen`] over `balls` (per link, as
    /// [`crate::spheres::robot_balls`] or [`crate::spheres::capsule_balls`] give them).
    /// Errors as [`crate::batch::BallScreen::new`] does.
    pub fn with_screen(&mut self, balls: Arc<Vec<Vec<crate::spheres::Ball>>>) -> Result<()> {
        self.screen = Some(Arc::new(crate::batch::BallScreen::new(&self.robot, balls)?));
        Ok(())
    }

    /// `world` (a problem's, from [`MbmSuite::problem`]) with every self pair the robot's SRDF
    /// leaves checked — the never-touching ones back — and the suite's meshes as its narrow
    /// phase: the world an audit re-checks a planned path in, taking nothing from the sweep.
    /// Errors as [`CollisionWorld::new`] does.
    pub fn audit_world(&self, world: &CollisionWorld) -> Result<CollisionWorld> {
        let fresh = CollisionWorld::new(world.robot().clone(), world.padding())?;
        let mut full = world.clone();
        full.self_pairs = fresh.self_pairs;
        Ok(self.mesh.exact(&full))
    }

    /// Problem `k` (from 1) of `family`: its collision world (the scene's obstacles, no
    /// padding) and start/goal, or `None` past the family's last problem. The UR5 stands on a
    /// pedestal its URDF lacks (see the data's README): a 0.4 × 0.4 × 0.914 m box under it,
    /// which its base and shoulder links may touch. The suite's never-touching pairs are not
    /// checked (with or without the narrow phase: their meshes cannot touch).
    pub fn problem(&self, family: &Path, k: usize) -> Result<Option<(CollisionWorld, Problem)>> {
        let (scene, req) = (
            family.join(format!("scene{k:04}.yaml")),
            family.join(format!("request{k:04}.yaml")),
        );
        if !scene.exists() {
            return Ok(None);
        }
        let mut world = CollisionWorld::new(self.robot.clone(), 0.0)?;
        world.ignore_link_pairs(&self.never_touching);
        if self.robot_name == "ur5" {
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
