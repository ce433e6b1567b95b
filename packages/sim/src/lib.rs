//! The polytunnel simulator as a library: a seeded world, the robot from the URDF, MuJoCo
//! physics, headless RGB-D + segmentation rendering and the emulated spectrometer. The sim
//! node and offline tools (data set export, evaluation) share it; nothing here needs DDS.

pub mod export;
pub mod gridscan;
pub mod look;
pub mod render;
pub mod robot;
pub mod scan;
pub mod world;

use std::sync::Arc;

use mujoco_rs::prelude::*;
use nalgebra::{Isometry3, Matrix3, Point3, Rotation3, Translation3, UnitQuaternion, Vector3};
use robot_description::{ARM_JOINTS, RobotDescription};
use spectrometer::{RayCaster, Reading, Spectrometer, SpectrometerGeometry};

use crate::render::{Frame, Renderer};
use crate::robot::{COLOR_CAMERA, RobotPlacement, robot_mjcf};
use crate::world::{ModelExtras, World, WorldParams};

#[derive(Debug, thiserror::Error)]
pub enum SimError {
    #[error("MuJoCo model: {0}")]
    Model(String),
    #[error("rendering: {0}")]
    Render(String),
    #[error("world: {0}")]
    World(String),
    #[error("no frame or body named '{0}' in the model")]
    UnknownFrame(String),
    #[error("robot description: {0}")]
    Description(#[from] robot_description::Error),
    #[error("kinematics: {0}")]
    Kinematics(#[from] kinematics::Error),
    /// A call that failed (reading pixels, writing a file, cropping a view); its error is
    /// the source.
    #[error("{what}: {source}")]
    Call {
        what: String,
        #[source]
        source: Box<dyn std::error::Error + Send + Sync>,
    },
}

/// `SimError::Call` of `what`, for `map_err`.
pub(crate) fn failed<E: std::error::Error + Send + Sync + 'static>(
    what: impl Into<String>,
) -> impl FnOnce(E) -> SimError {
    let what = what.into();
    move |e| SimError::Call {
        what,
        source: Box::new(e),
    }
}

/// Image size of the D435 colour stream the sim renders.
pub const WIDTH: usize = 640;
pub const HEIGHT: usize = 480;

/// Sensor rays ignore these geom groups: 1 is the robot's own visuals, 5 its frame sites.
const RAY_GROUPS: [u8; 6] = [1, 0, 1, 1, 1, 0];

pub struct Sim {
    pub world: World,
    pub description: RobotDescription,
    /// The arm's IK on the same description (the one IK of the stack).
    pub kinematics: kinematics::Kinematics,
    pub placement: RobotPlacement,
    model: Arc<MjModel>,
    data: MjData<Arc<MjModel>>,
    renderer: Option<Renderer>,
    camera_id: usize,
    arm_qpos: [usize; 5],
    arm_dof: [usize; 5],
    spectrometer: Spectrometer,
    /// Looked up once per model: every rendered frame needs it.
    berry_of_geom: Vec<Option<u32>>,
    /// The robot's root (a mocap body) and where the base stands now, in the start pose's frame.
    base_mocap: usize,
    base_pose: mobile_base::Pose2,
}

fn err(e: impl std::fmt::Debug) -> SimError {
    SimError::Model(format!("{e:?}"))
}

impl Sim {
    /// A new simulation of world `seed`. Rendering starts lazily (it needs an EGL context).
    pub fn new(seed: u64, params: &WorldParams) -> Result<Sim, SimError> {
        let description = RobotDescription::load_default()?;
        Self::with_robot(seed, params, description, RobotPlacement::default())
    }

