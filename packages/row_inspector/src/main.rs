//! `row_inspector`: the `InspectRow` action (`/inspect_row`). For a goal it plans the stops
//! from the arm's reach (the URDF), drives the base to each through Nav2's
//! `navigate_to_pose`, looks over its stretch of the row with the arm
//! (`/arm_controller/follow_joint_trajectory`, berries from `/strawberry/widest_regions`),
//! inspects each berry the arm reaches through `/inspect` (one goal per berry, by its point),
//! keeps the berry map in `odom` (from `/odom`), publishes it on `/row/berry_map` and as RViz /
//! Foxglove markers on `/row/berry_markers`, and writes the grower's report. The inspection
//! itself is `row_inspection::inspect_row`, the code `row_eval` measures.

mod messages;

use std::cell::RefCell;
use std::rc::Rc;
use std::time::{Duration, Instant};

use anyhow::Context as _;
use interfaces::builtin_interfaces::msg::Time;
use interfaces::control_msgs::action::FollowJointTrajectory;
use interfaces::geometry_msgs::msg::PoseStamped;
use interfaces::nav_msgs::msg::Odometry;
use interfaces::nav2_msgs::action::{NavigateToPose, NavigateToPose_Goal};
use interfaces::sensor_msgs::msg::{Image, JointState};
use interfaces::std_msgs::msg::Header;
use interfaces::strawberry_interfaces::action::{
    Inspect, Inspect_Goal, InspectRow, InspectRow_Feedback, InspectRow_Goal, InspectRow_Result,
};
use interfaces::strawberry_interfaces::msg::{
    BerryInspection, BerryMap as BerryMapMsg, StrawberryDetection, WidestRegionArray,
};
use interfaces::visualization_msgs::msg::MarkerArray;
use kinematics::Kinematics;
use mobile_base::Pose2;
use nalgebra::{Isometry3, Point3};
use node_runtime::clock::to_nanos;
use node_runtime::{
    ActionClient, ActionEvent, ActionServer, GoalId, GoalState, Node, NodeParams, Publisher,
    QosClass, Subscription,
};
use robot_description::ARM_JOINTS;
use row_inspection::{
    BerryMap, Detected, Event, FruitBand, InspectFailure, InspectorConfig, PlanConfig, Reach,
    Reading, Row, RowJob, RowReport, RowRobot, inspect_row, plan_stops,
};
use serde::{Deserialize, Serialize};

/// The inspection methods, as Inspect.action numbers them.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
enum Method {
    Pbvs,
    Gbs,
    Ngvs,
    Ngvs3d,
}

#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
struct Params {
    /// Used when a goal's method is out of range.
    method: Method,
    /// The fruit band about the row line: depth min/max (m, + away from the aisle) and the
    /// widest regions' heights above the floor (m).
    fruit_depth: Vec<f64>,
    fruit_height: Vec<f64>,
    /// Base standoffs from the row line the aisle allows (m).
    standoff_range: Vec<f64>,
    aisle_margin: f64,
    /// Camera distances of the overview views, first choice first (m).
    overview_rhos: Vec<f64>,
    rho: f64,
    /// Arm moves at this fraction of the URDF's velocity limits; settle before looking (s).
    speed_fraction: f64,
    settle_time: f64,
    /// Limits on each wait (s).
    observe_timeout: f64,
    navigate_timeout: f64,
    inspect_timeout: f64,
    /// A berry whose servoing converges this close to a berry read already is that berry (m).
    merge_gate: f64,
    /// Where each goal's report goes (a folder per goal beneath); empty: no report.
    report_dir: String,
}

impl Default for Params {
    fn default() -> Self {
        let plan = PlanConfig::default();
        let inspector = InspectorConfig::default();
        Params {
            method: Method::Ngvs3d,
            fruit_depth: vec![-0.04, 0.04],
            fruit_height: vec![1.10, 1.32],
            standoff_range: plan.standoff_range.to_vec(),
            aisle_margin: plan.aisle_margin,
            overview_rhos: inspector.overview_rhos,
            rho: inspector.rho,
            speed_fraction: 0.3,
            settle_time: 0.3,
            observe_timeout: 3.0,
            navigate_timeout: 60.0,
            inspect_timeout: 120.0,
            merge_gate: 0.025,
            report_dir: "row_report".into(),
        }
    }
}

