//! Improvement 1: grid-based solution (thesis §4.6.5). One image, a fixed grid of
//! displacements through the accuracy model in one batch, move to the best predicted.

use serde::Deserialize;

use crate::model::predict_each;
use crate::{AccuracyModel, OnStep, Result, Robot, ServoError, Step, finite, report};

/// Displacements tried, best predicted first, before GBS gives up on reaching one.
pub const GBS_MAX_TRIES: usize = 10;

#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct GbsConfig {
    /// Half range of the grid along optical x (the thesis's Δx), metres. The default is
    /// ±1.2 cm, not the thesis's ±3.2 × ±3.9 cm: the grid-scan data cover only positions whose
    /// aim stays on the berry, and beyond that the model extrapolates (servo_eval, 60 berries:
    /// mean accuracy 0.681 with the thesis's grid, 0.857 with this one, baseline 0.864).
    pub half_x: f64,
    /// Half range along optical y (the thesis's Δz), metres.
    pub half_y: f64,
    /// Grid points along x and y (thesis: 320 in all).
    pub nx: usize,
    pub ny: usize,
    /// 3D GBS (beyond the thesis): also `nz` distances over ±`half_z` metres along the view
    /// axis (a distance-aware model). `nz` = 1 with `half_z` = 0 is the thesis's plane.
    pub half_z: f64,
    pub nz: usize,
    /// Move only when the best displacement's predicted accuracy beats the prediction for
    /// staying (d = 0) by this much. The thesis always moves (-1: accuracies lie in [0, 1]);
    /// a margin near the model's error keeps a good PBVS pose instead of trading it for an
    /// overrated grid point. The default 0.1 was chosen on validation worlds (servo_eval
    /// --seed 7, 300 berries, GBS minus baseline: always moving −0.032, 0.05 −0.006, 0.08
    /// +0.001, 0.1 +0.002); the model's error (RMSE ~0.1) is as large as the gains it predicts.
    pub min_gain: f64,
    /// Uncertainty gate: rank the displacements by their predicted gain over staying minus
    /// `confidence` × the ensemble heads' spread of that gain (a lower confidence bound), and
    /// move only when the best bound clears `min_gain`. 0 (or a model without heads) is the
    /// plain rule above.
    pub confidence: f64,
}

impl Default for GbsConfig {
    fn default() -> Self {
        // 16 × 20 = 320 displacements (the thesis's count) over ±1.2 cm.
        GbsConfig {
            half_x: 0.012,
            half_y: 0.012,
            nx: 16,
            ny: 20,
            min_gain: 0.1,
            confidence: 0.0,
            half_z: 0.0,
            nz: 1,
        }
    }
}

impl GbsConfig {
    /// The thesis's grid: ±3.2 cm × ±3.9 cm, always moving.
    pub fn thesis() -> Self {
        GbsConfig {
            half_x: 0.032,
            half_y: 0.039,
            min_gain: -1.0,
            confidence: 0.0,
            ..GbsConfig::default()
        }
    }

    pub fn validate(&self) -> Result<()> {
        finite("gbs.half_x", self.half_x, true)?;
        finite("gbs.half_y", self.half_y, true)?;
        if !(self.min_gain.is_finite() && self.min_gain >= -1.0) {
            return Err(ServoError::Config(format!(
                "gbs.min_gain {} must be a number >= -1 (-1: always move)",
                self.min_gain
            )));
        }
        if !(self.confidence.is_finite() && self.confidence >= 0.0) {
            return Err(ServoError::Config(format!(
                "gbs.confidence {} must be a number >= 0 (0: no uncertainty gate)",
                self.confidence
            )));
        }
        if self.nx < 2 || self.ny < 2 || self.nz == 0 || self.nx * self.ny * self.nz > 100_000 {
            return Err(ServoError::Config(format!(
                "gbs grid {}x{}x{} must have 2..=100000 points with at least 2 per in-plane axis and 1 distance",
                self.nx, self.ny, self.nz
            )));
        }
        if !(self.half_z.is_finite() && self.half_z >= 0.0) || (self.nz > 1) != (self.half_z > 0.0)
        {
            return Err(ServoError::Config(format!(
                "gbs.half_z {} and gbs.nz {}: a distance range needs nz >= 2, and nz = 1 needs half_z = 0",
                self.half_z, self.nz
            )));
        }
        Ok(())
    }

