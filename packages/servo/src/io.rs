//! The node's ROS side: subscriptions, the `/inspect` server, the arm's trajectory client,
//! and [`RosRobot`], the `servoing::Robot` the servoing loops drive.

use std::cell::RefCell;
use std::rc::Rc;
use std::time::Duration;

use interfaces::control_msgs::action::FollowJointTrajectory;
use interfaces::geometry_msgs::msg::PoseStamped;
use interfaces::sensor_msgs::msg::{CameraInfo, Image, JointState};
use interfaces::std_msgs::msg::Header;
use interfaces::strawberry_interfaces::action::{
    Inspect, Inspect_Feedback, Inspect_Goal, Inspect_Result,
};
use interfaces::strawberry_interfaces::msg::{
    SpectrometerReading, StrawberryDetectionArray, WidestRegionArray,
};
use kinematics::Kinematics;
use nalgebra::Vector3;
use node_runtime::image_transport::ImageStream;
use node_runtime::{
    ActionClient, ActionEvent, ActionServer, GoalId, GoalState, Node, QosClass, Subscription,
};
use robot_description::{ARM_JOINTS, ArmJoints};
use servoing::{Observation, ServoError, View};

use crate::Params;

/// Timing parameters of moves and observations, read from the live parameters at each
/// move and observation (a set applies from the next one).
#[derive(Debug, Clone, Copy)]
pub struct Timing {
    pub settle: f64,
    pub observe_timeout: f64,
    pub speed_fraction: f64,
    pub move_timeout: f64,
}

impl Timing {
    pub fn of(params: &Params) -> Timing {
        Timing {
            settle: params.settle_time,
            observe_timeout: params.observe_timeout,
            speed_fraction: params.speed_fraction,
            move_timeout: params.move_timeout,
        }
    }
}

/// A time on the node's clock (wall, or `/clock` with `use_sim_time`), ns: every timeout
/// and settling wait runs on it, so a paused or slowed simulation pauses them too.
type ClockNs = i64;

/// A berry as perception reports it.
#[derive(Debug, Clone, PartialEq)]
pub struct Target {
    pub track_id: i32,
    pub class_id: u8,
    /// Widest-region point, base_link.
    pub point: [f64; 3],
}

