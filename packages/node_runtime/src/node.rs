//! The node: one DDS participant (domain from `ROS_DOMAIN_ID`), names resolved with namespace
//! and remaps, parameters and their services, clock, `/rosout`, and shutdown on SIGINT/SIGTERM.

use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex, Once};
use std::time::Duration;

use interfaces::action_msgs::msg::GoalStatusArray;
use interfaces::builtin_interfaces::msg::Time;
use interfaces::rcl_interfaces::msg::{Log, ParameterEvent};
use interfaces::rosgraph_msgs::msg::Clock as ClockMsg;
use interfaces::{RosAction, RosMessage, RosService};
use ros2_client::{Context, ContextOptions, NodeName, NodeOptions, Publisher, Subscription};
use rustdds::TopicKind;

use crate::action::ActionServer;
use crate::args::RosArgs;
use crate::clock::Clock;
use crate::param_services::ParamServices;
use crate::params::{NodeParams, Parameters};
use crate::qos::QosClass;
use crate::service::ServiceServer;
use crate::{RuntimeError, logging};

static SHUTDOWN: AtomicBool = AtomicBool::new(false);
static SIGNALS: Once = Once::new();

/// Whether SIGINT / SIGTERM arrived (or [`request_shutdown`] was called).
pub fn shutdown_requested() -> bool {
    SHUTDOWN.load(Ordering::SeqCst)
}

pub fn request_shutdown() {
    SHUTDOWN.store(true, Ordering::SeqCst);
}

pub struct Node<P: NodeParams> {
    context: Context,
    ros_node: ros2_client::Node,
    name: String,
    namespace: String,
    remaps: Vec<(String, String)>,
    params: Parameters<P>,
    clock: Clock,
    args: Vec<String>,
    background_running: Arc<AtomicBool>,
    /// Served on the background thread until a driver takes them to its own thread.
    param_services: Arc<Mutex<Option<ParamServices<P>>>>,
}

impl<P: NodeParams> Node<P> {
    /// A node from the process's command line (`std::env::args`).
    pub fn init(default_name: &str) -> Result<Self, RuntimeError> {
        Self::from_args(default_name, std::env::args().skip(1))
    }

    /// A node from explicit arguments (without the program name), on the domain of
    /// `ROS_DOMAIN_ID` (0 when unset), as rcl does.
    pub fn from_args<I, S>(default_name: &str, args: I) -> Result<Self, RuntimeError>
    where
        I: IntoIterator<Item = S>,
        S: Into<String>,
    {
        Self::build(default_name, args, None)
    }

    /// As [`Self::from_args`] on domain `domain_id`, whatever the environment says (tests and
    /// tools that run several graphs in one process).
    pub fn in_domain<I, S>(
        default_name: &str,
        args: I,
        domain_id: u16,
    ) -> Result<Self, RuntimeError>
    where
        I: IntoIterator<Item = S>,
        S: Into<String>,
    {
        Self::build(default_name, args, Some(domain_id))
    }

    fn build<I, S>(
        default_name: &str,
        args: I,
        domain_id: Option<u16>,
    ) -> Result<Self, RuntimeError>
    where
        I: IntoIterator<Item = S>,
        S: Into<String>,
    {
        let (ros_args, rest) = RosArgs::parse(args)?;
        logging::init(ros_args.log_level.as_deref());
        SIGNALS.call_once(|| {
            if let Err(e) = ctrlc::set_handler(request_shutdown) {
                tracing::warn!("no SIGINT/SIGTERM handler: {e}");
            }
        });

        let name = ros_args
            .node_name
            .clone()
            .unwrap_or_else(|| default_name.to_owned());
        let namespace = normalise_namespace(ros_args.namespace.as_deref().unwrap_or("/"));
        let params = Parameters::<P>::load(&ros_args, &namespace, &name)?;

        // ros2-client ignores ROS_DOMAIN_ID; rcl reads it, so do we.
        let domain_id = match domain_id {
            Some(d) if d <= 232 => d,
            Some(d) => {
                return Err(RuntimeError::Args(format!(
                    "domain id must be 0..=232, got {d}"
                )));
            }
            None => match std::env::var("ROS_DOMAIN_ID") {
                Ok(v) if !v.trim().is_empty() => v
                    .trim()
                    .parse::<u16>()
                    .ok()
                    .filter(|d| *d <= 232)
                    .ok_or_else(|| {
                        RuntimeError::Args(format!("ROS_DOMAIN_ID must be 0..=232, got '{v}'"))
                    })?,
                _ => 0,
            },
        };
        let context = Context::with_options(ContextOptions::new().domain_id(domain_id))
            .map_err(|e| crate::dds_call(format!("participant on domain {domain_id}"), e))?;
        let node_name =
            NodeName::new(&namespace, &name).map_err(|e| RuntimeError::Name(format!("{e:?}")))?;
        // Our own parameter services, rosout and clock replace the crate's (one mapping only,
        // wrong clock type).
        let options = NodeOptions::new()
            .enable_rosout(false)
            .start_parameter_services(false);
        let ros_node = context
            .new_node(node_name, options)
            .map_err(|e| crate::dds_call(format!("node {name}"), e))?;
        // No ros2-client spinner: it subscribes `/clock` as builtin_interfaces/Time (a second,
        // wrongly typed topic in our participant) and we use none of its graph events.
        let clock = Clock::new(params.use_sim_time());
        let mut node = Node {
            context,
            ros_node,
            name,
            namespace,
            remaps: ros_args.remaps.clone(),
            params,
            clock,
            args: rest,
            background_running: Arc::new(AtomicBool::new(true)),
            param_services: Arc::new(Mutex::new(None)),
        };
        if !ros_args.disable_rosout {
            let rosout = node.publisher::<Log>("/rosout", QosClass::Rosout)?;
            logging::attach_rosout(rosout, &node.fully_qualified_name(), node.clock.clone());
        }
        node.start_background()?;
        tracing::info!(
            "node {} up on ROS_DOMAIN_ID {domain_id}{}",
            node.fully_qualified_name(),
            if node.clock.use_sim_time() {
                " (sim time)"
            } else {
                ""
            }
        );
        Ok(node)
    }

