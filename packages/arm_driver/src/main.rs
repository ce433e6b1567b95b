//! The RV-2AJ as a ROS 2 node, without the simulator: `/joint_states`, `/tf` (the arm's joints
//! through the URDF), optionally `/robot_description` and `/tf_static`, the
//! `control_msgs/action/FollowJointTrajectory` server on `/arm_controller/follow_joint_trajectory`
//! and the streamed command topic `/arm_controller/joint_trajectory`, both as ros2_control's
//! joint trajectory controller offers them, with a watchdog (`command_timeout`) that stops and
//! holds the arm when the command stream dies. The arm itself is a backend
//! ([`arm_driver::ArmBackend`]); `emulated` is the one without hardware. The logic is
//! [`arm_driver::node::ArmDriverNode`]; this file wires it to DDS.

use anyhow::Context as _;
use arm_driver::node::{ArmDriverNode, Params};
use node_runtime::{Executor, Node};

fn main() -> anyhow::Result<()> {
    let node = Node::<Params>::init("arm_driver").context("starting the arm driver")?;
    let component = ArmDriverNode::new(node.params().get())?;
    Executor::new(node, component)?.spin()?;
    tracing::info!("shutting down");
    Ok(())
}
