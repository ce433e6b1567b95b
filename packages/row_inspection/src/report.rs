//! The row report a grower reads: every berry (where it hangs, its class, Brix and how good the
//! reading was), per-stop timing, as `row_report.csv`, `row_report.json` and a self-contained
//! `row_report.html` (SVG figures inline; the per-berry images beside it in `images/`).

use std::fmt::Write as _;
use std::path::{Path, PathBuf};

use mobile_base::Pose2;
use plotters::prelude::*;
use serde::{Deserialize, Serialize};

use crate::RowError;
use crate::map::{BerryMap, BerryState};
use crate::plan::{Row, Stop};

pub const CLASS_NAMES: [&str; 3] = ["ripe", "unripe", "affected"];
/// Class colours of the report and the RViz markers: red, green, brown.
pub const CLASS_COLOURS: [[u8; 3]; 3] = [[214, 39, 40], [44, 160, 44], [140, 86, 75]];

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct BerryReport {
    pub id: u32,
    pub class: String,
    /// Widest region in `odom`, metres.
    pub position: [f64; 3],
    /// Metres from the row's start, and height above the floor.
    pub along_row: f64,
    pub height: f64,
    /// inspected | failed | out_of_reach | skipped | pending
    pub outcome: String,
    pub reason: String,
    pub accuracy: Option<f64>,
    pub predicted_accuracy: Option<f64>,
    pub brix: Option<f64>,
    pub stop: Option<usize>,
    pub sightings: u32,
    pub score: f32,
    pub seconds: Option<f64>,
    /// Paths relative to the report: the detector's view with this berry highlighted, and the
    /// view at the final pose with the strip of light.
    pub detector_image: Option<String>,
    pub final_image: Option<String>,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct StopReport {
    pub index: usize,
    pub pose: Pose2,
    /// Along-row metres this stop reaches.
    pub reach: [f64; 2],
    pub drive_seconds: f64,
    pub inspect_seconds: f64,
    pub found: usize,
    pub inspected: usize,
    /// "ok", or why the stop ended early (navigation abort, cancel).
    pub outcome: String,
}

impl StopReport {
    pub fn new(stop: &Stop) -> Self {
        StopReport {
            index: stop.index,
            pose: stop.pose,
            reach: stop.reach,
            drive_seconds: 0.0,
            inspect_seconds: 0.0,
            found: 0,
            inspected: 0,
            outcome: "ok".into(),
        }
    }
}

#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
pub struct Summary {
    pub found: usize,
    pub inspected: usize,
    pub failed: usize,
    pub out_of_reach: usize,
    pub skipped: usize,
    pub mean_accuracy: Option<f64>,
    pub mean_brix_ripe: Option<f64>,
    pub seconds: f64,
    pub seconds_per_berry: Option<f64>,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct RowReport {
    pub title: String,
    pub row: Row,
    pub method: String,
    pub stops: Vec<StopReport>,
    pub berries: Vec<BerryReport>,
    pub summary: Summary,
}

fn mean(v: impl Iterator<Item = f64>) -> Option<f64> {
    let (s, n) = v.fold((0.0, 0usize), |(s, n), x| (s + x, n + 1));
    (n > 0).then(|| s / n as f64)
}

impl RowReport {
    /// The report of `map` after the stops in `stops`; `images` gives each berry's image paths.
    pub fn new(
        title: &str,
        row: &Row,
        method: &str,
        stops: Vec<StopReport>,
        map: &BerryMap,
        images: &dyn Fn(u32) -> (Option<String>, Option<String>),
    ) -> RowReport {
        let berries: Vec<BerryReport> = map
            .berries
            .iter()
            .filter(|b| !matches!(b.state, BerryState::Merged(_)))
            .map(|b| {
                let (outcome, reason) = match &b.state {
                    BerryState::Pending => ("pending", String::new()),
                    BerryState::OutOfReach(r) => ("out_of_reach", r.clone()),
                    BerryState::Inspected => ("inspected", String::new()),
                    BerryState::Failed(r) | BerryState::Deferred(r) => ("failed", r.clone()),
                    BerryState::Skipped(r) => ("skipped", r.clone()),
                    BerryState::Merged(_) => unreachable!("filtered out above"),
                };
                let (detector_image, final_image) = images(b.id);
                BerryReport {
                    id: b.id,
                    class: CLASS_NAMES[b.class_id() as usize % 3].into(),
                    position: b.position,
                    along_row: row.along([b.position[0], b.position[1]]),
                    height: b.position[2],
                    outcome: outcome.into(),
                    reason,
                    accuracy: b.inspection.as_ref().map(|i| i.accuracy),
                    predicted_accuracy: b.inspection.as_ref().and_then(|i| i.predicted),
                    brix: b.inspection.as_ref().map(|i| i.brix),
                    stop: b.inspection.as_ref().map(|i| i.stop),
                    sightings: b.sightings,
                    score: b.best_score,
                    seconds: b.inspection.as_ref().map(|i| i.seconds),
                    detector_image,
                    final_image,
                }
            })
            .collect();
        let count = |o: &str| berries.iter().filter(|b| b.outcome == o).count();
        let seconds: f64 = stops
            .iter()
            .map(|s| s.drive_seconds + s.inspect_seconds)
            .sum();
        let inspected = count("inspected");
        let summary = Summary {
            found: berries.len(),
            inspected,
            failed: count("failed"),
            out_of_reach: count("out_of_reach") + count("pending"),
            skipped: count("skipped"),
            mean_accuracy: mean(berries.iter().filter_map(|b| b.accuracy)),
            mean_brix_ripe: mean(
                berries
                    .iter()
                    .filter(|b| b.class == "ripe")
                    .filter_map(|b| b.brix),
            ),
            seconds,
            seconds_per_berry: (inspected > 0).then(|| seconds / inspected as f64),
        };
        RowReport {
            title: title.into(),
            row: *row,
            method: method.into(),
            stops,
            berries,
            summary,
        }
    }

    pub fn to_csv(&self) -> String {
        let mut out = String::from(
            "id,class,x_odom,y_odom,z_odom,along_row_m,height_m,outcome,reason,accuracy,predicted_accuracy,brix,stop,sightings,score,seconds\n",
        );
        let opt = |v: Option<f64>| v.map_or(String::new(), |v| format!("{v:.4}"));
        for b in &self.berries {
            let _ = writeln!(
                out,
                "{},{},{:.4},{:.4},{:.4},{:.3},{:.3},{},\"{}\",{},{},{},{},{},{:.3},{}",
                b.id,
                b.class,
                b.position[0],
                b.position[1],
                b.position[2],
                b.along_row,
                b.height,
                b.outcome,
                b.reason.replace('"', "'"),
                opt(b.accuracy),
                opt(b.predicted_accuracy),
                opt(b.brix),
                b.stop.map_or(String::new(), |s| s.to_string()),
                b.sightings,
                b.score,
                opt(b.seconds),
            );
        }
        out
    }

    /// Write `row_report.{csv,json,html}` into `dir` (created); returns the HTML's path.
    pub fn write(&self, dir: &Path) -> Result<PathBuf, RowError> {
        std::fs::create_dir_all(dir).map_err(|e| RowError::Io(dir.display().to_string(), e))?;
        let write = |name: &str, text: &str| {
            let path = dir.join(name);
            std::fs::write(&path, text).map_err(|e| RowError::Io(path.display().to_string(), e))?;
            Ok::<_, RowError>(path)
        };
        write("row_report.csv", &self.to_csv())?;
        let json = serde_json::to_string_pretty(self).map_err(crate::report_failed("JSON"))?;
        write("row_report.json", &json)?;
        write("row_report.html", &self.to_html()?)
    }

    /// Berries along the row: position vs height, colour by class, size by Brix, failures as
    /// crosses (SVG).
    pub fn berry_plot(&self) -> Result<String, RowError> {
        fonts()?;
        let mut svg = String::new();
        {
            let root = SVGBackend::with_string(&mut svg, (900, 320)).into_drawing_area();
            root.fill(&WHITE).map_err(plot_err)?;
            let length = self.row.length().max(0.1);
            let (z0, z1) = self.berries.iter().fold((f64::MAX, f64::MIN), |(a, b), x| {
                (a.min(x.height), b.max(x.height))
            });
            let (z0, z1) = if z0 > z1 {
                (0.9, 1.5)
            } else {
                (z0 - 0.05, z1 + 0.05)
            };
            let mut chart = ChartBuilder::on(&root)
                .caption("Berries along the row", ("sans-serif", 18))
                .margin(10)
                .x_label_area_size(35)
                .y_label_area_size(50)
                .build_cartesian_2d(-0.1..length + 0.1, z0..z1)
                .map_err(plot_err)?;
            chart
                .configure_mesh()
                .x_desc("along the row (m)")
                .y_desc("height (m)")
                .draw()
                .map_err(plot_err)?;
            for b in &self.berries {
                let c = CLASS_COLOURS[CLASS_NAMES.iter().position(|n| *n == b.class).unwrap_or(0)];
                let colour = RGBColor(c[0], c[1], c[2]);
                let p = (b.along_row, b.height);
                if b.outcome == "inspected" {
                    let r = 3.0 + b.brix.unwrap_or(0.0).clamp(0.0, 14.0);
                    chart
                        .draw_series(std::iter::once(Circle::new(p, r as i32, colour.filled())))
                        .map_err(plot_err)?;
                } else {
                    chart
                        .draw_series(std::iter::once(Cross::new(p, 6, colour.stroke_width(2))))
                        .map_err(plot_err)?;
                }
            }
            root.present().map_err(plot_err)?;
        }
        Ok(svg)
    }

    /// Histogram of the readings' accuracy (0.05 bins).
    pub fn accuracy_histogram(&self) -> Result<String, RowError> {
        fonts()?;
        let mut bins = [0u32; 20];
        for a in self.berries.iter().filter_map(|b| b.accuracy) {
            bins[((a.clamp(0.0, 0.9999)) * 20.0) as usize] += 1;
        }
        let top = bins.iter().copied().max().unwrap_or(1).max(1);
        let mut svg = String::new();
        {
            let root = SVGBackend::with_string(&mut svg, (440, 280)).into_drawing_area();
            root.fill(&WHITE).map_err(plot_err)?;
            let mut chart = ChartBuilder::on(&root)
                .caption("Reading accuracy", ("sans-serif", 18))
                .margin(10)
                .x_label_area_size(35)
                .y_label_area_size(40)
                .build_cartesian_2d(0.0..1.0, 0u32..top + 1)
                .map_err(plot_err)?;
            chart
                .configure_mesh()
                .x_desc("accuracy (Eq. 4-2 map)")
                .y_desc("berries")
                .draw()
                .map_err(plot_err)?;
            chart
                .draw_series(bins.iter().enumerate().map(|(i, n)| {
                    let x = i as f64 / 20.0;
                    Rectangle::new([(x, 0), (x + 0.05, *n)], RGBColor(31, 119, 180).filled())
                }))
                .map_err(plot_err)?;
            root.present().map_err(plot_err)?;
        }
        Ok(svg)
    }

    /// Seconds per stop: driving and inspecting.
    pub fn stop_timing(&self) -> Result<String, RowError> {
        fonts()?;
        let top = self
            .stops
            .iter()
            .map(|s| s.drive_seconds + s.inspect_seconds)
            .fold(1.0, f64::max);
        let mut svg = String::new();
        {
            let root = SVGBackend::with_string(&mut svg, (440, 280)).into_drawing_area();
            root.fill(&WHITE).map_err(plot_err)?;
            let n = self.stops.len().max(1);
            let mut chart = ChartBuilder::on(&root)
                .caption("Time per stop", ("sans-serif", 18))
                .margin(10)
                .x_label_area_size(35)
                .y_label_area_size(40)
                .build_cartesian_2d(0.0..n as f64, 0.0..top * 1.1)
                .map_err(plot_err)?;
            chart
                .configure_mesh()
                .x_desc("stop")
                .y_desc("seconds (drive + inspect)")
                .draw()
                .map_err(plot_err)?;
            for (i, s) in self.stops.iter().enumerate() {
                let x = i as f64;
                chart
                    .draw_series([
                        Rectangle::new(
                            [(x + 0.1, 0.0), (x + 0.9, s.drive_seconds)],
                            RGBColor(127, 127, 127).filled(),
                        ),
                        Rectangle::new(
                            [
                                (x + 0.1, s.drive_seconds),
                                (x + 0.9, s.drive_seconds + s.inspect_seconds),
                            ],
                            RGBColor(255, 127, 14).filled(),
                        ),
                    ])
                    .map_err(plot_err)?;
            }
            root.present().map_err(plot_err)?;
        }
        Ok(svg)
    }

    pub fn to_html(&self) -> Result<String, RowError> {
        let s = &self.summary;
        let opt = |v: Option<f64>, d: usize| v.map_or("–".to_string(), |v| format!("{v:.d$}"));
        let mut h = String::new();
        let _ = write!(
            h,
            "<!DOCTYPE html>\n<html lang=\"en\"><head><meta charset=\"utf-8\"><title>{}</title>\n<style>body{{font-family:sans-serif;margin:1.5em;color:#222}}table{{border-collapse:collapse}}td,th{{border:1px solid #ccc;padding:3px 8px;text-align:right}}th{{background:#f3f3f3}}td.l{{text-align:left}}.figs{{display:flex;flex-wrap:wrap;gap:1em}}img.b{{height:120px}}</style></head><body>\n",
            html_escape(&self.title)
        );
        let _ = write!(
            h,
            "<h1>{}</h1>\n<p>Row from ({:.2}, {:.2}) to ({:.2}, {:.2}) in <code>odom</code>, {:.2} m; method <b>{}</b>; {} stops.</p>\n",
            html_escape(&self.title),
            self.row.start[0],
            self.row.start[1],
            self.row.end[0],
            self.row.end[1],
            self.row.length(),
            html_escape(&self.method),
            self.stops.len()
        );
        let _ = write!(
            h,
            "<table id=\"summary\"><tr><th>berries found</th><th>inspected</th><th>failed</th><th>out of reach</th><th>skipped</th><th>mean accuracy</th><th>mean Brix (ripe)</th><th>seconds</th><th>seconds / berry</th></tr>\n<tr><td>{}</td><td>{}</td><td>{}</td><td>{}</td><td>{}</td><td>{}</td><td>{}</td><td>{:.0}</td><td>{}</td></tr></table>\n",
            s.found,
            s.inspected,
            s.failed,
            s.out_of_reach,
            s.skipped,
            opt(s.mean_accuracy, 3),
            opt(s.mean_brix_ripe, 1),
            s.seconds,
            opt(s.seconds_per_berry, 1)
        );
        let _ = write!(
            h,
            "<h2>The row</h2>\n<p>Dots: inspected berries (size by Brix); crosses: not read. Colour: ripe red, unripe green, affected brown.</p>\n<div class=\"figs\">{}</div>\n<div class=\"figs\">{}{}</div>\n",
            self.berry_plot()?,
            self.accuracy_histogram()?,
            self.stop_timing()?
        );
        h.push_str("<h2>Berries</h2>\n<table id=\"berries\"><tr><th>id</th><th>class</th><th>along row (m)</th><th>height (m)</th><th>outcome</th><th>accuracy</th><th>Brix</th><th>stop</th><th>detector view</th><th>final pose</th><th class=\"l\">reason</th></tr>\n");
        for b in &self.berries {
            let img = |p: &Option<String>| {
                p.as_ref().map_or(String::new(), |p| {
                    format!(
                        "<a href=\"{0}\"><img class=\"b\" src=\"{0}\" alt=\"berry {1}\"></a>",
                        html_escape(p),
                        b.id
                    )
                })
            };
            let _ = writeln!(
                h,
                "<tr><td>{}</td><td class=\"l\">{}</td><td>{:.3}</td><td>{:.3}</td><td class=\"l\">{}</td><td>{}</td><td>{}</td><td>{}</td><td>{}</td><td>{}</td><td class=\"l\">{}</td></tr>",
                b.id,
                b.class,
                b.along_row,
                b.height,
                b.outcome,
                opt(b.accuracy, 3),
                opt(b.brix, 1),
                b.stop.map_or(String::new(), |s| s.to_string()),
                img(&b.detector_image),
                img(&b.final_image),
                html_escape(&b.reason)
            );
        }
        h.push_str("</table>\n<h2>Stops</h2>\n<table id=\"stops\"><tr><th>stop</th><th>x</th><th>y</th><th>reach (m along row)</th><th>drive s</th><th>inspect s</th><th>found</th><th>inspected</th><th class=\"l\">outcome</th></tr>\n");
        for s in &self.stops {
            let _ = writeln!(
                h,
                "<tr><td>{}</td><td>{:.3}</td><td>{:.3}</td><td>{:.2} – {:.2}</td><td>{:.1}</td><td>{:.1}</td><td>{}</td><td>{}</td><td class=\"l\">{}</td></tr>",
                s.index,
                s.pose.x,
                s.pose.y,
                s.reach[0],
                s.reach[1],
                s.drive_seconds,
                s.inspect_seconds,
                s.found,
                s.inspected,
                html_escape(&s.outcome)
            );
        }
        h.push_str("</table>\n</body></html>\n");
        Ok(h)
    }
}

/// The figures' labels need a registered font (plot_font: DejaVu Sans from the system).
fn fonts() -> Result<(), RowError> {
    plot_font::register_sans().map_err(|e| RowError::ReportCall {
        what: "the plot font".into(),
        source: e.into(),
    })
}

fn plot_err(e: impl std::fmt::Display) -> RowError {
    RowError::Report(format!("plot: {e}"))
}

fn html_escape(s: &str) -> String {
    s.replace('&', "&amp;")
        .replace('<', "&lt;")
        .replace('>', "&gt;")
        .replace('"', "&quot;")
}

/// One detection to draw on a report image.
pub struct Annotation<'a> {
    /// x, y, width, height, pixels.
    pub bbox: [f64; 4],
    pub class_id: u8,
    pub score: f32,
    /// The mask's pixels, if any (tinted with the class colour).
    pub mask: Option<&'a dyn Fn(u32, u32) -> bool>,
    /// The berry this image is about: a thicker yellow box.
    pub highlight: bool,
}

/// A report image: the colour frame with each detection's mask tinted, box and label drawn,
/// the target berry highlighted. PNG bytes.
pub fn annotate(
    rgb: &[u8],
    width: u32,
    height: u32,
    annotations: &[Annotation],
) -> Result<Vec<u8>, RowError> {
    let mut buffer = rgb.to_vec();
    if buffer.len() != (width * height * 3) as usize {
        return Err(RowError::Report(format!(
            "image buffer of {} bytes for {width}x{height}",
            buffer.len()
        )));
    }
    for a in annotations {
        if let Some(mask) = a.mask {
            let c = CLASS_COLOURS[a.class_id as usize % 3];
            let [x, y, w, h] = a.bbox.map(|v| v.max(0.0) as u32);
            for v in y..(y + h).min(height) {
                for u in x..(x + w).min(width) {
                    if mask(u, v) {
                        let i = ((v * width + u) * 3) as usize;
                        for k in 0..3 {
                            buffer[i + k] = ((buffer[i + k] as u16 + c[k] as u16) / 2) as u8;
                        }
                    }
                }
            }
        }
    }
    let text = plot_font::register_sans().is_ok();
    {
        let root = BitMapBackend::with_buffer(&mut buffer, (width, height)).into_drawing_area();
        for a in annotations {
            let c = CLASS_COLOURS[a.class_id as usize % 3];
            let colour = if a.highlight {
                RGBColor(255, 255, 0)
            } else {
                RGBColor(c[0], c[1], c[2])
            };
            let [x, y, w, h] = a.bbox.map(|v| v as i32);
            let thick = if a.highlight { 3 } else { 1 };
            root.draw(&Rectangle::new(
                [(x, y), (x + w, y + h)],
                colour.stroke_width(thick),
            ))
            .map_err(plot_err)?;
            if text {
                let label = format!("{} {:.2}", CLASS_NAMES[a.class_id as usize % 3], a.score);
                root.draw(&Text::new(
                    label,
                    (x, (y - 14).max(0)),
                    ("sans-serif", 13).into_font().color(&colour),
                ))
                .map_err(plot_err)?;
            }
        }
        root.present().map_err(plot_err)?;
    }
    let img = image::RgbImage::from_raw(width, height, buffer)
        .ok_or_else(|| RowError::Report("image buffer".into()))?;
    let mut png = Vec::new();
    img.write_to(&mut std::io::Cursor::new(&mut png), image::ImageFormat::Png)
        .map_err(crate::report_failed("PNG"))?;
    Ok(png)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::map::{BerryMap, InspectionRecord, Sighting};

    fn report() -> RowReport {
        let row = Row {
            start: [0.0, 0.0],
            end: [0.0, 2.0],
        };
        let mut map = BerryMap::new(0.025);
        map.observe(
            &[
                Sighting {
                    position: [1.2, 0.5, 1.2],
                    class_id: 0,
                    score: 0.9,
                },
                Sighting {
                    position: [1.2, 1.5, 1.1],
                    class_id: 1,
                    score: 0.8,
                },
            ],
            0,
        );
        map.berries[0].state = BerryState::Inspected;
        map.berries[0].inspection = Some(InspectionRecord {
            stop: 0,
            accuracy: 0.93,
            brix: 9.1,
            predicted: Some(0.9),
            seconds: 6.0,
            target: [1.2, 0.5, 1.2],
        });
        map.berries[1].state = BerryState::Failed("lost <by> the tracker".into());
        let stops = vec![StopReport {
            index: 0,
            pose: Pose2::default(),
            reach: [0.0, 2.0],
            drive_seconds: 2.0,
            inspect_seconds: 10.0,
            found: 2,
            inspected: 1,
            outcome: "ok".into(),
        }];
        RowReport::new("Row 1", &row, "ngvs", stops, &map, &|id| {
            (Some(format!("images/berry_{id}.png")), None)
        })
    }

    #[test]
    fn the_summary_counts_every_berry() {
        let r = report();
        assert_eq!(r.summary.found, 2);
        assert_eq!(r.summary.inspected, 1);
        assert_eq!(r.summary.failed, 1);
        assert_eq!(r.summary.mean_accuracy, Some(0.93));
        assert_eq!(r.summary.seconds_per_berry, Some(12.0));
        assert!((r.berries[1].along_row - 1.5).abs() < 1e-12);
    }

    #[test]
    fn csv_has_a_row_per_berry_and_html_has_the_tables_figures_and_images() {
        let r = report();
        let csv = r.to_csv();
        assert_eq!(csv.lines().count(), 3);
        assert!(csv.lines().nth(1).unwrap().starts_with("0,ripe,"));
        let html = r.to_html().unwrap();
        for part in [
            "id=\"summary\"",
            "id=\"berries\"",
            "id=\"stops\"",
            "Berries along the row",
            "Reading accuracy",
            "Time per stop",
            "images/berry_0.png",
            "lost &lt;by&gt; the tracker",
        ] {
            assert!(html.contains(part), "missing {part}");
        }
        assert_eq!(html.matches("<svg").count(), 3);
        let dir = std::env::temp_dir().join(format!("row_report_test_{}", std::process::id()));
        let path = r.write(&dir).unwrap();
        assert!(path.ends_with("row_report.html"));
        let back: RowReport =
            serde_json::from_str(&std::fs::read_to_string(dir.join("row_report.json")).unwrap())
                .unwrap();
        assert_eq!(back, r);
        std::fs::remove_dir_all(dir).ok();
    }

    #[test]
    fn annotated_images_are_pngs_with_the_box_drawn() {
        let (w, h) = (64u32, 48u32);
        let rgb = vec![40u8; (w * h * 3) as usize];
        let inside = |u: u32, v: u32| (20..30).contains(&u) && (10..20).contains(&v);
        let png = annotate(
            &rgb,
            w,
            h,
            &[Annotation {
                bbox: [18.0, 8.0, 14.0, 14.0],
                class_id: 0,
                score: 0.9,
                mask: Some(&inside),
                highlight: true,
            }],
        )
        .unwrap();
        let img = image::load_from_memory(&png).unwrap().to_rgb8();
        assert_eq!(img.dimensions(), (w, h));
        // The target's box is yellow; the mask is tinted red.
        assert_eq!(img.get_pixel(18, 15).0, [255, 255, 0]);
        assert!(img.get_pixel(25, 15).0[0] > 100);
        assert!(annotate(&rgb[1..], w, h, &[]).is_err());
    }
}
