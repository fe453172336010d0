//! # hct-onnx — a real keypoint network behind hct-core's [`HeatmapModel`]
//!
//! Any ONNX heatmap network, described by a TOML file ([`ModelDescription`]: input size,
//! layout, normalisation, the heatmap output's name, layout and activation, and the
//! model's channel for each COCO-17 keypoint), run by ONNX Runtime through `ort`. The
//! runtime is a shared library loaded at run time ([`Runtime::load`]), so a missing or wrong
//! library is an `Err`, never a download and never a panic.
//!
//! The person crop: the previous frame's keypoints when the caller gives them
//! ([`OnnxHeatmapModel::set_previous`]), else the nearest depth foreground, else the whole
//! image; widened to the input's aspect ratio; the crop's affine map sends heatmap peaks back
//! to image pixels (Eq. 3–4 through [`CropTransform`]).

use std::path::{Path, PathBuf};

use serde::Deserialize;

use hct_core::body::Keypoint;
use hct_core::heatmap::{CropTransform, Detections2D, Heatmaps};
use hct_core::pipeline::{ColorImage, HeatmapModel, RgbdFrame};
use hct_core::HctError;

/// What can go wrong loading a runtime, a description or a model.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum OnnxError {
    /// The ONNX Runtime shared library is missing or not a usable ONNX Runtime.
    #[error("ONNX Runtime library `{path}`: {reason}")]
    Library {
        /// The path tried.
        path: String,
        /// Why it failed.
        reason: String,
    },
    /// A description or model file cannot be read or parsed.
    #[error("`{path}`: {reason}")]
    File {
        /// The path.
        path: String,
        /// Why.
        reason: String,
    },
    /// The model's tensors do not match its description.
    #[error("model `{model}`: {reason}")]
    Shape {
        /// The model's name.
        model: String,
        /// What disagrees.
        reason: String,
    },
    /// ONNX Runtime failed.
    #[error("ONNX Runtime: {0}")]
    Ort(String),
}

/// Result alias of hct-onnx.
pub type Result<T, E = OnnxError> = std::result::Result<T, E>;

/// Tensor layout.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Layout {
    /// Batch, channels, height, width.
    Nchw,
    /// Batch, height, width, channels.
    Nhwc,
}

/// Channel order of the input.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Channels {
    /// Red, green, blue.
    Rgb,
    /// Blue, green, red.
    Bgr,
}

/// The model's input.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct InputSpec {
    /// Tensor name.
    pub name: String,
    /// Width, pixels.
    pub width: u32,
    /// Height, pixels.
    pub height: u32,
    /// Layout.
    pub layout: Layout,
    /// Channel order.
    pub channels: Channels,
    /// `value = (byte · scale − mean[c]) / std[c]`.
    pub scale: f32,
    /// Per channel mean.
    pub mean: [f32; 3],
    /// Per channel standard deviation.
    pub std: [f32; 3],
}

/// The least per-channel standard deviation a model description may give (normalised
/// inputs of a trained network have std of order 0.1–100).
pub const MIN_INPUT_STD: f32 = 1e-6;

/// The longest input side a model description may give, pixels.
pub const MAX_INPUT_SIDE: u32 = 8192;

/// What is applied to the heatmap values to make them confidences.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Activation {
    /// Used as they are (HRNet's heatmaps are in [0, 1] by training).
    None,
    /// Logistic function (logits, as BlazePose's).
    Sigmoid,
}

/// The heatmap output.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct HeatmapSpec {
    /// Tensor name.
    pub name: String,
    /// Layout.
    pub layout: Layout,
    /// Activation.
    pub activation: Activation,
}

/// A model description file.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ModelDescription {
    /// Name.
    pub name: String,
    /// The `.onnx` file, relative to the models folder given to [`ModelDescription::load`].
    pub model: PathBuf,
    /// Input.
    pub input: InputSpec,
    /// Heatmap output.
    pub heatmap: HeatmapSpec,
    /// The model's heatmap channel for each COCO-17 keypoint.
    pub keypoints: [usize; Keypoint::COUNT],
}

