//! Action clients for any [`RosAction`]: send goals, follow their feedback and status, fetch
//! results and cancel, against our own [`crate::ActionServer`]s (sim, arm driver, servo) and
//! rmw_fastrtps servers (ros2-client's `Enhanced` mapping; `Cyclone` for rmw_cyclonedds ones).
//!
//! Polled like the server: the node calls [`ActionClient::poll`] in its loop, then reads
//! [`ActionClient::state`], [`ActionClient::take_feedback`] and [`ActionClient::result`].
//!
//! There is no spinner in our nodes, so the client cannot see when the server's endpoints
//! match; a request written before they do is lost. So unanswered requests are sent again
//! with the same goal id: servers refuse a repeated id (rcl_action does too), and the client
//! counts a goal accepted when any copy is, rejected only when every copy was or no accepted
//! answer came within a grace period after a refusal.

use std::collections::BTreeMap;
use std::time::{Duration, Instant};

use interfaces::RosAction;
use interfaces::action_msgs::msg::GoalStatus;
use ros2_client::action::{ActionClientQosPolicies, GoalStatusEnum};
use ros2_client::service::ServiceMapping;
use ros2_client::{ActionTypeName, Message, Name, RmwRequestId};

use crate::qos::QosClass;
use crate::{GoalId, Node, NodeParams, RuntimeError};

/// Where a goal sent by this client stands.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum GoalState {
    /// Sent; the server has not answered yet.
    Pending,
    /// The server refused it.
    Rejected,
    /// Accepted; the latest `action_msgs/GoalStatus` code (ACCEPTED, EXECUTING, CANCELING).
    Active(i8),
    /// Ended with this status (SUCCEEDED, CANCELED, ABORTED); the result is in
    /// [`ActionClient::result`].
    Done(i8),
    /// No answer to the goal request within the client's `goal_timeout`.
    TimedOut,
}

impl GoalState {
    pub fn is_terminal(self) -> bool {
        matches!(
            self,
            GoalState::Rejected | GoalState::Done(_) | GoalState::TimedOut
        )
    }
}

/// Re-send and give-up times.
#[derive(Debug, Clone, Copy)]
pub struct ClientTiming {
    /// An unanswered request is sent again after this long.
    pub resend_after: Duration,
    /// A goal with no answer at all after this long is [`GoalState::TimedOut`].
    pub goal_timeout: Duration,
    /// After a refusal, wait this long for an acceptance of an earlier copy.
    pub reject_grace: Duration,
}

impl Default for ClientTiming {
    fn default() -> Self {
        ClientTiming {
            resend_after: Duration::from_millis(500),
            goal_timeout: Duration::from_secs(10),
            reject_grace: Duration::from_millis(600),
        }
    }
}

struct ClientGoal<A: RosAction> {
    goal: A::Goal,
    ros_id: ros2_client::action::GoalId,
    state: GoalState,
    sent: Instant,
    last_send: Instant,
    copies: usize,
    refusals: usize,
    first_refusal: Option<Instant>,
    result_requested: Option<Instant>,
    result: Option<A::Result>,
    feedback: Vec<A::Feedback>,
    cancel_sent: Option<Instant>,
    /// `action_msgs/srv/CancelGoal` return code, once answered.
    cancel_code: Option<i8>,
}

type Inner<A> = ros2_client::action::ActionClient<
    <A as RosAction>::Goal,
    <A as RosAction>::Result,
    <A as RosAction>::Feedback,
>;

/// A polled action client of action type `A`.
pub struct ActionClient<A: RosAction>
where
    A::Goal: Message,
    A::Result: Message,
    A::Feedback: Message,
{
    name: String,
    inner: Inner<A>,
    timing: ClientTiming,
    goals: BTreeMap<GoalId, ClientGoal<A>>,
    goal_requests: BTreeMap<RmwRequestId, GoalId>,
    result_requests: BTreeMap<RmwRequestId, GoalId>,
    cancel_requests: BTreeMap<RmwRequestId, GoalId>,
    /// Feedback kept per goal (oldest dropped).
    feedback_depth: usize,
}

