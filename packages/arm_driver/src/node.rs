//! The arm driver's logic as a [`Component`]: the streamed command topic and
//! FollowJointTrajectory goals in; `/joint_states`, the arm's `/tf`, and once, latched,
//! `/robot_description` and `/tf_static` out; one control cycle of the backend per tick.
//! `main.rs` only wires it to DDS; tests run it in-process on a mock clock.

use std::time::Duration;

use anyhow::Context as _;
use arm_controller::{ContextReplies, Tolerances, TrajectoryCore, messages};
use interfaces::control_msgs::action::{FollowJointTrajectory, FollowJointTrajectory_Goal};
use interfaces::sensor_msgs::msg::JointState;
use interfaces::std_msgs::msg::String as RosString;
use interfaces::tf2_msgs::msg::TFMessage;
use interfaces::trajectory_msgs::msg::JointTrajectory;
use node_runtime::component::ActionPort;
use node_runtime::{
    ActionEvent, Component, Context, NodeParams, Output, Ports, QosClass, TransientErrors,
};
use robot_description::RobotDescription;
use serde::{Deserialize, Serialize};

use crate::ArmBackend;

#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Params {
    /// Which arm: `emulated` (no hardware).
    pub backend: String,
    /// URDF file; empty = the repository's `urdf/strawberry_robot.urdf`.
    pub urdf: String,
    /// Publish `/robot_description` and `/tf_static` (off when robot_state_publisher or the
    /// sim already does).
    pub publish_robot_description: bool,
    /// Start positions (rad, j1..j5) of the emulated arm.
    pub initial_positions: Vec<f64>,
    /// Control loop rate.
    pub rate_hz: f64,
    pub joint_state_rate_hz: f64,
    /// FollowJointTrajectory constraints (JTC's `constraints.<joint>.trajectory/goal`, `goal_time`).
    pub path_tolerance: f64,
    pub goal_tolerance: f64,
    pub goal_time: f64,
    /// Streamed commands older than this stop the arm (JTC's `cmd_timeout`), s; 0 = never.
    pub command_timeout: f64,
}

impl Default for Params {
    fn default() -> Self {
        Params {
            backend: "emulated".into(),
            urdf: String::new(),
            publish_robot_description: true,
            initial_positions: robot_description::HOME.to_vec(),
            rate_hz: 100.0,
            joint_state_rate_hz: 50.0,
            path_tolerance: 0.2,
            goal_tolerance: 0.02,
            goal_time: 2.0,
            command_timeout: 0.5,
        }
    }
}

impl NodeParams for Params {
    fn validate(&self) -> Result<(), String> {
        if self.initial_positions.len() != 5 {
            return Err(format!(
                "initial_positions needs 5 values (j1..j5), got {}",
                self.initial_positions.len()
            ));
        }
        for (name, v) in [
            ("rate_hz", self.rate_hz),
            ("joint_state_rate_hz", self.joint_state_rate_hz),
        ] {
            if !(v > 0.0 && v <= 1000.0) {
                return Err(format!("{name} must be in (0, 1000], got {v}"));
            }
        }
        for (name, v) in [
            ("path_tolerance", self.path_tolerance),
            ("goal_tolerance", self.goal_tolerance),
            ("goal_time", self.goal_time),
            ("command_timeout", self.command_timeout),
        ] {
            if !(v >= 0.0 && v.is_finite()) {
                return Err(format!("{name} must be a finite number >= 0, got {v}"));
            }
        }
        Ok(())
    }

    fn descriptions() -> &'static [(&'static str, &'static str)] {
        &[
            ("backend", "arm backend: emulated"),
            (
                "publish_robot_description",
                "publish /robot_description and /tf_static",
            ),
            (
                "command_timeout",
                "stop the arm when streamed commands stop for this long (s); 0 = never",
            ),
        ]
    }

    fn read_only() -> &'static [&'static str] {
        &[
            "backend",
            "urdf",
            "initial_positions",
            "rate_hz",
            "publish_robot_description",
        ]
    }
}

impl Params {
    pub fn tolerances(&self) -> Tolerances {
        Tolerances {
            path: self.path_tolerance,
            goal: self.goal_tolerance,
            goal_time: self.goal_time,
        }
    }
}

/// One input.
pub enum Input {
    Command(JointTrajectory),
    /// Boxed: a goal is several times a command.
    Follow(Box<ActionEvent<FollowJointTrajectory_Goal>>),
}

pub struct ArmDriverNode {
    params: Params,
    description: RobotDescription,
    urdf_text: String,
    arm: Box<dyn ArmBackend>,
    core: TrajectoryCore,
    ports: Ports<Input>,
    follow: ActionPort<FollowJointTrajectory>,
    joint_states: Output<JointState>,
    tf: Output<TFMessage>,
    /// `/robot_description` and `/tf_static`, sent once (latched) when asked for.
    latched: Option<(Output<RosString>, Output<TFMessage>)>,
    latched_sent: bool,
    next_state: f64,
    errors: TransientErrors,
}

fn secs(ctx: &Context<'_>) -> f64 {
    ctx.now_ns() as f64 * 1e-9
}

