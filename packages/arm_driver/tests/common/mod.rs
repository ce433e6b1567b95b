//! What the arm driver's test files share: one-point trajectories and goals for the arm.

use interfaces::control_msgs::action::FollowJointTrajectory_Goal;
use interfaces::trajectory_msgs::msg::{JointTrajectory, JointTrajectoryPoint};
use robot_description::ARM_JOINTS;
use trajectory::secs_to_duration;

/// One point: the arm at `target` after `seconds`.
pub fn trajectory(target: [f64; 5], seconds: f64) -> JointTrajectory {
    JointTrajectory {
        joint_names: ARM_JOINTS.iter().map(|s| (*s).to_owned()).collect(),
        points: vec![JointTrajectoryPoint {
            positions: target.to_vec(),
            time_from_start: secs_to_duration(seconds),
            ..Default::default()
        }],
        ..Default::default()
    }
}

pub fn goal(target: [f64; 5], seconds: f64) -> FollowJointTrajectory_Goal {
    FollowJointTrajectory_Goal {
        trajectory: trajectory(target, seconds),
        ..Default::default()
    }
}
