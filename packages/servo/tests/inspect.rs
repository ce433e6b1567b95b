//! The servo node as a process, over DDS: an emulated arm (arm_driver's backend behind the
//! shared trajectory server) runs in this test process, which also plays perception
//! (publishes widest regions) and the spectrometer, and sends `/inspect` goals with
//! node_runtime's ActionClient. Faults: an unreachable berry is skipped with its reason,
//! detections lost mid-servo abort the berry cleanly, a cancel mid-motion stops the arm.

mod common;

use std::process::{Child, Command, Stdio};
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

use arm_controller::{Tolerances, TrajectoryServer};
use arm_driver::{ArmBackend, EmulatedArm};
use interfaces::action_msgs::msg::GoalStatus;
use interfaces::sensor_msgs::msg::{CameraInfo, Image, JointState};
use interfaces::std_msgs::msg::Header;
use interfaces::strawberry_interfaces::action::{Inspect, Inspect_Goal, Inspect_Result};
use interfaces::strawberry_interfaces::msg::{
    BerryInspection, SpectrometerReading, WidestRegion, WidestRegionArray,
};
use node_runtime::{ActionClient, NoParams, Node, Publisher, QosClass, Subscription};
use robot_description::{HOME, RobotDescription};

fn domain() -> u16 {
    // A domain no other process on the machine holds; the test binaries' ranges do not overlap
    // either: arm_driver 110-139, servo 140-169, node_runtime 170-209, demo 210-229.
    node_runtime::domain_lease::process_domain(140..=169)
}

fn secs(node: &Node<NoParams>) -> f64 {
    node_runtime::clock::to_nanos(&node.now()) as f64 * 1e-9
}

/// The emulated RV-2AJ on its own thread, as arm_driver runs it.
struct Arm {
    stop: Arc<AtomicBool>,
    thread: Option<JoinHandle<()>>,
}

impl Arm {
    fn start() -> Arm {
        let stop = Arc::new(AtomicBool::new(false));
        let flag = Arc::clone(&stop);
        let thread = std::thread::spawn(move || {
            let mut node =
                Node::<NoParams>::in_domain("arm", Vec::<String>::new(), domain()).unwrap();
            let d = RobotDescription::load_default().unwrap();
            let mut arm = EmulatedArm::from_description(&d, &HOME).unwrap();
            let tolerances = Tolerances {
                path: 0.2,
                goal: 0.02,
                goal_time: 2.0,
            };
            let controller = arm_controller::arm_controller(&d, tolerances).unwrap();
            let joints = node
                .publisher::<JointState>("/joint_states", QosClass::Reliable)
                .unwrap();
            let mut server =
                TrajectoryServer::new(&mut node, arm_controller::ACTION_NAME, controller, &HOME)
                    .unwrap();
            let mut next = 0.0;
            while !flag.load(Ordering::Relaxed) {
                let stamp = node.now();
                let now = secs(&node);
                server.poll(now, stamp.clone()).unwrap();
                let set = server.setpoint(now);
                arm.command(&set.positions, &set.velocities, now).unwrap();
                let state = arm.read(now).unwrap();
                server
                    .update(now, &state.positions, &state.velocities)
                    .unwrap();
                if now >= next {
                    next = now + 0.02;
                    let _ = joints.publish(arm_controller::messages::joint_state(
                        &state.positions,
                        &state.velocities,
                        &stamp,
                    ));
                }
                std::thread::sleep(Duration::from_millis(5));
            }
        });
        Arm {
            stop,
            thread: Some(thread),
        }
    }
}

impl Drop for Arm {
    fn drop(&mut self) {
        self.stop.store(true, Ordering::Relaxed);
        if let Some(t) = self.thread.take() {
            let _ = t.join();
        }
    }
}

struct Servo(Child);

impl Drop for Servo {
    fn drop(&mut self) {
        let _ = self.0.kill();
        let _ = self.0.wait();
    }
}

