//! The row inspector's logic as a [`Component`]: `/inspect_row` goals, odometry, joint
//! states, widest regions and the detector's debug image in; goals to `navigate_to_pose`,
//! `/inspect` and the arm's trajectory action, the berry map and its markers out. The row
//! inspection runs on the [`Worker`] in lockstep; each drive, move, look and servo goal it asks
//! for is a [`Wait`] here, advanced by inputs and ticks, so a cancel or a shutdown stops the
//! base, the servo or the arm within the input that brings it, and every timeout runs on the
//! component's clock.

use std::time::Duration;

use interfaces::action_msgs::msg::GoalStatus;
use interfaces::control_msgs::action::FollowJointTrajectory;
use interfaces::geometry_msgs::msg::PoseStamped;
use interfaces::nav_msgs::msg::Odometry;
use interfaces::nav2_msgs::action::{NavigateToPose, NavigateToPose_Goal};
use interfaces::sensor_msgs::msg::{Image, JointState};
use interfaces::std_msgs::msg::Header;
use interfaces::strawberry_interfaces::action::{
    Inspect, InspectRow, InspectRow_Goal, InspectRow_Result,
};
use interfaces::strawberry_interfaces::msg::{BerryMap as BerryMapMsg, WidestRegionArray};
use interfaces::visualization_msgs::msg::MarkerArray;
use kinematics::Kinematics;
use mobile_base::Pose2;
use node_runtime::clock::seconds_to_nanos;
use node_runtime::component::{ActionClientPort, ActionPort, ClientEvent, ClientUpdate};
use node_runtime::{ActionEvent, Component, Context, GoalId, NodeParams, Output, Ports, QosClass};

use row_inspection::InspectFailure;

use crate::messages;
use crate::params::Params;
use crate::worker::{self, Answer, Ask, Job, Worker};

/// The topics and actions.
pub mod topics {
    pub const INSPECT_ROW: &str = "/inspect_row";
    pub const NAVIGATE: &str = "/navigate_to_pose";
    pub const INSPECT: &str = "/inspect";
    pub const ARM: &str = arm_controller::ACTION_NAME;
    pub const ODOM: &str = "/odom";
    pub const JOINTS: &str = "/joint_states";
    pub const REGIONS: &str = "/strawberry/widest_regions";
    pub const DEBUG_IMAGE: &str = "/strawberry/debug_image";
    pub const BERRY_MAP: &str = "/row/berry_map";
    pub const BERRY_MARKERS: &str = "/row/berry_markers";
}

const TICK: Duration = Duration::from_millis(10);
/// How long the base or the servo may take to confirm a cancel before the row goes on.
const UNWIND_S: f64 = 0.4;
/// How long a goal waits for the first odometry and joint states.
const READY_S: f64 = 3.0;
/// An arm move may take this much longer than planned.
const MOVE_SLACK_S: f64 = 5.0;

pub enum Input {
    Odom(Box<Odometry>),
    Joints(JointState),
    Regions(Box<WidestRegionArray>),
    DebugImage(Image),
    InspectRow(Box<ActionEvent<InspectRow_Goal>>),
    Navigate(Box<ClientUpdate<NavigateToPose>>),
    Inspect(Box<ClientUpdate<Inspect>>),
    Arm(Box<ClientUpdate<FollowJointTrajectory>>),
}

/// What the worker's pending ask waits for.
enum Wait {
    Ready {
        until: i64,
    },
    Driving {
        goal: GoalId,
        until: i64,
    },
    Moving {
        goal: GoalId,
        until: i64,
    },
    Regions {
        after: i64,
        until: i64,
        timeout: f64,
    },
    Inspecting {
        goal: GoalId,
        until: i64,
    },
    /// A client's goal was cancelled: `then` answers once the server says it ended, or at
    /// `until`.
    Unwinding {
        goal: GoalId,
        until: i64,
        then: Answer,
    },
}

enum Flow {
    Answer(Answer),
    Wait(Wait),
    Finished(Box<InspectRow_Result>, bool),
}

struct Running {
    id: GoalId,
    cancel: bool,
}

