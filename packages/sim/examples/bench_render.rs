//! Rendering speed: RGB + depth + segmentation at 640x480 of the default world, frames/s, with
//! where each frame's time goes, and physics speed.
//! `cargo run --release -p sim --example bench_render -- [FRAMES] [APPEARANCE]` (APPEARANCE:
//! fixed, the default, randomised or shifted; `sim::look`)
use std::time::{Duration, Instant};

use sim::render::{RenderTimes, Renderer};
use sim::world::{ModelExtras, World, WorldParams};

fn main() {
    let frames: usize = std::env::args()
        .nth(1)
        .map_or(200, |s| s.parse().expect("FRAMES"));
    let appearance = std::env::args()
        .nth(2)
        .map_or(Ok(sim::look::Appearance::Fixed), |s| s.parse())
        .expect("APPEARANCE");
    let params = WorldParams {
        appearance,
        ..Default::default()
    };
    let world = World::generate(11, &params).expect("world");
    let camera = r#"    <camera name="view" pos="0 -0.42 1.28" xyaxes="1 0 0 0 0.05 1" fovy="42"/>
"#;
    let model = world
        .compile(&ModelExtras::worldbody(camera))
        .expect("model");
    let mut data = model.make_data();
    data.forward();
    let mut renderer = Renderer::new(&model, 640, 480).expect("renderer");
    renderer.render(&mut data, 0).expect("warm-up");
    let mut parts = RenderTimes::default();
    // Windows of 50 frames: this shared machine's speed drifts, so the median window is the
    // figure to quote, with the spread beside it.
    let mut windows = Vec::new();
    let start = Instant::now();
    let mut window_start = start;
    for i in 0..frames {
        std::hint::black_box(renderer.render(&mut data, 0).expect("render"));
        parts += renderer.times();
        if (i + 1) % 50 == 0 {
            windows.push(50.0 / window_start.elapsed().as_secs_f64());
            window_start = Instant::now();
        }
    }
    let secs = start.elapsed().as_secs_f64();
    windows.sort_by(f64::total_cmp);
    println!(
        "render 640x480 RGB + depth + segmentation: {frames} frames in {secs:.2} s = {:.1} frames/s ({:.2} ms/frame), {} geoms",
        frames as f64 / secs,
        secs * 1e3 / frames as f64,
        model.ffi().ngeom
    );
    if !windows.is_empty() {
        println!(
            "  windows of 50 frames: median {:.1} frames/s (slowest {:.1}, fastest {:.1}, {} windows)",
            windows[windows.len() / 2],
            windows[0],
            windows[windows.len() - 1],
            windows.len()
        );
    }
    let ms = |d: Duration| d.as_secs_f64() * 1e3 / frames as f64;
    println!(
        "  per frame: update scene {:.2} ms, lookup table {:.3} ms, render {:.2} ms (plain {:.2} + segmentation {:.2}), read pixels {:.2} ms, convert {:.2} ms",
        ms(parts.update),
        ms(parts.lookup),
        ms(parts.render + parts.render_segment),
        ms(parts.render),
        ms(parts.render_segment),
        ms(parts.read),
        ms(parts.convert)
    );
    // The node's own frame: the robot's D435 at its start pose, through Sim::render (the
    // renderer, then the strip of light drawn from the depth image).
    let mut sim = sim::Sim::new(1, &WorldParams::default()).expect("sim");
    sim.render().expect("warm-up");
    let n = frames.min(200);
    let (mut parts, start) = (RenderTimes::default(), Instant::now());
    for _ in 0..n {
        std::hint::black_box(sim.render().expect("render"));
        parts += sim.render_times().expect("rendered");
    }
    let secs = start.elapsed().as_secs_f64();
    let in_renderer = parts.total();
    println!(
        "robot D435 through Sim::render (strip of light included): {:.1} frames/s ({:.2} ms/frame: renderer {:.2} ms, strip {:.2} ms)",
        n as f64 / secs,
        secs * 1e3 / n as f64,
        in_renderer.as_secs_f64() * 1e3 / n as f64,
        (secs - in_renderer.as_secs_f64()) * 1e3 / n as f64
    );
    let ms = |d: Duration| d.as_secs_f64() * 1e3 / n as f64;
    println!(
        "  renderer per frame: plain {:.2} + segmentation {:.2} ms, read pixels {:.2} ms, convert {:.2} ms",
        ms(parts.render),
        ms(parts.render_segment),
        ms(parts.read),
        ms(parts.convert)
    );
    let steps = 5000;
    let start = Instant::now();
    for _ in 0..steps {
        data.step();
    }
    let secs = start.elapsed().as_secs_f64();
    println!(
        "physics: {steps} steps of {} s in {secs:.3} s = {:.0}x real time",
        model.opt().timestep,
        steps as f64 * model.opt().timestep / secs
    );
    // The node's full scene: world plus robot, through Sim (10 ms control ticks).
    let mut sim = sim::Sim::new(1, &WorldParams::default()).expect("sim");
    let start = Instant::now();
    for _ in 0..1000 {
        sim.step(0.01);
    }
    let secs = start.elapsed().as_secs_f64();
    println!(
        "physics, full scene (robot included): 10 s in {secs:.3} s = {:.0}x real time",
        10.0 / secs
    );
}
