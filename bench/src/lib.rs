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

/// MotionBenchMaker problems (`../shared/data/mbm`, or `HCT_MBM_DIR`): robots, scene
/// families, and one problem's collision world, shared by the `mbm` and `planner_swap`
/// examples.
pub mod mbm {
    use std::path::{Path, PathBuf};

    use hct_plan::{CertifiedMotion, CollisionWorld, DiscreteMotion, MotionValidator};

    /// What the MotionBenchMaker examples check states against.
    #[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
    pub enum Check {
        /// The capsule envelopes with the meshes' convex pieces where they touch
        /// ([`hct_plan::mesh::MeshModel::conservative`]: never "free" where the meshes
        /// touch, and no TriMesh query).
        Pieces,
        /// The capsule envelopes with the collision meshes where they touch (exact).
        Meshes,
        /// The envelopes alone (conservative; the suite's worlds still skip the self pairs
        /// proved on the meshes never to touch).
        Capsules,
    }

    /// How the MotionBenchMaker examples check segments.
    #[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
    pub enum MotionKind {
        /// Conservative advancement: every state of a segment certified.
        Certified,
        /// States every 0.01 rad.
        Discrete,
    }

    /// The checker the MotionBenchMaker examples plan with: `--check pieces|meshes|capsules`
    /// (default pieces) and `--motion certified|discrete` (default certified), flattened
    /// into each example's command line.
    #[derive(Debug, Clone, clap::Args)]
    pub struct Checker {
        /// States against the meshes' convex pieces or the meshes themselves (behind the
        /// capsules), or the capsules alone.
        #[arg(long, value_enum, default_value = "pieces")]
        pub check: Check,
        /// Segments certified by conservative advancement, or states every 0.01 rad.
        #[arg(long, value_enum, default_value = "certified")]
        pub motion: MotionKind,
        /// Sphere envelopes in front of the pieces (`--check pieces` only): none, for the
        /// touch tests, or for the touch tests and the distances.
        #[arg(long, value_enum, default_value = "none")]
        pub spheres: SphereUse,
        /// The certified check's swept pre-check, metres of inflation (0: off;
        /// [`CertifiedMotion::sweep`]).
        #[arg(long, default_value_t = 0.02)]
        pub sweep: f64,
        /// The swept check asks a batched sphere screen first ([`hct_plan::batch`]; unused
        /// with `--sweep 0`): none, balls along the envelope capsules, or the balls fitted
        /// to the meshes (`--spheres` other than none).
        #[arg(long, value_enum, default_value = "capsules")]
        pub batch: BatchBalls,
    }

    /// Where the MotionBenchMaker examples use sphere envelopes ([`hct_plan::spheres`]).
    #[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
    pub enum SphereUse {
        /// Not at all.
        None,
        /// Links whose balls are apart are apart without a GJK query.
        Touch,
        /// That, and distances stop at the balls where they are apart.
        Distances,
        /// The balls are the whole narrow phase (no GJK; conservative).
        Only,
    }

    /// Which balls the batched screen uses ([`Checker::batch`]).
    #[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
    pub enum BatchBalls {
        /// No screen.
        None,
        /// Balls along the envelope capsules ([`hct_plan::batch::BallScreen::from_capsules`],
        /// spacing 0.5 of the radius).
        Capsules,
        /// The balls fitted to the meshes (the `--spheres` fit).
        Mesh,
    }

