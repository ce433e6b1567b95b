//! The simulator as a [`servoing::Robot`] (shared by servo_eval and row_eval): camera moves through the arm's IK (teleported, as
//! the thesis's evaluation scores poses, not trajectories), observations from a rendered
//! frame with the D435's noise, and widest regions from either
//! - the deployed pipeline ([`Perception::Pipeline`], as the thesis evaluated): the detector
//!   ONNX on the colour and depth, the widest-region regressor on each ripe or unripe
//!   berry's expanded box, lifted by the 4×4 depth window on the mask (the `detector` and
//!   `widest_region` nodes' own library calls); or
//! - the segmentation as a perfect detector ([`Perception::Truth`]) plus the widest row of
//!   its silhouette and the same depth window.

use nalgebra::{Isometry3, Point3, Vector3};
use rand::SeedableRng;
use rand::rngs::StdRng;
use servoing::{Observation, Result, Robot, ServoError, View, view_centre};
use sim::render::Frame;
use sim::world::BerryClass;
use sim::{COLOR_OPTICAL_FRAME, Sim};

/// Fewer visible pixels than this and a berry is not detected.
const MIN_PIXELS: usize = 60;

/// Where the widest regions come from.
pub enum Perception {
    Truth,
    Pipeline {
        detector: Box<detector::Detector>,
        regressor: Box<widest_region::Regressor>,
    },
}

impl Perception {
    /// The deployed detector and widest-region regressor.
    pub fn pipeline(
        detector_model: &std::path::Path,
        regressor_model: &std::path::Path,
        confidence: f32,
    ) -> anyhow::Result<Perception> {
        use anyhow::Context;
        let config = vision::yolo::DecodeConfig {
            confidence,
            ..Default::default()
        };
        let detector = detector::Detector::load(detector_model, config)
            .with_context(|| format!("the detector {}", detector_model.display()))?;
        let regressor = widest_region::Regressor::load(regressor_model).with_context(|| {
            format!("the widest-region regressor {}", regressor_model.display())
        })?;
        Ok(Perception::Pipeline {
            detector: Box::new(detector),
            regressor: Box::new(regressor),
        })
    }
}

pub struct SimRobot<'p> {
    pub sim: Sim,
    base: Isometry3<f64>,
    /// Camera pose (base frame) at the last approach: the offset plane's origin.
    camera0: Isometry3<f64>,
    intrinsics: camera::Intrinsics,
    /// The URDF's projector offset below the camera (the view crop's).
    below: f64,
    centre: (f64, f64),
    rng: StdRng,
    noise: bool,
    perception: &'p mut Perception,
    pub last_frame: Option<Frame>,
    pub moves: usize,
    /// What the servo node's moves and observations would have taken, seconds of sim time.
    pub clock: MotionClock,
}

/// Sim time of the servo node's motions, by its own rules (`trajectory::move_duration`): a
/// move lasts the slowest joint's travel at `speed_fraction` of its URDF velocity limit (at
/// least 0.3 s), then the arm settles; an observation waits for a fresh frame and the detector.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MotionClock {
    pub speed_fraction: f64,
    pub settle: f64,
    pub observe: f64,
    pub elapsed: f64,
}

impl Default for MotionClock {
    fn default() -> Self {
        // The servo node's defaults (config: speed_fraction 0.3, settle_time 0.3 s); a frame
        // at 30 Hz and the detector's ~45 ms on this CPU.
        MotionClock {
            speed_fraction: 0.3,
            settle: 0.3,
            observe: 0.08,
            elapsed: 0.0,
        }
    }
}

/// One detected berry: its id (the evaluation's bookkeeping, never used by the servoing), its
/// widest-region point (world frame), the detected class (0 ripe, 1 unripe) and score.
#[derive(Debug, Clone, Copy)]
pub struct Detection {
    pub berry: u32,
    pub point: [f64; 3],
    pub class_id: u8,
    pub score: f32,
    /// The detection's box in the colour image: x, y, width, height, pixels.
    pub bbox: [f64; 4],
}

