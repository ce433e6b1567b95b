//! The servo's logic as a [`Component`]: `/inspect` goals, perception, joint states and
//! spectrometer readings in; FollowJointTrajectory goals to the arm and the action's answers
//! out. The servoing loops run on the [`Worker`] in lockstep; every move, observation and
//! reading they ask for is a state machine here ([`Wait`]), advanced by inputs and ticks, so
//! a cancel, a preemption or a shutdown acts within one tick, and every timeout runs on the
//! component's clock (wall, `/clock`, or the harness's mock clock).

use std::collections::VecDeque;
use std::sync::Arc;
use std::time::Duration;

use camera::CaptureMerge;
use interfaces::action_msgs::msg::GoalStatus;
use interfaces::control_msgs::action::FollowJointTrajectory;
use interfaces::geometry_msgs::msg::PoseStamped;
use interfaces::sensor_msgs::msg::{CameraInfo, CompressedImage, Image, JointState};
use interfaces::std_msgs::msg::Header;
use interfaces::strawberry_interfaces::action::{Inspect, Inspect_Goal, Inspect_Result};
use interfaces::strawberry_interfaces::msg::{
    SpectrometerReading, StrawberryDetectionArray, WidestRegionArray,
};
use kinematics::Kinematics;
use nalgebra::Vector3;
use node_runtime::clock::seconds_to_nanos;
use node_runtime::component::{ActionClientPort, ActionPort, ClientEvent, ClientUpdate};
use node_runtime::{ActionEvent, Component, Context, GoalId, NodeParams, Ports, QosClass};
use robot_description::ArmJoints;
use servoing::{OnnxAccuracyModel, ServoError, View};

use crate::params::Params;
use crate::worker::{self, Answer, Ask, Job, Target, Worker};

/// The topics and actions, as the thesis's robot and the sim name them.
pub mod topics {
    pub const INSPECT: &str = "/inspect";
    pub const ARM: &str = arm_controller::ACTION_NAME;
    pub const REGIONS: &str = "/strawberry/widest_regions";
    pub const DETECTIONS: &str = "/strawberry/detections";
    pub const JOINTS: &str = "/joint_states";
    pub const COLOUR: &str = "/camera/camera/color/image_raw";
    pub const DEPTH: &str = "/camera/camera/aligned_depth_to_color/image_raw";
    pub const CAMERA_INFO: &str = "/camera/camera/color/camera_info";
    pub const READING: &str = "/spectrometer/reading";
}

/// How often waits are looked at (timeouts, settling), s of the component's clock.
const TICK: Duration = Duration::from_millis(10);
/// How long a stopped move waits for the arm to say it holds.
const HOLD_WAIT_S: f64 = 5.0;
/// Depth frames kept for pairing with the colour frame (a few at 30 Hz).
const DEPTH_FRAMES_KEPT: usize = 4;
/// How long a compressed copy waits for its raw frame.
const COPY_GRACE: Duration = Duration::from_millis(100);

/// One input.
pub enum Input {
    Regions(Box<WidestRegionArray>),
    /// Only when it came: to tell, when no widest regions come, whether the detector went
    /// silent too.
    Detections,
    Joints(JointState),
    Colour(Image),
    ColourCopy(CompressedImage),
    Depth(Image),
    DepthCopy(CompressedImage),
    CameraInfo(Box<CameraInfo>),
    Reading(SpectrometerReading),
    Inspect(Box<ActionEvent<Inspect_Goal>>),
    Arm(Box<ClientUpdate<FollowJointTrajectory>>),
}

/// Why the running goal must stop.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Stop {
    Cancel,
    Preempt,
    Shutdown,
}

