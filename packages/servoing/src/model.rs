//! The accuracy estimation model (thesis §4.6.3): one view image and displacements in,
//! predicted accuracy and its gradient with respect to the displacement out.

use std::path::Path;

use crate::{Result, ServoError, View};

/// The ONNX graph's displacement unit: centimetres (its input is `offset_m / 0.01`).
pub const DISPLACEMENT_UNIT_M: f64 = 0.01;

/// The model's answer for one displacement.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Prediction {
    /// Predicted sensor accuracy in [0, 1] after moving by the displacement.
    pub accuracy: f64,
    /// d accuracy / d displacement, per metre, in the displacement's axes.
    pub gradient: [f64; 2],
}

/// Anything that predicts accuracy from a view and in-plane displacements (metres, the
/// optical frame of the camera that took the view; see the crate docs).
pub trait AccuracyModel {
    /// One prediction per displacement, in order.
    fn predict(&mut self, view: &View, displacements: &[[f64; 2]]) -> Result<Vec<Prediction>>;
}

/// [`AccuracyModel::predict`], refusing an answer whose length is not one per displacement.
pub(crate) fn predict_each(
    model: &mut dyn AccuracyModel,
    view: &View,
    displacements: &[[f64; 2]],
) -> Result<Vec<Prediction>> {
    let predictions = model.predict(view, displacements)?;
    if predictions.len() != displacements.len() {
        return Err(ServoError::Model(format!(
            "{} predictions for {} displacements",
            predictions.len(),
            displacements.len()
        )));
    }
    Ok(predictions)
}

/// The committed ONNX model (`models/accuracy/accuracy.onnx`) on ONNX Runtime.
///
/// Graph contract (checked at load): inputs `image` f32 `[1, C, S, S]` (RGB 0–1, S = the
/// view side; C = 4 adds the aligned depth, see [`View::depth_channel`]) and `displacement`
/// f32 `[N, 2]` (cm, optical x right / y down); outputs `accuracy` `[N]` and `gradient`
/// `[N, 2]` (d accuracy / d cm, computed analytically inside the graph).
pub struct OnnxAccuracyModel {
    model: inference::Model,
    side: u32,
    channels: usize,
    image: Vec<f32>,
}

impl std::fmt::Debug for OnnxAccuracyModel {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("OnnxAccuracyModel")
            .field("path", &self.model.path())
            .field("side", &self.side)
            .field("channels", &self.channels)
            .finish()
    }
}

impl OnnxAccuracyModel {
    /// Loads and checks the model; a missing file, a non-ONNX file and a graph with the wrong
    /// inputs or outputs each fail with a message naming the file.
    pub fn load(path: impl AsRef<Path>, intra_threads: usize) -> Result<OnnxAccuracyModel> {
        let options = inference::Options {
            intra_threads: intra_threads.max(1),
        };
        let model = inference::Model::load(path, &options).map_err(model_err)?;
        model.expect_arity(2, 2).map_err(model_err)?;
        let names: Vec<&str> = model.inputs().iter().map(|i| i.name.as_str()).collect();
        let outs: Vec<&str> = model.outputs().iter().map(|i| i.name.as_str()).collect();
        if names != ["image", "displacement"] || outs[..2] != ["accuracy", "gradient"] {
            return Err(model_err(model.mismatch(format!(
                "expected inputs [image, displacement] and outputs [accuracy, gradient], found {names:?} -> {outs:?}"
            ))));
        }
        let image = &model.inputs()[0];
        let (channels, side) = match image.shape.as_slice() {
            [1 | -1, c @ (3 | 4), h, w] if h == w && *h > 0 => (*c as usize, *h as u32),
            s => {
                return Err(model_err(model.mismatch(format!(
                    "input 'image' must be [1, 3, S, S] (RGB) or [1, 4, S, S] (RGB-D) with a fixed S, found {s:?}"
                ))));
            }
        };
        if !model.inputs()[1].accepts(&[7, 2]) {
            return Err(model_err(model.mismatch(format!(
                "input 'displacement' must be [N, 2], found {:?}",
                model.inputs()[1].shape
            ))));
        }
        Ok(OnnxAccuracyModel {
            model,
            side,
            channels,
            image: Vec::new(),
        })
    }

    /// The view side the graph takes.
    pub fn side(&self) -> u32 {
        self.side
    }

    /// Whether the graph takes the aligned depth as a fourth channel.
    pub fn needs_depth(&self) -> bool {
        self.channels == 4
    }

    /// The model's ONNX metadata (the card's key facts: data seed, metrics).
    pub fn metadata(&self) -> &std::collections::BTreeMap<String, String> {
        self.model.metadata()
    }
}

fn model_err(e: inference::InferenceError) -> ServoError {
    ServoError::Model(e.to_string())
}

impl AccuracyModel for OnnxAccuracyModel {
    fn predict(&mut self, view: &View, displacements: &[[f64; 2]]) -> Result<Vec<Prediction>> {
        if view.side != self.side || view.rgb.len() != (self.side * self.side * 3) as usize {
            return Err(ServoError::Model(format!(
                "view is {0}x{0} ({1} bytes), the model takes {2}x{2} RGB",
                view.side,
                view.rgb.len(),
                self.side
            )));
        }
        if displacements.is_empty() {
            return Ok(Vec::new());
        }
        if let Some(d) = displacements
            .iter()
            .find(|d| !(d[0].is_finite() && d[1].is_finite()))
        {
            return Err(ServoError::Model(format!(
                "displacement {d:?} is not finite"
            )));
        }
        // HWC bytes -> CHW floats in 0..1, reusing the buffer across calls.
        let plane = (self.side * self.side) as usize;
        self.image.resize(plane * self.channels, 0.0);
        for (i, px) in view.rgb.chunks_exact(3).enumerate() {
            for (c, &value) in px.iter().enumerate() {
                self.image[c * plane + i] = value as f32 / 255.0;
            }
        }
        if self.channels == 4 {
            let depth = view.depth_mm.as_ref().ok_or_else(|| {
                ServoError::Model(
                    "the accuracy model takes RGB-D views and this view has no depth (is the aligned depth topic published?)"
                        .into(),
                )
            })?;
            if depth.len() != plane {
                return Err(ServoError::Model(format!(
                    "view depth has {} values, the model takes {plane}",
                    depth.len()
                )));
            }
            for (dst, &mm) in self.image[3 * plane..].iter_mut().zip(depth) {
                *dst = View::depth_channel(mm);
            }
        }
        let d: Vec<f32> = displacements
            .iter()
            .flat_map(|d| {
                [
                    (d[0] / DISPLACEMENT_UNIT_M) as f32,
                    (d[1] / DISPLACEMENT_UNIT_M) as f32,
                ]
            })
            .collect();
        let n = displacements.len();
        let side = self.side as i64;
        let outputs = self
            .model
            .run(&[
                (&[1, self.channels as i64, side, side], &self.image),
                (&[n as i64, 2], &d),
            ])
            .map_err(model_err)?;
        let (acc, grad) = (&outputs[0].1, &outputs[1].1);
        if acc.len() != n || grad.len() != 2 * n {
            return Err(ServoError::Model(format!(
                "for {n} displacements the model returned {} accuracies and {} gradient values",
                acc.len(),
                grad.len()
            )));
        }
        Ok((0..n)
            .map(|i| Prediction {
                accuracy: acc[i] as f64,
                gradient: [
                    grad[2 * i] as f64 / DISPLACEMENT_UNIT_M,
                    grad[2 * i + 1] as f64 / DISPLACEMENT_UNIT_M,
                ],
            })
            .collect())
    }
}
