//! Inverse kinematics of the RV-2AJ for the inspection stack, on `k` chains built from
//! `urdf/strawberry_robot.urdf` (through `robot_description`). Pure library: no DDS, no clock.
//! The simulator (camera placements, grid scans) and the servo node use this one IK.
//!
//! # What five joints can hold
//!
//! j1 (waist yaw), j2–j4 (three parallel pitch axes) and j5 (roll about the flange axis). The
//! spectrometer's inspection axis *is* the flange axis, so:
//!
//! - **Inspection goal** ([`Kinematics::inspection_ik`]): the spectrometer front's position (3)
//!   and the inspection axis direction (2) are held; the **roll about the axis is free** and is
//!   set so that the strip of light is level and the camera above it (image upright). Because
//!   j5 cannot move the axis, the axis must lie in the vertical plane through the waist axis:
//!   a view direction outside it is refused ([`Error::OutsideArmPlane`]).
//!   [`Approach::Horizontal`] is the thesis's approach: level, from the aisle, along the line
//!   from the waist axis through the berry.
//! - **Camera goal** ([`Kinematics::camera_ik`]): the colour camera's optical centre (3) and
//!   viewing direction (2) are held; the camera sits 55 mm off the flange axis, so all five
//!   joints are needed and the roll about the view axis is whatever they leave (free).
//! - **Image-plane displacement** ([`Kinematics::displace_camera`]): the camera moves by
//!   (x right, z up) in its own image plane, keeping its viewing direction (GBS / NGVS steps).
//!
//! Joint limits are respected; a goal that cannot be met is an [`Error`] that says why (out of
//! reach, a joint limit, outside the arm's plane, no convergence), never a silently clamped
//! pose.
//!
//! ```no_run
//! use kinematics::{Approach, InspectionGoal, Kinematics};
//! use nalgebra::Vector3;
//!
//! let kin = Kinematics::load_default()?;
//! let goal = InspectionGoal::new(Vector3::new(1.27, 0.05, 0.95), Approach::Horizontal);
//! let q = kin.inspection_ik(&goal, None)?;
//! let offset = kin.inspection_offset(&q, &goal.point);
//! assert!(offset.distance_error.abs() < 1e-3);
//! # Ok::<(), kinematics::Error>(())
//! ```

use std::sync::Mutex;

use nalgebra::{
    Isometry3, Matrix3, Rotation3, SMatrix, SVector, Translation3, UnitQuaternion, Vector3,
};
use robot_description::{ARM_JOINTS, ArmJoints, RobotDescription, frames, isometry_from_k};

pub use robot_description::sensor_geometry::{INSPECTION_DISTANCE, RHO};

/// Everything that can go wrong: loading, and every reason a goal is unreachable.
#[derive(Debug, Clone, thiserror::Error)]
pub enum Error {
    /// The robot description could not be loaded or lacks a frame this crate needs.
    #[error("robot description: {0}")]
    Description(#[source] std::sync::Arc<robot_description::Error>),
    /// The URDF's geometry breaks an assumption the goals rely on (said which).
    #[error("arm geometry: {0}")]
    Geometry(String),
    /// Not a goal at all: non-finite numbers, a zero direction, a negative distance.
    #[error("invalid goal: {0}")]
    InvalidGoal(String),
    /// The wrist would have to be nearer or further from the shoulder than the links allow.
    #[error(
        "out of reach: the wrist would be {distance:.3} m from the shoulder; the arm reaches {min:.3} to {max:.3} m"
    )]
    OutOfReach { distance: f64, min: f64, max: f64 },
    /// The inspection axis asked for passes beside the waist axis: five joints with one roll
    /// about the axis itself cannot hold a view outside the vertical plane through the waist.
    #[error(
        "the inspection axis would pass {offset:.3} m beside the waist axis; a 5-DoF arm only holds views in the vertical plane through it"
    )]
    OutsideArmPlane { offset: f64 },
    /// The pose exists for the links but needs a joint beyond its limit.
    #[error(
        "joint limit: the goal needs {joint} at {value:.3} rad, outside [{lower:.3}, {upper:.3}]"
    )]
    JointLimit {
        joint: String,
        value: f64,
        lower: f64,
        upper: f64,
    },
    /// The solver found no pose within tolerance (best residuals given).
    #[error(
        "no convergence: best pose {position_error:.4} m and {angle_error_deg:.2} deg from the goal"
    )]
    NoConvergence {
        position_error: f64,
        angle_error_deg: f64,
    },
}

