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

/// The sphere envelopes of the UR5's and the Panda's links ([`hct_plan::spheres`]) hold
/// every probe point of the meshes, and the planning model with them in front
/// ([`hct_plan::mbm::MbmSuite::with_spheres`]) sits between the pieces and the meshes: it
/// frees every state the pieces free and no state the meshes reject (1000 random states
/// per robot over the first problem of each family).
#[test]
fn sphere_envelopes_hold_the_meshes_and_sit_between_pieces_and_meshes() {
    use hct_plan::spheres::{check_containment, SphereSettings};
    use hct_plan::StateValidator;
    let Some(dir) = data_dir_or_skip() else {
        return;
    };
    for robot in ["ur5", "panda"] {
        let mut suite = load_suite(&dir, robot).unwrap();
        let plain = suite.pieces.clone();
        suite
            .with_spheres(&SphereSettings::default(), hct_plan::mesh::BallUse::Screen)
            .unwrap();
        let balls = suite.pieces.balls().unwrap();
        let mut total = 0;
        for (link, b) in suite.robot.links().iter().zip(balls) {
            assert_eq!(check_containment(link, b, 2), None, "{robot} {}", link.name);
            total += b.len();
        }
        assert!(total > suite.robot.links().len(), "{robot}: {total} balls");
        let mut rng = hct_core::rng::SplitMix64::new(8);
        let (mut gained, mut n) = (0, 0);
        for fam in &suite.families {
            let (world, _) = suite.problem(fam, 1).unwrap().unwrap();
            let (pieces, balled, meshes) = (
                plain.exact(&world),
                suite.pieces.exact(&world),
                suite.mesh.exact(&world),
            );
            for _ in 0..1000 / suite.families.len() {
                let q: Vec<f64> = suite
                    .bounds
                    .iter()
                    .map(|&(lo, hi)| rng.range(lo, hi))
                    .collect();
                let (p, b, m) = (
                    pieces.is_valid(&q),
                    balled.is_valid(&q),
                    meshes.is_valid(&q),
                );
                assert!(
                    !p || b,
                    "{robot} {}: pieces free, balls not, {q:?}",
                    fam.display()
                );
                assert!(
                    !b || m,
                    "{robot} {}: balls free, meshes not, {q:?}",
                    fam.display()
                );
                gained += usize::from(b && !p);
                n += 1;
            }
        }
        eprintln!(
            "{robot}: {total} balls; {gained} of {n} states freed by the balls over the pieces"
        );
    }
}

/// The batched sphere screen over balls along the capsules
/// ([`hct_plan::batch::BallScreen::from_capsules`], the `mbm` example's default) agrees
/// with its `f64` reference on 10⁵ seeded states per robot (a lane the batch clears the
/// reference clears; the other way within the `f32` slack, under 1 %), and the swept check
/// gives the same answer with it as without on 10⁴ segments per robot across the families'
/// first problems. The UR5's base and upper arm, 15 mm apart on the meshes with balls that
/// overlap in every state, are left to the exact model.
#[test]
fn the_batched_screen_agrees_on_1e5_states_and_1e4_motions() {
    use hct_plan::batch::{to_lanes, BallScreen, Scratch, LANES};
    use hct_plan::CertifiedMotion;
    let Some(dir) = data_dir_or_skip() else {
        return;
    };
    for robot in ["ur5", "panda"] {
        let suite = load_suite(&dir, robot).unwrap();
        let screen = std::sync::Arc::new(BallScreen::from_capsules(&suite.robot, 0.5).unwrap());
        let names: Vec<String> = screen
            .deferred()
            .iter()
            .map(|&(a, b)| {
                format!(
                    "{}-{}",
                    suite.robot.links()[a].name,
                    suite.robot.links()[b].name
                )
            })
            .collect();
        if robot == "ur5" {
            assert!(
                names.contains(&"base_link-upper_arm_link".to_owned()),
                "{names:?}"
            );
        }
        let nl = suite.robot.links().len();
        let mut rng = hct_core::rng::SplitMix64::new(17);
        let mut scratch = Scratch::default();
        let (mut states, mut cleared, mut scalar_only) = (0, 0, 0);
        let (mut segs, mut same_free) = (0, 0);
        let per_family_batches = 100_000 / LANES / suite.families.len() + 1;
        let per_family_segs = 10_000 / suite.families.len() + 1;
        for fam in &suite.families {
            let (caps, _) = suite.problem(fam, 1).unwrap().unwrap();
            let world = suite.pieces.exact(&caps);
            let scene = screen.scene(&world).unwrap();
            let random = |rng: &mut hct_core::rng::SplitMix64| -> Vec<f64> {
                suite
                    .bounds
                    .iter()
                    .map(|&(lo, hi)| rng.range(lo, hi))
                    .collect()
            };
            for _ in 0..per_family_batches {
                let qs: Vec<Vec<f64>> = (0..LANES).map(|_| random(&mut rng)).collect();
                let refs: Vec<&[f64]> = qs.iter().map(Vec::as_slice).collect();
                let lanes = to_lanes(&refs, suite.robot.dof());
                let gl = vec![0.0; nl];
                let gp = vec![0.0; scene.pairs().len()];
                let (gl32, gp32) = (vec![0.0f32; nl], vec![0.0f32; scene.pairs().len()]);
                let m = screen
                    .clear_lanes(&scene, &lanes, 0xFF, &gl32, &gp32, &mut scratch)
                    .unwrap();
                for (l, q) in qs.iter().enumerate() {
                    let b = m & (1 << l) != 0;
                    let s = screen.clears_scalar(&scene, &world, q, &gl, &gp);
                    assert!(
                        !b || s,
                        "{robot}: the batch clears what the reference does not: {q:?}"
                    );
                    cleared += usize::from(b);
                    scalar_only += usize::from(s && !b);
                    states += 1;
                }
            }
            let plain = CertifiedMotion {
                sweep: 0.02,
                ..CertifiedMotion::new(&world)
            };
            let with = plain.with_screen(&screen).unwrap();
            for _ in 0..per_family_segs {
                // Segments as the planner extends them: 0.5 rad at most.
                let a = random(&mut rng);
                let b: Vec<f64> = a
                    .iter()
                    .zip(&suite.bounds)
                    .map(|(x, &(lo, hi))| (x + rng.range(-0.5, 0.5)).clamp(lo, hi))
                    .collect();
                let s = with.swept(&a, &b);
                assert_eq!(s, plain.swept(&a, &b), "{robot}: {a:?} -> {b:?}");
                same_free += usize::from(s);
                segs += 1;
            }
        }
        eprintln!(
            "{robot}: deferred {names:?}; {cleared} of {states} states cleared by the batch \
             ({scalar_only} by the reference only); {same_free} of {segs} segments swept free, \
             the same with and without the screen"
        );
        assert!(states >= 100_000 && segs >= 10_000);
        assert!(cleared > states / 20, "{robot}: {cleared} of {states}");
        assert!(
            scalar_only * 100 < states,
            "{robot}: {scalar_only} of {states}"
        );
        assert!(same_free > 0);
    }
}