impl Params {
    fn band(&self) -> FruitBand {
        FruitBand {
            depth_min: self.fruit_depth[0],
            depth_max: self.fruit_depth[1],
            low: self.fruit_height[0],
            high: self.fruit_height[1],
        }
    }
}

impl NodeParams for Params {
    fn validate(&self) -> Result<(), String> {
        for (name, v) in [
            ("fruit_depth", &self.fruit_depth),
            ("fruit_height", &self.fruit_height),
            ("standoff_range", &self.standoff_range),
        ] {
            if v.len() != 2 || !v.iter().all(|x| x.is_finite()) || v[0] > v[1] {
                return Err(format!(
                    "{name} needs [min, max] with min <= max, got {v:?}"
                ));
            }
        }
        self.band().validate().map_err(|e| e.to_string())?;
        if self.overview_rhos.is_empty()
            || self.overview_rhos.iter().any(|r| !(*r > 0.1 && *r < 1.0))
        {
            return Err(format!(
                "overview_rhos needs distances in (0.1, 1) m, got {:?}",
                self.overview_rhos
            ));
        }
        for (name, v) in [
            ("rho", self.rho),
            ("speed_fraction", self.speed_fraction),
            ("observe_timeout", self.observe_timeout),
            ("navigate_timeout", self.navigate_timeout),
            ("inspect_timeout", self.inspect_timeout),
            ("merge_gate", self.merge_gate),
        ] {
            if !(v.is_finite() && v > 0.0) {
                return Err(format!("{name} must be a finite number > 0, got {v}"));
            }
        }
        if self.speed_fraction > 1.0 {
            return Err("speed_fraction must be <= 1".into());
        }
        if !(self.settle_time.is_finite() && self.settle_time >= 0.0) {
            return Err("settle_time must be >= 0".into());
        }
        Ok(())
    }

    fn descriptions() -> &'static [(&'static str, &'static str)] {
        &[
            (
                "method",
                "default inspection method: pbvs | gbs | ngvs | ngvs3d",
            ),
            (
                "fruit_depth",
                "fruit depth about the row line, m: [min, max]",
            ),
            (
                "fruit_height",
                "widest regions' height above the floor, m: [min, max]",
            ),
            ("report_dir", "where row reports go; empty: none"),
        ]
    }
}

fn secs(t: &Time) -> f64 {
    to_nanos(t) as f64 * 1e-9
}

/// Every DDS handle of the node, shared by the action loop and the robot.
struct Io {
    node: Node<Params>,
    server: ActionServer<InspectRow>,
    current: Option<GoalId>,
    cancel: bool,
    navigate: ActionClient<NavigateToPose>,
    inspect: ActionClient<Inspect>,
    arm: ActionClient<FollowJointTrajectory>,
    odom: Subscription<Odometry>,
    joints: Subscription<JointState>,
    regions: Subscription<WidestRegionArray>,
    debug_image: Subscription<Image>,
    map_pub: Publisher<BerryMapMsg>,
    markers_pub: Publisher<MarkerArray>,
    pose: Option<Pose2>,
    q: Option<[f64; 5]>,
    regions_latest: Option<(Instant, WidestRegionArray)>,
    image_latest: Option<(Instant, Image)>,
}

impl Io {
    fn pump(&mut self) {
        let stamp = self.node.now();
        for event in self.server.poll(stamp.clone()) {
            match event {
                ActionEvent::Goal { id, .. } => {
                    // One row at a time: a second goal is refused while one runs.
                    tracing::warn!("an InspectRow goal arrived while one runs: rejected");
                    let _ = self.server.reject(&id, stamp.clone());
                }
                ActionEvent::Cancel { id } => {
                    if self.current == Some(id) {
                        tracing::info!("InspectRow cancel requested");
                        self.cancel = true;
                    }
                }
            }
        }
        let polled = [
            self.navigate.poll().err(),
            self.inspect.poll().err(),
            self.arm.poll().err(),
        ];
        for e in polled.into_iter().flatten() {
            tracing::warn!("action client: {e}");
        }
        while let Ok(Some((o, _))) = self.odom.take() {
            self.pose = Some(Pose2::from_isometry(&transforms::pose_isometry(
                &o.pose.pose,
            )));
        }
        while let Ok(Some((m, _))) = self.joints.take() {
            let mut q = [0.0; 5];
            let found = ARM_JOINTS
                .iter()
                .enumerate()
                .filter(|(i, name)| {
                    m.name
                        .iter()
                        .position(|n| n == *name)
                        .and_then(|k| m.position.get(k))
                        .map(|p| q[*i] = *p)
                        .is_some()
                })
                .count();
            if found == 5 {
                self.q = Some(q);
            }
        }
        while let Ok(Some((m, _))) = self.regions.take() {
            self.regions_latest = Some((Instant::now(), m));
        }
        while let Ok(Some((m, _))) = self.debug_image.take() {
            self.image_latest = Some((Instant::now(), m));
        }
    }