impl Error {
    /// Short machine-readable reason (`out_of_reach`, `joint_limit`, ...), for results and logs.
    pub fn reason(&self) -> &'static str {
        match self {
            Error::Description(_) => "description",
            Error::Geometry(_) => "geometry",
            Error::InvalidGoal(_) => "invalid_goal",
            Error::OutOfReach { .. } => "out_of_reach",
            Error::OutsideArmPlane { .. } => "outside_arm_plane",
            Error::JointLimit { .. } => "joint_limit",
            Error::NoConvergence { .. } => "no_convergence",
        }
    }
}

pub type Result<T> = std::result::Result<T, Error>;

/// The frames goals are set for.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Tip {
    /// `camera_color_optical_frame` (z = view, x right, y down).
    Camera,
    /// `spectrometer_optical_frame`: the front face on the inspection axis (z along it).
    SpectrometerFront,
    /// `tool0`, the flange.
    Tool0,
}

impl Tip {
    pub fn frame(self) -> &'static str {
        match self {
            Tip::Camera => frames::CAMERA_COLOR_OPTICAL_FRAME,
            Tip::SpectrometerFront => frames::SPECTROMETER_OPTICAL_FRAME,
            Tip::Tool0 => frames::TOOL0,
        }
    }
}

/// Where the spectrometer comes from.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Approach {
    /// Level, along the horizontal line from the waist axis through the point (the thesis's
    /// "camera facing the berry's front from the aisle").
    Horizontal,
    /// Along this direction (base_link, sensor towards berry); it must lie in the vertical
    /// plane through the waist axis and the point.
    Along(Vector3<f64>),
}

/// The inspection goal: the inspection axis through `point`, the spectrometer front
/// `distance` before it (default d* = 0.20 m, camera then at ρ = 0.28 m).
#[derive(Debug, Clone, PartialEq)]
pub struct InspectionGoal {
    /// Widest-region point, base_link, metres.
    pub point: Vector3<f64>,
    pub approach: Approach,
    /// Spectrometer front to point along the axis, metres.
    pub distance: f64,
}

impl InspectionGoal {
    pub fn new(point: Vector3<f64>, approach: Approach) -> Self {
        InspectionGoal {
            point,
            approach,
            distance: INSPECTION_DISTANCE,
        }
    }

    pub fn with_distance(mut self, distance: f64) -> Self {
        self.distance = distance;
        self
    }
}

/// Where a point lies relative to the spectrometer at some pose (PBVS distance error, Table 6.6).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct InspectionOffset {
    /// Along the inspection axis from the front face, metres.
    pub distance: f64,
    /// `distance` − d*.
    pub distance_error: f64,
    /// Perpendicular distance from the axis, metres.
    pub lateral: f64,
}

/// Solver settings. Defaults: converged at 0.1 mm and 0.01°, accepted at 1 mm and 0.1°.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SolverConfig {
    pub max_iterations: usize,
    pub position_tolerance: f64,
    pub angle_tolerance: f64,
    /// Metres of position error one radian of view error counts as.
    pub angle_weight: f64,
    pub damping: f64,
    /// Largest joint change per iteration, rad.
    pub max_step: f64,
}

impl Default for SolverConfig {
    fn default() -> Self {
        SolverConfig {
            max_iterations: 200,
            position_tolerance: 1e-3,
            angle_tolerance: 0.1f64.to_radians(),
            // 1° of view weighs as 1 cm of position.
            angle_weight: 0.01 / 1f64.to_radians(),
            damping: 1e-4,
            max_step: 0.3,
        }
    }
}

/// Link lengths and axes taken from the URDF, for reach checks and the arm's plane.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ArmGeometry {
    /// Waist (j1) axis in base_link: a vertical line through this (x, y).
    pub waist_xy: [f64; 2],
    /// The shoulder (j2 axis) point in base_link (on the waist axis).
    pub shoulder: Vector3<f64>,
    /// Shoulder → elbow and elbow → wrist-pitch distances.
    pub upper_arm: f64,
    pub forearm: f64,
}

impl ArmGeometry {
    pub fn reach(&self) -> (f64, f64) {
        (
            (self.upper_arm - self.forearm).abs(),
            self.upper_arm + self.forearm,
        )
    }
}

