//! `row_eval`: row inspection in-process on the simulator library, with the planning, the
//! berry map and the report of the `row_inspector` node (the `row_inspection` crate) and the
//! servoing of the `servo` node (the `servoing` crate, deployed perception). Per row and in
//! total: coverage of the reachable and of all ripe + unripe berries, duplicates, class
//! errors, mean accuracy and sim seconds per berry.
//!
//! `cargo run --release -p row_eval -- --rows 20 --seed 31 --length 3`

use std::cell::RefCell;
use std::collections::BTreeMap;
use std::ops::ControlFlow;
use std::path::PathBuf;
use std::rc::Rc;
use std::sync::Mutex;
use std::sync::atomic::{AtomicUsize, Ordering};
use std::time::Instant;

use anyhow::Context;
use clap::Parser;
use mobile_base::{BaseDriver, BaseLimits, OdometryNoise, Pose2};
use nalgebra::{Isometry3, Point3};
use rand::SeedableRng;
use rand::rngs::StdRng;
use row_inspection::{
    Annotation, BerryMap, BerryState, Detected, Event, FruitBand, InspectFailure, InspectorConfig,
    PlanConfig, Reach, ReachSets, Reading, Row, RowJob, RowReport, RowRobot, Stop, inspect_row,
    plan_stops,
};
use serde::Serialize;
use servoing::{NgvsConfig, OnnxAccuracyModel, PbvsConfig, Robot, Step};
use sim::world::{BerryClass, WorldParams};
use sim_robot::{Detection, Perception, SimRobot};

#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum, Serialize)]
#[serde(rename_all = "snake_case")]
enum Method {
    Pbvs,
    Ngvs,
    Ngvs3d,
}

#[derive(Parser, Clone)]
#[command(about = "Row inspection on seeded simulated rows: coverage, duplicates, accuracy, time")]
struct Cli {
    #[arg(long, default_value_t = 4)]
    rows: usize,
    /// Seed of the rows' worlds (choices were made on seed 7; report others).
    #[arg(long, default_value_t = 7)]
    seed: u64,
    /// Row length, metres (plants at the generator's spacing).
    #[arg(long, default_value_t = 3.0)]
    length: f64,
    #[arg(long, default_value_t = 0.3)]
    occlusion: f64,
    #[arg(long, value_enum, default_value_t = Method::Ngvs3d)]
    method: Method,
    #[arg(long, default_value = "models/accuracy/accuracy_v2.onnx")]
    model: PathBuf,
    #[arg(long, default_value = "models/detector/strawberry_rgbd.onnx")]
    detector_model: PathBuf,
    #[arg(long, default_value = "models/widest_region/widest_region.onnx")]
    regressor_model: PathBuf,
    #[arg(long, default_value_t = 0.5)]
    detector_confidence: f32,
    /// Worker threads (each has its own simulator, detector and model session).
    #[arg(long, default_value_t = 2)]
    threads: usize,
    /// Where row_eval.json (and the first row's report) go.
    #[arg(long, default_value = "target/row_eval")]
    out: PathBuf,
    /// Write the first row's grower report (HTML, CSV, JSON, images) under --out.
    #[arg(long)]
    report: bool,
    #[arg(long)]
    no_noise: bool,
    /// A berry whose servoing converges this close to a berry read already is that berry, m.
    #[arg(long, default_value_t = 0.025)]
    merge_gate: f64,
    /// Run only these row indices (of 0..rows), to look into one.
    #[arg(long, value_delimiter = ',')]
    only: Vec<usize>,
}

/// Where the fruit hangs on the generator's rows (gutter top 1.35 m), as a grower would
/// measure it on a real row: the widest regions' 1st to 99th percentiles about the row line
/// (`cargo run --release -p sim --example fruit_band`).
fn fruit_band() -> FruitBand {
    FruitBand {
        depth_min: -0.04,
        depth_max: 0.04,
        low: 1.10,
        high: 1.32,
    }
}

/// The row line of the generator's rows: the fruit's median depth, world y.
const ROW_LINE_Y: f64 = -0.16;

