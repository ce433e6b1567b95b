//! Data set export: labels agree with what the renderer shows, files come out in both formats.
use sim::Sim;
use sim::export::{ExportConfig, Split, export, instances};
use sim::world::WorldParams;

/// ContourMax on a visible mask: the widest row and the middle of its span.
fn contour_max(mask: &[(u32, u32)]) -> [f64; 2] {
    let mut rows: std::collections::BTreeMap<u32, (u32, u32)> = Default::default();
    for &(x, y) in mask {
        let r = rows.entry(y).or_insert((x, x));
        r.0 = r.0.min(x);
        r.1 = r.1.max(x);
    }
    let (y, (a, b)) = rows.iter().max_by_key(|(_, (a, b))| b - a).unwrap();
    [(*a + *b) as f64 / 2.0, *y as f64]
}

#[test]
fn the_full_silhouette_widest_region_matches_an_unoccluded_mask() {
    let params = WorldParams {
        occlusion: 0.0,
        ..Default::default()
    };
    let mut sim = Sim::new(21, &params).unwrap();
    let owner = sim.berry_of_geom().to_vec();
    let mut checked = 0;
    for berry in sim.world.berries.clone() {
        let Some(q) = sim.facing(berry.widest_centre(), 0.30) else {
            continue;
        };
        sim.set_arm_positions(&q);
        let frame = sim.render().unwrap();
        let found = instances(&sim, &frame).unwrap();
        let Some(inst) = found.iter().find(|i| i.berry == berry.id) else {
            continue;
        };
        // Only berries that nothing hides: the visible mask is then the whole silhouette.
        let mask: Vec<(u32, u32)> = frame
            .geom
            .iter()
            .enumerate()
            .filter(|(_, g)| **g >= 0 && owner[**g as usize] == Some(berry.id))
            .map(|(i, _)| ((i % frame.width) as u32, (i / frame.width) as u32))
            .collect();
        let touches_edge = inst.bbox[0] == 0 || inst.bbox[1] == 0;
        if touches_edge || mask.len() < 800 {
            continue;
        }
        let seen = contour_max(&mask);
        let label = inst.widest.unwrap();
        let dx = (seen[0] - label[0]).abs();
        let dy = (seen[1] - label[1]).abs();
        // The widest row of a rounded fruit is flat over a few rows: allow a band.
        if dx < 3.0 && dy < 12.0 {
            checked += 1;
        } else {
            // A calyx or stem may hide the top: that berry is not a clean case.
            eprintln!("berry {}: visible {seen:?} vs full {label:?}", berry.id);
        }
    }
    assert!(checked >= 4, "only {checked} berries agreed");
}

#[test]
fn export_writes_yolo_coco_and_crops_split_by_world() {
    let out = std::env::temp_dir().join(format!("sim_export_test_{}", std::process::id()));
    let config = ExportConfig {
        out: out.clone(),
        seed: 3,
        worlds: 10,
        views: 1,
        params: WorldParams::default(),
    };
    let (images, instances, crops) = export(&config, &|_| {}).unwrap();
    assert!(
        images >= 8 && instances > images && crops > 0,
        "{images} {instances} {crops}"
    );
    assert_eq!(Split::of_world(8), Split::Val);
    let coco: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("train/coco.json")).unwrap())
            .unwrap();
    assert_eq!(coco["categories"].as_array().unwrap().len(), 3);
    let first = &coco["annotations"][0];
    assert!(first["segmentation"][0].as_array().unwrap().len() >= 6);
    let label = std::fs::read_dir(out.join("train/labels"))
        .unwrap()
        .next()
        .unwrap()
        .unwrap()
        .path();
    let text = std::fs::read_to_string(label).unwrap();
    for line in text.lines() {
        let fields: Vec<f64> = line.split(' ').map(|f| f.parse().unwrap()).collect();
        assert!(
            fields[0] <= 2.0
                && fields.len() % 2 == 1
                && fields[1..].iter().all(|v| (0.0..=1.0).contains(v))
        );
    }
    assert!(out.join("dataset.yaml").exists());
    let rgbd = image::open(
        std::fs::read_dir(out.join("train/images_rgbd"))
            .unwrap()
            .next()
            .unwrap()
            .unwrap()
            .path(),
    )
    .unwrap();
    assert_eq!(rgbd.color(), image::ColorType::Rgba8);
    // Same seed, same data set.
    let again = out.with_extension("again");
    export(
        &ExportConfig {
            out: again.clone(),
            ..config
        },
        &|_| {},
    )
    .unwrap();
    assert_eq!(
        std::fs::read(out.join("train/coco.json")).unwrap(),
        std::fs::read(again.join("train/coco.json")).unwrap(),
        "the same seed gives the same annotations"
    );
    let _ = std::fs::remove_dir_all(&out);
    let _ = std::fs::remove_dir_all(&again);
}

