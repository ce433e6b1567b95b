//! The sim node's parameters: the world, the start pose and the sensor schedule are built
//! once (read-only); the pace, the noise, the compression and the arm's trajectory
//! constraints are live.

use mobile_base::BaseLimits;
use node_runtime::NodeParams;
use serde::{Deserialize, Serialize};
use sim::world::WorldParams;

#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Params {
    /// World seed (same seed, same world).
    pub seed: i64,
    pub plants_per_row: i64,
    pub occlusion: f64,
    pub light: f64,
    /// Relative frequencies of ripe, unripe, affected berries.
    pub class_mix: Vec<f64>,
    /// The world's look: `fixed` (the default; every committed model saw it), `randomised`
    /// or `shifted` (drawn from the seed, `sim::look`).
    pub appearance: String,
    /// Colour and depth frame rate, Hz of sim time.
    pub camera_rate_hz: f64,
    /// Pace: sim seconds per wall second; 0 runs as fast as possible.
    pub rate_factor: f64,
    pub joint_state_rate_hz: f64,
    pub spectrometer_rate_hz: f64,
    pub publish_compressed: bool,
    pub jpeg_quality: i64,
    /// Thesis Table 5.1 camera noise.
    pub noise: bool,
    /// FollowJointTrajectory constraints (JTC's `constraints.<joint>.trajectory/goal`, `goal_time`).
    pub path_tolerance: f64,
    pub goal_tolerance: f64,
    pub goal_time: f64,
    /// Streamed commands on /arm_controller/joint_trajectory older than this stop the arm
    /// (JTC's `cmd_timeout`), s; 0 = never.
    pub command_timeout: f64,
    /// Start with the camera facing this berry (index in the world) instead of at home; -1 = home.
    pub start_facing_berry: i64,
    /// Camera distance from that berry's widest region, metres.
    pub start_distance: f64,
    /// `/cmd_vel` carries geometry_msgs/TwistStamped (Nav2's `enable_stamped_cmd_vel`)
    /// instead of Twist.
    pub cmd_vel_stamped: bool,
    /// `/odom` and TF `odom → base_footprint` rate, Hz of sim time.
    pub odom_rate_hz: f64,
    /// The base's speed (m/s) and acceleration (m/s²) limits (urdf/README.md), and how long
    /// `/cmd_vel` may go silent before the base stops (s).
    pub base_max_speed: f64,
    pub base_max_acceleration: f64,
    pub base_watchdog: f64,
}

impl Default for Params {
    fn default() -> Self {
        let w = WorldParams::default();
        Params {
            seed: 1,
            plants_per_row: w.plants_per_row as i64,
            occlusion: w.occlusion,
            light: w.light,
            class_mix: w.class_mix.to_vec(),
            appearance: w.appearance.name().to_owned(),
            camera_rate_hz: 30.0,
            rate_factor: 1.0,
            joint_state_rate_hz: 50.0,
            spectrometer_rate_hz: 10.0,
            publish_compressed: true,
            jpeg_quality: 80,
            noise: true,
            path_tolerance: 0.2,
            goal_tolerance: 0.02,
            goal_time: 2.0,
            command_timeout: 0.5,
            start_facing_berry: -1,
            start_distance: 0.30,
            cmd_vel_stamped: false,
            odom_rate_hz: 30.0,
            base_max_speed: BaseLimits::default().max_speed,
            base_max_acceleration: BaseLimits::default().max_acceleration,
            base_watchdog: BaseLimits::default().watchdog,
        }
    }
}

impl Params {
    pub fn base_limits(&self) -> BaseLimits {
        BaseLimits {
            max_speed: self.base_max_speed,
            max_acceleration: self.base_max_acceleration,
            watchdog: self.base_watchdog,
            ..BaseLimits::default()
        }
    }

    pub fn world(&self) -> WorldParams {
        let mix = |i: usize| self.class_mix.get(i).copied().unwrap_or(0.0);
        WorldParams {
            plants_per_row: self.plants_per_row.clamp(0, u32::MAX as i64) as u32,
            occlusion: self.occlusion,
            light: self.light,
            class_mix: [mix(0), mix(1), mix(2)],
            // validate() refuses a name that is not one.
            appearance: self.appearance.parse().unwrap_or_default(),
            ..WorldParams::default()
        }
    }
}

