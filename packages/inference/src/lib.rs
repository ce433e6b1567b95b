//! ONNX Runtime sessions for the stack's models (detector, widest-region regressor, accuracy
//! model), through `ort` with the runtime loaded at run time (`ORT_DYLIB_PATH`, set by
//! `.cargo/config.toml` to the library `cargo xtask setup` unpacks into `.deps/`).
//!
//! What this adds over a bare `ort::Session`: one process-wide environment, errors that say
//! which file and what is wrong with it (missing, not ONNX, wrong input shape, missing
//! metadata), a description of every input and output, and `f32` runs on plain slices.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::sync::OnceLock;

use ort::session::Session;
use ort::session::builder::GraphOptimizationLevel;
use ort::value::{Tensor, TensorElementType, ValueType};

#[derive(Debug, thiserror::Error)]
pub enum InferenceError {
    #[error(
        "ONNX Runtime library: {0} (run `cargo xtask setup`, or set ORT_DYLIB_PATH to libonnxruntime.so.1.31.1)"
    )]
    Runtime(String),
    #[error("model {path}: file not found")]
    NotFound { path: PathBuf },
    #[error("model {path}: not a loadable ONNX model: {reason}")]
    Corrupt { path: PathBuf, reason: String },
    #[error("model {path}: {reason}")]
    Mismatch { path: PathBuf, reason: String },
    #[error("model {path}: run failed: {reason}")]
    Run { path: PathBuf, reason: String },
}

pub type Result<T> = std::result::Result<T, InferenceError>;

/// Element types the stack's models use.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Element {
    F32,
    Other,
}

/// One input or output as the model declares it; `-1` marks a dynamic dimension.
#[derive(Debug, Clone, PartialEq)]
pub struct TensorInfo {
    pub name: String,
    pub shape: Vec<i64>,
    pub element: Element,
}

impl TensorInfo {
    /// Whether a concrete `shape` fits this declaration.
    pub fn accepts(&self, shape: &[i64]) -> bool {
        self.shape.len() == shape.len()
            && self.shape.iter().zip(shape).all(|(&d, &s)| d < 0 || d == s)
    }
}

/// Session settings. Two intra-op threads use this machine's two cores.
#[derive(Debug, Clone)]
pub struct Options {
    pub intra_threads: usize,
}

impl Default for Options {
    fn default() -> Self {
        Options { intra_threads: 2 }
    }
}

/// A loaded model.
pub struct Model {
    path: PathBuf,
    session: Session,
    inputs: Vec<TensorInfo>,
    outputs: Vec<TensorInfo>,
    metadata: BTreeMap<String, String>,
}

impl std::fmt::Debug for Model {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Model")
            .field("path", &self.path)
            .field("inputs", &self.inputs)
            .field("outputs", &self.outputs)
            .finish()
    }
}

/// Where `cargo xtask setup` unpacks the runtime, relative to the repository root.
const BUNDLED: &str = ".deps/onnxruntime/libonnxruntime.so.1.31.1";

/// The setup's runtime, for binaries started without cargo (which sets ORT_DYLIB_PATH): looked
/// for from the working directory and from the executable's folder (target/<profile>/) upwards.
fn bundled_runtime() -> Option<PathBuf> {
    let mut starts = vec![std::env::current_dir().ok()?];
    if let Ok(exe) = std::env::current_exe() {
        starts.extend(exe.parent().map(Path::to_path_buf));
    }
    starts
        .iter()
        .flat_map(|s| s.ancestors().map(|a| a.join(BUNDLED)).collect::<Vec<_>>())
        .find(|p| p.is_file())
}

fn environment() -> Result<&'static ort::environment::Environment> {
    static ENV: OnceLock<std::result::Result<ort::environment::Environment, String>> =
        OnceLock::new();
    ENV.get_or_init(|| {
        let path = std::env::var_os("ORT_DYLIB_PATH")
            .map(PathBuf::from)
            .or_else(bundled_runtime)
            .ok_or_else(|| {
                format!("ORT_DYLIB_PATH is not set and no {BUNDLED} was found here or above the executable")
            })?;
        if !path.exists() {
            return Err(format!("{} does not exist", path.display()));
        }
        ort::init_from(&path)
            .map_err(|e| format!("loading {}: {e}", path.display()))?
            .with_name("strawberry")
            .with_telemetry(false)
            .build()
            .map_err(|e| e.to_string())
    })
    .as_ref()
    .map_err(|e| InferenceError::Runtime(e.clone()))
}

fn tensor_info(name: &str, dtype: &ValueType) -> TensorInfo {
    match dtype {
        ValueType::Tensor { ty, shape, .. } => TensorInfo {
            name: name.to_string(),
            shape: shape.to_vec(),
            element: if *ty == TensorElementType::Float32 {
                Element::F32
            } else {
                Element::Other
            },
        },
        _ => TensorInfo {
            name: name.to_string(),
            shape: vec![],
            element: Element::Other,
        },
    }
}

