//! Renders one frame of a scene and writes each camera's depth image (grey, near = bright)
//! and surface labels (room grey, furniture brown, arm blue, person red) as PNG files, with
//! the ground-truth keypoints marked (green visible, yellow self-occluded, magenta occluded).
//!
//! ```text
//! cargo run --release -p hct-sim --example snapshot -- [SCENE.toml|1|2|3] [TIME_S] [OUT_DIR]
//! ```
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic, missing_docs)]

use hct_sim::cell::{Cell, Visibility};
use hct_sim::render::render;
use hct_sim::scene::Scene;

/// The snapshot's command line.
#[derive(Debug, clap::Parser)]
struct Cli {
    /// A paper scene (1, 2 or 3) or a scene file (TOML).
    #[arg(default_value = "1")]
    scene: String,
    /// Time into the scene, seconds.
    #[arg(default_value_t = 0.0)]
    time: f64,
    /// Folder for the PNG files.
    #[arg(default_value = "target/snapshot")]
    out: std::path::PathBuf,
}

/// Writes an 8-bit RGB image as a PNG file.
fn write_png(path: &std::path::Path, w: u32, h: u32, rgb: &[u8]) {
    let file = std::io::BufWriter::new(std::fs::File::create(path).unwrap());
    let mut encoder = png::Encoder::new(file, w, h);
    encoder.set_color(png::ColorType::Rgb);
    encoder.set_depth(png::BitDepth::Eight);
    encoder
        .write_header()
        .unwrap()
        .write_image_data(rgb)
        .unwrap();
}

fn main() {
    let cli = <Cli as clap::Parser>::parse();
    let scenes = Scene::paper_scenes().unwrap();
    let scene = match cli.scene.as_str() {
        "1" => scenes[0].clone(),
        "2" => scenes[1].clone(),
        "3" => scenes[2].clone(),
        path => Scene::load(std::path::Path::new(path)).unwrap(),
    };
    let (time, out) = (cli.time, cli.out);
    std::fs::create_dir_all(&out).unwrap();
    let mut cell = Cell::new(&scene, 1).unwrap();
    let n = (time * scene.fps).round() as usize;
    let mut frame = cell.step(&[]).unwrap();
    for _ in 0..n {
        frame = cell.step(&[]).unwrap();
    }
    let world = cell.world(&frame.robot_q, &frame.truth.pose).unwrap();
    for (i, (f, t)) in frame.frames.iter().zip(&frame.truth.cameras).enumerate() {
        let k = t.actual.intrinsics();
        let (w, h) = (k.width, k.height);
        let labels = render(&t.actual, &world, None).unwrap().labels;
        let mut depth_rgb = Vec::new();
        let mut label_rgb = Vec::new();
        for (d, l) in f.depth.data().iter().zip(&labels) {
            let g = if *d > 0.0 {
                (255.0 * (1.0 - (*d / 6.0).min(1.0))) as u8
            } else {
                0
            };
            depth_rgb.extend_from_slice(&[g, g, g]);
            label_rgb.extend_from_slice(match l {
                0 => &[90, 90, 90],
                1 => &[150, 100, 50],
                2 => &[60, 90, 220],
                _ => &[220, 60, 60],
            });
        }
        for (px, v) in t.pixels.iter().zip(&t.visibility) {
            let Some(p) = px else { continue };
            let colour: [u8; 3] = match v {
                Visibility::Visible => [0, 255, 0],
                Visibility::SelfOccluded => [255, 255, 0],
                Visibility::Occluded => [255, 0, 255],
                Visibility::OutOfView => continue,
            };
            for dy in -2i64..=2 {
                for dx in -2i64..=2 {
                    let (x, y) = (p.x.round() as i64 + dx, p.y.round() as i64 + dy);
                    if x >= 0 && y >= 0 && x < w as i64 && y < h as i64 {
                        let j = 3 * (y as usize * w as usize + x as usize);
                        label_rgb[j..j + 3].copy_from_slice(&colour);
                        depth_rgb[j..j + 3].copy_from_slice(&colour);
                    }
                }
            }
        }
        write_png(
            &out.join(format!("cam{}_depth.png", i + 1)),
            w,
            h,
            &depth_rgb,
        );
        write_png(
            &out.join(format!("cam{}_labels.png", i + 1)),
            w,
            h,
            &label_rgb,
        );
    }
    println!(
        "{} at t = {:.1} s: person height {:.2} m, torso at {:.2?}, in workspace {:?}; wrote {}",
        scene.name,
        frame.time,
        cell.motion().height(),
        frame.truth.state.torso_position.as_slice(),
        frame.truth.in_workspace,
        out.display()
    );
}
