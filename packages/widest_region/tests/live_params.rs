//! Every live parameter of widest_region takes effect when set: the detector component makes
//! the detections of a bag (bags/ripe_near: 4 frames, 3 berries), widest_region runs on the
//! bag and those detections in-process, two frames with the start values, then a parameter
//! set (validated, then handed to the component, as the executor does), then two frames.

use std::path::{Path, PathBuf};

use detector::fixtures;
use detector::node::DetectorNode;
use interfaces::strawberry_interfaces::msg::{WidestRegion, WidestRegionArray};
use node_runtime::NodeParams;
use node_runtime::harness::{Harness, TopicMessage, merge, read_bag};
use widest_region::Method;
use widest_region::node::{Params, WidestRegionNode};

const FIRST_FRAME: i64 = 1_765_000_000_000_000_000;

fn repo() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../..")
}

fn start_params() -> Params {
    Params {
        model: repo()
            .join("models/widest_region/widest_region.onnx")
            .display()
            .to_string(),
        ..Params::default()
    }
}

/// The bag with its detections merged in (the detector on its defaults).
fn with_detections(bag: &[TopicMessage]) -> Vec<TopicMessage> {
    let params = detector::node::Params {
        model: repo()
            .join("models/detector/strawberry_rgbd.onnx")
            .display()
            .to_string(),
        ..Default::default()
    };
    let mut h = Harness::new(DetectorNode::new(params).unwrap(), bag[0].time_ns);
    h.play(bag);
    merge(bag, &h.take_outputs())
}

fn ripe_near() -> Vec<TopicMessage> {
    read_bag(&repo().join("bags/ripe_near")).unwrap()
}

struct Run {
    before: Vec<WidestRegionArray>,
    after: Vec<WidestRegionArray>,
    markers: (usize, usize),
}

fn run_with(messages: &[TopicMessage], change: impl FnOnce(&mut Params)) -> Run {
    let split = FIRST_FRAME + 50_000_000;
    let mut h = Harness::new(
        WidestRegionNode::new(start_params()).unwrap(),
        messages[0].time_ns,
    );
    h.play(messages.iter().filter(|m| m.time_ns < split));
    let before = h.take_outputs();
    let mut params = h.component().params().clone();
    change(&mut params);
    h.set_params(&params).expect("a valid set is taken");
    h.play(messages.iter().filter(|m| m.time_ns >= split));
    let after = h.take_outputs();
    let regions = |out: &[TopicMessage]| -> Vec<WidestRegionArray> {
        out.iter()
            .filter(|m| m.topic == "/strawberry/widest_regions")
            .map(|m| interfaces::cdr::from_bytes(&m.cdr).unwrap())
            .collect()
    };
    let markers = |out: &[TopicMessage]| {
        out.iter()
            .filter(|m| m.topic == "/strawberry/widest_regions/markers")
            .count()
    };
    Run {
        before: regions(&before),
        after: regions(&after),
        markers: (markers(&before), markers(&after)),
    }
}

fn all(sets: &[WidestRegionArray]) -> impl Iterator<Item = &WidestRegion> {
    sets.iter().flat_map(|s| &s.regions)
}

#[test]
fn method_target_frame_and_markers_change_the_next_set() {
    let stream = with_detections(&ripe_near());
    let r = run_with(&stream, |p| {
        p.method = Method::ContourMax;
        p.target_frame = "odom".into();
        p.publish_markers = false;
    });
    assert_eq!((r.before.len(), r.after.len()), (2, 2));
    assert!(all(&r.before).all(|w| w.method == WidestRegion::METHOD_REGRESSOR));
    assert!(all(&r.after).all(|w| w.method == WidestRegion::METHOD_CONTOUR_MAX));
    assert!(all(&r.before).all(|w| w.valid && w.point_base.header.frame_id == "base_link"));
    assert!(all(&r.after).all(|w| w.valid && w.point_base.header.frame_id == "odom"));
    assert_eq!(r.markers, (2, 0));

    // Back to the regressor from contour_max: it is loaded when set.
    let mut h = Harness::new(
        WidestRegionNode::new(Params {
            method: Method::ContourMax,
            ..start_params()
        })
        .unwrap(),
        stream[0].time_ns,
    );
    let mut p = h.component().params().clone();
    p.method = Method::Regressor;
    h.set_params(&p).unwrap();
    h.play(&stream);
    let sets: Vec<WidestRegionArray> = h
        .take_outputs()
        .iter()
        .filter(|m| m.topic == "/strawberry/widest_regions")
        .map(|m| interfaces::cdr::from_bytes(&m.cdr).unwrap())
        .collect();
    assert!(all(&sets).all(|w| w.method == WidestRegion::METHOD_REGRESSOR));
}

