//! Seeded data set export on the sim library (no DDS): scenes for instance segmentation in
//! YOLO-seg (training) and COCO (evaluation) form, split by world, and berry crops on the
//! expanded box (thesis §4.4.2) labelled with the widest region of the berry's full,
//! unoccluded silhouette.

use std::fmt::Write as _;
use std::path::{Path, PathBuf};

use image::{GrayImage, Luma, RgbImage, RgbaImage};
use nalgebra::Point3;
use rand::rngs::StdRng;
use rand::{Rng, SeedableRng};
use serde_json::{Value, json};

use crate::render::Frame;
use crate::world::{Berry, BerryClass, WorldParams};
use crate::{COLOR_OPTICAL_FRAME, Sim, SimError};

// The RGB-D channel and the regressor's crop are defined once, in the perception library the
// detector and widest-region nodes run on, so training data and inference cannot drift apart.
pub use vision::letterbox::DEPTH_CLIP_M;
pub use vision::widest::{CROP_EXPANSION, CROP_SIZE};
/// Visible pixels below this make no annotation.
pub const MIN_PIXELS: u32 = 60;

#[derive(Debug, Clone)]
pub struct ExportConfig {
    pub out: PathBuf,
    pub seed: u64,
    /// Worlds; each gives `views` images.
    pub worlds: u32,
    pub views: u32,
    pub params: WorldParams,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Split {
    Train,
    Val,
    Test,
}

impl Split {
    pub fn name(self) -> &'static str {
        match self {
            Split::Train => "train",
            Split::Val => "val",
            Split::Test => "test",
        }
    }

    /// 80 / 10 / 10 by world, so no world's berries appear in two splits.
    pub fn of_world(index: u32) -> Split {
        match index % 10 {
            8 => Split::Val,
            9 => Split::Test,
            _ => Split::Train,
        }
    }
}

/// One instance in one image.
#[derive(Debug, Clone)]
pub struct Instance {
    pub berry: u32,
    pub class: BerryClass,
    pub bbox: [u32; 4],
    pub pixels: u32,
    /// Outer contour of the visible mask, pixel coordinates.
    pub polygon: Vec<[f64; 2]>,
    /// Widest region of the full silhouette (ContourMax on the unoccluded projection).
    pub widest: Option<[f64; 2]>,
}

/// Instances of `frame`, from the segmentation and the world's geometry.
/// The visible pixels of every berry in `frame`, by berry id: one pass over the segmentation.
pub fn berry_pixels(sim: &Sim, frame: &Frame) -> std::collections::BTreeMap<u32, Vec<(u32, u32)>> {
    let owner = sim.berry_of_geom();
    let mut pixels: std::collections::BTreeMap<u32, Vec<(u32, u32)>> = Default::default();
    for (i, g) in frame.geom.iter().enumerate() {
        if let Some(Some(berry)) = (*g >= 0).then(|| owner[*g as usize]) {
            pixels
                .entry(berry)
                .or_default()
                .push(((i % frame.width) as u32, (i / frame.width) as u32));
        }
    }
    pixels
}

pub fn instances(sim: &Sim, frame: &Frame) -> Result<Vec<Instance>, SimError> {
    let camera = sim.frame_pose(COLOR_OPTICAL_FRAME)?;
    let k = crate::intrinsics();
    let intrinsics = [k.fx, k.fy, k.cx, k.cy];
    let pixels = berry_pixels(sim, frame);
    let mut out = Vec::new();
    for berry in &sim.world.berries {
        let Some(points) = pixels
            .get(&berry.id)
            .filter(|p| p.len() >= MIN_PIXELS as usize)
        else {
            continue;
        };
        let mut mask = GrayImage::new(frame.width as u32, frame.height as u32);
        let (mut x0, mut y0, mut x1, mut y1) = (u32::MAX, u32::MAX, 0, 0);
        for &(x, y) in points {
            mask.put_pixel(x, y, Luma([255]));
            (x0, y0, x1, y1) = (x0.min(x), y0.min(y), x1.max(x), y1.max(y));
        }
        let n = points.len() as u32;
        let contours = imageproc::contours::find_contours::<i32>(&mask);
        let polygon = contours
            .iter()
            .filter(|c| c.border_type == imageproc::contours::BorderType::Outer)
            .max_by_key(|c| c.points.len())
            .map(|c| c.points.iter().map(|p| [p.x as f64, p.y as f64]).collect())
            .unwrap_or_default();
        out.push(Instance {
            berry: berry.id,
            class: berry.class,
            bbox: [x0, y0, x1 - x0 + 1, y1 - y0 + 1],
            pixels: n,
            polygon,
            widest: full_silhouette_widest(berry, &camera, &intrinsics),
        });
    }
    Ok(out)
}

