//! The grid-scan accuracy data set of thesis Algorithms 1–2.
//!
//! Per berry: the sensor at the widest region (camera ρ = 28 cm from it, inspection axis on it),
//! then a grid of camera positions in the plane at ρ, from the berry's eroded mask sampled every
//! λ pixels and converted to metres by the scale factor SF = ρ / f (small-angle, image centre).
//! At each position: the image around the spectrometer's view, the camera displacement from
//! the widest region, the range-finder readings and the accuracy (Eq. 4-2). Then pairs
//! (I1, d = p2 − p1, Acc2) with |d| < 0.5 cm, split 80 / 10 / 10 by world. An export is
//! resumable and shards across processes ([`GridExport`]).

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
    /// Half of each position's distance offset range, metres: with probability one half a
    /// position (not the widest region itself) is also moved along the view axis by
    /// U[−j, j], so a model learns what the distance does (3D NGVS, thesis §8.2). 0: the
    /// thesis's plane at ρ.
    pub distance_jitter: f64,
}

impl Default for GridConfig {
    fn default() -> Self {
        GridConfig {
            lambda: 6,
            erosion: 4,
            max_positions: 80,
            margin: 0,
            distance_jitter: 0.0,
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
    /// Along the view axis (optical z: + = toward the berry), metres; 0 in the thesis's plane.
    #[serde(default)]
    pub dz: f64,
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
    std::fs::create_dir_all(&images)
        .map_err(crate::failed(format!("creating {}", images.display())))?;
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
            let dz = if index > 0 && config.distance_jitter > 0.0 && rng.random_bool(0.5) {
                rng.random_range(-config.distance_jitter..config.distance_jitter)
            } else {
                0.0
            };
            let displacement = camera0.rotation * Vector3::new(dx, dy, dz);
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
                .map_err(crate::failed(format!("writing {name}")))?;
            let depth_name = format!("s{}_b{:03}_{index:03}_depth.png", sim.world.seed, berry.id);
            depth_mm
                .save(images.join(&depth_name))
                .map_err(crate::failed(format!("writing {depth_name}")))?;
            positions.push(Position {
                world_seed: sim.world.seed,
                berry: berry.id,
                index: index as u32,
                dx,
                dy,
                dz,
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
    let below = sim.description.projector_below_camera()?;
    let size = (frame.width as u32, frame.height as u32);
    let view = servoing::frame_view(
        &frame.rgb,
        Some(&frame.depth),
        size,
        (k.cx, k.cy, k.fy),
        below,
        RHO,
    )
    .map_err(crate::failed("the view crop"))?;
    let rgb = RgbImage::from_raw(view.side, view.side, view.rgb).expect("crop size");
    let depth = ImageBuffer::from_raw(view.side, view.side, view.depth_mm.expect("depth given"))
        .expect("crop size");
    Ok((rgb, depth))
}

/// Algorithm 2: `count` pairs (I1, d, Acc2) from positions of the same berry closer than 0.5 cm,
/// drawn with `rng`; the split is by world ([`split_of_world`]).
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
        let split = split_of_world(key.0);
        let _ = writeln!(
            out[split],
            "{}",
            serde_json::json!({"image1": a.image, "depth1": a.depth_image, "dx": b.dx - a.dx, "dy": b.dy - a.dy, "dz": b.dz - a.dz, "accuracy2": b.accuracy, "world_seed": key.0, "berry": key.1})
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

/// 0 train, 1 val, 2 test — by world (80 / 10 / 10), so no test berry shares a world, its
/// light or its neighbours with a training berry.
pub fn split_of_world(world_seed: u64) -> usize {
    split_of(world_seed, 0)
}

/// The seed of world `w` of an export seeded with `seed`.
pub fn world_seed(seed: u64, w: u32) -> u64 {
    seed.wrapping_mul(7_919).wrapping_add(w as u64)
}

/// The world parameters of one world of a varied export: occlusion, light, plants and the
/// share of affected neighbours drawn from the world's seed around `base` (ranges in the
/// data-set card), so a data set covers the generator's variety, not one setting of it.
pub fn varied_params(
    base: &crate::world::WorldParams,
    world_seed: u64,
) -> crate::world::WorldParams {
    let mut rng = StdRng::seed_from_u64(world_seed ^ 0x7A61_0E5C_11D3_90B1);
    let affected = rng.random_range(0.05..0.30);
    crate::world::WorldParams {
        occlusion: rng.random_range(0.0..0.7),
        light: rng.random_range(0.6..1.4),
        plants_per_row: rng.random_range(2..=4),
        class_mix: [0.55 * (1.0 - affected), 0.45 * (1.0 - affected), affected],
        ..base.clone()
    }
}

/// Ranges [`varied_params`] draws from, for the data-set card.
pub const VARIED_RANGES: &str = "occlusion U[0, 0.7), light U[0.6, 1.4), plants_per_row 2..=4, \
     affected share U[0.05, 0.30) (ripe : unripe 55 : 45 of the rest)";

/// A grid-scan export: which worlds, how, and where.
#[derive(Debug, Clone)]
pub struct GridExport {
    pub out: std::path::PathBuf,
    pub seed: u64,
    pub worlds: u32,
    pub params: crate::world::WorldParams,
    /// Draw each world's parameters with [`varied_params`].
    pub vary: bool,
    pub grid: GridConfig,
    /// Algorithm-2 pairs to draw when the export is complete.
    pub pairs: usize,
    /// This process scans worlds `w` with `w % count == index` (several processes share one
    /// export).
    pub shard: (u32, u32),
    /// The command line, for the card.
    pub command: String,
}

/// What one call of [`GridExport::run`] did.
#[derive(Debug, Clone, Default)]
pub struct GridSummary {
    /// Worlds scanned by this call (the others were already done, or another shard's).
    pub scanned_now: u32,
    /// Positions written by this call.
    pub positions_now: usize,
    /// Worlds of the export done so far, by any process.
    pub done: u32,
    /// Set when every world is done and the merged files and the card are written.
    pub merged: Option<(usize, usize)>,
}

/// One finished world, beside its positions (its presence marks the world done).
#[derive(Debug, Clone, Serialize, Deserialize)]
struct WorldDone {
    world_seed: u64,
    params: crate::world::WorldParams,
    berries: usize,
    positions: usize,
    seconds: f64,
}

impl GridExport {
    fn world_dir(&self) -> std::path::PathBuf {
        self.out.join("worlds")
    }

    /// Scan this shard's worlds that are not done yet, each written atomically (a killed run
    /// loses at most the world it was on), then merge if every world is done.
    pub fn run(&self, progress: &dyn Fn(u64)) -> Result<GridSummary, SimError> {
        let out = &self.out;
        let io = |e: std::io::Error| SimError::Call {
            what: out.display().to_string(),
            source: Box::new(e),
        };
        let (index, count) = self.shard;
        if count == 0 || index >= count {
            return Err(SimError::Render(format!(
                "shard {index}/{count}: want index < count"
            )));
        }
        std::fs::create_dir_all(self.world_dir()).map_err(io)?;
        let mut summary = GridSummary::default();
        for w in (0..self.worlds).filter(|w| w % count == index) {
            let seed = world_seed(self.seed, w);
            let done = self.world_dir().join(format!("{seed}.json"));
            if done.exists() {
                continue;
            }
            let started = std::time::Instant::now();
            let params = if self.vary {
                varied_params(&self.params, seed)
            } else {
                self.params.clone()
            };
            let mut sim = Sim::new(seed, &params)?;
            // Each world draws its subsets from its own seed: a resumed or sharded export
            // writes what one uninterrupted run would.
            let mut rng = StdRng::seed_from_u64(seed ^ 0x5EED_6D1D_0000_0001);
            let positions = scan_world(&mut sim, &self.grid, out, &mut rng)?;
            let jsonl = self.world_dir().join(format!("{seed}.jsonl"));
            write_atomically(&jsonl, to_jsonl(&positions).as_bytes()).map_err(io)?;
            let berries = positions
                .iter()
                .map(|p| p.berry)
                .collect::<std::collections::BTreeSet<_>>()
                .len();
            let record = WorldDone {
                world_seed: seed,
                params,
                berries,
                positions: positions.len(),
                seconds: started.elapsed().as_secs_f64(),
            };
            let json = serde_json::to_vec_pretty(&record).expect("json");
            write_atomically(&done, &json).map_err(io)?;
            summary.scanned_now += 1;
            summary.positions_now += positions.len();
            progress(summary.positions_now as u64);
        }
        let finished: Vec<WorldDone> = (0..self.worlds)
            .filter_map(|w| {
                let path = self
                    .world_dir()
                    .join(format!("{}.json", world_seed(self.seed, w)));
                std::fs::read(path)
                    .ok()
                    .and_then(|b| serde_json::from_slice(&b).ok())
            })
            .collect();
        summary.done = finished.len() as u32;
        if summary.done == self.worlds {
            summary.merged = Some(self.merge(&finished)?);
        }
        Ok(summary)
    }

    /// positions.jsonl, the pairs of each split and DATASET.json (the card) from every world.
    fn merge(&self, worlds: &[WorldDone]) -> Result<(usize, usize), SimError> {
        let out = &self.out;
        let io = |e: std::io::Error| SimError::Call {
            what: out.display().to_string(),
            source: Box::new(e),
        };
        let mut all: Vec<Position> = Vec::new();
        for w in worlds {
            let text =
                std::fs::read_to_string(self.world_dir().join(format!("{}.jsonl", w.world_seed)))
                    .map_err(io)?;
            for line in text.lines() {
                all.push(
                    serde_json::from_str(line)
                        .map_err(|e| SimError::Render(format!("world {}: {e}", w.world_seed)))?,
                );
            }
        }
        write_atomically(&out.join("positions.jsonl"), to_jsonl(&all).as_bytes()).map_err(io)?;
        let mut rng = StdRng::seed_from_u64(self.seed);
        let pairs = pairs(&all, self.pairs, &mut rng);
        for (i, name) in ["train", "val", "test"].iter().enumerate() {
            write_atomically(
                &out.join(format!("pairs_{name}.jsonl")),
                pairs[i].as_bytes(),
            )
            .map_err(io)?;
        }
        let pair_count = pairs.iter().map(|p| p.lines().count()).sum();
        let mut splits = Vec::new();
        for (s, name) in ["train", "val", "test"].iter().enumerate() {
            let in_split: Vec<&WorldDone> = worlds
                .iter()
                .filter(|w| split_of_world(w.world_seed) == s)
                .collect();
            splits.push(serde_json::json!({
                "split": name,
                "worlds": in_split.len(),
                "world_seeds": in_split.iter().map(|w| w.world_seed).collect::<Vec<_>>(),
                "berries": in_split.iter().map(|w| w.berries).sum::<usize>(),
                "positions": in_split.iter().map(|w| w.positions).sum::<usize>(),
                "pairs": pairs[s].lines().count(),
            }));
        }
        let card = serde_json::json!({
            "what": "grid-scan accuracy data set (thesis Algorithms 1-2), split by world 80/10/10 (sim::gridscan::split_of_world)",
            "command": self.command,
            "seed": self.seed,
            "worlds": self.worlds,
            "world_seed_rule": "seed * 7919 + w",
            "varied": self.vary,
            "varied_ranges": if self.vary { VARIED_RANGES } else { "" },
            "base_params": self.params,
            "grid": {"lambda_px": self.grid.lambda, "erosion_px": self.grid.erosion, "margin_px": self.grid.margin, "distance_jitter_m": self.grid.distance_jitter, "max_positions_per_berry": self.grid.max_positions},
            "berries": worlds.iter().map(|w| w.berries).sum::<usize>(),
            "positions": all.len(),
            "pairs": pair_count,
            "scan_seconds_total": worlds.iter().map(|w| w.seconds).sum::<f64>(),
            "splits": splits,
        });
        write_atomically(
            &out.join("DATASET.json"),
            &serde_json::to_vec_pretty(&card).expect("json"),
        )
        .map_err(io)?;
        Ok((all.len(), pair_count))
    }
}

/// One JSON object per line.
fn to_jsonl(positions: &[Position]) -> String {
    let mut lines = String::new();
    for p in positions {
        let _ = writeln!(lines, "{}", serde_json::to_string(p).expect("json"));
    }
    lines
}

fn write_atomically(path: &Path, bytes: &[u8]) -> std::io::Result<()> {
    let tmp = path.with_extension("partial");
    std::fs::write(&tmp, bytes)?;
    std::fs::rename(&tmp, path)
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
    let export = GridExport {
        out: out.to_path_buf(),
        seed,
        worlds,
        params: params.clone(),
        vary: false,
        grid: config.clone(),
        pairs: pair_count,
        shard: (0, 1),
        command: String::new(),
    };
    let summary = export.run(progress)?;
    Ok(summary.merged.expect("one shard does every world"))
}
