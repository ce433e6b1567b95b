//! Decoding the instance-segmentation ONNX layouts of ultralytics exports.
//!
//! - YOLOv8 / YOLO11 `-seg`: `output0 [1, 4 + nc + 32, N]` (cx, cy, w, h in input pixels, nc
//!   class scores after sigmoid, 32 mask coefficients) and `output1 [1, 32, S/4, S/4]`
//!   prototypes; class-aware NMS follows (ultralytics' `non_max_suppression`).
//! - YOLO26 end-to-end (`nms=False` export): `output0 [1, K, 6 + 32]` (x1, y1, x2, y2, score,
//!   class, coefficients), already de-duplicated.
//!
//! A mask is the sigmoid of coefficients · prototypes, sampled bilinearly at each image pixel
//! inside the instance's box and cut at 0.5 (logit 0), as ultralytics' `process_mask` does.

use crate::letterbox::Letterbox;
use crate::{Mask, VisionError};

/// Number of prototype masks in every ultralytics segmentation head.
pub const MASK_COEFFICIENTS: usize = 32;

#[derive(Debug, Clone, Copy, PartialEq)]
pub struct DecodeConfig {
    /// Keep candidates whose best class score reaches this.
    pub confidence: f32,
    /// NMS overlap above which the lower-scored box of the same class goes.
    pub iou: f32,
    pub max_detections: usize,
}

impl Default for DecodeConfig {
    fn default() -> Self {
        // ultralytics' predict defaults.
        DecodeConfig {
            confidence: 0.25,
            iou: 0.7,
            max_detections: 300,
        }
    }
}

/// The head layout, read off the output shapes.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Layout {
    /// `[1, 4 + nc + 32, N]` plus prototypes; needs NMS.
    Anchors { classes: usize, anchors: usize },
    /// `[1, K, 6 + 32]` plus prototypes; no NMS.
    EndToEnd { detections: usize },
}

/// One instance in image coordinates.
#[derive(Debug, Clone, PartialEq)]
pub struct Instance {
    pub class_id: usize,
    pub score: f32,
    /// x, y, width, height in image pixels (clipped to the image).
    pub bbox: [f64; 4],
    pub mask: Mask,
}

/// Works out the layout from the two outputs' shapes; `classes` (from the model's metadata)
/// disambiguates when given.
pub fn layout(
    predictions: &[i64],
    prototypes: &[i64],
    classes: Option<usize>,
) -> Result<Layout, VisionError> {
    if prototypes.len() != 4 || prototypes[0] != 1 || prototypes[1] != MASK_COEFFICIENTS as i64 {
        return Err(VisionError::Layout(format!(
            "prototypes must be [1, 32, H, W], the model gives {prototypes:?}"
        )));
    }
    if predictions.len() != 3 || predictions[0] != 1 {
        return Err(VisionError::Layout(format!(
            "predictions must be [1, C, N], the model gives {predictions:?}"
        )));
    }
    let (a, b) = (predictions[1] as usize, predictions[2] as usize);
    if b == 6 + MASK_COEFFICIENTS && a != 4 + MASK_COEFFICIENTS + classes.unwrap_or(usize::MAX) {
        return Ok(Layout::EndToEnd { detections: a });
    }
    if a <= 4 + MASK_COEFFICIENTS {
        return Err(VisionError::Layout(format!(
            "predictions {predictions:?} leave no class scores (need 4 + classes + 32 rows)"
        )));
    }
    let nc = a - 4 - MASK_COEFFICIENTS;
    if let Some(expected) = classes
        && expected != nc
    {
        return Err(VisionError::Layout(format!(
            "the model's metadata names {expected} classes, its head has {nc}"
        )));
    }
    Ok(Layout::Anchors {
        classes: nc,
        anchors: b,
    })
}

struct Candidate {
    class_id: usize,
    score: f32,
    /// x1, y1, x2, y2 in model-input pixels.
    corners: [f32; 4],
    coefficients: [f32; MASK_COEFFICIENTS],
}