/// ContourMax (thesis §4.4.1) on the berry's whole projected silhouette: the image row where
/// it is widest, at the middle of that span. The silhouette comes from the berry's surface
/// projected through the camera, so leaves and neighbours cannot hide part of it.
pub fn full_silhouette_widest(
    berry: &Berry,
    camera: &nalgebra::Isometry3<f64>,
    k: &[f64; 4],
) -> Option<[f64; 2]> {
    let inverse = camera.inverse();
    let axis = nalgebra::Vector3::new(berry.axis[0], berry.axis[1], berry.axis[2]);
    let helper = if axis.z.abs() < 0.9 {
        nalgebra::Vector3::z()
    } else {
        nalgebra::Vector3::x()
    };
    let e1 = axis.cross(&helper).normalize();
    let e2 = axis.cross(&e1);
    let mut rows: std::collections::BTreeMap<i64, (f64, f64)> = Default::default();
    let max = (1..200)
        .map(|i| Berry::profile(berry.shape, i as f64 / 200.0))
        .fold(0.0, f64::max);
    for i in 0..=120 {
        let t = i as f64 / 120.0;
        let r = Berry::profile(berry.shape, t) / max * berry.diameter / 2.0;
        for j in 0..180 {
            let a = j as f64 / 180.0 * std::f64::consts::TAU;
            let p = nalgebra::Vector3::new(berry.top[0], berry.top[1], berry.top[2])
                + axis * (t * berry.length)
                + (e1 * a.cos() + e2 * a.sin()) * r;
            let c = inverse * Point3::from(p);
            if c.z <= 0.01 {
                return None;
            }
            let (u, v) = (k[0] * c.x / c.z + k[2], k[1] * c.y / c.z + k[3]);
            let row = rows.entry(v.round() as i64).or_insert((u, u));
            row.0 = row.0.min(u);
            row.1 = row.1.max(u);
        }
    }
    rows.iter()
        .max_by(|a, b| (a.1.1 - a.1.0).total_cmp(&(b.1.1 - b.1.0)))
        .map(|(v, (lo, hi))| [(lo + hi) / 2.0, *v as f64])
}

fn write_err<E: std::error::Error + Send + Sync + 'static>(path: &Path, e: E) -> SimError {
    SimError::Call {
        what: format!("writing {}", path.display()),
        source: Box::new(e),
    }
}