fn spawn_servo() -> Servo {
    spawn_servo_with(&[])
}

fn spawn_servo_with(extra: &[&str]) -> Servo {
    let mut args = vec![
        "--ros-args",
        "-p",
        "settle_time:=0.1",
        "-p",
        "observe_timeout:=1.5",
    ];
    args.extend_from_slice(extra);
    Servo(
        Command::new(env!("CARGO_BIN_EXE_servo"))
            .args(&args)
            .env("XDG_CACHE_HOME", std::env::temp_dir())
            .env("ROS_DOMAIN_ID", domain().to_string())
            .stdout(Stdio::null())
            .stderr(Stdio::inherit())
            .spawn()
            .expect("servo starts"),
    )
}

/// Perception and the spectrometer, played by the test.
struct World {
    node: Node<NoParams>,
    regions: Publisher<WidestRegionArray>,
    reading: Publisher<SpectrometerReading>,
    image: Publisher<Image>,
    info: Publisher<CameraInfo>,
    joints: Subscription<JointState>,
    latest: Option<Vec<f64>>,
    berries: Vec<(i32, [f64; 3])>,
    last: Instant,
    /// Of every three widest-region sets, this many come with every berry invalid for want
    /// of depth (a depth frame lost on the network).
    without_depth: u32,
    sets: u32,
}

impl World {
    fn new(berries: Vec<(i32, [f64; 3])>) -> World {
        let mut node =
            Node::<NoParams>::in_domain("world", Vec::<String>::new(), domain()).unwrap();
        let regions = node
            .publisher("/strawberry/widest_regions", QosClass::Reliable)
            .unwrap();
        let reading = node
            .publisher("/spectrometer/reading", QosClass::Reliable)
            .unwrap();
        let joints = node
            .subscription("/joint_states", QosClass::Reliable)
            .unwrap();
        let image = node
            .publisher("/camera/camera/color/image_raw", QosClass::SensorData)
            .unwrap();
        let info = node
            .publisher("/camera/camera/color/camera_info", QosClass::Reliable)
            .unwrap();
        World {
            node,
            regions,
            reading,
            image,
            info,
            joints,
            latest: None,
            berries,
            last: Instant::now() - Duration::from_secs(1),
            without_depth: 0,
            sets: 0,
        }
    }

    /// Publish at 10 Hz (perception's rate) while `publishing`.
    fn tick(&mut self, publishing: bool) {
        while let Ok(Some((m, _))) = self.joints.take() {
            self.latest = Some(m.position);
        }
        if self.last.elapsed() < Duration::from_millis(100) {
            return;
        }
        self.last = Instant::now();
        let stamp = self.node.now();
        if publishing {
            self.sets += 1;
            let depth_lost = self.sets % 3 < self.without_depth;
            let regions = self
                .berries
                .iter()
                .map(|(track, p)| WidestRegion {
                    valid: !depth_lost,
                    invalid_reason: if depth_lost {
                        "depth: no depth frame within 500 ms of the detections' stamp".into()
                    } else {
                        String::new()
                    },
                    ..common::widest_region(*track, *p, &stamp)
                })
                .collect();
            let _ = self.regions.publish(WidestRegionArray {
                header: Header {
                    stamp: stamp.clone(),
                    frame_id: "camera_color_optical_frame".into(),
                },
                regions,
            });
        }
        let (image, info) = common::berry_view(stamp.clone(), 0.0);
        let _ = self.image.publish(image);
        let _ = self.info.publish(info);
        let _ = self.reading.publish(SpectrometerReading {
            accuracy: 0.93,
            brix: 8.5,
            ..Default::default()
        });
    }
}

