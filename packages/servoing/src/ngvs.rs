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

use serde::{Deserialize, Serialize};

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
    /// Uncertainty gate (0: off, or a model without heads): take a step only when its
    /// predicted gain (the gradient along the step) exceeds `confidence` × the heads' spread
    /// of it, else stop ([`NgvsStop::Uncertain`]); and with [`NgvsSelection::Confident`]
    /// the bound the end pose's gain must clear.
    pub confidence: f64,
    /// 3D NGVS (thesis §8.2): also step along the view axis by the gradient with respect to
    /// the distance (a distance-aware model, a robot that moves along the axis), within
    /// ±`max_distance`.
    pub distance: bool,
    /// How far along the view axis 3D NGVS may go from the PBVS pose, metres.
    pub max_distance: f64,
}

/// Which visited pose NGVS ends at.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum NgvsSelection {
    /// The thesis's rule: the highest accuracy predicted from the pose's own image.
    Own,
    /// The highest mean prediction over the images of every visited pose.
    Consensus,
    /// The highest lower confidence bound of the gain over the PBVS pose: per head the
    /// gain averaged over every visited pose's image, minus `confidence` × the heads'
    /// spread; the PBVS pose (gain 0) unless a visit's bound is above 0.
    Confident,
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
            confidence: 0.0,
            distance: false,
            max_distance: 0.02,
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
        finite("ngvs.max_distance", self.max_distance, true)?;
        if !(self.confidence.is_finite() && self.confidence >= 0.0) {
            return Err(ServoError::Config(format!(
                "ngvs.confidence {} must be a number >= 0 (0: no uncertainty gate)",
                self.confidence
            )));
        }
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
    /// The heads disagree on whether the next step gains (the uncertainty gate).
    Uncertain,
}

/// One visited pose.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct NgvsVisit {
    pub offset: [f64; 2],
    /// Along the view axis from the PBVS pose, metres (3D NGVS; 0 in the plane).
    pub distance: f64,
    pub predicted: f64,
    /// Per metre.
    pub gradient: [f64; 2],
    /// Mean prediction for this pose from every visited pose's image.
    pub consensus: f64,
    /// The lower confidence bound of its gain over the PBVS pose ([`NgvsSelection::Confident`]).
    pub confident_gain: f64,
}

