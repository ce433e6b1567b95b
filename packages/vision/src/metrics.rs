//! The thesis's metrics, computed the way DESIGN.md defines them.
//!
//! - Tables 6.1 / 6.2: per class AP of detections with confidence ≥ 0.8, averaged over mask IoU
//!   thresholds 0.50:0.05:0.75, AP = area under the (monotone) precision–recall curve; mAP = mean
//!   over classes.
//! - COCO mask mAP@[.50:.95]: every detection (up to 100 per image), 101-point interpolated AP
//!   over IoU 0.50:0.05:0.95, mean over classes.
//! - Widest-region RMSE (Eq. 6-2): `N · sqrt(mean(dx² + dy²))` on normalised crop coordinates.

use crate::Mask;

/// IoU thresholds of Tables 6.1 / 6.2.
pub const THESIS_IOUS: [f64; 6] = [0.50, 0.55, 0.60, 0.65, 0.70, 0.75];
/// Confidence the thesis counts detections from.
pub const THESIS_MIN_SCORE: f32 = 0.8;

#[derive(Debug, Clone)]
pub struct Prediction {
    pub image: usize,
    pub class: usize,
    pub score: f32,
    pub mask: Mask,
}

#[derive(Debug, Clone)]
pub struct Truth {
    pub image: usize,
    pub class: usize,
    pub mask: Mask,
}

/// How AP integrates the precision–recall curve.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Integration {
    /// Exact area under the monotone envelope (VOC 2010+).
    AllPoints,
    /// COCO's 101 recall points.
    Coco101,
}

/// Precomputed IoUs of every prediction against the truths of its image.
pub struct Matcher<'a> {
    predictions: &'a [Prediction],
    truths: &'a [Truth],
    /// For each prediction: (truth index, IoU) for truths of its image with IoU > 0.
    overlaps: Vec<Vec<(usize, f64)>>,
}

