//! Baseline: multi-step PBVS with nearest-Euclidean tracking (thesis §4.5, §4.6.4).
//!
//! A widest-region estimate seen from far away is off (perspective, partial views): the camera
//! approaches it, looks again, re-finds the same berry as the observation nearest the last
//! estimate, and repeats until the estimate stops moving.

use serde::Deserialize;

use crate::{OnStep, Result, Robot, ServoError, Step, finite, report};

#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct PbvsConfig {
    /// Camera to widest-region distance, metres.
    pub rho: f64,
    /// Converged when a re-observation moves the estimate less than this, metres.
    pub tolerance: f64,
    /// At most this many approaches.
    pub max_steps: usize,
    /// Tracking gate: the re-observed berry must be within this of the last estimate, metres.
    pub gate: f64,
}

impl Default for PbvsConfig {
    fn default() -> Self {
        PbvsConfig {
            rho: crate::RHO,
            tolerance: 0.002,
            max_steps: 5,
            gate: 0.03,
        }
    }
}

impl PbvsConfig {
    pub fn validate(&self) -> Result<()> {
        finite("pbvs.rho", self.rho, true)?;
        finite("pbvs.tolerance", self.tolerance, true)?;
        finite("pbvs.gate", self.gate, true)?;
        if self.max_steps == 0 {
            return Err(ServoError::Config("pbvs.max_steps must be >= 1".into()));
        }
        Ok(())
    }
}

#[derive(Debug, Clone, PartialEq)]
pub struct PbvsOutcome {
    /// The final widest-region estimate; the camera faces it at ρ.
    pub target: [f64; 3],
    /// Approaches made.
    pub steps: usize,
    /// Whether the last correction was under the tolerance (else `max_steps` ran out).
    pub converged: bool,
    /// The last correction, metres.
    pub last_correction: f64,
}

fn distance(a: &[f64; 3], b: &[f64; 3]) -> f64 {
    ((a[0] - b[0]).powi(2) + (a[1] - b[1]).powi(2) + (a[2] - b[2]).powi(2)).sqrt()
}

/// Index of the candidate nearest to `previous` if it lies within `gate` metres (thesis
/// §4.6.4: the same berry between two approaches is the nearest in 3D).
pub fn track(previous: &[f64; 3], candidates: &[[f64; 3]], gate: f64) -> Option<usize> {
    candidates
        .iter()
        .enumerate()
        .map(|(i, c)| (i, distance(previous, c)))
        .filter(|(_, d)| d.is_finite())
        .min_by(|a, b| a.1.total_cmp(&b.1))
        .filter(|(_, d)| *d <= gate)
        .map(|(i, _)| i)
}

