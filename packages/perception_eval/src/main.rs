//! Perception evaluation on seeded simulated test scenes the training never saw, printing ours
//! beside the thesis's. Seeds have roles: 1, 2, 21, 31 and 41 trained the models (`sim_export`), 1000
//! is the validation worlds (model choices are made there), 3000, the
//! default, the test worlds: as many scenes as hold 500 berries, with 95 % bootstrap
//! intervals over scenes (mAP, and the paired RGB-D − RGB difference) and over berries (RMSE):
//!
//! - Table 6.1: AP per class (confidence ≥ 0.8, mask IoU 0.50:0.05:0.75), RGB vs RGB-D;
//! - Table 6.2: mAP, and COCO mask mAP@[.50:.95];
//! - Table 6.3: widest-region RMSE standalone (ground-truth masks and boxes);
//! - Table 6.4: the four pipelines (RGB / RGB-D detector × ContourMax / regressor);
//! - confusion matrices as PNG (thesis Fig. 6.1).
//!
//! `perception_eval bench` prints the speed figures: detector end to end (an Image message in →
//! the StrawberryDetectionArray CDR bytes out) and widest-region crops per second.
//!
//!     cargo run --release -p perception_eval -- tables
//!     cargo run --release -p perception_eval -- tables --seed 1000 --out target/validation
//!     cargo run --release -p perception_eval -- bench --frames 50

mod figures;

use std::path::PathBuf;
use std::time::{Duration, Instant};

use anyhow::Context;
use clap::{Parser, Subcommand};
use detector::{Detector, Frame};
use image::RgbImage;
use rand::rngs::StdRng;
use rand::{Rng, SeedableRng};
use sim::Sim;
use sim::look::Appearance;
use sim::world::WorldParams;
use vision::Mask;
use vision::metrics::{Matcher, Prediction, THESIS_MIN_SCORE, Truth, widest_rmse};
use vision::widest::{CROP_SIZE, ExpandedBox, contour_max_of_mask};
use vision::yolo::DecodeConfig;
use widest_region::Regressor;

use vision::CLASS_NAMES as CLASSES;

#[derive(Parser, Debug)]
#[command(about = "Thesis Tables 6.1-6.4 on simulated test scenes, and the perception speed bench")]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(clap::Args, Debug, Clone)]
struct Models {
    /// The RGB model (thesis: MaskRCNN): the RGB-D model's architecture, data and training,
    /// without depth; the one an RGB-only camera deploys.
    #[arg(long, default_value = "models/detector/strawberry_rgb.onnx")]
    rgb_model: PathBuf,
    /// The RGB-D model (thesis: MaskRCNN-D), the detector node's default.
    #[arg(long, default_value = "models/detector/strawberry_rgbd.onnx")]
    rgbd_model: PathBuf,
    /// A third model reported beside the two: by default the previous RGB-D model, trained on
    /// the fixed look only (`sim::look`).
    #[arg(long, default_value = "models/detector/strawberry_rgbd_fixed.onnx")]
    reference_model: Option<PathBuf>,
    /// What the tables call the third model (name it when `--reference-model` is another).
    #[arg(long, default_value = "RGB-D fixed look")]
    reference_name: String,
    #[arg(long, default_value = "models/widest_region/widest_region.onnx")]
    regressor: PathBuf,
}

#[derive(clap::Args, Debug, Clone)]
struct Scenes {
    /// Seed of the test worlds. Seeds have roles: 1, 2, 21, 31 and 41 trained the models
    /// (`sim_export`), 1000 is validation (every model choice is made on it), 3000 is the
    /// test set reported once.
    #[arg(long, default_value_t = TEST_SEED)]
    seed: u64,
    /// At least this many test scenes (one world and one view each)...
    #[arg(long, default_value_t = 0)]
    scenes: u32,
    /// ...and at least this many ground-truth berries in them.
    #[arg(long, default_value_t = 500)]
    min_berries: u32,
    #[arg(long, default_value_t = 3)]
    plants_per_row: u32,
    #[arg(long, default_value_t = 0.3)]
    occlusion: f64,
    #[arg(long, default_value_t = 1.0)]
    light: f64,
    /// The worlds' look (`sim::look`): fixed (the default world's; every committed model saw it),
    /// randomised (the training ranges of domain randomisation) or shifted (the held-out
    /// ranges: the appearance-shifted test set). Randomised and shifted frames also get the
    /// camera's exposure, white balance, blur, JPEG and depth holes.
    #[arg(long, default_value = "fixed")]
    appearance: Appearance,
}

