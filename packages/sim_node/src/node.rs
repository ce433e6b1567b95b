//! The simulator's logic as a [`Component`]: streamed trajectory commands, FollowJointTrajectory
//! goals, `/cmd_vel` and the sim-control services in; `/clock`, the D435's topics, joint
//! states, TF, odometry, the spectrometer and ground truth out. Each tick is one 10 ms control
//! step of physics; the ticks are paced at `rate_factor` × the component's clock (0: as fast as
//! possible). Images get their noise and encoding on a worker thread while physics goes on,
//! and go out, in order, at the first tick after they are ready (at once with
//! [`SimNode::images_in_step`], for runs that must repeat to the byte).

use std::sync::mpsc::{Receiver, SyncSender, sync_channel};
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

use arm_controller::{ContextReplies, Tolerances, TrajectoryCore};
use interfaces::control_msgs::action::{FollowJointTrajectory, FollowJointTrajectory_Goal};
use interfaces::geometry_msgs::msg::{Twist, TwistStamped};
use interfaces::rosgraph_msgs::msg::Clock;
use interfaces::sensor_msgs::msg::{
    CameraInfo, CompressedImage, Image, JointState, LaserScan, Range,
};
use interfaces::std_msgs::msg::String as RosString;
use interfaces::strawberry_interfaces::msg::{GroundTruthArray, SpectrometerReading};
use interfaces::strawberry_interfaces::srv::{
    RegenerateWorld, RegenerateWorld_Request, RegenerateWorld_Response, ResetSim, ResetSim_Request,
    ResetSim_Response,
};
use interfaces::tf2_msgs::msg::TFMessage;
use interfaces::trajectory_msgs::msg::JointTrajectory;
use mobile_base::Twist2;
use nalgebra::Isometry3;
use node_runtime::component::{ActionPort, ServiceCall, ServicePort};
use node_runtime::{
    ActionEvent, Component, Context, NodeParams, Output, Ports, QosClass, TransientErrors,
};
use rand::SeedableRng;
use rand::rngs::StdRng;
use sim::{HOME, Sim};

use crate::base::{self, Base};
use crate::messages::{self, CameraJob, Images};
use crate::params::{Params, next_due};

/// Control tick: trajectory setpoints update and `/clock` advance at this period (sim s).
pub const TICK: f64 = 0.01;

pub enum Input {
    Command(JointTrajectory),
    Follow(Box<ActionEvent<FollowJointTrajectory_Goal>>),
    CmdVel(Twist2),
    Regenerate(ServiceCall<RegenerateWorld_Request>),
    Reset(ServiceCall<ResetSim_Request>),
}

struct Outputs {
    color: Output<Image>,
    color_info: Output<CameraInfo>,
    color_compressed: Output<CompressedImage>,
    depth: Output<Image>,
    depth_info: Output<CameraInfo>,
    depth_compressed: Output<CompressedImage>,
    joint_states: Output<JointState>,
    tf: Output<TFMessage>,
    tf_static: Output<TFMessage>,
    robot_description: Output<RosString>,
    clock: Output<Clock>,
    reading: Output<SpectrometerReading>,
    lrf_a: Output<LaserScan>,
    lrf_b: Output<Range>,
    ground_truth: Output<GroundTruthArray>,
    odom: Output<interfaces::nav_msgs::msg::Odometry>,
}

/// When the next sensor messages are due (sim time) and where pacing counts from.
struct Schedule {
    next_camera: f64,
    next_joints: f64,
    next_reading: f64,
    next_odom: f64,
    /// The component's clock (ns) and the sim time that pacing counts from; `None` until the
    /// next tick (a new world, a reset, a new rate factor).
    origin: Option<(i64, f64)>,
}

impl Schedule {
    fn start() -> Schedule {
        Schedule {
            next_camera: 0.0,
            next_joints: 0.0,
            next_reading: 0.0,
            next_odom: 0.0,
            origin: None,
        }
    }
}

/// Where the wall time goes, logged (debug) every 10 s: a node slower than its `rate_factor`
/// shows here first. (Measurements only: nothing the node does depends on them.)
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

