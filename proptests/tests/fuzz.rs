//! Fuzz targets in the suite (issue 19): every parser and the numeric entry points that take
//! sensor data, driven by a seeded mutation engine on stable Rust (no nightly, no
//! cargo-fuzz). Each target starts from real inputs (the shipped scenes, hct's URDF and
//! SRDF, an STL, a MoveIt scene) and applies random edits — byte flips, deletions,
//! duplications and insertions from a dictionary of hostile tokens (`1e300`, `-0.0`, `nan`,
//! `inf`, `9223372036854775807`, brackets, quotes, …) — then calls the entry point. A panic
//! fails the test and prints the seed and the input; `Err` and `Ok` both pass (what an
//! accepted input must satisfy is each module's own tests' business).
//!
//! Executions per target: `HCT_FUZZ_ITERS` (default 10 000: the suite's short run, a few
//! seconds each in debug); the long run is
//! `HCT_FUZZ_ITERS=1000000 cargo test --release -p hct-proptests --test fuzz`.
//! `HCT_FUZZ_SEED` changes the seed. A crash found becomes a regression test next to the
//! code it breaks.
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic, missing_docs)]

use std::panic::{catch_unwind, AssertUnwindSafe};

use hct_core::heatmap::{decode_heatmaps, CropTransform, DecodeSettings, Heatmaps};
use hct_core::mesh::TriMesh;
use hct_core::rng::SplitMix64;
use hct_core::robot::Robot;
use hct_plan::{CollisionWorld, MotionValidator, OccupancyMap, OccupancySettings, StateValidator};
use nalgebra::{Point2, Point3};

/// Tokens a hostile or broken file holds.
const DICTIONARY: &[&str] = &[
    "1e300",
    "-1e300",
    "1e-300",
    "-0.0",
    "nan",
    "inf",
    "-inf",
    "9223372036854775807",
    "4294967295",
    "-1",
    "0",
    "0.0",
    "[",
    "]",
    "{",
    "}",
    "=",
    ",",
    "\"",
    "'",
    "<",
    "/>",
    "\n",
    " ",
    "#",
    ":",
    "-",
    "\u{0}",
    "é",
];

fn iterations() -> u64 {
    std::env::var("HCT_FUZZ_ITERS")
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(10_000)
}

fn base_seed() -> u64 {
    std::env::var("HCT_FUZZ_SEED")
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(19)
}

/// A uniform index below `n` (`n > 0`).
fn below(rng: &mut SplitMix64, n: usize) -> usize {
    (rng.next_u64() % n.max(1) as u64) as usize
}

/// `input` with 1–8 random edits.
fn mutate(input: &[u8], rng: &mut SplitMix64) -> Vec<u8> {
    let mut v = input.to_vec();
    let edits = 1 + below(rng, 8);
    for _ in 0..edits {
        let at = if v.is_empty() { 0 } else { below(rng, v.len()) };
        match below(rng, 5) {
            0 if !v.is_empty() => v[at] ^= 1 << below(rng, 8),
            1 if !v.is_empty() => {
                let end = (at + 1 + below(rng, 16)).min(v.len());
                v.drain(at..end);
            }
            2 if !v.is_empty() => {
                let end = (at + 1 + below(rng, 32)).min(v.len());
                let span: Vec<u8> = v[at..end].to_vec();
                v.splice(at..at, span);
            }
            _ => {
                let token = DICTIONARY[below(rng, DICTIONARY.len())].as_bytes();
                // Either insert it or replace a number-looking run with it.
                if below(rng, 2) == 0 {
                    v.splice(at..at, token.iter().copied());
                } else {
                    let mut end = at;
                    while end < v.len() && (v[end].is_ascii_digit() || b".-e".contains(&v[end])) {
                        end += 1;
                    }
                    v.splice(at..end.max(at), token.iter().copied());
                }
            }
        }
    }
    v
}

