//! The row inspection on a [`Lockstep`] thread: `row_inspection::inspect_row` drives a
//! blocking [`RowRobot`], here [`RowLink`], whose every drive, arm move, look and servo goal
//! is an [`Ask`] the component carries out on its inputs and ticks. The reach planning
//! (thousands of IK problems) and the report's files are done here, off the component.

use std::time::Instant;

use anyhow::Context as _;
use interfaces::builtin_interfaces::msg::Time;
use interfaces::sensor_msgs::msg::Image;
use interfaces::strawberry_interfaces::action::{
    Inspect_Goal, Inspect_Result, InspectRow_Feedback, InspectRow_Goal, InspectRow_Result,
};
use interfaces::strawberry_interfaces::msg::{
    BerryInspection, BerryMap as BerryMapMsg, StrawberryDetection, WidestRegionArray,
};
use kinematics::Kinematics;
use mobile_base::Pose2;
use nalgebra::{Isometry3, Point3};
use node_runtime::clock::to_nanos;
use node_runtime::lockstep::{Asker, Lockstep};
use row_inspection::{
    BerryMap, Detected, Event, InspectFailure, InspectorConfig, PlanConfig, Reach, Reading, Row,
    RowJob, RowReport, RowRobot, inspect_row, plan_stops,
};

use crate::params::{Method, Params};

/// One goal, with the parameters as they were at its start.
pub struct Job {
    pub goal: InspectRow_Goal,
    pub params: Params,
    /// The goal's number since the node started (the report's folder).
    pub number: usize,
}

/// What the row inspection needs of the robot.
pub enum Ask {
    /// The base pose once odometry and joint states have come (at most 3 s).
    Ready,
    /// The time, the base pose, the arm's joints and whether the goal is to stop, now.
    State,
    /// Drive the base to this pose through `navigate_to_pose`.
    Drive(Pose2),
    /// Move the arm to these joints.
    MoveArm([f64; 5]),
    /// The first widest-region set after the arm has settled, and the debug image then.
    Regions,
    /// One `/inspect` goal; its result.
    Inspect(Inspect_Goal),
    /// Feedback and the berry map to publish; answered with the map's message.
    Publish {
        feedback: Option<InspectRow_Feedback>,
        map: Option<BerryMap>,
    },
    /// The goal's result and whether it did what it was sent for.
    Done(Box<InspectRow_Result>, bool),
}

pub enum Answer {
    Ready(Option<Pose2>),
    State {
        now: Time,
        pose: Pose2,
        q: Option<[f64; 5]>,
        stopping: bool,
    },
    Driven(Result<(), String>),
    Moved(Result<(), String>),
    Regions(Result<(WidestRegionArray, Option<Image>), String>),
    Inspected(Result<Inspect_Result, InspectFailure>),
    Published(Option<BerryMapMsg>),
}

pub type RowAsker = Asker<Ask, Answer>;
pub type Worker = Lockstep<Job, Ask, Answer>;

/// The worker thread: the reach layout is kept between goals (re-planned when its
/// parameters change).
pub fn spawn(kinematics: Kinematics) -> std::io::Result<Worker> {
    let mut layout: Option<Layout> = None;
    Lockstep::spawn("row inspection", move |job: Job, asker: &RowAsker| {
        let current = Layout::for_params(&kinematics, &job.params, layout.take());
        let (result, ok) = run_goal(asker, &kinematics, &current, &job);
        layout = Some(current);
        asker.tell(Ask::Done(Box::new(result), ok));
    })
}

/// The row inspection's robot: every call an ask to the component.
struct RowLink<'a> {
    asker: &'a RowAsker,
    kinematics: &'a Kinematics,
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

/// How far a widest region may lie from the map's point to be that berry (the tracker's gate).
const TRACK_GATE: f64 = 0.025;