/// The image thread: one frame queued while one is encoded, results back in order.
struct ImageWorker {
    jobs: Option<SyncSender<CameraJob>>,
    done: Receiver<Option<Images>>,
    in_flight: usize,
    thread: Option<JoinHandle<()>>,
}

impl ImageWorker {
    fn spawn(seed: u64) -> std::io::Result<ImageWorker> {
        let (jobs_tx, jobs) = sync_channel::<CameraJob>(1);
        let (done_tx, done) = std::sync::mpsc::channel();
        let mut rng = StdRng::seed_from_u64(seed ^ 0x1a6e_5eed);
        let thread = std::thread::Builder::new()
            .name("images".into())
            .spawn(move || {
                for job in jobs {
                    if done_tx.send(messages::images(job, &mut rng)).is_err() {
                        return;
                    }
                }
            })?;
        Ok(ImageWorker {
            jobs: Some(jobs_tx),
            done,
            in_flight: 0,
            thread: Some(thread),
        })
    }
}

impl Drop for ImageWorker {
    fn drop(&mut self) {
        self.jobs = None;
        if let Some(t) = self.thread.take()
            && t.join().is_err()
        {
            tracing::error!("the image thread panicked");
        }
    }
}

pub struct SimNode {
    params: Params,
    sim: Sim,
    base: Base,
    core: TrajectoryCore,
    ports: Ports<Input>,
    out: Outputs,
    follow: ActionPort<FollowJointTrajectory>,
    regenerate: ServicePort<RegenerateWorld>,
    reset: ServicePort<ResetSim>,
    images: ImageWorker,
    images_in_step: bool,
    rng: StdRng,
    intrinsics: camera::Intrinsics,
    urdf_text: String,
    latched_sent: bool,
    schedule: Schedule,
    load: Load,
    next_wait: Duration,
    errors: TransientErrors,
}

fn controller(sim: &Sim, params: &Params) -> Result<trajectory::Controller, String> {
    let tolerances = Tolerances {
        path: params.path_tolerance,
        goal: params.goal_tolerance,
        goal_time: params.goal_time,
    };
    arm_controller::arm_controller(&sim.description, tolerances)
        .map_err(|e| format!("controller config: {e}"))
}

