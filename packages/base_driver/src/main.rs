//! `base_driver`: the base's straight moves along the aisle as Nav2's
//! `nav2_msgs/action/NavigateToPose` on `navigate_to_pose`, driven on `/odom` with `/cmd_vel`
//! (what a real Thorvald running Nav2 accepts as is; here it stands in for Nav2 over the sim's
//! base). Goal tolerance, cancel (the base stops at once), a newer goal preempts the running
//! one, and a clear abort when the goal leaves the aisle, the base is blocked or `/odom` goes
//! silent. The result's `error_code` is one of [`codes`] (Jazzy defines only NONE = 0).

use std::time::Duration;

use anyhow::Context as _;
use base_driver::{Aisle, NavConfig, NavEnd, Navigation};
use interfaces::geometry_msgs::msg::{PoseStamped, Twist, TwistStamped, Vector3};
use interfaces::nav_msgs::msg::Odometry;
use interfaces::nav2_msgs::action::{
    NavigateToPose, NavigateToPose_Feedback, NavigateToPose_Result,
};
use interfaces::std_msgs::msg::Header;
use mobile_base::{BaseLimits, Pose2, Twist2};
use node_runtime::clock::{from_nanos, to_nanos};
use node_runtime::{ActionEvent, ActionServer, GoalId, Node, NodeParams, Publisher, QosClass};
use serde::{Deserialize, Serialize};

/// `NavigateToPose_Result::error_code` values of this driver.
pub mod codes {
    pub const NONE: u16 = 0;
    pub const OUTSIDE_AISLE: u16 = 9001;
    pub const BLOCKED: u16 = 9002;
    pub const NO_ODOMETRY: u16 = 9003;
    pub const BAD_FRAME: u16 = 9004;
    pub const PREEMPTED: u16 = 9005;
    pub const SHUTDOWN: u16 = 9006;
}

#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
struct Params {
    /// The aisle in `odom`: [x_min, y_min, x_max, y_max] (the sim's world: the row runs along
    /// x, the aisle's centre line is y = -1.31).
    aisle: Vec<f64>,
    tolerance: f64,
    stall_timeout: f64,
    odom_timeout: f64,
    max_speed: f64,
    max_acceleration: f64,
    rate_hz: f64,
    cmd_vel_stamped: bool,
}

impl Default for Params {
    fn default() -> Self {
        Params {
            aisle: vec![-50.0, -1.7, 50.0, -0.9],
            tolerance: 0.01,
            stall_timeout: 3.0,
            odom_timeout: 0.5,
            max_speed: BaseLimits::default().max_speed,
            max_acceleration: BaseLimits::default().max_acceleration,
            rate_hz: 30.0,
            cmd_vel_stamped: false,
        }
    }
}

impl Params {
    fn config(&self) -> NavConfig {
        NavConfig {
            aisle: Aisle {
                x: [self.aisle[0], self.aisle[2]],
                y: [self.aisle[1], self.aisle[3]],
            },
            tolerance: self.tolerance,
            stall_timeout: self.stall_timeout,
            odom_timeout: self.odom_timeout,
            limits: BaseLimits {
                max_speed: self.max_speed,
                max_acceleration: self.max_acceleration,
                ..BaseLimits::default()
            },
        }
    }
}

impl NodeParams for Params {
    fn validate(&self) -> Result<(), String> {
        if self.aisle.len() != 4 || self.aisle[0] >= self.aisle[2] || self.aisle[1] >= self.aisle[3]
        {
            return Err(format!(
                "aisle needs [x_min, y_min, x_max, y_max] with min < max, got {:?}",
                self.aisle
            ));
        }
        for (name, v) in [
            ("tolerance", self.tolerance),
            ("stall_timeout", self.stall_timeout),
            ("odom_timeout", self.odom_timeout),
            ("rate_hz", self.rate_hz),
        ] {
            if !(v.is_finite() && v > 0.0) {
                return Err(format!("{name} must be a finite number > 0, got {v}"));
            }
        }
        self.config().limits.validate()
    }

    fn descriptions() -> &'static [(&'static str, &'static str)] {
        &[
            (
                "aisle",
                "where goals may lie, odom: [x_min, y_min, x_max, y_max]",
            ),
            ("tolerance", "goal tolerance, m"),
            ("stall_timeout", "abort when no progress for this long, s"),
        ]
    }

    fn read_only() -> &'static [&'static str] {
        &["cmd_vel_stamped", "rate_hz"]
    }
}

enum CmdVel {
    Plain(Publisher<Twist>),
    Stamped(Publisher<TwistStamped>),
}

impl CmdVel {
    fn send(&self, t: Twist2, stamp: &interfaces::builtin_interfaces::msg::Time) {
        let twist = Twist {
            linear: Vector3 {
                x: t.forward,
                y: t.left,
                z: 0.0,
            },
            angular: Vector3 {
                x: 0.0,
                y: 0.0,
                z: t.turn,
            },
        };
        let sent = match self {
            CmdVel::Plain(p) => p.publish(twist).map_err(|e| format!("{e:?}")),
            CmdVel::Stamped(p) => p
                .publish(TwistStamped {
                    header: Header {
                        stamp: stamp.clone(),
                        frame_id: "base_footprint".into(),
                    },
                    twist,
                })
                .map_err(|e| format!("{e:?}")),
        };
        if let Err(e) = sent {
            tracing::warn!("/cmd_vel: {e}");
        }
    }
}

fn pose2(o: &Odometry) -> Pose2 {
    Pose2::from_isometry(&transforms::pose_isometry(&o.pose.pose))
}

fn pose_stamped(at: &Pose2, stamp: &interfaces::builtin_interfaces::msg::Time) -> PoseStamped {
    PoseStamped {
        header: Header {
            stamp: stamp.clone(),
            frame_id: "odom".into(),
        },
        pose: transforms::pose_msg(&at.to_isometry()),
    }
}