    pub fn with_robot(
        seed: u64,
        params: &WorldParams,
        description: RobotDescription,
        placement: RobotPlacement,
    ) -> Result<Sim, SimError> {
        let world = World::generate(seed, params).map_err(SimError::World)?;
        let (assets, worldbody, actuators) = robot_mjcf(description.urdf(), &placement);
        let model = Arc::new(
            world
                .compile(&ModelExtras {
                    assets,
                    worldbody,
                    actuators,
                })
                .map_err(SimError::Model)?,
        );
        let camera_id = model
            .name_to_id(MjtObjBase::mjOBJ_CAMERA, COLOR_CAMERA)
            .ok_or_else(|| SimError::UnknownFrame(COLOR_CAMERA.into()))?;
        let mut arm_qpos = [0; 5];
        let mut arm_dof = [0; 5];
        for (i, name) in ARM_JOINTS.iter().enumerate() {
            let id = model
                .name_to_id(MjtObjBase::mjOBJ_JOINT, name)
                .ok_or_else(|| SimError::UnknownFrame((*name).into()))?;
            arm_qpos[i] = model.jnt_qposadr()[id] as usize;
            arm_dof[i] = model.jnt_dofadr()[id] as usize;
        }
        let berry_of_geom = (0..model.ffi().ngeom as usize)
            .map(|g| {
                model
                    .id_to_name(MjtObjBase::mjOBJ_GEOM, g)
                    .and_then(|n| n.strip_prefix("berry_"))
                    .and_then(|id| id.parse().ok())
            })
            .collect();
        let root = model
            .name_to_id(MjtObjBase::mjOBJ_BODY, "base_footprint")
            .ok_or_else(|| SimError::UnknownFrame("base_footprint".into()))?;
        let base_mocap = usize::try_from(model.body_mocapid()[root])
            .map_err(|_| SimError::Model("the robot's root body is not a mocap body".into()))?;
        let data = MjData::new(Arc::clone(&model));
        let kinematics = kinematics::Kinematics::new(description.clone())?;
        let mut sim = Sim {
            world,
            description,
            kinematics,
            placement,
            model,
            data,
            renderer: None,
            camera_id,
            arm_qpos,
            arm_dof,
            spectrometer: Spectrometer::new(SpectrometerGeometry::default()).map_err(err)?,
            berry_of_geom,
            base_mocap,
            base_pose: mobile_base::Pose2::default(),
        };
        sim.set_arm_positions(&HOME);
        Ok(sim)
    }

    pub fn model(&self) -> &MjModel {
        &self.model
    }

    /// Simulated time, seconds.
    pub fn time(&self) -> f64 {
        self.data.ffi().time
    }

    pub fn timestep(&self) -> f64 {
        self.model.opt().timestep
    }

    /// Put the arm at `q` at rest (teleport, for resets and data sets) and hold it there.
    pub fn set_arm_positions(&mut self, q: &[f64; 5]) {
        for (i, &qi) in q.iter().enumerate() {
            self.data.qpos_mut()[self.arm_qpos[i]] = qi;
            self.data.qvel_mut()[self.arm_dof[i]] = 0.0;
            self.data.ctrl_mut()[i] = qi;
        }
        self.data.forward();
    }

    /// Move the base (kinematically) to `pose`, given in the frame of its start pose
    /// (`RobotPlacement::base`, where `odom` is): x forward, y left, yaw about z.
    pub fn set_base_pose(&mut self, pose: mobile_base::Pose2) {
        let world = self.placement.base * pose.to_isometry();
        let t = world.translation.vector;
        let q = world.rotation.quaternion();
        self.data.mocap_pos_mut()[self.base_mocap] = [t.x, t.y, t.z];
        self.data.mocap_quat_mut()[self.base_mocap] = [q.w, q.i, q.j, q.k];
        self.base_pose = pose;
        self.data.forward();
    }

    /// Where the base stands, in its start pose's frame.
    pub fn base_pose(&self) -> mobile_base::Pose2 {
        self.base_pose
    }

    /// A world point in the start pose's frame (`odom` for a base without drift).
    pub fn world_to_odom(&self, point: [f64; 3]) -> [f64; 3] {
        let p = self.placement.base.inverse() * Point3::new(point[0], point[1], point[2]);
        [p.x, p.y, p.z]
    }

    /// A point of the start pose's frame in the world.
    pub fn odom_to_world(&self, point: [f64; 3]) -> [f64; 3] {
        let p = self.placement.base * Point3::new(point[0], point[1], point[2]);
        [p.x, p.y, p.z]
    }

    /// Position targets for the arm's actuators (clamped by MuJoCo to the joint limits).
    pub fn set_arm_targets(&mut self, q: &[f64; 5]) {
        self.data.ctrl_mut()[..5].copy_from_slice(q);
    }

    pub fn arm_positions(&self) -> [f64; 5] {
        std::array::from_fn(|i| self.data.qpos()[self.arm_qpos[i]])
    }

    pub fn arm_velocities(&self) -> [f64; 5] {
        std::array::from_fn(|i| self.data.qvel()[self.arm_dof[i]])
    }

    /// Advance physics by `seconds` (whole timesteps).
    pub fn step(&mut self, seconds: f64) {
        let n = (seconds / self.timestep()).round().max(1.0) as usize;
        for _ in 0..n {
            self.data.step();
        }
    }