impl NodeParams for Params {
    fn validate(&self) -> Result<(), String> {
        self.world().validate()?;
        self.appearance.parse::<sim::look::Appearance>()?;
        if self.class_mix.len() != 3 {
            return Err(format!(
                "class_mix needs 3 weights (ripe, unripe, affected), got {}",
                self.class_mix.len()
            ));
        }
        for (name, v) in [
            ("camera_rate_hz", self.camera_rate_hz),
            ("joint_state_rate_hz", self.joint_state_rate_hz),
            ("spectrometer_rate_hz", self.spectrometer_rate_hz),
            ("odom_rate_hz", self.odom_rate_hz),
        ] {
            if !(v > 0.0 && v <= 1000.0) {
                return Err(format!("{name} must be in (0, 1000], got {v}"));
            }
        }
        self.base_limits().validate()?;
        if self.rate_factor < 0.0 {
            return Err(format!(
                "rate_factor must be >= 0, got {}",
                self.rate_factor
            ));
        }
        if !(1..=100).contains(&self.jpeg_quality) {
            return Err(format!(
                "jpeg_quality must be 1..=100, got {}",
                self.jpeg_quality
            ));
        }
        Ok(())
    }

    fn descriptions() -> &'static [(&'static str, &'static str)] {
        &[
            ("seed", "world seed: the same seed builds the same world"),
            (
                "rate_factor",
                "sim seconds per wall second; 0 = as fast as possible",
            ),
            ("camera_rate_hz", "colour/depth rate in sim time"),
            (
                "appearance",
                "the world's look: fixed, randomised or shifted (domain randomisation)",
            ),
        ]
    }

    /// The world (seed, plants, occlusion, light, classes), the start pose and the sensor
    /// schedule are built once, at start.
    fn read_only() -> &'static [&'static str] {
        &[
            "seed",
            "plants_per_row",
            "occlusion",
            "light",
            "class_mix",
            "appearance",
            "start_facing_berry",
            "start_distance",
            "camera_rate_hz",
            "joint_state_rate_hz",
            "spectrometer_rate_hz",
            "cmd_vel_stamped",
            "odom_rate_hz",
            "base_max_speed",
            "base_max_acceleration",
            "base_watchdog",
        ]
    }
}

/// The next time a sensor of `rate_hz` is due after firing at `now` for `due`: one period
/// after `due`, not after `now`, so the 10 ms control tick does not stretch the period (30 Hz
/// used to come out as 25 Hz: every 4th tick); after a stall longer than a period it restarts
/// from `now` instead of bursting to catch up.
pub fn next_due(due: f64, now: f64, rate_hz: f64) -> f64 {
    let period = 1.0 / rate_hz;
    let next = due + period;
    if next + period < now {
        now + period
    } else {
        next
    }
}

#[cfg(test)]
mod schedule_tests {
    use super::*;
    use crate::node::TICK;

    #[test]
    fn sensors_keep_their_rate_on_the_control_tick() {
        for rate in [30.0, 15.0, 50.0, 7.0] {
            let (mut due, mut fired) = (0.0, 0);
            for tick in 0..1000 {
                let now = tick as f64 * TICK;
                if now >= due {
                    due = next_due(due, now, rate);
                    fired += 1;
                }
            }
            // 10 s of sim time.
            let want = (10.0 * rate) as i64;
            assert!(
                (fired as i64 - want).abs() <= 1,
                "{rate} Hz fired {fired} times in 10 s"
            );
        }
        // After a stall the schedule restarts instead of bursting.
        assert_eq!(next_due(0.0, 5.0, 30.0), 5.0 + 1.0 / 30.0);
    }
}

#[cfg(test)]
mod appearance_tests {
    use super::*;

    #[test]
    fn the_appearance_reaches_the_world_and_a_bad_one_is_refused_by_name() {
        let params = Params {
            appearance: "shifted".into(),
            ..Params::default()
        };
        assert!(params.validate().is_ok());
        assert_eq!(params.world().appearance, sim::look::Appearance::Shifted);
        assert_eq!(
            Params::default().world().appearance,
            sim::look::Appearance::Fixed
        );
        let bad = Params {
            appearance: "glossy".into(),
            ..Params::default()
        };
        let e = bad.validate().unwrap_err();
        assert!(e.contains("glossy") && e.contains("randomised"), "{e}");
    }
}