/// What the worker's pending ask waits for.
#[derive(Debug)]
enum Wait {
    /// A trajectory goal is out; past `deadline` it is cancelled and the move fails.
    Moving {
        goal: GoalId,
        deadline: i64,
        limit_s: f64,
    },
    /// A stop cancelled the trajectory: the move ends cancelled when the arm holds, or at
    /// `until`.
    Holding { goal: GoalId, until: i64 },
    /// The arm arrived and settles until `until`.
    Settling { until: i64 },
    Observing {
        with_view: bool,
        after: i64,
        until: i64,
        timeout: f64,
        seen: usize,
        last_reason: String,
    },
    Viewing {
        after: i64,
        until: i64,
        timeout: f64,
    },
    Reading {
        after: i64,
        until: i64,
        timeout: f64,
    },
}

/// What handling an ask came to.
enum Flow {
    Answer(Answer),
    Wait(Wait),
    Finished(Box<Inspect_Result>),
}

struct Running {
    id: GoalId,
    stop: Option<Stop>,
}

pub struct ServoNode {
    params: Params,
    has_model: bool,
    kin: Arc<Kinematics>,
    worker: Worker,
    ports: Ports<Input>,
    inspect: ActionPort<Inspect>,
    arm: ActionClientPort<FollowJointTrajectory>,
    running: Option<Running>,
    /// Accepted, to start when the running goal has unwound.
    queued: Option<(GoalId, Inspect_Goal)>,
    wait: Option<Wait>,
    shutting_down: bool,
    /// Perception, each with when it arrived on the component's clock (ns).
    regions_latest: Option<(i64, WidestRegionArray)>,
    detections_at: Option<i64>,
    q: Option<ArmJoints>,
    colour: CaptureMerge,
    depth: CaptureMerge,
    image_latest: Option<(i64, Image)>,
    depth_recent: VecDeque<Image>,
    info_latest: Option<CameraInfo>,
    reading_latest: Option<(i64, SpectrometerReading)>,
}

/// The valid berries of a widest-region set in base_link.
fn usable_targets(m: &WidestRegionArray) -> Vec<Target> {
    m.regions
        .iter()
        .filter(|r| r.valid)
        .filter(|r| {
            let frame = &r.point_base.header.frame_id;
            let ok = frame.is_empty() || frame == "base_link";
            if !ok {
                tracing::warn!("widest region in frame {frame}, not base_link: skipped");
            }
            ok
        })
        .map(|r| Target {
            track_id: r.track_id,
            class_id: r.class_id,
            point: [
                r.point_base.point.x,
                r.point_base.point.y,
                r.point_base.point.z,
            ],
        })
        .collect()
}

/// `image` decoded, if it decodes and `usable` accepts its encoding; otherwise a warning that
/// names `what` and the `consequence` for the model's view.
fn decode_for_view(
    image: &Image,
    what: &str,
    consequence: &str,
    usable: impl Fn(&camera::DecodedImage) -> bool,
) -> Option<camera::DecodedImage> {
    match camera::decode_image(image) {
        Ok(d) if usable(&d) => Some(d),
        Ok(d) => {
            tracing::warn!("{what} encoding {}: {consequence}", d.encoding.as_ros());
            None
        }
        Err(e) => {
            tracing::warn!("{what}: {e}; {consequence}");
            None
        }
    }
}

/// The answer a stop gives to the pending ask, by its kind.
fn cancelled(wait: &Wait) -> Answer {
    match wait {
        Wait::Moving { .. } | Wait::Holding { .. } | Wait::Settling { .. } => {
            Answer::Moved(Err(ServoError::Cancelled))
        }
        Wait::Observing { .. } => Answer::Observed(Err(ServoError::Cancelled)),
        Wait::Viewing { .. } => Answer::Viewed(Err(ServoError::Cancelled)),
        Wait::Reading { .. } => Answer::Read(Err(ServoError::Cancelled)),
    }
}

