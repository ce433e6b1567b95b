//! The row inspection itself, over a [`RowRobot`]: drive to each stop, look over the stretch
//! it is responsible for, inspect every open berry the arm reaches from there, then revisit
//! stops for berries left out of reach when another stop reaches them. The `row_inspector`
//! node runs it over ROS 2 actions, `row_eval` over the simulator library.

use nalgebra::Point3;
use serde::{Deserialize, Serialize};

use crate::Pose2;
use crate::map::{BerryMap, BerryState, InspectionRecord, Sighting};
use crate::plan::{FruitBand, Reach, Row, StopPlan, overview_targets};
use crate::report::StopReport;

/// A typical berry's radius (sim::world: 18-38 mm diameters): how far behind the faced
/// surface its axis lies, for telling berries apart across stops.
pub const BERRY_RADIUS: f64 = 0.014;

/// One detection of a look: the widest region in base_footprint, class and score, and an
/// opaque tag the robot gives it (row_eval: the world berry it belongs to; images).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Detected {
    pub point: [f64; 3],
    pub class_id: u8,
    pub score: f32,
    pub tag: u64,
}

/// What an inspection read.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Reading {
    pub accuracy: f64,
    pub brix: Option<f64>,
    pub predicted: Option<f64>,
}

/// Why an inspection did not read.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum InspectFailure {
    /// No arm pose reaches it from here: another stop may.
    #[error("out of reach: {0}")]
    Unreachable(String),
    /// Servoing lost the berry (occlusion from this viewpoint): another stop may read it.
    #[error("{0}")]
    Lost(String),
    /// The goal was cancelled: the row inspection stops.
    #[error("cancelled")]
    Cancelled,
    #[error("{0}")]
    Failed(String),
}

/// The robot as the row inspection needs it. Points are base_footprint; poses odom.
pub trait RowRobot {
    /// Drive the base to `pose`; the seconds it took, or why it stopped (an abort).
    fn drive_to(&mut self, pose: &Pose2) -> Result<f64, String>;
    /// Where odometry says the base is.
    fn base_pose(&self) -> Pose2;
    /// Face `target` from `rho` with the camera and detect the ripe and unripe berries.
    fn look(&mut self, target: [f64; 3], rho: f64) -> Result<Vec<Detected>, String>;
    /// Servo to the berry whose widest region is near `point`: where servoing converged (the
    /// widest region faced from the approach distance), before any reading.
    fn approach(&mut self, point: [f64; 3]) -> Result<[f64; 3], InspectFailure>;
    /// Refine (the goal's method) from the approach and read the spectrometer.
    fn refine_and_read(&mut self) -> Result<Reading, InspectFailure>;
    /// Seconds of the robot's clock (sim time, or wall time on a real robot).
    fn seconds(&self) -> f64;
    /// The goal was cancelled or the node is shutting down.
    fn cancelled(&self) -> bool {
        false
    }
}

/// Progress, for feedback and the evaluation's bookkeeping.
#[derive(Debug, Clone, PartialEq)]
pub enum Event {
    Stop {
        index: usize,
        of: usize,
        revisit: bool,
    },
    Sighted {
        map_id: u32,
        tag: u64,
    },
    Inspected {
        map_id: u32,
    },
    Merged {
        from: u32,
        into: u32,
    },
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct InspectorConfig {
    /// Camera distances of the overview views, first choice first; near the arm's waist the
    /// camera comes closer or stays back.
    pub overview_rhos: Vec<f64>,
    /// Camera to widest region at the approach (the servo's ρ).
    pub rho: f64,
    /// Horizontal and vertical field of view of the colour camera, radians.
    pub fov: (f64, f64),
    /// Stop after this many readings (0: no limit).
    pub max_berries: usize,
}

impl Default for InspectorConfig {
    fn default() -> Self {
        InspectorConfig {
            overview_rhos: vec![0.34, 0.30, 0.38, 0.42, 0.28, 0.46],
            rho: 0.28,
            // The D435 colour stream at 640×480 (sim::intrinsics: 42° vertical).
            fov: (0.9746, 0.7330),
            max_berries: 0,
        }
    }
}

/// The outcome of a row: the map and each stop's report; `ended` says why it ended early.
#[derive(Debug, Clone)]
pub struct RowOutcome {
    pub map: BerryMap,
    pub stops: Vec<StopReport>,
    pub revisits: usize,
    /// None when every stop ran; otherwise why the row ended (cancel, the berry limit).
    pub ended: Option<String>,
    pub overviews: usize,
    pub overviews_unreachable: usize,
}

struct Run<'a> {
    robot: &'a mut dyn RowRobot,
    reach: &'a Reach<'a>,
    row: &'a Row,
    band: &'a FruitBand,
    plan: &'a StopPlan,
    config: &'a InspectorConfig,
    on_event: &'a mut dyn FnMut(&Event, &BerryMap),
    map: BerryMap,
    merge_gate: f64,
    outcome_stops: Vec<StopReport>,
    readings: usize,
    overviews: usize,
    overviews_unreachable: usize,
}

