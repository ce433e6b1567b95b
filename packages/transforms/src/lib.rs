//! A tf2-style buffer: feed it `/tf` and `/tf_static` (tf2_msgs/TFMessage), look up the pose of
//! one frame in another at a stamp. Timed transforms keep a short history per child frame and
//! are interpolated between the two nearest stamps (linear position, slerp rotation), as tf2's
//! `lookupTransform` does; static ones hold for all time.

use std::collections::{HashMap, VecDeque};

use interfaces::builtin_interfaces::msg::Time;
use interfaces::geometry_msgs::msg::{self, Point, Pose, Transform, TransformStamped};
use interfaces::std_msgs::msg::Header;
use nalgebra::{Isometry3, Quaternion, Translation3, UnitQuaternion};

#[derive(Debug, thiserror::Error, PartialEq)]
pub enum TfError {
    #[error("no transform chain connects {target} and {source_frame} (frames known: {known})")]
    Unconnected {
        target: String,
        source_frame: String,
        known: String,
    },
    #[error(
        "transform {parent} -> {child}: no data within {tolerance_ms} ms of the stamp (history covers {from_s:.3}..{to_s:.3} s)"
    )]
    OutOfRange {
        parent: String,
        child: String,
        tolerance_ms: f64,
        from_s: f64,
        to_s: f64,
    },
}

#[derive(Debug, Clone)]
struct Edge {
    parent: String,
    /// (stamp ns, parent_T_child), oldest first; one entry with stamp 0 for static edges.
    history: VecDeque<(i64, Isometry3<f64>)>,
    is_static: bool,
}

/// The buffer.
#[derive(Debug, Clone)]
pub struct TfBuffer {
    edges: HashMap<String, Edge>,
    history_ns: i64,
    /// How far a lookup may fall outside the history and still use its nearest end.
    tolerance_ns: i64,
}

impl Default for TfBuffer {
    fn default() -> Self {
        TfBuffer::new(10.0, 0.2)
    }
}

/// A `geometry_msgs/Pose` as an isometry.
pub fn pose_isometry(p: &Pose) -> Isometry3<f64> {
    let (t, r) = (&p.position, &p.orientation);
    Isometry3::from_parts(
        Translation3::new(t.x, t.y, t.z),
        UnitQuaternion::from_quaternion(Quaternion::new(r.w, r.x, r.y, r.z)),
    )
}

/// An isometry as a `geometry_msgs/Pose` (the inverse of [`pose_isometry`]).
pub fn pose_msg(iso: &Isometry3<f64>) -> Pose {
    let t = iso.translation.vector;
    let r = iso.rotation.quaternion();
    Pose {
        position: Point {
            x: t.x,
            y: t.y,
            z: t.z,
        },
        orientation: interfaces::geometry_msgs::msg::Quaternion {
            x: r.i,
            y: r.j,
            z: r.k,
            w: r.w,
        },
    }
}

/// parent_T_child of a message.
pub fn isometry(t: &TransformStamped) -> Isometry3<f64> {
    let tr = &t.transform.translation;
    let r = &t.transform.rotation;
    Isometry3::from_parts(
        Translation3::new(tr.x, tr.y, tr.z),
        UnitQuaternion::from_quaternion(Quaternion::new(r.w, r.x, r.y, r.z)),
    )
}

/// The message of parent_T_child `iso` (the inverse of [`isometry`]).
pub fn transform_stamped(
    stamp: &Time,
    parent: &str,
    child: &str,
    iso: &Isometry3<f64>,
) -> TransformStamped {
    let t = iso.translation.vector;
    let q = iso.rotation.quaternion();
    TransformStamped {
        header: Header {
            stamp: stamp.clone(),
            frame_id: parent.to_owned(),
        },
        child_frame_id: child.to_owned(),
        transform: Transform {
            translation: msg::Vector3 {
                x: t.x,
                y: t.y,
                z: t.z,
            },
            rotation: msg::Quaternion {
                x: q.i,
                y: q.j,
                z: q.k,
                w: q.w,
            },
        },
    }
}

/// The largest displacement between `a` and `b` of a point within `reach_m` of the frame's
/// origin: |Δt| + `reach_m`·angle(Δq) (an upper bound, exact for a point on the rotation's
/// plane).
pub fn motion(a: &Isometry3<f64>, b: &Isometry3<f64>, reach_m: f64) -> f64 {
    let dt = (a.translation.vector - b.translation.vector).norm();
    let angle = a.rotation.angle_to(&b.rotation);
    dt + reach_m * angle
}

fn strip(frame: &str) -> &str {
    frame.trim_start_matches('/')
}

impl TfBuffer {
    /// Keep `history_s` seconds of timed transforms; accept lookups up to `tolerance_s` past
    /// either end of the history.
    pub fn new(history_s: f64, tolerance_s: f64) -> TfBuffer {
        TfBuffer {
            edges: HashMap::new(),
            history_ns: (history_s * 1e9) as i64,
            tolerance_ns: (tolerance_s * 1e9) as i64,
        }
    }

