//! The sim node's component in-process on a mock clock: the sensors at their rates, a
//! FollowJointTrajectory goal followed by the physics, the sim-control services, live
//! parameters (pace, trajectory constraints, command timeout), and a run that repeats to the
//! byte.

use std::collections::BTreeMap;

use interfaces::control_msgs::action::{FollowJointTrajectory, FollowJointTrajectory_Result};
use interfaces::rosgraph_msgs::msg::Clock;
use interfaces::strawberry_interfaces::srv::{
    RegenerateWorld, RegenerateWorld_Request, RegenerateWorld_Response, ResetSim, ResetSim_Request,
    ResetSim_Response,
};
use interfaces::trajectory_msgs::msg::{JointTrajectory, JointTrajectoryPoint};
use node_runtime::component::CallId;
use node_runtime::harness::{Harness, TopicMessage};
use node_runtime::{Fed, GoalId};
use robot_description::{ARM_JOINTS, HOME};
use sim_node::{Params, SimNode};

const MS: i64 = 1_000_000;
const START: i64 = 2_000 * MS;
const FOLLOW: &str = "/arm_controller/follow_joint_trajectory";

fn params() -> Params {
    Params {
        plants_per_row: 2,
        ..Params::default()
    }
}

/// For the tests that do not look at the camera: a frame a second (rendering is most of a
/// step's cost).
fn few_frames() -> Params {
    Params {
        camera_rate_hz: 1.0,
        ..params()
    }
}

fn harness(params: Params) -> Harness<SimNode> {
    Harness::new(SimNode::new(params).unwrap().images_in_step(), START)
}

fn count(outputs: &[TopicMessage]) -> BTreeMap<String, usize> {
    let mut n = BTreeMap::new();
    for m in outputs {
        *n.entry(m.topic.clone()).or_default() += 1;
    }
    n
}

fn last_clock(outputs: &[TopicMessage]) -> f64 {
    let m = outputs.iter().rev().find(|m| m.topic == "/clock").unwrap();
    let c: Clock = interfaces::cdr::from_bytes(&m.cdr).unwrap();
    c.clock.sec as f64 + c.clock.nanosec as f64 * 1e-9
}

#[test]
fn a_second_of_the_sim_publishes_every_sensor_at_its_rate() {
    let mut h = harness(params());
    h.advance_to(START + 1_000 * MS);
    let outputs = h.take_outputs();
    let n = count(&outputs);
    let near = |topic: &str, want: usize| {
        let got = n.get(topic).copied().unwrap_or(0);
        assert!(
            got.abs_diff(want) <= 2,
            "{topic}: {got}, want {want}: {n:?}"
        );
    };
    near("/clock", 100);
    near("/joint_states", 50);
    near("/odom", 30);
    near("/spectrometer/reading", 10);
    near("/camera/camera/color/image_raw", 30);
    near("/camera/camera/aligned_depth_to_color/image_raw", 30);
    near("/camera/camera/color/image_raw/compressed", 30);
    near("/sim/ground_truth", 30);
    assert_eq!(n["/tf_static"], 1);
    assert_eq!(n["/robot_description"], 1);
    assert!((last_clock(&outputs) - 1.0).abs() < 0.02);
}

#[test]
fn a_run_repeats_to_the_byte() {
    let run = || {
        let mut h = harness(params());
        h.advance_to(START + 300 * MS);
        h.take_outputs()
    };
    let a = run();
    assert!(count(&a)["/camera/camera/color/image_raw"] >= 8);
    assert_eq!(a, run());
}

#[test]
fn a_live_rate_factor_changes_the_pace() {
    let mut h = harness(few_frames());
    h.advance_to(START + 500 * MS);
    let before = last_clock(&h.take_outputs());
    let faster = Params {
        rate_factor: 3.0,
        ..few_frames()
    };
    h.set_params(&faster).unwrap();
    h.advance_to(START + 1_000 * MS);
    let after = last_clock(&h.take_outputs());
    // 0.5 s of the component's clock at 3x: 1.5 s of sim time.
    assert!(
        ((after - before) - 1.5).abs() < 0.05,
        "{before:.3} -> {after:.3}"
    );
}

fn goal_to(
    q: [f64; 5],
    seconds: i32,
) -> interfaces::control_msgs::action::FollowJointTrajectory_Goal {
    interfaces::control_msgs::action::FollowJointTrajectory_Goal {
        trajectory: JointTrajectory {
            joint_names: ARM_JOINTS.iter().map(|s| s.to_string()).collect(),
            points: vec![JointTrajectoryPoint {
                positions: q.to_vec(),
                velocities: vec![0.0; 5],
                time_from_start: interfaces::builtin_interfaces::msg::Duration {
                    sec: seconds,
                    nanosec: 0,
                },
                ..Default::default()
            }],
            ..Default::default()
        },
        ..Default::default()
    }
}

fn target() -> [f64; 5] {
    let mut q = HOME;
    q[0] += 0.3;
    q[2] -= 0.2;
    q
}