impl ServoNode {
    /// The servo on `kinematics`, with the accuracy model when one is loaded (GBS and NGVS
    /// goals are refused without one). Fails on parameters the model cannot serve.
    pub fn new(
        params: Params,
        model: Option<OnnxAccuracyModel>,
        kinematics: Kinematics,
    ) -> Result<Self, String> {
        params.validate()?;
        if let Some(m) = &model {
            params
                .fits_model(m, true)
                .map_err(|e| format!("accuracy model {}: {e}", params.model_path))?;
        }
        let mut ports = Ports::default();
        ports.input(topics::REGIONS, QosClass::Reliable, |m| {
            Input::Regions(Box::new(m))
        });
        ports.input(
            topics::DETECTIONS,
            QosClass::Reliable,
            |_: StrawberryDetectionArray| Input::Detections,
        );
        ports.input(topics::JOINTS, QosClass::Reliable, Input::Joints);
        ports.input(topics::COLOUR, QosClass::SensorData, Input::Colour);
        ports.input(topics::DEPTH, QosClass::SensorData, Input::Depth);
        if params.compressed_fallback {
            let colour = format!("{}/compressed", topics::COLOUR);
            ports.input(&colour, QosClass::SensorData, Input::ColourCopy);
            let depth = format!("{}/compressedDepth", topics::DEPTH);
            ports.input(&depth, QosClass::SensorData, Input::DepthCopy);
        }
        ports.input(topics::CAMERA_INFO, QosClass::Reliable, |m| {
            Input::CameraInfo(Box::new(m))
        });
        ports.input(topics::READING, QosClass::Reliable, Input::Reading);
        let inspect =
            ports.action_server::<Inspect>(topics::INSPECT, |e| Input::Inspect(Box::new(e)));
        let arm =
            ports.action_client::<FollowJointTrajectory>(topics::ARM, |u| Input::Arm(Box::new(u)));
        let kin = Arc::new(kinematics);
        Ok(ServoNode {
            params,
            has_model: model.is_some(),
            worker: worker::spawn(model, Arc::clone(&kin))
                .map_err(|e| format!("starting the servoing thread: {e}"))?,
            kin,
            ports,
            inspect,
            arm,
            running: None,
            queued: None,
            wait: None,
            shutting_down: false,
            regions_latest: None,
            detections_at: None,
            q: None,
            colour: CaptureMerge::new(COPY_GRACE),
            depth: CaptureMerge::new(COPY_GRACE),
            image_latest: None,
            depth_recent: VecDeque::new(),
            info_latest: None,
            reading_latest: None,
        })
    }

    pub fn params(&self) -> &Params {
        &self.params
    }

    /// Whether a goal is running.
    pub fn busy(&self) -> bool {
        self.running.is_some()
    }

    /// "3.2 s ago", or `otherwise` when it never happened.
    fn since(at: Option<i64>, now: i64, otherwise: &str) -> String {
        at.map_or(otherwise.to_string(), |at| {
            format!("{:.1} s ago", (now - at) as f64 * 1e-9)
        })
    }

    fn camera_pose(&self, ctx: &Context<'_>) -> PoseStamped {
        let header = Header {
            stamp: ctx.now(),
            frame_id: "base_link".into(),
        };
        PoseStamped {
            pose: self
                .q
                .map(|q| transforms::pose_msg(&self.kin.camera_pose(&q)))
                .unwrap_or_default(),
            header,
        }
    }

    // --- goals -----------------------------------------------------------------------

