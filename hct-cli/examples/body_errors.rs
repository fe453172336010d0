//! Where the body estimate goes wrong: per keypoint the fused (Eq. 10) and the tree's error,
//! per keypart the axis error, median and p95 over a trial, for one scene and system. With
//! `--true-model` perception is given the person's own body model (an oracle: what the
//! fixed 1.75 m model costs). With `--arm-dump` it prints every frame in which a forearm's
//! axis is more than 20° off: the fused and the tree's wrist error, the elbow's angles
//! against the truth's, the registration's status, the cloud's size and the padding.
//! `--layout three|behind` adds a third camera behind the person or moves both cameras
//! behind it; `--no-limb-gate`, `--no-face-gate`, `--no-torso-gate`, `--head-tilt-sigma X`,
//! `--torso-roll-sigma X` (`inf`: no prior), `--no-face-from-behind`, `--no-frame-margin`,
//! `--pad-min-cloud N`, `--no-triangulate`, `--no-inside-torso` (or `--inside-torso M`), `--no-ray-start` (or `--ray-start-confidence C`), `--no-torso-band` (or `--torso-band M`), `--limb-band M|none` turn
//! single extensions off. Diagnostics: `--sep-debug` (frames whose separation error
//! exceeds 50 mm), `--gate-log` (every lift the keypart stage dropped or fused again),
//! `--keypoint-dump NAME` (frames whose tree error of that keypoint exceeds 150 mm, each
//! camera's detection and lift), `--part-dump Keypart` (frames whose axis error exceeds
//! 45°, or `--part-dump-min DEG`), `--head-dump`, `--cov-dump` (frames whose coverage is below 0.9).
//!
//! ```text
//! cargo run --release -p hct-cli --example body_errors -- [SCENE 1|2|3] [SYSTEM] [--seed N] [--layout three|behind] [--true-model] [--scale X] [--arm-dump] [flags above]
//! ```
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic, missing_docs)]

use hct_cli::experiment::{quantile, Perceived, Perception};
use hct_core::body::{BodyState, Keypart, Keypoint};
use hct_sim::cell::Cell;
use hct_sim::scene::Scene;

/// The keypoint a limb's end keypoint hangs from.
fn parent_of(k: Keypoint) -> Keypoint {
    match k {
        Keypoint::LeftWrist => Keypoint::LeftElbow,
        Keypoint::RightWrist => Keypoint::RightElbow,
        Keypoint::LeftAnkle => Keypoint::LeftKnee,
        Keypoint::RightAnkle => Keypoint::RightKnee,
        other => other,
    }
}

/// The options: (name, takes a value, help). Every other `--` word is an error.
const OPTIONS: &[(&str, bool, &str)] = &[
    (
        "angle-sigma",
        true,
        "the refinement's prior σ on the angles, radians",
    ),
    (
        "calibration-error",
        true,
        "every camera's extrinsic error, σ per axis in degrees",
    ),
    ("chain-rounds", true, "the chains' re-segmentation rounds"),
    (
        "depth-sigma",
        true,
        "the refinement's σ along a keypoint ray, metres",
    ),
    (
        "head-tilt-sigma",
        true,
        "the refinement's head-tilt prior σ",
    ),
    (
        "inside-torso",
        true,
        "how deep inside the torso an arm keypoint may be, metres",
    ),
    (
        "keypoint-dump",
        true,
        "frames whose tree error of this keypoint exceeds 150 mm",
    ),
    ("kp-sigma", true, "the refinement's keypoint σ, metres"),
    (
        "layout",
        true,
        "`three` (a third camera behind the person) or `behind` (both cameras behind it)",
    ),
    ("limb-band", true, "the limb band, metres (`none`: off)"),
    (
        "limb-gate-abs",
        true,
        "the limb-length gate's absolute tolerance, metres (with --limb-gate-rel)",
    ),
    (
        "limb-gate-rel",
        true,
        "the limb-length gate's relative tolerance (with --limb-gate-abs)",
    ),
    ("neff", true, "the refinement's effective points per cloud"),
    ("one-side", true, "the padding's one-side value"),
    (
        "pad-m",
        true,
        "the padding's margin quantile (with --pad-q)",
    ),
    ("pad-min-cloud", true, "the padding's least cloud size"),
    ("pad-q", true, "the padding's cloud quantile (with --pad-m)"),
    (
        "part-dump",
        true,
        "frames whose axis error of this keypart (e.g. LeftLowerArm) exceeds --part-dump-min",
    ),
    (
        "part-dump-min",
        true,
        "the --part-dump threshold, degrees [default: 45]",
    ),
    (
        "pixel-ray-confidence",
        true,
        "the least confidence of a pixel ray",
    ),
    (
        "pixel-stride",
        true,
        "extract every N-th pixel of each row and column",
    ),
    (
        "ray-sigma",
        true,
        "the refinement's σ across a keypoint ray, metres",
    ),
    (
        "ray-start-confidence",
        true,
        "the least confidence of a ray start",
    ),
    (
        "refine-iterations",
        true,
        "the refinement's iterations (0: off)",
    ),
    (
        "refine-points",
        true,
        "points per keypart in the refinement",
    ),
    ("scale", true, "scale every camera's resolution"),
    ("seed", true, "trial seed [default: 1000]"),
    ("torso-band", true, "the torso band, metres"),
    (
        "torso-roll-sigma",
        true,
        "the refinement's torso-roll prior σ (`inf`: none)",
    ),
    (
        "tree-points",
        true,
        "points per keypart in the hierarchical pass",
    ),
    ("voxel", true, "voxel edge, metres"),
    (
        "arm-dump",
        false,
        "frames whose forearm axis is more than 20° off",
    ),
    ("cov-dump", false, "frames whose coverage is below 0.9"),
    ("dump", false, "a line per frame"),
    (
        "fixed-model",
        false,
        "the 1.75 m default body model for everyone",
    ),
    (
        "gate-log",
        false,
        "every lift the keypart stage dropped or fused again",
    ),
    ("head-dump", false, "the head's frames"),
    ("no-face-from-behind", false, "no face-from-behind check"),
    ("no-face-gate", false, "no face gate"),
    ("no-frame-margin", false, "no frame margin in the padding"),
    ("no-inside-torso", false, "no inside-torso check"),
    ("no-limb-gate", false, "no limb-length gate"),
    ("no-ray-start", false, "no ray starts"),
    ("no-refine", false, "no joint refinement"),
    (
        "no-refine-fixed",
        false,
        "trust the fixed cameras' extrinsics",
    ),
    ("no-roll", false, "no torso-roll refinement"),
    ("no-torso-band", false, "no torso band"),
    ("no-torso-gate", false, "no torso gate"),
    (
        "no-triangulate",
        false,
        "no triangulation of occluded lifts",
    ),
    ("paper-lift", false, "Eq. 7 as written"),
    (
        "paper-masks",
        false,
        "Eq. 12 as written (no prior below the confidence floor)",
    ),
    ("part-dump-all", false, "with --part-dump: every frame"),
    ("pointing-dump", false, "print the pointing fixes"),
    ("rays", false, "the refinement's keypoint rays"),
    (
        "sep-debug",
        false,
        "frames whose separation error exceeds 50 mm",
    ),
    ("trace", false, "a trace per frame"),
    (
        "true-model",
        false,
        "perception gets the person's own body model (an oracle)",
    ),
];

