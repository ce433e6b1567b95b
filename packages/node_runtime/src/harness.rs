//! The in-process driver of a [`Component`]: serialized messages (a bag's, or another
//! component's outputs) fed in time order on a mock clock, every output captured as the CDR
//! bytes DDS would carry. No DDS, no threads, no wall clock: the same inputs give the same
//! bytes, so replay regression tests compare outputs exactly.

use std::path::Path;

use interfaces::{RosAction, RosMessage};

use crate::action::{ActionEvent, GoalId};
use crate::component::{Component, Context, Emitted};
use crate::params::NodeParams;

/// One serialized message on a topic at a time: an input fed or an output captured.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct TopicMessage {
    pub topic: String,
    pub type_name: String,
    /// Log time for inputs, the mock clock's time of publication for outputs (ns).
    pub time_ns: i64,
    /// CDR with its 4-byte encapsulation header.
    pub cdr: Vec<u8>,
}

/// What became of a fed message.
#[derive(Debug)]
pub enum Fed {
    Taken,
    /// The component has no input on this topic.
    NotAnInput,
    Undecodable(interfaces::cdr::CdrError),
}

pub struct Harness<C: Component> {
    component: C,
    now_ns: i64,
    next_tick_ns: Option<i64>,
    emitted: Vec<Emitted>,
    captured: Vec<TopicMessage>,
    goals_sent: u64,
    /// Outputs that did not serialize as their port's type (a component bug).
    pub unencodable: u64,
    /// Why the component stopped the node ([`crate::Context::stop_node`]), if it did.
    pub stopped: Option<String>,
}

impl<C: Component> Harness<C> {
    /// The component on a mock clock that starts at `start_ns`.
    pub fn new(component: C, start_ns: i64) -> Self {
        let next_tick_ns = component
            .tick_period()
            .map(|p| start_ns + p.as_nanos() as i64);
        Harness {
            component,
            now_ns: start_ns,
            next_tick_ns,
            emitted: Vec::new(),
            captured: Vec::new(),
            goals_sent: 0,
            unencodable: 0,
            stopped: None,
        }
    }

    pub fn component(&self) -> &C {
        &self.component
    }

    pub fn component_mut(&mut self) -> &mut C {
        &mut self.component
    }

    pub fn now_ns(&self) -> i64 {
        self.now_ns
    }

    /// Moves the mock clock to `time_ns` (never back), running the ticks due on the way.
    pub fn advance_to(&mut self, time_ns: i64) {
        while let Some(tick) = self.next_tick_ns.filter(|t| *t <= time_ns) {
            self.now_ns = self.now_ns.max(tick);
            self.component.on_tick(&mut Context::new(
                self.now_ns,
                &mut self.emitted,
                &mut self.goals_sent,
            ));
            self.capture();
            self.next_tick_ns = self
                .component
                .tick_period()
                .map(|p| tick + (p.as_nanos() as i64).max(1));
        }
        self.now_ns = self.now_ns.max(time_ns);
    }

    /// One message at `time_ns`: the clock moves there, the component takes it as one batch
    /// ([`Component::on_input`] then [`Component::on_step`]).
    pub fn feed(&mut self, topic: &str, time_ns: i64, cdr: &[u8]) -> Fed {
        self.advance_to(time_ns);
        match self.component.ports().decode(topic, cdr) {
            None => Fed::NotAnInput,
            Some(Err(e)) => Fed::Undecodable(e),
            Some(Ok(input)) => self.take(input),
        }
    }

    /// One input as one batch, now.
    fn take(&mut self, input: C::Input) -> Fed {
        let mut ctx = Context::new(self.now_ns, &mut self.emitted, &mut self.goals_sent);
        self.component.on_input(input, &mut ctx);
        self.component.on_step(&mut ctx);
        self.capture();
        Fed::Taken
    }

    /// [`Self::feed`] of a typed message.
    pub fn feed_message<T: RosMessage>(&mut self, topic: &str, time_ns: i64, message: &T) -> Fed {
        match interfaces::cdr::to_vec(message) {
            Ok(cdr) => self.feed(topic, time_ns, &cdr),
            Err(e) => Fed::Undecodable(e),
        }
    }

