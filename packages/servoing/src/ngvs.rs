//! Improvement 2: network gradient visual servoing (thesis §4.6.6, Algorithm 3).
//!
//! At each pose the model's gradient at zero displacement says which way the accuracy grows;
//! the camera steps that way (Eq. 4-4, scaled by `gain` and clipped to ±`clip` per axis in the
//! model's displacement unit), until the gradient is small. The thesis's final pose is the
//! visited one with the highest predicted accuracy; oscillation (steps that keep reversing or
//! revisit a position) ends the loop early.
//!
//! Choosing the maximum of a handful of noisy predictions favours the one the model overrates
//! most (the winner's curse): with the model's ~0.1 RMSE it often leaves a good PBVS pose for a
//! worse one. [`NgvsSelection::Consensus`] scores every visited pose by the mean prediction of
//! all the images taken on the way (image i predicts pose j at displacement p_j - p_i), which
//! averages image noise out; [`NgvsSelection::Own`] is the thesis's rule and the default: on
//! the simulator (servo_eval, 40 berries, two models) the consensus ended 0.01 lower, as the
//! model's errors at displacements of a centimetre outweigh its image-to-image noise.

use serde::Deserialize;

use crate::model::predict_each;
use crate::{
    AccuracyModel, DISPLACEMENT_UNIT_M, OnStep, Result, Robot, ServoError, Step, View, finite,
    report,
};

#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct NgvsConfig {
    /// Step = gain × gradient, both in the model's unit (`unit` metres); Eq. 4-4 has gain 1.
    pub gain: f64,
    /// Per-axis clip of the step, in `unit`s (thesis: ±3).
    pub clip: f64,
    /// Stop when |d accuracy / d displacement| (per `unit`) falls under this.
    pub threshold: f64,
    /// At most this many gradient steps.
    pub max_iterations: usize,
    /// The camera stays within this radius of the PBVS pose, metres (the model's training
    /// range; beyond it the gradient means nothing).
    pub max_radius: f64,
    /// Oscillation: this many consecutive steps that reverse direction (cosine < -0.5) ...
    pub reversals: usize,
    /// ... or a step landing within this of an earlier position, metres.
    pub revisit: f64,
    /// The model's displacement unit, metres.
    pub unit: f64,
    /// How the final pose is chosen among the visited ones.
    pub selection: NgvsSelection,
}

/// Which visited pose NGVS ends at.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum NgvsSelection {
    /// The thesis's rule: the highest accuracy predicted from the pose's own image.
    Own,
    /// The highest mean prediction over the images of every visited pose.
    Consensus,
}

impl Default for NgvsConfig {
    fn default() -> Self {
        NgvsConfig {
            gain: 1.0,
            clip: 3.0,
            threshold: 0.02,
            max_iterations: 12,
            max_radius: 0.03,
            reversals: 2,
            revisit: 0.0005,
            unit: DISPLACEMENT_UNIT_M,
            selection: NgvsSelection::Own,
        }
    }
}

impl NgvsConfig {
    pub fn validate(&self) -> Result<()> {
        finite("ngvs.gain", self.gain, true)?;
        finite("ngvs.clip", self.clip, true)?;
        finite("ngvs.threshold", self.threshold, true)?;
        finite("ngvs.max_radius", self.max_radius, true)?;
        finite("ngvs.revisit", self.revisit, false)?;
        finite("ngvs.unit", self.unit, true)?;
        if self.max_iterations == 0 || self.reversals == 0 {
            return Err(ServoError::Config(
                "ngvs.max_iterations and ngvs.reversals must be >= 1".into(),
            ));
        }
        Ok(())
    }
}

/// Why the loop ended.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum NgvsStop {
    /// The gradient fell under the threshold.
    Converged,
    Oscillation,
    MaxIterations,
    /// The step would leave `max_radius` (clamped to it, and it did not move).
    Boundary,
}

/// One visited pose.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct NgvsVisit {
    pub offset: [f64; 2],
    pub predicted: f64,
    /// Per metre.
    pub gradient: [f64; 2],
    /// Mean prediction for this pose from every visited pose's image.
    pub consensus: f64,
}

#[derive(Debug, Clone, PartialEq)]
pub struct NgvsOutcome {
    /// The final offset (the best visit by `selection`) and its score.
    pub offset: [f64; 2],
    pub predicted: f64,
    /// The visits each rule picks (one of them is `offset`).
    pub own_best: [f64; 2],
    pub consensus_best: [f64; 2],
    pub stop: NgvsStop,
    /// Every pose in visiting order (the first is the PBVS pose).
    pub visits: Vec<NgvsVisit>,
}

