//! The row inspector component in-process on a mock clock, with the robot around it played by
//! the test: a base that drives to each `navigate_to_pose` goal in a second, an arm that
//! follows each trajectory goal, a servo that reads each `/inspect` goal's berry, and
//! perception that sees one berry on the row. Cancels and shutdowns stop the base within the
//! input that brings them; a failing base ends the row with its reason; runs repeat to the
//! byte.

use interfaces::action_msgs::msg::GoalStatus;
use interfaces::control_msgs::action::{FollowJointTrajectory, FollowJointTrajectory_Result};
use interfaces::geometry_msgs::msg::{Point, PointStamped, Pose, Quaternion};
use interfaces::nav_msgs::msg::Odometry;
use interfaces::nav2_msgs::action::{NavigateToPose, NavigateToPose_Goal, NavigateToPose_Result};
use interfaces::sensor_msgs::msg::JointState;
use interfaces::std_msgs::msg::Header;
use interfaces::strawberry_interfaces::action::{
    Inspect, Inspect_Result, InspectRow, InspectRow_Goal, InspectRow_Result,
};
use interfaces::strawberry_interfaces::msg::{
    BerryInspection, SpectrometerReading, WidestRegion, WidestRegionArray,
};
use interfaces::trajectory_msgs::msg::JointTrajectory;
use kinematics::Kinematics;
use nalgebra::{Isometry3, Point3, Translation3, UnitQuaternion};
use node_runtime::component::{ClientEvent, ClientUpdate, sent_goal_id};
use node_runtime::harness::{Harness, TopicMessage};
use node_runtime::{Fed, GoalId};
use robot_description::{ARM_JOINTS, HOME};
use row_inspector::node::topics;
use row_inspector::{Params, RowInspectorNode};

const MS: i64 = 1_000_000;
const START: i64 = 1_000 * MS;
/// The berry on the row line (odom, m).
const BERRY: [f64; 3] = [0.02, -0.16, 1.2];

fn goal_id(n: u8) -> GoalId {
    [n; 16]
}

fn row_goal() -> InspectRow_Goal {
    InspectRow_Goal {
        frame_id: "odom".into(),
        start: Point {
            x: -0.3,
            y: -0.16,
            z: 0.0,
        },
        end: Point {
            x: 0.3,
            y: -0.16,
            z: 0.0,
        },
        method: 3,
        max_berries: 1,
        ..Default::default()
    }
}

fn params() -> Params {
    Params {
        report_dir: String::new(),
        settle_time: 0.1,
        observe_timeout: 1.0,
        // Three standoffs to plan from instead of eighteen: each is thousands of IK problems.
        standoff_range: vec![1.2, 1.24],
        ..Params::default()
    }
}

/// A client goal the fake robot works on: which action, its id, when it ends.
struct Pending {
    action: &'static str,
    goal: GoalId,
    ends: i64,
    /// The base's goal pose / the arm's target.
    pose: Option<Isometry3<f64>>,
    q: Option<[f64; 5]>,
    /// The berry a servo goal asks for.
    track: Option<i32>,
}

struct Rig {
    h: Harness<RowInspectorNode>,
    sent: u64,
    pending: Vec<Pending>,
    base: Isometry3<f64>,
    q: [f64; 5],
    footprint_to_base_link: Isometry3<f64>,
    /// The base aborts every navigation (blocked).
    base_blocked: bool,
    /// The base confirms cancels at once.
    base_confirms_cancels: bool,
    /// The berries perception sees: track id, widest region (odom), and where the servo's
    /// convergence ends for it (the region itself, or a neighbour it drifts onto).
    berries: Vec<(i32, [f64; 3], [f64; 3])>,
    /// Perception publishes widest regions; the servo answers its goals.
    perceiving: bool,
    servo_answers: bool,
    drives: usize,
    cancels: Vec<String>,
    answers: Vec<TopicMessage>,
    all: Vec<TopicMessage>,
}

impl Rig {
    fn new() -> Rig {
        Rig::with(params())
    }

