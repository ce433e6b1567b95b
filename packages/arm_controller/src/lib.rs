//! The arm's controller interface as ros2_control's joint trajectory controller (JTC) offers
//! it, shared by `sim_node` and `arm_driver` so both answer the same way:
//!
//! - [`TrajectoryServer`]: `control_msgs/action/FollowJointTrajectory` (validation, limits,
//!   interpolation, tolerances, cancel, preemption: the pure [`trajectory`] crate) on an
//!   [`node_runtime::ActionServer`], plus JTC's streamed `trajectory_msgs/JointTrajectory`
//!   command topic with its `cmd_timeout` watchdog;
//! - [`messages`]: `/joint_states`, `/tf` and `/tf_static` for the arm from the URDF.
//!
//! The node owns the loop and the clock: each tick it calls [`TrajectoryServer::poll`],
//! commands [`TrajectoryServer::setpoint`], then reports the measured state with
//! [`TrajectoryServer::update`]. [`TrajectoryCore`] is the same without the action server:
//! it answers goals through [`GoalReplies`], so a component can give them to its context.

pub mod messages;

use interfaces::builtin_interfaces::msg::Time;
use interfaces::control_msgs::action::{
    FollowJointTrajectory, FollowJointTrajectory_Feedback, FollowJointTrajectory_Goal,
    FollowJointTrajectory_Result,
};
use interfaces::trajectory_msgs::msg::JointTrajectory;
use node_runtime::{ActionEvent, ActionServer, GoalId, Node, NodeParams};
use robot_description::RobotDescription;
use trajectory::{Controller, ControllerConfig, Execution, JointLimits, State, Status};

/// Default action name (JTC's, under the controller `arm_controller`).
pub const ACTION_NAME: &str = "/arm_controller/follow_joint_trajectory";
/// Default streamed command topic (JTC's `~/joint_trajectory`).
pub const COMMAND_TOPIC: &str = "/arm_controller/joint_trajectory";

#[derive(Debug, thiserror::Error)]
pub enum Error {
    #[error("trajectory controller: {0}")]
    Trajectory(#[from] trajectory::Error),
    #[error("ROS: {0}")]
    Runtime(#[from] node_runtime::RuntimeError),
}

/// JTC's constraints as node parameters give them.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Tolerances {
    /// `constraints.<joint>.trajectory`, rad (0 = unchecked).
    pub path: f64,
    /// `constraints.<joint>.goal`, rad.
    pub goal: f64,
    /// `constraints.goal_time`, s.
    pub goal_time: f64,
}

/// A JTC-like controller for the five arm joints of `description`, with their URDF limits.
pub fn arm_controller(
    description: &RobotDescription,
    tolerances: Tolerances,
) -> Result<Controller, Error> {
    let joints = description.arm_joints();
    let config = ControllerConfig::new(
        joints.iter().map(|j| j.name.clone()).collect(),
        joints
            .iter()
            .map(|j| JointLimits::new(j.lower, j.upper, j.velocity))
            .collect(),
    )
    .with_all_joint_constraints(tolerances.path, tolerances.goal)
    .with_goal_time(tolerances.goal_time);
    Ok(Controller::new(config)?)
}

/// What commands the arm now.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Source {
    /// Holding (start-up, after a goal ended, after a cancel or the watchdog).
    Hold,
    /// An action goal.
    Goal(GoalId),
    /// The streamed command topic.
    Stream,
}

/// Where a [`TrajectoryCore`] sends its answers about goals: the action server itself
/// ([`TrajectoryServer`]), or a component's context.
pub trait GoalReplies {
    fn accept(&mut self, id: &GoalId, stamp: &Time) -> Result<(), Error>;
    fn reject(&mut self, id: &GoalId, stamp: &Time) -> Result<(), Error>;
    fn feedback(&mut self, id: &GoalId, feedback: FollowJointTrajectory_Feedback);
    fn succeed(&mut self, id: &GoalId, result: FollowJointTrajectory_Result);
    fn abort(&mut self, id: &GoalId, result: FollowJointTrajectory_Result);
    fn canceled(&mut self, id: &GoalId, result: FollowJointTrajectory_Result);
}

/// A [`TrajectoryCore`]'s goal answers through a component's context, on its
/// FollowJointTrajectory action port (arm_driver's and sim_node's components).
pub struct ContextReplies<'c, 'a> {
    pub ctx: &'c mut node_runtime::Context<'a>,
    pub port: node_runtime::component::ActionPort<FollowJointTrajectory>,
}

