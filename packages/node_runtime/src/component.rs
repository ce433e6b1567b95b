//! Components: a node's logic without the middleware, in the spirit of copper-rs tasks and
//! dora's node tests. A component declares its input and output topics ([`Ports`]), reacts to
//! inputs, to the end of each batch of inputs, to ticks and to parameter changes, and
//! publishes through a [`Context`] that carries the time. It never sees DDS or the wall
//! clock, so two drivers can run it:
//!
//! - [`crate::executor::Executor`]: over DDS, waking on reader readiness, serving the
//!   parameter services on the component's own thread (a set reaches the component before
//!   the reply), with the node's clock (wall or `/clock`);
//! - [`crate::harness::Harness`]: in-process, fed serialized messages (from a bag) on a mock
//!   clock, its outputs captured as the CDR bytes DDS would carry.

use std::any::Any;
use std::marker::PhantomData;
use std::time::Duration;

use interfaces::action_msgs::msg::{GoalStatus, GoalStatusArray};
use interfaces::builtin_interfaces::msg::Time;
use interfaces::{RosAction, RosMessage, RosService};
use ros2_client::{Publisher, Subscription};

use crate::action::{ActionEvent, ActionServer, GoalId};
use crate::clock::from_nanos;
use crate::{NodeParams, QosClass, RuntimeError};

/// A node's logic. `Input` is usually an enum with one variant per input topic.
pub trait Component {
    type Params: NodeParams;
    type Input: 'static;

    /// The topics it takes and publishes, fixed at construction (topic parameters are
    /// read-only).
    fn ports(&self) -> &Ports<Self::Input>;

