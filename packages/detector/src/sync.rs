//! Pairs colour and depth frames by stamp (the RealSense wrapper stamps aligned depth with its
//! colour frame's stamp; other drivers come within a few milliseconds).

use std::collections::VecDeque;

/// What became of a colour frame.
#[derive(Debug, PartialEq)]
pub enum Event<C, D> {
    /// With the depth frame whose stamp is within the tolerance.
    Paired(C, D),
    /// No depth came in time (or none is expected).
    Alone(C),
}

/// Stamp-based pairing of colour with depth.
#[derive(Debug)]
pub struct Synchronizer<C, D> {
    tolerance_ns: i64,
    max_wait_ns: i64,
    wait_for_depth: bool,
    colors: VecDeque<(i64, C)>,
    depths: VecDeque<(i64, D)>,
    capacity: usize,
}

impl<C, D> Synchronizer<C, D> {
    /// `tolerance_ns`: largest stamp difference of a pair; `max_wait_ns`: how far (in stamps)
    /// newer frames may run ahead before a colour frame gives up waiting for its depth.
    pub fn new(tolerance_ns: i64, max_wait_ns: i64, wait_for_depth: bool) -> Self {
        Synchronizer {
            tolerance_ns,
            max_wait_ns,
            wait_for_depth,
            colors: VecDeque::new(),
            depths: VecDeque::new(),
            capacity: 8,
        }
    }

    /// New tolerances (a live parameter set); frames already waiting keep waiting.
    pub fn set_tolerances(&mut self, tolerance_ns: i64, max_wait_ns: i64) {
        self.tolerance_ns = tolerance_ns;
        self.max_wait_ns = max_wait_ns;
    }

    pub fn push_color(&mut self, stamp_ns: i64, color: C) -> Vec<Event<C, D>> {
        if !self.wait_for_depth {
            return match self.take_depth(stamp_ns) {
                Some(d) => vec![Event::Paired(color, d)],
                None => vec![Event::Alone(color)],
            };
        }
        if let Some(d) = self.take_depth(stamp_ns) {
            let mut out = self.expire(stamp_ns);
            out.push(Event::Paired(color, d));
            return out;
        }
        self.colors.push_back((stamp_ns, color));
        let mut out = self.expire(stamp_ns);
        while self.colors.len() > self.capacity {
            let (_, c) = self.colors.pop_front().expect("non-empty");
            out.push(Event::Alone(c));
        }
        out
    }

    pub fn push_depth(&mut self, stamp_ns: i64, depth: D) -> Vec<Event<C, D>> {
        if let Some(i) = self
            .colors
            .iter()
            .position(|(s, _)| (s - stamp_ns).abs() <= self.tolerance_ns)
        {
            let (_, c) = self.colors.remove(i).expect("index from position");
            let mut out = self.expire(stamp_ns);
            out.push(Event::Paired(c, depth));
            return out;
        }
        self.depths.push_back((stamp_ns, depth));
        while self.depths.len() > self.capacity {
            self.depths.pop_front();
        }
        self.expire(stamp_ns)
    }

    fn take_depth(&mut self, stamp_ns: i64) -> Option<D> {
        let i = self
            .depths
            .iter()
            .enumerate()
            .filter(|(_, (s, _))| (s - stamp_ns).abs() <= self.tolerance_ns)
            .min_by_key(|(_, (s, _))| (s - stamp_ns).abs())
            .map(|(i, _)| i)?;
        // Older depth frames can no longer pair with anything newer.
        let (_, d) = self.depths.remove(i).expect("index from position");
        self.depths.drain(..i);
        Some(d)
    }

    fn expire(&mut self, now_ns: i64) -> Vec<Event<C, D>> {
        let mut out = Vec::new();
        while let Some((s, _)) = self.colors.front() {
            if now_ns - s > self.max_wait_ns {
                let (_, c) = self.colors.pop_front().expect("non-empty");
                out.push(Event::Alone(c));
            } else {
                break;
            }
        }
        self.depths.retain(|(s, _)| now_ns - s <= self.max_wait_ns);
        out
    }
}

/// Which frame of another stream goes with a frame of stamp `stamp` when the one of the same
/// capture may have been lost (best-effort images on a lossy network): the same capture if it
/// is there, otherwise the nearest one within a window, but only from a camera that did not
/// move between the two stamps, so that a stand-in never puts a berry where it was not.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Pairing {
    /// Stamps this close are one capture (the RealSense wrapper gives aligned depth its colour
    /// frame's stamp; other drivers come within a few milliseconds).
    pub tolerance_ns: i64,
    /// A frame this close may stand in for a lost one when the camera was still.
    pub window_ns: i64,
}

impl Pairing {
    /// The frames to try for `stamp`, best first: those within the tolerance, nearest first,
    /// then those within the window whose stamp `still` accepts, nearest first.
    pub fn candidates<'a, T>(
        &self,
        stamp: i64,
        frames: impl IntoIterator<Item = (i64, &'a T)>,
        still: impl Fn(i64) -> bool,
    ) -> Vec<(i64, &'a T)> {
        let mut near: Vec<(i64, &T)> = frames
            .into_iter()
            .filter(|(s, _)| {
                let d = (s - stamp).abs();
                d <= self.tolerance_ns || (d <= self.window_ns && still(*s))
            })
            .collect();
        // Same capture first, then by distance; ties: the older frame (it is complete).
        near.sort_by_key(|(s, _)| {
            let d = (s - stamp).abs();
            (d > self.tolerance_ns, d, *s)
        });
        near
    }
}

