//! A rosbag2 MCAP recording as a source: the colour and (aligned) depth `sensor_msgs/Image`
//! topics, paired by header stamp, and the `CameraInfo` topic, read with the `mcap` crate
//! (profile `ros2`, schema encoding `ros2msg`, message encoding `cdr`).
//!
//! Accepted paths: a rosbag2 directory (its `metadata.yaml` names the `.mcap` files; without
//! one every `.mcap` in it is read in name order) or one `.mcap` file. The whole recording of
//! the three topics is held in memory (raw CDR), so it loops without re-reading the file.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use camera::{Pixels, decode_image, depth_m_to_mm};
use interfaces::sensor_msgs::msg::{CameraInfo, Image};

use crate::{DriverError, Frame, FrameError, Source, Streams};

pub const IMAGE_TYPE: &str = "sensor_msgs/msg/Image";
pub const CAMERA_INFO_TYPE: &str = "sensor_msgs/msg/CameraInfo";

/// Which topics to read and how colour and depth are paired.
#[derive(Debug, Clone, PartialEq)]
pub struct BagTopics {
    pub color: String,
    pub depth: String,
    pub camera_info: String,
    /// Largest colour-depth stamp difference still taken as one frame, seconds.
    pub sync_tolerance_s: f64,
}

impl Default for BagTopics {
    fn default() -> Self {
        BagTopics {
            color: "/camera/camera/color/image_raw".into(),
            depth: "/camera/camera/aligned_depth_to_color/image_raw".into(),
            camera_info: "/camera/camera/color/camera_info".into(),
            sync_tolerance_s: 0.015,
        }
    }
}

#[derive(Debug, Clone)]
struct Raw {
    log_time: u64,
    stamp_ns: i64,
    cdr: Vec<u8>,
}

#[derive(Debug)]
pub struct BagSource {
    path: PathBuf,
    topics: BagTopics,
    streams: Streams,
    color: Vec<Raw>,
    depth: Vec<Raw>,
    /// For each frame: (colour message, paired depth message).
    frames: Vec<(Option<usize>, Option<usize>)>,
    infos: Vec<(u64, CameraInfo)>,
    info_override: Option<CameraInfo>,
    /// What was odd in the recording (wrong types, undecodable messages, a truncated file).
    pub warnings: Vec<String>,
}

/// `(sec, nanosec)` of a CDR message that starts with a `std_msgs/Header`, without decoding
/// the rest; `None` when it is not little-endian CDR or too short.
pub fn header_stamp_ns(cdr: &[u8]) -> Option<i64> {
    if cdr.len() < 12 || cdr[0] != 0 || cdr[1] != 1 {
        return None;
    }
    let sec = i32::from_le_bytes(cdr[4..8].try_into().ok()?);
    let nanosec = u32::from_le_bytes(cdr[8..12].try_into().ok()?);
    Some(i64::from(sec) * 1_000_000_000 + i64::from(nanosec))
}