fn run(
    world: &mut World,
    client: &mut ActionClient<Inspect>,
    goal: Inspect_Goal,
    mut during: impl FnMut(&mut World, &mut ActionClient<Inspect>, &node_runtime::GoalId, f64) -> bool,
) -> (i8, Inspect_Result) {
    let id = client.send_goal(goal).unwrap();
    let start = Instant::now();
    loop {
        assert!(
            start.elapsed() < Duration::from_secs(90),
            "no result in 90 s"
        );
        client.poll().unwrap();
        let t = start.elapsed().as_secs_f64();
        let publishing = during(world, client, &id, t);
        world.tick(publishing);
        if let Some((status, result)) = client.result(&id) {
            return (status, result.clone());
        }
        if let Some(node_runtime::GoalState::Rejected | node_runtime::GoalState::TimedOut) =
            client.state(&id)
        {
            panic!("inspect goal {:?}", client.state(&id));
        }
        std::thread::sleep(Duration::from_millis(10));
    }
}

fn pbvs_goal() -> Inspect_Goal {
    Inspect_Goal {
        method: Inspect_Goal::METHOD_PBVS,
        ..Default::default()
    }
}

#[test]
fn reachable_berries_are_inspected_and_unreachable_ones_skipped_with_their_reason() {
    let mut world = World::new(vec![
        (1, [1.30, 0.05, 0.95]),
        (2, [2.00, 0.0, 0.95]),
        (3, [1.28, -0.12, 0.92]),
    ]);
    let _arm = Arm::start();
    let _servo = spawn_servo();
    let mut client = ActionClient::<Inspect>::new(&mut world.node, "/inspect").unwrap();
    let (status, result) = run(&mut world, &mut client, pbvs_goal(), |_, _, _, _| true);
    assert_eq!(status, GoalStatus::STATUS_SUCCEEDED, "{result:?}");
    assert_eq!(result.inspections.len(), 3, "{result:?}");
    assert_eq!((result.succeeded, result.failed), (2, 1), "{result:?}");
    for b in &result.inspections {
        match b.track_id {
            2 => {
                assert_eq!(b.outcome, BerryInspection::OUTCOME_UNREACHABLE);
                assert!(b.reason.contains("out_of_reach"), "{}", b.reason);
            }
            _ => {
                assert_eq!(b.outcome, BerryInspection::OUTCOME_SUCCEEDED, "{b:?}");
                assert!(
                    b.distance_error.abs() < 0.01,
                    "PBVS distance error {}",
                    b.distance_error
                );
                assert!((b.reading.brix - 8.5).abs() < 1e-6);
                assert!(b.pbvs_steps >= 1);
            }
        }
    }
}

#[test]
fn perception_silent_mid_servo_aborts_the_berry_with_a_reason_that_names_it() {
    let mut world = World::new(vec![(7, [1.30, 0.05, 0.95])]);
    let _arm = Arm::start();
    let _servo = spawn_servo();
    let mut client = ActionClient::<Inspect>::new(&mut world.node, "/inspect").unwrap();
    // Perception goes silent once the arm starts moving.
    let (status, result) = run(&mut world, &mut client, pbvs_goal(), |w, _, _, _| {
        w.latest
            .as_ref()
            .is_none_or(|q| (q[0] - HOME[0]).abs() < 1e-3 && (q[1] - HOME[1]).abs() < 1e-3)
    });
    // Its only berry failed: the goal is ABORTED, with the berry's reason.
    assert_eq!(status, GoalStatus::STATUS_ABORTED, "{result:?}");
    assert_eq!((result.succeeded, result.failed), (0, 1), "{result:?}");
    assert_eq!(result.inspections.len(), 1);
    let b = &result.inspections[0];
    assert_eq!(b.outcome, BerryInspection::OUTCOME_ABORTED, "{b:?}");
    assert!(
        b.reason.starts_with("perception:") && b.reason.contains("detector silent"),
        "{}",
        b.reason
    );
}