fn go_on(_: &Step) -> ControlFlow<()> {
    ControlFlow::Continue(())
}

#[derive(Debug, Clone, Default, Serialize)]
struct RowResult {
    world: u64,
    stops: usize,
    revisits: usize,
    /// Ground truth ripe + unripe berries, those some executed stop can face, and those read.
    truth: usize,
    reachable: usize,
    inspected: usize,
    coverage_reachable: f64,
    coverage_all: f64,
    /// World berries read more than once (by the berry LRF_B hit; else by the sightings).
    duplicates: usize,
    /// The same counted by the world berry most of each map berry's sightings were of.
    duplicates_by_sightings: usize,
    wrong_class: usize,
    /// Map berries no ground-truth berry explains (false detections that were inspected).
    phantom: usize,
    failed: usize,
    /// Ground-truth ripe + unripe berries no detection was ever matched to.
    never_seen: usize,
    overviews: usize,
    overviews_unreachable: usize,
    mean_accuracy: f64,
    sim_seconds: f64,
    seconds_per_berry: f64,
    wall_seconds: f64,
    failures: Vec<String>,
}

/// The report's images, shared by the robot (which renders them) and the event handler
/// (which knows the map ids).
#[derive(Default)]
struct Images {
    enabled: bool,
    /// The first detector view of each world berry, that berry highlighted.
    first_view: BTreeMap<u64, Vec<u8>>,
    /// The view at the last inspection's final pose (the strip of light on the berry).
    last_final: Option<Vec<u8>>,
    detector: BTreeMap<u32, Vec<u8>>,
    finals: BTreeMap<u32, Vec<u8>>,
    /// The world berry LRF_B hit at the last reading, and per map berry the one it read.
    last_read: Option<u32>,
    read: BTreeMap<u32, u32>,
}

/// The simulator as the row inspection's robot: the base driven by its limits and odometry,
/// the arm teleported (timed by the servo node's rules), the deployed perception.
struct SimRowRobot<'a, 'p> {
    method: Method,
    robot: SimRobot<'p>,
    model: &'a mut OnnxAccuracyModel,
    driver: BaseDriver,
    drive_seconds: f64,
    rng: StdRng,
    images: Rc<RefCell<Images>>,
}

impl SimRowRobot<'_, '_> {
    /// base_footprint (true pose) in the world.
    fn footprint(&self) -> Isometry3<f64> {
        self.robot
            .sim
            .frame_pose("base_footprint")
            .expect("the URDF's root is a frame of the model")
    }

    fn to_world(&self, p: [f64; 3]) -> [f64; 3] {
        let w = self.footprint() * Point3::from(p);
        [w.x, w.y, w.z]
    }

    fn to_base(&self, p: [f64; 3]) -> [f64; 3] {
        let b = self.footprint().inverse() * Point3::from(p);
        [b.x, b.y, b.z]
    }
}

fn failure(e: servoing::ServoError) -> InspectFailure {
    match e {
        servoing::ServoError::Unreachable(r) => InspectFailure::Unreachable(r),
        e @ servoing::ServoError::TargetLost { .. } => InspectFailure::Lost(e.to_string()),
        e => InspectFailure::Failed(e.to_string()),
    }
}

impl RowRobot for SimRowRobot<'_, '_> {
    fn drive_to(&mut self, pose: &Pose2) -> Result<f64, String> {
        let took = self
            .driver
            .drive_to([pose.x, pose.y], 0.01, self.drive_seconds);
        self.drive_seconds += took;
        self.robot.sim.set_base_pose(self.driver.pose());
        self.robot.base_moved().map_err(|e| e.to_string())?;
        Ok(took)
    }

    fn base_pose(&self) -> Pose2 {
        self.driver.odometry()
    }