/// Where hct looks for models and the runtime: `HCT_MODELS_DIR`, else `target/models` of
/// this workspace (what `scripts/setup_models.sh` fills).
pub fn default_models_dir() -> PathBuf {
    std::env::var_os("HCT_MODELS_DIR").map_or_else(
        || PathBuf::from(concat!(env!("CARGO_MANIFEST_DIR"), "/../target/models")),
        PathBuf::from,
    )
}

/// The descriptions shipped with hct (`hct-onnx/models/`).
pub fn shipped_description(name: &str) -> PathBuf {
    PathBuf::from(concat!(env!("CARGO_MANIFEST_DIR"), "/models")).join(format!("{name}.toml"))
}

impl ModelDescription {
    /// Reads a description; its `model` path is resolved against `models_dir`. Errors on
    /// an unreadable file, unknown keys, zero sizes or sides above [`MAX_INPUT_SIDE`], a
    /// non-finite mean, or a std below [`MIN_INPUT_STD`].
    pub fn load(path: &Path, models_dir: &Path) -> Result<ModelDescription> {
        let text = std::fs::read_to_string(path).map_err(|e| OnnxError::File {
            path: path.display().to_string(),
            reason: e.to_string(),
        })?;
        Self::from_toml_str(&text, &path.display().to_string(), models_dir)
    }

    /// Parses and checks a description's text as [`ModelDescription::load`] does; `origin`
    /// names it in errors (a path, or `"<memory>"`).
    pub fn from_toml_str(text: &str, origin: &str, models_dir: &Path) -> Result<ModelDescription> {
        let file = |reason: String| OnnxError::File {
            path: origin.to_string(),
            reason,
        };
        let mut d: ModelDescription = toml::from_str(text).map_err(|e| file(e.to_string()))?;
        if d.input.width == 0 || d.input.height == 0 {
            return Err(file("input width and height must be > 0".into()));
        }
        if !(d.input.scale.is_finite() && d.input.std.iter().all(|s| s.is_finite() && *s > 0.0)) {
            return Err(file("input scale must be finite and std > 0".into()));
        }
        // A NaN mean or a std of 1e-45 (subnormal: its reciprocal is infinite) loaded and
        // gave NaN heatmaps (issue 19, W8).
        if !d.input.mean.iter().all(|m| m.is_finite()) {
            return Err(file(format!(
                "input mean {:?} must be finite",
                d.input.mean
            )));
        }
        if d.input.std.iter().any(|s| *s < MIN_INPUT_STD) {
            return Err(file(format!(
                "input std {:?} must be at least {MIN_INPUT_STD}",
                d.input.std
            )));
        }
        if d.input.width > MAX_INPUT_SIDE || d.input.height > MAX_INPUT_SIDE {
            return Err(file(format!(
                "input width and height must be at most {MAX_INPUT_SIDE}"
            )));
        }
        if d.model.is_relative() {
            d.model = models_dir.join(&d.model);
        }
        Ok(d)
    }
}

/// A loaded ONNX Runtime.
pub struct Runtime {
    env: ort::environment::Environment,
    path: PathBuf,
}

impl std::fmt::Debug for Runtime {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Runtime").field("path", &self.path).finish()
    }
}

impl Runtime {
    /// The library path hct uses: `lib`, else `HCT_ORT_LIB`, else `ORT_DYLIB_PATH`, else
    /// `libonnxruntime.so.1.31.1` in [`default_models_dir`].
    pub fn library_path(lib: Option<&Path>) -> PathBuf {
        lib.map(Path::to_path_buf)
            .or_else(|| std::env::var_os("HCT_ORT_LIB").map(PathBuf::from))
            .or_else(|| std::env::var_os("ORT_DYLIB_PATH").map(PathBuf::from))
            .unwrap_or_else(|| default_models_dir().join("libonnxruntime.so.1.31.1"))
    }

