//! The Thorvald base in the aisle: velocity commands (`/cmd_vel`) within the base's speed and
//! acceleration limits, a watchdog that stops it when commands go silent, its planar pose, and
//! wheel odometry with a small seeded drift. Pure: the sim moves the robot's root body to
//! [`BaseDriver::pose`], the sim node publishes [`BaseDriver::odometry`] on `/odom`, row_eval
//! drives it offline with the same limits.

use nalgebra::{Isometry3, Translation3, UnitQuaternion};
use rand::rngs::StdRng;
use rand::{Rng, SeedableRng};
use serde::{Deserialize, Serialize};

/// A planar pose: x, y (m) and heading (rad), in the frame the base started in (`odom`).
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct Pose2 {
    pub x: f64,
    pub y: f64,
    pub yaw: f64,
}

impl Pose2 {
    pub fn new(x: f64, y: f64, yaw: f64) -> Self {
        Pose2 { x, y, yaw }
    }

    /// The pose in 3D: on the floor (z = 0), turned by yaw about z.
    pub fn to_isometry(&self) -> Isometry3<f64> {
        Isometry3::from_parts(
            Translation3::new(self.x, self.y, 0.0),
            UnitQuaternion::from_euler_angles(0.0, 0.0, self.yaw),
        )
    }

    /// A 3D pose's projection on the floor: its x, y and its heading (yaw about z).
    pub fn from_isometry(pose: &Isometry3<f64>) -> Pose2 {
        let t = pose.translation.vector;
        Pose2::new(t.x, t.y, pose.rotation.euler_angles().2)
    }

    /// This pose moved by `(forward, left, turn)` in its own frame.
    pub fn compose(&self, forward: f64, left: f64, turn: f64) -> Pose2 {
        let (s, c) = self.yaw.sin_cos();
        Pose2 {
            x: self.x + c * forward - s * left,
            y: self.y + s * forward + c * left,
            yaw: wrap_angle(self.yaw + turn),
        }
    }

    /// `point` (this pose's frame, x forward, y left) in the parent frame.
    pub fn transform(&self, point: [f64; 2]) -> [f64; 2] {
        let (s, c) = self.yaw.sin_cos();
        [
            self.x + c * point[0] - s * point[1],
            self.y + s * point[0] + c * point[1],
        ]
    }

    /// `point` (parent frame) in this pose's frame.
    pub fn inverse_transform(&self, point: [f64; 2]) -> [f64; 2] {
        let (s, c) = self.yaw.sin_cos();
        let (dx, dy) = (point[0] - self.x, point[1] - self.y);
        [c * dx + s * dy, -s * dx + c * dy]
    }
}

pub fn wrap_angle(a: f64) -> f64 {
    let tau = std::f64::consts::TAU;
    let w = (a + std::f64::consts::PI).rem_euclid(tau) - std::f64::consts::PI;
    if w <= -std::f64::consts::PI {
        w + tau
    } else {
        w
    }
}

/// A velocity command: forward and sideways speed (m/s) and turn rate (rad/s), base frame.
/// The Thorvald's steered wheel modules drive sideways too (its kinematics are omnidirectional).
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct Twist2 {
    pub forward: f64,
    pub left: f64,
    pub turn: f64,
}

/// Speed and acceleration limits (see urdf/README.md for where they come from).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct BaseLimits {
    pub max_speed: f64,
    pub max_turn_rate: f64,
    pub max_acceleration: f64,
    /// Braking (a stop, a cancel, the watchdog): the wheel modules' brake is harder than
    /// their drive, so a stop from full speed takes 0.5 s.
    pub max_deceleration: f64,
    pub max_turn_acceleration: f64,
    /// Commands older than this stop the base (the arm driver's watchdog does the same).
    pub watchdog: f64,
}

impl Default for BaseLimits {
    fn default() -> Self {
        BaseLimits {
            max_speed: 1.0,
            max_turn_rate: 1.0,
            max_acceleration: 0.5,
            max_deceleration: 2.0,
            max_turn_acceleration: 1.0,
            watchdog: 0.5,
        }
    }
}

impl BaseLimits {
    pub fn validate(&self) -> Result<(), String> {
        let all = [
            ("max_speed", self.max_speed),
            ("max_turn_rate", self.max_turn_rate),
            ("max_acceleration", self.max_acceleration),
            ("max_deceleration", self.max_deceleration),
            ("max_turn_acceleration", self.max_turn_acceleration),
            ("watchdog", self.watchdog),
        ];
        for (name, v) in all {
            if !(v.is_finite() && v > 0.0) {
                return Err(format!("base limit {name} must be positive, got {v}"));
            }
        }
        Ok(())
    }