    /// One message from an input topic.
    fn on_input(&mut self, input: Self::Input, ctx: &mut Context<'_>);

    /// After each batch of inputs: every message waiting when the driver woke (over DDS),
    /// or each single message (in the harness). Work that should only run on the newest of
    /// several queued inputs (a detector keeping up with its camera) goes here.
    fn on_step(&mut self, _ctx: &mut Context<'_>) {}

    /// Periodic work (timeouts, state machines, reports), every [`Self::tick_period`] of
    /// the component's clock.
    fn on_tick(&mut self, _ctx: &mut Context<'_>) {}

    fn tick_period(&self) -> Option<Duration> {
        None
    }

    /// A parameter set, already validated by `Params::validate`: take it, or refuse it with
    /// the reason (the set then fails and nothing changes). Called before the set's reply.
    fn on_params(&mut self, _params: &Self::Params) -> Result<(), String> {
        Ok(())
    }

    /// The node is stopping (SIGINT / SIGTERM): end what runs (stop a motion, end a goal);
    /// what it publishes here still goes out.
    fn on_shutdown(&mut self, _ctx: &mut Context<'_>) {}
}

/// Something a component does every `period` of its clock (a periodic log report).
#[derive(Debug, Clone)]
pub struct Every {
    period_ns: i64,
    last_ns: Option<i64>,
}

impl Every {
    pub fn new(period: Duration) -> Self {
        Every {
            period_ns: period.as_nanos() as i64,
            last_ns: None,
        }
    }

    /// The seconds since it was last due, once a period has passed since then (the first
    /// call starts the count); `None` before.
    pub fn due(&mut self, now_ns: i64) -> Option<f64> {
        let since = *self.last_ns.get_or_insert(now_ns);
        if now_ns - since < self.period_ns {
            return None;
        }
        self.last_ns = Some(now_ns);
        Some((now_ns - since) as f64 * 1e-9)
    }
}

/// What a component was given to react with: the time and its outputs.
pub struct Context<'a> {
    now_ns: i64,
    emitted: &'a mut Vec<Emitted>,
    /// The driver's counter for the ids of goals the component sends.
    goals_sent: &'a mut u64,
}

/// What a component emitted, not yet serialized: a message on an output, or an answer to an
/// action's client.
pub enum Emitted {
    Message {
        output: usize,
        message: Box<dyn Any + Send>,
    },
    Action {
        server: usize,
        goal: GoalId,
        reply: ActionReply,
    },
    Client {
        client: usize,
        goal: GoalId,
        request: ClientRequest,
    },
    /// The component cannot go on (see [`Context::stop_node`]).
    Stop { reason: String },
    Response {
        service: usize,
        call: CallId,
        response: Box<dyn Any + Send>,
    },
}

/// Which call of a service a response answers: the driver's count of calls (the executor
/// keeps the DDS request id behind it; a harness test picks its own).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub struct CallId(pub u64);

/// A call of one of the component's services.
#[derive(Debug, Clone)]
pub struct ServiceCall<Req> {
    pub call: CallId,
    pub request: Req,
}

/// What a component asks of another node's action server.
pub enum ClientRequest {
    SendGoal(Box<dyn Any + Send>),
    Cancel,
}

/// What became of a goal the component sent ([`Context::send_goal`]).
#[derive(Debug, Clone)]
pub enum ClientEvent<A: RosAction> {
    Accepted,
    Rejected,
    /// No answer from the server within the client's goal timeout.
    TimedOut,
    Feedback(A::Feedback),
    /// The server's answer to a cancel request (`action_msgs/CancelGoal` return code).
    CancelAnswered(i8),
    /// The goal ended with this status and result.
    Done {
        status: i8,
        result: A::Result,
    },
}

/// One [`ClientEvent`] of one goal.
#[derive(Debug, Clone)]
pub struct ClientUpdate<A: RosAction> {
    pub goal: GoalId,
    pub event: ClientEvent<A>,
}

/// A component's answer about one goal of one of its action servers.
pub enum ActionReply {
    Accept,
    Reject,
    Feedback(Box<dyn Any + Send>),
    /// The goal ended with this `action_msgs/GoalStatus` status and its result.
    End {
        status: i8,
        result: Box<dyn Any + Send>,
    },
}

impl ActionReply {
    /// Its name in captured outputs: `accept`, `reject`, `feedback`, `succeeded`,
    /// `aborted`, `canceled`.
    pub fn kind(&self) -> &'static str {
        match self {
            ActionReply::Accept => "accept",
            ActionReply::Reject => "reject",
            ActionReply::Feedback(_) => "feedback",
            ActionReply::End { status, .. } => match *status {
                GoalStatus::STATUS_SUCCEEDED => "succeeded",
                GoalStatus::STATUS_CANCELED => "canceled",
                _ => "aborted",
            },
        }
    }
}

impl<'a> Context<'a> {
    pub fn new(now_ns: i64, emitted: &'a mut Vec<Emitted>, goals_sent: &'a mut u64) -> Self {
        Context {
            now_ns,
            emitted,
            goals_sent,
        }
    }

    /// The component's clock: wall time, ROS sim time, or the harness's mock clock.
    pub fn now(&self) -> Time {
        from_nanos(self.now_ns)
    }

    pub fn now_ns(&self) -> i64 {
        self.now_ns
    }

    /// The time as a duration since the clock's origin (for what takes a monotonic time,
    /// such as [`camera::CaptureMerge`]).
    pub fn since_origin(&self) -> Duration {
        Duration::from_nanos(self.now_ns.max(0) as u64)
    }

    pub fn publish<T: RosMessage>(&mut self, output: Output<T>, message: T) {
        self.emitted.push(Emitted::Message {
            output: output.index,
            message: Box::new(message),
        });
    }

    fn reply<A>(&mut self, server: ActionPort<A>, goal: GoalId, reply: ActionReply) {
        self.emitted.push(Emitted::Action {
            server: server.index,
            goal,
            reply,
        });
    }

    pub fn accept<A: RosAction>(&mut self, server: ActionPort<A>, goal: GoalId) {
        self.reply(server, goal, ActionReply::Accept);
    }

    pub fn reject<A: RosAction>(&mut self, server: ActionPort<A>, goal: GoalId) {
        self.reply(server, goal, ActionReply::Reject);
    }

    pub fn feedback<A: RosAction>(
        &mut self,
        server: ActionPort<A>,
        goal: GoalId,
        feedback: A::Feedback,
    ) {
        self.reply(server, goal, ActionReply::Feedback(Box::new(feedback)));
    }

    /// Ends `goal` with `status` (`GoalStatus::STATUS_SUCCEEDED`, `_ABORTED` or `_CANCELED`).
    pub fn end<A: RosAction>(
        &mut self,
        server: ActionPort<A>,
        goal: GoalId,
        status: i8,
        result: A::Result,
    ) {
        let result = Box::new(result);
        self.reply(server, goal, ActionReply::End { status, result });
    }

    /// Sends `goal` to the action server behind `client`; its answers come back as inputs
    /// ([`ClientUpdate`]) under the id returned. Ids count up per driver, so a replay gives
    /// the same ones.
    pub fn send_goal<A: RosAction>(
        &mut self,
        client: ActionClientPort<A>,
        goal: A::Goal,
    ) -> GoalId {
        *self.goals_sent += 1;
        let id = sent_goal_id(*self.goals_sent);
        self.emitted.push(Emitted::Client {
            client: client.index,
            goal: id,
            request: ClientRequest::SendGoal(Box::new(goal)),
        });
        id
    }

    /// Answers `call` of the service behind `port`.
    pub fn respond<S: RosService>(
        &mut self,
        port: ServicePort<S>,
        call: CallId,
        response: S::Response,
    ) {
        self.emitted.push(Emitted::Response {
            service: port.index,
            call,
            response: Box::new(response),
        });
    }

    /// The component cannot go on (its source has nothing to publish, say): the driver stops
    /// running it once this batch is sent, and the node's `main` reports `reason`.
    pub fn stop_node(&mut self, reason: impl Into<String>) {
        self.emitted.push(Emitted::Stop {
            reason: reason.into(),
        });
    }

    /// Asks the server to cancel a goal sent through `client`.
    pub fn cancel_goal<A: RosAction>(&mut self, client: ActionClientPort<A>, goal: GoalId) {
        self.emitted.push(Emitted::Client {
            client: client.index,
            goal,
            request: ClientRequest::Cancel,
        });
    }
}

/// The id of the `n`-th goal (from 1) a driver's component sends through
/// [`Context::send_goal`]: what a harness test answers the goal under.
pub fn sent_goal_id(n: u64) -> GoalId {
    let mut id = [0u8; 16];
    id[..8].copy_from_slice(&n.to_le_bytes());
    id[8..].copy_from_slice(b"goal-ids");
    id
}

/// A typed handle on one declared action client.
pub struct ActionClientPort<A> {
    index: usize,
    _type: PhantomData<fn(A)>,
}

impl<A> Clone for ActionClientPort<A> {
    fn clone(&self) -> Self {
        *self
    }
}
impl<A> Copy for ActionClientPort<A> {}

/// A typed handle on one declared service.
pub struct ServicePort<S> {
    index: usize,
    _type: PhantomData<fn(S)>,
}

impl<S> Clone for ServicePort<S> {
    fn clone(&self) -> Self {
        *self
    }
}
impl<S> Copy for ServicePort<S> {}

type WrapCall<I> = Box<dyn Fn(CallId, Box<dyn Any>) -> Option<I> + Send>;
type ServeService<I> =
    dyn Fn(&mut dyn Endpoints, &str) -> Result<Box<dyn ServiceDriver<I>>, RuntimeError>;

/// A declared service: how to serve it over DDS, how to hand a call to the component, how
/// to write its responses as CDR (the harness's captures).
pub struct ServiceServerPort<I> {
    pub name: String,
    pub type_name: &'static str,
    serve: Box<ServeService<I>>,
    call: WrapCall<I>,
    encode: Encode,
}

impl<I> ServiceServerPort<I> {
    /// A response as CDR; `None` when it is not this service's response type.
    pub fn encode(&self, response: &(dyn Any + Send)) -> Option<Vec<u8>> {
        (self.encode)(response)
    }
}

/// A typed handle on one declared action server.
pub struct ActionPort<A> {
    index: usize,
    _type: PhantomData<fn(A)>,
}

impl<A> Clone for ActionPort<A> {
    fn clone(&self) -> Self {
        *self
    }
}
impl<A> Copy for ActionPort<A> {}

/// A typed handle on one declared output.
pub struct Output<T> {
    index: usize,
    _type: PhantomData<fn(T)>,
}

impl<T> Clone for Output<T> {
    fn clone(&self) -> Self {
        *self
    }
}
impl<T> Copy for Output<T> {}

type Decode<I> = Box<dyn Fn(&[u8]) -> Result<I, interfaces::cdr::CdrError> + Send>;
type Subscribe<I> =
    Box<dyn Fn(&mut dyn Endpoints, &str) -> Result<Box<dyn InputSource<I>>, RuntimeError> + Send>;
type Encode = Box<dyn Fn(&(dyn Any + Send)) -> Option<Vec<u8>> + Send>;
type Advertise =
    Box<dyn Fn(&mut dyn Endpoints, &str) -> Result<Box<dyn OutputSink>, RuntimeError> + Send>;

pub struct InputPort<I> {
    pub topic: String,
    pub qos: QosClass,
    pub type_name: &'static str,
    decode: Decode<I>,
    subscribe: Subscribe<I>,
}

pub struct OutputPort {
    pub topic: String,
    pub qos: QosClass,
    pub type_name: &'static str,
    encode: Encode,
    advertise: Advertise,
}

type Serve<I> =
    Box<dyn Fn(&mut dyn Endpoints, &str) -> Result<Box<dyn ActionDriver<I>>, RuntimeError> + Send>;
type EncodeReply = Box<dyn Fn(&ActionReply) -> Option<(&'static str, Vec<u8>)> + Send>;
/// A goal (type-erased) or a cancel request as the component's input.
type WrapEvent<I> = Box<dyn Fn(ActionEvent<Box<dyn Any>>) -> Option<I> + Send>;

pub struct ActionServerPort<I> {
    pub name: String,
    pub type_name: &'static str,
    serve: Serve<I>,
    encode: EncodeReply,
    event: WrapEvent<I>,
}

impl<I> ActionServerPort<I> {
    /// A reply as (type name, CDR) for captured outputs: the feedback or result message,
    /// or the goal id for accept / reject.
    pub fn encode(&self, reply: &ActionReply) -> Option<(&'static str, Vec<u8>)> {
        (self.encode)(reply)
    }
}

type Connect<I> =
    Box<dyn Fn(&mut dyn Endpoints, &str) -> Result<Box<dyn ClientDriver<I>>, RuntimeError> + Send>;
type EncodeGoal = Box<dyn Fn(&(dyn Any + Send)) -> Option<Vec<u8>> + Send>;
type WrapUpdate<I> = Box<dyn Fn(Box<dyn Any>) -> Option<I> + Send>;

pub struct ActionClientSpec<I> {
    pub name: String,
    pub type_name: &'static str,
    connect: Connect<I>,
    encode_goal: EncodeGoal,
    update: WrapUpdate<I>,
}

impl<I> ActionClientSpec<I> {
    /// A sent goal as CDR (for captured outputs).
    pub fn encode_goal(&self, goal: &(dyn Any + Send)) -> Option<Vec<u8>> {
        (self.encode_goal)(goal)
    }
}

/// A component's topics and actions, each with its type and QoS class.
pub struct Ports<I> {
    inputs: Vec<InputPort<I>>,
    outputs: Vec<OutputPort>,
    action_servers: Vec<ActionServerPort<I>>,
    action_clients: Vec<ActionClientSpec<I>>,
    services: Vec<ServiceServerPort<I>>,
}

impl<I> Default for Ports<I> {
    fn default() -> Self {
        Ports {
            inputs: Vec::new(),
            outputs: Vec::new(),
            action_servers: Vec::new(),
            action_clients: Vec::new(),
            services: Vec::new(),
        }
    }
}

impl<I: 'static> Ports<I> {
    /// Take `topic`; each message reaches the component as `wrap(message)`.
    pub fn input<T: RosMessage, F>(&mut self, topic: &str, qos: QosClass, wrap: F)
    where
        F: Fn(T) -> I + Copy + Send + 'static,
    {
        self.inputs.push(InputPort {
            topic: topic.to_owned(),
            qos,
            type_name: T::TYPE_NAME,
            decode: Box::new(move |bytes| interfaces::cdr::from_bytes::<T>(bytes).map(wrap)),
            subscribe: Box::new(move |endpoints, resolved| {
                let subscription = endpoints.subscription::<T>(resolved, qos)?;
                Ok(Box::new(TypedInput { subscription, wrap }) as Box<dyn InputSource<I>>)
            }),
        });
    }

    /// Publish on `topic`; the handle goes to [`Context::publish`].
    pub fn output<T: RosMessage>(&mut self, topic: &str, qos: QosClass) -> Output<T> {
        self.outputs.push(OutputPort {
            topic: topic.to_owned(),
            qos,
            type_name: T::TYPE_NAME,
            encode: Box::new(|message| {
                message
                    .downcast_ref::<T>()
                    .and_then(|m| interfaces::cdr::to_vec(m).ok())
            }),
            advertise: Box::new(move |endpoints, resolved| {
                let publisher = endpoints.publisher::<T>(resolved, qos)?;
                Ok(Box::new(TypedOutput { publisher }) as Box<dyn OutputSink>)
            }),
        });
        Output {
            index: self.outputs.len() - 1,
            _type: PhantomData,
        }
    }

    /// Serve action `name` (both rmw request mappings); its goals and cancel requests reach
    /// the component as `wrap(event)`, and it answers through [`Context::accept`],
    /// [`Context::feedback`], [`Context::end`].
    pub fn action_server<A: RosAction + 'static>(
        &mut self,
        name: &str,
        wrap: fn(ActionEvent<A::Goal>) -> I,
    ) -> ActionPort<A> {
        self.action_servers.push(ActionServerPort {
            name: name.to_owned(),
            type_name: A::TYPE_NAME,
            serve: Box::new(move |endpoints, resolved| {
                let mut feedback = Some(endpoints.publisher::<A::FeedbackMessage>(
                    &format!("{resolved}/_action/feedback"),
                    QosClass::Reliable,
                )?);
                let mut status = Some(endpoints.publisher::<GoalStatusArray>(
                    &format!("{resolved}/_action/status"),
                    QosClass::ActionStatus,
                )?);
                let mut made = None;
                endpoints.with_node(&mut |node, context| {
                    made = Some(ActionServer::<A>::new(
                        resolved.to_owned(),
                        node,
                        context,
                        feedback.take().expect("made once"),
                        status.take().expect("made once"),
                    )?);
                    Ok(())
                })?;
                let server =
                    made.ok_or_else(|| RuntimeError::Dds(format!("{resolved} not made")))?;
                Ok(Box::new(TypedActionServer { server, wrap }) as Box<dyn ActionDriver<I>>)
            }),
            encode: Box::new(|reply| match reply {
                ActionReply::Accept | ActionReply::Reject => None,
                ActionReply::Feedback(f) => f
                    .downcast_ref::<A::Feedback>()
                    .and_then(|f| interfaces::cdr::to_vec(f).ok())
                    .map(|cdr| (<A::Feedback as RosMessage>::TYPE_NAME, cdr)),
                ActionReply::End { result, .. } => result
                    .downcast_ref::<A::Result>()
                    .and_then(|r| interfaces::cdr::to_vec(r).ok())
                    .map(|cdr| (<A::Result as RosMessage>::TYPE_NAME, cdr)),
            }),
            event: Box::new(move |event| match event {
                ActionEvent::Goal { id, goal } => goal
                    .downcast::<A::Goal>()
                    .ok()
                    .map(|goal| wrap(ActionEvent::Goal { id, goal: *goal })),
                ActionEvent::Cancel { id } => Some(wrap(ActionEvent::Cancel { id })),
            }),
        });
        ActionPort {
            index: self.action_servers.len() - 1,
            _type: PhantomData,
        }
    }

    /// Serve service `name`; each call reaches the component as `wrap(call)`, and it
    /// answers through [`Context::respond`] (at once or later: a call may wait for work).
    pub fn service<S: RosService + 'static>(
        &mut self,
        name: &str,
        wrap: fn(ServiceCall<S::Request>) -> I,
    ) -> ServicePort<S> {
        self.services.push(ServiceServerPort {
            name: name.to_owned(),
            type_name: S::TYPE_NAME,
            serve: Box::new(move |endpoints, resolved| {
                let mut made = None;
                endpoints.with_node(&mut |node, _| {
                    made = Some(crate::service::ServiceServer::<S>::new::<S>(
                        node, resolved,
                    )?);
                    Ok(())
                })?;
                let server =
                    made.ok_or_else(|| RuntimeError::Dds(format!("{resolved} not made")))?;
                Ok(Box::new(TypedService::<S, I> {
                    server,
                    wrap,
                    calls: 0,
                    pending: Default::default(),
                }) as Box<dyn ServiceDriver<I>>)
            }),
            call: Box::new(move |call, request| {
                request.downcast::<S::Request>().ok().map(|request| {
                    wrap(ServiceCall {
                        call,
                        request: *request,
                    })
                })
            }),
            encode: Box::new(|response| {
                response
                    .downcast_ref::<S::Response>()
                    .and_then(|r| interfaces::cdr::to_vec(r).ok())
            }),
        });
        ServicePort {
            index: self.services.len() - 1,
            _type: PhantomData,
        }
    }