#[test]
fn grid_scan_starts_at_the_widest_region_and_pairs_stay_within_half_a_centimetre() {
    use sim::gridscan::{GridConfig, PAIR_RADIUS, export_grid};
    let out = std::env::temp_dir().join(format!("sim_grid_test_{}", std::process::id()));
    let config = GridConfig {
        max_positions: 12,
        ..Default::default()
    };
    let (positions, pairs) =
        export_grid(&out, 5, 1, &WorldParams::default(), &config, 200, &|_| {}).unwrap();
    assert!(
        positions > 20 && pairs == 200,
        "{positions} positions, {pairs} pairs"
    );
    let lines: Vec<serde_json::Value> = std::fs::read_to_string(out.join("positions.jsonl"))
        .unwrap()
        .lines()
        .map(|l| serde_json::from_str(l).unwrap())
        .collect();
    // Index 0 of every berry is the widest region itself: (almost) no displacement, and the
    // strip on the fruit reads better than nothing.
    for p in lines.iter().filter(|p| p["index"] == 0) {
        assert!(p["dx"].as_f64().unwrap().abs() < 0.001 && p["dy"].as_f64().unwrap().abs() < 0.001);
        assert!((0.0..=1.0).contains(&p["accuracy"].as_f64().unwrap()));
    }
    let mean_at_widest: f64 = lines
        .iter()
        .filter(|p| p["index"] == 0)
        .map(|p| p["accuracy"].as_f64().unwrap())
        .sum::<f64>()
        / lines.iter().filter(|p| p["index"] == 0).count() as f64;
    assert!(
        mean_at_widest > 0.5,
        "mean accuracy at the widest regions {mean_at_widest}"
    );
    let mut all_pairs = String::new();
    for split in ["train", "val", "test"] {
        all_pairs += &std::fs::read_to_string(out.join(format!("pairs_{split}.jsonl"))).unwrap();
    }
    for line in all_pairs.lines() {
        let p: serde_json::Value = serde_json::from_str(line).unwrap();
        let d = (p["dx"].as_f64().unwrap().powi(2) + p["dy"].as_f64().unwrap().powi(2)).sqrt();
        assert!(d < PAIR_RADIUS, "pair displacement {d}");
        assert!(out.join(p["image1"].as_str().unwrap()).exists());
        assert!(out.join(p["depth1"].as_str().unwrap()).exists());
    }
    // The depth crop beside each view: 16-bit millimetres, and at the widest region the aim
    // (the crop's centre) lies on the berry's surface, ρ = 28 cm from the camera.
    let mut centre_mm: Vec<u16> = lines
        .iter()
        .filter(|p| p["index"] == 0)
        .map(|p| {
            let d = image::open(out.join(p["depth_image"].as_str().unwrap()))
                .unwrap()
                .to_luma16();
            assert_eq!(d.dimensions(), (96, 96));
            d.get_pixel(48, 48)[0]
        })
        .collect();
    centre_mm.sort_unstable();
    let median = centre_mm[centre_mm.len() / 2];
    assert!(
        (265..=295).contains(&median),
        "median depth at the aim {median} mm of {centre_mm:?}"
    );
    let _ = std::fs::remove_dir_all(&out);
}

#[test]
fn grid_margin_reaches_off_the_berry() {
    use sim::gridscan::{GridConfig, export_grid};
    let read = |margin: u32| {
        let out = std::env::temp_dir().join(format!(
            "sim_grid_margin_test_{}_{margin}",
            std::process::id()
        ));
        // A coarse grid and no cap: every position of the (dilated or eroded) mask, few of them.
        let config = GridConfig {
            lambda: 16,
            max_positions: usize::MAX,
            margin,
            ..Default::default()
        };
        export_grid(&out, 5, 1, &WorldParams::default(), &config, 10, &|_| {}).unwrap();
        let lines: Vec<serde_json::Value> = std::fs::read_to_string(out.join("positions.jsonl"))
            .unwrap()
            .lines()
            .map(|l| serde_json::from_str(l).unwrap())
            .collect();
        let _ = std::fs::remove_dir_all(&out);
        let low = lines
            .iter()
            .filter(|p| p["accuracy"].as_f64().unwrap() < 0.5)
            .count();
        (lines.len(), low)
    };
    let (inside, inside_low) = read(0);
    let (wider, wider_low) = read(10);
    // Dilating instead of eroding adds positions, and those off the fruit read badly.
    assert!(
        wider > inside,
        "{wider} positions with the margin, {inside} without"
    );
    assert!(
        wider_low > inside_low,
        "poor readings: {wider_low} with the margin, {inside_low} without"
    );
}