    fn feedback(&self, feedback: InspectRow_Feedback) {
        if let Some(id) = self.current {
            let _ = self.server.publish_feedback(&id, feedback);
        }
    }

    /// Publish the map and its markers; the map's message.
    fn publish_map(&self, map: &BerryMap) -> interfaces::strawberry_interfaces::msg::BerryMap {
        let stamp = self.node.now();
        let msg = messages::berry_map(map, &stamp);
        let _ = self.map_pub.publish(msg.clone());
        let _ = self.markers_pub.publish(messages::markers(map, &stamp));
        msg
    }
}

/// The row inspection's robot over ROS 2 actions and topics.
struct RosRowRobot<'k> {
    io: Rc<RefCell<Io>>,
    kinematics: &'k Kinematics,
    /// base_footprint → base_link (the frame the servo and perception speak).
    footprint_to_base_link: Isometry3<f64>,
    params: Params,
    method: u8,
    classes: Vec<u8>,
    /// The approached berry's track and its PBVS reading (the reading itself for PBVS).
    approached: Option<(i32, BerryInspection)>,
    /// The report's images: the view of each look.
    pub look_images: Vec<Option<Image>>,
}

/// How long to wait for `done` while pumping; false on timeout or cancel.
fn wait_until(io: &Rc<RefCell<Io>>, timeout: f64, mut done: impl FnMut(&mut Io) -> bool) -> bool {
    let until = Instant::now() + Duration::from_secs_f64(timeout.max(0.0));
    loop {
        let mut io = io.borrow_mut();
        io.pump();
        if done(&mut io) {
            return true;
        }
        if io.cancel || !io.node.ok() || Instant::now() > until {
            return false;
        }
        drop(io);
        std::thread::sleep(Duration::from_millis(5));
    }
}