/// Export; returns (images, instances, crops) written.
pub fn export(config: &ExportConfig, progress: &dyn Fn(u64)) -> Result<(u64, u64, u64), SimError> {
    let out = &config.out;
    for split in [Split::Train, Split::Val, Split::Test] {
        for sub in ["images", "images_rgbd", "depth", "labels", "crops"] {
            std::fs::create_dir_all(out.join(split.name()).join(sub))
                .map_err(|e| write_err(out, e))?;
        }
    }
    let categories: Vec<Value> = [BerryClass::Ripe, BerryClass::Unripe, BerryClass::Affected]
        .iter()
        .map(|c| json!({"id": *c as u8, "name": c.name(), "supercategory": "strawberry"}))
        .collect();
    let mut coco: Vec<(Vec<Value>, Vec<Value>)> = vec![(vec![], vec![]); 3];
    let mut crop_labels: Vec<String> = vec![String::new(); 3];
    let (mut images, mut annotations, mut crops) = (0u64, 0u64, 0u64);
    let mut rng = StdRng::seed_from_u64(config.seed);
    for w in 0..config.worlds {
        let split = Split::of_world(w);
        let si = split as usize;
        let world_seed = config.seed.wrapping_mul(1_000_003).wrapping_add(w as u64);
        let mut sim = Sim::new(world_seed, &config.params)?;
        let n = sim.world.berries.len();
        for view in 0..config.views {
            // Face a random berry from a random distance; the others fall where they may.
            let berry = sim.world.berries[rng.random_range(0..n)].clone();
            // The arm faces fruit level from about 20 to 32 cm (see examples/home_pose.rs).
            let rho = rng.random_range(0.22..0.32);
            let Some(q) = sim.facing(berry.widest_centre(), rho) else {
                continue;
            };
            sim.set_arm_positions(&q);
            let mut frame = sim.render()?;
            let found = instances(&sim, &frame)?;
            let name = format!("w{w:05}_v{view:02}");
            let dir = out.join(split.name());
            let (width, height) = (frame.width as u32, frame.height as u32);
            let mut rgb = RgbImage::from_raw(width, height, std::mem::take(&mut frame.rgb))
                .expect("frame size");
            // A randomised look also gets a camera's exposure, white balance, blur, JPEG and
            // depth holes, drawn per image from a stream of its own (the views stay the same).
            let mut effects_rng = StdRng::seed_from_u64(world_seed ^ (u64::from(view) << 48));
            if let Some(effects) =
                crate::look::CameraEffects::draw(&mut effects_rng, config.params.appearance)
            {
                effects
                    .apply(&mut rgb, &mut frame.depth)
                    .map_err(crate::failed(format!("camera effects on {name}")))?;
            }
            rgb.save(dir.join("images").join(format!("{name}.png")))
                .map_err(|e| write_err(out, e))?;
            // Depth in millimetres, 16-bit.
            let depth =
                image::ImageBuffer::<Luma<u16>, Vec<u16>>::from_fn(width, height, |x, y| {
                    let d = frame.depth[(y * width + x) as usize];
                    Luma([if d.is_finite() && d > 0.0 && d < 65.0 {
                        (d * 1000.0).round() as u16
                    } else {
                        0
                    }])
                });
            depth
                .save(dir.join("depth").join(format!("{name}.png")))
                .map_err(|e| write_err(out, e))?;
            // RGB-D for 4-channel training: alpha = depth clipped at 30 cm, 8 bits (0 = beyond).
            let pixels = rgb.as_raw();
            let rgbd = RgbaImage::from_fn(width, height, |x, y| {
                let i = (y * width + x) as usize;
                let d = frame.depth[i];
                let a = vision::letterbox::depth_channel(d);
                image::Rgba([pixels[i * 3], pixels[i * 3 + 1], pixels[i * 3 + 2], a])
            });
            rgbd.save(dir.join("images_rgbd").join(format!("{name}.png")))
                .map_err(|e| write_err(out, e))?;
            let image_id = images;
            coco[si].0.push(json!({"id": image_id, "file_name": format!("images/{name}.png"), "width": width, "height": height, "world_seed": world_seed}));
            let mut yolo = String::new();
            // A mask whose contour is no polygon (a sliver at the edge) annotates nothing.
            for inst in found.iter().filter(|i| i.polygon.len() >= 3) {
                let _ = write!(yolo, "{}", inst.class as u8);
                for p in &inst.polygon {
                    let _ = write!(
                        yolo,
                        " {:.6} {:.6}",
                        p[0] / width as f64,
                        p[1] / height as f64
                    );
                }
                yolo.push('\n');
                let flat: Vec<f64> = inst.polygon.iter().flat_map(|p| [p[0], p[1]]).collect();
                coco[si].1.push(json!({
                    "id": annotations, "image_id": image_id, "category_id": inst.class as u8,
                    "bbox": inst.bbox, "area": inst.pixels, "iscrowd": 0, "segmentation": [flat],
                    "berry_id": inst.berry, "widest_region": inst.widest,
                }));
                annotations += 1;
                if let Some(widest) = inst.widest
                    && let Some((crop, label)) = crop(&rgb, inst.bbox, widest)
                {
                    let crop_name = format!("{name}_b{:03}.png", inst.berry);
                    crop.save(dir.join("crops").join(&crop_name))
                        .map_err(|e| write_err(out, e))?;
                    let visible = inst.pixels;
                    let _ = writeln!(
                        crop_labels[si],
                        "{}",
                        json!({"file": format!("crops/{crop_name}"), "class": inst.class.name(), "x": label[0], "y": label[1], "visible_pixels": visible})
                    );
                    crops += 1;
                }
            }
            std::fs::write(dir.join("labels").join(format!("{name}.txt")), yolo)
                .map_err(|e| write_err(out, e))?;
            images += 1;
            progress(images);
        }
    }
    for split in [Split::Train, Split::Val, Split::Test] {
        let si = split as usize;
        let doc = json!({
            "info": {"description": "strawberry inspection simulator", "seed": config.seed},
            "images": coco[si].0, "annotations": coco[si].1, "categories": categories,
        });
        let path = out.join(split.name()).join("coco.json");
        std::fs::write(&path, serde_json::to_string(&doc).expect("json"))
            .map_err(|e| write_err(&path, e))?;
        let path = out.join(split.name()).join("crops.jsonl");
        std::fs::write(&path, &crop_labels[si]).map_err(|e| write_err(&path, e))?;
    }
    let yaml = format!(
        "# ultralytics data set, written by sim_export (seed {seed})\npath: {}\ntrain: train/images\nval: val/images\ntest: test/images\nnames:\n  0: ripe\n  1: unripe\n  2: affected\n",
        out.display(),
        seed = config.seed
    );
    std::fs::write(out.join("dataset.yaml"), yaml).map_err(|e| write_err(out, e))?;
    Ok((images, annotations, crops))
}

/// The expanded, square box around `bbox` resized to CROP_SIZE, and the widest region in
/// crop coordinates normalised to [0, 1]; `None` when the label falls outside the crop.
pub fn crop(rgb: &RgbImage, bbox: [u32; 4], widest: [f64; 2]) -> Option<(RgbImage, [f64; 2])> {
    let frame = vision::widest::ExpandedBox::of(bbox.map(|v| v as f64));
    let label = frame.normalise(widest);
    if !(0.0..=1.0).contains(&label[0]) || !(0.0..=1.0).contains(&label[1]) {
        return None;
    }
    Some((frame.crop(rgb), label))
}