#[test]
fn sets_without_depth_are_waited_past_and_only_depth_is_blamed_when_nothing_else_comes() {
    let mut world = World::new(vec![(7, [1.30, 0.05, 0.95])]);
    let _arm = Arm::start();
    let _servo = spawn_servo();
    let mut client = ActionClient::<Inspect>::new(&mut world.node, "/inspect").unwrap();
    // Two sets in three have lost their depth frame: the servo takes the third.
    world.without_depth = 2;
    let (status, result) = run(&mut world, &mut client, pbvs_goal(), |_, _, _, _| true);
    assert_eq!(status, GoalStatus::STATUS_SUCCEEDED, "{result:?}");
    let b = &result.inspections[0];
    assert_eq!(b.outcome, BerryInspection::OUTCOME_SUCCEEDED, "{b:?}");
    // Every set without depth: nothing to inspect, and the reason says depth.
    world.without_depth = 3;
    let (status, result) = run(&mut world, &mut client, pbvs_goal(), |_, _, _, _| true);
    assert_eq!(status, GoalStatus::STATUS_ABORTED, "{result:?}");
    assert!(result.inspections.is_empty(), "{result:?}");
    assert!(
        result.message.contains("perception") && result.message.contains("depth"),
        "{}",
        result.message
    );
}

#[test]
fn cancel_mid_motion_stops_the_arm() {
    let mut world = World::new(vec![(1, [1.30, 0.05, 0.95])]);
    let _arm = Arm::start();
    let _servo = spawn_servo();
    let mut client = ActionClient::<Inspect>::new(&mut world.node, "/inspect").unwrap();
    let mut canceled = false;
    let (status, result) = run(&mut world, &mut client, pbvs_goal(), |w, c, id, _| {
        let moved = w
            .latest
            .as_ref()
            .is_some_and(|q| (q[1] - HOME[1]).abs() > 0.05);
        if moved && !canceled {
            c.cancel(id).unwrap();
            canceled = true;
        }
        true
    });
    assert!(canceled, "the arm never moved");
    assert_eq!(status, GoalStatus::STATUS_CANCELED, "{result:?}");
    assert_eq!(
        result.inspections.first().map(|b| b.outcome),
        Some(BerryInspection::OUTCOME_CANCELED)
    );
    let q_at = |w: &mut World, wait: u64| {
        let until = Instant::now() + Duration::from_millis(wait);
        while Instant::now() < until {
            w.tick(false);
            std::thread::sleep(Duration::from_millis(10));
        }
        w.latest.clone().unwrap()
    };
    let a = q_at(&mut world, 300);
    let b = q_at(&mut world, 700);
    for i in 0..5 {
        assert!(
            (a[i] - b[i]).abs() < 0.005,
            "the arm still moves: {a:?} -> {b:?}"
        );
    }
}

/// rclcpp's nodes end on SIGINT whatever they are doing: a running goal stops at its next step
/// and the node exits within 2 s (the bound; the launcher SIGKILLs after 15 s).
#[test]
fn sigint_mid_motion_ends_the_goal_and_the_node_within_two_seconds() {
    let mut world = World::new(vec![(1, [1.30, 0.05, 0.95])]);
    let _arm = Arm::start();
    // Slow moves: finishing the goal first would take far longer than the bound.
    let mut servo = spawn_servo_with(&["-p", "speed_fraction:=0.05"]);
    let mut client = ActionClient::<Inspect>::new(&mut world.node, "/inspect").unwrap();
    let id = client.send_goal(pbvs_goal()).unwrap();
    let start = Instant::now();
    // Until the arm is under way for the berry.
    while !world
        .latest
        .as_ref()
        .is_some_and(|q| (q[1] - HOME[1]).abs() > 0.05)
    {
        assert!(
            start.elapsed() < Duration::from_secs(60),
            "the arm never moved"
        );
        client.poll().unwrap();
        world.tick(true);
        std::thread::sleep(Duration::from_millis(10));
    }
    assert!(
        !client.state(&id).is_some_and(|s| s.is_terminal()),
        "the goal ended before the signal"
    );
    let interrupted = Instant::now();
    let killed = Command::new("kill")
        .args(["-INT", &servo.0.id().to_string()])
        .status()
        .unwrap();
    assert!(killed.success());
    let status = loop {
        if let Some(status) = servo.0.try_wait().unwrap() {
            break status;
        }
        assert!(
            interrupted.elapsed() < Duration::from_secs(10),
            "the servo still runs 10 s after SIGINT"
        );
        client.poll().unwrap();
        world.tick(true);
        std::thread::sleep(Duration::from_millis(10));
    };
    let took = interrupted.elapsed();
    assert!(status.success(), "the servo exited with {status}");
    assert!(
        took <= Duration::from_secs(2),
        "the servo took {took:?} to exit after SIGINT"
    );
}

