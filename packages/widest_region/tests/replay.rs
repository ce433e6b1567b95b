//! Bag replay regression, in-process: each bag of `bags/` is fed to the detector component,
//! its outputs with the bag to the widest_region component, both on a mock clock (the
//! bag's log times), and every output message is compared **byte for byte** (MD5 of its CDR)
//! with `bags/<name>.replay.json`. No DDS and no wall clock, so nothing may differ; the DDS
//! round trip through a Cyclone peer stays a separate test (tests/bag_replay).
//!
//! Regenerate after a deliberate change (new model, new output): `REPLAY_REGENERATE=1 cargo
//! nextest run -p widest_region --test replay`, and commit the JSON on its own.

use std::path::{Path, PathBuf};

use detector::node::DetectorNode;
use node_runtime::harness::{Harness, TopicMessage, merge, read_bag};
use serde_json::{Value, json};
use widest_region::Method;
use widest_region::node::WidestRegionNode;

const BAGS: [&str; 3] = ["ripe_near", "unripe_occluded", "affected_dim"];
const DETECTOR_MODEL: &str = "models/detector/strawberry_rgbd.onnx";
const WIDEST_MODEL: &str = "models/widest_region/widest_region.onnx";

fn repo() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../..")
}

/// The two components over one bag: the detector's outputs, then widest_region's.
fn replay(name: &str) -> (Vec<TopicMessage>, Vec<TopicMessage>) {
    let bag = read_bag(&repo().join("bags").join(name)).expect("bag reads");
    let start = bag.first().map_or(0, |m| m.time_ns);
    // After the last message: every tick that could still publish (copies, reports).
    let end = bag.last().map_or(0, |m| m.time_ns) + 1_000_000_000;

    let mut detector_params = detector::node::Params {
        model: repo().join(DETECTOR_MODEL).display().to_string(),
        ..Default::default()
    };
    detector_params.confidence = 0.5;
    let mut detector = Harness::new(DetectorNode::new(detector_params).unwrap(), start);
    assert!(
        detector.play(&bag) > 0,
        "{name}: the detector took no message"
    );
    detector.advance_to(end);
    let detections = detector.take_outputs();

    let widest_params = widest_region::node::Params {
        method: Method::Regressor,
        model: repo().join(WIDEST_MODEL).display().to_string(),
        ..Default::default()
    };
    let mut widest = Harness::new(WidestRegionNode::new(widest_params).unwrap(), start);
    widest.play(&merge(&bag, &detections));
    widest.advance_to(end);
    (detections, widest.take_outputs())
}

fn record(m: &TopicMessage) -> Value {
    json!({
        "topic": m.topic,
        "type": m.type_name,
        "time_ns": m.time_ns,
        "bytes": m.cdr.len(),
        "md5": format!("{:x}", md5::compute(&m.cdr)),
    })
}

fn model_md5(path: &str) -> String {
    let bytes = std::fs::read(repo().join(path)).expect("model reads");
    format!("{:x}", md5::compute(bytes))
}

#[test]
fn every_bag_replays_to_the_same_bytes() {
    let regenerate = std::env::var("REPLAY_REGENERATE").is_ok_and(|v| v == "1");
    let mut failures = Vec::new();
    for name in BAGS {
        let (detections, regions) = replay(name);
        let outputs: Vec<Value> = detections.iter().chain(&regions).map(record).collect();
        let count = |topic: &str| outputs.iter().filter(|o| o["topic"] == topic).count();
        assert!(count("/strawberry/detections") > 0, "{name}: no detections");
        assert_eq!(
            count("/strawberry/detections"),
            count("/strawberry/widest_regions"),
            "{name}: one widest-region set per detection set"
        );
        let path = repo().join("bags").join(format!("{name}.replay.json"));
        let generated_with = json!({
            "detector_model": DETECTOR_MODEL,
            "detector_model_md5": model_md5(DETECTOR_MODEL),
            "confidence": 0.5,
            "widest_method": "regressor",
            "widest_model": WIDEST_MODEL,
            "widest_model_md5": model_md5(WIDEST_MODEL),
        });
        if regenerate {
            let doc = json!({
                "bag": name,
                "about": "every output of the detector and widest_region components on this bag, in-process on the bag's clock (packages/widest_region/tests/replay.rs); regenerate with REPLAY_REGENERATE=1",
                "generated_with": generated_with,
                "outputs": outputs,
            });
            std::fs::write(&path, serde_json::to_string_pretty(&doc).unwrap() + "\n").unwrap();
            continue;
        }
        let text = std::fs::read_to_string(&path)
            .unwrap_or_else(|e| panic!("{}: {e} (REPLAY_REGENERATE=1 writes it)", path.display()));
        let expected: Value = serde_json::from_str(&text).unwrap();
        assert_eq!(
            expected["generated_with"], generated_with,
            "{name}: the expected outputs were made with other models; regenerate them"
        );
        let expected = expected["outputs"].as_array().unwrap();
        if expected.len() != outputs.len() {
            failures.push(format!(
                "{name}: {} outputs, expected {}",
                outputs.len(),
                expected.len()
            ));
        }
        for (got, want) in outputs.iter().zip(expected) {
            if got != want {
                failures.push(format!("{name}: got {got}, expected {want}"));
            }
        }
    }
    assert!(failures.is_empty(), "{}", failures.join("\n"));
}

#[test]
fn a_replay_is_deterministic() {
    let first = replay("ripe_near");
    let second = replay("ripe_near");
    assert_eq!(first, second);
}