    fn on_goal(&mut self, id: GoalId, goal: Inspect_Goal, ctx: &mut Context<'_>) {
        if goal.method > Inspect_Goal::METHOD_NGVS_3D
            || (goal.method != Inspect_Goal::METHOD_PBVS && !self.has_model)
            || self.shutting_down
        {
            tracing::warn!(
                "inspect goal refused: method {} {}",
                goal.method,
                if self.shutting_down {
                    "while the servo shuts down"
                } else if !self.has_model {
                    "needs the accuracy model (model_path)"
                } else {
                    "is unknown"
                }
            );
            return ctx.reject(self.inspect, id);
        }
        ctx.accept(self.inspect, id);
        if let Some((old, _)) = self.queued.take() {
            let result = Inspect_Result {
                message: "preempted by a newer goal before it started".into(),
                ..Default::default()
            };
            ctx.end(self.inspect, old, GoalStatus::STATUS_ABORTED, result);
        }
        self.queued = Some((id, goal));
        if self.running.is_some() {
            tracing::info!("new inspect goal: preempting the running one");
            self.stop(Stop::Preempt, ctx);
        } else {
            self.start_queued(ctx);
        }
    }

    fn on_cancel(&mut self, id: GoalId, ctx: &mut Context<'_>) {
        if self.running.as_ref().is_some_and(|r| r.id == id) {
            self.stop(Stop::Cancel, ctx);
        } else if self.queued.as_ref().is_some_and(|(q, _)| *q == id) {
            self.queued = None;
            let result = Inspect_Result {
                message: "cancelled before it started".into(),
                ..Default::default()
            };
            ctx.end(self.inspect, id, GoalStatus::STATUS_CANCELED, result);
        }
    }

    /// Starts the queued goal on the worker (the running one has ended).
    fn start_queued(&mut self, ctx: &mut Context<'_>) {
        let Some((id, goal)) = self.queued.take() else {
            return;
        };
        let job = Job {
            goal,
            params: self.params.clone(),
        };
        self.running = Some(Running { id, stop: None });
        if !self.worker.start(job) {
            return self.worker_lost(ctx);
        }
        self.resume(None, ctx);
    }

    fn finish(&mut self, mut result: Inspect_Result, ctx: &mut Context<'_>) {
        let Some(running) = self.running.take() else {
            return;
        };
        let status = match running.stop {
            Some(Stop::Cancel) => GoalStatus::STATUS_CANCELED,
            Some(stop) => {
                let why = if stop == Stop::Shutdown {
                    "the servo is shutting down"
                } else {
                    "preempted by a newer goal"
                };
                result.message = format!("{why}: {}", result.message);
                GoalStatus::STATUS_ABORTED
            }
            // Nothing read (every berry failed, or none to inspect): the goal did not do
            // what it was sent for; the inspections and the message say why.
            None if result.succeeded == 0 => GoalStatus::STATUS_ABORTED,
            None => GoalStatus::STATUS_SUCCEEDED,
        };
        ctx.end(self.inspect, running.id, status, result);
    }

    fn worker_lost(&mut self, ctx: &mut Context<'_>) {
        tracing::error!("the servoing thread ended (a panic): the goal is aborted");
        self.wait = None;
        if let Some(running) = self.running.take() {
            let result = Inspect_Result {
                message: "the servoing thread failed; see the servo's log".into(),
                ..Default::default()
            };
            ctx.end(self.inspect, running.id, GoalStatus::STATUS_ABORTED, result);
        }
    }

    /// The running goal must stop: the pending ask ends cancelled now, except a move, which
    /// first asks the arm to hold (at shutdown it does not wait for the answer).
    fn stop(&mut self, why: Stop, ctx: &mut Context<'_>) {
        let Some(running) = self.running.as_mut() else {
            return;
        };
        // A cancel wins over a preemption (the client asked for exactly this goal).
        if running.stop.is_none() || why == Stop::Cancel {
            running.stop = Some(why);
        }
        match self.wait.take() {
            Some(Wait::Moving { goal, .. }) => {
                ctx.cancel_goal(self.arm, goal);
                if why == Stop::Shutdown {
                    self.resume(Some(Answer::Moved(Err(ServoError::Cancelled))), ctx);
                } else {
                    let until = ctx.now_ns() + seconds_to_nanos(HOLD_WAIT_S);
                    self.wait = Some(Wait::Holding { goal, until });
                }
            }
            Some(hold @ Wait::Holding { .. }) if why != Stop::Shutdown => self.wait = Some(hold),
            Some(wait) => self.resume(Some(cancelled(&wait)), ctx),
            None => {}
        }
    }