/// Runs `target` on `iterations()` mutants of the `corpus`; a panic fails with the input.
fn fuzz(name: &str, corpus: &[&[u8]], target: impl Fn(&[u8])) {
    // Each target its own stream (FNV-1a of its name).
    let tag = name.bytes().fold(0xcbf2_9ce4_8422_2325u64, |h, b| {
        (h ^ u64::from(b)).wrapping_mul(0x100_0000_01b3)
    });
    let mut rng = SplitMix64::new(base_seed() ^ tag);
    // The corpus itself first.
    for c in corpus {
        if catch_unwind(AssertUnwindSafe(|| target(c))).is_err() {
            panic!("{name}: the unmutated corpus input panics");
        }
    }
    for i in 0..iterations() {
        let seed = &corpus[below(&mut rng, corpus.len())];
        let input = mutate(seed, &mut rng);
        if catch_unwind(AssertUnwindSafe(|| target(&input))).is_err() {
            panic!(
                "{name}: execution {i} panicked on:\n{}",
                String::from_utf8_lossy(&input)
            );
        }
    }
}

const SCENES: [&str; 4] = [
    include_str!("../../hct-sim/scenes/scene1_assembly.toml"),
    include_str!("../../hct-sim/scenes/scene2_reach.toml"),
    include_str!("../../hct-sim/scenes/scene3_enter_leave.toml"),
    include_str!("../../hct-sim/scenes/avoid_reach.toml"),
];

#[test]
fn fuzz_scene_toml() {
    let corpus: Vec<&[u8]> = SCENES.iter().map(|s| s.as_bytes()).collect();
    fuzz("scene", &corpus, |b| {
        let Ok(text) = std::str::from_utf8(b) else {
            return;
        };
        if let Ok(scene) = hct_sim::scene::Scene::from_toml_str(text) {
            // An accepted scene must also give its phases and intrinsics without panicking.
            for i in 0..scene.avoidance.as_ref().map_or(0, |a| a.phases.len()) {
                let _ = scene.phase_scene(i);
            }
            for c in 0..scene.cameras.len() {
                let _ = scene.scaled_intrinsics(c);
            }
        }
    });
}

const URDF: &str = include_str!("../../hct-geom/robots/jaka_zu7.urdf");
const SRDF: &str = include_str!("../../hct-geom/robots/jaka_zu7.srdf");

#[test]
fn fuzz_urdf_and_srdf() {
    fuzz("urdf", &[URDF.as_bytes()], |b| {
        let Ok(text) = std::str::from_utf8(b) else {
            return;
        };
        let Ok(robot) = Robot::from_urdf_str(text, None) else {
            return;
        };
        // An accepted robot builds a collision world and answers a query at its zero state.
        if robot.links().len() <= 64 {
            if let Ok(world) = CollisionWorld::new(robot.clone(), 0.01) {
                let _ = world.is_valid(&vec![0.0; robot.dof()]);
            }
        }
    });
    let robot = Robot::jaka_zu7().expect("the JAKA loads");
    fuzz("srdf", &[SRDF.as_bytes()], |b| {
        let Ok(text) = std::str::from_utf8(b) else {
            return;
        };
        let mut r = robot.clone();
        let _ = r.apply_srdf(text);
    });
}

/// A small closed ASCII STL (a tetrahedron) and the same as binary.
fn stl_corpus() -> (String, Vec<u8>) {
    let v = [
        [0.0f32, 0.0, 0.0],
        [0.1, 0.0, 0.0],
        [0.0, 0.1, 0.0],
        [0.0, 0.0, 0.1],
    ];
    let faces = [[0, 2, 1], [0, 1, 3], [0, 3, 2], [1, 2, 3]];
    let mut ascii = String::from("solid t\n");
    let mut bin = vec![0u8; 80];
    bin.extend_from_slice(&(faces.len() as u32).to_le_bytes());
    for f in faces {
        ascii.push_str("facet normal 0 0 0\nouter loop\n");
        bin.extend_from_slice(&[0u8; 12]);
        for i in f {
            ascii.push_str(&format!("vertex {} {} {}\n", v[i][0], v[i][1], v[i][2]));
            for c in v[i] {
                bin.extend_from_slice(&c.to_le_bytes());
            }
        }
        ascii.push_str("endloop\nendfacet\n");
        bin.extend_from_slice(&[0u8; 2]);
    }
    ascii.push_str("endsolid t\n");
    (ascii, bin)
}

