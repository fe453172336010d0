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

fn crc32(data: &[u8]) -> u32 {
    let mut c = 0xFFFF_FFFFu32;
    for &b in data {
        c ^= b as u32;
        for _ in 0..8 {
            c = if c & 1 != 0 {
                0xEDB8_8320 ^ (c >> 1)
            } else {
                c >> 1
            };
        }
    }
    !c
}

/// A minimal RGB PNG (zlib "stored" blocks, no compression).
fn png(w: u32, h: u32, rgb: &[u8]) -> Vec<u8> {
    let mut raw = Vec::with_capacity((w as usize * 3 + 1) * h as usize);
    for row in rgb.chunks(w as usize * 3) {
        raw.push(0);
        raw.extend_from_slice(row);
    }
    let mut z = vec![0x78, 0x01];
    for (i, chunk) in raw.chunks(65535).enumerate() {
        let last = (i + 1) * 65535 >= raw.len();
        z.push(last as u8);
        let n = chunk.len() as u16;
        z.extend_from_slice(&n.to_le_bytes());
        z.extend_from_slice(&(!n).to_le_bytes());
        z.extend_from_slice(chunk);
    }
    let (mut a, mut b) = (1u32, 0u32);
    for &x in &raw {
        a = (a + x as u32) % 65521;
        b = (b + a) % 65521;
    }
    z.extend_from_slice(&((b << 16) | a).to_be_bytes());
    let mut out = b"\x89PNG\r\n\x1a\n".to_vec();
    let mut chunk = |kind: &[u8], data: &[u8]| {
        out.extend_from_slice(&(data.len() as u32).to_be_bytes());
        let mut body = kind.to_vec();
        body.extend_from_slice(data);
        out.extend_from_slice(&body);
        out.extend_from_slice(&crc32(&body).to_be_bytes());
    };
    let mut ihdr = Vec::new();
    ihdr.extend_from_slice(&w.to_be_bytes());
    ihdr.extend_from_slice(&h.to_be_bytes());
    ihdr.extend_from_slice(&[8, 2, 0, 0, 0]);
    chunk(b"IHDR", &ihdr);
    chunk(b"IDAT", &z);
    chunk(b"IEND", &[]);
    out
}

fn main() {
    let args: Vec<String> = std::env::args().collect();
    let scenes = Scene::paper_scenes().unwrap();
    let scene = match args.get(1).map(String::as_str) {
        None | Some("1") => scenes[0].clone(),
        Some("2") => scenes[1].clone(),
        Some("3") => scenes[2].clone(),
        Some(path) => Scene::load(std::path::Path::new(path)).unwrap(),
    };
    let time: f64 = args.get(2).map_or(0.0, |t| t.parse().unwrap());
    let out = std::path::PathBuf::from(args.get(3).map_or("target/snapshot", String::as_str));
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
        std::fs::write(
            out.join(format!("cam{}_depth.png", i + 1)),
            png(w, h, &depth_rgb),
        )
        .unwrap();
        std::fs::write(
            out.join(format!("cam{}_labels.png", i + 1)),
            png(w, h, &label_rgb),
        )
        .unwrap();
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
