//! The widest region of a detected berry (thesis §4.4) and its 3D point (§4.5, §6.4).
//!
//! [`Method::ContourMax`] reads the detection's mask; [`Method::Regressor`] runs the learned
//! regressor on the expanded-box crop ([`vision::widest::ExpandedBox`]), which also sees the
//! parts of the berry the mask missed. The pixel is lifted with the mean of the 4 × 4 depth
//! window (restricted to the berry's mask when the window touches it) through camera_info.

pub mod node;

use std::path::Path;

use camera::Intrinsics;
use image::RgbImage;
use inference::{InferenceError, Model, Options};
use vision::Mask;
use vision::widest::{CROP_SIZE, ExpandedBox, contour_max_of_mask, crop_tensor};

#[derive(Debug, thiserror::Error)]
pub enum WidestError {
    #[error(transparent)]
    Model(#[from] InferenceError),
    #[error("model {path}: {reason}")]
    Layout { path: String, reason: String },
    #[error("unknown method {0:?} (contour_max or regressor)")]
    Method(String),
}

/// As a ROS parameter: the string `contour_max` or `regressor`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Method {
    #[serde(alias = "contourmax", alias = "ContourMax")]
    ContourMax,
    Regressor,
}

impl std::str::FromStr for Method {
    type Err = WidestError;
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        match s {
            "contour_max" | "contourmax" | "ContourMax" => Ok(Method::ContourMax),
            "regressor" => Ok(Method::Regressor),
            other => Err(WidestError::Method(other.to_string())),
        }
    }
}

/// The learned regressor: `crop [N, 3, 224, 224]` (RGB, 0–1) → `widest [N, 2]` (normalised).
#[derive(Debug)]
pub struct Regressor {
    model: Model,
}

impl Regressor {
    pub fn load(path: impl AsRef<Path>) -> Result<Regressor, WidestError> {
        let path = path.as_ref();
        let model = Model::load(path, &Options::default())?;
        model.expect_arity(1, 1)?;
        let input = &model.inputs()[0].shape;
        let output = &model.outputs()[0].shape;
        let size = CROP_SIZE as i64;
        let ok_in = input.len() == 4 && input[1] == 3 && input[2] == size && input[3] == size;
        let ok_out = output.len() == 2 && output[1] == 2;
        if !ok_in || !ok_out {
            return Err(WidestError::Layout {
                path: path.display().to_string(),
                reason: format!(
                    "expected input [N, 3, 224, 224] and output [N, 2], the model has {input:?} and {output:?}"
                ),
            });
        }
        Ok(Regressor { model })
    }

    /// Normalised widest region of each crop.
    pub fn predict(&mut self, crops: &[RgbImage]) -> Result<Vec<[f64; 2]>, WidestError> {
        if crops.is_empty() {
            return Ok(vec![]);
        }
        let batch_fixed = self.model.inputs()[0].shape[0];
        let chunk = if batch_fixed > 0 {
            batch_fixed as usize
        } else {
            crops.len()
        };
        let mut out = Vec::with_capacity(crops.len());
        for group in crops.chunks(chunk) {
            let mut data = Vec::with_capacity(group.len() * 3 * (CROP_SIZE * CROP_SIZE) as usize);
            for c in group {
                data.extend(crop_tensor(c));
            }
            let n = group.len() as i64;
            let shape = [n, 3, CROP_SIZE as i64, CROP_SIZE as i64];
            let result = self.model.run(&[(&shape, &data)])?;
            out.extend(
                result[0]
                    .1
                    .chunks_exact(2)
                    .map(|p| [p[0] as f64, p[1] as f64]),
            );
        }
        Ok(out)
    }
}