#[test]
fn fuzz_stl() {
    let (ascii, bin) = stl_corpus();
    fuzz("stl", &[ascii.as_bytes(), &bin], |b| {
        let _ = TriMesh::from_stl_bytes(b, "fuzz");
    });
}

const MOVEIT: &str = "world:\n  collision_objects:\n    - id: a\n      pose: {position: [0.5, 0, 0.2], orientation: [0, 0, 0, 1]}\n      primitives:\n        - {type: box, dimensions: [0.2, 0.4, 0.6]}\n        - {type: cylinder, dimensions: [0.5, 0.1]}\n        - {type: sphere, dimensions: [0.1]}\n      primitive_poses:\n        - {position: [0, 1, 0], orientation: [0, 0, 0.7071067811865476, 0.7071067811865476]}\n        - {position: [0, 0, 0], orientation: [0, 0, 0, 1]}\n        - {position: [0.3, 0, 0], orientation: [0, 0, 0, 1]}\n";

#[test]
fn fuzz_moveit_scene() {
    let robot = Robot::jaka_zu7().expect("the JAKA loads");
    let base = CollisionWorld::new(robot, 0.01).expect("a world");
    fuzz("moveit", &[MOVEIT.as_bytes()], |b| {
        let Ok(text) = std::str::from_utf8(b) else {
            return;
        };
        let Ok(objects) = hct_plan::moveit::parse_scene(text) else {
            return;
        };
        // Accepted obstacles go into a world (P3 reached parry3d's assertion there).
        let mut world = base.clone();
        for (_, o) in objects {
            let _ = world.add_obstacle(o);
        }
        let _ = world.is_valid(&[0.0; 6]);
    });
}

/// Bytes as little-endian f64s, hostile values mixed in by the mutation engine's flips.
fn floats(b: &[u8]) -> Vec<f64> {
    b.chunks_exact(8)
        .map(|c| f64::from_le_bytes(c.try_into().unwrap_or([0; 8])))
        .collect()
}

/// A corpus of plain numbers for the numeric targets.
fn number_corpus(values: &[f64]) -> Vec<u8> {
    values.iter().flat_map(|v| v.to_le_bytes()).collect()
}

#[test]
fn fuzz_occupancy_insert() {
    let corpus = number_corpus(&[0.0, 0.0, 1.5, 1.0, 0.5, 0.2, -0.3, 2.0, 0.1, 0.01, 5.0, 1.0]);
    fuzz("occupancy", &[&corpus], |b| {
        let v = floats(b);
        let Some((settings, rest)) = v.split_first() else {
            return;
        };
        let Ok(mut map) = OccupancyMap::new(OccupancySettings {
            resolution: settings.abs().clamp(0.005, 10.0),
            max_range: (*settings > 1.0).then_some(*settings),
            ..OccupancySettings::default()
        }) else {
            return;
        };
        let pts: Vec<Point3<f64>> = rest
            .chunks_exact(3)
            .map(|c| Point3::new(c[0], c[1], c[2]))
            .collect();
        let Some((origin, cloud)) = pts.split_first() else {
            return;
        };
        let _ = map.insert_cloud(origin, cloud, 0.0);
        let _ = map.insert_cloud(origin, cloud, f64::NAN);
    });
}

