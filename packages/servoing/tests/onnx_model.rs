//! The committed accuracy models (v1 RGB and RGB-D, v2 RGB with heads and the distance) through ONNX Runtime: the
//! gradient output against finite differences of the accuracy output, shapes, and clear errors
//! for bad models and inputs.

use std::path::PathBuf;

use servoing::{AccuracyModel, OnnxAccuracyModel, ServoError, VIEW_SIDE, View};

fn model_path() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../models/accuracy/accuracy.onnx")
}

/// The committed models: (path, takes depth).
fn models() -> [(PathBuf, bool); 3] {
    [
        (model_path(), false),
        (v2_path(), false),
        (
            PathBuf::from(env!("CARGO_MANIFEST_DIR"))
                .join("../../models/accuracy/accuracy_rgbd.onnx"),
            true,
        ),
    ]
}

/// A deterministic view: a red disc (a berry) with a bright bar (the strip) on dark leaves,
/// and its depth (a dome 28 cm away on leaves at 40 cm; RGB models ignore it).
fn view(shift: i32) -> View {
    let s = VIEW_SIDE as i32;
    let mut rgb = Vec::with_capacity((s * s * 3) as usize);
    let mut depth = Vec::with_capacity((s * s) as usize);
    for y in 0..s {
        for x in 0..s {
            let (dx, dy) = (x - s / 2 - shift, y - s / 2);
            let on_berry = dx * dx + dy * dy < 30 * 30;
            let px = if (dy.abs() < 3) && dx.abs() < 28 {
                [230, 210, 190]
            } else if on_berry {
                [170, 25, 30]
            } else {
                [30, 60 + ((x * 7 + y * 3) % 20) as u8, 25]
            };
            rgb.extend_from_slice(&px);
            depth.push(if on_berry {
                280 + ((dx * dx + dy * dy) / 60) as u16
            } else {
                400
            });
        }
    }
    View::new(VIEW_SIDE, rgb)
        .unwrap()
        .with_depth(depth)
        .unwrap()
}

#[test]
fn gradient_matches_finite_differences() {
    for (path, depth) in models() {
        gradient_matches_finite_differences_of(path, depth);
    }
}

fn gradient_matches_finite_differences_of(path: PathBuf, depth: bool) {
    let mut model = OnnxAccuracyModel::load(&path, 1).unwrap();
    assert_eq!(model.side(), VIEW_SIDE);
    assert_eq!(model.needs_depth(), depth, "{}", path.display());
    let h = 1e-4; // metres (0.01 cm in the graph's unit): float32 resolves it well
    let mut checked = 0;
    let mut largest: f64 = 0.0;
    for (shift, d) in [
        (0, [0.0, 0.0]),
        (8, [0.004, -0.003]),
        (-12, [-0.01, 0.012]),
        (4, [0.02, 0.025]),
    ] {
        let v = view(shift);
        let at = |m: &mut OnnxAccuracyModel, d: [f64; 2]| m.predict(&v, &[d]).unwrap()[0];
        let p = at(&mut model, d);
        assert!((0.0..=1.0).contains(&p.accuracy), "{p:?}");
        for axis in 0..2 {
            let (mut a, mut b) = (d, d);
            a[axis] += h;
            b[axis] -= h;
            let fd = (at(&mut model, a).accuracy - at(&mut model, b).accuracy) / (2.0 * h);
            let g = p.gradient[axis];
            largest = largest.max(g.abs());
            // Per metre; float32 central differences are good to ~1e-2 here.
            assert!(
                (fd - g).abs() <= 0.02 + 0.02 * g.abs(),
                "axis {axis} at {d:?} shift {shift}: analytic {g} vs finite difference {fd}"
            );
            checked += 1;
        }
    }
    assert_eq!(checked, 8);
    // Not a flat model: the comparison above is of real slopes.
    assert!(largest > 0.5, "largest gradient {largest} per metre");
}

#[test]
fn batches_agree_with_single_predictions() {
    for (path, _) in models() {
        batches_agree_with_single_predictions_of(path);
    }
}

fn batches_agree_with_single_predictions_of(path: PathBuf) {
    let mut model = OnnxAccuracyModel::load(path, 1).unwrap();
    let v = view(3);
    let ds = [[0.0, 0.0], [0.01, 0.0], [0.0, -0.02], [-0.03, 0.035]];
    let batch = model.predict(&v, &ds).unwrap();
    assert_eq!(batch.len(), 4);
    for (d, b) in ds.iter().zip(&batch) {
        let one = model.predict(&v, &[*d]).unwrap()[0];
        assert!((one.accuracy - b.accuracy).abs() < 1e-5);
        assert!((one.gradient[0] - b.gradient[0]).abs() < 1e-3);
    }
    assert!(model.predict(&v, &[]).unwrap().is_empty());
}

#[test]
fn bad_inputs_are_errors_and_the_model_keeps_working() {
    for (path, _) in models() {
        bad_inputs_are_errors_and_the_model_keeps_working_of(path);
    }
}

