//! The simulator as a ROS 2 node. It publishes what the real robot's drivers would — the
//! RealSense D435 topics (realsense-ros 4.x names), `/joint_states`, `/tf`, `/tf_static`,
//! `/robot_description`, a `FollowJointTrajectory` server as ros2_control's JTC offers it —
//! plus `/clock`, the emulated spectrometer and sim-only ground truth and control services.
//!
//! Time is the simulation's: physics advances in 10 ms control ticks, paced at `rate_factor`
//! × real time (0: as fast as the CPU allows); every sensor is stamped with sim time, so nodes
//! with `use_sim_time` see a consistent world whatever the pace.
//!
//! [`node::SimNode`] is the node's logic as a component; `main.rs` puts it on the DDS
//! executor.

pub mod base;
pub mod messages;
pub mod node;
pub mod params;

pub use node::{Input, SimNode};
pub use params::Params;
