//! The `/inspect` action server (`strawberry_interfaces/action/Inspect`). For the listed
//! track ids, or every ripe and unripe berry in view (thesis §4.1), one after another:
//! multi-step PBVS to the widest region with nearest-Euclidean 3D tracking (§4.6.4), then GBS
//! (§4.6.5) or NGVS (§4.6.6) on the accuracy model, then a spectrometer reading. The
//! servoing logic is the `servoing` crate's; this node only wires it to ROS:
//!
//! - in: `/strawberry/widest_regions`, `/joint_states`, `/spectrometer/reading`, the colour
//!   image and its camera_info (the model's view);
//! - out: `control_msgs/action/FollowJointTrajectory` goals on
//!   `/arm_controller/follow_joint_trajectory` (the sim or `arm_driver`), IK by `kinematics`.
//!
//! Feedback every iteration; cancel and preemption stop the arm (the running trajectory goal
//! is canceled); a result per berry (unreachable and lost berries say why).

mod io;

use std::cell::RefCell;
use std::ops::ControlFlow;
use std::rc::Rc;

use anyhow::Context as _;
use interfaces::geometry_msgs::msg::{Point, PointStamped};
use interfaces::strawberry_interfaces::action::{Inspect_Feedback, Inspect_Goal, Inspect_Result};
use interfaces::strawberry_interfaces::msg::{BerryInspection, StrawberryDetection};
use node_runtime::{Node, NodeParams};
use serde::{Deserialize, Serialize};
use servoing::{
    AccuracyModel, GbsConfig, NgvsConfig, NgvsSelection, OnnxAccuracyModel, PbvsConfig, ServoError,
    Step,
};

use crate::io::{Io, RosRobot};

#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Params {
    /// The accuracy model (ONNX); empty = none (GBS / NGVS goals are then refused).
    model_path: String,
    /// PBVS: camera-to-berry distance ρ, convergence tolerance, steps, tracking gate.
    rho: f64,
    pbvs_tolerance: f64,
    max_pbvs_steps: i64,
    track_gate: f64,
    /// NGVS: gradient threshold and iterations.
    gradient_threshold: f64,
    max_iterations: i64,
    /// NGVS end pose: "own" (the thesis's rule: each pose's own prediction), "consensus"
    /// (mean prediction of every image on the way) or "confident" (the ensemble heads'
    /// lower confidence bound of the gain over the PBVS pose).
    ngvs_selection: NgvsSelection,
    /// GBS moves only when its best displacement beats staying by this predicted margin
    /// (-1: always move, as the thesis).
    gbs_min_gain: f64,
    /// Uncertainty gates (0: off; a model without heads has none): GBS ranks and moves by
    /// the gain minus this many of the heads' standard deviations; NGVS steps only when the
    /// heads agree by this margin that the step gains.
    gbs_confidence: f64,
    ngvs_confidence: f64,
    /// 3D GBS: this many distances over ±gbs_half_distance metres along the view axis (1 and
    /// 0: the thesis's plane); more than one needs a distance-aware model.
    gbs_distance_steps: i64,
    gbs_half_distance: f64,
    /// Seconds to let the arm settle before observing or reading the spectrometer.
    settle_time: f64,
    /// A fresh widest-region message must come within this after a move, s.
    observe_timeout: f64,
    /// Slowest joint's speed for point-to-point moves, as a fraction of its URDF limit.
    speed_fraction: f64,
    /// Longest a single arm move may take, s.
    move_timeout: f64,
    /// Also take the colour and depth images' image_transport copies (`/compressed`,
    /// `/compressedDepth`) for captures whose raw frame was lost on the network.
    compressed_fallback: bool,
}

impl Default for Params {
    fn default() -> Self {
        let p = PbvsConfig::default();
        let n = NgvsConfig::default();
        Params {
            model_path: String::new(),
            rho: p.rho,
            pbvs_tolerance: p.tolerance,
            max_pbvs_steps: p.max_steps as i64,
            track_gate: p.gate,
            gradient_threshold: n.threshold,
            max_iterations: n.max_iterations as i64,
            ngvs_selection: NgvsSelection::Own,
            gbs_min_gain: GbsConfig::default().min_gain,
            gbs_confidence: GbsConfig::default().confidence,
            ngvs_confidence: n.confidence,
            // Chosen on servo_eval's validation worlds (models/accuracy/MODEL_CARD.md).
            gbs_distance_steps: 5,
            gbs_half_distance: 0.015,
            settle_time: 0.3,
            observe_timeout: 3.0,
            speed_fraction: 0.3,
            move_timeout: 20.0,
            compressed_fallback: true,
        }
    }
}