#[test]
fn fuzz_heatmaps() {
    let corpus = number_corpus(&[3.0, 4.0, 1.5, 0.9, 2.0, 1e3, 0.5]);
    fuzz("heatmaps", &[&corpus], |b| {
        let v = floats(b);
        if v.len() < 4 {
            return;
        }
        let Ok(mut h) = Heatmaps::zeros(17, 12, 9) else {
            return;
        };
        for (k, w) in v.chunks(4).enumerate() {
            if w.len() == 4 {
                let _ = h.splat_gaussian(k % 17, Point2::new(w[0], w[1]), w[2], w[3]);
            }
        }
        let crop = CropTransform::identity();
        let _ = decode_heatmaps(&h, &crop, &DecodeSettings::default());
        let _ = Heatmaps::zeros(17, v[0].abs() as usize, v[1].abs() as usize);
    });
}

#[test]
fn fuzz_motion_and_problem() {
    let robot = Robot::jaka_zu7().expect("the JAKA loads");
    let world = CollisionWorld::new(robot, 0.01).expect("a world");
    let corpus = number_corpus(&[0.0, 0.3, -0.2, 0.5, 0.1, 0.0, 0.2, 0.1, 0.4, -0.5, 0.3, 0.2]);
    fuzz("motion", &[&corpus], |b| {
        let v = floats(b);
        if v.len() < 12 {
            return;
        }
        let (a, q) = (&v[..6], &v[6..12]);
        let _ = world.is_valid(a);
        let _ = hct_plan::CertifiedMotion::new(&world).is_valid_motion(a, q);
        let problem = hct_plan::Problem {
            bounds: a
                .iter()
                .zip(q)
                .map(|(x, y)| (x.min(*y), x.max(*y)))
                .collect(),
            start: a.to_vec(),
            goals: vec![q.to_vec()],
        };
        let _ = problem.validate();
    });
}

/// Sensor data: a depth image of arbitrary f32 bit patterns (NaN, ±inf, negatives, zeros,
/// subnormals) and arbitrary detections through the keypoint estimator (Eq. 5–10) and the
/// whole keypart stage (`sense_body`: masks, labels, clouds, the tree, the refinement).
#[test]
fn fuzz_estimator_and_sense_body() {
    use hct_core::body::{BodyModel, BodyState, Keypoint};
    use hct_core::camera::{Camera, Intrinsics};
    use hct_core::depth::{DepthImage, DiscMedian};
    use hct_core::fusion::ConfidenceWeightedFusion;
    use hct_core::heatmap::{Detections2D, Keypoint2D};
    use hct_core::pipeline::{CameraView, KeypointEstimator};
    use hct_core::presence::PresenceSettings;
    use hct_core::tree::sense::{sense_body, BodySettings};
    let (w, h) = (32u32, 24u32);
    let k = Intrinsics::new(30.0, 30.0, 15.5, 11.5, w, h).expect("intrinsics");
    let camera = Camera::look_at(
        k,
        Point3::new(3.0, 0.0, 1.2),
        Point3::new(0.0, 0.0, 1.0),
        nalgebra::Vector3::z(),
    )
    .expect("camera");
    let model = BodyModel::default();
    // A person-sized blob at 3 m in the middle of the image, 2D keypoints spread over it.
    let mut corpus = Vec::new();
    for y in 0..h {
        for x in 0..w {
            let near = (8..24).contains(&x) && (2..22).contains(&y);
            corpus.extend_from_slice(&(if near { 3.0f32 } else { 6.0 }).to_le_bytes());
        }
    }
    for j in 0..17u32 {
        for v in [8.0 + f64::from(j), 3.0 + f64::from(j), 0.8] {
            corpus.extend_from_slice(&v.to_le_bytes());
        }
    }
    fuzz("sense", &[&corpus], |b| {
        let n = (w * h) as usize;
        if b.len() < 4 * n + 17 * 24 {
            return;
        }
        let depth: Vec<f32> = b[..4 * n]
            .chunks_exact(4)
            .map(|c| f32::from_le_bytes([c[0], c[1], c[2], c[3]]))
            .collect();
        let Ok(depth) = DepthImage::new(w, h, depth) else {
            return;
        };
        let v = floats(&b[4 * n..]);
        let points: [Keypoint2D; Keypoint::COUNT] = std::array::from_fn(|j| Keypoint2D {
            pixel: Point2::new(v[3 * j], v[3 * j + 1]),
            confidence: v[3 * j + 2],
        });
        let Ok(detections) = Detections2D::new(points) else {
            return;
        };
        let Ok(sampler) = DiscMedian::new(2.0) else {
            return;
        };
        let Ok(mut estimator) = KeypointEstimator::new(
            1,
            PresenceSettings::default(),
            sampler,
            ConfidenceWeightedFusion,
        ) else {
            return;
        };
        let views = [CameraView {
            camera: &camera,
            depth: &depth,
            detections: &detections,
        }];
        let mut previous = BodyState::default();
        // Enough frames for Eq. 5's window (5 confidences) to call keypoints present.
        for _ in 0..6 {
            let Ok(frame) = estimator.estimate(&views) else {
                return;
            };
            if let Ok(body) = sense_body(
                &hct_core::pipeline::BodyInput {
                    model: &model,
                    views: &views,
                    keypoints: &frame,
                    sampler: &sampler,
                    robot: &[],
                    previous: &previous,
                },
                &BodySettings::default(),
            ) {
                if let Some(est) = body.estimate {
                    previous = est.state;
                }
            }
        }
    });
}

