//! Headless RGB, metric depth and instance segmentation from one MuJoCo camera.
//!
//! mujoco-rs's `MjRenderer` owns the EGL context (Mesa llvmpipe here) but gives no
//! segmentation; this renderer keeps it only for the context and draws its own scene twice:
//! with `mjRND_SEGMENT | mjRND_IDCOLOR` (pixel colour = scene geom index + 1), then plain.
//! On llvmpipe every geom costs vertex work on the calling thread and every fragment costs
//! rasteriser time, so geoms out of view are culled, opaque ones go nearest first, and the
//! two passes use separate framebuffers so one is shaded while the other is prepared.

use std::time::{Duration, Instant};

use mujoco_rs::mujoco_c::{mjtGeom, mjtObj, mjtRndFlag};
use mujoco_rs::prelude::*;
use mujoco_rs::renderer::MjRenderer;
use mujoco_rs::wrappers::mj_model::traits::ModelType;

use crate::SimError;

/// One rendered frame, rows top to bottom.
#[derive(Debug, Clone, PartialEq)]
pub struct Frame {
    pub width: usize,
    pub height: usize,
    /// RGB, 3 bytes per pixel.
    pub rgb: Vec<u8>,
    /// Distance along the optical axis in metres (z-depth, what a depth camera reports).
    pub depth: Vec<f32>,
    /// Model geom id per pixel, -1 for background (the sky and the floor).
    pub geom: Vec<i32>,
}

/// Where the last frame's time went.
#[derive(Debug, Clone, Copy, Default)]
pub struct RenderTimes {
    /// `mjv_updateScene`.
    pub update: Duration,
    /// The segment-to-geom lookup table.
    pub lookup: Duration,
    /// The plain `mjr_render` pass handed to the driver (llvmpipe: vertex work and binning on
    /// this thread, while its rasteriser threads shade the segmentation pass).
    pub render: Duration,
    /// The segmentation pass handed to the driver, first.
    pub render_segment: Duration,
    /// Waiting for the rasteriser to finish both passes, then both `mjr_readPixels`.
    pub read: Duration,
    /// Flip, depth linearisation and segment-to-geom lookup.
    pub convert: Duration,
}

impl RenderTimes {
    /// The whole frame inside [`Renderer::render`].
    pub fn total(&self) -> Duration {
        self.update + self.lookup + self.render + self.render_segment + self.read + self.convert
    }
}

impl std::ops::AddAssign for RenderTimes {
    fn add_assign(&mut self, t: RenderTimes) {
        self.update += t.update;
        self.lookup += t.lookup;
        self.render += t.render;
        self.render_segment += t.render_segment;
        self.read += t.read;
        self.convert += t.convert;
    }
}

pub struct Renderer {
    // Field order is drop order: MuJoCo's GL objects go before the context that owns them.
    scene: MjvScene,
    segment_scene: MjvScene,
    context: MjrContext,
    /// A second MuJoCo context, for its own offscreen framebuffer: the segmentation pass draws
    /// there, so neither pass waits for the other's read-back, and llvmpipe rasterises one
    /// while this thread prepares the other.
    segment_context: MjrContext,
    _gl: MjRenderer,
    option: MjvOption,
    perturb: MjvPerturb,
    width: usize,
    height: usize,
    near: f32,
    far: f32,
    // GL read-back buffers (bottom-up), kept between frames.
    raw_rgb: Vec<u8>,
    raw_depth: Vec<f32>,
    raw_ids: Vec<u8>,
    /// Colour id (scene geom index + 1) to model geom id, -1 for none; rebuilt each frame.
    geom_of_id: Vec<i32>,
    /// Bounding-sphere radius per model geom, for culling geoms outside the view.
    geom_rbound: Vec<f32>,
    cull: bool,
    times: RenderTimes,
}

