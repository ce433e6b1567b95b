//! The arm driver's hardware seam: an [`ArmBackend`] reads the joint state and takes position
//! commands; the node around it (`src/main.rs`) owns ROS, the trajectory server and the
//! watchdog. A real RV-2AJ controller backend (e.g. over the CR1 controller's serial or
//! Ethernet link, mapping our j4/j5 to Mitsubishi's J5/J6) is one more implementation of the
//! trait; the servo node does not change, it only sees `/joint_states` and the action.
//!
//! [`EmulatedArm`] is the arm without hardware: a position servo with feed-forward velocity,
//! a first-order lag and the URDF's velocity and position limits.

pub mod node;

/// A backend's failure.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum BackendError {
    #[error("command has {got} joints, the arm has {expected}")]
    Size { got: usize, expected: usize },
    #[error("non-finite command for joint {joint}")]
    NonFinite { joint: usize },
    #[error("unknown backend `{0}` (available: emulated)")]
    Unknown(String),
    #[error("hardware: {0}")]
    Hardware(String),
}

/// The measured state, in the controller's joint order.
#[derive(Debug, Clone, PartialEq)]
pub struct ArmState {
    pub positions: Vec<f64>,
    pub velocities: Vec<f64>,
}

/// What the driver needs from an arm: read the state, command positions, stop.
pub trait ArmBackend: Send {
    fn name(&self) -> &str;
    /// The joint state at `now` (seconds on the node's clock).
    fn read(&mut self, now: f64) -> Result<ArmState, BackendError>;
    /// Command positions (rad) with feed-forward velocities (rad/s) at `now`.
    fn command(
        &mut self,
        positions: &[f64],
        velocities: &[f64],
        now: f64,
    ) -> Result<(), BackendError>;
}

/// Per-joint limits the emulated arm enforces, as the URDF gives them.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct JointModel {
    pub lower: f64,
    pub upper: f64,
    pub max_velocity: f64,
}

/// The RV-2AJ without hardware.
#[derive(Debug, Clone)]
pub struct EmulatedArm {
    joints: Vec<JointModel>,
    positions: Vec<f64>,
    velocities: Vec<f64>,
    target: Vec<f64>,
    feed_forward: Vec<f64>,
    /// Servo lag time constant, s.
    lag: f64,
    last: Option<f64>,
}

impl EmulatedArm {
    pub fn new(joints: Vec<JointModel>, initial: &[f64]) -> Result<Self, BackendError> {
        if initial.len() != joints.len() {
            return Err(BackendError::Size {
                got: initial.len(),
                expected: joints.len(),
            });
        }
        if let Some(joint) = initial.iter().position(|p| !p.is_finite()) {
            return Err(BackendError::NonFinite { joint });
        }
        let positions: Vec<f64> = initial
            .iter()
            .zip(&joints)
            .map(|(p, j)| p.clamp(j.lower, j.upper))
            .collect();
        Ok(EmulatedArm {
            velocities: vec![0.0; joints.len()],
            target: positions.clone(),
            feed_forward: vec![0.0; joints.len()],
            positions,
            joints,
            lag: 0.03,
            last: None,
        })
    }

    /// The arm's five joints from the URDF, starting at `initial`.
    pub fn from_description(
        description: &robot_description::RobotDescription,
        initial: &[f64],
    ) -> Result<Self, BackendError> {
        let joints = description
            .arm_joints()
            .iter()
            .map(|j| JointModel {
                lower: j.lower,
                upper: j.upper,
                max_velocity: j.velocity,
            })
            .collect();
        Self::new(joints, initial)
    }

    pub fn with_lag(mut self, seconds: f64) -> Self {
        self.lag = seconds.max(1e-4);
        self
    }

    fn advance(&mut self, now: f64) {
        let Some(last) = self.last.replace(now) else {
            return;
        };
        let dt = (now - last).clamp(0.0, 0.1);
        if dt == 0.0 {
            return;
        }
        for (i, j) in self.joints.iter().enumerate() {
            // Feed-forward plus a first-order correction, within the joint's speed.
            let v = (self.feed_forward[i] + (self.target[i] - self.positions[i]) / self.lag)
                .clamp(-j.max_velocity, j.max_velocity);
            let next = (self.positions[i] + v * dt).clamp(j.lower, j.upper);
            self.velocities[i] = (next - self.positions[i]) / dt;
            self.positions[i] = next;
        }
    }
}

impl ArmBackend for EmulatedArm {
    fn name(&self) -> &str {
        "emulated"
    }

    fn read(&mut self, now: f64) -> Result<ArmState, BackendError> {
        self.advance(now);
        Ok(ArmState {
            positions: self.positions.clone(),
            velocities: self.velocities.clone(),
        })
    }

    fn command(
        &mut self,
        positions: &[f64],
        velocities: &[f64],
        now: f64,
    ) -> Result<(), BackendError> {
        let n = self.joints.len();
        if positions.len() != n {
            return Err(BackendError::Size {
                got: positions.len(),
                expected: n,
            });
        }
        if let Some(joint) = positions.iter().position(|p| !p.is_finite()) {
            return Err(BackendError::NonFinite { joint });
        }
        self.advance(now);
        self.target.copy_from_slice(positions);
        for i in 0..n {
            self.feed_forward[i] = velocities
                .get(i)
                .copied()
                .filter(|v| v.is_finite())
                .unwrap_or(0.0);
        }
        Ok(())
    }
}

/// The backend named by the `backend` parameter.
pub fn backend(
    name: &str,
    description: &robot_description::RobotDescription,
    initial: &[f64],
) -> Result<Box<dyn ArmBackend>, BackendError> {
    match name {
        "emulated" => Ok(Box::new(EmulatedArm::from_description(
            description,
            initial,
        )?)),
        other => Err(BackendError::Unknown(other.into())),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn arm() -> EmulatedArm {
        let j = JointModel {
            lower: -1.0,
            upper: 1.0,
            max_velocity: 0.5,
        };
        EmulatedArm::new(vec![j; 2], &[0.0, 0.0]).unwrap()
    }

    #[test]
    fn follows_commands_within_its_speed_and_limits() {
        let mut a = arm();
        a.read(0.0).unwrap();
        a.command(&[2.0, -0.2], &[0.0, 0.0], 0.0).unwrap();
        let mut t = 0.0;
        let mut s = a.read(t).unwrap();
        while t < 5.0 {
            t += 0.01;
            s = a.read(t).unwrap();
            assert!(s.velocities.iter().all(|v| v.abs() <= 0.5 + 1e-9));
        }
        // Joint 0 stops at its upper limit, joint 1 at its target.
        assert!((s.positions[0] - 1.0).abs() < 1e-9);
        assert!((s.positions[1] + 0.2).abs() < 1e-6);
    }

    #[test]
    fn bad_commands_are_refused_and_change_nothing() {
        let mut a = arm();
        a.read(0.0).unwrap();
        assert_eq!(
            a.command(&[0.1], &[], 0.0),
            Err(BackendError::Size {
                got: 1,
                expected: 2
            })
        );
        assert_eq!(
            a.command(&[0.1, f64::NAN], &[], 0.0),
            Err(BackendError::NonFinite { joint: 1 })
        );
        let s = a.read(1.0).unwrap();
        assert_eq!(s.positions, vec![0.0, 0.0]);
        let d = robot_description::RobotDescription::load_default().unwrap();
        assert!(matches!(
            backend("cr1-serial", &d, &[0.0; 5]),
            Err(BackendError::Unknown(_))
        ));
    }
}
