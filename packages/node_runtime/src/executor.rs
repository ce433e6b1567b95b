//! The DDS driver of a [`Component`]: typed subscriptions registered with one `mio` poll (the
//! thread sleeps until a reader has data, a tick is due, or the next look at the parameter
//! services), the parameter services served on this thread so that a set reaches the
//! component before its reply, and the node's clock (wall or `/clock`) in every context.
//! SIGINT / SIGTERM end [`Executor::spin`] within one wake-up.

use std::time::{Duration, Instant};

use mio::{Events, Interest, Poll, Token};

use crate::clock::to_nanos;
use crate::component::{
    ActionDriver, ClientDriver, Component, Context, Emitted, InputSource, OutputSink, ServiceDriver,
};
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
    actions: Vec<Box<dyn ActionDriver<C::Input>>>,
    action_names: Vec<String>,
    clients: Vec<Box<dyn ClientDriver<C::Input>>>,
    client_names: Vec<String>,
    service_ports: Vec<Box<dyn ServiceDriver<C::Input>>>,
    service_names: Vec<String>,
    goals_sent: u64,
    topics: Vec<String>,
    input_topics: Vec<String>,
    services: Option<ParamServices<C::Params>>,
    poll: Poll,
    events: Events,
    emitted: Vec<Emitted>,
    next_tick: Option<Instant>,
    errors: TransientErrors,
    /// Why the component asked to stop ([`Context::stop_node`]).
    stopped: Option<String>,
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
        let action_names: Vec<String> = ports
            .action_servers()
            .iter()
            .map(|p| node.resolve(&p.name))
            .collect();
        let mut inputs = ports.subscribe(&mut node, &input_names)?;
        let outputs = ports.advertise(&mut node, &output_names)?;
        let actions = ports.serve(&mut node, &action_names)?;
        let client_names: Vec<String> = ports
            .action_clients()
            .iter()
            .map(|p| node.resolve(&p.name))
            .collect();
        let clients = ports.connect(&mut node, &client_names)?;
        let service_names: Vec<String> = ports
            .services()
            .iter()
            .map(|p| node.resolve(&p.name))
            .collect();
        let service_ports = ports.serve_services(&mut node, &service_names)?;
        let poll = Poll::new().map_err(|source| RuntimeError::Io {
            what: "the readiness poll".into(),
            source,
        })?;
        for (i, input) in inputs.iter_mut().enumerate() {
            poll.registry()
                .register(input.source(), Token(i), Interest::READABLE)
                .map_err(|source| RuntimeError::Io {
                    what: format!("waiting on {}", input_names[i]),
                    source,
                })?;
        }
        let services = node.take_param_services();
        let next_tick = component.tick_period().map(|p| Instant::now() + p);
        Ok(Executor {
            node,
            component,
            inputs,
            outputs,
            actions,
            action_names,
            clients,
            client_names,
            service_ports,
            service_names,
            goals_sent: 0,
            topics: output_names,
            input_topics: input_names,
            services,
            poll,
            events: Events::with_capacity(64),
            emitted: Vec::new(),
            next_tick,
            errors: TransientErrors::default(),
            stopped: None,
        })
    }

    pub fn node(&self) -> &Node<C::Params> {
        &self.node
    }

    pub fn component(&self) -> &C {
        &self.component
    }

    /// Runs until SIGINT / SIGTERM (or [`crate::request_shutdown`]), then lets the component
    /// end what runs ([`Component::on_shutdown`]) and sends what it said; returns it. A
    /// component that stops the node ([`Context::stop_node`]) ends the spin with
    /// [`RuntimeError::Stopped`] and its reason.
    pub fn spin(mut self) -> Result<C, RuntimeError> {
        while self.node.ok() && self.stopped.is_none() {
            self.spin_once();
        }
        let now = to_nanos(&self.node.now());
        self.component.on_shutdown(&mut Context::new(
            now,
            &mut self.emitted,
            &mut self.goals_sent,
        ));
        self.send();
        match self.stopped.take() {
            Some(reason) => Err(RuntimeError::Stopped(reason)),
            None => Ok(self.component),
        }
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
        let stamp = self.node.now();
        let now = to_nanos(&stamp);
        let emitted = &mut self.emitted;
        let goals_sent = &mut self.goals_sent;
        let mut took = false;
        for client in &mut self.clients {
            for update in client.poll() {
                took = true;
                self.component
                    .on_input(update, &mut Context::new(now, emitted, goals_sent));
            }
        }
        for service in &mut self.service_ports {
            for call in service.poll() {
                took = true;
                self.component
                    .on_input(call, &mut Context::new(now, emitted, goals_sent));
            }
        }
        for action in &mut self.actions {
            for event in action.poll(stamp.clone()) {
                took = true;
                self.component
                    .on_input(event, &mut Context::new(now, emitted, goals_sent));
            }
        }
        for (i, input) in self.inputs.iter_mut().enumerate() {
            while let Some(message) = input.take() {
                match message {
                    Ok(m) => {
                        took = true;
                        self.component
                            .on_input(m, &mut Context::new(now, emitted, goals_sent));
                    }
                    Err(e) => {
                        let what = format!("undecodable message on {}", self.input_topics[i]);
                        self.errors.check::<(), _>(&what, Err(e));
                    }
                }
            }
        }
        if took {
            self.component
                .on_step(&mut Context::new(now, emitted, goals_sent));
        }
        if let Some(t) = self.next_tick
            && Instant::now() >= t
        {
            self.component
                .on_tick(&mut Context::new(now, emitted, goals_sent));
            let period = self.component.tick_period().unwrap_or(SERVICE_PERIOD);
            self.next_tick = Some((t + period).max(Instant::now()));
        }
        self.send();
        for action in &mut self.actions {
            action.expire();
        }
    }

    /// Publishes what the component emitted and sends its action answers.
    fn send(&mut self) {
        let stamp = self.node.now();
        for e in self.emitted.drain(..) {
            match e {
                Emitted::Message { output, message } => {
                    let result = self.outputs[output].publish(message);
                    let what = format!("publishing on {}", self.topics[output]);
                    self.errors.check(&what, result);
                }
                Emitted::Action {
                    server,
                    goal,
                    reply,
                } => {
                    let what = format!("{} {}", self.action_names[server], reply.kind());
                    let result = self.actions[server].reply(goal, reply, stamp.clone());
                    self.errors.check(&what, result);
                }
                Emitted::Client {
                    client,
                    goal,
                    request,
                } => {
                    let what = format!("action client {}", self.client_names[client]);
                    let result = self.clients[client].request(goal, request);
                    self.errors.check(&what, result);
                }
                Emitted::Response {
                    service,
                    call,
                    response,
                } => {
                    let what = format!("{} response", self.service_names[service]);
                    let result = self.service_ports[service].respond(call, response);
                    self.errors.check(&what, result);
                }
                Emitted::Stop { reason } => {
                    tracing::error!("stopping: {reason}");
                    self.stopped.get_or_insert(reason);
                }
            }
        }
    }

    /// Transient errors met so far (undecodable inputs, failed publishes).
    pub fn errors(&self) -> &TransientErrors {
        &self.errors
    }
}