struct TipChain {
    chain: Mutex<k::SerialChain<f64>>,
    /// The wrist-pitch point (j4 axis) in the tip frame: fixed, whatever j5.
    wrist_in_tip: Vector3<f64>,
}

/// The arm's kinematics: forward kinematics of the goal frames and their inverse.
pub struct Kinematics {
    description: RobotDescription,
    camera: TipChain,
    front: TipChain,
    tool0: TipChain,
    lower: ArmJoints,
    upper: ArmJoints,
    geometry: ArmGeometry,
    /// The strip projector's axis below the camera's optical centre (optical y), metres.
    projector_below_camera: f64,
    config: SolverConfig,
}

impl std::fmt::Debug for Kinematics {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Kinematics")
            .field("geometry", &self.geometry)
            .field("lower", &self.lower)
            .field("upper", &self.upper)
            .field("config", &self.config)
            .finish_non_exhaustive()
    }
}

impl Clone for Kinematics {
    fn clone(&self) -> Self {
        Kinematics::new(self.description.clone())
            .expect("the same description was accepted before")
            .with_config(self.config)
    }
}

fn desc(e: robot_description::Error) -> Error {
    Error::Description(std::sync::Arc::new(e))
}

/// Errors compare by what they hold (the description's error, which has no equality of its
/// own, by what it says).
impl PartialEq for Error {
    fn eq(&self, other: &Self) -> bool {
        format!("{self:?}") == format!("{other:?}")
    }
}

fn wrap_into(value: f64, lower: f64, upper: f64) -> Option<f64> {
    use std::f64::consts::TAU;
    (-2..=2)
        .map(|k| value + k as f64 * TAU)
        .filter(|v| (lower..=upper).contains(v))
        .min_by(|a, b| (a - value).abs().total_cmp(&(b - value).abs()))
}

/// Optical-frame rotation (x right, y down, z = `view`) with x level, for `view` not vertical.
fn level_optical(view: &Vector3<f64>) -> Option<Rotation3<f64>> {
    let z = view.try_normalize(1e-9)?;
    let x = z.cross(&Vector3::z()).try_normalize(1e-6)?;
    let y = z.cross(&x);
    Some(Rotation3::from_matrix_unchecked(Matrix3::from_columns(&[
        x, y, z,
    ])))
}

/// The camera's optical frame at `position`, looking along `view`, image upright.
pub fn looking_along(position: Vector3<f64>, view: Vector3<f64>) -> Option<Isometry3<f64>> {
    Some(Isometry3::from_parts(
        Translation3::from(position),
        UnitQuaternion::from_rotation_matrix(&level_optical(&view)?),
    ))
}

impl Kinematics {
    /// Kinematics of `urdf/strawberry_robot.urdf`.
    pub fn load_default() -> Result<Self> {
        Self::new(RobotDescription::load_default().map_err(desc)?)
    }

    pub fn new(description: RobotDescription) -> Result<Self> {
        let tip = |tip: Tip| -> Result<TipChain> {
            let chain = description.arm_chain(tip.frame()).map_err(desc)?;
            let wrist_link = &description.arm_joints()[3].child_link;
            let wrist_in_tip = description
                .transform(&[0.0; 5], tip.frame(), wrist_link)
                .map_err(desc)?
                .translation
                .vector;
            Ok(TipChain {
                chain: Mutex::new(chain),
                wrist_in_tip,
            })
        };
        let joints = description.arm_joints();
        let q0 = [0.0; 5];
        let at = |link: &str| -> Result<Vector3<f64>> {
            Ok(description
                .forward(&q0, link)
                .map_err(desc)?
                .translation
                .vector)
        };
        let waist = description
            .forward(&q0, &joints[0].child_link)
            .map_err(desc)?;
        let waist_axis = waist.rotation * Vector3::from(joints[0].axis);
        if waist_axis.cross(&Vector3::z()).norm() > 1e-6 {
            return Err(Error::Geometry(format!(
                "the waist axis {waist_axis:?} is not vertical in base_link"
            )));
        }
        let shoulder = at(&joints[1].child_link)?;
        let elbow = at(&joints[2].child_link)?;
        let wrist = at(&joints[3].child_link)?;
        let geometry = ArmGeometry {
            waist_xy: [waist.translation.x, waist.translation.y],
            shoulder,
            upper_arm: (elbow - shoulder).norm(),
            forearm: (wrist - elbow).norm(),
        };
        let (lower, upper) = description.arm_limits();
        let front = tip(Tip::SpectrometerFront)?;
        // The roll-free inspection goal needs the front face on the roll (j5) axis, which
        // passes the wrist-pitch point.
        if front.wrist_in_tip.xy().norm() > 1e-6 {
            return Err(Error::Geometry(
                "the spectrometer front is not on the wrist roll axis".into(),
            ));
        }
        let projector_below_camera = description.projector_below_camera().map_err(desc)?;
        Ok(Kinematics {
            projector_below_camera,
            camera: tip(Tip::Camera)?,
            front,
            tool0: tip(Tip::Tool0)?,
            description,
            lower,
            upper,
            geometry,
            config: SolverConfig::default(),
        })
    }

