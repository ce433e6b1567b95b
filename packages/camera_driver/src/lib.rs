//! The pure side of `camera_driver`, an emulated Intel RealSense D435 that replays recorded
//! frames with the interface of the RealSense ROS 2 wrapper (realsense-ros 4.x). No DDS here:
//! [`node::CameraDriverNode`] is the node's logic as a component, and the node binary
//! (`src/main.rs`) only puts it on the DDS executor.
//!
//! * [`profile`]: the wrapper's `640x480x30` stream profiles;
//! * [`calibration`]: the intrinsics YAML (camera_calibration_parsers' format) to `CameraInfo`;
//! * [`folder`] and [`bag`]: the two sources, an image folder and a rosbag2 MCAP recording,
//!   each giving checked [`Frame`]s (colour + depth registered to it + `CameraInfo`);
//! * [`messages`]: a frame to everything the wrapper publishes for it (raw images,
//!   camera_info, `/compressed`, `/compressedDepth`, the point cloud) and the `/tf_static`
//!   frames;
//! * [`pacing`]: when each frame is due on the wall clock (source timing x rate factor,
//!   looping, catching up without bursts).

pub mod bag;
pub mod calibration;
mod error;
pub mod folder;
pub mod messages;
pub mod node;
pub mod pacing;
pub mod profile;

pub use error::{DriverError, FrameError};
use interfaces::sensor_msgs::msg::CameraInfo;

/// One frame of a source: colour and depth registered to it (same size, same optical frame),
/// and the `CameraInfo` that describes both.
#[derive(Debug, Clone, PartialEq)]
pub struct Frame {
    /// Position in the source (0-based), for logs and counters.
    pub index: usize,
    /// What the frame is called in the source (file stem, or bag topic + log time).
    pub name: String,
    /// Seconds on the source's own clock (bag log time; index / fps for a folder), for pacing.
    pub time: f64,
    pub width: u32,
    pub height: u32,
    /// Tightly packed R G B; empty when the colour stream is disabled.
    pub rgb: Vec<u8>,
    /// Millimetres, 0 = no data; empty when the depth stream is disabled.
    pub depth_mm: Vec<u16>,
    /// Calibration of the colour stream (and of the depth aligned to it); header left empty.
    pub info: CameraInfo,
}

/// Which streams a source must deliver.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Streams {
    pub color: bool,
    pub depth: bool,
}

/// A source of frames, read by index so that it can loop.
pub trait Source: Send {
    /// Number of frames (good or bad) in the source.
    fn len(&self) -> usize;
    fn is_empty(&self) -> bool {
        self.len() == 0
    }
    /// One line for the start-up log.
    fn describe(&self) -> String;
    /// Load and check frame `index` (`< len()`).
    fn load(&mut self, index: usize) -> Result<Frame, FrameError>;
}

/// Checks every source applies to a loaded frame: the profile's size, and a `CameraInfo` of the
/// same size with a usable camera matrix.
pub fn check_frame(frame: &Frame, profile: &profile::Profile) -> Result<(), FrameError> {
    if (frame.width, frame.height) != (profile.width, profile.height) {
        return Err(FrameError::ProfileMismatch {
            width: frame.width,
            height: frame.height,
            profile: profile.to_string(),
        });
    }
    match camera::Intrinsics::from_camera_info(&frame.info) {
        None => Err(FrameError::BadCameraInfo(
            "zero size or a degenerate camera matrix K".into(),
        )),
        Some(k) if (k.width, k.height) != (frame.width, frame.height) => {
            Err(FrameError::CameraInfoSize {
                info_width: k.width,
                info_height: k.height,
                width: frame.width,
                height: frame.height,
            })
        }
        Some(_) => Ok(()),
    }
}