    /// World pose of a URDF frame (each one is a site in the model).
    pub fn frame_pose(&self, frame: &str) -> Result<Isometry3<f64>, SimError> {
        let id = self
            .model
            .name_to_id(MjtObjBase::mjOBJ_SITE, frame)
            .ok_or_else(|| SimError::UnknownFrame(frame.into()))?;
        let p = self.data.site_xpos()[id];
        let m = self.data.site_xmat()[id];
        let rotation = Rotation3::from_matrix_unchecked(Matrix3::new(
            m[0], m[1], m[2], m[3], m[4], m[5], m[6], m[7], m[8],
        ));
        Ok(Isometry3::from_parts(
            Translation3::new(p[0], p[1], p[2]),
            UnitQuaternion::from_rotation_matrix(&rotation),
        ))
    }

    /// Colour, depth and segmentation from the D435 colour camera.
    pub fn render(&mut self) -> Result<Frame, SimError> {
        let renderer = renderer_for(&mut self.renderer, &self.model)?;
        let mut frame = renderer.render(&mut self.data, self.camera_id)?;
        self.project_strip(&mut frame)?;
        Ok(frame)
    }

    /// Where the renderer spent the last [`Sim::render`]'s time (None before the first).
    pub fn render_times(&self) -> Option<render::RenderTimes> {
        self.renderer.as_ref().map(Renderer::times)
    }

    /// The spectrometer's strip of light (25 mm × 3 mm at 20 cm) as the camera sees it: every
    /// visible surface point inside the projector's light wedge is lit. OpenGL's eight fixed
    /// lights cannot draw a strip (the thesis's Gazebo sim used a row of lamps); the depth
    /// image gives the lit surface exactly, shadowing aside.
    fn project_strip(&self, frame: &mut Frame) -> Result<(), SimError> {
        let geometry = SpectrometerGeometry::default();
        let camera = self.frame_pose(COLOR_OPTICAL_FRAME)?;
        let projector = self.frame_pose("projector_frame")?;
        let to_projector = projector.inverse() * camera;
        let k = intrinsics();
        let (fy, cx, cy) = (k.fy, k.cx, k.cy);
        let half_w = geometry.strip_width / 2.0 / geometry.target_distance;
        let half_h = geometry.strip_height / 2.0 / geometry.target_distance;
        let (m, t) = (
            *to_projector.rotation.to_rotation_matrix().matrix(),
            to_projector.translation.vector,
        );
        const MARGIN: f64 = 1e-9;
        let width = frame.width;
        // Projector-frame direction of pixel (u, v)'s ray = column part + row part.
        let column_rays: Vec<Vector3<f64>> = (0..width)
            .map(|u| m.column(0) * ((u as f64 - cx) / fy))
            .collect();
        for (row, (depths, rgb)) in frame
            .depth
            .chunks_exact(width)
            .zip(frame.rgb.chunks_exact_mut(width * 3))
            .enumerate()
        {
            let v = row as f64;
            let row_ray = m.column(1) * ((v - cy) / fy) + m.column(2);
            for (col, (d, c)) in depths.iter().zip(rgb.chunks_exact_mut(3)).enumerate() {
                let z = *d as f64;
                if !z.is_finite() || z <= 0.0 || z > geometry.max_range + 0.2 {
                    continue;
                }
                // Most pixels are far outside the thin wedge: the same transform as a matrix
                // on precomputed rays (rounding differently, by ~1e-16) rules them out, with a
                // margin that leaves every decision to the exact test below.
                let a = (column_rays[col] + row_ray) * z + t;
                if a.z <= 0.02 - MARGIN
                    || a.x.abs() > half_w * a.z + MARGIN
                    || a.y.abs() > half_h * a.z + MARGIN
                {
                    continue;
                }
                let u = col as f64;
                let p = to_projector * Point3::new((u - cx) * z / fy, (v - cy) * z / fy, z);
                if p.z > 0.02 && p.x.abs() <= half_w * p.z && p.y.abs() <= half_h * p.z {
                    for c in c {
                        // A bright, slightly warm halogen-white lamp over the surface's colour.
                        *c = (*c as f64 * 0.45 + 150.0).min(255.0) as u8;
                    }
                }
            }
        }
        Ok(())
    }

