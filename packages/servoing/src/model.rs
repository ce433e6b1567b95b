//! The accuracy estimation model (thesis §4.6.3): one view image and displacements in,
//! predicted accuracy and its gradient with respect to the displacement out.

use std::path::Path;

use crate::{Result, ServoError, View};

/// The ONNX graph's displacement unit: centimetres (its input is `offset_m / 0.01`).
pub const DISPLACEMENT_UNIT_M: f64 = 0.01;

/// The most ensemble heads a model may have (a [`Prediction`] stays `Copy`).
pub const MAX_HEADS: usize = 16;

/// The model's answer for one displacement.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Prediction {
    /// Predicted sensor accuracy in [0, 1] after moving by the displacement (an ensemble's
    /// mean).
    pub accuracy: f64,
    /// d accuracy / d displacement, per metre, in the displacement's axes.
    pub gradient: [f64; 2],
    /// d accuracy / d displacement along the view axis (per metre, optical z: + = toward the
    /// berry); 0 for a planar model.
    pub distance_gradient: f64,
    /// Each ensemble head's own answer (its spread is the model's uncertainty); `None` for a
    /// single-head model.
    pub heads: Option<Heads>,
}

/// The ensemble heads' answers for one displacement.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Heads {
    pub count: usize,
    pub accuracy: [f64; MAX_HEADS],
    /// Per metre: x, y, distance.
    pub gradient: [[f64; 3]; MAX_HEADS],
}

impl Heads {
    pub fn accuracies(&self) -> &[f64] {
        &self.accuracy[..self.count]
    }
    pub fn gradients(&self) -> &[[f64; 3]] {
        &self.gradient[..self.count]
    }
}

/// Sample standard deviation (0 for fewer than two values).
pub fn spread(values: impl IntoIterator<Item = f64>) -> f64 {
    let v: Vec<f64> = values.into_iter().collect();
    if v.len() < 2 {
        return 0.0;
    }
    let mean = v.iter().sum::<f64>() / v.len() as f64;
    (v.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / (v.len() - 1) as f64).sqrt()
}

impl Prediction {
    /// A single-head, planar prediction.
    pub fn new(accuracy: f64, gradient: [f64; 2]) -> Prediction {
        Prediction {
            accuracy,
            gradient,
            distance_gradient: 0.0,
            heads: None,
        }
    }

    /// Each head's gain of this displacement over `other` (the same view's prediction for
    /// another displacement); the mean gain alone for models without (matching) heads.
    pub fn head_gains_over(&self, other: &Prediction) -> Vec<f64> {
        match (self.heads, other.heads) {
            (Some(a), Some(b)) if a.count == b.count => a
                .accuracies()
                .iter()
                .zip(b.accuracies())
                .map(|(x, y)| x - y)
                .collect(),
            _ => vec![self.accuracy - other.accuracy],
        }
    }

    /// The predicted gain of this displacement over `stay` and the heads' spread of that
    /// gain: heads share their errors on the image, so the spread of the difference is what
    /// says whether the gain is real (0 without heads).
    pub fn gain_over(&self, stay: &Prediction) -> (f64, f64) {
        (
            self.accuracy - stay.accuracy,
            spread(self.head_gains_over(stay)),
        )
    }

    /// The linear gain of a step (metres: x, y, distance) by the mean gradient, and the
    /// heads' spread of it.
    pub fn step_gain(&self, step: [f64; 3]) -> (f64, f64) {
        let dot = |g: [f64; 3]| g[0] * step[0] + g[1] * step[1] + g[2] * step[2];
        let gain = dot([self.gradient[0], self.gradient[1], self.distance_gradient]);
        let sigma = self
            .heads
            .map_or(0.0, |h| spread(h.gradients().iter().map(|g| dot(*g))));
        (gain, sigma)
    }
}

/// Anything that predicts accuracy from a view and displacements (metres, the optical frame
/// of the camera that took the view; see the crate docs).
pub trait AccuracyModel {
    /// One prediction per in-plane displacement, in order.
    fn predict(&mut self, view: &View, displacements: &[[f64; 2]]) -> Result<Vec<Prediction>>;

    /// Whether the model knows what moving along the view axis does (3D NGVS).
    fn distance_aware(&self) -> bool {
        false
    }

    /// One prediction per displacement `[x, y, z]` (optical axes: z + = toward the berry).
    /// A planar model answers only displacements in the plane.
    fn predict_3d(&mut self, view: &View, displacements: &[[f64; 3]]) -> Result<Vec<Prediction>> {
        refuse_distance(displacements, "this model")?;
        let planar: Vec<[f64; 2]> = displacements.iter().map(|d| [d[0], d[1]]).collect();
        self.predict(view, &planar)
    }
}

/// A planar model's refusal of the first displacement along the view axis.
fn refuse_distance(displacements: &[[f64; 3]], model: &str) -> Result<()> {
    match displacements.iter().find(|d| d[2] != 0.0) {
        Some(d) => Err(ServoError::Model(format!(
            "displacement {d:?} moves along the view axis and {model} is planar (displacement [N, 2])"
        ))),
        None => Ok(()),
    }
}