#[derive(Subcommand, Debug)]
enum Command {
    /// Tables 6.1-6.4 and the confusion matrices.
    Tables {
        #[command(flatten)]
        models: Models,
        #[command(flatten)]
        scenes: Scenes,
        /// Where the confusion-matrix PNGs and the JSON summary go.
        #[arg(long, default_value = "packages/perception_eval/docs")]
        out: PathBuf,
    },
    /// Speed: detector end to end per frame, widest-region crops per second.
    Bench {
        #[command(flatten)]
        models: Models,
        #[arg(long, default_value_t = 40)]
        frames: u32,
        #[arg(long, default_value_t = TEST_SEED)]
        seed: u64,
        /// Python with ultralytics (`.venv-train/bin/python`): also time the same ONNX models
        /// through ultralytics' own predictor on the same frames and print our speed as a ratio.
        #[arg(long)]
        python: Option<PathBuf>,
    },
    /// False detections on berry-free views (foliage, gutter, background, ground) near the
    /// berries (camera 22-30 cm away, inside the RGB-D models' 30 cm depth clip) and beyond it
    /// (35-60 cm), per image, with 95 % bootstrap intervals.
    FalseDetections {
        #[command(flatten)]
        models: Models,
        /// Berry-free views of each distance group.
        #[arg(long, default_value_t = 100)]
        views: u32,
        #[arg(long, default_value_t = TEST_SEED)]
        seed: u64,
        /// Confidence a detection needs to count (the detector node's default; the thesis's
        /// tables use 0.8).
        #[arg(long, default_value_t = 0.5)]
        confidence: f32,
        /// The worlds' look, as for `tables`.
        #[arg(long, default_value = "fixed")]
        appearance: Appearance,
    },
}

/// The test worlds' seed (see [`Scenes::seed`]).
const TEST_SEED: u64 = 3000;
/// Bootstrap resamples of the test scenes for the 95 % intervals.
const RESAMPLES: usize = 1000;

/// One ground-truth berry of a test scene.
struct GtBerry {
    class: usize,
    mask: Mask,
    bbox: [f64; 4],
    /// Widest region of the full silhouette (image pixels), when it projects inside the crop.
    widest: Option<[f64; 2]>,
}

struct Scene {
    rgb: RgbImage,
    depth_m: Vec<f32>,
    truths: Vec<GtBerry>,
}

/// A rendered frame as the camera delivers it: under a randomised look with the camera's
/// effects (drawn from `seed`), depth in whole millimetres, NaN where there is none.
fn captured(
    mut frame: sim::render::Frame,
    appearance: Appearance,
    seed: u64,
) -> anyhow::Result<(RgbImage, Vec<f32>)> {
    let mut rgb = RgbImage::from_raw(frame.width as u32, frame.height as u32, frame.rgb)
        .context("frame size")?;
    let mut rng = StdRng::seed_from_u64(seed ^ 0xc0ffee);
    if let Some(effects) = sim::look::CameraEffects::draw(&mut rng, appearance) {
        effects.apply(&mut rgb, &mut frame.depth)?;
    }
    Ok((rgb, as_sent(&frame.depth)))
}

/// Depth as the camera driver sends it: whole millimetres, 0 (here NaN) = none.
fn as_sent(depth: &[f32]) -> Vec<f32> {
    depth
        .iter()
        .map(|&d| {
            if d.is_finite() && d > 0.0 && d < 65.0 {
                (d * 1000.0).round() / 1000.0
            } else {
                f32::NAN
            }
        })
        .collect()
}

fn render_scenes(s: &Scenes) -> anyhow::Result<Vec<Scene>> {
    let params = WorldParams {
        plants_per_row: s.plants_per_row,
        occlusion: s.occlusion,
        light: s.light,
        appearance: s.appearance,
        ..Default::default()
    };
    params.validate().map_err(anyhow::Error::msg)?;
    let bar = indicatif::ProgressBar::new_spinner().with_message("rendering test scenes");
    let mut rng = StdRng::seed_from_u64(s.seed);
    let mut scenes = Vec::new();
    let mut world = 0u64;
    let berries = |scenes: &[Scene]| scenes.iter().map(|sc| sc.truths.len()).sum::<usize>();
    while scenes.len() < s.scenes as usize || berries(&scenes) < s.min_berries as usize {
        let world_seed = s.seed.wrapping_mul(1_000_003).wrapping_add(world);
        world += 1;
        let mut sim = Sim::new(world_seed, &params)?;
        let n = sim.world.berries.len();
        let berry = sim.world.berries[rng.random_range(0..n)].clone();
        let rho = rng.random_range(0.22..0.32);
        let Some(q) = sim.facing(berry.widest_centre(), rho) else {
            continue;
        };
        sim.set_arm_positions(&q);
        let frame = sim.render()?;
        let instances = sim::export::instances(&sim, &frame)?;
        let pixels = sim::export::berry_pixels(&sim, &frame);
        let truths = instances
            .iter()
            .filter(|i| i.polygon.len() >= 3)
            .map(|inst| {
                let mask = Mask::from_pixels(pixels.get(&inst.berry).map_or(&[][..], |v| v));
                let bbox = inst.bbox.map(|v| v as f64);
                let widest = inst.widest.filter(|w| {
                    let n = ExpandedBox::of(bbox).normalise(*w);
                    (0.0..=1.0).contains(&n[0]) && (0.0..=1.0).contains(&n[1])
                });
                GtBerry {
                    class: inst.class as usize,
                    mask,
                    bbox,
                    widest,
                }
            })
            .collect();
        let (rgb, depth_m) = captured(frame, s.appearance, world_seed)?;
        scenes.push(Scene {
            rgb,
            depth_m,
            truths,
        });
        bar.inc(1);
    }
    bar.finish_and_clear();
    Ok(scenes)
}

