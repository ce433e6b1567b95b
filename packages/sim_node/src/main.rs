//! The simulator as a ROS 2 node. It publishes what the real robot's drivers would — the
//! RealSense D435 topics (realsense-ros 4.x names), `/joint_states`, `/tf`, `/tf_static`,
//! `/robot_description`, a `FollowJointTrajectory` server as ros2_control's JTC offers it —
//! plus `/clock`, the emulated spectrometer and sim-only ground truth and control services.
//!
//! Time is the simulation's: physics advances in 10 ms control ticks, paced at `rate_factor`
//! × real time (0: as fast as the CPU allows); every sensor is stamped with sim time, so nodes
//! with `use_sim_time` see a consistent world whatever the pace.

mod base;
mod messages;

use std::sync::Arc;
use std::time::{Duration, Instant};

use anyhow::Context as _;
use arm_controller::{Tolerances, TrajectoryServer};
use interfaces::rosgraph_msgs::msg::Clock;
use interfaces::sensor_msgs::msg::{
    CameraInfo, CompressedImage, Image, JointState, LaserScan, Range,
};
use interfaces::std_msgs::msg::String as RosString;
use interfaces::strawberry_interfaces::msg::{GroundTruthArray, SpectrometerReading};
use interfaces::strawberry_interfaces::srv::{
    RegenerateWorld, RegenerateWorld_Response, ResetSim, ResetSim_Response,
};
use interfaces::tf2_msgs::msg::TFMessage;
use interfaces::trajectory_msgs::msg::JointTrajectory;
use mobile_base::BaseLimits;
use node_runtime::{Node, NodeParams, QosClass};
use rand::SeedableRng;
use rand::rngs::StdRng;
use serde::{Deserialize, Serialize};
use sim::world::WorldParams;
use sim::{HOME, Sim};

#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
struct Params {
    /// World seed (same seed, same world).
    seed: i64,
    plants_per_row: i64,
    occlusion: f64,
    light: f64,
    /// Relative frequencies of ripe, unripe, affected berries.
    class_mix: Vec<f64>,
    /// Colour and depth frame rate, Hz of sim time.
    camera_rate_hz: f64,
    /// Pace: sim seconds per wall second; 0 runs as fast as possible.
    rate_factor: f64,
    joint_state_rate_hz: f64,
    spectrometer_rate_hz: f64,
    publish_compressed: bool,
    jpeg_quality: i64,
    /// Thesis Table 5.1 camera noise.
    noise: bool,
    /// FollowJointTrajectory constraints (JTC's `constraints.<joint>.trajectory/goal`, `goal_time`).
    path_tolerance: f64,
    goal_tolerance: f64,
    goal_time: f64,
    /// Streamed commands on /arm_controller/joint_trajectory older than this stop the arm
    /// (JTC's `cmd_timeout`), s; 0 = never.
    command_timeout: f64,
    /// Start with the camera facing this berry (index in the world) instead of at home; -1 = home.
    start_facing_berry: i64,
    /// Camera distance from that berry's widest region, metres.
    start_distance: f64,
    /// `/cmd_vel` carries geometry_msgs/TwistStamped (Nav2's `enable_stamped_cmd_vel`)
    /// instead of Twist.
    cmd_vel_stamped: bool,
    /// `/odom` and TF `odom → base_footprint` rate, Hz of sim time.
    odom_rate_hz: f64,
    /// The base's speed (m/s) and acceleration (m/s²) limits (urdf/README.md), and how long
    /// `/cmd_vel` may go silent before the base stops (s).
    base_max_speed: f64,
    base_max_acceleration: f64,
    base_watchdog: f64,
}