pub struct Io {
    node: Node<Params>,
    kin: Kinematics,
    inspect: ActionServer<Inspect>,
    current: Option<GoalId>,
    /// The running goal must stop (cancel or preemption).
    stop: bool,
    cancel_requested: bool,
    queued: Option<(GoalId, Inspect_Goal)>,
    arm: ActionClient<FollowJointTrajectory>,
    regions: Subscription<WidestRegionArray>,
    regions_latest: Option<(ClockNs, WidestRegionArray)>,
    /// Only to tell, when no widest regions come, whether the detector went silent too.
    detections: Subscription<StrawberryDetectionArray>,
    detections_at: Option<ClockNs>,
    joints: Subscription<JointState>,
    q: Option<ArmJoints>,
    image: ImageStream,
    image_latest: Option<(ClockNs, Image)>,
    depth: ImageStream,
    /// The last few aligned depth frames, to pair with the colour frame by stamp.
    depth_recent: std::collections::VecDeque<Image>,
    info: Subscription<CameraInfo>,
    info_latest: Option<CameraInfo>,
    reading: Subscription<SpectrometerReading>,
    reading_latest: Option<(ClockNs, SpectrometerReading)>,
    bad_messages: u64,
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

/// Depth frames kept for pairing with the colour frame (a few at 30 Hz).
const DEPTH_FRAMES_KEPT: usize = 4;

fn wait(seconds: f64) -> ClockNs {
    (seconds.max(0.0) * 1e9) as ClockNs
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

impl Io {
    pub fn new(
        mut node: Node<Params>,
        kin: Kinematics,
    ) -> Result<Self, node_runtime::RuntimeError> {
        let inspect = node.action_server::<Inspect>("/inspect")?;
        let arm = ActionClient::<FollowJointTrajectory>::new(
            &mut node,
            "/arm_controller/follow_joint_trajectory",
        )?;
        let regions = node.subscription("/strawberry/widest_regions", QosClass::Reliable)?;
        let detections = node.subscription("/strawberry/detections", QosClass::Reliable)?;
        let joints = node.subscription("/joint_states", QosClass::Reliable)?;
        let copies = node.params().get().compressed_fallback;
        let (image, depth) = ImageStream::colour_and_depth(
            &mut node,
            "/camera/camera/color/image_raw",
            "/camera/camera/aligned_depth_to_color/image_raw",
            copies,
        )?;
        let info = node.subscription("/camera/camera/color/camera_info", QosClass::Reliable)?;
        let reading = node.subscription("/spectrometer/reading", QosClass::Reliable)?;
        Ok(Io {
            node,
            kin,
            inspect,
            current: None,
            stop: false,
            cancel_requested: false,
            queued: None,
            arm,
            regions,
            regions_latest: None,
            detections,
            detections_at: None,
            joints,
            q: None,
            image,
            image_latest: None,
            depth,
            depth_recent: Default::default(),
            info,
            info_latest: None,
            reading,
            reading_latest: None,
            bad_messages: 0,
        })
    }

    pub fn ok(&self) -> bool {
        self.node.ok()
    }

    pub fn now(&self) -> interfaces::builtin_interfaces::msg::Time {
        self.node.now()
    }

    /// The node's clock, ns.
    fn clock_ns(&self) -> ClockNs {
        node_runtime::clock::to_nanos(&self.node.now())
    }

    /// "3.2 s ago", or `otherwise` when it never happened.
    fn since(&self, at: Option<ClockNs>, otherwise: &str) -> String {
        at.map_or(otherwise.to_string(), |at| {
            format!("{:.1} s ago", (self.clock_ns() - at) as f64 * 1e-9)
        })
    }

    fn timing(&self) -> Timing {
        Timing::of(&self.node.params().get())
    }

    pub fn params(&self) -> Params {
        self.node.params().get()
    }

    fn bad(&mut self, what: &str, e: impl std::fmt::Debug) {
        self.bad_messages += 1;
        tracing::warn!("undecodable {what} ({} so far): {e:?}", self.bad_messages);
    }

    /// Read every topic, serve `/inspect` requests, follow the arm's goals.
    pub fn pump(&mut self) {
        loop {
            match self.regions.take() {
                Ok(Some((m, _))) => self.regions_latest = Some((self.clock_ns(), m)),
                Ok(None) => break,
                Err(e) => self.bad("widest regions", e),
            }
        }
        loop {
            match self.detections.take() {
                Ok(Some(_)) => self.detections_at = Some(self.clock_ns()),
                Ok(None) => break,
                Err(e) => self.bad("detections", e),
            }
        }
        loop {
            match self.joints.take() {
                Ok(Some((m, _))) => {
                    // Joint states may list joints in any order, or other joints too.
                    let mut q = [0.0; 5];
                    let mut found = 0;
                    for (i, name) in ARM_JOINTS.iter().enumerate() {
                        if let Some(k) = m.name.iter().position(|n| n == name)
                            && let Some(p) = m.position.get(k)
                        {
                            q[i] = *p;
                            found += 1;
                        }
                    }
                    if found == 5 {
                        self.q = Some(q);
                    }
                }
                Ok(None) => break,
                Err(e) => self.bad("joint state", e),
            }
        }
        let images = self.image.take(&mut self.bad_messages);
        let depths = self.depth.take(&mut self.bad_messages);
        // Arrival order is capture order on one transport; across the two, the newest stamp.
        if let Some(m) = images
            .into_iter()
            .max_by_key(|m| (m.header.stamp.sec, m.header.stamp.nanosec))
        {
            self.image_latest = Some((self.clock_ns(), m));
        }
        for m in depths {
            if self.depth_recent.len() == DEPTH_FRAMES_KEPT {
                self.depth_recent.pop_front();
            }
            self.depth_recent.push_back(m);
        }
        loop {
            match self.info.take() {
                Ok(Some((m, _))) => self.info_latest = Some(m),
                Ok(None) => break,
                Err(e) => self.bad("camera_info", e),
            }
        }
        loop {
            match self.reading.take() {
                Ok(Some((m, _))) => self.reading_latest = Some((self.clock_ns(), m)),
                Ok(None) => break,
                Err(e) => self.bad("spectrometer reading", e),
            }
        }
        if let Err(e) = self.arm.poll() {
            tracing::warn!("arm client: {e}");
        }
        let now = self.node.now();
        for event in self.inspect.poll(now.clone()) {
            match event {
                ActionEvent::Goal { id, goal } => {
                    if let Some((old, _)) = self.queued.take() {
                        // Two goals waiting: the newer wins.
                        let _ = self.inspect.reject(&old, now.clone());
                    }
                    if self.current.is_some() {
                        tracing::info!("new inspect goal: preempting the running one");
                        self.stop = true;
                    }
                    self.queued = Some((id, goal));
                }
                ActionEvent::Cancel { id } => {
                    if self.current == Some(id) {
                        self.stop = true;
                        self.cancel_requested = true;
                    }
                }
            }
        }
        self.inspect.expire(16);
        // SIGINT / SIGTERM while a goal runs: stop it at its next step (it ends ABORTED and the
        // node exits) rather than finishing every berry first.
        if self.current.is_some() && !self.node.ok() {
            self.stop = true;
        }
    }

    pub fn next_goal(&mut self) -> Option<(GoalId, Inspect_Goal)> {
        if self.current.is_some() {
            return None;
        }
        self.queued.take()
    }

    pub fn reject(&mut self, id: &GoalId) {
        let now = self.node.now();
        let _ = self.inspect.reject(id, now);
    }

    pub fn start(&mut self, id: &GoalId) {
        let now = self.node.now();
        if let Err(e) = self.inspect.accept(id, now) {
            tracing::warn!("inspect accept: {e}");
        }
        self.current = Some(*id);
        self.stop = false;
        self.cancel_requested = false;
    }

    pub fn finish(&mut self, id: &GoalId, mut result: Inspect_Result) {
        let r = if self.cancel_requested {
            self.inspect.canceled(id, result)
        } else if self.stop || result.succeeded == 0 {
            if !self.node.ok() {
                result.message = format!("the servo is shutting down: {}", result.message);
            }
            // Nothing read (every berry failed, or none to inspect): the goal did not do what
            // it was sent for; the inspections and the message say why.
            self.inspect.abort(id, result)
        } else {
            self.inspect.succeed(id, result)
        };
        if let Err(e) = r {
            tracing::warn!("inspect result: {e}");
        }
        self.current = None;
        self.stop = false;
        self.cancel_requested = false;
    }

    pub fn stop_requested(&self) -> bool {
        self.stop
    }

    pub fn publish_feedback(&self, feedback: Inspect_Feedback) {
        if let Some(id) = self.current {
            let _ = self.inspect.publish_feedback(&id, feedback);
        }
    }

    pub fn camera_pose(&self) -> PoseStamped {
        let header = Header {
            stamp: self.node.now(),
            frame_id: "base_link".into(),
        };
        let Some(q) = self.q else {
            return PoseStamped {
                header,
                ..Default::default()
            };
        };
        PoseStamped {
            header,
            pose: transforms::pose_msg(&self.kin.camera_pose(&q)),
        }
    }

    /// Spectrometer-front-to-berry distance minus d* at the current joints (Table 6.6).
    pub fn distance_error(&self, target: &[f64; 3]) -> f64 {
        self.q
            .map(|q| {
                self.kin
                    .inspection_offset(&q, &Vector3::from(*target))
                    .distance_error
            })
            .unwrap_or(f64::NAN)
    }

    /// Wait `seconds`, serving requests; false when a stop came.
    fn idle(&mut self, seconds: f64) -> bool {
        let until = self.clock_ns() + wait(seconds);
        while self.clock_ns() < until {
            self.pump();
            if self.stop {
                return false;
            }
            std::thread::sleep(Duration::from_millis(5));
        }
        true
    }

    /// A reading taken after the arm has settled; the error names what went silent.
    pub fn fresh_reading(
        &mut self,
        settle: f64,
        timeout: f64,
    ) -> Result<SpectrometerReading, String> {
        let after = self.clock_ns() + wait(settle);
        let until = after + wait(timeout);
        while self.clock_ns() < until {
            self.pump();
            if let Some((at, r)) = &self.reading_latest
                && *at >= after
            {
                return Ok(r.clone());
            }
            std::thread::sleep(Duration::from_millis(5));
        }
        Err(format!(
            "spectrometer: no /spectrometer/reading within {timeout} s after the move (last {})",
            self.since(self.reading_latest.as_ref().map(|(at, _)| *at), "never")
        ))
    }

    /// The berries of the first widest-region set from now with at least one valid region in
    /// base_link (sets where every berry lacks depth, TF or camera_info are waited past: a
    /// lost frame must not end an inspection); after `timeout` the error names the input
    /// that went silent or the reason the sets were unusable.
    pub fn observe_now(&mut self, timeout: f64) -> Result<Vec<Target>, ServoError> {
        let after = self.clock_ns();
        let until = after + wait(timeout);
        let mut seen = 0usize;
        let mut last_reason = String::new();
        let mut last_counted: Option<ClockNs> = None;
        while self.clock_ns() < until {
            self.pump();
            if let Some((at, m)) = &self.regions_latest
                && *at >= after
                && last_counted != Some(*at)
            {
                last_counted = Some(*at);
                seen += 1;
                let targets = usable_targets(m);
                if !targets.is_empty() || m.regions.is_empty() {
                    return Ok(targets);
                }
                if let Some(r) = m.regions.iter().find(|r| !r.valid) {
                    last_reason = r.invalid_reason.clone();
                }
            }
            std::thread::sleep(Duration::from_millis(5));
        }
        let why = if seen > 0 {
            format!(
                "{seen} widest-region sets in {timeout} s, none with a usable berry (last: {last_reason})"
            )
        } else if self.detections_at.is_some_and(|at| at >= after) {
            format!(
                "no /strawberry/widest_regions within {timeout} s although detections arrive (widest_region silent)"
            )
        } else {
            format!(
                "no /strawberry/detections within {timeout} s (detector silent; last {})",
                self.since(self.detections_at, "never")
            )
        };
        tracing::warn!("{why}");
        Err(ServoError::Perception(why))
    }

    /// The model's view from the first colour image to arrive from now (a frame from before
    /// the move would show another place); the error names what is missing.
    fn view_now(&mut self, timeout: f64) -> Result<View, ServoError> {
        let after = self.clock_ns();
        let until = after + wait(timeout);
        loop {
            self.pump();
            if self
                .image_latest
                .as_ref()
                .is_some_and(|(at, _)| *at >= after)
            {
                break;
            }
            if self.clock_ns() >= until {
                return Err(ServoError::Perception(format!(
                    "no colour image within {timeout} s (camera silent; last {})",
                    self.since(self.image_latest.as_ref().map(|(at, _)| *at), "never")
                )));
            }
            std::thread::sleep(Duration::from_millis(5));
        }
        if self.info_latest.is_none() {
            return Err(ServoError::Perception(
                "no camera_info received: the view cannot be placed".into(),
            ));
        }
        self.view().ok_or_else(|| {
            ServoError::Perception(
                "the colour image gave no view for the model (see the log)".into(),
            )
        })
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
            self.node.params().get().rho,
        )
        .map_err(|e| tracing::warn!("no view for the model: {e}"))
        .ok()
    }

    /// Move the arm to `q` and let it settle; a stop cancels the trajectory and waits for
    /// the arm to hold.
    pub fn move_to(&mut self, q: &ArmJoints) -> Result<(), ServoError> {
        self.pump();
        let q0 = self
            .q
            .ok_or_else(|| ServoError::Robot("no /joint_states from the arm".into()))?;
        let limits = self.kin.description().arm_velocity_limits();
        let timing = self.timing();
        let duration = trajectory::move_duration(&q0, q, &limits, timing.speed_fraction);
        let goal = trajectory::point_to_point_goal(&ARM_JOINTS, q, duration);
        let id = self
            .arm
            .send_goal(goal)
            .map_err(|e| ServoError::RobotCall {
                what: "sending the arm's trajectory goal".into(),
                source: Box::new(e),
            })?;
        let deadline = self.clock_ns() + wait(duration + timing.move_timeout);
        loop {
            self.pump();
            if self.stop {
                let _ = self.arm.cancel(&id);
                let until = self.clock_ns() + wait(5.0);
                while self.clock_ns() < until
                    && !self.arm.state(&id).is_none_or(|s| s.is_terminal())
                {
                    self.pump();
                    std::thread::sleep(Duration::from_millis(5));
                }
                self.arm.forget(&id);
                return Err(ServoError::Cancelled);
            }
            match self.arm.state(&id) {
                Some(GoalState::Done(4)) => break,
                Some(GoalState::Done(status)) => {
                    let why = self
                        .arm
                        .result(&id)
                        .map(|(_, r)| r.error_string.clone())
                        .unwrap_or_default();
                    self.arm.forget(&id);
                    return Err(ServoError::Robot(format!(
                        "arm trajectory ended with status {status}: {why}"
                    )));
                }
                Some(GoalState::Rejected) => {
                    self.arm.forget(&id);
                    return Err(ServoError::Robot(
                        "the arm controller refused the move".into(),
                    ));
                }
                Some(GoalState::TimedOut) | None => {
                    self.arm.forget(&id);
                    return Err(ServoError::Robot(
                        "no answer from the arm controller".into(),
                    ));
                }
                _ => {}
            }
            if self.clock_ns() > deadline {
                let _ = self.arm.cancel(&id);
                return Err(ServoError::Robot(format!(
                    "the move did not finish within {:.1} s",
                    duration + timing.move_timeout
                )));
            }
            std::thread::sleep(Duration::from_millis(5));
        }
        self.arm.forget(&id);
        if !self.idle(timing.settle) {
            return Err(ServoError::Cancelled);
        }
        Ok(())
    }
}

/// The servoing crate's robot over ROS: IK by `kinematics`, moves by FollowJointTrajectory.
pub struct RosRobot {
    io: Rc<RefCell<Io>>,
    approach_q: Option<ArmJoints>,
}

impl RosRobot {
    pub fn new(io: Rc<RefCell<Io>>) -> Self {
        RosRobot {
            io,
            approach_q: None,
        }
    }
}

fn unreachable(e: kinematics::Error) -> ServoError {
    ServoError::Unreachable(format!("{}: {e}", e.reason()))
}

impl servoing::Robot for RosRobot {
    fn approach(&mut self, target: [f64; 3], rho: f64) -> servoing::Result<()> {
        let mut io = self.io.borrow_mut();
        io.pump();
        let seed = io.q;
        let q = io
            .kin
            .facing(&Vector3::from(target), rho, seed.as_ref())
            .map_err(unreachable)?;
        io.move_to(&q)?;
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
        let mut io = self.io.borrow_mut();
        // The crate's offsets are optical (x right, y down, z forward); displace_camera takes
        // up.
        let q = io
            .kin
            .displace_camera_3d(&base, offset[0], -offset[1], offset[2])
            .map_err(unreachable)?;
        io.move_to(&q)
    }

    fn observe(&mut self) -> servoing::Result<Observation> {
        let mut io = self.io.borrow_mut();
        if io.stop {
            return Err(ServoError::Cancelled);
        }
        let timeout = io.timing().observe_timeout;
        let berries = io
            .observe_now(timeout)?
            .into_iter()
            .map(|t| t.point)
            .collect();
        Ok(Observation {
            berries,
            view: io.view(),
        })
    }

    fn view(&mut self) -> servoing::Result<View> {
        let mut io = self.io.borrow_mut();
        if io.stop {
            return Err(ServoError::Cancelled);
        }
        let timeout = io.timing().observe_timeout;
        io.view_now(timeout)
    }
}