/// Camera motion is measured on points this far in front of the camera (the berries' range).
pub const MOTION_REACH_M: f64 = 0.3;

/// The `still` test of [`Pairing::candidates`] for a frame of `camera_frame` at `stamp`: TF
/// (in `fixed_frame`) shows the camera moved at most `max_motion_m` between the two stamps.
pub fn camera_still<'a>(
    tf: &'a transforms::TfBuffer,
    fixed_frame: &'a str,
    camera_frame: &'a str,
    stamp: i64,
    max_motion_m: f64,
) -> impl Fn(i64) -> bool + Copy + 'a {
    move |other| {
        tf.motion_between(fixed_frame, camera_frame, (stamp, other), MOTION_REACH_M)
            .is_ok_and(|m| m <= max_motion_m)
    }
}

/// The last frames of one stream by stamp, for [`Pairing::candidates`].
#[derive(Debug)]
pub struct FrameHistory<T> {
    frames: VecDeque<(i64, T)>,
    capacity: usize,
}

impl<T> FrameHistory<T> {
    pub fn new(capacity: usize) -> Self {
        FrameHistory {
            frames: VecDeque::new(),
            capacity: capacity.max(1),
        }
    }

    pub fn push(&mut self, stamp_ns: i64, frame: T) {
        self.frames.push_back((stamp_ns, frame));
        while self.frames.len() > self.capacity {
            self.frames.pop_front();
        }
    }

    pub fn iter(&self) -> impl Iterator<Item = (i64, &T)> {
        self.frames.iter().map(|(s, f)| (*s, f))
    }

    pub fn len(&self) -> usize {
        self.frames.len()
    }

    pub fn is_empty(&self) -> bool {
        self.frames.is_empty()
    }

    /// Stamp of the newest frame.
    pub fn newest(&self) -> Option<i64> {
        self.frames.back().map(|(s, _)| *s)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const MS: i64 = 1_000_000;

    #[test]
    fn the_same_capture_wins_then_the_nearest_still_neighbour() {
        let pairing = Pairing {
            tolerance_ns: 5 * MS,
            window_ns: 500 * MS,
        };
        let mut h = FrameHistory::new(4);
        for (s, name) in [(0, "a"), (100, "b"), (133, "c"), (300, "d"), (900, "e")] {
            h.push(s * MS, name);
        }
        assert_eq!(h.len(), 4, "the oldest frame is dropped");
        fn names(v: Vec<(i64, &&'static str)>) -> Vec<&'static str> {
            v.into_iter().map(|(_, n)| *n).collect()
        }
        // The same capture first, even though others are still.
        assert_eq!(
            names(pairing.candidates(134 * MS, h.iter(), |_| true)),
            ["c", "b", "d"]
        );
        // Lost: the nearest neighbours within the window, if the camera was still; of two
        // as near, the older first.
        assert_eq!(
            names(pairing.candidates(200 * MS, h.iter(), |_| true)),
            ["c", "b", "d"]
        );
        // A moving camera: no stand-in at all.
        assert!(pairing.candidates(200 * MS, h.iter(), |_| false).is_empty());
        // Still only since 250 ms: the frames before that are refused.
        assert_eq!(
            names(pairing.candidates(280 * MS, h.iter(), |s| s >= 250 * MS)),
            ["d"]
        );
        assert_eq!(h.newest(), Some(900 * MS));
    }

    #[test]
    fn depth_before_or_after_colour_pairs_by_stamp() {
        let mut s = Synchronizer::<&str, &str>::new(5 * MS, 200 * MS, true);
        assert!(s.push_depth(100 * MS, "d1").is_empty());
        assert_eq!(
            s.push_color(101 * MS, "c1"),
            vec![Event::Paired("c1", "d1")]
        );
        assert!(s.push_color(133 * MS, "c2").is_empty());
        assert_eq!(
            s.push_depth(133 * MS, "d2"),
            vec![Event::Paired("c2", "d2")]
        );
    }

    #[test]
    fn a_colour_frame_whose_depth_never_comes_is_given_up() {
        let mut s = Synchronizer::<&str, &str>::new(5 * MS, 100 * MS, true);
        assert!(s.push_color(0, "c0").is_empty());
        // A depth frame with another stamp does not pair.
        assert!(s.push_depth(50 * MS, "far").is_empty());
        let out = s.push_color(150 * MS, "c1");
        assert_eq!(out, vec![Event::Alone("c0")]);
    }

    #[test]
    fn without_waiting_colour_goes_alone_or_with_matching_depth() {
        let mut s = Synchronizer::<&str, &str>::new(5 * MS, 100 * MS, false);
        assert_eq!(s.push_color(0, "c0"), vec![Event::Alone("c0")]);
        s.push_depth(33 * MS, "d");
        assert_eq!(s.push_color(34 * MS, "c1"), vec![Event::Paired("c1", "d")]);
    }
}
