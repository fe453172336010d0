//! The mesh model agrees with the MotionBenchMaker generator: every start and goal of the
//! first problems of each family (UR5 and Panda) is collision-free under the capsule broad
//! phase + mesh narrow phase, as the problems were generated with mesh checking; and the
//! capsules alone (conservative) reject some, which is why the narrow phase exists.
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic, missing_docs)]

use hct_bench::mbm::{data_dir, data_dir_or_skip, load_suite};
use hct_plan::StateValidator;

#[test]
fn starts_and_goals_are_valid_on_the_meshes() {
    let Some(dir) = data_dir_or_skip() else {
        return;
    };
    for robot in ["ur5", "panda"] {
        let suite = load_suite(&dir, robot).unwrap();
        let (mut n, mut capsule_rejects) = (0, 0);
        for fam in &suite.families {
            for k in 1..=4 {
                let (caps, problem) = suite.problem(fam, k).unwrap().unwrap();
                let exact = suite.mesh.exact(&caps);
                for q in std::iter::once(&problem.start).chain(&problem.goals) {
                    assert!(
                        exact.is_valid(q),
                        "{robot} {} {k}: {:?}",
                        fam.display(),
                        exact.contacts(q).unwrap()
                    );
                    capsule_rejects += usize::from(!caps.is_valid(q));
                    n += 1;
                }
            }
        }
        eprintln!("{robot}: {n} states valid on the meshes, {capsule_rejects} rejected by the capsules alone");
        assert!(capsule_rejects > 0);
    }
}

/// The library loader says plainly when the data is not there, and extracts where told:
/// a fresh folder gets the problems; a family past its last problem is `None`.
#[test]
fn the_suite_loader_reports_absent_data_and_extracts_where_told() {
    let missing = std::path::Path::new("/nonexistent/mbm");
    let out = std::env::temp_dir().join(format!("hct-mbm-{}", std::process::id()));
    match hct_plan::mbm::MbmSuite::load(missing, "panda", &out) {
        Err(hct_plan::PlanError::Load { reason, .. }) => assert!(reason.contains("not found")),
        Err(e) => panic!("{e}"),
        Ok(_) => panic!("loaded from nowhere"),
    }
    let dir = data_dir();
    if !dir.is_dir() {
        assert!(
            std::env::var_os("HCT_REQUIRE_MBM").is_none(),
            "MBM data absent"
        );
        return;
    }
    let suite = hct_plan::mbm::MbmSuite::load(&dir, "panda", &out).unwrap();
    assert!(out.join("panda/problems").is_dir());
    assert!(!suite.families.is_empty());
    assert!(suite
        .problem(&suite.families[0], 100_000)
        .unwrap()
        .is_none());
    let _ = std::fs::remove_dir_all(&out);
}

/// The pairs the suite stops checking ([`hct_plan::mbm::MbmSuite::never_touching`], proved
/// by the sweep) keep their meshes apart at 10⁴ random states of the whole joint range; the
/// UR5's wrist and force–torque sensor, whose capsules overlap in every state, are among
/// them.
#[test]
fn pairs_certified_never_to_touch_stay_apart_on_the_meshes() {
    use hct_plan::NarrowPhase;
    let Some(dir) = data_dir_or_skip() else {
        return;
    };
    for robot in ["ur5", "panda"] {
        let suite = load_suite(&dir, robot).unwrap();
        let r = &suite.robot;
        let names: Vec<String> = suite
            .never_touching
            .iter()
            .map(|&(a, b)| format!("{}-{}", r.links()[a].name, r.links()[b].name))
            .collect();
        eprintln!("{robot}: never touching {names:?}");
        if robot == "ur5" {
            assert!(
                names.contains(&"wrist_2_link-fts_robotside".to_owned()),
                "{names:?}"
            );
        }
        let mut rng = hct_core::rng::SplitMix64::new(9);
        for _ in 0..10_000 {
            let q: Vec<f64> = suite
                .bounds
                .iter()
                .map(|&(lo, hi)| rng.range(lo, hi))
                .collect();
            let poses = r.link_poses(&q).unwrap();
            for &(a, b) in &suite.never_touching {
                assert!(
                    !suite.mesh.links_touch(a, &poses[a], b, &poses[b], 0.0),
                    "{robot}: {}-{} touch at {q:?}",
                    r.links()[a].name,
                    r.links()[b].name
                );
            }
        }
    }
}

/// The conservative narrow phase ([`hct_plan::mesh::MeshModel::conservative`], the meshes'
/// convex pieces) never calls a state free that the meshes call colliding (2000 random
/// states per robot in the first problem of each family), and keeps every start and goal
/// of those problems valid.
#[test]
fn the_pieces_never_clear_what_the_meshes_reject() {
    use hct_plan::StateValidator;
    let Some(dir) = data_dir_or_skip() else {
        return;
    };
    for robot in ["ur5", "panda"] {
        let suite = load_suite(&dir, robot).unwrap();
        let mut rng = hct_core::rng::SplitMix64::new(4);
        let (mut both, mut only_meshes) = (0, 0);
        for fam in &suite.families {
            let (world, problem) = suite.problem(fam, 1).unwrap().unwrap();
            let (pieces, meshes) = (suite.pieces.exact(&world), suite.mesh.exact(&world));
            for q in std::iter::once(&problem.start).chain(&problem.goals) {
                assert!(pieces.is_valid(q), "{robot} {}: {q:?}", fam.display());
            }
            for _ in 0..2000 / suite.families.len() {
                let q: Vec<f64> = suite
                    .bounds
                    .iter()
                    .map(|&(lo, hi)| rng.range(lo, hi))
                    .collect();
                let (p, m) = (pieces.is_valid(&q), meshes.is_valid(&q));
                assert!(
                    !p || m,
                    "{robot} {}: pieces free, meshes not, {q:?}",
                    fam.display()
                );
                both += usize::from(p);
                only_meshes += usize::from(m && !p);
            }
        }
        eprintln!("{robot}: {both} states free on both, {only_meshes} free on the meshes only");
    }
}
