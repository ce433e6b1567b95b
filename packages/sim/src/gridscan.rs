//! The grid-scan accuracy data set of thesis Algorithms 1–2.
//!
//! Per berry: the sensor at the widest region (camera ρ = 28 cm from it, inspection axis on it),
//! then a grid of camera positions in the plane at ρ, from the berry's eroded mask sampled every
//! λ pixels and converted to metres by the scale factor SF = ρ / f (small-angle, image centre).
//! At each position: the image around the spectrometer's view, the camera displacement from
//! the widest region, the range-finder readings and the accuracy (Eq. 4-2). Then pairs
//! (I1, d = p2 − p1, Acc2) with |d| < 0.5 cm, split 80 / 10 / 10 by berry.

use std::fmt::Write as _;
use std::path::Path;

use image::{GrayImage, ImageBuffer, Luma, RgbImage};
use nalgebra::{Point3, Vector3};
use rand::rngs::StdRng;
use rand::{Rng, SeedableRng};
pub use robot_description::sensor_geometry::RHO;
use serde::{Deserialize, Serialize};

use crate::{COLOR_OPTICAL_FRAME, Sim, SimError};

/// Pairs are made of positions closer than this (thesis Algorithm 2: 0.5 cm).
pub const PAIR_RADIUS: f64 = 0.005;
/// Side of the saved image around the spectrometer's view, pixels (the run-time view's).
pub const VIEW_SIZE: u32 = servoing::VIEW_SIDE;

#[derive(Debug, Clone)]
pub struct GridConfig {
    /// Grid spacing λ in pixels.
    pub lambda: u32,
    /// Erosion of the (dilated) mask before sampling, pixels.
    pub erosion: u32,
    /// At most this many positions per berry (a random subset of the grid, seeded).
    pub max_positions: usize,
    /// Sample from the mask dilated by this many pixels instead of eroded (0: the thesis's
    /// eroded mask). Positions just off the berry teach the model where the accuracy falls,
    /// which the displacements GBS and NGVS try reach.
    pub margin: u32,
}

impl Default for GridConfig {
    fn default() -> Self {
        GridConfig {
            lambda: 6,
            erosion: 4,
            max_positions: 80,
            margin: 0,
        }
    }
}

/// One scanned position.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct Position {
    pub world_seed: u64,
    pub berry: u32,
    pub index: u32,
    /// Camera displacement from its pose at the widest region, in that camera's frame
    /// (x right, y down), metres.
    pub dx: f64,
    pub dy: f64,
    pub accuracy: f64,
    pub penalty_cm: f64,
    pub lrf_a: Vec<f64>,
    pub lrf_b: f64,
    pub image: String,
    /// The aligned depth of the same crop: 16-bit PNG, millimetres, 0 where nothing was hit.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub depth_image: Option<String>,
}

/// λ-spaced pixels of the berry's mask after a dilation then an erosion (thesis Fig. 4.16).
pub fn grid_pixels(mask: &GrayImage, lambda: u32, erosion: u32) -> Vec<(u32, u32)> {
    use imageproc::distance_transform::Norm;
    let dilated = imageproc::morphology::dilate(mask, Norm::LInf, 1);
    let eroded = imageproc::morphology::erode(&dilated, Norm::LInf, erosion.min(255) as u8);
    let lambda = lambda.max(1);
    let mut out = Vec::new();
    for y in (0..eroded.height()).step_by(lambda as usize) {
        for x in (0..eroded.width()).step_by(lambda as usize) {
            if eroded.get_pixel(x, y)[0] > 0 {
                out.push((x, y));
            }
        }
    }
    out
}