impl Run<'_> {
    fn to_odom(&self, p: [f64; 3]) -> [f64; 3] {
        let q = self.robot.base_pose().to_isometry() * Point3::from(p);
        [q.x, q.y, q.z]
    }

    fn to_base(&self, p: [f64; 3]) -> [f64; 3] {
        let q = self.robot.base_pose().to_isometry().inverse() * Point3::from(p);
        [q.x, q.y, q.z]
    }

    fn limit_reached(&self) -> bool {
        self.config.max_berries > 0 && self.readings >= self.config.max_berries
    }

    fn survey(&mut self, index: usize, report: &mut StopReport) {
        let window = self.plan.survey(index);
        let targets = overview_targets(
            &window,
            self.band,
            self.plan.standoff,
            self.config.overview_rhos.first().copied().unwrap_or(0.34),
            self.config.fov,
        );
        for target in targets {
            if self.robot.cancelled() {
                return;
            }
            self.overviews += 1;
            let Some(rho) = self.reach.overview_rho(target, &self.config.overview_rhos) else {
                self.overviews_unreachable += 1;
                continue;
            };
            let detections = match self.robot.look(target, rho) {
                Ok(d) => d,
                Err(_) => {
                    self.overviews_unreachable += 1;
                    continue;
                }
            };
            let sightings: Vec<Sighting> = detections
                .iter()
                .map(|d| Sighting {
                    position: self.to_odom(self.reach.berry_axis(d.point, BERRY_RADIUS)),
                    class_id: d.class_id,
                    score: d.score,
                })
                .collect();
            let ids = self.map.observe(&sightings, index);
            report.found += ids.len();
            for (map_id, d) in ids.iter().zip(&detections) {
                (self.on_event)(
                    &Event::Sighted {
                        map_id: *map_id,
                        tag: d.tag,
                    },
                    &self.map,
                );
            }
        }
    }

    /// Inspect the open berries this stop reaches, along the row.
    fn inspect_reachable(&mut self, index: usize, report: &mut StopReport) -> Option<String> {
        let mut open: Vec<(u32, f64)> = self
            .map
            .open()
            .map(|b| (b.id, self.row.along([b.position[0], b.position[1]])))
            .collect();
        open.sort_by(|a, b| a.1.total_cmp(&b.1));
        for (id, _) in open {
            if self.robot.cancelled() {
                return Some("cancelled".into());
            }
            if self.limit_reached() {
                return Some(format!(
                    "the goal's limit of {} berries was reached",
                    self.config.max_berries
                ));
            }
            // The map holds berry axes; the arm faces the surface before one.
            let axis = self.to_base(self.map.get(id).expect("open berry").position);
            let local = self.reach.berry_axis(axis, -BERRY_RADIUS);
            let berry = self.map.get_mut(id).expect("open berry");
            berry.attempts.push(index);
            if self.reach.facing(local, self.config.rho).is_none() {
                berry.state =
                    BerryState::OutOfReach(format!("no arm pose faces it from stop {index}"));
                continue;
            }
            let started = self.robot.seconds();
            let target = match self.robot.approach(local) {
                Ok(t) => self.to_odom(self.reach.berry_axis(t, BERRY_RADIUS)),
                Err(e) => {
                    self.fail(id, index, e);
                    continue;
                }
            };
            if let Some(into) = self
                .map
                .inspected_at(target, self.merge_gate)
                .filter(|into| *into != id)
            {
                self.map.merge(id, into);
                (self.on_event)(&Event::Merged { from: id, into }, &self.map);
                continue;
            }
            match self.robot.refine_and_read() {
                Ok(reading) => {
                    let seconds = self.robot.seconds() - started;
                    let berry = self.map.get_mut(id).expect("open berry");
                    berry.position = target;
                    berry.state = BerryState::Inspected;
                    berry.inspection = Some(InspectionRecord {
                        stop: index,
                        accuracy: reading.accuracy,
                        brix: reading.brix.unwrap_or(f64::NAN),
                        predicted: reading.predicted,
                        seconds,
                        target,
                    });
                    self.readings += 1;
                    report.inspected += 1;
                    (self.on_event)(&Event::Inspected { map_id: id }, &self.map);
                }
                Err(e) => self.fail(id, index, e),
            }
        }
        None
    }

    fn fail(&mut self, id: u32, stop: usize, e: InspectFailure) {
        let berry = self.map.get_mut(id).expect("open berry");
        berry.state = match e {
            // Servoing moved the target out of this stop's reach: another stop may reach it.
            InspectFailure::Unreachable(r) => BerryState::OutOfReach(format!("stop {stop}: {r}")),
            InspectFailure::Lost(r) => BerryState::Deferred(format!("stop {stop}: {r}")),
            InspectFailure::Cancelled => BerryState::Pending,
            InspectFailure::Failed(r) => BerryState::Failed(r),
        };
    }

    fn visit(&mut self, index: usize, revisit: bool) -> Option<String> {
        let stop = self.plan.stops[index];
        (self.on_event)(
            &Event::Stop {
                index,
                of: self.plan.stops.len(),
                revisit,
            },
            &self.map,
        );
        let mut report = StopReport::new(&stop);
        if revisit {
            report.outcome = "revisit".into();
        }
        let t0 = self.robot.seconds();
        match self.robot.drive_to(&stop.pose) {
            Ok(_) => {}
            Err(reason) => {
                report.outcome = format!("navigation failed: {reason}");
                report.drive_seconds = self.robot.seconds() - t0;
                // The berries of this stop wait for a revisit from another stop.
                self.outcome_stops.push(report);
                return None;
            }
        }
        report.drive_seconds = self.robot.seconds() - t0;
        let t1 = self.robot.seconds();
        if !revisit {
            self.survey(index, &mut report);
        }
        let ended = self.inspect_reachable(index, &mut report);
        report.inspect_seconds = self.robot.seconds() - t1;
        self.outcome_stops.push(report);
        ended
    }
}