    /// A goal for the component's action server `action` at `time_ns`. Its answers are
    /// captured as outputs on `<action>/accept`, `/reject`, `/feedback`, `/succeeded`,
    /// `/aborted`, `/canceled` (the feedback or result as CDR; the goal id for the others).
    pub fn feed_goal<A: RosAction + 'static>(
        &mut self,
        action: &str,
        time_ns: i64,
        id: GoalId,
        goal: A::Goal,
    ) -> Fed {
        let goal: Box<dyn std::any::Any> = Box::new(goal);
        self.feed_action(action, time_ns, ActionEvent::Goal { id, goal })
    }

    /// A client's cancel request for goal `id` of `action`.
    pub fn feed_cancel(&mut self, action: &str, time_ns: i64, id: GoalId) -> Fed {
        self.feed_action(action, time_ns, ActionEvent::Cancel { id })
    }

    fn feed_action(
        &mut self,
        action: &str,
        time_ns: i64,
        event: ActionEvent<Box<dyn std::any::Any>>,
    ) -> Fed {
        self.advance_to(time_ns);
        match self.component.ports().action_event(action, event) {
            Some(input) => self.take(input),
            None => Fed::NotAnInput,
        }
    }

    /// What became of a goal the component sent through its action client `action`: the
    /// server's answer as the component would get it over DDS. Goals the component sends are
    /// captured as `<action>/send_goal` (the goal's CDR) and cancels as `<action>/cancel_goal`
    /// (the goal id).
    pub fn feed_client<A: RosAction + 'static>(
        &mut self,
        action: &str,
        time_ns: i64,
        update: crate::component::ClientUpdate<A>,
    ) -> Fed {
        self.advance_to(time_ns);
        match self
            .component
            .ports()
            .client_update(action, Box::new(update))
        {
            Some(input) => self.take(input),
            None => Fed::NotAnInput,
        }
    }

    /// A call of the component's service `service` at `time_ns`; its response is captured
    /// as an output on `<service>/response` (the response's CDR).
    pub fn feed_call<S: interfaces::RosService + 'static>(
        &mut self,
        service: &str,
        time_ns: i64,
        call: crate::component::CallId,
        request: S::Request,
    ) -> Fed {
        self.advance_to(time_ns);
        match self
            .component
            .ports()
            .service_call(service, call, Box::new(request))
        {
            Some(input) => self.take(input),
            None => Fed::NotAnInput,
        }
    }

    /// The node stopping: [`Component::on_shutdown`] at the current time.
    pub fn shutdown(&mut self) {
        self.component.on_shutdown(&mut Context::new(
            self.now_ns,
            &mut self.emitted,
            &mut self.goals_sent,
        ));
        self.capture();
    }

    /// Feeds every message in order; returns how many the component took.
    pub fn play<'a>(&mut self, messages: impl IntoIterator<Item = &'a TopicMessage>) -> usize {
        let mut taken = 0;
        for m in messages {
            match self.feed(&m.topic, m.time_ns, &m.cdr) {
                Fed::Taken => taken += 1,
                Fed::NotAnInput => {}
                Fed::Undecodable(e) => tracing::warn!("{} at {}: {e}", m.topic, m.time_ns),
            }
        }
        taken
    }

    /// A parameter set as the executor makes it: validated, then offered to the component.
    pub fn set_params(&mut self, params: &C::Params) -> Result<(), String> {
        params.validate()?;
        self.component.on_params(params)
    }

    /// Everything published so far (and forgets it).
    pub fn take_outputs(&mut self) -> Vec<TopicMessage> {
        std::mem::take(&mut self.captured)
    }

    fn capture(&mut self) {
        let ports = self.component.ports();
        for e in self.emitted.drain(..) {
            let captured = match e {
                Emitted::Message { output, message } => {
                    let port = &ports.outputs()[output];
                    port.encode(message.as_ref()).map(|cdr| TopicMessage {
                        topic: port.topic.clone(),
                        type_name: port.type_name.to_owned(),
                        time_ns: self.now_ns,
                        cdr,
                    })
                }
                Emitted::Action {
                    server,
                    goal,
                    reply,
                } => {
                    let port = &ports.action_servers()[server];
                    let (type_name, cdr) = match reply {
                        crate::component::ActionReply::Accept
                        | crate::component::ActionReply::Reject => (port.type_name, goal.to_vec()),
                        _ => match port.encode(&reply) {
                            Some(encoded) => encoded,
                            None => {
                                self.unencodable += 1;
                                continue;
                            }
                        },
                    };
                    Some(TopicMessage {
                        topic: format!("{}/{}", port.name, reply.kind()),
                        type_name: type_name.to_owned(),
                        time_ns: self.now_ns,
                        cdr,
                    })
                }
                Emitted::Stop { reason } => {
                    self.stopped.get_or_insert(reason);
                    continue;
                }
                Emitted::Response {
                    service, response, ..
                } => {
                    let port = &ports.services()[service];
                    port.encode(response.as_ref()).map(|cdr| TopicMessage {
                        topic: format!("{}/response", port.name),
                        type_name: port.type_name.to_owned(),
                        time_ns: self.now_ns,
                        cdr,
                    })
                }
                Emitted::Client {
                    client,
                    goal,
                    request,
                } => {
                    let port = &ports.action_clients()[client];
                    match request {
                        crate::component::ClientRequest::SendGoal(g) => {
                            port.encode_goal(g.as_ref()).map(|cdr| TopicMessage {
                                topic: format!("{}/send_goal", port.name),
                                type_name: port.type_name.to_owned(),
                                time_ns: self.now_ns,
                                cdr,
                            })
                        }
                        crate::component::ClientRequest::Cancel => Some(TopicMessage {
                            topic: format!("{}/cancel_goal", port.name),
                            type_name: port.type_name.to_owned(),
                            time_ns: self.now_ns,
                            cdr: goal.to_vec(),
                        }),
                    }
                }
            };
            match captured {
                Some(m) => self.captured.push(m),
                None => self.unencodable += 1,
            }
        }
    }
}

