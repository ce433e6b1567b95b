//! `bag_fixtures`: writes the regression bags of `bags/` (see bags/README.md).
//!
//! ```text
//! cargo run -p bag_fixtures -- --out bags [--scene NAME]... [--force]
//! ```

use std::path::PathBuf;

use anyhow::{Context as _, bail};
use clap::Parser;

#[derive(Parser, Debug)]
#[command(
    name = "bag_fixtures",
    about = "Write the seeded regression bags (bags/)"
)]
struct Cli {
    /// Directory the bags go in (one sub-directory per scene).
    #[arg(long, default_value = "bags")]
    out: PathBuf,
    /// Only these scenes (default: all).
    #[arg(long = "scene")]
    scenes: Vec<String>,
    /// Replace bags that exist (else they are refused, as `ros2 bag record -o` does).
    #[arg(long)]
    force: bool,
    /// List the scenes and exit.
    #[arg(long)]
    list: bool,
}

fn main() -> anyhow::Result<()> {
    let cli = Cli::parse();
    if cli.list {
        for s in &bag_fixtures::SCENES {
            println!("{:<18} seed {:>3}: {}", s.name, s.world_seed, s.about);
        }
        return Ok(());
    }
    let scenes: Vec<&bag_fixtures::Scene> = if cli.scenes.is_empty() {
        bag_fixtures::SCENES.iter().collect()
    } else {
        cli.scenes
            .iter()
            .map(|n| bag_fixtures::scene(n))
            .collect::<Result<_, _>>()?
    };
    std::fs::create_dir_all(&cli.out).with_context(|| format!("creating {}", cli.out.display()))?;
    for s in scenes {
        let dir = cli.out.join(s.name);
        if dir.exists() {
            if !cli.force {
                bail!("{} exists (use --force to replace it)", dir.display());
            }
            std::fs::remove_dir_all(&dir).with_context(|| format!("removing {}", dir.display()))?;
        }
        let w = bag_fixtures::write_bag(s, &dir).with_context(|| format!("scene {}", s.name))?;
        println!(
            "{}: {} messages, {:.2} MB, facing berry {} ({:?}), arm {:?}",
            dir.display(),
            w.messages,
            w.bytes as f64 / 1e6,
            w.berry_id,
            w.berry_class,
            w.arm_positions.map(|q| (q * 1e4).round() / 1e4),
        );
    }
    Ok(())
}
