//! Seeded data set export: `cargo run --release -p sim --bin sim_export -- --out data/sim --worlds 50 --views 4`
use std::path::PathBuf;
use std::time::Instant;

use clap::Parser;
use sim::export::{ExportConfig, export};
use sim::world::WorldParams;

#[derive(Parser)]
#[command(
    about = "Export instance-segmentation scenes (YOLO-seg + COCO) and widest-region crops from the simulator"
)]
struct Cli {
    #[arg(long)]
    out: PathBuf,
    #[arg(long, default_value_t = 1)]
    seed: u64,
    /// Worlds (split 80/10/10 by world).
    #[arg(long, default_value_t = 20)]
    worlds: u32,
    /// Images per world.
    #[arg(long, default_value_t = 4)]
    views: u32,
    #[arg(long, default_value_t = 3)]
    plants_per_row: u32,
    #[arg(long, default_value_t = 0.3)]
    occlusion: f64,
    #[arg(long, default_value_t = 1.0)]
    light: f64,
    /// The worlds' look: fixed (the default world's), randomised (domain
    /// randomisation: each world's look and each image's camera effects drawn from the
    /// training ranges of `sim::look`) or shifted (the held-out ranges: appearance-shifted
    /// test data).
    #[arg(long, default_value = "fixed")]
    appearance: sim::look::Appearance,
    /// Also write the grid-scan accuracy data set (Algorithms 1-2) under OUT/grid.
    #[arg(long)]
    grid: bool,
    /// Grid spacing λ, pixels.
    #[arg(long, default_value_t = 6)]
    lambda: u32,
    /// Grid positions from the mask dilated by this many pixels (0: the thesis's eroded mask).
    #[arg(long, default_value_t = 0)]
    grid_margin: u32,
    /// Grid scan: half of the positions also move along the view axis by up to this many
    /// metres (0: the thesis's plane at ρ; 3D NGVS learns the distance from these).
    #[arg(long, default_value_t = 0.0)]
    distance_jitter: f64,
    /// At most this many grid positions per berry.
    #[arg(long, default_value_t = 80)]
    positions_per_berry: usize,
    /// (I1, d, Acc2) pairs to draw (thesis: 256,000).
    #[arg(long, default_value_t = 10_000)]
    pairs: usize,
    /// Skip the scene and crop export (grid only).
    #[arg(long)]
    no_scenes: bool,
    /// Grid scan: draw each world's occlusion, light, plants and affected share from its seed
    /// (sim::gridscan::VARIED_RANGES) instead of the flags' one setting.
    #[arg(long)]
    vary: bool,
    /// Grid scan: this process scans worlds w with w % N == K (`K/N`); run N processes with
    /// the same flags to share the work. Worlds already done are skipped (resume), and the
    /// process that finds every world done merges them.
    #[arg(long, default_value = "0/1", value_parser = parse_shard)]
    shard: (u32, u32),
}

fn parse_shard(text: &str) -> Result<(u32, u32), String> {
    let (k, n) = text
        .split_once('/')
        .ok_or_else(|| format!("shard {text:?}: want K/N, e.g. 0/2"))?;
    let k: u32 = k.parse().map_err(|e| format!("shard index {k:?}: {e}"))?;
    let n: u32 = n.parse().map_err(|e| format!("shard count {n:?}: {e}"))?;
    if n == 0 || k >= n {
        return Err(format!("shard {k}/{n}: want K < N"));
    }
    Ok((k, n))
}

fn main() -> anyhow::Result<()> {
    let cli = Cli::parse();
    let params = WorldParams {
        plants_per_row: cli.plants_per_row,
        occlusion: cli.occlusion,
        light: cli.light,
        appearance: cli.appearance,
        ..Default::default()
    };
    params.validate().map_err(anyhow::Error::msg)?;
    let total = cli.worlds as u64 * cli.views as u64;
    let bar = indicatif::ProgressBar::new(total).with_style(
        indicatif::ProgressStyle::with_template(
            "{bar:40} {pos}/{len} images {elapsed} (eta {eta})",
        )
        .expect("template"),
    );
    let started = Instant::now();
    let config = ExportConfig {
        out: cli.out.clone(),
        seed: cli.seed,
        worlds: cli.worlds,
        views: cli.views,
        params,
    };
    if !cli.no_scenes {
        let (images, instances, crops) = export(&config, &|n| bar.set_position(n))?;
        bar.finish();
        let secs = started.elapsed().as_secs_f64();
        println!(
            "{images} images, {instances} instances, {crops} crops in {secs:.1} s ({:.0} ms per image) -> {}",
            secs * 1e3 / images.max(1) as f64,
            cli.out.display()
        );
    }
    if cli.grid {
        let grid = sim::gridscan::GridConfig {
            lambda: cli.lambda,
            max_positions: cli.positions_per_berry,
            margin: cli.grid_margin,
            distance_jitter: cli.distance_jitter,
            ..Default::default()
        };
        let spinner = indicatif::ProgressBar::new_spinner();
        let started = Instant::now();
        let export = sim::gridscan::GridExport {
            out: cli.out.join("grid"),
            seed: cli.seed,
            worlds: cli.worlds,
            params: config.params.clone(),
            vary: cli.vary,
            grid,
            pairs: cli.pairs,
            shard: cli.shard,
            command: std::env::args().collect::<Vec<_>>().join(" "),
        };
        let summary = export.run(&|n| spinner.set_message(format!("{n} positions")))?;
        spinner.finish_and_clear();
        let secs = started.elapsed().as_secs_f64();
        println!(
            "grid scan shard {}/{}: {} worlds, {} positions in {secs:.1} s ({:.1} s per 1,000 positions); {} of {} worlds done",
            cli.shard.0,
            cli.shard.1,
            summary.scanned_now,
            summary.positions_now,
            secs * 1e3 / summary.positions_now.max(1) as f64,
            summary.done,
            cli.worlds,
        );
        if let Some((positions, pairs)) = summary.merged {
            println!(
                "merged: {positions} positions, {pairs} pairs, card DATASET.json -> {}",
                cli.out.join("grid").display()
            );
        }
    }
    Ok(())
}