    fn with(params: Params) -> Rig {
        let kinematics = Kinematics::load_default().unwrap();
        let footprint_to_base_link = kinematics
            .description()
            .fixed_transform("base_footprint", "base_link")
            .unwrap();
        let node = RowInspectorNode::new(params, kinematics).unwrap();
        Rig {
            h: Harness::new(node, START),
            sent: 0,
            pending: Vec::new(),
            // The sim's start: in the aisle, facing the row.
            base: Isometry3::from_parts(
                Translation3::new(0.0, -1.35, 0.0),
                UnitQuaternion::from_euler_angles(0.0, 0.0, std::f64::consts::FRAC_PI_2),
            ),
            q: HOME,
            footprint_to_base_link,
            base_blocked: false,
            base_confirms_cancels: true,
            berries: vec![(7, BERRY, BERRY)],
            perceiving: true,
            servo_answers: true,
            drives: 0,
            cancels: Vec::new(),
            answers: Vec::new(),
            all: Vec::new(),
        }
    }

    fn client<A: interfaces::RosAction + 'static>(
        &mut self,
        action: &str,
        goal: GoalId,
        event: ClientEvent<A>,
    ) {
        let now = self.h.now_ns();
        let fed = self
            .h
            .feed_client::<A>(action, now, ClientUpdate { goal, event });
        assert!(matches!(fed, Fed::Taken));
        self.collect();
    }

    fn collect(&mut self) {
        let now = self.h.now_ns();
        for m in self.h.take_outputs() {
            self.all.push(m.clone());
            let Some((action, what)) = m.topic.rsplit_once('/') else {
                continue;
            };
            let action: &'static str = match action {
                topics::NAVIGATE => topics::NAVIGATE,
                topics::ARM => topics::ARM,
                topics::INSPECT => topics::INSPECT,
                topics::INSPECT_ROW => {
                    self.answers.push(m);
                    continue;
                }
                _ => continue,
            };
            match what {
                "send_goal" => {
                    self.sent += 1;
                    let goal = sent_goal_id(self.sent);
                    let mut pending = Pending {
                        action,
                        goal,
                        ends: now + 500 * MS,
                        pose: None,
                        q: None,
                        track: None,
                    };
                    match action {
                        topics::NAVIGATE => {
                            let g: NavigateToPose_Goal =
                                interfaces::cdr::from_bytes(&m.cdr).unwrap();
                            pending.pose = Some(transforms::pose_isometry(&g.pose.pose));
                            pending.ends = now + 1_000 * MS;
                            self.drives += 1;
                            self.client::<NavigateToPose>(action, goal, ClientEvent::Accepted);
                        }
                        topics::ARM => {
                            let g: interfaces::control_msgs::action::FollowJointTrajectory_Goal =
                                interfaces::cdr::from_bytes(&m.cdr).unwrap();
                            let t: &JointTrajectory = &g.trajectory;
                            let p = t.points.last().unwrap();
                            pending.q = Some(std::array::from_fn(|i| p.positions[i]));
                            pending.ends = now + 200 * MS;
                            self.client::<FollowJointTrajectory>(
                                action,
                                goal,
                                ClientEvent::Accepted,
                            );
                        }
                        _ => {
                            let g: interfaces::strawberry_interfaces::action::Inspect_Goal =
                                interfaces::cdr::from_bytes(&m.cdr).unwrap();
                            pending.track = g.track_ids.first().copied();
                            self.client::<Inspect>(action, goal, ClientEvent::Accepted)
                        }
                    }
                    self.pending.push(pending);
                }
                "cancel_goal" => {
                    let goal: GoalId = m.cdr.as_slice().try_into().unwrap();
                    self.cancels.push(action.to_string());
                    if action == topics::NAVIGATE && !self.base_confirms_cancels {
                        continue;
                    }
                    self.pending.retain(|p| p.goal != goal);
                    let status = GoalStatus::STATUS_CANCELED;
                    match action {
                        topics::NAVIGATE => {
                            let result = NavigateToPose_Result::default();
                            self.client::<NavigateToPose>(
                                action,
                                goal,
                                ClientEvent::Done { status, result },
                            );
                        }
                        topics::ARM => {
                            let result = FollowJointTrajectory_Result::default();
                            self.client::<FollowJointTrajectory>(
                                action,
                                goal,
                                ClientEvent::Done { status, result },
                            );
                        }
                        _ => {
                            let result = Inspect_Result::default();
                            self.client::<Inspect>(
                                action,
                                goal,
                                ClientEvent::Done { status, result },
                            );
                        }
                    }
                }
                _ => {}
            }
        }
    }

    /// Ends the client goals due by now.
    fn finish_due(&mut self) {
        let now = self.h.now_ns();
        let servo_answers = self.servo_answers;
        let (due, rest): (Vec<Pending>, Vec<Pending>) = self
            .pending
            .drain(..)
            .partition(|p| p.ends <= now && (servo_answers || p.action != topics::INSPECT));
        self.pending = rest;
        for p in due {
            match p.action {
                topics::NAVIGATE => {
                    let (status, result) = if self.base_blocked {
                        let result = NavigateToPose_Result {
                            error_code: 9002,
                            error_msg: "blocked: the base made no progress for 3 s".into(),
                        };
                        (GoalStatus::STATUS_ABORTED, result)
                    } else {
                        self.base = p.pose.unwrap();
                        (GoalStatus::STATUS_SUCCEEDED, Default::default())
                    };
                    self.client::<NavigateToPose>(
                        p.action,
                        p.goal,
                        ClientEvent::Done { status, result },
                    );
                }
                topics::ARM => {
                    self.q = p.q.unwrap();
                    let status = GoalStatus::STATUS_SUCCEEDED;
                    let result = FollowJointTrajectory_Result::default();
                    self.client::<FollowJointTrajectory>(
                        p.action,
                        p.goal,
                        ClientEvent::Done { status, result },
                    );
                }
                _ => {
                    let track = p.track.unwrap_or(7);
                    let converged = self
                        .berries
                        .iter()
                        .find(|b| b.0 == track)
                        .map_or(BERRY, |b| b.2);
                    let berry = BerryInspection {
                        track_id: track,
                        outcome: BerryInspection::OUTCOME_SUCCEEDED,
                        widest_region: self.base_link(converged),
                        reading: SpectrometerReading {
                            accuracy: 0.91,
                            brix: 9.0,
                            ..Default::default()
                        },
                        predicted_accuracy: 0.9,
                        ..Default::default()
                    };
                    let result = Inspect_Result {
                        inspections: vec![berry],
                        succeeded: 1,
                        ..Default::default()
                    };
                    let status = GoalStatus::STATUS_SUCCEEDED;
                    self.client::<Inspect>(p.action, p.goal, ClientEvent::Done { status, result });
                }
            }
        }
    }

    /// A point of odom in base_link, from where the base is.
    fn base_link(&self, point: [f64; 3]) -> PointStamped {
        let p = (self.base * self.footprint_to_base_link).inverse() * Point3::from(point);
        PointStamped {
            header: Header {
                stamp: node_runtime::clock::from_nanos(self.h.now_ns()),
                frame_id: "base_link".into(),
            },
            point: Point {
                x: p.x,
                y: p.y,
                z: p.z,
            },
        }
    }

    fn feed<T: interfaces::RosMessage>(&mut self, topic: &str, message: &T) {
        let now = self.h.now_ns();
        assert!(matches!(
            self.h.feed_message(topic, now, message),
            Fed::Taken
        ));
        self.collect();
    }

    /// 10 ms: odometry and joint states at 50 Hz, widest regions at 10 Hz.
    fn step(&mut self) {
        let now = self.h.now_ns() + 10 * MS;
        self.h.advance_to(now);
        self.collect();
        self.finish_due();
        let tick = (now - START) / (10 * MS);
        if tick % 2 == 0 {
            let t = self.base.translation;
            let r = self.base.rotation;
            let odom = Odometry {
                header: Header {
                    stamp: node_runtime::clock::from_nanos(now),
                    frame_id: "odom".into(),
                },
                child_frame_id: "base_footprint".into(),
                pose: interfaces::geometry_msgs::msg::PoseWithCovariance {
                    pose: Pose {
                        position: Point {
                            x: t.x,
                            y: t.y,
                            z: t.z,
                        },
                        orientation: Quaternion {
                            x: r.i,
                            y: r.j,
                            z: r.k,
                            w: r.w,
                        },
                    },
                    ..Default::default()
                },
                ..Default::default()
            };
            self.feed(topics::ODOM, &odom);
            let joints = JointState {
                name: ARM_JOINTS.iter().map(|s| s.to_string()).collect(),
                position: self.q.to_vec(),
                ..Default::default()
            };
            self.feed(topics::JOINTS, &joints);
        }
        if tick % 10 == 0 && self.perceiving {
            let regions = WidestRegionArray {
                header: Header {
                    stamp: node_runtime::clock::from_nanos(now),
                    frame_id: "camera_color_optical_frame".into(),
                },
                regions: self
                    .berries
                    .iter()
                    .map(|(track, point, _)| WidestRegion {
                        track_id: *track,
                        class_id: 0,
                        valid: true,
                        point_base: self.base_link(*point),
                        ..Default::default()
                    })
                    .collect(),
            };
            self.feed(topics::REGIONS, &regions);
        }
    }

    fn send(&mut self, id: GoalId, goal: InspectRow_Goal) {
        let now = self.h.now_ns();
        let fed = self
            .h
            .feed_goal::<InspectRow>(topics::INSPECT_ROW, now, id, goal);
        assert!(matches!(fed, Fed::Taken));
        self.collect();
    }

    fn run_until(&mut self, seconds: f64, mut until: impl FnMut(&Rig) -> bool) {
        let end = self.h.now_ns() + (seconds * 1e9) as i64;
        while !until(self) {
            assert!(
                self.h.now_ns() < end,
                "not within {seconds} s: {:?}",
                self.kinds()
            );
            self.step();
        }
    }

    fn kinds(&self) -> Vec<String> {
        self.answers
            .iter()
            .map(|m| m.topic.rsplit('/').next().unwrap().to_string())
            .filter(|k| k != "feedback")
            .collect()
    }

    fn ends(&self) -> Vec<(String, InspectRow_Result, i64)> {
        self.answers
            .iter()
            .filter_map(|m| {
                let kind = m.topic.rsplit('/').next().unwrap();
                matches!(kind, "succeeded" | "aborted" | "canceled").then(|| {
                    let r: InspectRow_Result = interfaces::cdr::from_bytes(&m.cdr).unwrap();
                    (kind.to_string(), r, m.time_ns)
                })
            })
            .collect()
    }

    fn driving(&self) -> bool {
        self.pending.iter().any(|p| p.action == topics::NAVIGATE)
    }
}

