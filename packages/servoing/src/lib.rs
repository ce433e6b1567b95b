//! Servoing the spectrometer onto a berry (thesis §4.6.4–4.6.6), as plain functions over two
//! small traits. No DDS, no simulator: the `servo` node and the in-process evaluation
//! (`servo_eval`) call the same code.
//!
//! # Frames and units
//! - Berry points (`[f64; 3]`) are in one fixed frame of the caller's choice (the arm's base
//!   frame in the node), metres.
//! - In-plane camera offsets (`[f64; 2]`) are metres in the optical frame of the camera pose
//!   that the last [`Robot::approach`] reached (REP 103 optical: x right, y **down**), in the
//!   plane at the same distance ρ from the berry. The thesis's `[Δx, Δz]` is `[x, −y]`.
//!
//! # The three methods
//! - [`pbvs`] (baseline, multi-step PBVS): approach the widest region at ρ = 28 cm, observe
//!   again, match the target by nearest Euclidean distance ([`track`]), repeat until the
//!   estimate moves less than a tolerance.
//! - [`gbs`] (grid-based solution): one image, 320 displacements over ±3.2 cm × ±3.9 cm
//!   through the accuracy model, move to the best predicted ([`GbsConfig`]).
//! - [`ngvs`] (network gradient visual servoing, Algorithm 3): step along the model's gradient
//!   at zero displacement (clipped), stop when the gradient is small or the path oscillates,
//!   then take the visited position with the best predicted accuracy ([`NgvsConfig`]).
//!
//! A caller runs `pbvs` first, then `gbs` or `ngvs` from the pose it reached.
//!
//! # What a caller implements
//! - [`Robot`]: move the camera (approach a point, offset in the plane) and observe (berry
//!   widest-region points + the [`View`] image around the spectrometer's aim).
//! - [`AccuracyModel`]: accuracy and its gradient for one view and many displacements;
//!   [`OnnxAccuracyModel`] is the committed ONNX model through the `inference` crate.
//!
//! Every loop reports each iteration through a `FnMut(&Step) -> ControlFlow<()>` callback
//! (feedback); returning `ControlFlow::Break(())` cancels with [`ServoError::Cancelled`].

mod gbs;
mod model;
mod ngvs;
mod pbvs;
mod tracking;
mod view;

pub use gbs::{GBS_MAX_TRIES, GbsConfig, GbsOutcome, gbs};
pub use model::{
    AccuracyModel, DISPLACEMENT_UNIT_M, Heads, MAX_HEADS, OnnxAccuracyModel, Prediction, spread,
};
pub use ngvs::{NgvsConfig, NgvsOutcome, NgvsSelection, NgvsStop, NgvsVisit, ngvs};
pub use pbvs::{PbvsConfig, PbvsOutcome, pbvs, track};
pub use tracking::{Track, Tracker, TrackerConfig};
pub use view::{VIEW_SIDE, View, frame_view, view_centre};

use std::ops::ControlFlow;

/// Camera-to-widest-region distance for the inspection: 20 cm to the spectrometer's front
/// plus the 8 cm the camera sits behind it (thesis §4.6.1); defined with the sensor geometry.
pub use robot_description::sensor_geometry::RHO;

