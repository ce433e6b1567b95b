//! The runtime over real DDS, Rust to Rust: parameter services answer ros2-client clients of
//! both request mappings, remaps and namespaces resolve, an action completes.
//! (Python Cyclone DDS and C++ Fast DDS peers are in tests/interop at the repository root.)

use std::time::{Duration, Instant};

use interfaces::rcl_interfaces::msg::{Parameter, ParameterValue};
use interfaces::rcl_interfaces::srv::{
    GetParameters_Request, GetParameters_Response, SetParameters_Request, SetParameters_Response,
};
use node_runtime::{Node, NodeParams, QosClass};
use ros2_client::{Name, ServiceMapping, ServiceTypeName};
use serde::{Deserialize, Serialize};

#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
struct Params {
    rate_hz: f64,
    label: String,
}

impl Default for Params {
    fn default() -> Self {
        Params {
            rate_hz: 10.0,
            label: "a".into(),
        }
    }
}

impl NodeParams for Params {
    fn validate(&self) -> Result<(), String> {
        if self.rate_hz <= 0.0 {
            return Err("rate_hz must be positive".into());
        }
        Ok(())
    }
}

fn domain() -> u16 {
    // A domain no other process on the machine holds; the test binaries' ranges do not overlap
    // either: arm_driver 110-139, servo 140-169, node_runtime 170-209, demo 210-229.
    node_runtime::domain_lease::process_domain(170..=209)
}

/// A node without parameters or arguments on this process's domain.
fn plain_node(name: &str) -> Node<node_runtime::NoParams> {
    Node::in_domain(name, Vec::<String>::new(), domain()).unwrap()
}

fn call<Req, Resp>(
    client: &ros2_client::Client<Req, Resp>,
    request: Req,
    server: &mut dyn FnMut(),
) -> Resp
where
    Req: ros2_client::Message + Clone + 'static,
    Resp: ros2_client::Message + 'static,
{
    let deadline = Instant::now() + Duration::from_secs(20);
    let mut sent = Vec::new();
    let mut last_send: Option<Instant> = None;
    while Instant::now() < deadline {
        // Resend until discovery has matched the endpoints (the first requests may be lost).
        if last_send.is_none_or(|at| at.elapsed() > Duration::from_millis(500)) {
            sent.push(client.send_request(request.clone()).expect("send"));
            last_send = Some(Instant::now());
        }
        server();
        // Replies to other clients share the reply topic: take only our own.
        if let Ok(Some((id, response))) = client.receive_response()
            && sent.contains(&id)
        {
            return response;
        }
        std::thread::sleep(Duration::from_millis(10));
    }
    panic!("no response within 20 s");
}

/// A ros2-client client of service type `pkg/srv/Name` on `service`.
fn client<Req, Resp>(
    node: &mut Node<node_runtime::NoParams>,
    mapping: ServiceMapping,
    service: &str,
    service_type: (&str, &str),
) -> ros2_client::Client<Req, Resp>
where
    Req: ros2_client::Message + Clone + 'static,
    Resp: ros2_client::Message + 'static,
{
    node.ros_node()
        .create_client::<Req, Resp>(
            mapping,
            &Name::parse(service).unwrap(),
            &ServiceTypeName::new(service_type.0, service_type.1),
            QosClass::Services.profile(),
            QosClass::Services.profile(),
        )
        .unwrap()
}