    impl std::fmt::Display for BatchBalls {
        fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
            f.write_str(match self {
                BatchBalls::None => "none",
                BatchBalls::Capsules => "capsules",
                BatchBalls::Mesh => "mesh",
            })
        }
    }

    impl std::fmt::Display for SphereUse {
        fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
            f.write_str(match self {
                SphereUse::None => "none",
                SphereUse::Touch => "touch",
                SphereUse::Distances => "distances",
                SphereUse::Only => "only",
            })
        }
    }

    impl std::fmt::Display for Check {
        fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
            f.write_str(match self {
                Check::Pieces => "pieces",
                Check::Meshes => "meshes",
                Check::Capsules => "capsules",
            })
        }
    }

    impl std::fmt::Display for MotionKind {
        fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
            f.write_str(match self {
                MotionKind::Certified => "certified",
                MotionKind::Discrete => "discrete",
            })
        }
    }

    impl Checker {
        /// Fits the sphere envelopes the checker asks for onto `suite`'s planning model and
        /// builds its batched screen. Errors on `--batch mesh` without `--spheres`.
        pub fn prepare(&self, suite: &mut Suite) -> Result<(), String> {
            use hct_plan::mesh::BallUse;
            if self.batch == BatchBalls::Mesh && self.spheres == SphereUse::None {
                return Err("--batch mesh needs --spheres touch, distances or only".to_owned());
            }
            match self.batch {
                BatchBalls::None => {}
                BatchBalls::Capsules => {
                    let s = hct_plan::batch::BallScreen::from_capsules(&suite.robot, 0.5)
                        .map_err(|e| e.to_string())?;
                    suite.screen = Some(std::sync::Arc::new(s));
                }
                BatchBalls::Mesh => {}
            }
            let usage = match self.spheres {
                SphereUse::None => return Ok(()),
                SphereUse::Touch => BallUse::Screen,
                SphereUse::Distances => BallUse::Distances,
                SphereUse::Only => BallUse::Only,
            };
            suite
                .with_spheres(&hct_plan::spheres::SphereSettings::default(), usage)
                .map_err(|e| e.to_string())?;
            if self.batch == BatchBalls::Mesh {
                if let Some(b) = suite.pieces.shared_balls() {
                    suite.with_screen(b).map_err(|e| e.to_string())?;
                }
            }
            Ok(())
        }

        /// The world to check against, from a problem's capsule world: with the suite's
        /// pieces or meshes as its narrow phase, or the capsules alone.
        pub fn world(&self, suite: &Suite, capsules: &CollisionWorld) -> CollisionWorld {
            match self.check {
                Check::Pieces => suite.pieces.exact(capsules),
                Check::Meshes => suite.mesh.exact(capsules),
                Check::Capsules => capsules.clone(),
            }
        }

        /// The motion validator on `world` (a world of `suite`'s, from [`Checker::world`]):
        /// certified motion asks the suite's batched screen first where `--batch` asks for
        /// one.
        pub fn motion<'a>(&self, world: &'a CollisionWorld, suite: &'a Suite) -> Motion<'a> {
            if self.motion == MotionKind::Certified {
                let m = CertifiedMotion {
                    sweep: self.sweep,
                    ..CertifiedMotion::new(world)
                };
                let m = match (self.batch, suite.screen.as_deref()) {
                    (BatchBalls::None, _) | (_, None) => m,
                    // The suite's own robot: the screen fits its worlds; if not, say so and
                    // go on without it (the same answers, only slower).
                    (_, Some(s)) => m.with_screen(s).unwrap_or_else(|e| {
                        eprintln!("batched screen not used: {e}");
                        m
                    }),
                };
                Motion::Certified(m)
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

    /// The data folder when it is there; without it `None`, after saying so on stderr —
    /// or a panic when `HCT_REQUIRE_MBM` is set (CI, where the data must be found).
    pub fn data_dir_or_skip() -> Option<PathBuf> {
        let dir = data_dir();
        if dir.is_dir() {
            return Some(dir);
        }
        let msg = format!(
            "MotionBenchMaker data not found at {} (set HCT_MBM_DIR)",
            dir.display()
        );
        assert!(std::env::var_os("HCT_REQUIRE_MBM").is_none(), "{msg}");
        eprintln!("SKIPPED: {msg}");
        None
    }

    /// One robot's problems ([`hct_plan::mbm::MbmSuite`]), extracted once into
    /// `bench/out/mbm/<robot>`.
    pub type Suite = hct_plan::mbm::MbmSuite;

    /// [`Suite::load`] with the bench's extraction folder; errors as text.
    pub fn load_suite(dir: &Path, robot_name: &str) -> Result<Suite, String> {
        let out = Path::new(env!("CARGO_MANIFEST_DIR")).join("out/mbm");
        Suite::load(dir, robot_name, &out).map_err(|e| format!("{e} (set HCT_MBM_DIR)"))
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

/// Prints the library's log (OMPL's through hct-ffi, hct's warnings) on stderr, filtered by
/// `RUST_LOG` (default `warn`): what the examples call first.
pub fn init_logger() {
    // A second call (a test harness that already set one) keeps the first logger.
    let _ = env_logger::Builder::from_env(env_logger::Env::default().default_filter_or("warn"))
        .try_init();
}