/// Every message of a bag (directory or `.mcap`), in log-time order.
pub fn read_bag(path: &Path) -> Result<Vec<TopicMessage>, bag::BagError> {
    let reader = bag::BagReader::open(path)?;
    let mut out = Vec::new();
    for m in reader.messages(&bag::ReadFilter::default())? {
        let m = m?;
        out.push(TopicMessage {
            topic: m.topic.to_string(),
            type_name: m.type_name.to_string(),
            time_ns: m.log_time as i64,
            cdr: m.data,
        });
    }
    out.sort_by_key(|m| m.time_ns);
    Ok(out)
}

/// Two time-ordered streams as one, `first`'s message before `second`'s at equal times (a
/// component's outputs after the inputs that caused them).
pub fn merge(first: &[TopicMessage], second: &[TopicMessage]) -> Vec<TopicMessage> {
    let mut out: Vec<TopicMessage> = first.iter().chain(second).cloned().collect();
    out.sort_by_key(|m| m.time_ns);
    out
}

#[cfg(test)]
mod tests {
    use std::time::Duration;

    use interfaces::std_msgs::msg::String as RosString;
    use serde::{Deserialize, Serialize};

    use super::*;
    use crate::QosClass;
    use crate::component::{Output, Ports};

    #[derive(Debug, Clone, Default, Serialize, Deserialize)]
    struct Params {
        prefix: String,
    }
    impl NodeParams for Params {
        fn validate(&self) -> Result<(), String> {
            if self.prefix.len() > 8 {
                return Err("prefix: at most 8 characters".into());
            }
            Ok(())
        }
    }

    /// Echoes each input with its prefix, counts batches, and says "tick" every 100 ms.
    struct Echo {
        ports: Ports<RosString>,
        out: Output<RosString>,
        prefix: String,
        steps: usize,
    }

    impl Echo {
        fn new() -> Echo {
            let mut ports = Ports::default();
            ports.input("/in", QosClass::Reliable, |m: RosString| m);
            let out = ports.output("/out", QosClass::Reliable);
            Echo {
                ports,
                out,
                prefix: String::new(),
                steps: 0,
            }
        }
    }

    impl Component for Echo {
        type Params = Params;
        type Input = RosString;
        fn ports(&self) -> &Ports<RosString> {
            &self.ports
        }
        fn on_input(&mut self, input: RosString, ctx: &mut Context<'_>) {
            let data = format!("{}{}@{}", self.prefix, input.data, ctx.now_ns());
            ctx.publish(self.out, RosString { data });
        }
        fn on_step(&mut self, _ctx: &mut Context<'_>) {
            self.steps += 1;
        }
        fn tick_period(&self) -> Option<Duration> {
            Some(Duration::from_millis(100))
        }
        fn on_tick(&mut self, ctx: &mut Context<'_>) {
            ctx.publish(
                self.out,
                RosString {
                    data: format!("tick@{}", ctx.now_ns()),
                },
            );
        }
        fn on_params(&mut self, params: &Params) -> Result<(), String> {
            if params.prefix == "no" {
                return Err("the component refuses 'no'".into());
            }
            self.prefix = params.prefix.clone();
            Ok(())
        }
    }

    fn text(m: &TopicMessage) -> String {
        interfaces::cdr::from_bytes::<RosString>(&m.cdr)
            .unwrap()
            .data
    }

