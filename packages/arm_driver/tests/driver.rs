//! The arm driver as a process, driven over DDS by node_runtime's ActionClient (the same
//! client the servo node uses): a valid trajectory completes, one beyond the limits is
//! refused, a cancel mid-motion stops the arm, the command-stream watchdog stops it, a bad
//! backend fails the start with a clear message.

mod common;

use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

use common::{goal, trajectory};
use interfaces::action_msgs::msg::GoalStatus;
use interfaces::control_msgs::action::{FollowJointTrajectory, FollowJointTrajectory_Result};
use interfaces::sensor_msgs::msg::JointState;
use interfaces::trajectory_msgs::msg::{JointTrajectory, JointTrajectoryPoint};
use node_runtime::{ActionClient, GoalState, NoParams, Node, QosClass, Subscription};
use robot_description::HOME;
use trajectory::secs_to_duration;

fn domain() -> u16 {
    // A domain no other process on the machine holds; the test binaries' ranges do not overlap
    // either: arm_driver 110-139, servo 140-169, node_runtime 170-209, demo 210-229.
    node_runtime::domain_lease::process_domain(110..=139)
}

struct Driver(Child);

impl Drop for Driver {
    fn drop(&mut self) {
        let _ = self.0.kill();
        let _ = self.0.wait();
    }
}

fn spawn_driver(extra: &[&str]) -> Driver {
    let mut args = vec!["--ros-args", "-p", "command_timeout:=0.3"];
    args.extend_from_slice(extra);
    let child = Command::new(env!("CARGO_BIN_EXE_arm_driver"))
        .args(&args)
        .env("ROS_DOMAIN_ID", domain().to_string())
        .env("RUST_LOG", "info")
        .stdout(Stdio::null())
        .stderr(Stdio::inherit())
        .spawn()
        .expect("arm_driver starts");
    Driver(child)
}

struct Peer {
    node: Node<NoParams>,
    joints: Subscription<JointState>,
    latest: Option<JointState>,
}

impl Peer {
    fn new() -> Peer {
        let mut node =
            Node::<NoParams>::in_domain("arm_test", Vec::<String>::new(), domain()).unwrap();
        let joints = node
            .subscription::<JointState>("/joint_states", QosClass::Reliable)
            .unwrap();
        Peer {
            node,
            joints,
            latest: None,
        }
    }

    fn positions(&mut self) -> Option<Vec<f64>> {
        while let Ok(Some((msg, _))) = self.joints.take() {
            self.latest = Some(msg);
        }
        self.latest.as_ref().map(|m| m.position.clone())
    }

    /// The driver is up once its joint states arrive.
    fn wait_for_joints(&mut self) -> Vec<f64> {
        let until = Instant::now() + Duration::from_secs(20);
        while Instant::now() < until {
            if let Some(p) = self.positions() {
                return p;
            }
            std::thread::sleep(Duration::from_millis(20));
        }
        panic!("no /joint_states from the arm driver within 20 s");
    }

    /// Positions after `wait`.
    fn positions_after(&mut self, wait: Duration) -> Vec<f64> {
        std::thread::sleep(wait);
        self.positions().expect("joint states")
    }
}

fn client(peer: &mut Peer) -> ActionClient<FollowJointTrajectory> {
    ActionClient::<FollowJointTrajectory>::new(&mut peer.node, arm_controller::ACTION_NAME).unwrap()
}

fn wait_state(
    client: &mut ActionClient<FollowJointTrajectory>,
    id: &node_runtime::GoalId,
    done: impl Fn(GoalState) -> bool,
) -> GoalState {
    let until = Instant::now() + Duration::from_secs(20);
    while Instant::now() < until {
        client.poll().unwrap();
        let state = client.state(id).unwrap();
        if done(state) {
            return state;
        }
        std::thread::sleep(Duration::from_millis(10));
    }
    panic!("goal still {:?} after 20 s", client.state(id));
}

#[test]
fn valid_trajectory_completes() {
    let _driver = spawn_driver(&[]);
    let mut peer = Peer::new();
    let start = peer.wait_for_joints();
    assert!(
        (start[2] - HOME[2]).abs() < 1e-6,
        "starts at home: {start:?}"
    );
    let mut client = client(&mut peer);
    let target = [0.3, 0.2, 1.37, 0.1, 0.5];
    let id = client.send_goal(goal(target, 1.5)).unwrap();
    let (status, result) = client
        .wait_for_result(&id, Duration::from_secs(20), Duration::from_millis(10))
        .unwrap()
        .expect("a result");
    assert_eq!(status, GoalStatus::STATUS_SUCCEEDED, "{result:?}");
    assert_eq!(result.error_code, FollowJointTrajectory_Result::SUCCESSFUL);
    let end = peer.positions_after(Duration::from_millis(200));
    for i in 0..5 {
        assert!((end[i] - target[i]).abs() < 0.02, "joint {i}: {end:?}");
    }
}