fn bad_inputs_are_errors_and_the_model_keeps_working_of(path: PathBuf) {
    let mut model = OnnxAccuracyModel::load(path, 1).unwrap();
    let small = View::new(8, vec![0; 8 * 8 * 3]).unwrap();
    assert!(
        matches!(model.predict(&small, &[[0.0, 0.0]]), Err(ServoError::Model(m)) if m.contains("96"))
    );
    assert!(matches!(
        model.predict(&view(0), &[[f64::NAN, 0.0]]),
        Err(ServoError::Model(_))
    ));
    assert!(model.predict(&view(0), &[[0.0, 0.0]]).is_ok());
    if model.needs_depth() {
        let mut no_depth = view(0);
        no_depth.depth_mm = None;
        assert!(matches!(
            model.predict(&no_depth, &[[0.0, 0.0]]),
            Err(ServoError::Model(m)) if m.contains("no depth")
        ));
        let mut short = view(0);
        short.depth_mm = Some(vec![280; 10]);
        assert!(model.predict(&short, &[[0.0, 0.0]]).is_err());
        assert!(model.predict(&view(0), &[[0.0, 0.0]]).is_ok());
    }
}

#[test]
fn missing_corrupt_and_wrong_models_fail_with_the_path() {
    let dir = std::env::temp_dir().join(format!("servoing-test-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let missing = dir.join("nope.onnx");
    let e = OnnxAccuracyModel::load(&missing, 1)
        .unwrap_err()
        .to_string();
    assert!(e.contains("nope.onnx") && e.contains("not found"), "{e}");
    let corrupt = dir.join("corrupt.onnx");
    std::fs::write(&corrupt, b"this is not a protobuf").unwrap();
    let e = OnnxAccuracyModel::load(&corrupt, 1)
        .unwrap_err()
        .to_string();
    assert!(e.contains("corrupt.onnx"), "{e}");
    // A cut-off download of the real model.
    let truncated = dir.join("truncated.onnx");
    let bytes = std::fs::read(model_path()).unwrap();
    std::fs::write(&truncated, &bytes[..bytes.len() / 3]).unwrap();
    let e = OnnxAccuracyModel::load(&truncated, 1)
        .unwrap_err()
        .to_string();
    assert!(e.contains("truncated.onnx"), "{e}");
    std::fs::remove_dir_all(&dir).ok();
}

fn v2_path() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../models/accuracy/accuracy_v2.onnx")
}

/// Model v2: displacements with the distance, an ensemble of heads. The gradient output
/// (all three axes) against finite differences of the accuracy, and the heads against the
/// mean they are reported beside.
#[test]
fn v2_gradient_over_three_axes_and_heads_are_consistent() {
    let mut model = OnnxAccuracyModel::load(v2_path(), 1).unwrap();
    assert!(model.distance_aware());
    assert!(model.heads() >= 2, "{model:?}");
    let h = 1e-4;
    let mut largest: f64 = 0.0;
    for (shift, d) in [
        (0, [0.0, 0.0, 0.0]),
        (8, [0.004, -0.003, 0.01]),
        (-12, [-0.01, 0.012, -0.015]),
    ] {
        let v = view(shift);
        let at = |m: &mut OnnxAccuracyModel, d: [f64; 3]| m.predict_3d(&v, &[d]).unwrap()[0];
        let p = at(&mut model, d);
        let heads = p.heads.expect("an ensemble answers per head");
        let mean = heads.accuracies().iter().sum::<f64>() / heads.count as f64;
        assert!((mean - p.accuracy).abs() < 1e-5, "{p:?}");
        let g = [p.gradient[0], p.gradient[1], p.distance_gradient];
        for axis in 0..3 {
            let head_mean =
                heads.gradients().iter().map(|g| g[axis]).sum::<f64>() / heads.count as f64;
            assert!((head_mean - g[axis]).abs() < 1e-3 + 1e-4 * g[axis].abs());
            let (mut a, mut b) = (d, d);
            a[axis] += h;
            b[axis] -= h;
            let fd = (at(&mut model, a).accuracy - at(&mut model, b).accuracy) / (2.0 * h);
            largest = largest.max(g[axis].abs());
            assert!(
                (fd - g[axis]).abs() <= 0.02 + 0.02 * g[axis].abs(),
                "axis {axis} at {d:?} shift {shift}: analytic {} vs finite difference {fd}",
                g[axis]
            );
        }
        // The in-plane call is the 3D call with no distance.
        let planar = model.predict(&v, &[[d[0], d[1]]]).unwrap()[0];
        let flat = at(&mut model, [d[0], d[1], 0.0]);
        assert!((planar.accuracy - flat.accuracy).abs() < 1e-6);
    }
    assert!(largest > 0.5, "largest gradient {largest} per metre");
}

/// A planar model refuses a distance instead of ignoring it.
#[test]
fn a_planar_model_refuses_a_distance() {
    let mut model = OnnxAccuracyModel::load(model_path(), 1).unwrap();
    assert!(!model.distance_aware());
    assert_eq!(model.heads(), 0);
    let e = model
        .predict_3d(&view(0), &[[0.0, 0.0, 0.01]])
        .unwrap_err()
        .to_string();
    assert!(e.contains("planar"), "{e}");
    assert!(model.predict_3d(&view(0), &[[0.01, 0.0, 0.0]]).is_ok());
}