pub struct RowInspectorNode {
    params: Params,
    kinematics: Kinematics,
    worker: Worker,
    ports: Ports<Input>,
    inspect_row: ActionPort<InspectRow>,
    navigate: ActionClientPort<NavigateToPose>,
    inspect: ActionClientPort<Inspect>,
    arm: ActionClientPort<FollowJointTrajectory>,
    map_out: Output<BerryMapMsg>,
    markers_out: Output<MarkerArray>,
    running: Option<Running>,
    goals: usize,
    wait: Option<Wait>,
    shutting_down: bool,
    pose: Option<Pose2>,
    q: Option<[f64; 5]>,
    image_latest: Option<Image>,
}

fn terminal<A: interfaces::RosAction>(event: &ClientEvent<A>) -> bool {
    matches!(
        event,
        ClientEvent::Done { .. } | ClientEvent::Rejected | ClientEvent::TimedOut
    )
}

impl RowInspectorNode {
    pub fn new(params: Params, kinematics: Kinematics) -> Result<Self, String> {
        params.validate()?;
        let mut ports = Ports::default();
        ports.input(topics::ODOM, QosClass::Reliable, |o| {
            Input::Odom(Box::new(o))
        });
        ports.input(topics::JOINTS, QosClass::Reliable, Input::Joints);
        ports.input(topics::REGIONS, QosClass::Reliable, |m| {
            Input::Regions(Box::new(m))
        });
        ports.input(topics::DEBUG_IMAGE, QosClass::SensorData, Input::DebugImage);
        let inspect_row = ports
            .action_server::<InspectRow>(topics::INSPECT_ROW, |e| Input::InspectRow(Box::new(e)));
        let navigate = ports
            .action_client::<NavigateToPose>(topics::NAVIGATE, |u| Input::Navigate(Box::new(u)));
        let inspect =
            ports.action_client::<Inspect>(topics::INSPECT, |u| Input::Inspect(Box::new(u)));
        let arm =
            ports.action_client::<FollowJointTrajectory>(topics::ARM, |u| Input::Arm(Box::new(u)));
        let map_out = ports.output(topics::BERRY_MAP, QosClass::Latched);
        let markers_out = ports.output(topics::BERRY_MARKERS, QosClass::Latched);
        // The worker plans on its own copy of the kinematics.
        let worker_kinematics = Kinematics::new(kinematics.description().clone())
            .map_err(|e| format!("the arm's kinematics: {e}"))?;
        Ok(RowInspectorNode {
            params,
            kinematics,
            worker: worker::spawn(worker_kinematics)
                .map_err(|e| format!("starting the row inspection thread: {e}"))?,
            ports,
            inspect_row,
            navigate,
            inspect,
            arm,
            map_out,
            markers_out,
            running: None,
            goals: 0,
            wait: None,
            shutting_down: false,
            pose: None,
            q: None,
            image_latest: None,
        })
    }

    pub fn params(&self) -> &Params {
        &self.params
    }

    pub fn busy(&self) -> bool {
        self.running.is_some()
    }

    fn stopping(&self) -> bool {
        self.shutting_down || self.running.as_ref().is_some_and(|r| r.cancel)
    }

    fn on_goal(&mut self, id: GoalId, goal: InspectRow_Goal, ctx: &mut Context<'_>) {
        if self.running.is_some() || self.shutting_down {
            // One row at a time.
            tracing::warn!("an InspectRow goal arrived while one runs (or at shutdown): rejected");
            return ctx.reject(self.inspect_row, id);
        }
        ctx.accept(self.inspect_row, id);
        self.goals += 1;
        self.running = Some(Running { id, cancel: false });
        let job = Job {
            goal,
            params: self.params.clone(),
            number: self.goals,
        };
        if !self.worker.start(job) {
            return self.worker_lost(ctx);
        }
        self.resume(None, ctx);
    }

    fn worker_lost(&mut self, ctx: &mut Context<'_>) {
        tracing::error!("the row inspection thread ended (a panic): the goal is aborted");
        self.wait = None;
        if let Some(running) = self.running.take() {
            let result = InspectRow_Result {
                message: "the row inspection thread failed; see the log".into(),
                ..Default::default()
            };
            ctx.end(
                self.inspect_row,
                running.id,
                GoalStatus::STATUS_ABORTED,
                result,
            );
        }
    }

