//! The regression bags of `bags/`: a few seeded simulator scenes, each a short rosbag2 MCAP
//! recording of what the D435 driver publishes while the arm holds still in front of a berry
//! (colour `rgb8`, aligned depth `16UC1` in mm, both `camera_info`s) plus `/tf_static` with
//! every frame of the robot at that pose. Deterministic: a scene is rendered once, the
//! per-frame D435 noise comes from the scene's seed, stamps are fixed integers, so the same
//! scene gives the same bytes. Pure: no DDS here (the tests in `tests/bag_replay` play them).

use std::path::Path;

use bag::{BagWriter, Durability, History, Qos, Reliability, TopicId, TopicInfo, WriterOptions};
use interfaces::RosMessage;
use interfaces::builtin_interfaces::msg::Time;
use interfaces::geometry_msgs::msg::TransformStamped;
use interfaces::sensor_msgs::msg::{CameraInfo, Image};
use interfaces::std_msgs::msg::Header;
use interfaces::tf2_msgs::msg::TFMessage;
use nalgebra::{Isometry3, Translation3, Unit, UnitQuaternion, Vector3 as V3};
use rand::rngs::StdRng;
use rand::seq::SliceRandom;
use rand::{Rng, SeedableRng};
use robot_description::{ARM_JOINTS, pose_from_urdf};
use sim::world::{BerryClass, WorldParams};
use sim::{COLOR_OPTICAL_FRAME, Sim};

pub const CAMERA: &str = "/camera/camera";
pub const COLOR_TOPIC: &str = "/camera/camera/color/image_raw";
pub const COLOR_INFO_TOPIC: &str = "/camera/camera/color/camera_info";
pub const DEPTH_TOPIC: &str = "/camera/camera/aligned_depth_to_color/image_raw";
pub const DEPTH_INFO_TOPIC: &str = "/camera/camera/aligned_depth_to_color/camera_info";
pub const TF_STATIC_TOPIC: &str = "/tf_static";
/// The sim's world frame (the base never moves, so odometry is the world).
pub const WORLD_FRAME: &str = "odom";
/// First frame's stamp, ns since the epoch (2025-12-06): fixed so that bags are byte-stable.
pub const START_NS: u64 = 1_765_000_000_000_000_000;
/// 30 Hz, as the D435 streams.
pub const FRAME_PERIOD_NS: u64 = 33_333_333;
use camera::{D435_DEPTH_MAX_M as DEPTH_MAX_M, D435_DEPTH_MIN_M as DEPTH_MIN_M};