    pub fn with_config(mut self, config: SolverConfig) -> Self {
        self.config = config;
        self
    }

    pub fn config(&self) -> &SolverConfig {
        &self.config
    }

    pub fn description(&self) -> &RobotDescription {
        &self.description
    }

    pub fn geometry(&self) -> &ArmGeometry {
        &self.geometry
    }

    /// How far the strip projector's axis lies below the camera's optical centre (optical y,
    /// metres): where the servoing view is centred.
    pub fn projector_below_camera(&self) -> f64 {
        self.projector_below_camera
    }

    /// Lower and upper joint limits (rad), [`ARM_JOINTS`] order.
    pub fn limits(&self) -> (ArmJoints, ArmJoints) {
        (self.lower, self.upper)
    }

    fn tip_chain(&self, tip: Tip) -> &TipChain {
        match tip {
            Tip::Camera => &self.camera,
            Tip::SpectrometerFront => &self.front,
            Tip::Tool0 => &self.tool0,
        }
    }

    /// Pose of `tip` in base_link at `q` (the k chain; limits not checked).
    pub fn forward(&self, q: &ArmJoints, tip: Tip) -> Isometry3<f64> {
        let chain = self.tip_chain(tip).chain.lock().expect("k chain lock");
        chain.set_joint_positions_unchecked(q);
        isometry_from_k(&chain.end_transform())
    }

    /// The colour camera's optical frame in base_link at `q`.
    pub fn camera_pose(&self, q: &ArmJoints) -> Isometry3<f64> {
        self.forward(q, Tip::Camera)
    }

    /// Pose and 6×5 Jacobian (linear rows, then angular) of `tip` at `q`.
    fn pose_and_jacobian(&self, q: &ArmJoints, tip: Tip) -> (Isometry3<f64>, SMatrix<f64, 6, 5>) {
        let chain = self.tip_chain(tip).chain.lock().expect("k chain lock");
        chain.set_joint_positions_unchecked(q);
        let pose = isometry_from_k(&chain.end_transform());
        let j = k::jacobian(&chain);
        let jacobian = SMatrix::<f64, 6, 5>::from_fn(|r, c| j[(r, c)]);
        (pose, jacobian)
    }

    /// The horizontal direction from the waist axis towards `point` (base_link): the one
    /// level view a 5-DoF arm can hold with its inspection axis through the point.
    pub fn horizontal_approach(&self, point: &Vector3<f64>) -> Result<Vector3<f64>> {
        let [wx, wy] = self.geometry.waist_xy;
        Vector3::new(point.x - wx, point.y - wy, 0.0)
            .try_normalize(1e-6)
            .ok_or_else(|| {
                Error::InvalidGoal(format!(
                    "point {:?} is on the waist axis: no horizontal approach",
                    point.as_slice()
                ))
            })
    }

    /// Where `point` lies relative to the spectrometer's inspection axis at `q`.
    pub fn inspection_offset(&self, q: &ArmJoints, point: &Vector3<f64>) -> InspectionOffset {
        let front = self.forward(q, Tip::SpectrometerFront);
        let local = front.inverse_transform_point(&(*point).into());
        InspectionOffset {
            distance: local.z,
            distance_error: local.z - INSPECTION_DISTANCE,
            lateral: local.xy().coords.norm(),
        }
    }