    fn finish(&mut self, mut result: InspectRow_Result, ok: bool, ctx: &mut Context<'_>) {
        let Some(running) = self.running.take() else {
            return;
        };
        tracing::info!("InspectRow goal {}: {}", self.goals, result.message);
        let status = if running.cancel {
            GoalStatus::STATUS_CANCELED
        } else if self.shutting_down {
            result.message = format!("the row inspector is shutting down: {}", result.message);
            GoalStatus::STATUS_ABORTED
        } else if ok {
            GoalStatus::STATUS_SUCCEEDED
        } else {
            GoalStatus::STATUS_ABORTED
        };
        ctx.end(self.inspect_row, running.id, status, result);
    }

    /// Stops what the pending ask waits for: a drive or a servo goal is cancelled and
    /// (unless shutting down) given a moment to confirm; anything else answers now.
    fn stop(&mut self, ctx: &mut Context<'_>) {
        let now = ctx.now_ns();
        let shutdown = self.shutting_down;
        let Some(wait) = self.wait.take() else {
            return;
        };
        let answer = match wait {
            Wait::Ready { .. } => Answer::Ready(None),
            Wait::Regions { .. } => Answer::Regions(Err("cancelled".into())),
            Wait::Moving { goal, .. } => {
                ctx.cancel_goal(self.arm, goal);
                Answer::Moved(Err("cancelled".into()))
            }
            Wait::Driving { goal, .. } => {
                ctx.cancel_goal(self.navigate, goal);
                let then = Answer::Driven(Err("navigation cancelled".into()));
                if shutdown {
                    then
                } else {
                    let until = now + seconds_to_nanos(UNWIND_S);
                    self.wait = Some(Wait::Unwinding { goal, until, then });
                    return;
                }
            }
            Wait::Inspecting { goal, .. } => {
                ctx.cancel_goal(self.inspect, goal);
                let then = Answer::Inspected(Err(InspectFailure::Cancelled));
                if shutdown {
                    then
                } else {
                    let until = now + seconds_to_nanos(UNWIND_S);
                    self.wait = Some(Wait::Unwinding { goal, until, then });
                    return;
                }
            }
            Wait::Unwinding { then, .. } if shutdown => then,
            unwinding @ Wait::Unwinding { .. } => {
                self.wait = Some(unwinding);
                return;
            }
        };
        self.resume(Some(answer), ctx);
    }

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
                Flow::Finished(result, ok) => return self.finish(*result, ok, ctx),
            }
        }
    }

    fn take_ask(&mut self, ask: Ask, ctx: &mut Context<'_>) -> Flow {
        let now = ctx.now_ns();
        let stopping = self.stopping();
        match ask {
            Ask::State => Flow::Answer(Answer::State {
                now: ctx.now(),
                pose: self.pose.unwrap_or_default(),
                q: self.q,
                stopping,
            }),
            Ask::Publish { feedback, map } => {
                if let (Some(f), Some(running)) = (feedback, &self.running) {
                    ctx.feedback(self.inspect_row, running.id, f);
                }
                let message = map.map(|map| {
                    let stamp = ctx.now();
                    let message = messages::berry_map(&map, &stamp);
                    ctx.publish(self.map_out, message.clone());
                    ctx.publish(self.markers_out, messages::markers(&map, &stamp));
                    message
                });
                Flow::Answer(Answer::Published(message))
            }
            Ask::Done(result, ok) => Flow::Finished(result, ok),
            Ask::Ready if stopping => Flow::Answer(Answer::Ready(None)),
            Ask::Drive(_) if stopping => {
                Flow::Answer(Answer::Driven(Err("navigation cancelled".into())))
            }
            Ask::MoveArm(_) if stopping => Flow::Answer(Answer::Moved(Err("cancelled".into()))),
            Ask::Regions if stopping => Flow::Answer(Answer::Regions(Err("cancelled".into()))),
            Ask::Inspect(_) if stopping => {
                Flow::Answer(Answer::Inspected(Err(InspectFailure::Cancelled)))
            }
            Ask::Ready => match self.pose {
                Some(pose) if self.q.is_some() => Flow::Answer(Answer::Ready(Some(pose))),
                _ => Flow::Wait(Wait::Ready {
                    until: now + seconds_to_nanos(READY_S),
                }),
            },
            Ask::Drive(pose) => {
                let goal = NavigateToPose_Goal {
                    pose: PoseStamped {
                        header: Header {
                            stamp: ctx.now(),
                            frame_id: "odom".into(),
                        },
                        pose: transforms::pose_msg(&pose.to_isometry()),
                    },
                    behavior_tree: String::new(),
                };
                Flow::Wait(Wait::Driving {
                    goal: ctx.send_goal(self.navigate, goal),
                    until: now + seconds_to_nanos(self.params.navigate_timeout),
                })
            }
            Ask::MoveArm(q) => {
                let Some(q0) = self.q else {
                    let why = "no /joint_states from the arm".to_string();
                    return Flow::Answer(Answer::Moved(Err(why)));
                };
                let (goal, duration) = arm_controller::move_goal(
                    self.kinematics.description(),
                    &q0,
                    &q,
                    self.params.speed_fraction,
                );
                Flow::Wait(Wait::Moving {
                    goal: ctx.send_goal(self.arm, goal),
                    until: now + seconds_to_nanos(duration + MOVE_SLACK_S),
                })
            }
            Ask::Regions => {
                let after = now + seconds_to_nanos(self.params.settle_time);
                let timeout = self.params.observe_timeout;
                Flow::Wait(Wait::Regions {
                    after,
                    until: after + seconds_to_nanos(timeout),
                    timeout,
                })
            }
            Ask::Inspect(goal) => Flow::Wait(Wait::Inspecting {
                goal: ctx.send_goal(self.inspect, goal),
                until: now + seconds_to_nanos(self.params.inspect_timeout),
            }),
        }
    }

    /// Timeouts of the pending wait.
    fn on_time(&mut self, ctx: &mut Context<'_>) {
        let now = ctx.now_ns();
        let Some(wait) = self.wait.take() else {
            return;
        };
        let answer = match wait {
            Wait::Ready { until } if now >= until => Answer::Ready(None),
            Wait::Driving { goal, until } if now >= until => {
                ctx.cancel_goal(self.navigate, goal);
                let then = Answer::Driven(Err("navigation timed out".into()));
                let until = now + seconds_to_nanos(UNWIND_S);
                self.wait = Some(Wait::Unwinding { goal, until, then });
                return;
            }
            Wait::Moving { goal, until } if now >= until => {
                ctx.cancel_goal(self.arm, goal);
                Answer::Moved(Err("the arm did not finish its move".into()))
            }
            Wait::Regions { until, timeout, .. } if now >= until => Answer::Regions(Err(format!(
                "no /strawberry/widest_regions within {timeout} s of the view"
            ))),
            Wait::Inspecting { goal, until } if now >= until => {
                ctx.cancel_goal(self.inspect, goal);
                let then = Answer::Inspected(Err(InspectFailure::Failed(
                    "the servo did not answer in time".into(),
                )));
                let until = now + seconds_to_nanos(UNWIND_S);
                self.wait = Some(Wait::Unwinding { goal, until, then });
                return;
            }
            Wait::Unwinding { until, then, .. } if now >= until => then,
            pending => {
                self.wait = Some(pending);
                return;
            }
        };
        self.resume(Some(answer), ctx);
    }

    /// A client goal's news: `answer` (what it means for a running drive, move or servo goal)
    /// answers the pending wait when it is that wait's goal; an end answers an unwinding one.
    fn client_news(
        &mut self,
        goal: GoalId,
        ended: bool,
        answer: Option<Answer>,
        ctx: &mut Context<'_>,
    ) {
        let answer = match &self.wait {
            Some(Wait::Unwinding { goal: g, .. }) if *g == goal && ended => {
                match self.wait.take() {
                    Some(Wait::Unwinding { then, .. }) => Some(then),
                    _ => None,
                }
            }
            Some(
                Wait::Driving { goal: g, .. }
                | Wait::Moving { goal: g, .. }
                | Wait::Inspecting { goal: g, .. },
            ) if *g == goal => answer.inspect(|_| self.wait = None),
            _ => None,
        };
        if let Some(a) = answer {
            self.resume(Some(a), ctx);
        }
    }
}