    /// Loads ONNX Runtime from `lib` (see [`Runtime::library_path`]). Errors when the file
    /// is missing or is not an ONNX Runtime of a compatible version. ONNX Runtime allows one
    /// environment per process: later calls with the same library share it, a different
    /// library is an error.
    pub fn load(lib: Option<&Path>) -> Result<Runtime> {
        use std::sync::Mutex;
        static LOADED: Mutex<Option<(PathBuf, ort::environment::Environment)>> = Mutex::new(None);
        let path = Self::library_path(lib);
        let bad = |reason: String| OnnxError::Library {
            path: path.display().to_string(),
            reason,
        };
        if !path.is_file() {
            return Err(bad(
                "not found (run scripts/setup_models.sh, or set HCT_ORT_LIB to your libonnxruntime.so)"
                    .into(),
            ));
        }
        let canonical = path.canonicalize().map_err(|e| bad(e.to_string()))?;
        let mut loaded = LOADED
            .lock()
            .unwrap_or_else(std::sync::PoisonError::into_inner);
        if let Some((p, env)) = loaded.as_ref() {
            return if *p == canonical {
                Ok(Runtime {
                    env: env.clone(),
                    path,
                })
            } else {
                Err(bad(format!(
                    "this process already runs the ONNX Runtime at {}",
                    p.display()
                )))
            };
        }
        let builder = ort::init_from(&canonical).map_err(|e| bad(e.to_string()))?;
        let env = builder
            .with_name("hct")
            .build()
            .map_err(|e| bad(e.to_string()))?;
        *loaded = Some((canonical, env.clone()));
        Ok(Runtime { env, path })
    }

    /// The library this runtime came from.
    pub fn path(&self) -> &Path {
        &self.path
    }
}

fn ort_err(e: impl std::fmt::Display) -> OnnxError {
    OnnxError::Ort(e.to_string())
}

/// How the person crop is found when there are no previous keypoints.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Region {
    /// The whole image.
    FullImage,
    /// The nearest depth foreground: pixels within `band` metres of the 5th-percentile
    /// depth; the whole image when the depth has no data.
    DepthForeground {
        /// Depth band, metres.
        band: f64,
    },
}

/// A crop of an image: its left and top edges and its size, pixels. Coordinates are those
/// of [`CropTransform`]: pixel `(u, v)`'s centre lies at `(u, v)`, so its edges at
/// `u ± 0.5`, and the whole of a `W × H` image is the box `(-0.5, -0.5, W, H)`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CropBox {
    /// Left edge.
    pub left: f64,
    /// Top edge.
    pub top: f64,
    /// Width.
    pub width: f64,
    /// Height.
    pub height: f64,
}

impl CropBox {
    /// The whole of a `width × height` image.
    pub fn whole(width: u32, height: u32) -> Self {
        CropBox {
            left: -0.5,
            top: -0.5,
            width: f64::from(width),
            height: f64::from(height),
        }
    }

    /// The map from a `heat_width × heat_height` heatmap's cells over this box to image
    /// pixels ([`CropTransform::from_box`]).
    pub fn transform(
        &self,
        heat_width: usize,
        heat_height: usize,
    ) -> hct_core::Result<CropTransform> {
        CropTransform::from_box(
            self.left,
            self.top,
            self.width,
            self.height,
            heat_width,
            heat_height,
        )
    }
}

/// The least box holding a set of pixel centres: corners `(x0, y0)` and `(x1, y1)`, both
/// included.
#[derive(Debug, Clone, Copy, PartialEq)]
struct Bounds {
    x0: f64,
    y0: f64,
    x1: f64,
    y1: f64,
}

