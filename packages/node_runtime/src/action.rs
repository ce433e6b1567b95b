//! Action servers that rmw_cyclonedds and rmw_fastrtps clients can both use (`ros2 action
//! send_goal` whichever rmw). Built from three [`DualServer`]s (send_goal, cancel_goal,
//! get_result) and the feedback and status topics, with the goal state machine of rcl_action.
//!
//! Polled: the node calls [`ActionServer::poll`] in its loop and answers the events.

use std::collections::BTreeMap;

use interfaces::RosAction;
use interfaces::action_msgs::msg::{GoalInfo, GoalStatus, GoalStatusArray};
use interfaces::action_msgs::srv::{CancelGoal, CancelGoal_Request, CancelGoal_Response};
use interfaces::builtin_interfaces::msg::Time;
use interfaces::unique_identifier_msgs::msg::UUID;
use ros2_client::Publisher;

use crate::RuntimeError;
use crate::service::{DualServer, RequestId};

pub type GoalId = [u8; 16];

/// What a poll found for the node to act on.
#[derive(Debug)]
pub enum ActionEvent<G> {
    /// A new goal: answer with [`ActionServer::accept`] or [`ActionServer::reject`].
    Goal { id: GoalId, goal: G },
    /// A client asked to cancel an active goal. The goal is now CANCELING; finish it with
    /// [`ActionServer::canceled`] (or succeed / abort if it was too late).
    Cancel { id: GoalId },
}

struct Goal<R> {
    info: GoalInfo,
    status: i8,
    /// Set when the goal ends; later result requests are answered at once.
    result: Option<R>,
    waiting: Vec<RequestId>,
    /// A new goal awaiting accept/reject, with its send_goal request.
    pending: Option<RequestId>,
    /// Order in which goals ended (expiry forgets the oldest first).
    ended: u64,
}

pub struct ActionServer<A: RosAction> {
    name: String,
    send_goal: DualServer<A::SendGoalRequest, A::SendGoalResponse>,
    cancel: DualServer<CancelGoal_Request, CancelGoal_Response>,
    get_result: DualServer<A::GetResultRequest, A::GetResultResponse>,
    feedback: Publisher<A::FeedbackMessage>,
    status: Publisher<GoalStatusArray>,
    goals: BTreeMap<GoalId, Goal<A::Result>>,
    ended: u64,
}

/// Result requests kept per running goal (the oldest are dropped unanswered).
const MAX_WAITING_RESULT_REQUESTS: usize = 4;

fn is_terminal(status: i8) -> bool {
    matches!(
        status,
        GoalStatus::STATUS_SUCCEEDED | GoalStatus::STATUS_CANCELED | GoalStatus::STATUS_ABORTED
    )
}

impl<A: RosAction> ActionServer<A> {
    pub(crate) fn new(
        name: String,
        node: &mut ros2_client::Node,
        context: &ros2_client::Context,
        feedback: Publisher<A::FeedbackMessage>,
        status: Publisher<GoalStatusArray>,
    ) -> Result<Self, RuntimeError> {
        let base = format!("{name}/_action");
        Ok(ActionServer {
            send_goal: DualServer::on_participant(
                context,
                &format!("{base}/send_goal"),
                &format!("{}_SendGoal", A::TYPE_NAME),
            )?,
            // A plain `srv` type: made through the node, so it is listed under it.
            cancel: DualServer::new::<CancelGoal>(node, &format!("{base}/cancel_goal"))?,
            get_result: DualServer::on_participant(
                context,
                &format!("{base}/get_result"),
                &format!("{}_GetResult", A::TYPE_NAME),
            )?,
            feedback,
            status,
            goals: BTreeMap::new(),
            ended: 0,
            name,
        })
    }

    pub fn name(&self) -> &str {
        &self.name
    }

