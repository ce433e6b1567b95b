//! `widest_region`: subscribes the detector's `/strawberry/detections`, the colour image and
//! aligned depth it was computed on (matched by stamp), camera_info and TF; publishes
//! `/strawberry/widest_regions` (strawberry_interfaces/msg/WidestRegionArray: pixel, camera-
//! frame point and `base_link` point per berry, or the reason it has none) and markers. The
//! logic is [`widest_region::node::WidestRegionNode`]; this file wires it to DDS.

use anyhow::Context;
use node_runtime::{Executor, Node};
use widest_region::node::{Params, WidestRegionNode};

fn main() -> anyhow::Result<()> {
    let node = Node::<Params>::init("widest_region").context("starting the widest_region node")?;
    let component = WidestRegionNode::new(node.params().get())?;
    Executor::new(node, component)?.spin()?;
    Ok(())
}