    /// Time a straight move of `distance` takes from rest to rest, accelerating and braking
    /// at the drive's acceleration (what the go-to controller plans with).
    pub fn travel_time(&self, distance: f64) -> f64 {
        let d = distance.abs();
        let (v, a) = (self.max_speed, self.max_acceleration);
        let ramp = v * v / a; // distance spent accelerating and braking at full speed
        if d >= ramp {
            d / v + v / a
        } else {
            2.0 * (d / a).sqrt()
        }
    }
}

/// Odometry's error model: the wheel scale error and heading drift per metre travelled are
/// drawn once per run from the seed (a real base's calibration error), plus white noise.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct OdometryNoise {
    /// Standard deviation of the wheel scale error (0.005 = 0.5 % of the distance).
    pub scale_std: f64,
    /// Standard deviation of the heading drift, rad per metre travelled.
    pub yaw_per_metre_std: f64,
}

impl Default for OdometryNoise {
    fn default() -> Self {
        OdometryNoise {
            scale_std: 0.003,
            yaw_per_metre_std: 0.002,
        }
    }
}

/// The base: commanded velocity in, limited velocity, true pose and odometry out.
#[derive(Debug, Clone)]
pub struct BaseDriver {
    limits: BaseLimits,
    /// True pose (the sim's ground truth) and the odometry's estimate, both in `odom`.
    pose: Pose2,
    odometry: Pose2,
    velocity: Twist2,
    command: Twist2,
    /// Time of the last command, seconds of the sim's clock.
    commanded_at: Option<f64>,
    scale_error: f64,
    yaw_drift: f64,
    travelled: f64,
}

impl BaseDriver {
    pub fn new(limits: BaseLimits, noise: OdometryNoise, seed: u64) -> Result<Self, String> {
        limits.validate()?;
        let mut rng = StdRng::seed_from_u64(seed ^ 0x0D0_3E7E);
        let mut normal = || {
            // Box–Muller: one standard normal draw.
            let (u, v): (f64, f64) = (rng.random::<f64>().max(1e-12), rng.random());
            (-2.0 * u.ln()).sqrt() * (std::f64::consts::TAU * v).cos()
        };
        let scale_error = normal() * noise.scale_std;
        let yaw_drift = normal() * noise.yaw_per_metre_std;
        Ok(BaseDriver {
            limits,
            pose: Pose2::default(),
            odometry: Pose2::default(),
            velocity: Twist2::default(),
            command: Twist2::default(),
            commanded_at: None,
            scale_error,
            yaw_drift,
            travelled: 0.0,
        })
    }

    pub fn limits(&self) -> &BaseLimits {
        &self.limits
    }

    /// A new velocity command at sim time `now`; rejected (base unchanged) when not finite.
    pub fn command(&mut self, twist: Twist2, now: f64) -> Result<(), String> {
        if ![twist.forward, twist.left, twist.turn]
            .iter()
            .all(|v| v.is_finite())
        {
            return Err(format!("cmd_vel has a non-finite component: {twist:?}"));
        }
        self.command = twist;
        self.commanded_at = Some(now);
        Ok(())
    }

    /// Stop now (a cancel, an abort, the watchdog): the command goes to zero.
    pub fn halt(&mut self) {
        self.command = Twist2::default();
    }

    /// Whether the watchdog has stopped the command at `now`.
    pub fn silent(&self, now: f64) -> bool {
        self.commanded_at
            .is_none_or(|t| now - t > self.limits.watchdog)
    }