impl GoalReplies for ContextReplies<'_, '_> {
    fn accept(&mut self, id: &GoalId, _stamp: &Time) -> Result<(), Error> {
        self.ctx.accept(self.port, *id);
        Ok(())
    }
    fn reject(&mut self, id: &GoalId, _stamp: &Time) -> Result<(), Error> {
        self.ctx.reject(self.port, *id);
        Ok(())
    }
    fn feedback(&mut self, id: &GoalId, feedback: FollowJointTrajectory_Feedback) {
        self.ctx.feedback(self.port, *id, feedback);
    }
    fn succeed(&mut self, id: &GoalId, result: FollowJointTrajectory_Result) {
        let status = interfaces::action_msgs::msg::GoalStatus::STATUS_SUCCEEDED;
        self.ctx.end(self.port, *id, status, result);
    }
    fn abort(&mut self, id: &GoalId, result: FollowJointTrajectory_Result) {
        let status = interfaces::action_msgs::msg::GoalStatus::STATUS_ABORTED;
        self.ctx.end(self.port, *id, status, result);
    }
    fn canceled(&mut self, id: &GoalId, result: FollowJointTrajectory_Result) {
        let status = interfaces::action_msgs::msg::GoalStatus::STATUS_CANCELED;
        self.ctx.end(self.port, *id, status, result);
    }
}

/// A point-to-point move of the arm from `from` to `to`, the slowest joint at `speed_fraction`
/// of its URDF velocity limit: the FollowJointTrajectory goal and its duration (s). The servo's
/// and the row inspector's arm moves.
pub fn move_goal(
    description: &RobotDescription,
    from: &robot_description::ArmJoints,
    to: &robot_description::ArmJoints,
    speed_fraction: f64,
) -> (FollowJointTrajectory_Goal, f64) {
    let limits = description.arm_velocity_limits();
    let duration = trajectory::move_duration(from, to, &limits, speed_fraction);
    let goal = trajectory::point_to_point_goal(&robot_description::ARM_JOINTS, to, duration);
    (goal, duration)
}

/// What an event of a move's goal says of the move: arrived (`Some(Ok)`), failed with why
/// (`Some(Err)`), or still going (`None`: accepted, feedback, a cancel's answer).
pub fn move_outcome(
    event: node_runtime::component::ClientEvent<FollowJointTrajectory>,
) -> Option<Result<(), String>> {
    use interfaces::action_msgs::msg::GoalStatus;
    use node_runtime::component::ClientEvent;
    match event {
        ClientEvent::Done { status, .. } if status == GoalStatus::STATUS_SUCCEEDED => Some(Ok(())),
        ClientEvent::Done { status, result } => Some(Err(format!(
            "arm trajectory ended with status {status}: {}",
            result.error_string
        ))),
        ClientEvent::Rejected => Some(Err("the arm controller refused the move".into())),
        ClientEvent::TimedOut => Some(Err("no answer from the arm controller".into())),
        _ => None,
    }
}

/// Answers that cannot be sent are logged by the server and the goal's client times out:
/// the controller goes on either way (only accept and reject stop a goal from starting).
impl GoalReplies for ActionServer<FollowJointTrajectory> {
    fn accept(&mut self, id: &GoalId, stamp: &Time) -> Result<(), Error> {
        Ok(ActionServer::accept(self, id, stamp.clone())?)
    }
    fn reject(&mut self, id: &GoalId, stamp: &Time) -> Result<(), Error> {
        Ok(ActionServer::reject(self, id, stamp.clone())?)
    }
    fn feedback(&mut self, id: &GoalId, feedback: FollowJointTrajectory_Feedback) {
        let _ = self.publish_feedback(id, feedback);
    }
    fn succeed(&mut self, id: &GoalId, result: FollowJointTrajectory_Result) {
        let _ = ActionServer::succeed(self, id, result);
    }
    fn abort(&mut self, id: &GoalId, result: FollowJointTrajectory_Result) {
        let _ = ActionServer::abort(self, id, result);
    }
    fn canceled(&mut self, id: &GoalId, result: FollowJointTrajectory_Result) {
        let _ = ActionServer::canceled(self, id, result);
    }
}

/// The FollowJointTrajectory server and command-topic handler of one arm.
pub struct TrajectoryServer {
    server: ActionServer<FollowJointTrajectory>,
    core: TrajectoryCore,
}

/// A [`TrajectoryServer`] without its action server: goals come in as events, answers go out
/// through a [`GoalReplies`].
pub struct TrajectoryCore {
    controller: Controller,
    execution: Execution,
    source: Source,
    /// Clock time of the last streamed command.
    last_command: Option<f64>,
    /// Streamed commands older than this stop the arm (JTC `cmd_timeout`; 0 = never).
    command_timeout: f64,
    feedback_period: f64,
    last_feedback: f64,
    /// How many streamed commands were refused, and how often the watchdog fired.
    pub refused_commands: u64,
    pub watchdog_stops: u64,
}

