//! The camera driver component in-process on a mock clock: it publishes the folder's good
//! frames at the profile's pace, a live `rate_factor` changes the pace from the next frame,
//! `/tf_static` goes out once, a source with no good frame stops the node with the reason, and
//! a run repeats to the byte.

mod common;

use std::collections::BTreeMap;

use camera_driver::node::{CameraDriverNode, Params};
use node_runtime::harness::{Harness, TopicMessage};

const MS: i64 = 1_000_000;
const START: i64 = 5_000 * MS;
const COLOUR: &str = "/camera/camera/color/image_raw";

fn params(dir: &std::path::Path) -> Params {
    let mut p = Params {
        source: dir.display().to_string(),
        ..Params::default()
    };
    p.rgb_camera.color_profile = format!("{}x{}x30", common::W, common::H);
    p.depth_module.depth_profile = p.rgb_camera.color_profile.clone();
    p
}

fn count(outputs: &[TopicMessage]) -> BTreeMap<String, usize> {
    let mut n = BTreeMap::new();
    for m in outputs {
        *n.entry(m.topic.clone()).or_default() += 1;
    }
    n
}

#[test]
fn frames_go_out_at_the_pace_and_a_live_rate_factor_changes_it() {
    let dir = tempfile::tempdir().unwrap();
    common::folder(dir.path());
    let mut h = Harness::new(CameraDriverNode::new(params(dir.path())).unwrap(), START);
    h.advance_to(START + 3_000 * MS);
    let first = count(&h.take_outputs());
    // Two good frames a lap of five periods: 12 a second.
    let at_1 = first[COLOUR];
    assert!((34..=38).contains(&at_1), "{first:?}");
    for topic in [
        "/camera/camera/color/camera_info",
        "/camera/camera/color/image_raw/compressed",
        "/camera/camera/aligned_depth_to_color/image_raw",
        "/camera/camera/aligned_depth_to_color/image_raw/compressedDepth",
    ] {
        assert_eq!(first[topic], at_1, "{topic}: {first:?}");
    }
    assert_eq!(first["/tf_static"], 1);
    // The four bad frames were skipped once each, with their reasons.
    assert_eq!(h.component().skipped().values().sum::<u64>(), 4);

    let faster = Params {
        rate_factor: 2.0,
        ..params(dir.path())
    };
    h.set_params(&faster).unwrap();
    h.advance_to(START + 6_000 * MS);
    let at_2 = count(&h.take_outputs())[COLOUR];
    assert!(
        (at_2 as f64 / at_1 as f64 - 2.0).abs() < 0.1,
        "rate_factor 2: {at_2} frames in 3 s, at 1: {at_1}"
    );
    assert!(h.stopped.is_none());
}

#[test]
fn a_run_repeats_to_the_byte() {
    let dir = tempfile::tempdir().unwrap();
    common::folder(dir.path());
    let run = || {
        let mut h = Harness::new(CameraDriverNode::new(params(dir.path())).unwrap(), START);
        h.advance_to(START + 1_000 * MS);
        h.take_outputs()
    };
    let a = run();
    assert!(a.len() > 50);
    assert_eq!(a, run());
}

#[test]
fn a_source_without_a_good_frame_stops_the_node_with_the_reason() {
    let dir = tempfile::tempdir().unwrap();
    common::folder(dir.path());
    // Only the bad frames left.
    for name in ["f000", "f004"] {
        std::fs::remove_file(dir.path().join("color").join(format!("{name}.png"))).unwrap();
        std::fs::remove_file(dir.path().join("depth").join(format!("{name}.png"))).unwrap();
    }
    let mut h = Harness::new(CameraDriverNode::new(params(dir.path())).unwrap(), START);
    h.advance_to(START + 500 * MS);
    let reason = h.stopped.clone().expect("stopped");
    assert!(reason.contains("nothing to publish"), "{reason}");
    assert!(!count(&h.take_outputs()).contains_key(COLOUR));
}

#[test]
fn a_source_that_does_not_loop_ends_and_the_node_stays_up() {
    let dir = tempfile::tempdir().unwrap();
    common::folder(dir.path());
    let once = Params {
        looping: false,
        ..params(dir.path())
    };
    let mut h = Harness::new(CameraDriverNode::new(once).unwrap(), START);
    h.advance_to(START + 2_000 * MS);
    assert_eq!(count(&h.take_outputs())[COLOUR], 2);
    assert!(h.stopped.is_none());
    assert_eq!(h.component().published(), 2);
}