/// Runs the servo with these ROS arguments, asserts that it failed to start, and returns
/// what it wrote to stderr.
fn failed_start(ros_args: &[&str]) -> String {
    let output = Command::new(env!("CARGO_BIN_EXE_servo"))
        .arg("--ros-args")
        .args(ros_args)
        .env("ROS_DOMAIN_ID", domain().to_string())
        .output()
        .expect("servo runs");
    assert!(!output.status.success());
    String::from_utf8_lossy(&output.stderr).into_owned()
}

#[test]
fn a_missing_model_fails_the_start_clearly() {
    let stderr = failed_start(&["-p", "model_path:=/nonexistent/accuracy.onnx"]);
    assert!(
        stderr.contains("loading the accuracy model /nonexistent/accuracy.onnx"),
        "{stderr}"
    );
}

/// A servo with `model` (a file in models/accuracy) and `params` refines one berry with each
/// method: the goal succeeds, the berry is read after at least one refinement, and the
/// feedback went through PBVS and the method's phase.
fn refines_with(model: &str, params: &[&str], methods: &[(u8, &str)]) {
    let model = format!(
        "{}/../../models/accuracy/{model}",
        env!("CARGO_MANIFEST_DIR")
    );
    let mut world = World::new(vec![(4, [1.30, 0.02, 0.95])]);
    let _arm = Arm::start();
    let mut args = vec!["-p".to_string(), format!("model_path:={model}")];
    for p in params {
        args.extend(["-p".to_string(), p.to_string()]);
    }
    let args: Vec<&str> = args.iter().map(String::as_str).collect();
    let _servo = spawn_servo_with(&args);
    let mut client = ActionClient::<Inspect>::new(&mut world.node, "/inspect").unwrap();
    for &(method, phase) in methods {
        let mut phases = Vec::new();
        let goal = Inspect_Goal {
            method,
            ..Default::default()
        };
        let (status, result) = run(&mut world, &mut client, goal, |_, c, id, _| {
            phases.extend(c.take_feedback(id).into_iter().map(|f| f.phase));
            true
        });
        assert_eq!(status, GoalStatus::STATUS_SUCCEEDED, "{result:?}");
        let b = &result.inspections[0];
        assert_eq!(
            b.outcome,
            BerryInspection::OUTCOME_SUCCEEDED,
            "{phase}: {b:?}"
        );
        assert!(b.refinement_iterations >= 1, "{phase}: {b:?}");
        assert!(
            (0.0..=1.0).contains(&b.predicted_accuracy),
            "{phase}: {b:?}"
        );
        assert!(phases.iter().any(|p| p == "pbvs"), "{phases:?}");
        assert!(phases.iter().any(|p| p == phase), "{phase}: {phases:?}");
    }
}

#[test]
fn gbs_and_ngvs_refine_with_the_committed_model() {
    // v1 is planar: GBS in the plane.
    refines_with(
        "accuracy.onnx",
        &["gbs_distance_steps:=1"],
        &[
            (Inspect_Goal::METHOD_GBS, "gbs"),
            (Inspect_Goal::METHOD_NGVS, "ngvs"),
        ],
    );
}

