//! The robot's description: `urdf/strawberry_robot.urdf` (Thorvald-like base, Mitsubishi
//! RV-2AJ 5-DoF arm, NIR spectrometer head, RealSense D435), loaded with `urdf-rs`, checked,
//! and offered as joint limits, fixed sensor transforms, forward kinematics and a `k` chain.
//!
//! Pure library: no DDS, no clock. `urdf/README.md` explains the frames and every number.
//!
//! ```no_run
//! use robot_description::{RobotDescription, frames};
//!
//! let robot = RobotDescription::load_default()?;
//! let q = [0.0, 0.0, std::f64::consts::FRAC_PI_2, 0.0, 0.0];
//! let camera = robot.forward(&q, frames::CAMERA_COLOR_OPTICAL_FRAME)?; // base_link -> camera
//! let tool0_to_camera = robot.tool0_to(frames::CAMERA_COLOR_OPTICAL_FRAME)?;
//! # Ok::<(), robot_description::Error>(())
//! ```
//!
//! Transforms are `nalgebra` 0.33 (the workspace's). `k` 0.32 is built on its own `nalgebra`
//! (0.30, re-exported as `k::nalgebra`); [`isometry_from_k`] converts its results.

use std::collections::{HashMap, HashSet};
use std::path::{Path, PathBuf};
use std::str::FromStr;

use nalgebra::{Isometry3, Translation3, Unit, UnitQuaternion, Vector3};

pub use k;
pub use urdf_rs;

/// The URDF, relative to the repository root.
pub const DEFAULT_URDF: &str = "urdf/strawberry_robot.urdf";

/// The five arm joints, base to wrist, in the order every joint vector of this crate uses
/// (and `/joint_states` / `FollowJointTrajectory` should use).
pub const ARM_JOINTS: [&str; 5] = ["j1", "j2", "j3", "j4", "j5"];

/// Joint positions of the arm in radians, in [`ARM_JOINTS`] order.
pub type ArmJoints = [f64; 5];

/// Frame (link) names of interest.
pub mod frames {
    /// REP 105 footprint on the ground; the URDF root.
    pub const BASE_FOOTPRINT: &str = "base_footprint";
    /// REP 105 base frame; [`crate::RobotDescription::forward`] expresses poses in it.
    pub const BASE_LINK: &str = "base_link";
    /// The arm's own coordinate origin (installation surface, on the J1 axis).
    pub const ARM_BASE_LINK: &str = "arm_base_link";
    /// Flange face centre, z = approach.
    pub const TOOL0: &str = "tool0";
    /// Spectrometer body frame on the flange: x = inspection axis, y left, z up.
    pub const SPECTROMETER_LINK: &str = "spectrometer_link";
    /// Spectrometer front face on the inspection axis (body axes).
    pub const SPECTROMETER_FRONT: &str = "spectrometer_front";
    /// Same origin as [`SPECTROMETER_FRONT`], optical axes: z = inspection axis, x right, y down.
    pub const SPECTROMETER_OPTICAL_FRAME: &str = "spectrometer_optical_frame";
    /// Strip-of-light projector origin (LRF_A), 12 mm above the inspection axis, optical axes.
    pub const PROJECTOR_FRAME: &str = "projector_frame";
    /// Nominal inspection point, 20 cm in front of the front face, optical axes.
    pub const INSPECTION_POINT_FRAME: &str = "inspection_point_frame";
    /// RealSense mounting screw on the bracket.
    pub const CAMERA_BOTTOM_SCREW_FRAME: &str = "camera_bottom_screw_frame";
    /// RealSense body frame (= depth origin), x forward, y left, z up.
    pub const CAMERA_LINK: &str = "camera_link";
    /// Colour imager, body axes.
    pub const CAMERA_COLOR_FRAME: &str = "camera_color_frame";
    /// Colour imager, optical axes; colour images and aligned depth are in this frame.
    pub const CAMERA_COLOR_OPTICAL_FRAME: &str = "camera_color_optical_frame";
    /// Depth origin, body axes.
    pub const CAMERA_DEPTH_FRAME: &str = "camera_depth_frame";
    /// Depth origin, optical axes.
    pub const CAMERA_DEPTH_OPTICAL_FRAME: &str = "camera_depth_optical_frame";

