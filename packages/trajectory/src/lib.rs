//! The execution core of a `control_msgs/action/FollowJointTrajectory` server that behaves
//! as ros2_control's `joint_trajectory_controller` (JTC), shared by the simulator and the
//! emulated arm driver. A pure library: plain data in, plain data out, time injected.
//!
//! - [`ControllerConfig`] / [`Controller`]: joints, [`JointLimits`], default tolerances
//!   (JTC's `constraints`), rates and flags.
//! - [`Controller::validate_goal`] / [`Controller::validate_goal_at`]: JTC's goal checks
//!   plus joint limits → a [`Plan`] in controller joint order, or a [`GoalRejection`] with
//!   the JTC error code.
//! - [`Plan::sample`]: linear / cubic / quintic interpolation, holding the last point.
//! - [`Execution::update`]: feedback, path / goal tolerance monitoring, success and abort;
//!   [`Execution::cancel`] and [`Execution::replace`] (preemption).
//! - [`Outcome`]: the `FollowJointTrajectory_Result` of every way a goal ends.
//! - [`point_to_point`]: the one-point moves the servo and the row inspector send, and how
//!   long they take.
//!
//! ```
//! use interfaces::control_msgs::action::{FollowJointTrajectory_Goal, FollowJointTrajectory_Result};
//! use interfaces::trajectory_msgs::msg::JointTrajectoryPoint;
//! use trajectory::{Controller, ControllerConfig, JointLimits, Status, secs_to_duration};
//!
//! let config = ControllerConfig::new(
//!     vec!["j1".into(), "j2".into()],
//!     vec![JointLimits::new(-2.0, 2.0, 1.0); 2],
//! )
//! .with_all_joint_constraints(0.1, 0.01)
//! .with_goal_time(0.5);
//! let controller = Controller::new(config).unwrap();
//!
//! let mut goal = FollowJointTrajectory_Goal::default();
//! goal.trajectory.joint_names = vec!["j2".into(), "j1".into()];
//! goal.trajectory.points = vec![JointTrajectoryPoint {
//!     positions: vec![0.5, -0.5],
//!     time_from_start: secs_to_duration(2.0),
//!     ..Default::default()
//! }];
//! let plan = controller.validate_goal(&goal, &[0.0, 0.0]).unwrap();
//! let mut execution = controller.execute(plan, 0.0);
//! let mut t = 0.0;
//! let result = loop {
//!     let desired = execution.setpoint(t); // command this; here the arm follows perfectly
//!     match execution.update(t, &desired.positions, &desired.velocities).unwrap() {
//!         Status::Executing(_feedback) => t += 0.01,
//!         Status::Succeeded(result) | Status::Aborted(result) => break result,
//!         Status::Idle => unreachable!(),
//!     }
//! };
//! assert_eq!(result.error_code, FollowJointTrajectory_Result::SUCCESSFUL);
//! ```

mod config;
mod error;
mod execution;
mod outcome;
mod plan;
pub mod point_to_point;
mod spline;
mod time;
mod tolerance;
mod validate;

pub use config::{Constraints, Controller, ControllerConfig, JointConstraints, JointLimits};
pub use error::Error;
pub use execution::{Execution, Status};
pub use outcome::Outcome;
pub use plan::{Knot, Plan, State};
pub use point_to_point::{move_duration, point_to_point_goal};
pub use spline::Interpolation;
pub use time::{duration_to_secs, secs_to_duration, secs_to_time, time_to_secs};
pub use tolerance::{ERASE, Quantity, StateTolerance, Tolerances, Violation};
pub use validate::GoalRejection;