impl Default for Params {
    fn default() -> Self {
        let w = WorldParams::default();
        Params {
            seed: 1,
            plants_per_row: w.plants_per_row as i64,
            occlusion: w.occlusion,
            light: w.light,
            class_mix: w.class_mix.to_vec(),
            camera_rate_hz: 30.0,
            rate_factor: 1.0,
            joint_state_rate_hz: 50.0,
            spectrometer_rate_hz: 10.0,
            publish_compressed: true,
            jpeg_quality: 80,
            noise: true,
            path_tolerance: 0.2,
            goal_tolerance: 0.02,
            goal_time: 2.0,
            command_timeout: 0.5,
            start_facing_berry: -1,
            start_distance: 0.30,
            cmd_vel_stamped: false,
            odom_rate_hz: 30.0,
            base_max_speed: BaseLimits::default().max_speed,
            base_max_acceleration: BaseLimits::default().max_acceleration,
            base_watchdog: BaseLimits::default().watchdog,
        }
    }
}

impl Params {
    fn base_limits(&self) -> BaseLimits {
        BaseLimits {
            max_speed: self.base_max_speed,
            max_acceleration: self.base_max_acceleration,
            watchdog: self.base_watchdog,
            ..BaseLimits::default()
        }
    }

    fn world(&self) -> WorldParams {
        let mix = |i: usize| self.class_mix.get(i).copied().unwrap_or(0.0);
        WorldParams {
            plants_per_row: self.plants_per_row.clamp(0, u32::MAX as i64) as u32,
            occlusion: self.occlusion,
            light: self.light,
            class_mix: [mix(0), mix(1), mix(2)],
            ..WorldParams::default()
        }
    }
}

impl NodeParams for Params {
    fn validate(&self) -> Result<(), String> {
        self.world().validate()?;
        if self.class_mix.len() != 3 {
            return Err(format!(
                "class_mix needs 3 weights (ripe, unripe, affected), got {}",
                self.class_mix.len()
            ));
        }
        for (name, v) in [
            ("camera_rate_hz", self.camera_rate_hz),
            ("joint_state_rate_hz", self.joint_state_rate_hz),
            ("spectrometer_rate_hz", self.spectrometer_rate_hz),
            ("odom_rate_hz", self.odom_rate_hz),
        ] {
            if !(v > 0.0 && v <= 1000.0) {
                return Err(format!("{name} must be in (0, 1000], got {v}"));
            }
        }
        self.base_limits().validate()?;
        if self.rate_factor < 0.0 {
            return Err(format!(
                "rate_factor must be >= 0, got {}",
                self.rate_factor
            ));
        }
        if !(1..=100).contains(&self.jpeg_quality) {
            return Err(format!(
                "jpeg_quality must be 1..=100, got {}",
                self.jpeg_quality
            ));
        }
        Ok(())
    }

    fn descriptions() -> &'static [(&'static str, &'static str)] {
        &[
            ("seed", "world seed: the same seed builds the same world"),
            (
                "rate_factor",
                "sim seconds per wall second; 0 = as fast as possible",
            ),
            ("camera_rate_hz", "colour/depth rate in sim time"),
        ]
    }

    /// The world (seed, plants, occlusion, light, classes), the start pose and the sensor
    /// schedule are built once, at start.
    fn read_only() -> &'static [&'static str] {
        &[
            "seed",
            "plants_per_row",
            "occlusion",
            "light",
            "class_mix",
            "start_facing_berry",
            "start_distance",
            "camera_rate_hz",
            "joint_state_rate_hz",
            "spectrometer_rate_hz",
            "cmd_vel_stamped",
            "odom_rate_hz",
            "base_max_speed",
            "base_max_acceleration",
            "base_watchdog",
        ]
    }
}

/// The next time a sensor of `rate_hz` is due after firing at `now` for `due`: one period
/// after `due`, not after `now`, so the 10 ms control tick does not stretch the period (30 Hz
/// used to come out as 25 Hz: every 4th tick); after a stall longer than a period it restarts
/// from `now` instead of bursting to catch up.
fn next_due(due: f64, now: f64, rate_hz: f64) -> f64 {
    let period = 1.0 / rate_hz;
    let next = due + period;
    if next + period < now {
        now + period
    } else {
        next
    }
}