/// A model description (the shipped HRNet's) and PNG bytes through hct-onnx's parsers: the
/// description's checks (W8) and the image decoder every real frame goes through.
#[test]
fn fuzz_onnx_description_and_png() {
    const DESC: &str = include_str!("../../hct-onnx/models/hrnet_w32_shaped.toml");
    const BLAZE: &str = include_str!("../../hct-onnx/models/blazepose_full.toml");
    let dir = std::path::Path::new("/models");
    fuzz(
        "onnx-description",
        &[DESC.as_bytes(), BLAZE.as_bytes()],
        |b| {
            let Ok(text) = std::str::from_utf8(b) else {
                return;
            };
            if let Ok(d) = hct_onnx::ModelDescription::from_toml_str(text, "<fuzz>", dir) {
                // What an accepted description promises the input filler.
                assert!(d.input.width > 0 && d.input.width <= hct_onnx::MAX_INPUT_SIDE);
                assert!(d.input.height > 0 && d.input.height <= hct_onnx::MAX_INPUT_SIDE);
                assert!(d.input.std.iter().all(|s| *s >= hct_onnx::MIN_INPUT_STD));
                assert!(d.input.mean.iter().all(|m| m.is_finite()));
            }
        },
    );
    // Small RGB and grey PNGs (written here: stored deflate blocks, CRC-32, Adler-32).
    let png = png_bytes(3, 2, 2, &(0..18).map(|i| i as u8 * 13).collect::<Vec<_>>());
    let grey = png_bytes(2, 2, 0, &[0, 90, 180, 255]);
    assert!(hct_onnx::decode_png(&png, "corpus").is_ok());
    assert!(hct_onnx::decode_png(&grey, "corpus").is_ok());
    fuzz("png", &[&png, &grey], |b| {
        if let Ok(decoded) = hct_onnx::decode_png(b, "<fuzz>") {
            assert_eq!(
                decoded.data().len(),
                3 * decoded.width() as usize * decoded.height() as usize
            );
        }
    });
    // Byte flips mostly meet the chunk CRCs; here the header's numbers and the pixel data
    // are mutated and the file rebuilt with valid CRCs, so the decoder itself is reached
    // (sides up to 2^32 − 1 over a few bytes of data, colour types 0–255).
    let header = |w: u32, h: u32, colour: u8, px: &[u8]| {
        let mut v = w.to_le_bytes().to_vec();
        v.extend_from_slice(&h.to_le_bytes());
        v.push(colour);
        v.extend_from_slice(px);
        v
    };
    let rgb = header(3, 2, 2, &(0..18).map(|i| i as u8 * 13).collect::<Vec<_>>());
    let g = header(2, 2, 0, &[0, 90, 180, 255]);
    fuzz("png-rebuilt", &[&rgb, &g], |b| {
        if b.len() < 9 {
            return;
        }
        let w = u32::from_le_bytes([b[0], b[1], b[2], b[3]]);
        let h = u32::from_le_bytes([b[4], b[5], b[6], b[7]]);
        let colour = b[8];
        let px = &b[9..];
        let channels = if colour == 2 { 3 } else { 1 };
        let claimed = (w as usize)
            .saturating_mul(channels)
            .saturating_mul(h as usize);
        let file = if claimed > 0 && claimed <= px.len() {
            png_bytes(w, h, colour, px)
        } else {
            // A header claiming more than the data holds: a 1×1 file's IHDR rewritten (and
            // its CRC over the chunk type and the 13 header bytes recomputed).
            let mut f = png_bytes(1, 1, 0, &[7]);
            f[16..20].copy_from_slice(&w.to_be_bytes());
            f[20..24].copy_from_slice(&h.to_be_bytes());
            f[25] = colour;
            let crc = crc32(&f[12..29]);
            f[29..33].copy_from_slice(&crc.to_be_bytes());
            f
        };
        if let Ok(decoded) = hct_onnx::decode_png(&file, "<fuzz>") {
            assert_eq!(
                decoded.data().len(),
                3 * decoded.width() as usize * decoded.height() as usize
            );
        }
    });
}

