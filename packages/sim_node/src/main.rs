//! The simulator node: its [`sim_node::SimNode`] component on the DDS executor.

use anyhow::Context as _;
use node_runtime::{Executor, Node};
use sim_node::{Params, SimNode};

fn main() -> anyhow::Result<()> {
    let node = Node::<Params>::init("sim").context("starting the sim node")?;
    let sim = SimNode::new(node.params().get())?;
    let executor = Executor::new(node, sim).context("wiring the sim to DDS")?;
    executor.spin().context("running the sim")?;
    Ok(())
}