/// When the next sensor messages are due (sim time) and where real-time pacing counts from.
struct Schedule {
    next_camera: f64,
    next_joints: f64,
    next_reading: f64,
    next_odom: f64,
    wall_start: Instant,
    sim_start: f64,
}

impl Schedule {
    /// Everything due now, pacing from here (a new or reset world restarts its clock).
    fn start(sim_time: f64) -> Schedule {
        Schedule {
            next_camera: 0.0,
            next_joints: 0.0,
            next_reading: 0.0,
            next_odom: 0.0,
            wall_start: Instant::now(),
            sim_start: sim_time,
        }
    }

    /// Pace from here (the rate factor changed).
    fn repace(&mut self, sim_time: f64) {
        self.wall_start = Instant::now();
        self.sim_start = sim_time;
    }
}

/// Where the loop's wall time goes, logged (debug) every 10 s of wall time: a node slower than
/// its `rate_factor` shows here first.
struct Load {
    since: Instant,
    sim_since: f64,
    physics: Duration,
    render: Duration,
    camera: Duration,
    frames: u32,
}

impl Load {
    fn new(sim_time: f64) -> Load {
        Load {
            since: Instant::now(),
            sim_since: sim_time,
            physics: Duration::ZERO,
            render: Duration::ZERO,
            camera: Duration::ZERO,
            frames: 0,
        }
    }

    fn report(&mut self, sim_time: f64) {
        let wall = self.since.elapsed();
        if wall < Duration::from_secs(10) {
            return;
        }
        let ms = |d: Duration| d.as_secs_f64() * 1e3 / self.frames.max(1) as f64;
        tracing::debug!(
            "{:.2}x real time over {:.1} s: {} frames; per frame physics {:.1} ms, render {:.1} ms, ground truth, noise, hand-off {:.1} ms",
            (sim_time - self.sim_since) / wall.as_secs_f64(),
            wall.as_secs_f64(),
            self.frames,
            ms(self.physics),
            ms(self.render),
            ms(self.camera)
        );
        *self = Load::new(sim_time);
    }
}

/// Control tick: trajectory setpoints update and `/clock` advance at this period.
const TICK: f64 = 0.01;

struct Publishers {
    color: node_runtime::Publisher<Image>,
    color_info: node_runtime::Publisher<CameraInfo>,
    color_compressed: node_runtime::Publisher<CompressedImage>,
    depth: node_runtime::Publisher<Image>,
    depth_info: node_runtime::Publisher<CameraInfo>,
    depth_compressed: node_runtime::Publisher<CompressedImage>,
    joint_states: node_runtime::Publisher<JointState>,
    tf: node_runtime::Publisher<TFMessage>,
    tf_static: node_runtime::Publisher<TFMessage>,
    robot_description: node_runtime::Publisher<RosString>,
    clock: node_runtime::Publisher<Clock>,
    reading: node_runtime::Publisher<SpectrometerReading>,
    lrf_a: node_runtime::Publisher<LaserScan>,
    lrf_b: node_runtime::Publisher<Range>,
    ground_truth: node_runtime::Publisher<GroundTruthArray>,
}

fn publish<T: serde::Serialize + std::fmt::Debug>(
    p: &node_runtime::Publisher<T>,
    msg: T,
    what: &str,
) {
    if let Err(e) = p.publish(msg) {
        tracing::warn!("{what} not published: {e:?}");
    }
}

fn controller(sim: &Sim, params: &Params) -> anyhow::Result<trajectory::Controller> {
    let tolerances = Tolerances {
        path: params.path_tolerance,
        goal: params.goal_tolerance,
        goal_time: params.goal_time,
    };
    arm_controller::arm_controller(&sim.description, tolerances)
        .map_err(|e| anyhow::anyhow!("controller config: {e}"))
}