/// Detections of one model on every scene: (scene, class, score, mask, bbox).
struct Detected {
    name: String,
    predictions: Vec<Prediction>,
    boxes: Vec<[f64; 4]>,
    seconds_per_frame: f64,
}

fn detect_all(name: &str, path: &PathBuf, scenes: &[Scene]) -> anyhow::Result<Detected> {
    // A low threshold so COCO mAP sees the whole precision-recall curve; the thesis's
    // tables filter at 0.8 themselves.
    let mut detector = Detector::load(
        path,
        DecodeConfig {
            confidence: 0.05,
            ..Default::default()
        },
    )
    .with_context(|| format!("the {name} model"))?;
    let bar = indicatif::ProgressBar::new(scenes.len() as u64).with_message(name.to_string());
    let (mut predictions, mut boxes) = (Vec::new(), Vec::new());
    let started = Instant::now();
    for (i, s) in scenes.iter().enumerate() {
        let frame = Frame {
            width: s.rgb.width(),
            height: s.rgb.height(),
            rgb: s.rgb.as_raw(),
            depth_m: Some(&s.depth_m),
        };
        for d in detector.detect(&frame, None)? {
            boxes.push(d.instance.bbox);
            predictions.push(Prediction {
                image: i,
                class: d.instance.class_id,
                score: d.instance.score,
                mask: d.instance.mask,
            });
        }
        bar.inc(1);
    }
    bar.finish_and_clear();
    Ok(Detected {
        name: name.to_string(),
        predictions,
        boxes,
        seconds_per_frame: started.elapsed().as_secs_f64() / scenes.len().max(1) as f64,
    })
}

fn truths_of(scenes: &[Scene]) -> Vec<Truth> {
    scenes
        .iter()
        .enumerate()
        .flat_map(|(i, s)| {
            s.truths.iter().map(move |t| Truth {
                image: i,
                class: t.class,
                mask: t.mask.clone(),
            })
        })
        .collect()
}

/// The 95 % percentile interval of bootstrap values.
fn interval(mut values: Vec<f64>) -> [f64; 2] {
    values.retain(|v| v.is_finite());
    if values.is_empty() {
        return [f64::NAN, f64::NAN];
    }
    values.sort_by(f64::total_cmp);
    let at = |q: f64| values[((values.len() - 1) as f64 * q).round() as usize];
    [at(0.025), at(0.975)]
}

/// Bootstrap resamples of `n` scenes (with replacement), seeded.
fn resamples(n: usize, seed: u64) -> Vec<Vec<usize>> {
    let mut rng = StdRng::seed_from_u64(seed ^ 0xb0_0757);
    (0..RESAMPLES)
        .map(|_| (0..n).map(|_| rng.random_range(0..n)).collect())
        .collect()
}

/// Table 6.2's mAP (thesis AP per class, averaged over the classes present) on each resample
/// of the scenes: the matching is done once, each resample only re-ranks.
fn map_per_resample(m: &Matcher<'_>, picks: &[Vec<usize>]) -> Vec<f64> {
    let tables: Vec<Vec<vision::metrics::ApTable>> = (0..3)
        .map(|c| {
            vision::metrics::THESIS_IOUS
                .iter()
                .map(|&iou| m.outcomes(c, iou, THESIS_MIN_SCORE, usize::MAX))
                .collect()
        })
        .collect();
    picks
        .iter()
        .map(|images| {
            let aps: Vec<f64> = tables
                .iter()
                .filter_map(|per_iou| {
                    let v: Option<Vec<f64>> = per_iou
                        .iter()
                        .map(|t| t.ap(images, vision::metrics::Integration::AllPoints))
                        .collect();
                    v.map(|v| v.iter().sum::<f64>() / v.len() as f64)
                })
                .collect();
            aps.iter().sum::<f64>() / aps.len().max(1) as f64
        })
        .collect()
}

/// The 95 % interval of the widest-region RMSE over berries resampled with replacement.
fn rmse_interval(pairs: &[([f64; 2], [f64; 2])], size: f64, seed: u64) -> [f64; 2] {
    if pairs.is_empty() {
        return [f64::NAN, f64::NAN];
    }
    let mut rng = StdRng::seed_from_u64(seed ^ 0x5e_5e);
    let n = pairs.len();
    interval(
        (0..RESAMPLES)
            .map(|_| {
                let sample: Vec<_> = (0..n).map(|_| pairs[rng.random_range(0..n)]).collect();
                widest_rmse(&sample, size).unwrap_or(f64::NAN)
            })
            .collect(),
    )
}