impl Renderer {
    pub fn new(model: &MjModel, width: usize, height: usize) -> Result<Self, SimError> {
        let gl = MjRenderer::builder()
            .width(width as u32)
            .height(height as u32)
            .rgb(false)
            .depth(false)
            .build(model)
            .map_err(|e| SimError::Render(format!("EGL/OpenGL context: {e}")))?;
        // SAFETY: the MjRenderer above made its GL context current on this thread.
        let mut context = unsafe { MjrContext::new(model) };
        context.offscreen();
        // SAFETY: as above, same context current.
        let mut segment_context = unsafe { MjrContext::new(model) };
        // Read back RGBA: llvmpipe copies it row by row, RGB it converts pixel by pixel.
        // SAFETY: a plain field of each context, read by mjr_readPixels.
        unsafe {
            context.ffi_mut().readPixelFormat = GL_RGBA;
            segment_context.ffi_mut().readPixelFormat = GL_RGBA;
        }
        let ngeom = model.ffi().ngeom as usize + 100;
        let scene = MjvScene::new(model, ngeom);
        let mut segment_scene = MjvScene::new(model, ngeom);
        // SAFETY: flags is a plain byte array of the scene; indices are MuJoCo's enum values.
        unsafe {
            let flags = &mut segment_scene.ffi_mut().flags;
            flags[mjtRndFlag::mjRND_SEGMENT as usize] = 1;
            flags[mjtRndFlag::mjRND_IDCOLOR as usize] = 1;
            // Ids need no sky.
            flags[mjtRndFlag::mjRND_SKYBOX as usize] = 0;
        }
        let vis = model.vis();
        let extent = model.stat().extent as f32;
        Ok(Renderer {
            scene,
            segment_scene,
            context,
            segment_context,
            _gl: gl,
            option: MjvOption::default(),
            perturb: MjvPerturb::default(),
            width,
            height,
            near: vis.map.znear * extent,
            far: vis.map.zfar * extent,
            raw_rgb: vec![0; width * height * 4],
            raw_depth: vec![0.0; width * height],
            raw_ids: vec![0; width * height * 4],
            geom_of_id: Vec::new(),
            // SAFETY: geom_rbound holds ngeom entries.
            geom_rbound: unsafe {
                std::slice::from_raw_parts(model.ffi().geom_rbound, model.ffi().ngeom as usize)
            }
            .iter()
            .map(|&r| r as f32)
            .collect(),
            cull: true,
            times: RenderTimes::default(),
        })
    }

    /// Leave out geoms wholly outside the view (on by default; the frames are the same either
    /// way, which the tests check with this switch).
    pub fn set_culling(&mut self, on: bool) {
        self.cull = on;
    }

    /// Where the last [`Renderer::render`] spent its time.
    pub fn times(&self) -> RenderTimes {
        self.times
    }

    /// Render the model's camera `camera_id` in the state of `data`.
    pub fn render<M: ModelType>(
        &mut self,
        data: &mut MjData<M>,
        camera_id: usize,
    ) -> Result<Frame, SimError> {
        let (w, h) = (self.width, self.height);
        let viewport = MjrRectangle::new(0, 0, w as i32, h as i32);
        let mut camera = MjvCamera::new_fixed(camera_id);
        let mut times = RenderTimes::default();

        let t = Instant::now();
        self.scene
            .update(data, &self.option, &self.perturb, &mut camera);
        times.update += t.elapsed();
        // Colour id (scene index + 1) to model geom id, once per frame instead of per pixel.
        let t = Instant::now();
        let scene = self.scene.ffi();
        self.geom_of_id.clear();
        self.geom_of_id.push(-1);
        for i in 0..scene.ngeom.max(0) as usize {
            // SAFETY: i < ngeom indexes the scene's geom buffer.
            let g = unsafe { &*scene.geoms.add(i) };
            self.geom_of_id
                .push(if g.objtype == mjtObj::mjOBJ_GEOM as i32 {
                    g.objid
                } else {
                    -1
                });
        }
        times.lookup += t.elapsed();
        front_to_back(&mut self.scene);
        if self.cull {
            cull_outside_view(&mut self.scene, &self.geom_rbound, w as f32 / h as f32);
        }
        let t = Instant::now();
        if !copy_scene(&self.scene, &mut self.segment_scene) {
            self.segment_scene
                .update(data, &self.option, &self.perturb, &mut camera);
        }
        times.update += t.elapsed();
        // Segmentation first, into its own framebuffer, and no glFinish between the passes:
        // binding the plain pass's framebuffer hands the short segmentation pass to llvmpipe's
        // rasteriser threads while this thread prepares the plain pass, and the first
        // read-back waits for both.
        let t = Instant::now();
        self.segment_context.offscreen();
        self.segment_scene.render(&viewport, &self.segment_context);
        times.render_segment += t.elapsed();
        let t = Instant::now();
        self.context.offscreen();
        self.scene.render(&viewport, &self.context);
        times.render += t.elapsed();

        let mut frame = Frame {
            width: w,
            height: h,
            rgb: vec![0; w * h * 3],
            depth: vec![0.0; w * h],
            geom: vec![-1; w * h],
        };
        let t = Instant::now();
        self.segment_context
            .read_pixels(Some(&mut self.raw_ids), None, &viewport)
            .map_err(crate::failed("reading the segmentation pixels"))?;
        times.read += t.elapsed();
        let t = Instant::now();
        convert_ids(&self.raw_ids, &self.geom_of_id, w, &mut frame.geom);
        times.convert += t.elapsed();
        let t = Instant::now();
        self.context
            .read_pixels(
                Some(&mut self.raw_rgb),
                Some(&mut self.raw_depth),
                &viewport,
            )
            .map_err(crate::failed("reading the colour and depth pixels"))?;
        times.read += t.elapsed();
        let t = Instant::now();
        convert_colour_and_depth(
            &self.raw_rgb,
            &self.raw_depth,
            (self.near, self.far),
            w,
            &mut frame.rgb,
            &mut frame.depth,
        );
        times.convert += t.elapsed();
        self.times = times;
        Ok(frame)
    }
}