impl BagSource {
    pub fn open(
        path: &Path,
        topics: BagTopics,
        streams: Streams,
        info_override: Option<CameraInfo>,
    ) -> Result<BagSource, DriverError> {
        let bag_err = |message: String| DriverError::Bag {
            path: path.to_owned(),
            message,
        };
        let reader = bag::BagReader::open(path).map_err(|e| bag_err(e.to_string()))?;
        let present: Vec<String> = [&topics.color, &topics.depth, &topics.camera_info]
            .into_iter()
            .filter(|t| reader.topics().iter().any(|r| r.topic_metadata.name == **t))
            .cloned()
            .collect();
        let mut warnings = Vec::new();
        let (mut color, mut depth, mut infos) = (Vec::new(), Vec::new(), Vec::new());
        let mut wrong_type: BTreeMap<String, String> = BTreeMap::new();
        let mut undecodable: BTreeMap<String, usize> = BTreeMap::new();
        let filter = bag::ReadFilter {
            topics: Some(present),
            ..Default::default()
        };
        let messages = reader
            .messages(&filter)
            .map_err(|e| bag_err(e.to_string()))?;
        for message in messages {
            let message = match message {
                Ok(m) => m,
                Err(e) => {
                    // What was read before a damaged chunk still plays.
                    warnings.push(format!("read stopped: {e}"));
                    break;
                }
            };
            let topic = &*message.topic;
            let image = topic == topics.color || topic == topics.depth;
            let want = if image { IMAGE_TYPE } else { CAMERA_INFO_TYPE };
            if &*message.type_name != want {
                wrong_type.insert(topic.to_owned(), message.type_name.to_string());
                continue;
            }
            let Some(stamp_ns) = header_stamp_ns(&message.data) else {
                *undecodable.entry(topic.to_owned()).or_default() += 1;
                continue;
            };
            let raw = Raw {
                log_time: message.log_time,
                stamp_ns,
                cdr: message.data,
            };
            if !image {
                match interfaces::cdr::from_bytes::<CameraInfo>(&raw.cdr) {
                    Ok(info) => infos.push((raw.log_time, info)),
                    Err(_) => *undecodable.entry(topic.to_owned()).or_default() += 1,
                }
            } else if topic == topics.color {
                color.push(raw);
            } else {
                depth.push(raw);
            }
        }
        for (topic, found) in &wrong_type {
            warnings.push(format!(
                "{topic} is {found}, expected {}: ignored",
                if *topic == topics.camera_info {
                    CAMERA_INFO_TYPE
                } else {
                    IMAGE_TYPE
                }
            ));
        }
        for (topic, n) in &undecodable {
            warnings.push(format!(
                "{topic}: {n} messages are not little-endian CDR: ignored"
            ));
        }
        let problems = || {
            if warnings.is_empty() {
                String::new()
            } else {
                format!(" ({})", warnings.join("; "))
            }
        };
        if streams.color && color.is_empty() {
            return Err(bag_err(format!(
                "no {IMAGE_TYPE} messages on the colour topic {}{}",
                topics.color,
                problems()
            )));
        }
        if streams.depth && depth.is_empty() {
            return Err(bag_err(format!(
                "no {IMAGE_TYPE} messages on the depth topic {} (set enable_depth false for colour only){}",
                topics.depth,
                problems()
            )));
        }
        if infos.is_empty() && info_override.is_none() {
            return Err(bag_err(format!(
                "no {CAMERA_INFO_TYPE} on {} and no `intrinsics` file: nothing can be published without camera_info{}",
                topics.camera_info,
                problems()
            )));
        }
        color.sort_by_key(|r| r.log_time);
        depth.sort_by_key(|r| r.log_time);
        infos.sort_by_key(|(t, _)| *t);
        let frames = if streams.color {
            let tolerance = (topics.sync_tolerance_s * 1e9) as i64;
            let mut by_stamp: Vec<(i64, usize)> = depth
                .iter()
                .enumerate()
                .map(|(i, r)| (r.stamp_ns, i))
                .collect();
            by_stamp.sort();
            (0..color.len())
                .map(|i| {
                    let d = streams
                        .depth
                        .then(|| nearest(&by_stamp, color[i].stamp_ns, tolerance))
                        .flatten();
                    (Some(i), d)
                })
                .collect()
        } else {
            (0..depth.len()).map(|i| (None, Some(i))).collect()
        };
        Ok(BagSource {
            path: path.to_owned(),
            topics,
            streams,
            color,
            depth,
            frames,
            infos,
            info_override,
            warnings,
        })
    }

    fn info_at(&self, log_time: u64) -> Option<CameraInfo> {
        if let Some(info) = &self.info_override {
            return Some(info.clone());
        }
        // The last one recorded before the frame; the first frame may precede its camera_info
        // by a little, so fall back to the first.
        let i = self.infos.partition_point(|(t, _)| *t <= log_time);
        self.infos
            .get(i.saturating_sub(1))
            .map(|(_, info)| info.clone())
    }
}