    pub fn services(&self) -> &[ServiceServerPort<I>] {
        &self.services
    }

    /// A call of the service `name`, as the component takes it; `None` when it serves no
    /// such service or the request is of another type.
    pub fn service_call(&self, name: &str, call: CallId, request: Box<dyn Any>) -> Option<I> {
        self.services
            .iter()
            .find(|p| p.name == name)
            .and_then(|p| (p.call)(call, request))
    }

    pub(crate) fn serve_services(
        &self,
        endpoints: &mut dyn Endpoints,
        resolved: &[String],
    ) -> Result<Vec<Box<dyn ServiceDriver<I>>>, RuntimeError> {
        self.services
            .iter()
            .zip(resolved)
            .map(|(p, name)| (p.serve)(endpoints, name))
            .collect()
    }

    pub fn action_servers(&self) -> &[ActionServerPort<I>] {
        &self.action_servers
    }

    /// A client of another node's action `name` (our servers' request mapping); goals go out
    /// through [`Context::send_goal`], what becomes of them comes back as `wrap(update)`.
    pub fn action_client<A: RosAction + 'static>(
        &mut self,
        name: &str,
        wrap: fn(ClientUpdate<A>) -> I,
    ) -> ActionClientPort<A>
    where
        A::Goal: ros2_client::Message,
        A::Result: ros2_client::Message,
        A::Feedback: ros2_client::Message,
    {
        self.action_clients.push(ActionClientSpec {
            name: name.to_owned(),
            type_name: A::TYPE_NAME,
            connect: Box::new(move |endpoints, resolved| {
                let mut made = None;
                endpoints.with_node(&mut |node, _| {
                    made = Some(crate::ActionClient::<A>::on_ros_node(
                        node,
                        resolved,
                        ros2_client::ServiceMapping::Enhanced,
                    )?);
                    Ok(())
                })?;
                let client =
                    made.ok_or_else(|| RuntimeError::Dds(format!("{resolved} not made")))?;
                Ok(Box::new(TypedClient {
                    client,
                    wrap,
                    remote: Default::default(),
                    last: Default::default(),
                    cancel_told: Default::default(),
                }) as Box<dyn ClientDriver<I>>)
            }),
            encode_goal: Box::new(|goal| {
                goal.downcast_ref::<A::Goal>()
                    .and_then(|g| interfaces::cdr::to_vec(g).ok())
            }),
            update: Box::new(move |update| {
                update.downcast::<ClientUpdate<A>>().ok().map(|u| wrap(*u))
            }),
        });
        ActionClientPort {
            index: self.action_clients.len() - 1,
            _type: PhantomData,
        }
    }

    pub fn action_clients(&self) -> &[ActionClientSpec<I>] {
        &self.action_clients
    }

    /// What became of a goal sent through the client `name`, as the component takes it.
    pub fn client_update(&self, name: &str, update: Box<dyn Any>) -> Option<I> {
        self.action_clients
            .iter()
            .find(|p| p.name == name)
            .and_then(|p| (p.update)(update))
    }

    pub(crate) fn connect(
        &self,
        endpoints: &mut dyn Endpoints,
        resolved: &[String],
    ) -> Result<Vec<Box<dyn ClientDriver<I>>>, RuntimeError> {
        self.action_clients
            .iter()
            .zip(resolved)
            .map(|(p, name)| (p.connect)(endpoints, name))
            .collect()
    }

    /// A goal or a cancel request for the action server `name`, as the component takes it;
    /// `None` when it serves no such action or the goal is of another type.
    pub fn action_event(&self, name: &str, event: ActionEvent<Box<dyn Any>>) -> Option<I> {
        self.action_servers
            .iter()
            .find(|p| p.name == name)
            .and_then(|p| (p.event)(event))
    }

    pub fn inputs(&self) -> &[InputPort<I>] {
        &self.inputs
    }

    pub fn outputs(&self) -> &[OutputPort] {
        &self.outputs
    }

    /// The input on `topic`, decoded; `None` when the component does not take `topic`.
    pub fn decode(&self, topic: &str, cdr: &[u8]) -> Option<Result<I, interfaces::cdr::CdrError>> {
        self.inputs
            .iter()
            .find(|p| p.topic == topic)
            .map(|p| (p.decode)(cdr))
    }

    /// Typed DDS endpoints for the inputs, `resolved` holding their resolved names in order.
    pub(crate) fn subscribe(
        &self,
        endpoints: &mut dyn Endpoints,
        resolved: &[String],
    ) -> Result<Vec<Box<dyn InputSource<I>>>, RuntimeError> {
        self.inputs
            .iter()
            .zip(resolved)
            .map(|(p, name)| (p.subscribe)(endpoints, name))
            .collect()
    }

    pub(crate) fn serve(
        &self,
        endpoints: &mut dyn Endpoints,
        resolved: &[String],
    ) -> Result<Vec<Box<dyn ActionDriver<I>>>, RuntimeError> {
        self.action_servers
            .iter()
            .zip(resolved)
            .map(|(p, name)| (p.serve)(endpoints, name))
            .collect()
    }

    pub(crate) fn advertise(
        &self,
        endpoints: &mut dyn Endpoints,
        resolved: &[String],
    ) -> Result<Vec<Box<dyn OutputSink>>, RuntimeError> {
        self.outputs
            .iter()
            .zip(resolved)
            .map(|(p, name)| (p.advertise)(endpoints, name))
            .collect()
    }
}

