//! The servo node: its [`servo::ServoNode`] component on the DDS executor.

use anyhow::Context as _;
use node_runtime::{Executor, Node};
use servo::{Params, ServoNode};
use servoing::OnnxAccuracyModel;

fn main() -> anyhow::Result<()> {
    let node = Node::<Params>::init("servo").context("starting the servo node")?;
    let params = node.params().get();
    let model = if params.model_path.is_empty() {
        tracing::warn!("no model_path: GBS and NGVS goals will be refused");
        None
    } else {
        Some(
            OnnxAccuracyModel::load(&params.model_path, 2)
                .with_context(|| format!("loading the accuracy model {}", params.model_path))?,
        )
    };
    let kinematics =
        kinematics::Kinematics::load_default().context("loading the arm's kinematics")?;
    let servo = ServoNode::new(params, model, kinematics).map_err(anyhow::Error::msg)?;
    let executor = Executor::new(node, servo).context("wiring the servo to DDS")?;
    tracing::info!("servo up: /inspect ready");
    executor.spin().context("running the servo")?;
    tracing::info!("shut down");
    Ok(())
}