impl RosRowRobot<'_> {
    fn to_base_link(&self, p: [f64; 3]) -> [f64; 3] {
        let q = self.footprint_to_base_link.inverse() * Point3::from(p);
        [q.x, q.y, q.z]
    }

    fn to_footprint(&self, p: [f64; 3]) -> [f64; 3] {
        let q = self.footprint_to_base_link * Point3::from(p);
        [q.x, q.y, q.z]
    }

    fn move_arm(&mut self, q: [f64; 5]) -> Result<(), String> {
        let q0 = self.io.borrow().q.ok_or("no /joint_states from the arm")?;
        let limits = self.kinematics.description().arm_velocity_limits();
        let duration = trajectory::move_duration(&q0, &q, &limits, self.params.speed_fraction);
        let goal = trajectory::point_to_point_goal(&ARM_JOINTS, &q, duration);
        let id = self
            .io
            .borrow_mut()
            .arm
            .send_goal(goal)
            .map_err(|e| e.to_string())?;
        let done = wait_until(&self.io, duration + 5.0, |io| {
            io.arm.state(&id).is_none_or(|s| s.is_terminal())
        });
        let mut io = self.io.borrow_mut();
        let state = io.arm.state(&id);
        io.arm.forget(&id);
        if !done {
            let _ = io.arm.cancel(&id);
            return Err(if io.cancel {
                "cancelled".into()
            } else {
                "the arm did not finish its move".into()
            });
        }
        match state {
            Some(GoalState::Done(4)) => Ok(()),
            s => Err(format!("the arm's move ended {s:?}")),
        }
    }

    /// Face `point` (base_footprint) from the first of `rhos` the arm reaches and wait for a
    /// fresh set of widest regions (the servo then has the berry in view).
    fn view(&mut self, point: [f64; 3], rhos: &[f64]) -> Result<WidestRegionArray, String> {
        let goal = nalgebra::Vector3::from(self.to_base_link(point));
        let seed = self.io.borrow().q;
        let q = rhos
            .iter()
            .find_map(|rho| self.kinematics.facing(&goal, *rho, seed.as_ref()).ok())
            .ok_or_else(|| format!("no arm pose views {point:?}"))?;
        self.move_arm(q)?;
        let settled = Instant::now() + Duration::from_secs_f64(self.params.settle_time);
        let fresh = wait_until(
            &self.io,
            self.params.settle_time + self.params.observe_timeout,
            |io| {
                io.regions_latest
                    .as_ref()
                    .is_some_and(|(at, _)| *at > settled)
            },
        );
        if !fresh {
            return Err(format!(
                "no /strawberry/widest_regions within {} s of the view",
                self.params.observe_timeout
            ));
        }
        Ok(self
            .io
            .borrow()
            .regions_latest
            .as_ref()
            .map(|r| r.1.clone())
            .unwrap_or_default())
    }

    /// The track id of the widest region nearest `point` (base_footprint), within the gate.
    fn track_near(&self, regions: &WidestRegionArray, point: [f64; 3]) -> Option<i32> {
        let p = self.to_base_link(point);
        regions
            .regions
            .iter()
            .filter(|r| r.valid && r.track_id >= 0)
            .map(|r| {
                let q = &r.point_base.point;
                let d = ((q.x - p[0]).powi(2) + (q.y - p[1]).powi(2) + (q.z - p[2]).powi(2)).sqrt();
                (r.track_id, d)
            })
            .filter(|(_, d)| *d <= TRACK_GATE)
            .min_by(|a, b| a.1.total_cmp(&b.1))
            .map(|(id, _)| id)
    }

    /// One Inspect goal for the berry of track `track_id` with `method`.
    fn inspect_track(
        &mut self,
        track_id: i32,
        method: u8,
    ) -> Result<BerryInspection, InspectFailure> {
        let goal = Inspect_Goal {
            track_ids: vec![track_id],
            method,
            include_affected: self.classes.contains(&StrawberryDetection::CLASS_AFFECTED),
            ..Default::default()
        };
        let id = self
            .io
            .borrow_mut()
            .inspect
            .send_goal(goal)
            .map_err(|e| InspectFailure::Failed(format!("/inspect: {e}")))?;
        let done = wait_until(&self.io, self.params.inspect_timeout, |io| {
            io.inspect.state(&id).is_none_or(|s| s.is_terminal())
        });
        let mut io = self.io.borrow_mut();
        if !done {
            // Cancel the servo's goal and wait (briefly) for it to stop the arm.
            let _ = io.inspect.cancel(&id);
            drop(io);
            wait_until(&self.io, 0.4, |io| {
                io.inspect.state(&id).is_none_or(|s| s.is_terminal())
            });
            let mut io = self.io.borrow_mut();
            io.inspect.forget(&id);
            return Err(if io.cancel {
                InspectFailure::Cancelled
            } else {
                InspectFailure::Failed("the servo did not answer in time".into())
            });
        }
        let result = io.inspect.result(&id).map(|(_, r)| r.clone());
        io.inspect.forget(&id);
        let Some(result) = result else {
            return Err(InspectFailure::Failed(
                "/inspect ended without a result".into(),
            ));
        };
        let Some(berry) = result.inspections.into_iter().next() else {
            // The servo found no such track in view.
            return Err(InspectFailure::Lost(result.message));
        };
        match berry.outcome {
            BerryInspection::OUTCOME_SUCCEEDED => Ok(berry),
            BerryInspection::OUTCOME_UNREACHABLE => Err(InspectFailure::Unreachable(berry.reason)),
            BerryInspection::OUTCOME_LOST => Err(InspectFailure::Lost(berry.reason)),
            BerryInspection::OUTCOME_CANCELED => Err(InspectFailure::Cancelled),
            _ => Err(InspectFailure::Failed(berry.reason)),
        }
    }
}