impl Bounds {
    /// `bounds` grown to hold `(x, y)` (the point alone when there are none yet).
    fn grow(bounds: Option<Bounds>, x: f64, y: f64) -> Option<Bounds> {
        Some(match bounds {
            None => Bounds {
                x0: x,
                y0: y,
                x1: x,
                y1: y,
            },
            Some(b) => Bounds {
                x0: b.x0.min(x),
                y0: b.y0.min(y),
                x1: b.x1.max(x),
                y1: b.y1.max(y),
            },
        })
    }
}

/// Fills the network's input tensor `out` (laid out and normalised as `spec` says) from
/// `img` over `crop`: each input pixel's centre samples the centre of the crop region it
/// covers, bilinearly (outside the image: 0).
fn fill_tensor(spec: &InputSpec, img: &ColorImage, crop: CropBox, out: &mut [f32]) {
    let (iw, ih) = (spec.width as usize, spec.height as usize);
    let (w, h) = (img.width() as usize, img.height() as usize);
    let data = img.data();
    let order: [usize; 3] = match spec.channels {
        Channels::Rgb => [0, 1, 2],
        Channels::Bgr => [2, 1, 0],
    };
    for y in 0..ih {
        let v = crop.top + (y as f64 + 0.5) * crop.height / ih as f64;
        for x in 0..iw {
            let u = crop.left + (x as f64 + 0.5) * crop.width / iw as f64;
            let mut px = [0f32; 3];
            if u > -1.0 && v > -1.0 && u < w as f64 && v < h as f64 {
                let (u0, v0) = (u.floor(), v.floor());
                let (fu, fv) = ((u - u0) as f32, (v - v0) as f32);
                for (dy, wy) in [(0i64, 1.0 - fv), (1, fv)] {
                    for (dx, wx) in [(0i64, 1.0 - fu), (1, fu)] {
                        let (xx, yy) = (u0 as i64 + dx, v0 as i64 + dy);
                        if xx >= 0 && yy >= 0 && (xx as usize) < w && (yy as usize) < h {
                            let o = 3 * (yy as usize * w + xx as usize);
                            for c in 0..3 {
                                px[c] += wx * wy * f32::from(data[o + c]);
                            }
                        }
                    }
                }
            }
            for (k, &c) in order.iter().enumerate() {
                let val = (px[c] * spec.scale - spec.mean[k]) / spec.std[k];
                let idx = match spec.layout {
                    Layout::Nchw => k * ih * iw + y * iw + x,
                    Layout::Nhwc => (y * iw + x) * 3 + k,
                };
                out[idx] = val;
            }
        }
    }
}

/// An ONNX heatmap network as a [`HeatmapModel`].
pub struct OnnxHeatmapModel {
    session: ort::session::Session,
    desc: ModelDescription,
    heat: (usize, usize, usize),
    /// Fallback crop source.
    pub region: Region,
    /// Crop margin around the person box (1.25: a quarter more on each axis).
    pub margin: f64,
    previous: Vec<Option<Detections2D>>,
    input: Vec<f32>,
}

impl std::fmt::Debug for OnnxHeatmapModel {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("OnnxHeatmapModel")
            .field("model", &self.desc.name)
            .finish()
    }
}

fn dims(outlet: &ort::value::Outlet) -> Option<Vec<i64>> {
    outlet
        .dtype()
        .tensor_shape()
        .map(|s| s.iter().copied().collect())
}