impl ArmDriverNode {
    /// Loads the URDF, starts the backend and the controller (validated parameters).
    pub fn new(params: Params) -> anyhow::Result<Self> {
        params.validate().map_err(anyhow::Error::msg)?;
        let urdf_path = if params.urdf.is_empty() {
            robot_description::default_urdf_path()
        } else {
            params.urdf.clone().into()
        };
        let urdf_text = std::fs::read_to_string(&urdf_path)
            .with_context(|| format!("reading the URDF {}", urdf_path.display()))?;
        let description: RobotDescription = urdf_text
            .parse()
            .with_context(|| format!("loading the URDF {}", urdf_path.display()))?;
        let mut arm = crate::backend(&params.backend, &description, &params.initial_positions)
            .context("starting the arm backend")?;
        let controller = arm_controller::arm_controller(&description, params.tolerances())?;
        let start = arm.read(0.0).context("reading the arm")?;
        let mut core = TrajectoryCore::new(controller, &start.positions)?;
        core.set_command_timeout(params.command_timeout);
        let mut ports = Ports::default();
        ports.input(
            arm_controller::COMMAND_TOPIC,
            QosClass::Reliable,
            Input::Command,
        );
        let follow =
            ports.action_server(arm_controller::ACTION_NAME, |e| Input::Follow(Box::new(e)));
        let joint_states = ports.output("/joint_states", QosClass::Reliable);
        let tf = ports.output("/tf", QosClass::Tf);
        let latched = params.publish_robot_description.then(|| {
            (
                ports.output("/robot_description", QosClass::Latched),
                ports.output("/tf_static", QosClass::Latched),
            )
        });
        tracing::info!(
            "arm driver up: backend {}, {} joints, command timeout {} s",
            arm.name(),
            start.positions.len(),
            params.command_timeout
        );
        Ok(ArmDriverNode {
            params,
            description,
            urdf_text,
            arm,
            core,
            ports,
            follow,
            joint_states,
            tf,
            latched,
            latched_sent: false,
            next_state: f64::NEG_INFINITY,
            errors: TransientErrors::default(),
        })
    }

    pub fn params(&self) -> &Params {
        &self.params
    }

    pub fn core(&self) -> &TrajectoryCore {
        &self.core
    }
}

impl Component for ArmDriverNode {
    type Params = Params;
    type Input = Input;

    fn ports(&self) -> &Ports<Input> {
        &self.ports
    }

    fn on_input(&mut self, input: Input, ctx: &mut Context<'_>) {
        let now = secs(ctx);
        let stamp = ctx.now();
        let port = self.follow;
        let result = match input {
            Input::Command(t) => self.core.command(t, now, &mut ContextReplies { ctx, port }),
            Input::Follow(event) => {
                self.core
                    .on_event(*event, now, &stamp, &mut ContextReplies { ctx, port })
            }
        };
        self.errors.check("arm controller", result);
    }

    fn tick_period(&self) -> Option<Duration> {
        Some(Duration::from_secs_f64(1.0 / self.params.rate_hz))
    }

    /// One control cycle: the setpoint to the backend, its state back to the controller,
    /// the joint states at their rate.
    fn on_tick(&mut self, ctx: &mut Context<'_>) {
        let now = secs(ctx);
        let stamp = ctx.now();
        if !self.latched_sent {
            self.latched_sent = true;
            if let Some((description, tf_static)) = self.latched {
                ctx.publish(
                    description,
                    RosString {
                        data: self.urdf_text.clone(),
                    },
                );
                ctx.publish(
                    tf_static,
                    messages::static_transforms(&self.description, &stamp),
                );
            }
        }
        let setpoint = self.core.setpoint(now);
        let commanded = self
            .arm
            .command(&setpoint.positions, &setpoint.velocities, now);
        self.errors.check("arm command", commanded);
        let Some(state) = self.errors.check("arm state read", self.arm.read(now)) else {
            return;
        };
        let port = self.follow;
        let updated = self.core.update(
            now,
            &state.positions,
            &state.velocities,
            &mut ContextReplies { ctx, port },
        );
        self.errors.check("arm controller", updated);
        if now >= self.next_state {
            self.next_state = now + 1.0 / self.params.joint_state_rate_hz;
            ctx.publish(
                self.joint_states,
                messages::joint_state(&state.positions, &state.velocities, &stamp),
            );
            ctx.publish(
                self.tf,
                messages::arm_transforms(&self.description, &state.positions, &stamp),
            );
        }
    }

    /// Tolerances and the watchdog from the next goal or command on (a set the controller
    /// refuses fails with the reason), the joint-state rate from the next state.
    fn on_params(&mut self, params: &Params) -> Result<(), String> {
        let controller = arm_controller::arm_controller(&self.description, params.tolerances())
            .map_err(|e| format!("tolerances refused by the controller: {e}"))?;
        self.core.set_controller(controller);
        self.core.set_command_timeout(params.command_timeout);
        self.params = params.clone();
        Ok(())
    }

    /// Hold where the arm is and end a running goal.
    fn on_shutdown(&mut self, ctx: &mut Context<'_>) {
        let now = secs(ctx);
        if let Ok(state) = self.arm.read(now) {
            let port = self.follow;
            let held = self.core.hold(
                &state.positions,
                "the arm driver is shutting down",
                &mut ContextReplies { ctx, port },
            );
            self.errors.check("arm controller", held);
        }
    }
}