/// Scan every reachable berry of the current world; returns the positions written.
pub fn scan_world(
    sim: &mut Sim,
    config: &GridConfig,
    out: &Path,
    rng: &mut StdRng,
) -> Result<Vec<Position>, SimError> {
    let images = out.join("images");
    std::fs::create_dir_all(&images).map_err(|e| SimError::Render(e.to_string()))?;
    let base = sim.frame_pose("base_link")?;
    let owner = sim.berry_of_geom().to_vec();
    let k = crate::intrinsics();
    let (fy, cx, cy) = (k.fy, k.cx, k.cy);
    let scale = RHO / fy;
    let mut positions = Vec::new();
    for berry in sim.world.berries.clone() {
        if berry.class == crate::world::BerryClass::Affected {
            continue; // thesis §4.1: only ripe and unripe berries are scanned
        }
        let camera_guess = sim.frame_pose(COLOR_OPTICAL_FRAME)?.translation.vector;
        let widest = berry.widest_region([camera_guess.x, camera_guess.y, camera_guess.z]);
        let Some(q0) = sim.facing(widest, RHO) else {
            continue;
        };
        sim.set_arm_positions(&q0);
        let camera0 = base.inverse() * sim.frame_pose(COLOR_OPTICAL_FRAME)?;
        let frame = sim.render()?;
        let mut mask = GrayImage::new(frame.width as u32, frame.height as u32);
        for (i, g) in frame.geom.iter().enumerate() {
            if *g >= 0 && owner[*g as usize] == Some(berry.id) {
                mask.put_pixel(
                    (i % frame.width) as u32,
                    (i / frame.width) as u32,
                    Luma([255]),
                );
            }
        }
        // The widest region's pixel: where the camera at q0 sees the widest point.
        let w = camera0.inverse() * (base.inverse() * Point3::new(widest[0], widest[1], widest[2]));
        let (uw, vw) = (fy * w.x / w.z + cx, fy * w.y / w.z + cy);
        let mut grid = if config.margin > 0 {
            let grown = imageproc::morphology::dilate(
                &mask,
                imageproc::distance_transform::Norm::LInf,
                config.margin.min(255) as u8,
            );
            grid_pixels(&grown, config.lambda, 0)
        } else {
            grid_pixels(&mask, config.lambda, config.erosion)
        };
        if grid.len() > config.max_positions {
            // A seeded subset keeps data sets small without biasing the grid's shape.
            for i in 0..config.max_positions {
                let j = rng.random_range(i..grid.len());
                grid.swap(i, j);
            }
            grid.truncate(config.max_positions);
        }
        // The widest region itself first (zero displacement).
        grid.insert(0, (uw.round().max(0.0) as u32, vw.round().max(0.0) as u32));
        for (index, (u, v)) in grid.into_iter().enumerate() {
            let (dx, dy) = ((u as f64 - uw) * scale, (v as f64 - vw) * scale);
            let displacement = camera0.rotation * Vector3::new(dx, dy, 0.0);
            let view = camera0.rotation * Vector3::z();
            let Ok(q) = crate::scan::camera_ik(
                &sim.kinematics,
                camera0.translation.vector + displacement,
                view,
            ) else {
                continue;
            };
            sim.set_arm_positions(&q);
            let reading = sim.spectrometer_reading()?;
            let frame = sim.render()?;
            let (view_image, depth_mm) = training_view(sim, &frame)?;
            let name = format!("s{}_b{:03}_{index:03}.png", sim.world.seed, berry.id);
            view_image
                .save(images.join(&name))
                .map_err(|e| SimError::Render(e.to_string()))?;
            let depth_name = format!("s{}_b{:03}_{index:03}_depth.png", sim.world.seed, berry.id);
            depth_mm
                .save(images.join(&depth_name))
                .map_err(|e| SimError::Render(e.to_string()))?;
            positions.push(Position {
                world_seed: sim.world.seed,
                berry: berry.id,
                index: index as u32,
                dx,
                dy,
                accuracy: reading.accuracy,
                penalty_cm: reading.penalty_cm,
                lrf_a: reading.lrf_a_ranges.clone(),
                lrf_b: reading.lrf_b_range,
                image: format!("images/{name}"),
                depth_image: Some(format!("images/{depth_name}")),
            });
        }
    }
    Ok(positions)
}

/// A 16-bit depth image in millimetres (0: no return).
pub type DepthMm = ImageBuffer<Luma<u16>, Vec<u16>>;

/// The accuracy model's training view of a rendered frame: the colour crop and the aligned
/// depth crop (16-bit, millimetres, 0 where nothing was hit or outside the image), made by
/// the servo node's own crop ([`servoing::frame_view`]) at ρ from the camera's intrinsics
/// and the URDF's projector offset.
pub fn training_view(sim: &Sim, frame: &crate::Frame) -> Result<(RgbImage, DepthMm), SimError> {
    let k = crate::intrinsics();
    let below = sim
        .description
        .projector_below_camera()
        .map_err(|e| SimError::Robot(e.to_string()))?;
    let size = (frame.width as u32, frame.height as u32);
    let view = servoing::frame_view(
        &frame.rgb,
        Some(&frame.depth),
        size,
        (k.cx, k.cy, k.fy),
        below,
        RHO,
    )
    .map_err(|e| SimError::Render(format!("view crop: {e}")))?;
    let rgb = RgbImage::from_raw(view.side, view.side, view.rgb).expect("crop size");
    let depth = ImageBuffer::from_raw(view.side, view.side, view.depth_mm.expect("depth given"))
        .expect("crop size");
    Ok((rgb, depth))
}

