//! The base driver in-process on a mock clock, with a simulated base in the loop (its pose
//! integrates the driver's `/cmd_vel`, its `/odom` comes back at 50 Hz): goals are reached,
//! cancels and preemption stop the base, silence and blockage abort with their codes, a live
//! `max_speed` caps the next step, shutdown stops the base; the same run twice is the same to
//! the byte.

use base_driver::node::{ACTION, BaseDriverNode, Params, codes};
use interfaces::geometry_msgs::msg::{PoseStamped, Twist};
use interfaces::nav_msgs::msg::Odometry;
use interfaces::nav2_msgs::action::{NavigateToPose_Goal, NavigateToPose_Result};
use interfaces::std_msgs::msg::Header;
use mobile_base::Pose2;
use node_runtime::harness::{Harness, TopicMessage};

const START: i64 = 1_000_000_000_000;
const ODOM_PERIOD: i64 = 20_000_000;
/// On the aisle's centre line.
const Y: f64 = -1.31;

fn goal(x: f64, frame: &str) -> NavigateToPose_Goal {
    let mut pose = PoseStamped::default();
    pose.header.frame_id = frame.into();
    pose.pose = transforms::pose_msg(&Pose2 { x, y: Y, yaw: 0.0 }.to_isometry());
    NavigateToPose_Goal {
        pose,
        ..Default::default()
    }
}

fn odom(p: &Pose2) -> Odometry {
    let mut o = Odometry {
        header: Header {
            frame_id: "odom".into(),
            ..Default::default()
        },
        child_frame_id: "base_footprint".into(),
        ..Default::default()
    };
    o.pose.pose = transforms::pose_msg(&p.to_isometry());
    o
}

/// The driver and a base at `x` on the centre line.
struct Rig {
    h: Harness<BaseDriverNode>,
    pose: Pose2,
    now: i64,
    /// The base does not move (an obstacle, wheels slipping).
    blocked: bool,
    /// No `/odom` reaches the driver.
    silent: bool,
    outputs: Vec<TopicMessage>,
    speeds: Vec<f64>,
}

impl Rig {
    fn new(params: Params) -> Rig {
        Rig {
            h: Harness::new(BaseDriverNode::new(params).unwrap(), START),
            pose: Pose2 {
                x: 0.0,
                y: Y,
                yaw: 0.0,
            },
            now: START,
            blocked: false,
            silent: false,
            outputs: Vec::new(),
            speeds: Vec::new(),
        }
    }

    /// `seconds` of closed loop: odom in, the driver's ticks, the base following /cmd_vel.
    fn run(&mut self, seconds: f64) {
        let end = self.now + (seconds * 1e9) as i64;
        let mut twist = Twist::default();
        while self.now < end {
            if !self.silent {
                self.h.feed_message("/odom", self.now, &odom(&self.pose));
            }
            self.now += ODOM_PERIOD;
            self.h.advance_to(self.now);
            for m in self.h.take_outputs() {
                if m.topic == "/cmd_vel" {
                    twist = interfaces::cdr::from_bytes(&m.cdr).unwrap();
                    self.speeds.push(twist.linear.x);
                }
                self.outputs.push(m);
            }
            if !self.blocked {
                self.pose.x += twist.linear.x * ODOM_PERIOD as f64 * 1e-9;
            }
        }
    }

    fn send(&mut self, id: u8, goal: NavigateToPose_Goal) {
        self.h
            .feed_goal::<interfaces::nav2_msgs::action::NavigateToPose>(
                ACTION, self.now, [id; 16], goal,
            );
        self.outputs.extend(self.h.take_outputs());
    }

    /// The goal's end: (status topic suffix, result).
    fn ended(&self, id: u8) -> Option<(String, NavigateToPose_Result)> {
        self.outputs.iter().find_map(|m| {
            let kind = m.topic.strip_prefix(&format!("{ACTION}/"))?;
            if !["succeeded", "aborted", "canceled"].contains(&kind) {
                return None;
            }
            let r: NavigateToPose_Result = interfaces::cdr::from_bytes(&m.cdr).ok()?;
            // Results do not carry the goal id: ends are told apart by order in the tests.
            let _ = id;
            Some((kind.to_owned(), r))
        })
    }

    fn last_speed(&self) -> f64 {
        *self.speeds.last().unwrap_or(&0.0)
    }
}