    /// The in-plane grid, row-major over y then x, ends included.
    pub fn grid(&self) -> Vec<[f64; 2]> {
        let lin = |half: f64, n: usize, i: usize| -half + 2.0 * half * i as f64 / (n - 1) as f64;
        (0..self.ny)
            .flat_map(|j| {
                (0..self.nx)
                    .map(move |i| [lin(self.half_x, self.nx, i), lin(self.half_y, self.ny, j)])
            })
            .collect()
    }

    /// The in-plane grid at each distance (one distance, 0, for the thesis's plane).
    pub fn grid_3d(&self) -> Vec<[f64; 3]> {
        let plane = self.grid();
        let distances: Vec<f64> = if self.nz == 1 {
            vec![0.0]
        } else {
            (0..self.nz)
                .map(|k| -self.half_z + 2.0 * self.half_z * k as f64 / (self.nz - 1) as f64)
                .collect()
        };
        distances
            .iter()
            .flat_map(|z| plane.iter().map(move |p| [p[0], p[1], *z]))
            .collect()
    }
}

#[derive(Debug, Clone, PartialEq)]
pub struct GbsOutcome {
    /// The offset moved to (from the PBVS pose) and its predicted accuracy.
    pub offset: [f64; 2],
    /// Along the view axis (3D GBS; 0 in the plane).
    pub distance: f64,
    pub predicted: f64,
    /// The model's accuracy for every grid displacement, in [`GbsConfig::grid_3d`] order.
    pub grid: Vec<([f64; 3], f64)>,
    /// The prediction for staying at the PBVS pose.
    pub stay: f64,
    /// The moved-to displacement's predicted gain over staying and the heads' spread of it
    /// (0, 0 when it stayed).
    pub gain: f64,
    pub gain_uncertainty: f64,
}

