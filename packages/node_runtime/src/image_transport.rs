//! image_transport's subscriber side for one camera stream: the raw topic (best effort, as
//! the table says) and, when asked, its compressed copy (`<topic>/compressed` for colour,
//! `<topic>/compressedDepth` for depth), each capture delivered once through
//! [`camera::CaptureMerge`]: the raw frame whenever it arrives, the decoded copy only for a
//! capture whose raw frame was lost on the network.

use camera::CaptureMerge;
use interfaces::sensor_msgs::msg::{CompressedImage, Image};

use crate::{Node, NodeParams, QosClass, RuntimeError, Subscription};

/// Which copy a stream's image_transport publishes.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum CopyTopic {
    /// `<topic>/compressed` (JPEG or PNG colour).
    Compressed,
    /// `<topic>/compressedDepth` (PNG of the 16UC1 millimetres).
    CompressedDepth,
}

/// One camera stream, raw and optionally its compressed copy.
pub struct ImageStream {
    raw: Subscription<Image>,
    copy: Option<Subscription<CompressedImage>>,
    merge: CaptureMerge,
    what: &'static str,
    started: std::time::Instant,
}

impl ImageStream {
    /// Subscribes `topic` and, with `copy`, its image_transport copy; `what` names the stream
    /// in warnings.
    pub fn new<P: NodeParams>(
        node: &mut Node<P>,
        topic: &str,
        copy: Option<CopyTopic>,
        what: &'static str,
    ) -> Result<ImageStream, RuntimeError> {
        let raw = node.subscription::<Image>(topic, QosClass::SensorData)?;
        let copy = match copy {
            None => None,
            Some(kind) => {
                let suffix = match kind {
                    CopyTopic::Compressed => "compressed",
                    CopyTopic::CompressedDepth => "compressedDepth",
                };
                Some(node.subscription::<CompressedImage>(
                    &format!("{topic}/{suffix}"),
                    QosClass::SensorData,
                )?)
            }
        };
        Ok(ImageStream {
            raw,
            copy,
            merge: CaptureMerge::default(),
            what,
            started: std::time::Instant::now(),
        })
    }

    /// A camera's colour and aligned depth streams, with their image_transport copies
    /// (`/compressed`, `/compressedDepth`) when `copies` is set: what every node that pairs
    /// colour with depth subscribes.
    pub fn colour_and_depth<P: NodeParams>(
        node: &mut Node<P>,
        colour_topic: &str,
        depth_topic: &str,
        copies: bool,
    ) -> Result<(ImageStream, ImageStream), RuntimeError> {
        let copy = |kind| copies.then_some(kind);
        Ok((
            ImageStream::new(node, colour_topic, copy(CopyTopic::Compressed), "colour")?,
            ImageStream::new(node, depth_topic, copy(CopyTopic::CompressedDepth), "depth")?,
        ))
    }

    /// The new frames, each capture once: the waiting raw frames, then the decoded copies of
    /// captures whose raw frame is lost. Messages and copies that do not decode are counted
    /// in `bad` and logged.
    pub fn take(&mut self, bad: &mut u64) -> Vec<Image> {
        let what = self.what;
        let mut out = Vec::new();
        loop {
            match self.raw.take() {
                Ok(Some((img, _))) => out.extend(self.merge.raw(img)),
                Ok(None) => break,
                Err(e) => {
                    *bad += 1;
                    tracing::warn!("undecodable {what} message: {e:?}");
                }
            }
        }
        let Some(copy) = &self.copy else {
            return out;
        };
        let now = self.started.elapsed();
        loop {
            match copy.take() {
                Ok(Some((m, _))) => self.merge.compressed(m, now),
                Ok(None) => break,
                Err(e) => {
                    *bad += 1;
                    tracing::warn!("undecodable {what} (compressed) message: {e:?}");
                }
            }
        }
        for frame in self.merge.due(now) {
            match frame {
                Ok(img) => out.push(img),
                Err(e) => {
                    *bad += 1;
                    tracing::warn!("{what} (compressed) frame: {e}");
                }
            }
        }
        out
    }

    /// Frames delivered so far: (raw, decoded copies).
    pub fn delivered(&self) -> (u64, u64) {
        (self.merge.raw, self.merge.compressed)
    }
}
