//! Renderer output check: FNV-1a hashes of RGB, depth bits and geom ids for a few worlds and
//! views, and a byte-for-byte comparison with a verbatim copy of the original (pre-optimisation)
//! renderer, so optimisations of `sim::render` are shown not to change any frame. The one
//! intended difference: floor pixels read -1 (background) in the geom ids, the segmentation
//! pass leaving planes out (or, where a geom touching the floor tied it in depth, that geom).
//! `cargo run --release -p sim --example render_hashes`
use mujoco_rs::mujoco_c::mjtRndFlag;
use mujoco_rs::prelude::*;
use mujoco_rs::renderer::MjRenderer;
use sim::render::{Frame, Renderer};
use sim::world::{ModelExtras, World, WorldParams};

const CAMERAS: &str = r#"    <camera name="view" pos="0 -0.42 1.28" xyaxes="1 0 0 0 0.05 1" fovy="42"/>
    <camera name="row" pos="0.3 -1.5 0.9" xyaxes="1 0.2 0 -0.05 0.2 1" fovy="58"/>
"#;

fn fnv(bytes: impl Iterator<Item = u8>) -> u64 {
    bytes.fold(0xcbf29ce484222325, |h, b| {
        (h ^ b as u64).wrapping_mul(0x100000001b3)
    })
}

fn hashes(f: &Frame) -> (u64, u64, u64) {
    (
        fnv(f.rgb.iter().copied()),
        fnv(f.depth.iter().flat_map(|d| d.to_bits().to_le_bytes())),
        fnv(f.geom.iter().flat_map(|g| g.to_le_bytes())),
    )
}

fn main() {
    let mut cases = Vec::new();
    for seed in [11, 12, 13] {
        let world = World::generate(seed, &WorldParams::default()).expect("world");
        let model = MjModel::from_xml_string(&world.to_mjcf(&ModelExtras::worldbody(CAMERAS)))
            .expect("model");
        let mut data = model.make_data();
        data.forward();
        // Reference first, dropped before the new one (each owns a GL context made current).
        let reference: Vec<Frame> = {
            let mut r = reference::Renderer::new(&model, 640, 480);
            (0..2).map(|cam| r.render(&mut data, cam)).collect()
        };
        // SAFETY: geom_type holds ngeom entries.
        let plane: Vec<bool> = unsafe {
            std::slice::from_raw_parts(model.ffi().geom_type, model.ffi().ngeom as usize)
        }
        .iter()
        .map(|&t| t == mujoco_rs::mujoco_c::mjtGeom::mjGEOM_PLANE as i32)
        .collect();
        let mut r = Renderer::new(&model, 640, 480).expect("renderer");
        for (cam, want) in reference.iter().enumerate() {
            // Twice: buffers kept between frames must not leak into the next.
            for _ in 0..2 {
                let got = r.render(&mut data, cam).expect("render");
                let (hr, hd, hg) = hashes(&got);
                // Floor pixels: background now, or (where a geom touches the floor and tied it
                // in depth) that geom.
                let floor = |w: i32| w >= 0 && plane[w as usize];
                let geom_same = got
                    .geom
                    .iter()
                    .zip(&want.geom)
                    .all(|(&g, &w)| g == w || floor(w));
                let same = got.rgb == want.rgb
                    && geom_same
                    && got
                        .depth
                        .iter()
                        .zip(&want.depth)
                        .all(|(a, b)| a.to_bits() == b.to_bits());
                if !same {
                    let diff = |a: &[u8], b: &[u8]| a.iter().zip(b).filter(|(x, y)| x != y).count();
                    let geom_diff: Vec<(i32, i32)> = got
                        .geom
                        .iter()
                        .zip(&want.geom)
                        .filter(|(g, w)| g != w && !floor(**w))
                        .map(|(g, w)| (*g, *w))
                        .take(5)
                        .collect();
                    println!(
                        "  rgb bytes differing {}, depth values differing {}, geom examples (got, reference) {geom_diff:?}",
                        diff(&got.rgb, &want.rgb),
                        got.depth
                            .iter()
                            .zip(&want.depth)
                            .filter(|(a, b)| a.to_bits() != b.to_bits())
                            .count()
                    );
                }
                println!(
                    "seed {seed} camera {cam}: rgb {hr:016x} depth {hd:016x} geom {hg:016x} {}",
                    if same { "== reference" } else { "DIFFERS" }
                );
                cases.push(same);
            }
        }
    }
    // The node's full scene (robot included) through Sim::render.
    let mut s = sim::Sim::new(1, &WorldParams::default()).expect("sim");
    let (hr, hd, hg) = hashes(&s.render().expect("render"));
    if let Ok(n) = std::env::var("TIME_SIM") {
        let n: u32 = n.parse().unwrap();
        let t = std::time::Instant::now();
        for _ in 0..n {
            std::hint::black_box(s.render().unwrap());
        }
        println!(
            "sim render {:.2} ms",
            t.elapsed().as_secs_f64() * 1e3 / n as f64
        );
    }
    println!("sim seed 1 d435: rgb {hr:016x} depth {hd:016x} geom {hg:016x}");
    let ok = cases.iter().all(|c| *c);
    println!("{}", if ok { "ALL IDENTICAL" } else { "MISMATCH" });
    std::process::exit(if ok { 0 } else { 1 });
}