    /// Joints that put the inspection axis through `goal.point` with the spectrometer front
    /// `goal.distance` before it, the strip of light level and the camera above the axis.
    /// `seed` (e.g. the current joints) is tried first.
    pub fn inspection_ik(
        &self,
        goal: &InspectionGoal,
        seed: Option<&ArmJoints>,
    ) -> Result<ArmJoints> {
        let p = goal.point;
        if !p.iter().all(|v| v.is_finite()) || !goal.distance.is_finite() || goal.distance < 0.0 {
            return Err(Error::InvalidGoal(format!(
                "point {:?} at distance {}",
                p.as_slice(),
                goal.distance
            )));
        }
        let view = match goal.approach {
            Approach::Horizontal => self.horizontal_approach(&p)?,
            Approach::Along(v) => v
                .try_normalize(1e-9)
                .filter(|v| v.iter().all(|c| c.is_finite()))
                .ok_or_else(|| Error::InvalidGoal(format!("approach {:?}", v.as_slice())))?,
        };
        // The axis must lie in a vertical plane through the waist axis.
        let [wx, wy] = self.geometry.waist_xy;
        let horizontal = Vector3::new(view.x, view.y, 0.0);
        if horizontal.norm() > 1e-6 {
            let h = horizontal.normalize();
            let offset = ((p.x - wx) * h.y - (p.y - wy) * h.x).abs();
            if offset > self.config.position_tolerance {
                return Err(Error::OutsideArmPlane { offset });
            }
        }
        let front = p - view * goal.distance;
        let q = self.solve(Tip::SpectrometerFront, &front, &view, seed)?;
        self.level_roll(q, &view)
    }

    /// Turn j5 (which does not move the inspection axis) so that the spectrometer's optical
    /// x is level and its y points down: strip of light horizontal, camera above.
    fn level_roll(&self, mut q: ArmJoints, view: &Vector3<f64>) -> Result<ArmJoints> {
        let Some(level) = level_optical(view) else {
            return Ok(q); // looking straight up or down: no level to keep
        };
        let pose = self.forward(&q, Tip::SpectrometerFront);
        let x = pose.rotation * Vector3::x();
        let z = pose.rotation * Vector3::z();
        let want = level * Vector3::x();
        let angle = x.cross(&want).dot(&z).atan2(x.dot(&want));
        // j5's axis is the flange (inspection) axis; its sign in base_link decides the turn.
        let j5_axis = self.forward(&q, Tip::Tool0).rotation * Vector3::z();
        let turn = if j5_axis.dot(&z) >= 0.0 {
            angle
        } else {
            -angle
        };
        let wanted = q[4] + turn;
        q[4] =
            wrap_into(wanted, self.lower[4], self.upper[4]).ok_or_else(|| Error::JointLimit {
                joint: ARM_JOINTS[4].into(),
                value: wanted,
                lower: self.lower[4],
                upper: self.upper[4],
            })?;
        Ok(q)
    }

    /// The thesis's approach pose (§4.6.1, the servoing crate's `Robot::approach`): the camera
    /// `rho` metres from `target` (base_link) along the horizontal line from the waist axis,
    /// level, with the strip of light's axis (not the camera, which sits above it) through
    /// the target's height. At ρ = 0.28 m the spectrometer front is then 20 cm from the berry.
    pub fn facing(
        &self,
        target: &Vector3<f64>,
        rho: f64,
        seed: Option<&ArmJoints>,
    ) -> Result<ArmJoints> {
        let (camera, view) = self.facing_camera(target, rho)?;
        self.camera_ik(&camera, &view, seed)
    }

    /// Where [`Self::facing`] puts the camera and which way it looks (base_link).
    fn facing_camera(
        &self,
        target: &Vector3<f64>,
        rho: f64,
    ) -> Result<(Vector3<f64>, Vector3<f64>)> {
        if !target.iter().all(|v| v.is_finite()) || !rho.is_finite() || rho < 0.0 {
            return Err(Error::InvalidGoal(format!(
                "facing {:?} from {rho} m",
                target.as_slice()
            )));
        }
        let view = self.horizontal_approach(target)?;
        let camera = target + Vector3::z() * self.projector_below_camera - view * rho;
        Ok((camera, view))
    }

    /// Joints that put the colour camera's optical centre at `position` looking along `view`
    /// (both base_link). The roll about the view axis is left to the solver.
    pub fn camera_ik(
        &self,
        position: &Vector3<f64>,
        view: &Vector3<f64>,
        seed: Option<&ArmJoints>,
    ) -> Result<ArmJoints> {
        self.solve(Tip::Camera, position, view, seed)
    }

