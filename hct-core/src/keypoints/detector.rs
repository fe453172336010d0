//! Frames and 2D keypoint detection (Algorithm 1, line 2): an RGB-D frame, the
//! [`KeypointDetector`] seam, and [`HeatmapDetector`], which decodes any [`HeatmapModel`]'s
//! heatmaps by Eq. 2–3.

use crate::keypoints::depth::DepthImage;
use crate::keypoints::heatmap::{
    decode_heatmaps, CropTransform, DecodeSettings, Detections2D, Heatmaps,
};
use hct_geom::camera::Camera;
use hct_geom::error::{HctError, Result};

/// An 8-bit RGB image, row-major, 3 bytes a pixel.
#[derive(Debug, Clone, PartialEq)]
pub struct ColorImage {
    width: u32,
    height: u32,
    data: Vec<u8>,
}

impl ColorImage {
    /// Wraps `data` (length `3 · width · height`). Errors on an empty or mis-sized image.
    pub fn new(width: u32, height: u32, data: Vec<u8>) -> Result<Self> {
        if width == 0 || height == 0 {
            return Err(HctError::Empty {
                what: "colour image",
            });
        }
        let expected = 3 * width as usize * height as usize;
        if data.len() != expected {
            return Err(HctError::DimensionMismatch {
                what: "colour image buffer",
                expected,
                got: data.len(),
            });
        }
        Ok(ColorImage {
            width,
            height,
            data,
        })
    }

    /// Width in pixels.
    pub fn width(&self) -> u32 {
        self.width
    }

    /// Height in pixels.
    pub fn height(&self) -> u32 {
        self.height
    }

    /// The RGB bytes.
    pub fn data(&self) -> &[u8] {
        &self.data
    }
}

/// What one RGB-D camera delivers for one frame, with the camera's pose at capture time.
#[derive(Debug, Clone, PartialEq)]
pub struct RgbdFrame {
    /// The camera, posed where it was when the frame was captured.
    pub camera: Camera,
    /// The colour image, if rendered (a simulated detector may not need one).
    pub color: Option<ColorImage>,
    /// The depth image aligned to the colour image, metres.
    pub depth: DepthImage,
    /// Capture time, seconds.
    pub timestamp: f64,
}

/// Finds the 17 COCO keypoints in one camera's frame.
pub trait KeypointDetector {
    /// 2D detections for `frame`, seen by camera number `camera`.
    fn detect(&mut self, camera: usize, frame: &RgbdFrame) -> Result<Detections2D>;
}

/// A network that turns a frame into COCO-17 heatmaps of a crop, with the crop's transform
/// from heatmap coordinates to image pixels.
pub trait HeatmapModel {
    /// Heatmaps for `frame` from camera number `camera`.
    fn infer(&mut self, camera: usize, frame: &RgbdFrame) -> Result<(Heatmaps, CropTransform)>;
}

/// A [`KeypointDetector`] that decodes a [`HeatmapModel`]'s heatmaps (Eq. 2–3).
#[derive(Debug, Clone)]
pub struct HeatmapDetector<M> {
    /// The network.
    pub model: M,
    /// Decoding settings.
    pub decode: DecodeSettings,
}

impl<M: HeatmapModel> KeypointDetector for HeatmapDetector<M> {
    fn detect(&mut self, camera: usize, frame: &RgbdFrame) -> Result<Detections2D> {
        let (heatmaps, crop) = self.model.infer(camera, frame)?;
        decode_heatmaps(&heatmaps, &crop, &self.decode)
    }
}
