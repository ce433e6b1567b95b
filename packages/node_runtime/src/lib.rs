//! The node runtime every node of the stack uses, over ros2-client / rustdds.
//!
//! - the ROS 2 command line ([`args`]);
//! - typed parameters from YAML files and `-p`, served over the six standard parameter
//!   services in both rmw request mappings ([`params`], [`param_services`]);
//! - `ROS_DOMAIN_ID`, `use_sim_time` with a `rosgraph_msgs/msg/Clock` subscription ([`clock`]);
//! - `/rosout` plus `tracing` to stderr ([`logging`]);
//! - the QoS table ([`qos`]); services and actions that answer rmw_cyclonedds and
//!   rmw_fastrtps clients alike ([`service`], [`action`]); clean SIGINT / SIGTERM shutdown;
//! - errors in a running loop counted and logged, never fatal ([`transient`]);
//! - components, a node's logic without the middleware ([`component`]), and their two
//!   drivers: over DDS ([`executor`]) and in-process on a mock clock ([`harness`]).

pub mod action;
pub mod action_client;
pub mod args;
pub mod clock;
pub mod component;
pub mod domain_lease;
pub mod executor;
pub mod harness;
pub mod image_transport;
pub mod lockstep;
pub mod logging;
mod node;
pub mod param_client;
pub mod param_services;
pub mod params;
pub mod qos;
pub mod raw;
pub mod service;
pub mod transient;

pub use action::{ActionEvent, ActionServer, GoalId};
pub use action_client::{ActionClient, CancelError, ClientTiming, GoalState};
pub use args::RosArgs;
pub use clock::Clock;
pub use component::{Component, Context, Output, Ports};
pub use executor::Executor;
pub use harness::{Fed, Harness, TopicMessage};
pub use node::{Node, rate_sleep, request_shutdown, shutdown_requested};
pub use params::{NodeParams, Parameters};
pub use qos::QosClass;
pub use ros2_client::{Publisher, Subscription};
pub use service::{DualServer, RequestId, ServiceServer};
pub use transient::TransientErrors;

/// A failed DDS or ROS 2 call as a [`RuntimeError::DdsCall`] that keeps its error.
pub(crate) fn dds_call(
    what: impl Into<String>,
    source: impl std::error::Error + Send + Sync + 'static,
) -> RuntimeError {
    RuntimeError::DdsCall {
        what: what.into(),
        source: Box::new(source),
    }
}

/// Parameters for a node that has none of its own.
#[derive(Debug, Clone, Default, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields)]
pub struct NoParams {}
impl NodeParams for NoParams {}

#[derive(Debug, thiserror::Error)]
pub enum RuntimeError {
    #[error("command line: {0}")]
    Args(String),
    #[error("parameters: {0}")]
    Params(String),
    /// A parameter file, or a `-p` value, that could not be read or parsed.
    #[error("parameters: {what}: {source}")]
    ParamSource {
        what: String,
        #[source]
        source: Box<dyn std::error::Error + Send + Sync>,
    },
    /// A message that did not decode as its type.
    #[error("decode: {what}: {source}")]
    Cdr {
        what: String,
        #[source]
        source: interfaces::cdr::CdrError,
    },
    #[error("name: {0}")]
    Name(String),
    /// A state the runtime refused (no such goal, an answer given twice, an endpoint not made).
    #[error("DDS: {0}")]
    Dds(String),
    /// A DDS or ROS 2 call failed; its error is the source (and is shown, for logs that print
    /// only the top error).
    #[error("DDS: {what}: {source}")]
    DdsCall {
        what: String,
        #[source]
        source: Box<dyn std::error::Error + Send + Sync>,
    },
    /// An operating-system call of the runtime failed (the readiness poll).
    #[error("{what}: {source}")]
    Io {
        what: String,
        #[source]
        source: std::io::Error,
    },
    #[error("decode: {0}")]
    Decode(String),
    /// The component stopped the node ([`Context::stop_node`]): why.
    #[error("{0}")]
    Stopped(String),
}