    /// Which berry each model geom belongs to (`None` for everything else), indexed by geom id
    /// as the segmentation gives it.
    pub fn berry_of_geom(&self) -> &[Option<u32>] {
        &self.berry_of_geom
    }

    /// The spectrometer's reading at the arm's current pose: LRF rays cast into the scene from
    /// the projector frame (the robot's own geometry is ignored, as the real sensor sees past it).
    pub fn spectrometer_reading(&mut self) -> Result<Reading, SimError> {
        let pose = self.frame_pose("projector_frame")?;
        let caster = SceneRays::new(&mut self.data);
        Ok(self.spectrometer.read(&caster, &pose))
    }

    /// The berry LRF_B's beam hits in `reading` (whose sugar content a reading measures),
    /// None when the beam misses every berry.
    pub fn berry_under_beam(&self, reading: &Reading) -> Option<&world::Berry> {
        if !reading.lrf_b_hit {
            return None;
        }
        let pose = self.frame_pose("projector_frame").ok()?;
        let beam = SpectrometerGeometry::default().beams_in(&pose).lrf_b;
        let hit = beam.point_at(reading.lrf_b_range);
        self.world
            .berries
            .iter()
            .map(|b| {
                let c = b.widest_centre();
                (b, (hit - Point3::new(c[0], c[1], c[2])).norm())
            })
            .filter(|(b, d)| *d < b.length.max(b.diameter))
            .min_by(|a, b| a.1.total_cmp(&b.1))
            .map(|(b, _)| b)
    }

    /// Joint positions that face `point` (world) from `rho` metres along the horizontal line
    /// from the waist axis, with the strip of light's axis (not the camera, which sits above
    /// it) level with the point: the thesis's approach pose when `rho` = 0.28 m.
    pub fn facing(&self, point: [f64; 3], rho: f64) -> Option<[f64; 5]> {
        // The stack's one definition of the approach pose (the servo node uses it too).
        let base = self.frame_pose("base_link").ok()?;
        let p = base.inverse() * Point3::new(point[0], point[1], point[2]);
        self.kinematics.facing(&p.coords, rho, None).ok()
    }

    /// Ray distance into the scene (robot excluded), for tools and tests.
    pub fn cast_ray(
        &mut self,
        origin: Point3<f64>,
        direction: Vector3<f64>,
        max_range: f64,
    ) -> Option<f64> {
        SceneRays::new(&mut self.data).cast(&origin, &direction, max_range)
    }
}

/// The colour camera's intrinsics (and the aligned depth's), as camera_info publishes them.
pub fn intrinsics() -> camera::Intrinsics {
    camera::Intrinsics::from_fovy(WIDTH as u32, HEIGHT as u32, robot::COLOR_FOVY_DEG)
}

pub use robot_description::HOME;

/// MuJoCo's `mj_ray` as the spectrometer's ray caster. mujoco-rs takes the data mutably for a
/// ray, the caster trait shares it: a RefCell bridges the two.
struct SceneRays<'a> {
    data: std::cell::RefCell<&'a mut MjData<Arc<MjModel>>>,
}

impl<'a> SceneRays<'a> {
    fn new(data: &'a mut MjData<Arc<MjModel>>) -> Self {
        SceneRays {
            data: std::cell::RefCell::new(data),
        }
    }
}

impl RayCaster for SceneRays<'_> {
    fn cast(&self, origin: &Point3<f64>, direction: &Vector3<f64>, max_range: f64) -> Option<f64> {
        let (geom, distance) = self.data.borrow_mut().ray(
            &[origin.x, origin.y, origin.z],
            &[direction.x, direction.y, direction.z],
            Some(&RAY_GROUPS),
            true,
            None,
            None,
        );
        (geom.is_some() && distance >= 0.0 && distance <= max_range).then_some(distance)
    }
}

/// The sim's renderer, made on first use (a borrow of the slot alone, so the sim's data can
/// be borrowed beside it).
fn renderer_for<'a>(
    slot: &'a mut Option<Renderer>,
    model: &MjModel,
) -> Result<&'a mut Renderer, SimError> {
    if slot.is_none() {
        *slot = Some(Renderer::new(model, WIDTH, HEIGHT)?);
    }
    Ok(slot.as_mut().expect("just made"))
}

/// Convenience for examples: a default world `seed` with the robot at home.
pub fn default_sim(seed: u64) -> Result<Sim, SimError> {
    Sim::new(seed, &WorldParams::default())
}

pub use robot::COLOR_OPTICAL_FRAME;
pub type Point = Point3<f64>;

