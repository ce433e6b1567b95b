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

#[cfg(test)]
mod tests {
    use super::*;

    const MS: i64 = 1_000_000;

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