    #[test]
    fn inputs_ticks_and_parameters_on_the_mock_clock() {
        let mut h = Harness::new(Echo::new(), 1_000);
        let msg = |s: &str| RosString { data: s.into() };
        assert!(matches!(
            h.feed_message("/in", 50_000_000, &msg("a")),
            Fed::Taken
        ));
        assert!(matches!(
            h.feed_message("/other", 60_000_000, &msg("x")),
            Fed::NotAnInput
        ));
        assert!(matches!(
            h.feed("/in", 70_000_000, &[0, 1, 0, 0, 9]),
            Fed::Undecodable(_)
        ));
        assert!(
            h.set_params(&Params {
                prefix: "toolongprefix".into()
            })
            .is_err()
        );
        assert!(
            h.set_params(&Params {
                prefix: "no".into()
            })
            .is_err()
        );
        h.set_params(&Params { prefix: ">".into() }).unwrap();
        // Ticks due before the input at 250 ms run first, at their own times.
        h.feed_message("/in", 250_000_000, &msg("b"));
        let out = h.take_outputs();
        let texts: Vec<String> = out.iter().map(text).collect();
        assert_eq!(
            texts,
            [
                "a@50000000",
                "tick@100001000",
                "tick@200001000",
                ">b@250000000"
            ]
        );
        assert_eq!(out[3].time_ns, 250_000_000);
        assert_eq!(out[3].topic, "/out");
        assert_eq!(out[3].type_name, "std_msgs/msg/String");
        assert_eq!(h.component().steps, 2, "one step per message taken");
        assert!(h.take_outputs().is_empty());
    }

    #[test]
    fn merged_streams_put_outputs_after_their_inputs() {
        let m = |topic: &str, t: i64| TopicMessage {
            topic: topic.into(),
            type_name: String::new(),
            time_ns: t,
            cdr: vec![],
        };
        let merged = merge(&[m("in", 1), m("in", 2)], &[m("out", 1), m("out", 3)]);
        let order: Vec<(&str, i64)> = merged
            .iter()
            .map(|x| (x.topic.as_str(), x.time_ns))
            .collect();
        assert_eq!(order, [("in", 1), ("out", 1), ("in", 2), ("out", 3)]);
    }

    /// Sends an Inspect goal per input; says how each goal ended.
    struct Asker {
        ports: Ports<AskerIn>,
        client: crate::component::ActionClientPort<Inspect>,
        out: Output<RosString>,
    }

    enum AskerIn {
        Go,
        Update(crate::component::ClientUpdate<Inspect>),
    }

    impl Component for Asker {
        type Params = Params;
        type Input = AskerIn;
        fn ports(&self) -> &Ports<AskerIn> {
            &self.ports
        }
        fn on_input(&mut self, input: AskerIn, ctx: &mut Context<'_>) {
            match input {
                AskerIn::Go => {
                    let id = ctx.send_goal(self.client, Default::default());
                    ctx.publish(
                        self.out,
                        RosString {
                            data: format!("sent {}", id[0]),
                        },
                    );
                }
                AskerIn::Update(u) => {
                    if let crate::component::ClientEvent::Done { status, .. } = u.event {
                        let data = format!("goal {} ended {status}", u.goal[0]);
                        ctx.publish(self.out, RosString { data });
                    }
                }
            }
        }
    }

    use interfaces::strawberry_interfaces::action::Inspect;

    #[test]
    fn goals_sent_are_captured_and_their_answers_fed_back() {
        let mut ports = Ports::default();
        ports.input("/go", QosClass::Reliable, |_: RosString| AskerIn::Go);
        let client = ports.action_client::<Inspect>("/inspect", AskerIn::Update);
        let out = ports.output("/out", QosClass::Reliable);
        let mut h = Harness::new(Asker { ports, client, out }, 0);
        h.feed_message("/go", 10, &RosString::default());
        h.feed_message("/go", 20, &RosString::default());
        let sent = h.take_outputs();
        let topics: Vec<&str> = sent.iter().map(|m| m.topic.as_str()).collect();
        assert_eq!(
            topics,
            ["/inspect/send_goal", "/out", "/inspect/send_goal", "/out"]
        );
        assert_eq!(text(&sent[3]), "sent 2", "ids count up per driver");
        let mut id = [0u8; 16];
        id[0] = 2;
        id[8..].copy_from_slice(b"goal-ids");
        let update = crate::component::ClientUpdate::<Inspect> {
            goal: id,
            event: crate::component::ClientEvent::Done {
                status: 4,
                result: Default::default(),
            },
        };
        assert!(matches!(h.feed_client("/inspect", 30, update), Fed::Taken));
        assert_eq!(text(&h.take_outputs()[0]), "goal 2 ended 4");
    }
}