impl<'p> SimRobot<'p> {
    pub fn new(
        sim: Sim,
        noise_seed: u64,
        noise: bool,
        perception: &'p mut Perception,
    ) -> anyhow::Result<SimRobot<'p>> {
        let base = sim.frame_pose("base_link")?;
        let camera0 = base.inverse() * sim.frame_pose(COLOR_OPTICAL_FRAME)?;
        let below = sim
            .description
            .projector_below_camera()
            .map_err(|e| anyhow::anyhow!("{e}"))?;
        let intrinsics = sim::intrinsics();
        let centre = view_centre(
            intrinsics.cx,
            intrinsics.cy,
            intrinsics.fy,
            below,
            servoing::RHO,
        );
        Ok(SimRobot {
            sim,
            base,
            camera0,
            intrinsics,
            below,
            centre,
            rng: StdRng::seed_from_u64(noise_seed),
            noise,
            perception,
            last_frame: None,
            moves: 0,
            clock: MotionClock::default(),
        })
    }

    /// After the sim's base moved: the base and the approach origin follow it.
    pub fn base_moved(&mut self) -> anyhow::Result<()> {
        self.base = self.sim.frame_pose("base_link")?;
        self.camera0 = self.base.inverse() * self.sim.frame_pose(COLOR_OPTICAL_FRAME)?;
        Ok(())
    }

    /// The base_link pose in the world.
    pub fn base(&self) -> Isometry3<f64> {
        self.base
    }

    pub fn reseed(&mut self, seed: u64) {
        self.rng = StdRng::seed_from_u64(seed);
    }

    /// Where the view crop is centred in the colour image.
    pub fn view_centre(&self) -> (f64, f64) {
        self.centre
    }

    pub fn intrinsics(&self) -> &camera::Intrinsics {
        &self.intrinsics
    }

    /// Camera pose (base frame) at the last approach.
    pub fn camera0(&self) -> Isometry3<f64> {
        self.camera0
    }

    /// Render with the D435's noise; depth rounded to the aligned depth topic's millimetres.
    fn noisy_frame(&mut self) -> Result<Frame> {
        self.clock.elapsed += self.clock.observe;
        let mut frame = self
            .sim
            .render()
            .map_err(|e| robot_call("rendering the camera", e))?;
        if self.noise {
            camera::add_color_noise(
                &mut frame.rgb,
                camera::THESIS_COLOR_NOISE_STD,
                &mut self.rng,
            );
            camera::add_depth_noise(
                &mut frame.depth,
                &camera::DepthNoise::thesis_d435(),
                &mut self.rng,
            );
        }
        // The aligned depth topic is 16UC1 millimetres.
        for d in &mut frame.depth {
            *d = (*d * 1000.0).round() / 1000.0;
        }
        Ok(frame)
    }

    /// The accuracy model's view of a frame (the servo node's crop).
    fn view_of(&self, frame: &Frame) -> Result<View> {
        let k = &self.intrinsics;
        servoing::frame_view(
            &frame.rgb,
            Some(&frame.depth),
            (frame.width as u32, frame.height as u32),
            (k.cx, k.cy, k.fy),
            self.below,
            servoing::RHO,
        )
    }

    /// Render (with noise) and detect every ripe and unripe berry in view.
    pub fn detect(&mut self) -> Result<(Vec<Detection>, View)> {
        let frame = self.noisy_frame()?;
        let camera = self
            .sim
            .frame_pose(COLOR_OPTICAL_FRAME)
            .map_err(|e| robot_call("the camera's pose", e))?;
        let owner = self.sim.berry_of_geom().to_vec();
        let out = match &mut *self.perception {
            Perception::Truth => self.truth_detections(&frame, &camera, &owner),
            Perception::Pipeline {
                detector,
                regressor,
            } => pipeline_detections(
                detector,
                regressor,
                &frame,
                &self.intrinsics,
                &camera,
                &owner,
            )?,
        };
        let view = self.view_of(&frame)?;
        self.last_frame = Some(frame);
        Ok((out, view))
    }

    /// The segmentation as a perfect detector: every ripe and unripe berry with enough
    /// visible pixels, at the middle of its silhouette's widest row.
    fn truth_detections(
        &self,
        frame: &Frame,
        camera: &Isometry3<f64>,
        owner: &[Option<u32>],
    ) -> Vec<Detection> {
        let (w, h) = (frame.width, frame.height);
        // Pixel rows' spans per berry id.
        let mut spans: std::collections::BTreeMap<u32, (usize, Vec<(usize, usize)>)> =
            Default::default();
        for (i, g) in frame.geom.iter().enumerate() {
            let Some(Some(id)) = (*g >= 0).then(|| owner[*g as usize]) else {
                continue;
            };
            let e = spans
                .entry(id)
                .or_insert_with(|| (0, vec![(usize::MAX, 0); h]));
            e.0 += 1;
            let (u, v) = (i % w, i / w);
            let row = &mut e.1[v];
            row.0 = row.0.min(u);
            row.1 = row.1.max(u);
        }
        let mut out = Vec::new();
        for (id, (count, rows)) in spans {
            let class = self
                .sim
                .world
                .berries
                .iter()
                .find(|b| b.id == id)
                .map(|b| b.class);
            if count < MIN_PIXELS || class == Some(BerryClass::Affected) || class.is_none() {
                continue;
            }
            // The widest row of the silhouette; its middle is the widest region's pixel.
            let Some((v, (u0, u1))) = rows
                .iter()
                .enumerate()
                .filter(|(_, r)| r.0 != usize::MAX)
                .max_by_key(|(v, r)| (r.1 - r.0, usize::MAX - v))
            else {
                continue;
            };
            let u = (u0 + u1) / 2;
            // Thesis §6.4: the mean depth of a 4×4 window at the point (its berry pixels only).
            let mut sum = 0.0;
            let mut n = 0;
            for y in v.saturating_sub(2)..(v + 2).min(h) {
                for x in u.saturating_sub(2)..(u + 2).min(w) {
                    let g = frame.geom[y * w + x];
                    let z = frame.depth[y * w + x] as f64;
                    if g >= 0 && owner[g as usize] == Some(id) && z.is_finite() && z > 0.0 {
                        sum += z;
                        n += 1;
                    }
                }
            }
            if n == 0 {
                continue;
            }
            let p = self
                .intrinsics
                .deproject(u as f64, v as f64, sum / n as f64);
            let p = camera * Point3::new(p[0], p[1], p[2]);
            let v0 = rows.iter().position(|r| r.0 != usize::MAX).unwrap_or(0);
            let v1 = rows.iter().rposition(|r| r.0 != usize::MAX).unwrap_or(0);
            let (u0, u1) = rows
                .iter()
                .filter(|r| r.0 != usize::MAX)
                .fold((usize::MAX, 0), |(a, b), r| (a.min(r.0), b.max(r.1)));
            out.push(Detection {
                berry: id,
                point: [p.x, p.y, p.z],
                class_id: class.map_or(0, |c| c as u8),
                score: 1.0,
                bbox: [
                    u0 as f64,
                    v0 as f64,
                    (u1 + 1 - u0) as f64,
                    (v1 + 1 - v0) as f64,
                ],
            });
        }
        out
    }

    fn go(&mut self, q: [f64; 5]) {
        let q0 = self.sim.arm_positions();
        let limits = self.sim.description.arm_velocity_limits();
        let travel = trajectory::move_duration(&q0, &q, &limits, self.clock.speed_fraction);
        self.clock.elapsed += travel + self.clock.settle;
        self.sim.set_arm_positions(&q);
        self.moves += 1;
    }

    /// The joint positions now.
    pub fn joints(&self) -> [f64; 5] {
        self.sim.arm_positions()
    }

    /// Back to saved joints and approach origin.
    pub fn restore(&mut self, q: [f64; 5], camera0: Isometry3<f64>) {
        self.go(q);
        self.camera0 = camera0;
    }

    /// Sensor accuracy at the current pose (the spectrometer's own reading: ground truth).
    pub fn accuracy(&mut self) -> anyhow::Result<f64> {
        Ok(self.sim.spectrometer_reading()?.accuracy)
    }

    /// Offset without the trait's bookkeeping, for the ground-truth scan.
    pub fn try_offset(&mut self, offset: [f64; 2]) -> bool {
        self.offset(offset).is_ok()
    }

    /// Signed distance from the spectrometer's front face to `point` (world) along its axis,
    /// minus the 20 cm working distance.
    pub fn distance_offset(&self, point: [f64; 3]) -> anyhow::Result<f64> {
        let front = self.sim.frame_pose("projector_frame")?;
        let p = front.inverse() * Point3::new(point[0], point[1], point[2]);
        Ok(p.z - 0.20)
    }

    /// Table 6.6's achieved offset: the rendered scene's distance from the spectrometer's
    /// front face along the strip of light's axis (which PBVS puts on the widest region),
    /// minus the 20 cm working distance; `None` when that ray hits nothing within 0.5 m.
    pub fn measured_offset(&mut self) -> anyhow::Result<Option<f64>> {
        let front = self.sim.frame_pose("projector_frame")?;
        let dir = front.rotation * Vector3::z();
        Ok(self
            .sim
            .cast_ray(Point3::from(front.translation.vector), dir, 0.5)
            .map(|d| d - 0.20))
    }
}

