use mujoco_rs::prelude::*;
use sim::render::Renderer;

const SCENE: &str = r#"
<mujoco>
  <visual><global offwidth="640" offheight="480"/><quality shadowsize="0"/></visual>
  <worldbody>
    <light pos="0 0 2" dir="0 0 -1"/>
    <geom name="berry" type="sphere" size="0.03" pos="0 0.28 0" rgba="0.8 0.1 0.1 1"/>
    <camera name="cam" pos="0 0 0" xyaxes="1 0 0 0 0 1" fovy="42"/>
  </worldbody>
</mujoco>"#;

#[test]
fn depth_and_segmentation_of_a_sphere() {
    let model = MjModel::from_xml_string(SCENE).unwrap();
    let mut data = model.make_data();
    data.forward();
    let mut renderer = Renderer::new(&model, 640, 480).unwrap();
    let frame = renderer.render(&mut data, 0).unwrap();
    let centre = 240 * 640 + 320;
    // The camera looks along world +y at a sphere of radius 3 cm centred 28 cm away.
    assert!(
        (frame.depth[centre] - 0.25).abs() < 0.002,
        "depth {}",
        frame.depth[centre]
    );
    assert_eq!(frame.geom[centre], 0, "the berry geom");
    assert_eq!(frame.geom[0], -1, "background");
    assert!(
        frame.rgb[centre * 3] > 100 && frame.rgb[centre * 3 + 1] < 80,
        "red at the centre"
    );
}