impl<'a> Matcher<'a> {
    pub fn new(predictions: &'a [Prediction], truths: &'a [Truth]) -> Matcher<'a> {
        let mut by_image: std::collections::HashMap<usize, Vec<usize>> = Default::default();
        for (i, t) in truths.iter().enumerate() {
            by_image.entry(t.image).or_default().push(i);
        }
        let overlaps = predictions
            .iter()
            .map(|p| {
                by_image
                    .get(&p.image)
                    .into_iter()
                    .flatten()
                    .filter_map(|&t| {
                        let iou = p.mask.iou(&truths[t].mask);
                        (iou > 0.0).then_some((t, iou))
                    })
                    .collect()
            })
            .collect();
        Matcher {
            predictions,
            truths,
            overlaps,
        }
    }

    /// AP of one class at one IoU threshold; None when the class has no truth.
    pub fn average_precision(
        &self,
        class: usize,
        iou: f64,
        min_score: f32,
        max_per_image: usize,
        integration: Integration,
    ) -> Option<f64> {
        let gts = self.truths.iter().filter(|t| t.class == class).count();
        if gts == 0 {
            return None;
        }
        let order = self.ranked(class, min_score, max_per_image);
        let mut taken = vec![false; self.truths.len()];
        let (mut tp, mut fp) = (0usize, 0usize);
        let mut curve = Vec::with_capacity(order.len());
        for &i in &order {
            match self.best_match(i, class, iou, &mut taken) {
                Some(_) => tp += 1,
                None => fp += 1,
            }
            curve.push((tp as f64 / gts as f64, tp as f64 / (tp + fp) as f64));
        }
        Some(integrate(&curve, integration))
    }

    /// The predictions of `class` at `min_score` or more, best first, at most
    /// `max_per_image` of each image (COCO's per-image cap).
    fn ranked(&self, class: usize, min_score: f32, max_per_image: usize) -> Vec<usize> {
        let mut order: Vec<usize> = (0..self.predictions.len())
            .filter(|&i| {
                self.predictions[i].class == class && self.predictions[i].score >= min_score
            })
            .collect();
        order.sort_by(|&a, &b| {
            self.predictions[b]
                .score
                .total_cmp(&self.predictions[a].score)
        });
        let mut per_image: std::collections::HashMap<usize, usize> = Default::default();
        order.retain(|&i| {
            let n = per_image.entry(self.predictions[i].image).or_default();
            *n += 1;
            *n <= max_per_image
        });
        order
    }

    /// The best still-unmatched truth of `class` that prediction `i` overlaps by `iou` or
    /// more, marked taken.
    fn best_match(&self, i: usize, class: usize, iou: f64, taken: &mut [bool]) -> Option<usize> {
        let best = self.overlaps[i]
            .iter()
            .filter(|(t, o)| !taken[*t] && self.truths[*t].class == class && *o >= iou)
            .max_by(|a, b| a.1.total_cmp(&b.1))
            .map(|&(t, _)| t);
        if let Some(t) = best {
            taken[t] = true;
        }
        best
    }

    /// What [`Self::average_precision`] needs, per image: its kept predictions of `class` as
    /// (score, true positive) and its truths of the class. Matching never crosses images, so
    /// the AP of any multiset of images (a bootstrap resample) follows from this table alone.
    pub fn outcomes(
        &self,
        class: usize,
        iou: f64,
        min_score: f32,
        max_per_image: usize,
    ) -> ApTable {
        let mut per_image: std::collections::BTreeMap<usize, (Vec<(f32, bool)>, usize)> =
            Default::default();
        for t in self.truths.iter().filter(|t| t.class == class) {
            per_image.entry(t.image).or_default().1 += 1;
        }
        let mut taken = vec![false; self.truths.len()];
        for i in self.ranked(class, min_score, max_per_image) {
            let hit = self.best_match(i, class, iou, &mut taken).is_some();
            let p = &self.predictions[i];
            per_image.entry(p.image).or_default().0.push((p.score, hit));
        }
        ApTable { per_image }
    }

    /// Thesis AP of a class: mean over [`THESIS_IOUS`] at confidence ≥ 0.8.
    pub fn thesis_ap(&self, class: usize) -> Option<f64> {
        mean(THESIS_IOUS.iter().map(|&t| {
            self.average_precision(
                class,
                t,
                THESIS_MIN_SCORE,
                usize::MAX,
                Integration::AllPoints,
            )
        }))
    }

    /// COCO mask AP of a class over IoU 0.50:0.05:0.95.
    pub fn coco_ap(&self, class: usize) -> Option<f64> {
        mean((0..10).map(|k| {
            self.average_precision(class, 0.5 + 0.05 * k as f64, 0.0, 100, Integration::Coco101)
        }))
    }

    /// Confusion counts at confidence ≥ `min_score` and IoU ≥ `iou` (class-agnostic matching by
    /// score): `matrix[truth][predicted]`, where index `classes` is background (a prediction
    /// with no truth, or a truth nobody found).
    pub fn confusion(&self, classes: usize, min_score: f32, iou: f64) -> Vec<Vec<u32>> {
        let mut m = vec![vec![0u32; classes + 1]; classes + 1];
        let mut order: Vec<usize> = (0..self.predictions.len())
            .filter(|&i| self.predictions[i].score >= min_score)
            .collect();
        order.sort_by(|&a, &b| {
            self.predictions[b]
                .score
                .total_cmp(&self.predictions[a].score)
        });
        let mut taken = vec![false; self.truths.len()];
        for &i in &order {
            let best = self.overlaps[i]
                .iter()
                .filter(|(t, o)| !taken[*t] && *o >= iou)
                .max_by(|a, b| a.1.total_cmp(&b.1));
            let predicted = self.predictions[i].class.min(classes);
            match best {
                Some(&(t, _)) => {
                    taken[t] = true;
                    m[self.truths[t].class.min(classes)][predicted] += 1;
                }
                None => m[classes][predicted] += 1,
            }
        }
        for (t, truth) in self.truths.iter().enumerate() {
            if !taken[t] {
                m[truth.class.min(classes)][classes] += 1;
            }
        }
        m
    }
}

/// Per-image detection outcomes of one class at one IoU threshold ([`Matcher::outcomes`]).
#[derive(Debug, Clone)]
pub struct ApTable {
    per_image: std::collections::BTreeMap<usize, (Vec<(f32, bool)>, usize)>,
}

