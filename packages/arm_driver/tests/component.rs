//! The arm driver's component in-process on a mock clock (no DDS, no threads): a goal runs
//! to its end with feedback, a cancel and a silent command stream hold the arm, the URDF is
//! published once, shutdown ends a running goal, and the same run twice is the same to the
//! byte. (tests/driver.rs runs the node over DDS.)

mod common;

use arm_driver::node::{ArmDriverNode, Params};
use common::{goal, trajectory};
use interfaces::control_msgs::action::{FollowJointTrajectory, FollowJointTrajectory_Result};
use interfaces::sensor_msgs::msg::JointState;
use node_runtime::harness::{Harness, TopicMessage};
use robot_description::HOME;

const ACTION: &str = arm_controller::ACTION_NAME;
const S: i64 = 1_000_000_000;
const START: i64 = 1_000 * S;
const TARGET: [f64; 5] = [0.3, 0.2, 1.37, 0.1, 0.5];

fn driver() -> Harness<ArmDriverNode> {
    let params = Params {
        command_timeout: 0.3,
        ..Params::default()
    };
    Harness::new(ArmDriverNode::new(params).unwrap(), START)
}

fn on<'a>(out: &'a [TopicMessage], topic: &str) -> Vec<&'a TopicMessage> {
    out.iter().filter(|m| m.topic == topic).collect()
}

fn last_positions(out: &[TopicMessage]) -> Vec<f64> {
    let m = on(out, "/joint_states").pop().expect("joint states");
    interfaces::cdr::from_bytes::<JointState>(&m.cdr)
        .unwrap()
        .position
}

fn result(m: &TopicMessage) -> FollowJointTrajectory_Result {
    interfaces::cdr::from_bytes(&m.cdr).unwrap()
}

#[test]
fn a_goal_runs_to_its_end_with_feedback_and_the_urdf_goes_out_once() {
    let mut h = driver();
    h.advance_to(START + S / 10);
    h.feed_goal::<FollowJointTrajectory>(ACTION, START + S / 10, [1; 16], goal(TARGET, 1.0));
    h.advance_to(START + 3 * S);
    let out = h.take_outputs();
    assert_eq!(on(&out, &format!("{ACTION}/accept")).len(), 1);
    assert!(on(&out, &format!("{ACTION}/feedback")).len() > 5);
    let ended = on(&out, &format!("{ACTION}/succeeded"));
    assert_eq!(ended.len(), 1, "one success");
    assert_eq!(
        result(ended[0]).error_code,
        FollowJointTrajectory_Result::SUCCESSFUL
    );
    let q = last_positions(&out);
    for i in 0..5 {
        assert!((q[i] - TARGET[i]).abs() < 0.01, "joint {i}: {q:?}");
    }
    // 50 Hz joint states over ~2.9 s; the URDF and /tf_static once.
    let states = on(&out, "/joint_states").len();
    assert!((140..=150).contains(&states), "{states} joint states");
    assert_eq!(on(&out, "/robot_description").len(), 1);
    assert_eq!(on(&out, "/tf_static").len(), 1);
}

#[test]
fn a_cancel_holds_the_arm_where_it_is() {
    let mut h = driver();
    h.feed_goal::<FollowJointTrajectory>(ACTION, START, [2; 16], goal(TARGET, 2.0));
    h.advance_to(START + S);
    h.feed_cancel(ACTION, START + S, [2; 16]);
    h.advance_to(START + 2 * S);
    let a = last_positions(&h.take_outputs());
    h.advance_to(START + 3 * S);
    let out = h.take_outputs();
    let b = last_positions(&out);
    assert!(
        (a[0] - HOME[0]).abs() > 0.05,
        "the arm had moved: {a:?} from {HOME:?}"
    );
    for i in 0..5 {
        assert!((a[i] - b[i]).abs() < 1e-3, "still moving: {a:?} -> {b:?}");
    }
}

#[test]
fn a_silent_command_stream_stops_the_arm_after_the_watchdog() {
    let mut h = driver();
    let far = [1.2, 0.0, HOME[2], 0.0, 0.0];
    let mut t = START;
    for _ in 0..10 {
        h.feed_message(arm_controller::COMMAND_TOPIC, t, &trajectory(far, 4.0));
        t += S / 10;
        h.advance_to(t);
    }
    let moving = last_positions(&h.take_outputs());
    assert!(moving[0] > 0.05, "following the stream: {moving:?}");
    // Silence: after command_timeout (0.3 s) the arm holds.
    h.advance_to(t + S / 2);
    let a = last_positions(&h.take_outputs());
    h.advance_to(t + 3 * S / 2);
    let b = last_positions(&h.take_outputs());
    assert!(a[0] < 1.1, "the arm reached the target: {a:?}");
    assert!((a[0] - b[0]).abs() < 1e-3, "still moving: {a:?} -> {b:?}");
    assert_eq!(h.component().core().watchdog_stops, 1);
}

#[test]
fn shutdown_ends_a_running_goal_with_its_reason() {
    let mut h = driver();
    h.feed_goal::<FollowJointTrajectory>(ACTION, START, [3; 16], goal(TARGET, 2.0));
    h.advance_to(START + S / 2);
    h.shutdown();
    let out = h.take_outputs();
    let aborted = on(&out, &format!("{ACTION}/aborted"));
    assert_eq!(aborted.len(), 1);
    assert!(result(aborted[0]).error_string.contains("shutting down"));
}

#[test]
fn the_same_run_twice_is_the_same_to_the_byte() {
    let run = || {
        let mut h = driver();
        h.feed_goal::<FollowJointTrajectory>(ACTION, START, [4; 16], goal(TARGET, 1.0));
        h.advance_to(START + 2 * S);
        h.take_outputs()
    };
    assert_eq!(run(), run());
}
