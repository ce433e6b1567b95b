//! Every live parameter of the detector takes effect when set: the component runs in-process
//! on a bag (bags/ripe_near: 4 frames, 3 ripe berries each), two frames
//! with the start values, then a parameter set (as `ros2 param set` makes it through the
//! executor: validated, then handed to the component), then two more frames.

use std::path::{Path, PathBuf};

use detector::fixtures;
use detector::node::{DetectorNode, Params};
use interfaces::strawberry_interfaces::msg::StrawberryDetectionArray;
use node_runtime::NodeParams;
use node_runtime::harness::{Harness, TopicMessage, read_bag};

/// The first frame's stamp in every bag of bags/.
const FIRST_FRAME: i64 = 1_765_000_000_000_000_000;

fn repo() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../..")
}

fn start_params() -> Params {
    Params {
        model: repo()
            .join("models/detector/strawberry_rgbd.onnx")
            .display()
            .to_string(),
        ..Params::default()
    }
}

fn bag() -> Vec<TopicMessage> {
    read_bag(&repo().join("bags/ripe_near")).unwrap()
}

/// What came out before and after the set.
struct Run {
    before: Vec<TopicMessage>,
    after: Vec<TopicMessage>,
    harness: Harness<DetectorNode>,
}

/// Two frames, `change` applied to the parameters as a live set, two frames.
fn run_with(messages: &[TopicMessage], change: impl FnOnce(&mut Params)) -> Run {
    let split = FIRST_FRAME + 50_000_000; // between the second and the third frame
    let mut h = Harness::new(
        DetectorNode::new(start_params()).unwrap(),
        messages[0].time_ns,
    );
    h.play(messages.iter().filter(|m| m.time_ns < split));
    let before = h.take_outputs();
    let mut params = h.component().params().clone();
    change(&mut params);
    h.set_params(&params).expect("a valid set is taken");
    h.play(messages.iter().filter(|m| m.time_ns >= split));
    h.advance_to(messages.last().unwrap().time_ns + 1_000_000_000);
    let after = h.take_outputs();
    Run {
        before,
        after,
        harness: h,
    }
}

fn on<'a>(outputs: &'a [TopicMessage], topic: &str) -> Vec<&'a TopicMessage> {
    outputs.iter().filter(|m| m.topic == topic).collect()
}

/// Detections per published array.
fn counts(outputs: &[TopicMessage]) -> Vec<usize> {
    scores(outputs).iter().map(Vec::len).collect()
}

/// Scores per published array.
fn scores(outputs: &[TopicMessage]) -> Vec<Vec<f32>> {
    on(outputs, "/strawberry/detections")
        .iter()
        .map(|m| {
            interfaces::cdr::from_bytes::<StrawberryDetectionArray>(&m.cdr)
                .unwrap()
                .detections
                .iter()
                .map(|d| d.score)
                .collect()
        })
        .collect()
}

#[test]
fn confidence_iou_and_max_detections_reach_the_decoder() {
    let bag = bag();
    // A confidence between the frames' lowest and highest scores (whatever the model gives
    // them) keeps some berries and drops others.
    let before = scores(&run_with(&bag, |_| {}).before);
    let lowest = |f: &Vec<f32>| f.iter().copied().fold(f32::MAX, f32::min);
    let highest = |f: &Vec<f32>| f.iter().copied().fold(f32::MIN, f32::max);
    // Above every frame's lowest score and below every frame's highest.
    let frame_min = before.iter().map(lowest).fold(f32::MIN, f32::max);
    let frame_max = before.iter().map(highest).fold(f32::MAX, f32::min);
    assert!(
        frame_min < frame_max,
        "scores {before:?} leave no threshold between them"
    );
    let threshold = (frame_min + frame_max) / 2.0;
    let r = run_with(&bag, |p| p.confidence = f64::from(threshold));
    assert_eq!(counts(&r.before), [3, 3]);
    let after = counts(&r.after);
    assert!(after.iter().all(|&n| (1..3).contains(&n)), "{after:?}");

    let r = run_with(&bag, |p| p.max_detections = 1);
    assert_eq!(counts(&r.after), [1, 1]);

    // NMS that suppresses nothing keeps the model's overlapping candidates of each berry.
    let r = run_with(&bag, |p| p.iou = 0.99);
    assert!(
        counts(&r.after).iter().all(|&n| n > 3),
        "{:?}",
        counts(&r.after)
    );
}