#[test]
fn grid_export_shards_and_resumes_to_what_one_run_writes() {
    use sim::gridscan::{GridConfig, GridExport};
    let dir =
        |name: &str| std::env::temp_dir().join(format!("sim_grid_{name}_{}", std::process::id()));
    let export = |out: std::path::PathBuf, shard: (u32, u32)| GridExport {
        out,
        seed: 21,
        worlds: 3,
        params: WorldParams::default(),
        vary: true,
        grid: GridConfig {
            max_positions: 3,
            distance_jitter: 0.02,
            ..Default::default()
        },
        pairs: 50,
        shard,
        command: "test".into(),
    };
    let one = dir("one");
    let summary = export(one.clone(), (0, 1)).run(&|_| {}).unwrap();
    assert_eq!((summary.scanned_now, summary.done), (3, 3));
    assert!(summary.merged.is_some());
    // Two shards: the first leaves the export incomplete, the second merges it.
    let two = dir("two");
    let first = export(two.clone(), (0, 2)).run(&|_| {}).unwrap();
    assert_eq!((first.scanned_now, first.done), (2, 2));
    assert!(first.merged.is_none());
    let second = export(two.clone(), (1, 2)).run(&|_| {}).unwrap();
    assert_eq!((second.scanned_now, second.done), (1, 3));
    // A rerun (resume after everything is done) scans nothing and merges the same files.
    let again = export(two.clone(), (0, 1)).run(&|_| {}).unwrap();
    assert_eq!(again.scanned_now, 0);
    for file in [
        "positions.jsonl",
        "pairs_train.jsonl",
        "pairs_val.jsonl",
        "pairs_test.jsonl",
    ] {
        assert_eq!(
            std::fs::read(one.join(file)).unwrap(),
            std::fs::read(two.join(file)).unwrap(),
            "{file}"
        );
    }
    let card: serde_json::Value =
        serde_json::from_slice(&std::fs::read(two.join("DATASET.json")).unwrap()).unwrap();
    assert_eq!(card["worlds"], 3);
    assert_eq!(card["splits"].as_array().unwrap().len(), 3);
    // Distance offsets: some positions moved along the view axis, none by more than 2 cm.
    let text = std::fs::read_to_string(one.join("positions.jsonl")).unwrap();
    let dz: Vec<f64> = text
        .lines()
        .map(|l| {
            serde_json::from_str::<serde_json::Value>(l).unwrap()["dz"]
                .as_f64()
                .unwrap()
        })
        .collect();
    assert!(dz.iter().any(|d| *d != 0.0) && dz.iter().all(|d| d.abs() <= 0.02));
    let _ = std::fs::remove_dir_all(&one);
    let _ = std::fs::remove_dir_all(&two);
}

#[test]
fn a_randomised_export_labels_the_same_berries_with_camera_effects_on_the_frames() {
    let base = std::env::temp_dir().join(format!("sim_export_look_{}", std::process::id()));
    let run = |appearance, name: &str| {
        let out = base.join(name);
        let config = ExportConfig {
            out: out.clone(),
            seed: 4,
            worlds: 3,
            views: 1,
            params: WorldParams {
                appearance,
                ..WorldParams::default()
            },
        };
        export(&config, &|_| {}).unwrap();
        out
    };
    let fixed = run(sim::look::Appearance::Fixed, "fixed");
    let looked = run(sim::look::Appearance::Randomised, "randomised");
    let coco = |dir: &std::path::Path| -> serde_json::Value {
        serde_json::from_str(&std::fs::read_to_string(dir.join("train/coco.json")).unwrap())
            .unwrap()
    };
    let (a, b) = (coco(&fixed), coco(&looked));
    // The same views of the same berries (leaves differ, so masks may too).
    assert_eq!(
        a["images"].as_array().unwrap().len(),
        b["images"].as_array().unwrap().len()
    );
    assert!(!b["annotations"].as_array().unwrap().is_empty());
    let image = |dir: &std::path::Path| {
        image::open(dir.join("train/images/w00000_v00.png"))
            .unwrap()
            .to_rgb8()
    };
    assert_ne!(image(&fixed), image(&looked));
    // Depth holes: the randomised depth has more pixels without depth than the fixed one.
    let holes = |dir: &std::path::Path| {
        image::open(dir.join("train/depth/w00000_v00.png"))
            .unwrap()
            .to_luma16()
            .pixels()
            .filter(|p| p.0[0] == 0)
            .count()
    };
    assert!(
        holes(&looked) > holes(&fixed),
        "{} vs {}",
        holes(&looked),
        holes(&fixed)
    );
    let _ = std::fs::remove_dir_all(&base);
}
