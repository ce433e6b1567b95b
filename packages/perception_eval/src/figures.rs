//! The confusion matrix of thesis Fig. 6.1 as a PNG: rows are the true class, columns the
//! predicted one, each row normalised; the last row and column are background (detections of
//! nothing, berries nobody found).

use std::path::Path;

use anyhow::Context;
use plot_font::{err, register_sans as register_font};
use plotters::prelude::*;

pub fn confusion(
    path: &Path,
    title: &str,
    classes: &[&str],
    counts: &[Vec<u32>],
) -> anyhow::Result<()> {
    register_font()?;
    let n = counts.len();
    let labels: Vec<String> = classes
        .iter()
        .map(|s| s.to_string())
        .chain(std::iter::once("background".to_string()))
        .collect();
    let cell = 110i32;
    let (left, top) = (130i32, 70i32);
    let size = (
        left as u32 + cell as u32 * n as u32 + 30,
        top as u32 + cell as u32 * n as u32 + 60,
    );
    let root = BitMapBackend::new(path, size).into_drawing_area();
    root.fill(&WHITE).map_err(err)?;
    let font = |px: i32| ("sans-serif", px).into_font();
    root.draw(&Text::new(title.to_string(), (10, 10), font(18)))
        .map_err(err)?;
    root.draw(&Text::new("predicted →", (left + 10, top - 28), font(15)))
        .map_err(err)?;
    for (i, row) in counts.iter().enumerate() {
        let total: u32 = row.iter().sum();
        for (j, &c) in row.iter().enumerate() {
            let share = if total > 0 {
                c as f64 / total as f64
            } else {
                0.0
            };
            let shade = (255.0 * (1.0 - 0.85 * share)) as u8;
            let (x0, y0) = (left + j as i32 * cell, top + i as i32 * cell);
            root.draw(&Rectangle::new(
                [(x0, y0), (x0 + cell, y0 + cell)],
                RGBColor(shade, shade, 255).filled(),
            ))
            .map_err(err)?;
            root.draw(&Rectangle::new(
                [(x0, y0), (x0 + cell, y0 + cell)],
                BLACK.stroke_width(1),
            ))
            .map_err(err)?;
            let text = if total > 0 {
                format!("{share:.2}")
            } else {
                "-".into()
            };
            root.draw(&Text::new(text, (x0 + 30, y0 + 40), font(20)))
                .map_err(err)?;
            root.draw(&Text::new(format!("n={c}"), (x0 + 30, y0 + 68), font(13)))
                .map_err(err)?;
        }
        root.draw(&Text::new(
            labels[i].clone(),
            (8, top + i as i32 * cell + 45),
            font(15),
        ))
        .map_err(err)?;
    }
    for (j, l) in labels.iter().enumerate() {
        root.draw(&Text::new(
            l.clone(),
            (left + j as i32 * cell + 12, top - 10),
            font(14),
        ))
        .map_err(err)?;
    }
    root.draw(&Text::new(
        "rows: true class (normalised); background row = detections of nothing, column = missed berries",
        (10, top + n as i32 * cell + 20),
        font(12),
    ))
    .map_err(err)?;
    root.present()
        .with_context(|| format!("writing {}", path.display()))?;
    Ok(())
}