#[test]
fn a_row_is_driven_and_its_berry_read_once() {
    let mut rig = Rig::new();
    rig.step();
    rig.send(goal_id(1), row_goal());
    rig.run_until(300.0, |r| !r.ends().is_empty());
    let (kind, result, _) = rig.ends().remove(0);
    assert_eq!(kind, "succeeded", "{result:?}");
    assert_eq!(result.inspected, 1, "{result:?}");
    assert!(result.stops >= 1 && rig.drives >= 1, "{result:?}");
    let read: Vec<_> = result
        .berries
        .iter()
        .filter(|b| b.state == interfaces::strawberry_interfaces::msg::MappedBerry::STATE_INSPECTED)
        .collect();
    assert_eq!(read.len(), 1, "{:?}", result.berries);
    assert!((read[0].brix - 9.0).abs() < 1e-6, "{:?}", read[0]);
    // The latched map went out.
    assert!(rig.all.iter().any(|m| m.topic == topics::BERRY_MAP));
}

#[test]
fn a_second_goal_while_a_row_runs_is_rejected() {
    let mut rig = Rig::new();
    rig.step();
    rig.send(goal_id(1), row_goal());
    rig.run_until(60.0, Rig::driving);
    rig.send(goal_id(2), row_goal());
    assert_eq!(rig.kinds(), ["accept", "reject"]);
}

