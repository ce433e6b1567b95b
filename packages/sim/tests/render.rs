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