impl OutputPort {
    /// The message as CDR with its encapsulation header; `None` if it is not of this
    /// port's type (a component bug, reported by the drivers).
    pub fn encode(&self, message: &(dyn Any + Send)) -> Option<Vec<u8>> {
        (self.encode)(message)
    }
}

/// Where a driver makes typed endpoints: a node's participant and its ros2-client node
/// (what [`crate::Node`] offers), object-safe so that the ports need no parameter type.
pub trait Endpoints {
    /// Creates the DDS topic for the resolved name and hands it to `make` with the node.
    fn with_topic(
        &mut self,
        resolved: &str,
        qos: QosClass,
        dds_type: &'static str,
        make: &mut dyn FnMut(&mut ros2_client::Node, &rustdds::Topic) -> Result<(), RuntimeError>,
    ) -> Result<(), RuntimeError>;

    /// Hands the ros2-client node and context to `make` (an action server's services).
    fn with_node(
        &mut self,
        make: &mut dyn FnMut(
            &mut ros2_client::Node,
            &ros2_client::Context,
        ) -> Result<(), RuntimeError>,
    ) -> Result<(), RuntimeError>;
}

impl dyn Endpoints + '_ {
    fn subscription<T: RosMessage>(
        &mut self,
        resolved: &str,
        qos: QosClass,
    ) -> Result<Subscription<T>, RuntimeError> {
        let mut made = None;
        self.with_topic(resolved, qos, T::DDS_TYPE_NAME, &mut |node, topic| {
            let s = node
                .create_subscription::<T>(topic, Some(qos.profile()))
                .map_err(|e| crate::dds_call(format!("subscription {resolved}"), e))?;
            made = Some(s);
            Ok(())
        })?;
        made.ok_or_else(|| RuntimeError::Dds(format!("subscription {resolved} not made")))
    }

    fn publisher<T: RosMessage>(
        &mut self,
        resolved: &str,
        qos: QosClass,
    ) -> Result<Publisher<T>, RuntimeError> {
        let mut made = None;
        self.with_topic(resolved, qos, T::DDS_TYPE_NAME, &mut |node, topic| {
            let p = node
                .create_publisher::<T>(topic, Some(qos.profile()))
                .map_err(|e| crate::dds_call(format!("publisher {resolved}"), e))?;
            made = Some(p);
            Ok(())
        })?;
        made.ok_or_else(|| RuntimeError::Dds(format!("publisher {resolved} not made")))
    }
}

