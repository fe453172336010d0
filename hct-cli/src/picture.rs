//! What the report shows of one trial (issue 14): the errors frame by frame, and pictures —
//! one camera's depth image with the estimated body's outlines and the true skeleton drawn
//! over it, at the frame of the worst error and at a typical one — so a reader sees what
//! goes wrong, not only how much.
//!
//! [`Picker`] watches a trial and keeps two [`Snapshot`]s in bounded memory: the frame whose
//! median tree keypoint error is the largest so far, and one of eight candidates spread
//! evenly over the trial (the first frame with a tree error in each eighth), the one whose
//! error lies nearest the trial's median at the end.
//! [`render`] draws a snapshot; [`write_png`] saves it with the `png` crate.

use std::path::Path;

use hct_core::body::{BodyPose, Keypoint};
use hct_core::camera::Camera;
use hct_core::depth::DepthImage;
use nalgebra::{Point2, Point3, Vector3};

/// The most frames a [`Picker`]'s timeline records; later frames are not plotted (a
/// 300-frame trial is far below it; a soak run stays bounded).
pub const MAX_TIMELINE: usize = 1 << 14;

/// How many evenly spread frames are candidates for the typical picture.
const TYPICAL_CANDIDATES: usize = 8;

/// One frame's errors (`None` where the frame has nothing to measure).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FrameErrors {
    /// Time, seconds.
    pub time: f64,
    /// Median fused keypoint error, mm.
    pub fused_mm: Option<f64>,
    /// Median tree keypoint error over the recognised present keyparts, mm.
    pub tree_mm: Option<f64>,
    /// Median keypart axis error, degrees.
    pub axis_deg: Option<f64>,
    /// The separation error `d_est − d_true`, mm, where the true person is near the arm.
    pub separation_error_mm: Option<f64>,
}

/// One camera's view of one frame, with the estimate and the truth to draw over it.
#[derive(Debug, Clone, PartialEq)]
pub struct Snapshot {
    /// Time, seconds.
    pub time: f64,
    /// The frame's median tree keypoint error, mm.
    pub error_mm: f64,
    /// The camera at its actual pose (the one the depth was captured from).
    pub camera: Camera,
    /// Its depth image.
    pub depth: DepthImage,
    /// The estimated body (`None`: no estimate this frame).
    pub estimate: Option<BodyPose>,
    /// The true body.
    pub truth: BodyPose,
}

/// What a [`Picker`] kept of a trial.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct TrialViews {
    /// Every frame's errors, in order (at most [`MAX_TIMELINE`]).
    pub timeline: Vec<FrameErrors>,
    /// The frame of the largest median tree keypoint error.
    pub worst: Option<Snapshot>,
    /// A frame whose error lies near the trial's median.
    pub typical: Option<Snapshot>,
}

/// Keeps a trial's timeline and its worst and typical frames (see the module docs).
#[derive(Debug, Clone)]
pub struct Picker {
    every: usize,
    frame: usize,
    /// The frame index from which the next typical candidate is taken.
    next_candidate: usize,
    views: TrialViews,
    candidates: Vec<Snapshot>,
}

impl Picker {
    /// A picker for a trial of `frames` frames.
    pub fn new(frames: usize) -> Self {
        Picker {
            every: frames.div_ceil(TYPICAL_CANDIDATES).max(1),
            frame: 0,
            next_candidate: 0,
            views: TrialViews::default(),
            candidates: Vec::new(),
        }
    }

    /// Records one frame's errors; when the frame has a tree error and is a new worst or a
    /// typical candidate, calls `snapshot` (which copies the frame) and keeps what it gives.
    pub fn record(&mut self, errors: FrameErrors, snapshot: impl FnOnce(f64) -> Option<Snapshot>) {
        let index = self.frame;
        self.frame += 1;
        if self.views.timeline.len() < MAX_TIMELINE {
            self.views.timeline.push(errors);
        }
        let Some(e) = errors.tree_mm.filter(|e| e.is_finite()) else {
            return;
        };
        let worst = self.views.worst.as_ref().is_none_or(|w| e > w.error_mm);
        // One candidate per stretch of `every` frames: the first frame of the stretch
        // with a tree error.
        let candidate = index >= self.next_candidate && self.candidates.len() < TYPICAL_CANDIDATES;
        if !(worst || candidate) {
            return;
        }
        let Some(shot) = snapshot(e) else {
            return;
        };
        if candidate {
            self.candidates.push(shot.clone());
            self.next_candidate = (index / self.every + 1) * self.every;
        }
        if worst {
            self.views.worst = Some(shot);
        }
    }