fn ci(c: [f64; 2]) -> String {
    format!("[{:.3}, {:.3}]", c[0], c[1])
}

fn fmt(v: Option<f64>) -> String {
    v.map_or("  -  ".into(), |v| format!("{v:.3}"))
}

/// A berry to locate the widest region of: (scene, mask, box it was found with, ground-truth
/// widest region, ground-truth box).
type WidestCase<'a> = (usize, &'a Mask, [f64; 4], [f64; 2], [f64; 4]);
/// (predicted, true) in normalised crop coordinates.
type Pairs = Vec<([f64; 2], [f64; 2])>;

/// Widest-region errors (normalised in the ground truth's expanded box) of ContourMax and the
/// regressor on `berries` = (scene, mask, box, ground-truth widest).
fn widest_errors(
    scenes: &[Scene],
    berries: &[WidestCase<'_>],
    regressor: &mut Regressor,
) -> anyhow::Result<(Pairs, Pairs)> {
    let mut contour = Vec::new();
    let mut learned = Vec::new();
    let crops: Vec<RgbImage> = berries
        .iter()
        .map(|(s, _, b, _, _)| ExpandedBox::of(*b).crop(&scenes[*s].rgb))
        .collect();
    let predicted = regressor.predict(&crops)?;
    for ((_, mask, bbox, truth, gt_box), p) in berries.iter().zip(predicted) {
        let frame = ExpandedBox::of(*gt_box);
        let t = frame.normalise(*truth);
        if let Some(c) = contour_max_of_mask(mask) {
            contour.push((frame.normalise(c), t));
        } else {
            // No contour: the error of guessing the box centre.
            let centre = [bbox[0] + bbox[2] / 2.0, bbox[1] + bbox[3] / 2.0];
            contour.push((frame.normalise(centre), t));
        }
        learned.push((frame.normalise(ExpandedBox::of(*bbox).to_image(p)), t));
    }
    Ok((contour, learned))
}

fn tables(models: &Models, s: &Scenes, out: &PathBuf) -> anyhow::Result<()> {
    let started = Instant::now();
    let scenes = render_scenes(s)?;
    let truths = truths_of(&scenes);
    let counts: Vec<usize> = (0..3)
        .map(|c| truths.iter().filter(|t| t.class == c).count())
        .collect();
    println!(
        "test set: seed {}, {} scenes, {} berries (ripe {}, unripe {}, affected {}), occlusion {}, light {}, {} look",
        s.seed,
        scenes.len(),
        truths.len(),
        counts[0],
        counts[1],
        counts[2],
        s.occlusion,
        s.light,
        s.appearance.name()
    );
    let mut detected = vec![
        detect_all("RGB", &models.rgb_model, &scenes)?,
        detect_all("RGB-D", &models.rgbd_model, &scenes)?,
    ];
    if let Some(path) = models.reference_model.as_ref().filter(|p| p.exists()) {
        detected.push(detect_all(&models.reference_name, path, &scenes)?);
    }
    let mut regressor =
        Regressor::load(&models.regressor).context("the widest-region regressor")?;

    let mut summary = serde_json::json!({
        "seed": s.seed, "scenes": scenes.len(), "berries": truths.len(),
        "occlusion": s.occlusion, "light": s.light, "plants_per_row": s.plants_per_row,
        "appearance": s.appearance.name(),
    });
    println!("\nTable 6.1 — AP per class (confidence >= 0.8, mask IoU 0.50:0.05:0.75)");
    println!("                 ripe   unripe affected |  thesis (Simulated): ripe unripe");
    let thesis_ap = [[0.82, 0.79], [0.94, 0.89], [0.94, 0.89]];
    let mut maps = Vec::new();
    let picks = resamples(scenes.len(), s.seed);
    let mut boot: Vec<Vec<f64>> = Vec::new();
    for (k, d) in detected.iter().enumerate() {
        let m = Matcher::new(&d.predictions, &truths);
        boot.push(map_per_resample(&m, &picks));
        let aps: Vec<Option<f64>> = (0..3).map(|c| m.thesis_ap(c)).collect();
        let valid: Vec<f64> = aps.iter().flatten().copied().collect();
        let map = valid.iter().sum::<f64>() / valid.len().max(1) as f64;
        let coco: Vec<f64> = (0..3).filter_map(|c| m.coco_ap(c)).collect();
        let coco_map = coco.iter().sum::<f64>() / coco.len().max(1) as f64;
        println!(
            "  {:<15} {}  {}  {}   |  {:.2} {:.2}",
            d.name,
            fmt(aps[0]),
            fmt(aps[1]),
            fmt(aps[2]),
            thesis_ap[k][0],
            thesis_ap[k][1]
        );
        maps.push((map, coco_map));
        let confusion = m.confusion(3, THESIS_MIN_SCORE, 0.5);
        let png = out.join(format!(
            "confusion_{}.png",
            d.name.to_lowercase().replace(['-', ' '], "")
        ));
        std::fs::create_dir_all(out)?;
        figures::confusion(
            &png,
            &format!("{} detector, confidence >= 0.8, IoU >= 0.5", d.name),
            &CLASSES,
            &confusion,
        )?;
        summary[d.name.as_str()] = serde_json::json!({
            "ap": aps, "map": map, "map_ci95": interval(boot[k].clone()),
            "coco_mask_map": coco_map, "confusion": confusion,
            "seconds_per_frame": d.seconds_per_frame,
        });
    }
    let map_ci: Vec<[f64; 2]> = boot.iter().map(|b| interval(b.clone())).collect();
    // RGB-D minus RGB on the same resamples: the like-for-like comparison's paired interval.
    let paired = interval(boot[1].iter().zip(&boot[0]).map(|(d, r)| d - r).collect());
    summary["rgbd_minus_rgb_map"] = serde_json::json!({
        "mean": maps[1].0 - maps[0].0, "ci95": paired,
    });
    println!(
        "\nTable 6.2 — mAP (95 % bootstrap interval over scenes, {RESAMPLES} resamples)    thesis (Simulated) | COCO mask mAP@[.50:.95]"
    );
    println!(
        "  MaskRCNN   -> RGB model           {:.3} {}  0.81   | {:.3}",
        maps[0].0,
        ci(map_ci[0]),
        maps[0].1
    );
    println!(
        "  MaskRCNN-D -> RGB-D model         {:.3} {}  0.92   | {:.3}",
        maps[1].0,
        ci(map_ci[1]),
        maps[1].1
    );
    if let Some(m) = maps.get(2) {
        println!(
            "  {:<32} {:.3} {}  0.92   | {:.3}",
            models.reference_name,
            m.0,
            ci(map_ci[2]),
            m.1
        );
    }
    println!(
        "  RGB-D - RGB, paired on the same resamples: {:+.3} {}",
        maps[1].0 - maps[0].0,
        ci(paired)
    );

    // Table 6.3: ground-truth masks and boxes.
    let gt_berries: Vec<WidestCase<'_>> = scenes
        .iter()
        .enumerate()
        .flat_map(|(i, sc)| {
            sc.truths
                .iter()
                .filter_map(move |t| t.widest.map(|w| (i, &t.mask, t.bbox, w, t.bbox)))
        })
        .collect();
    let (contour, learned) = widest_errors(&scenes, &gt_berries, &mut regressor)?;
    let size = CROP_SIZE as f64;
    let (c63, r63) = (widest_rmse(&contour, size), widest_rmse(&learned, size));
    println!(
        "\nTable 6.3 — widest-region RMSE standalone (ground-truth masks), px of a 224 x 224 crop, {} berries",
        gt_berries.len()
    );
    let (c63_ci, r63_ci) = (
        rmse_interval(&contour, size, s.seed),
        rmse_interval(&learned, size, s.seed),
    );
    println!("              ours     95 % interval      thesis (Simulated)");
    println!("  ContourMax  {}   {}   12.47", fmt(c63), ci(c63_ci));
    println!(
        "  regressor   {}   {}   10.21 (VGG-WSCNN)",
        fmt(r63),
        ci(r63_ci)
    );

    // Table 6.4: detections (confidence >= 0.8) matched to the ground truth at IoU >= 0.5.
    println!(
        "\nTable 6.4 — pipelines, RMSE px (detections >= 0.8 matched to ground truth at mask IoU >= 0.5)"
    );
    let thesis_64 = [26.08, 21.74, 12.84, 11.30];
    let mut pipes = Vec::new();
    for d in &detected {
        let mut order: Vec<usize> = (0..d.predictions.len())
            .filter(|&i| d.predictions[i].score >= THESIS_MIN_SCORE)
            .collect();
        order.sort_by(|&a, &b| d.predictions[b].score.total_cmp(&d.predictions[a].score));
        let mut taken = std::collections::HashSet::new();
        let mut matched = Vec::new();
        for i in order {
            let p = &d.predictions[i];
            let best = scenes[p.image]
                .truths
                .iter()
                .enumerate()
                .filter(|(j, _)| !taken.contains(&(p.image, *j)))
                .map(|(j, t)| (j, p.mask.iou(&t.mask)))
                .filter(|(_, iou)| *iou >= 0.5)
                .max_by(|a, b| a.1.total_cmp(&b.1));
            if let Some((j, _)) = best {
                taken.insert((p.image, j));
                let t = &scenes[p.image].truths[j];
                if let Some(w) = t.widest {
                    matched.push((p.image, &p.mask, d.boxes[i], w, t.bbox));
                }
            }
        }
        let (c, r) = widest_errors(&scenes, &matched, &mut regressor)?;
        pipes.push((
            widest_rmse(&c, size),
            matched.len(),
            rmse_interval(&c, size, s.seed),
        ));
        pipes.push((
            widest_rmse(&r, size),
            matched.len(),
            rmse_interval(&r, size, s.seed),
        ));
    }
    let names = [
        "RGB + ContourMax".to_string(),
        "RGB + regressor".into(),
        "RGB-D + ContourMax".into(),
        "RGB-D + regressor".into(),
        format!("{} + ContourMax", models.reference_name),
        format!("{} + regressor", models.reference_name),
    ];
    let thesis_64 = [
        thesis_64[0],
        thesis_64[1],
        thesis_64[2],
        thesis_64[3],
        thesis_64[2],
        thesis_64[3],
    ];
    for (k, (name, (rmse, n, interval))) in names.iter().zip(&pipes).enumerate() {
        println!(
            "  Pipe {} {:<28} {} {}  (thesis {:.2}; {} berries)",
            k + 1,
            name,
            fmt(*rmse),
            ci(*interval),
            thesis_64[k],
            n
        );
    }
    summary["table_6_3"] = serde_json::json!({
        "contour_max": c63, "contour_max_ci95": c63_ci,
        "regressor": r63, "regressor_ci95": r63_ci, "berries": gt_berries.len(),
    });
    summary["table_6_4"] = serde_json::json!(
        pipes
            .iter()
            .map(|(r, n, c)| serde_json::json!({"rmse": r, "ci95": c, "berries": n}))
            .collect::<Vec<_>>()
    );
    let path = out.join("perception_eval.json");
    std::fs::write(&path, serde_json::to_string_pretty(&summary)?)?;
    println!(
        "\nconfusion matrices and {} written; {:.0} s in all",
        path.display(),
        started.elapsed().as_secs_f64()
    );
    Ok(())
}

/// ultralytics' predictor on the same frames (PNG; RGB-D as RGBA with the depth channel in alpha,
/// which OpenCV reads as B, G, R, D like training did): milliseconds per frame.
fn python_peer(
    python: &std::path::Path,
    model: &std::path::Path,
    scenes: &[Scene],
    rgbd: bool,
) -> anyhow::Result<f64> {
    let dir = std::env::temp_dir().join(format!("perception_bench_{}", std::process::id()));
    std::fs::create_dir_all(&dir)?;
    let mut files = Vec::new();
    for (i, s) in scenes.iter().enumerate() {
        let path = dir.join(format!("frame{i}.png"));
        if rgbd {
            let rgba = image::RgbaImage::from_fn(s.rgb.width(), s.rgb.height(), |x, y| {
                let p = s.rgb.get_pixel(x, y).0;
                let d = s.depth_m[(y * s.rgb.width() + x) as usize];
                image::Rgba([p[0], p[1], p[2], vision::letterbox::depth_channel(d)])
            });
            rgba.save(&path)?;
        } else {
            s.rgb.save(&path)?;
        }
        files.push(path);
    }
    let out = std::process::Command::new(python)
        .arg("training/bench/ultralytics_predict.py")
        .arg(model)
        .args(&files)
        .output()
        .with_context(|| format!("running {}", python.display()))?;
    let _ = std::fs::remove_dir_all(&dir);
    anyhow::ensure!(
        out.status.success(),
        "ultralytics peer failed: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    let text = String::from_utf8_lossy(&out.stdout);
    let line = text.lines().last().unwrap_or_default();
    let v: serde_json::Value =
        serde_json::from_str(line).with_context(|| format!("peer said {text}"))?;
    v["ms_per_frame"].as_f64().context("ms_per_frame")
}

fn bench(
    models: &Models,
    frames: u32,
    seed: u64,
    python: Option<&std::path::Path>,
) -> anyhow::Result<()> {
    let scenes = render_scenes(&Scenes {
        seed,
        scenes: frames.min(10),
        min_berries: 0,
        plants_per_row: 3,
        occlusion: 0.3,
        light: 1.0,
        appearance: Appearance::Fixed,
    })?;
    use interfaces::std_msgs::msg::Header;
    let header = Header {
        frame_id: "camera_color_optical_frame".into(),
        ..Default::default()
    };
    let k = sim::intrinsics();
    let reference = models.reference_model.clone().filter(|p| p.exists());
    let mut list = vec![("RGB", &models.rgb_model), ("RGB-D", &models.rgbd_model)];
    if let Some(p) = reference.as_ref() {
        list.push((models.reference_name.as_str(), p));
    }
    for (name, path) in list {
        let mut detector = Detector::load(
            path,
            DecodeConfig {
                confidence: 0.5,
                ..Default::default()
            },
        )?;
        // Messages as the node receives them.
        let messages: Vec<_> = scenes
            .iter()
            .map(|s| {
                let color = camera::rgb8_image(
                    header.clone(),
                    s.rgb.width(),
                    s.rgb.height(),
                    s.rgb.as_raw().clone(),
                )
                .expect("rgb8");
                let depth = camera::depth_16uc1_mm(
                    header.clone(),
                    s.rgb.width(),
                    s.rgb.height(),
                    &s.depth_m,
                    0.0,
                    65.0,
                )
                .expect("16UC1");
                (color, depth)
            })
            .collect();
        // Per stage: message decode, the detector's own stages, message build + CDR.
        let mut stages = detector::StageTimes::default();
        let (mut unpack, mut pack) = (Duration::ZERO, Duration::ZERO);
        let mut found = 0usize;
        let mut run = |i: usize, stages: &mut detector::StageTimes| -> anyhow::Result<usize> {
            let (color, depth) = &messages[i % messages.len()];
            let t = Instant::now();
            let c = camera::decode_image(color)?;
            let d = camera::decode_image(depth)?;
            let (camera::Pixels::Rgb8(rgb), camera::Pixels::DepthM(dm)) = (c.pixels, d.pixels)
            else {
                anyhow::bail!("encodings");
            };
            unpack += t.elapsed();
            let frame = Frame {
                width: c.width,
                height: c.height,
                rgb: &rgb,
                depth_m: Some(&dm),
            };
            let (dets, times) = detector.detect_timed(&frame, Some(&k))?;
            *stages += times;
            found += dets.len();
            let t = Instant::now();
            let msg = detector::output::detection_array(&header, c.width, c.height, "bench", &dets);
            let bytes = interfaces::cdr::to_vec(&msg)?.len();
            pack += t.elapsed();
            Ok(bytes)
        };
        run(0, &mut detector::StageTimes::default())?;
        let started = Instant::now();
        for i in 0..frames as usize {
            run(i, &mut stages)?;
        }
        let per = started.elapsed().as_secs_f64() / frames as f64;
        let ms = |d: Duration| d.as_secs_f64() * 1e3 / frames as f64;
        println!(
            "detector {name:<5} per stage, ms/frame: message decode {:.2}, letterbox {:.2}, ONNX {:.2}, NMS + masks {:.2}, centroids {:.2}, message + CDR {:.2} ({:.1} detections/frame)",
            ms(unpack),
            ms(stages.letterbox),
            ms(stages.inference),
            ms(stages.decode),
            ms(stages.centroids),
            ms(pack),
            found as f64 / (frames + 1) as f64
        );
        if let Some(py) = python {
            let theirs = python_peer(py, path, &scenes, detector.needs_depth())?;
            println!(
                "detector {name:<5} ultralytics' Python predictor on the same ONNX and frames: {theirs:.1} ms/frame; ours is {:.2}x its speed",
                theirs / (per * 1e3)
            );
        }
        println!(
            "detector {name:<5} end to end (Image msg -> decode -> letterbox -> ONNX -> NMS + masks -> centroids -> CDR): {:.1} ms/frame = {:.1} FPS ({} frames, 640x480, input {}x{})",
            per * 1e3,
            1.0 / per,
            frames,
            detector.input_size(),
            detector.input_size()
        );
    }
    let mut regressor = Regressor::load(&models.regressor)?;
    let crops: Vec<RgbImage> = scenes
        .iter()
        .flat_map(|s| {
            s.truths
                .iter()
                .map(|t| ExpandedBox::of(t.bbox).crop(&s.rgb))
        })
        .take(16)
        .collect();
    for batch in [1usize, 8] {
        let n = 64usize;
        let started = Instant::now();
        let mut done = 0;
        while done < n {
            let group: Vec<RgbImage> = (0..batch)
                .map(|j| crops[(done + j) % crops.len()].clone())
                .collect();
            regressor.predict(&group)?;
            done += batch;
        }
        let per = started.elapsed().as_secs_f64() / done as f64;
        println!(
            "widest-region regressor, batch {batch}: {:.2} ms/crop = {:.0} crops/s",
            per * 1e3,
            1.0 / per
        );
    }
    let started = Instant::now();
    let mut n = 0;
    for s in &scenes {
        for t in &s.truths {
            let _ = contour_max_of_mask(&t.mask);
            n += 1;
        }
    }
    let per = started.elapsed().as_secs_f64() / n.max(1) as f64;
    println!(
        "ContourMax: {:.3} ms/berry = {:.0} berries/s",
        per * 1e3,
        1.0 / per
    );
    Ok(())
}

/// `views` berry-free views (no berry pixel in the frame) with the camera `rho` from random
/// points of the plants' stretch of the row.
fn berry_free_views(
    seed: u64,
    views: u32,
    rho: std::ops::Range<f64>,
    appearance: Appearance,
) -> anyhow::Result<Vec<Scene>> {
    let params = WorldParams {
        appearance,
        ..Default::default()
    };
    let mut rng = StdRng::seed_from_u64(seed);
    let mut out = Vec::new();
    let mut world = 0u64;
    let mut sim = Sim::new(seed, &params)?;
    let mut tries = 0u32;
    while out.len() < views as usize {
        // A fresh world every ten views: backgrounds from many worlds.
        if tries.is_multiple_of(10) {
            let world_seed = seed.wrapping_mul(1_000_003).wrapping_add(world);
            world += 1;
            sim = Sim::new(world_seed, &params)?;
        }
        tries += 1;
        anyhow::ensure!(
            tries < views * 50,
            "fewer than {views} berry-free views in {tries} tries"
        );
        let n = sim.world.berries.len();
        let near = sim.world.berries[rng.random_range(0..n)].widest_centre();
        // Aim off the fruit: beside, above or below a berry, into leaves, gutter and beyond.
        let aim = [
            near[0] + rng.random_range(-0.3..0.3),
            near[1] + rng.random_range(-0.05..0.05),
            near[2] + rng.random_range(-0.35..0.25),
        ];
        let Some(q) = sim.facing(aim, rng.random_range(rho.clone())) else {
            continue;
        };
        sim.set_arm_positions(&q);
        let frame = sim.render()?;
        if !sim::export::berry_pixels(&sim, &frame).is_empty() {
            continue;
        }
        let (rgb, depth_m) = captured(frame, appearance, seed ^ u64::from(tries) << 20)?;
        out.push(Scene {
            rgb,
            depth_m,
            truths: Vec::new(),
        });
    }
    Ok(out)
}

/// False detections per image of each model on berry-free views, near and beyond the clip.
fn false_detections(
    models: &Models,
    views: u32,
    seed: u64,
    confidence: f32,
    appearance: Appearance,
) -> anyhow::Result<()> {
    let groups = [
        ("near (22-30 cm)", 0.22..0.30),
        ("beyond the clip (35-60 cm)", 0.35..0.60),
    ];
    let mut named: Vec<(&str, &PathBuf)> =
        vec![("RGB", &models.rgb_model), ("RGB-D", &models.rgbd_model)];
    if let Some(d) = &models.reference_model {
        named.push((models.reference_name.as_str(), d));
    }
    let mut summary = serde_json::Map::new();
    println!(
        "False detections per berry-free image (confidence >= {confidence}), seed {seed}, {} look, {views} views a group; 95 % bootstrap intervals",
        appearance.name()
    );
    println!(
        "| model | view | per image | images with any | by class (ripe / unripe / affected) |"
    );
    println!("| --- | --- | --- | --- | --- |");
    for (g, (group, rho)) in groups.iter().enumerate() {
        let scenes = berry_free_views(
            seed.wrapping_add(g as u64 * 7919),
            views,
            rho.clone(),
            appearance,
        )?;
        for (name, path) in &named {
            let detected = detect_all(name, path, &scenes)?;
            let mut per_image = vec![0.0f64; scenes.len()];
            let mut by_class = [0usize; 3];
            for p in detected
                .predictions
                .iter()
                .filter(|p| p.score >= confidence)
            {
                per_image[p.image] += 1.0;
                if let Some(c) = by_class.get_mut(p.class) {
                    *c += 1;
                }
            }
            let n = per_image.len().max(1) as f64;
            let mean = per_image.iter().sum::<f64>() / n;
            let means: Vec<f64> = resamples(per_image.len(), seed ^ 0xfa15e)
                .iter()
                .map(|pick| {
                    pick.iter().map(|&i| per_image[i]).sum::<f64>() / pick.len().max(1) as f64
                })
                .collect();
            let any = per_image.iter().filter(|&&c| c > 0.0).count();
            println!(
                "| {name} | {group} | {mean:.3} {} | {any} / {} | {} / {} / {} |",
                ci(interval(means.clone())),
                per_image.len(),
                by_class[0],
                by_class[1],
                by_class[2]
            );
            summary.insert(
                format!("{name} / {group}"),
                serde_json::json!({
                    "per_image": mean,
                    "ci95": interval(means),
                    "images_with_any": any,
                    "images": per_image.len(),
                    "by_class": by_class,
                }),
            );
        }
    }
    println!("{}", serde_json::to_string(&summary)?);
    Ok(())
}

fn main() -> anyhow::Result<()> {
    match Cli::parse().command {
        Command::Tables {
            models,
            scenes,
            out,
        } => tables(&models, &scenes, &out),
        Command::Bench {
            models,
            frames,
            seed,
            python,
        } => bench(&models, frames, seed, python.as_deref()),
        Command::FalseDetections {
            models,
            views,
            seed,
            confidence,
            appearance,
        } => false_detections(&models, views, seed, confidence, appearance),
    }
}