    /// Frames the description must have; [`crate::RobotDescription`] refuses a URDF without them.
    pub const REQUIRED: [&str; 15] = [
        BASE_FOOTPRINT,
        BASE_LINK,
        ARM_BASE_LINK,
        TOOL0,
        SPECTROMETER_LINK,
        SPECTROMETER_FRONT,
        SPECTROMETER_OPTICAL_FRAME,
        PROJECTOR_FRAME,
        INSPECTION_POINT_FRAME,
        CAMERA_BOTTOM_SCREW_FRAME,
        CAMERA_LINK,
        CAMERA_COLOR_FRAME,
        CAMERA_COLOR_OPTICAL_FRAME,
        CAMERA_DEPTH_FRAME,
        CAMERA_DEPTH_OPTICAL_FRAME,
    ];
}

/// Geometry of the spectrometer and camera as the thesis states it (metres). The URDF is
/// built to match; the crate's tests check that it does.
pub mod sensor_geometry {
    /// Working distance d*: spectrometer front to berry (thesis §2.4, §4.1: 20 ± 1 cm).
    pub const INSPECTION_DISTANCE: f64 = 0.20;
    /// Camera optical centre behind the spectrometer front, along the inspection axis (§4.6.1).
    pub const CAMERA_BEHIND_FRONT: f64 = 0.08;
    /// Camera-to-berry distance ρ at the working distance (§4.6.1: 28 cm).
    pub const RHO: f64 = INSPECTION_DISTANCE + CAMERA_BEHIND_FRONT;
    /// Inspection point below the strip centre at the working distance (§2.4: 12 mm).
    pub const INSPECTION_POINT_BELOW_STRIP: f64 = 0.012;
    /// Strip of light at the working distance: width × height (§2.4: 25 mm × 3 mm).
    pub const STRIP_SIZE: (f64, f64) = (0.025, 0.003);
    /// Colour optical centre above the inspection axis (our choice, see urdf/README.md).
    pub const CAMERA_ABOVE_AXIS: f64 = 0.055;
}

/// The arm's home pose (ARM_JOINTS order): folded, the camera level and facing forward
/// (j3 at 90°). The sim starts there and returns there on reset; the arm driver starts there.
pub const HOME: [f64; 5] = [0.0, 0.0, std::f64::consts::FRAC_PI_2, 0.0, 0.0];

/// Everything that can go wrong, in one enum.
#[derive(Debug, thiserror::Error)]
pub enum Error {
    /// The URDF file is missing or unreadable.
    #[error("cannot read URDF file {}: {source}", path.display())]
    Read {
        path: PathBuf,
        #[source]
        source: std::io::Error,
    },
    /// The text is not a URDF urdf-rs can parse (malformed XML, missing required element or
    /// attribute, a number that is not a number).
    #[error("cannot parse URDF from {origin}: {source}")]
    Parse {
        origin: String,
        #[source]
        source: urdf_rs::UrdfError,
    },
    /// A joint the description needs (or a caller asked for) does not exist.
    #[error("URDF has no joint named `{0}`")]
    MissingJoint(String),
    /// A link/frame the description needs (or a caller asked for) does not exist.
    #[error("URDF has no link (frame) named `{0}`")]
    MissingLink(String),
    /// The links and joints do not form one tree.
    #[error("URDF is not a single kinematic tree: {0}")]
    InvalidTree(String),
    /// A joint exists but is not usable as declared (type, axis, limits).
    #[error("URDF joint `{joint}` is invalid: {reason}")]
    InvalidJoint { joint: String, reason: String },
    /// A joint position outside the joint's limits.
    #[error("joint `{joint}` position {value} rad is outside its limits [{lower}, {upper}] rad")]
    OutOfLimits {
        joint: String,
        value: f64,
        lower: f64,
        upper: f64,
    },
    /// A transform asked for as fixed passes a movable joint.
    #[error("transform {from} -> {to} is not fixed: it passes movable joint `{joint}`")]
    NotFixed {
        from: String,
        to: String,
        joint: String,
    },
}