    /// The timeline, the worst frame and the candidate nearest the median tree error.
    pub fn finish(mut self) -> TrialViews {
        let errors: Vec<f64> = self
            .views
            .timeline
            .iter()
            .filter_map(|f| f.tree_mm)
            .collect();
        if let Some(median) = crate::stats::quantile(&errors, 0.5) {
            self.views.typical = self.candidates.into_iter().min_by(|a, b| {
                (a.error_mm - median)
                    .abs()
                    .total_cmp(&(b.error_mm - median).abs())
            });
        }
        self.views
    }
}

/// An RGB image, row-major, 3 bytes per pixel.
#[derive(Debug, Clone, PartialEq)]
pub struct Rgb {
    /// Width, pixels.
    pub width: u32,
    /// Height, pixels.
    pub height: u32,
    /// `3 · width · height` bytes.
    pub data: Vec<u8>,
}

impl Rgb {
    fn put(&mut self, x: i64, y: i64, c: [u8; 3]) {
        if x < 0 || y < 0 || x >= i64::from(self.width) || y >= i64::from(self.height) {
            return;
        }
        let i = 3 * (y as usize * self.width as usize + x as usize);
        self.data[i..i + 3].copy_from_slice(&c);
    }

    /// The pixel at (`x`, `y`), if inside.
    pub fn pixel(&self, x: u32, y: u32) -> Option<[u8; 3]> {
        (x < self.width && y < self.height).then(|| {
            let i = 3 * (y as usize * self.width as usize + x as usize);
            [self.data[i], self.data[i + 1], self.data[i + 2]]
        })
    }

    /// A line two pixels wide from `a` to `b`.
    fn line(&mut self, a: Point2<f64>, b: Point2<f64>, c: [u8; 3]) {
        let steps = ((b - a).norm() * 2.0).ceil().clamp(1.0, 1e4) as usize;
        for i in 0..=steps {
            let p = a + (b - a) * (i as f64 / steps as f64);
            let (x, y) = (p.x.floor() as i64, p.y.floor() as i64);
            for (dx, dy) in [(0, 0), (1, 0), (0, 1), (1, 1)] {
                self.put(x + dx, y + dy, c);
            }
        }
    }
}

/// The estimate's keypart cylinders.
pub const ESTIMATE_COLOUR: [u8; 3] = [235, 50, 40];
/// The estimate's hands, feet, neck and girdles.
pub const ENVELOPE_COLOUR: [u8; 3] = [245, 160, 30];
/// The true skeleton.
pub const TRUTH_COLOUR: [u8; 3] = [40, 220, 70];

/// The COCO-17 skeleton's bones.
pub const SKELETON: [(Keypoint, Keypoint); 16] = [
    (Keypoint::Nose, Keypoint::LeftEye),
    (Keypoint::Nose, Keypoint::RightEye),
    (Keypoint::LeftEye, Keypoint::LeftEar),
    (Keypoint::RightEye, Keypoint::RightEar),
    (Keypoint::LeftShoulder, Keypoint::RightShoulder),
    (Keypoint::LeftShoulder, Keypoint::LeftElbow),
    (Keypoint::LeftElbow, Keypoint::LeftWrist),
    (Keypoint::RightShoulder, Keypoint::RightElbow),
    (Keypoint::RightElbow, Keypoint::RightWrist),
    (Keypoint::LeftShoulder, Keypoint::LeftHip),
    (Keypoint::RightShoulder, Keypoint::RightHip),
    (Keypoint::LeftHip, Keypoint::RightHip),
    (Keypoint::LeftHip, Keypoint::LeftKnee),
    (Keypoint::LeftKnee, Keypoint::LeftAnkle),
    (Keypoint::RightHip, Keypoint::RightKnee),
    (Keypoint::RightKnee, Keypoint::RightAnkle),
];