    fn stopping(&self) -> bool {
        self.running.as_ref().is_some_and(|r| r.stop.is_some())
    }

    // --- the lockstep with the worker --------------------------------------------------

    /// Answers the pending ask (if `answer`) and serves the worker's next asks until one has
    /// to wait or its goal is done.
    fn resume(&mut self, mut answer: Option<Answer>, ctx: &mut Context<'_>) {
        loop {
            if let Some(a) = answer.take()
                && !self.worker.answer(a)
            {
                return self.worker_lost(ctx);
            }
            let Some(ask) = self.worker.next() else {
                return self.worker_lost(ctx);
            };
            match self.take_ask(ask, ctx) {
                Flow::Answer(a) => answer = Some(a),
                Flow::Wait(w) => {
                    self.wait = Some(w);
                    return;
                }
                Flow::Finished(result) => {
                    self.finish(*result, ctx);
                    if !self.shutting_down {
                        self.start_queued(ctx);
                    }
                    return;
                }
            }
        }
    }

    fn take_ask(&mut self, ask: Ask, ctx: &mut Context<'_>) -> Flow {
        let now = ctx.now_ns();
        let stopping = self.stopping();
        match ask {
            Ask::State => Flow::Answer(Answer::State {
                q: self.q,
                now: ctx.now(),
            }),
            Ask::Feedback(mut feedback) => {
                if let Some(running) = &self.running {
                    feedback.camera_pose = self.camera_pose(ctx);
                    ctx.feedback(self.inspect, running.id, *feedback);
                }
                Flow::Answer(Answer::GoOn(!stopping))
            }
            Ask::Pose(target) => Flow::Answer(Answer::Pose {
                camera: self.camera_pose(ctx),
                distance_error: self.q.map_or(f64::NAN, |q| {
                    self.kin
                        .inspection_offset(&q, &Vector3::from(target))
                        .distance_error
                }),
            }),
            Ask::Done(result) => Flow::Finished(result),
            Ask::Move(_) if stopping => Flow::Answer(Answer::Moved(Err(ServoError::Cancelled))),
            Ask::Observe { .. } if stopping => {
                Flow::Answer(Answer::Observed(Err(ServoError::Cancelled)))
            }
            Ask::View if stopping => Flow::Answer(Answer::Viewed(Err(ServoError::Cancelled))),
            Ask::Reading if stopping => Flow::Answer(Answer::Read(Err(ServoError::Cancelled))),
            Ask::Move(q) => self.begin_move(q, ctx),
            Ask::Observe { with_view } => {
                let timeout = self.params.observe_timeout;
                Flow::Wait(Wait::Observing {
                    with_view,
                    after: now,
                    until: now + seconds_to_nanos(timeout),
                    timeout,
                    seen: 0,
                    last_reason: String::new(),
                })
            }
            Ask::View => {
                let timeout = self.params.observe_timeout;
                Flow::Wait(Wait::Viewing {
                    after: now,
                    until: now + seconds_to_nanos(timeout),
                    timeout,
                })
            }
            Ask::Reading => {
                let timeout = self.params.observe_timeout;
                let after = now + seconds_to_nanos(self.params.settle_time);
                Flow::Wait(Wait::Reading {
                    after,
                    until: after + seconds_to_nanos(timeout),
                    timeout,
                })
            }
        }
    }

    fn begin_move(&mut self, q: ArmJoints, ctx: &mut Context<'_>) -> Flow {
        let Some(q0) = self.q else {
            let why = "no /joint_states from the arm".to_string();
            return Flow::Answer(Answer::Moved(Err(ServoError::Robot(why))));
        };
        let (goal, duration) =
            arm_controller::move_goal(self.kin.description(), &q0, &q, self.params.speed_fraction);
        let limit_s = duration + self.params.move_timeout;
        Flow::Wait(Wait::Moving {
            goal: ctx.send_goal(self.arm, goal),
            deadline: ctx.now_ns() + seconds_to_nanos(limit_s),
            limit_s,
        })
    }