const GL_RGBA: i32 = 0x1908;

/// RGBA and window depth (rows bottom-up) to RGB and metric z-depth (rows top-down).
fn convert_colour_and_depth(
    rgba: &[u8],
    window_depth: &[f32],
    (near, far): (f32, f32),
    w: usize,
    rgb: &mut [u8],
    depth: &mut [f32],
) {
    for (out, row) in rgb
        .chunks_exact_mut(w * 3)
        .zip(rgba.chunks_exact(w * 4).rev())
    {
        for (o, p) in out.chunks_exact_mut(3).zip(row.chunks_exact(4)) {
            o.copy_from_slice(&p[..3]);
        }
    }
    // Linearised as MjRenderer does; same operations, so the same bits.
    let k = 1.0 - near / far;
    for (out, row) in depth
        .chunks_exact_mut(w)
        .zip(window_depth.chunks_exact(w).rev())
    {
        for (d, z) in out.iter_mut().zip(row) {
            *d = near / (1.0 - z * k);
        }
    }
}

/// Colour ids (RGBA rows, bottom-up) to model geom ids (rows top-down).
fn convert_ids(ids: &[u8], lut: &[i32], w: usize, geom: &mut [i32]) {
    for (out, row) in geom.chunks_exact_mut(w).zip(ids.chunks_exact(w * 4).rev()) {
        for (g, id) in out.iter_mut().zip(row.chunks_exact(4)) {
            let id = id[0] as usize | (id[1] as usize) << 8 | (id[2] as usize) << 16;
            *g = lut.get(id).copied().unwrap_or(-1);
        }
    }
}

/// Opaque geoms nearest first and planes last, so the depth test rejects hidden fragments
/// before they are shaded (a software rasteriser pays for every shaded fragment). MuJoCo
/// draws transparent geoms in a pass of their own, sorted by itself, so their order is kept.
fn front_to_back(scene: &mut MjvScene) {
    // SAFETY: the first ngeom entries of the scene's geom buffer are initialised geoms.
    let geoms = unsafe {
        let s = scene.ffi_mut();
        std::slice::from_raw_parts_mut(s.geoms, s.ngeom.max(0) as usize)
    };
    let key = |g: &mujoco_rs::mujoco_c::mjvGeom| {
        (
            g.type_ == mjtGeom::mjGEOM_PLANE as i32,
            if g.transparent != 0 { 0.0 } else { g.camdist },
        )
    };
    geoms.sort_by(|a, b| {
        let (ka, kb) = (key(a), key(b));
        ka.0.cmp(&kb.0).then(ka.1.total_cmp(&kb.1))
    });
}