/// Algorithm 2: `count` pairs (I1, d, Acc2) from positions of the same berry closer than 0.5 cm,
/// drawn with `rng`; the split is by berry (80 / 10 / 10 on a hash of world seed and berry).
pub fn pairs(positions: &[Position], count: usize, rng: &mut StdRng) -> [String; 3] {
    let mut by_berry: std::collections::BTreeMap<(u64, u32), Vec<&Position>> = Default::default();
    for p in positions {
        by_berry.entry((p.world_seed, p.berry)).or_default().push(p);
    }
    // Per berry: the ordered index pairs of its positions closer than PAIR_RADIUS.
    type Close<'a> = (&'a (u64, u32), Vec<(usize, usize)>);
    let groups: Vec<Close> = by_berry
        .iter()
        .map(|(key, ps)| {
            let mut close = Vec::new();
            for i in 0..ps.len() {
                for j in 0..ps.len() {
                    if i != j
                        && ((ps[i].dx - ps[j].dx).powi(2) + (ps[i].dy - ps[j].dy).powi(2)).sqrt()
                            < PAIR_RADIUS
                    {
                        close.push((i, j));
                    }
                }
            }
            (key, close)
        })
        .filter(|(_, close)| !close.is_empty())
        .collect();
    let mut out = [String::new(), String::new(), String::new()];
    if groups.is_empty() {
        return out;
    }
    for _ in 0..count {
        let (key, close) = &groups[rng.random_range(0..groups.len())];
        let (i, j) = close[rng.random_range(0..close.len())];
        let ps = &by_berry[key];
        let (a, b) = (ps[i], ps[j]);
        let split = split_of(key.0, key.1);
        let _ = writeln!(
            out[split],
            "{}",
            serde_json::json!({"image1": a.image, "depth1": a.depth_image, "dx": b.dx - a.dx, "dy": b.dy - a.dy, "accuracy2": b.accuracy, "world_seed": key.0, "berry": key.1})
        );
    }
    out
}

/// 0 train, 1 val, 2 test — by berry, stable across runs.
pub fn split_of(world_seed: u64, berry: u32) -> usize {
    let h = world_seed.wrapping_mul(0x9E37_79B9_7F4A_7C15)
        ^ (berry as u64).wrapping_mul(0xC2B2_AE3D_27D4_EB4F);
    match (h >> 32) % 10 {
        8 => 1,
        9 => 2,
        _ => 0,
    }
}

/// Scan `worlds` seeded worlds into `out`: positions.jsonl, images/, pairs_{train,val,test}.jsonl.
pub fn export_grid(
    out: &Path,
    seed: u64,
    worlds: u32,
    params: &crate::world::WorldParams,
    config: &GridConfig,
    pair_count: usize,
    progress: &dyn Fn(u64),
) -> Result<(usize, usize), SimError> {
    let io = |e: std::io::Error| SimError::Render(format!("{}: {e}", out.display()));
    std::fs::create_dir_all(out).map_err(io)?;
    let mut rng = StdRng::seed_from_u64(seed);
    let mut all = Vec::new();
    for w in 0..worlds {
        let mut sim = Sim::new(seed.wrapping_mul(7_919).wrapping_add(w as u64), params)?;
        all.extend(scan_world(&mut sim, config, out, &mut rng)?);
        progress(all.len() as u64);
    }
    let mut lines = String::new();
    for p in &all {
        let _ = writeln!(lines, "{}", serde_json::to_string(p).expect("json"));
    }
    std::fs::write(out.join("positions.jsonl"), lines).map_err(io)?;
    let pairs = pairs(&all, pair_count, &mut rng);
    for (i, name) in ["train", "val", "test"].iter().enumerate() {
        std::fs::write(out.join(format!("pairs_{name}.jsonl")), &pairs[i]).map_err(io)?;
    }
    Ok((all.len(), pairs.iter().map(|p| p.lines().count()).sum()))
}
