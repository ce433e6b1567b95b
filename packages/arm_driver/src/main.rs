//! The RV-2AJ as a ROS 2 node, without the simulator: `/joint_states`, `/tf` (the arm's joints
//! through the URDF), optionally `/robot_description` and `/tf_static`, the
//! `control_msgs/action/FollowJointTrajectory` server on `/arm_controller/follow_joint_trajectory`
//! and the streamed command topic `/arm_controller/joint_trajectory`, both as ros2_control's
//! joint trajectory controller offers them, with a watchdog (`command_timeout`) that stops and
//! holds the arm when the command stream dies. The arm itself is a backend
//! ([`arm_driver::ArmBackend`]); `emulated` is the one without hardware.

use std::time::{Duration, Instant};

use anyhow::Context as _;
use arm_controller::{Tolerances, TrajectoryServer, messages};
use interfaces::std_msgs::msg::String as RosString;
use interfaces::trajectory_msgs::msg::JointTrajectory;
use node_runtime::{Node, NodeParams, QosClass, clock::to_nanos};
use robot_description::RobotDescription;
use serde::{Deserialize, Serialize};

#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
struct Params {
    /// Which arm: `emulated` (no hardware).
    backend: String,
    /// URDF file; empty = the repository's `urdf/strawberry_robot.urdf`.
    urdf: String,
    /// Publish `/robot_description` and `/tf_static` (off when robot_state_publisher or the
    /// sim already does).
    publish_robot_description: bool,
    /// Start positions (rad, j1..j5) of the emulated arm.
    initial_positions: Vec<f64>,
    /// Control loop rate.
    rate_hz: f64,
    joint_state_rate_hz: f64,
    /// FollowJointTrajectory constraints (JTC's `constraints.<joint>.trajectory/goal`, `goal_time`).
    path_tolerance: f64,
    goal_tolerance: f64,
    goal_time: f64,
    /// Streamed commands older than this stop the arm (JTC's `cmd_timeout`), s; 0 = never.
    command_timeout: f64,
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
    fn tolerances(&self) -> Tolerances {
        Tolerances {
            path: self.path_tolerance,
            goal: self.goal_tolerance,
            goal_time: self.goal_time,
        }
    }
}

fn secs(t: &interfaces::builtin_interfaces::msg::Time) -> f64 {
    to_nanos(t) as f64 * 1e-9
}

fn main() -> anyhow::Result<()> {
    let mut node = Node::<Params>::init("arm_driver").context("starting the arm driver")?;
    let mut params = node.params().get();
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
    let mut arm = arm_driver::backend(&params.backend, &description, &params.initial_positions)
        .context("starting the arm backend")?;

    let joint_states = node.publisher("/joint_states", QosClass::Reliable)?;
    let tf = node.publisher("/tf", QosClass::Tf)?;
    // Latched topics: their writers live as long as the node.
    let _latched = if params.publish_robot_description {
        let description_pub =
            node.publisher::<RosString>("/robot_description", QosClass::Latched)?;
        let tf_static = node.publisher("/tf_static", QosClass::Latched)?;
        let _ = description_pub.publish(RosString { data: urdf_text });
        let _ = tf_static.publish(messages::static_transforms(&description, &node.now()));
        Some((description_pub, tf_static))
    } else {
        None
    };
    let commands =
        node.subscription::<JointTrajectory>(arm_controller::COMMAND_TOPIC, QosClass::Reliable)?;
    let controller = arm_controller::arm_controller(&description, params.tolerances())?;
    let now = secs(&node.now());
    let start = arm.read(now).context("reading the arm")?;
    let mut server = TrajectoryServer::new(
        &mut node,
        arm_controller::ACTION_NAME,
        controller,
        &start.positions,
    )?
    .with_command_timeout(params.command_timeout);
    tracing::info!(
        "arm driver up: backend {}, {} joints, command timeout {} s",
        arm.name(),
        start.positions.len(),
        params.command_timeout
    );

    let period = Duration::from_secs_f64(1.0 / params.rate_hz);
    let mut last = Instant::now();
    let mut next_state = 0.0;
    // Parameter sets are served here, between control cycles: a set reaches the controller
    // before its reply, so a goal sent after the reply meets the new tolerances.
    let mut param_services = node.take_param_services();
    let mut bad_commands = 0u64;
    let mut errors = node_runtime::TransientErrors::default();
    let mut backend_faults = 0u64;
    while node.ok() {
        if let Some(services) = &mut param_services {
            services.poll_with(&mut |latest: &Params| {
                let controller = arm_controller::arm_controller(&description, latest.tolerances())
                    .map_err(|e| format!("tolerances refused by the controller: {e}"))?;
                server.set_controller(controller);
                server.set_command_timeout(latest.command_timeout);
                // joint_state_rate_hz from the next state on; rate_hz and the rest are
                // read-only.
                params = latest.clone();
                Ok(())
            });
        }
        let stamp = node.now();
        let now = secs(&stamp);
        loop {
            match commands.take() {
                Ok(Some((trajectory, _))) => {
                    errors.check("arm controller", server.command(trajectory, now));
                }
                Ok(None) => break,
                Err(e) => {
                    bad_commands += 1;
                    tracing::warn!("undecodable trajectory command ({bad_commands} so far): {e:?}");
                }
            }
        }
        errors.check("arm controller", server.poll(now, stamp.clone()));
        let setpoint = server.setpoint(now);
        if let Err(e) = arm.command(&setpoint.positions, &setpoint.velocities, now) {
            backend_faults += 1;
            tracing::error!("arm command failed ({backend_faults} so far): {e}");
        }
        match arm.read(now) {
            Ok(state) => {
                errors.check(
                    "arm controller",
                    server.update(now, &state.positions, &state.velocities),
                );
                if now >= next_state {
                    next_state = now + 1.0 / params.joint_state_rate_hz;
                    let _ = joint_states.publish(messages::joint_state(
                        &state.positions,
                        &state.velocities,
                        &stamp,
                    ));
                    let _ = tf.publish(messages::arm_transforms(
                        &description,
                        &state.positions,
                        &stamp,
                    ));
                }
            }
            Err(e) => {
                backend_faults += 1;
                tracing::error!("arm state read failed ({backend_faults} so far): {e}");
            }
        }
        node_runtime::rate_sleep(&mut last, period);
    }
    tracing::info!("shutting down");
    Ok(())
}
