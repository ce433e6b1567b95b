//! Variations of a recorded stream for the component tests of the detector and of
//! widest_region (which pairs the same images): depth frames stamped apart from their colour
//! frames, and a robot moving in a fixed frame, as a lossy network and a moving base give.

use interfaces::geometry_msgs::msg::{Quaternion, Transform, TransformStamped, Vector3};
use interfaces::sensor_msgs::msg::Image;
use interfaces::std_msgs::msg::Header;
use interfaces::tf2_msgs::msg::TFMessage;
use node_runtime::clock::{from_nanos, to_nanos};
use node_runtime::harness::TopicMessage;

/// The depth topic of the bags in bags/.
pub const DEPTH_TOPIC: &str = "/camera/camera/aligned_depth_to_color/image_raw";
/// The fixed frame [`with_moving_robot`] adds above `odom`.
pub const FIXED_FRAME: &str = "world_test";

/// `messages` with every depth frame on [`DEPTH_TOPIC`] stamped `shift_ns` later.
pub fn shift_depth_stamps(messages: &[TopicMessage], shift_ns: i64) -> Vec<TopicMessage> {
    messages
        .iter()
        .cloned()
        .map(|mut m| {
            if m.topic == DEPTH_TOPIC
                && let Ok(mut img) = interfaces::cdr::from_bytes::<Image>(&m.cdr)
            {
                img.header.stamp = from_nanos(to_nanos(&img.header.stamp) + shift_ns);
                m.cdr = interfaces::cdr::to_vec(&img).expect("an image serializes");
            }
            m
        })
        .collect()
}

/// `messages` with one `/tf` message first that moves `odom` along x of [`FIXED_FRAME`] at
/// `speed` m/s, every 10 ms from 50 ms before `from_ns` to 250 ms after it.
pub fn with_moving_robot(messages: &[TopicMessage], from_ns: i64, speed: f64) -> Vec<TopicMessage> {
    let transforms = (0..30)
        .map(|i| {
            let t = from_ns - 50_000_000 + i * 10_000_000;
            TransformStamped {
                header: Header {
                    stamp: from_nanos(t),
                    frame_id: FIXED_FRAME.into(),
                },
                child_frame_id: "odom".into(),
                transform: Transform {
                    translation: Vector3 {
                        x: speed * (t - from_ns) as f64 * 1e-9,
                        y: 0.0,
                        z: 0.0,
                    },
                    rotation: Quaternion {
                        x: 0.0,
                        y: 0.0,
                        z: 0.0,
                        w: 1.0,
                    },
                },
            }
        })
        .collect();
    let tf = TopicMessage {
        topic: "/tf".into(),
        type_name: "tf2_msgs/msg/TFMessage".into(),
        time_ns: messages.first().map_or(from_ns, |m| m.time_ns),
        cdr: interfaces::cdr::to_vec(&TFMessage { transforms }).expect("TF serializes"),
    };
    std::iter::once(tf)
        .chain(messages.iter().cloned())
        .collect()
}
