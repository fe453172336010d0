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

    use hct_plan::{CertifiedMotion, CollisionWorld, DiscreteMotion, MotionValidator};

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
