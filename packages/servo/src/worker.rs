//! The goal's servoing, on a thread of its own in lockstep with the component.
//!
//! The servoing crate's loops (PBVS, GBS, NGVS) are written against a blocking
//! [`servoing::Robot`]. Here that robot is a [`Link`] on a [`Lockstep`] thread: each move,
//! observation or reading is an [`Ask`] to the component, which carries it out as a state
//! machine on its inputs and ticks and answers when it is done, cancelled or timed out. The
//! component waits for the worker's next ask after every answer, so the pair runs as one
//! coroutine: the order of everything is set by the component's inputs, and a run on the
//! harness's mock clock repeats exactly. IK and the accuracy model run here; every wait runs
//! in the component.

use std::ops::ControlFlow;
use std::sync::Arc;

use interfaces::builtin_interfaces::msg::Time;
use interfaces::geometry_msgs::msg::{Point, PointStamped, PoseStamped};
use interfaces::std_msgs::msg::Header;
use interfaces::strawberry_interfaces::action::{Inspect_Feedback, Inspect_Goal, Inspect_Result};
use interfaces::strawberry_interfaces::msg::{
    BerryInspection, SpectrometerReading, StrawberryDetection,
};
use kinematics::Kinematics;
use nalgebra::Vector3;
use node_runtime::lockstep::{Asker, Lockstep};
use robot_description::ArmJoints;
use servoing::{AccuracyModel, Observation, OnnxAccuracyModel, PbvsConfig, ServoError, Step, View};

use crate::params::Params;

/// A berry as perception reports it.
#[derive(Debug, Clone, PartialEq)]
pub struct Target {
    pub track_id: i32,
    pub class_id: u8,
    /// Widest-region point, base_link.
    pub point: [f64; 3],
}

/// One goal for the worker, with the parameters as they were when it started.
pub struct Job {
    pub goal: Inspect_Goal,
    pub params: Params,
}

/// What the worker needs of the robot.
pub enum Ask {
    /// The arm's joints and the time, now.
    State,
    /// Move the arm to these joints and let it settle.
    Move(ArmJoints),
    /// The berries of the first usable widest-region set from now, with the model's view
    /// when `with_view`.
    Observe { with_view: bool },
    /// The model's view from the first colour image from now.
    View,
    /// A spectrometer reading taken after the arm has settled.
    Reading,
    /// Feedback to publish; answered with whether to go on.
    Feedback(Box<Inspect_Feedback>),
    /// Where the camera is and its distance error to this target (Table 6.6), now.
    Pose([f64; 3]),
    /// The goal's result: the worker waits for its next job.
    Done(Box<Inspect_Result>),
}

/// The component's answers, one per ask but [`Ask::Done`].
pub enum Answer {
    State {
        q: Option<ArmJoints>,
        now: Time,
    },
    Moved(servoing::Result<()>),
    Observed(servoing::Result<(Vec<Target>, Option<View>)>),
    Viewed(servoing::Result<View>),
    Read(servoing::Result<SpectrometerReading>),
    GoOn(bool),
    Pose {
        camera: PoseStamped,
        distance_error: f64,
    },
}

/// The component's end of the worker.
pub type Worker = Lockstep<Job, Ask, Answer>;

/// The worker thread: runs each goal on the model and the arm's kinematics.
pub fn spawn(
    mut model: Option<OnnxAccuracyModel>,
    kinematics: Arc<Kinematics>,
) -> std::io::Result<Worker> {
    Lockstep::spawn("servoing", move |job: Job, asker: &Asker<Ask, Answer>| {
        let mut link = Link {
            asker,
            kinematics: Arc::clone(&kinematics),
            approach_q: None,
        };
        let result = run_goal(&mut link, model.as_mut(), &job);
        asker.tell(Ask::Done(Box::new(result)));
    })
}

/// The worker's end: a [`servoing::Robot`] whose every call is an ask. The loops take the
/// robot and the feedback callback both mutably, so the two share the asker.
struct Link<'a> {
    asker: &'a Asker<Ask, Answer>,
    kinematics: Arc<Kinematics>,
    approach_q: Option<ArmJoints>,
}

impl Link<'_> {
    fn ask(&self, ask: Ask) -> Option<Answer> {
        self.asker.ask(ask)
    }

    fn state(&self) -> (Option<ArmJoints>, Time) {
        match self.ask(Ask::State) {
            Some(Answer::State { q, now }) => (q, now),
            _ => (None, Time::default()),
        }
    }

    fn move_to(&self, q: ArmJoints) -> servoing::Result<()> {
        match self.ask(Ask::Move(q)) {
            Some(Answer::Moved(r)) => r,
            _ => Err(ServoError::Cancelled),
        }
    }

    fn observe_targets(&self, with_view: bool) -> servoing::Result<(Vec<Target>, Option<View>)> {
        match self.ask(Ask::Observe { with_view }) {
            Some(Answer::Observed(r)) => r,
            _ => Err(ServoError::Cancelled),
        }
    }

    fn reading(&self) -> servoing::Result<SpectrometerReading> {
        match self.ask(Ask::Reading) {
            Some(Answer::Read(r)) => r,
            _ => Err(ServoError::Cancelled),
        }
    }

    fn pose(&self, target: [f64; 3]) -> (PoseStamped, f64) {
        match self.ask(Ask::Pose(target)) {
            Some(Answer::Pose {
                camera,
                distance_error,
            }) => (camera, distance_error),
            _ => (PoseStamped::default(), f64::NAN),
        }
    }
}