#[test]
fn parameter_services_answer_both_mappings() {
    let node = Node::<Params>::in_domain(
        "params_under_test",
        ["--ros-args", "-r", "__ns:=/robot1", "-p", "label:=b"],
        domain(),
    )
    .unwrap();
    assert_eq!(node.fully_qualified_name(), "/robot1/params_under_test");
    let mut client_node = plain_node("param_client");
    for mapping in [ServiceMapping::Enhanced, ServiceMapping::Cyclone] {
        let get = client::<GetParameters_Request, GetParameters_Response>(
            &mut client_node,
            mapping,
            "/robot1/params_under_test/get_parameters",
            ("rcl_interfaces", "GetParameters"),
        );
        let response = call(
            &get,
            GetParameters_Request {
                names: vec!["label".into(), "nope".into()],
            },
            &mut || {},
        );
        assert_eq!(response.values[0].string_value, "b", "{mapping:?}");
        assert_eq!(response.values[1].r#type, 0, "unknown names read NOT_SET");

        let set = client::<SetParameters_Request, SetParameters_Response>(
            &mut client_node,
            mapping,
            "/robot1/params_under_test/set_parameters",
            ("rcl_interfaces", "SetParameters"),
        );
        let double = |v: f64| ParameterValue {
            r#type: 3,
            double_value: v,
            ..Default::default()
        };
        let response = call(
            &set,
            SetParameters_Request {
                parameters: vec![
                    Parameter {
                        name: "rate_hz".into(),
                        value: double(-1.0),
                    },
                    Parameter {
                        name: "rate_hz".into(),
                        value: double(20.0),
                    },
                ],
            },
            &mut || {},
        );
        assert!(!response.results[0].successful);
        assert!(
            response.results[0].reason.contains("positive"),
            "{:?}",
            response.results[0]
        );
        assert!(response.results[1].successful);
        assert_eq!(node.params().get().rate_hz, 20.0);
    }
}

#[test]
fn names_resolve_with_namespace_and_remaps() {
    let node = Node::<node_runtime::NoParams>::in_domain(
        "resolver",
        [
            "--ros-args",
            "-r",
            "__ns:=/r1",
            "-r",
            "image:=/camera/image_raw",
            "--",
            "extra",
        ],
        domain(),
    )
    .unwrap();
    assert_eq!(node.resolve("image"), "/camera/image_raw");
    assert_eq!(node.resolve("scan"), "/r1/scan");
    assert_eq!(node.resolve("~/status"), "/r1/resolver/status");
    assert_eq!(node.resolve("/tf"), "/tf");
    assert_eq!(node.args(), ["extra"]);
}

#[test]
fn a_node_takes_its_domain_from_its_options() {
    use interfaces::std_msgs::msg::String as RosString;
    let err = Node::<node_runtime::NoParams>::in_domain("far", Vec::<String>::new(), 233)
        .err()
        .unwrap();
    assert!(err.to_string().contains("0..=232"), "{err}");
    // Two nodes on the option's domain meet; the environment is not read.
    let d = domain();
    let mut a =
        Node::<node_runtime::NoParams>::in_domain("talker", Vec::<String>::new(), d).unwrap();
    let mut b =
        Node::<node_runtime::NoParams>::in_domain("listener", Vec::<String>::new(), d).unwrap();
    let publisher = a
        .publisher::<RosString>("/chatter", QosClass::Reliable)
        .unwrap();
    let subscription = b
        .subscription::<RosString>("/chatter", QosClass::Reliable)
        .unwrap();
    let deadline = Instant::now() + Duration::from_secs(20);
    while Instant::now() < deadline {
        publisher
            .publish(RosString {
                data: "hello".into(),
            })
            .unwrap();
        if let Ok(Some((m, _))) = subscription.take() {
            assert_eq!(m.data, "hello");
            return;
        }
        std::thread::sleep(Duration::from_millis(100));
    }
    panic!("nothing heard on domain {d}");
}

#[test]
fn bad_parameters_fail_the_start_clearly() {
    let err = Node::<Params>::in_domain("bad", ["--ros-args", "-p", "rate:=1.0"], domain())
        .err()
        .unwrap();
    assert!(
        err.to_string().contains("unknown parameter 'rate'"),
        "{err}"
    );
    let err = Node::<Params>::in_domain("bad", ["--ros-args", "-p", "rate_hz:=fast"], domain())
        .err()
        .unwrap();
    assert!(
        err.to_string().contains("is a double, got a string"),
        "{err}"
    );
}

#[test]
fn sim_time_follows_clock_and_logs_reach_rosout() {
    use interfaces::builtin_interfaces::msg::Time;
    use interfaces::rcl_interfaces::msg::Log;
    use interfaces::rosgraph_msgs::msg::Clock;
    let mut publisher_node = plain_node("clock_source");
    let clock = publisher_node
        .publisher::<Clock>("/clock", QosClass::Clock)
        .unwrap();
    let rosout = publisher_node
        .subscription::<Log>("/rosout", QosClass::Rosout)
        .unwrap();
    let node = Node::<Params>::in_domain(
        "sim_timed",
        ["--ros-args", "-p", "use_sim_time:=true"],
        domain(),
    )
    .unwrap();
    assert!(node.clock().use_sim_time());
    let deadline = Instant::now() + Duration::from_secs(20);
    let mut saw_log = false;
    let mut saw_time = false;
    while Instant::now() < deadline && !(saw_log && saw_time) {
        clock
            .publish(Clock {
                clock: Time {
                    sec: 42,
                    nanosec: 7,
                },
            })
            .unwrap();
        if node.now()
            == (Time {
                sec: 42,
                nanosec: 7,
            })
        {
            saw_time = true;
        }
        while let Ok(Some((log, _))) = rosout.take() {
            // Every node announces itself; the announcement is stamped with its clock.
            if log.name == "/sim_timed" && log.msg.contains("up on ROS_DOMAIN_ID") {
                assert_eq!(log.level, Log::INFO);
                saw_log = true;
            }
        }
        std::thread::sleep(Duration::from_millis(50));
    }
    assert!(
        saw_time,
        "node time never followed /clock (now = {:?})",
        node.now()
    );
    assert!(saw_log, "the node's start-up line never reached /rosout");
}

#[test]
fn malformed_requests_are_dropped_and_the_server_keeps_serving() {
    use interfaces::std_msgs::msg::String as RosString;
    let _node = Node::<Params>::in_domain("robust", Vec::<String>::new(), domain()).unwrap();
    let mut client_node = plain_node("robust_client");
    // The right service type on the wire, a wrong payload: a string where names[] should be.
    let bad = client::<RosString, GetParameters_Response>(
        &mut client_node,
        ServiceMapping::Enhanced,
        "/robust/get_parameters",
        ("rcl_interfaces", "GetParameters"),
    );
    let good = client::<GetParameters_Request, GetParameters_Response>(
        &mut client_node,
        ServiceMapping::Enhanced,
        "/robust/get_parameters",
        ("rcl_interfaces", "GetParameters"),
    );
    for _ in 0..5 {
        bad.send_request(RosString { data: "x".into() }).unwrap();
        std::thread::sleep(Duration::from_millis(50));
    }
    let response = call(
        &good,
        GetParameters_Request {
            names: vec!["label".into()],
        },
        &mut || {},
    );
    assert_eq!(response.values[0].string_value, "a");
}

/// rcl_action keeps the newest results: ended goals expire oldest first, whatever their
/// random ids.
#[test]
fn ended_goals_expire_oldest_first() {
    use interfaces::strawberry_interfaces::action::{Inspect, Inspect_Goal, Inspect_Result};
    use node_runtime::{ActionClient, ActionEvent};
    let mut server_node = plain_node("expiry_server");
    let mut server = server_node.action_server::<Inspect>("/expiry").unwrap();
    let mut client_node = plain_node("expiry_client");
    let mut client = ActionClient::<Inspect>::new(&mut client_node, "/expiry").unwrap();
    let mut sent = Vec::new();
    for _ in 0..5 {
        sent.push(client.send_goal(Inspect_Goal::default()).unwrap());
    }
    // Accept all, then end them in the reverse of their sending order.
    let deadline = Instant::now() + Duration::from_secs(30);
    let mut accepted = Vec::new();
    while accepted.len() < sent.len() {
        assert!(Instant::now() < deadline, "goals not received");
        for event in server.poll(server_node.now()) {
            if let ActionEvent::Goal { id, .. } = event {
                server.accept(&id, server_node.now()).unwrap();
                accepted.push(id);
            }
        }
        client.poll().unwrap();
        std::thread::sleep(Duration::from_millis(10));
    }
    let mut order = sent.clone();
    order.reverse();
    for id in &order {
        server.succeed(id, Inspect_Result::default()).unwrap();
    }
    server.expire(2);
    assert_eq!(server.ended_goals(), order[3..].to_vec());
}

/// A reply larger than one datagram goes as DATA_FRAGs with the request's identity in inline
/// QoS: a row's result (24 berries ≈ 2.5 KB, 200 ≈ 20 KB) must reach the client (rustdds 0.15.1
/// wrote those fragments a byte long; third_party/rustdds/PATCHES.md).
#[test]
fn large_results_reach_the_client() {
    use interfaces::strawberry_interfaces::action::{
        InspectRow, InspectRow_Goal, InspectRow_Result,
    };
    use interfaces::strawberry_interfaces::msg::MappedBerry;
    use node_runtime::{ActionClient, ActionEvent};
    let mut server_node = plain_node("big_server");
    let mut server = server_node.action_server::<InspectRow>("/big").unwrap();
    let mut client_node = plain_node("big_client");
    let mut client = ActionClient::<InspectRow>::new(&mut client_node, "/big").unwrap();
    for berries in [2usize, 24, 200] {
        let id = client.send_goal(InspectRow_Goal::default()).unwrap();
        let deadline = Instant::now() + Duration::from_secs(30);
        let mut done = false;
        while Instant::now() < deadline {
            for event in server.poll(server_node.now()) {
                if let ActionEvent::Goal { id: goal, .. } = event {
                    server.accept(&goal, server_node.now()).unwrap();
                    let result = InspectRow_Result {
                        berries: (0..berries)
                            .map(|i| MappedBerry {
                                id: i as u32,
                                reason: "not reached from any stop so far".into(),
                                ..Default::default()
                            })
                            .collect(),
                        ..Default::default()
                    };
                    server.succeed(&goal, result).unwrap();
                }
            }
            client.poll().unwrap();
            if let Some((_, result)) = client.result(&id) {
                assert_eq!(result.berries.len(), berries);
                done = true;
                break;
            }
            std::thread::sleep(Duration::from_millis(10));
        }
        assert!(done, "{berries}-berry result not received");
    }
}

/// Multiplies each number by its live `gain`; refuses a gain of 13 itself (beyond what
/// `validate` checks), to show that a set reaches the component before the reply.
struct Scaler {
    ports: node_runtime::Ports<interfaces::std_msgs::msg::String>,
    out: node_runtime::Output<interfaces::std_msgs::msg::String>,
    gain: f64,
}

impl node_runtime::Component for Scaler {
    type Params = Params;
    type Input = interfaces::std_msgs::msg::String;
    fn ports(&self) -> &node_runtime::Ports<Self::Input> {
        &self.ports
    }
    fn on_input(&mut self, input: Self::Input, ctx: &mut node_runtime::Context<'_>) {
        let x: f64 = input.data.parse().unwrap_or(f64::NAN);
        let data = format!("{}", x * self.gain);
        ctx.publish(self.out, interfaces::std_msgs::msg::String { data });
    }
    fn on_params(&mut self, params: &Params) -> Result<(), String> {
        if params.rate_hz == 13.0 {
            return Err("13 is refused by the component".into());
        }
        self.gain = params.rate_hz;
        Ok(())
    }
}

#[test]
fn a_component_over_dds_takes_inputs_and_sets_before_the_reply() {
    use interfaces::std_msgs::msg::String as RosString;
    let node = Node::<Params>::in_domain(
        "scaler",
        ["--ros-args", "-r", "/numbers:=/remapped_numbers"],
        domain(),
    )
    .unwrap();
    let mut ports = node_runtime::Ports::default();
    ports.input("/numbers", QosClass::Reliable, |m: RosString| m);
    let out = ports.output("/scaled", QosClass::Reliable);
    let gain = node.params().get().rate_hz;
    let mut executor = node_runtime::Executor::new(node, Scaler { ports, out, gain }).unwrap();

    let mut peer = plain_node("scaler_peer");
    let numbers = peer
        .publisher::<RosString>("/remapped_numbers", QosClass::Reliable)
        .unwrap();
    let scaled = peer
        .subscription::<RosString>("/scaled", QosClass::Reliable)
        .unwrap();
    // Until discovery matched both ways, resend; the answer is gain x 2.
    let answer = |executor: &mut node_runtime::Executor<Scaler>, want: &str| {
        let deadline = Instant::now() + Duration::from_secs(20);
        let mut last_send: Option<Instant> = None;
        while Instant::now() < deadline {
            if last_send.is_none_or(|t| t.elapsed() > Duration::from_millis(300)) {
                numbers.publish(RosString { data: "2".into() }).unwrap();
                last_send = Some(Instant::now());
            }
            executor.spin_once();
            while let Ok(Some((m, _))) = scaled.take() {
                if m.data == want {
                    return;
                }
            }
        }
        panic!("no {want} on /scaled within 20 s");
    };
    answer(&mut executor, "20");

    let set = client::<SetParameters_Request, SetParameters_Response>(
        &mut peer,
        ServiceMapping::Enhanced,
        "/scaler/set_parameters",
        ("rcl_interfaces", "SetParameters"),
    );
    let gain = |v: f64| SetParameters_Request {
        parameters: vec![Parameter {
            name: "rate_hz".into(),
            value: ParameterValue {
                r#type: 3,
                double_value: v,
                ..Default::default()
            },
        }],
    };
    let refused = call(&set, gain(13.0), &mut || executor.spin_once());
    assert!(!refused.results[0].successful);
    assert!(
        refused.results[0]
            .reason
            .contains("refused by the component")
    );
    assert_eq!(
        executor.node().params().get().rate_hz,
        10.0,
        "nothing changed"
    );
    let taken = call(&set, gain(3.0), &mut || executor.spin_once());
    assert!(taken.results[0].successful);
    // The component took the gain before the reply: the very next input is scaled by it.
    assert_eq!(executor.component().gain, 3.0);
    answer(&mut executor, "6");
}

/// Sends an Inspect goal for every number that comes in, cancels on "cancel", and publishes
/// what becomes of its goals.
struct Asker {
    ports: node_runtime::Ports<AskerInput>,
    inspect: node_runtime::component::ActionClientPort<
        interfaces::strawberry_interfaces::action::Inspect,
    >,
    said: node_runtime::Output<interfaces::std_msgs::msg::String>,
    sent: Vec<node_runtime::GoalId>,
}

enum AskerInput {
    Say(interfaces::std_msgs::msg::String),
    Inspect(
        node_runtime::component::ClientUpdate<interfaces::strawberry_interfaces::action::Inspect>,
    ),
}

impl node_runtime::Component for Asker {
    type Params = node_runtime::NoParams;
    type Input = AskerInput;
    fn ports(&self) -> &node_runtime::Ports<AskerInput> {
        &self.ports
    }
    fn on_input(&mut self, input: AskerInput, ctx: &mut node_runtime::Context<'_>) {
        use node_runtime::component::ClientEvent;
        let text = match input {
            AskerInput::Say(m) if m.data == "cancel" => {
                for id in &self.sent {
                    ctx.cancel_goal(self.inspect, *id);
                }
                return;
            }
            AskerInput::Say(m) => {
                let goal = interfaces::strawberry_interfaces::action::Inspect_Goal {
                    track_ids: vec![m.data.parse().unwrap_or(0)],
                    ..Default::default()
                };
                self.sent.push(ctx.send_goal(self.inspect, goal));
                return;
            }
            AskerInput::Inspect(u) => match u.event {
                ClientEvent::Accepted => "accepted".to_string(),
                ClientEvent::Rejected => "rejected".to_string(),
                ClientEvent::TimedOut => "timed out".to_string(),
                ClientEvent::Feedback(f) => format!("feedback {}", f.track_id),
                ClientEvent::CancelAnswered(code) => format!("cancel answered {code}"),
                ClientEvent::Done { status, result } => {
                    format!("done {status} {}", result.message)
                }
            },
        };
        ctx.publish(self.said, interfaces::std_msgs::msg::String { data: text });
    }
}

#[test]
fn a_component_sends_goals_and_hears_what_becomes_of_them() {
    use interfaces::std_msgs::msg::String as RosString;
    use interfaces::strawberry_interfaces::action::{Inspect, Inspect_Feedback, Inspect_Result};
    use node_runtime::ActionEvent;
    let node = plain_node("asker");
    let mut ports = node_runtime::Ports::default();
    ports.input("/say", QosClass::Reliable, AskerInput::Say);
    let inspect = ports.action_client::<Inspect>("/test_inspect", AskerInput::Inspect);
    let said = ports.output("/said", QosClass::Reliable);
    let asker = Asker {
        ports,
        inspect,
        said,
        sent: Vec::new(),
    };
    let mut executor = node_runtime::Executor::new(node, asker).unwrap();

    let mut peer = plain_node("inspect_server_peer");
    let mut server = peer.action_server::<Inspect>("/test_inspect").unwrap();
    let say = peer
        .publisher::<RosString>("/say", QosClass::Reliable)
        .unwrap();
    let heard = peer
        .subscription::<RosString>("/said", QosClass::Reliable)
        .unwrap();
    // The server: goal 1 gets feedback and succeeds; goal 2 runs until canceled.
    let mut running = Vec::new();
    let mut log: Vec<String> = Vec::new();
    let deadline = Instant::now() + Duration::from_secs(30);
    let mut step = 0;
    let mut last_say: Option<Instant> = None;
    while Instant::now() < deadline {
        executor.spin_once();
        for event in server.poll(peer.now()) {
            match event {
                ActionEvent::Goal { id, goal } => {
                    server.accept(&id, peer.now()).unwrap();
                    if goal.track_ids == [1] {
                        let fb = Inspect_Feedback {
                            track_id: 1,
                            ..Default::default()
                        };
                        server.publish_feedback(&id, fb).unwrap();
                        let result = Inspect_Result {
                            message: "one".into(),
                            ..Default::default()
                        };
                        server.succeed(&id, result).unwrap();
                    } else {
                        running.push(id);
                    }
                }
                ActionEvent::Cancel { id } => {
                    let result = Inspect_Result {
                        message: "stopped".into(),
                        ..Default::default()
                    };
                    server.canceled(&id, result).unwrap();
                }
            }
        }
        while let Ok(Some((m, _))) = heard.take() {
            log.push(m.data);
        }
        // Say "1" until it is answered, then "2", then "cancel" once 2 runs.
        let (word, done) = match step {
            0 => ("1", log.iter().any(|l| l.starts_with("done 4 one"))),
            1 => ("2", !running.is_empty()),
            2 => (
                "cancel",
                log.iter().any(|l| l.starts_with("done 5 stopped")),
            ),
            _ => break,
        };
        if done {
            step += 1;
            last_say = None;
        } else if last_say.is_none_or(|t| t.elapsed() > Duration::from_millis(500)) {
            say.publish(RosString { data: word.into() }).unwrap();
            last_say = Some(Instant::now());
        }
        std::thread::sleep(Duration::from_millis(5));
    }
    assert_eq!(step, 3, "{log:?}");
    assert!(log.iter().any(|l| l == "accepted"), "{log:?}");
    assert!(log.iter().any(|l| l == "feedback 1"), "{log:?}");
    assert!(
        log.iter().any(|l| l.starts_with("cancel answered 0")),
        "{log:?}"
    );
}