    /// From `q`, move the camera by `right` (image x) and `up` (−image y) metres in its image
    /// plane, keeping its viewing direction: the GBS / NGVS displacement.
    pub fn displace_camera(&self, q: &ArmJoints, right: f64, up: f64) -> Result<ArmJoints> {
        self.displace_camera_3d(q, right, up, 0.0)
    }

    /// [`Self::displace_camera`] and `forward` metres along the view axis (3D NGVS's
    /// distance step; + = toward what the camera looks at).
    pub fn displace_camera_3d(
        &self,
        q: &ArmJoints,
        right: f64,
        up: f64,
        forward: f64,
    ) -> Result<ArmJoints> {
        if !right.is_finite() || !up.is_finite() || !forward.is_finite() {
            return Err(Error::InvalidGoal(format!(
                "displacement ({right}, {up}, {forward})"
            )));
        }
        let pose = self.camera_pose(q);
        let position = pose.translation.vector + pose.rotation * Vector3::new(right, -up, forward);
        let view = pose.rotation * Vector3::z();
        self.camera_ik(&position, &view, Some(q))
    }

    /// Joints that put `tip` at `position` with its z axis along `view` (5 constraints).
    pub fn solve(
        &self,
        tip: Tip,
        position: &Vector3<f64>,
        view: &Vector3<f64>,
        seed: Option<&ArmJoints>,
    ) -> Result<ArmJoints> {
        let (view, seeds) = self.checked_goal(tip, position, view, seed)?;
        let best = match self.descend_within_limits(tip, position, &view, &seeds, false) {
            Ok(q) => return Ok(q),
            Err(best) => best,
        };
        // Within limits nothing fits: does the pose exist for the links alone?
        for s in &seeds {
            let (q, pe, ae) = self.descend(tip, position, &view, *s, false, false);
            if pe <= self.config.position_tolerance && ae <= self.config.angle_tolerance {
                for i in 0..5 {
                    if wrap_into(q[i], self.lower[i], self.upper[i]).is_none() {
                        return Err(Error::JointLimit {
                            joint: ARM_JOINTS[i].into(),
                            value: q[i],
                            lower: self.lower[i],
                            upper: self.upper[i],
                        });
                    }
                }
                // Every joint fits after a full turn: accept the wrapped pose if it holds.
                let mut wrapped = q;
                for i in 0..5 {
                    wrapped[i] = wrap_into(q[i], self.lower[i], self.upper[i]).unwrap_or(q[i]);
                }
                let (pe, ae) = self.residual_norms(tip, &wrapped, position, &view);
                if pe <= self.config.position_tolerance && ae <= self.config.angle_tolerance {
                    return Ok(wrapped);
                }
            }
        }
        Err(Error::NoConvergence {
            position_error: best.0,
            angle_error_deg: best.1.to_degrees(),
        })
    }

    /// The unit view of a goal the links can reach, and the seeds to descend from.
    fn checked_goal(
        &self,
        tip: Tip,
        position: &Vector3<f64>,
        view: &Vector3<f64>,
        seed: Option<&ArmJoints>,
    ) -> Result<(Vector3<f64>, Vec<ArmJoints>)> {
        if !position.iter().chain(view.iter()).all(|v| v.is_finite()) {
            return Err(Error::InvalidGoal(format!(
                "position {:?}, view {:?}",
                position.as_slice(),
                view.as_slice()
            )));
        }
        let view = view
            .try_normalize(1e-9)
            .ok_or_else(|| Error::InvalidGoal("zero view direction".into()))?;
        self.check_reach(tip, position, &view)?;
        let seeds = self.seeds(position, &view, seed);
        Ok((view, seeds))
    }

    /// The first of `seeds` whose descent within the joint limits fits the pose, or the
    /// smallest (position, angle) error reached.
    fn descend_within_limits(
        &self,
        tip: Tip,
        position: &Vector3<f64>,
        view: &Vector3<f64>,
        seeds: &[ArmJoints],
        give_up_when_stalled: bool,
    ) -> std::result::Result<ArmJoints, (f64, f64)> {
        let mut best = (f64::INFINITY, f64::INFINITY);
        for s in seeds {
            let (q, pe, ae) = self.descend(tip, position, view, *s, true, give_up_when_stalled);
            if pe <= self.config.position_tolerance && ae <= self.config.angle_tolerance {
                return Ok(q);
            }
            if pe + ae * self.config.angle_weight < best.0 + best.1 * self.config.angle_weight {
                best = (pe, ae);
            }
        }
        Err(best)
    }

