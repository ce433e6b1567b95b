//! The Thorvald base in the sim node: `/cmd_vel` (Twist, or TwistStamped as Nav2 in Jazzy sends
//! with `enable_stamped_cmd_vel`, both taken by the component) into [`mobile_base::BaseDriver`], the robot's root moved to
//! its true pose every tick, `/odom` and TF `odom → base_footprint` from its odometry.

use interfaces::builtin_interfaces::msg::Time;
use interfaces::geometry_msgs::msg::{PoseWithCovariance, Twist, TwistWithCovariance, Vector3};
use interfaces::nav_msgs::msg::Odometry;
use interfaces::std_msgs::msg::Header;
use mobile_base::{BaseDriver, BaseLimits, OdometryNoise, Pose2, Twist2};
use nalgebra::Isometry3;
use sim::Sim;

pub const CMD_VEL: &str = "/cmd_vel";
pub const ODOM: &str = "/odom";

pub struct Base {
    pub driver: BaseDriver,
    pub bad_commands: u64,
    moved: bool,
}

/// A `/cmd_vel` message (Twist or TwistStamped's twist) as the base takes it.
pub fn twist2(t: &Twist) -> Twist2 {
    Twist2 {
        forward: t.linear.x,
        left: t.linear.y,
        turn: t.angular.z,
    }
}

impl Base {
    pub fn new(limits: BaseLimits, seed: u64) -> Result<Base, String> {
        Ok(Base {
            driver: BaseDriver::new(limits, OdometryNoise::default(), seed)?,
            bad_commands: 0,
            moved: false,
        })
    }

    /// A `/cmd_vel` command at `now` (the newest wins).
    pub fn command(&mut self, t: Twist2, now: f64) {
        if let Err(e) = self.driver.command(t, now) {
            self.bad_commands += 1;
            tracing::warn!("{CMD_VEL} refused ({} so far): {e}", self.bad_commands);
        }
    }

    /// Step the base by `dt` and move the robot.
    pub fn tick(&mut self, sim: &mut Sim, dt: f64, now: f64) {
        let was = self.driver.pose();
        self.driver.step(dt, now);
        if self.driver.pose() != was || self.moved {
            sim.set_base_pose(self.driver.pose());
            // One more update after stopping, then rest.
            self.moved = self.driver.pose() != was;
        }
    }

    /// Back to the start pose (world regenerated or reset).
    pub fn reset(&mut self, sim: &mut Sim) {
        self.driver.teleport(Pose2::default());
        sim.set_base_pose(Pose2::default());
    }

    /// Odometry's pose of base_footprint in `odom` (the sim's world frame, where the base
    /// starts at its placement).
    pub fn odom_pose(&self, sim: &Sim) -> Isometry3<f64> {
        sim.placement.base * self.driver.odometry().to_isometry()
    }

    pub fn odometry(&self, sim: &Sim, stamp: &Time) -> Odometry {
        let pose = transforms::pose_msg(&self.odom_pose(sim));
        let v = self.driver.velocity();
        // Wheel odometry's uncertainty grows with distance; report a small fixed diagonal.
        let mut pose_cov = [0.0; 36];
        let mut twist_cov = [0.0; 36];
        for i in 0..6 {
            pose_cov[i * 7] = 1e-4;
            twist_cov[i * 7] = 1e-4;
        }
        Odometry {
            header: Header {
                stamp: stamp.clone(),
                frame_id: "odom".into(),
            },
            child_frame_id: "base_footprint".into(),
            pose: PoseWithCovariance {
                pose,
                covariance: pose_cov,
            },
            twist: TwistWithCovariance {
                twist: Twist {
                    linear: Vector3 {
                        x: v.forward,
                        y: v.left,
                        z: 0.0,
                    },
                    angular: Vector3 {
                        x: 0.0,
                        y: 0.0,
                        z: v.turn,
                    },
                },
                covariance: twist_cov,
            },
        }
    }
}