    fn look(&mut self, target: [f64; 3], rho: f64) -> Result<Vec<Detected>, String> {
        self.robot
            .approach(self.to_world(target), rho)
            .map_err(|e| e.to_string())?;
        let (detections, _) = self.robot.detect().map_err(|e| e.to_string())?;
        let mut images = self.images.borrow_mut();
        if images.enabled
            && let Some(frame) = &self.robot.last_frame
        {
            for d in &detections {
                let tag = d.berry as u64;
                if let std::collections::btree_map::Entry::Vacant(slot) =
                    images.first_view.entry(tag)
                {
                    slot.insert(
                        annotate_frame(frame, &detections, Some(d.berry))
                            .map_err(|e| e.to_string())?,
                    );
                }
            }
        }
        Ok(detections
            .iter()
            .map(|d| Detected {
                point: self.to_base(d.point),
                class_id: d.class_id,
                score: d.score,
                tag: d.berry as u64,
            })
            .collect())
    }

    fn approach(&mut self, point: [f64; 3]) -> Result<[f64; 3], InspectFailure> {
        let world = self.to_world(point);
        let pbvs = servoing::pbvs(&mut self.robot, world, &PbvsConfig::default(), &mut go_on)
            .map_err(failure)?;
        Ok(self.to_base(pbvs.target))
    }

    fn refine_and_read(&mut self) -> Result<Reading, InspectFailure> {
        let predicted = match self.method {
            Method::Pbvs => None,
            Method::Ngvs | Method::Ngvs3d => {
                let config = NgvsConfig {
                    distance: self.method == Method::Ngvs3d,
                    ..NgvsConfig::default()
                };
                Some(
                    servoing::ngvs(&mut self.robot, self.model, &config, &mut go_on)
                        .map_err(failure)?
                        .predicted,
                )
            }
        };
        // The spectrometer reads after the arm settles.
        self.robot.clock.elapsed += self.robot.clock.settle + self.robot.clock.observe;
        let reading = self
            .robot
            .sim
            .spectrometer_reading()
            .map_err(|e| InspectFailure::Failed(e.to_string()))?;
        let under_beam = self.robot.sim.berry_under_beam(&reading);
        let brix = under_beam
            .map(|b| b.brix)
            .map(|b| spectrometer::brix_reading(b, reading.accuracy, &mut self.rng).0);
        let read = under_beam.map(|b| b.id);
        let mut images = self.images.borrow_mut();
        images.last_read = read;
        if images.enabled {
            // The view at the final pose: the strip of light where it was read.
            let _ = self.robot.view();
            images.last_final = self
                .robot
                .last_frame
                .as_ref()
                .and_then(|f| annotate_frame(f, &[], None).ok());
        }
        Ok(Reading {
            accuracy: reading.accuracy,
            brix,
            predicted,
        })
    }

    fn seconds(&self) -> f64 {
        self.drive_seconds + self.robot.clock.elapsed
    }
}

fn annotate_frame(
    frame: &sim::render::Frame,
    detections: &[Detection],
    target: Option<u32>,
) -> anyhow::Result<Vec<u8>> {
    let annotations: Vec<Annotation> = detections
        .iter()
        .map(|d| Annotation {
            bbox: d.bbox,
            class_id: d.class_id,
            score: d.score,
            mask: None,
            highlight: Some(d.berry) == target,
        })
        .collect();
    Ok(row_inspection::annotate(
        &frame.rgb,
        frame.width as u32,
        frame.height as u32,
        &annotations,
    )?)
}

