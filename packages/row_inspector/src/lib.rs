//! `row_inspector`: the `InspectRow` action (`/inspect_row`). For a goal it plans the stops
//! from the arm's reach (the URDF), drives the base to each through Nav2's
//! `navigate_to_pose`, looks over its stretch of the row with the arm
//! (`/arm_controller/follow_joint_trajectory`, berries from `/strawberry/widest_regions`),
//! inspects each berry the arm reaches through `/inspect` (one goal per berry, by its point),
//! keeps the berry map in `odom` (from `/odom`), publishes it on `/row/berry_map` and as RViz /
//! Foxglove markers on `/row/berry_markers`, and writes the grower's report. The inspection
//! itself is `row_inspection::inspect_row`, the code `row_eval` measures.
//!
//! [`node::RowInspectorNode`] is the node's logic as a component; the inspection runs on its
//! worker thread in lockstep (see `worker`). A goal succeeds when at least one stop was
//! reached; a cancel ends it CANCELED after the base, the servo or the arm has stopped.

mod messages;
pub mod node;
pub mod params;
mod worker;

pub use node::{Input, RowInspectorNode};
pub use params::{Method, Params};