    /// Parameter services and the `/clock` subscription, served on their own thread.
    fn start_background(&mut self) -> Result<(), RuntimeError> {
        let events =
            self.publisher::<ParameterEvent>("/parameter_events", QosClass::ParameterEvents)?;
        let fqn = self.fully_qualified_name();
        let services = ParamServices::new(
            &mut self.ros_node,
            &fqn,
            self.params.clone(),
            self.clock.clone(),
            events,
        )?;
        *lock(&self.param_services) = Some(services);
        let services = Arc::clone(&self.param_services);
        let clock_sub = self.subscription::<ClockMsg>("/clock", QosClass::Clock)?;
        let clock = self.clock.clone();
        let params = self.params.clone();
        let running = Arc::clone(&self.background_running);
        std::thread::Builder::new()
            .name("ros-params-clock".into())
            .spawn(move || {
                while running.load(Ordering::Relaxed) {
                    let mut busy = lock(&services).as_mut().is_some_and(|s| s.poll() > 0);
                    clock.set_use_sim_time(params.use_sim_time());
                    while let Ok(Some((msg, _))) = clock_sub.take() {
                        clock.on_clock(&msg.clock);
                        busy = true;
                    }
                    if !busy {
                        std::thread::sleep(Duration::from_millis(5));
                    }
                }
            })
            .map_err(|source| RuntimeError::Io {
                what: "starting the parameter and clock thread".into(),
                source,
            })?;
        Ok(())
    }

    pub fn name(&self) -> &str {
        &self.name
    }

    pub fn namespace(&self) -> &str {
        &self.namespace
    }

    pub fn fully_qualified_name(&self) -> String {
        if self.namespace == "/" {
            format!("/{}", self.name)
        } else {
            format!("{}/{}", self.namespace, self.name)
        }
    }

    /// Arguments outside `--ros-args`, for the node's own command line.
    pub fn args(&self) -> &[String] {
        &self.args
    }

    pub fn params(&self) -> &Parameters<P> {
        &self.params
    }

    /// The parameter services, taken off the background thread: the caller polls them on
    /// its own thread from now on (a driver that must hand every set to its component
    /// before the reply). `None` once taken.
    pub fn take_param_services(&mut self) -> Option<ParamServices<P>> {
        lock(&self.param_services).take()
    }

    pub fn clock(&self) -> &Clock {
        &self.clock
    }

    pub fn now(&self) -> Time {
        self.clock.now()
    }

    /// False once SIGINT / SIGTERM arrived.
    pub fn ok(&self) -> bool {
        !shutdown_requested()
    }

    pub fn context(&self) -> &Context {
        &self.context
    }

    /// The ros2-client node, for what this runtime does not wrap (clients, graph queries).
    pub fn ros_node(&mut self) -> &mut ros2_client::Node {
        &mut self.ros_node
    }