/// From the PBVS pose (offset origin): observe, predict the grid, move to its best.
pub fn gbs(
    robot: &mut dyn Robot,
    model: &mut dyn AccuracyModel,
    config: &GbsConfig,
    on_step: &mut OnStep<'_>,
) -> Result<GbsOutcome> {
    config.validate()?;
    if config.nz > 1 && !model.distance_aware() {
        return Err(ServoError::Config(
            "3D GBS (gbs.nz > 1) needs a distance-aware accuracy model (displacement [N, 3])"
                .into(),
        ));
    }
    let view = robot.view()?;
    let grid = config.grid_3d();
    let mut asked = grid.clone();
    asked.push([0.0, 0.0, 0.0]);
    let mut predictions = predict_each(model, &view, &asked)?;
    let stay_prediction = predictions.pop().expect("asked for the stay prediction");
    let stay = stay_prediction.accuracy;
    // (grid index, lower bound of the gain, gain, its spread)
    let mut ranked: Vec<(usize, f64, f64, f64)> = predictions
        .iter()
        .enumerate()
        .filter(|(_, p)| p.accuracy.is_finite())
        .map(|(i, p)| {
            let (gain, sigma) = p.gain_over(&stay_prediction);
            (i, gain - config.confidence * sigma, gain, sigma)
        })
        .collect();
    if ranked.is_empty() {
        return Err(ServoError::Model("every predicted accuracy is NaN".into()));
    }
    ranked.sort_by(|a, b| b.1.total_cmp(&a.1));
    let grid_out = |predictions: &[crate::Prediction]| {
        grid.iter()
            .copied()
            .zip(predictions.iter().map(|p| p.accuracy))
            .collect::<Vec<_>>()
    };
    if stay.is_finite() && ranked[0].1 < config.min_gain {
        report(
            on_step,
            Step::Gbs {
                offset: [0.0, 0.0],
                predicted: stay,
            },
        )?;
        return Ok(GbsOutcome {
            offset: [0.0, 0.0],
            distance: 0.0,
            predicted: stay,
            grid: grid_out(&predictions),
            stay,
            gain: 0.0,
            gain_uncertainty: 0.0,
        });
    }
    // The best displacement the arm can reach: grid corners can lie outside the workspace;
    // after GBS_MAX_TRIES unreachable ones the last reason is returned.
    let mut last = String::new();
    let mut chosen = None;
    for &(i, _, gain, sigma) in ranked.iter().take(GBS_MAX_TRIES) {
        match robot.offset_3d(grid[i]) {
            Ok(()) => {
                chosen = Some((grid[i], predictions[i].accuracy, gain, sigma));
                break;
            }
            Err(ServoError::Unreachable(reason)) => last = reason,
            Err(e) => return Err(e),
        }
    }
    let Some((best, predicted, gain, gain_uncertainty)) = chosen else {
        return Err(ServoError::Unreachable(format!(
            "none of the {GBS_MAX_TRIES} best GBS displacements is reachable: {last}"
        )));
    };
    report(
        on_step,
        Step::Gbs {
            offset: [best[0], best[1]],
            predicted,
        },
    )?;
    Ok(GbsOutcome {
        offset: [best[0], best[1]],
        distance: best[2],
        predicted,
        grid: grid_out(&predictions),
        stay,
        gain,
        gain_uncertainty,
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::testing::{FieldModel, PlaneRobot, go_on};

    #[test]
    fn grid_has_the_thesis_count_over_its_range() {
        let g = GbsConfig::default().grid();
        assert_eq!(g.len(), 320);
        let max_x = g.iter().map(|d| d[0]).fold(f64::MIN, f64::max);
        let min_y = g.iter().map(|d| d[1]).fold(f64::MAX, f64::min);
        assert!((max_x - 0.012).abs() < 1e-12 && (min_y + 0.012).abs() < 1e-12);
        let thesis = GbsConfig::thesis().grid();
        assert_eq!(thesis.len(), 320);
        let max_y = thesis.iter().map(|d| d[1]).fold(f64::MIN, f64::max);
        assert!((max_y - 0.039).abs() < 1e-12);
    }

    #[test]
    fn moves_to_the_best_predicted_displacement() {
        let robot_offset = std::rc::Rc::new(std::cell::Cell::new([0.0, 0.0]));
        let mut robot = PlaneRobot::new([1.0, 0.0, 0.5]).sharing(robot_offset.clone());
        let mut model = FieldModel::new([0.007, -0.009], robot_offset);
        let out = gbs(&mut robot, &mut model, &GbsConfig::default(), &mut |_| {
            go_on()
        })
        .unwrap();
        // The nearest grid point to the optimum: spacing 24/15 mm in x, 24/19 mm in y.
        assert!((out.offset[0] - 0.007).abs() <= 0.0008 + 1e-9, "{out:?}");
        assert!((out.offset[1] + 0.009).abs() <= 0.00064, "{out:?}");
        assert_eq!(robot.offsets.last(), Some(&out.offset));
        assert_eq!(out.grid.len(), 320);
    }

    #[test]
    fn model_failures_and_missing_view_are_errors() {
        let cell = std::rc::Rc::new(std::cell::Cell::new([0.0, 0.0]));
        let mut robot = PlaneRobot::new([1.0, 0.0, 0.5]).sharing(cell.clone());
        let mut model = FieldModel::new([0.0, 0.0], cell.clone()).failing();
        assert!(matches!(
            gbs(&mut robot, &mut model, &GbsConfig::default(), &mut |_| {
                go_on()
            }),
            Err(ServoError::Model(_))
        ));
        let mut model = FieldModel::new([0.0, 0.0], cell.clone()).nan();
        assert!(matches!(
            gbs(&mut robot, &mut model, &GbsConfig::default(), &mut |_| {
                go_on()
            }),
            Err(ServoError::Model(_))
        ));
        let mut blind = PlaneRobot::new([1.0, 0.0, 0.5])
            .sharing(cell.clone())
            .blind();
        let mut model = FieldModel::new([0.0, 0.0], cell.clone());
        assert!(matches!(
            gbs(&mut blind, &mut model, &GbsConfig::default(), &mut |_| {
                go_on()
            }),
            Err(ServoError::Perception(_))
        ));
        assert!(blind.offsets.is_empty(), "no motion after a failure");
        // The best displacement is out of reach: the next best reachable one is taken.
        let mut fenced = PlaneRobot::new([1.0, 0.0, 0.5])
            .sharing(cell.clone())
            .reach(0.018);
        let mut model = FieldModel::new([0.02, 0.0], cell.clone());
        let out = gbs(&mut fenced, &mut model, &GbsConfig::default(), &mut |_| {
            go_on()
        })
        .unwrap();
        assert!(out.offset[0].hypot(out.offset[1]) <= 0.018, "{out:?}");
        assert!(out.offset[0] > 0.01, "{out:?}");
        let mut walled = PlaneRobot::new([1.0, 0.0, 0.5])
            .sharing(cell.clone())
            .reach(0.0);
        assert!(matches!(
            gbs(&mut walled, &mut model, &GbsConfig::default(), &mut |_| {
                go_on()
            }),
            Err(ServoError::Unreachable(_))
        ));
        let bad = GbsConfig {
            nx: 1,
            ..Default::default()
        };
        assert!(matches!(bad.validate(), Err(ServoError::Config(_))));
    }

    #[test]
    fn stays_when_no_displacement_beats_staying_by_the_margin() {
        let cell = std::rc::Rc::new(std::cell::Cell::new([0.0, 0.0]));
        let mut robot = PlaneRobot::new([1.0, 0.0, 0.5]).sharing(cell.clone());
        // The optimum is 1 mm away: every grid point (≥ 2 mm from the origin on each axis)
        // predicts less than staying does.
        let mut model = FieldModel::new([0.001, 0.0], cell.clone());
        let out = gbs(&mut robot, &mut model, &GbsConfig::default(), &mut |_| {
            go_on()
        })
        .unwrap();
        assert_eq!(out.offset, [0.0, 0.0]);
        assert!(out.stay > 0.99 && out.predicted == out.stay, "{out:?}");
        assert!(robot.offsets.is_empty(), "no motion: {:?}", robot.offsets);
        // The thesis's rule moves to the best grid point anyway.
        let always = GbsConfig {
            min_gain: GbsConfig::thesis().min_gain,
            ..Default::default()
        };
        let mut model = FieldModel::new([0.001, 0.0], cell.clone());
        let out = gbs(&mut robot, &mut model, &always, &mut |_| go_on()).unwrap();
        assert_ne!(out.offset, [0.0, 0.0]);
    }

    #[test]
    fn a_3d_grid_spans_the_distances_and_needs_a_distance_aware_model() {
        let config = GbsConfig {
            half_z: 0.01,
            nz: 5,
            ..Default::default()
        };
        config.validate().unwrap();
        let g = config.grid_3d();
        assert_eq!(g.len(), 320 * 5);
        let zs: std::collections::BTreeSet<i64> =
            g.iter().map(|d| (d[2] * 1e4).round() as i64).collect();
        assert_eq!(zs.into_iter().collect::<Vec<_>>(), [-100, -50, 0, 50, 100]);
        assert!(GbsConfig::default().grid_3d().iter().all(|d| d[2] == 0.0));
        let cell = std::rc::Rc::new(std::cell::Cell::new([0.0, 0.0]));
        let mut robot = PlaneRobot::new([1.0, 0.0, 0.5]).sharing(cell.clone());
        let mut model = FieldModel::new([0.0, 0.0], cell);
        assert!(matches!(
            gbs(&mut robot, &mut model, &config, &mut |_| go_on()),
            Err(ServoError::Config(m)) if m.contains("distance-aware")
        ));
        let bad = GbsConfig {
            half_z: 0.01,
            ..Default::default()
        };
        assert!(matches!(bad.validate(), Err(ServoError::Config(_))));
    }

    #[test]
    fn the_uncertainty_gate_keeps_a_gain_the_heads_disagree_on() {
        let cell = std::rc::Rc::new(std::cell::Cell::new([0.0, 0.0]));
        let mut robot = PlaneRobot::new([1.0, 0.0, 0.5]).sharing(cell.clone());
        // The optimum 9 mm away: a predicted gain of ~0.33 over staying. Heads that spread
        // by 40 per metre disagree by ~0.25 (std) there.
        let gated = GbsConfig {
            confidence: 2.0,
            ..Default::default()
        };
        let mut model = FieldModel::new([0.009, 0.0], cell.clone()).with_heads(40.0);
        let out = gbs(&mut robot, &mut model, &gated, &mut |_| go_on()).unwrap();
        assert_eq!(out.offset, [0.0, 0.0], "{out:?}");
        assert!(robot.offsets.is_empty());
        // Heads that agree: the same gate moves.
        let mut model = FieldModel::new([0.009, 0.0], cell.clone()).with_heads(1.0);
        let out = gbs(&mut robot, &mut model, &gated, &mut |_| go_on()).unwrap();
        assert!((out.offset[0] - 0.009).abs() < 0.001, "{out:?}");
        assert!(out.gain > 0.2 && out.gain_uncertainty > 0.0, "{out:?}");
        // Without the gate the disagreeing heads do not matter (from the PBVS pose again).
        robot.approach([1.0, 0.0, 0.5], 0.28).unwrap();
        let mut model = FieldModel::new([0.009, 0.0], cell.clone()).with_heads(40.0);
        let out = gbs(&mut robot, &mut model, &GbsConfig::default(), &mut |_| {
            go_on()
        })
        .unwrap();
        assert!((out.offset[0] - 0.009).abs() < 0.001, "{out:?}");
        let bad = GbsConfig {
            confidence: -1.0,
            ..Default::default()
        };
        assert!(matches!(bad.validate(), Err(ServoError::Config(_))));
    }
}