/// One input topic over DDS.
pub(crate) trait InputSource<I> {
    /// The next waiting message; `Some(Err)` for one that did not decode.
    fn take(&mut self) -> Option<Result<I, String>>;
    fn source(&mut self) -> &mut dyn mio::event::Source;
}

struct TypedInput<T: RosMessage, F> {
    subscription: Subscription<T>,
    wrap: F,
}

impl<T: RosMessage, I, F: Fn(T) -> I> InputSource<I> for TypedInput<T, F> {
    fn take(&mut self) -> Option<Result<I, String>> {
        match self.subscription.take() {
            Ok(Some((m, _))) => Some(Ok((self.wrap)(m))),
            Ok(None) => None,
            Err(e) => Some(Err(format!("{e:?}"))),
        }
    }
    fn source(&mut self) -> &mut dyn mio::event::Source {
        &mut self.subscription
    }
}

/// One output topic over DDS.
pub(crate) trait OutputSink {
    fn publish(&self, message: Box<dyn Any + Send>) -> Result<(), String>;
}

struct TypedOutput<T: RosMessage> {
    publisher: Publisher<T>,
}

impl<T: RosMessage> OutputSink for TypedOutput<T> {
    fn publish(&self, message: Box<dyn Any + Send>) -> Result<(), String> {
        let message = message
            .downcast::<T>()
            .map_err(|_| format!("a message that is not {}", T::TYPE_NAME))?;
        self.publisher
            .publish(*message)
            .map_err(|e| format!("{e:?}"))
    }
}