impl ApTable {
    /// The images it knows (with a truth or a prediction of the class).
    pub fn images(&self) -> impl Iterator<Item = usize> + '_ {
        self.per_image.keys().copied()
    }

    /// AP over `images`, a multiset (an image drawn twice counts twice); None without truths.
    pub fn ap(&self, images: &[usize], integration: Integration) -> Option<f64> {
        let mut scored: Vec<(f32, bool)> = Vec::new();
        let mut gts = 0usize;
        for i in images {
            if let Some((preds, n)) = self.per_image.get(i) {
                scored.extend_from_slice(preds);
                gts += n;
            }
        }
        if gts == 0 {
            return None;
        }
        scored.sort_by(|a, b| b.0.total_cmp(&a.0));
        let (mut tp, mut fp) = (0usize, 0usize);
        let curve: Vec<(f64, f64)> = scored
            .iter()
            .map(|&(_, hit)| {
                if hit {
                    tp += 1;
                } else {
                    fp += 1;
                }
                (tp as f64 / gts as f64, tp as f64 / (tp + fp) as f64)
            })
            .collect();
        Some(integrate(&curve, integration))
    }
}

fn mean(values: impl Iterator<Item = Option<f64>>) -> Option<f64> {
    let v: Vec<f64> = values.collect::<Option<Vec<f64>>>()?;
    (!v.is_empty()).then(|| v.iter().sum::<f64>() / v.len() as f64)
}

/// Area under a precision–recall curve given as (recall, precision) in detection order.
pub fn integrate(curve: &[(f64, f64)], integration: Integration) -> f64 {
    if curve.is_empty() {
        return 0.0;
    }
    // Monotone envelope: precision at recall r = best precision at any recall ≥ r.
    let mut envelope: Vec<(f64, f64)> = curve.to_vec();
    for i in (0..envelope.len().saturating_sub(1)).rev() {
        envelope[i].1 = envelope[i].1.max(envelope[i + 1].1);
    }
    match integration {
        Integration::AllPoints => {
            let mut area = 0.0;
            let mut last_recall = 0.0;
            for &(r, p) in &envelope {
                area += (r - last_recall) * p;
                last_recall = r;
            }
            area
        }
        Integration::Coco101 => {
            let mut sum = 0.0;
            for k in 0..=100 {
                let r = k as f64 / 100.0;
                if let Some(&(_, p)) = envelope.iter().find(|(rr, _)| *rr >= r - 1e-12) {
                    sum += p;
                }
            }
            sum / 101.0
        }
    }
}