    /// Serve requests; returns what the node must decide on. `now` stamps goals.
    pub fn poll(&mut self, now: Time) -> Vec<ActionEvent<A::Goal>> {
        let mut events = Vec::new();
        while let Some((request_id, request)) = self.send_goal.try_recv() {
            let (id, goal) = A::split_send_goal(request);
            if self.goals.contains_key(&id) {
                tracing::warn!(action = %self.name, "goal id sent twice; rejected");
                let _ = self
                    .send_goal
                    .reply(&request_id, &A::send_goal_response(false, now.clone()));
                continue;
            }
            self.goals.insert(
                id,
                Goal {
                    info: GoalInfo {
                        goal_id: UUID { uuid: id },
                        stamp: now.clone(),
                    },
                    status: GoalStatus::STATUS_UNKNOWN,
                    result: None,
                    waiting: Vec::new(),
                    pending: Some(request_id),
                    ended: 0,
                },
            );
            events.push(ActionEvent::Goal { id, goal });
        }
        while let Some((request_id, request)) = self.cancel.try_recv() {
            events.extend(self.handle_cancel(&request_id, &request));
        }
        while let Some((request_id, request)) = self.get_result.try_recv() {
            let id = A::result_request_goal(&request);
            match self.goals.get_mut(&id) {
                Some(goal) => match &goal.result {
                    Some(result) => {
                        let response = A::result_response(goal.status, result.clone());
                        let _ = self.get_result.reply(&request_id, &response);
                    }
                    None => {
                        // A client that re-sends its request while the goal runs must not get
                        // hundreds of copies of a large result at the end: answer the newest few.
                        if goal.waiting.len() >= MAX_WAITING_RESULT_REQUESTS {
                            goal.waiting.remove(0);
                        }
                        goal.waiting.push(request_id)
                    }
                },
                None => {
                    // rcl_action answers unknown goals with STATUS_UNKNOWN and an empty result.
                    let response =
                        A::result_response(GoalStatus::STATUS_UNKNOWN, Default::default());
                    let _ = self.get_result.reply(&request_id, &response);
                }
            }
        }
        events
    }

    fn handle_cancel(
        &mut self,
        request_id: &RequestId,
        request: &CancelGoal_Request,
    ) -> Vec<ActionEvent<A::Goal>> {
        // A zero id cancels every goal; a zero stamp adds no time filter (rcl_action rules).
        let target = request.goal_info.goal_id.uuid;
        let all = target == [0; 16];
        let before = crate::clock::to_nanos(&request.goal_info.stamp);
        let mut canceling = Vec::new();
        let mut events = Vec::new();
        let mut known = false;
        for (id, goal) in &mut self.goals {
            let selected = (all
                && (before == 0 || crate::clock::to_nanos(&goal.info.stamp) <= before))
                || *id == target
                || (!all && before != 0 && crate::clock::to_nanos(&goal.info.stamp) <= before);
            if !selected {
                continue;
            }
            known = true;
            if matches!(
                goal.status,
                GoalStatus::STATUS_ACCEPTED | GoalStatus::STATUS_EXECUTING
            ) {
                goal.status = GoalStatus::STATUS_CANCELING;
                canceling.push(goal.info.clone());
                events.push(ActionEvent::Cancel { id: *id });
            }
        }
        let return_code = if !canceling.is_empty() {
            CancelGoal_Response::ERROR_NONE
        } else if !all && !known {
            CancelGoal_Response::ERROR_UNKNOWN_GOAL_ID
        } else if known {
            CancelGoal_Response::ERROR_GOAL_TERMINATED
        } else {
            CancelGoal_Response::ERROR_REJECTED
        };
        let _ = self.cancel.reply(
            request_id,
            &CancelGoal_Response {
                return_code,
                goals_canceling: canceling,
            },
        );
        if !events.is_empty() {
            self.publish_status();
        }
        events
    }