fn run_row(
    cli: &Cli,
    index: usize,
    model: &mut OnnxAccuracyModel,
    perception: &mut Perception,
    layout: &(ReachSets, f64),
) -> anyhow::Result<(RowResult, Option<RowReport>)> {
    let wall = Instant::now();
    let world_seed = 1_000_000_009u64
        .wrapping_mul(cli.seed)
        .wrapping_add(index as u64);
    let params = WorldParams {
        plants_per_row: ((cli.length / WorldParams::default().plant_spacing).round() as u32).max(1),
        occlusion: cli.occlusion,
        ..Default::default()
    };
    let sim = sim::Sim::new(world_seed, &params)?;
    // The row in odom (the start pose's frame): its fruit line from the first plant to the
    // last.
    let half = params.plants_per_row as f64 * params.plant_spacing / 2.0;
    let start = sim.world_to_odom([-half, ROW_LINE_Y, 0.0]);
    let end = sim.world_to_odom([half, ROW_LINE_Y, 0.0]);
    let row = Row {
        start: [start[0], start[1]],
        end: [end[0], end[1]],
    };
    let kinematics = kinematics::Kinematics::new(sim.description.clone())?;
    let reach = Reach::new(&kinematics)?;
    let plan = plan_stops(&row, 0.0, &layout.0, layout.1, &PlanConfig::default())?;
    let images = Rc::new(RefCell::new(Images {
        enabled: cli.report && index == 0,
        ..Default::default()
    }));
    let mut robot = SimRowRobot {
        method: cli.method,
        robot: SimRobot::new(sim, world_seed, !cli.no_noise, perception)?,
        model,
        driver: BaseDriver::new(BaseLimits::default(), OdometryNoise::default(), world_seed)
            .map_err(anyhow::Error::msg)?,
        drive_seconds: 0.0,
        rng: StdRng::seed_from_u64(world_seed ^ 0xB41C),
        images: Rc::clone(&images),
    };
    // Bookkeeping: the world berry of each map berry (sightings per world berry id).
    let mut truth_votes: BTreeMap<u32, BTreeMap<u32, u32>> = BTreeMap::new();
    let mut on_event = |event: &Event, _: &BerryMap| match event {
        Event::Sighted { map_id, tag } => {
            *truth_votes
                .entry(*map_id)
                .or_default()
                .entry(*tag as u32)
                .or_default() += 1;
            let mut images = images.borrow_mut();
            if images.enabled
                && !images.detector.contains_key(map_id)
                && let Some(png) = images.first_view.get(tag).cloned()
            {
                images.detector.insert(*map_id, png);
            }
        }
        Event::Inspected { map_id } => {
            let mut images = images.borrow_mut();
            if let Some(png) = images.last_final.take() {
                images.finals.insert(*map_id, png);
            }
            if let Some(gt) = images.last_read.take() {
                images.read.insert(*map_id, gt);
            }
        }
        Event::Merged { from, into } => {
            let votes = truth_votes.remove(from).unwrap_or_default();
            let target = truth_votes.entry(*into).or_default();
            for (gt, n) in votes {
                *target.entry(gt).or_default() += n;
            }
        }
        Event::Stop { .. } => {}
    };
    let band = fruit_band();
    let job = RowJob {
        reach: &reach,
        row: &row,
        band: &band,
        plan: &plan,
        gate: servoing::TrackerConfig::default().gate,
        merge_gate: cli.merge_gate,
    };
    let outcome = inspect_row(
        &mut robot,
        job,
        &InspectorConfig {
            rho: servoing::RHO,
            ..Default::default()
        },
        &mut on_event,
    );
    let visited: Vec<Stop> = outcome.stops.iter().map(|r| plan.stops[r.index]).collect();
    let revisits = outcome.revisits;
    let stops = plan.stops.clone();
    let reports = outcome.stops.clone();
    let map = outcome.map;

    // Scoring against the ground truth.
    let truth: Vec<&sim::world::Berry> = robot
        .robot
        .sim
        .world
        .berries
        .iter()
        .filter(|b| b.class != BerryClass::Affected)
        .collect();
    let placement = robot.robot.sim.placement.base;
    let reachable: Vec<u32> = truth
        .iter()
        .filter(|b| {
            visited.iter().any(|s| {
                // The stop's true base pose: where the base stood when the plan said s.
                let footprint = placement * s.pose.to_isometry();
                let p = footprint.inverse() * Point3::from(b.widest_centre());
                reach.facing([p.x, p.y, p.z], servoing::RHO).is_some()
            })
        })
        .map(|b| b.id)
        .collect();
    let identity = |id: u32| -> Option<u32> {
        truth_votes
            .get(&id)
            .and_then(|v| v.iter().max_by_key(|(_, n)| **n).map(|(b, _)| *b))
            .filter(|b| *b != u32::MAX)
    };
    // Which world berry each reading was of: the one LRF_B hit (what the spectrometer read),
    // else the one most of the map berry's sightings were of.
    let beam = images.borrow().read.clone();
    let mut read_count: BTreeMap<u32, usize> = BTreeMap::new();
    let mut readers: BTreeMap<u32, Vec<u32>> = BTreeMap::new();
    let mut sighted_count: BTreeMap<u32, usize> = BTreeMap::new();
    let mut wrong_class = 0;
    let mut phantom = 0;
    let mut accuracies = Vec::new();
    for b in &map.berries {
        if b.state != BerryState::Inspected {
            continue;
        }
        if let Some(gt) = identity(b.id) {
            *sighted_count.entry(gt).or_default() += 1;
        }
        let Some(gt) = beam.get(&b.id).copied().or_else(|| identity(b.id)) else {
            phantom += 1;
            continue;
        };
        *read_count.entry(gt).or_default() += 1;
        readers.entry(gt).or_default().push(b.id);
        if let Some(t) = truth.iter().find(|t| t.id == gt)
            && t.class as u8 != b.class_id()
        {
            wrong_class += 1;
        }
        if let Some(i) = &b.inspection {
            accuracies.push(i.accuracy);
        }
    }
    let inspected_truth = truth
        .iter()
        .filter(|t| read_count.contains_key(&t.id))
        .count();
    let inspected_reachable = reachable
        .iter()
        .filter(|id| read_count.contains_key(id))
        .count();
    let duplicates = read_count.values().filter(|n| **n > 1).map(|n| n - 1).sum();
    let duplicates_by_sightings = sighted_count
        .values()
        .filter(|n| **n > 1)
        .map(|n| n - 1)
        .sum();
    let repeated: Vec<String> = readers
        .iter()
        .filter(|(_, ids)| ids.len() > 1)
        .map(|(gt, ids)| {
            let at: Vec<String> = ids
                .iter()
                .filter_map(|id| map.get(*id))
                .map(|b| {
                    format!(
                        "#{} at ({:.3}, {:.3}, {:.3}) stop {:?}",
                        b.id,
                        b.position[0],
                        b.position[1],
                        b.position[2],
                        b.inspection.as_ref().map(|i| i.stop)
                    )
                })
                .collect();
            format!(
                "world berry {gt} read {} times: {}",
                ids.len(),
                at.join(", ")
            )
        })
        .collect();
    let failures: Vec<String> = map
        .berries
        .iter()
        .filter_map(|b| match &b.state {
            BerryState::Failed(r) | BerryState::OutOfReach(r) => {
                Some(format!("berry {}: {r}", b.id))
            }
            _ => None,
        })
        .collect();
    let sim_seconds: f64 = reports
        .iter()
        .map(|r| r.drive_seconds + r.inspect_seconds)
        .sum();
    let inspected = accuracies.len();
    let seen: std::collections::BTreeSet<u32> = truth_votes
        .values()
        .flat_map(|v| v.keys().copied())
        .collect();
    let never_seen: Vec<String> = truth
        .iter()
        .filter(|t| !seen.contains(&t.id))
        .map(|t| {
            let c = t.widest_centre();
            let o = robot.robot.sim.world_to_odom(c);
            format!(
                "berry {} never seen: odom ({:.2}, {:.2}, {:.2})",
                t.id, o[0], o[1], o[2]
            )
        })
        .collect();
    let result = RowResult {
        world: world_seed,
        stops: stops.len(),
        revisits,
        truth: truth.len(),
        reachable: reachable.len(),
        inspected,
        coverage_reachable: inspected_reachable as f64 / reachable.len().max(1) as f64,
        coverage_all: inspected_truth as f64 / truth.len().max(1) as f64,
        duplicates,
        wrong_class,
        phantom,
        failed: map
            .berries
            .iter()
            .filter(|b| matches!(b.state, BerryState::Failed(_)))
            .count(),
        never_seen: never_seen.len(),
        overviews: outcome.overviews,
        overviews_unreachable: outcome.overviews_unreachable,
        mean_accuracy: accuracies.iter().sum::<f64>() / inspected.max(1) as f64,
        sim_seconds,
        seconds_per_berry: sim_seconds / inspected.max(1) as f64,
        wall_seconds: wall.elapsed().as_secs_f64(),
        duplicates_by_sightings,
        failures: failures
            .into_iter()
            .chain(never_seen)
            .chain(repeated)
            .collect(),
    };
    let images = std::mem::take(&mut *images.borrow_mut());
    let report = match images.enabled {
        true => {
            let dir = cli.out.join("report");
            let image_dir = dir.join("images");
            std::fs::create_dir_all(&image_dir)?;
            for (kind, set) in [("detector", &images.detector), ("final", &images.finals)] {
                for (id, png) in set {
                    std::fs::write(image_dir.join(format!("berry_{id}_{kind}.png")), png)?;
                }
            }
            let path = |set: &BTreeMap<u32, Vec<u8>>, id: u32, kind: &str| {
                set.contains_key(&id)
                    .then(|| format!("images/berry_{id}_{kind}.png"))
            };
            let report = RowReport::new(
                &format!("Row inspection, world {world_seed}"),
                &row,
                &format!("{:?}", cli.method).to_lowercase(),
                reports,
                &map,
                &|id| {
                    (
                        path(&images.detector, id, "detector"),
                        path(&images.finals, id, "final"),
                    )
                },
            );
            let html = report.write(&dir)?;
            eprintln!("row report: {}", html.display());
            Some(report)
        }
        false => None,
    };
    Ok((result, report))
}