#[test]
fn the_debug_image_and_markers_stop_when_switched_off() {
    let bag = bag();
    let r = run_with(&bag, |p| {
        p.publish_debug_image = false;
        p.publish_markers = false;
    });
    for topic in ["/strawberry/debug_image", "/strawberry/markers"] {
        assert_eq!(on(&r.before, topic).len(), 2, "{topic}");
        assert!(on(&r.after, topic).is_empty(), "{topic}");
    }
    assert_eq!(counts(&r.after), [3, 3]);
}

/// The bag with every depth frame stamped `shift_ns` after its colour frame, and the robot
/// moving along x at `speed` m/s in the fixed frame `world_test`.
fn shifted(shift_ns: i64, speed: f64) -> Vec<TopicMessage> {
    let shifted = fixtures::shift_depth_stamps(&bag(), shift_ns);
    fixtures::with_moving_robot(&shifted, FIRST_FRAME, speed)
}

#[test]
fn synchronisation_parameters_pair_and_stand_in_as_set() {
    // Depth 3 ms after colour: within the 5 ms tolerance, paired.
    let still = shifted(3_000_000, 0.0);
    let r = run_with(&still, |_| {});
    assert_eq!(counts(&r.before).len() + counts(&r.after).len(), 4);

    // A 1 ms tolerance and no stand-in window: the colour frames wait for a depth of their
    // own stamp (max_wait 300 ms of stamps, longer than the bag): nothing is published.
    let r = run_with(&still, |p| {
        p.sync_tolerance_ms = 1.0;
        p.sync_window_ms = 1.0;
    });
    assert!(counts(&r.after).is_empty());

    // A short max_wait gives each colour frame up; the stand-in window lets the depth 3 ms
    // away stand in, the camera being still (TF in fixed_frame).
    let stand_in = |p: &mut Params| {
        p.sync_tolerance_ms = 1.0;
        p.max_wait_ms = 10.0;
        p.sync_window_ms = 50.0;
        p.fixed_frame = "world_test".into();
    };
    let r = run_with(&still, stand_in);
    assert!(!counts(&r.after).is_empty());
    assert!(r.harness.component().faults().stood_in > 0);

    // Unknown fixed frame: stillness cannot be shown, so no stand-in.
    let r = run_with(&still, |p| {
        stand_in(p);
        p.fixed_frame = "nowhere".into();
    });
    assert!(counts(&r.after).is_empty());
    assert_eq!(r.harness.component().faults().stood_in, 0);

    // The robot moving 1 m/s: 3 mm in 3 ms, over the 2 mm bound, then under a 5 mm one.
    let moving = shifted(3_000_000, 1.0);
    let r = run_with(&moving, stand_in);
    assert!(counts(&r.after).is_empty());
    let r = run_with(&moving, |p| {
        stand_in(p);
        p.max_camera_motion_m = 0.005;
    });
    assert!(!counts(&r.after).is_empty());
}

#[test]
fn invalid_sets_are_refused_and_change_nothing() {
    let bag = bag();
    let mut h = Harness::new(DetectorNode::new(start_params()).unwrap(), bag[0].time_ns);
    let mut bad = h.component().params().clone();
    bad.confidence = 1.5;
    assert!(h.set_params(&bad).is_err());
    h.play(&bag);
    assert_eq!(counts(&h.take_outputs()), [3, 3, 3, 3]);
    // What is used once, at the start, is read-only (a set is refused by the parameter
    // layer before it reaches the component).
    for name in [
        "model",
        "color_topic",
        "depth_topic",
        "camera_info_topic",
        "use_depth",
        "compressed_fallback",
    ] {
        assert!(Params::read_only().contains(&name), "{name}");
    }
}
