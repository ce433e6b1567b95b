//! Strawberry instance segmentation on ONNX Runtime.
//!
//! [`Detector`] loads any ultralytics YOLO-seg ONNX export (3-channel RGB or 4-channel RGB-D,
//! any class count; names and input size read from the model) and turns a colour image (plus
//! aligned depth for RGB-D models) into [`Detection`]s with masks at image resolution and a 3D
//! centroid. [`sync`] pairs colour, depth and camera_info by stamp; [`output`] builds the ROS
//! messages, the annotated debug image and the markers. The node (`main.rs`) only wires topics.

pub mod camera_streams;
pub mod fixtures;
pub mod node;
pub mod output;
pub mod sync;

use std::path::Path;

use camera::Intrinsics;
use inference::{InferenceError, Model, Options};
use vision::letterbox;
use vision::yolo::{self, DecodeConfig, Instance};

#[derive(Debug, thiserror::Error)]
pub enum DetectorError {
    #[error(transparent)]
    Model(#[from] InferenceError),
    #[error("model {path}: {reason}")]
    Layout { path: String, reason: String },
    #[error("input: {0}")]
    Input(#[from] vision::VisionError),
    #[error("input: {0}")]
    Frame(String),
}

/// One detected berry.
#[derive(Debug, Clone, PartialEq)]
pub struct Detection {
    pub instance: Instance,
    pub class_name: String,
    /// Camera-frame centroid (metres) from the mask's depth, when there is depth.
    pub centroid: Option<[f64; 3]>,
}

/// Colour (rgb8) and optional aligned depth (metres, NaN = none) of one frame.
#[derive(Debug, Clone, Copy)]
pub struct Frame<'a> {
    pub width: u32,
    pub height: u32,
    pub rgb: &'a [u8],
    pub depth_m: Option<&'a [f32]>,
}

pub struct Detector {
    model: Model,
    size: u32,
    channels: usize,
    names: Vec<String>,
    /// Whether the names came from the model's metadata (not made up as `class_<i>`).
    named: bool,
    pub config: DecodeConfig,
}

impl std::fmt::Debug for Detector {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Detector")
            .field("model", &self.model.path())
            .field("size", &self.size)
            .field("channels", &self.channels)
            .field("names", &self.names)
            .finish()
    }
}

impl Detector {
    /// Loads and checks a YOLO-seg export: one input `[1, 3|4, S, S]`, the predictions and
    /// prototype outputs, class names from the `names` metadata (or `class_<i>` when absent).
    pub fn load(path: impl AsRef<Path>, config: DecodeConfig) -> Result<Detector, DetectorError> {
        let path = path.as_ref();
        let model = Model::load(path, &Options::default())?;
        let layout = |reason: String| DetectorError::Layout {
            path: path.display().to_string(),
            reason,
        };
        model.expect_arity(1, 2)?;
        let input = &model.inputs()[0];
        let shape = &input.shape;
        if shape.len() != 4
            || !(shape[1] == 3 || shape[1] == 4)
            || shape[2] != shape[3]
            || shape[2] <= 0
        {
            return Err(layout(format!(
                "input {} is {:?}; a YOLO-seg export takes [1, 3 or 4, S, S]",
                input.name, shape
            )));
        }
        let names = match model.metadata().get("names") {
            Some(text) => yolo::parse_names(text).map_err(|e| layout(e.to_string()))?,
            None => Vec::new(),
        };
        let (pred, proto) = (&model.outputs()[0].shape, &model.outputs()[1].shape);
        let classes = (!names.is_empty()).then_some(names.len());
        let kind = yolo::layout(pred, proto, classes).map_err(|e| layout(e.to_string()))?;
        let named = !names.is_empty();
        let names = if names.is_empty() {
            let n = match kind {
                yolo::Layout::Anchors { classes, .. } => classes,
                yolo::Layout::EndToEnd { .. } => 1,
            };
            (0..n).map(|i| format!("class_{i}")).collect()
        } else {
            names
        };
        Ok(Detector {
            size: shape[2] as u32,
            channels: shape[1] as usize,
            names,
            named,
            model,
            config,
        })
    }

    pub fn names(&self) -> &[String] {
        &self.names
    }

    /// Whether the model's metadata named its classes (else they read `class_<i>`).
    pub fn has_class_names(&self) -> bool {
        self.named
    }

    /// 4 for RGB-D models.
    pub fn channels(&self) -> usize {
        self.channels
    }

    pub fn needs_depth(&self) -> bool {
        self.channels == 4
    }

    pub fn input_size(&self) -> u32 {
        self.size
    }

    pub fn model_name(&self) -> String {
        self.model
            .path()
            .file_stem()
            .map(|s| s.to_string_lossy().into_owned())
            .unwrap_or_default()
    }

    /// Instances in one frame; centroids need `intrinsics` and depth.
    pub fn detect(
        &mut self,
        frame: &Frame<'_>,
        intrinsics: Option<&Intrinsics>,
    ) -> Result<Vec<Detection>, DetectorError> {
        self.detect_timed(frame, intrinsics).map(|(d, _)| d)
    }