#[derive(Serialize)]
struct Totals {
    rows: usize,
    truth: usize,
    reachable: usize,
    inspected: usize,
    coverage_reachable: f64,
    coverage_all: f64,
    duplicates: usize,
    duplicates_by_sightings: usize,
    wrong_class: usize,
    phantom: usize,
    failed: usize,
    mean_accuracy: f64,
    seconds_per_berry: f64,
    wall_seconds: f64,
}

#[derive(Serialize)]
struct Output<'a> {
    seed: u64,
    length: f64,
    method: Method,
    occlusion: f64,
    rows: &'a [RowResult],
    total: Totals,
}

fn main() -> anyhow::Result<()> {
    let cli = Cli::parse();
    anyhow::ensure!(cli.rows > 0, "--rows must be at least 1");
    anyhow::ensure!(
        cli.length.is_finite() && cli.length >= 0.3,
        "--length must be at least 0.3 m (one plant), got {}",
        cli.length
    );
    let wall = Instant::now();
    // The standoff and stop spacing, from the URDF's kinematics (the same for every row).
    let kinematics = kinematics::Kinematics::load_default()?;
    let reach = Reach::new(&kinematics)?;
    let (sets, spacing) = reach.best_standoff(
        &fruit_band(),
        PlanConfig::default().standoff_range,
        servoing::RHO,
    )?;
    eprintln!(
        "plan: standoff {:.2} m from the row line, stops {:.2} m apart",
        sets.standoff, spacing
    );
    let layout = (sets, spacing);
    let next = AtomicUsize::new(0);
    let results = Mutex::new(Vec::new());
    let progress = indicatif::ProgressBar::new(cli.rows as u64);
    std::thread::scope(|s| -> anyhow::Result<()> {
        let workers: Vec<_> = (0..cli.threads.max(1).min(cli.rows))
            .map(|_| {
                s.spawn(|| -> anyhow::Result<()> {
                    let mut model = OnnxAccuracyModel::load(&cli.model, 1)
                        .with_context(|| format!("the accuracy model {}", cli.model.display()))?;
                    let mut perception = Perception::pipeline(
                        &cli.detector_model,
                        &cli.regressor_model,
                        cli.detector_confidence,
                    )?;
                    loop {
                        let k = next.fetch_add(1, Ordering::SeqCst);
                        let i = if cli.only.is_empty() {
                            k
                        } else {
                            match cli.only.get(k) {
                                Some(i) => *i,
                                None => return Ok(()),
                            }
                        };
                        if i >= cli.rows {
                            return Ok(());
                        }
                        let (r, _) = run_row(&cli, i, &mut model, &mut perception, &layout)
                            .with_context(|| format!("row {i}"))?;
                        results.lock().unwrap().push((i, r));
                        progress.inc(1);
                    }
                })
            })
            .collect();
        for w in workers {
            w.join().expect("worker panicked")?;
        }
        Ok(())
    })?;
    progress.finish_and_clear();
    let mut results = results.into_inner().unwrap();
    results.sort_by_key(|r| r.0);
    let rows: Vec<RowResult> = results.into_iter().map(|r| r.1).collect();
    let sum = |f: fn(&RowResult) -> usize| rows.iter().map(f).sum::<usize>();
    let inspected_reachable: f64 = rows
        .iter()
        .map(|r| r.coverage_reachable * r.reachable as f64)
        .sum();
    let inspected_all: f64 = rows.iter().map(|r| r.coverage_all * r.truth as f64).sum();
    let sim_seconds: f64 = rows.iter().map(|r| r.sim_seconds).sum();
    let accuracy_sum: f64 = rows
        .iter()
        .map(|r| r.mean_accuracy * r.inspected as f64)
        .sum();
    let total = Totals {
        rows: rows.len(),
        truth: sum(|r| r.truth),
        reachable: sum(|r| r.reachable),
        inspected: sum(|r| r.inspected),
        coverage_reachable: inspected_reachable / sum(|r| r.reachable).max(1) as f64,
        coverage_all: inspected_all / sum(|r| r.truth).max(1) as f64,
        duplicates: sum(|r| r.duplicates),
        duplicates_by_sightings: sum(|r| r.duplicates_by_sightings),
        wrong_class: sum(|r| r.wrong_class),
        phantom: sum(|r| r.phantom),
        failed: sum(|r| r.failed),
        mean_accuracy: accuracy_sum / sum(|r| r.inspected).max(1) as f64,
        seconds_per_berry: sim_seconds / sum(|r| r.inspected).max(1) as f64,
        wall_seconds: wall.elapsed().as_secs_f64(),
    };
    println!(
        "{:>4} {:>12} {:>5} {:>5} {:>5} {:>5} {:>9} {:>8} {:>4} {:>5} {:>7} {:>6} {:>7} {:>6}",
        "row",
        "world",
        "stops",
        "truth",
        "reach",
        "read",
        "cov.reach",
        "cov.all",
        "dup",
        "class",
        "phantom",
        "acc",
        "s/berry",
        "wall"
    );
    for (i, r) in rows.iter().enumerate() {
        println!(
            "{i:>4} {:>12} {:>5} {:>5} {:>5} {:>5} {:>9.3} {:>8.3} {:>4} {:>5} {:>7} {:>6.3} {:>7.1} {:>6.0}",
            r.world,
            r.stops + r.revisits,
            r.truth,
            r.reachable,
            r.inspected,
            r.coverage_reachable,
            r.coverage_all,
            r.duplicates,
            r.wrong_class,
            r.phantom,
            r.mean_accuracy,
            r.seconds_per_berry,
            r.wall_seconds
        );
    }
    let t = &total;
    println!(
        "total: {} rows of {} m, {} ripe + unripe berries, {} reachable, {} read: coverage_reachable {:.3} (target >= 0.97), coverage_all {:.3} (>= 0.90), duplicates {} (= 0; {} by sightings), wrong_class {}, phantom {}, failed {}, mean_accuracy {:.3}, seconds_per_berry {:.1} sim s (<= 15), wall {:.0} s",
        t.rows,
        cli.length,
        t.truth,
        t.reachable,
        t.inspected,
        t.coverage_reachable,
        t.coverage_all,
        t.duplicates,
        t.duplicates_by_sightings,
        t.wrong_class,
        t.phantom,
        t.failed,
        t.mean_accuracy,
        t.seconds_per_berry,
        t.wall_seconds
    );
    std::fs::create_dir_all(&cli.out)?;
    let out = Output {
        seed: cli.seed,
        length: cli.length,
        method: cli.method,
        occlusion: cli.occlusion,
        rows: &rows,
        total,
    };
    let path = cli.out.join("row_eval.json");
    std::fs::write(&path, serde_json::to_string_pretty(&out)?)?;
    println!("wrote {}", path.display());
    Ok(())
}