fn unreachable(e: kinematics::Error) -> ServoError {
    ServoError::Unreachable(format!("{}: {e}", e.reason()))
}

impl servoing::Robot for Link<'_> {
    fn approach(&mut self, target: [f64; 3], rho: f64) -> servoing::Result<()> {
        let (seed, _) = self.state();
        let q = self
            .kinematics
            .facing(&Vector3::from(target), rho, seed.as_ref())
            .map_err(unreachable)?;
        self.move_to(q)?;
        self.approach_q = Some(q);
        Ok(())
    }

    fn offset(&mut self, offset: [f64; 2]) -> servoing::Result<()> {
        self.offset_3d([offset[0], offset[1], 0.0])
    }

    fn offset_3d(&mut self, offset: [f64; 3]) -> servoing::Result<()> {
        let base = self
            .approach_q
            .ok_or_else(|| ServoError::Robot("offset before any approach".into()))?;
        // The crate's offsets are optical (x right, y down, z forward); displace_camera takes
        // up.
        let q = self
            .kinematics
            .displace_camera_3d(&base, offset[0], -offset[1], offset[2])
            .map_err(unreachable)?;
        self.move_to(q)
    }

    fn observe(&mut self) -> servoing::Result<Observation> {
        let (targets, view) = self.observe_targets(true)?;
        Ok(Observation {
            berries: targets.into_iter().map(|t| t.point).collect(),
            view,
        })
    }

    fn view(&mut self) -> servoing::Result<View> {
        match self.ask(Ask::View) {
            Some(Answer::Viewed(r)) => r,
            _ => Err(ServoError::Cancelled),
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

fn point(p: [f64; 3]) -> Point {
    Point {
        x: p[0],
        y: p[1],
        z: p[2],
    }
}

fn failed(mut result: BerryInspection, e: &ServoError) -> BerryInspection {
    result.outcome = outcome_of(e);
    result.reason = e.to_string();
    result
}

/// One berry: PBVS, the refinement, the reading.
fn inspect_berry(
    link: &mut Link<'_>,
    model: Option<&mut OnnxAccuracyModel>,
    job: &Job,
    target: &Target,
    (index, count): (usize, usize),
) -> BerryInspection {
    let (goal, params) = (&job.goal, &job.params);
    let (_, now) = link.state();
    let mut result = BerryInspection {
        track_id: target.track_id,
        class_id: target.class_id,
        widest_region: PointStamped {
            header: Header {
                stamp: now,
                frame_id: "base_link".into(),
            },
            point: point(target.point),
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
    let track_id = target.track_id;
    let asker = link.asker;
    let mut on_step = |step: &Step| -> ControlFlow<()> {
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
            // The component fills in where the camera is.
            camera_pose: PoseStamped::default(),
        };
        match asker.ask(Ask::Feedback(Box::new(feedback))) {
            Some(Answer::GoOn(true)) => ControlFlow::Continue(()),
            _ => ControlFlow::Break(()),
        }
    };
    let pbvs = match servoing::pbvs(link, target.point, &pbvs_config, &mut on_step) {
        Ok(p) => p,
        Err(e) => return failed(result, &e),
    };
    result.pbvs_steps = pbvs.steps as u32;
    result.widest_region.point = point(pbvs.target);
    let refined = match (goal.method, model) {
        (Inspect_Goal::METHOD_PBVS, _) => Ok(None),
        (Inspect_Goal::METHOD_GBS, Some(model)) => servoing::gbs(
            link,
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
            servoing::ngvs(link, model as &mut dyn AccuracyModel, &config, &mut on_step)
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
        Err(e) => return failed(result, &e),
    }
    // Measure where the arm ended.
    let (camera, distance_error) = link.pose(pbvs.target);
    result.final_camera_pose = camera;
    result.distance_error = distance_error as f32;
    match link.reading() {
        Ok(reading) => {
            result.reading = reading;
            result.outcome = BerryInspection::OUTCOME_SUCCEEDED;
            result
        }
        Err(e) => failed(result, &e),
    }
}

/// The berries a goal asks for among those in view.
fn selected(goal: &Inspect_Goal, in_view: Vec<Target>) -> Vec<Target> {
    in_view
        .into_iter()
        .filter(|t| {
            if goal.track_ids.is_empty() {
                t.class_id != StrawberryDetection::CLASS_AFFECTED || goal.include_affected
            } else {
                goal.track_ids.contains(&t.track_id)
            }
        })
        .collect()
}

fn run_goal(
    link: &mut Link,
    mut model: Option<&mut OnnxAccuracyModel>,
    job: &Job,
) -> Inspect_Result {
    let goal = &job.goal;
    let mut result = Inspect_Result::default();
    if let (Some(m), true) = (model.as_deref(), goal.method != Inspect_Goal::METHOD_PBVS) {
        // A live parameter set may have turned a gate on since the model was loaded.
        if let Err(e) = job
            .params
            .fits_model(m, goal.method == Inspect_Goal::METHOD_GBS)
        {
            result.message = format!("accuracy model {}: {e}", job.params.model_path);
            return result;
        }
    }
    let in_view = match link.observe_targets(false) {
        Ok((in_view, _)) => in_view,
        Err(e) => {
            result.message = format!("no berry to inspect: {e}");
            return result;
        }
    };
    let targets = selected(goal, in_view);
    if targets.is_empty() {
        result.message = "no berry to inspect in view".into();
        return result;
    }
    let count = targets.len();
    for (index, target) in targets.iter().enumerate() {
        let inspection = inspect_berry(link, model.as_deref_mut(), job, target, (index, count));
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
