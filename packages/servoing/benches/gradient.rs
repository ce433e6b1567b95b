//! Gradient evaluations per second of the committed accuracy models, v1 and the deployed v2
//! ensemble (target >= 300 on the project's 2-core CPU): one NGVS step is one call with the
//! zero displacement; GBS is one call with 320 displacements. Prints figures, asserts nothing.
//!
//! `cargo bench -p servoing --bench gradient`

use std::time::Instant;

use servoing::{AccuracyModel, GbsConfig, OnnxAccuracyModel, VIEW_SIDE, View};

fn main() {
    for name in ["accuracy_v2.onnx", "accuracy.onnx"] {
        let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
            .join("../../models/accuracy")
            .join(name);
        println!("{name}:");
        bench(&path);
    }
}

fn bench(path: &std::path::Path) {
    let side = VIEW_SIDE as usize;
    let rgb: Vec<u8> = (0..side * side * 3).map(|i| (i * 31 % 251) as u8).collect();
    let depth: Vec<u16> = (0..side * side)
        .map(|i| 260 + (i * 7 % 60) as u16)
        .collect();
    let view = View::new(VIEW_SIDE, rgb)
        .and_then(|v| v.with_depth(depth))
        .expect("view");
    for threads in [1, 2] {
        let mut model = OnnxAccuracyModel::load(path, threads).expect("model");
        for _ in 0..20 {
            model.predict(&view, &[[0.0, 0.0]]).expect("warm-up");
        }
        let n = 2000;
        let t = Instant::now();
        for _ in 0..n {
            std::hint::black_box(model.predict(&view, &[[0.0, 0.0]]).expect("predict"));
        }
        let s = t.elapsed().as_secs_f64();
        println!(
            "  NGVS step (accuracy + gradient, 1 displacement), {threads} thread(s): {:.0} evaluations/s ({:.2} ms each)",
            n as f64 / s,
            s * 1e3 / n as f64
        );
        let grid = GbsConfig::default().grid();
        let m = 200;
        let t = Instant::now();
        for _ in 0..m {
            std::hint::black_box(model.predict(&view, &grid).expect("predict"));
        }
        let s = t.elapsed().as_secs_f64();
        println!(
            "  GBS grid ({} displacements, one image), {threads} thread(s): {:.2} ms per grid, {:.0} gradient evaluations/s",
            grid.len(),
            s * 1e3 / m as f64,
            (m * grid.len()) as f64 / s
        );
    }
}