#[test]
fn trajectory_beyond_the_limits_is_refused() {
    let _driver = spawn_driver(&[]);
    let mut peer = Peer::new();
    let start = peer.wait_for_joints();
    let mut client = client(&mut peer);
    // j2's upper limit is 120° (2.094 rad).
    let id = client
        .send_goal(goal([0.0, 2.5, 0.5, 0.0, 0.0], 2.0))
        .unwrap();
    let state = wait_state(&mut client, &id, |s| s != GoalState::Pending);
    assert_eq!(state, GoalState::Rejected);
    let after = peer.positions_after(Duration::from_millis(300));
    for i in 0..5 {
        assert!(
            (after[i] - start[i]).abs() < 1e-6,
            "the arm moved: {after:?}"
        );
    }
}

#[test]
fn cancel_mid_motion_stops_the_arm() {
    let _driver = spawn_driver(&[]);
    let mut peer = Peer::new();
    peer.wait_for_joints();
    let mut client = client(&mut peer);
    let target = [1.2, 0.0, HOME[2], 0.0, 0.0];
    let id = client.send_goal(goal(target, 4.0)).unwrap();
    wait_state(&mut client, &id, |s| matches!(s, GoalState::Active(_)));
    // Let it get under way.
    let until = Instant::now() + Duration::from_secs(10);
    while peer.positions().is_none_or(|p| p[0] < 0.2) {
        assert!(Instant::now() < until, "the arm never moved");
        client.poll().unwrap();
        std::thread::sleep(Duration::from_millis(10));
    }
    client.cancel(&id).unwrap();
    let (status, _) = client
        .wait_for_result(&id, Duration::from_secs(10), Duration::from_millis(10))
        .unwrap()
        .expect("a result");
    assert_eq!(status, GoalStatus::STATUS_CANCELED);
    let a = peer.positions_after(Duration::from_millis(300));
    let b = peer.positions_after(Duration::from_millis(700));
    assert!(a[0] < 1.0, "the arm went on to the target: {a:?}");
    assert!(
        (a[0] - b[0]).abs() < 0.005,
        "the arm still moves: {a:?} -> {b:?}"
    );
}

#[test]
fn watchdog_stops_the_arm_when_the_stream_dies() {
    let _driver = spawn_driver(&[]);
    let mut peer = Peer::new();
    peer.wait_for_joints();
    let commands = peer
        .node
        .publisher::<JointTrajectory>(arm_controller::COMMAND_TOPIC, QosClass::Reliable)
        .unwrap();
    // Stream the same slow motion at 10 Hz until the arm follows, then a little longer.
    let until = Instant::now() + Duration::from_secs(15);
    let mut moving_since: Option<Instant> = None;
    loop {
        assert!(Instant::now() < until, "the arm never followed the stream");
        commands
            .publish(trajectory([1.2, 0.0, HOME[2], 0.0, 0.0], 4.0))
            .unwrap();
        std::thread::sleep(Duration::from_millis(100));
        if peer.positions().is_some_and(|p| p[0] > 0.05) {
            let since = *moving_since.get_or_insert_with(Instant::now);
            if since.elapsed() > Duration::from_millis(300) {
                break;
            }
        }
    }
    // Silence: after command_timeout (0.3 s) the arm must stop where it is.
    let a = peer.positions_after(Duration::from_millis(600));
    let b = peer.positions_after(Duration::from_millis(800));
    assert!(a[0] < 1.1, "the arm reached the target: {a:?}");
    assert!(
        (a[0] - b[0]).abs() < 0.005,
        "the arm still moves: {a:?} -> {b:?}"
    );
}

#[test]
fn unknown_backend_fails_the_start_clearly() {
    let output = Command::new(env!("CARGO_BIN_EXE_arm_driver"))
        .args(["--ros-args", "-p", "backend:=cr1-serial"])
        .env("ROS_DOMAIN_ID", domain().to_string())
        .output()
        .expect("arm_driver runs");
    assert!(!output.status.success());
    let stderr = String::from_utf8_lossy(&output.stderr);
    assert!(stderr.contains("unknown backend `cr1-serial`"), "{stderr}");
}

fn set_driver(peer: &mut Peer, values: &[(&str, serde_json::Value)]) {
    let results = node_runtime::param_client::set_remote(
        &mut peer.node,
        "/arm_driver",
        values,
        Duration::from_secs(20),
        &mut || {},
    )
    .unwrap();
    assert!(
        results.iter().all(|r| r.successful),
        "{values:?}: {results:?}"
    );
}

/// Joint states per second over `window`.
fn joint_state_rate(peer: &mut Peer, window: Duration) -> f64 {
    while let Ok(Some(_)) = peer.joints.take() {}
    let start = Instant::now();
    let mut n = 0;
    while start.elapsed() < window {
        while let Ok(Some((msg, _))) = peer.joints.take() {
            peer.latest = Some(msg);
            n += 1;
        }
        std::thread::sleep(Duration::from_millis(5));
    }
    n as f64 / window.as_secs_f64()
}

