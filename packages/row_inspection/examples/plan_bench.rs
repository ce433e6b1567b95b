//! Time the stop layout the row inspector plans at its first goal (`Reach::best_standoff` over
//! the default fruit band and standoff range):
//! `cargo run --release -p row_inspection --example plan_bench`
use std::time::Instant;

use row_inspection::{FruitBand, PlanConfig, Reach};

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let kinematics = kinematics::Kinematics::load_default()?;
    let reach = Reach::new(&kinematics)?;
    // The sim's tabletop fruit (row_eval's band, the node's defaults).
    let band = FruitBand {
        depth_min: -0.04,
        depth_max: 0.04,
        low: 1.10,
        high: 1.32,
    };
    for run in 1..=3 {
        let started = Instant::now();
        let (sets, spacing) =
            reach.best_standoff(&band, PlanConfig::default().standoff_range, 0.28)?;
        println!(
            "run {run}: standoff {:.2} m, stops {spacing:.2} m apart, planned in {:.2} s",
            sets.standoff,
            started.elapsed().as_secs_f64()
        );
    }
    Ok(())
}