impl NodeParams for Params {
    fn validate(&self) -> Result<(), String> {
        for (name, v) in [
            ("rho", self.rho),
            ("pbvs_tolerance", self.pbvs_tolerance),
            ("track_gate", self.track_gate),
            ("observe_timeout", self.observe_timeout),
            ("speed_fraction", self.speed_fraction),
            ("move_timeout", self.move_timeout),
        ] {
            if !(v > 0.0 && v.is_finite()) {
                return Err(format!("{name} must be a finite number > 0, got {v}"));
            }
        }
        if self.speed_fraction > 1.0 {
            return Err("speed_fraction must be <= 1".into());
        }
        if self.gbs_distance_steps < 1 {
            return Err("gbs_distance_steps must be >= 1".into());
        }
        if self.max_pbvs_steps < 1 || self.max_iterations < 1 {
            return Err("max_pbvs_steps and max_iterations must be >= 1".into());
        }
        if !self.settle_time.is_finite() || self.settle_time < 0.0 {
            return Err("settle_time must be >= 0".into());
        }
        self.gbs_config().validate().map_err(|e| e.to_string())?;
        self.ngvs_config(false)
            .validate()
            .map_err(|e| e.to_string())?;
        Ok(())
    }

    fn read_only() -> &'static [&'static str] {
        &["model_path", "compressed_fallback"]
    }
}

impl Params {
    fn gbs_config(&self) -> GbsConfig {
        GbsConfig {
            min_gain: self.gbs_min_gain,
            confidence: self.gbs_confidence,
            nz: self.gbs_distance_steps.max(1) as usize,
            half_z: if self.gbs_distance_steps > 1 {
                self.gbs_half_distance
            } else {
                0.0
            },
            ..GbsConfig::default()
        }
    }

    /// Whether `model` can serve these parameters: the uncertainty gates need an ensemble's
    /// heads (a model without them would leave the gates silently open), and 3D GBS (checked
    /// when `for_gbs`) needs a model that knows the distance.
    fn fits_model(&self, model: &OnnxAccuracyModel, for_gbs: bool) -> Result<(), String> {
        let gated = self.gbs_confidence > 0.0
            || self.ngvs_confidence > 0.0
            || self.ngvs_selection == NgvsSelection::Confident;
        if gated && model.heads() == 0 {
            return Err(format!(
                "it has no uncertainty output (ensemble 'heads'), and the gates are set (gbs_confidence {}, ngvs_confidence {}, ngvs_selection {:?}); use a v2 model or set them to 0 / \"own\"",
                self.gbs_confidence, self.ngvs_confidence, self.ngvs_selection
            ));
        }
        if for_gbs && self.gbs_distance_steps > 1 && !model.distance_aware() {
            return Err(format!(
                "it is planar (displacement [N, 2]) and gbs_distance_steps is {} (3D GBS); use a v2 model or set gbs_distance_steps to 1",
                self.gbs_distance_steps
            ));
        }
        Ok(())
    }

    fn ngvs_config(&self, distance: bool) -> NgvsConfig {
        NgvsConfig {
            max_iterations: self.max_iterations as usize,
            threshold: self.gradient_threshold,
            selection: self.ngvs_selection,
            confidence: self.ngvs_confidence,
            distance,
            ..NgvsConfig::default()
        }
    }
}

fn outcome_of(e: &ServoError) -> u8 {
    match e {
        ServoError::Unreachable(_) => BerryInspection::OUTCOME_UNREACHABLE,
        ServoError::TargetLost { .. } => BerryInspection::OUTCOME_LOST,
        ServoError::Cancelled => BerryInspection::OUTCOME_CANCELED,
        _ => BerryInspection::OUTCOME_ABORTED,
    }
}