/// One action server over DDS.
pub(crate) trait ActionDriver<I> {
    fn poll(&mut self, now: Time) -> Vec<I>;
    fn reply(&mut self, goal: GoalId, reply: ActionReply, now: Time) -> Result<(), String>;
    /// Forgets ended goals beyond the newest 100.
    fn expire(&mut self);
}

struct TypedActionServer<A: RosAction, I> {
    server: ActionServer<A>,
    wrap: fn(ActionEvent<A::Goal>) -> I,
}

impl<A: RosAction, I> ActionDriver<I> for TypedActionServer<A, I> {
    fn poll(&mut self, now: Time) -> Vec<I> {
        self.server.poll(now).into_iter().map(self.wrap).collect()
    }

    fn reply(&mut self, goal: GoalId, reply: ActionReply, now: Time) -> Result<(), String> {
        let s = &mut self.server;
        let result = match reply {
            ActionReply::Accept => s.accept(&goal, now),
            ActionReply::Reject => s.reject(&goal, now),
            ActionReply::Feedback(f) => {
                let f = f
                    .downcast::<A::Feedback>()
                    .map_err(|_| format!("feedback that is not {}'s", A::TYPE_NAME))?;
                s.publish_feedback(&goal, *f)
            }
            ActionReply::End { status, result } => {
                let r = *result
                    .downcast::<A::Result>()
                    .map_err(|_| format!("a result that is not {}'s", A::TYPE_NAME))?;
                match status {
                    GoalStatus::STATUS_SUCCEEDED => s.succeed(&goal, r),
                    GoalStatus::STATUS_CANCELED => s.canceled(&goal, r),
                    _ => s.abort(&goal, r),
                }
            }
        };
        result.map_err(|e| e.to_string())
    }