/// Index of the depth message whose stamp is nearest `stamp` within `tolerance` ns.
fn nearest(by_stamp: &[(i64, usize)], stamp: i64, tolerance: i64) -> Option<usize> {
    let i = by_stamp.partition_point(|(s, _)| *s < stamp);
    [i.checked_sub(1), Some(i)]
        .into_iter()
        .flatten()
        .filter_map(|j| by_stamp.get(j))
        .map(|(s, idx)| ((s - stamp).abs(), *idx))
        .filter(|(d, _)| *d <= tolerance)
        .min()
        .map(|(_, idx)| idx)
}

fn decode(topic: &str, raw: &Raw) -> Result<camera::DecodedImage, FrameError> {
    let image: Image =
        interfaces::cdr::from_bytes(&raw.cdr).map_err(|e| FrameError::BadMessage {
            topic: topic.to_owned(),
            message: e.to_string(),
        })?;
    Ok(decode_image(&image)?)
}

impl Source for BagSource {
    fn len(&self) -> usize {
        self.frames.len()
    }

    fn describe(&self) -> String {
        format!(
            "rosbag2 {} ({} frames: {} colour, {} depth, {} camera_info messages{})",
            self.path.display(),
            self.frames.len(),
            self.color.len(),
            self.depth.len(),
            self.infos.len(),
            if self.warnings.is_empty() {
                String::new()
            } else {
                format!("; {}", self.warnings.join("; "))
            }
        )
    }

    fn load(&mut self, index: usize) -> Result<Frame, FrameError> {
        let (ci, di) = self.frames[index];
        let lead = ci.map(|i| &self.color[i]).or(di.map(|i| &self.depth[i]));
        let lead = lead.expect("every frame has a colour or a depth message");
        let log_time = lead.log_time;
        let name = format!(
            "{} message at {:.3} s",
            if ci.is_some() {
                &self.topics.color
            } else {
                &self.topics.depth
            },
            log_time as f64 * 1e-9
        );
        let mut size = None;
        let rgb = match ci {
            Some(i) => {
                let img = decode(&self.topics.color, &self.color[i])?;
                size = Some((img.width, img.height));
                match img.pixels {
                    Pixels::Rgb8(rgb) => rgb,
                    _ => {
                        return Err(FrameError::BadMessage {
                            topic: self.topics.color.clone(),
                            message: format!(
                                "colour encoding {} (rgb8 or bgr8 expected)",
                                img.encoding.as_ros()
                            ),
                        });
                    }
                }
            }
            None => Vec::new(),
        };
        let depth_mm = if self.streams.depth {
            let Some(i) = di else {
                return Err(FrameError::NoDepthMatch {
                    tolerance_s: self.topics.sync_tolerance_s,
                });
            };
            let img = decode(&self.topics.depth, &self.depth[i])?;
            let Pixels::DepthM(metres) = img.pixels else {
                return Err(FrameError::BadMessage {
                    topic: self.topics.depth.clone(),
                    message: format!(
                        "depth encoding {} (16UC1 or 32FC1 expected)",
                        img.encoding.as_ros()
                    ),
                });
            };
            if let Some((w, h)) = size
                && (w, h) != (img.width, img.height)
            {
                return Err(FrameError::DepthSize {
                    depth_width: img.width,
                    depth_height: img.height,
                    width: w,
                    height: h,
                });
            }
            size = Some((img.width, img.height));
            // 16UC1 comes back exactly; 32FC1 metres are rounded to millimetres.
            metres
                .iter()
                .map(|&m| depth_m_to_mm(m, 0.0, 65.535))
                .collect()
        } else {
            Vec::new()
        };
        let info = self
            .info_at(log_time)
            .ok_or(FrameError::MissingCameraInfo)?;
        let (width, height) = size.unwrap_or((0, 0));
        Ok(Frame {
            index,
            name,
            time: log_time as f64 * 1e-9,
            width,
            height,
            rgb,
            depth_mm,
            info,
        })
    }
}