impl TrajectoryServer {
    /// Serve `name` on `node`, holding `positions` (controller joint order).
    pub fn new<P: NodeParams>(
        node: &mut Node<P>,
        name: &str,
        controller: Controller,
        positions: &[f64],
    ) -> Result<Self, Error> {
        let server = node.action_server::<FollowJointTrajectory>(name)?;
        Ok(TrajectoryServer {
            server,
            core: TrajectoryCore::new(controller, positions)?,
        })
    }

    /// Streamed commands stop the arm when none came for `seconds` (0 = never).
    pub fn with_command_timeout(mut self, seconds: f64) -> Self {
        self.core.set_command_timeout(seconds);
        self
    }

    pub fn set_command_timeout(&mut self, seconds: f64) {
        self.core.set_command_timeout(seconds);
    }

    /// Feedback at most this often (s).
    pub fn with_feedback_period(mut self, seconds: f64) -> Self {
        self.core.feedback_period = seconds.max(0.0);
        self
    }

    pub fn controller(&self) -> &Controller {
        self.core.controller()
    }

    /// New limits or tolerances; the running trajectory goes on under the old ones.
    pub fn set_controller(&mut self, controller: Controller) {
        self.core.set_controller(controller);
    }

    pub fn source(&self) -> Source {
        self.core.source()
    }

    pub fn execution(&self) -> &Execution {
        self.core.execution()
    }

    pub fn core(&self) -> &TrajectoryCore {
        &self.core
    }

    /// Abort the active goal (with `reason`) or stop the stream, and hold `positions`.
    pub fn hold(&mut self, positions: &[f64], reason: &str) -> Result<(), Error> {
        self.core.hold(positions, reason, &mut self.server)
    }

    /// Serve goal and cancel requests (call once per tick). `now` is the controller clock
    /// (seconds), `stamp` the same as a ROS time.
    pub fn poll(&mut self, now: f64, stamp: Time) -> Result<(), Error> {
        for event in self.server.poll(stamp.clone()) {
            self.core.on_event(event, now, &stamp, &mut self.server)?;
        }
        self.server.expire(32);
        Ok(())
    }

    /// A streamed command (JTC's topic interface): replaces whatever runs, preempting an
    /// action goal. A refused one is logged and counted; the arm goes on as it was.
    pub fn command(&mut self, trajectory: JointTrajectory, now: f64) -> Result<(), Error> {
        self.core.command(trajectory, now, &mut self.server)
    }

    /// The state to command at `now`.
    pub fn setpoint(&self, now: f64) -> State {
        self.core.setpoint(now)
    }

    /// Report the measured state at `now`: feedback, results, and the streamed-command
    /// watchdog. Returns true when the watchdog stopped the arm on this call.
    pub fn update(
        &mut self,
        now: f64,
        positions: &[f64],
        velocities: &[f64],
    ) -> Result<bool, Error> {
        self.core
            .update(now, positions, velocities, &mut self.server)
    }

    /// Streamed commands refused, and watchdog stops, so far.
    pub fn refused_commands(&self) -> u64 {
        self.core.refused_commands
    }

    pub fn watchdog_stops(&self) -> u64 {
        self.core.watchdog_stops
    }
}

impl TrajectoryCore {
    /// Holding `positions` (controller joint order).
    pub fn new(controller: Controller, positions: &[f64]) -> Result<Self, Error> {
        let execution = controller.hold(positions)?;
        Ok(TrajectoryCore {
            controller,
            execution,
            source: Source::Hold,
            last_command: None,
            command_timeout: 0.0,
            feedback_period: 0.05,
            last_feedback: f64::NEG_INFINITY,
            refused_commands: 0,
            watchdog_stops: 0,
        })
    }

    pub fn set_command_timeout(&mut self, seconds: f64) {
        self.command_timeout = seconds.max(0.0);
    }

    pub fn controller(&self) -> &Controller {
        &self.controller
    }

    /// New limits or tolerances; the running trajectory goes on under the old ones.
    pub fn set_controller(&mut self, controller: Controller) {
        self.controller = controller;
    }

    pub fn source(&self) -> Source {
        self.source
    }

    pub fn execution(&self) -> &Execution {
        &self.execution
    }

    /// Abort the active goal (with `reason`) or stop the stream, and hold `positions`.
    pub fn hold(
        &mut self,
        positions: &[f64],
        reason: &str,
        replies: &mut dyn GoalReplies,
    ) -> Result<(), Error> {
        if let Source::Goal(id) = self.source {
            replies.abort(
                &id,
                FollowJointTrajectory_Result {
                    error_code: FollowJointTrajectory_Result::INVALID_GOAL,
                    error_string: reason.into(),
                },
            );
        }
        self.execution = self.controller.hold(positions)?;
        self.source = Source::Hold;
        Ok(())
    }