/// Feeds `goal` and runs until it ends: its end kind and result.
fn follow(
    h: &mut Harness<SimNode>,
    id: GoalId,
    goal: interfaces::control_msgs::action::FollowJointTrajectory_Goal,
) -> (String, FollowJointTrajectory_Result) {
    let now = h.now_ns();
    assert!(matches!(
        h.feed_goal::<FollowJointTrajectory>(FOLLOW, now, id, goal),
        Fed::Taken
    ));
    for _ in 0..1000 {
        let t = h.now_ns() + 10 * MS;
        h.advance_to(t);
        for m in h.take_outputs() {
            let kind = m.topic.rsplit('/').next().unwrap().to_string();
            if m.topic.starts_with(FOLLOW)
                && matches!(kind.as_str(), "succeeded" | "aborted" | "canceled")
            {
                return (kind, interfaces::cdr::from_bytes(&m.cdr).unwrap());
            }
        }
    }
    panic!("the goal did not end in 10 s");
}

#[test]
fn a_trajectory_goal_is_followed_and_live_constraints_apply_to_the_next() {
    let mut h = harness(few_frames());
    h.advance_to(START + 100 * MS);
    let (kind, result) = follow(&mut h, [1; 16], goal_to(target(), 1));
    assert_eq!(kind, "succeeded", "{result:?}");
    let q = h.component().sim().arm_positions();
    for (a, b) in q.iter().zip(target()) {
        assert!((a - b).abs() < 0.02, "{q:?}");
    }
    // A path tolerance no real arm holds: the next goal aborts on it.
    let strict = Params {
        path_tolerance: 1e-5,
        ..few_frames()
    };
    h.set_params(&strict).unwrap();
    let (kind, result) = follow(&mut h, [2; 16], goal_to(HOME, 1));
    assert_eq!(kind, "aborted", "{result:?}");
    assert_eq!(
        result.error_code,
        FollowJointTrajectory_Result::PATH_TOLERANCE_VIOLATED,
        "{result:?}"
    );
    h.set_params(&few_frames()).unwrap();
    let (kind, _) = follow(&mut h, [3; 16], goal_to(HOME, 1));
    assert_eq!(kind, "succeeded");
}

#[test]
fn a_live_command_timeout_stops_a_silent_command_stream() {
    let mut h = harness(few_frames());
    h.advance_to(START + 100 * MS);
    // A slow streamed command, then silence: with a 0.2 s timeout the arm stops well short.
    let short = Params {
        command_timeout: 0.2,
        ..few_frames()
    };
    h.set_params(&short).unwrap();
    let command = goal_to(target(), 3).trajectory;
    let now = h.now_ns();
    assert!(matches!(
        h.feed_message(arm_controller::COMMAND_TOPIC, now, &command),
        Fed::Taken
    ));
    h.advance_to(now + 3_500 * MS);
    let q = h.component().sim().arm_positions();
    assert!(
        (q[0] - HOME[0]).abs() < 0.1,
        "stopped after 0.2 s of a 3 s move: {q:?}"
    );
    // Without the timeout the same stream runs to its end.
    let never = Params {
        command_timeout: 0.0,
        ..few_frames()
    };
    h.set_params(&never).unwrap();
    let now = h.now_ns();
    h.feed_message(arm_controller::COMMAND_TOPIC, now, &command);
    h.advance_to(now + 4_000 * MS);
    let q = h.component().sim().arm_positions();
    assert!((q[0] - target()[0]).abs() < 0.02, "{q:?}");
}

#[test]
fn the_services_regenerate_and_reset_the_world_and_answer() {
    let mut h = harness(few_frames());
    h.advance_to(START + 500 * MS);
    let before = h.component().sim().world.berries.len();
    let request = RegenerateWorld_Request {
        seed: 7,
        plants_per_row: 3,
        occlusion: -1.0,
        light: -1.0,
    };
    let now = h.now_ns();
    assert!(matches!(
        h.feed_call::<RegenerateWorld>("/sim/regenerate_world", now, CallId(1), request),
        Fed::Taken
    ));
    let outputs = h.take_outputs();
    let response = outputs
        .iter()
        .find(|m| m.topic == "/sim/regenerate_world/response")
        .expect("answered at once");
    let response: RegenerateWorld_Response = interfaces::cdr::from_bytes(&response.cdr).unwrap();
    assert!(response.success, "{response:?}");
    assert_eq!(
        response.berry_count as usize,
        h.component().sim().world.berries.len()
    );
    assert_ne!(before, 0);
    // The new world's clock starts again.
    h.advance_to(now + 200 * MS);
    assert!(last_clock(&h.take_outputs()) < 0.25);
    let now = h.now_ns();
    let request = ResetSim_Request { keep_clock: false };
    h.feed_call::<ResetSim>("/sim/reset", now, CallId(2), request);
    let outputs = h.take_outputs();
    let response = outputs
        .iter()
        .find(|m| m.topic == "/sim/reset/response")
        .expect("answered at once");
    let response: ResetSim_Response = interfaces::cdr::from_bytes(&response.cdr).unwrap();
    assert!(response.success, "{response:?}");
    assert_eq!(h.component().sim().world.seed, 7);
}
