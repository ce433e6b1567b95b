//! The crate's one error type, in two parts: what stops the node from starting
//! ([`DriverError`]) and what only skips one frame ([`FrameError`]).

use std::path::PathBuf;

/// Why the driver cannot start: there is nothing it could publish.
#[derive(Debug, thiserror::Error)]
pub enum DriverError {
    #[error(
        "source {0:?} does not exist (give an image folder or a rosbag2 directory / .mcap file)"
    )]
    MissingSource(PathBuf),
    #[error(
        "no source given: set the `source` parameter to an image folder or a rosbag2 directory"
    )]
    NoSource,
    #[error("{path:?}: {message}")]
    BadSource { path: PathBuf, message: String },
    #[error("intrinsics {path:?}: {message}")]
    Intrinsics { path: PathBuf, message: String },
    #[error("bad profile {value:?} for {param}: {message}")]
    Profile {
        param: &'static str,
        value: String,
        message: String,
    },
    #[error("bag {path:?}: {message}")]
    Bag { path: PathBuf, message: String },
    #[error("none of the {frames} frames of the source can be published ({reasons})")]
    NothingToPublish { frames: usize, reasons: String },
    #[error("parameters: {0}")]
    Params(String),
    #[error("starting the frame worker: {0}")]
    Worker(#[source] std::io::Error),
}

/// Why one frame is skipped (counted and logged; the driver goes on with the next one).
#[derive(Debug, PartialEq, thiserror::Error)]
pub enum FrameError {
    #[error("cannot read {path:?}: {message}")]
    Unreadable { path: PathBuf, message: String },
    #[error("no depth image {0:?} for this colour image")]
    MissingDepth(PathBuf),
    #[error("depth {path:?} is {found}, expected a 16-bit single-channel PNG (millimetres)")]
    DepthNot16Bit { path: PathBuf, found: String },
    #[error(
        "depth is {depth_width}x{depth_height}, colour is {width}x{height}: depth must be registered to colour"
    )]
    DepthSize {
        depth_width: u32,
        depth_height: u32,
        width: u32,
        height: u32,
    },
    #[error("frame is {width}x{height}, the stream profile is {profile}")]
    ProfileMismatch {
        width: u32,
        height: u32,
        profile: String,
    },
    #[error("camera_info is for {info_width}x{info_height}, the frame is {width}x{height}")]
    CameraInfoSize {
        info_width: u32,
        info_height: u32,
        width: u32,
        height: u32,
    },
    #[error("unusable camera_info: {0}")]
    BadCameraInfo(String),
    #[error("no camera_info for this frame (none in the bag before it, and no `intrinsics` file)")]
    MissingCameraInfo,
    #[error("no depth message within {tolerance_s} s of the colour stamp")]
    NoDepthMatch { tolerance_s: f64 },
    #[error("{topic}: {message}")]
    BadMessage { topic: String, message: String },
    #[error("image: {0}")]
    Image(#[from] camera::ImageError),
}

impl FrameError {
    /// A short, stable name of the kind of error, for the skip counters.
    pub fn kind(&self) -> &'static str {
        match self {
            FrameError::Unreadable { .. } => "unreadable",
            FrameError::MissingDepth(_) => "missing depth",
            FrameError::DepthNot16Bit { .. } => "depth not 16-bit",
            FrameError::DepthSize { .. } => "depth size",
            FrameError::ProfileMismatch { .. } => "profile size",
            FrameError::CameraInfoSize { .. } => "camera_info size",
            FrameError::BadCameraInfo(_) => "bad camera_info",
            FrameError::MissingCameraInfo => "missing camera_info",
            FrameError::NoDepthMatch { .. } => "no depth match",
            FrameError::BadMessage { .. } => "bad message",
            FrameError::Image(_) => "bad image",
        }
    }
}