impl OnnxHeatmapModel {
    /// Loads `desc`'s model into `runtime` (one intra-op thread: the pipeline runs one
    /// crop per camera). Errors on a missing file or tensors that disagree with `desc`.
    pub fn new(runtime: &Runtime, desc: ModelDescription) -> Result<Self> {
        if !desc.model.is_file() {
            return Err(OnnxError::File {
                path: desc.model.display().to_string(),
                reason: "model file not found (run scripts/setup_models.sh)".into(),
            });
        }
        let session = ort::session::Session::builder(&runtime.env)
            .map_err(ort_err)?
            .with_intra_threads(1)
            .map_err(ort_err)?
            .commit_from_file(&desc.model)
            .map_err(ort_err)?;
        let shape_err = |reason: String| OnnxError::Shape {
            model: desc.name.clone(),
            reason,
        };
        let input = session
            .inputs()
            .iter()
            .find(|o| o.name() == desc.input.name)
            .ok_or_else(|| {
                shape_err(format!(
                    "no input `{}` (inputs: {})",
                    desc.input.name,
                    session
                        .inputs()
                        .iter()
                        .map(|o| o.name())
                        .collect::<Vec<_>>()
                        .join(", ")
                ))
            })?;
        let (w, h) = (i64::from(desc.input.width), i64::from(desc.input.height));
        let want = match desc.input.layout {
            Layout::Nchw => [1, 3, h, w],
            Layout::Nhwc => [1, h, w, 3],
        };
        let got = dims(input).unwrap_or_default();
        let matches = got.len() == 4 && got.iter().zip(&want).all(|(g, w)| *g < 0 || g == w);
        if !matches {
            return Err(shape_err(format!(
                "input `{}` is {got:?}, the description says {want:?}",
                desc.input.name
            )));
        }
        let out = session
            .outputs()
            .iter()
            .find(|o| o.name() == desc.heatmap.name)
            .ok_or_else(|| shape_err(format!("no output `{}`", desc.heatmap.name)))?;
        let od = dims(out).unwrap_or_default();
        if od.len() != 4 || od.iter().skip(1).any(|d| *d <= 0) {
            return Err(shape_err(format!(
                "heatmap output `{}` is {od:?}, not a fixed 4-D tensor",
                desc.heatmap.name
            )));
        }
        let heat = match desc.heatmap.layout {
            Layout::Nchw => (od[1] as usize, od[2] as usize, od[3] as usize),
            Layout::Nhwc => (od[3] as usize, od[1] as usize, od[2] as usize),
        };
        if let Some(k) = desc.keypoints.iter().find(|k| **k >= heat.0) {
            return Err(shape_err(format!(
                "keypoint channel {k} but the heatmap has {} channels",
                heat.0
            )));
        }
        let n = (desc.input.width * desc.input.height * 3) as usize;
        Ok(OnnxHeatmapModel {
            session,
            desc,
            heat,
            region: Region::DepthForeground { band: 1.0 },
            margin: 1.25,
            previous: Vec::new(),
            input: vec![0.0; n],
        })
    }

    /// The description.
    pub fn description(&self) -> &ModelDescription {
        &self.desc
    }

    /// Heatmap channels, height, width of the model's output.
    pub fn heatmap_shape(&self) -> (usize, usize, usize) {
        self.heat
    }

    /// The previous frame's detections for `camera`: the next crop is their box.
    pub fn set_previous(&mut self, camera: usize, detections: Option<Detections2D>) {
        if self.previous.len() <= camera {
            self.previous.resize(camera + 1, None);
        }
        self.previous[camera] = detections;
    }

    /// The crop for this frame: around the previous frame's confident keypoints, else the
    /// nearest foreground in depth, else the whole `w × h` image; widened by the margin and
    /// to the network's aspect.
    fn crop(&self, camera: usize, frame: &RgbdFrame, w: f64, h: f64) -> CropBox {
        let mut bbox: Option<Bounds> = None;
        if let Some(Some(prev)) = self.previous.get(camera) {
            for p in prev.points() {
                if p.confidence > 0.3 && p.pixel.x.is_finite() && p.pixel.y.is_finite() {
                    bbox = Bounds::grow(bbox, p.pixel.x, p.pixel.y);
                }
            }
        }
        if bbox.is_none() {
            if let Region::DepthForeground { band } = self.region {
                let d = frame.depth.data();
                let mut valid: Vec<f32> = d
                    .iter()
                    .copied()
                    .filter(|v| *v > 0.0 && v.is_finite())
                    .collect();
                if valid.len() > 100 {
                    let k = valid.len() / 20;
                    let (_, near, _) = valid.select_nth_unstable_by(k, f32::total_cmp);
                    let near = *near as f64;
                    let width = frame.depth.width() as usize;
                    for (i, v) in d.iter().enumerate() {
                        let v = *v as f64;
                        if v > 0.0 && v <= near + band {
                            bbox = Bounds::grow(bbox, (i % width) as f64, (i / width) as f64);
                        }
                    }
                }
            }
        }
        let Bounds { x0, y0, x1, y1 } = bbox.unwrap_or(Bounds {
            x0: 0.0,
            y0: 0.0,
            x1: w - 1.0,
            y1: h - 1.0,
        });
        let (cx, cy) = (0.5 * (x0 + x1), 0.5 * (y0 + y1));
        let mut bw = ((x1 - x0) * self.margin).max(16.0);
        let mut bh = ((y1 - y0) * self.margin).max(16.0);
        let aspect = f64::from(self.desc.input.width) / f64::from(self.desc.input.height);
        if bw / bh > aspect {
            bh = bw / aspect;
        } else {
            bw = bh * aspect;
        }
        CropBox {
            left: cx - 0.5 * bw,
            top: cy - 0.5 * bh,
            width: bw,
            height: bh,
        }
    }