/// How far a widest region may lie from the map's point to be that berry (the tracker's gate).
const TRACK_GATE: f64 = 0.025;

impl RowRobot for RosRowRobot<'_> {
    fn drive_to(&mut self, pose: &Pose2) -> Result<f64, String> {
        let t0 = self.seconds();
        let goal = NavigateToPose_Goal {
            pose: PoseStamped {
                header: Header {
                    stamp: self.io.borrow().node.now(),
                    frame_id: "odom".into(),
                },
                pose: transforms::pose_msg(&pose.to_isometry()),
            },
            behavior_tree: String::new(),
        };
        let id = self
            .io
            .borrow_mut()
            .navigate
            .send_goal(goal)
            .map_err(|e| format!("navigate_to_pose: {e}"))?;
        let done = wait_until(&self.io, self.params.navigate_timeout, |io| {
            io.navigate.state(&id).is_none_or(|s| s.is_terminal())
        });
        let mut io = self.io.borrow_mut();
        if !done {
            // Cancelled (or too slow): the base driver stops the base on cancel.
            let _ = io.navigate.cancel(&id);
            drop(io);
            wait_until(&self.io, 0.4, |io| {
                io.navigate.state(&id).is_none_or(|s| s.is_terminal())
            });
            self.io.borrow_mut().navigate.forget(&id);
            return Err("navigation cancelled or timed out".into());
        }
        let state = io.navigate.state(&id);
        let result = io.navigate.result(&id).map(|(_, r)| r.clone());
        io.navigate.forget(&id);
        drop(io);
        match state {
            Some(GoalState::Done(4)) => Ok(self.seconds() - t0),
            Some(GoalState::Rejected) => Err("navigate_to_pose refused the goal".into()),
            s => Err(result
                .map(|r| format!("{} (error {})", r.error_msg, r.error_code))
                .unwrap_or_else(|| format!("navigate_to_pose ended {s:?}"))),
        }
    }

    fn base_pose(&self) -> Pose2 {
        self.io.borrow().pose.unwrap_or_default()
    }

    fn look(&mut self, target: [f64; 3], rho: f64) -> Result<Vec<Detected>, String> {
        let regions = self.view(target, &[rho])?;
        let io = self.io.borrow();
        self.look_images
            .push(io.image_latest.as_ref().map(|i| i.1.clone()));
        let tag = (self.look_images.len() - 1) as u64;
        drop(io);
        Ok(regions
            .regions
            .iter()
            .filter(|r| r.valid && self.classes.contains(&r.class_id))
            .map(|r| Detected {
                point: self.to_footprint([
                    r.point_base.point.x,
                    r.point_base.point.y,
                    r.point_base.point.z,
                ]),
                class_id: r.class_id,
                score: 1.0,
                tag,
            })
            .collect())
    }

    fn approach(&mut self, point: [f64; 3]) -> Result<[f64; 3], InspectFailure> {
        // Look at the berry, so the servo has it in view under a track id, then PBVS.
        let rhos = self.params.overview_rhos.clone();
        let regions = self
            .view(point, &rhos)
            .map_err(InspectFailure::Unreachable)?;
        let track = self.track_near(&regions, point).ok_or_else(|| {
            InspectFailure::Lost(format!(
                "no widest region within {TRACK_GATE} m of the map's point from here"
            ))
        })?;
        let berry = self.inspect_track(track, Inspect_Goal::METHOD_PBVS)?;
        let p = &berry.widest_region.point;
        let target = self.to_footprint([p.x, p.y, p.z]);
        self.approached = Some((track, berry));
        Ok(target)
    }

    fn refine_and_read(&mut self) -> Result<Reading, InspectFailure> {
        let (track, pbvs) = self
            .approached
            .take()
            .ok_or_else(|| InspectFailure::Failed("no approach before the reading".into()))?;
        // The arm faces the berry from the PBVS pose: the servo still tracks it.
        let berry = if self.method == Inspect_Goal::METHOD_PBVS {
            pbvs
        } else {
            self.inspect_track(track, self.method)?
        };
        let brix = berry.reading.brix as f64;
        Ok(Reading {
            accuracy: berry.reading.accuracy as f64,
            brix: brix.is_finite().then_some(brix),
            predicted: (berry.predicted_accuracy >= 0.0).then_some(berry.predicted_accuracy as f64),
        })
    }

    fn seconds(&self) -> f64 {
        secs(&self.io.borrow().node.now())
    }

    fn cancelled(&self) -> bool {
        let mut io = self.io.borrow_mut();
        io.pump();
        io.cancel || !io.node.ok()
    }
}