    fn expire(&mut self) {
        self.server.expire(100);
    }
}

/// One action client over DDS: local goal ids (the component's) mapped to the client's.
pub(crate) trait ClientDriver<I> {
    fn request(&mut self, goal: GoalId, request: ClientRequest) -> Result<(), String>;
    /// What changed since the last poll, as the component's inputs.
    fn poll(&mut self) -> Vec<I>;
}

struct TypedClient<A: RosAction, I>
where
    A::Goal: ros2_client::Message,
    A::Result: ros2_client::Message,
    A::Feedback: ros2_client::Message,
{
    client: crate::ActionClient<A>,
    wrap: fn(ClientUpdate<A>) -> I,
    /// Local id -> the client's id.
    remote: std::collections::BTreeMap<GoalId, GoalId>,
    last: std::collections::BTreeMap<GoalId, crate::GoalState>,
    cancel_told: std::collections::BTreeSet<GoalId>,
}

impl<A: RosAction, I> ClientDriver<I> for TypedClient<A, I>
where
    A::Goal: ros2_client::Message,
    A::Result: ros2_client::Message,
    A::Feedback: ros2_client::Message,
{
    fn request(&mut self, goal: GoalId, request: ClientRequest) -> Result<(), String> {
        match request {
            ClientRequest::SendGoal(g) => {
                let g = *g
                    .downcast::<A::Goal>()
                    .map_err(|_| format!("a goal that is not {}'s", A::TYPE_NAME))?;
                let remote = self.client.send_goal(g).map_err(|e| e.to_string())?;
                self.remote.insert(goal, remote);
                self.last.insert(goal, crate::GoalState::Pending);
                Ok(())
            }
            ClientRequest::Cancel => match self.remote.get(&goal) {
                Some(remote) => self.client.cancel(remote).map_err(|e| e.to_string()),
                None => Err("a cancel for a goal this client does not know".into()),
            },
        }
    }

    fn poll(&mut self) -> Vec<I> {
        use crate::GoalState;
        if let Err(e) = self.client.poll() {
            tracing::warn!("action client {}: {e}", self.client.name());
        }
        let mut out = Vec::new();
        let mut ended = Vec::new();
        for (&local, &remote) in &self.remote {
            let mut emit = |event| out.push((self.wrap)(ClientUpdate { goal: local, event }));
            let before = self.last.get(&local).copied().unwrap_or(GoalState::Pending);
            let now = self.client.state(&remote).unwrap_or(GoalState::TimedOut);
            let was_accepted = matches!(before, GoalState::Active(_) | GoalState::Done(_));
            if matches!(now, GoalState::Active(_) | GoalState::Done(_)) && !was_accepted {
                emit(ClientEvent::Accepted);
            }
            for f in self.client.take_feedback(&remote) {
                emit(ClientEvent::Feedback(f));
            }
            if let Some(code) = self.client.cancel_response(&remote)
                && self.cancel_told.insert(local)
            {
                emit(ClientEvent::CancelAnswered(code));
            }
            // Over: refused, timed out, or ended with its result in hand (a status may say
            // SUCCEEDED before the result has come: the goal is kept until it does).
            let over = match now {
                GoalState::Rejected => {
                    emit(ClientEvent::Rejected);
                    true
                }
                GoalState::TimedOut => {
                    emit(ClientEvent::TimedOut);
                    true
                }
                GoalState::Done(status) => match self.client.result(&remote) {
                    Some((_, result)) => {
                        emit(ClientEvent::Done {
                            status,
                            result: result.clone(),
                        });
                        true
                    }
                    None => false,
                },
                _ => false,
            };
            self.last.insert(local, now);
            if over {
                ended.push((local, remote));
            }
        }
        for (local, remote) in ended {
            self.client.forget(&remote);
            self.remote.remove(&local);
            self.last.remove(&local);
            self.cancel_told.remove(&local);
        }
        out
    }
}