#[test]
fn tracking_parameters_change_the_track_ids() {
    // The robot moving 0.6 m/s in the fixed frame: 2 cm between frames, within the 2.5 cm
    // gate; a 1 cm gate starts new tracks at every frame.
    let bag = fixtures::with_moving_robot(&ripe_near(), FIRST_FRAME, 0.6);
    let stream = with_detections(&bag);
    let ids = |sets: &[WidestRegionArray]| -> Vec<Vec<i32>> {
        sets.iter()
            .map(|s| {
                let mut ids: Vec<i32> = s.regions.iter().map(|w| w.track_id).collect();
                ids.sort();
                ids
            })
            .collect()
    };
    let in_fixed = |p: &mut Params| p.target_frame = fixtures::FIXED_FRAME.into();
    // (A new target frame starts new tracks once: the points jump to the new frame.)
    let r = run_with(&stream, |p| in_fixed(p));
    let after = ids(&r.after);
    assert_eq!(after[0], after[1], "one track per berry");
    let r = run_with(&stream, |p| {
        in_fixed(p);
        p.track_gate = 0.01;
    });
    let after = ids(&r.after);
    assert!(after[1][0] > after[0][2], "new tracks: {after:?}");
    // A track not seen for longer than track_timeout is forgotten: the frames come 33 ms
    // apart, so 10 ms forgets every track between two frames.
    let r = run_with(&stream, |p| {
        in_fixed(p);
        p.track_timeout = 0.01;
    });
    let after = ids(&r.after);
    assert!(after[1][0] > after[0][2], "new tracks: {after:?}");
    assert!(
        Params {
            track_gate: -1.0,
            ..start_params()
        }
        .validate()
        .is_err()
    );
}

#[test]
fn synchronisation_parameters_pick_the_frames_as_set() {
    let still = with_detections(&fixtures::shift_depth_stamps(&ripe_near(), 3_000_000));
    // Depth 3 ms from the detections' stamp: the same capture within the 5 ms tolerance.
    let r = run_with(&still, |_| {});
    assert!(all(&r.after).all(|w| w.valid));
    // A 1 ms tolerance and a 1 ms window: no depth for the berries, each says why.
    let r = run_with(&still, |p| {
        p.sync_tolerance_ms = 1.0;
        p.sync_window_ms = 1.0;
    });
    assert!(
        all(&r.after).all(|w| !w.valid && w.invalid_reason.starts_with("depth")),
        "{:?}",
        r.after
    );
    // A 50 ms window lets the depth 3 ms away stand in: the camera is still in base_link.
    let r = run_with(&still, |p| {
        p.sync_tolerance_ms = 1.0;
        p.sync_window_ms = 50.0;
    });
    assert!(all(&r.after).all(|w| w.valid));

    // Moving 1 m/s in the fixed frame: 3 mm in 3 ms, over the 2 mm bound, under 5 mm.
    let moving = with_detections(&fixtures::with_moving_robot(
        &fixtures::shift_depth_stamps(&ripe_near(), 3_000_000),
        FIRST_FRAME,
        1.0,
    ));
    let stand_in = |p: &mut Params| {
        p.target_frame = fixtures::FIXED_FRAME.into();
        p.sync_tolerance_ms = 1.0;
        p.sync_window_ms = 50.0;
    };
    let r = run_with(&moving, stand_in);
    assert!(all(&r.after).all(|w| !w.valid), "{:?}", r.after);
    let r = run_with(&moving, |p| {
        stand_in(p);
        p.max_camera_motion_m = 0.005;
    });
    assert!(all(&r.after).all(|w| w.valid), "{:?}", r.after);
    for name in [
        "model",
        "detections_topic",
        "color_topic",
        "depth_topic",
        "camera_info_topic",
        "compressed_fallback",
    ] {
        assert!(Params::read_only().contains(&name), "{name}");
    }
}