fn secs(t: &interfaces::builtin_interfaces::msg::Time) -> f64 {
    to_nanos(t) as f64 * 1e-9
}

fn end(server: &mut ActionServer<NavigateToPose>, id: &GoalId, code: u16, message: String) {
    let result = NavigateToPose_Result {
        error_code: code,
        error_msg: message.clone(),
    };
    let sent = if code == codes::NONE {
        tracing::info!("navigation succeeded");
        server.succeed(id, result)
    } else {
        tracing::warn!("navigation aborted: {message}");
        server.abort(id, result)
    };
    if let Err(e) = sent {
        tracing::warn!("navigate_to_pose result: {e:?}");
    }
}

fn main() -> anyhow::Result<()> {
    let mut node = Node::<Params>::init("base_driver").context("starting the base driver")?;
    let params = node.params().get();
    let mut server = node.action_server::<NavigateToPose>("navigate_to_pose")?;
    let odom = node.subscription::<Odometry>("/odom", QosClass::Reliable)?;
    let cmd_vel = if params.cmd_vel_stamped {
        CmdVel::Stamped(node.publisher("/cmd_vel", QosClass::Reliable)?)
    } else {
        CmdVel::Plain(node.publisher("/cmd_vel", QosClass::Reliable)?)
    };
    // The pose and when it arrived (wall clock: /odom's stamps may be sim time while this node
    // runs on the wall clock, or the other way round).
    let mut latest: Option<(Pose2, std::time::Instant)> = None;
    let mut active: Option<(GoalId, Navigation)> = None;
    let period = Duration::from_secs_f64(1.0 / params.rate_hz);
    let mut last = std::time::Instant::now();
    tracing::info!("base driver up: navigate_to_pose on /odom and /cmd_vel");
    while node.ok() {
        let stamp = node.now();
        let now = secs(&stamp);
        let config = node.params().get().config();
        loop {
            match odom.take() {
                Ok(Some((o, _))) => latest = Some((pose2(&o), std::time::Instant::now())),
                Ok(None) => break,
                Err(e) => tracing::warn!("undecodable /odom: {e:?}"),
            }
        }
        for event in server.poll(stamp.clone()) {
            match event {
                ActionEvent::Goal { id, goal } => {
                    if let Err(e) = server.accept(&id, stamp.clone()) {
                        tracing::warn!("accepting a navigation goal: {e:?}");
                        continue;
                    }
                    if let Some((old, _)) = active.take() {
                        end(
                            &mut server,
                            &old,
                            codes::PREEMPTED,
                            "preempted by a newer goal".into(),
                        );
                    }
                    let frame = goal.pose.header.frame_id.as_str();
                    if !(frame.is_empty() || frame == "odom") {
                        end(
                            &mut server,
                            &id,
                            codes::BAD_FRAME,
                            format!("goal frame '{frame}': this driver takes odom goals"),
                        );
                        continue;
                    }
                    let p = &goal.pose.pose.position;
                    match Navigation::start([p.x, p.y], &config, now) {
                        Ok(nav) => {
                            tracing::info!("navigating to ({:.3}, {:.3})", p.x, p.y);
                            active = Some((id, nav));
                        }
                        Err(reason) => end(&mut server, &id, codes::OUTSIDE_AISLE, reason),
                    }
                }
                ActionEvent::Cancel { id } => {
                    if active.as_ref().is_some_and(|(a, _)| *a == id) {
                        active = None;
                        cmd_vel.send(Twist2::default(), &stamp);
                        let _ = server.canceled(&id, NavigateToPose_Result::default());
                        tracing::info!("navigation cancelled: base stopped");
                    }
                }
            }
        }
        if let Some((id, nav)) = active.as_mut() {
            let (at, age) = match latest {
                Some((pose, t)) => (pose, t.elapsed().as_secs_f64()),
                None => (Pose2::default(), f64::INFINITY),
            };
            match nav.step(&at, age, &config, now) {
                Ok(twist) => {
                    cmd_vel.send(twist, &stamp);
                    let remaining = nav.distance(&at);
                    let feedback = NavigateToPose_Feedback {
                        current_pose: pose_stamped(&at, &stamp),
                        navigation_time: duration(nav.elapsed(now)),
                        estimated_time_remaining: duration(config.limits.travel_time(remaining)),
                        number_of_recoveries: 0,
                        distance_remaining: remaining as f32,
                    };
                    let _ = server.publish_feedback(id, feedback);
                }
                Err(outcome) => {
                    cmd_vel.send(Twist2::default(), &stamp);
                    let id = *id;
                    active = None;
                    match outcome {
                        NavEnd::Arrived => end(&mut server, &id, codes::NONE, String::new()),
                        NavEnd::Aborted(reason) => {
                            let code = if reason.contains("/odom") {
                                codes::NO_ODOMETRY
                            } else {
                                codes::BLOCKED
                            };
                            end(&mut server, &id, code, reason)
                        }
                    }
                }
            }
        }
        server.expire(100);
        node_runtime::rate_sleep(&mut last, period);
    }
    // Shutting down: stop the base and end the running goal.
    cmd_vel.send(Twist2::default(), &node.now());
    if let Some((id, _)) = active {
        end(
            &mut server,
            &id,
            codes::SHUTDOWN,
            "the base driver is shutting down".into(),
        );
    }
    Ok(())
}

fn duration(seconds: f64) -> interfaces::builtin_interfaces::msg::Duration {
    let t = from_nanos((seconds.max(0.0) * 1e9) as i64);
    interfaces::builtin_interfaces::msg::Duration {
        sec: t.sec,
        nanosec: t.nanosec,
    }
}