/// A service over DDS, as the executor drives it.
pub(crate) trait ServiceDriver<I> {
    /// The calls waiting.
    fn poll(&mut self) -> Vec<I>;
    fn respond(&mut self, call: CallId, response: Box<dyn Any + Send>) -> Result<(), String>;
}

struct TypedService<S: RosService, I> {
    server: crate::service::ServiceServer<S>,
    wrap: fn(ServiceCall<S::Request>) -> I,
    calls: u64,
    /// The DDS request behind each call not answered yet.
    pending: std::collections::BTreeMap<CallId, crate::service::RequestId>,
}

impl<S: RosService, I> ServiceDriver<I> for TypedService<S, I> {
    fn poll(&mut self) -> Vec<I> {
        let mut out = Vec::new();
        while let Some((id, request)) = self.server.try_recv() {
            self.calls += 1;
            let call = CallId(self.calls);
            self.pending.insert(call, id);
            out.push((self.wrap)(ServiceCall { call, request }));
        }
        out
    }

    fn respond(&mut self, call: CallId, response: Box<dyn Any + Send>) -> Result<(), String> {
        let id = self
            .pending
            .remove(&call)
            .ok_or_else(|| format!("no call {call:?} waiting for an answer"))?;
        let response = response
            .downcast::<S::Response>()
            .map_err(|_| "a response of another type".to_string())?;
        self.server.reply(&id, &response).map_err(|e| e.to_string())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_is_due_once_a_period_has_passed_since_it_last_was() {
        let mut every = Every::new(Duration::from_secs(10));
        assert_eq!(
            every.due(5_000_000_000),
            None,
            "the first call starts the count"
        );
        assert_eq!(every.due(14_000_000_000), None);
        assert_eq!(every.due(16_000_000_000), Some(11.0));
        assert_eq!(every.due(25_000_000_000), None);
        assert_eq!(every.due(26_000_000_000), Some(10.0));
    }
}
