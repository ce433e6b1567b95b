//! The navigation logic of `base_driver`, without DDS: a goal is checked against the aisle,
//! then driven on odometry with [`mobile_base::GoToController`] until within tolerance,
//! cancelled, blocked (no progress) or silent odometry. [`node`] is the node's component.

pub mod node;

use mobile_base::{BaseLimits, GoToController, Pose2, Twist2};
use serde::{Deserialize, Serialize};

/// The aisle the base may drive in: a rectangle of `odom`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Aisle {
    pub x: [f64; 2],
    pub y: [f64; 2],
}

impl Aisle {
    pub fn contains(&self, p: [f64; 2]) -> bool {
        (self.x[0]..=self.x[1]).contains(&p[0]) && (self.y[0]..=self.y[1]).contains(&p[1])
    }
}

#[derive(Debug, Clone, Copy, PartialEq)]
pub struct NavConfig {
    pub aisle: Aisle,
    pub tolerance: f64,
    /// Abort when the distance to the goal has not shrunk by 1 cm for this long (s).
    pub stall_timeout: f64,
    /// Abort when /odom is older than this (s).
    pub odom_timeout: f64,
    pub limits: BaseLimits,
}

/// Why a navigation ended.
#[derive(Debug, Clone, PartialEq)]
pub enum NavEnd {
    Arrived,
    Aborted(String),
}

/// One navigation goal being driven.
#[derive(Debug, Clone)]
pub struct Navigation {
    pub goal: [f64; 2],
    started: f64,
    best: f64,
    best_at: f64,
}

impl Navigation {
    /// A goal, refused (with the reason) when it leaves the aisle or is not finite.
    pub fn start(goal: [f64; 2], config: &NavConfig, now: f64) -> Result<Navigation, String> {
        if !goal.iter().all(|v| v.is_finite()) {
            return Err(format!("goal {goal:?} is not finite"));
        }
        if !config.aisle.contains(goal) {
            return Err(format!(
                "goal ({:.2}, {:.2}) leaves the aisle x {:?}, y {:?} (odom)",
                goal[0], goal[1], config.aisle.x, config.aisle.y
            ));
        }
        Ok(Navigation {
            goal,
            started: now,
            best: f64::INFINITY,
            best_at: now,
        })
    }

    pub fn elapsed(&self, now: f64) -> f64 {
        now - self.started
    }

    /// The command for this tick, or how the goal ended. `odom_age`: seconds since the last
    /// /odom.
    pub fn step(
        &mut self,
        at: &Pose2,
        odom_age: f64,
        config: &NavConfig,
        now: f64,
    ) -> Result<Twist2, NavEnd> {
        if odom_age > config.odom_timeout {
            return Err(NavEnd::Aborted(format!(
                "no /odom for {odom_age:.1} s: stopped"
            )));
        }
        let distance = (self.goal[0] - at.x).hypot(self.goal[1] - at.y);
        if distance + 0.01 < self.best {
            self.best = distance;
            self.best_at = now;
        } else if now - self.best_at > config.stall_timeout {
            return Err(NavEnd::Aborted(format!(
                "blocked: {distance:.2} m from the goal, no progress for {:.1} s",
                now - self.best_at
            )));
        }
        let controller = GoToController {
            tolerance: config.tolerance,
            ..GoToController::default()
        };
        controller
            .command(at, self.goal, &config.limits)
            .ok_or(NavEnd::Arrived)
    }

    pub fn distance(&self, at: &Pose2) -> f64 {
        (self.goal[0] - at.x).hypot(self.goal[1] - at.y)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use mobile_base::{BaseDriver, OdometryNoise};

    fn config() -> NavConfig {
        NavConfig {
            aisle: Aisle {
                x: [-1.0, 1.0],
                y: [-10.0, 10.0],
            },
            tolerance: 0.01,
            stall_timeout: 2.0,
            odom_timeout: 0.5,
            limits: BaseLimits::default(),
        }
    }

    #[test]
    fn a_goal_outside_the_aisle_is_refused_with_a_reason() {
        let e = Navigation::start([3.0, 0.0], &config(), 0.0).unwrap_err();
        assert!(e.contains("leaves the aisle"), "{e}");
        assert!(Navigation::start([f64::NAN, 0.0], &config(), 0.0).is_err());
    }

    #[test]
    fn the_base_arrives_within_tolerance() {
        let c = config();
        let mut base = BaseDriver::new(c.limits, OdometryNoise::default(), 1).unwrap();
        let mut nav = Navigation::start([0.0, 2.0], &c, 0.0).unwrap();
        let mut now = 0.0;
        let end = loop {
            match nav.step(&base.odometry(), 0.0, &c, now) {
                Ok(t) => base.command(t, now).unwrap(),
                Err(e) => break e,
            }
            base.step(0.02, now);
            now += 0.02;
            assert!(now < 20.0, "never arrived");
        };
        assert_eq!(end, NavEnd::Arrived);
        assert!(nav.distance(&base.odometry()) < 0.011);
    }

    #[test]
    fn a_blocked_base_aborts_and_silent_odometry_stops_it() {
        let c = config();
        let mut nav = Navigation::start([0.0, 2.0], &c, 0.0).unwrap();
        let stuck = Pose2::default();
        let mut now = 0.0;
        let end = loop {
            if let Err(e) = nav.step(&stuck, 0.0, &c, now) {
                break e;
            }
            now += 0.1;
        };
        match end {
            NavEnd::Aborted(r) => assert!(r.contains("blocked"), "{r}"),
            e => panic!("{e:?}"),
        }
        assert!(now > 2.0 && now < 2.5);
        let mut nav = Navigation::start([0.0, 2.0], &c, 0.0).unwrap();
        match nav.step(&stuck, 1.0, &c, 0.0) {
            Err(NavEnd::Aborted(r)) => assert!(r.contains("/odom"), "{r}"),
            e => panic!("{e:?}"),
        }
    }
}
