//! The servo component in-process on a mock clock: a simulated arm answers its
//! FollowJointTrajectory goals (moving linearly over each goal's duration, publishing joint
//! states), the test plays perception and the spectrometer, and every answer of `/inspect`
//! is captured. Cancels, preemptions and shutdowns act within one tick; runs repeat to the
//! byte; live timing parameters change the next move.

mod common;

use interfaces::action_msgs::msg::GoalStatus;
use interfaces::control_msgs::action::{
    FollowJointTrajectory, FollowJointTrajectory_Goal, FollowJointTrajectory_Result,
};
use interfaces::sensor_msgs::msg::{CameraInfo, Image, JointState};
use interfaces::std_msgs::msg::Header;
use interfaces::strawberry_interfaces::action::{Inspect, Inspect_Goal, Inspect_Result};
use interfaces::strawberry_interfaces::msg::{
    BerryInspection, SpectrometerReading, WidestRegionArray,
};
use node_runtime::component::{ClientEvent, ClientUpdate, sent_goal_id};
use node_runtime::harness::{Harness, TopicMessage};
use node_runtime::{Fed, GoalId};
use robot_description::{ARM_JOINTS, HOME};
use servo::node::topics;
use servo::{Params, ServoNode};
use servoing::OnnxAccuracyModel;

const MS: i64 = 1_000_000;
const START: i64 = 1_000 * MS;
const SEND_GOAL: &str = "/arm_controller/follow_joint_trajectory/send_goal";
const CANCEL_GOAL: &str = "/arm_controller/follow_joint_trajectory/cancel_goal";

fn goal_id(n: u8) -> GoalId {
    [n; 16]
}

/// The goal the arm follows: its id, from where to where, start and end time.
#[derive(Debug, Clone, Copy)]
struct Motion {
    goal: GoalId,
    from: [f64; 5],
    to: [f64; 5],
    t0: i64,
    t1: i64,
}

/// The arm: each goal moves it linearly from where it is to the goal's last point over the
/// goal's duration; a cancel holds it where it is.
struct Arm {
    q: [f64; 5],
    sent: u64,
    moving: Option<Motion>,
    /// Goals it was sent, with their duration, s.
    durations: Vec<f64>,
    cancels: usize,
    /// Answers a cancel by holding at once (else it says nothing and keeps moving).
    confirms_cancels: bool,
}

impl Arm {
    fn at(&self, now: i64) -> [f64; 5] {
        let Some(Motion {
            from, to, t0, t1, ..
        }) = self.moving
        else {
            return self.q;
        };
        let s = ((now - t0) as f64 / (t1 - t0).max(1) as f64).clamp(0.0, 1.0);
        std::array::from_fn(|i| from[i] + s * (to[i] - from[i]))
    }
}

/// Perception and the spectrometer, played by the test.
struct Rig {
    h: Harness<ServoNode>,
    arm: Arm,
    berries: Vec<(i32, [f64; 3])>,
    /// Perception publishes widest regions (else it is silent).
    perceiving: bool,
    /// The camera publishes colour images and camera_info (the model's view).
    images: bool,
    /// What `/inspect` answered: (kind, time, goal or result bytes).
    answers: Vec<TopicMessage>,
    all_outputs: Vec<TopicMessage>,
}

fn params() -> Params {
    Params {
        settle_time: 0.1,
        observe_timeout: 1.5,
        ..Params::default()
    }
}

impl Rig {
    fn new(berries: Vec<(i32, [f64; 3])>, params: Params) -> Rig {
        Rig::with_model(berries, params, None)
    }

