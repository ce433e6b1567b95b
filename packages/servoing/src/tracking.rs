//! Track ids for berries across frames: greedy global nearest neighbour in a fixed frame
//! (thesis §4.6.4 matches a berry between approaches by its nearest 3D position; this keeps
//! that identity for every berry in view, frame after frame, so goals and results can name
//! berries).

use serde::Deserialize;

use crate::{Result, ServoError};

#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct TrackerConfig {
    /// Largest jump of a berry's position between two sightings, metres.
    pub gate: f64,
    /// A track unseen for longer than this is dropped, seconds.
    pub timeout: f64,
}

impl Default for TrackerConfig {
    fn default() -> Self {
        // Widest-region estimates of one berry move by ~1 cm between views; neighbours in a
        // cluster are 3 cm or more apart.
        TrackerConfig {
            gate: 0.025,
            timeout: 30.0,
        }
    }
}

impl TrackerConfig {
    pub fn validate(&self) -> Result<()> {
        for (name, v) in [("gate", self.gate), ("timeout", self.timeout)] {
            if !(v.is_finite() && v > 0.0) {
                return Err(ServoError::Config(format!(
                    "tracker {name} must be a finite number > 0, got {v}"
                )));
            }
        }
        Ok(())
    }
}

#[derive(Debug, Clone, PartialEq)]
pub struct Track {
    pub id: i32,
    pub position: [f64; 3],
    pub last_seen: f64,
    pub sightings: u32,
}

#[derive(Debug, Clone)]
pub struct Tracker {
    config: TrackerConfig,
    tracks: Vec<Track>,
    next_id: i32,
}

impl Tracker {
    pub fn new(config: TrackerConfig) -> Result<Tracker> {
        config.validate()?;
        Ok(Tracker {
            config,
            tracks: Vec::new(),
            next_id: 0,
        })
    }

    pub fn tracks(&self) -> &[Track] {
        &self.tracks
    }

    /// One frame's berries (`None`: no 3D position, left untracked) at time `t` seconds;
    /// returns a track id per berry, -1 for the untracked. Pairs are matched closest first,
    /// each track and berry at most once; unmatched berries start new tracks.
    pub fn update(&mut self, t: f64, positions: &[Option<[f64; 3]>]) -> Vec<i32> {
        // A clock that jumps back (a bag looped, the sim reset) starts afresh.
        if self.tracks.iter().any(|tr| tr.last_seen > t) {
            self.tracks.clear();
        }
        self.tracks
            .retain(|tr| t - tr.last_seen <= self.config.timeout);
        let mut pairs: Vec<(f64, usize, usize)> = Vec::new();
        for (b, p) in positions.iter().enumerate() {
            let Some(p) = p.filter(|p| p.iter().all(|v| v.is_finite())) else {
                continue;
            };
            for (k, tr) in self.tracks.iter().enumerate() {
                let d = ((p[0] - tr.position[0]).powi(2)
                    + (p[1] - tr.position[1]).powi(2)
                    + (p[2] - tr.position[2]).powi(2))
                .sqrt();
                if d <= self.config.gate {
                    pairs.push((d, b, k));
                }
            }
        }
        pairs.sort_by(|a, b| a.0.total_cmp(&b.0));
        let mut ids = vec![-1; positions.len()];
        let mut taken = vec![false; self.tracks.len()];
        for (_, b, k) in pairs {
            if ids[b] >= 0 || taken[k] {
                continue;
            }
            taken[k] = true;
            let tr = &mut self.tracks[k];
            ids[b] = tr.id;
            tr.position = positions[b].expect("paired berries have positions");
            tr.last_seen = t;
            tr.sightings += 1;
        }
        for (b, p) in positions.iter().enumerate() {
            if ids[b] >= 0 {
                continue;
            }
            if let Some(p) = p.filter(|p| p.iter().all(|v| v.is_finite())) {
                ids[b] = self.next_id;
                self.tracks.push(Track {
                    id: self.next_id,
                    position: p,
                    last_seen: t,
                    sightings: 1,
                });
                self.next_id = self.next_id.checked_add(1).unwrap_or(0);
            }
        }
        ids
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn tracker() -> Tracker {
        Tracker::new(TrackerConfig::default()).unwrap()
    }

    #[test]
    fn berries_keep_their_ids_while_they_move_a_little() {
        let mut t = tracker();
        let a = [0.5, 0.0, 0.8];
        let b = [0.5, 0.04, 0.8];
        assert_eq!(t.update(0.0, &[Some(a), Some(b)]), vec![0, 1]);
        // Order changes and both jitter by 1 cm: identities follow the positions.
        let ids = t.update(0.1, &[Some([0.5, 0.05, 0.8]), None, Some([0.51, 0.0, 0.8])]);
        assert_eq!(ids, vec![1, -1, 0]);
        assert_eq!(t.tracks().len(), 2);
    }

    #[test]
    fn closest_pairs_win_and_far_berries_are_new() {
        let mut t = tracker();
        t.update(0.0, &[Some([0.0, 0.0, 0.0])]);
        // Two berries within the gate of track 0: the closer one keeps it.
        let ids = t.update(1.0, &[Some([0.02, 0.0, 0.0]), Some([0.005, 0.0, 0.0])]);
        assert_eq!(ids, vec![1, 0]);
        let ids = t.update(2.0, &[Some([0.3, 0.0, 0.0])]);
        assert_eq!(ids, vec![2]);
    }

    #[test]
    fn unseen_tracks_expire_and_a_clock_jump_back_resets() {
        let mut t = tracker();
        t.update(0.0, &[Some([0.0, 0.0, 0.0])]);
        assert_eq!(t.update(10.0, &[Some([0.0, 0.0, 0.0])]), vec![0]);
        assert_eq!(t.update(50.0, &[Some([0.0, 0.0, 0.0])]), vec![1], "expired");
        assert_eq!(t.update(5.0, &[Some([0.0, 0.0, 0.0])]), vec![2], "reset");
        assert_eq!(t.tracks().len(), 1);
        assert_eq!(t.update(6.0, &[Some([f64::NAN, 0.0, 0.0])]), vec![-1]);
    }

    #[test]
    fn bad_config_is_refused() {
        for (gate, timeout) in [(0.0, 1.0), (f64::NAN, 1.0), (0.03, -1.0)] {
            assert!(Tracker::new(TrackerConfig { gate, timeout }).is_err());
        }
    }
}