#[derive(Debug, thiserror::Error)]
pub enum FixtureError {
    #[error("simulator: {0}")]
    Sim(#[from] sim::SimError),
    #[error("bag: {0}")]
    Bag(#[from] bag::BagError),
    #[error("image: {0}")]
    Image(#[from] camera::ImageError),
    #[error("CDR: {0}")]
    Cdr(#[from] interfaces::cdr::CdrError),
    #[error("scene {0}: world parameters: {1}")]
    Params(String, String),
    #[error("scene {0}: no berry of world {1} can be faced at {2} m")]
    NoReachableBerry(String, u64, f64),
    #[error("unknown scene {0:?} (known: {1})")]
    UnknownScene(String, String),
}

/// One recording: a world, which berry the camera faces and from how far.
#[derive(Debug, Clone)]
pub struct Scene {
    /// Directory name under `bags/`.
    pub name: &'static str,
    /// What the scene is for (bags/README.md).
    pub about: &'static str,
    pub world_seed: u64,
    pub plants_per_row: u32,
    pub occlusion: f64,
    pub light: f64,
    /// Faced berry's class when one of that class is reachable (else any reachable berry).
    pub face_class: BerryClass,
    /// Camera to the berry's widest region, metres.
    pub rho: f64,
    pub frames: u32,
}

/// The committed bags. Changing one changes its bytes: regenerate the bag and its
/// expected outputs together (bags/README.md).
pub const SCENES: [Scene; 3] = [
    Scene {
        name: "ripe_near",
        about: "default row (3 plants, occlusion 0.3, light 1.0), camera 0.24 m from a ripe berry",
        world_seed: 11,
        plants_per_row: 3,
        occlusion: 0.3,
        light: 1.0,
        face_class: BerryClass::Ripe,
        rho: 0.24,
        frames: 4,
    },
    Scene {
        name: "unripe_occluded",
        about: "leafy row (occlusion 0.7), camera 0.28 m from an unripe berry",
        world_seed: 23,
        plants_per_row: 3,
        occlusion: 0.7,
        light: 1.0,
        face_class: BerryClass::Unripe,
        rho: 0.28,
        frames: 4,
    },
    Scene {
        name: "affected_dim",
        about: "overcast row (light 0.6, 4 plants), camera 0.30 m from an affected berry",
        world_seed: 37,
        plants_per_row: 4,
        occlusion: 0.3,
        light: 0.6,
        face_class: BerryClass::Affected,
        rho: 0.30,
        frames: 4,
    },
];

pub fn scene(name: &str) -> Result<&'static Scene, FixtureError> {
    SCENES.iter().find(|s| s.name == name).ok_or_else(|| {
        let known: Vec<_> = SCENES.iter().map(|s| s.name).collect();
        FixtureError::UnknownScene(name.to_owned(), known.join(", "))
    })
}

/// What [`write_bag`] recorded.
#[derive(Debug, Clone, PartialEq)]
pub struct Written {
    pub berry_id: u32,
    pub berry_class: BerryClass,
    pub arm_positions: [f64; 5],
    pub messages: u64,
    pub bytes: u64,
}

pub fn stamp(ns: u64) -> Time {
    Time {
        sec: (ns / 1_000_000_000) as i32,
        nanosec: (ns % 1_000_000_000) as u32,
    }
}

fn header(ns: u64, frame: &str) -> Header {
    Header {
        stamp: stamp(ns),
        frame_id: frame.to_owned(),
    }
}

fn transform(ns: u64, parent: &str, child: &str, iso: &Isometry3<f64>) -> TransformStamped {
    transforms::transform_stamped(&stamp(ns), parent, child, iso)
}

/// Every frame of the robot as it stands: the base in the world, the URDF's fixed joints and
/// the arm's joints at their current positions. The arm holds still for the whole recording,
/// so its joints are static too, as a static_transform_publisher would give them.
pub fn static_transforms(sim: &Sim, ns: u64) -> TFMessage {
    let q = sim.arm_positions();
    let mut transforms = vec![transform(
        ns,
        WORLD_FRAME,
        "base_footprint",
        &sim.placement.base,
    )];
    for joint in &sim.description.urdf().joints {
        let origin = pose_from_urdf(&joint.origin);
        let pose = if matches!(joint.joint_type, urdf_rs::JointType::Fixed) {
            origin
        } else if let Some(i) = ARM_JOINTS.iter().position(|n| *n == joint.name) {
            let a = &joint.axis.xyz;
            let axis = Unit::new_normalize(V3::new(a[0], a[1], a[2]));
            origin
                * Isometry3::from_parts(
                    Translation3::identity(),
                    UnitQuaternion::from_axis_angle(&axis, q[i]),
                )
        } else {
            continue;
        };
        transforms.push(transform(ns, &joint.parent.link, &joint.child.link, &pose));
    }
    TFMessage { transforms }
}

fn world_params(s: &Scene) -> Result<WorldParams, FixtureError> {
    let params = WorldParams {
        plants_per_row: s.plants_per_row,
        occlusion: s.occlusion,
        light: s.light,
        ..Default::default()
    };
    params
        .validate()
        .map_err(|e| FixtureError::Params(s.name.to_owned(), e))?;
    Ok(params)
}

/// The scene's world with the arm facing its berry (seeded choice among reachable ones).
pub fn build(s: &Scene) -> Result<(Sim, u32, BerryClass), FixtureError> {
    let mut sim = Sim::new(s.world_seed, &world_params(s)?)?;
    let mut rng = StdRng::seed_from_u64(s.world_seed ^ 0xba65);
    let mut order: Vec<usize> = (0..sim.world.berries.len()).collect();
    order.shuffle(&mut rng);
    // Preferred class first; the stable sort keeps the seeded order within each group.
    order.sort_by_key(|&i| sim.world.berries[i].class != s.face_class);
    for i in order {
        let berry = sim.world.berries[i].clone();
        if let Some(q) = sim.facing(berry.widest_centre(), s.rho) {
            sim.set_arm_positions(&q);
            return Ok((sim, berry.id, berry.class));
        }
    }
    Err(FixtureError::NoReachableBerry(
        s.name.to_owned(),
        s.world_seed,
        s.rho,
    ))
}

fn qos(reliable: bool, latched: bool, depth: u32) -> Vec<Qos> {
    vec![Qos::new(
        if reliable {
            Reliability::Reliable
        } else {
            Reliability::BestEffort
        },
        if latched {
            Durability::TransientLocal
        } else {
            Durability::Volatile
        },
        History::KeepLast,
        depth,
    )]
}

fn add<M: RosMessage>(
    w: &mut BagWriter,
    name: &str,
    offered: Vec<Qos>,
) -> Result<TopicId, FixtureError> {
    Ok(w.add_topic(
        TopicInfo::new(name, M::TYPE_NAME, offered),
        Some(M::DEFINITION),
    )?)
}

fn put<M: RosMessage>(
    w: &mut BagWriter,
    topic: TopicId,
    ns: u64,
    msg: &M,
) -> Result<(), FixtureError> {
    w.write(topic, ns, ns, &interfaces::cdr::to_vec(msg)?)?;
    Ok(())
}

/// Renders the scene and writes the bag directory `dir` (which must not exist).
pub fn write_bag(s: &Scene, dir: &Path) -> Result<Written, FixtureError> {
    let (mut sim, berry_id, berry_class) = build(s)?;
    let frame = sim.render()?;
    let intrinsics = sim::intrinsics();
    let (w, h) = (frame.width as u32, frame.height as u32);
    let options = WriterOptions {
        // Committed files: spend time once on a smaller bag (the noisy colour compresses
        // little at any level, the depth a lot).
        compression_level: 9,
        ..Default::default()
    };
    let mut bag = BagWriter::create(dir, &options)?;
    // The offered QoS of realsense-ros / our sim node (node_runtime's QoS table).
    let tf_static = add::<TFMessage>(&mut bag, TF_STATIC_TOPIC, qos(true, true, 1))?;
    let color_info = add::<CameraInfo>(&mut bag, COLOR_INFO_TOPIC, qos(true, false, 10))?;
    let depth_info = add::<CameraInfo>(&mut bag, DEPTH_INFO_TOPIC, qos(true, false, 10))?;
    let depth_topic = add::<Image>(&mut bag, DEPTH_TOPIC, qos(false, false, 5))?;
    let color_topic = add::<Image>(&mut bag, COLOR_TOPIC, qos(false, false, 5))?;
    // Just before the first frame, so that a player sends it first.
    let tf_ns = START_NS - FRAME_PERIOD_NS;
    put(&mut bag, tf_static, tf_ns, &static_transforms(&sim, tf_ns))?;
    let mut rng = StdRng::seed_from_u64(s.world_seed.wrapping_mul(0x9e37_79b9) ^ 0xd435);
    let mut depth_clean = frame.depth.clone();
    // Out of range reads as no return before the noise, so noise cannot make a reading.
    for d in depth_clean.iter_mut() {
        if !(DEPTH_MIN_M..=DEPTH_MAX_M).contains(d) {
            *d = f32::NAN;
        }
    }
    for k in 0..s.frames as u64 {
        let ns = START_NS + k * FRAME_PERIOD_NS;
        let hdr = header(ns, COLOR_OPTICAL_FRAME);
        let mut rgb = frame.rgb.clone();
        let mut depth = depth_clean.clone();
        camera::add_color_noise(&mut rgb, camera::THESIS_COLOR_NOISE_STD, &mut rng);
        camera::add_depth_noise(&mut depth, &camera::DepthNoise::thesis_d435(), &mut rng);
        let info = intrinsics.camera_info(hdr.clone());
        put(&mut bag, color_info, ns, &info)?;
        put(&mut bag, depth_info, ns, &info)?;
        let depth_msg =
            camera::depth_16uc1_mm(hdr.clone(), w, h, &depth, DEPTH_MIN_M, DEPTH_MAX_M)?;
        put(&mut bag, depth_topic, ns, &depth_msg)?;
        put(
            &mut bag,
            color_topic,
            ns,
            &camera::rgb8_image(hdr, w, h, rgb)?,
        )?;
        // Keep the stream independent of how many draws the noise took per frame.
        rng = StdRng::seed_from_u64(rng.random());
    }
    let messages = bag.message_count();
    let path = bag.path();
    bag.finish()?;
    let bytes = std::fs::metadata(&path)
        .map_err(|source| bag::BagError::Io {
            path: path.display().to_string(),
            source,
        })?
        .len();
    Ok(Written {
        berry_id,
        berry_class,
        arm_positions: sim.arm_positions(),
        messages,
        bytes,
    })
}
