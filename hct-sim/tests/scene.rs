//! Scene files: the embedded scenes load; bad files fail with the field named.
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic, missing_docs)]

use hct_sim::scene::Scene;
use hct_sim::SimError;

fn scene1_text() -> String {
    std::fs::read_to_string(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/scenes/scene1_assembly.toml"
    ))
    .unwrap()
}

fn err_of(text: &str) -> String {
    Scene::from_toml_str(text).unwrap_err().to_string()
}

#[test]
fn shipped_scenes_load_from_files_and_match_the_embedded_ones() {
    let embedded = Scene::paper_scenes().unwrap();
    assert_eq!(embedded.len(), 3);
    for (name, e) in ["scene1_assembly", "scene2_reach", "scene3_enter_leave"]
        .iter()
        .zip(&embedded)
    {
        let path = std::path::PathBuf::from(env!("CARGO_MANIFEST_DIR"))
            .join("scenes")
            .join(format!("{name}.toml"));
        let mut s = Scene::load(&path).unwrap();
        assert_eq!(s.source.as_deref(), Some(path.as_path()));
        s.source = None;
        assert_eq!(&s, e);
    }
}

#[test]
fn unknown_key_is_named() {
    let text = scene1_text().replace("fps = 10.0", "fps = 10.0\nfsp = 3");
    let e = err_of(&text);
    assert!(e.contains("fsp"), "{e}");
}

#[test]
fn out_of_range_values_name_the_field() {
    let cases = [
        ("fps = 10.0", "fps = -1.0", "`fps`"),
        // Runs that would never finish (issue 19, D2): too many frames or frames too fast.
        ("fps = 10.0", "fps = 1e9", "`fps`"),
        ("duration = 30.0", "duration = 1e9", "`duration`"),
        ("duration = 30.0", "duration = 1e300", "`duration`"),
        (
            "pixel_sigma = 2.0",
            "pixel_sigma = 1e300",
            "detector.pixel_sigma",
        ),
        ("dropout = 0.003", "dropout = 1.5", "depth.dropout"),
        (
            "height = [1.55, 1.95]",
            "height = [1.2, 1.95]",
            "person.height",
        ),
        (
            "name = \"cam2\"\nposition = [0.5, -1.0, 1.6]",
            "name = \"cam2\"\nposition = [0.5, -1.0, nan]",
            "cameras[1].position",
        ),
        (
            "joints = { head = [0.0, 25.0]",
            "joints = { nose = [0.0, 25.0]",
            "joints.nose",
        ),
        (
            "half = [0.3, 0.6, 0.02]",
            "half = [0.3, 0.0, 0.02]",
            "cell.boxes[0].half",
        ),
        // Extra elements of a fixed-size array were dropped silently (issue 19, W2).
        (
            "base = [0.0, 0.0, 0.74]",
            "base = [0.0, 0.0, 0.74, 123, 456]",
            "robot.base",
        ),
        (
            "joints = { head = [0.0, 25.0]",
            "joints = { head = [0.0, 25.0, 3.0]",
            "joints.head",
        ),
        // Layouts that ran before (issue 19): a camera inside the pedestal, a person outside
        // the room, a padding and positions of 1e300.
        (
            "position = [0.5, -1.0, 1.6]",
            "position = [0.05, 0.0, 0.3]",
            "cameras[1].position",
        ),
        (
            "position = [1.4, 0.0]",
            "position = [40.0, 0.0]",
            "person.keyframes[0].position",
        ),
        ("padding = 0.02", "padding = 1e300", "robot.padding"),
        (
            "base = [0.0, 0.0, 0.74]",
            "base = [1e300, 0.0, 0.74]",
            "robot.base",
        ),
        // Sizes that aborted on allocation or hung (issue 19, D1).
        (
            "heatmap = [64, 48]",
            "heatmap = [4294967295, 48]",
            "detector.heatmap",
        ),
        (
            "name = \"cam2\"\nposition = [0.5, -1.0, 1.6]",
            "name = \"cam2\"\nintrinsics = { width = 100000, height = 480, fx = 615.0, fy = 615.0, cx = 320.0, cy = 240.0 }\nposition = [0.5, -1.0, 1.6]",
            "cameras[1].intrinsics.width",
        ),
        // A principal point of f64::MAX back-projected to NaN (W6).
        (
            "name = \"cam2\"\nposition = [0.5, -1.0, 1.6]",
            "name = \"cam2\"\nintrinsics = { width = 640, height = 480, fx = 615.0, fy = 615.0, cx = 1.7976931348623157e308, cy = 240.0 }\nposition = [0.5, -1.0, 1.6]",
            "cameras[1].intrinsics.cx",
        ),
    ];
    for (from, to, field) in cases {
        let text = scene1_text().replacen(from, to, 1);
        assert_ne!(text, scene1_text(), "{from}");
        let e = err_of(&text);
        assert!(e.contains(field), "expected `{field}` in: {e}");
    }
}

#[test]
fn missing_file_and_bad_toml_are_errors() {
    assert!(matches!(
        Scene::load(std::path::Path::new("/nonexistent/scene.toml")),
        Err(SimError::Io { .. })
    ));
    assert!(matches!(
        Scene::from_toml_str("name = "),
        Err(SimError::Parse { .. })
    ));
    // A scene needs a person.
    let e = err_of("name = \"x\"");
    assert!(e.contains("person"), "{e}");
}

#[test]
fn waypoints_must_fit_the_robot() {
    let text = scene1_text().replacen(
        "[25.0, 50.0, -90.0, 130.0, 90.0, 0.0],",
        "[25.0, 50.0, -90.0, 130.0, 90.0],",
        1,
    );
    let scene = Scene::from_toml_str(&text).unwrap();
    let e = hct_sim::cell::Cell::new(&scene, 1).unwrap_err().to_string();
    assert!(e.contains("robot.waypoints[0]"), "{e}");
    let text = scene1_text().replacen(
        "[25.0, 50.0, -90.0, 130.0, 90.0, 0.0],",
        "[25.0, 50.0, -190.0, 130.0, 90.0, 0.0],",
        1,
    );
    let scene = Scene::from_toml_str(&text).unwrap();
    let e = hct_sim::cell::Cell::new(&scene, 1).unwrap_err().to_string();
    assert!(e.contains("joint limits"), "{e}");
}

/// Every scene file shipped in `scenes/` loads and validates (the walk-through scene of
/// issue 16 is a file only, not embedded).
#[test]
fn every_shipped_scene_file_loads() {
    let dir = std::path::PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("scenes");
    let mut n = 0;
    for entry in std::fs::read_dir(&dir).unwrap() {
        let path = entry.unwrap().path();
        if path.extension().is_some_and(|e| e == "toml") {
            let s = Scene::load(&path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
            s.validate().unwrap();
            n += 1;
        }
    }
    assert!(n >= 5, "{n} scene files");
}
