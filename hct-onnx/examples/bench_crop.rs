//! Milliseconds per crop of the ONNX keypoint networks on this CPU (one intra-op thread), and
//! the overhead of hct's ort path against Python's onnxruntime on the same model and the same
//! input tensor (target ≤ 5 %). Runs the Python side itself through the setup's venv.
//!
//! ```text
//! bash scripts/setup_models.sh
//! cargo run --release -p hct-onnx --example bench_crop -- [RUNS]
//! ```
//!
//! The machine is shared and noisy: the two runtimes are timed alternately in rounds and the
//! table gives medians; compare the ratio, not the absolute numbers.
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic, missing_docs)]

use std::time::Instant;

use hct_onnx::{
    default_models_dir, load_png, shipped_description, ModelDescription, OnnxHeatmapModel, Runtime,
};

fn median(mut v: Vec<f64>) -> f64 {
    v.sort_by(f64::total_cmp);
    v[v.len() / 2]
}

/// Milliseconds per crop: hct's ort against Python's onnxruntime.
#[derive(Debug, clap::Parser)]
struct Cli {
    /// Runs per round.
    #[arg(default_value_t = 50)]
    runs: usize,
}

fn main() {
    let runs = <Cli as clap::Parser>::parse().runs;
    let dir = default_models_dir();
    let rt = Runtime::load(None).unwrap();
    let img = load_png(&dir.join("astronaut.png")).unwrap();
    let py = std::env::var("HCT_PY_VENV").map_or_else(
        |_| {
            std::path::PathBuf::from(concat!(
                env!("CARGO_MANIFEST_DIR"),
                "/../target/hct-py/bin/python"
            ))
        },
        |v| std::path::PathBuf::from(v).join("bin/python"),
    );
    let script = concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../scripts/ort_python_bench.py"
    );
    println!("| model | crop → heatmaps, hct (ms) | session.run, hct ort (ms) | session.run, Python onnxruntime (ms) | hct / Python |");
    println!("|---|---|---|---|---|");
    for name in ["blazepose_full", "hrnet_w32_shaped"] {
        let desc = ModelDescription::load(&shipped_description(name), &dir).unwrap();
        let (input_name, w, h, nchw) = (
            desc.input.name.clone(),
            desc.input.width,
            desc.input.height,
            desc.input.layout == hct_onnx::Layout::Nchw,
        );
        let model_path = desc.model.clone();
        let mut m = OnnxHeatmapModel::new(&rt, desc).unwrap();
        let crop = hct_onnx::CropBox {
            left: -0.5,
            top: -0.5,
            width: 512.0 * f64::from(w) / f64::from(h).max(f64::from(w)),
            height: 512.0,
        };
        for _ in 0..5 {
            m.run_crop(&img, crop).unwrap();
        }
        let raw = std::env::temp_dir().join(format!("hct_bench_{name}.f32"));
        let bytes: Vec<u8> = m
            .input_tensor()
            .iter()
            .flat_map(|v| v.to_le_bytes())
            .collect();
        std::fs::write(&raw, bytes).unwrap();
        let shape = if nchw {
            format!("1,3,{h},{w}")
        } else {
            format!("1,{h},{w},3")
        };
        let (mut full, mut run, mut python) = (Vec::new(), Vec::new(), Vec::new());
        for _round in 0..3 {
            for _ in 0..runs {
                let t = Instant::now();
                m.run_crop(&img, crop).unwrap();
                full.push(t.elapsed().as_secs_f64() * 1e3);
                let t = Instant::now();
                m.run_session().unwrap();
                run.push(t.elapsed().as_secs_f64() * 1e3);
            }
            let out = std::process::Command::new(&py)
                .args([
                    script,
                    model_path.to_str().unwrap(),
                    &input_name,
                    raw.to_str().unwrap(),
                    &shape,
                    &runs.to_string(),
                ])
                .output()
                .unwrap_or_else(|e| {
                    panic!(
                        "cannot run {}: {e} (run scripts/setup_models.sh)",
                        py.display()
                    )
                });
            assert!(
                out.status.success(),
                "{}",
                String::from_utf8_lossy(&out.stderr)
            );
            python.push(
                String::from_utf8_lossy(&out.stdout)
                    .trim()
                    .parse::<f64>()
                    .unwrap(),
            );
        }
        let (f, r, p) = (median(full), median(run), median(python));
        println!(
            "| {name} | {f:.3} | {r:.3} | {p:.3} | {:+.1} % |",
            100.0 * (r / p - 1.0)
        );
    }
}