/// Draws `shot`: its depth as grey (near bright, 0.5–5 m; no measurement black), every
/// cylinder of the estimate's envelope as its two end circles and its two silhouette lines
/// (keyparts red, the rest orange), and the true skeleton in green with a dot per keypoint.
/// What lies behind the camera is not drawn.
pub fn render(shot: &Snapshot) -> Rgb {
    let (w, h) = (shot.depth.width(), shot.depth.height());
    let mut img = Rgb {
        width: w,
        height: h,
        data: vec![0; 3 * w as usize * h as usize],
    };
    for v in 0..h {
        for u in 0..w {
            if let Some(d) = shot.depth.get(u, v).filter(|d| d.is_finite() && *d > 0.0) {
                let g = (235.0 - 185.0 * ((f64::from(d) - 0.5) / 4.5).clamp(0.0, 1.0)) as u8;
                img.put(i64::from(u), i64::from(v), [g, g, g]);
            }
        }
    }
    let cam = &shot.camera;
    let seg = |img: &mut Rgb, a: &Point3<f64>, b: &Point3<f64>, c: [u8; 3]| {
        if let (Some(pa), Some(pb)) = (cam.project(a), cam.project(b)) {
            img.line(pa, pb, c);
        }
    };
    if let Some(est) = &shot.estimate {
        for (i, (cyl, _)) in est.envelope().enumerate() {
            let c = if i < est.cylinders.len() {
                ESTIMATE_COLOUR
            } else {
                ENVELOPE_COLOUR
            };
            let axis = cyl.axis.into_inner();
            let end = cyl.base + axis * cyl.length;
            let helper = if axis.x.abs() < 0.9 {
                Vector3::x()
            } else {
                Vector3::y()
            };
            let e1 = axis.cross(&helper).normalize();
            let e2 = axis.cross(&e1);
            let ring =
                |t: f64, centre: &Point3<f64>| centre + (e1 * t.cos() + e2 * t.sin()) * cyl.radius;
            for centre in [cyl.base, end] {
                for k in 0..24 {
                    let (t0, t1) = (
                        k as f64 * std::f64::consts::TAU / 24.0,
                        (k + 1) as f64 * std::f64::consts::TAU / 24.0,
                    );
                    seg(&mut img, &ring(t0, &centre), &ring(t1, &centre), c);
                }
            }
            let view = nalgebra::center(&cyl.base, &end) - cam.center();
            let side = axis.cross(&view);
            let side = if side.norm() > 1e-9 {
                side.normalize()
            } else {
                e1
            };
            for s in [-1.0, 1.0] {
                let off = side * (s * cyl.radius);
                seg(&mut img, &(cyl.base + off), &(end + off), c);
            }
        }
    }
    for (a, b) in SKELETON {
        seg(
            &mut img,
            &shot.truth.keypoint(a),
            &shot.truth.keypoint(b),
            TRUTH_COLOUR,
        );
    }
    for k in Keypoint::ALL {
        if let Some(p) = cam.project(&shot.truth.keypoint(k)) {
            let (x, y) = (p.x.round() as i64, p.y.round() as i64);
            for dx in -2..=2 {
                for dy in -2..=2 {
                    img.put(x + dx, y + dy, TRUTH_COLOUR);
                }
            }
        }
    }
    img
}

/// Writes `img` to `path` as an 8-bit RGB PNG.
pub fn write_png(path: &Path, img: &Rgb) -> std::io::Result<()> {
    use std::io::Write as _;
    let mut file = std::io::BufWriter::new(std::fs::File::create(path)?);
    {
        let mut encoder = png::Encoder::new(&mut file, img.width, img.height);
        encoder.set_color(png::ColorType::Rgb);
        encoder.set_depth(png::BitDepth::Eight);
        let mut writer = encoder.write_header().map_err(std::io::Error::other)?;
        writer
            .write_image_data(&img.data)
            .map_err(std::io::Error::other)?;
        writer.finish().map_err(std::io::Error::other)?;
    }
    // A failed flush (a full disk) is an error, not a truncated file and `Ok`.
    file.flush()
}

#[cfg(test)]
mod tests {
    use super::*;
    use hct_core::body::{BodyModel, BodyState};
    use hct_core::camera::Intrinsics;

    fn shot(error_mm: f64) -> Snapshot {
        let intr = Intrinsics::new(300.0, 300.0, 160.0, 120.0, 320, 240).unwrap();
        let camera = Camera::look_at(
            intr,
            Point3::new(3.0, 0.0, 1.2),
            Point3::new(0.0, 0.0, 1.0),
            Vector3::z(),
        )
        .unwrap();
        let truth = BodyModel::default()
            .forward_kinematics(&BodyState::default())
            .unwrap();
        let mut shifted = BodyState::default();
        shifted.torso_position.y += 0.3;
        let estimate = BodyModel::default().forward_kinematics(&shifted).unwrap();
        Snapshot {
            time: 0.0,
            error_mm,
            camera,
            depth: DepthImage::new(320, 240, vec![2.0; 320 * 240]).unwrap(),
            estimate: Some(estimate),
            truth,
        }
    }