/// `Result` with this crate's [`Error`].
pub type Result<T> = std::result::Result<T, Error>;

/// Limits and axis of one movable joint, as the URDF states them (SI units).
#[derive(Debug, Clone, PartialEq)]
pub struct JointInfo {
    pub name: String,
    pub parent_link: String,
    pub child_link: String,
    /// Unit rotation axis in the child link frame (= joint frame).
    pub axis: [f64; 3],
    /// Lower position limit, rad.
    pub lower: f64,
    /// Upper position limit, rad.
    pub upper: f64,
    /// Velocity limit, rad/s.
    pub velocity: f64,
    /// Effort limit, N·m.
    pub effort: f64,
}

impl JointInfo {
    /// Whether `position` (rad) lies within `[lower, upper]`.
    pub fn contains(&self, position: f64) -> bool {
        (self.lower..=self.upper).contains(&position)
    }
}

#[derive(Debug, Clone)]
enum Motion {
    Fixed,
    Revolute(Unit<Vector3<f64>>),
    Prismatic(Unit<Vector3<f64>>),
}

#[derive(Debug, Clone)]
struct TreeJoint {
    name: String,
    parent: String,
    origin: Isometry3<f64>,
    motion: Motion,
}

/// The loaded, checked robot description.
#[derive(Debug, Clone)]
pub struct RobotDescription {
    urdf: urdf_rs::Robot,
    root: String,
    /// child link name -> the joint that carries it.
    parent_joint: HashMap<String, TreeJoint>,
    arm: Vec<JointInfo>,
}

/// Absolute path of [`DEFAULT_URDF`] in this checkout, found from this crate's
/// `CARGO_MANIFEST_DIR` (`packages/robot_description` → repository root).
pub fn default_urdf_path() -> PathBuf {
    repo_root().join(DEFAULT_URDF)
}

/// The repository root, found from this crate's `CARGO_MANIFEST_DIR`.
pub fn repo_root() -> PathBuf {
    let manifest = Path::new(env!("CARGO_MANIFEST_DIR"));
    manifest
        .parent()
        .and_then(Path::parent)
        .map(Path::to_path_buf)
        .unwrap_or_else(|| manifest.to_path_buf())
}

/// Converts a pose computed by `k` (its own `nalgebra`) to the workspace's `nalgebra`.
pub fn isometry_from_k(pose: &k::Isometry3<f64>) -> Isometry3<f64> {
    let t = &pose.translation.vector;
    let q = pose.rotation.quaternion();
    Isometry3::from_parts(
        Translation3::new(t[0], t[1], t[2]),
        UnitQuaternion::new_normalize(nalgebra::Quaternion::new(q.w, q.i, q.j, q.k)),
    )
}

/// The inverse of [`isometry_from_k`]: a pose for `k` (its own nalgebra version).
pub fn isometry_to_k(pose: &Isometry3<f64>) -> k::Isometry3<f64> {
    let t = &pose.translation.vector;
    let q = pose.rotation.quaternion();
    k::Isometry3::from_parts(
        k::Translation3::new(t[0], t[1], t[2]),
        k::UnitQuaternion::new_normalize(k::nalgebra::Quaternion::new(q.w, q.i, q.j, q.k)),
    )
}

/// A URDF `<origin>` as an isometry.
pub fn pose_from_urdf(pose: &urdf_rs::Pose) -> Isometry3<f64> {
    let [x, y, z] = pose.xyz.0;
    let [roll, pitch, yaw] = pose.rpy.0;
    // URDF rpy: fixed axes X, Y, Z, i.e. R = Rz(yaw) · Ry(pitch) · Rx(roll).
    Isometry3::from_parts(
        Translation3::new(x, y, z),
        UnitQuaternion::from_euler_angles(roll, pitch, yaw),
    )
}

impl FromStr for RobotDescription {
    type Err = Error;