/// Multi-step PBVS from a first widest-region estimate `initial` (fixed frame). Leaves the
/// camera facing the returned target at ρ, which is the origin for [`crate::gbs`] and
/// [`crate::ngvs`]. Errors: unreachable poses and a lost target come from the robot and
/// [`track`]; a `Break` from `on_step` cancels.
pub fn pbvs(
    robot: &mut dyn Robot,
    initial: [f64; 3],
    config: &PbvsConfig,
    on_step: &mut OnStep<'_>,
) -> Result<PbvsOutcome> {
    config.validate()?;
    if !initial.iter().all(|v| v.is_finite()) {
        return Err(ServoError::Robot(format!(
            "initial target {initial:?} is not finite"
        )));
    }
    let mut target = initial;
    for step in 1..=config.max_steps {
        robot.approach(target, config.rho)?;
        let seen = robot.observe()?;
        let Some(i) = track(&target, &seen.berries, config.gate) else {
            let nearest = seen
                .berries
                .iter()
                .map(|c| distance(&target, c))
                .min_by(|a, b| a.total_cmp(b))
                .map_or("none in view".to_string(), |d| format!("{d:.3} m"));
            return Err(ServoError::TargetLost {
                gate_m: config.gate,
                nearest,
            });
        };
        let next = seen.berries[i];
        let correction = distance(&target, &next);
        report(
            on_step,
            Step::Pbvs {
                iteration: step,
                target,
                correction,
            },
        )?;
        if correction < config.tolerance {
            return Ok(PbvsOutcome {
                target,
                steps: step,
                converged: true,
                last_correction: correction,
            });
        }
        target = next;
        if step == config.max_steps {
            // Out of steps: face the latest estimate anyway, it is the best one there is.
            robot.approach(target, config.rho)?;
            return Ok(PbvsOutcome {
                target,
                steps: step + 1,
                converged: false,
                last_correction: correction,
            });
        }
    }
    unreachable!("the loop returns on its last step")
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::testing::{PlaneRobot, go_on};

    #[test]
    fn track_picks_nearest_within_gate() {
        let c = [[0.0, 0.0, 0.0], [0.1, 0.0, 0.0], [0.02, 0.0, 0.0]];
        assert_eq!(track(&[0.03, 0.0, 0.0], &c, 0.05), Some(2));
        assert_eq!(track(&[0.5, 0.0, 0.0], &c, 0.05), None);
        assert_eq!(track(&[0.0; 3], &[], 1.0), None);
        assert_eq!(track(&[0.0; 3], &[[f64::NAN, 0.0, 0.0]], 1.0), None);
    }

    #[test]
    fn converges_when_estimates_improve_with_approach() {
        // The robot's estimate error halves each time it gets closer (perspective).
        let mut robot = PlaneRobot::new([1.0, 0.0, 0.5]).with_estimate_error(0.02);
        let mut steps = Vec::new();
        let out = pbvs(
            &mut robot,
            [1.03, 0.0, 0.5],
            &PbvsConfig {
                max_steps: 8,
                ..Default::default()
            },
            &mut |s: &Step| {
                steps.push(s.clone());
                go_on()
            },
        )
        .unwrap();
        assert!(out.converged);
        // Converged: the last correction (half the remaining error) is under 2 mm.
        assert!(distance(&out.target, &[1.0, 0.0, 0.5]) < 0.003, "{out:?}");
        assert!(out.steps >= 3, "{out:?}");
        assert_eq!(steps.len(), out.steps);
        assert_eq!(robot.approached.last(), Some(&out.target));
    }

    #[test]
    fn tracks_the_right_berry_among_neighbours() {
        let mut robot = PlaneRobot::new([1.0, 0.0, 0.5])
            .with_estimate_error(0.01)
            .with_others(vec![[1.0, 0.04, 0.5], [1.0, -0.035, 0.52]]);
        let out = pbvs(
            &mut robot,
            [1.02, 0.0, 0.5],
            &PbvsConfig::default(),
            &mut |_| go_on(),
        )
        .unwrap();
        assert!(out.converged);
        assert!(distance(&out.target, &[1.0, 0.0, 0.5]) < 0.003, "{out:?}");
    }

    #[test]
    fn lost_target_and_unreachable_are_errors() {
        let mut robot = PlaneRobot::new([1.0, 0.0, 0.5]);
        let err = pbvs(
            &mut robot,
            [1.2, 0.0, 0.5],
            &PbvsConfig::default(),
            &mut |_| go_on(),
        );
        assert!(matches!(err, Err(ServoError::TargetLost { .. })), "{err:?}");
        let mut robot = PlaneRobot::new([1.0, 0.0, 0.5]).unreachable();
        let err = pbvs(
            &mut robot,
            [1.0, 0.0, 0.5],
            &PbvsConfig::default(),
            &mut |_| go_on(),
        );
        assert!(matches!(err, Err(ServoError::Unreachable(_))), "{err:?}");
    }

    #[test]
    fn cancel_and_bad_config() {
        let mut robot = PlaneRobot::new([1.0, 0.0, 0.5]).with_estimate_error(0.02);
        let err = pbvs(
            &mut robot,
            [1.0, 0.0, 0.5],
            &PbvsConfig::default(),
            &mut |_| std::ops::ControlFlow::Break(()),
        );
        assert!(matches!(err, Err(ServoError::Cancelled)));
        let bad = PbvsConfig {
            rho: f64::NAN,
            ..Default::default()
        };
        assert!(matches!(
            pbvs(&mut robot, [1.0, 0.0, 0.5], &bad, &mut |_| go_on()),
            Err(ServoError::Config(_))
        ));
        assert!(
            pbvs(
                &mut robot,
                [f64::INFINITY, 0.0, 0.5],
                &PbvsConfig::default(),
                &mut |_| go_on()
            )
            .is_err()
        );
    }

    #[test]
    fn stops_after_max_steps_facing_latest_estimate() {
        // An estimate that never settles (error does not shrink).
        let mut robot = PlaneRobot::new([1.0, 0.0, 0.5])
            .with_estimate_error(0.01)
            .no_shrink();
        let config = PbvsConfig {
            max_steps: 3,
            ..Default::default()
        };
        let out = pbvs(&mut robot, [1.0, 0.0, 0.5], &config, &mut |_| go_on()).unwrap();
        assert!(!out.converged);
        assert_eq!(robot.approached.len(), 4);
        assert_eq!(robot.approached.last(), Some(&out.target));
    }
}
