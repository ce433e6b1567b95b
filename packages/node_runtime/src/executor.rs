//! The DDS driver of a [`Component`]: typed subscriptions registered with one `mio` poll (the
//! thread sleeps until a reader has data, a tick is due, or the next look at the parameter
//! services), the parameter services served on this thread so that a set reaches the
//! component before its reply, and the node's clock (wall or `/clock`) in every context.
//! SIGINT / SIGTERM end [`Executor::spin`] within one wake-up.

use std::time::{Duration, Instant};

use mio::{Events, Interest, Poll, Token};

use crate::clock::to_nanos;
use crate::component::{Component, Context, Emitted, InputSource, OutputSink};
use crate::param_services::ParamServices;
use crate::{Node, RuntimeError, TransientErrors};

/// How long the thread sleeps at most between looks at the parameter services (not
/// registered with the poll): the latency of a `ros2 param set`, and of shutdown.
const SERVICE_PERIOD: Duration = Duration::from_millis(10);

pub struct Executor<C: Component> {
    node: Node<C::Params>,
    component: C,
    inputs: Vec<Box<dyn InputSource<C::Input>>>,
    outputs: Vec<Box<dyn OutputSink>>,
    topics: Vec<String>,
    input_topics: Vec<String>,
    services: Option<ParamServices<C::Params>>,
    poll: Poll,
    events: Events,
    emitted: Vec<Emitted>,
    next_tick: Option<Instant>,
    errors: TransientErrors,
}

impl<C: Component> Executor<C> {
    /// Subscribes and advertises the component's ports on `node` and takes its parameter
    /// services onto the executor's thread.
    pub fn new(mut node: Node<C::Params>, component: C) -> Result<Self, RuntimeError> {
        let ports = component.ports();
        let input_names: Vec<String> = ports
            .inputs()
            .iter()
            .map(|p| node.resolve(&p.topic))
            .collect();
        let output_names: Vec<String> = ports
            .outputs()
            .iter()
            .map(|p| node.resolve(&p.topic))
            .collect();
        let mut inputs = ports.subscribe(&mut node, &input_names)?;
        let outputs = ports.advertise(&mut node, &output_names)?;
        let poll = Poll::new().map_err(|e| RuntimeError::Dds(format!("poll: {e}")))?;
        for (i, input) in inputs.iter_mut().enumerate() {
            poll.registry()
                .register(input.source(), Token(i), Interest::READABLE)
                .map_err(|e| RuntimeError::Dds(format!("waiting on {}: {e}", input_names[i])))?;
        }
        let services = node.take_param_services();
        let next_tick = component.tick_period().map(|p| Instant::now() + p);
        Ok(Executor {
            node,
            component,
            inputs,
            outputs,
            topics: output_names,
            input_topics: input_names,
            services,
            poll,
            events: Events::with_capacity(64),
            emitted: Vec::new(),
            next_tick,
            errors: TransientErrors::default(),
        })
    }

    pub fn node(&self) -> &Node<C::Params> {
        &self.node
    }

    pub fn component(&self) -> &C {
        &self.component
    }

    /// Runs until SIGINT / SIGTERM (or [`crate::request_shutdown`]); returns the component.
    pub fn spin(mut self) -> Result<C, RuntimeError> {
        while self.node.ok() {
            self.spin_once();
        }
        Ok(self.component)
    }

    /// One wake-up: waits until an input has data, a tick is due or the parameter services
    /// are due a look (at most 10 ms), then serves the services, hands every waiting input
    /// to the component as one batch, runs a due tick and publishes what came out.
    pub fn spin_once(&mut self) {
        let timeout = match self.next_tick {
            Some(t) => t
                .saturating_duration_since(Instant::now())
                .min(SERVICE_PERIOD),
            None => SERVICE_PERIOD,
        };
        if let Err(e) = self.poll.poll(&mut self.events, Some(timeout))
            && e.kind() != std::io::ErrorKind::Interrupted
        {
            self.errors.check::<(), _>("waiting for inputs", Err(e));
            std::thread::sleep(SERVICE_PERIOD);
        }
        if let Some(services) = &mut self.services {
            let component = &mut self.component;
            services.poll_with(&mut |p| component.on_params(p));
        }
        let now = to_nanos(&self.node.now());
        let emitted = &mut self.emitted;
        let mut took = false;
        for (i, input) in self.inputs.iter_mut().enumerate() {
            while let Some(message) = input.take() {
                match message {
                    Ok(m) => {
                        took = true;
                        self.component.on_input(m, &mut Context::new(now, emitted));
                    }
                    Err(e) => {
                        let what = format!("undecodable message on {}", self.input_topics[i]);
                        self.errors.check::<(), _>(&what, Err(e));
                    }
                }
            }
        }
        if took {
            self.component.on_step(&mut Context::new(now, emitted));
        }
        if let Some(t) = self.next_tick
            && Instant::now() >= t
        {
            self.component.on_tick(&mut Context::new(now, emitted));
            let period = self.component.tick_period().unwrap_or(SERVICE_PERIOD);
            self.next_tick = Some((t + period).max(Instant::now()));
        }
        for e in emitted.drain(..) {
            let topic = &self.topics[e.output];
            let result = self.outputs[e.output].publish(e.message);
            self.errors.check(&format!("publishing on {topic}"), result);
        }
    }

    /// Transient errors met so far (undecodable inputs, failed publishes).
    pub fn errors(&self) -> &TransientErrors {
        &self.errors
    }
}
