//! `base_driver`: the base's straight moves along the aisle as Nav2's
//! `nav2_msgs/action/NavigateToPose` on `navigate_to_pose`, driven on `/odom` with `/cmd_vel`
//! (what a real Thorvald running Nav2 accepts as is; here it stands in for Nav2 over the sim's
//! base). Goal tolerance, cancel (the base stops at once), a newer goal preempts the running
//! one, and a clear abort when the goal leaves the aisle, the base is blocked or `/odom` goes
//! silent. The result's `error_code` is one of [`base_driver::node::codes`] (Jazzy defines
//! only NONE = 0). The logic is [`base_driver::node::BaseDriverNode`]; this file wires it.

use anyhow::Context as _;
use base_driver::node::{BaseDriverNode, Params};
use node_runtime::{Executor, Node};

fn main() -> anyhow::Result<()> {
    let node = Node::<Params>::init("base_driver").context("starting the base driver")?;
    let component = BaseDriverNode::new(node.params().get()).map_err(anyhow::Error::msg)?;
    tracing::info!("base driver up: navigate_to_pose on /odom and /cmd_vel");
    Executor::new(node, component)?.spin()?;
    Ok(())
}