impl SimNode {
    /// Builds the world of `params` (and faces the start berry when asked).
    pub fn new(params: Params) -> anyhow::Result<SimNode> {
        use anyhow::Context as _;
        params.validate().map_err(anyhow::Error::msg)?;
        let mut sim =
            Sim::new(params.seed as u64, &params.world()).context("building the world")?;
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
        let mut ports = Ports::default();
        let camera = "/camera/camera";
        let out = Outputs {
            color: ports.output(&format!("{camera}/color/image_raw"), QosClass::SensorData),
            color_info: ports.output(&format!("{camera}/color/camera_info"), QosClass::Reliable),
            color_compressed: ports.output(
                &format!("{camera}/color/image_raw/compressed"),
                QosClass::SensorData,
            ),
            depth: ports.output(
                &format!("{camera}/aligned_depth_to_color/image_raw"),
                QosClass::SensorData,
            ),
            depth_info: ports.output(
                &format!("{camera}/aligned_depth_to_color/camera_info"),
                QosClass::Reliable,
            ),
            depth_compressed: ports.output(
                &format!("{camera}/aligned_depth_to_color/image_raw/compressedDepth"),
                QosClass::SensorData,
            ),
            joint_states: ports.output("/joint_states", QosClass::Reliable),
            tf: ports.output("/tf", QosClass::Tf),
            tf_static: ports.output("/tf_static", QosClass::Latched),
            robot_description: ports.output("/robot_description", QosClass::Latched),
            clock: ports.output("/clock", QosClass::Clock),
            reading: ports.output("/spectrometer/reading", QosClass::Reliable),
            lrf_a: ports.output("/spectrometer/lrf_a", QosClass::SensorData),
            lrf_b: ports.output("/spectrometer/lrf_b", QosClass::SensorData),
            ground_truth: ports.output("/sim/ground_truth", QosClass::Reliable),
            odom: ports.output(base::ODOM, QosClass::Reliable),
        };
        ports.input(
            arm_controller::COMMAND_TOPIC,
            QosClass::Reliable,
            Input::Command,
        );
        let follow =
            ports.action_server(arm_controller::ACTION_NAME, |e| Input::Follow(Box::new(e)));
        if params.cmd_vel_stamped {
            ports.input(base::CMD_VEL, QosClass::Reliable, |t: TwistStamped| {
                Input::CmdVel(base::twist2(&t.twist))
            });
        } else {
            ports.input(base::CMD_VEL, QosClass::Reliable, |t: Twist| {
                Input::CmdVel(base::twist2(&t))
            });
        }
        let regenerate = ports.service("/sim/regenerate_world", Input::Regenerate);
        let reset = ports.service("/sim/reset", Input::Reset);
        let urdf_text = std::fs::read_to_string(robot_description::default_urdf_path())
            .context("reading the URDF")?;
        let base =
            Base::new(params.base_limits(), params.seed as u64).map_err(anyhow::Error::msg)?;
        let mut core = TrajectoryCore::new(
            controller(&sim, &params).map_err(anyhow::Error::msg)?,
            &sim.arm_positions(),
        )?;
        core.set_command_timeout(params.command_timeout);
        Ok(SimNode {
            images: ImageWorker::spawn(params.seed as u64).context("starting the image thread")?,
            images_in_step: false,
            rng: StdRng::seed_from_u64(params.seed as u64 ^ 0x5eed),
            intrinsics: sim::intrinsics(),
            load: Load::new(sim.time()),
            sim,
            base,
            core,
            ports,
            out,
            follow,
            regenerate,
            reset,
            urdf_text,
            latched_sent: false,
            schedule: Schedule::start(),
            next_wait: Duration::ZERO,
            errors: TransientErrors::default(),
            params,
        })
    }

    /// Publish each frame's images in the tick that rendered it (waiting for the image
    /// thread): slower, but a run then repeats to the byte.
    pub fn images_in_step(mut self) -> Self {
        self.images_in_step = true;
        self
    }

    pub fn sim(&self) -> &Sim {
        &self.sim
    }

    pub fn params(&self) -> &Params {
        &self.params
    }

    fn hold_arm(&mut self, reason: &str, ctx: &mut Context<'_>) {
        let port = self.follow;
        let arm = self.sim.arm_positions();
        let held = self
            .core
            .hold(&arm, reason, &mut ContextReplies { ctx, port });
        self.errors.check("arm controller", held);
    }