    /// Whether the arm faces `target` from `rho` ([`Self::facing`]'s joints, or None), without
    /// working out why not: reach maps ask this thousands of times, and telling a joint limit
    /// from no convergence costs a second descent from every seed.
    pub fn try_facing(
        &self,
        target: &Vector3<f64>,
        rho: f64,
        seed: Option<&ArmJoints>,
    ) -> Option<ArmJoints> {
        let (camera, view) = self.facing_camera(target, rho).ok()?;
        let (view, seeds) = self.checked_goal(Tip::Camera, &camera, &view, seed).ok()?;
        // `facing` also accepts, rarely, a pose that only an unbounded descent wrapped by a
        // full turn of a joint finds: this answer is the conservative one.
        self.descend_within_limits(Tip::Camera, &camera, &view, &seeds, true)
            .ok()
    }

    /// Refuse at once what the links cannot reach: the wrist-pitch point lies on a circle
    /// (radius = its distance off the tip's z axis) about the tip's axis; the shoulder-to-wrist
    /// distance must fall within |upper − fore| … upper + fore somewhere on that circle.
    fn check_reach(&self, tip: Tip, position: &Vector3<f64>, view: &Vector3<f64>) -> Result<()> {
        let w = self.tip_chain(tip).wrist_in_tip;
        let centre = position + view * w.z;
        let radius = w.xy().norm();
        let a = view.cross(&Vector3::x());
        let a = if a.norm() < 1e-3 {
            view.cross(&Vector3::y())
        } else {
            a
        }
        .normalize();
        let b = view.cross(&a);
        let (min, max) = self.geometry.reach();
        let slack = 1e-6;
        let mut nearest = f64::INFINITY;
        let mut nearest_distance = 0.0;
        for i in 0..72 {
            let t = i as f64 * std::f64::consts::TAU / 72.0;
            let wrist = centre + (a * t.cos() + b * t.sin()) * radius;
            let d = (wrist - self.geometry.shoulder).norm();
            let outside = if d > max {
                d - max
            } else if d < min {
                min - d
            } else {
                return Ok(());
            };
            if outside < nearest {
                nearest = outside;
                nearest_distance = d;
            }
            if radius == 0.0 {
                break;
            }
        }
        // The circle is sampled every 5°: a chord passes at most r·(1 − cos 2.5°) closer.
        if nearest <= radius * (1.0 - 2.5f64.to_radians().cos()) + slack {
            return Ok(());
        }
        Err(Error::OutOfReach {
            distance: nearest_distance,
            min,
            max,
        })
    }

    fn seeds(
        &self,
        position: &Vector3<f64>,
        view: &Vector3<f64>,
        seed: Option<&ArmJoints>,
    ) -> Vec<ArmJoints> {
        let [wx, wy] = self.geometry.waist_xy;
        // The arm's plane holds the view: its yaw, or that of the goal seen from the waist
        // (the same unless the arm leans back), are where the waist should go.
        let mut yaws = vec![(position.y - wy).atan2(position.x - wx)];
        if view.xy().norm() > 1e-3 {
            yaws.push(view.y.atan2(view.x));
        }
        let mut seeds: Vec<ArmJoints> = seed.into_iter().copied().collect();
        let half_pi = std::f64::consts::FRAC_PI_2;
        for yaw in yaws {
            for s in [
                [0.0, 0.0, half_pi, 0.0, 0.0],
                [0.0, 0.5, 1.2, 0.0, 0.0],
                [0.0, -0.3, 1.8, -0.5, 0.0],
                [0.0, 0.8, 0.6, 0.3, 0.0],
                [0.0, 1.2, 0.2, 0.3, 0.0],
                [0.0, -0.6, 2.0, 0.2, 0.0],
                [0.0, 0.3, 0.3, 1.0, 0.0],
                [0.0, -0.5, 0.5, 1.4, 0.0],
            ] {
                let mut s = s;
                s[0] = yaw.clamp(self.lower[0], self.upper[0]);
                seeds.push(s);
            }
        }
        seeds
    }