    /// Advance by `dt` seconds at sim time `now`: the velocity moves toward the command within
    /// the acceleration limits, then the pose and the odometry integrate it.
    pub fn step(&mut self, dt: f64, now: f64) {
        if self.silent(now) {
            self.command = Twist2::default();
        }
        let l = &self.limits;
        let target = Twist2 {
            forward: self.command.forward.clamp(-l.max_speed, l.max_speed),
            left: self.command.left.clamp(-l.max_speed, l.max_speed),
            turn: self.command.turn.clamp(-l.max_turn_rate, l.max_turn_rate),
        };
        // Speeding up within the drive's acceleration, slowing down within the brake's.
        let approach = |v: f64, t: f64, a: f64, brake: f64| {
            let a = if t.abs() < v.abs() || t * v < 0.0 {
                brake
            } else {
                a
            };
            v + (t - v).clamp(-a * dt, a * dt)
        };
        let (a, brake) = (
            l.max_acceleration,
            l.max_deceleration.max(l.max_acceleration),
        );
        self.velocity = Twist2 {
            forward: approach(self.velocity.forward, target.forward, a, brake),
            left: approach(self.velocity.left, target.left, a, brake),
            turn: approach(
                self.velocity.turn,
                target.turn,
                l.max_turn_acceleration,
                l.max_turn_acceleration,
            ),
        };
        let v = self.velocity;
        // Midpoint heading: exact for constant velocity over the step to second order.
        let half = Pose2 {
            yaw: self.pose.yaw + v.turn * dt / 2.0,
            ..self.pose
        };
        let moved = half.compose(v.forward * dt, v.left * dt, 0.0);
        self.pose = Pose2 {
            yaw: wrap_angle(self.pose.yaw + v.turn * dt),
            ..moved
        };
        let distance = v.forward.hypot(v.left) * dt;
        self.travelled += distance;
        let scale = 1.0 + self.scale_error;
        let half = Pose2 {
            yaw: self.odometry.yaw + v.turn * dt / 2.0,
            ..self.odometry
        };
        let moved = half.compose(v.forward * dt * scale, v.left * dt * scale, 0.0);
        self.odometry = Pose2 {
            yaw: wrap_angle(self.odometry.yaw + v.turn * dt + self.yaw_drift * distance),
            ..moved
        };
    }

    /// Where the base truly is (the sim's ground truth), in `odom`.
    pub fn pose(&self) -> Pose2 {
        self.pose
    }

    /// Where wheel odometry says it is.
    pub fn odometry(&self) -> Pose2 {
        self.odometry
    }

    /// The base's velocity now (what `/odom`'s twist reports).
    pub fn velocity(&self) -> Twist2 {
        self.velocity
    }

    pub fn travelled(&self) -> f64 {
        self.travelled
    }

    pub fn at_rest(&self) -> bool {
        let v = self.velocity;
        v.forward.abs() < 1e-6 && v.left.abs() < 1e-6 && v.turn.abs() < 1e-6
    }

    /// Put the base at `pose` at rest (resets, tests), odometry with it.
    pub fn teleport(&mut self, pose: Pose2) {
        self.pose = pose;
        self.odometry = pose;
        self.velocity = Twist2::default();
        self.command = Twist2::default();
    }

    /// Drive straight (in `odom`, from rest to rest) to `goal` as a controller on odometry would,
    /// stepping `dt`: returns the sim time it took. Used by offline tools (row_eval), the same
    /// limits and odometry as the node's closed loop.
    pub fn drive_to(&mut self, goal: [f64; 2], dt: f64, mut now: f64) -> f64 {
        let start = now;
        let controller = GoToController::default();
        for _ in 0..200_000 {
            match controller.command(&self.odometry, goal, &self.limits) {
                Some(t) => {
                    // Commands are fresh every step: the watchdog never fires here.
                    let _ = self.command(t, now);
                }
                None if self.at_rest() => break,
                None => self.halt(),
            }
            self.step(dt, now);
            now += dt;
        }
        self.halt();
        now - start
    }
}

/// A straight-line go-to on odometry (what the base_driver's NavigateToPose runs): speed
/// toward the goal limited so it can brake within its acceleration, heading held.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct GoToController {
    /// Goal tolerance, metres.
    pub tolerance: f64,
    /// Gain on the heading error (rad/s per rad).
    pub heading_gain: f64,
}

impl Default for GoToController {
    fn default() -> Self {
        GoToController {
            tolerance: 0.01,
            heading_gain: 1.5,
        }
    }
}