    /// Parses URDF text (with urdf-rs) and checks it.
    fn from_str(xml: &str) -> Result<Self> {
        Self::from_urdf_text(xml, "<string>")
    }
}

impl RobotDescription {
    /// Reads and checks the URDF at `path`.
    pub fn load(path: impl AsRef<Path>) -> Result<Self> {
        let path = path.as_ref();
        let xml = std::fs::read_to_string(path).map_err(|source| Error::Read {
            path: path.to_path_buf(),
            source,
        })?;
        Self::from_urdf_text(&xml, &path.display().to_string())
    }

    /// Reads and checks [`default_urdf_path`].
    pub fn load_default() -> Result<Self> {
        Self::load(default_urdf_path())
    }

    /// Checks an already parsed URDF.
    pub fn from_urdf(urdf: urdf_rs::Robot) -> Result<Self> {
        let links: HashSet<&str> = urdf.links.iter().map(|l| l.name.as_str()).collect();
        if links.len() != urdf.links.len() {
            return Err(Error::InvalidTree("two links share a name".into()));
        }
        let mut parent_joint = HashMap::new();
        let mut joint_names = HashSet::new();
        for j in &urdf.joints {
            if !joint_names.insert(j.name.as_str()) {
                return Err(Error::InvalidTree(format!(
                    "two joints are named `{}`",
                    j.name
                )));
            }
            for link in [&j.parent.link, &j.child.link] {
                if !links.contains(link.as_str()) {
                    return Err(Error::MissingLink(link.clone()));
                }
            }
            let motion = motion_of(j)?;
            let tree_joint = TreeJoint {
                name: j.name.clone(),
                parent: j.parent.link.clone(),
                origin: pose_from_urdf(&j.origin),
                motion,
            };
            if parent_joint
                .insert(j.child.link.clone(), tree_joint)
                .is_some()
            {
                return Err(Error::InvalidTree(format!(
                    "link `{}` is the child of more than one joint",
                    j.child.link
                )));
            }
        }
        let roots: Vec<&str> = urdf
            .links
            .iter()
            .map(|l| l.name.as_str())
            .filter(|l| !parent_joint.contains_key(*l))
            .collect();
        let root = match roots.as_slice() {
            [root] => root.to_string(),
            [] => {
                return Err(Error::InvalidTree(
                    "no root link (the joints form a loop)".into(),
                ));
            }
            many => {
                return Err(Error::InvalidTree(format!(
                    "{} root links ({}); expected one",
                    many.len(),
                    many.join(", ")
                )));
            }
        };
        let mut description = RobotDescription {
            urdf,
            root,
            parent_joint,
            arm: Vec::new(),
        };
        // Every link must reach the root (no loops hidden beside the tree).
        for link in description.urdf.links.iter().map(|l| l.name.clone()) {
            description.path_to_root(&link)?;
        }
        for frame in frames::REQUIRED {
            if !description.has_frame(frame) {
                return Err(Error::MissingLink(frame.to_string()));
            }
        }
        let mut arm = Vec::with_capacity(ARM_JOINTS.len());
        for name in ARM_JOINTS {
            let info = description.joint(name)?;
            let joint = description.urdf_joint(name)?;
            if joint.joint_type != urdf_rs::JointType::Revolute {
                return Err(Error::InvalidJoint {
                    joint: name.into(),
                    reason: format!("arm joints must be revolute, found {:?}", joint.joint_type),
                });
            }
            arm.push(info);
        }
        // The arm joints must form one serial chain arm_base_link -> tool0, in order.
        let chain: Vec<String> = description
            .path_to_root(frames::TOOL0)?
            .into_iter()
            .rev()
            .filter(|j| !matches!(j.motion, Motion::Fixed))
            .map(|j| j.name.clone())
            .collect();
        if chain != ARM_JOINTS {
            return Err(Error::InvalidTree(format!(
                "movable joints from the root to tool0 are {chain:?}, expected {ARM_JOINTS:?}"
            )));
        }
        description.arm = arm;
        Ok(description)
    }

