//! Pure image algorithms of the perception pipeline (no DDS, no ONNX Runtime):
//!
//! - [`letterbox`]: the ultralytics letterbox into a model tensor, RGB or B, G, R, D;
//! - [`yolo`]: decoding the YOLO-seg ONNX layout (boxes, scores, mask coefficients,
//!   prototypes) with class-aware NMS into instances with masks at image resolution;
//! - [`mask`]: box-local instance masks, IoU, components, contours;
//! - [`widest`]: ContourMax (thesis §4.4.1) and the expanded-box crop of the regressor (§4.4.2);
//! - [`depth`]: the depth window behind a pixel (thesis §6.4);
//! - [`metrics`]: AP at confidence ≥ 0.8 over IoU 0.50:0.05:0.75 (Tables 6.1/6.2), COCO mask
//!   mAP@[.50:.95], confusion matrices, widest-region RMSE (Eq. 6-2).

pub mod depth;
pub mod letterbox;
pub mod mask;
pub mod metrics;
pub mod widest;
pub mod yolo;

pub use mask::Mask;

/// The berry classes by class id: `strawberry_interfaces/msg/StrawberryDetection`'s
/// `CLASS_RIPE` (0), `CLASS_UNRIPE` (1), `CLASS_AFFECTED` (2), the sim's labels and the
/// detector models' class order. The one list every crate names classes from.
pub const CLASS_NAMES: [&str; 3] = ["ripe", "unripe", "affected"];

/// The name of class `id`, "?" for an id outside [`CLASS_NAMES`].
pub fn class_name(id: u8) -> &'static str {
    CLASS_NAMES.get(id as usize).copied().unwrap_or("?")
}

#[derive(Debug, thiserror::Error, PartialEq)]
pub enum VisionError {
    #[error(
        "image of {width}x{height} with {channels} channel(s) needs {expected} values, got {got}"
    )]
    ImageSize {
        width: u32,
        height: u32,
        channels: usize,
        expected: usize,
        got: usize,
    },
    #[error("depth is {depth_width}x{depth_height}, colour is {width}x{height}")]
    DepthSize {
        width: u32,
        height: u32,
        depth_width: u32,
        depth_height: u32,
    },
    #[error("model layout: {0}")]
    Layout(String),
}