/// The widest region pixel of each berry, by `method`. `None` for a berry whose mask is empty.
pub fn widest_pixels(
    method: Method,
    regressor: Option<&mut Regressor>,
    rgb: Option<&RgbImage>,
    berries: &[(Mask, [f64; 4])],
) -> Result<Vec<Option<[f64; 2]>>, WidestError> {
    match method {
        Method::ContourMax => Ok(berries
            .iter()
            .map(|(m, _)| contour_max_of_mask(m))
            .collect()),
        Method::Regressor => {
            let (Some(regressor), Some(rgb)) = (regressor, rgb) else {
                return Err(WidestError::Method(
                    "regressor needs its model and the colour image".into(),
                ));
            };
            let boxes: Vec<ExpandedBox> =
                berries.iter().map(|(_, b)| ExpandedBox::of(*b)).collect();
            let crops: Vec<RgbImage> = boxes.iter().map(|b| b.crop(rgb)).collect();
            let predictions = regressor.predict(&crops)?;
            Ok(boxes
                .iter()
                .zip(predictions)
                .map(|(b, p)| Some(b.to_image(p)))
                .collect())
        }
    }
}

/// Camera-frame point (metres) behind pixel `uv`: the 4 × 4 window's mean depth, counting only
/// pixels of the berry when any of the window is on it.
pub fn lift(
    uv: [f64; 2],
    depth_m: &[f32],
    intrinsics: &Intrinsics,
    mask: Option<&Mask>,
) -> Result<[f64; 3], &'static str> {
    let (w, h) = (intrinsics.width, intrinsics.height);
    if depth_m.len() != (w * h) as usize {
        return Err("depth size differs from camera_info");
    }
    let at = |x: u32, y: u32| depth_m.get((y * w + x) as usize).copied();
    let on_berry = mask.map(|m| move |x: u32, y: u32| m.contains(x, y));
    let depth = on_berry
        .as_ref()
        .and_then(|k| vision::depth::window_depth_m(&at, w, h, uv[0], uv[1], Some(k)))
        .or_else(|| vision::depth::window_depth_m(&at, w, h, uv[0], uv[1], None))
        .ok_or("no valid depth in the 4x4 window")?;
    Ok(intrinsics.deproject(uv[0], uv[1], depth))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn methods_parse_and_unknown_ones_are_named() {
        assert_eq!("contour_max".parse::<Method>().unwrap(), Method::ContourMax);
        assert_eq!("regressor".parse::<Method>().unwrap(), Method::Regressor);
        let e = "vgg".parse::<Method>().unwrap_err();
        assert!(e.to_string().contains("vgg"));
    }

    #[test]
    fn lifting_uses_the_berry_not_the_background() {
        let k = Intrinsics::d435_color_640x480();
        let (w, h) = (k.width, k.height);
        let mut depth = vec![0.9f32; (w * h) as usize];
        let mut px = vec![];
        for y in 200..280u32 {
            for x in 300..320u32 {
                depth[(y * w + x) as usize] = 0.28;
                px.push((x, y));
            }
        }
        let mask = Mask::from_pixels(&px);
        // On the mask's right edge: half the window is background.
        let p = lift([320.0, 240.0], &depth, &k, Some(&mask)).unwrap();
        assert!((p[2] - 0.28).abs() < 1e-6, "{p:?}");
        let nan = vec![f32::NAN; (w * h) as usize];
        assert!(lift([320.0, 240.0], &nan, &k, Some(&mask)).is_err());
        assert!(lift([320.0, 240.0], &depth[1..], &k, None).is_err());
    }

    #[test]
    fn a_missing_or_wrong_model_is_refused() {
        assert!(Regressor::load("/no/such.onnx").is_err());
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("x.onnx");
        std::fs::write(&p, b"garbage").unwrap();
        assert!(
            Regressor::load(&p)
                .unwrap_err()
                .to_string()
                .contains("x.onnx")
        );
    }

    #[test]
    fn contour_max_goes_through_the_masks() {
        let px: Vec<(u32, u32)> = (10..20)
            .flat_map(|y| (5..25).map(move |x| (x, y)))
            .collect();
        let out = widest_pixels(
            Method::ContourMax,
            None,
            None,
            &[(Mask::from_pixels(&px), [5.0, 10.0, 20.0, 10.0])],
        )
        .unwrap();
        assert_eq!(out[0], Some([14.5, 10.0]));
        assert!(widest_pixels(Method::Regressor, None, None, &[]).is_err());
    }
}