/// The deployed pipeline on one frame: detector, widest-region regressor on each ripe or
/// unripe berry, lifted on the mask. Each detection is labelled with the berry most of its
/// mask covers (bookkeeping only: which berry the evaluation's sample is about).
fn pipeline_detections(
    detector: &mut detector::Detector,
    regressor: &mut widest_region::Regressor,
    frame: &Frame,
    intrinsics: &camera::Intrinsics,
    camera: &Isometry3<f64>,
    owner: &[Option<u32>],
) -> Result<Vec<Detection>> {
    let (w, h) = (frame.width as u32, frame.height as u32);
    // The aligned depth topic's zeros are "no return" (NaN to the detector).
    let depth: Vec<f32> = frame
        .depth
        .iter()
        .map(|d| {
            if d.is_finite() && *d > 0.0 {
                *d
            } else {
                f32::NAN
            }
        })
        .collect();
    let input = detector::Frame {
        width: w,
        height: h,
        rgb: &frame.rgb,
        depth_m: Some(&depth),
    };
    let found =
        detector
            .detect(&input, Some(intrinsics))
            .map_err(|e| ServoError::PerceptionCall {
                what: "detector".into(),
                source: Box::new(e),
            })?;
    let berries: Vec<&detector::Detection> = found
        .iter()
        .filter(|d| matches!(d.class_name.as_str(), "ripe" | "unripe"))
        .collect();
    let rgb = image::RgbImage::from_raw(w, h, frame.rgb.clone())
        .ok_or_else(|| ServoError::Robot("colour frame size".into()))?;
    let inputs: Vec<(vision::Mask, [f64; 4])> = berries
        .iter()
        .map(|d| (d.instance.mask.clone(), d.instance.bbox))
        .collect();
    let pixels = widest_region::widest_pixels(
        widest_region::Method::Regressor,
        Some(regressor),
        Some(&rgb),
        &inputs,
    )
    .map_err(|e| ServoError::PerceptionCall {
        what: "widest_region".into(),
        source: Box::new(e),
    })?;
    let mut out = Vec::new();
    for (((mask, bbox), uv), found) in inputs.iter().zip(pixels).zip(&berries) {
        let Some(uv) = uv else { continue };
        let Ok(p) = widest_region::lift(uv, &depth, intrinsics, Some(mask)) else {
            continue;
        };
        let mut votes: std::collections::BTreeMap<u32, usize> = Default::default();
        for (x, y) in mask.pixels() {
            let g = frame.geom[(y * w + x) as usize];
            if g >= 0
                && let Some(id) = owner[g as usize]
            {
                *votes.entry(id).or_default() += 1;
            }
        }
        let berry = votes
            .into_iter()
            .max_by_key(|v| v.1)
            .map_or(u32::MAX, |v| v.0);
        let p = camera * Point3::new(p[0], p[1], p[2]);
        out.push(Detection {
            berry,
            point: [p.x, p.y, p.z],
            class_id: if found.class_name == "ripe" { 0 } else { 1 },
            score: found.instance.score,
            bbox: *bbox,
        });
    }
    Ok(out)
}