#[test]
fn a_cancel_mid_drive_stops_the_base_and_ends_the_row_in_the_same_input() {
    let mut rig = Rig::new();
    rig.step();
    rig.send(goal_id(1), row_goal());
    rig.run_until(60.0, Rig::driving);
    let at = rig.h.now_ns();
    let now = rig.h.now_ns();
    rig.h.feed_cancel(topics::INSPECT_ROW, now, goal_id(1));
    rig.collect();
    assert_eq!(rig.cancels, [topics::NAVIGATE]);
    let ends = rig.ends();
    assert_eq!(ends.len(), 1, "{:?}", rig.kinds());
    assert_eq!(ends[0].0, "canceled", "{:?}", ends[0].1);
    assert_eq!(ends[0].2, at);
    // Nothing is driven afterwards.
    let drives = rig.drives;
    for _ in 0..200 {
        rig.step();
    }
    assert_eq!(rig.drives, drives);
}

#[test]
fn a_base_that_does_not_confirm_the_cancel_is_waited_for_briefly() {
    let mut rig = Rig::new();
    rig.base_confirms_cancels = false;
    rig.step();
    rig.send(goal_id(1), row_goal());
    rig.run_until(60.0, Rig::driving);
    let now = rig.h.now_ns();
    rig.h.feed_cancel(topics::INSPECT_ROW, now, goal_id(1));
    rig.collect();
    assert!(rig.ends().is_empty());
    rig.run_until(2.0, |r| !r.ends().is_empty());
    let (kind, _, time) = rig.ends().remove(0);
    assert_eq!(kind, "canceled");
    let waited = (time - now) as f64 * 1e-9;
    assert!((0.35..0.6).contains(&waited), "{waited} s");
}