/// PNG's CRC-32 (ISO 3309).
fn crc32(bytes: &[u8]) -> u32 {
    let mut c = 0xFFFF_FFFFu32;
    for b in bytes {
        c ^= u32::from(*b);
        for _ in 0..8 {
            c = if c & 1 == 1 {
                0xEDB8_8320 ^ (c >> 1)
            } else {
                c >> 1
            };
        }
    }
    !c
}

/// A PNG of 8-bit pixels (`colour` 2: RGB, 0: grey), uncompressed (stored deflate).
fn png_bytes(w: u32, h: u32, colour: u8, pixels: &[u8]) -> Vec<u8> {
    fn chunk(out: &mut Vec<u8>, kind: &[u8; 4], data: &[u8]) {
        out.extend_from_slice(&(data.len() as u32).to_be_bytes());
        let mut body = kind.to_vec();
        body.extend_from_slice(data);
        out.extend_from_slice(&body);
        out.extend_from_slice(&crc32(&body).to_be_bytes());
    }
    let channels = if colour == 2 { 3 } else { 1 };
    let row = (w as usize) * channels;
    let mut raw = Vec::new();
    for y in 0..h as usize {
        raw.push(0); // filter: none
        raw.extend_from_slice(&pixels[y * row..(y + 1) * row]);
    }
    let (mut a, mut b) = (1u32, 0u32);
    for x in &raw {
        a = (a + u32::from(*x)) % 65521;
        b = (b + a) % 65521;
    }
    let mut z = vec![0x78, 0x01, 1];
    z.extend_from_slice(&(raw.len() as u16).to_le_bytes());
    z.extend_from_slice(&(!(raw.len() as u16)).to_le_bytes());
    z.extend_from_slice(&raw);
    z.extend_from_slice(&((b << 16) | a).to_be_bytes());
    let mut out = vec![0x89, b'P', b'N', b'G', 0x0D, 0x0A, 0x1A, 0x0A];
    let mut ihdr = Vec::new();
    ihdr.extend_from_slice(&w.to_be_bytes());
    ihdr.extend_from_slice(&h.to_be_bytes());
    ihdr.extend_from_slice(&[8, colour, 0, 0, 0]);
    chunk(&mut out, b"IHDR", &ihdr);
    chunk(&mut out, b"IDAT", &z);
    chunk(&mut out, b"IEND", &[]);
    out
}

