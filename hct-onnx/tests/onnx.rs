//! The real networks through ONNX Runtime: BlazePose on a real photograph, the HRNet-shaped
//! path, and every way loading can fail. Needs `bash scripts/setup_models.sh`; CI sets
//! `HCT_REQUIRE_MODELS=1` so a missing setup fails instead of skipping.
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic, missing_docs)]

use hct_core::body::Keypoint;
use hct_core::camera::{Camera, Intrinsics};
use hct_core::depth::DepthImage;
use hct_core::heatmap::{Detections2D, Keypoint2D};
use hct_core::pipeline::{ColorImage, HeatmapDetector, HeatmapModel, KeypointDetector, RgbdFrame};
use hct_onnx::{
    default_models_dir, load_png, shipped_description, ModelDescription, OnnxError,
    OnnxHeatmapModel, Runtime,
};
use nalgebra::Point2;

fn ready() -> bool {
    let dir = default_models_dir();
    let ok = [
        "libonnxruntime.so.1.31.1",
        "pose_landmark_full.onnx",
        "hrnet_w32_shaped.onnx",
        "astronaut.png",
    ]
    .iter()
    .all(|f| dir.join(f).is_file());
    if !ok {
        assert!(
            std::env::var_os("HCT_REQUIRE_MODELS").is_none(),
            "models missing in {}: run scripts/setup_models.sh",
            dir.display()
        );
        eprintln!(
            "skipped: models missing in {} (run scripts/setup_models.sh)",
            dir.display()
        );
    }
    ok
}

fn frame(img: ColorImage) -> RgbdFrame {
    let (w, h) = (img.width(), img.height());
    RgbdFrame {
        camera: Camera::new(
            Intrinsics::new(500.0, 500.0, f64::from(w) / 2.0, f64::from(h) / 2.0, w, h).unwrap(),
            nalgebra::Isometry3::identity(),
        )
        .unwrap(),
        color: Some(img),
        depth: DepthImage::filled(w, h, 0.0).unwrap(),
        timestamp: 0.0,
    }
}

fn model(name: &str) -> OnnxHeatmapModel {
    let rt = Runtime::load(None).unwrap();
    let desc = ModelDescription::load(&shipped_description(name), &default_models_dir()).unwrap();
    OnnxHeatmapModel::new(&rt, desc).unwrap()
}

fn inside(p: Point2<f64>, x: (f64, f64), y: (f64, f64)) -> bool {
    (x.0..=x.1).contains(&p.x) && (y.0..=y.1).contains(&p.y)
}

#[test]
fn blazepose_finds_the_astronauts_face_and_shoulders() {
    if !ready() {
        return;
    }
    let img = load_png(&default_models_dir().join("astronaut.png")).unwrap();
    assert_eq!((img.width(), img.height()), (512, 512));
    let mut det = HeatmapDetector {
        model: model("blazepose_full"),
        decode: Default::default(),
    };
    let d = det.detect(0, &frame(img)).unwrap();
    let p = |k: Keypoint| d.get(k).pixel;
    // Her face is at about (222, 125), eyes at y ≈ 108, shoulders at y ≈ 220.
    assert!(
        inside(p(Keypoint::Nose), (190.0, 250.0), (100.0, 150.0)),
        "nose {}",
        p(Keypoint::Nose)
    );
    for k in [Keypoint::LeftEye, Keypoint::RightEye] {
        assert!(
            inside(p(k), (175.0, 275.0), (85.0, 135.0)),
            "{k:?} {}",
            p(k)
        );
        assert!(p(k).y < p(Keypoint::Nose).y, "eyes above the nose");
    }
    // Her left is the image's right.
    assert!(
        p(Keypoint::LeftEye).x > p(Keypoint::Nose).x
            && p(Keypoint::Nose).x > p(Keypoint::RightEye).x
    );
    for k in [Keypoint::LeftShoulder, Keypoint::RightShoulder] {
        assert!(
            inside(p(k), (60.0, 380.0), (160.0, 290.0)),
            "{k:?} {}",
            p(k)
        );
        assert!(p(k).y > p(Keypoint::Nose).y + 50.0);
    }
    assert!(p(Keypoint::LeftShoulder).x > 240.0 && p(Keypoint::RightShoulder).x < 200.0);
    for k in [
        Keypoint::Nose,
        Keypoint::LeftEye,
        Keypoint::RightEye,
        Keypoint::LeftShoulder,
    ] {
        assert!(
            d.get(k).confidence > 0.5,
            "{k:?} confidence {}",
            d.get(k).confidence
        );
    }
}