    fn from_urdf_text(xml: &str, origin: &str) -> Result<Self> {
        let urdf = urdf_rs::read_from_string(xml).map_err(|source| Error::Parse {
            origin: origin.to_string(),
            source,
        })?;
        Self::from_urdf(urdf)
    }

    /// The parsed URDF.
    pub fn urdf(&self) -> &urdf_rs::Robot {
        &self.urdf
    }

    /// The robot's name (`<robot name=...>`).
    pub fn name(&self) -> &str {
        &self.urdf.name
    }

    /// The URDF root link (`base_footprint`).
    pub fn root_link(&self) -> &str {
        &self.root
    }

    /// Whether a link (frame) of this name exists.
    pub fn has_frame(&self, frame: &str) -> bool {
        self.urdf.links.iter().any(|l| l.name == frame)
    }

    /// The five arm joints with their limits, in [`ARM_JOINTS`] order.
    pub fn arm_joints(&self) -> &[JointInfo] {
        &self.arm
    }

    /// Velocity limits of the arm joints, in [`ARM_JOINTS`] order (rad/s).
    pub fn arm_velocity_limits(&self) -> Vec<f64> {
        self.arm.iter().map(|j| j.velocity).collect()
    }

    /// Lower and upper limits of the arm joints, in [`ARM_JOINTS`] order (rad).
    pub fn arm_limits(&self) -> ([f64; 5], [f64; 5]) {
        let mut lower = [0.0; 5];
        let mut upper = [0.0; 5];
        for (i, j) in self.arm.iter().enumerate() {
            lower[i] = j.lower;
            upper[i] = j.upper;
        }
        (lower, upper)
    }

    /// Limits of any movable joint.
    pub fn joint(&self, name: &str) -> Result<JointInfo> {
        let j = self.urdf_joint(name)?;
        let axis = match motion_of(j)? {
            Motion::Revolute(a) | Motion::Prismatic(a) => [a.x, a.y, a.z],
            Motion::Fixed => {
                return Err(Error::InvalidJoint {
                    joint: name.into(),
                    reason: "a fixed joint has no limits".into(),
                });
            }
        };
        Ok(JointInfo {
            name: j.name.clone(),
            parent_link: j.parent.link.clone(),
            child_link: j.child.link.clone(),
            axis,
            lower: j.limit.lower,
            upper: j.limit.upper,
            velocity: j.limit.velocity,
            effort: j.limit.effort,
        })
    }

    fn urdf_joint(&self, name: &str) -> Result<&urdf_rs::Joint> {
        self.urdf
            .joints
            .iter()
            .find(|j| j.name == name)
            .ok_or_else(|| Error::MissingJoint(name.to_string()))
    }

    /// `Ok` when every position lies within its joint's limits.
    pub fn check_limits(&self, q: &ArmJoints) -> Result<()> {
        for (j, &value) in self.arm.iter().zip(q) {
            if !j.contains(value) {
                return Err(Error::OutOfLimits {
                    joint: j.name.clone(),
                    value,
                    lower: j.lower,
                    upper: j.upper,
                });
            }
        }
        Ok(())
    }

    /// Joints from `frame` up to the root, nearest first.
    fn path_to_root(&self, frame: &str) -> Result<Vec<&TreeJoint>> {
        if !self.has_frame(frame) {
            return Err(Error::MissingLink(frame.to_string()));
        }
        let mut path = Vec::new();
        let mut link = frame;
        while let Some(j) = self.parent_joint.get(link) {
            if path.len() > self.parent_joint.len() {
                return Err(Error::InvalidTree(format!(
                    "link `{frame}` is on a loop of joints"
                )));
            }
            path.push(j);
            link = &j.parent;
        }
        Ok(path)
    }