#[test]
fn a_refinement_goal_without_a_model_is_refused() {
    let mut world = World::new(vec![(1, [1.30, 0.05, 0.95])]);
    let _servo = spawn_servo();
    let mut client = ActionClient::<Inspect>::new(&mut world.node, "/inspect").unwrap();
    let id = client
        .send_goal(Inspect_Goal {
            method: Inspect_Goal::METHOD_NGVS,
            ..Default::default()
        })
        .unwrap();
    let until = Instant::now() + Duration::from_secs(30);
    loop {
        client.poll().unwrap();
        match client.state(&id) {
            Some(node_runtime::GoalState::Pending) => {}
            other => {
                assert_eq!(other, Some(node_runtime::GoalState::Rejected));
                break;
            }
        }
        assert!(Instant::now() < until, "no answer");
        std::thread::sleep(Duration::from_millis(10));
    }
}

#[test]
fn gates_on_a_model_without_heads_fail_the_start_with_the_reason() {
    let model = concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../../models/accuracy/accuracy.onnx"
    );
    let stderr = failed_start(&[
        "-p",
        &format!("model_path:={model}"),
        "-p",
        "ngvs_confidence:=1.0",
    ]);
    assert!(
        stderr.contains("no uncertainty output") && stderr.contains("ngvs_confidence 1"),
        "{stderr}"
    );
    // 3D GBS (the default) on a planar model: refused at the start too.
    let stderr = failed_start(&["-p", &format!("model_path:={model}")]);
    assert!(
        stderr.contains("planar") && stderr.contains("gbs_distance_steps"),
        "{stderr}"
    );
}

#[test]
fn the_v2_model_refines_with_its_gates_and_in_3d() {
    refines_with(
        "accuracy_v2.onnx",
        &[
            "ngvs_confidence:=1.0",
            "gbs_confidence:=1.0",
            "ngvs_selection:=confident",
        ],
        &[
            (Inspect_Goal::METHOD_GBS, "gbs"),
            (Inspect_Goal::METHOD_NGVS_3D, "ngvs"),
        ],
    );
}

/// `ros2 param set /servo name value` from the test's world node, asserting success.
fn set_servo(world: &mut World, name: &str, value: serde_json::Value) {
    let results = node_runtime::param_client::set_remote(
        &mut world.node,
        "/servo",
        &[(name, value.clone())],
        Duration::from_secs(20),
        &mut || {},
    )
    .unwrap();
    assert!(results[0].successful, "{name} := {value}: {results:?}");
}

/// One berry of `track`, timed (s) from the goal to its result.
fn timed_goal(
    world: &mut World,
    client: &mut ActionClient<Inspect>,
    track: i32,
) -> (f64, i8, Inspect_Result) {
    let goal = Inspect_Goal {
        track_ids: vec![track],
        ..pbvs_goal()
    };
    let started = Instant::now();
    let (status, result) = run(world, client, goal, |_, _, _, _| true);
    (started.elapsed().as_secs_f64(), status, result)
}