impl RowLink<'_> {
    fn state(&self) -> (f64, Pose2, Option<[f64; 5]>, bool) {
        match self.asker.ask(Ask::State) {
            Some(Answer::State {
                now,
                pose,
                q,
                stopping,
            }) => (to_nanos(&now) as f64 * 1e-9, pose, q, stopping),
            _ => (0.0, Pose2::default(), None, true),
        }
    }

    fn to_base_link(&self, p: [f64; 3]) -> [f64; 3] {
        let q = self.footprint_to_base_link.inverse() * Point3::from(p);
        [q.x, q.y, q.z]
    }

    fn to_footprint(&self, p: [f64; 3]) -> [f64; 3] {
        let q = self.footprint_to_base_link * Point3::from(p);
        [q.x, q.y, q.z]
    }

    /// Face `point` (base_footprint) from the first of `rhos` the arm reaches and wait for a
    /// fresh set of widest regions (the servo then has the berry in view).
    fn view(
        &mut self,
        point: [f64; 3],
        rhos: &[f64],
    ) -> Result<(WidestRegionArray, Option<Image>), String> {
        let goal = nalgebra::Vector3::from(self.to_base_link(point));
        let (_, _, seed, _) = self.state();
        let q = rhos
            .iter()
            .find_map(|rho| self.kinematics.facing(&goal, *rho, seed.as_ref()).ok())
            .ok_or_else(|| format!("no arm pose views {point:?}"))?;
        match self.asker.ask(Ask::MoveArm(q)) {
            Some(Answer::Moved(r)) => r?,
            _ => return Err("cancelled".into()),
        }
        match self.asker.ask(Ask::Regions) {
            Some(Answer::Regions(r)) => r,
            _ => Err("cancelled".into()),
        }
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
        let result = match self.asker.ask(Ask::Inspect(goal)) {
            Some(Answer::Inspected(r)) => r?,
            _ => return Err(InspectFailure::Cancelled),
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

impl RowRobot for RowLink<'_> {
    fn drive_to(&mut self, pose: &Pose2) -> Result<f64, String> {
        let t0 = self.seconds();
        match self.asker.ask(Ask::Drive(*pose)) {
            Some(Answer::Driven(r)) => r?,
            _ => return Err("navigation cancelled".into()),
        }
        Ok(self.seconds() - t0)
    }

    fn base_pose(&self) -> Pose2 {
        self.state().1
    }

    fn look(&mut self, target: [f64; 3], rho: f64) -> Result<Vec<Detected>, String> {
        let (regions, image) = self.view(target, &[rho])?;
        self.look_images.push(image);
        let tag = (self.look_images.len() - 1) as u64;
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
        let (regions, _) = self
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
        self.state().0
    }

    fn cancelled(&self) -> bool {
        self.state().3
    }
}

pub fn method_of(goal: &InspectRow_Goal, default: Method) -> u8 {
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
    asker: &RowAsker,
    kinematics: &Kinematics,
    layout: &Layout,
    job: &Job,
) -> (InspectRow_Result, bool) {
    let (params, goal, goal_number) = (&job.params, &job.goal, job.number);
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
    let Some(Answer::Ready(Some(here))) = asker.ask(Ask::Ready) else {
        result.message = "no /odom or /joint_states: cannot plan".into();
        return (result, false);
    };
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
    let mut robot = RowLink {
        asker,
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
            let feedback = InspectRow_Feedback {
                stop_index: stop_index as u32,
                stop_count: stop_count as u32,
                phase: phase.clone(),
                berries_done: done as u32,
                berries_found: found as u32,
            };
            // The map on every change of a berry's state, not on every sighting.
            let map = (!matches!(event, Event::Sighted { .. })).then(|| map.clone());
            asker.ask(Ask::Publish {
                feedback: Some(feedback),
                map,
            });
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
    let published = asker.ask(Ask::Publish {
        feedback: None,
        map: Some(outcome.map.clone()),
    });
    if let Some(Answer::Published(Some(msg))) = published {
        result.berries = msg.berries;
    }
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