#[cfg(test)]
mod tests {
    use super::*;

    /// The strip of light as first written: every pixel through the exact transform.
    fn project_strip_naive(sim: &Sim, frame: &mut Frame) {
        let geometry = SpectrometerGeometry::default();
        let camera = sim.frame_pose(COLOR_OPTICAL_FRAME).unwrap();
        let projector = sim.frame_pose("projector_frame").unwrap();
        let to_projector = projector.inverse() * camera;
        let k = intrinsics();
        let (fy, cx, cy) = (k.fy, k.cx, k.cy);
        let half_w = geometry.strip_width / 2.0 / geometry.target_distance;
        let half_h = geometry.strip_height / 2.0 / geometry.target_distance;
        for (i, d) in frame.depth.iter().enumerate() {
            let z = *d as f64;
            if !z.is_finite() || z <= 0.0 || z > geometry.max_range + 0.2 {
                continue;
            }
            let (u, v) = ((i % frame.width) as f64, (i / frame.width) as f64);
            let p = to_projector * Point3::new((u - cx) * z / fy, (v - cy) * z / fy, z);
            if p.z > 0.02 && p.x.abs() <= half_w * p.z && p.y.abs() <= half_h * p.z {
                for c in &mut frame.rgb[i * 3..i * 3 + 3] {
                    *c = (*c as f64 * 0.45 + 150.0).min(255.0) as u8;
                }
            }
        }
    }

    /// Arm poses facing the first `n` reachable berries of the world, berry `i` from `rho(i)`
    /// metres: (berry index, distance, joint positions).
    fn berry_poses(sim: &Sim, n: usize, rho: impl Fn(usize) -> f64) -> Vec<(usize, f64, [f64; 5])> {
        sim.world
            .berries
            .iter()
            .enumerate()
            .filter_map(|(i, b)| {
                let rho = rho(i);
                sim.facing(b.widest_centre(), rho).map(|q| (i, rho, q))
            })
            .take(n)
            .collect()
    }

    fn set_culling(sim: &mut Sim, on: bool) {
        renderer_for(&mut sim.renderer, &sim.model)
            .unwrap()
            .set_culling(on);
    }

    #[test]
    fn the_fast_strip_of_light_lights_exactly_the_pixels_the_exact_transform_does() {
        let mut sim = Sim::new(4, &WorldParams::default()).unwrap();
        let poses = berry_poses(&sim, 3, |i| [0.2, 0.28, 0.35][i % 3]);
        assert_eq!(poses.len(), 3, "reachable berries");
        for (i, rho, q) in poses {
            sim.set_arm_positions(&q);
            let renderer = renderer_for(&mut sim.renderer, &sim.model).unwrap();
            let plain = renderer.render(&mut sim.data, sim.camera_id).unwrap();
            let (mut fast, mut naive) = (plain.clone(), plain.clone());
            sim.project_strip(&mut fast).unwrap();
            project_strip_naive(&sim, &mut naive);
            assert!(fast.rgb == naive.rgb, "berry {i} from {rho} m");
            let lit = plain
                .rgb
                .iter()
                .zip(&fast.rgb)
                .filter(|(a, b)| a != b)
                .count();
            assert!(
                lit > 100,
                "berry {i} from {rho} m: the strip lit only {lit} bytes"
            );
        }
    }

    /// Culling must not change the robot's own frames (the render tests check free cameras).
    #[test]
    fn culling_leaves_the_robots_own_camera_frames_unchanged() {
        // The start pose of three worlds (the node's first frames).
        for seed in 1..=3 {
            let mut sim = Sim::new(seed, &WorldParams::default()).unwrap();
            let culled = sim.render().unwrap();
            set_culling(&mut sim, false);
            assert!(
                culled == sim.render().unwrap(),
                "world {seed}, start pose: frames differ"
            );
        }
        let mut sim = Sim::new(4, &WorldParams::default()).unwrap();
        // Near (the inspection approach) and far (the overview).
        let poses = berry_poses(&sim, 4, |i| if i % 2 == 0 { 0.28 } else { 0.45 });
        assert_eq!(poses.len(), 4, "reachable poses");
        for (i, rho, q) in poses {
            sim.set_arm_positions(&q);
            set_culling(&mut sim, true);
            let culled = sim.render().unwrap();
            set_culling(&mut sim, false);
            let all = sim.render().unwrap();
            assert!(culled == all, "berry {i} from {rho} m: frames differ");
        }
    }
}