    /// Resolve a topic or service name as rcl does: `~` is the node, relative names go under
    /// the namespace, then the first matching remap applies.
    pub fn resolve(&self, name: &str) -> String {
        let expand = |n: &str| -> String {
            if let Some(rest) = n.strip_prefix('~') {
                format!("{}{}", self.fully_qualified_name(), rest)
            } else if n.starts_with('/') {
                n.to_owned()
            } else if self.namespace == "/" {
                format!("/{n}")
            } else {
                format!("{}/{n}", self.namespace)
            }
        };
        let resolved = expand(name);
        for (from, to) in &self.remaps {
            if expand(from) == resolved {
                return expand(to);
            }
        }
        resolved
    }

    /// The DDS topic of a resolved ROS name (`rt` prefix, as rmw names them).
    fn dds_topic(
        &self,
        resolved: &str,
        dds_type: &str,
        qos: QosClass,
    ) -> Result<rustdds::Topic, RuntimeError> {
        self.context
            .domain_participant()
            .create_topic(
                format!("rt{resolved}"),
                dds_type.to_owned(),
                &qos.policies(),
                TopicKind::NoKey,
            )
            .map_err(|e| crate::dds_call(format!("topic {resolved}"), e))
    }

    pub fn publisher<T: RosMessage>(
        &mut self,
        name: &str,
        qos: QosClass,
    ) -> Result<Publisher<T>, RuntimeError> {
        let resolved = self.resolve(name);
        let topic = self.dds_topic(&resolved, T::DDS_TYPE_NAME, qos)?;
        self.ros_node
            .create_publisher(&topic, Some(qos.profile()))
            .map_err(|e| crate::dds_call(format!("publisher {resolved}"), e))
    }

    pub fn subscription<T: RosMessage>(
        &mut self,
        name: &str,
        qos: QosClass,
    ) -> Result<Subscription<T>, RuntimeError> {
        let resolved = self.resolve(name);
        let topic = self.dds_topic(&resolved, T::DDS_TYPE_NAME, qos)?;
        self.ros_node
            .create_subscription(&topic, Some(qos.profile()))
            .map_err(|e| crate::dds_call(format!("subscription {resolved}"), e))
    }

    /// A service server answering both rmw request mappings.
    pub fn service<S: RosService>(&mut self, name: &str) -> Result<ServiceServer<S>, RuntimeError> {
        let resolved = self.resolve(name);
        ServiceServer::<S>::new::<S>(&mut self.ros_node, &resolved)
    }

    /// An action server answering both rmw request mappings.
    pub fn action_server<A: RosAction>(
        &mut self,
        name: &str,
    ) -> Result<ActionServer<A>, RuntimeError> {
        let resolved = self.resolve(name);
        let feedback = self.publisher::<A::FeedbackMessage>(
            &format!("{resolved}/_action/feedback"),
            QosClass::Reliable,
        )?;
        let status = self.publisher::<GoalStatusArray>(
            &format!("{resolved}/_action/status"),
            QosClass::ActionStatus,
        )?;
        ActionServer::new(
            resolved,
            &mut self.ros_node,
            &self.context,
            feedback,
            status,
        )
    }
}

impl<P: NodeParams> Drop for Node<P> {
    fn drop(&mut self) {
        self.background_running.store(false, Ordering::Relaxed);
        logging::quiet_dds_teardown();
    }
}

fn lock<T>(m: &Mutex<T>) -> std::sync::MutexGuard<'_, T> {
    m.lock().unwrap_or_else(|p| p.into_inner())
}

impl<P: NodeParams> crate::component::Endpoints for Node<P> {
    fn with_topic(
        &mut self,
        resolved: &str,
        qos: QosClass,
        dds_type: &'static str,
        make: &mut dyn FnMut(&mut ros2_client::Node, &rustdds::Topic) -> Result<(), RuntimeError>,
    ) -> Result<(), RuntimeError> {
        let topic = self.dds_topic(resolved, dds_type, qos)?;
        make(&mut self.ros_node, &topic)
    }

    fn with_node(
        &mut self,
        make: &mut dyn FnMut(&mut ros2_client::Node, &Context) -> Result<(), RuntimeError>,
    ) -> Result<(), RuntimeError> {
        make(&mut self.ros_node, &self.context)
    }
}

fn normalise_namespace(ns: &str) -> String {
    let trimmed = ns.trim_end_matches('/');
    if trimmed.is_empty() {
        "/".to_owned()
    } else if trimmed.starts_with('/') {
        trimmed.to_owned()
    } else {
        format!("/{trimmed}")
    }
}

/// Sleep until `period` has passed since `last`, waking early on shutdown.
pub fn rate_sleep(last: &mut std::time::Instant, period: Duration) {
    let next = *last + period;
    while std::time::Instant::now() < next && !shutdown_requested() {
        std::thread::sleep((next - std::time::Instant::now()).min(Duration::from_millis(20)));
    }
    *last = next.max(std::time::Instant::now() - period);
}