    /// A goal or a cancel request. `now` is the controller clock (seconds), `stamp` the
    /// same as a ROS time.
    pub fn on_event(
        &mut self,
        event: ActionEvent<FollowJointTrajectory_Goal>,
        now: f64,
        stamp: &Time,
        replies: &mut dyn GoalReplies,
    ) -> Result<(), Error> {
        {
            match event {
                ActionEvent::Goal { id, goal } => {
                    match self.controller.validate_goal_at(
                        &goal,
                        &self.execution.start_state(),
                        now,
                    ) {
                        Ok(plan) => {
                            for w in plan.warnings() {
                                tracing::warn!("trajectory goal: {w}");
                            }
                            replies.accept(&id, stamp)?;
                            let preempted = self.execution.replace(plan, now);
                            if let (Source::Goal(old), Some(result)) = (self.source, preempted) {
                                replies.abort(&old, result);
                            }
                            self.source = Source::Goal(id);
                        }
                        Err(rejection) => {
                            // As JTC: refused, and why is logged.
                            tracing::warn!(
                                "trajectory goal rejected ({}): {}",
                                rejection.error_code,
                                rejection.message
                            );
                            replies.reject(&id, stamp)?;
                        }
                    }
                }
                ActionEvent::Cancel { id } => {
                    if self.source == Source::Goal(id) {
                        let result = self.execution.cancel().unwrap_or_else(|| {
                            FollowJointTrajectory_Result {
                                error_string: "canceled".into(),
                                ..Default::default()
                            }
                        });
                        replies.canceled(&id, result);
                        self.source = Source::Hold;
                        tracing::info!("trajectory goal canceled: holding");
                    } else {
                        // Not executing (already ended): end it canceled all the same.
                        replies.canceled(&id, Default::default());
                    }
                }
            }
        }
        Ok(())
    }

    /// A streamed command (JTC's topic interface): replaces whatever runs, preempting an
    /// action goal. A refused one is logged and counted; the arm goes on as it was.
    pub fn command(
        &mut self,
        trajectory: JointTrajectory,
        now: f64,
        replies: &mut dyn GoalReplies,
    ) -> Result<(), Error> {
        let goal = FollowJointTrajectory_Goal {
            trajectory,
            ..Default::default()
        };
        match self
            .controller
            .validate_goal_at(&goal, &self.execution.start_state(), now)
        {
            Ok(plan) => {
                let preempted = self.execution.replace(plan, now);
                if let (Source::Goal(old), Some(result)) = (self.source, preempted) {
                    replies.abort(&old, result);
                }
                self.source = Source::Stream;
                self.last_command = Some(now);
            }
            Err(rejection) => {
                self.refused_commands += 1;
                tracing::warn!(
                    "streamed trajectory refused ({}): {}",
                    rejection.error_code,
                    rejection.message
                );
            }
        }
        Ok(())
    }

    /// The state to command at `now`.
    pub fn setpoint(&self, now: f64) -> State {
        self.execution.setpoint(now)
    }

    /// Report the measured state at `now`: feedback, results, and the streamed-command
    /// watchdog. Returns true when the watchdog stopped the arm on this call.
    pub fn update(
        &mut self,
        now: f64,
        positions: &[f64],
        velocities: &[f64],
        replies: &mut dyn GoalReplies,
    ) -> Result<bool, Error> {
        if self.source == Source::Stream
            && self.command_timeout > 0.0
            && self
                .last_command
                .is_some_and(|t| now - t > self.command_timeout)
        {
            // The stream died mid-motion: stop where the arm is, as JTC's cmd_timeout does.
            self.execution.cancel();
            self.source = Source::Hold;
            self.watchdog_stops += 1;
            tracing::warn!(
                "command stream silent for {:.2} s (timeout {:.2} s): arm stopped, holding",
                now - self.last_command.unwrap_or(now),
                self.command_timeout
            );
            self.execution.update(now, positions, velocities)?;
            return Ok(true);
        }
        match self.execution.update(now, positions, velocities)? {
            Status::Executing(feedback) => {
                if let Source::Goal(id) = self.source
                    && now - self.last_feedback >= self.feedback_period
                {
                    self.last_feedback = now;
                    replies.feedback(&id, *feedback);
                }
            }
            Status::Succeeded(result) => match self.source {
                Source::Goal(id) => {
                    replies.succeed(&id, result);
                    self.source = Source::Hold;
                }
                Source::Stream => self.source = Source::Hold,
                Source::Hold => {}
            },
            Status::Aborted(result) => {
                tracing::warn!("trajectory aborted: {}", result.error_string);
                if let Source::Goal(id) = self.source {
                    replies.abort(&id, result);
                }
                self.source = Source::Hold;
            }
            Status::Idle => {}
        }
        Ok(false)
    }
}