#[test]
fn deprojecting_a_depth_pixel_through_camera_info_lands_on_the_surface() {
    // An off-centre sphere: the camera looks along world +y with x right and z up, so the
    // optical frame is (x, -z, y) of the world.
    let scene = SCENE.replace(r#"pos="0 0.28 0""#, r#"pos="0.05 0.30 -0.03""#);
    let model = MjModel::from_xml_string(&scene).unwrap();
    let mut data = model.make_data();
    data.forward();
    let mut renderer = Renderer::new(&model, 640, 480).unwrap();
    let frame = renderer.render(&mut data, 0).unwrap();
    let k = camera::Intrinsics::from_fovy(640, 480, 42.0);
    let info = k.camera_info(Default::default());
    let from_info = camera::Intrinsics::from_camera_info(&info).unwrap();
    let centre = [0.05, 0.03, 0.30]; // optical frame
    let (u, v) = from_info.project(centre).unwrap();
    let mut checked = 0;
    for (du, dv) in [(0.0, 0.0), (8.0, 3.0), (-6.0, -7.0), (15.0, 0.0)] {
        let (pu, pv) = ((u + du).round(), (v + dv).round());
        let depth = frame.depth[pv as usize * 640 + pu as usize] as f64;
        let p = from_info.deproject(pu, pv, depth);
        let r =
            ((p[0] - centre[0]).powi(2) + (p[1] - centre[1]).powi(2) + (p[2] - centre[2]).powi(2))
                .sqrt();
        assert!(
            (r - 0.03).abs() < 0.001,
            "pixel ({pu}, {pv}) deprojects {r} m from the centre"
        );
        checked += 1;
    }
    assert_eq!(checked, 4);
}

/// Berries are meshes: their triangles must face outwards, or the renderer culls the near side
/// and depth reads the far side of the berry while rays (and the range finders) hit the near
/// one. Rendered depth and mj_ray must agree on the berry the camera faces.
#[test]
fn rendered_depth_on_a_berry_agrees_with_a_ray() {
    let mut sim = sim::Sim::new(1, &sim::world::WorldParams::default()).unwrap();
    let berry = sim.world.berries[2].clone();
    let q = sim.facing(berry.widest_centre(), 0.28).expect("reachable");
    sim.set_arm_positions(&q);
    let frame = sim.render().unwrap();
    let camera = sim.frame_pose(sim::COLOR_OPTICAL_FRAME).unwrap();
    let k = sim::intrinsics();
    let owner = sim.berry_of_geom().to_vec();
    let mut checked = 0;
    for v in (0..frame.height).step_by(7) {
        for u in (0..frame.width).step_by(7) {
            let i = v * frame.width + u;
            let g = frame.geom[i];
            if g < 0 || owner[g as usize] != Some(berry.id) {
                continue;
            }
            let ray_cam = k.deproject(u as f64, v as f64, 1.0);
            let dir = camera.rotation * nalgebra::Vector3::new(ray_cam[0], ray_cam[1], ray_cam[2]);
            let origin = nalgebra::Point3::from(camera.translation.vector);
            let Some(t) = sim.cast_ray(origin, dir, 2.0) else {
                continue;
            };
            // t is in units of dir, whose optical-axis component is 1: t is z-depth.
            let depth = frame.depth[i] as f64;
            assert!(
                (depth - t).abs() < 0.003,
                "pixel ({u}, {v}): render {depth:.4} m, ray {t:.4} m"
            );
            checked += 1;
        }
    }
    assert!(checked > 20, "only {checked} berry pixels checked");
}

/// Culling geoms outside the view must not change a single byte: seeded cameras all over the
/// aisle, looking at the plants from near and far, at two fields of view and two aspect ratios
/// (geoms straddling every frustum side); the robot's own D435 is checked in the sim's unit
/// tests.
#[test]
fn culling_geoms_outside_the_view_leaves_every_frame_unchanged() {
    use rand::{Rng, SeedableRng};
    use sim::world::{ModelExtras, World, WorldParams};
    let mut rng = rand::rngs::StdRng::seed_from_u64(21);
    let mut cameras = String::new();
    for i in 0..30 {
        let eye = [
            rng.random_range(-1.0..1.0),
            rng.random_range(-0.8..-0.15),
            rng.random_range(0.6..1.5),
        ];
        let target: [f64; 3] = [
            rng.random_range(-1.0..1.0),
            rng.random_range(-0.1..0.1),
            rng.random_range(0.8..1.2),
        ];
        let d = [target[0] - eye[0], target[1] - eye[1], target[2] - eye[2]];
        // MuJoCo cameras look along their -z: x = d × up, y = x × d.
        let x = [d[1], -d[0], 0.0];
        let y = [
            x[1] * d[2] - x[2] * d[1],
            x[2] * d[0] - x[0] * d[2],
            x[0] * d[1] - x[1] * d[0],
        ];
        let fovy = if i % 2 == 0 { 42 } else { 58 };
        cameras += &format!(
            "    <camera name=\"c{i}\" pos=\"{:.3} {:.3} {:.3}\" xyaxes=\"{:.4} {:.4} {:.4} {:.4} {:.4} {:.4}\" fovy=\"{fovy}\"/>\n",
            eye[0], eye[1], eye[2], x[0], x[1], x[2], y[0], y[1], y[2]
        );
    }
    let world = World::generate(3, &WorldParams::default()).unwrap();
    let model =
        MjModel::from_xml_string(&world.to_mjcf(&ModelExtras::worldbody(&cameras))).unwrap();
    let mut data = model.make_data();
    data.forward();
    for (w, h) in [(640, 480), (640, 240)] {
        let mut renderer = Renderer::new(&model, w, h).unwrap();
        for cam in 0..30 {
            renderer.set_culling(true);
            let culled = renderer.render(&mut data, cam).unwrap();
            renderer.set_culling(false);
            let all = renderer.render(&mut data, cam).unwrap();
            assert!(
                culled == all,
                "camera {cam} at {w}x{h}: {} pixels differ",
                (0..w * h)
                    .filter(
                        |&i| culled.rgb[i * 3..i * 3 + 3] != all.rgb[i * 3..i * 3 + 3]
                            || culled.depth[i].to_bits() != all.depth[i].to_bits()
                            || culled.geom[i] != all.geom[i]
                    )
                    .count()
            );
        }
    }
}
