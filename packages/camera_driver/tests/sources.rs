//! The two sources on small generated data: an image folder with good and bad frames, and a
//! rosbag2 MCAP recording written with the `mcap` crate; then a frame to its messages.

mod common;

use std::collections::BTreeMap;
use std::path::Path;

use camera::Intrinsics;
use camera_driver::bag::{BagSource, BagTopics, header_stamp_ns};
use camera_driver::folder::FolderSource;
use camera_driver::messages::{FrameMessages, Options, static_transforms};
use camera_driver::profile::Profile;
use camera_driver::{DriverError, FrameError, Source, Streams, calibration, check_frame};
use interfaces::RosMessage;
use interfaces::builtin_interfaces::msg::Time;
use interfaces::sensor_msgs::msg::{CameraInfo, Image};
use interfaces::std_msgs::msg::Header;

use common::{H, W, colour, depth_mm, folder, intrinsics};

const BOTH: Streams = Streams {
    color: true,
    depth: true,
};

fn profile() -> Profile {
    Profile::parse("rgb_camera.color_profile", &format!("{W}x{H}x30")).unwrap()
}

#[test]
fn folder_frames_and_their_errors() {
    let tmp = tempfile::tempdir().unwrap();
    folder(tmp.path());
    let mut src = FolderSource::open(tmp.path(), None, BOTH, 30.0).unwrap();
    assert_eq!(src.len(), 6);
    assert!(src.describe().contains("6 frames"), "{}", src.describe());

    let f = src.load(0).unwrap();
    check_frame(&f, &profile()).unwrap();
    assert_eq!((f.width, f.height, f.time), (W, H, 0.0));
    assert_eq!(f.rgb, colour(0).into_raw());
    assert_eq!(f.depth_mm[W as usize + 5], depth_mm(5, 1));
    assert_eq!(Intrinsics::from_camera_info(&f.info), Some(intrinsics()));
    assert!((src.load(4).unwrap().time - 4.0 / 30.0).abs() < 1e-12);

    let kinds: Vec<&str> = (1..6)
        .map(|i| src.load(i).map(|_| "ok").unwrap_or_else(|e| e.kind()))
        .collect();
    assert_eq!(
        kinds,
        [
            "depth not 16-bit",
            "depth size",
            "unreadable",
            "ok",
            "missing depth"
        ]
    );
    let e = src.load(1).unwrap_err();
    assert!(
        e.to_string().contains("f001.png") && e.to_string().contains("16-bit"),
        "{e}"
    );
    let e = src.load(2).unwrap_err();
    assert_eq!(
        e,
        FrameError::DepthSize {
            depth_width: W / 2,
            depth_height: H / 2,
            width: W,
            height: H
        }
    );

    // A profile of another size skips every frame, saying why.
    let other = Profile::parse("p", "640x480x30").unwrap();
    let e = check_frame(&src.load(0).unwrap(), &other).unwrap_err();
    assert!(e.to_string().contains("640x480"), "{e}");

    // Colour only: the missing and bad depth files no longer matter.
    let mut colour_only = FolderSource::open(
        tmp.path(),
        None,
        Streams {
            color: true,
            depth: false,
        },
        30.0,
    )
    .unwrap();
    assert!(colour_only.load(1).unwrap().depth_mm.is_empty());
    assert!(colour_only.load(5).is_ok());
}

#[test]
fn folder_that_cannot_start() {
    let tmp = tempfile::tempdir().unwrap();
    let missing = tmp.path().join("nope");
    assert!(matches!(
        FolderSource::open(&missing, None, BOTH, 30.0),
        Err(DriverError::MissingSource(_))
    ));
    // No intrinsics in the folder or its parent.
    let dir = tmp.path().join("run");
    folder(&dir);
    std::fs::remove_file(dir.join("camera_info.yaml")).unwrap();
    let e = FolderSource::open(&dir, None, BOTH, 30.0).unwrap_err();
    assert!(matches!(e, DriverError::Intrinsics { .. }), "{e}");
    assert!(e.to_string().contains("camera_info.yaml"), "{e}");
    // In the parent (a sim_export root with train/ val/ test/) it is found.
    std::fs::write(
        tmp.path().join("camera_info.yaml"),
        calibration::to_yaml(&intrinsics(), "camera"),
    )
    .unwrap();
    FolderSource::open(&dir, None, BOTH, 30.0).unwrap();
    // A corrupt intrinsics file given explicitly.
    let bad = tmp.path().join("bad.yaml");
    std::fs::write(&bad, "image_width: 64\n").unwrap();
    let e = FolderSource::open(&dir, Some(&bad), BOTH, 30.0).unwrap_err();
    assert!(e.to_string().contains("bad.yaml"), "{e}");
    // A folder with no images.
    let empty = tmp.path().join("empty");
    std::fs::create_dir_all(empty.join("color")).unwrap();
    std::fs::create_dir_all(empty.join("depth")).unwrap();
    let e = FolderSource::open(
        &empty,
        Some(&tmp.path().join("camera_info.yaml")),
        BOTH,
        30.0,
    )
    .unwrap_err();
    assert!(e.to_string().contains("no frames"), "{e}");
}