    /// Runs the network on the crop and returns the COCO-17 heatmaps (activation applied).
    pub fn run_crop(&mut self, img: &ColorImage, crop: CropBox) -> Result<Heatmaps> {
        fill_tensor(&self.desc.input, img, crop, &mut self.input);
        self.run_input()
    }

    /// The input tensor as last filled (row-major in the description's layout).
    pub fn input_tensor(&self) -> &[f32] {
        &self.input
    }

    /// Runs the session on the input tensor as it is and hands the heatmap output's values
    /// to `f`.
    fn with_heatmap<R>(
        &mut self,
        f: impl FnOnce(&ModelDescription, (usize, usize, usize), &[f32]) -> R,
    ) -> Result<R> {
        let spec = &self.desc.input;
        let shape: Vec<i64> = match spec.layout {
            Layout::Nchw => vec![1, 3, i64::from(spec.height), i64::from(spec.width)],
            Layout::Nhwc => vec![1, i64::from(spec.height), i64::from(spec.width), 3],
        };
        let tensor = ort::value::TensorRef::from_array_view((shape, self.input.as_slice()))
            .map_err(ort_err)?;
        let outputs = self
            .session
            .run(ort::inputs![spec.name.as_str() => tensor])
            .map_err(ort_err)?;
        let value = outputs
            .get(&self.desc.heatmap.name)
            .ok_or_else(|| OnnxError::Ort(format!("no output `{}`", self.desc.heatmap.name)))?;
        let (_, raw) = value.try_extract_tensor::<f32>().map_err(ort_err)?;
        Ok(f(&self.desc, self.heat, raw))
    }

    /// Only `Session::run` on the input tensor as it is, returning the heatmap output's
    /// length (benchmarks compare this with Python's `InferenceSession.run`).
    pub fn run_session(&mut self) -> Result<usize> {
        self.with_heatmap(|_, _, raw| raw.len())
    }

    /// Runs the network on the input tensor as it is (what [`OnnxHeatmapModel::run_crop`]
    /// does after filling it; separate so benchmarks can time the runtime alone).
    pub fn run_input(&mut self) -> Result<Heatmaps> {
        self.with_heatmap(to_heatmaps)?
    }
}

