use mujoco_rs::prelude::*;
use sim::render::{Frame, Renderer};
use sim::world::{Berry, BerryClass, ModelExtras, World, WorldParams};

const CAMERA: &str = r#"    <camera name="view" pos="0 -0.42 1.28" xyaxes="1 0 0 0 0.05 1" fovy="42"/>
"#;

fn render(world: &World) -> (Frame, MjModel) {
    let model = MjModel::from_xml_string(&world.to_mjcf(&ModelExtras::worldbody(CAMERA))).unwrap();
    let mut data = model.make_data();
    data.forward();
    let mut renderer = Renderer::new(&model, 320, 240).unwrap();
    let frame = renderer.render(&mut data, 0).unwrap();
    drop(data);
    (frame, model)
}

#[test]
fn same_seed_same_world_and_identical_images_other_seed_differs() {
    let p = WorldParams::default();
    let a = World::generate(5, &p).unwrap();
    let b = World::generate(5, &p).unwrap();
    let c = World::generate(6, &p).unwrap();
    assert_eq!(a, b);
    assert_ne!(a, c);
    assert_eq!(
        a.to_mjcf(&ModelExtras::worldbody(CAMERA)),
        b.to_mjcf(&ModelExtras::worldbody(CAMERA))
    );
    let (fa, _) = render(&a);
    let (fb, _) = render(&b);
    let (fc, _) = render(&c);
    assert!(
        fa.rgb == fb.rgb && fa.depth == fb.depth && fa.geom == fb.geom,
        "byte-identical renders"
    );
    assert_ne!(fa.rgb, fc.rgb);
}

#[test]
fn every_berry_is_a_named_geom_and_berries_show_in_the_segmentation() {
    let world = World::generate(11, &WorldParams::default()).unwrap();
    let (frame, model) = render(&world);
    let names: Vec<String> = (0..model.ffi().ngeom as usize)
        .map(|g| {
            model
                .id_to_name(MjtObjBase::mjOBJ_GEOM, g)
                .unwrap_or_default()
                .to_owned()
        })
        .collect();
    for berry in &world.berries {
        assert!(
            names.contains(&format!("berry_{}", berry.id)),
            "berry_{} missing",
            berry.id
        );
    }
    let berry_pixels = frame
        .geom
        .iter()
        .filter(|&&g| g >= 0 && names[g as usize].starts_with("berry_"))
        .count();
    assert!(
        berry_pixels > 500,
        "only {berry_pixels} berry pixels in view"
    );
}

#[test]
fn parameters_shape_the_world_and_bad_ones_are_refused() {
    let many = WorldParams {
        plants_per_row: 6,
        class_mix: [0.0, 0.0, 1.0],
        ..Default::default()
    };
    let w = World::generate(1, &many).unwrap();
    assert_eq!(w.plants.len(), 6);
    assert!(w.berries.iter().all(|b| b.class == BerryClass::Affected));
    let more_leaves = World::generate(
        1,
        &WorldParams {
            occlusion: 1.0,
            ..Default::default()
        },
    )
    .unwrap();
    let fewer = World::generate(
        1,
        &WorldParams {
            occlusion: 0.0,
            ..Default::default()
        },
    )
    .unwrap();
    assert!(more_leaves.leaves.len() > fewer.leaves.len());
    for bad in [
        WorldParams {
            plants_per_row: 0,
            ..Default::default()
        },
        WorldParams {
            occlusion: 2.0,
            ..Default::default()
        },
        WorldParams {
            class_mix: [0.0; 3],
            ..Default::default()
        },
        WorldParams {
            berries_per_plant_min: 5,
            berries_per_plant_max: 2,
            ..Default::default()
        },
    ] {
        assert!(World::generate(1, &bad).is_err(), "{bad:?}");
    }
}

#[test]
fn widest_region_is_on_the_surface_facing_the_viewer() {
    let world = World::generate(3, &WorldParams::default()).unwrap();
    let berry = &world.berries[0];
    let viewer = [berry.top[0], berry.top[1] - 0.3, berry.top[2]];
    let w = berry.widest_region(viewer);
    let c = berry.widest_centre();
    let r: f64 = (0..3).map(|i| (w[i] - c[i]).powi(2)).sum::<f64>().sqrt();
    assert!((r - berry.diameter / 2.0).abs() < 1e-9);
    assert!(w[1] < c[1], "towards the aisle");
    for shape in 0..sim::world::BERRY_SHAPES {
        let t = Berry::widest_fraction(shape);
        assert!((0.1..0.7).contains(&t), "shape {shape} widest at {t}");
    }
}

