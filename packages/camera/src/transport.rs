//! One camera stream received twice: raw (`image_raw`, lossless but ~15 datagrams a frame)
//! and through image_transport (`image_raw/compressed` JPEG or `.../compressedDepth` PNG,
//! one to a few datagrams). On a lossy network a raw frame is lost whenever any one of its
//! datagrams is, so a node that takes both gets each capture once: the raw frame when it
//! arrives, the decoded compressed one for a capture whose raw frame did not.

use std::collections::VecDeque;

use interfaces::sensor_msgs::msg::{CompressedImage, Image};
use interfaces::std_msgs::msg::Header;

use crate::{ImageError, decode_compressed};

/// Captures remembered as delivered (a few seconds at 30 Hz).
const REMEMBERED: usize = 90;

/// Delivers each capture (by stamp) once, whichever transport brings it first.
#[derive(Debug, Default)]
pub struct CaptureMerge {
    delivered: VecDeque<i64>,
    /// Frames delivered from each transport.
    pub raw: u64,
    pub compressed: u64,
}

fn stamp_ns(h: &Header) -> i64 {
    h.stamp.sec as i64 * 1_000_000_000 + h.stamp.nanosec as i64
}

impl CaptureMerge {
    pub fn new() -> Self {
        Self::default()
    }

    fn first_time(&mut self, stamp: i64) -> bool {
        if self.delivered.contains(&stamp) {
            return false;
        }
        self.delivered.push_back(stamp);
        while self.delivered.len() > REMEMBERED {
            self.delivered.pop_front();
        }
        true
    }

    /// The raw frame, unless its capture was already delivered.
    pub fn raw(&mut self, img: Image) -> Option<Image> {
        self.first_time(stamp_ns(&img.header)).then(|| {
            self.raw += 1;
            img
        })
    }

    /// The compressed frame decoded (JPEG colour, PNG compressedDepth), unless its capture was
    /// already delivered; a frame that does not decode is an error and is not remembered.
    pub fn compressed(&mut self, msg: &CompressedImage) -> Option<Result<Image, ImageError>> {
        let stamp = stamp_ns(&msg.header);
        if self.delivered.contains(&stamp) {
            return None;
        }
        let decoded = decode_compressed(msg);
        if decoded.is_ok() {
            self.first_time(stamp);
            self.compressed += 1;
        }
        Some(decoded)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::{compressed_depth_png, compressed_jpeg, depth_16uc1_mm, rgb8_image};
    use interfaces::builtin_interfaces::msg::Time;

    fn header(sec: i32) -> Header {
        Header {
            stamp: Time { sec, nanosec: 0 },
            frame_id: "camera_color_optical_frame".into(),
        }
    }

    #[test]
    fn each_capture_is_delivered_once_raw_first_else_decoded() {
        let colour = |sec| rgb8_image(header(sec), 4, 2, vec![200; 24]).unwrap();
        let mut merge = CaptureMerge::new();
        // Capture 1 comes raw, then compressed: the compressed copy is not delivered again.
        assert!(merge.raw(colour(1)).is_some());
        assert!(
            merge
                .compressed(&compressed_jpeg(&colour(1), 90).unwrap())
                .is_none()
        );
        // Capture 2's raw frame was lost: the JPEG stands in, decoded to the same size.
        let got = merge
            .compressed(&compressed_jpeg(&colour(2), 90).unwrap())
            .unwrap()
            .unwrap();
        assert_eq!((got.width, got.height, got.header.stamp.sec), (4, 2, 2));
        // Its raw frame arriving late is not a second delivery.
        assert!(merge.raw(colour(2)).is_none());
        assert_eq!((merge.raw, merge.compressed), (1, 1));
        // compressedDepth decodes to the same millimetres.
        let depth = depth_16uc1_mm(header(3), 2, 2, &[0.28, 0.3, 0.0, 1.0], 0.1, 10.0).unwrap();
        let back = merge
            .compressed(&compressed_depth_png(&depth).unwrap())
            .unwrap()
            .unwrap();
        assert_eq!((back.encoding.as_str(), &back.data), ("16UC1", &depth.data));
        // A corrupt message is an error, and the capture can still come later.
        let mut bad = compressed_jpeg(&colour(4), 90).unwrap();
        bad.data.truncate(10);
        assert!(merge.compressed(&bad).unwrap().is_err());
        assert!(merge.raw(colour(4)).is_some());
    }
}