/// One berry: PBVS, the refinement, the reading.
fn inspect_berry(
    io: &Rc<RefCell<Io>>,
    robot: &mut RosRobot,
    model: Option<&mut OnnxAccuracyModel>,
    goal: &Inspect_Goal,
    params: &Params,
    target: &io::Target,
    (index, count): (usize, usize),
) -> BerryInspection {
    let mut result = BerryInspection {
        track_id: target.track_id,
        class_id: target.class_id,
        widest_region: PointStamped {
            header: interfaces::std_msgs::msg::Header {
                stamp: io.borrow().now(),
                frame_id: "base_link".into(),
            },
            point: Point {
                x: target.point[0],
                y: target.point[1],
                z: target.point[2],
            },
        },
        ..Default::default()
    };
    let pbvs_config = PbvsConfig {
        rho: params.rho,
        tolerance: params.pbvs_tolerance,
        max_steps: if goal.max_pbvs_steps > 0 {
            goal.max_pbvs_steps as usize
        } else {
            params.max_pbvs_steps as usize
        },
        gate: params.track_gate,
    };
    let feedback_io = Rc::clone(io);
    let track_id = target.track_id;
    let mut on_step = move |step: &Step| -> ControlFlow<()> {
        let io = feedback_io.borrow();
        let (phase, iteration, predicted, gradient) = match step {
            Step::Pbvs { iteration, .. } => ("pbvs", *iteration, 0.0, [0.0, 0.0]),
            Step::Gbs { predicted, .. } => ("gbs", 1, *predicted, [0.0, 0.0]),
            Step::Ngvs {
                iteration,
                predicted,
                gradient,
                ..
            } => ("ngvs", *iteration, *predicted, *gradient),
        };
        let feedback = Inspect_Feedback {
            track_id,
            berry_index: index as u32,
            berry_count: count as u32,
            phase: phase.into(),
            iteration: iteration as u32,
            predicted_accuracy: predicted as f32,
            gradient_x: gradient[0] as f32,
            // The action's z is up: optical −y.
            gradient_z: -gradient[1] as f32,
            camera_pose: io.camera_pose(),
        };
        io.publish_feedback(feedback);
        if io.stop_requested() {
            ControlFlow::Break(())
        } else {
            ControlFlow::Continue(())
        }
    };
    let outcome = servoing::pbvs(robot, target.point, &pbvs_config, &mut on_step);
    let pbvs = match outcome {
        Ok(p) => p,
        Err(e) => {
            result.outcome = outcome_of(&e);
            result.reason = e.to_string();
            return result;
        }
    };
    result.pbvs_steps = pbvs.steps as u32;
    result.widest_region.point = Point {
        x: pbvs.target[0],
        y: pbvs.target[1],
        z: pbvs.target[2],
    };
    let refined = match (goal.method, model) {
        (Inspect_Goal::METHOD_PBVS, _) => Ok(None),
        (Inspect_Goal::METHOD_GBS, Some(model)) => servoing::gbs(
            robot,
            model as &mut dyn AccuracyModel,
            &params.gbs_config(),
            &mut on_step,
        )
        .map(|g| Some((1, g.predicted))),
        (Inspect_Goal::METHOD_NGVS | Inspect_Goal::METHOD_NGVS_3D, Some(model)) => {
            let mut config = params.ngvs_config(goal.method == Inspect_Goal::METHOD_NGVS_3D);
            if goal.max_iterations > 0 {
                config.max_iterations = goal.max_iterations as usize;
            }
            if goal.gradient_threshold > 0.0 {
                config.threshold = goal.gradient_threshold as f64;
            }
            servoing::ngvs(
                robot,
                model as &mut dyn AccuracyModel,
                &config,
                &mut on_step,
            )
            .map(|n| Some((n.visits.len(), n.predicted)))
        }
        (method, _) => Err(ServoError::Config(format!(
            "method {method} needs the accuracy model, and none is loaded"
        ))),
    };
    match refined {
        Ok(Some((iterations, predicted))) => {
            result.refinement_iterations = iterations as u32;
            result.predicted_accuracy = predicted as f32;
        }
        Ok(None) => {}
        Err(e) => {
            result.outcome = outcome_of(&e);
            result.reason = e.to_string();
            return result;
        }
    }
    // Measure where the arm ended.
    let mut io_ref = io.borrow_mut();
    result.final_camera_pose = io_ref.camera_pose();
    result.distance_error = io_ref.distance_error(&pbvs.target) as f32;
    match io_ref.fresh_reading(params.settle_time, params.observe_timeout) {
        Ok(reading) => {
            result.reading = reading;
            result.outcome = BerryInspection::OUTCOME_SUCCEEDED;
        }
        Err(why) => {
            result.outcome = BerryInspection::OUTCOME_ABORTED;
            result.reason = why;
        }
    }
    result
}