/// Why [`ActionClient::cancel_and_wait`] could not confirm a cancel.
#[derive(Debug, thiserror::Error)]
pub enum CancelError {
    #[error(transparent)]
    Runtime(RuntimeError),
    #[error("the goal ended with status {0} before the cancel took effect")]
    EndedFirst(i8),
    #[error("the server refused the cancel (CancelGoal code {0})")]
    Refused(i8),
    #[error("no answer to the cancel within {0:?}: the goal may still be running")]
    NoAnswer(Duration),
}

/// How often a running goal's result request is re-sent (a lost reliable request is rare).
const RESULT_RESEND_WHILE_ACTIVE: Duration = Duration::from_secs(30);

fn status_code(s: GoalStatusEnum) -> i8 {
    s as i8
}

fn dds(what: &str, e: impl std::error::Error + Send + Sync + 'static) -> RuntimeError {
    crate::dds_call(what, e)
}

impl<A: RosAction> ActionClient<A>
where
    A::Goal: Message,
    A::Result: Message,
    A::Feedback: Message,
{
    /// A client of the action `name` (resolved against the node's namespace and remaps) in the
    /// `Enhanced` request mapping (our servers, rmw_fastrtps).
    pub fn new<P: NodeParams>(node: &mut Node<P>, name: &str) -> Result<Self, RuntimeError> {
        Self::with_mapping(node, name, ServiceMapping::Enhanced)
    }

    /// As [`Self::new`] in a chosen request mapping (`Cyclone` for rmw_cyclonedds servers).
    pub fn with_mapping<P: NodeParams>(
        node: &mut Node<P>,
        name: &str,
        mapping: ServiceMapping,
    ) -> Result<Self, RuntimeError> {
        let resolved = node.resolve(name);
        Self::on_ros_node(node.ros_node(), &resolved, mapping)
    }

    /// As [`Self::with_mapping`] on a ros2-client node, `resolved` already resolved (a
    /// component's port).
    pub fn on_ros_node(
        ros_node: &mut ros2_client::Node,
        resolved: &str,
        mapping: ServiceMapping,
    ) -> Result<Self, RuntimeError> {
        let resolved = resolved.to_owned();
        let ros_name =
            Name::parse(&resolved).map_err(|e| RuntimeError::Name(format!("{resolved}: {e:?}")))?;
        let mut parts = A::TYPE_NAME.split('/');
        let (pkg, _, type_name) = (
            parts.next().unwrap_or_default(),
            parts.next().unwrap_or_default(),
            parts.next().unwrap_or_default(),
        );
        let qos = ActionClientQosPolicies {
            goal_service: QosClass::Services.profile(),
            result_service: QosClass::Services.profile(),
            cancel_service: QosClass::Services.profile(),
            feedback_subscription: QosClass::Reliable.profile(),
            status_subscription: QosClass::ActionStatus.profile(),
        };
        let inner = ros_node
            .create_action_client::<A::Goal, A::Result, A::Feedback>(
                mapping,
                &ros_name,
                &ActionTypeName::new(pkg, type_name),
                qos,
            )
            .map_err(|e| dds(&format!("action client {resolved}"), e))?;
        Ok(ActionClient {
            name: resolved,
            inner,
            timing: ClientTiming::default(),
            goals: BTreeMap::new(),
            goal_requests: BTreeMap::new(),
            result_requests: BTreeMap::new(),
            cancel_requests: BTreeMap::new(),
            feedback_depth: 100,
        })
    }

    pub fn with_timing(mut self, timing: ClientTiming) -> Self {
        self.timing = timing;
        self
    }

    pub fn name(&self) -> &str {
        &self.name
    }

    /// Send a goal; returns its id. Follow it with [`Self::poll`] and [`Self::state`].
    pub fn send_goal(&mut self, goal: A::Goal) -> Result<GoalId, RuntimeError> {
        let ros_id = ros2_client::action::GoalId::new_random();
        let id = *ros_id.uuid.as_bytes();
        let now = Instant::now();
        self.goals.insert(
            id,
            ClientGoal {
                goal,
                ros_id,
                state: GoalState::Pending,
                sent: now,
                last_send: now,
                copies: 0,
                refusals: 0,
                first_refusal: None,
                result_requested: None,
                result: None,
                feedback: Vec::new(),
                cancel_sent: None,
                cancel_code: None,
            },
        );
        self.write_goal(&id)?;
        Ok(id)
    }

    fn write_goal(&mut self, id: &GoalId) -> Result<(), RuntimeError> {
        let goal = self.goals.get_mut(id).expect("known goal");
        let request = ros2_client::action::SendGoalRequest {
            goal_id: goal.ros_id,
            goal: goal.goal.clone(),
        };
        let request_id = self
            .inner
            .goal_client()
            .send_request(request)
            .map_err(|e| dds(&format!("{} send_goal", self.name), e))?;
        goal.copies += 1;
        goal.last_send = Instant::now();
        self.goal_requests.insert(request_id, *id);
        Ok(())
    }

    fn write_result_request(&mut self, id: &GoalId) -> Result<(), RuntimeError> {
        let goal = self.goals.get_mut(id).expect("known goal");
        let request_id = self
            .inner
            .request_result(goal.ros_id)
            .map_err(|e| dds(&format!("{} get_result", self.name), e))?;
        goal.result_requested = Some(Instant::now());
        self.result_requests.insert(request_id, *id);
        Ok(())
    }

    fn write_cancel(&mut self, id: &GoalId) -> Result<(), RuntimeError> {
        let goal = self.goals.get_mut(id).expect("known goal");
        let request_id = self
            .inner
            .cancel_goal(goal.ros_id)
            .map_err(|e| dds(&format!("{} cancel_goal", self.name), e))?;
        goal.cancel_sent = Some(Instant::now());
        self.cancel_requests.insert(request_id, *id);
        Ok(())
    }

    /// Ask the server to cancel `id`. The goal ends CANCELED (or as it would have, if it was
    /// too late); [`Self::cancel_response`] gives the server's answer.
    pub fn cancel(&mut self, id: &GoalId) -> Result<(), RuntimeError> {
        match self.goals.get(id) {
            None => Err(RuntimeError::Dds(format!("{}: unknown goal", self.name))),
            Some(g) if g.state.is_terminal() => Ok(()),
            Some(_) => {
                self.goals.get_mut(id).expect("known").cancel_code = None;
                self.write_cancel(id)
            }
        }
    }

    /// Read everything that arrived and re-send what went unanswered. Call it in the loop.
    pub fn poll(&mut self) -> Result<(), RuntimeError> {
        let now = Instant::now();
        self.read_goal_responses(now);
        self.read_statuses();
        self.read_feedback();
        self.read_results();
        self.read_cancel_responses();
        // Decide refusals, time-outs and re-sends.
        let ids: Vec<GoalId> = self.goals.keys().copied().collect();
        for id in ids {
            let t = self.timing;
            let goal = self.goals.get_mut(&id).expect("known");
            match goal.state {
                GoalState::Pending => {
                    if goal
                        .first_refusal
                        .is_some_and(|r| goal.refusals >= goal.copies || now - r > t.reject_grace)
                    {
                        goal.state = GoalState::Rejected;
                    } else if now - goal.sent > t.goal_timeout {
                        goal.state = GoalState::TimedOut;
                    } else if goal.first_refusal.is_none() && now - goal.last_send > t.resend_after
                    {
                        self.write_goal(&id)?;
                    }
                }
                GoalState::Active(_) => {
                    // Results are answered when the goal ends; a lost request is re-sent, but
                    // rarely: the server answers every waiting copy with the whole result.
                    let due = goal
                        .result_requested
                        .is_none_or(|at| now - at > RESULT_RESEND_WHILE_ACTIVE);
                    let cancel_due = goal.cancel_code.is_none()
                        && goal.cancel_sent.is_some_and(|at| now - at > t.resend_after);
                    if due {
                        self.write_result_request(&id)?;
                    }
                    if cancel_due {
                        self.write_cancel(&id)?;
                    }
                }
                // A status said it ended: fetch the result (again, if a request was lost).
                GoalState::Done(_)
                    if goal.result.is_none()
                        && goal
                            .result_requested
                            .is_none_or(|at| now - at > t.resend_after) =>
                {
                    self.write_result_request(&id)?;
                }
                _ => {}
            }
        }
        Ok(())
    }

    fn read_goal_responses(&mut self, now: Instant) {
        loop {
            match self.inner.goal_client().receive_response() {
                Ok(Some((request_id, response))) => {
                    let Some(id) = self.goal_requests.remove(&request_id) else {
                        continue;
                    };
                    let Some(goal) = self.goals.get_mut(&id) else {
                        continue;
                    };
                    if goal.state != GoalState::Pending {
                        continue;
                    }
                    if response.accepted {
                        goal.state = GoalState::Active(GoalStatus::STATUS_ACCEPTED);
                    } else {
                        goal.refusals += 1;
                        goal.first_refusal.get_or_insert(now);
                    }
                }
                Ok(None) => break,
                Err(e) => {
                    tracing::warn!(action = %self.name, "undecodable goal response: {e:?}");
                }
            }
        }
        // Ask for results of newly accepted goals at once, as rclcpp's clients do.
        let accepted: Vec<GoalId> = self
            .goals
            .iter()
            .filter(|(_, g)| {
                matches!(g.state, GoalState::Active(_)) && g.result_requested.is_none()
            })
            .map(|(id, _)| *id)
            .collect();
        for id in accepted {
            if let Err(e) = self.write_result_request(&id) {
                tracing::warn!(action = %self.name, "{e}");
            }
        }
    }

    fn read_statuses(&mut self) {
        loop {
            match self.inner.receive_status() {
                Ok(Some(array)) => {
                    for s in array.status_list {
                        let id = *s.goal_info.goal_id.uuid.as_bytes();
                        let Some(goal) = self.goals.get_mut(&id) else {
                            continue;
                        };
                        let code = status_code(s.status);
                        goal.state = match (goal.state, code) {
                            // A result already fixed the end; statuses cannot undo it.
                            (GoalState::Done(done), _) => GoalState::Done(done),
                            (
                                _,
                                GoalStatus::STATUS_SUCCEEDED
                                | GoalStatus::STATUS_CANCELED
                                | GoalStatus::STATUS_ABORTED,
                            ) => GoalState::Done(code),
                            (_, GoalStatus::STATUS_UNKNOWN) => goal.state,
                            (_, active) => GoalState::Active(active),
                        };
                    }
                }
                Ok(None) => break,
                Err(e) => {
                    tracing::warn!(action = %self.name, "undecodable status: {e:?}");
                }
            }
        }
    }

    fn read_feedback(&mut self) {
        loop {
            match self.inner.feedback_subscription().take() {
                Ok(Some((message, _))) => {
                    let id = *message.goal_id.uuid.as_bytes();
                    if let Some(goal) = self.goals.get_mut(&id) {
                        goal.feedback.push(message.feedback);
                        let excess = goal.feedback.len().saturating_sub(self.feedback_depth);
                        goal.feedback.drain(..excess);
                    }
                }
                Ok(None) => break,
                Err(e) => {
                    tracing::warn!(action = %self.name, "undecodable feedback: {e:?}");
                }
            }
        }
    }

    fn read_results(&mut self) {
        loop {
            match self.inner.result_client().receive_response() {
                Ok(Some((request_id, response))) => {
                    let Some(id) = self.result_requests.remove(&request_id) else {
                        continue;
                    };
                    let Some(goal) = self.goals.get_mut(&id) else {
                        continue;
                    };
                    let code = status_code(response.status);
                    if matches!(
                        code,
                        GoalStatus::STATUS_SUCCEEDED
                            | GoalStatus::STATUS_CANCELED
                            | GoalStatus::STATUS_ABORTED
                    ) && goal.result.is_none()
                    {
                        goal.state = GoalState::Done(code);
                        goal.result = Some(response.result);
                    }
                }
                Ok(None) => break,
                Err(e) => {
                    tracing::warn!(action = %self.name, "undecodable result: {e:?}");
                }
            }
        }
    }

    fn read_cancel_responses(&mut self) {
        loop {
            match self.inner.cancel_client().receive_response() {
                Ok(Some((request_id, response))) => {
                    let Some(id) = self.cancel_requests.remove(&request_id) else {
                        continue;
                    };
                    if let Some(goal) = self.goals.get_mut(&id) {
                        goal.cancel_code.get_or_insert(response.return_code as i8);
                    }
                }
                Ok(None) => break,
                Err(e) => {
                    tracing::warn!(action = %self.name, "undecodable cancel response: {e:?}");
                }
            }
        }
    }

    /// Where goal `id` stands (`None` for an id this client never sent or has forgotten).
    pub fn state(&self, id: &GoalId) -> Option<GoalState> {
        self.goals.get(id).map(|g| g.state)
    }

    /// The feedback received for `id` since the last call, oldest first.
    pub fn take_feedback(&mut self, id: &GoalId) -> Vec<A::Feedback> {
        self.goals
            .get_mut(id)
            .map(|g| std::mem::take(&mut g.feedback))
            .unwrap_or_default()
    }

    /// The end status and result of `id`, once the server has sent them.
    pub fn result(&self, id: &GoalId) -> Option<(i8, &A::Result)> {
        let goal = self.goals.get(id)?;
        match (goal.state, &goal.result) {
            (GoalState::Done(status), Some(result)) => Some((status, result)),
            _ => None,
        }
    }

    /// The server's `CancelGoal` return code for the last cancel of `id`, once answered.
    pub fn cancel_response(&self, id: &GoalId) -> Option<i8> {
        self.goals.get(id).and_then(|g| g.cancel_code)
    }

    /// Forget a goal (its late messages are ignored).
    pub fn forget(&mut self, id: &GoalId) {
        self.goals.remove(id);
        self.goal_requests.retain(|_, g| g != id);
        self.result_requests.retain(|_, g| g != id);
        self.cancel_requests.retain(|_, g| g != id);
    }

    /// Cancel `id` and wait up to `timeout` for the server to take it, as `ros2 action
    /// send_goal` does on Ctrl-C: Ok with what happened, or an error when the cancel was
    /// refused or not answered (the goal may still run).
    pub fn cancel_and_wait(
        &mut self,
        id: &GoalId,
        timeout: Duration,
    ) -> Result<String, CancelError> {
        // CancelGoal_Response codes: 0 none (accepted), 1 rejected, 2 unknown goal, 3 terminated.
        self.cancel(id).map_err(CancelError::Runtime)?;
        let until = Instant::now() + timeout;
        while Instant::now() < until {
            self.poll().map_err(CancelError::Runtime)?;
            if let Some(GoalState::Done(status)) = self.state(id) {
                return if status == GoalStatus::STATUS_CANCELED {
                    Ok("the goal was cancelled".into())
                } else {
                    Err(CancelError::EndedFirst(status))
                };
            }
            match self.cancel_response(id) {
                Some(0) => return Ok("the goal was cancelled (the server is stopping it)".into()),
                Some(code) => return Err(CancelError::Refused(code)),
                None => {}
            }
            std::thread::sleep(Duration::from_millis(20));
        }
        Err(CancelError::NoAnswer(timeout))
    }

    /// Poll every `period` until `id` has its result or `timeout` passes (or shutdown);
    /// for tools and tests; nodes poll in their own loop.
    pub fn wait_for_result(
        &mut self,
        id: &GoalId,
        timeout: Duration,
        period: Duration,
    ) -> Result<Option<(i8, A::Result)>, RuntimeError> {
        let until = Instant::now() + timeout;
        while Instant::now() < until && !crate::shutdown_requested() {
            self.poll()?;
            match self.state(id) {
                Some(GoalState::Rejected | GoalState::TimedOut) | None => return Ok(None),
                _ => {}
            }
            if let Some((status, result)) = self.result(id) {
                return Ok(Some((status, result.clone())));
            }
            std::thread::sleep(period);
        }
        Ok(None)
    }
}