#[derive(Debug, Clone, PartialEq)]
pub struct NgvsOutcome {
    /// The final offset (the best visit by `selection`) and its score.
    pub offset: [f64; 2],
    /// The final distance offset along the view axis, metres (3D NGVS).
    pub distance: f64,
    pub predicted: f64,
    /// The visits each rule picks (one of them is `offset`).
    pub own_best: [f64; 2],
    pub consensus_best: [f64; 2],
    pub confident_best: [f64; 2],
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
    if config.distance && !model.distance_aware() {
        return Err(ServoError::Config(
            "3D NGVS (ngvs.distance) needs a distance-aware accuracy model (displacement [N, 3])"
                .into(),
        ));
    }
    // [x, y, distance] from the PBVS pose, metres.
    let mut offset = [0.0, 0.0, 0.0];
    let mut visits: Vec<NgvsVisit> = Vec::new();
    let mut views: Vec<View> = Vec::new();
    let mut last_step: Option<[f64; 3]> = None;
    let mut reversed = 0;
    let stop = loop {
        let view = robot.view()?;
        let p = *predict_each(model, &view, &[[0.0, 0.0, 0.0]])?
            .first()
            .ok_or_else(|| ServoError::Model("no prediction for the zero displacement".into()))?;
        if !(p.accuracy.is_finite()
            && p.gradient.iter().all(|g| g.is_finite())
            && p.distance_gradient.is_finite())
        {
            return Err(ServoError::Model(format!("non-finite prediction {p:?}")));
        }
        visits.push(NgvsVisit {
            offset: [offset[0], offset[1]],
            distance: offset[2],
            predicted: p.accuracy,
            gradient: p.gradient,
            consensus: p.accuracy,
            confident_gain: 0.0,
        });
        views.push(view);
        report(
            on_step,
            Step::Ngvs {
                iteration: visits.len() - 1,
                offset: [offset[0], offset[1]],
                predicted: p.accuracy,
                gradient: p.gradient,
            },
        )?;
        // In model units: the gradient per unit and the step in units.
        let gz = if config.distance {
            p.distance_gradient * config.unit
        } else {
            0.0
        };
        let g = [p.gradient[0] * config.unit, p.gradient[1] * config.unit, gz];
        if (g[0] * g[0] + g[1] * g[1] + g[2] * g[2]).sqrt() < config.threshold {
            break NgvsStop::Converged;
        }
        if visits.len() > config.max_iterations {
            break NgvsStop::MaxIterations;
        }
        let step_units = g.map(|gi| (config.gain * gi).clamp(-config.clip, config.clip));
        let mut next = [
            offset[0] + step_units[0] * config.unit,
            offset[1] + step_units[1] * config.unit,
            (offset[2] + step_units[2] * config.unit)
                .clamp(-config.max_distance, config.max_distance),
        ];
        let r = next[0].hypot(next[1]);
        if r > config.max_radius {
            next[0] *= config.max_radius / r;
            next[1] *= config.max_radius / r;
        }
        let step = [
            next[0] - offset[0],
            next[1] - offset[1],
            next[2] - offset[2],
        ];
        let norm = |v: [f64; 3]| (v[0] * v[0] + v[1] * v[1] + v[2] * v[2]).sqrt();
        if norm(step) < 1e-6 {
            break NgvsStop::Boundary;
        }
        if config.confidence > 0.0 {
            let (gain, sigma) = p.step_gain(step);
            if gain <= config.confidence * sigma {
                break NgvsStop::Uncertain;
            }
        }
        if let Some(prev) = last_step {
            let cos = (prev[0] * step[0] + prev[1] * step[1] + prev[2] * step[2])
                / (norm(prev) * norm(step)).max(1e-12);
            reversed = if cos < -0.5 { reversed + 1 } else { 0 };
            if reversed >= config.reversals {
                break NgvsStop::Oscillation;
            }
        }
        // Back to where it has been before (not where it is: a small step is no oscillation).
        if visits[..visits.len() - 1].iter().any(|v| {
            norm([
                v.offset[0] - next[0],
                v.offset[1] - next[1],
                v.distance - next[2],
            ]) < config.revisit
        }) {
            break NgvsStop::Oscillation;
        }
        robot.offset_3d(next)?;
        offset = next;
        last_step = Some(step);
    };
    let own_best = *visits
        .iter()
        .max_by(|a, b| a.predicted.total_cmp(&b.predicted))
        .expect("at least one visit");
    if visits.len() > 1 {
        let targets: Vec<[f64; 3]> = visits
            .iter()
            .map(|v| [v.offset[0], v.offset[1], v.distance])
            .collect();
        let mut sums = vec![0.0; targets.len()];
        // Per visit and head: the gain over the PBVS pose, summed over the views.
        let mut head_gains: Vec<Vec<f64>> = vec![Vec::new(); targets.len()];
        for (view, from) in views.iter().zip(&targets) {
            let displacements: Vec<[f64; 3]> = targets
                .iter()
                .map(|t| [t[0] - from[0], t[1] - from[1], t[2] - from[2]])
                .collect();
            let predictions = predict_each(model, view, &displacements)?;
            for (sum, p) in sums.iter_mut().zip(&predictions) {
                if !p.accuracy.is_finite() {
                    return Err(ServoError::Model(format!("non-finite prediction {p:?}")));
                }
                *sum += p.accuracy;
            }
            let origin = predictions[0];
            for (gains, p) in head_gains.iter_mut().zip(&predictions) {
                let per_head = p.head_gains_over(&origin);
                if gains.is_empty() {
                    *gains = per_head;
                } else {
                    gains.iter_mut().zip(per_head).for_each(|(g, x)| *g += x);
                }
            }
        }
        let n = views.len() as f64;
        for ((visit, sum), gains) in visits.iter_mut().zip(sums).zip(head_gains) {
            visit.consensus = sum / n;
            let mean_gains: Vec<f64> = gains.iter().map(|g| g / n).collect();
            let mean = mean_gains.iter().sum::<f64>() / mean_gains.len().max(1) as f64;
            visit.confident_gain = mean - config.confidence * crate::spread(mean_gains);
        }
        visits[0].confident_gain = 0.0;
    }
    let consensus_best = *visits
        .iter()
        .max_by(|a, b| a.consensus.total_cmp(&b.consensus))
        .expect("at least one visit");
    let confident_best = *visits
        .iter()
        .max_by(|a, b| a.confident_gain.total_cmp(&b.confident_gain))
        .expect("at least one visit");
    let (best, score) = match config.selection {
        NgvsSelection::Consensus => (consensus_best, consensus_best.consensus),
        NgvsSelection::Own => (own_best, own_best.predicted),
        NgvsSelection::Confident => (confident_best, confident_best.consensus),
    };
    let best_3d = [best.offset[0], best.offset[1], best.distance];
    if best_3d != offset {
        robot.offset_3d(best_3d)?;
    }
    Ok(NgvsOutcome {
        offset: best.offset,
        distance: best.distance,
        predicted: score,
        own_best: own_best.offset,
        consensus_best: consensus_best.offset,
        confident_best: confident_best.offset,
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

    #[test]
    fn the_uncertainty_gate_stops_where_the_heads_disagree_on_the_step() {
        // Heads whose gradients spread by 300 per metre (3 per cm) disagree on every step
        // toward an optimum 1.2 cm away once its slope is under that.
        let cell = Rc::new(Cell::new([0.0, 0.0]));
        let mut robot = PlaneRobot::new([1.0, 0.0, 0.5]).sharing(cell.clone());
        let mut model = FieldModel::new([0.012, 0.0], cell.clone()).with_heads(300.0);
        let gated = NgvsConfig {
            confidence: 1.0,
            ..Default::default()
        };
        let out = ngvs(&mut robot, &mut model, &gated, &mut |_| go_on()).unwrap();
        assert_eq!(out.stop, NgvsStop::Uncertain, "{out:?}");
        assert_eq!(out.visits.len(), 1, "no step taken: {out:?}");
        assert!(robot.offsets.is_empty());
        // Agreeing heads climb as the thesis's rule does.
        robot.approach([1.0, 0.0, 0.5], 0.28).unwrap();
        let mut model = FieldModel::new([0.012, 0.0], cell.clone()).with_heads(1.0);
        let out = ngvs(&mut robot, &mut model, &gated, &mut |_| go_on()).unwrap();
        assert_eq!(out.stop, NgvsStop::Converged, "{out:?}");
        assert!((out.offset[0] - 0.012).abs() < 0.003, "{out:?}");
    }

    #[test]
    fn the_confident_pick_returns_to_the_pbvs_pose_unless_the_gain_is_sure() {
        let cell = Rc::new(Cell::new([0.0, 0.0]));
        let mut robot = PlaneRobot::new([1.0, 0.0, 0.5]).sharing(cell.clone());
        let config = NgvsConfig {
            selection: NgvsSelection::Confident,
            confidence: 2.0,
            ..Default::default()
        };
        let mut model = FieldModel::new([0.008, -0.012], cell.clone()).with_heads(1.0);
        let out = ngvs(&mut robot, &mut model, &config, &mut |_| go_on()).unwrap();
        let err = (out.offset[0] - 0.008).hypot(out.offset[1] + 0.012);
        assert!(err < 0.003, "{err} {out:?}");
        assert_eq!(out.confident_best, out.offset);
        // Heads spread by 60 per metre of displacement: 1.4 cm away they disagree by ~0.7,
        // more than any gain; the end pose is the PBVS pose.
        let mut model = FieldModel::new([0.008, -0.012], cell.clone()).with_heads(60.0);
        let ungated = NgvsConfig {
            confidence: 0.0,
            ..Default::default()
        };
        robot.approach([1.0, 0.0, 0.5], 0.28).unwrap();
        let climbed = ngvs(&mut robot, &mut model, &ungated, &mut |_| go_on()).unwrap();
        assert!(climbed.visits.len() > 2);
        let gated = NgvsConfig {
            confidence: 2.0,
            selection: NgvsSelection::Confident,
            threshold: ungated.threshold,
            ..Default::default()
        };
        robot.approach([1.0, 0.0, 0.5], 0.28).unwrap();
        let back = ngvs(&mut robot, &mut model, &gated, &mut |_| go_on()).unwrap();
        assert_eq!(back.offset, [0.0, 0.0], "{back:?}");
        assert_eq!(robot.current(), [0.0, 0.0]);
    }

    #[test]
    fn three_d_ngvs_needs_a_distance_aware_model() {
        let (mut robot, mut model) = setup([0.01, 0.0]);
        let config = NgvsConfig {
            distance: true,
            ..Default::default()
        };
        assert!(matches!(
            ngvs(&mut robot, &mut model, &config, &mut |_| go_on()),
            Err(ServoError::Config(m)) if m.contains("distance-aware")
        ));
    }
}