#[test]
fn hrnet_shaped_model_takes_the_nchw_path_and_crops_where_told() {
    if !ready() {
        return;
    }
    let mut m = model("hrnet_w32_shaped");
    assert_eq!(m.heatmap_shape(), (17, 64, 48));
    let img = ColorImage::new(
        640,
        480,
        (0..640 * 480 * 3).map(|i| (i % 251) as u8).collect(),
    )
    .unwrap();
    let f = frame(img);
    let (heat, crop) = m.infer(0, &f).unwrap();
    assert_eq!((heat.channels(), heat.height(), heat.width()), (17, 64, 48));
    assert!(heat.data().iter().all(|v| (0.0..=1.0).contains(v)));
    // Without previous keypoints or depth: the whole image, widened to 3:4.
    let centre = crop.apply(&Point2::new(23.5, 31.5));
    assert!(
        (centre.x - 319.5).abs() < 1.0 && (centre.y - 239.5).abs() < 1.0,
        "{centre}"
    );
    // With previous keypoints: a box around them.
    let mut pts = [Keypoint2D {
        pixel: Point2::new(100.0, 100.0),
        confidence: 0.9,
    }; Keypoint::COUNT];
    pts[1].pixel = Point2::new(140.0, 220.0);
    m.set_previous(0, Some(Detections2D::new(pts).unwrap()));
    let (_, crop) = m.infer(0, &f).unwrap();
    let c = crop.apply(&Point2::new(23.5, 31.5));
    assert!(
        (c.x - 120.0).abs() < 2.0 && (c.y - 160.0).abs() < 2.0,
        "{c}"
    );
    let corner = crop.apply(&Point2::new(-0.5, -0.5));
    assert!(corner.x < 100.0 && corner.y < 100.0);
    // Without them but with depth: the nearest foreground (a person 1.5 m away in front of
    // a wall at 4 m, columns 400–500, rows 100–400).
    m.set_previous(0, None);
    let mut g = f.clone();
    let mut depth = vec![4.0f32; 640 * 480];
    for v in 100..=400 {
        for u in 400..=500 {
            depth[v * 640 + u] = 1.5;
        }
    }
    g.depth = DepthImage::new(640, 480, depth).unwrap();
    let (_, crop) = m.infer(0, &g).unwrap();
    let c = crop.apply(&Point2::new(23.5, 31.5));
    assert!(
        (c.x - 450.0).abs() < 2.0 && (c.y - 250.0).abs() < 2.0,
        "{c}"
    );
}

#[test]
fn loading_failures_are_errors() {
    if !ready() {
        return;
    }
    assert!(matches!(
        Runtime::load(Some(std::path::Path::new("/nonexistent/libonnxruntime.so"))),
        Err(OnnxError::Library { .. })
    ));
    // Not a shared library at all.
    let e = Runtime::load(Some(&default_models_dir().join("astronaut.png")));
    assert!(matches!(e, Err(OnnxError::Library { .. })), "{e:?}");
    let rt = Runtime::load(None).unwrap();
    let dir = default_models_dir();
    // The HRNet description pointed at BlazePose: the input tensor disagrees.
    let mut desc = ModelDescription::load(&shipped_description("hrnet_w32_shaped"), &dir).unwrap();
    desc.model = dir.join("pose_landmark_full.onnx");
    desc.input.name = "input_1".into();
    match OnnxHeatmapModel::new(&rt, desc) {
        Err(OnnxError::Shape { reason, .. }) => assert!(reason.contains("input"), "{reason}"),
        other => panic!("{other:?}"),
    }
    let mut desc = ModelDescription::load(&shipped_description("blazepose_full"), &dir).unwrap();
    desc.heatmap.name = "no_such_output".into();
    assert!(matches!(
        OnnxHeatmapModel::new(&rt, desc),
        Err(OnnxError::Shape { .. })
    ));
    let mut desc = ModelDescription::load(&shipped_description("blazepose_full"), &dir).unwrap();
    desc.model = dir.join("missing.onnx");
    assert!(matches!(
        OnnxHeatmapModel::new(&rt, desc),
        Err(OnnxError::File { .. })
    ));
    assert!(matches!(
        ModelDescription::load(std::path::Path::new("/nonexistent.toml"), &dir),
        Err(OnnxError::File { .. })
    ));
    // A frame without colour.
    let mut m = model("hrnet_w32_shaped");
    let mut f = frame(ColorImage::new(4, 4, vec![0; 48]).unwrap());
    f.color = None;
    assert!(m.infer(0, &f).is_err());
}

/// Issue 19, W8: a description with `mean = [nan, …]` or `std = 1e-45` loaded and gave NaN
/// heatmaps. (No runtime needed: the description is read alone.)
#[test]
fn descriptions_that_would_give_nan_heatmaps_are_errors() {
    let shipped = std::fs::read_to_string(shipped_description("hrnet_w32_shaped")).unwrap();
    let dir = std::env::temp_dir().join(format!("hct-onnx-desc-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let load = |from: &str, to: &str| {
        let text = shipped.replacen(from, to, 1);
        assert_ne!(text, shipped, "{from}");
        let path = dir.join("d.toml");
        std::fs::write(&path, text).unwrap();
        ModelDescription::load(&path, &dir).map(|_| ())
    };
    let mean = "mean = [0.485, 0.456, 0.406]";
    let std = "std = [0.229, 0.224, 0.225]";
    assert!(ModelDescription::load(&shipped_description("hrnet_w32_shaped"), &dir).is_ok());
    for (from, to, needle) in [
        (mean, "mean = [nan, 0.456, 0.406]", "mean"),
        (mean, "mean = [0.485, inf, 0.406]", "mean"),
        (std, "std = [1e-45, 0.224, 0.225]", "std"),
        ("width = 192", "width = 100000", "width"),
    ] {
        match load(from, to) {
            Err(OnnxError::File { reason, .. }) => {
                assert!(reason.contains(needle), "{to}: {reason}")
            }
            other => panic!("{to}: {other:?}"),
        }
    }
    std::fs::remove_dir_all(&dir).ok();
}