/// From the PBVS pose (offset origin): Algorithm 3, then move to the best predicted visit.
pub fn ngvs(
    robot: &mut dyn Robot,
    model: &mut dyn AccuracyModel,
    config: &NgvsConfig,
    on_step: &mut OnStep<'_>,
) -> Result<NgvsOutcome> {
    config.validate()?;
    let mut offset = [0.0, 0.0];
    let mut visits: Vec<NgvsVisit> = Vec::new();
    let mut views: Vec<View> = Vec::new();
    let mut last_step: Option<[f64; 2]> = None;
    let mut reversed = 0;
    let stop = loop {
        let view = robot.view()?;
        let p = *model
            .predict(&view, &[[0.0, 0.0]])?
            .first()
            .ok_or_else(|| ServoError::Model("no prediction for the zero displacement".into()))?;
        if !(p.accuracy.is_finite() && p.gradient.iter().all(|g| g.is_finite())) {
            return Err(ServoError::Model(format!("non-finite prediction {p:?}")));
        }
        visits.push(NgvsVisit {
            offset,
            predicted: p.accuracy,
            gradient: p.gradient,
            consensus: p.accuracy,
        });
        views.push(view);
        report(
            on_step,
            Step::Ngvs {
                iteration: visits.len() - 1,
                offset,
                predicted: p.accuracy,
                gradient: p.gradient,
            },
        )?;
        // In model units: the gradient per unit and the step in units.
        let g = [p.gradient[0] * config.unit, p.gradient[1] * config.unit];
        if g[0].hypot(g[1]) < config.threshold {
            break NgvsStop::Converged;
        }
        if visits.len() > config.max_iterations {
            break NgvsStop::MaxIterations;
        }
        let step_units = g.map(|gi| (config.gain * gi).clamp(-config.clip, config.clip));
        let mut next = [
            offset[0] + step_units[0] * config.unit,
            offset[1] + step_units[1] * config.unit,
        ];
        let r = next[0].hypot(next[1]);
        if r > config.max_radius {
            next = next.map(|v| v * config.max_radius / r);
        }
        let step = [next[0] - offset[0], next[1] - offset[1]];
        if step[0].hypot(step[1]) < 1e-6 {
            break NgvsStop::Boundary;
        }
        if let Some(prev) = last_step {
            let cos = (prev[0] * step[0] + prev[1] * step[1])
                / (prev[0].hypot(prev[1]) * step[0].hypot(step[1])).max(1e-12);
            reversed = if cos < -0.5 { reversed + 1 } else { 0 };
            if reversed >= config.reversals {
                break NgvsStop::Oscillation;
            }
        }
        // Back to where it has been before (not where it is: a small step is no oscillation).
        if visits[..visits.len() - 1]
            .iter()
            .any(|v| (v.offset[0] - next[0]).hypot(v.offset[1] - next[1]) < config.revisit)
        {
            break NgvsStop::Oscillation;
        }
        robot.offset(next)?;
        offset = next;
        last_step = Some(step);
    };
    let own_best = *visits
        .iter()
        .max_by(|a, b| a.predicted.total_cmp(&b.predicted))
        .expect("at least one visit");
    if visits.len() > 1 {
        let targets: Vec<[f64; 2]> = visits.iter().map(|v| v.offset).collect();
        let mut sums = vec![0.0; targets.len()];
        for (view, from) in views.iter().zip(&targets) {
            let displacements: Vec<[f64; 2]> = targets
                .iter()
                .map(|t| [t[0] - from[0], t[1] - from[1]])
                .collect();
            let predictions = predict_each(model, view, &displacements)?;
            for (sum, p) in sums.iter_mut().zip(&predictions) {
                if !p.accuracy.is_finite() {
                    return Err(ServoError::Model(format!("non-finite prediction {p:?}")));
                }
                *sum += p.accuracy;
            }
        }
        for (visit, sum) in visits.iter_mut().zip(sums) {
            visit.consensus = sum / views.len() as f64;
        }
    }
    let consensus_best = *visits
        .iter()
        .max_by(|a, b| a.consensus.total_cmp(&b.consensus))
        .expect("at least one visit");
    let (best, score) = match config.selection {
        NgvsSelection::Consensus => (consensus_best, consensus_best.consensus),
        NgvsSelection::Own => (own_best, own_best.predicted),
    };
    if best.offset != offset {
        robot.offset(best.offset)?;
    }
    Ok(NgvsOutcome {
        offset: best.offset,
        predicted: score,
        own_best: own_best.offset,
        consensus_best: consensus_best.offset,
        stop,
        visits,
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::testing::{FieldModel, PlaneRobot, go_on};
    use std::cell::Cell;
    use std::rc::Rc;

    fn setup(optimum: [f64; 2]) -> (PlaneRobot, FieldModel) {
        let cell = Rc::new(Cell::new([0.0, 0.0]));
        (
            PlaneRobot::new([1.0, 0.0, 0.5]).sharing(cell.clone()),
            FieldModel::new(optimum, cell),
        )
    }

    #[test]
    fn climbs_to_the_optimum_and_reports_each_step() {
        let (mut robot, mut model) = setup([0.008, -0.012]);
        let mut seen = 0;
        let out = ngvs(&mut robot, &mut model, &NgvsConfig::default(), &mut |s| {
            assert!(matches!(s, Step::Ngvs { .. }));
            seen += 1;
            go_on()
        })
        .unwrap();
        assert_eq!(out.stop, NgvsStop::Converged, "{out:?}");
        let err = (out.offset[0] - 0.008).hypot(out.offset[1] + 0.012);
        assert!(err < 0.003, "{err} {out:?}");
        assert_eq!(seen, out.visits.len());
        assert!(out.visits.len() > 2);
        assert_eq!(robot.current(), out.offset);
    }

    #[test]
    fn oscillation_ends_at_the_best_visit() {
        // A huge gain makes every step overshoot: the steps reverse and the loop must stop
        // there and take the best predicted visit.
        let (mut robot, mut model) = setup([0.004, 0.0]);
        let config = NgvsConfig {
            gain: 40.0,
            clip: 1.5,
            threshold: 1e-6,
            max_radius: 0.05,
            selection: NgvsSelection::Own,
            ..Default::default()
        };
        let out = ngvs(&mut robot, &mut model, &config, &mut |_| go_on()).unwrap();
        assert_eq!(out.stop, NgvsStop::Oscillation, "{out:?}");
        assert_eq!(out.own_best, out.offset);
        let best = out
            .visits
            .iter()
            .map(|v| v.predicted)
            .fold(f64::MIN, f64::max);
        assert_eq!(out.predicted, best);
        assert_eq!(robot.current(), out.offset);
    }

    #[test]
    fn stays_inside_the_radius() {
        let (mut robot, mut model) = setup([0.03, 0.0]);
        let config = NgvsConfig {
            max_radius: 0.01,
            ..Default::default()
        };
        let out = ngvs(&mut robot, &mut model, &config, &mut |_| go_on()).unwrap();
        for v in &out.visits {
            assert!(v.offset[0].hypot(v.offset[1]) <= 0.01 + 1e-12);
        }
        assert!(matches!(
            out.stop,
            NgvsStop::Boundary | NgvsStop::Oscillation | NgvsStop::MaxIterations
        ));
    }

    #[test]
    fn cancel_model_failure_and_bad_config() {
        let (mut robot, mut model) = setup([0.01, 0.0]);
        let err = ngvs(&mut robot, &mut model, &NgvsConfig::default(), &mut |_| {
            std::ops::ControlFlow::Break(())
        });
        assert!(matches!(err, Err(ServoError::Cancelled)));
        assert!(robot.offsets.is_empty(), "cancelled before any motion");
        let (mut robot, model) = setup([0.01, 0.0]);
        let mut model = model.nan();
        assert!(matches!(
            ngvs(&mut robot, &mut model, &NgvsConfig::default(), &mut |_| {
                go_on()
            }),
            Err(ServoError::Model(_))
        ));
        let bad = NgvsConfig {
            clip: -1.0,
            ..Default::default()
        };
        assert!(matches!(
            ngvs(&mut robot, &mut model, &bad, &mut |_| go_on()),
            Err(ServoError::Config(_))
        ));
    }

    /// Every prediction made from the first (PBVS) pose's image reads `bias` too high, as a
    /// model does on an image it overrates.
    struct Overrated {
        inner: FieldModel,
        bias: f64,
        calls_from_origin: usize,
    }

    impl AccuracyModel for Overrated {
        fn predict(&mut self, view: &View, d: &[[f64; 2]]) -> Result<Vec<crate::Prediction>> {
            let origin = view.rgb[..8].iter().all(|&b| b == 0);
            let mut p = self.inner.predict(view, d)?;
            if origin {
                self.calls_from_origin += 1;
                p.iter_mut().for_each(|p| p.accuracy += self.bias);
            }
            Ok(p)
        }
    }

    #[test]
    fn consensus_outvotes_an_overrated_image() {
        let (mut robot, inner) = setup([0.008, -0.012]);
        let mut model = Overrated {
            inner,
            bias: 0.9,
            calls_from_origin: 0,
        };
        let config = NgvsConfig {
            selection: NgvsSelection::Consensus,
            ..Default::default()
        };
        let out = ngvs(&mut robot, &mut model, &config, &mut |_| go_on()).unwrap();
        // The thesis's rule believes the overrated image and would stay at the PBVS pose ...
        assert_eq!(out.own_best, [0.0, 0.0], "{out:?}");
        // ... the other images outvote it: the end pose is near the true optimum.
        let err = (out.offset[0] - 0.008).hypot(out.offset[1] + 0.012);
        assert!(err < 0.003, "{err} {out:?}");
        assert_eq!(robot.current(), out.offset);
        // The origin image was asked once on the way and once for the consensus.
        assert_eq!(model.calls_from_origin, 2);
    }
}