    /// The answer the pending wait has come to by now, if any (moves advance to settling).
    fn settle_wait(&mut self, ctx: &mut Context<'_>) -> Option<Answer> {
        let now = ctx.now_ns();
        let wait = self.wait.as_ref()?;
        match wait {
            Wait::Moving {
                goal,
                deadline,
                limit_s,
            } if now > *deadline => {
                ctx.cancel_goal(self.arm, *goal);
                let why = format!("the move did not finish within {limit_s:.1} s");
                Some(Answer::Moved(Err(ServoError::Robot(why))))
            }
            Wait::Holding { until, .. } if now >= *until => {
                tracing::warn!("the arm did not confirm the stop within {HOLD_WAIT_S} s");
                Some(Answer::Moved(Err(ServoError::Cancelled)))
            }
            Wait::Settling { until } if now >= *until => Some(Answer::Moved(Ok(()))),
            Wait::Observing {
                until,
                timeout,
                seen,
                last_reason,
                after,
                ..
            } if now >= *until => {
                let why = if *seen > 0 {
                    format!(
                        "{seen} widest-region sets in {timeout} s, none with a usable berry (last: {last_reason})"
                    )
                } else if self.detections_at.is_some_and(|at| at >= *after) {
                    format!(
                        "no /strawberry/widest_regions within {timeout} s although detections arrive (widest_region silent)"
                    )
                } else {
                    format!(
                        "no /strawberry/detections within {timeout} s (detector silent; last {})",
                        Self::since(self.detections_at, now, "never")
                    )
                };
                tracing::warn!("{why}");
                Some(Answer::Observed(Err(ServoError::Perception(why))))
            }
            Wait::Viewing { until, timeout, .. } if now >= *until => {
                let at = self.image_latest.as_ref().map(|(at, _)| *at);
                Some(Answer::Viewed(Err(ServoError::Perception(format!(
                    "no colour image within {timeout} s (camera silent; last {})",
                    Self::since(at, now, "never")
                )))))
            }
            Wait::Reading { until, timeout, .. } if now >= *until => {
                let at = self.reading_latest.as_ref().map(|(at, _)| *at);
                Some(Answer::Read(Err(ServoError::Robot(format!(
                    "spectrometer: no /spectrometer/reading within {timeout} s after the move (last {})",
                    Self::since(at, now, "never")
                )))))
            }
            _ => None,
        }
    }

    /// Looks at the pending wait after an input or a tick; answers it when it is done.
    fn advance(&mut self, ctx: &mut Context<'_>) {
        if let Some(answer) = self.settle_wait(ctx) {
            self.wait = None;
            self.resume(Some(answer), ctx);
        }
    }

    fn on_arm(&mut self, update: ClientUpdate<FollowJointTrajectory>, ctx: &mut Context<'_>) {
        // An arrival past the deadline is a timeout too, whether or not a tick saw it first.
        if let Some(Wait::Moving { deadline, .. }) = self.wait
            && ctx.now_ns() > deadline
        {
            return self.advance(ctx);
        }
        let answer = match (&self.wait, update.event) {
            (Some(Wait::Moving { goal, .. }), event) if *goal == update.goal => {
                match arm_controller::move_outcome(event) {
                    Some(Ok(())) => {
                        let until = ctx.now_ns() + seconds_to_nanos(self.params.settle_time);
                        self.wait = Some(Wait::Settling { until });
                        return self.advance(ctx);
                    }
                    Some(Err(why)) => Answer::Moved(Err(ServoError::Robot(why))),
                    None => return,
                }
            }
            (Some(Wait::Holding { goal, .. }), event) if *goal == update.goal => match event {
                ClientEvent::Done { .. } | ClientEvent::Rejected | ClientEvent::TimedOut => {
                    Answer::Moved(Err(ServoError::Cancelled))
                }
                // Refused (the goal had ended, or is unknown): nothing left to hold.
                ClientEvent::CancelAnswered(code) if code != 0 => {
                    Answer::Moved(Err(ServoError::Cancelled))
                }
                _ => return,
            },
            _ => return,
        };
        self.wait = None;
        self.resume(Some(answer), ctx);
    }