    pub fn insert(&mut self, t: &TransformStamped, is_static: bool) {
        let child = strip(&t.child_frame_id).to_string();
        let parent = strip(&t.header.frame_id).to_string();
        if child.is_empty() || parent.is_empty() || child == parent {
            return;
        }
        let stamp = t.header.stamp.sec as i64 * 1_000_000_000 + t.header.stamp.nanosec as i64;
        let pose = isometry(t);
        let edge = self.edges.entry(child).or_insert_with(|| Edge {
            parent: parent.clone(),
            history: VecDeque::new(),
            is_static,
        });
        if edge.parent != parent || edge.is_static != is_static {
            // A frame re-parented (or turned static): start over, as tf2 does.
            edge.parent = parent;
            edge.is_static = is_static;
            edge.history.clear();
        }
        if is_static {
            edge.history.clear();
            edge.history.push_back((0, pose));
            return;
        }
        let at = edge.history.partition_point(|(s, _)| *s <= stamp);
        if at > 0 && edge.history[at - 1].0 == stamp {
            edge.history[at - 1].1 = pose;
        } else {
            edge.history.insert(at, (stamp, pose));
        }
        let newest = edge.history.back().map(|(s, _)| *s).unwrap_or(stamp);
        while edge
            .history
            .front()
            .is_some_and(|(s, _)| newest - s > self.history_ns)
        {
            edge.history.pop_front();
        }
    }

    pub fn insert_all(&mut self, transforms: &[TransformStamped], is_static: bool) {
        for t in transforms {
            self.insert(t, is_static);
        }
    }

    pub fn frames(&self) -> Vec<String> {
        let mut f: Vec<String> = self
            .edges
            .iter()
            .flat_map(|(c, e)| [c.clone(), e.parent.clone()])
            .collect();
        f.sort();
        f.dedup();
        f
    }

    fn edge_at(
        &self,
        child: &str,
        stamp: i64,
        tolerance_ns: i64,
    ) -> Result<Isometry3<f64>, TfError> {
        let e = &self.edges[child];
        if e.is_static {
            return Ok(e.history[0].1);
        }
        let h = &e.history;
        let (first, last) = (h.front().expect("non-empty"), h.back().expect("non-empty"));
        // stamp 0 means "latest", as in tf2.
        if stamp == 0 || (stamp > last.0 && stamp - last.0 <= tolerance_ns) {
            return Ok(last.1);
        }
        if stamp < first.0 && first.0 - stamp <= tolerance_ns {
            return Ok(first.1);
        }
        if stamp < first.0 || stamp > last.0 {
            return Err(TfError::OutOfRange {
                parent: e.parent.clone(),
                child: child.to_string(),
                tolerance_ms: tolerance_ns as f64 / 1e6,
                from_s: first.0 as f64 / 1e9,
                to_s: last.0 as f64 / 1e9,
            });
        }
        let i = h.partition_point(|(s, _)| *s < stamp);
        let (s1, p1) = h[i];
        if s1 == stamp || i == 0 {
            return Ok(p1);
        }
        let (s0, p0) = h[i - 1];
        let t = (stamp - s0) as f64 / (s1 - s0) as f64;
        Ok(p0.lerp_slerp(&p1, t))
    }

    /// root_T_frame and the chain's root.
    fn to_root(
        &self,
        frame: &str,
        stamp: i64,
        tolerance_ns: i64,
    ) -> Result<(String, Isometry3<f64>), TfError> {
        let mut pose = Isometry3::identity();
        let mut current = frame.to_string();
        for _ in 0..64 {
            match self.edges.get(&current) {
                Some(e) => {
                    pose = self.edge_at(&current, stamp, tolerance_ns)? * pose;
                    current = e.parent.clone();
                }
                None => return Ok((current, pose)),
            }
        }
        Ok((current, pose))
    }

    /// target_T_source at `stamp_ns` (0 = latest): maps points in `source` into `target`.
    pub fn lookup(
        &self,
        target: &str,
        source: &str,
        stamp_ns: i64,
    ) -> Result<Isometry3<f64>, TfError> {
        self.lookup_with(target, source, stamp_ns, self.tolerance_ns)
    }

    /// How far `frame` moved in `fixed` between two stamps: the largest displacement of a
    /// point of `frame` within `reach_m` of its origin (translation plus `reach_m` times the
    /// rotation angle). Both stamps must lie inside the history: a lookup that would use the
    /// history's end for a later stamp cannot tell a still frame from one whose news is late.
    pub fn motion_between(
        &self,
        fixed: &str,
        frame: &str,
        stamps_ns: (i64, i64),
        reach_m: f64,
    ) -> Result<f64, TfError> {
        let a = self.lookup_with(fixed, frame, stamps_ns.0.max(1), 0)?;
        let b = self.lookup_with(fixed, frame, stamps_ns.1.max(1), 0)?;
        Ok(motion(&a, &b, reach_m))
    }