/// The renderer as it was before optimisation (commit f6d3e4d), kept verbatim as the reference.
mod reference {
    use super::*;
    use mujoco_rs::wrappers::mj_model::traits::ModelType;

    pub struct Renderer {
        scene: MjvScene,
        segment_scene: MjvScene,
        context: MjrContext,
        _gl: MjRenderer,
        option: MjvOption,
        perturb: MjvPerturb,
        width: usize,
        height: usize,
        near: f32,
        far: f32,
    }

    impl Renderer {
        pub fn new(model: &MjModel, width: usize, height: usize) -> Self {
            let gl = MjRenderer::builder()
                .width(width as u32)
                .height(height as u32)
                .rgb(false)
                .depth(false)
                .build(model)
                .expect("EGL");
            // SAFETY: the MjRenderer above made its GL context current on this thread.
            let mut context = unsafe { MjrContext::new(model) };
            context.offscreen();
            let ngeom = model.ffi().ngeom as usize + 100;
            let scene = MjvScene::new(model, ngeom);
            let mut segment_scene = MjvScene::new(model, ngeom);
            // SAFETY: flags is a plain byte array of the scene.
            unsafe {
                let flags = &mut segment_scene.ffi_mut().flags;
                flags[mjtRndFlag::mjRND_SEGMENT as usize] = 1;
                flags[mjtRndFlag::mjRND_IDCOLOR as usize] = 1;
                flags[mjtRndFlag::mjRND_SKYBOX as usize] = 0;
            }
            let vis = model.vis();
            let extent = model.stat().extent as f32;
            Renderer {
                scene,
                segment_scene,
                context,
                _gl: gl,
                option: MjvOption::default(),
                perturb: MjvPerturb::default(),
                width,
                height,
                near: vis.map.znear * extent,
                far: vis.map.zfar * extent,
            }
        }

        pub fn render<M: ModelType>(&mut self, data: &mut MjData<M>, camera_id: usize) -> Frame {
            let (w, h) = (self.width, self.height);
            let viewport = MjrRectangle::new(0, 0, w as i32, h as i32);
            let mut camera = MjvCamera::new_fixed(camera_id);
            let mut rgb = vec![0u8; w * h * 3];
            let mut raw_depth = vec![0f32; w * h];
            self.scene
                .update(data, &self.option, &self.perturb, &mut camera);
            self.scene.render(&viewport, &self.context);
            self.context
                .read_pixels(Some(&mut rgb), Some(&mut raw_depth), &viewport)
                .unwrap();
            let mut ids = vec![0u8; w * h * 3];
            self.segment_scene
                .update(data, &self.option, &self.perturb, &mut camera);
            self.segment_scene.render(&viewport, &self.context);
            self.context
                .read_pixels(Some(&mut ids), None, &viewport)
                .unwrap();
            let scene_geoms = self.segment_scene.ffi();
            let mut frame = Frame {
                width: w,
                height: h,
                rgb: vec![0; w * h * 3],
                depth: vec![0.0; w * h],
                geom: vec![-1; w * h],
            };
            for row in 0..h {
                let src = (h - 1 - row) * w;
                let dst = row * w;
                frame.rgb[dst * 3..(dst + w) * 3].copy_from_slice(&rgb[src * 3..(src + w) * 3]);
                for col in 0..w {
                    let z = raw_depth[src + col];
                    frame.depth[dst + col] = self.near / (1.0 - z * (1.0 - self.near / self.far));
                    let p = (src + col) * 3;
                    let segid =
                        ids[p] as i32 + ids[p + 1] as i32 * 256 + ids[p + 2] as i32 * 65536 - 1;
                    if segid >= 0 && segid < scene_geoms.ngeom {
                        // SAFETY: segid < ngeom indexes the scene's geom buffer.
                        let geom = unsafe { &*scene_geoms.geoms.add(segid as usize) };
                        if geom.objtype == mujoco_rs::mujoco_c::mjtObj::mjOBJ_GEOM as i32 {
                            frame.geom[dst + col] = geom.objid;
                        }
                    }
                }
            }
            frame
        }
    }
}
