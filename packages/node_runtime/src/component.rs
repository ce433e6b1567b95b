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

use interfaces::RosMessage;
use interfaces::builtin_interfaces::msg::Time;
use ros2_client::{Publisher, Subscription};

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
}

/// What a component was given to react with: the time and its outputs.
pub struct Context<'a> {
    now_ns: i64,
    emitted: &'a mut Vec<Emitted>,
}

/// One message a component published, not yet serialized.
pub struct Emitted {
    pub output: usize,
    pub message: Box<dyn Any + Send>,
}

impl<'a> Context<'a> {
    pub fn new(now_ns: i64, emitted: &'a mut Vec<Emitted>) -> Self {
        Context { now_ns, emitted }
    }

    /// The component's clock: wall time, ROS sim time, or the harness's mock clock.
    pub fn now(&self) -> Time {
        from_nanos(self.now_ns)
    }

    pub fn now_ns(&self) -> i64 {
        self.now_ns
    }

    pub fn publish<T: RosMessage>(&mut self, output: Output<T>, message: T) {
        self.emitted.push(Emitted {
            output: output.index,
            message: Box::new(message),
        });
    }
}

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

/// A component's topics, each with its type and QoS class.
pub struct Ports<I> {
    inputs: Vec<InputPort<I>>,
    outputs: Vec<OutputPort>,
}

impl<I> Default for Ports<I> {
    fn default() -> Self {
        Ports {
            inputs: Vec::new(),
            outputs: Vec::new(),
        }
    }
}

impl<I: 'static> Ports<I> {
    /// Take `topic`; each message reaches the component as `wrap(message)`.
    pub fn input<T: RosMessage>(&mut self, topic: &str, qos: QosClass, wrap: fn(T) -> I) {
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
                .map_err(|e| RuntimeError::Dds(format!("subscription {resolved}: {e:?}")))?;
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
                .map_err(|e| RuntimeError::Dds(format!("publisher {resolved}: {e:?}")))?;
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

struct TypedInput<T: RosMessage, I> {
    subscription: Subscription<T>,
    wrap: fn(T) -> I,
}

impl<T: RosMessage, I> InputSource<I> for TypedInput<T, I> {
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