fn method_of(goal: &InspectRow_Goal, default: Method) -> u8 {
    match goal.method {
        m @ 0..=3 => m,
        _ => match default {
            Method::Pbvs => Inspect_Goal::METHOD_PBVS,
            Method::Gbs => Inspect_Goal::METHOD_GBS,
            Method::Ngvs => Inspect_Goal::METHOD_NGVS,
            Method::Ngvs3d => Inspect_Goal::METHOD_NGVS_3D,
        },
    }
}

/// The name of an Inspect.action method number (the report's label).
fn method_name(method: u8) -> &'static str {
    match method {
        Inspect_Goal::METHOD_PBVS => "pbvs",
        Inspect_Goal::METHOD_GBS => "gbs",
        Inspect_Goal::METHOD_NGVS => "ngvs",
        _ => "ngvs3d",
    }
}

/// The standoff and stop spacing for `params` (thousands of IK problems: computed once per
/// parameter set, not per goal).
struct Layout {
    key: String,
    sets: Result<(row_inspection::ReachSets, f64), String>,
}

impl Layout {
    fn for_params(kinematics: &Kinematics, params: &Params, cached: Option<Layout>) -> Layout {
        let key = format!(
            "{:?} {:?} {}",
            params.band(),
            params.standoff_range,
            params.rho
        );
        if let Some(c) = cached.filter(|c| c.key == key) {
            return c;
        }
        let started = Instant::now();
        let sets = Reach::new(kinematics)
            .and_then(|reach| {
                reach.best_standoff(
                    &params.band(),
                    [params.standoff_range[0], params.standoff_range[1]],
                    params.rho,
                )
            })
            .map_err(|e| e.to_string());
        match &sets {
            Ok((s, spacing)) => tracing::info!(
                "reach planned in {:.1} s: standoff {:.2} m from the row line, stops {spacing:.2} m apart",
                started.elapsed().as_secs_f64(),
                s.standoff
            ),
            Err(e) => tracing::warn!("no stop layout for the fruit band: {e}"),
        }
        Layout { key, sets }
    }
}