#[derive(Debug, thiserror::Error)]
pub enum ServoError {
    /// The robot cannot reach the pose (IK failed, joint limits); the reason says which.
    #[error("unreachable: {0}")]
    Unreachable(String),
    /// The tracked berry was not among the observations (nothing within the gate).
    #[error("target lost: no berry within {gate_m:.3} m of the last estimate (nearest {nearest})")]
    TargetLost { gate_m: f64, nearest: String },
    /// The accuracy model answered with the wrong shape or values.
    #[error("accuracy model: {0}")]
    Model(String),
    /// Running the accuracy model failed; the runtime's error is the source.
    #[error("accuracy model: {0}")]
    Inference(#[from] inference::InferenceError),
    /// Perception went silent or gave nothing usable within the observation timeout; the
    /// reason names the input (detections, widest regions, colour, depth, camera_info, TF).
    #[error("perception: {0}")]
    Perception(String),
    /// A perception stage (the detector, the widest-region regressor) failed; its error is
    /// the source.
    #[error("perception: {what}: {source}")]
    PerceptionCall {
        what: String,
        #[source]
        source: Box<dyn std::error::Error + Send + Sync>,
    },
    /// Moving or observing failed for another reason.
    #[error("robot: {0}")]
    Robot(String),
    /// A call of the robot's middleware or simulator failed; its error is the source.
    #[error("robot: {what}: {source}")]
    RobotCall {
        what: String,
        #[source]
        source: Box<dyn std::error::Error + Send + Sync>,
    },
    #[error("invalid configuration: {0}")]
    Config(String),
    #[error("cancelled")]
    Cancelled,
}

pub type Result<T> = std::result::Result<T, ServoError>;

/// What the robot sees from its current pose.
#[derive(Debug, Clone, PartialEq)]
pub struct Observation {
    /// Widest-region points of the berries in view (ripe and unripe), the fixed frame.
    pub berries: Vec<[f64; 3]>,
    /// The image around the spectrometer's aim (see [`view_centre`]); `None` where the
    /// caller has no image (PBVS does not need it).
    pub view: Option<View>,
}

/// The robot side: a camera that moves and observes.
pub trait Robot {
    /// Put the camera facing `target` (fixed frame) from `rho` metres with the strip of light
    /// level with it. This pose becomes the origin of [`Robot::offset`]'s plane.
    fn approach(&mut self, target: [f64; 3], rho: f64) -> Result<()>;
    /// Put the camera at `offset` (metres, see the crate docs) from the last approach pose,
    /// same view direction. `[0, 0]` returns to that pose.
    fn offset(&mut self, offset: [f64; 2]) -> Result<()>;
    /// [`Robot::offset`] and `offset[2]` metres along the view axis (optical z: + = toward the
    /// berry), for 3D NGVS. A robot that only moves in the plane refuses a distance.
    fn offset_3d(&mut self, offset: [f64; 3]) -> Result<()> {
        if offset[2] != 0.0 {
            return Err(ServoError::Unreachable(format!(
                "this robot moves the camera only in the plane at rho (asked {:.4} m along the view axis)",
                offset[2]
            )));
        }
        self.offset([offset[0], offset[1]])
    }
    /// Observe from where the camera is now.
    fn observe(&mut self) -> Result<Observation>;
    /// The accuracy model's view from where the camera is now (GBS and NGVS need no berry
    /// positions, so a robot may answer this without waiting for them).
    fn view(&mut self) -> Result<View> {
        self.observe()?
            .view
            .ok_or_else(|| ServoError::Perception("the observation has no view image".into()))
    }
}

/// One iteration of any of the loops, for feedback.
#[derive(Debug, Clone, PartialEq)]
pub enum Step {
    Pbvs {
        iteration: usize,
        /// The target estimate the camera was sent to.
        target: [f64; 3],
        /// How far the re-observed estimate moved, metres.
        correction: f64,
    },
    Gbs {
        /// The chosen in-plane offset and its predicted accuracy.
        offset: [f64; 2],
        predicted: f64,
    },
    Ngvs {
        iteration: usize,
        /// Where the camera is (in-plane offset) and what the model says there.
        offset: [f64; 2],
        predicted: f64,
        gradient: [f64; 2],
    },
}

/// Feedback callback: `ControlFlow::Break(())` cancels.
pub type OnStep<'a> = dyn FnMut(&Step) -> ControlFlow<()> + 'a;

fn report(on_step: &mut OnStep<'_>, step: Step) -> Result<()> {
    match on_step(&step) {
        ControlFlow::Continue(()) => Ok(()),
        ControlFlow::Break(()) => Err(ServoError::Cancelled),
    }
}

fn finite(name: &str, v: f64, positive: bool) -> Result<()> {
    if !v.is_finite() || (positive && v <= 0.0) {
        return Err(ServoError::Config(format!(
            "{name} must be finite{}, got {v}",
            if positive { " and > 0" } else { "" }
        )));
    }
    Ok(())
}

#[cfg(test)]
pub(crate) mod testing;