/// Every timing and PBVS parameter of the servo is live: a set between two goals changes
/// what the next goal does (speed, settling, standoff, steps, timeouts), and `model_path`
/// is refused as read-only.
#[test]
fn parameters_set_between_goals_change_the_next_goal() {
    // Two berries far apart: every goal moves the arm across.
    let mut world = World::new(vec![(1, [1.30, 0.10, 0.95]), (2, [1.28, -0.12, 0.92])]);
    let _arm = Arm::start();
    // Slow moves to start with, so that the speed shows against the fixed costs.
    let _servo = spawn_servo_with(&["-p", "speed_fraction:=0.05"]);
    let mut client = ActionClient::<Inspect>::new(&mut world.node, "/inspect").unwrap();
    let (_, status, _) = timed_goal(&mut world, &mut client, 1);
    assert_eq!(status, GoalStatus::STATUS_SUCCEEDED);

    let (slow, _, r) = timed_goal(&mut world, &mut client, 2);
    let base_error = r.inspections[0].distance_error;
    set_servo(&mut world, "speed_fraction", serde_json::json!(0.5));
    let (fast, status, _) = timed_goal(&mut world, &mut client, 1);
    assert_eq!(status, GoalStatus::STATUS_SUCCEEDED);
    assert!(
        fast < 0.75 * slow,
        "speed_fraction 0.5: {fast:.2} s, at 0.05: {slow:.2} s"
    );

    set_servo(&mut world, "settle_time", serde_json::json!(1.5));
    let (settled, _, r) = timed_goal(&mut world, &mut client, 2);
    // At least one move and the reading each settle 1.5 s instead of 0.1 s.
    assert!(
        settled > fast + 2.0,
        "settle_time 1.5: {settled:.2} s, at 0.1: {fast:.2} s"
    );
    set_servo(&mut world, "settle_time", serde_json::json!(0.1));
    assert_eq!(r.inspections[0].outcome, BerryInspection::OUTCOME_SUCCEEDED);

    // A berry drifting 1 cm/s never lets PBVS converge within its 2 mm tolerance.
    let drifting = |world: &mut World, client: &mut ActionClient<Inspect>| {
        let start = world.berries[0].1;
        let goal = Inspect_Goal {
            track_ids: vec![1],
            ..pbvs_goal()
        };
        let (_, r) = run(world, client, goal, |w, _, _, t| {
            w.berries[0].1[1] = start[1] - 0.01 * t;
            true
        });
        world.berries[0].1 = start;
        r.inspections[0].clone()
    };
    // Out of steps, PBVS faces the latest estimate once more: max_pbvs_steps + 1 approaches.
    let b = drifting(&mut world, &mut client);
    assert!(b.pbvs_steps >= 4, "max_pbvs_steps 5: {b:?}");
    set_servo(&mut world, "max_pbvs_steps", serde_json::json!(2));
    let b = drifting(&mut world, &mut client);
    assert_eq!(b.pbvs_steps, 3, "max_pbvs_steps 2: {b:?}");
    set_servo(&mut world, "max_pbvs_steps", serde_json::json!(5));
    set_servo(&mut world, "pbvs_tolerance", serde_json::json!(0.05));
    let b = drifting(&mut world, &mut client);
    assert_eq!(b.pbvs_steps, 1, "pbvs_tolerance 5 cm: {b:?}");
    set_servo(&mut world, "pbvs_tolerance", serde_json::json!(0.002));
    set_servo(&mut world, "track_gate", serde_json::json!(0.0005));
    let b = drifting(&mut world, &mut client);
    assert_eq!(
        b.outcome,
        BerryInspection::OUTCOME_LOST,
        "track_gate 0.5 mm: {b:?}"
    );
    set_servo(&mut world, "track_gate", serde_json::json!(0.03));

    set_servo(&mut world, "rho", serde_json::json!(0.25));
    let (_, _, r) = timed_goal(&mut world, &mut client, 2);
    let further = r.inspections[0].distance_error;
    assert!(
        (further - base_error).abs() > 0.02,
        "rho 0.25: distance error {further:.3} m, at 0.20: {base_error:.3} m"
    );
    set_servo(&mut world, "rho", serde_json::json!(0.2));

    set_servo(&mut world, "move_timeout", serde_json::json!(1e-6));
    let (_, status, r) = timed_goal(&mut world, &mut client, 2);
    assert_eq!(status, GoalStatus::STATUS_ABORTED, "{r:?}");
    assert!(
        r.inspections[0].reason.contains("did not finish within"),
        "{r:?}"
    );
    set_servo(&mut world, "move_timeout", serde_json::json!(20.0));

    set_servo(&mut world, "observe_timeout", serde_json::json!(0.4));
    let started = Instant::now();
    let (status, r) = run(&mut world, &mut client, pbvs_goal(), |_, _, _, _| false);
    assert_eq!(status, GoalStatus::STATUS_ABORTED, "{r:?}");
    assert!(r.message.contains("within 0.4 s"), "{}", r.message);
    assert!(started.elapsed() < Duration::from_secs(3));

    let refused = node_runtime::param_client::set_remote(
        &mut world.node,
        "/servo",
        &[("model_path", serde_json::json!("/tmp/other.onnx"))],
        Duration::from_secs(20),
        &mut || {},
    )
    .unwrap();
    assert!(!refused[0].successful);
    assert!(refused[0].reason.contains("read-only"), "{refused:?}");
}

