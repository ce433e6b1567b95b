//! `camera_driver`: an emulated RealSense D435 on ROS 2, with realsense-ros 4.x's topics,
//! frames, QoS and stream-profile parameters, replaying an image folder or a rosbag2 MCAP
//! recording (see the crate docs in lib.rs and packages/camera_driver/README.md): its
//! [`camera_driver::node::CameraDriverNode`] component on the DDS executor.

use anyhow::Context as _;
use camera_driver::node::{CameraDriverNode, Params};
use node_runtime::{Executor, Node, RuntimeError};

fn main() -> anyhow::Result<()> {
    let node = Node::<Params>::init("camera_driver").context("starting camera_driver")?;
    let driver = CameraDriverNode::new(node.params().get()).context("opening the source")?;
    let executor = Executor::new(node, driver).context("wiring camera_driver to DDS")?;
    match executor.spin() {
        Ok(_) => Ok(()),
        Err(RuntimeError::Stopped(reason)) => anyhow::bail!("{reason}"),
        Err(e) => Err(e).context("running camera_driver"),
    }
}
