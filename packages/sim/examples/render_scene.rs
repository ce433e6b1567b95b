//! Render a seeded world to PNG through the robot's own D435, facing one berry.
//! `cargo run -p sim --example render_scene -- OUT.png [SEED] [BERRY] [DISTANCE_M] [APPEARANCE]`
//! (APPEARANCE: fixed, randomised or shifted; `sim::look`)
fn main() {
    let mut args = std::env::args().skip(1);
    let out = args.next().unwrap_or_else(|| "scene.png".into());
    let seed: u64 = args.next().map_or(11, |s| s.parse().expect("seed"));
    let berry: usize = args.next().map_or(5, |s| s.parse().expect("berry index"));
    let rho: f64 = args.next().map_or(0.40, |s| s.parse().expect("distance"));
    let appearance = args
        .next()
        .map_or(Ok(sim::look::Appearance::Fixed), |s| s.parse())
        .expect("appearance");
    let params = sim::world::WorldParams {
        appearance,
        ..Default::default()
    };
    let mut sim = sim::Sim::new(seed, &params).expect("world");
    let target = sim.world.berries[berry.min(sim.world.berries.len() - 1)].widest_centre();
    let q = sim.facing(target, rho).expect("the berry is reachable");
    sim.set_arm_positions(&q);
    let frame = sim.render().expect("render");
    image::save_buffer(
        &out,
        &frame.rgb,
        frame.width as u32,
        frame.height as u32,
        image::ColorType::Rgb8,
    )
    .expect("png");
    eprintln!(
        "{} berries, {} leaves; camera facing berry {berry} from {rho} m -> {out}",
        sim.world.berries.len(),
        sim.world.leaves.len()
    );
}