/// The refinement parameters are read at each goal: NGVS's iteration budget and gradient
/// threshold, and GBS's margin, set between goals on the same berry, change the next one.
#[test]
fn refinement_parameters_set_between_goals_change_the_next_goal() {
    let model = format!(
        "{}/../../models/accuracy/accuracy_v2.onnx",
        env!("CARGO_MANIFEST_DIR")
    );
    let mut world = World::new(vec![(4, [1.30, 0.02, 0.95])]);
    let _arm = Arm::start();
    let _servo = spawn_servo_with(&["-p", &format!("model_path:={model}")]);
    let mut client = ActionClient::<Inspect>::new(&mut world.node, "/inspect").unwrap();
    let mut inspect = |world: &mut World, method: u8| {
        let goal = Inspect_Goal {
            method,
            ..Default::default()
        };
        let (status, result) = run(world, &mut client, goal, |_, _, _, _| true);
        assert_eq!(status, GoalStatus::STATUS_SUCCEEDED, "{result:?}");
        result.inspections[0].clone()
    };
    let position = |b: &BerryInspection| {
        let p = &b.final_camera_pose.pose.position;
        [p.x, p.y, p.z]
    };
    let apart = |a: [f64; 3], b: [f64; 3]| {
        ((a[0] - b[0]).powi(2) + (a[1] - b[1]).powi(2) + (a[2] - b[2]).powi(2)).sqrt()
    };

    let free = inspect(&mut world, Inspect_Goal::METHOD_NGVS_3D);
    set_servo(&mut world, "max_iterations", serde_json::json!(1));
    let one = inspect(&mut world, Inspect_Goal::METHOD_NGVS_3D);
    assert!(
        one.refinement_iterations <= 2 && free.refinement_iterations > one.refinement_iterations,
        "max_iterations 1: {} visits, default: {}",
        one.refinement_iterations,
        free.refinement_iterations
    );
    set_servo(&mut world, "max_iterations", serde_json::json!(12));
    // A gradient threshold no gradient reaches: NGVS stops where PBVS left it.
    set_servo(&mut world, "gradient_threshold", serde_json::json!(1e6));
    let flat = inspect(&mut world, Inspect_Goal::METHOD_NGVS_3D);
    assert!(flat.refinement_iterations <= 1, "{flat:?}");
    set_servo(&mut world, "gradient_threshold", serde_json::json!(0.02));

    // GBS that may move only for a predicted gain of 2 (accuracy is at most 1) stays at
    // the PBVS pose; one that always moves goes to its best grid position.
    let pbvs = position(&inspect(&mut world, Inspect_Goal::METHOD_PBVS));
    set_servo(&mut world, "gbs_min_gain", serde_json::json!(2.0));
    let stayed = position(&inspect(&mut world, Inspect_Goal::METHOD_GBS));
    assert!(
        apart(stayed, pbvs) < 0.002,
        "GBS moved {:.4} m",
        apart(stayed, pbvs)
    );
    set_servo(&mut world, "gbs_min_gain", serde_json::json!(-1.0));
    let moved = position(&inspect(&mut world, Inspect_Goal::METHOD_GBS));
    assert!(
        apart(moved, pbvs) > 0.002,
        "GBS stayed: {:.4} m",
        apart(moved, pbvs)
    );
}