fn run_goal(
    io: &Rc<RefCell<Io>>,
    model: &mut Option<OnnxAccuracyModel>,
    goal: &Inspect_Goal,
    params: &Params,
) -> Inspect_Result {
    let mut robot = RosRobot::new(Rc::clone(io));
    let mut result = Inspect_Result::default();
    if let (Some(m), true) = (model.as_ref(), goal.method != Inspect_Goal::METHOD_PBVS) {
        // A live parameter set may have turned a gate on since the model was loaded.
        if let Err(e) = params.fits_model(m, goal.method == Inspect_Goal::METHOD_GBS) {
            result.message = format!("accuracy model {}: {e}", params.model_path);
            return result;
        }
    }
    let first = match io.borrow_mut().observe_now(params.observe_timeout) {
        Ok(first) => first,
        Err(e) => {
            result.message = format!("no berry to inspect: {e}");
            return result;
        }
    };
    let targets: Vec<io::Target> = first
        .into_iter()
        .filter(|t| {
            if goal.track_ids.is_empty() {
                t.class_id != StrawberryDetection::CLASS_AFFECTED || goal.include_affected
            } else {
                goal.track_ids.contains(&t.track_id)
            }
        })
        .collect();
    if targets.is_empty() {
        result.message = "no berry to inspect in view".into();
        return result;
    }
    let count = targets.len();
    for (index, target) in targets.iter().enumerate() {
        let inspection = inspect_berry(
            io,
            &mut robot,
            model.as_mut(),
            goal,
            params,
            target,
            (index, count),
        );
        tracing::info!(
            "berry track {} ({}/{count}): outcome {} {}",
            target.track_id,
            index + 1,
            inspection.outcome,
            inspection.reason
        );
        if inspection.outcome == BerryInspection::OUTCOME_SUCCEEDED {
            result.succeeded += 1;
        } else {
            result.failed += 1;
        }
        let stop = inspection.outcome == BerryInspection::OUTCOME_CANCELED;
        result.inspections.push(inspection);
        if stop {
            break;
        }
    }
    result.message = format!(
        "{} of {} berries inspected",
        result.succeeded,
        result.inspections.len()
    );
    result
}

fn main() -> anyhow::Result<()> {
    let node = Node::<Params>::init("servo").context("starting the servo node")?;
    let params = node.params().get();
    let mut model = if params.model_path.is_empty() {
        tracing::warn!("no model_path: GBS and NGVS goals will be refused");
        None
    } else {
        Some(
            OnnxAccuracyModel::load(&params.model_path, 2)
                .with_context(|| format!("loading the accuracy model {}", params.model_path))?,
        )
    };
    if let Some(m) = &model {
        params
            .fits_model(m, true)
            .map_err(|e| anyhow::anyhow!("accuracy model {}: {e}", params.model_path))?;
    }
    let kinematics =
        kinematics::Kinematics::load_default().context("loading the arm's kinematics")?;
    let io = Rc::new(RefCell::new(Io::new(node, kinematics)?));
    tracing::info!("servo up: /inspect ready");
    loop {
        let next = {
            let mut io = io.borrow_mut();
            if !io.ok() {
                break;
            }
            io.pump();
            io.next_goal()
        };
        let Some((id, goal)) = next else {
            std::thread::sleep(std::time::Duration::from_millis(10));
            continue;
        };
        let refuse = goal.method > Inspect_Goal::METHOD_NGVS_3D
            || (goal.method != Inspect_Goal::METHOD_PBVS && model.is_none());
        if refuse {
            tracing::warn!(
                "inspect goal refused: method {} {}",
                goal.method,
                if model.is_none() {
                    "needs the accuracy model (model_path)"
                } else {
                    "is unknown"
                }
            );
            io.borrow_mut().reject(&id);
            continue;
        }
        io.borrow_mut().start(&id);
        let params = io.borrow().params();
        let result = run_goal(&io, &mut model, &goal, &params);
        io.borrow_mut().finish(&id, result);
    }
    tracing::info!("shutting down");
    Ok(())
}