    fn on_regenerate(&mut self, call: ServiceCall<RegenerateWorld_Request>, ctx: &mut Context<'_>) {
        let request = call.request;
        let mut world = self.params.world();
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
                let arm = self.sim.arm_positions();
                self.sim = new_sim;
                self.sim.set_arm_positions(&arm);
                self.base.reset(&mut self.sim);
                self.hold_arm("the world was regenerated", ctx);
                tracing::info!(
                    "regenerated world seed {}: {} berries",
                    request.seed,
                    self.sim.world.berries.len()
                );
                // The new world's clock starts at zero: so do the sensor schedules.
                self.schedule = Schedule::start();
                RegenerateWorld_Response {
                    success: true,
                    message: format!("world seed {}", request.seed),
                    plant_count: self.sim.world.plants.len() as u32,
                    berry_count: self.sim.world.berries.len() as u32,
                }
            }
            Err(e) => RegenerateWorld_Response {
                success: false,
                message: e.to_string(),
                ..Default::default()
            },
        };
        ctx.respond(self.regenerate, call.call, response);
    }

    fn on_reset(&mut self, call: ServiceCall<ResetSim_Request>, ctx: &mut Context<'_>) {
        // Without keep_clock the world is rebuilt from its seed: clock and berries back to
        // their start, as ResetSim.srv says; with it only the arm goes home.
        let response = if call.request.keep_clock {
            self.sim.set_arm_positions(&HOME);
            ResetSim_Response {
                success: true,
                message: "arm at home, clock kept".into(),
            }
        } else {
            match Sim::new(self.sim.world.seed, &self.sim.world.params) {
                Ok(fresh) => {
                    self.sim = fresh;
                    self.base.reset(&mut self.sim);
                    self.schedule = Schedule::start();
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
        self.hold_arm("the simulation was reset", ctx);
        ctx.respond(self.reset, call.call, response);
    }

    fn publish_images(&self, images: Option<Images>, ctx: &mut Context<'_>) {
        let Some(images) = images else {
            return;
        };
        if let Some(c) = images.color_compressed {
            ctx.publish(self.out.color_compressed, c);
        }
        if let Some(c) = images.depth_compressed {
            ctx.publish(self.out.depth_compressed, c);
        }
        ctx.publish(self.out.color, images.color);
        ctx.publish(self.out.depth, images.depth);
    }

    /// The images the thread has finished, in order; all of them with `wait`.
    fn collect_images(&mut self, wait: bool, ctx: &mut Context<'_>) {
        while self.images.in_flight > 0 {
            let done = if wait {
                self.images.done.recv().ok()
            } else {
                self.images.done.try_recv().ok()
            };
            let Some(images) = done else {
                return;
            };
            self.images.in_flight -= 1;
            self.publish_images(images, ctx);
        }
    }

    /// One control step of physics and the sensors due in it.
    fn step(&mut self, ctx: &mut Context<'_>) {
        let now = self.sim.time();
        let port = self.follow;
        let setpoint = self.core.setpoint(now);
        let mut target = [0.0; 5];
        target.copy_from_slice(&setpoint.positions[..5]);
        self.sim.set_arm_targets(&target);
        self.base.tick(&mut self.sim, TICK, now);
        let t = Instant::now();
        self.sim.step(TICK);
        self.load.physics += t.elapsed();
        let now = self.sim.time();
        let stamp = messages::stamp(now);
        let updated = self.core.update(
            now,
            &self.sim.arm_positions(),
            &self.sim.arm_velocities(),
            &mut ContextReplies { ctx, port },
        );
        self.errors.check("trajectory monitor", updated);
        ctx.publish(
            self.out.clock,
            Clock {
                clock: stamp.clone(),
            },
        );
        let s = &mut self.schedule;
        if now >= s.next_joints {
            s.next_joints = next_due(s.next_joints, now, self.params.joint_state_rate_hz);
            ctx.publish(
                self.out.joint_states,
                messages::joint_state(&self.sim, &stamp),
            );
            // The arm's joints and odom → base_footprint, at the joint state rate.
            let odom: Isometry3<f64> = self.base.odom_pose(&self.sim);
            ctx.publish(self.out.tf, messages::transforms(&self.sim, &odom, &stamp));
        }
        if now >= s.next_odom {
            s.next_odom = next_due(s.next_odom, now, self.params.odom_rate_hz);
            ctx.publish(self.out.odom, self.base.odometry(&self.sim, &stamp));
        }
        if now >= s.next_reading {
            s.next_reading = next_due(s.next_reading, now, self.params.spectrometer_rate_hz);
            match self.sim.spectrometer_reading() {
                Ok(reading) => {
                    let (msg, scan, range) =
                        messages::spectrometer(&self.sim, &reading, &stamp, &mut self.rng);
                    ctx.publish(self.out.reading, msg);
                    ctx.publish(self.out.lrf_a, scan);
                    ctx.publish(self.out.lrf_b, range);
                }
                Err(e) => tracing::warn!("spectrometer: {e}"),
            }
        }
        if now >= s.next_camera {
            s.next_camera = next_due(s.next_camera, now, self.params.camera_rate_hz);
            let t = Instant::now();
            let frame = self.sim.render();
            self.load.render += t.elapsed();
            let t = Instant::now();
            match frame {
                Ok(frame) => {
                    let (truth, info, job) = messages::camera_job(
                        &self.sim,
                        frame,
                        &stamp,
                        &self.intrinsics,
                        &self.params,
                    );
                    ctx.publish(self.out.ground_truth, truth);
                    ctx.publish(self.out.color_info, info.clone());
                    ctx.publish(self.out.depth_info, info);
                    // One frame queued while one is encoded: the loop waits only when
                    // encoding falls two frames behind.
                    if self.images.in_flight >= 2 {
                        self.collect_images_one(ctx);
                    }
                    match self.images.jobs.as_ref().map(|j| j.send(job)) {
                        Some(Ok(())) => self.images.in_flight += 1,
                        _ => tracing::error!("the image thread has stopped"),
                    }
                    if self.images_in_step {
                        self.collect_images(true, ctx);
                    }
                }
                Err(e) => tracing::error!("render: {e}"),
            }
            self.load.camera += t.elapsed();
            self.load.frames += 1;
        }
    }

    /// Waits for the oldest frame in flight and publishes it.
    fn collect_images_one(&mut self, ctx: &mut Context<'_>) {
        if let Ok(images) = self.images.done.recv() {
            self.images.in_flight -= 1;
            self.publish_images(images, ctx);
        }
    }
}

impl Component for SimNode {
    type Params = Params;
    type Input = Input;

    fn ports(&self) -> &Ports<Input> {
        &self.ports
    }

    fn on_input(&mut self, input: Input, ctx: &mut Context<'_>) {
        let now = self.sim.time();
        let stamp = messages::stamp(now);
        let port = self.follow;
        match input {
            Input::Command(t) => {
                let r = self.core.command(t, now, &mut ContextReplies { ctx, port });
                self.errors.check("arm controller", r);
            }
            Input::Follow(event) => {
                let r = self
                    .core
                    .on_event(*event, now, &stamp, &mut ContextReplies { ctx, port });
                self.errors.check("arm controller", r);
            }
            Input::CmdVel(t) => self.base.command(t, now),
            Input::Regenerate(call) => self.on_regenerate(call, ctx),
            Input::Reset(call) => self.on_reset(call, ctx),
        }
    }

    fn tick_period(&self) -> Option<Duration> {
        Some(self.next_wait)
    }

    /// One control step when it is due by the pace; the time to the next.
    fn on_tick(&mut self, ctx: &mut Context<'_>) {
        if !self.latched_sent {
            self.latched_sent = true;
            let description = RosString {
                data: self.urdf_text.clone(),
            };
            ctx.publish(self.out.robot_description, description);
            ctx.publish(
                self.out.tf_static,
                messages::static_transforms(&self.sim, 0.0),
            );
        }
        self.collect_images(false, ctx);
        let rate = self.params.rate_factor;
        let origin = *self
            .schedule
            .origin
            .get_or_insert((ctx.now_ns(), self.sim.time()));
        if rate > 0.0 {
            let due = origin.0 + ((self.sim.time() - origin.1) / rate * 1e9) as i64;
            if ctx.now_ns() < due {
                self.next_wait = Duration::from_nanos((due - ctx.now_ns()) as u64);
                return;
            }
        }
        self.step(ctx);
        self.load.report(self.sim.time());
        self.next_wait = if rate > 0.0 {
            let due = origin.0 + ((self.sim.time() - origin.1) / rate * 1e9) as i64;
            Duration::from_nanos((due - ctx.now_ns()).max(0) as u64)
        } else {
            Duration::ZERO
        };
    }

    fn on_params(&mut self, latest: &Params) -> Result<(), String> {
        let p = &self.params;
        if latest.path_tolerance != p.path_tolerance
            || latest.goal_tolerance != p.goal_tolerance
            || latest.goal_time != p.goal_time
        {
            self.core.set_controller(controller(&self.sim, latest)?);
        }
        self.core.set_command_timeout(latest.command_timeout);
        if latest.rate_factor != p.rate_factor {
            // Pace from the next tick.
            self.schedule.origin = None;
        }
        self.params = latest.clone();
        Ok(())
    }

    fn on_shutdown(&mut self, ctx: &mut Context<'_>) {
        // The frames in flight still go out.
        self.collect_images(true, ctx);
        tracing::info!("shutting down");
    }
}