impl GoToController {
    /// The command toward `goal` from `at`, `None` once within tolerance.
    /// The heading is held at its value (the aisle's direction): the base translates.
    pub fn command(&self, at: &Pose2, goal: [f64; 2], limits: &BaseLimits) -> Option<Twist2> {
        let local = at.inverse_transform(goal);
        let distance = local[0].hypot(local[1]);
        if distance < self.tolerance {
            return None;
        }
        // Braking distance v²/2a: the speed that still stops at the goal (a little margin).
        let speed = (2.0 * limits.max_acceleration * 0.9 * (distance - self.tolerance / 2.0))
            .max(0.0)
            .sqrt()
            .min(limits.max_speed)
            .max(0.02);
        Some(Twist2 {
            forward: speed * local[0] / distance,
            left: speed * local[1] / distance,
            turn: 0.0,
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn driver() -> BaseDriver {
        BaseDriver::new(BaseLimits::default(), OdometryNoise::default(), 3).unwrap()
    }

    #[test]
    fn speed_and_acceleration_stay_within_the_limits() {
        let mut b = driver();
        let mut now = 0.0;
        let mut last = 0.0;
        for _ in 0..300 {
            b.command(
                Twist2 {
                    forward: 5.0,
                    left: 0.0,
                    turn: 0.0,
                },
                now,
            )
            .unwrap();
            b.step(0.01, now);
            now += 0.01;
            let v = b.velocity().forward;
            assert!(v <= 1.0 + 1e-12, "speed {v}");
            assert!((v - last) / 0.01 <= 0.5 + 1e-9, "acceleration");
            last = v;
        }
        assert!((b.velocity().forward - 1.0).abs() < 1e-9);
    }

    #[test]
    fn the_watchdog_stops_the_base_when_commands_go_silent() {
        let mut b = driver();
        let forward = Twist2 {
            forward: 0.5,
            left: 0.0,
            turn: 0.0,
        };
        b.command(forward, 0.0).unwrap();
        let mut now = 0.0;
        while now < 2.0 {
            b.step(0.01, now);
            now += 0.01;
        }
        // Silent since t = 0: stopped after the watchdog and the braking ramp.
        assert!(b.at_rest(), "velocity {:?}", b.velocity());
        assert!(b.silent(now));
    }

    #[test]
    fn a_halt_stops_the_base_from_full_speed_within_half_a_second() {
        let mut b = driver();
        let mut now = 0.0;
        let full = Twist2 {
            forward: 0.0,
            left: 1.0,
            turn: 0.0,
        };
        while now < 3.0 {
            b.command(full, now).unwrap();
            b.step(0.01, now);
            now += 0.01;
        }
        assert!((b.velocity().left - 1.0).abs() < 1e-9);
        b.halt();
        let stopped_at = now;
        while !b.at_rest() {
            b.step(0.01, now);
            now += 0.01;
            assert!(now - stopped_at < 2.0, "never stopped");
        }
        assert!(
            now - stopped_at <= 0.5 + 1e-9,
            "took {:.2} s",
            now - stopped_at
        );
    }

    #[test]
    fn bad_commands_are_refused_and_change_nothing() {
        let mut b = driver();
        let bad = Twist2 {
            forward: f64::NAN,
            left: 0.0,
            turn: 0.0,
        };
        assert!(b.command(bad, 0.0).is_err());
        b.step(0.1, 0.0);
        assert!(b.at_rest());
        assert!(
            BaseLimits {
                max_speed: 0.0,
                ..Default::default()
            }
            .validate()
            .is_err()
        );
    }

    #[test]
    fn drive_to_arrives_within_tolerance_and_odometry_drifts_little() {
        let mut b = driver();
        let t = b.drive_to([3.0, 0.0], 0.01, 0.0);
        let odo = b.odometry();
        assert!(
            (odo.x - 3.0).abs() < 0.011 && odo.y.abs() < 0.011,
            "{odo:?}"
        );
        // Truth differs from odometry by the seeded drift: small but not zero.
        let truth = b.pose();
        let err = (truth.x - odo.x).hypot(truth.y - odo.y);
        assert!(err > 0.0 && err < 0.05, "drift {err} m over 3 m");
        // Close to the trapezoid's time (its margin costs a little, the brake gains a little).
        let ideal = b.limits().travel_time(3.0);
        assert!(
            t > ideal * 0.9 && t < ideal * 1.3,
            "took {t} s, ideal {ideal} s"
        );
        assert!(b.at_rest());
    }

    #[test]
    fn the_same_seed_gives_the_same_drift() {
        let run = |seed| {
            let mut b =
                BaseDriver::new(BaseLimits::default(), OdometryNoise::default(), seed).unwrap();
            b.drive_to([2.0, 0.1], 0.01, 0.0);
            b.pose()
        };
        assert_eq!(run(9), run(9));
        assert_ne!(run(9), run(10));
    }

    #[test]
    fn poses_compose_and_invert() {
        let p = Pose2::new(1.0, 2.0, 0.7);
        let q = p.transform([0.3, -0.2]);
        let back = p.inverse_transform(q);
        assert!((back[0] - 0.3).abs() < 1e-12 && (back[1] + 0.2).abs() < 1e-12);
        assert!((wrap_angle(3.0 * std::f64::consts::PI) - std::f64::consts::PI).abs() < 1e-12);
    }
}