    fn with_model(
        berries: Vec<(i32, [f64; 3])>,
        params: Params,
        model: Option<OnnxAccuracyModel>,
    ) -> Rig {
        let kinematics = kinematics::Kinematics::load_default().unwrap();
        let servo = ServoNode::new(params, model, kinematics).unwrap();
        Rig {
            h: Harness::new(servo, START),
            arm: Arm {
                q: HOME,
                sent: 0,
                moving: None,
                durations: Vec::new(),
                cancels: 0,
                confirms_cancels: true,
            },
            berries,
            perceiving: true,
            images: false,
            answers: Vec::new(),
            all_outputs: Vec::new(),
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

    fn arm_update(&mut self, goal: GoalId, event: ClientEvent<FollowJointTrajectory>) {
        let now = self.h.now_ns();
        let update = ClientUpdate { goal, event };
        assert!(matches!(
            self.h
                .feed_client::<FollowJointTrajectory>(topics::ARM, now, update),
            Fed::Taken
        ));
        self.collect();
    }

    fn send(&mut self, id: GoalId, goal: Inspect_Goal) {
        let now = self.h.now_ns();
        assert!(matches!(
            self.h.feed_goal::<Inspect>(topics::INSPECT, now, id, goal),
            Fed::Taken
        ));
        self.collect();
    }

    fn cancel(&mut self, id: GoalId) {
        let now = self.h.now_ns();
        assert!(matches!(
            self.h.feed_cancel(topics::INSPECT, now, id),
            Fed::Taken
        ));
        self.collect();
    }

    /// Takes the outputs: the arm answers its goals and cancels at once.
    fn collect(&mut self) {
        let outputs = self.h.take_outputs();
        let now = self.h.now_ns();
        for m in outputs {
            self.all_outputs.push(m.clone());
            if m.topic == SEND_GOAL {
                let goal: FollowJointTrajectory_Goal = interfaces::cdr::from_bytes(&m.cdr).unwrap();
                self.arm.sent += 1;
                let id = sent_goal_id(self.arm.sent);
                let point = goal.trajectory.points.last().unwrap();
                let d =
                    point.time_from_start.sec as f64 + point.time_from_start.nanosec as f64 * 1e-9;
                self.arm.durations.push(d);
                let to: [f64; 5] = std::array::from_fn(|i| point.positions[i]);
                let from = self.arm.at(now);
                self.arm.q = from;
                self.arm.moving = Some(Motion {
                    goal: id,
                    from,
                    to,
                    t0: now,
                    t1: now + (d * 1e9) as i64,
                });
                self.arm_update(id, ClientEvent::Accepted);
            } else if m.topic == CANCEL_GOAL {
                let id: GoalId = m.cdr.as_slice().try_into().unwrap();
                self.arm.cancels += 1;
                if !self.arm.confirms_cancels {
                    continue;
                }
                if self.arm.moving.is_some_and(|m| m.goal == id) {
                    self.arm.q = self.arm.at(now);
                    self.arm.moving = None;
                    self.arm_update(id, ClientEvent::CancelAnswered(0));
                    let result = FollowJointTrajectory_Result::default();
                    let status = GoalStatus::STATUS_CANCELED;
                    self.arm_update(id, ClientEvent::Done { status, result });
                } else {
                    self.arm_update(id, ClientEvent::CancelAnswered(2));
                }
            } else if m.topic.starts_with(topics::INSPECT) {
                self.answers.push(m);
            }
        }
    }

    /// 10 ms of the world: joint states at 50 Hz, widest regions and readings at 10 Hz, the
    /// arm's arrival.
    fn step(&mut self) {
        let now = self.h.now_ns() + 10 * MS;
        self.h.advance_to(now);
        self.collect();
        if let Some(Motion {
            goal: id, to, t1, ..
        }) = self.arm.moving
            && now >= t1
        {
            self.arm.q = to;
            self.arm.moving = None;
            let result = FollowJointTrajectory_Result::default();
            let status = GoalStatus::STATUS_SUCCEEDED;
            self.arm_update(id, ClientEvent::Done { status, result });
        }
        let tick = (now - START) / (10 * MS);
        if tick % 2 == 0 {
            let joints = JointState {
                name: ARM_JOINTS.iter().map(|s| s.to_string()).collect(),
                position: self.arm.at(now).to_vec(),
                ..Default::default()
            };
            self.feed(topics::JOINTS, &joints);
        }
        if tick % 10 == 0 {
            if self.perceiving {
                let regions = self.regions();
                self.feed(topics::REGIONS, &regions);
            }
            let reading = SpectrometerReading {
                accuracy: 0.93,
                brix: 8.5,
                ..Default::default()
            };
            self.feed(topics::READING, &reading);
            if self.images {
                let (image, info) = self.camera();
                self.feed(topics::COLOUR, &image);
                self.feed(topics::CAMERA_INFO, &info);
            }
        }
    }

    /// The berry's view; its place follows the arm's first joint so that the view changes
    /// with the arm.
    fn camera(&self) -> (Image, CameraInfo) {
        let stamp = node_runtime::clock::from_nanos(self.h.now_ns());
        let shift = (self.arm.at(self.h.now_ns())[0] * 400.0).rem_euclid(40.0) - 20.0;
        common::berry_view(stamp, shift)
    }

    fn regions(&self) -> WidestRegionArray {
        let stamp = node_runtime::clock::from_nanos(self.h.now_ns());
        WidestRegionArray {
            header: Header {
                stamp: stamp.clone(),
                frame_id: "camera_color_optical_frame".into(),
            },
            regions: self
                .berries
                .iter()
                .map(|(track, p)| common::widest_region(*track, *p, &stamp))
                .collect(),
        }
    }

    /// Steps until `until` holds, at most `seconds`.
    fn run_until(&mut self, seconds: f64, mut until: impl FnMut(&Rig) -> bool) {
        let end = self.h.now_ns() + (seconds * 1e9) as i64;
        while !until(self) {
            assert!(self.h.now_ns() < end, "not within {seconds} s");
            self.step();
        }
    }

    fn ends(&self) -> Vec<(String, Inspect_Result, i64)> {
        self.answers
            .iter()
            .filter_map(|m| {
                let kind = m.topic.rsplit('/').next().unwrap();
                matches!(kind, "succeeded" | "aborted" | "canceled").then(|| {
                    let result: Inspect_Result = interfaces::cdr::from_bytes(&m.cdr).unwrap();
                    (kind.to_string(), result, m.time_ns)
                })
            })
            .collect()
    }

    fn kinds(&self) -> Vec<String> {
        self.answers
            .iter()
            .map(|m| m.topic.rsplit('/').next().unwrap().to_string())
            .filter(|k| k != "feedback")
            .collect()
    }

    fn moving(&self) -> bool {
        self.arm.moving.is_some()
    }
}

fn pbvs() -> Inspect_Goal {
    Inspect_Goal {
        method: Inspect_Goal::METHOD_PBVS,
        ..Default::default()
    }
}

const REACHABLE: [f64; 3] = [1.30, 0.05, 0.95];

#[test]
fn a_goal_inspects_reachable_berries_and_says_why_it_skipped_the_others() {
    let mut rig = Rig::new(
        vec![
            (1, REACHABLE),
            (2, [2.00, 0.0, 0.95]),
            (3, [1.28, -0.12, 0.92]),
        ],
        params(),
    );
    rig.step();
    rig.send(goal_id(1), pbvs());
    rig.run_until(60.0, |r| !r.ends().is_empty());
    assert_eq!(rig.kinds(), ["accept", "succeeded"]);
    let (_, result, _) = rig.ends().remove(0);
    assert_eq!((result.succeeded, result.failed), (2, 1), "{result:?}");
    for b in &result.inspections {
        if b.track_id == 2 {
            assert_eq!(b.outcome, BerryInspection::OUTCOME_UNREACHABLE);
            assert!(b.reason.contains("out_of_reach"), "{}", b.reason);
        } else {
            assert_eq!(b.outcome, BerryInspection::OUTCOME_SUCCEEDED, "{b:?}");
            assert!(b.distance_error.abs() < 0.01, "{}", b.distance_error);
            assert!((b.reading.brix - 8.5).abs() < 1e-6);
        }
    }
    assert!(rig.answers.iter().any(|m| m.topic.ends_with("/feedback")));
}

/// Steps until the arm is on its way to the berry, then does `act`.
fn mid_motion(rig: &mut Rig) {
    rig.step();
    rig.send(goal_id(1), pbvs());
    rig.run_until(5.0, |r| r.moving());
    // Well into the move.
    for _ in 0..5 {
        rig.step();
    }
    assert!(rig.moving(), "the move ended too soon for the test");
}

#[test]
fn a_cancel_mid_motion_stops_the_arm_at_once_and_ends_the_goal_canceled() {
    let mut rig = Rig::new(vec![(1, REACHABLE)], params());
    mid_motion(&mut rig);
    let at = rig.h.now_ns();
    rig.cancel(goal_id(1));
    // Within the same input, not a tick later: the arm's goal is cancelled, and (the arm
    // holding at once here) the goal has ended.
    assert_eq!(rig.arm.cancels, 1);
    assert!(!rig.moving());
    let ends = rig.ends();
    assert_eq!(ends.len(), 1, "{:?}", rig.kinds());
    let (kind, result, time) = &ends[0];
    assert_eq!(kind, "canceled");
    assert_eq!(*time, at);
    assert_eq!(result.inspections.len(), 1);
    assert_eq!(
        result.inspections[0].outcome,
        BerryInspection::OUTCOME_CANCELED
    );
    // Nothing moves afterwards.
    let sent = rig.arm.sent;
    for _ in 0..100 {
        rig.step();
    }
    assert_eq!(rig.arm.sent, sent);
}

#[test]
fn a_new_goal_preempts_the_running_one_which_ends_aborted_and_says_so() {
    let mut rig = Rig::new(vec![(1, REACHABLE)], params());
    mid_motion(&mut rig);
    rig.send(goal_id(2), pbvs());
    assert_eq!(rig.arm.cancels, 1, "the running move is stopped at once");
    let ends = rig.ends();
    assert_eq!(ends.len(), 1);
    assert_eq!(ends[0].0, "aborted");
    assert!(
        ends[0].1.message.starts_with("preempted by a newer goal"),
        "{}",
        ends[0].1.message
    );
    // The new goal runs to its end.
    rig.run_until(60.0, |r| r.ends().len() == 2);
    let ends = rig.ends();
    assert_eq!(ends[1].0, "succeeded", "{:?}", ends[1].1);
    assert_eq!(rig.kinds(), ["accept", "accept", "aborted", "succeeded"]);
}

#[test]
fn a_cancel_for_a_goal_queued_behind_an_unwinding_one_ends_it_without_running_it() {
    let mut rig = Rig::new(vec![(1, REACHABLE)], params());
    // This arm does not confirm cancels: a stopped goal unwinds only after the servo's
    // wait for the hold, and a new goal queues behind it.
    rig.arm.confirms_cancels = false;
    mid_motion(&mut rig);
    rig.send(goal_id(2), pbvs());
    assert_eq!(rig.arm.cancels, 1);
    assert_eq!(rig.kinds(), ["accept", "accept"]);
    rig.cancel(goal_id(2));
    let ends = rig.ends();
    assert_eq!(ends.len(), 1);
    assert_eq!(ends[0].0, "canceled");
    assert_eq!(ends[0].1.message, "cancelled before it started");
    // Goal 1 ends when the hold wait is over; goal 2 never moves the arm.
    let sent = rig.arm.sent;
    rig.run_until(10.0, |r| r.ends().len() == 2);
    let ends = rig.ends();
    assert_eq!(ends[1].0, "aborted");
    assert!(
        ends[1].1.message.starts_with("preempted"),
        "{}",
        ends[1].1.message
    );
    for _ in 0..100 {
        rig.step();
    }
    assert_eq!(rig.arm.sent, sent);
}

#[test]
fn shutdown_mid_motion_stops_the_arm_and_ends_the_goal_in_the_same_call() {
    let mut rig = Rig::new(vec![(1, REACHABLE)], params());
    mid_motion(&mut rig);
    rig.h.shutdown();
    let outputs = rig.h.take_outputs();
    let topics: Vec<&str> = outputs.iter().map(|m| m.topic.as_str()).collect();
    assert!(topics.contains(&CANCEL_GOAL), "{topics:?}");
    let end = outputs
        .iter()
        .find(|m| m.topic == "/inspect/aborted")
        .expect("the goal ends at shutdown");
    let result: Inspect_Result = interfaces::cdr::from_bytes(&end.cdr).unwrap();
    assert!(
        result.message.starts_with("the servo is shutting down"),
        "{}",
        result.message
    );
    // A goal sent now is refused.
    let now = rig.h.now_ns();
    rig.h
        .feed_goal::<Inspect>(topics::INSPECT, now, goal_id(9), pbvs());
    let after: Vec<String> = rig.h.take_outputs().into_iter().map(|m| m.topic).collect();
    assert_eq!(after, ["/inspect/reject"]);
}

#[test]
fn silent_perception_aborts_the_berry_and_a_goal_with_none_read_ends_aborted() {
    let mut rig = Rig::new(vec![(1, REACHABLE)], params());
    mid_motion(&mut rig);
    rig.perceiving = false;
    rig.run_until(30.0, |r| !r.ends().is_empty());
    let (kind, result, _) = rig.ends().remove(0);
    assert_eq!(kind, "aborted");
    assert_eq!((result.succeeded, result.failed), (0, 1));
    let reason = &result.inspections[0].reason;
    assert!(reason.contains("detector silent"), "{reason}");
}

#[test]
fn a_run_repeats_to_the_byte() {
    let run = || {
        let mut rig = Rig::new(vec![(1, REACHABLE), (3, [1.28, -0.12, 0.92])], params());
        rig.step();
        rig.send(goal_id(1), pbvs());
        rig.run_until(60.0, |r| !r.ends().is_empty());
        rig.all_outputs
    };
    let (a, b) = (run(), run());
    let topics: Vec<&str> = a.iter().map(|m| m.topic.as_str()).collect();
    assert!(
        topics.len() >= 6 && topics.ends_with(&["/inspect/succeeded"]),
        "{topics:?}"
    );
    assert_eq!(a, b);
}

#[test]
fn live_timing_parameters_change_the_next_move_and_wait() {
    let mut rig = Rig::new(vec![(1, REACHABLE)], params());
    rig.step();
    rig.send(goal_id(1), pbvs());
    rig.run_until(60.0, |r| !r.ends().is_empty());
    let first = rig.arm.durations[0];
    // Half the speed: the same first move takes twice as long.
    let mut slow = params();
    slow.speed_fraction = params().speed_fraction / 2.0;
    rig.h.set_params(&slow).unwrap();
    rig.arm.q = HOME;
    let n = rig.arm.durations.len();
    rig.send(goal_id(2), pbvs());
    rig.run_until(60.0, |r| r.ends().len() == 2);
    let again = rig.arm.durations[n];
    assert!(
        (again / first - 2.0).abs() < 0.05,
        "speed_fraction halved: {first:.3} s -> {again:.3} s"
    );
    // A short move_timeout: the next move that the arm does not finish in time fails.
    let mut impatient = params();
    impatient.move_timeout = 0.05;
    rig.h.set_params(&impatient).unwrap();
    rig.arm.q = HOME;
    let stalled = rig.h.now_ns();
    rig.send(goal_id(3), pbvs());
    // The arm never arrives this time.
    rig.run_until(5.0, |r| r.moving());
    if let Some(m) = rig.arm.moving.as_mut() {
        m.t1 = i64::MAX;
    }
    rig.run_until(60.0, |r| r.ends().len() == 3);
    let (_, result, time) = rig.ends().remove(2);
    let reason = &result.inspections[0].reason;
    assert!(reason.contains("did not finish within"), "{reason}");
    let limit = rig.arm.durations.last().unwrap() + 0.05;
    assert!(((time - stalled) as f64 * 1e-9) < limit + 0.5, "{reason}");
}

/// NGVS (3D) on the committed v2 model: the worker's inference in lockstep with the
/// component, so a run with the model repeats to the byte too.
#[test]
fn ngvs_on_the_v2_model_refines_and_repeats_to_the_byte() {
    let run = || {
        let model = concat!(
            env!("CARGO_MANIFEST_DIR"),
            "/../../models/accuracy/accuracy_v2.onnx"
        );
        let model = OnnxAccuracyModel::load(model, 1).unwrap();
        let mut rig = Rig::with_model(vec![(1, REACHABLE)], params(), Some(model));
        rig.images = true;
        rig.step();
        let goal = Inspect_Goal {
            method: Inspect_Goal::METHOD_NGVS_3D,
            ..Default::default()
        };
        rig.send(goal_id(1), goal);
        rig.run_until(120.0, |r| !r.ends().is_empty());
        rig.all_outputs
    };
    let a = run();
    let end = a.iter().find(|m| m.topic == "/inspect/succeeded");
    let result: Inspect_Result = interfaces::cdr::from_bytes(&end.expect("succeeded").cdr).unwrap();
    let berry = &result.inspections[0];
    assert_eq!(
        berry.outcome,
        BerryInspection::OUTCOME_SUCCEEDED,
        "{berry:?}"
    );
    assert!(berry.refinement_iterations >= 1, "{berry:?}");
    assert!(berry.predicted_accuracy > 0.0, "{berry:?}");
    let ngvs_feedback = a
        .iter()
        .filter(|m| m.topic == "/inspect/feedback")
        .map(|m| {
            interfaces::cdr::from_bytes::<
                    interfaces::strawberry_interfaces::action::Inspect_Feedback,
                >(&m.cdr)
                .unwrap()
        })
        .filter(|f| f.phase == "ngvs")
        .count();
    assert!(ngvs_feedback >= 1);
    assert_eq!(a, run());
}

/// One refinement goal on the v2 model from the same start: the arm's moves (their target
/// joints) and the berry's result. Runs repeat exactly, so two runs differ only by `params`.
fn refine(method: u8, params: Params) -> (Vec<Vec<f64>>, BerryInspection) {
    let model = concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../../models/accuracy/accuracy_v2.onnx"
    );
    let model = OnnxAccuracyModel::load(model, 1).unwrap();
    let mut rig = Rig::with_model(vec![(1, REACHABLE)], params, Some(model));
    rig.images = true;
    rig.step();
    let goal = Inspect_Goal {
        method,
        ..Default::default()
    };
    rig.send(goal_id(1), goal);
    rig.run_until(120.0, |r| !r.ends().is_empty());
    let moves = rig
        .all_outputs
        .iter()
        .filter(|m| m.topic == SEND_GOAL)
        .map(|m| {
            let g: FollowJointTrajectory_Goal = interfaces::cdr::from_bytes(&m.cdr).unwrap();
            g.trajectory.points.last().unwrap().positions.clone()
        })
        .collect();
    let (_, result, _) = rig.ends().remove(0);
    (moves, result.inspections[0].clone())
}

/// The refinement parameters are read at each goal: the uncertainty gates, the NGVS end-pose
/// rule and the GBS grid (in the plane and along the axis) each change what the next goal does.
#[test]
fn refinement_parameters_change_the_next_goal() {
    let gbs = Inspect_Goal::METHOD_GBS;
    let ngvs = Inspect_Goal::METHOD_NGVS_3D;
    // GBS always moving (as the thesis), ungated: the baseline of the GBS checks.
    let moving = Params {
        gbs_min_gain: -1.0,
        ..params()
    };
    let (base_moves, _) = refine(gbs, moving.clone());
    // A confidence gate no prediction clears: GBS stays at the PBVS pose.
    let gated = Params {
        gbs_confidence: 1e6,
        ..moving.clone()
    };
    let (gated_moves, _) = refine(gbs, gated);
    assert!(
        gated_moves.len() < base_moves.len(),
        "gbs_confidence: {} moves, ungated {}",
        gated_moves.len(),
        base_moves.len()
    );
    // The planar grid and a wider distance range pick other displacements.
    for (name, changed) in [
        (
            "gbs_distance_steps",
            Params {
                gbs_distance_steps: 1,
                ..moving.clone()
            },
        ),
        (
            "gbs_half_distance",
            Params {
                gbs_half_distance: 0.05,
                ..moving.clone()
            },
        ),
        (
            "gbs_half_range",
            Params {
                gbs_half_range: 0.03,
                ..moving.clone()
            },
        ),
    ] {
        let (moves, _) = refine(gbs, changed);
        assert_ne!(moves, base_moves, "{name} changed nothing");
    }

    let (ngvs_moves, ngvs_berry) = refine(ngvs, params());
    // NGVS steps only when the heads agree by this margin: with an impossible one it stays.
    let (gated_moves, gated_berry) = refine(
        ngvs,
        Params {
            ngvs_confidence: 1e6,
            ..params()
        },
    );
    assert!(
        gated_moves.len() < ngvs_moves.len(),
        "ngvs_confidence: {} moves, ungated {} ({ngvs_berry:?} / {gated_berry:?})",
        gated_moves.len(),
        ngvs_moves.len()
    );
    for (name, changed) in [
        (
            "ngvs_selection",
            Params {
                ngvs_selection: servoing::NgvsSelection::Confident,
                ..params()
            },
        ),
        (
            "max_iterations",
            Params {
                max_iterations: 1,
                ..params()
            },
        ),
    ] {
        let (moves, berry) = refine(ngvs, changed);
        assert!(
            moves != ngvs_moves || berry.predicted_accuracy != ngvs_berry.predicted_accuracy,
            "{name} changed nothing"
        );
    }
}