    #[test]
    fn the_truth_and_the_estimate_are_drawn_where_they_project() {
        let s = shot(10.0);
        let img = render(&s);
        let nose = s.camera.project(&s.truth.keypoint(Keypoint::Nose)).unwrap();
        assert_eq!(
            img.pixel(nose.x.round() as u32, nose.y.round() as u32),
            Some(TRUTH_COLOUR)
        );
        let red = img.data.chunks(3).filter(|p| *p == ESTIMATE_COLOUR).count();
        let orange = img.data.chunks(3).filter(|p| *p == ENVELOPE_COLOUR).count();
        assert!(red > 200 && orange > 50, "{red} {orange}");
        // The background: 2 m of depth is mid-grey.
        let g = img.pixel(2, 2).unwrap();
        assert!(
            g[0] == g[1] && g[1] == g[2] && (120..200).contains(&g[0]),
            "{g:?}"
        );
        // The estimate lies 0.3 m to the person's left (the image's right from the front).
        let torso = s
            .camera
            .project(&s.estimate.as_ref().unwrap().cylinders[0].center());
        assert!(torso.unwrap().x > nose.x);
    }

    #[test]
    fn the_png_decodes_to_the_same_pixels() {
        let img = render(&shot(10.0));
        let dir = std::env::temp_dir().join(format!("hct-picture-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let path = dir.join("t.png");
        write_png(&path, &img).unwrap();
        let decoder =
            png::Decoder::new(std::io::BufReader::new(std::fs::File::open(&path).unwrap()));
        let mut reader = decoder.read_info().unwrap();
        let mut buf = vec![0; reader.output_buffer_size().unwrap()];
        let info = reader.next_frame(&mut buf).unwrap();
        assert_eq!((info.width, info.height), (img.width, img.height));
        assert_eq!(&buf[..info.buffer_size()], &img.data[..]);
        std::fs::remove_dir_all(&dir).unwrap();
        assert!(write_png(&dir.join("missing").join("t.png"), &img).is_err());
    }

    #[test]
    fn the_picker_keeps_the_worst_frame_and_the_candidate_nearest_the_median() {
        let errors = [5.0, 90.0, 20.0, 21.0, 300.0, 19.0, 22.0, 18.0, 20.5, 23.0];
        let mut p = Picker::new(errors.len());
        let mut copies = 0;
        for (i, e) in errors.iter().enumerate() {
            let f = FrameErrors {
                time: i as f64,
                fused_mm: None,
                tree_mm: Some(*e),
                axis_deg: None,
                separation_error_mm: None,
            };
            p.record(f, |e| {
                copies += 1;
                let mut s = shot(e);
                s.time = i as f64;
                Some(s)
            });
        }
        // A frame without a tree error is timeline only.
        p.record(
            FrameErrors {
                time: 10.0,
                fused_mm: Some(1.0),
                tree_mm: None,
                axis_deg: None,
                separation_error_mm: None,
            },
            |_| panic!("no snapshot without an error"),
        );
        let v = p.finish();
        assert_eq!(v.timeline.len(), 11);
        assert_eq!(v.worst.as_ref().unwrap().error_mm, 300.0);
        // Candidates: one per two frames (10 frames, 8 stretches of 2): frames 0, 2, 4, 6, 8
        // (5, 20, 300, 22, 20.5); 20.5 is the median itself.
        let median = crate::stats::quantile(&errors, 0.5).unwrap();
        let typical = v.typical.unwrap();
        assert_eq!(typical.error_mm, median);
        assert_eq!(typical.time, 8.0);
        assert!(copies <= 10);
        // A stretch whose first frame has no tree error takes its next frame that has one.
        let mut p = Picker::new(16);
        let mut taken = Vec::new();
        for i in 0..16 {
            let f = FrameErrors {
                time: i as f64,
                fused_mm: None,
                tree_mm: (i != 0 && i != 4 && i != 5).then_some(10.0 + i as f64),
                axis_deg: None,
                separation_error_mm: None,
            };
            p.record(f, |e| {
                taken.push(i);
                Some(shot(e))
            });
        }
        // Frame 1 is the first worst and a candidate; 4 and 5 have none, so the third
        // stretch has no candidate and the rest of the frames are new worsts.
        assert!(taken.starts_with(&[1, 2, 3]), "{taken:?}");
        assert_eq!(p.candidates.len(), 7);
    }
}