fn stamp(ns: i64) -> Time {
    Time {
        sec: (ns / 1_000_000_000) as i32,
        nanosec: (ns % 1_000_000_000) as u32,
    }
}

fn header(ns: i64) -> Header {
    Header {
        stamp: stamp(ns),
        frame_id: "camera_color_optical_frame".into(),
    }
}

fn depth_msg(ns: i64, w: u32, h: u32) -> Image {
    let mm: Vec<u16> = (0..w * h).map(|i| depth_mm(i % w, i / w)).collect();
    camera_driver::messages::depth_image(header(ns), w, h, &mm).unwrap()
}

/// A rosbag2-style MCAP (profile ros2, ros2msg schemas, cdr) with colour at 10 Hz, depth
/// 1 ms later each (one missing, one of the wrong size) and one camera_info.
fn write_bag(path: &Path) {
    let file = std::fs::File::create(path).unwrap();
    let mut w = mcap::WriteOptions::new()
        .profile("ros2")
        .create(std::io::BufWriter::new(file))
        .unwrap();
    let image_schema = w
        .add_schema(Image::TYPE_NAME, "ros2msg", Image::DEFINITION.as_bytes())
        .unwrap();
    let info_schema = w
        .add_schema(
            CameraInfo::TYPE_NAME,
            "ros2msg",
            CameraInfo::DEFINITION.as_bytes(),
        )
        .unwrap();
    let topics = BagTopics::default();
    let meta = BTreeMap::new();
    let c = w
        .add_channel(image_schema, &topics.color, "cdr", &meta)
        .unwrap();
    let d = w
        .add_channel(image_schema, &topics.depth, "cdr", &meta)
        .unwrap();
    let i = w
        .add_channel(info_schema, &topics.camera_info, "cdr", &meta)
        .unwrap();
    let t0: i64 = 1_700_000_000_000_000_000;
    let mut seq = 0;
    let mut put = |w: &mut mcap::Writer<_>, channel: u16, t: i64, data: Vec<u8>| {
        seq += 1;
        w.write_to_known_channel(
            &mcap::records::MessageHeader {
                channel_id: channel,
                sequence: seq,
                log_time: t as u64,
                publish_time: t as u64,
            },
            &data,
        )
        .unwrap();
    };
    let info = intrinsics().camera_info(header(t0));
    put(&mut w, i, t0, interfaces::cdr::to_vec(&info).unwrap());
    for k in 0..4i64 {
        let t = t0 + k * 100_000_000;
        let img = camera::rgb8_image(header(t), W, H, colour(k as u8).into_raw()).unwrap();
        put(&mut w, c, t, interfaces::cdr::to_vec(&img).unwrap());
        let dm = match k {
            2 => continue,
            3 => depth_msg(t, W / 2, H),
            _ => depth_msg(t + 1_000_000, W, H),
        };
        put(
            &mut w,
            d,
            t + 2_000_000,
            interfaces::cdr::to_vec(&dm).unwrap(),
        );
    }
    w.finish().unwrap();
}