impl Component for RowInspectorNode {
    type Params = Params;
    type Input = Input;

    fn ports(&self) -> &Ports<Input> {
        &self.ports
    }

    fn on_input(&mut self, input: Input, ctx: &mut Context<'_>) {
        match input {
            Input::Odom(o) => {
                self.pose = Some(Pose2::from_isometry(&transforms::pose_isometry(
                    &o.pose.pose,
                )));
                self.check_ready(ctx);
            }
            Input::Joints(m) => {
                if let Some(q) = arm_controller::messages::arm_positions(&m) {
                    self.q = Some(q);
                    self.check_ready(ctx);
                }
            }
            Input::Regions(m) => {
                if let Some(Wait::Regions { after, .. }) = self.wait
                    && ctx.now_ns() > after
                {
                    self.wait = None;
                    let answer = Answer::Regions(Ok((*m, self.image_latest.clone())));
                    self.resume(Some(answer), ctx);
                }
            }
            Input::DebugImage(image) => self.image_latest = Some(image),
            Input::InspectRow(event) => match *event {
                ActionEvent::Goal { id, goal } => self.on_goal(id, goal, ctx),
                ActionEvent::Cancel { id } => {
                    if let Some(running) = self.running.as_mut()
                        && running.id == id
                    {
                        tracing::info!("InspectRow cancel requested");
                        running.cancel = true;
                        self.stop(ctx);
                    }
                }
            },
            Input::Navigate(u) => {
                let ended = terminal(&u.event);
                let answer = match u.event {
                    ClientEvent::Done { status, .. } if status == GoalStatus::STATUS_SUCCEEDED => {
                        Some(Ok(()))
                    }
                    ClientEvent::Done { result, .. } => Some(Err(format!(
                        "{} (error {})",
                        result.error_msg, result.error_code
                    ))),
                    ClientEvent::Rejected => Some(Err("navigate_to_pose refused the goal".into())),
                    ClientEvent::TimedOut => Some(Err(
                        "navigate_to_pose: no answer from the base driver".into(),
                    )),
                    _ => None,
                };
                self.client_news(u.goal, ended, answer.map(Answer::Driven), ctx);
            }
            Input::Inspect(u) => {
                let ended = terminal(&u.event);
                let answer = match u.event {
                    ClientEvent::Done { result, .. } => Some(Ok(result)),
                    ClientEvent::Rejected => Some(Err(InspectFailure::Failed(
                        "/inspect refused the goal".into(),
                    ))),
                    ClientEvent::TimedOut => Some(Err(InspectFailure::Failed(
                        "/inspect: no answer from the servo".into(),
                    ))),
                    _ => None,
                };
                self.client_news(u.goal, ended, answer.map(Answer::Inspected), ctx);
            }
            Input::Arm(u) => {
                let ended = terminal(&u.event);
                let answer = arm_controller::move_outcome(u.event).map(Answer::Moved);
                self.client_news(u.goal, ended, answer, ctx);
            }
        }
    }

    fn tick_period(&self) -> Option<Duration> {
        Some(TICK)
    }

    fn on_tick(&mut self, ctx: &mut Context<'_>) {
        self.on_time(ctx);
    }

    fn on_params(&mut self, params: &Params) -> Result<(), String> {
        // Read at each goal's start (and each wait's timing from the next wait).
        self.params = params.clone();
        Ok(())
    }

    fn on_shutdown(&mut self, ctx: &mut Context<'_>) {
        self.shutting_down = true;
        self.stop(ctx);
    }
}

impl RowInspectorNode {
    fn check_ready(&mut self, ctx: &mut Context<'_>) {
        if let (Some(Wait::Ready { .. }), Some(pose), Some(_)) = (&self.wait, self.pose, self.q) {
            self.wait = None;
            self.resume(Some(Answer::Ready(Some(pose))), ctx);
        }
    }
}