/// Every parameter that is not read-only takes effect when set: the joint-state rate, the
/// path and goal tolerances (a set that a move cannot meet aborts the next goal with the
/// controller's error code) and the command watchdog; read-only ones are refused.
#[test]
fn parameters_take_effect_when_set() {
    let _driver = spawn_driver(&[]);
    let mut peer = Peer::new();
    peer.wait_for_joints();
    let fast = joint_state_rate(&mut peer, Duration::from_secs(1));
    set_driver(
        &mut peer,
        &[("joint_state_rate_hz", serde_json::json!(10.0))],
    );
    let slow = joint_state_rate(&mut peer, Duration::from_secs(1));
    assert!(
        fast > 30.0 && slow < 15.0,
        "50 Hz: {fast:.1}/s, 10 Hz: {slow:.1}/s"
    );

    // A goal tolerance of 1 nrad within 1 ms of the end: the emulated arm's lag (~20 µrad at
    // the end of a fast move) misses it.
    let mut client = client(&mut peer);
    set_driver(
        &mut peer,
        &[
            ("goal_tolerance", serde_json::json!(1e-9)),
            ("goal_time", serde_json::json!(0.001)),
        ],
    );
    let id = client
        .send_goal(goal([0.6, 0.2, 1.37, 0.1, 0.5], 0.6))
        .unwrap();
    let (status, result) = client
        .wait_for_result(&id, Duration::from_secs(20), Duration::from_millis(10))
        .unwrap()
        .expect("a result");
    assert_eq!(status, GoalStatus::STATUS_ABORTED, "{result:?}");
    assert_eq!(
        result.error_code,
        FollowJointTrajectory_Result::GOAL_TOLERANCE_VIOLATED,
        "{result:?}"
    );
    set_driver(
        &mut peer,
        &[
            ("goal_tolerance", serde_json::json!(0.02)),
            ("goal_time", serde_json::json!(2.0)),
        ],
    );
    // A path tolerance of 1 nrad. The emulated arm follows a straight segment exactly (its
    // velocity feed-forward), so the goal turns a corner: out and back, where it lags.
    set_driver(&mut peer, &[("path_tolerance", serde_json::json!(1e-9))]);
    let mut corner = goal([0.3, 0.0, HOME[2], 0.0, 0.0], 0.5);
    corner.trajectory.points.push(JointTrajectoryPoint {
        positions: HOME.to_vec(),
        time_from_start: secs_to_duration(1.0),
        ..Default::default()
    });
    let id = client.send_goal(corner).unwrap();
    let (status, result) = client
        .wait_for_result(&id, Duration::from_secs(20), Duration::from_millis(10))
        .unwrap()
        .expect("a result");
    assert_eq!(status, GoalStatus::STATUS_ABORTED, "{result:?}");
    assert_eq!(
        result.error_code,
        FollowJointTrajectory_Result::PATH_TOLERANCE_VIOLATED,
        "{result:?}"
    );
    set_driver(&mut peer, &[("path_tolerance", serde_json::json!(0.2))]);
    let id = client.send_goal(goal(HOME, 2.0)).unwrap();
    let (status, result) = client
        .wait_for_result(&id, Duration::from_secs(20), Duration::from_millis(10))
        .unwrap()
        .expect("a result");
    assert_eq!(status, GoalStatus::STATUS_SUCCEEDED, "{result:?}");

    // A watchdog of 5 s: a silent command stream no longer stops the arm after 0.3 s.
    set_driver(&mut peer, &[("command_timeout", serde_json::json!(5.0))]);
    let commands = peer
        .node
        .publisher::<JointTrajectory>(arm_controller::COMMAND_TOPIC, QosClass::Reliable)
        .unwrap();
    let until = Instant::now() + Duration::from_secs(15);
    while !peer.positions().is_some_and(|p| p[0] > 0.05) {
        assert!(Instant::now() < until, "the arm never followed the stream");
        commands
            .publish(trajectory([1.2, 0.0, HOME[2], 0.0, 0.0], 4.0))
            .unwrap();
        std::thread::sleep(Duration::from_millis(100));
    }
    let a = peer.positions_after(Duration::from_millis(600));
    let b = peer.positions_after(Duration::from_millis(800));
    assert!(b[0] > a[0] + 0.05, "the arm stopped: {a:?} -> {b:?}");

    let refused = node_runtime::param_client::set_remote(
        &mut peer.node,
        "/arm_driver",
        &[("rate_hz", serde_json::json!(100.0))],
        Duration::from_secs(20),
        &mut || {},
    )
    .unwrap();
    assert!(!refused[0].successful && refused[0].reason.contains("read-only"));
}