#[test]
fn a_goal_is_reached_within_the_tolerance_and_the_speed_limit() {
    let mut rig = Rig::new(Params::default());
    rig.send(1, goal(1.0, "odom"));
    rig.run(8.0);
    let (kind, r) = rig.ended(1).expect("the goal ended");
    assert_eq!(
        (kind.as_str(), r.error_code),
        ("succeeded", codes::NONE),
        "{r:?}"
    );
    assert!(
        (rig.pose.x - 1.0).abs() <= 0.01,
        "stopped at {}",
        rig.pose.x
    );
    let max = Params::default().max_speed;
    assert!(rig.speeds.iter().all(|v| v.abs() <= max + 1e-9));
    assert_eq!(rig.last_speed(), 0.0, "the base is stopped");
    assert!(
        rig.outputs
            .iter()
            .any(|m| m.topic == "navigate_to_pose/feedback"),
        "feedback while driving"
    );
}

#[test]
fn a_live_max_speed_caps_the_next_steps() {
    let mut rig = Rig::new(Params::default());
    rig.send(1, goal(3.0, "odom"));
    rig.run(1.5);
    assert!(rig.last_speed() > 0.4, "cruising at {}", rig.last_speed());
    let mut p = rig.h.component().params().clone();
    p.max_speed = 0.2;
    rig.h.set_params(&p).unwrap();
    rig.speeds.clear();
    rig.run(2.0);
    // It brakes within its deceleration limit, then holds the new cap.
    let tail = &rig.speeds[rig.speeds.len() - 20..];
    assert!(tail.iter().all(|v| *v <= 0.2 + 1e-9), "{tail:?}");
}

#[test]
fn a_cancel_stops_the_base_at_once() {
    let mut rig = Rig::new(Params::default());
    rig.send(1, goal(3.0, "odom"));
    rig.run(1.0);
    assert!(rig.last_speed() > 0.1);
    rig.h.feed_cancel(ACTION, rig.now, [1; 16]);
    let out = rig.h.take_outputs();
    let stop: Twist =
        interfaces::cdr::from_bytes(&out.iter().find(|m| m.topic == "/cmd_vel").unwrap().cdr)
            .unwrap();
    assert_eq!(stop.linear.x, 0.0);
    assert!(out.iter().any(|m| m.topic == "navigate_to_pose/canceled"));
    assert!(!rig.h.component().navigating());
}

#[test]
fn silence_and_blockage_abort_with_their_codes() {
    let mut rig = Rig::new(Params::default());
    rig.send(1, goal(2.0, "odom"));
    rig.run(0.5);
    rig.silent = true;
    rig.run(1.0);
    let (kind, r) = rig.ended(1).expect("aborted");
    assert_eq!(
        (kind.as_str(), r.error_code),
        ("aborted", codes::NO_ODOMETRY),
        "{r:?}"
    );
    assert_eq!(rig.last_speed(), 0.0);

    let mut rig = Rig::new(Params::default());
    rig.blocked = true;
    rig.send(1, goal(2.0, "odom"));
    rig.run(5.0);
    let (kind, r) = rig.ended(1).expect("aborted");
    assert_eq!(
        (kind.as_str(), r.error_code),
        ("aborted", codes::BLOCKED),
        "{r:?}"
    );
}

#[test]
fn bad_goals_and_preemption_end_with_their_codes() {
    let mut rig = Rig::new(Params::default());
    rig.send(1, goal(100.0, "odom"));
    let (_, r) = rig.ended(1).expect("refused at once");
    assert_eq!(r.error_code, codes::OUTSIDE_AISLE, "{r:?}");

    let mut rig = Rig::new(Params::default());
    rig.send(1, goal(1.0, "map"));
    let (_, r) = rig.ended(1).expect("refused at once");
    assert_eq!(r.error_code, codes::BAD_FRAME, "{r:?}");

    let mut rig = Rig::new(Params::default());
    rig.send(1, goal(2.0, "odom"));
    rig.run(0.5);
    rig.send(2, goal(0.5, "odom"));
    let (kind, r) = rig.ended(1).expect("the first goal ended");
    assert_eq!((kind.as_str(), r.error_code), ("aborted", codes::PREEMPTED));
    rig.outputs.clear();
    rig.run(6.0);
    let (kind, _) = rig.ended(2).expect("the second goal ended");
    assert_eq!(kind, "succeeded");
    assert!((rig.pose.x - 0.5).abs() <= 0.01, "{}", rig.pose.x);
}

