//! The camera inputs the detector and widest_region components share: colour and aligned
//! depth (each with its image_transport copy, for captures whose raw frame was lost),
//! camera_info and TF. Each capture is delivered once ([`CaptureMerge`]); the intrinsics and
//! the TF buffer are kept here.

use std::time::Duration;

use camera::{CaptureMerge, Intrinsics};
use interfaces::sensor_msgs::msg::{CameraInfo, CompressedImage, Image};
use interfaces::tf2_msgs::msg::TFMessage;
use node_runtime::{Ports, QosClass};
use transforms::TfBuffer;

/// One camera message.
pub enum CameraInput {
    Colour(Image),
    ColourCopy(CompressedImage),
    Depth(Image),
    DepthCopy(CompressedImage),
    /// Boxed: a CameraInfo is several times any other input.
    CameraInfo(Box<CameraInfo>),
    Tf(TFMessage),
    TfStatic(TFMessage),
}

/// A capture, delivered once: its raw frame, or the decoded copy of a lost one.
pub enum Capture {
    Colour(Image),
    Depth(Image),
}

/// The topics of one camera.
pub struct CameraTopics<'a> {
    pub colour: &'a str,
    pub depth: &'a str,
    pub camera_info: &'a str,
    /// Also `<colour>/compressed` and `<depth>/compressedDepth`.
    pub compressed_fallback: bool,
}

/// Declares the camera's inputs on `ports`; each message reaches the component as
/// `wrap(input)`.
pub fn declare<I: 'static>(
    ports: &mut Ports<I>,
    topics: &CameraTopics<'_>,
    wrap: fn(CameraInput) -> I,
) {
    ports.input("/tf_static", QosClass::Latched, move |m| {
        wrap(CameraInput::TfStatic(m))
    });
    ports.input("/tf", QosClass::Tf, move |m| wrap(CameraInput::Tf(m)));
    ports.input(topics.camera_info, QosClass::Reliable, move |m| {
        wrap(CameraInput::CameraInfo(Box::new(m)))
    });
    ports.input(topics.depth, QosClass::SensorData, move |m| {
        wrap(CameraInput::Depth(m))
    });
    ports.input(topics.colour, QosClass::SensorData, move |m| {
        wrap(CameraInput::Colour(m))
    });
    if topics.compressed_fallback {
        ports.input(
            &format!("{}/compressedDepth", topics.depth),
            QosClass::SensorData,
            move |m| wrap(CameraInput::DepthCopy(m)),
        );
        ports.input(
            &format!("{}/compressed", topics.colour),
            QosClass::SensorData,
            move |m| wrap(CameraInput::ColourCopy(m)),
        );
    }
}

/// The state the camera inputs build.
pub struct CameraStreams {
    colour: CaptureMerge,
    depth: CaptureMerge,
    pub tf: TfBuffer,
    pub intrinsics: Option<Intrinsics>,
    /// Copies that did not decode, and camera_info without a usable K or size.
    pub bad_colour: u64,
    pub bad_depth: u64,
    pub bad_info: u64,
}

impl Default for CameraStreams {
    fn default() -> Self {
        CameraStreams {
            colour: CaptureMerge::default(),
            depth: CaptureMerge::default(),
            tf: TfBuffer::new(10.0, 0.2),
            intrinsics: None,
            bad_colour: 0,
            bad_depth: 0,
            bad_info: 0,
        }
    }
}

impl CameraStreams {
    /// One input at `now` (the component's clock since its origin); the frame it delivers.
    pub fn take(&mut self, input: CameraInput, now: Duration) -> Option<Capture> {
        match input {
            CameraInput::TfStatic(m) => self.tf.insert_all(&m.transforms, true),
            CameraInput::Tf(m) => self.tf.insert_all(&m.transforms, false),
            CameraInput::CameraInfo(info) => match Intrinsics::from_camera_info(&info) {
                Some(k) => self.intrinsics = Some(k),
                None => {
                    self.bad_info += 1;
                    tracing::warn!("camera_info with an unusable K matrix or size; ignored");
                }
            },
            CameraInput::Depth(img) => return self.depth.raw(img).map(Capture::Depth),
            CameraInput::Colour(img) => return self.colour.raw(img).map(Capture::Colour),
            CameraInput::DepthCopy(m) => self.depth.compressed(m, now),
            CameraInput::ColourCopy(m) => self.colour.compressed(m, now),
        }
        None
    }

    /// The decoded copies of captures whose raw frame is lost by `now`, depth first.
    pub fn due(&mut self, now: Duration) -> Vec<Capture> {
        let mut out = Vec::new();
        for frame in self.depth.due(now) {
            match frame {
                Ok(img) => out.push(Capture::Depth(img)),
                Err(e) => {
                    self.bad_depth += 1;
                    tracing::warn!("depth (compressed) frame: {e}");
                }
            }
        }
        for frame in self.colour.due(now) {
            match frame {
                Ok(img) => out.push(Capture::Colour(img)),
                Err(e) => {
                    self.bad_colour += 1;
                    tracing::warn!("colour (compressed) frame: {e}");
                }
            }
        }
        out
    }

    /// Frames delivered so far: colour (raw, copies), depth (raw, copies).
    pub fn delivered(&self) -> ((u64, u64), (u64, u64)) {
        (
            (self.colour.raw, self.colour.compressed),
            (self.depth.raw, self.depth.compressed),
        )
    }
}