impl Robot for SimRobot<'_> {
    fn approach(&mut self, target: [f64; 3], rho: f64) -> Result<()> {
        let q = self.sim.facing(target, rho).ok_or_else(|| {
            ServoError::Unreachable(format!(
                "no joint configuration within the limits faces ({:.3}, {:.3}, {:.3}) from {rho:.2} m",
                target[0], target[1], target[2]
            ))
        })?;
        self.go(q);
        self.camera0 = self.base.inverse()
            * self
                .sim
                .frame_pose(COLOR_OPTICAL_FRAME)
                .map_err(|e| robot_call("the camera's pose", e))?;
        Ok(())
    }

    fn offset(&mut self, offset: [f64; 2]) -> Result<()> {
        self.offset_3d([offset[0], offset[1], 0.0])
    }

    fn offset_3d(&mut self, offset: [f64; 3]) -> Result<()> {
        let r = self.camera0.rotation;
        let position =
            self.camera0.translation.vector + r * Vector3::new(offset[0], offset[1], offset[2]);
        let q = sim::scan::camera_ik(&self.sim.kinematics, position, r * Vector3::z()).map_err(
            |e| {
                ServoError::Unreachable(format!(
                    "camera at offset ({:.3}, {:.3}, {:.3}) m: {e}",
                    offset[0], offset[1], offset[2]
                ))
            },
        )?;
        self.go(q);
        Ok(())
    }

    /// GBS and NGVS need the view only: no detector run.
    fn view(&mut self) -> Result<View> {
        let frame = self.noisy_frame()?;
        let view = self.view_of(&frame)?;
        self.last_frame = Some(frame);
        Ok(view)
    }

    fn observe(&mut self) -> Result<Observation> {
        let (detections, view) = self.detect()?;
        Ok(Observation {
            berries: detections.iter().map(|d| d.point).collect(),
            view: Some(view),
        })
    }
}

/// A failed simulator call as a [`ServoError::RobotCall`] that keeps the sim's error.
fn robot_call(what: &str, e: sim::SimError) -> ServoError {
    ServoError::RobotCall {
        what: what.into(),
        source: Box::new(e),
    }
}