/// What a row inspection works on: the arm's reach, the row, its fruit band, the stops and
/// the map's merge gate.
#[derive(Clone, Copy)]
pub struct RowJob<'a> {
    pub reach: &'a Reach<'a>,
    pub row: &'a Row,
    pub band: &'a FruitBand,
    pub plan: &'a StopPlan,
    /// Sightings within this of a mapped berry are that berry (the tracker's gate).
    pub gate: f64,
    /// A berry whose servoing converges within this of a berry read already is that berry
    /// (wider than `gate`: from two stops the faced surfaces of one berry differ more).
    pub merge_gate: f64,
}

/// Inspect the job's row by its plan: every stop in order, then revisits.
pub fn inspect_row(
    robot: &mut dyn RowRobot,
    job: RowJob,
    config: &InspectorConfig,
    on_event: &mut dyn FnMut(&Event, &BerryMap),
) -> RowOutcome {
    let RowJob {
        reach,
        row,
        band,
        plan,
        gate,
        merge_gate,
    } = job;
    let mut run = Run {
        robot,
        reach,
        row,
        band,
        plan,
        config,
        on_event,
        map: BerryMap::new(gate),
        merge_gate,
        outcome_stops: Vec::new(),
        readings: 0,
        overviews: 0,
        overviews_unreachable: 0,
    };
    let mut ended = None;
    for index in 0..plan.stops.len() {
        if run.robot.cancelled() {
            ended = Some("cancelled".to_string());
            break;
        }
        if let Some(why) = run.visit(index, false) {
            ended = Some(why);
            break;
        }
    }
    // Berries out of reach from every stop that considered them: revisit a stop that reaches
    // them (and has not considered them), nearest along the row first.
    let mut revisits = 0;
    while ended.is_none() && revisits <= plan.stops.len() {
        let here = run.robot.base_pose();
        let next = run
            .map
            .open()
            .filter(|b| matches!(b.state, BerryState::OutOfReach(_) | BerryState::Deferred(_)))
            .flat_map(|b| {
                plan.stops.iter().filter(move |s| {
                    let p = s.pose.to_isometry().inverse() * Point3::from(b.position);
                    !b.attempts.contains(&s.index)
                        && reach.facing([p.x, p.y, p.z], config.rho).is_some()
                })
            })
            .min_by(|a, b| {
                let d = |s: &&crate::plan::Stop| (s.pose.x - here.x).hypot(s.pose.y - here.y);
                d(a).total_cmp(&d(b))
            })
            .map(|s| s.index);
        let Some(index) = next else { break };
        revisits += 1;
        ended = run.visit(index, true);
    }
    if ended.is_none() && run.robot.cancelled() {
        ended = Some("cancelled".into());
    }
    for b in run.map.berries.iter_mut() {
        if let BerryState::Deferred(r) = &b.state {
            b.state = BerryState::Failed(r.clone());
        }
    }
    RowOutcome {
        map: run.map,
        stops: run.outcome_stops,
        revisits,
        ended,
        overviews: run.overviews,
        overviews_unreachable: run.overviews_unreachable,
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::plan::{PlanConfig, plan_stops};

    /// A robot on a straight row: berries at fixed odom points, seen within ±0.3 m of the
    /// look's target, read perfectly; the base arrives exactly (no drift).
    struct FakeRobot {
        pose: Pose2,
        berries: Vec<[f64; 3]>,
        blocked_stops: Vec<[f64; 2]>,
        approached: Option<[f64; 3]>,
        readings: Vec<[f64; 3]>,
        clock: f64,
        cancel_after: Option<usize>,
    }

    impl FakeRobot {
        fn to_base(&self, p: [f64; 3]) -> [f64; 3] {
            let q = self.pose.to_isometry().inverse() * Point3::from(p);
            [q.x, q.y, q.z]
        }
    }

    impl RowRobot for FakeRobot {
        fn drive_to(&mut self, pose: &Pose2) -> Result<f64, String> {
            if self
                .blocked_stops
                .iter()
                .any(|b| (b[0] - pose.x).hypot(b[1] - pose.y) < 1e-6)
            {
                return Err("the base is blocked".into());
            }
            self.pose = *pose;
            self.clock += 2.0;
            Ok(2.0)
        }
        fn base_pose(&self) -> Pose2 {
            self.pose
        }
        fn look(&mut self, target: [f64; 3], _rho: f64) -> Result<Vec<Detected>, String> {
            self.clock += 1.0;
            Ok(self
                .berries
                .iter()
                .enumerate()
                .map(|(i, b)| (i, self.to_base(*b)))
                .filter(|(_, b)| (b[1] - target[1]).abs() < 0.3)
                .map(|(i, point)| Detected {
                    point,
                    class_id: 0,
                    score: 0.9,
                    tag: i as u64,
                })
                .collect())
        }
        fn approach(&mut self, point: [f64; 3]) -> Result<[f64; 3], InspectFailure> {
            self.clock += 3.0;
            self.approached = Some(point);
            Ok(point)
        }
        fn refine_and_read(&mut self) -> Result<Reading, InspectFailure> {
            self.clock += 4.0;
            let p = self.approached.take().expect("approached first");
            self.readings.push(p);
            Ok(Reading {
                accuracy: 0.95,
                brix: Some(9.0),
                predicted: Some(0.9),
            })
        }
        fn seconds(&self) -> f64 {
            self.clock
        }
        fn cancelled(&self) -> bool {
            self.cancel_after.is_some_and(|n| self.readings.len() >= n)
        }
    }

    /// The stops of the tests' row: the base 1.2 m from the line.
    fn test_plan(reach: &Reach, band: &FruitBand, row: &Row) -> StopPlan {
        let sets = reach.sets(band, 1.2, 0.28).unwrap();
        let spacing = sets.spacing().unwrap();
        plan_stops(row, 0.0, &sets, spacing, &PlanConfig::default()).unwrap()
    }

    fn setup() -> (Kinematics, FruitBand, Row) {
        let band = FruitBand {
            depth_min: 0.0,
            depth_max: 0.0,
            low: 1.2,
            high: 1.2,
        };
        let row = Row {
            start: [1.2, 1.0],
            end: [1.2, -1.0],
        };
        (Kinematics::load_default().unwrap(), band, row)
    }

    fn robot(n: usize) -> FakeRobot {
        FakeRobot {
            pose: Pose2::default(),
            berries: (0..n)
                .map(|i| [1.2, 0.9 - 1.8 * i as f64 / (n - 1) as f64, 1.2])
                .collect(),
            blocked_stops: Vec::new(),
            approached: None,
            readings: Vec::new(),
            clock: 0.0,
            cancel_after: None,
        }
    }

    use kinematics::Kinematics;

    fn run(
        robot: &mut FakeRobot,
        kinematics: &Kinematics,
        band: &FruitBand,
        row: &Row,
    ) -> RowOutcome {
        let reach = Reach::new(kinematics).unwrap();
        let plan = test_plan(&reach, band, row);
        let job = RowJob {
            reach: &reach,
            row,
            band,
            plan: &plan,
            gate: 0.025,
            merge_gate: 0.025,
        };
        inspect_row(robot, job, &InspectorConfig::default(), &mut |_, _| {})
    }

    #[test]
    fn every_berry_is_read_once() {
        let (k, band, row) = setup();
        let mut r = robot(9);
        let out = run(&mut r, &k, &band, &row);
        assert_eq!(out.ended, None);
        assert_eq!(r.readings.len(), 9, "{:?}", out.map.berries);
        assert_eq!(out.map.counts(), (9, 9, 0));
        assert!(out.stops.iter().all(|s| s.outcome == "ok"));
    }

    #[test]
    fn a_blocked_stop_ends_with_its_reason_and_the_row_goes_on() {
        let (k, band, row) = setup();
        let mut r = robot(9);
        // Block the second stop: its berries are read from the neighbours (or revisits).
        let reach = Reach::new(&k).unwrap();
        let plan = test_plan(&reach, &band, &row);
        let blocked = plan.stops[1].pose;
        r.blocked_stops.push([blocked.x, blocked.y]);
        let out = run(&mut r, &k, &band, &row);
        let failed: Vec<&StopReport> = out
            .stops
            .iter()
            .filter(|s| s.outcome.contains("navigation failed"))
            .collect();
        assert!(!failed.is_empty(), "{:?}", out.stops);
        assert!(failed[0].outcome.contains("blocked"));
        // Later stops still ran.
        assert!(out.stops.iter().any(|s| s.index > 1 && s.outcome == "ok"));
        assert_eq!(out.ended, None);
    }

    #[test]
    fn a_cancel_ends_the_row_between_berries() {
        let (k, band, row) = setup();
        let mut r = robot(9);
        r.cancel_after = Some(3);
        let out = run(&mut r, &k, &band, &row);
        assert_eq!(out.ended.as_deref(), Some("cancelled"));
        assert_eq!(r.readings.len(), 3);
    }

    #[test]
    fn the_berry_limit_ends_the_row() {
        let (k, band, row) = setup();
        let mut r = robot(9);
        let reach = Reach::new(&k).unwrap();
        let plan = test_plan(&reach, &band, &row);
        let config = InspectorConfig {
            max_berries: 4,
            ..Default::default()
        };
        let job = RowJob {
            reach: &reach,
            row: &row,
            band: &band,
            plan: &plan,
            gate: 0.025,
            merge_gate: 0.025,
        };
        let out = inspect_row(&mut r, job, &config, &mut |_, _| {});
        assert_eq!(r.readings.len(), 4);
        assert!(out.ended.unwrap().contains("limit"));
    }
}