/// Widest-region RMSE in pixels of an N × N crop (Eq. 6-2), on normalised coordinates.
pub fn widest_rmse(pairs: &[([f64; 2], [f64; 2])], crop_size: f64) -> Option<f64> {
    if pairs.is_empty() {
        return None;
    }
    let mse = pairs
        .iter()
        .map(|(p, t)| (p[0] - t[0]).powi(2) + (p[1] - t[1]).powi(2))
        .sum::<f64>()
        / pairs.len() as f64;
    Some(crop_size * mse.sqrt())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn square(x: u32, y: u32, s: u32) -> Mask {
        let px: Vec<(u32, u32)> = (y..y + s)
            .flat_map(|yy| (x..x + s).map(move |xx| (xx, yy)))
            .collect();
        Mask::from_pixels(&px)
    }

    #[test]
    fn perfect_detections_score_one_and_misses_lower_recall() {
        let truths = vec![
            Truth {
                image: 0,
                class: 0,
                mask: square(0, 0, 10),
            },
            Truth {
                image: 0,
                class: 0,
                mask: square(20, 0, 10),
            },
            Truth {
                image: 1,
                class: 1,
                mask: square(0, 0, 10),
            },
        ];
        let preds = vec![
            Prediction {
                image: 0,
                class: 0,
                score: 0.9,
                mask: square(0, 0, 10),
            },
            Prediction {
                image: 0,
                class: 0,
                score: 0.95,
                mask: square(20, 0, 10),
            },
            Prediction {
                image: 1,
                class: 1,
                score: 0.9,
                mask: square(0, 0, 10),
            },
        ];
        let m = Matcher::new(&preds, &truths);
        assert_eq!(m.thesis_ap(0), Some(1.0));
        assert_eq!(m.thesis_ap(1), Some(1.0));
        assert_eq!(m.thesis_ap(2), None);
        // Below the 0.8 confidence the thesis counts: one of two ripe truths found.
        let low = vec![
            Prediction {
                image: 0,
                class: 0,
                score: 0.9,
                mask: square(0, 0, 10),
            },
            Prediction {
                image: 0,
                class: 0,
                score: 0.5,
                mask: square(20, 0, 10),
            },
        ];
        let m = Matcher::new(&low, &truths);
        assert_eq!(m.thesis_ap(0), Some(0.5));
        assert!((m.coco_ap(0).unwrap() - 1.0).abs() < 1e-9);
    }

    #[test]
    fn the_outcome_table_gives_the_matchers_ap_and_counts_resampled_images() {
        // Image 0: a hit (0.9) and a false positive (0.95) over one truth; image 1: a miss.
        let truths = vec![
            Truth {
                image: 0,
                class: 0,
                mask: square(0, 0, 10),
            },
            Truth {
                image: 1,
                class: 0,
                mask: square(0, 0, 10),
            },
        ];
        let preds = vec![
            Prediction {
                image: 0,
                class: 0,
                score: 0.9,
                mask: square(0, 0, 10),
            },
            Prediction {
                image: 0,
                class: 0,
                score: 0.95,
                mask: square(40, 40, 10),
            },
        ];
        let m = Matcher::new(&preds, &truths);
        let table = m.outcomes(0, 0.5, 0.0, usize::MAX);
        let direct = m.average_precision(0, 0.5, 0.0, usize::MAX, Integration::AllPoints);
        assert_eq!(table.ap(&[0, 1], Integration::AllPoints), direct);
        assert_eq!(direct, Some(0.25));
        // Image 0 alone: recall 1 at precision 1/2; image 1 alone: no hit at all.
        assert_eq!(table.ap(&[0], Integration::AllPoints), Some(0.5));
        assert_eq!(table.ap(&[1], Integration::AllPoints), Some(0.0));
        // Image 0 twice is image 0 again (same ratios); an image without the class: None.
        assert_eq!(table.ap(&[0, 0], Integration::AllPoints), Some(0.5));
        assert_eq!(table.ap(&[7], Integration::AllPoints), None);
    }

    #[test]
    fn a_false_positive_ranked_first_halves_precision_and_iou_thresholds_bite() {
        let truths = vec![Truth {
            image: 0,
            class: 0,
            mask: square(0, 0, 10),
        }];
        let preds = vec![
            Prediction {
                image: 0,
                class: 0,
                score: 0.99,
                mask: square(50, 50, 10),
            },
            Prediction {
                image: 0,
                class: 0,
                score: 0.9,
                mask: square(0, 0, 10),
            },
        ];
        let m = Matcher::new(&preds, &truths);
        let ap = m
            .average_precision(0, 0.5, 0.8, usize::MAX, Integration::AllPoints)
            .unwrap();
        assert!((ap - 0.5).abs() < 1e-9);
        // A mask shifted by 3 px: IoU 70/130 ≈ 0.54, a hit at 0.50 only.
        let shifted = vec![Prediction {
            image: 0,
            class: 0,
            score: 0.9,
            mask: square(3, 0, 10),
        }];
        let m = Matcher::new(&shifted, &truths);
        assert_eq!(
            m.average_precision(0, 0.5, 0.8, usize::MAX, Integration::AllPoints),
            Some(1.0)
        );
        assert_eq!(
            m.average_precision(0, 0.6, 0.8, usize::MAX, Integration::AllPoints),
            Some(0.0)
        );
        assert!((m.thesis_ap(0).unwrap() - 1.0 / 6.0).abs() < 1e-9);
    }

    #[test]
    fn confusion_counts_classes_misses_and_ghosts() {
        let truths = vec![
            Truth {
                image: 0,
                class: 0,
                mask: square(0, 0, 10),
            },
            Truth {
                image: 0,
                class: 1,
                mask: square(20, 0, 10),
            },
            Truth {
                image: 0,
                class: 2,
                mask: square(40, 0, 10),
            },
        ];
        let preds = vec![
            Prediction {
                image: 0,
                class: 0,
                score: 0.9,
                mask: square(0, 0, 10),
            },
            Prediction {
                image: 0,
                class: 0,
                score: 0.9,
                mask: square(20, 0, 10),
            },
            Prediction {
                image: 0,
                class: 1,
                score: 0.9,
                mask: square(70, 70, 5),
            },
        ];
        let c = Matcher::new(&preds, &truths).confusion(3, 0.8, 0.5);
        assert_eq!(c[0][0], 1);
        assert_eq!(c[1][0], 1);
        assert_eq!(c[2][3], 1);
        assert_eq!(c[3][1], 1);
    }

    #[test]
    fn rmse_is_in_crop_pixels() {
        let r = widest_rmse(
            &[([0.5, 0.5], [0.5, 0.55]), ([0.1, 0.1], [0.1, 0.15])],
            224.0,
        )
        .unwrap();
        assert!((r - 11.2).abs() < 1e-9);
        assert_eq!(widest_rmse(&[], 224.0), None);
    }
}