/// The command line (clap's builder on [`OPTIONS`]): a misspelt option is an error.
fn command_line() -> clap::ArgMatches {
    let mut cmd = clap::Command::new("body_errors")
        .about("Where the body estimate goes wrong, per keypoint and keypart, for one scene and system")
        .allow_negative_numbers(true)
        .arg(clap::Arg::new("scene").default_value("1").help("paper scene 1, 2 or 3"))
        .arg(clap::Arg::new("system").default_value("multi-fixed").help("visual system"));
    for &(name, takes, help) in OPTIONS {
        let arg = clap::Arg::new(name).long(name).help(help);
        cmd = cmd.arg(if takes {
            arg.value_name("X").num_args(1)
        } else {
            arg.action(clap::ArgAction::SetTrue)
        });
    }
    cmd.get_matches()
}

fn main() {
    let matches = command_line();
    let flag = |name: &str| {
        matches
            .get_flag(name.trim_start_matches("--"))
            .then_some(())
    };
    let value = |name: &str| matches.get_one::<String>(name.trim_start_matches("--"));
    let pos: Vec<&String> = ["scene", "system"]
        .iter()
        .filter_map(|n| matches.get_one::<String>(n))
        .collect();
    let idx: usize = pos.first().map_or(1, |s| s.parse().unwrap());
    let seed: u64 = value("--seed").map_or(1000, |s| s.parse().unwrap());
    let mut scene = Scene::paper_scenes().unwrap()[idx - 1].clone();
    if let Some(s) = value("--scale") {
        let x: f64 = s.parse().unwrap();
        for c in &mut scene.cameras {
            c.intrinsics.width = (c.intrinsics.width as f64 * x) as u32;
            c.intrinsics.height = (c.intrinsics.height as f64 * x) as u32;
            c.intrinsics.fx *= x;
            c.intrinsics.fy *= x;
            c.intrinsics.cx *= x;
            c.intrinsics.cy *= x;
        }
    }
    // Layouts the paper scenes do not have (the person works around x = 1.4 facing −x).
    match value("--layout").map(String::as_str) {
        Some("three") => {
            let mut c = scene.cameras[0].clone();
            c.name = "cam3".into();
            c.position = [2.6, 0.0, 1.7];
            c.heading = 180.0;
            scene.cameras.push(c);
        }
        Some("behind") => {
            for (c, (y, h)) in scene.cameras.iter_mut().zip([(1.0, -135.0), (-1.0, 135.0)]) {
                c.position = [2.4, y, 1.6];
                c.heading = h;
            }
        }
        Some(other) => panic!("unknown layout {other}"),
        None => {}
    }
    let sys =
        hct_cli::VisualSystem::by_name(pos.get(1).map_or("multi-fixed", |s| s.as_str()), &scene)
            .unwrap();
    let mut scene = sys.scene_for(&scene).unwrap();
    if let Some(x) = value("--calibration-error") {
        for c in &mut scene.cameras {
            c.limits.calibration_error = x.parse().unwrap();
        }
    }
    let mut cell = Cell::new(&scene, seed).unwrap();
    let mut options = hct_cli::experiment::TrialOptions::default();
    if flag("--paper-masks").is_some() {
        options.prior_below_confidence = None;
    }
    options.surface_lift = flag("--paper-lift").is_none();
    options.person_model = flag("--fixed-model").is_none();
    options.triangulate = flag("--no-triangulate").is_none();
    options.refine = flag("--no-refine").is_none();
    options.refine_fixed = flag("--no-refine-fixed").is_none();

    let mut perception = Perception::new(&scene, seed, &options).unwrap();
    if let Some(n) = value("--kp-sigma") {
        perception.settings.refine.keypoint_sigma = n.parse().unwrap();
    }
    if let Some(n) = value("--neff") {
        perception.settings.refine.effective_points = n.parse().unwrap();
    }
    if let Some(n) = value("--angle-sigma") {
        perception.settings.refine.angle_sigma = n.parse().unwrap();
    }
    if flag("--no-roll").is_some() {
        perception.settings.tree.refine_torso_roll = false;
    }
    if flag("--rays").is_some() {
        perception.settings.refine_rays = true;
    }
    if let Some(n) = value("--ray-sigma") {
        perception.settings.refine.ray_sigma = n.parse().unwrap();
    }
    if let Some(n) = value("--depth-sigma") {
        perception.settings.refine.depth_sigma = n.parse().unwrap();
    }
    if let Some(n) = value("--tree-points") {
        perception.settings.tree.max_points = n.parse().unwrap();
    }
    if let Some(n) = value("--refine-points") {
        perception.settings.refine.points_per_part = n.parse().unwrap();
    }
    if let Some(n) = value("--refine-iterations") {
        perception.settings.refine.iterations = n.parse().unwrap();
    }
    // The padding's settings, every flag applied to one value.
    let mut pad = hct_core::tree::uncertainty::PaddingSettings::default();
    if let (Some(a), Some(b)) = (value("--pad-q"), value("--pad-m")) {
        pad.cloud_quantile = a.parse().unwrap();
        pad.margin_quantile = b.parse().unwrap();
    }
    if let Some(x) = value("--one-side") {
        pad.one_side = x.parse().unwrap();
    }
    if flag("--no-frame-margin").is_some() {
        pad.frame_margin = false;
    }
    if let Some(n) = value("--pad-min-cloud") {
        pad.min_cloud = n.parse().unwrap();
    }
    if pad != hct_core::tree::uncertainty::PaddingSettings::default() {
        perception.padding = hct_core::tree::uncertainty::PaddingEstimator::new(pad).unwrap();
    }
    if let Some(n) = value("--pixel-stride") {
        perception.settings.preprocess.pixel_stride = n.parse().unwrap();
    }
    if let Some(n) = value("--chain-rounds") {
        perception.settings.tree.chain_rounds = n.parse().unwrap();
    }
    if let Some(c) = value("--pixel-ray-confidence") {
        perception.settings.pixel_ray_confidence = Some(c.parse().unwrap());
    }
    if let Some(v) = value("--voxel") {
        perception.settings.preprocess.voxel = v.parse().unwrap();
    }
    if flag("--no-inside-torso").is_some() {
        perception.settings.inside_torso = None;
    }
    if let Some(x) = value("--inside-torso") {
        perception.settings.inside_torso = Some(x.parse().unwrap());
    }
    if flag("--no-ray-start").is_some() {
        perception.settings.ray_start = None;
    }
    if let (Some(rs), Some(c)) = (
        perception.settings.ray_start.as_mut(),
        value("--ray-start-confidence"),
    ) {
        rs.min_confidence = c.parse().unwrap();
    }
    if flag("--no-face-from-behind").is_some() {
        perception.settings.face_from_behind = None;
    }
    if flag("--no-torso-gate").is_some() {
        if let Some(g) = perception.settings.limb_length_gate.as_mut() {
            g.torso = false;
        }
    }
    if flag("--no-face-gate").is_some() {
        if let Some(g) = perception.settings.limb_length_gate.as_mut() {
            g.face = false;
        }
    }
    if let Some(x) = value("--head-tilt-sigma") {
        perception.settings.refine.head_tilt_sigma = x.parse().unwrap();
    }
    if let Some(x) = value("--torso-roll-sigma") {
        perception.settings.refine.torso_roll_sigma = x.parse().unwrap();
    }
    if flag("--no-limb-gate").is_some() {
        perception.settings.limb_length_gate = None;
    }
    if let (Some(r), Some(a)) = (value("--limb-gate-rel"), value("--limb-gate-abs")) {
        // The switches read above (`--no-face-gate`, `--no-torso-gate`) stay as they are.
        let gate = perception
            .settings
            .limb_length_gate
            .get_or_insert_with(Default::default);
        gate.relative = r.parse().unwrap();
        gate.absolute = a.parse().unwrap();
    }
    if flag("--no-torso-band").is_some() {
        perception.settings.tree.torso_band = None;
    }
    if let Some(x) = value("--torso-band") {
        perception.settings.tree.torso_band = Some(x.parse().unwrap());
    }
    if let Some(x) = value("--limb-band") {
        perception.settings.tree.limb_band = x.parse().ok();
    }
    if flag("--true-model").is_some() {
        perception.model = cell.motion().model().clone();
    }
    println!("height {:.3} m", cell.motion().height());
    let mut prev = BodyState::default();
    let mut fused = vec![Vec::new(); Keypoint::COUNT];
    let mut tree = vec![Vec::new(); Keypoint::COUNT];
    let mut axis = vec![Vec::new(); Keypart::COUNT];
    let mut need = vec![Vec::new(); Keypart::COUNT];
    let mut uncovered = [0usize; Keypart::COUNT];
    let mut sampled = 0usize;
    let mut grown = [0.0f64; 6];
    let mut grown_frames = 0usize;
    let mut sep = Vec::new();
    let mut cov = Vec::new();
    let mut pads = Vec::new();
    let mut no_estimate: Vec<f64> = Vec::new();
    let mut gate_log: Vec<(Keypoint, f64, Option<f64>)> = Vec::new();
    let (mut pointing_used, mut pointing_reported) = (Vec::new(), Vec::new());
    for _ in 0..cell.frame_count() {
        let f = cell.step(&[]).unwrap();
        let Perceived {
            keypoints,
            body,
            detections,
            tentative,
            ..
        } = perception.step(&f, &prev).unwrap();
        let truth = &f.truth;
        // Pointing: the angle between the camera perception used and the actual one.
        for (i, fr) in f.frames.iter().enumerate() {
            let used = perception.pointing_fix(i).map_or(&fr.camera, |x| &x.camera);
            let actual = &truth.cameras[i].actual;
            let ang = |c: &hct_core::camera::Camera| {
                (c.pose().rotation.inverse() * actual.pose().rotation)
                    .angle()
                    .to_degrees()
            };
            if flag("--pointing-dump").is_some() && f.index.is_multiple_of(30) {
                let rv = |c: &hct_core::camera::Camera| {
                    (c.pose().rotation.inverse() * actual.pose().rotation)
                        .scaled_axis()
                        .map(f64::to_degrees)
                };
                let fix = perception.pointing_fix(i);
                println!(
                    "t {:.1} cam {i}: reported err {:.3?} used err {:.3?} status {:?} pts {:?} rms {:?}",
                    f.time,
                    rv(&fr.camera).as_slice(),
                    rv(used).as_slice(),
                    fix.map(|x| x.status),
                    fix.map(|x| x.points),
                    fix.map(|x| x.rms)
                );
            }
            pointing_used.push(ang(used));
            pointing_reported.push(ang(&fr.camera));
        }
        if let Some(kf) = &body.keypoints {
            for k in Keypoint::ALL {
                let err = |f: Option<hct_core::fusion::FusedKeypoint>| {
                    f.map(|f| (f.position - truth.pose.keypoint(k)).norm())
                };
                let (a, b) = (err(keypoints.fused[k.index()]), err(kf.fused[k.index()]));
                if a != b {
                    if let Some(a) = a {
                        gate_log.push((k, a, b));
                    }
                }
            }
        }
        let Some(est) = &body.estimate else {
            // The experiment counts such a frame's coverage as 0.
            if truth.in_workspace.iter().any(|x| *x) {
                no_estimate.push(f.time);
                if flag("--cov-dump").is_some() {
                    let seen: Vec<usize> = truth
                        .cameras
                        .iter()
                        .map(|c| {
                            c.visibility
                                .iter()
                                .filter(|v| format!("{v:?}") == "Visible")
                                .count()
                        })
                        .collect();
                    let present: Vec<usize> = keypoints
                        .cameras
                        .iter()
                        .map(|c| c.present.iter().filter(|p| **p).count())
                        .collect();
                    println!("t {:.1} no estimate: visible keypoints per camera {seen:?}, present {present:?}, parts in ws {}", f.time, truth.in_workspace.iter().filter(|x| **x).count());
                }
            }
            continue;
        };
        let solids = hct_sim::person::human_shapes(&truth.pose, cell.motion().height());
        let links = cell.robot_envelopes(&f.robot_q, 0.0).unwrap();
        let d_true = hct_cli::safety::true_separation(&links, &solids);
        if d_true <= 1.0 {
            let e = (hct_cli::safety::estimated_separation(&links, est) - d_true) * 1000.0;
            sep.push(e);
            if flag("--sep-debug").is_some() && e > 50.0 {
                // The true solid nearest the arm, and the estimate's nearest cylinder.
                let (si, _) = solids
                    .iter()
                    .enumerate()
                    .map(|(i, s)| {
                        (
                            i,
                            links
                                .iter()
                                .map(|l| hct_core::query::capsule_solid_distance(l, s))
                                .fold(f64::INFINITY, f64::min),
                        )
                    })
                    .min_by(|a, b| a.1.total_cmp(&b.1))
                    .unwrap();
                let cyls = hct_cli::safety::padded_cylinders(est);
                let (ci, cd) = cyls
                    .iter()
                    .enumerate()
                    .map(|(i, (c, p))| {
                        (
                            i,
                            links
                                .iter()
                                .map(|l| hct_core::query::capsule_cylinder_distance(l, c, *p))
                                .fold(f64::INFINITY, f64::min),
                        )
                    })
                    .min_by(|a, b| a.1.total_cmp(&b.1))
                    .unwrap();
                let th = truth.pose.extremities[1];
                let dth = links
                    .iter()
                    .map(|l| hct_core::query::capsule_cylinder_distance(l, &th, 0.0))
                    .fold(f64::INFINITY, f64::min);
                let eh = est.pose.extremities[1];
                println!("  true-hand cylinder d {:.3}; est hand base err {:.0} mm axis dot {:.3}; true hand cyl {:?}", dth, (eh.base - th.base).norm() * 1e3, eh.axis.dot(&th.axis), th);
                if let Some(kf) = &body.keypoints {
                    for k in Keypoint::ALL {
                        let a = keypoints.fused[k.index()]
                            .map(|f| ((f.position - truth.pose.keypoint(k)).norm() * 1e3).round());
                        let b = kf.fused[k.index()]
                            .map(|f| ((f.position - truth.pose.keypoint(k)).norm() * 1e3).round());
                        if a != b {
                            println!("  gated {k:?}: fused err {a:?} -> {b:?}");
                        }
                    }
                }
                for (rw, la) in [
                    (Keypoint::LeftWrist, Keypart::LeftLowerArm),
                    (Keypoint::RightWrist, Keypart::RightLowerArm),
                ] {
                    let used = body.keypoints.as_ref().unwrap_or(&keypoints);
                    let reach = hct_core::tree::uncertainty::cloud_reach(
                        &est.pose.cylinders[la.index()],
                        body.clouds.get(la),
                    );
                    println!("  {rw:?} tree err {:.0} mm fused {:?} mm; lower-arm padding {:.0} mm; status {:?} pts {} reach {reach:.2}",
                    (est.pose.keypoint(rw) - truth.pose.keypoint(rw)).norm() * 1e3,
                    used.fused[rw.index()].map(|f| ((f.position - truth.pose.keypoint(rw)).norm() * 1e3).round()),
                    est.padding[la.index()] * 1e3, est.parts[la.index()].status, body.clouds.get(la).len());
                    // The wrist's detected rays against the sphere its elbow allows.
                    let views: Vec<_> = f
                        .frames
                        .iter()
                        .zip(&detections)
                        .map(|(fr, d)| hct_core::pipeline::CameraView {
                            camera: &fr.camera,
                            depth: &fr.depth,
                            detections: d,
                        })
                        .collect();
                    let rays = hct_core::tree::refine::pixel_rays(&views, used, 0.1);
                    for (i, d) in detections.iter().enumerate() {
                        println!(
                            "    cam {i} det {:.2} at {:?} lifted {}",
                            d.get(rw).confidence,
                            d.get(rw).pixel.coords.as_slice(),
                            used.cameras[i].lifted[rw.index()].is_some()
                        );
                    }
                    let elbow = [parent_of(rw)].map(|k| est.pose.keypoint(k))[0];
                    for r in rays.iter().filter(|r| r.keypoint == rw) {
                        let u = r.direction.into_inner();
                        let tc = u.dot(&(elbow - r.origin));
                        let across = ((elbow - r.origin).norm_squared() - tc * tc)
                            .max(0.0)
                            .sqrt();
                        let t_true = (truth.pose.keypoint(rw) - r.origin).norm();
                        println!("    pixel ray conf {:.2} range {:.3} elbow along {tc:.3} across {across:.3} true wrist at {t_true:.3}", r.confidence, r.range);
                    }
                }
                println!("t {:.1} err {:.0} d_true {:.3} nearest solid #{si} {:?}; est nearest cyl #{ci} d {:.3}", f.time, e, d_true, solids[si], cd);
            }
        }
        let mut rng = hct_core::rng::SplitMix64::new(f.index as u64);
        let samples =
            hct_cli::safety::surface_samples(&solids, hct_cli::safety::SAMPLES_PER_M2, &mut rng);
        cov.push(hct_cli::safety::coverage(&samples, est));
        if flag("--cov-dump").is_some() && tentative {
            println!(
                "t {:.1} tentative: coverage {:.3}",
                f.time,
                cov.last().unwrap()
            );
        }
        if flag("--cov-dump").is_some() && truth.in_workspace.iter().any(|x| *x) {
            let c = *cov.last().unwrap();
            if c < 0.9 {
                let t0 = (est.pose.cylinders[0].center() - truth.pose.cylinders[0].center()).norm()
                    * 1e3;
                let inws: Vec<usize> = Keypart::ALL
                    .iter()
                    .filter(|p| truth.in_workspace[p.index()])
                    .map(|p| p.index())
                    .collect();
                println!("t {:.1} cov {c:.3} torso err {t0:.0} mm status {:?} pad {:.0} mm; in ws {inws:?}; statuses {:?}",
                    f.time, est.parts[0].status, est.padding[0] * 1e3,
                    est.parts.iter().map(|p| format!("{:?}", p.status).chars().next().unwrap()).collect::<String>());
            }
        }
        // Which keypart's surface the uncovered samples are (the owner of the nearest
        // true envelope cylinder).
        let padded = hct_cli::safety::padded_cylinders(est);
        let true_env: Vec<_> = truth.pose.envelope().collect();
        for p in &samples {
            if padded.iter().any(|(c, pad)| c.signed_distance(p) <= *pad) {
                continue;
            }
            if let Some((_, owner)) = true_env
                .iter()
                .min_by(|a, b| a.0.signed_distance(p).total_cmp(&b.0.signed_distance(p)))
            {
                uncovered[owner.index()] += 1;
            }
        }
        sampled += samples.len();
        for (i, extra) in [0.0, 0.005, 0.01, 0.015, 0.02, 0.03].iter().enumerate() {
            let inside = samples
                .iter()
                .filter(|p| {
                    padded
                        .iter()
                        .any(|(c, pad)| c.signed_distance(p) <= pad + extra)
                })
                .count();
            grown[i] += inside as f64 / samples.len().max(1) as f64;
        }
        grown_frames += 1;
        let needed = hct_cli::safety::needed_padding(&samples, &truth.pose, &est.pose);
        for part in Keypart::ALL {
            let j = part.index();
            if let Some(n) = needed[j] {
                if truth.in_workspace[j] {
                    need[j].push((n * 1000.0, est.padding[j] * 1000.0, est.parts[j].status));
                }
            }
            pads.push(est.padding[j] * 1000.0);
        }
        for part in Keypart::ALL {
            let j = part.index();
            if !(body.observed[j] && truth.in_workspace[j]) {
                continue;
            }
            let (a, b) = (est.pose.cylinders[j].axis, truth.pose.cylinders[j].axis);
            axis[j].push(a.dot(&b).clamp(-1.0, 1.0).acos().to_degrees());
            for &k in part.keypoints() {
                let t = truth.pose.keypoint(k);
                tree[k.index()].push((est.pose.keypoint(k) - t).norm() * 1000.0);
                if let Some(fk) = keypoints.fused[k.index()] {
                    fused[k.index()].push((fk.position - t).norm() * 1000.0);
                }
            }
        }
        if let Some(name) = value("--part-dump") {
            if let Some(part) = Keypart::ALL.into_iter().find(|p| format!("{p:?}") == *name) {
                let h = part.index();
                let (a, b) = (est.pose.cylinders[h].axis, truth.pose.cylinders[h].axis);
                let ang = a.dot(&b).clamp(-1.0, 1.0).acos().to_degrees();
                let min: f64 = value("--part-dump-min").map_or(45.0, |v| v.parse().unwrap());
                if ang > min
                    && (flag("--part-dump-all").is_some()
                        || (body.observed[h] && truth.in_workspace[h]))
                {
                    let used = body.keypoints.as_ref().unwrap_or(&keypoints);
                    let fe: Vec<_> = part
                        .keypoints()
                        .iter()
                        .map(|k| {
                            used.fused[k.index()].map(|f| {
                                ((f.position - truth.pose.keypoint(*k)).norm() * 1e3).round()
                            })
                        })
                        .collect();
                    let vis: Vec<_> = part
                        .keypoints()
                        .iter()
                        .map(|k| format!("{:?}", truth.cameras[0].visibility[k.index()]))
                        .collect();
                    // Which true solid each of the part's cloud points lies on (0 chest,
                    // 1 abdomen, 2-3 shoulder caps, 4 neck, 5 head, 6-9 arms, 10-13 legs,
                    // 14-15 hands, then feet), and how far outside the estimated torso and shoulder girdle.
                    let solids = hct_sim::person::human_shapes(&truth.pose, cell.motion().height());
                    let mut on = std::collections::BTreeMap::<usize, usize>::new();
                    let mut torso_sd: Vec<f64> = Vec::new();
                    for p in body.clouds.get(part) {
                        let (i, _) = solids
                            .iter()
                            .enumerate()
                            .map(|(i, s)| (i, s.signed_distance(p)))
                            .min_by(|a, b| a.1.total_cmp(&b.1))
                            .unwrap();
                        *on.entry(i).or_default() += 1;
                        torso_sd.push(
                            est.pose.cylinders[0]
                                .signed_distance(p)
                                .min(est.pose.connectors[1].signed_distance(p))
                                * 1e3,
                        );
                    }
                    torso_sd.sort_by(f64::total_cmp);
                    let q = |x: f64| {
                        torso_sd
                            .get(((torso_sd.len().max(1) - 1) as f64 * x) as usize)
                            .copied()
                            .unwrap_or(f64::NAN)
                    };
                    let ends: Vec<String> = part
                        .keypoints()
                        .iter()
                        .map(|k| {
                            format!(
                                "{:?} est {:.2?} true {:.2?}",
                                k,
                                est.pose.keypoint(*k).coords.as_slice(),
                                truth.pose.keypoint(*k).coords.as_slice()
                            )
                        })
                        .collect();
                    println!("   {}", ends.join("; "));
                    println!("   cloud on solids {on:?}; torso-or-girdle sd p10/p50/p90 {:.0}/{:.0}/{:.0} mm", q(0.1), q(0.5), q(0.9));
                    println!("t {:.1} {part:?} axis err {ang:.0} est {:.2?} true {:.2?} status {:?} pts {} node {:?} fused errs {fe:?} vis {vis:?} pad {:.0} observed {} in workspace {}",
                        f.time, a.as_slice(), b.as_slice(), est.parts[h].status, body.clouds.get(part).len(), est.nodes[h], est.padding[h]*1e3, body.observed[h], truth.in_workspace[h]);
                }
            }
        }
        if flag("--head-dump").is_some() {
            let h = Keypart::Head.index();
            let (a, b) = (est.pose.cylinders[h].axis, truth.pose.cylinders[h].axis);
            let ang = a.dot(&b).clamp(-1.0, 1.0).acos().to_degrees();
            if ang > 25.0 && f.index.is_multiple_of(2) {
                let used = body.keypoints.as_ref().unwrap_or(&keypoints);
                let fe: Vec<_> = Keypart::Head
                    .keypoints()
                    .iter()
                    .map(|k| {
                        used.fused[k.index()]
                            .map(|f| ((f.position - truth.pose.keypoint(*k)).norm() * 1e3).round())
                    })
                    .collect();
                println!("t {:.1} head axis err {ang:.0} est axis {:.2?} true {:.2?} status {:?} pts {} node {:?} fused face errs {fe:?} head angles est {:.2?} true {:.2?}",
                    f.time, a.as_slice(), b.as_slice(), est.parts[h].status, body.clouds.get(Keypart::Head).len(), est.nodes[h],
                    est.state.joint_angles[0], truth.state.joint_angles[0]);
                println!(
                    "   torso rotation est {:.2?} true {:.2?}",
                    est.state.torso_rotation.as_slice(),
                    truth.state.torso_rotation.as_slice()
                );
                // Per camera, each face lift's error and its distance from the true head
                // joint against the true keypoint's (what a radial gate would see).
                let joint = nalgebra::Point3::from(truth.pose.frames[h].translation.vector);
                for (i, ck) in used.cameras.iter().enumerate() {
                    let cam = &f.frames[i].camera;
                    let row: Vec<String> = Keypart::Head
                        .keypoints()
                        .iter()
                        .map(|k| match ck.lifted[k.index()] {
                            Some(l) => {
                                let w = cam.camera_to_world(&l);
                                let t = truth.pose.keypoint(*k);
                                format!(
                                    "{}: err {:.0} radial {:+.0}",
                                    k.name(),
                                    (w - t).norm() * 1e3,
                                    ((w - joint).norm() - (t - joint).norm()) * 1e3
                                )
                            }
                            None => format!("{}: -", k.name()),
                        })
                        .collect();
                    println!("   cam {i}: {}", row.join(", "));
                }
            }
        }
        if let Some(name) = value("--keypoint-dump") {
            // Frames where this keypoint's tree error exceeds 150 mm.
            if let Some(k) = Keypoint::ALL
                .into_iter()
                .find(|k| k.name() == name.as_str())
            {
                let t = truth.pose.keypoint(k);
                let e = (est.pose.keypoint(k) - t).norm() * 1000.0;
                if e > 150.0 {
                    let torso = (est.pose.cylinders[0].center() - truth.pose.cylinders[0].center())
                        .norm()
                        * 1e3;
                    let fe =
                        keypoints.fused[k.index()].map(|f| ((f.position - t).norm() * 1e3).round());
                    let others: Vec<String> = [
                        Keypoint::LeftShoulder,
                        Keypoint::RightShoulder,
                        Keypoint::LeftHip,
                        Keypoint::RightHip,
                    ]
                    .iter()
                    .map(|q| {
                        format!(
                            "{:.0}",
                            (est.pose.keypoint(*q) - truth.pose.keypoint(*q)).norm() * 1e3
                        )
                    })
                    .collect();
                    for (i, d) in detections.iter().enumerate() {
                        let det = d.get(k);
                        let px = truth.cameras[i].pixels[k.index()];
                        let cam = &keypoints.cameras[i];
                        let lift_err = cam.lifted[k.index()].map(|p| {
                            ((f.frames[i].camera.camera_to_world(&p) - t).norm() * 1e3).round()
                        });
                        if let Some(p) = cam.lifted[k.index()] {
                            // The lift against the keypoint's parent in its limb, if any.
                            let w = f.frames[i].camera.camera_to_world(&p);
                            let parent = Keypart::ALL
                                .into_iter()
                                .find(|part| part.end_keypoint() == Some(k))
                                .map(|part| part.keypoints()[0]);
                            if let Some(q) = parent {
                                println!(
                                    "   lift: est torso sd {:.3}, {q:?} fused {:?} m from it (true segment {:.3} m); camera to lift {:.2} m, to truth {:.2} m",
                                    est.pose.cylinders[0].signed_distance(&w),
                                    keypoints.fused[q.index()].map(|e| (e.position - w).norm()),
                                    (truth.pose.keypoint(q) - t).norm(),
                                    (w.coords - f.frames[i].camera.pose().translation.vector).norm(),
                                    (t.coords - f.frames[i].camera.pose().translation.vector).norm()
                                );
                            }
                        }
                        println!(
                            "   cam {i} det conf {:.2} pixel {:.0?} true pixel {:.0?} vis {:?} present {} lift err {:?}",
                            det.confidence,
                            det.pixel,
                            px,
                            truth.cameras[i].visibility[k.index()],
                            cam.present[k.index()],
                            lift_err
                        );
                    }
                    println!("t {:.1} {name} tree {e:.0} fused {fe:?} torso centre {torso:.0} (LS RS LH RH {}) torso status {:?} yaw est/true {:.2}/{:.2}", f.time, others.join(" "), est.parts[0].status, est.state.torso_rotation.z, truth.state.torso_rotation.z);
                }
            }
        }
        if flag("--arm-dump").is_some() {
            for (part, w) in [
                (Keypart::LeftLowerArm, Keypoint::LeftWrist),
                (Keypart::RightLowerArm, Keypoint::RightWrist),
            ] {
                let j = part.index();
                let (a, b) = (est.pose.cylinders[j].axis, truth.pose.cylinders[j].axis);
                let ax = a.dot(&b).clamp(-1.0, 1.0).acos().to_degrees();
                if ax > 20.0 && body.observed[j] && truth.in_workspace[j] {
                    let fw = keypoints.fused[w.index()]
                        .map(|x| ((x.position - truth.pose.keypoint(w)).norm() * 1e3).round());
                    println!("ARM t {:.1} {:?} axis {:.0} fused wrist {:?} tree wrist {:.0} est {:.2?} true {:.2?} status {:?} n {} pad {:.0}",
                        f.time, part, ax, fw, (est.pose.keypoint(w) - truth.pose.keypoint(w)).norm() * 1e3,
                        est.state.joint_angles[j - 1], truth.state.joint_angles[j - 1], est.parts[j].status, body.clouds.get(part).len(), est.padding[j] * 1e3);
                }
            }
        }
        if flag("--dump").is_some() {
            let c = body.clouds.get(Keypart::LeftLowerLeg);
            let (ts, tt) = (
                truth.pose.cylinder(Keypart::LeftLowerLeg),
                truth.pose.cylinder(Keypart::LeftUpperLeg),
            );
            let near_shank = c
                .iter()
                .filter(|p| ts.signed_distance(p).abs() < tt.signed_distance(p).abs())
                .count();
            let along: Vec<f64> = c.iter().map(|p| (p - ts.base).dot(&ts.axis)).collect();
            let e = est.pose.cylinder(Keypart::LeftLowerLeg);
            println!(
                "t {:.2} cloud {} near true shank {} along shank p10/p50/p90 {:.2}/{:.2}/{:.2} (len {:.2}); est knee err {:.0} mm; est axis . true {:.2}",
                f.time,
                c.len(),
                near_shank,
                quantile(&along, 0.1).unwrap_or(f64::NAN),
                quantile(&along, 0.5).unwrap_or(f64::NAN),
                quantile(&along, 0.9).unwrap_or(f64::NAN),
                ts.length,
                (e.base - ts.base).norm() * 1000.0,
                e.axis.dot(&ts.axis)
            );
        }
        if flag("--trace").is_some() {
            let j = Keypart::LeftLowerLeg.index();
            let o = &est.parts[j];
            println!(
                "t {:.2} LLL {:?} pts {} rms {:.3} angles {:?} truth {:?} err {:.0} ankle fused {}",
                f.time,
                o.status,
                o.points,
                o.rms,
                est.state.angles(Keypart::LeftLowerLeg),
                truth.state.angles(Keypart::LeftLowerLeg),
                axis[j].last().copied().unwrap_or(f64::NAN),
                keypoints.fused[Keypoint::LeftAnkle.index()].is_some()
            );
        }
        if !tentative {
            prev = est.state.clone();
        }
    }
    let q = |v: &[f64], p: f64| quantile(v, p).unwrap_or(f64::NAN);
    println!(
        "{:<16} {:>6} {:>8} {:>8} {:>8} {:>8}",
        "keypoint", "n", "fus p50", "fus p95", "tree p50", "tree p95"
    );
    for k in Keypoint::ALL {
        let (fu, tr) = (&fused[k.index()], &tree[k.index()]);
        println!(
            "{:<16} {:>6} {:>8.0} {:>8.0} {:>8.0} {:>8.0}",
            k.name(),
            tr.len(),
            q(fu, 0.5),
            q(fu, 0.95),
            q(tr, 0.5),
            q(tr, 0.95)
        );
    }
    println!(
        "{:<16} {:>6} {:>8} {:>8}",
        "keypart", "n", "axis p50", "axis p95"
    );
    for p in Keypart::ALL {
        let a = &axis[p.index()];
        println!(
            "{:<16} {:>6} {:>8.1} {:>8.1}",
            p.name(),
            a.len(),
            q(a, 0.5),
            q(a, 0.95)
        );
    }
    println!(
        "{:<16} {:>6} {:>8} {:>8} {:>8} {:>8} {:>8} {:>8}",
        "keypart", "n", "need p50", "need p95", "need p99", "pad p50", "covered", "uncov %"
    );
    for p in Keypart::ALL {
        let v = &need[p.index()];
        let n: Vec<f64> = v.iter().map(|x| x.0).collect();
        let pd: Vec<f64> = v.iter().map(|x| x.1).collect();
        let ok = v.iter().filter(|x| x.0 <= x.1).count() as f64 / v.len().max(1) as f64;
        println!(
            "{:<16} {:>6} {:>8.0} {:>8.0} {:>8.0} {:>8.0} {:>8.3} {:>8.3}",
            p.name(),
            n.len(),
            q(&n, 0.5),
            q(&n, 0.95),
            q(&n, 0.99),
            q(&pd, 0.5),
            ok,
            100.0 * uncovered[p.index()] as f64 / sampled.max(1) as f64
        );
    }
    for p in Keypart::ALL {
        let mut by: std::collections::BTreeMap<String, (usize, usize, Vec<f64>)> =
            Default::default();
        for (n, pad, st) in &need[p.index()] {
            let e = by.entry(format!("{st:?}")).or_default();
            e.0 += 1;
            e.1 += usize::from(n > pad);
            e.2.push(n - pad);
        }
        let line: Vec<String> = by
            .iter()
            .map(|(k, (n, miss, d))| {
                format!("{k} {n} (miss {miss}, need-pad p90 {:.0})", q(d, 0.9))
            })
            .collect();
        println!("  {:<16} {}", p.name(), line.join("; "));
    }
    println!(
        "coverage with every padding grown by 0/5/10/15/20/30 mm: {:?}",
        grown.map(|g| (g / grown_frames.max(1) as f64 * 1e4).round() / 1e4)
    );
    println!(
        "SAFETY sep err p50/p95/p99/max {:.0}/{:.0}/{:.0}/{:.0} mm (n {}, >20mm {:.3})  coverage mean {:.4} p5 {:.4}  padding p50 {:.0} mm",
        q(&sep, 0.5), q(&sep, 0.95), q(&sep, 0.99), q(&sep, 1.0), sep.len(),
        sep.iter().filter(|e| **e > 20.0).count() as f64 / sep.len().max(1) as f64,
        cov.iter().sum::<f64>() / cov.len().max(1) as f64, q(&cov, 0.05), q(&pads, 0.5)
    );
    println!(
        "pointing error (deg, per camera and frame) p50/p95: reported {:.3}/{:.3}, used {:.3}/{:.3}",
        q(&pointing_reported, 0.5),
        q(&pointing_reported, 0.95),
        q(&pointing_used, 0.5),
        q(&pointing_used, 0.95)
    );
    println!(
        "frames with the person in the workspace and no estimate: {} (coverage with them as 0: {:.4}); at t = {:?}",
        no_estimate.len(),
        cov.iter().sum::<f64>() / (cov.len() + no_estimate.len()).max(1) as f64,
        no_estimate.iter().map(|t| (t * 10.0).round() / 10.0).collect::<Vec<_>>()
    );
    let all = |v: &[Vec<f64>]| v.iter().flatten().copied().collect::<Vec<_>>();
    let (fa, ta, aa) = (all(&fused), all(&tree), all(&axis));
    {
        let good = gate_log.iter().filter(|g| g.1 < 0.08).count();
        let bad = gate_log.iter().filter(|g| g.1 > 0.15).count();
        let better = gate_log
            .iter()
            .filter(|g| g.2.is_some_and(|b| b < g.1))
            .count();
        let dropped = gate_log.iter().filter(|g| g.2.is_none()).count();
        println!("CHECKS (inside torso, limb length, face from behind) changed {} keypoints: fused err was <8cm {good}, >15cm {bad}; refused closer {better}, dropped {dropped}", gate_log.len());
        if flag("--gate-log").is_some() {
            for g in &gate_log {
                println!(
                    "  gate {:?} {:.0} -> {:?}",
                    g.0,
                    g.1 * 1e3,
                    g.2.map(|b| (b * 1e3).round())
                );
            }
        }
    }
    println!(
        "ALL fused {:.0}/{:.0} mm  tree {:.0}/{:.0} mm  axis {:.1}/{:.1} deg (p50/p95)",
        q(&fa, 0.5),
        q(&fa, 0.95),
        q(&ta, 0.5),
        q(&ta, 0.95),
        q(&aa, 0.5),
        q(&aa, 0.95)
    );
}