/// The COCO-17 channels of a raw heatmap output of shape `heat` (channels, height, width),
/// activation applied.
fn to_heatmaps(
    desc: &ModelDescription,
    heat: (usize, usize, usize),
    raw: &[f32],
) -> Result<Heatmaps> {
    let (c, hh, ww) = heat;
    if raw.len() != c * hh * ww {
        return Err(OnnxError::Shape {
            model: desc.name.clone(),
            reason: format!("heatmap has {} values, expected {}", raw.len(), c * hh * ww),
        });
    }
    let act = desc.heatmap.activation;
    let mut out = vec![0f32; Keypoint::COUNT * hh * ww];
    for (k, &ch) in desc.keypoints.iter().enumerate() {
        for y in 0..hh {
            for x in 0..ww {
                let v = match desc.heatmap.layout {
                    Layout::Nchw => raw[ch * hh * ww + y * ww + x],
                    Layout::Nhwc => raw[(y * ww + x) * c + ch],
                };
                out[k * hh * ww + y * ww + x] = match act {
                    Activation::None => v,
                    Activation::Sigmoid => 1.0 / (1.0 + (-v).exp()),
                };
            }
        }
    }
    Heatmaps::new(Keypoint::COUNT, hh, ww, out).map_err(|e| OnnxError::Ort(e.to_string()))
}

impl HeatmapModel for OnnxHeatmapModel {
    fn infer(
        &mut self,
        camera: usize,
        frame: &RgbdFrame,
    ) -> hct_core::Result<(Heatmaps, CropTransform)> {
        let img = frame.color.as_ref().ok_or(HctError::Empty {
            what: "colour image (an ONNX keypoint network needs one)",
        })?;
        let (w, h) = (f64::from(img.width()), f64::from(img.height()));
        let crop = self.crop(camera, frame, w, h);
        let heat = self.run_crop(img, crop).map_err(|e| HctError::Backend {
            what: "ONNX keypoint network",
            reason: e.to_string(),
        })?;
        let (_, hh, ww) = self.heat;
        let transform = crop.transform(ww, hh)?;
        Ok((heat, transform))
    }
}

/// The longest side of a PNG frame [`decode_png`] accepts, pixels.
pub const MAX_PNG_SIDE: u32 = 8192;

/// Decodes a PNG file (8-bit RGB or RGBA, or grey) into a [`ColorImage`].
pub fn load_png(path: &Path) -> Result<ColorImage> {
    let bytes = std::fs::read(path).map_err(|e| OnnxError::File {
        path: path.display().to_string(),
        reason: e.to_string(),
    })?;
    decode_png(&bytes, &path.display().to_string())
}

/// Decodes PNG bytes as [`load_png`] does (`origin` names them in errors). Errors on a side
/// above [`MAX_PNG_SIDE`] before anything is allocated for the pixels.
pub fn decode_png(bytes: &[u8], origin: &str) -> Result<ColorImage> {
    let file_err = |reason: String| OnnxError::File {
        path: origin.to_string(),
        reason,
    };
    let mut decoder = png::Decoder::new(std::io::Cursor::new(bytes));
    decoder.set_transformations(png::Transformations::EXPAND | png::Transformations::STRIP_16);
    let mut reader = decoder.read_info().map_err(|e| file_err(e.to_string()))?;
    // A header may claim any size: the fuzz target's rebuilt PNG of 2³¹ × 3072 pixels asked
    // for 6.6 TB here (the decoder's limits bound its chunks, not this buffer).
    let (w, h) = (reader.info().width, reader.info().height);
    if w > MAX_PNG_SIDE || h > MAX_PNG_SIDE {
        return Err(file_err(format!(
            "a {w}×{h} image: sides must be at most {MAX_PNG_SIDE} px"
        )));
    }
    let mut buf = vec![0; reader.output_buffer_size().unwrap_or(0)];
    let info = reader
        .next_frame(&mut buf)
        .map_err(|e| file_err(e.to_string()))?;
    let px = info.width as usize * info.height as usize;
    let need = px
        * match info.color_type {
            png::ColorType::Rgb => 3,
            png::ColorType::Rgba => 4,
            png::ColorType::GrayscaleAlpha => 2,
            _ => 1,
        };
    if buf.len() < need {
        return Err(file_err(format!(
            "decoded {} bytes for a {}×{} image that needs {need}",
            buf.len(),
            info.width,
            info.height
        )));
    }
    let rgb: Vec<u8> = match info.color_type {
        png::ColorType::Rgb => buf[..3 * px].to_vec(),
        png::ColorType::Rgba => buf[..4 * px]
            .chunks(4)
            .flat_map(|c| [c[0], c[1], c[2]])
            .collect(),
        png::ColorType::Grayscale => buf[..px].iter().flat_map(|g| [*g, *g, *g]).collect(),
        png::ColorType::GrayscaleAlpha => buf[..2 * px]
            .chunks(2)
            .flat_map(|c| [c[0], c[0], c[0]])
            .collect(),
        other => return Err(file_err(format!("unsupported PNG colour type {other:?}"))),
    };
    ColorImage::new(info.width, info.height, rgb).map_err(|e| file_err(e.to_string()))
}