    fn residual_norms(
        &self,
        tip: Tip,
        q: &ArmJoints,
        position: &Vector3<f64>,
        view: &Vector3<f64>,
    ) -> (f64, f64) {
        let pose = self.forward(q, tip);
        let z = pose.rotation * Vector3::z();
        ((pose.translation.vector - position).norm(), z.angle(view))
    }

    /// Damped least squares from `q`; within the joint limits when `bounded`. Returns the
    /// last joints and their position and angle errors.
    fn clamped(&self, q: &ArmJoints) -> ArmJoints {
        std::array::from_fn(|i| q[i].clamp(self.lower[i], self.upper[i]))
    }

    fn descend(
        &self,
        tip: Tip,
        position: &Vector3<f64>,
        view: &Vector3<f64>,
        mut q: ArmJoints,
        bounded: bool,
        give_up_when_stalled: bool,
    ) -> (ArmJoints, f64, f64) {
        let c = &self.config;
        if bounded {
            q = self.clamped(&q);
        }
        let mut errors = (f64::INFINITY, f64::INFINITY);
        // (best weighted error, iterations since it last fell by 1 %)
        let mut stall = (f64::INFINITY, 0usize);
        for _ in 0..c.max_iterations {
            let (pose, j) = self.pose_and_jacobian(&q, tip);
            let z = pose.rotation * Vector3::z();
            let dp = pose.translation.vector - position;
            let dz = z - view;
            errors = (dp.norm(), z.angle(view));
            if errors.0 < c.position_tolerance * 0.1 && errors.1 < c.angle_tolerance * 0.1 {
                break;
            }
            if give_up_when_stalled {
                // Pinned against a joint limit the descent creeps or stands still for all
                // its iterations: where it has not improved by 1 % in 20, stop.
                let weighted = errors.0 + errors.1 * c.angle_weight;
                if weighted < stall.0 * 0.99 {
                    stall = (weighted, 0);
                } else {
                    stall.1 += 1;
                    if stall.1 >= 20 {
                        break;
                    }
                }
            }
            let e = SVector::<f64, 6>::new(
                dp.x,
                dp.y,
                dp.z,
                dz.x * c.angle_weight,
                dz.y * c.angle_weight,
                dz.z * c.angle_weight,
            );
            // d(z)/dq_j = ω_j × z.
            let mut jac = SMatrix::<f64, 6, 5>::zeros();
            for col in 0..5 {
                let lin = j.fixed_view::<3, 1>(0, col).into_owned();
                let omega = j.fixed_view::<3, 1>(3, col).into_owned();
                let dzdq = omega.cross(&z) * c.angle_weight;
                jac.fixed_view_mut::<3, 1>(0, col).copy_from(&lin);
                jac.fixed_view_mut::<3, 1>(3, col).copy_from(&dzdq);
            }
            let jjt = jac * jac.transpose() + SMatrix::<f64, 6, 6>::identity() * c.damping;
            let Some(inv) = jjt.try_inverse() else {
                break;
            };
            let step = jac.transpose() * inv * e;
            for i in 0..5 {
                q[i] -= step[i].clamp(-c.max_step, c.max_step);
                if bounded {
                    q[i] = q[i].clamp(self.lower[i], self.upper[i]);
                }
            }
        }
        let (pe, ae) = self.residual_norms(tip, &q, position, view);
        if pe.is_finite() {
            errors = (pe, ae);
        }
        (q, errors.0, errors.1)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn wrapping_finds_the_turn_within_limits() {
        let pi = std::f64::consts::PI;
        assert_eq!(wrap_into(0.5, -1.0, 1.0), Some(0.5));
        let w = wrap_into(0.5 + 2.0 * pi, -1.0, 1.0).unwrap();
        assert!((w - 0.5).abs() < 1e-12);
        assert_eq!(wrap_into(2.0, -1.0, 1.0), None);
    }

    #[test]
    fn level_optical_frame_is_upright() {
        let r = level_optical(&Vector3::x()).unwrap();
        assert!((r * Vector3::x() - Vector3::new(0.0, -1.0, 0.0)).norm() < 1e-12);
        assert!((r * Vector3::y() - Vector3::new(0.0, 0.0, -1.0)).norm() < 1e-12);
        assert!(level_optical(&Vector3::z()).is_none());
    }
}