    fn on_regions(&mut self, m: WidestRegionArray, ctx: &mut Context<'_>) {
        let now = ctx.now_ns();
        let ready = match &mut self.wait {
            Some(Wait::Observing {
                with_view,
                after,
                seen,
                last_reason,
                ..
            }) if now >= *after => {
                *seen += 1;
                let targets = usable_targets(&m);
                if !targets.is_empty() || m.regions.is_empty() {
                    Some((targets, *with_view))
                } else {
                    // Sets where every berry lacks depth, TF or camera_info are waited past:
                    // a lost frame must not end an inspection.
                    if let Some(r) = m.regions.iter().find(|r| !r.valid) {
                        *last_reason = r.invalid_reason.clone();
                    }
                    None
                }
            }
            _ => None,
        };
        self.regions_latest = Some((now, m));
        if let Some((targets, with_view)) = ready {
            let view = if with_view { self.view() } else { None };
            self.wait = None;
            self.resume(Some(Answer::Observed(Ok((targets, view)))), ctx);
        }
    }

    fn on_colour(&mut self, image: Image, ctx: &mut Context<'_>) {
        let now = ctx.now_ns();
        // Arrival order is capture order on one transport; across the two, the newest stamp.
        let newer = self.image_latest.as_ref().is_none_or(|(_, old)| {
            let (a, b) = (&image.header.stamp, &old.header.stamp);
            (a.sec, a.nanosec) >= (b.sec, b.nanosec)
        });
        if !newer {
            return;
        }
        self.image_latest = Some((now, image));
        if let Some(Wait::Viewing { after, .. }) = self.wait
            && now >= after
        {
            let answer = if self.info_latest.is_none() {
                Err(ServoError::Perception(
                    "no camera_info received: the view cannot be placed".into(),
                ))
            } else {
                self.view().ok_or_else(|| {
                    ServoError::Perception(
                        "the colour image gave no view for the model (see the log)".into(),
                    )
                })
            };
            self.wait = None;
            self.resume(Some(Answer::Viewed(answer)), ctx);
        }
    }

    fn on_depth(&mut self, image: Image) {
        if self.depth_recent.len() == DEPTH_FRAMES_KEPT {
            self.depth_recent.pop_front();
        }
        self.depth_recent.push_back(image);
    }

    fn on_reading(&mut self, reading: SpectrometerReading, ctx: &mut Context<'_>) {
        let now = ctx.now_ns();
        if let Some(Wait::Reading { after, .. }) = self.wait
            && now >= after
        {
            self.reading_latest = Some((now, reading.clone()));
            self.wait = None;
            return self.resume(Some(Answer::Read(Ok(reading))), ctx);
        }
        self.reading_latest = Some((now, reading));
    }

    /// The copies of colour and depth frames lost on the network, once their grace is over.
    fn deliver_copies(&mut self, ctx: &mut Context<'_>) {
        let now = ctx.since_origin();
        for frame in self.depth.due(now) {
            match frame {
                Ok(img) => self.on_depth(img),
                Err(e) => tracing::warn!("depth (compressed) frame: {e}"),
            }
        }
        for frame in self.colour.due(now) {
            match frame {
                Ok(img) => self.on_colour(img, ctx),
                Err(e) => tracing::warn!("colour (compressed) frame: {e}"),
            }
        }
    }