#[test]
fn shutdown_stops_the_base_and_ends_the_goal() {
    let mut rig = Rig::new(Params::default());
    rig.send(1, goal(3.0, "odom"));
    rig.run(1.0);
    rig.h.shutdown();
    let out = rig.h.take_outputs();
    let stop: Twist =
        interfaces::cdr::from_bytes(&out.iter().find(|m| m.topic == "/cmd_vel").unwrap().cdr)
            .unwrap();
    assert_eq!(stop.linear.x, 0.0);
    let end = out
        .iter()
        .find(|m| m.topic == "navigate_to_pose/aborted")
        .expect("aborted");
    let r: NavigateToPose_Result = interfaces::cdr::from_bytes(&end.cdr).unwrap();
    assert_eq!(r.error_code, codes::SHUTDOWN);
}

#[test]
fn the_same_run_twice_is_the_same_to_the_byte() {
    let run = || {
        let mut rig = Rig::new(Params::default());
        rig.send(1, goal(1.0, "odom"));
        rig.run(5.0);
        rig.outputs
    };
    assert_eq!(run(), run());
}

/// The other live parameters, each set on a running driver and seen in its next steps.
#[test]
fn every_live_parameter_changes_the_next_steps() {
    let set = |rig: &mut Rig, change: &dyn Fn(&mut Params)| {
        let mut p = rig.h.component().params().clone();
        change(&mut p);
        rig.h.set_params(&p).unwrap();
    };
    // tolerance: a 10 cm tolerance ends the goal ~10 cm short of it.
    let mut rig = Rig::new(Params::default());
    set(&mut rig, &|p| p.tolerance = 0.10);
    rig.send(1, goal(1.0, "odom"));
    rig.run(8.0);
    assert_eq!(rig.ended(1).unwrap().0, "succeeded");
    assert!(rig.pose.x < 0.95, "stopped at {}", rig.pose.x);

    // stall_timeout: a blocked base is given up after 1 s instead of 3 s.
    let mut rig = Rig::new(Params::default());
    rig.blocked = true;
    set(&mut rig, &|p| p.stall_timeout = 1.0);
    rig.send(1, goal(2.0, "odom"));
    rig.run(1.6);
    let (_, r) = rig.ended(1).expect("aborted within 1.6 s");
    assert_eq!(r.error_code, codes::BLOCKED);

    // odom_timeout: silence of 0.3 s is tolerated with a 1 s timeout.
    let mut rig = Rig::new(Params::default());
    set(&mut rig, &|p| p.odom_timeout = 1.0);
    rig.send(1, goal(2.0, "odom"));
    rig.run(0.5);
    rig.silent = true;
    rig.run(0.6);
    assert!(rig.ended(1).is_none(), "aborted after 0.6 s of silence");
    rig.run(0.6);
    assert_eq!(rig.ended(1).unwrap().1.error_code, codes::NO_ODOMETRY);

    // aisle: a goal outside the new aisle is refused.
    let mut rig = Rig::new(Params::default());
    set(&mut rig, &|p| p.aisle = vec![-1.0, -1.7, 1.0, -0.9]);
    rig.send(1, goal(2.0, "odom"));
    assert_eq!(rig.ended(1).unwrap().1.error_code, codes::OUTSIDE_AISLE);

    // max_acceleration: the driver brakes for it, v = sqrt(2 a 0.9 d): 0.5 m before the goal
    // at most 0.42 m/s with 0.2 m/s², 0.67 with the default 0.5.
    let speed_half_a_metre_out = |a: Option<f64>| {
        let mut rig = Rig::new(Params::default());
        if let Some(a) = a {
            set(&mut rig, &move |p| p.max_acceleration = a);
        }
        rig.send(1, goal(3.0, "odom"));
        while rig.pose.x < 2.5 {
            rig.run(0.02);
            assert!(rig.now < START + 30_000_000_000, "never got there");
        }
        rig.last_speed()
    };
    let (gentle, default) = (
        speed_half_a_metre_out(Some(0.2)),
        speed_half_a_metre_out(None),
    );
    assert!(gentle <= 0.43 && default > 0.6, "{gentle} vs {default} m/s");
}