#[test]
fn shutdown_mid_drive_stops_the_base_and_ends_the_row_in_the_same_call() {
    let mut rig = Rig::new();
    rig.base_confirms_cancels = false;
    rig.step();
    rig.send(goal_id(1), row_goal());
    rig.run_until(60.0, Rig::driving);
    rig.h.shutdown();
    rig.collect();
    assert_eq!(rig.cancels, [topics::NAVIGATE]);
    let ends = rig.ends();
    assert_eq!(ends.len(), 1);
    assert_eq!(ends[0].0, "aborted");
    assert!(
        ends[0]
            .1
            .message
            .starts_with("the row inspector is shutting down"),
        "{}",
        ends[0].1.message
    );
}

#[test]
fn a_blocked_base_ends_the_row_aborted_with_the_drivers_reason() {
    let mut rig = Rig::new();
    rig.base_blocked = true;
    rig.step();
    rig.send(goal_id(1), row_goal());
    rig.run_until(300.0, |r| !r.ends().is_empty());
    let (kind, result, _) = rig.ends().remove(0);
    assert_eq!(kind, "aborted");
    assert!(
        result.message.contains("no stop of the row was reached")
            && result.message.contains("blocked"),
        "{}",
        result.message
    );
}

#[test]
fn a_row_repeats_to_the_byte() {
    let run = || {
        let mut rig = Rig::new();
        rig.step();
        rig.send(goal_id(1), row_goal());
        rig.run_until(300.0, |r| !r.ends().is_empty());
        rig.all
    };
    let a = run();
    assert!(a.iter().any(|m| m.topic == "/inspect_row/succeeded"));
    assert_eq!(a, run());
}

#[test]
fn live_timeouts_apply_to_the_next_goal() {
    let mut rig = Rig::new();
    rig.step();
    // A navigate_timeout shorter than the base's drive: every stop times out.
    let short = Params {
        navigate_timeout: 0.3,
        ..params()
    };
    rig.h.set_params(&short).unwrap();
    rig.send(goal_id(1), row_goal());
    rig.run_until(300.0, |r| !r.ends().is_empty());
    let (kind, result, _) = rig.ends().remove(0);
    assert_eq!(kind, "aborted");
    assert!(result.message.contains("timed out"), "{}", result.message);
    assert!(rig.cancels.iter().all(|c| c == topics::NAVIGATE) && !rig.cancels.is_empty());
    // Back to the default: the next row is driven.
    rig.h.set_params(&params()).unwrap();
    rig.send(goal_id(2), row_goal());
    rig.run_until(300.0, |r| r.ends().len() == 2);
    assert_eq!(rig.ends()[1].0, "succeeded", "{:?}", rig.ends()[1].1);
}