fn overlap(a: &[f32; 4], b: &[f32; 4]) -> f32 {
    let iw = (a[2].min(b[2]) - a[0].max(b[0])).max(0.0);
    let ih = (a[3].min(b[3]) - a[1].max(b[1])).max(0.0);
    let inter = iw * ih;
    let union = (a[2] - a[0]) * (a[3] - a[1]) + (b[2] - b[0]) * (b[3] - b[1]) - inter;
    if union <= 0.0 { 0.0 } else { inter / union }
}

/// Decodes one image's outputs (batch 1) into instances with masks at image resolution.
pub fn decode(
    predictions: (&[i64], &[f32]),
    prototypes: (&[i64], &[f32]),
    classes: Option<usize>,
    letterbox: &Letterbox,
    config: &DecodeConfig,
) -> Result<Vec<Instance>, VisionError> {
    let kind = layout(predictions.0, prototypes.0, classes)?;
    let expected: i64 = predictions.0.iter().product();
    if predictions.1.len() != expected as usize
        || prototypes.1.len() != prototypes.0.iter().product::<i64>() as usize
    {
        return Err(VisionError::Layout(
            "output sizes disagree with their shapes".into(),
        ));
    }
    let p = predictions.1;
    let mut candidates = Vec::new();
    match kind {
        Layout::Anchors { classes, anchors } => {
            let at = |row: usize, i: usize| p[row * anchors + i];
            for i in 0..anchors {
                let (mut best, mut class_id) = (f32::MIN, 0);
                for c in 0..classes {
                    let s = at(4 + c, i);
                    if s > best {
                        (best, class_id) = (s, c);
                    }
                }
                if best < config.confidence || !best.is_finite() {
                    continue;
                }
                let (cx, cy, w, h) = (at(0, i), at(1, i), at(2, i), at(3, i));
                let mut coefficients = [0.0; MASK_COEFFICIENTS];
                for (k, c) in coefficients.iter_mut().enumerate() {
                    *c = at(4 + classes + k, i);
                }
                candidates.push(Candidate {
                    class_id,
                    score: best,
                    corners: [cx - w / 2.0, cy - h / 2.0, cx + w / 2.0, cy + h / 2.0],
                    coefficients,
                });
            }
            candidates.sort_by(|a, b| b.score.total_cmp(&a.score));
            let mut kept: Vec<Candidate> = Vec::new();
            for c in candidates {
                if kept.len() >= config.max_detections {
                    break;
                }
                if kept.iter().all(|k| {
                    k.class_id != c.class_id || overlap(&k.corners, &c.corners) <= config.iou
                }) {
                    kept.push(c);
                }
            }
            candidates = kept;
        }
        Layout::EndToEnd { detections } => {
            let stride = 6 + MASK_COEFFICIENTS;
            for i in 0..detections {
                let row = &p[i * stride..(i + 1) * stride];
                if row[4] < config.confidence || !row[4].is_finite() {
                    continue;
                }
                let mut coefficients = [0.0; MASK_COEFFICIENTS];
                coefficients.copy_from_slice(&row[6..]);
                candidates.push(Candidate {
                    class_id: row[5].max(0.0) as usize,
                    score: row[4],
                    corners: [row[0], row[1], row[2], row[3]],
                    coefficients,
                });
            }
            candidates.sort_by(|a, b| b.score.total_cmp(&a.score));
            candidates.truncate(config.max_detections);
        }
    }
    let (ph, pw) = (prototypes.0[2] as usize, prototypes.0[3] as usize);
    let proto_scale = pw as f64 / letterbox.size as f64;
    let (iw, ih) = (letterbox.image_width as f64, letterbox.image_height as f64);
    let mut out = Vec::with_capacity(candidates.len());
    for c in candidates {
        let (x1, y1) = letterbox.to_image(c.corners[0] as f64, c.corners[1] as f64);
        let (x2, y2) = letterbox.to_image(c.corners[2] as f64, c.corners[3] as f64);
        let (x1, y1, x2, y2) = (
            x1.clamp(0.0, iw),
            y1.clamp(0.0, ih),
            x2.clamp(0.0, iw),
            y2.clamp(0.0, ih),
        );
        if x2 - x1 < 1.0 || y2 - y1 < 1.0 {
            continue;
        }
        // The logit map over the prototypes, only where the box reaches (plus a margin).
        let (bx0, by0) = letterbox.to_input(x1, y1);
        let (bx1, by1) = letterbox.to_input(x2, y2);
        let gx0 = ((bx0 * proto_scale).floor() as isize - 1).max(0) as usize;
        let gy0 = ((by0 * proto_scale).floor() as isize - 1).max(0) as usize;
        let gx1 = ((bx1 * proto_scale).ceil() as usize + 1).min(pw - 1);
        let gy1 = ((by1 * proto_scale).ceil() as usize + 1).min(ph - 1);
        let (gw, gh) = (gx1 - gx0 + 1, gy1 - gy0 + 1);
        let mut logits = vec![0.0f32; gw * gh];
        for (k, &coef) in c.coefficients.iter().enumerate() {
            let plane = &prototypes.1[k * ph * pw..(k + 1) * ph * pw];
            for gy in 0..gh {
                let src = &plane[(gy0 + gy) * pw + gx0..(gy0 + gy) * pw + gx0 + gw];
                let dst = &mut logits[gy * gw..(gy + 1) * gw];
                for (d, s) in dst.iter_mut().zip(src) {
                    *d += coef * s;
                }
            }
        }
        let sample = |u: f64, v: f64| -> f32 {
            // Prototype cell centres sit at (i + 0.5) / proto_scale in input pixels.
            let gx = (u * proto_scale - 0.5).clamp(gx0 as f64, gx1 as f64) - gx0 as f64;
            let gy = (v * proto_scale - 0.5).clamp(gy0 as f64, gy1 as f64) - gy0 as f64;
            let (i0, j0) = (gx.floor() as usize, gy.floor() as usize);
            let (i1, j1) = ((i0 + 1).min(gw - 1), (j0 + 1).min(gh - 1));
            let (fx, fy) = ((gx - i0 as f64) as f32, (gy - j0 as f64) as f32);
            let a = logits[j0 * gw + i0] + (logits[j0 * gw + i1] - logits[j0 * gw + i0]) * fx;
            let b = logits[j1 * gw + i0] + (logits[j1 * gw + i1] - logits[j1 * gw + i0]) * fx;
            a + (b - a) * fy
        };
        let (px0, py0) = (x1.floor() as u32, y1.floor() as u32);
        let px1 = (x2.ceil() as u32).min(letterbox.image_width);
        let py1 = (y2.ceil() as u32).min(letterbox.image_height);
        let mut pixels = Vec::new();
        for y in py0..py1 {
            for x in px0..px1 {
                let (cx, cy) = (x as f64 + 0.5, y as f64 + 0.5);
                if cx < x1 || cx > x2 || cy < y1 || cy > y2 {
                    continue;
                }
                let (u, v) = letterbox.to_input(cx, cy);
                if sample(u, v) > 0.0 {
                    pixels.push((x, y));
                }
            }
        }
        out.push(Instance {
            class_id: c.class_id,
            score: c.score,
            bbox: [x1, y1, x2 - x1, y2 - y1],
            mask: Mask::from_pixels(&pixels),
        });
    }
    Ok(out)
}