/// The gaze decision (the receding horizon behind the command QP, and the greedy one) on
/// arbitrary mount states, times, periods, belief observations and arm envelopes.
#[test]
fn fuzz_gaze_decision() {
    use hct_core::body::Keypart;
    use hct_core::mount::PanTiltState;
    use hct_core::shape::Capsule;
    use hct_gaze::risk::StaticArm;
    use hct_gaze::scenario::Scenario;
    use hct_gaze::scheduler::{
        GazeInput, GazeScheduler, GreedyGaze, HorizonSettings, RecedingHorizon,
    };
    use hct_gaze::smooth::{SmoothSettings, Smoothed};
    let base = Scenario::new(1.3, &[Keypart::LeftLowerArm], 0.5).expect("a scenario");
    let model_pose = hct_core::body::BodyModel::default()
        .forward_kinematics(&hct_core::body::BodyState::default())
        .expect("the default pose");
    let corpus = number_corpus(&[
        0.1, 0.2, 0.0, 0.0, -0.3, 0.1, 0.0, 0.0, 0.5, 0.1, 1.0, 0.0, 1.0, 1.2, 0.0, 0.8, 0.05, 0.3,
        0.2, 1.1, 0.04,
    ]);
    let decided = std::sync::atomic::AtomicU64::new(0);
    fuzz("gaze", &[&corpus], |b| {
        let v = floats(b);
        if v.len() < 21 {
            return;
        }
        let mut sc = base.clone();
        for c in 0..2 {
            let o = 1 + 4 * c;
            sc.states[c] = PanTiltState {
                pan: v[o],
                tilt: v[o + 1],
                pan_rate: v[o + 2],
                tilt_rate: v[o + 3],
            };
        }
        // One keypart observed where the bytes say (the rest where they were).
        let mut cylinders = model_pose.cylinders;
        let part = (v[9].abs() as usize) % Keypart::COUNT;
        let c = &mut cylinders[part];
        c.base = nalgebra::Point3::new(v[10], v[11], v[12]);
        if let Some(axis) =
            nalgebra::Unit::try_new(nalgebra::Vector3::new(v[13], v[14], 1.0), 1e-12)
        {
            c.axis = axis;
        }
        c.length = v[15];
        c.radius = v[16];
        let mut seen = [false; Keypart::COUNT];
        seen[part] = true;
        let _ = sc.belief.update(v[0], Some(&cylinders), &seen);
        let arm = StaticArm(vec![Capsule {
            a: nalgebra::Point3::new(v[17], v[18], v[19]),
            b: nalgebra::Point3::new(0.0, 0.0, 1.0),
            radius: v[20],
        }]);
        let input = GazeInput {
            time: v[0],
            dt: v[1],
            mounts: &sc.mounts,
            states: &sc.states,
            intrinsics: &sc.intrinsics,
            belief: &sc.belief,
            arm: &arm,
        };
        let settings = HorizonSettings {
            horizon: 1 + (v[2].abs() as usize) % 3,
            ..HorizonSettings::default()
        };
        let Ok(rh) = RecedingHorizon::new(settings) else {
            return;
        };
        let mut smoothed = Smoothed::new(rh, SmoothSettings::default());
        if let Ok(d) = smoothed.decide(&input) {
            decided.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
            // An answer holds or commands a finite target within the mounts' limits.
            for (m, cmd) in sc.mounts.iter().zip(&d.commands) {
                if let Some((p, t)) = cmd {
                    let l = m.limits();
                    assert!(p.is_finite() && t.is_finite(), "{cmd:?}");
                    assert!(*p >= l.pan.0 - 1e-9 && *p <= l.pan.1 + 1e-9, "{cmd:?}");
                    assert!(*t >= l.tilt.0 - 1e-9 && *t <= l.tilt.1 + 1e-9, "{cmd:?}");
                }
            }
        }
        if let Ok(mut greedy) = GreedyGaze::new(HorizonSettings::default()) {
            let _ = greedy.decide(&input);
        }
    });
    // The mutants reach the scheduler, not only its input checks.
    let decided = decided.into_inner();
    eprintln!("gaze: {decided} of {} executions decided", iterations() + 1);
    assert!(decided > iterations() / 100, "{decided}");
}