/// What one row goal did from the same start with `params` (and the goal's method): the
/// navigation goals' poses, the arm's targets and move times, the servo's methods, the end.
struct Run {
    drives: Vec<[f64; 3]>,
    arm: Vec<(Vec<f64>, f64)>,
    methods: Vec<u8>,
    kind: String,
    result: InspectRow_Result,
    seconds: f64,
}

fn run_row(params: Params, tweak: impl FnOnce(&mut Rig), goal: InspectRow_Goal) -> Run {
    let mut rig = Rig::with(params);
    tweak(&mut rig);
    rig.step();
    let started = rig.h.now_ns();
    rig.send(goal_id(1), goal);
    rig.run_until(600.0, |r| !r.ends().is_empty());
    let (kind, result, time) = rig.ends().remove(0);
    let sent = |action: &str| -> Vec<&TopicMessage> {
        let topic = format!("{action}/send_goal");
        rig.all.iter().filter(|m| m.topic == topic).collect()
    };
    let drives = sent(topics::NAVIGATE)
        .iter()
        .map(|m| {
            let g: NavigateToPose_Goal = interfaces::cdr::from_bytes(&m.cdr).unwrap();
            let p = g.pose.pose.position;
            [p.x, p.y, g.pose.pose.orientation.z]
        })
        .collect();
    let arm = sent(topics::ARM)
        .iter()
        .map(|m| {
            let g: interfaces::control_msgs::action::FollowJointTrajectory_Goal =
                interfaces::cdr::from_bytes(&m.cdr).unwrap();
            let p = g.trajectory.points.last().unwrap();
            let t = p.time_from_start.sec as f64 + p.time_from_start.nanosec as f64 * 1e-9;
            (p.positions.clone(), t)
        })
        .collect();
    let methods = sent(topics::INSPECT)
        .iter()
        .map(|m| {
            let g: interfaces::strawberry_interfaces::action::Inspect_Goal =
                interfaces::cdr::from_bytes(&m.cdr).unwrap();
            g.method
        })
        .collect();
    Run {
        drives,
        arm,
        methods,
        kind,
        result,
        seconds: (time - started) as f64 * 1e-9,
    }
}

// Every parameter of the row inspector is live: set before a goal, it changes what that goal
// does (the layout of the stops, the arm's views and speed, the waits, the method, the
// report). Each run starts from the same state, and runs repeat exactly, so a difference is
// the parameter's. (Three tests, so that they run side by side.)

#[test]
fn the_stop_layout_parameters_change_the_next_goal() {
    let base = run_row(params(), |_| {}, row_goal());
    assert_eq!(base.kind, "succeeded");
    // The stop layout: the fruit band, the standoff range and rho.
    for (name, changed) in [
        (
            "fruit_height",
            Params {
                fruit_height: vec![1.0, 1.15],
                ..params()
            },
        ),
        (
            "fruit_depth",
            Params {
                fruit_depth: vec![-0.08, 0.0],
                ..params()
            },
        ),
        (
            "standoff_range",
            Params {
                standoff_range: vec![1.0, 1.05],
                ..params()
            },
        ),
        (
            "rho",
            Params {
                rho: 0.25,
                ..params()
            },
        ),
    ] {
        let run = run_row(changed, |_| {}, row_goal());
        assert!(
            run.drives != base.drives || run.arm != base.arm,
            "{name} changed neither the stops nor the arm's poses"
        );
    }
    // No standing beyond the row's ends: other stops.
    let flush = run_row(
        Params {
            aisle_margin: 0.0,
            ..params()
        },
        |_| {},
        row_goal(),
    );
    assert_ne!(flush.drives, base.drives, "aisle_margin 0");
}

