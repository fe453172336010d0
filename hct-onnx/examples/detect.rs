//! Runs an ONNX keypoint network on a PNG photograph and prints the COCO-17 detections.
//!
//! ```text
//! bash scripts/setup_models.sh        # once: ONNX Runtime, BlazePose, the test photograph
//! cargo run --release -p hct-onnx --example detect -- [DESCRIPTION.toml] [IMAGE.png]
//! ```
#![allow(clippy::unwrap_used, clippy::expect_used, missing_docs)]

use hct_core::body::Keypoint;
use hct_core::camera::{Camera, Intrinsics};
use hct_core::depth::DepthImage;
use hct_core::pipeline::{HeatmapDetector, KeypointDetector, RgbdFrame};
use hct_onnx::{
    default_models_dir, load_png, shipped_description, ModelDescription, OnnxHeatmapModel, Runtime,
};

/// Detects the COCO-17 keypoints in a PNG with an ONNX network.
#[derive(Debug, clap::Parser)]
struct Cli {
    /// The model description (TOML) [default: the shipped BlazePose's].
    description: Option<std::path::PathBuf>,
    /// The PNG [default: the test photograph in the models folder].
    image: Option<std::path::PathBuf>,
}

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let cli = <Cli as clap::Parser>::parse();
    let desc_path = cli
        .description
        .unwrap_or_else(|| shipped_description("blazepose_full"));
    let image = cli
        .image
        .unwrap_or_else(|| default_models_dir().join("astronaut.png"));
    let runtime = Runtime::load(None)?;
    let desc = ModelDescription::load(&desc_path, &default_models_dir())?;
    let img = load_png(&image)?;
    let (w, h) = (img.width(), img.height());
    let frame = RgbdFrame {
        camera: Camera::new(
            Intrinsics::new(500.0, 500.0, w as f64 / 2.0, h as f64 / 2.0, w, h)?,
            nalgebra::Isometry3::identity(),
        )?,
        color: Some(img),
        depth: DepthImage::filled(w, h, 0.0)?,
        timestamp: 0.0,
    };
    let mut det = HeatmapDetector {
        model: OnnxHeatmapModel::new(&runtime, desc)?,
        decode: Default::default(),
    };
    let d = det.detect(0, &frame)?;
    println!(
        "{} on {} ({w}×{h}):",
        det.model.description().name,
        image.display()
    );
    for k in Keypoint::ALL {
        let p = d.get(k);
        println!(
            "  {:<15} ({:7.1}, {:7.1})  confidence {:.3}",
            k.name(),
            p.pixel.x,
            p.pixel.y,
            p.confidence
        );
    }
    Ok(())
}
