//! The base driver's logic as a [`Component`]: `/odom` and `navigate_to_pose` goals in,
//! `/cmd_vel` and the action's answers out, one control step per tick. `main.rs` only wires it
//! to DDS; tests run it in-process on a mock clock with a simulated base in the loop.

use std::time::Duration;

use interfaces::action_msgs::msg::GoalStatus;
use interfaces::geometry_msgs::msg::{PoseStamped, Twist, TwistStamped, Vector3};
use interfaces::nav_msgs::msg::Odometry;
use interfaces::nav2_msgs::action::{
    NavigateToPose, NavigateToPose_Feedback, NavigateToPose_Goal, NavigateToPose_Result,
};
use interfaces::std_msgs::msg::Header;
use mobile_base::{BaseLimits, Pose2, Twist2};
use node_runtime::clock::from_nanos;
use node_runtime::component::ActionPort;
use node_runtime::{ActionEvent, Component, Context, GoalId, NodeParams, Output, Ports, QosClass};
use serde::{Deserialize, Serialize};

use crate::{Aisle, NavConfig, NavEnd, Navigation};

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

/// The action's name (relative: under the node's namespace).
pub const ACTION: &str = "navigate_to_pose";

#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Params {
    /// The aisle in `odom`: [x_min, y_min, x_max, y_max] (the sim's world: the row runs along
    /// x, the aisle's centre line is y = -1.31).
    pub aisle: Vec<f64>,
    pub tolerance: f64,
    pub stall_timeout: f64,
    pub odom_timeout: f64,
    pub max_speed: f64,
    pub max_acceleration: f64,
    pub rate_hz: f64,
    pub cmd_vel_stamped: bool,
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
    pub fn config(&self) -> NavConfig {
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

/// One input.
pub enum Input {
    Odom(Box<Odometry>),
    Navigate(ActionEvent<NavigateToPose_Goal>),
}

enum CmdVel {
    Plain(Output<Twist>),
    Stamped(Output<TwistStamped>),
}

pub struct BaseDriverNode {
    params: Params,
    config: NavConfig,
    ports: Ports<Input>,
    cmd_vel: CmdVel,
    navigate: ActionPort<NavigateToPose>,
    /// The pose and when it arrived, on the node's clock (ns).
    latest: Option<(Pose2, i64)>,
    active: Option<(GoalId, Navigation)>,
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

fn duration(seconds: f64) -> interfaces::builtin_interfaces::msg::Duration {
    let t = from_nanos(node_runtime::clock::seconds_to_nanos(seconds));
    interfaces::builtin_interfaces::msg::Duration {
        sec: t.sec,
        nanosec: t.nanosec,
    }
}

fn secs(ctx: &Context<'_>) -> f64 {
    ctx.now_ns() as f64 * 1e-9
}

impl BaseDriverNode {
    pub fn new(params: Params) -> Result<Self, String> {
        params.validate()?;
        let mut ports = Ports::default();
        ports.input("/odom", QosClass::Reliable, |o| Input::Odom(Box::new(o)));
        let navigate = ports.action_server::<NavigateToPose>(ACTION, Input::Navigate);
        let cmd_vel = if params.cmd_vel_stamped {
            CmdVel::Stamped(ports.output("/cmd_vel", QosClass::Reliable))
        } else {
            CmdVel::Plain(ports.output("/cmd_vel", QosClass::Reliable))
        };
        Ok(BaseDriverNode {
            config: params.config(),
            params,
            ports,
            cmd_vel,
            navigate,
            latest: None,
            active: None,
        })
    }

    pub fn params(&self) -> &Params {
        &self.params
    }

    /// Whether a goal is being driven to.
    pub fn navigating(&self) -> bool {
        self.active.is_some()
    }

    fn send(&self, t: Twist2, ctx: &mut Context<'_>) {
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
        match self.cmd_vel {
            CmdVel::Plain(out) => ctx.publish(out, twist),
            CmdVel::Stamped(out) => ctx.publish(
                out,
                TwistStamped {
                    header: Header {
                        stamp: ctx.now(),
                        frame_id: "base_footprint".into(),
                    },
                    twist,
                },
            ),
        }
    }

    fn end(&self, id: GoalId, code: u16, message: String, ctx: &mut Context<'_>) {
        let status = if code == codes::NONE {
            tracing::info!("navigation succeeded");
            GoalStatus::STATUS_SUCCEEDED
        } else {
            tracing::warn!("navigation aborted: {message}");
            GoalStatus::STATUS_ABORTED
        };
        let result = NavigateToPose_Result {
            error_code: code,
            error_msg: message,
        };
        ctx.end(self.navigate, id, status, result);
    }

    fn on_goal(&mut self, id: GoalId, goal: NavigateToPose_Goal, ctx: &mut Context<'_>) {
        ctx.accept(self.navigate, id);
        if let Some((old, _)) = self.active.take() {
            self.end(
                old,
                codes::PREEMPTED,
                "preempted by a newer goal".into(),
                ctx,
            );
        }
        let frame = goal.pose.header.frame_id.as_str();
        if !(frame.is_empty() || frame == "odom") {
            let why = format!("goal frame '{frame}': this driver takes odom goals");
            return self.end(id, codes::BAD_FRAME, why, ctx);
        }
        let p = &goal.pose.pose.position;
        match Navigation::start([p.x, p.y], &self.config, secs(ctx)) {
            Ok(nav) => {
                tracing::info!("navigating to ({:.3}, {:.3})", p.x, p.y);
                self.active = Some((id, nav));
            }
            Err(reason) => self.end(id, codes::OUTSIDE_AISLE, reason, ctx),
        }
    }
}

impl Component for BaseDriverNode {
    type Params = Params;
    type Input = Input;

    fn ports(&self) -> &Ports<Input> {
        &self.ports
    }

    fn on_input(&mut self, input: Input, ctx: &mut Context<'_>) {
        match input {
            Input::Odom(o) => self.latest = Some((pose2(&o), ctx.now_ns())),
            Input::Navigate(ActionEvent::Goal { id, goal }) => self.on_goal(id, goal, ctx),
            Input::Navigate(ActionEvent::Cancel { id }) => {
                if self.active.as_ref().is_some_and(|(a, _)| *a == id) {
                    self.active = None;
                    self.send(Twist2::default(), ctx);
                    let result = NavigateToPose_Result::default();
                    ctx.end(self.navigate, id, GoalStatus::STATUS_CANCELED, result);
                    tracing::info!("navigation cancelled: base stopped");
                }
            }
        }
    }

    fn tick_period(&self) -> Option<Duration> {
        Some(Duration::from_secs_f64(1.0 / self.params.rate_hz))
    }

    /// One control step towards the goal.
    fn on_tick(&mut self, ctx: &mut Context<'_>) {
        let now = secs(ctx);
        let (at, age) = match self.latest {
            Some((pose, t)) => (pose, (ctx.now_ns() - t) as f64 * 1e-9),
            None => (Pose2::default(), f64::INFINITY),
        };
        let Some((id, nav)) = self.active.as_mut() else {
            return;
        };
        let id = *id;
        match nav.step(&at, age, &self.config, now) {
            Ok(twist) => {
                let remaining = nav.distance(&at);
                let feedback = NavigateToPose_Feedback {
                    current_pose: pose_stamped(&at, &ctx.now()),
                    navigation_time: duration(nav.elapsed(now)),
                    estimated_time_remaining: duration(self.config.limits.travel_time(remaining)),
                    number_of_recoveries: 0,
                    distance_remaining: remaining as f32,
                };
                self.send(twist, ctx);
                ctx.feedback(self.navigate, id, feedback);
            }
            Err(outcome) => {
                self.active = None;
                self.send(Twist2::default(), ctx);
                match outcome {
                    NavEnd::Arrived => self.end(id, codes::NONE, String::new(), ctx),
                    NavEnd::Aborted(reason) => {
                        let code = if reason.contains("/odom") {
                            codes::NO_ODOMETRY
                        } else {
                            codes::BLOCKED
                        };
                        self.end(id, code, reason, ctx)
                    }
                }
            }
        }
    }

    /// The limits, tolerance, timeouts and aisle apply from the next control step.
    fn on_params(&mut self, params: &Params) -> Result<(), String> {
        self.config = params.config();
        self.params = params.clone();
        Ok(())
    }

    /// Stop the base and end the running goal.
    fn on_shutdown(&mut self, ctx: &mut Context<'_>) {
        self.send(Twist2::default(), ctx);
        if let Some((id, _)) = self.active.take() {
            let why = "the base driver is shutting down".to_string();
            self.end(id, codes::SHUTDOWN, why, ctx);
        }
    }
}
