//! The row inspector node: its [`row_inspector::RowInspectorNode`] component on the DDS
//! executor.

use anyhow::Context as _;
use kinematics::Kinematics;
use node_runtime::{Executor, Node};
use row_inspector::{Params, RowInspectorNode};

fn main() -> anyhow::Result<()> {
    let node = Node::<Params>::init("row_inspector").context("starting the row inspector")?;
    let kinematics = Kinematics::load_default().context("loading the URDF's kinematics")?;
    let params = node.params().get();
    let inspector = RowInspectorNode::new(params, kinematics).map_err(anyhow::Error::msg)?;
    let executor = Executor::new(node, inspector).context("wiring the row inspector to DDS")?;
    tracing::info!("row inspector up: /inspect_row");
    executor.spin().context("running the row inspector")?;
    Ok(())
}