fn run_goal(
    io: &Rc<RefCell<Io>>,
    kinematics: &Kinematics,
    params: &Params,
    layout: &Layout,
    goal: &InspectRow_Goal,
    goal_number: usize,
) -> (InspectRow_Result, bool) {
    let mut result = InspectRow_Result::default();
    let frame = goal.frame_id.as_str();
    if !(frame.is_empty() || frame == "odom") {
        result.message = format!("row frame '{frame}': give the row in odom");
        return (result, false);
    }
    let row = Row {
        start: [goal.start.x, goal.start.y],
        end: [goal.end.x, goal.end.y],
    };
    if !wait_until(io, 3.0, |io| io.pose.is_some() && io.q.is_some()) {
        result.message = "no /odom or /joint_states: cannot plan".into();
        return (result, false);
    }
    let here = io.borrow().pose.expect("waited for it");
    let reach = match Reach::new(kinematics) {
        Ok(r) => r,
        Err(e) => {
            result.message = e.to_string();
            return (result, false);
        }
    };
    let plan_config = PlanConfig {
        aisle_margin: params.aisle_margin,
        standoff_range: [params.standoff_range[0], params.standoff_range[1]],
        ..PlanConfig::default()
    };
    let plan = match &layout.sets {
        Ok((sets, spacing)) => plan_stops(&row, here.yaw, sets, *spacing, &plan_config),
        Err(e) => {
            result.message = format!("the arm's reach gives no stops: {e}");
            return (result, false);
        }
    };
    let plan = match plan {
        Ok(p) => p,
        Err(e) => {
            result.message = format!("the row cannot be planned: {e}");
            return (result, false);
        }
    };
    tracing::info!(
        "row of {:.2} m: {} stops {:.2} m apart at {:.2} m from the row line",
        row.length(),
        plan.stops.len(),
        plan.spacing,
        plan.standoff
    );
    let classes = if goal.classes.is_empty() {
        vec![
            StrawberryDetection::CLASS_RIPE,
            StrawberryDetection::CLASS_UNRIPE,
        ]
    } else {
        goal.classes.clone()
    };
    let mut robot = RosRowRobot {
        io: Rc::clone(io),
        kinematics,
        footprint_to_base_link: kinematics
            .description()
            .fixed_transform("base_footprint", "base_link")
            .expect("the URDF has both frames"),
        params: params.clone(),
        method: method_of(goal, params.method),
        classes,
        approached: None,
        look_images: Vec::new(),
    };
    let config = InspectorConfig {
        overview_rhos: params.overview_rhos.clone(),
        rho: params.rho,
        max_berries: goal.max_berries as usize,
        ..InspectorConfig::default()
    };
    // Feedback, the live map, and the report's images per map id.
    let stop_count = plan.stops.len();
    let mut stop_index = 0;
    let mut phase = String::from("navigate");
    let mut first_look: std::collections::BTreeMap<u32, u64> = Default::default();
    let outcome = {
        let io_events = Rc::clone(io);
        let mut on_event = |event: &Event, map: &BerryMap| {
            match event {
                Event::Stop { index, revisit, .. } => {
                    stop_index = *index;
                    phase = if *revisit {
                        "revisit".into()
                    } else {
                        "navigate".into()
                    };
                }
                Event::Sighted { map_id, tag } => {
                    first_look.entry(*map_id).or_insert(*tag);
                    phase = "survey".into();
                }
                Event::Inspected { .. } => {
                    phase = "inspect".into();
                }
                Event::Merged { .. } => {}
            }
            let (found, done, _) = map.counts();
            let io = io_events.borrow();
            io.feedback(InspectRow_Feedback {
                stop_index: stop_index as u32,
                stop_count: stop_count as u32,
                phase: phase.clone(),
                berries_done: done as u32,
                berries_found: found as u32,
            });
            // The map on every change of a berry's state, not on every sighting.
            if !matches!(event, Event::Sighted { .. }) {
                let _ = io.publish_map(map);
            }
        };
        let band = params.band();
        let job = RowJob {
            reach: &reach,
            row: &row,
            band: &band,
            plan: &plan,
            // The tracker's gate (servoing::TrackerConfig's default).
            gate: 0.025,
            merge_gate: params.merge_gate,
        };
        inspect_row(&mut robot, job, &config, &mut on_event)
    };
    let msg = io.borrow().publish_map(&outcome.map);
    result.berries = msg.berries;
    result.stops = plan.stops.len() as u32;
    result.revisits = outcome.revisits as u32;
    let (_, inspected, failed) = outcome.map.counts();
    result.inspected = inspected as u32;
    result.failed = failed as u32;
    if !params.report_dir.is_empty() {
        let dir = std::path::Path::new(&params.report_dir).join(format!("goal_{goal_number}"));
        let images_dir = dir.join("images");
        let _ = std::fs::create_dir_all(&images_dir);
        let mut paths = std::collections::BTreeMap::new();
        for (map_id, tag) in &first_look {
            if let Some(Some(image)) = robot.look_images.get(*tag as usize) {
                let name = format!("images/look_{tag}.png");
                if save_png(image, &dir.join(&name)).is_ok() {
                    paths.insert(*map_id, name);
                }
            }
        }
        let report = RowReport::new(
            &format!("Row inspection, goal {goal_number}"),
            &row,
            method_name(robot.method),
            outcome.stops.clone(),
            &outcome.map,
            &|id| (paths.get(&id).cloned(), None),
        );
        match report.write(&dir) {
            Ok(path) => result.report_path = path.display().to_string(),
            Err(e) => tracing::warn!("the row report: {e}"),
        }
    }
    let reached = outcome
        .stops
        .iter()
        .filter(|s| !s.outcome.starts_with("navigation failed"))
        .count();
    if reached == 0 {
        let why = outcome
            .stops
            .first()
            .map_or("no stops".to_string(), |s| s.outcome.clone());
        result.message = format!("no stop of the row was reached: {why}");
        return (result, false);
    }
    let ok = match &outcome.ended {
        Some(why) if why == "cancelled" => {
            result.message = format!("cancelled after {inspected} readings");
            false
        }
        Some(why) => {
            result.message = format!("{why}; {inspected} berries read");
            true
        }
        None => {
            result.message = format!(
                "{} stops ({} revisits): {inspected} berries read, {failed} failed, {} found",
                plan.stops.len(),
                outcome.revisits,
                result.berries.len()
            );
            true
        }
    };
    (result, ok)
}

