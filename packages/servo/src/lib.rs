//! The `/inspect` action server (`strawberry_interfaces/action/Inspect`). For the listed
//! track ids, or every ripe and unripe berry in view (thesis §4.1), one after another:
//! multi-step PBVS to the widest region with nearest-Euclidean 3D tracking (§4.6.4), then GBS
//! (§4.6.5) or NGVS (§4.6.6) on the accuracy model, then a spectrometer reading. The
//! servoing logic is the `servoing` crate's; [`node::ServoNode`] wires it to ROS as a
//! component:
//!
//! - in: `/strawberry/widest_regions`, `/joint_states`, `/spectrometer/reading`, the colour
//!   image and its camera_info (the model's view);
//! - out: `control_msgs/action/FollowJointTrajectory` goals on
//!   `/arm_controller/follow_joint_trajectory` (the sim or `arm_driver`), IK by `kinematics`.
//!
//! Feedback every iteration; cancel, preemption and shutdown stop the arm (the running
//! trajectory goal is canceled) within one tick; a result per berry (unreachable and lost
//! berries say why). A goal succeeds when at least one berry was read; one where none was
//! ends ABORTED with the reasons.

pub mod node;
pub mod params;
mod worker;

pub use node::{Input, ServoNode};
pub use params::Params;