    /// Pose of `to` in `from`; arm joints at `q`, or `None` to require a fixed transform.
    fn relative(&self, from: &str, to: &str, q: Option<&ArmJoints>) -> Result<Isometry3<f64>> {
        let mut up_from = self.path_to_root(from)?;
        let mut up_to = self.path_to_root(to)?;
        // Drop the common part above the lowest common ancestor.
        while let (Some(a), Some(b)) = (up_from.last(), up_to.last()) {
            if a.name != b.name {
                break;
            }
            up_from.pop();
            up_to.pop();
        }
        let ancestor_to = |path: &[&TreeJoint]| -> Result<Isometry3<f64>> {
            let mut pose = Isometry3::identity();
            for j in path.iter().rev() {
                pose *= j.origin * self.motion_pose(j, q, from, to)?;
            }
            Ok(pose)
        };
        Ok(ancestor_to(&up_from)?.inverse() * ancestor_to(&up_to)?)
    }

    fn motion_pose(
        &self,
        j: &TreeJoint,
        q: Option<&ArmJoints>,
        from: &str,
        to: &str,
    ) -> Result<Isometry3<f64>> {
        if matches!(j.motion, Motion::Fixed) {
            return Ok(Isometry3::identity());
        }
        let Some(q) = q else {
            return Err(Error::NotFixed {
                from: from.into(),
                to: to.into(),
                joint: j.name.clone(),
            });
        };
        // Movable joints other than the arm's stay at 0.
        let position = ARM_JOINTS
            .iter()
            .position(|n| *n == j.name)
            .map_or(0.0, |i| q[i]);
        Ok(match &j.motion {
            Motion::Fixed => Isometry3::identity(),
            Motion::Revolute(axis) => Isometry3::from_parts(
                Translation3::identity(),
                UnitQuaternion::from_axis_angle(axis, position),
            ),
            Motion::Prismatic(axis) => Isometry3::from_parts(
                Translation3::from(axis.into_inner() * position),
                UnitQuaternion::identity(),
            ),
        })
    }

    /// Forward kinematics: pose of `frame` in `base_link` with the arm at `q` (rad, in
    /// [`ARM_JOINTS`] order). Positions are not clamped; see [`Self::check_limits`].
    pub fn forward(&self, q: &ArmJoints, frame: &str) -> Result<Isometry3<f64>> {
        self.relative(frames::BASE_LINK, frame, Some(q))
    }

    /// Pose of `to` in `from` with the arm at `q` (any two frames).
    pub fn transform(&self, q: &ArmJoints, from: &str, to: &str) -> Result<Isometry3<f64>> {
        self.relative(from, to, Some(q))
    }

    /// Pose of `to` in `from` when no movable joint lies between them
    /// (e.g. `tool0` → `camera_color_optical_frame`); [`Error::NotFixed`] otherwise.
    pub fn fixed_transform(&self, from: &str, to: &str) -> Result<Isometry3<f64>> {
        self.relative(from, to, None)
    }

    /// How far the strip-of-light projector's axis lies below the colour camera's optical
    /// centre (optical y, down), metres: the one source of the offset that facing a berry,
    /// the grid scan and the accuracy model's view crop all use.
    pub fn projector_below_camera(&self) -> Result<f64> {
        Ok(self
            .fixed_transform(frames::CAMERA_COLOR_OPTICAL_FRAME, frames::PROJECTOR_FRAME)?
            .translation
            .y)
    }

    /// Pose of `frame` in `tool0` (the flange), for frames of the sensor head.
    pub fn tool0_to(&self, frame: &str) -> Result<Isometry3<f64>> {
        self.fixed_transform(frames::TOOL0, frame)
    }

    /// `tool0` → `camera_color_optical_frame` (hand-eye transform of the colour camera).
    pub fn tool0_to_camera_color_optical(&self) -> Isometry3<f64> {
        self.tool0_to(frames::CAMERA_COLOR_OPTICAL_FRAME)
            .expect("checked at load")
    }

    /// `tool0` → `spectrometer_optical_frame` (front face, z along the inspection axis).
    pub fn tool0_to_spectrometer_optical(&self) -> Isometry3<f64> {
        self.tool0_to(frames::SPECTROMETER_OPTICAL_FRAME)
            .expect("checked at load")
    }