/// Class names from ultralytics' `names` metadata (`{0: 'ripe', 1: 'unripe', 2: 'affected'}`).
pub fn parse_names(metadata: &str) -> Result<Vec<String>, VisionError> {
    let body = metadata
        .trim()
        .trim_start_matches('{')
        .trim_end_matches('}');
    let mut names: Vec<(usize, String)> = Vec::new();
    for entry in body.split(',').map(str::trim).filter(|e| !e.is_empty()) {
        let (key, value) = entry
            .split_once(':')
            .ok_or_else(|| VisionError::Layout(format!("names metadata entry {entry:?}")))?;
        let index: usize = key
            .trim()
            .parse()
            .map_err(|_| VisionError::Layout(format!("names metadata key {key:?}")))?;
        let value = value
            .trim()
            .trim_matches(|c| c == '\'' || c == '"')
            .to_string();
        names.push((index, value));
    }
    names.sort();
    if names.is_empty() || names.iter().enumerate().any(|(i, (k, _))| i != *k) {
        return Err(VisionError::Layout(format!(
            "names metadata {metadata:?} is not a dense 0..n map"
        )));
    }
    Ok(names.into_iter().map(|(_, v)| v).collect())
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A synthetic head: one anchor per box, prototypes that are 1 inside a square.
    fn head(
        boxes: &[([f32; 4], usize, f32)],
        nc: usize,
        size: usize,
    ) -> (Vec<i64>, Vec<f32>, Vec<i64>, Vec<f32>) {
        let n = boxes.len();
        let rows = 4 + nc + MASK_COEFFICIENTS;
        let mut p = vec![0.0f32; rows * n];
        for (i, (b, class, score)) in boxes.iter().enumerate() {
            for (r, v) in b.iter().enumerate() {
                p[r * n + i] = *v;
            }
            p[(4 + class) * n + i] = *score;
            // Coefficient 0 = 1: the mask is prototype 0.
            p[(4 + nc) * n + i] = 1.0;
        }
        let g = size / 4;
        let mut protos = vec![-1.0f32; MASK_COEFFICIENTS * g * g];
        for y in 0..g {
            for x in 0..g {
                if (4..12).contains(&x) && (4..12).contains(&y) {
                    protos[y * g + x] = 1.0;
                }
            }
        }
        (
            vec![1, rows as i64, n as i64],
            p,
            vec![1, 32, g as i64, g as i64],
            protos,
        )
    }

    #[test]
    fn a_box_decodes_to_its_mask_in_image_pixels() {
        let lb = Letterbox::new(64, 64, 64);
        // Box centred on the square of prototype cells 4..12 (input pixels 16..48).
        let (ps, p, qs, q) = head(&[([32.0, 32.0, 40.0, 40.0], 1, 0.9)], 3, 64);
        let out = decode((&ps, &p), (&qs, &q), Some(3), &lb, &DecodeConfig::default()).unwrap();
        assert_eq!(out.len(), 1);
        assert_eq!(out[0].class_id, 1);
        let area = out[0].mask.area();
        assert!((900..=1200).contains(&area), "area {area}");
        assert!(out[0].mask.contains(32, 32) && !out[0].mask.contains(10, 10));
    }

    #[test]
    fn nms_keeps_the_best_of_overlapping_boxes_of_one_class_only() {
        let lb = Letterbox::new(64, 64, 64);
        let (ps, p, qs, q) = head(
            &[
                ([32.0, 32.0, 20.0, 20.0], 0, 0.8),
                ([33.0, 32.0, 20.0, 20.0], 0, 0.9),
                ([33.0, 32.0, 20.0, 20.0], 2, 0.7),
                ([10.0, 10.0, 4.0, 4.0], 0, 0.1),
            ],
            3,
            64,
        );
        let out = decode((&ps, &p), (&qs, &q), Some(3), &lb, &DecodeConfig::default()).unwrap();
        assert_eq!(out.len(), 2);
        assert_eq!((out[0].class_id, out[0].score), (0, 0.9));
        assert_eq!(out[1].class_id, 2);
    }

    #[test]
    fn wrong_shapes_and_class_counts_are_layout_errors() {
        assert!(layout(&[1, 39, 2100], &[1, 32, 80, 80], Some(3)).is_ok());
        assert!(layout(&[1, 39, 2100], &[1, 32, 80, 80], Some(4)).is_err());
        assert!(layout(&[1, 30, 2100], &[1, 32, 80, 80], None).is_err());
        assert!(layout(&[1, 39, 2100], &[1, 16, 80, 80], None).is_err());
        assert!(layout(&[39, 2100], &[1, 32, 80, 80], None).is_err());
        assert_eq!(
            layout(&[1, 300, 38], &[1, 32, 80, 80], Some(3)).unwrap(),
            Layout::EndToEnd { detections: 300 }
        );
    }

    #[test]
    fn names_metadata_parses() {
        assert_eq!(
            parse_names("{0: 'ripe', 1: 'unripe', 2: 'affected'}").unwrap(),
            vec!["ripe", "unripe", "affected"]
        );
        assert!(parse_names("{1: 'a'}").is_err());
        assert!(parse_names("nonsense").is_err());
    }
}