    /// The model's view around the spectrometer's aim in the latest colour image, with the
    /// aligned depth of the same stamp (else the newest) for RGB-D models.
    fn view(&self) -> Option<View> {
        let (image, info) = (
            self.image_latest.as_ref().map(|(_, i)| i)?,
            self.info_latest.as_ref()?,
        );
        let colour = decode_for_view(image, "colour image", "no view for the model", |d| {
            d.rgb8().is_some()
        })?;
        let depth = self
            .depth_recent
            .iter()
            .rev()
            .find(|d| d.header.stamp == image.header.stamp)
            .or(self.depth_recent.back());
        let depth = depth.and_then(|depth| {
            let decoded = decode_for_view(depth, "depth image", "a view without depth", |d| {
                d.depth_m().is_some()
            })?;
            if (decoded.width, decoded.height) != (colour.width, colour.height) {
                tracing::warn!(
                    "depth {}x{} is not aligned to colour {}x{}: a view without depth",
                    decoded.width,
                    decoded.height,
                    colour.width,
                    colour.height
                );
                return None;
            }
            Some(decoded)
        });
        servoing::frame_view(
            colour.rgb8()?,
            depth.as_ref().and_then(|d| d.depth_m()),
            (colour.width, colour.height),
            (info.k[2], info.k[5], info.k[4]),
            self.kin.projector_below_camera(),
            self.params.rho,
        )
        .map_err(|e| tracing::warn!("no view for the model: {e}"))
        .ok()
    }
}

impl Component for ServoNode {
    type Params = Params;
    type Input = Input;

    fn ports(&self) -> &Ports<Input> {
        &self.ports
    }

    fn on_input(&mut self, input: Input, ctx: &mut Context<'_>) {
        match input {
            Input::Regions(m) => self.on_regions(*m, ctx),
            Input::Detections => self.detections_at = Some(ctx.now_ns()),
            Input::Joints(m) => {
                if let Some(q) = arm_controller::messages::arm_positions(&m) {
                    self.q = Some(q);
                }
            }
            Input::Colour(img) => {
                if let Some(img) = self.colour.raw(img) {
                    self.on_colour(img, ctx);
                }
            }
            Input::Depth(img) => {
                if let Some(img) = self.depth.raw(img) {
                    self.on_depth(img);
                }
            }
            Input::ColourCopy(m) => self.colour.compressed(m, ctx.since_origin()),
            Input::DepthCopy(m) => self.depth.compressed(m, ctx.since_origin()),
            Input::CameraInfo(info) => self.info_latest = Some(*info),
            Input::Reading(r) => self.on_reading(r, ctx),
            Input::Inspect(event) => match *event {
                ActionEvent::Goal { id, goal } => self.on_goal(id, goal, ctx),
                ActionEvent::Cancel { id } => self.on_cancel(id, ctx),
            },
            Input::Arm(update) => self.on_arm(*update, ctx),
        }
    }

    fn tick_period(&self) -> Option<Duration> {
        Some(TICK)
    }

    fn on_tick(&mut self, ctx: &mut Context<'_>) {
        self.deliver_copies(ctx);
        self.advance(ctx);
    }

    fn on_params(&mut self, params: &Params) -> Result<(), String> {
        // The uncertainty gates and 3D GBS are checked against the model at each goal's
        // start (the worker holds the model); the timing and rho apply from the next wait.
        self.params = params.clone();
        Ok(())
    }

    fn on_shutdown(&mut self, ctx: &mut Context<'_>) {
        self.shutting_down = true;
        if let Some((id, _)) = self.queued.take() {
            let result = Inspect_Result {
                message: "the servo is shutting down".into(),
                ..Default::default()
            };
            ctx.end(self.inspect, id, GoalStatus::STATUS_ABORTED, result);
        }
        self.stop(Stop::Shutdown, ctx);
    }
}
