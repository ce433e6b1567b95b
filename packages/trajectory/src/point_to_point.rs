//! One-point moves: the arm goes from where it stands to a joint target and stops there, the
//! way the servo, the row inspector and the simulated robot of the evaluations move it.

use interfaces::control_msgs::action::FollowJointTrajectory_Goal;
use interfaces::trajectory_msgs::msg::{JointTrajectory, JointTrajectoryPoint};

use crate::secs_to_duration;

/// A move never takes less than this, s: short hops still accelerate and stop smoothly.
pub const MIN_MOVE_SECONDS: f64 = 0.3;

/// How long a move from `from` to `to` takes: the slowest joint's travel at `speed_fraction`
/// of its velocity limit (`velocity_limits`, rad/s or m/s, one per joint), at least
/// [`MIN_MOVE_SECONDS`].
pub fn move_duration(
    from: &[f64],
    to: &[f64],
    velocity_limits: &[f64],
    speed_fraction: f64,
) -> f64 {
    from.iter()
        .zip(to)
        .zip(velocity_limits)
        .map(|((a, b), v)| (b - a).abs() / (v * speed_fraction))
        .fold(MIN_MOVE_SECONDS, f64::max)
}

/// A `FollowJointTrajectory` goal that brings `joint_names` to `positions` at rest after
/// `duration` seconds.
pub fn point_to_point_goal(
    joint_names: &[&str],
    positions: &[f64],
    duration: f64,
) -> FollowJointTrajectory_Goal {
    FollowJointTrajectory_Goal {
        trajectory: JointTrajectory {
            joint_names: joint_names.iter().map(|s| (*s).to_owned()).collect(),
            points: vec![JointTrajectoryPoint {
                positions: positions.to_vec(),
                velocities: vec![0.0; positions.len()],
                time_from_start: secs_to_duration(duration),
                ..Default::default()
            }],
            ..Default::default()
        },
        ..Default::default()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_slowest_joint_sets_the_time_and_short_hops_take_the_minimum() {
        let limits = [1.0, 2.0];
        // Joint 1 travels 0.6 rad at 0.5 rad/s: 1.2 s; joint 2 0.6 at 1.0: 0.6 s.
        let t = move_duration(&[0.0, 0.0], &[0.6, -0.6], &limits, 0.5);
        assert!((t - 1.2).abs() < 1e-12, "{t}");
        assert_eq!(
            move_duration(&[0.0, 0.0], &[0.01, 0.0], &limits, 0.5),
            MIN_MOVE_SECONDS
        );
        let goal = point_to_point_goal(&["a", "b"], &[0.6, -0.6], t);
        let point = &goal.trajectory.points[0];
        assert_eq!(goal.trajectory.joint_names, ["a", "b"]);
        assert_eq!(point.positions, [0.6, -0.6]);
        assert_eq!(point.velocities, [0.0, 0.0]);
        assert_eq!(crate::duration_to_secs(&point.time_from_start), 1.2);
    }
}