#[test]
fn bag_frames_paired_by_stamp() {
    let tmp = tempfile::tempdir().unwrap();
    let bag = tmp.path().join("rec");
    std::fs::create_dir(&bag).unwrap();
    write_bag(&bag.join("rec_0.mcap"));
    let mut src =
        BagSource::open(&bag.join("rec_0.mcap"), BagTopics::default(), BOTH, None).unwrap();
    assert_eq!(src.len(), 4, "{}", src.describe());
    let f0 = src.load(0).unwrap();
    check_frame(&f0, &profile()).unwrap();
    assert_eq!(f0.rgb, colour(0).into_raw());
    assert_eq!(f0.depth_mm[3 * W as usize + 7], depth_mm(7, 3));
    assert_eq!(Intrinsics::from_camera_info(&f0.info), Some(intrinsics()));
    let f1 = src.load(1).unwrap();
    assert!(
        (f1.time - f0.time - 0.1).abs() < 1e-6,
        "log times pace the frames"
    );
    assert_eq!(src.load(2).unwrap_err().kind(), "no depth match");
    assert_eq!(src.load(3).unwrap_err().kind(), "depth size");

    // A directory needs its metadata.yaml (the reader says how to rebuild one).
    let e = BagSource::open(&bag, BagTopics::default(), BOTH, None).unwrap_err();
    assert!(e.to_string().contains("metadata.yaml"), "{e}");
    // An intrinsics override replaces the bag's camera_info.
    let mut other = intrinsics().camera_info(Header::default());
    other.k[0] = 99.0;
    let mut src = BagSource::open(
        &bag.join("rec_0.mcap"),
        BagTopics::default(),
        BOTH,
        Some(other),
    )
    .unwrap();
    assert_eq!(src.load(0).unwrap().info.k[0], 99.0);
}

#[test]
fn bags_that_cannot_start() {
    let tmp = tempfile::tempdir().unwrap();
    let path = tmp.path().join("rec.mcap");
    write_bag(&path);
    // Wrong topic names: nothing to publish, and the error says which topic.
    let topics = BagTopics {
        color: "/other/image".into(),
        ..BagTopics::default()
    };
    let e = BagSource::open(&path, topics, BOTH, None).unwrap_err();
    assert!(e.to_string().contains("/other/image"), "{e}");
    // Colour topic that carries camera_info: wrong type, said so.
    let topics = BagTopics {
        color: BagTopics::default().camera_info,
        ..BagTopics::default()
    };
    let e = BagSource::open(&path, topics, BOTH, None).unwrap_err();
    assert!(e.to_string().contains("sensor_msgs/msg/CameraInfo"), "{e}");
    // Not an MCAP file.
    let junk = tmp.path().join("junk.mcap");
    std::fs::write(&junk, b"junk").unwrap();
    let e = BagSource::open(&junk, BagTopics::default(), BOTH, None).unwrap_err();
    assert!(e.to_string().contains("junk.mcap"), "{e}");
    // A metadata.yaml that is not a usable MCAP bag's.
    let sq = tmp.path().join("sq");
    std::fs::create_dir(&sq).unwrap();
    std::fs::write(
        sq.join("metadata.yaml"),
        "rosbag2_bagfile_information:\n  storage_identifier: sqlite3\n  relative_file_paths: [a.db3]\n",
    )
    .unwrap();
    let e = BagSource::open(&sq, BagTopics::default(), BOTH, None).unwrap_err();
    // (the bag reader checks metadata.yaml before the storage: either way the bag is named)
    assert!(e.to_string().contains("sq"), "{e}");
    // A truncated recording plays what it holds.
    let bytes = std::fs::read(&path).unwrap();
    let cut = tmp.path().join("cut.mcap");
    std::fs::write(&cut, &bytes[..bytes.len() * 2 / 3]).unwrap();
    match BagSource::open(&cut, BagTopics::default(), BOTH, None) {
        Ok(src) => assert!(!src.is_empty() && !src.warnings.is_empty()),
        Err(e) => assert!(e.to_string().contains("cut.mcap"), "{e}"),
    }
}

#[test]
fn header_stamp_without_decoding() {
    let img = depth_msg(12_345_678_901, 4, 2);
    let cdr = interfaces::cdr::to_vec(&img).unwrap();
    assert_eq!(header_stamp_ns(&cdr), Some(12_345_678_901));
    assert_eq!(header_stamp_ns(&cdr[..8]), None);
    let mut be = cdr.clone();
    be[1] = 0;
    assert_eq!(header_stamp_ns(&be), None);
}

fn options() -> Options {
    Options {
        camera_name: "camera".into(),
        color: true,
        depth: true,
        pointcloud: true,
        compressed: true,
        jpeg_quality: 90,
        depth_compression: Default::default(),
    }
}