/// Collision-world queries (validity, clearance, contacts) of the capsule world and the
/// exact mesh world, with arbitrary obstacles of each kind and arbitrary joint values.
#[test]
fn fuzz_collision_queries() {
    use hct_plan::Obstacle;
    let robot = Robot::jaka_zu7().expect("the JAKA loads");
    let world = CollisionWorld::new(robot.clone(), 0.01).expect("a world");
    let meshes = std::sync::Arc::new(hct_plan::mesh::MeshModel::new(&robot).expect("meshes"));
    let corpus = number_corpus(&[
        0.0, 0.6, 0.0, 0.5, 0.1, 0.2, 0.3, 0.6, 0.2, 0.05, 0.3, 0.1, 0.0, 0.3, -0.4, 0.8, 0.1, 0.0,
        0.2, 0.1,
    ]);
    let answered = std::sync::atomic::AtomicU64::new(0);
    fuzz("collision", &[&corpus], |b| {
        let v = floats(b);
        if v.len() < 20 {
            return;
        }
        let p = |i: usize| Point3::new(v[i], v[i + 1], v[i + 2]);
        let pose = |i: usize| {
            nalgebra::Isometry3::new(
                nalgebra::Vector3::new(v[i], v[i + 1], v[i + 2]),
                nalgebra::Vector3::new(v[i + 3], 0.0, v[i + 4]),
            )
        };
        let obstacle = match (v[0].abs() as usize) % 4 {
            0 => Obstacle::Sphere {
                centre: p(1),
                radius: v[4],
            },
            1 => Obstacle::Capsule(hct_core::shape::Capsule {
                a: p(1),
                b: p(4),
                radius: v[7],
            }),
            2 => Obstacle::Box {
                pose: pose(1),
                half: nalgebra::Vector3::new(v[6], v[7], v[8]),
            },
            _ => Obstacle::Cylinder {
                pose: pose(1),
                radius: v[6],
                half_length: v[7],
            },
        };
        let q = &v[12..18];
        let mut w = world.clone();
        if w.add_obstacle(obstacle).is_ok() {
            let _ = w.allow_contact("Link_6", (v[18].abs() as usize) % 2);
        }
        for w in [w.clone(), meshes.exact(&w)] {
            let _ = w.is_valid(q);
            let _ = w.contacts(q);
            if let Ok(c) = w.clearance(q) {
                answered.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
                assert!(!c.is_nan(), "clearance NaN at {q:?}");
            }
        }
    });
    let answered = answered.into_inner();
    eprintln!("collision: {answered} clearances answered");
    assert!(answered > iterations() / 100, "{answered}");
}

/// The rebuilt-PNG target's first find: a header claiming a huge image over one byte of
/// data made `decode_png` ask for 6.6 TB and abort; sides above `MAX_PNG_SIDE` are now an
/// error before anything is allocated (the decoder refuses some sizes itself).
#[test]
fn a_png_claiming_a_huge_image_is_an_error() {
    for (w, h) in [
        (1u32 << 31, 3072u32),
        (8193, 1),
        (1, 8193),
        (60_000, 60_000),
    ] {
        let mut f = png_bytes(1, 1, 0, &[7]);
        f[16..20].copy_from_slice(&w.to_be_bytes());
        f[20..24].copy_from_slice(&h.to_be_bytes());
        let crc = crc32(&f[12..29]);
        f[29..33].copy_from_slice(&crc.to_be_bytes());
        assert!(hct_onnx::decode_png(&f, "huge").is_err(), "{w}×{h}");
    }
    assert!(hct_onnx::decode_png(&png_bytes(1, 1, 0, &[7]), "small").is_ok());
}
