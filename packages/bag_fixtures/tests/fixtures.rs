//! The regression bags: deterministic, the D435's topics with their encodings and stamps, and a
//! /tf_static whose base_link -> camera_color_optical_frame chain is where the sim's camera is.

use std::collections::HashMap;

use bag::{BagReader, ReadFilter};
use bag_fixtures::{
    COLOR_TOPIC, DEPTH_TOPIC, FRAME_PERIOD_NS, SCENES, START_NS, TF_STATIC_TOPIC, build, scene,
    write_bag,
};
use interfaces::sensor_msgs::msg::{CameraInfo, Image};
use interfaces::tf2_msgs::msg::TFMessage;
use nalgebra::{Isometry3, Quaternion, Translation3, UnitQuaternion};

fn read(dir: &std::path::Path) -> Vec<bag::BagMessage> {
    BagReader::open(dir)
        .unwrap()
        .messages(&ReadFilter::default())
        .unwrap()
        .collect::<Result<_, _>>()
        .unwrap()
}

#[test]
fn same_scene_same_bytes_and_the_topics_a_d435_gives() {
    // Two directories of the same name: the bag's file name is part of its metadata.
    let (ta, tb) = (tempfile::tempdir().unwrap(), tempfile::tempdir().unwrap());
    let s = &SCENES[0];
    let (a, b) = (ta.path().join(s.name), tb.path().join(s.name));
    let wa = write_bag(s, &a).unwrap();
    let wb = write_bag(s, &b).unwrap();
    assert_eq!(wa, wb);
    for file in [format!("{}_0.mcap", s.name), "metadata.yaml".to_owned()] {
        let (x, y) = (
            std::fs::read(a.join(&file)).unwrap(),
            std::fs::read(b.join(&file)).unwrap(),
        );
        assert!(x == y, "same scene, same bytes: {file} differs");
    }
    assert!(wa.bytes < 8_000_000, "a few MB: {}", wa.bytes);

    let msgs = read(&a);
    assert_eq!(msgs.len() as u64, wa.messages);
    assert_eq!(msgs[0].topic.as_ref(), TF_STATIC_TOPIC, "TF goes first");
    let mut by_topic: HashMap<&str, Vec<&bag::BagMessage>> = HashMap::new();
    for m in &msgs {
        by_topic.entry(m.topic.as_ref()).or_default().push(m);
    }
    let frames = s.frames as usize;
    for t in [COLOR_TOPIC, DEPTH_TOPIC] {
        assert_eq!(by_topic[t].len(), frames, "{t}");
    }
    let mut previous: Option<Vec<u8>> = None;
    for (k, m) in by_topic[COLOR_TOPIC].iter().enumerate() {
        let img: Image = interfaces::cdr::from_bytes(&m.data).unwrap();
        let ns = START_NS + k as u64 * FRAME_PERIOD_NS;
        assert_eq!(m.log_time, ns);
        assert_eq!(
            (img.header.stamp.sec as u64, img.header.stamp.nanosec as u64),
            (ns / 1_000_000_000, ns % 1_000_000_000)
        );
        assert_eq!(
            (img.encoding.as_str(), img.width, img.height, img.step),
            ("rgb8", 640, 480, 1920)
        );
        assert_eq!(img.header.frame_id, sim::COLOR_OPTICAL_FRAME);
        // Each frame has its own sensor noise, as a camera holding still gives.
        assert_ne!(
            previous.as_ref(),
            Some(&img.data),
            "frame {k} repeats the last one"
        );
        previous = Some(img.data);
    }
    let depth: Image = interfaces::cdr::from_bytes(&by_topic[DEPTH_TOPIC][0].data).unwrap();
    assert_eq!((depth.encoding.as_str(), depth.step), ("16UC1", 1280));
    let mm: Vec<u16> = depth
        .data
        .chunks(2)
        .map(|c| u16::from_le_bytes([c[0], c[1]]))
        .collect();
    // The faced berry is in view where the camera's pose and intrinsics put it, at its depth.
    let (sim, berry_id, _) = build(s).unwrap();
    let berry = sim.world.berries.iter().find(|b| b.id == berry_id).unwrap();
    let c = berry.widest_centre();
    let cam = sim.frame_pose(sim::COLOR_OPTICAL_FRAME).unwrap();
    let p = cam.inverse() * nalgebra::Point3::new(c[0], c[1], c[2]);
    let (u, v) = sim::intrinsics()
        .project([p.x, p.y, p.z])
        .expect("faced berry in view");
    let seen = mm[v as usize * 640 + u as usize] as f64 / 1000.0;
    assert!(
        (seen - p.z).abs() < berry.diameter.max(berry.length),
        "berry centre at {:.3} m, depth image {seen:.3} m at ({u:.0}, {v:.0}); diameter {:.3} m",
        p.z,
        berry.diameter
    );
    let info: CameraInfo =
        interfaces::cdr::from_bytes(&by_topic["/camera/camera/color/camera_info"][0].data).unwrap();
    assert_eq!((info.width, info.height), (640, 480));
    assert!(info.k[0] > 0.0);
}

fn iso(t: &interfaces::geometry_msgs::msg::Transform) -> Isometry3<f64> {
    Isometry3::from_parts(
        Translation3::new(t.translation.x, t.translation.y, t.translation.z),
        UnitQuaternion::from_quaternion(Quaternion::new(
            t.rotation.w,
            t.rotation.x,
            t.rotation.y,
            t.rotation.z,
        )),
    )
}

#[test]
fn tf_static_puts_the_camera_where_the_sim_renders_it() {
    for s in &SCENES {
        let (sim, _, _) = build(s).unwrap();
        let msg: TFMessage = bag_fixtures::static_transforms(&sim, START_NS);
        let parent: HashMap<&str, (&str, Isometry3<f64>)> = msg
            .transforms
            .iter()
            .map(|t| {
                (
                    t.child_frame_id.as_str(),
                    (t.header.frame_id.as_str(), iso(&t.transform)),
                )
            })
            .collect();
        // Walk up from the camera to base_link, as a tf2 lookup does.
        let mut frame = sim::COLOR_OPTICAL_FRAME;
        let mut chain = Isometry3::identity();
        while frame != "base_link" {
            let (p, t) = parent
                .get(frame)
                .unwrap_or_else(|| panic!("{}: {frame} has no parent", s.name));
            chain = t * chain;
            frame = p;
        }
        let truth = sim.frame_pose("base_link").unwrap().inverse()
            * sim.frame_pose(sim::COLOR_OPTICAL_FRAME).unwrap();
        let err = (chain.translation.vector - truth.translation.vector).norm();
        let ang = chain.rotation.angle_to(&truth.rotation);
        assert!(err < 1e-6 && ang < 1e-6, "{}: {err} m, {ang} rad", s.name);
    }
}

#[test]
fn unknown_scenes_and_existing_bags_are_refused() {
    let e = scene("nope").unwrap_err().to_string();
    assert!(e.contains("ripe_near"), "{e}");
    let tmp = tempfile::tempdir().unwrap();
    let e = write_bag(&SCENES[0], tmp.path()).unwrap_err().to_string();
    assert!(e.contains("already exists"), "{e}");
}
