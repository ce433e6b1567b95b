//! The thesis's figures with plotters: reward vs displacement (4.18), reward heatmap (4.19),
//! per-sample scatter (6.5), KDE of differences (6.6), NGVS trajectories on frames (6.8–6.11).

use std::path::Path;

use anyhow::Context;
use plot_font::{err, register_sans as register_font};
use plotters::prelude::*;

use crate::Sample;

pub fn all(out: &Path, samples: &[Sample]) -> anyhow::Result<()> {
    register_font()?;
    reward_vs_displacement(&out.join("fig_4_18_reward_vs_displacement.png"), samples)?;
    heatmap(&out.join("fig_4_19_reward_heatmap.png"), samples)?;
    scatter(&out.join("fig_6_5_per_sample.png"), samples)?;
    kde(&out.join("fig_6_6_kde_differences.png"), samples)?;
    for (i, s) in samples
        .iter()
        .filter(|s| s.trajectory.is_some())
        .enumerate()
    {
        trajectory(&out.join(format!("fig_6_{}_ngvs_trajectory.png", 8 + i)), s)?;
    }
    Ok(())
}

/// Accuracy against Δx (|Δz| ≤ 2 mm, blue) and against Δz (|Δx| ≤ 2 mm, red), metres, from the
/// ground-truth grid scans; Δz = −y (up), as the thesis plots it.
fn reward_vs_displacement(path: &Path, samples: &[Sample]) -> anyhow::Result<()> {
    let root = BitMapBackend::new(path, (1200, 500)).into_drawing_area();
    root.fill(&WHITE).map_err(err)?;
    let (left, right) = root.split_horizontally(600);
    for (area, horizontal) in [(left, true), (right, false)] {
        let pts: Vec<(f64, f64)> = samples
            .iter()
            .flat_map(|s| s.gt_grid.iter())
            .filter(|(o, _)| {
                if horizontal {
                    o[1].abs() <= 0.002
                } else {
                    o[0].abs() <= 0.002
                }
            })
            .map(|(o, a)| (if horizontal { o[0] } else { -o[1] }, *a))
            .collect();
        let color = if horizontal { BLUE } else { RED };
        let mut chart = ChartBuilder::on(&area)
            .caption(
                if horizontal {
                    "accuracy vs Δx (Δz ≈ 0)"
                } else {
                    "accuracy vs Δz (Δx ≈ 0)"
                },
                ("sans-serif", 22),
            )
            .margin(12)
            .x_label_area_size(40)
            .y_label_area_size(50)
            .build_cartesian_2d(-0.04f64..0.04, 0f64..1.02)
            .map_err(err)?;
        chart
            .configure_mesh()
            .x_desc(if horizontal { "Δx (m)" } else { "Δz (m)" })
            .y_desc("accuracy")
            .draw()
            .map_err(err)?;
        chart
            .draw_series(
                pts.iter()
                    .map(|p| Circle::new(*p, 2, color.mix(0.35).filled())),
            )
            .map_err(err)?;
    }
    root.present().map_err(err)?;
    Ok(())
}

/// Mean true accuracy per displacement cell over all scanned berries.
fn heatmap(path: &Path, samples: &[Sample]) -> anyhow::Result<()> {
    let mut cells: std::collections::BTreeMap<(i64, i64), (f64, usize)> = Default::default();
    let key = |v: f64| (v * 1e4).round() as i64; // 0.1 mm keys: the coarse grid is shared
    for s in samples {
        for (o, a) in &s.gt_grid {
            let e = cells.entry((key(o[0]), key(-o[1]))).or_insert((0.0, 0));
            e.0 += a;
            e.1 += 1;
        }
    }
    let step = {
        let mut xs: Vec<i64> = cells.keys().map(|k| k.0).collect();
        xs.dedup();
        xs.windows(2)
            .map(|w| w[1] - w[0])
            .filter(|d| *d > 0)
            .min()
            .unwrap_or(40) as f64
            / 1e4
    };
    let root = BitMapBackend::new(path, (760, 800)).into_drawing_area();
    root.fill(&WHITE).map_err(err)?;
    let (main, bar) = root.split_horizontally(680);
    let mut chart = ChartBuilder::on(&main)
        .caption(
            "mean accuracy over Δx, Δz (all scanned berries)",
            ("sans-serif", 20),
        )
        .margin(12)
        .x_label_area_size(40)
        .y_label_area_size(55)
        .build_cartesian_2d(-0.035f64..0.035, -0.042f64..0.042)
        .map_err(err)?;
    chart
        .configure_mesh()
        .x_desc("Δx (m)")
        .y_desc("Δz (m)")
        .disable_mesh()
        .draw()
        .map_err(err)?;
    let colour = |v: f64| {
        let v = v.clamp(0.0, 1.0);
        HSLColor(0.7 * (1.0 - v), 0.9, 0.5)
    };
    chart
        .draw_series(cells.iter().map(|((x, z), (sum, n))| {
            let (x, z) = (*x as f64 / 1e4, *z as f64 / 1e4);
            Rectangle::new(
                [
                    (x - step / 2.0, z - step / 2.0),
                    (x + step / 2.0, z + step / 2.0),
                ],
                colour(sum / *n as f64).filled(),
            )
        }))
        .map_err(err)?;
    let mut legend = ChartBuilder::on(&bar)
        .margin_top(50)
        .margin_bottom(52)
        .y_label_area_size(40)
        .build_cartesian_2d(0f64..1.0, 0f64..1.0)
        .map_err(err)?;
    legend
        .configure_mesh()
        .disable_x_axis()
        .disable_mesh()
        .draw()
        .map_err(err)?;
    legend
        .draw_series((0..100).map(|i| {
            let v = i as f64 / 100.0;
            Rectangle::new([(0.0, v), (1.0, v + 0.01)], colour(v).filled())
        }))
        .map_err(err)?;
    root.present().map_err(err)?;
    Ok(())
}