    /// [`Self::detect`] with where the time went (for the bench).
    pub fn detect_timed(
        &mut self,
        frame: &Frame<'_>,
        intrinsics: Option<&Intrinsics>,
    ) -> Result<(Vec<Detection>, StageTimes), DetectorError> {
        let mut times = StageTimes::default();
        let mut clock = std::time::Instant::now();
        let mut lap = |slot: &mut std::time::Duration| {
            let now = std::time::Instant::now();
            *slot += now - clock;
            clock = now;
        };
        if self.needs_depth() && frame.depth_m.is_none() {
            return Err(DetectorError::Frame(
                "this is an RGB-D model and the frame has no depth".into(),
            ));
        }
        if let Some(d) = frame.depth_m
            && d.len() != (frame.width * frame.height) as usize
        {
            return Err(DetectorError::Frame(format!(
                "depth has {} pixels, colour {}x{}",
                d.len(),
                frame.width,
                frame.height
            )));
        }
        let (tensor, lb) = letterbox::tensor(
            frame.rgb,
            frame.depth_m,
            frame.width,
            frame.height,
            self.size,
            self.channels,
        )?;
        lap(&mut times.letterbox);
        let shape = [1, self.channels as i64, self.size as i64, self.size as i64];
        let outputs = self.model.run(&[(&shape, &tensor)])?;
        lap(&mut times.inference);
        let instances = yolo::decode(
            (&outputs[0].0, &outputs[0].1),
            (&outputs[1].0, &outputs[1].1),
            Some(self.names.len()),
            &lb,
            &self.config,
        )?;
        lap(&mut times.decode);
        let detections = instances
            .into_iter()
            .map(|instance| {
                let centroid = match (frame.depth_m, intrinsics) {
                    (Some(d), Some(k)) => centroid(&instance.mask, d, frame.width, k),
                    _ => None,
                };
                Detection {
                    class_name: self
                        .names
                        .get(instance.class_id)
                        .cloned()
                        .unwrap_or_else(|| format!("class_{}", instance.class_id)),
                    instance,
                    centroid,
                }
            })
            .collect();
        lap(&mut times.centroids);
        Ok((detections, times))
    }
}

/// Where one frame's detection time went.
#[derive(Debug, Clone, Copy, Default)]
pub struct StageTimes {
    /// Letterbox and the input tensor (and the depth channel).
    pub letterbox: std::time::Duration,
    /// ONNX Runtime.
    pub inference: std::time::Duration,
    /// Scores, NMS and the masks of the kept instances.
    pub decode: std::time::Duration,
    /// The 3D centroids.
    pub centroids: std::time::Duration,
}

impl std::ops::AddAssign for StageTimes {
    fn add_assign(&mut self, o: StageTimes) {
        self.letterbox += o.letterbox;
        self.inference += o.inference;
        self.decode += o.decode;
        self.centroids += o.centroids;
    }
}

/// The berry's 3D centroid in the camera frame: the mask's mean pixel deprojected at the
/// median valid depth under the mask (the median ignores leaves seen through mask edges).
pub fn centroid(
    mask: &vision::Mask,
    depth_m: &[f32],
    width: u32,
    k: &Intrinsics,
) -> Option<[f64; 3]> {
    let (mut su, mut sv, mut n) = (0.0f64, 0.0f64, 0u32);
    let mut depths = Vec::new();
    for (x, y) in mask.pixels() {
        su += x as f64;
        sv += y as f64;
        n += 1;
        if let Some(&d) = depth_m.get((y * width + x) as usize)
            && d.is_finite()
            && d > 0.0
        {
            depths.push(d);
        }
    }
    if n == 0 || depths.is_empty() {
        return None;
    }
    depths.sort_by(f32::total_cmp);
    let z = depths[depths.len() / 2] as f64;
    Some(k.deproject(su / n as f64, sv / n as f64, z))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_centroid_of_a_flat_square_sits_on_its_plane() {
        let k = Intrinsics::d435_color_640x480();
        let (w, h) = (k.width, k.height);
        let mut depth = vec![f32::NAN; (w * h) as usize];
        let mut px = vec![];
        for y in 230..250 {
            for x in 310..330 {
                depth[(y * w + x) as usize] = 0.3;
                px.push((x, y));
            }
        }
        let _ = h;
        let c = centroid(&vision::Mask::from_pixels(&px), &depth, w, &k).unwrap();
        assert!((c[2] - 0.3).abs() < 1e-6);
        assert!(c[0].abs() < 1e-3 && c[1].abs() < 1e-3, "{c:?}");
        let none = vec![f32::NAN; (w * h) as usize];
        assert_eq!(
            centroid(&vision::Mask::from_pixels(&px), &none, w, &k),
            None
        );
    }

    #[test]
    fn missing_and_corrupt_models_fail_to_load_with_their_names() {
        let err = Detector::load("/no/such/model.onnx", DecodeConfig::default()).unwrap_err();
        assert!(err.to_string().contains("/no/such/model.onnx"), "{err}");
        let dir = tempfile::tempdir().unwrap();
        let bad = dir.path().join("bad.onnx");
        std::fs::write(&bad, [0u8, 1, 2, 3]).unwrap();
        let err = Detector::load(&bad, DecodeConfig::default()).unwrap_err();
        assert!(err.to_string().contains("bad.onnx"), "{err}");
    }
}