/// Drop the model geoms whose bounding sphere lies wholly outside the camera's frustum: they
/// give no fragment, but llvmpipe transforms, lights and clips every vertex of them on the
/// calling thread. Kept order; planes (unbounded) and non-model geoms always stay. The test is
/// padded, so only geoms certainly out of view go.
fn cull_outside_view(scene: &mut MjvScene, rbound: &[f32], aspect: f32) {
    // SAFETY: the first ngeom entries of the scene's geom buffer are initialised geoms.
    let (eyes, geoms) = unsafe {
        let s = scene.ffi_mut();
        (
            s.camera.clone(),
            std::slice::from_raw_parts_mut(s.geoms, s.ngeom.max(0) as usize),
        )
    };
    // Mono rendering uses the mean of the two eyes, which sit ipd/2 either side.
    let mut cam = eyes[0].clone();
    for k in 0..3 {
        cam.pos[k] = 0.5 * (eyes[0].pos[k] + eyes[1].pos[k]);
    }
    cam.frustum_center = 0.5 * (eyes[0].frustum_center + eyes[1].frustum_center);
    if cam.orthographic != 0 || cam.frustum_near <= 0.0 {
        return;
    }
    let (f, u) = (cam.forward, cam.up);
    let r = [
        f[1] * u[2] - f[2] * u[1],
        f[2] * u[0] - f[0] * u[2],
        f[0] * u[1] - f[1] * u[0],
    ];
    let dot = |a: [f32; 3], b: [f32; 3]| a[0] * b[0] + a[1] * b[1] + a[2] * b[2];
    let n = cam.frustum_near;
    let half = if cam.frustum_width != 0.0 {
        cam.frustum_width
    } else {
        0.5 * aspect * (cam.frustum_top - cam.frustum_bottom)
    };
    let (left, right) = (cam.frustum_center - half, cam.frustum_center + half);
    let (bottom, top) = (cam.frustum_bottom, cam.frustum_top);
    let inside = |g: &mujoco_rs::mujoco_c::mjvGeom| {
        if g.objtype != mjtObj::mjOBJ_GEOM as i32 || g.type_ == mjtGeom::mjGEOM_PLANE as i32 {
            return true;
        }
        let Some(&rb) = usize::try_from(g.objid).ok().and_then(|i| rbound.get(i)) else {
            return true;
        };
        let radius = rb * 1.05 + 0.01;
        let rel = [
            g.pos[0] - cam.pos[0],
            g.pos[1] - cam.pos[1],
            g.pos[2] - cam.pos[2],
        ];
        let (x, y, z) = (dot(rel, r), dot(rel, u), dot(rel, f));
        // Signed distance to each side plane through the eye, positive inside.
        let side = |a: f32, c: f32, edge: f32| (a * n - edge * c) / (n * n + edge * edge).sqrt();
        z + radius >= n
            && z - radius <= cam.frustum_far
            && side(x, z, left) >= -radius
            && -side(x, z, right) >= -radius
            && side(y, z, bottom) >= -radius
            && -side(y, z, top) >= -radius
    };
    let mut kept = 0;
    for i in 0..geoms.len() {
        if inside(&geoms[i]) {
            geoms.swap(kept, i);
            kept += 1;
        }
    }
    // SAFETY: shrinking ngeom only hides entries; the scene is rebuilt every frame.
    unsafe { scene.ffi_mut().ngeom = kept as i32 };
}

/// The segmentation pass draws the same geoms as the plain one: copy them instead of a second
/// `mjv_updateScene`. False (nothing copied) where the scene has skins or flexes, whose
/// vertex buffers this does not copy.
fn copy_scene(from: &MjvScene, to: &mut MjvScene) -> bool {
    let f = from.ffi();
    // SAFETY: both scenes were made for the same model with the same maxgeom; the geoms and
    // the plain fields that mjr_render reads besides are copied.
    unsafe {
        let t = to.ffi_mut();
        if t.maxgeom < f.ngeom || f.nskin != 0 || f.nflex != 0 {
            return false;
        }
        // Planes (the floor) stay out of the segmentation pass: nothing stands behind them,
        // so leaving them out only turns their pixels into background, and the floor's fill
        // is the pass's largest cost on a software rasteriser. Each geom keeps its `segid`
        // (its index in the plain scene), so the colour ids and the lookup table still agree.
        let mut n = 0;
        for i in 0..f.ngeom as usize {
            let g = &*f.geoms.add(i);
            if g.type_ != mjtGeom::mjGEOM_PLANE as i32 {
                std::ptr::copy_nonoverlapping(g, t.geoms.add(n), 1);
                n += 1;
            }
        }
        t.ngeom = n as i32;
        t.nlight = f.nlight;
        t.lights = f.lights.clone();
        t.camera = f.camera.clone();
        t.enabletransform = f.enabletransform;
        t.translate = f.translate;
        t.rotate = f.rotate;
        t.scale = f.scale;
        t.stereo = f.stereo;
    }
    true
}