/// A method's name, colour and value per sample.
type Series = (&'static str, RGBColor, fn(&Sample) -> f64);

/// True accuracy per sample for the four methods.
fn scatter(path: &Path, samples: &[Sample]) -> anyhow::Result<()> {
    let root = BitMapBackend::new(path, (1300, 560)).into_drawing_area();
    root.fill(&WHITE).map_err(err)?;
    let lo = samples
        .iter()
        .map(|s| s.baseline.min(s.gbs).min(s.ngvs))
        .fold(1.0, f64::min)
        .max(0.0);
    let mut chart = ChartBuilder::on(&root)
        .caption("true normalised reward per sample", ("sans-serif", 22))
        .margin(12)
        .x_label_area_size(40)
        .y_label_area_size(50)
        .build_cartesian_2d(
            0f64..samples.len().max(1) as f64,
            (lo - 0.02).max(0.0)..1.01,
        )
        .map_err(err)?;
    chart
        .configure_mesh()
        .x_desc("sample")
        .y_desc("accuracy")
        .draw()
        .map_err(err)?;
    let series: [Series; 4] = [
        ("Baseline", RGBColor(31, 119, 180), |s| s.baseline),
        ("GBS", RGBColor(255, 127, 14), |s| s.gbs),
        ("NGVS", RGBColor(44, 160, 44), |s| s.ngvs),
        ("GT", RGBColor(214, 39, 40), |s| s.gt),
    ];
    for (name, c, f) in series {
        chart
            .draw_series(
                samples
                    .iter()
                    .enumerate()
                    .map(|(i, s)| Circle::new((i as f64, f(s)), 2, c.filled())),
            )
            .map_err(err)?
            .label(name)
            .legend(move |(x, y)| Circle::new((x + 10, y), 4, c.filled()));
    }
    chart
        .configure_series_labels()
        .position(SeriesLabelPosition::LowerRight)
        .background_style(WHITE.mix(0.8))
        .border_style(BLACK)
        .draw()
        .map_err(err)?;
    root.present().map_err(err)?;
    Ok(())
}

/// Gaussian KDE (Silverman's bandwidth) of NGVS − Baseline and NGVS − GBS.
fn kde(path: &Path, samples: &[Sample]) -> anyhow::Result<()> {
    let root = BitMapBackend::new(path, (900, 800)).into_drawing_area();
    root.fill(&WHITE).map_err(err)?;
    let (top, bottom) = root.split_vertically(400);
    let pairs: [(&str, Vec<f64>); 2] = [
        (
            "NGVS − Baseline",
            samples.iter().map(|s| s.ngvs - s.baseline).collect(),
        ),
        (
            "NGVS − GBS",
            samples.iter().map(|s| s.ngvs - s.gbs).collect(),
        ),
    ];
    for (area, (name, d)) in [top, bottom].into_iter().zip(pairs) {
        let n = d.len().max(2) as f64;
        let mean = d.iter().sum::<f64>() / n;
        let std = (d.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / (n - 1.0))
            .sqrt()
            .max(1e-4);
        let h = 1.06 * std * n.powf(-0.2);
        let (lo, hi) = d
            .iter()
            .fold((-0.1f64, 0.1f64), |(a, b), x| (a.min(*x), b.max(*x)));
        let xs: Vec<f64> = (0..=400)
            .map(|i| lo - 3.0 * h + (hi - lo + 6.0 * h) * i as f64 / 400.0)
            .collect();
        let ys: Vec<f64> = xs
            .iter()
            .map(|x| {
                d.iter()
                    .map(|xi| (-(x - xi).powi(2) / (2.0 * h * h)).exp())
                    .sum::<f64>()
                    / (n * h * (2.0 * std::f64::consts::PI).sqrt())
            })
            .collect();
        let ymax = ys.iter().copied().fold(0.0, f64::max) * 1.05;
        let mut chart = ChartBuilder::on(&area)
            .caption(
                format!("KDE of {name} (mean {mean:+.3})"),
                ("sans-serif", 20),
            )
            .margin(12)
            .x_label_area_size(40)
            .y_label_area_size(55)
            .build_cartesian_2d(xs[0]..xs[xs.len() - 1], 0f64..ymax.max(1e-6))
            .map_err(err)?;
        chart
            .configure_mesh()
            .x_desc("accuracy difference")
            .y_desc("density")
            .draw()
            .map_err(err)?;
        chart
            .draw_series(LineSeries::new(
                xs.iter().copied().zip(ys.iter().copied()),
                BLUE.stroke_width(2),
            ))
            .map_err(err)?;
        chart
            .draw_series(LineSeries::new(
                [(0.0, 0.0), (0.0, ymax)],
                BLACK.stroke_width(1),
            ))
            .map_err(err)?;
    }
    root.present().map_err(err)?;
    Ok(())
}

/// The frame at the PBVS pose, cropped around the spectrometer's aim and enlarged, with the
/// NGVS path: each visit's aim point as the first frame sees it.
fn trajectory(path: &Path, s: &Sample) -> anyhow::Result<()> {
    let t = s.trajectory.as_ref().expect("filtered");
    let (side, scale) = (200i64, 3i64);
    let (x0, y0) = (
        t.centre.0.round() as i64 - side / 2,
        t.centre.1.round() as i64 - side / 2,
    );
    let size = (side * scale) as u32;
    let mut buf = vec![0u8; (size * (size + 60) * 3) as usize];
    for y in 0..side * scale {
        for x in 0..side * scale {
            let (sx, sy) = (x0 + x / scale, y0 + y / scale);
            let d = ((y * side * scale + x) * 3) as usize;
            if sx >= 0 && sy >= 0 && (sx as usize) < t.width && (sy as usize) < t.height {
                let s = (sy as usize * t.width + sx as usize) * 3;
                buf[d..d + 3].copy_from_slice(&t.rgb[s..s + 3]);
            }
        }
    }
    {
        let root = BitMapBackend::with_buffer(&mut buf, (size, size + 60)).into_drawing_area();
        let (img, caption) = root.split_vertically(size);
        caption.fill(&WHITE).map_err(err)?;
        let to_px = |o: [f64; 2]| {
            (
                ((t.centre.0 + o[0] * t.px_per_m - x0 as f64) * scale as f64) as i32,
                ((t.centre.1 + o[1] * t.px_per_m - y0 as f64) * scale as f64) as i32,
            )
        };
        let pts: Vec<(i32, i32)> = t.visits.iter().map(|v| to_px(v.0)).collect();
        img.draw(&PathElement::new(
            pts.clone(),
            RGBColor(255, 40, 40).stroke_width(3),
        ))
        .map_err(err)?;
        let best = t
            .visits
            .iter()
            .enumerate()
            .max_by(|a, b| a.1.1.total_cmp(&b.1.1))
            .map(|b| b.0)
            .unwrap_or(0);
        for (i, (p, v)) in pts.iter().zip(&t.visits).enumerate() {
            let c = if i == best {
                RGBColor(40, 255, 40)
            } else {
                RGBColor(255, 230, 40)
            };
            img.draw(&Circle::new(*p, if i == best { 9 } else { 6 }, c.filled()))
                .map_err(err)?;
            img.draw(&Text::new(
                format!("{i}: {:.2}", v.1),
                (p.0 + 10, p.1 - 16),
                ("sans-serif", 18).into_font().color(&WHITE),
            ))
            .map_err(err)?;
        }
        caption
            .draw(&Text::new(
                format!(
                    "world {} berry {}: {} poses, {:?}; true accuracy {:.3} -> {:.3} (green: best predicted)",
                    s.world,
                    s.berry,
                    t.visits.len(),
                    t.stop,
                    t.true_acc.0,
                    t.true_acc.1
                ),
                (8, 20),
                ("sans-serif", 14),
            ))
            .map_err(err)?;
        root.present().map_err(err)?;
    }
    image::RgbImage::from_raw(size, size + 60, buf)
        .context("frame buffer")?
        .save(path)
        .with_context(|| format!("writing {}", path.display()))?;
    Ok(())
}