fn compiled_render(world: &World) -> Frame {
    let model = world.compile(&ModelExtras::worldbody(CAMERA)).unwrap();
    let mut data = model.make_data();
    data.forward();
    let mut renderer = Renderer::new(&model, 320, 240).unwrap();
    renderer.render(&mut data, 0).unwrap()
}

#[test]
fn a_randomised_look_keeps_the_geometry_and_changes_the_pixels() {
    use sim::look::Appearance;
    let fixed = World::generate(11, &WorldParams::default()).unwrap();
    for appearance in [Appearance::Randomised, Appearance::Shifted] {
        let params = WorldParams {
            appearance,
            ..Default::default()
        };
        let looked = World::generate(11, &params).unwrap();
        // The look has its own random stream: the same berries, leaves and plants.
        assert_eq!(looked.berries, fixed.berries);
        assert_eq!(looked.leaves, fixed.leaves);
        assert_eq!(looked.plants, fixed.plants);
        let look = looked.look.as_ref().expect("a drawn look");
        assert_eq!(look.appearance, appearance);
        assert!(!look.back_leaves.is_empty());
        assert_eq!(World::generate(11, &params).unwrap(), looked);
        let (a, b) = (compiled_render(&fixed), compiled_render(&looked));
        assert_ne!(a.rgb, b.rgb, "{appearance:?} renders like the fixed look");
        // Every berry in view is still a berry geom of the segmentation.
        let berries_in = |f: &Frame| {
            let model = World::compile(&looked, &ModelExtras::worldbody(CAMERA)).unwrap();
            let mut ids: Vec<u32> = f
                .geom
                .iter()
                .filter(|g| **g >= 0)
                .filter_map(|g| {
                    model
                        .id_to_name(MjtObjBase::mjOBJ_GEOM, *g as usize)
                        .and_then(|n| n.strip_prefix("berry_"))
                        .and_then(|id| id.parse().ok())
                })
                .collect();
            ids.sort_unstable();
            ids.dedup();
            ids
        };
        assert!(!berries_in(&b).is_empty(), "no berry in view");
        // Painted textures: a skin texture is not the flat colour it was declared with.
        let model = looked.compile(&ModelExtras::worldbody(CAMERA)).unwrap();
        let id = model
            .name_to_id(MjtObjBase::mjOBJ_TEXTURE, "skin_0_0")
            .expect("skin texture");
        // SAFETY: reading the texture's own bytes of the compiled model.
        let pixels = unsafe {
            let m = model.ffi();
            let n =
                (*m.tex_width.add(id) * *m.tex_height.add(id) * *m.tex_nchannel.add(id)) as usize;
            std::slice::from_raw_parts(m.tex_data.add(*m.tex_adr.add(id) as usize), n).to_vec()
        };
        let distinct: std::collections::BTreeSet<&[u8]> = pixels.chunks(3).collect();
        assert!(
            distinct.len() > 50,
            "{} colours on a ripe skin",
            distinct.len()
        );
    }
}

#[test]
fn the_fixed_look_writes_no_look_and_reads_back() {
    let world = World::generate(11, &WorldParams::default()).unwrap();
    let json = serde_json::to_string(&world).unwrap();
    assert!(!json.contains("look") && !json.contains("appearance"));
    let shifted = World::generate(
        11,
        &WorldParams {
            appearance: sim::look::Appearance::Shifted,
            ..Default::default()
        },
    )
    .unwrap();
    // serde_json's float parsing may move the last digit: compare what the look is made of.
    let back: World = serde_json::from_str(&serde_json::to_string(&shifted).unwrap()).unwrap();
    let (a, b) = (back.look.unwrap(), shifted.look.unwrap());
    assert_eq!(a.appearance, b.appearance);
    assert_eq!(a.ground, b.ground);
    assert_eq!(a.back_leaves.len(), b.back_leaves.len());
    assert_eq!(a.distractors.len(), b.distractors.len());
}