#[test]
fn the_arm_and_wait_parameters_change_the_next_goal() {
    let base = run_row(params(), |_| {}, row_goal());
    // The arm's views and its speed.
    let far = run_row(
        Params {
            overview_rhos: vec![0.5],
            ..params()
        },
        |_| {},
        row_goal(),
    );
    assert_ne!(far.arm, base.arm, "overview_rhos");
    let slow = run_row(
        Params {
            speed_fraction: params().speed_fraction / 2.0,
            ..params()
        },
        |_| {},
        row_goal(),
    );
    assert!(
        (slow.arm[0].1 / base.arm[0].1 - 2.0).abs() < 0.05,
        "speed_fraction halved: {} s -> {} s",
        base.arm[0].1,
        slow.arm[0].1
    );
    // The waits: settling before a look, a silent perception, a silent servo.
    let settled = run_row(
        Params {
            settle_time: 1.0,
            ..params()
        },
        |_| {},
        row_goal(),
    );
    assert!(settled.seconds > base.seconds + 1.0, "settle_time");
    let blind = |timeout: f64| {
        run_row(
            Params {
                observe_timeout: timeout,
                ..params()
            },
            |r| r.perceiving = false,
            row_goal(),
        )
    };
    let (short, long) = (blind(0.5), blind(2.0));
    assert!(
        long.seconds > short.seconds + 1.0,
        "observe_timeout: {} / {}",
        short.seconds,
        long.seconds
    );
    let mute = |timeout: f64| {
        run_row(
            Params {
                inspect_timeout: timeout,
                ..params()
            },
            |r| r.servo_answers = false,
            row_goal(),
        )
    };
    let (short, long) = (mute(1.0), mute(4.0));
    assert!(
        long.seconds > short.seconds + 2.0,
        "inspect_timeout: {} / {}",
        short.seconds,
        long.seconds
    );
}

#[test]
fn the_method_and_report_parameters_change_the_next_goal() {
    // The method for goals that leave it out of range.
    let unset = InspectRow_Goal {
        method: 255,
        ..row_goal()
    };
    let pbvs = run_row(
        Params {
            method: row_inspector::Method::Pbvs,
            ..params()
        },
        |_| {},
        unset.clone(),
    );
    let gbs = run_row(
        Params {
            method: row_inspector::Method::Gbs,
            ..params()
        },
        |_| {},
        unset,
    );
    assert!(pbvs.methods.iter().all(|m| *m == 0), "{:?}", pbvs.methods);
    assert!(gbs.methods.contains(&1), "{:?}", gbs.methods);
    // The report.
    let dir = tempfile::tempdir().unwrap();
    let reported = run_row(
        Params {
            report_dir: dir.path().display().to_string(),
            ..params()
        },
        |_| {},
        row_goal(),
    );
    // Two berries 4 cm apart; servoing the second drifts onto the first (it ends 1.5 cm
    // from it). Within merge_gate that is the first berry again; under a tighter gate it is
    // a second reading.
    let neighbours = |r: &mut Rig| {
        let second = [BERRY[0] + 0.04, BERRY[1], BERRY[2]];
        let drifted = [BERRY[0] + 0.015, BERRY[1], BERRY[2]];
        r.berries = vec![(7, BERRY, BERRY), (8, second, drifted)];
    };
    let all = InspectRow_Goal {
        max_berries: 0,
        ..row_goal()
    };
    let merged = run_row(params(), neighbours, all.clone());
    let apart = run_row(
        Params {
            merge_gate: 0.01,
            ..params()
        },
        neighbours,
        all,
    );
    assert!(
        apart.result.inspected > merged.result.inspected,
        "merge_gate 0.01: {} read, at 0.025: {} ({:?} / {:?})",
        apart.result.inspected,
        merged.result.inspected,
        apart.result.message,
        merged.result.message
    );
    let unreported = run_row(params(), |_| {}, row_goal());
    assert!(unreported.result.report_path.is_empty());
    assert!(
        std::path::Path::new(&reported.result.report_path).exists(),
        "{}",
        reported.result.report_path
    );
}