    fn lookup_with(
        &self,
        target: &str,
        source: &str,
        stamp_ns: i64,
        tolerance_ns: i64,
    ) -> Result<Isometry3<f64>, TfError> {
        let (target, source) = (strip(target), strip(source));
        if target == source {
            return Ok(Isometry3::identity());
        }
        let (root_t, target_pose) = self.to_root(target, stamp_ns, tolerance_ns)?;
        let (root_s, source_pose) = self.to_root(source, stamp_ns, tolerance_ns)?;
        if root_t != root_s {
            return Err(TfError::Unconnected {
                target: target.to_string(),
                source_frame: source.to_string(),
                known: self.frames().join(", "),
            });
        }
        Ok(target_pose.inverse() * source_pose)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn tf(parent: &str, child: &str, sec: i32, x: f64, yaw: f64) -> TransformStamped {
        let iso = Isometry3::from_parts(
            Translation3::new(x, 0.0, 0.0),
            UnitQuaternion::from_euler_angles(0.0, 0.0, yaw),
        );
        transform_stamped(&Time { sec, nanosec: 0 }, parent, child, &iso)
    }

    #[test]
    fn motion_between_stamps_counts_translation_and_rotation_inside_the_history_only() {
        let mut buf = TfBuffer::new(10.0, 0.2);
        buf.insert(&tf("base", "cam", 1, 0.0, 0.0), false);
        buf.insert(&tf("base", "cam", 2, 0.0, 0.0), false);
        buf.insert(&tf("base", "cam", 3, 0.01, 0.1), false);
        let s = |sec: f64| (sec * 1e9) as i64;
        let still = buf
            .motion_between("base", "cam", (s(1.0), s(2.0)), 0.3)
            .unwrap();
        assert!(still < 1e-12, "{still}");
        let moved = buf
            .motion_between("base", "cam", (s(2.0), s(3.0)), 0.3)
            .unwrap();
        assert!((moved - (0.01 + 0.3 * 0.1)).abs() < 1e-9, "{moved}");
        // Past the newest transform the frame may have moved: no answer, not "still".
        assert!(
            buf.motion_between("base", "cam", (s(3.0), s(3.1)), 0.3)
                .is_err()
        );
        assert!(
            buf.lookup("base", "cam", s(3.1)).is_ok(),
            "lookup keeps its tolerance"
        );
    }

    #[test]
    fn a_message_and_its_isometry_round_trip() {
        let iso = Isometry3::from_parts(
            Translation3::new(0.1, -0.2, 0.3),
            UnitQuaternion::from_euler_angles(0.4, -0.5, 0.6),
        );
        let t = transform_stamped(&Time { sec: 3, nanosec: 7 }, "world", "camera", &iso);
        assert_eq!(
            (t.header.frame_id.as_str(), t.child_frame_id.as_str()),
            ("world", "camera")
        );
        assert_eq!((t.header.stamp.sec, t.header.stamp.nanosec), (3, 7));
        let back = isometry(&t);
        assert!((back.translation.vector - iso.translation.vector).norm() < 1e-15);
        assert!(back.rotation.angle_to(&iso.rotation) < 1e-12);
    }

    #[test]
    fn chains_compose_and_invert() {
        let mut b = TfBuffer::default();
        b.insert(&tf("base_link", "arm", 0, 1.0, 0.0), true);
        b.insert(
            &tf("arm", "camera", 0, 0.5, std::f64::consts::FRAC_PI_2),
            true,
        );
        let t = b.lookup("base_link", "camera", 0).unwrap();
        let p = t * nalgebra::Point3::new(1.0, 0.0, 0.0);
        assert!((p - nalgebra::Point3::new(1.5, 1.0, 0.0)).norm() < 1e-12);
        let back = b.lookup("camera", "base_link", 0).unwrap() * p;
        assert!((back - nalgebra::Point3::new(1.0, 0.0, 0.0)).norm() < 1e-12);
        assert!(matches!(
            b.lookup("base_link", "nowhere", 0),
            Err(TfError::Unconnected { .. })
        ));
    }

    #[test]
    fn timed_transforms_interpolate_and_refuse_stale_stamps() {
        let mut b = TfBuffer::new(10.0, 0.1);
        b.insert(&tf("odom", "base", 10, 0.0, 0.0), false);
        b.insert(&tf("odom", "base", 12, 2.0, 0.0), false);
        let mid = b.lookup("odom", "base", 11_000_000_000).unwrap();
        assert!((mid.translation.x - 1.0).abs() < 1e-12);
        assert!(matches!(
            b.lookup("odom", "base", 5_000_000_000),
            Err(TfError::OutOfRange { .. })
        ));
        assert!((b.lookup("odom", "base", 0).unwrap().translation.x - 2.0).abs() < 1e-12);
        // Slightly past the newest: tolerated.
        assert!(b.lookup("odom", "base", 12_050_000_000).is_ok());
    }
}