fn main() -> anyhow::Result<()> {
    let mut node = Node::<Params>::init("sim").context("starting the sim node")?;
    let mut params = node.params().get();
    let mut sim = Sim::new(params.seed as u64, &params.world()).context("building the world")?;
    if params.start_facing_berry >= 0 {
        let berry = sim
            .world
            .berries
            .get(params.start_facing_berry as usize)
            .with_context(|| {
                format!(
                    "start_facing_berry {}: the world has {} berries",
                    params.start_facing_berry,
                    sim.world.berries.len()
                )
            })?;
        let q = sim
            .facing(berry.widest_centre(), params.start_distance)
            .with_context(|| {
                format!(
                    "berry {} cannot be faced from {} m within the joint limits",
                    params.start_facing_berry, params.start_distance
                )
            })?;
        sim.set_arm_positions(&q);
    }
    tracing::info!(
        "world seed {}: {} plants, {} berries",
        params.seed,
        sim.world.plants.len(),
        sim.world.berries.len()
    );

    let camera = "/camera/camera";
    let p = Arc::new(Publishers {
        color: node.publisher(&format!("{camera}/color/image_raw"), QosClass::SensorData)?,
        color_info: node.publisher(&format!("{camera}/color/camera_info"), QosClass::Reliable)?,
        color_compressed: node.publisher(
            &format!("{camera}/color/image_raw/compressed"),
            QosClass::SensorData,
        )?,
        depth: node.publisher(
            &format!("{camera}/aligned_depth_to_color/image_raw"),
            QosClass::SensorData,
        )?,
        depth_info: node.publisher(
            &format!("{camera}/aligned_depth_to_color/camera_info"),
            QosClass::Reliable,
        )?,
        depth_compressed: node.publisher(
            &format!("{camera}/aligned_depth_to_color/image_raw/compressedDepth"),
            QosClass::SensorData,
        )?,
        joint_states: node.publisher("/joint_states", QosClass::Reliable)?,
        tf: node.publisher("/tf", QosClass::Tf)?,
        tf_static: node.publisher("/tf_static", QosClass::Latched)?,
        robot_description: node.publisher("/robot_description", QosClass::Latched)?,
        clock: node.publisher("/clock", QosClass::Clock)?,
        reading: node.publisher("/spectrometer/reading", QosClass::Reliable)?,
        lrf_a: node.publisher("/spectrometer/lrf_a", QosClass::SensorData)?,
        lrf_b: node.publisher("/spectrometer/lrf_b", QosClass::SensorData)?,
        ground_truth: node.publisher("/sim/ground_truth", QosClass::Reliable)?,
    });
    // One frame queued while one is encoded: every frame is published, in order, and the loop
    // waits only when encoding falls two frames behind.
    let (camera_jobs, jobs) = std::sync::mpsc::sync_channel::<messages::CameraJob>(1);
    let image_thread = {
        let p = Arc::clone(&p);
        let mut image_rng = StdRng::seed_from_u64(params.seed as u64 ^ 0x1a6e_5eed);
        std::thread::Builder::new()
            .name("images".into())
            .spawn(move || {
                for job in jobs {
                    messages::images(&p, job, &mut image_rng);
                }
            })?
    };
    let mut regenerate = node.service::<RegenerateWorld>("/sim/regenerate_world")?;
    let mut reset = node.service::<ResetSim>("/sim/reset")?;
    let commands =
        node.subscription::<JointTrajectory>(arm_controller::COMMAND_TOPIC, QosClass::Reliable)?;

    let urdf_text = std::fs::read_to_string(robot_description::default_urdf_path())
        .context("reading the URDF")?;
    publish(
        &p.robot_description,
        RosString { data: urdf_text },
        "/robot_description",
    );
    publish(
        &p.tf_static,
        messages::static_transforms(&sim, 0.0),
        "/tf_static",
    );

    let mut base = base::Base::new(
        &mut node,
        params.base_limits(),
        params.seed as u64,
        params.cmd_vel_stamped,
    )?;
    let odom = node.publisher(base::ODOM, QosClass::Reliable)?;

    let mut follow = TrajectoryServer::new(
        &mut node,
        arm_controller::ACTION_NAME,
        controller(&sim, &params)?,
        &sim.arm_positions(),
    )?
    .with_command_timeout(params.command_timeout);
    let mut rng = StdRng::seed_from_u64(params.seed as u64 ^ 0x5eed);
    let intrinsics = sim::intrinsics();

    let mut schedule = Schedule::start(sim.time());
    let mut params_version = node.params().version();
    let mut load = Load::new(sim.time());
    let mut errors = node_runtime::TransientErrors::default();
    while node.ok() {
        let now = sim.time();
        let stamp = messages::stamp(now);

        // Sim control and the arm's action server.
        while let Some((id, request)) = regenerate.try_recv() {
            let mut world = params.world();
            if request.plants_per_row >= 0 {
                world.plants_per_row = request.plants_per_row as u32;
            }
            if request.occlusion >= 0.0 {
                world.occlusion = request.occlusion as f64;
            }
            if request.light >= 0.0 {
                world.light = request.light as f64;
            }
            let response = match Sim::new(request.seed, &world) {
                Ok(new_sim) => {
                    let arm = sim.arm_positions();
                    sim = new_sim;
                    sim.set_arm_positions(&arm);
                    base.reset(&mut sim);
                    errors.check(
                        "arm controller",
                        follow.hold(&arm, "the world was regenerated"),
                    );
                    tracing::info!(
                        "regenerated world seed {}: {} berries",
                        request.seed,
                        sim.world.berries.len()
                    );
                    RegenerateWorld_Response {
                        success: true,
                        message: format!("world seed {}", request.seed),
                        plant_count: sim.world.plants.len() as u32,
                        berry_count: sim.world.berries.len() as u32,
                    }
                }
                Err(e) => RegenerateWorld_Response {
                    success: false,
                    message: e.to_string(),
                    ..Default::default()
                },
            };
            errors.check(
                "/sim/regenerate_world reply",
                regenerate.reply(&id, &response),
            );
            // The new world's clock starts at zero: so do the sensor schedules.
            schedule = Schedule::start(sim.time());
        }
        while let Some((id, request)) = reset.try_recv() {
            // Without keep_clock the world is rebuilt from its seed: clock and berries back to
            // their start, as ResetSim.srv says; with it only the arm goes home.
            let response = if request.keep_clock {
                sim.set_arm_positions(&HOME);
                ResetSim_Response {
                    success: true,
                    message: "arm at home, clock kept".into(),
                }
            } else {
                match Sim::new(sim.world.seed, &sim.world.params) {
                    Ok(fresh) => {
                        sim = fresh;
                        base.reset(&mut sim);
                        schedule = Schedule::start(sim.time());
                        ResetSim_Response {
                            success: true,
                            message: "world and clock reset, arm at home".into(),
                        }
                    }
                    Err(e) => ResetSim_Response {
                        success: false,
                        message: e.to_string(),
                    },
                }
            };
            errors.check(
                "arm controller",
                follow.hold(&sim.arm_positions(), "the simulation was reset"),
            );
            errors.check("/sim/reset reply", reset.reply(&id, &response));
        }
        loop {
            match commands.take() {
                Ok(Some((trajectory, _))) => {
                    errors.check("arm controller", follow.command(trajectory, now));
                }
                Ok(None) => break,
                Err(e) => tracing::warn!("undecodable trajectory command: {e:?}"),
            }
        }
        errors.check("arm controller", follow.poll(now, stamp.clone()));

        // Physics: one control tick.
        let setpoint = follow.setpoint(now);
        let mut target = [0.0; 5];
        target.copy_from_slice(&setpoint.positions[..5]);
        sim.set_arm_targets(&target);
        base.tick(&mut sim, TICK, now);
        let t = Instant::now();
        sim.step(TICK);
        load.physics += t.elapsed();
        let now = sim.time();
        let stamp = messages::stamp(now);
        if let Err(e) = follow.update(now, &sim.arm_positions(), &sim.arm_velocities()) {
            tracing::error!("trajectory monitor: {e}");
        }
        publish(
            &p.clock,
            Clock {
                clock: stamp.clone(),
            },
            "/clock",
        );

        if now >= schedule.next_joints {
            schedule.next_joints = next_due(schedule.next_joints, now, params.joint_state_rate_hz);
            publish(
                &p.joint_states,
                messages::joint_state(&sim, &stamp),
                "/joint_states",
            );
            // The arm's joints and odom → base_footprint, at the joint state rate.
            publish(
                &p.tf,
                messages::transforms(&sim, &base.odom_pose(&sim), &stamp),
                "/tf",
            );
        }
        if now >= schedule.next_odom {
            schedule.next_odom = next_due(schedule.next_odom, now, params.odom_rate_hz);
            publish(&odom, base.odometry(&sim, &stamp), base::ODOM);
        }
        if now >= schedule.next_reading {
            schedule.next_reading =
                next_due(schedule.next_reading, now, params.spectrometer_rate_hz);
            match sim.spectrometer_reading() {
                Ok(reading) => {
                    let (msg, scan, range) =
                        messages::spectrometer(&sim, &reading, &stamp, &mut rng);
                    publish(&p.reading, msg, "/spectrometer/reading");
                    publish(&p.lrf_a, scan, "/spectrometer/lrf_a");
                    publish(&p.lrf_b, range, "/spectrometer/lrf_b");
                }
                Err(e) => tracing::warn!("spectrometer: {e}"),
            }
        }
        if now >= schedule.next_camera {
            schedule.next_camera = next_due(schedule.next_camera, now, params.camera_rate_hz);
            let t = Instant::now();
            let frame = sim.render();
            load.render += t.elapsed();
            let t = Instant::now();
            match frame {
                Ok(frame) => {
                    let job =
                        messages::publish_camera(&p, &sim, frame, &stamp, &intrinsics, &params);
                    if camera_jobs.send(job).is_err() {
                        tracing::error!("the image thread has stopped");
                    }
                }
                Err(e) => tracing::error!("render: {e}"),
            }
            load.camera += t.elapsed();
            load.frames += 1;
        }

        // Parameters may change at run time (rate_factor, noise, tolerances).
        if node.params().version() != params_version {
            params_version = node.params().version();
            let latest = node.params().get();
            if latest.path_tolerance != params.path_tolerance
                || latest.goal_tolerance != params.goal_tolerance
                || latest.goal_time != params.goal_time
            {
                match self::controller(&sim, &latest) {
                    Ok(controller) => follow.set_controller(controller),
                    Err(e) => tracing::warn!("trajectory tolerances not applied: {e:#}"),
                }
            }
            follow.set_command_timeout(latest.command_timeout);
            if latest.rate_factor != params.rate_factor {
                schedule.repace(sim.time());
            }
            params = latest;
        }
        load.report(sim.time());
        if params.rate_factor > 0.0 {
            let due = schedule.wall_start
                + Duration::from_secs_f64((sim.time() - schedule.sim_start) / params.rate_factor);
            let wait = due.saturating_duration_since(Instant::now());
            if !wait.is_zero() {
                std::thread::sleep(wait);
            }
        }
    }
    drop(camera_jobs);
    if image_thread.join().is_err() {
        tracing::error!("the image thread panicked");
    }
    tracing::info!("shutting down");
    Ok(())
}

#[cfg(test)]
mod schedule_tests {
    use super::*;

    #[test]
    fn sensors_keep_their_rate_on_the_control_tick() {
        for rate in [30.0, 15.0, 50.0, 7.0] {
            let (mut due, mut fired) = (0.0, 0);
            for tick in 0..1000 {
                let now = tick as f64 * TICK;
                if now >= due {
                    due = next_due(due, now, rate);
                    fired += 1;
                }
            }
            // 10 s of sim time.
            let want = (10.0 * rate) as i64;
            assert!(
                (fired as i64 - want).abs() <= 1,
                "{rate} Hz fired {fired} times in 10 s"
            );
        }
        // After a stall the schedule restarts instead of bursting.
        assert_eq!(next_due(0.0, 5.0, 30.0), 5.0 + 1.0 / 30.0);
    }
}