    fn answer_goal(&mut self, id: &GoalId, accepted: bool, now: Time) -> Result<(), RuntimeError> {
        let goal = self
            .goals
            .get_mut(id)
            .ok_or_else(|| RuntimeError::Dds(format!("{}: no such goal", self.name)))?;
        let request_id = goal.pending.take().ok_or_else(|| {
            RuntimeError::Dds(format!("{}: goal was already answered", self.name))
        })?;
        self.send_goal
            .reply(&request_id, &A::send_goal_response(accepted, now))?;
        if accepted {
            goal.status = GoalStatus::STATUS_EXECUTING;
            self.publish_status();
        } else {
            self.goals.remove(id);
        }
        Ok(())
    }

    /// Accept a new goal; it is EXECUTING from now on.
    pub fn accept(&mut self, id: &GoalId, now: Time) -> Result<(), RuntimeError> {
        self.answer_goal(id, true, now)
    }

    pub fn reject(&mut self, id: &GoalId, now: Time) -> Result<(), RuntimeError> {
        self.answer_goal(id, false, now)
    }

    pub fn publish_feedback(&self, id: &GoalId, feedback: A::Feedback) -> Result<(), RuntimeError> {
        self.feedback
            .publish(A::feedback_message(*id, feedback))
            .map_err(|e| crate::dds_call(format!("{} feedback", self.name), e.forget_data()))
    }

    /// Whether a cancel was asked for this goal.
    pub fn is_canceling(&self, id: &GoalId) -> bool {
        self.goals
            .get(id)
            .is_some_and(|g| g.status == GoalStatus::STATUS_CANCELING)
    }

    pub fn succeed(&mut self, id: &GoalId, result: A::Result) -> Result<(), RuntimeError> {
        self.finish(id, GoalStatus::STATUS_SUCCEEDED, result)
    }

    pub fn abort(&mut self, id: &GoalId, result: A::Result) -> Result<(), RuntimeError> {
        self.finish(id, GoalStatus::STATUS_ABORTED, result)
    }

    pub fn canceled(&mut self, id: &GoalId, result: A::Result) -> Result<(), RuntimeError> {
        self.finish(id, GoalStatus::STATUS_CANCELED, result)
    }

    fn finish(&mut self, id: &GoalId, status: i8, result: A::Result) -> Result<(), RuntimeError> {
        let goal = self
            .goals
            .get_mut(id)
            .ok_or_else(|| RuntimeError::Dds(format!("{}: no such goal", self.name)))?;
        if is_terminal(goal.status) {
            return Err(RuntimeError::Dds(format!(
                "{}: goal already ended",
                self.name
            )));
        }
        goal.status = status;
        self.ended += 1;
        goal.ended = self.ended;
        for request_id in goal.waiting.drain(..) {
            let _ = self
                .get_result
                .reply(&request_id, &A::result_response(status, result.clone()));
        }
        goal.result = Some(result);
        self.publish_status();
        Ok(())
    }

    /// Forget ended goals (their results can no longer be fetched), keeping the `keep` that
    /// ended last: the oldest go first, whatever their (random) ids.
    pub fn expire(&mut self, keep: usize) {
        let ended = self.ended_goals();
        for id in ended.iter().take(ended.len().saturating_sub(keep)) {
            self.goals.remove(id);
        }
    }

    /// The ended goals still kept, oldest first.
    pub fn ended_goals(&self) -> Vec<GoalId> {
        let mut ended: Vec<(u64, GoalId)> = self
            .goals
            .iter()
            .filter(|(_, g)| is_terminal(g.status))
            .map(|(id, g)| (g.ended, *id))
            .collect();
        ended.sort_unstable();
        ended.into_iter().map(|(_, id)| id).collect()
    }

    fn publish_status(&self) {
        let status_list = self
            .goals
            .values()
            .filter(|g| g.status != GoalStatus::STATUS_UNKNOWN)
            .map(|g| GoalStatus {
                goal_info: g.info.clone(),
                status: g.status,
            })
            .collect();
        if let Err(e) = self.status.publish(GoalStatusArray { status_list }) {
            tracing::warn!(action = %self.name, "status not published: {e:?}");
        }
    }
}