impl Model {
    /// Loads `path`; a missing file, a file that is no ONNX model and a missing runtime each
    /// get their own error.
    pub fn load(path: impl AsRef<Path>, options: &Options) -> Result<Model> {
        let path = path.as_ref().to_path_buf();
        if !path.is_file() {
            return Err(InferenceError::NotFound { path });
        }
        let bytes = std::fs::read(&path).map_err(|e| InferenceError::Corrupt {
            path: path.clone(),
            reason: e.to_string(),
        })?;
        let env = environment()?;
        let corrupt = |e: String| InferenceError::Corrupt {
            path: path.clone(),
            reason: e,
        };
        let session = Session::builder(env)
            .map_err(|e| corrupt(e.to_string()))?
            .with_optimization_level(GraphOptimizationLevel::All)
            .map_err(|e| corrupt(e.to_string()))?
            .with_intra_threads(options.intra_threads.max(1))
            .map_err(|e| corrupt(e.to_string()))?
            .commit_from_memory(&bytes)
            .map_err(|e| corrupt(e.to_string()))?;
        let inputs = session
            .inputs()
            .iter()
            .map(|o| tensor_info(o.name(), o.dtype()))
            .collect();
        let outputs = session
            .outputs()
            .iter()
            .map(|o| tensor_info(o.name(), o.dtype()))
            .collect();
        let mut metadata = BTreeMap::new();
        if let Ok(meta) = session.metadata() {
            for key in meta.custom_keys().unwrap_or_default() {
                if let Some(value) = meta.custom(&key) {
                    metadata.insert(key, value);
                }
            }
        }
        Ok(Model {
            path,
            session,
            inputs,
            outputs,
            metadata,
        })
    }

    pub fn path(&self) -> &Path {
        &self.path
    }

    pub fn inputs(&self) -> &[TensorInfo] {
        &self.inputs
    }

    pub fn outputs(&self) -> &[TensorInfo] {
        &self.outputs
    }

    /// The model's custom metadata (ultralytics writes `names`, `imgsz`, `task`, ...).
    pub fn metadata(&self) -> &BTreeMap<String, String> {
        &self.metadata
    }

    /// An error that names this model, for callers that check its layout.
    pub fn mismatch(&self, reason: impl Into<String>) -> InferenceError {
        InferenceError::Mismatch {
            path: self.path.clone(),
            reason: reason.into(),
        }
    }

    /// Checks that the model has exactly `inputs` inputs and at least `outputs` outputs, all f32.
    pub fn expect_arity(&self, inputs: usize, outputs: usize) -> Result<()> {
        if self.inputs.len() != inputs || self.outputs.len() < outputs {
            return Err(self.mismatch(format!(
                "expected {inputs} input(s) and {outputs} output(s), the model has {} and {}",
                self.inputs.len(),
                self.outputs.len()
            )));
        }
        if let Some(t) = self
            .inputs
            .iter()
            .chain(&self.outputs)
            .find(|t| t.element != Element::F32)
        {
            return Err(self.mismatch(format!("tensor {} is not float32", t.name)));
        }
        Ok(())
    }

    /// Runs the model on f32 inputs given in the model's input order, returning every output
    /// as (shape, values) in the model's output order.
    pub fn run(&mut self, inputs: &[(&[i64], &[f32])]) -> Result<Vec<(Vec<i64>, Vec<f32>)>> {
        if inputs.len() != self.inputs.len() {
            return Err(self.mismatch(format!(
                "{} input(s) given, the model takes {}",
                inputs.len(),
                self.inputs.len()
            )));
        }
        let mut values = Vec::with_capacity(inputs.len());
        for ((shape, data), info) in inputs.iter().zip(&self.inputs) {
            if !info.accepts(shape) {
                return Err(self.mismatch(format!(
                    "input {} has shape {:?}, the model declares {:?}",
                    info.name, shape, info.shape
                )));
            }
            let expected: i64 = shape.iter().product();
            if expected as usize != data.len() {
                return Err(self.mismatch(format!(
                    "input {}: {} values for shape {:?}",
                    info.name,
                    data.len(),
                    shape
                )));
            }
            let tensor = Tensor::from_array((shape.to_vec(), data.to_vec())).map_err(|e| {
                InferenceError::Run {
                    path: self.path.clone(),
                    reason: e.to_string(),
                }
            })?;
            values.push((info.name.clone(), tensor.into_dyn()));
        }
        let path = self.path.clone();
        let run_err = |e: ort::Error| InferenceError::Run {
            path: path.clone(),
            reason: e.to_string(),
        };
        let outputs = self
            .session
            .run(
                values
                    .into_iter()
                    .map(|(n, v)| {
                        (
                            std::borrow::Cow::from(n),
                            ort::session::SessionInputValue::from(v),
                        )
                    })
                    .collect::<Vec<_>>(),
            )
            .map_err(run_err)?;
        let mut result = Vec::with_capacity(self.outputs.len());
        for info in &self.outputs {
            let value = outputs.get(&info.name).ok_or_else(|| InferenceError::Run {
                path: self.path.clone(),
                reason: format!("output {} missing", info.name),
            })?;
            let (shape, data) =
                value
                    .try_extract_tensor::<f32>()
                    .map_err(|e| InferenceError::Run {
                        path: self.path.clone(),
                        reason: format!("output {}: {e}", info.name),
                    })?;
            result.push((shape.to_vec(), data.to_vec()));
        }
        Ok(result)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_missing_file_says_so() {
        let err = Model::load("/nonexistent/model.onnx", &Options::default()).unwrap_err();
        assert!(matches!(err, InferenceError::NotFound { .. }), "{err}");
        assert!(err.to_string().contains("/nonexistent/model.onnx"));
    }

    #[test]
    fn a_file_that_is_not_onnx_is_rejected_with_its_name() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("corrupt.onnx");
        std::fs::write(&path, b"this is not a protobuf").unwrap();
        let err = Model::load(&path, &Options::default()).unwrap_err();
        assert!(matches!(err, InferenceError::Corrupt { .. }), "{err}");
        assert!(err.to_string().contains("corrupt.onnx"), "{err}");
    }

    #[test]
    fn shapes_with_dynamic_dimensions_are_matched() {
        let info = TensorInfo {
            name: "images".into(),
            shape: vec![-1, 3, 320, 320],
            element: Element::F32,
        };
        assert!(info.accepts(&[1, 3, 320, 320]));
        assert!(!info.accepts(&[1, 4, 320, 320]));
        assert!(!info.accepts(&[3, 320, 320]));
    }
}