#[test]
fn frame_to_messages_decodes_back() {
    let tmp = tempfile::tempdir().unwrap();
    folder(tmp.path());
    let mut src = FolderSource::open(tmp.path(), None, BOTH, 30.0).unwrap();
    let frame = src.load(0).unwrap();
    let mut m = FrameMessages::build(frame.clone(), &options()).unwrap();
    let t = stamp(42_000_000_123);
    m.stamp(&t);
    let color = m.color.as_ref().unwrap();
    let depth = m.depth.as_ref().unwrap();
    for h in [
        &color.header,
        &depth.header,
        &m.info.header,
        &m.points.as_ref().unwrap().header,
        &m.color_compressed.as_ref().unwrap().header,
        &m.depth_compressed.as_ref().unwrap().header,
    ] {
        assert_eq!(h.stamp, t);
        assert_eq!(h.frame_id, "camera_color_optical_frame");
    }
    assert_eq!((color.encoding.as_str(), color.step), ("rgb8", 3 * W));
    assert_eq!((depth.encoding.as_str(), depth.step), ("16UC1", 2 * W));
    // /compressed: JPEG in image_transport's format string; /compressedDepth: exact depth.
    let jpeg = m.color_compressed.as_ref().unwrap();
    assert_eq!(jpeg.format, "rgb8; jpeg compressed bgr8");
    let back = camera::decode_compressed(jpeg).unwrap();
    assert_eq!(
        (back.width, back.height, back.encoding.as_str()),
        (W, H, "rgb8")
    );
    let png = m.depth_compressed.as_ref().unwrap();
    assert_eq!(png.format, "16UC1; compressedDepth png");
    assert_eq!(
        camera::decode_compressed_depth(png).unwrap().data,
        depth.data
    );
    // Point cloud: one point per pixel with depth, deprojected through K.
    let pc = m.points.as_ref().unwrap();
    let valid = frame.depth_mm.iter().filter(|d| **d != 0).count();
    assert_eq!(
        (pc.height, pc.width as usize, pc.point_step),
        (1, valid, 16)
    );
    assert_eq!(pc.data.len(), valid * 16);
    let f = |i: usize| f32::from_le_bytes(pc.data[i..i + 4].try_into().unwrap());
    // The first point is pixel (1, 0) (column 0 has no depth).
    let k = intrinsics();
    let want = k.deproject(1.0, 0.0, f64::from(depth_mm(1, 0)) * 1e-3);
    for (a, w) in want.iter().enumerate() {
        assert!((f64::from(f(4 * a)) - w).abs() < 1e-6);
    }
    let rgb = f(12).to_bits();
    let px = colour(0).get_pixel(1, 0).0;
    assert_eq!(
        rgb,
        (u32::from(px[0]) << 16) | (u32::from(px[1]) << 8) | u32::from(px[2])
    );
}

#[test]
fn static_frames_as_the_wrapper() {
    let tf = static_transforms("camera", &Time::default(), true);
    let pairs: Vec<(&str, &str)> = tf
        .transforms
        .iter()
        .map(|t| (t.header.frame_id.as_str(), t.child_frame_id.as_str()))
        .collect();
    assert_eq!(
        pairs,
        [
            ("camera_link", "camera_depth_frame"),
            ("camera_depth_frame", "camera_depth_optical_frame"),
            ("camera_link", "camera_color_frame"),
            ("camera_color_frame", "camera_color_optical_frame"),
            ("camera_link", "camera_aligned_depth_to_color_frame"),
            (
                "camera_aligned_depth_to_color_frame",
                "camera_color_optical_frame"
            ),
        ]
    );
    // Optical frame: z forward = camera_link x; x right = -y; y down = -z.
    let q = &tf.transforms[3].transform.rotation;
    let (x, y, z, w) = (q.x, q.y, q.z, q.w);
    let rotate = |v: [f64; 3]| {
        // v' = q v q*, expanded.
        let [vx, vy, vz] = v;
        let tx = 2.0 * (y * vz - z * vy);
        let ty = 2.0 * (z * vx - x * vz);
        let tz = 2.0 * (x * vy - y * vx);
        [
            vx + w * tx + (y * tz - z * ty),
            vy + w * ty + (z * tx - x * tz),
            vz + w * tz + (x * ty - y * tx),
        ]
    };
    let zf = rotate([0.0, 0.0, 1.0]);
    assert!(
        (zf[0] - 1.0).abs() < 1e-12 && zf[1].abs() < 1e-12 && zf[2].abs() < 1e-12,
        "{zf:?}"
    );
    let xr = rotate([1.0, 0.0, 0.0]);
    assert!((xr[1] + 1.0).abs() < 1e-12, "{xr:?}");
    assert_eq!(
        static_transforms("cam2", &Time::default(), false)
            .transforms
            .len(),
        4
    );
}