    /// `tool0` → `spectrometer_front` (front face, body axes: x along the inspection axis).
    pub fn tool0_to_spectrometer_front(&self) -> Isometry3<f64> {
        self.tool0_to(frames::SPECTROMETER_FRONT)
            .expect("checked at load")
    }

    /// `camera_color_optical_frame` → `spectrometer_optical_frame`: where the spectrometer
    /// front is, seen from the camera (the offset visual servoing must account for).
    pub fn camera_to_spectrometer_optical(&self) -> Isometry3<f64> {
        self.fixed_transform(
            frames::CAMERA_COLOR_OPTICAL_FRAME,
            frames::SPECTROMETER_OPTICAL_FRAME,
        )
        .expect("checked at load")
    }

    /// The whole tree as a `k` chain, with its world frame moved to `base_link` (so its world
    /// transforms and IK targets are `base_link` poses, like [`Self::forward`]).
    pub fn chain(&self) -> k::Chain<f64> {
        let chain = k::Chain::<f64>::from(&self.urdf);
        let footprint_in_base = self
            .fixed_transform(frames::BASE_LINK, &self.root)
            .expect("base_link is fixed to the root: checked at load");
        chain.set_origin(isometry_to_k(&footprint_in_base));
        chain
    }

    /// A `k` serial chain from the root to `tip` (e.g. `tool0` or
    /// `camera_color_optical_frame`) with the five arm joints as its degrees of freedom, world
    /// frame `base_link`; ready for `k::JacobianIkSolver`.
    pub fn arm_chain(&self, tip: &str) -> Result<k::SerialChain<f64>> {
        let path = self.path_to_root(tip)?;
        let tip_joint =
            path.first()
                .map(|j| j.name.clone())
                .ok_or_else(|| Error::InvalidJoint {
                    joint: tip.into(),
                    reason: "the root link has no joint to end a chain at".into(),
                })?;
        let chain = self.chain();
        let node = chain
            .find(&tip_joint)
            .ok_or_else(|| Error::MissingJoint(tip_joint.clone()))?;
        let arm = k::SerialChain::from_end(node);
        let movable: Vec<String> = arm.iter_joints().map(|j| j.name.clone()).collect();
        if movable != ARM_JOINTS {
            return Err(Error::InvalidTree(format!(
                "movable joints from the root to `{tip}` are {movable:?}, expected {ARM_JOINTS:?}"
            )));
        }
        Ok(arm)
    }
}

fn motion_of(j: &urdf_rs::Joint) -> Result<Motion> {
    use urdf_rs::JointType as T;
    let invalid = |reason: String| Error::InvalidJoint {
        joint: j.name.clone(),
        reason,
    };
    let axis = || {
        let [x, y, z] = j.axis.xyz.0;
        let v = Vector3::new(x, y, z);
        if v.norm() < 1e-9 || !v.iter().all(|c| c.is_finite()) {
            return Err(invalid(format!(
                "axis {:?} is not a direction",
                j.axis.xyz.0
            )));
        }
        Ok(Unit::new_normalize(v))
    };
    let limited = |what: &str| {
        let l = &j.limit;
        let all = [l.lower, l.upper, l.velocity, l.effort];
        if !all.iter().all(|v| v.is_finite()) {
            return Err(invalid(format!("{what} limits must be finite numbers")));
        }
        if l.lower >= l.upper {
            return Err(invalid(format!(
                "lower limit {} is not below upper limit {}",
                l.lower, l.upper
            )));
        }
        if l.velocity <= 0.0 || l.effort <= 0.0 {
            return Err(invalid(format!(
                "velocity ({}) and effort ({}) limits must be positive",
                l.velocity, l.effort
            )));
        }
        Ok(())
    };
    Ok(match j.joint_type {
        T::Fixed => Motion::Fixed,
        T::Revolute => {
            limited("revolute")?;
            Motion::Revolute(axis()?)
        }
        T::Continuous => Motion::Revolute(axis()?),
        T::Prismatic => {
            limited("prismatic")?;
            Motion::Prismatic(axis()?)
        }
        ref other => {
            return Err(invalid(format!(
                "{other:?} joints are not supported by this description"
            )));
        }
    })
}