/// [`AccuracyModel::predict_3d`], refusing an answer whose length is not one per
/// displacement.
pub(crate) fn predict_each(
    model: &mut dyn AccuracyModel,
    view: &View,
    displacements: &[[f64; 3]],
) -> Result<Vec<Prediction>> {
    let predictions = model.predict_3d(view, displacements)?;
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
/// f32 `[N, D]` (cm, optical x right / y down, and with D = 3 z forward: the distance);
/// outputs `accuracy` `[N]` and `gradient` `[N, D]` (d accuracy / d cm, computed
/// analytically inside the graph), and for an ensemble (v2) `heads` `[N, H]` and
/// `head_gradients` `[N, H, D]`.
pub struct OnnxAccuracyModel {
    model: inference::Model,
    side: u32,
    channels: usize,
    dims: usize,
    heads: usize,
    image: Vec<f32>,
}

impl std::fmt::Debug for OnnxAccuracyModel {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("OnnxAccuracyModel")
            .field("path", &self.model.path())
            .field("side", &self.side)
            .field("channels", &self.channels)
            .field("dims", &self.dims)
            .field("heads", &self.heads)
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
        let names: Vec<&str> = model.inputs().iter().map(|i| i.name.as_str()).collect();
        let outs: Vec<&str> = model.outputs().iter().map(|i| i.name.as_str()).collect();
        let ensemble = outs.len() == 4;
        let expected_outs: &[&str] = if ensemble {
            &["accuracy", "gradient", "heads", "head_gradients"]
        } else {
            &["accuracy", "gradient"]
        };
        if names != ["image", "displacement"] || outs != expected_outs {
            return Err(model_err(model.mismatch(format!(
                "expected inputs [image, displacement] and outputs [accuracy, gradient] (or, for an ensemble, [accuracy, gradient, heads, head_gradients]), found {names:?} -> {outs:?}"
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
        let dims = if model.inputs()[1].accepts(&[7, 2]) {
            2
        } else if model.inputs()[1].accepts(&[7, 3]) {
            3
        } else {
            return Err(model_err(model.mismatch(format!(
                "input 'displacement' must be [N, 2] (in the plane) or [N, 3] (with the distance), found {:?}",
                model.inputs()[1].shape
            ))));
        };
        let heads = if ensemble {
            match model.outputs()[2].shape.as_slice() {
                [_, h] if (2..=MAX_HEADS as i64).contains(h) => *h as usize,
                s => {
                    return Err(model_err(model.mismatch(format!(
                        "output 'heads' must be [N, H] with 2 <= H <= {MAX_HEADS} fixed, found {s:?}"
                    ))));
                }
            }
        } else {
            0
        };
        Ok(OnnxAccuracyModel {
            model,
            side,
            channels,
            dims,
            heads,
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

    /// Ensemble heads (0: a single-head model without an uncertainty).
    pub fn heads(&self) -> usize {
        self.heads
    }

    /// The model's ONNX metadata (the card's key facts: data seed, metrics).
    pub fn metadata(&self) -> &std::collections::BTreeMap<String, String> {
        self.model.metadata()
    }
}

fn model_err(e: inference::InferenceError) -> ServoError {
    ServoError::Inference(e)
}

impl AccuracyModel for OnnxAccuracyModel {
    fn predict(&mut self, view: &View, displacements: &[[f64; 2]]) -> Result<Vec<Prediction>> {
        let d: Vec<[f64; 3]> = displacements.iter().map(|d| [d[0], d[1], 0.0]).collect();
        self.run(view, &d)
    }

    fn distance_aware(&self) -> bool {
        self.dims == 3
    }

    fn predict_3d(&mut self, view: &View, displacements: &[[f64; 3]]) -> Result<Vec<Prediction>> {
        if self.dims == 2 {
            refuse_distance(displacements, &self.model.path().display().to_string())?;
        }
        self.run(view, displacements)
    }
}

impl OnnxAccuracyModel {
    fn run(&mut self, view: &View, displacements: &[[f64; 3]]) -> Result<Vec<Prediction>> {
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
            .find(|d| !d.iter().all(|v| v.is_finite()))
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
        let dims = self.dims;
        let d: Vec<f32> = displacements
            .iter()
            .flat_map(|d| d[..dims].iter().map(|v| (v / DISPLACEMENT_UNIT_M) as f32))
            .collect();
        let n = displacements.len();
        let side = self.side as i64;
        let outputs = self
            .model
            .run(&[
                (&[1, self.channels as i64, side, side], &self.image),
                (&[n as i64, dims as i64], &d),
            ])
            .map_err(model_err)?;
        let h = self.heads;
        let (acc, grad) = (&outputs[0].1, &outputs[1].1);
        let shapes_ok = acc.len() == n
            && grad.len() == dims * n
            && (h == 0 || (outputs[2].1.len() == h * n && outputs[3].1.len() == h * dims * n));
        if !shapes_ok {
            return Err(ServoError::Model(format!(
                "for {n} displacements the model returned {} accuracies and {} gradient values{}",
                acc.len(),
                grad.len(),
                if h > 0 {
                    format!(
                        ", {} head values and {} head gradient values ({h} heads)",
                        outputs[2].1.len(),
                        outputs[3].1.len()
                    )
                } else {
                    String::new()
                }
            )));
        }
        let per_m = |v: f32| v as f64 / DISPLACEMENT_UNIT_M;
        Ok((0..n)
            .map(|i| Prediction {
                accuracy: acc[i] as f64,
                gradient: [per_m(grad[dims * i]), per_m(grad[dims * i + 1])],
                distance_gradient: if dims == 3 {
                    per_m(grad[dims * i + 2])
                } else {
                    0.0
                },
                heads: (h > 0).then(|| {
                    let (ha, hg) = (&outputs[2].1, &outputs[3].1);
                    let mut heads = Heads {
                        count: h,
                        accuracy: [0.0; MAX_HEADS],
                        gradient: [[0.0; 3]; MAX_HEADS],
                    };
                    for k in 0..h {
                        heads.accuracy[k] = ha[i * h + k] as f64;
                        for a in 0..dims {
                            heads.gradient[k][a] = per_m(hg[(i * h + k) * dims + a]);
                        }
                    }
                    heads
                }),
            })
            .collect())
    }
}