#[cfg(test)]
mod crop_tests {
    use super::*;

    fn spec(width: u32, height: u32, layout: Layout) -> InputSpec {
        InputSpec {
            name: "input".into(),
            width,
            height,
            layout,
            channels: Channels::Rgb,
            scale: 1.0,
            mean: [0.0; 3],
            std: [1.0; 3],
        }
    }

    /// The whole image at the network's own size is the image itself, pixel for pixel (no
    /// half-pixel shift between the tensor and the heatmap's map back to the image); the
    /// right half at the same size is every pixel of it twice, and its map back puts the
    /// heatmap cells where the tensor sampled.
    #[test]
    fn a_crop_samples_where_its_transform_maps_back() {
        let (w, h) = (8u32, 6u32);
        let img = ColorImage::new(w, h, (0..w * h * 3).map(|i| (i % 251) as u8).collect()).unwrap();
        let pixel =
            |u: usize, v: usize, c: usize| f32::from(img.data()[3 * (v * w as usize + u) + c]);
        for layout in [Layout::Nchw, Layout::Nhwc] {
            let s = spec(w, h, layout);
            let mut out = vec![0f32; (w * h * 3) as usize];
            fill_tensor(&s, &img, CropBox::whole(w, h), &mut out);
            for v in 0..h as usize {
                for u in 0..w as usize {
                    for c in 0..3 {
                        let idx = match layout {
                            Layout::Nchw => c * (w * h) as usize + v * w as usize + u,
                            Layout::Nhwc => (v * w as usize + u) * 3 + c,
                        };
                        assert_eq!(out[idx], pixel(u, v, c), "{layout:?} ({u}, {v}) {c}");
                    }
                }
            }
            let t = CropBox::whole(w, h)
                .transform(w as usize, h as usize)
                .unwrap();
            let p = t.apply(&nalgebra::Point2::new(3.0, 2.0));
            assert!(
                (p.x - 3.0).abs() < 1e-12 && (p.y - 2.0).abs() < 1e-12,
                "{p}"
            );
        }
        // The right half, each image pixel two input pixels wide: input pixel x samples
        // u = 3.75 + x / 2, so pixels 2k + 1 and 2k + 2 sample a quarter pixel either side of
        // the edge between image pixels 4 + k and 5 + k, and average to their mean.
        let half = CropBox {
            left: 3.5,
            top: -0.5,
            width: 4.0,
            height: 6.0,
        };
        let s = spec(8, 6, Layout::Nhwc);
        let mut out = vec![0f32; 8 * 6 * 3];
        fill_tensor(&s, &img, half, &mut out);
        let at = |x: usize, v: usize| out[(v * 8 + x) * 3];
        for v in 0..6 {
            for k in 0..3 {
                let mean = 0.5 * (at(2 * k + 1, v) + at(2 * k + 2, v));
                let centre = 0.5 * (pixel(4 + k, v, 0) + pixel(5 + k, v, 0));
                assert!(
                    (mean - centre).abs() < 1e-3,
                    "({k}, {v}): {mean} vs {centre}"
                );
            }
        }
        let t = half.transform(8, 6).unwrap();
        let p = t.apply(&nalgebra::Point2::new(0.0, 0.0));
        assert!((p.x - 3.75).abs() < 1e-12, "{p}");
    }
}
