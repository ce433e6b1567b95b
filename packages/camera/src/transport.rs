//! One camera stream received twice: raw (`image_raw`, lossless but ~15 datagrams a frame)
//! and through image_transport (`image_raw/compressed` JPEG or `.../compressedDepth` PNG,
//! one to a few datagrams). On a lossy network a raw frame is lost whenever any one of its
//! datagrams is, so a node that takes both gets each capture once: the raw frame whenever it
//! arrives, the decoded compressed copy only for a capture whose raw frame is lost.
//!
//! A copy can arrive before its raw frame (it is far smaller), so it waits: it is used once a
//! raw frame of a later capture has come (raw frames arrive in capture order, so this one's is
//! lost) or after a grace period with no raw frame at all.

use std::collections::VecDeque;
use std::time::Duration;

use interfaces::sensor_msgs::msg::{CompressedImage, Image};
use interfaces::std_msgs::msg::Header;

use crate::{ImageError, decode_compressed};

/// Captures remembered as delivered (a few seconds at 30 Hz).
const REMEMBERED: usize = 90;
/// Copies waiting for their raw frame (a second at 30 Hz).
const PENDING: usize = 30;

/// Delivers each capture (by stamp) once, preferring the raw frame.
#[derive(Debug)]
pub struct CaptureMerge {
    grace: Duration,
    delivered: VecDeque<i64>,
    /// (stamp, arrival on the caller's clock, copy).
    pending: VecDeque<(i64, Duration, CompressedImage)>,
    newest_raw: Option<i64>,
    /// Frames delivered from each transport.
    pub raw: u64,
    pub compressed: u64,
}

impl Default for CaptureMerge {
    fn default() -> Self {
        CaptureMerge::new(Duration::from_millis(150))
    }
}

fn stamp_ns(h: &Header) -> i64 {
    h.stamp.sec as i64 * 1_000_000_000 + h.stamp.nanosec as i64
}

impl CaptureMerge {
    /// `grace`: how long a copy waits for its raw frame when no later raw frame comes.
    pub fn new(grace: Duration) -> Self {
        CaptureMerge {
            grace,
            delivered: VecDeque::new(),
            pending: VecDeque::new(),
            newest_raw: None,
            raw: 0,
            compressed: 0,
        }
    }

    fn deliver(&mut self, stamp: i64) -> bool {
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
        let stamp = stamp_ns(&img.header);
        self.pending.retain(|(s, _, _)| *s != stamp);
        self.newest_raw = Some(self.newest_raw.map_or(stamp, |n| n.max(stamp)));
        self.deliver(stamp).then(|| {
            self.raw += 1;
            img
        })
    }

    /// A compressed copy, kept until [`CaptureMerge::due`] decides its raw frame is lost.
    /// `now` is the caller's clock as time since any fixed origin (monotonic, or a node's
    /// clock: the merge never reads a clock itself).
    pub fn compressed(&mut self, msg: CompressedImage, now: Duration) {
        let stamp = stamp_ns(&msg.header);
        if self.delivered.contains(&stamp) || self.pending.iter().any(|(s, _, _)| *s == stamp) {
            return;
        }
        self.pending.push_back((stamp, now, msg));
        while self.pending.len() > PENDING {
            self.pending.pop_front();
        }
    }

    /// The decoded copies of the captures whose raw frame is lost by `now`, oldest first; a
    /// copy that does not decode is an error.
    pub fn due(&mut self, now: Duration) -> Vec<Result<Image, ImageError>> {
        let mut out = Vec::new();
        let mut keep = VecDeque::new();
        while let Some((stamp, arrived, msg)) = self.pending.pop_front() {
            let overtaken = self.newest_raw.is_some_and(|n| n > stamp);
            if !(overtaken || now.saturating_sub(arrived) >= self.grace) {
                keep.push_back((stamp, arrived, msg));
                continue;
            }
            if !self.deliver(stamp) {
                continue;
            }
            let decoded = decode_compressed(&msg);
            if decoded.is_ok() {
                self.compressed += 1;
            }
            out.push(decoded);
        }
        self.pending = keep;
        out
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

    fn colour(sec: i32) -> Image {
        rgb8_image(header(sec), 4, 2, vec![200; 24]).unwrap()
    }

    #[test]
    fn the_raw_frame_wins_even_when_its_copy_comes_first() {
        let t0 = Duration::from_secs(1_000);
        let mut merge = CaptureMerge::new(Duration::from_millis(100));
        merge.compressed(compressed_jpeg(&colour(1), 90).unwrap(), t0);
        assert!(
            merge.due(t0 + Duration::from_millis(50)).is_empty(),
            "waits"
        );
        assert!(merge.raw(colour(1)).is_some());
        assert!(
            merge.due(t0 + Duration::from_secs(1)).is_empty(),
            "not twice"
        );
        assert_eq!((merge.raw, merge.compressed), (1, 0));
    }

    #[test]
    fn a_lost_raw_frame_is_replaced_by_its_decoded_copy() {
        let t0 = Duration::from_secs(1_000);
        let mut merge = CaptureMerge::new(Duration::from_millis(100));
        // Capture 2's raw frame is lost; capture 3's raw frame proves it.
        merge.compressed(compressed_jpeg(&colour(2), 90).unwrap(), t0);
        assert!(merge.raw(colour(3)).is_some());
        let got = merge.due(t0);
        assert_eq!(got.len(), 1);
        let img = got.into_iter().next().unwrap().unwrap();
        assert_eq!((img.width, img.height, img.header.stamp.sec), (4, 2, 2));
        // No raw frame at all: after the grace period. compressedDepth gives the same mm.
        let depth = depth_16uc1_mm(header(4), 2, 2, &[0.28, 0.3, 0.0, 1.0], 0.1, 10.0).unwrap();
        merge.compressed(compressed_depth_png(&depth).unwrap(), t0);
        assert!(merge.due(t0 + Duration::from_millis(99)).is_empty());
        let back = merge.due(t0 + Duration::from_millis(100));
        let back = back.into_iter().next().unwrap().unwrap();
        assert_eq!((back.encoding.as_str(), &back.data), ("16UC1", &depth.data));
        // Its raw frame arriving late is not a second delivery.
        assert!(merge.raw(depth).is_none());
        assert_eq!((merge.raw, merge.compressed), (1, 2));
    }

    #[test]
    fn a_corrupt_copy_is_an_error_and_delivered_nothing() {
        let t0 = Duration::from_secs(1_000);
        let mut merge = CaptureMerge::new(Duration::ZERO);
        let mut bad = compressed_jpeg(&colour(5), 90).unwrap();
        bad.data.truncate(10);
        merge.compressed(bad, t0);
        let out = merge.due(t0);
        assert!(out.len() == 1 && out[0].is_err());
        assert_eq!(merge.compressed, 0);
    }
}