fn save_png(image: &Image, path: &std::path::Path) -> anyhow::Result<()> {
    let decoded = camera::decode_image(image).context("debug image")?;
    let rgb = decoded
        .rgb8()
        .context("the debug image is not rgb8")?
        .to_vec();
    let img = image::RgbImage::from_raw(decoded.width, decoded.height, rgb)
        .context("debug image size")?;
    img.save(path).context("saving the image")?;
    Ok(())
}

fn main() -> anyhow::Result<()> {
    let mut node = Node::<Params>::init("row_inspector").context("starting the row inspector")?;
    let kinematics = Kinematics::load_default().context("loading the URDF's kinematics")?;
    let server = node.action_server::<InspectRow>("/inspect_row")?;
    let navigate = ActionClient::new(&mut node, "/navigate_to_pose")?;
    let inspect = ActionClient::new(&mut node, "/inspect")?;
    let arm = ActionClient::new(&mut node, "/arm_controller/follow_joint_trajectory")?;
    let odom = node.subscription("/odom", QosClass::Reliable)?;
    let joints = node.subscription("/joint_states", QosClass::Reliable)?;
    let regions = node.subscription("/strawberry/widest_regions", QosClass::Reliable)?;
    let debug_image = node.subscription("/strawberry/debug_image", QosClass::SensorData)?;
    let map_pub = node.publisher("/row/berry_map", QosClass::Latched)?;
    let markers_pub = node.publisher("/row/berry_markers", QosClass::Latched)?;
    let io = Rc::new(RefCell::new(Io {
        node,
        server,
        current: None,
        cancel: false,
        navigate,
        inspect,
        arm,
        odom,
        joints,
        regions,
        debug_image,
        map_pub,
        markers_pub,
        pose: None,
        q: None,
        regions_latest: None,
        image_latest: None,
    }));
    // Planned at the first goal, after it is accepted (thousands of IK problems).
    let mut layout: Option<Layout> = None;
    tracing::info!("row inspector up: /inspect_row");
    let mut goals = 0;
    loop {
        let next = {
            let mut io = io.borrow_mut();
            if !io.node.ok() {
                break;
            }
            let stamp = io.node.now();
            let mut next = None;
            for event in io.server.poll(stamp.clone()) {
                match event {
                    ActionEvent::Goal { id, goal } => {
                        if next.is_none() && io.server.accept(&id, stamp.clone()).is_ok() {
                            next = Some((id, goal));
                        } else {
                            let _ = io.server.reject(&id, stamp.clone());
                        }
                    }
                    ActionEvent::Cancel { id } => {
                        let _ = io.server.canceled(&id, InspectRow_Result::default());
                    }
                }
            }
            io.pump();
            io.server.expire(50);
            next
        };
        let Some((id, goal)) = next else {
            std::thread::sleep(Duration::from_millis(10));
            continue;
        };
        goals += 1;
        {
            let mut io = io.borrow_mut();
            io.current = Some(id);
            io.cancel = false;
        }
        let params = io.borrow().node.params().get();
        let current = Layout::for_params(&kinematics, &params, layout.take());
        let (result, ok) = run_goal(&io, &kinematics, &params, &current, &goal, goals);
        layout = Some(current);
        let mut io = io.borrow_mut();
        let cancelled = io.cancel;
        io.current = None;
        io.cancel = false;
        tracing::info!("InspectRow goal {goals}: {}", result.message);
        let sent = if cancelled {
            io.server.canceled(&id, result)
        } else if ok {
            io.server.succeed(&id, result)
        } else {
            io.server.abort(&id, result)
        };
        if let Err(e) = sent {
            tracing::warn!("InspectRow result: {e:?}");
        }
    }
    Ok(())
}
