//! In-process evaluation of the servoing methods on the simulator library (the same
//! `servoing` code the `servo` node runs), printing ours beside the thesis's:
//! Table 6.5 (accuracy model RMSE), Table 6.6 (PBVS distance offset), Table 6.7 (Baseline,
//! GBS, NGVS and GT over N unique berries), and writing Figures 4.18, 4.19, 6.5, 6.6 and
//! NGVS trajectories (6.8–6.11) as PNG.
//!
//! `cargo run --release -p servo_eval -- --n 1000 --grid-data data/accuracy/set1/grid`

mod plots;
mod robot;

use std::ops::ControlFlow;
use std::path::PathBuf;
use std::sync::atomic::{AtomicU64, AtomicUsize, Ordering};
use std::sync::{Arc, Mutex};
use std::time::Instant;

use anyhow::Context;
use clap::Parser;
use serde::Serialize;
use servoing::{
    AccuracyModel, GbsConfig, NgvsConfig, NgvsSelection, NgvsStop, OnnxAccuracyModel, PbvsConfig,
    Robot, Step, View, gbs, ngvs, pbvs,
};
use sim::world::{BerryClass, WorldParams};

use crate::robot::SimRobot;

#[derive(Parser, Clone)]
#[command(
    about = "Evaluate multi-step PBVS, GBS and NGVS on simulated berries (thesis Tables 6.5-6.7)"
)]
struct Cli {
    /// Unique berries to evaluate.
    #[arg(long, default_value_t = 100)]
    n: usize,
    /// Seed of the evaluation worlds (kept apart from the training worlds' seeds).
    #[arg(long, default_value_t = 2026)]
    seed: u64,
    #[arg(long, default_value_t = 3)]
    plants_per_row: u32,
    #[arg(long, default_value_t = 0.3)]
    occlusion: f64,
    #[arg(long, default_value_t = 1.0)]
    light: f64,
    /// The accuracy model.
    #[arg(long, default_value = "models/accuracy/accuracy.onnx")]
    model: PathBuf,
    /// A grid-scan data set folder (sim_export --grid) whose pairs_test.jsonl gives Table 6.5.
    #[arg(long)]
    grid_data: Option<PathBuf>,
    /// Table 6.5 on every pair of --grid-data (train, val and test files), for an export of
    /// worlds the model never saw, instead of its test split only.
    #[arg(long)]
    grid_all_pairs: bool,
    /// Where the figures and servo_eval.json go.
    #[arg(long, default_value = "packages/servoing/docs")]
    out: PathBuf,
    /// Worker threads (each has its own simulator and model session).
    #[arg(long, default_value_t = 2)]
    threads: usize,
    /// No camera noise (thesis Table 5.1 noise is on by default).
    #[arg(long)]
    no_noise: bool,
    /// Ground-truth scan: coarse grid spacing over the GBS range, metres (then 1 mm around the best).
    #[arg(long, default_value_t = 0.004)]
    gt_step: f64,
    /// NGVS gain (step = gain x gradient, both per cm), clip (cm) and stop threshold (per cm).
    #[arg(long, default_value_t = 1.0)]
    ngvs_gain: f64,
    #[arg(long, default_value_t = 3.0)]
    ngvs_clip: f64,
    #[arg(long, default_value_t = 0.02)]
    ngvs_threshold: f64,
    /// NGVS stays within this radius of the PBVS pose (m) and takes at most this many steps.
    #[arg(long, default_value_t = 0.03)]
    ngvs_max_radius: f64,
    #[arg(long, default_value_t = 12)]
    ngvs_max_iterations: usize,
    /// NGVS end pose: own (thesis) or consensus (mean prediction of every image on the way).
    #[arg(long, default_value = "own", value_parser = ["own", "consensus"])]
    ngvs_selection: String,
    /// GBS grid half ranges (m; thesis ±3.2 × ±3.9 cm) and the predicted gain it needs to move
    /// (-1: always, as the thesis).
    #[arg(long, default_value_t = GbsConfig::default().half_x)]
    gbs_half_x: f64,
    #[arg(long, default_value_t = GbsConfig::default().half_y)]
    gbs_half_y: f64,
    #[arg(long, default_value_t = GbsConfig::default().min_gain)]
    gbs_min_gain: f64,
    /// NGVS trajectories to draw.
    #[arg(long, default_value_t = 4)]
    trajectories: usize,
}

#[derive(Debug, Clone, Serialize)]
struct Sample {
    world: u64,
    berry: u32,
    baseline: f64,
    gbs: f64,
    ngvs: f64,
    /// Alternatives on the same runs: GBS always moving to its best grid point (the thesis);
    /// NGVS ending at the other selection rule's pick.
    gbs_thesis: f64,
    ngvs_thesis: f64,
    gt: f64,
    offset_cm: f64,
    truth_offset_cm: f64,
    pbvs_steps: usize,
    pbvs_converged: bool,
    gbs_offset: [f64; 2],
    /// GBS's best predicted accuracy over its grid minus the prediction for staying: with
    /// `baseline` and `gbs_thesis`, what any `--gbs-min-gain` would have given.
    gbs_predicted_gain: f64,
    ngvs_offset: [f64; 2],
    ngvs_iterations: usize,
    ngvs_stop: String,
    gbs_error: Option<String>,
    ngvs_error: Option<String>,
    #[serde(skip)]
    gt_grid: Vec<([f64; 2], f64)>,
    #[serde(skip)]
    trajectory: Option<Trajectory>,
}

#[derive(Debug, Clone)]
struct Trajectory {
    rgb: Vec<u8>,
    width: usize,
    height: usize,
    centre: (f64, f64),
    px_per_m: f64,
    visits: Vec<([f64; 2], f64)>,
    stop: NgvsStop,
    true_acc: (f64, f64),
}

#[derive(Default, Debug, Serialize)]
struct Skips {
    overview_unreachable: usize,
    not_detected: usize,
    pbvs_failed: usize,
    pbvs_reasons: Vec<String>,
}

fn params(cli: &Cli) -> WorldParams {
    WorldParams {
        plants_per_row: cli.plants_per_row,
        occlusion: cli.occlusion,
        light: cli.light,
        ..Default::default()
    }
}

fn go_on(_: &Step) -> ControlFlow<()> {
    ControlFlow::Continue(())
}

/// Every ripe and unripe berry of world `index`, one after another.
fn run_world(
    cli: &Cli,
    index: u64,
    model: &mut OnnxAccuracyModel,
    want_trajectories: &AtomicUsize,
    skips: &Mutex<Skips>,
) -> anyhow::Result<Vec<Sample>> {
    // Far from the training worlds (seed·7919 + w for small seeds).
    let world_seed = 1_000_000_007u64.wrapping_mul(cli.seed).wrapping_add(index);
    let sim = sim::Sim::new(world_seed, &params(cli))?;
    let mut robot = SimRobot::new(sim, world_seed, !cli.no_noise)?;
    let ngvs_config = NgvsConfig {
        gain: cli.ngvs_gain,
        clip: cli.ngvs_clip,
        threshold: cli.ngvs_threshold,
        max_radius: cli.ngvs_max_radius,
        max_iterations: cli.ngvs_max_iterations,
        selection: match cli.ngvs_selection.as_str() {
            "consensus" => NgvsSelection::Consensus,
            _ => NgvsSelection::Own,
        },
        ..Default::default()
    };
    let pbvs_config = PbvsConfig::default();
    let gbs_config = gbs_config(cli);
    let mut out = Vec::new();
    for berry in robot.sim.world.berries.clone() {
        if berry.class == BerryClass::Affected {
            continue;
        }
        robot.reseed(world_seed ^ (berry.id as u64).wrapping_mul(0x9E37_79B9_7F4A_7C15));
        // The scene view the pipeline starts from: 45 cm in front of the berry.
        if robot.approach(berry.widest_centre(), 0.34).is_err() {
            skips.lock().unwrap().overview_unreachable += 1;
            continue;
        }
        let (detections, _) = robot.detect()?;
        let Some(first) = detections.iter().find(|d| d.berry == berry.id) else {
            skips.lock().unwrap().not_detected += 1;
            continue;
        };
        let outcome = match pbvs(&mut robot, first.point, &pbvs_config, &mut go_on) {
            Ok(o) => o,
            Err(e) => {
                let mut s = skips.lock().unwrap();
                s.pbvs_failed += 1;
                if s.pbvs_reasons.len() < 20 {
                    s.pbvs_reasons
                        .push(format!("world {world_seed} berry {}: {e}", berry.id));
                }
                continue;
            }
        };
        let camera = robot
            .sim
            .frame_pose(sim::COLOR_OPTICAL_FRAME)?
            .translation
            .vector;
        let truth = berry.widest_region([camera.x, camera.y, camera.z]);
        // Table 6.6: what the spectrometer's axis meets (mj_ray), and the same against the
        // berry's analytic widest region.
        let offset_cm = robot.measured_offset()?.unwrap_or(f64::NAN) * 100.0;
        let truth_offset_cm = robot.distance_offset(truth)? * 100.0;
        let baseline = robot.accuracy()?;
        let (q0, c0) = (robot.joints(), robot.camera0());
        let frame0 = robot.last_frame.clone();

        let (gbs_acc, gbs_offset, gbs_error, gbs_thesis, gbs_predicted_gain) =
            match gbs(&mut robot, model, &gbs_config, &mut go_on) {
                Ok(o) => {
                    let acc = robot.accuracy()?;
                    // Where the thesis's GBS (no margin) goes: its best reachable grid point.
                    let mut ranked = o.grid.clone();
                    ranked.sort_by(|a, b| b.1.total_cmp(&a.1));
                    let thesis = match ranked
                        .iter()
                        .take(servoing::GBS_MAX_TRIES)
                        .find(|g| robot.try_offset(g.0))
                    {
                        Some(_) => robot.accuracy()?,
                        None => acc,
                    };
                    let gain = ranked.first().map_or(f64::NAN, |b| b.1 - o.stay);
                    (acc, o.offset, None, thesis, gain)
                }
                Err(e) => {
                    let acc = robot.accuracy()?;
                    (acc, [0.0, 0.0], Some(e.to_string()), acc, f64::NAN)
                }
            };
        robot.restore(q0, c0);
        let (ngvs_acc, ngvs_out, ngvs_error, ngvs_thesis) =
            match ngvs(&mut robot, model, &ngvs_config, &mut go_on) {
                Ok(o) => {
                    let acc = robot.accuracy()?;
                    // The other selection rule's pick on the same run.
                    let other = if o.offset == o.own_best {
                        o.consensus_best
                    } else {
                        o.own_best
                    };
                    let thesis = if other != o.offset && robot.try_offset(other) {
                        robot.accuracy()?
                    } else {
                        acc
                    };
                    (acc, Some(o), None, thesis)
                }
                Err(e) => {
                    let acc = robot.accuracy()?;
                    (acc, None, Some(e.to_string()), acc)
                }
            };
        robot.restore(q0, c0);
        let gt_grid = gt_scan(&mut robot, cli.gt_step)?;
        let gt = gt_grid.iter().map(|g| g.1).fold(baseline, f64::max);
        robot.restore(q0, c0);

        let trajectory = match (&ngvs_out, frame0) {
            (Some(o), Some(f))
                if want_trajectories.load(Ordering::Relaxed) > 0 && o.visits.len() >= 3 =>
            {
                want_trajectories.fetch_sub(1, Ordering::Relaxed);
                Some(Trajectory {
                    rgb: f.rgb,
                    width: f.width,
                    height: f.height,
                    centre: robot.view_centre(),
                    px_per_m: robot.intrinsics().fy / servoing::RHO,
                    visits: o.visits.iter().map(|v| (v.offset, v.predicted)).collect(),
                    stop: o.stop,
                    true_acc: (baseline, ngvs_acc),
                })
            }
            _ => None,
        };
        out.push(Sample {
            world: world_seed,
            berry: berry.id,
            baseline,
            gbs: gbs_acc,
            ngvs: ngvs_acc,
            gbs_thesis,
            ngvs_thesis,
            gt,
            offset_cm,
            truth_offset_cm,
            pbvs_steps: outcome.steps,
            pbvs_converged: outcome.converged,
            gbs_offset,
            gbs_predicted_gain,
            ngvs_offset: ngvs_out.as_ref().map_or([0.0, 0.0], |o| o.offset),
            ngvs_iterations: ngvs_out.as_ref().map_or(0, |o| o.visits.len()),
            ngvs_stop: ngvs_out
                .as_ref()
                .map_or("error".into(), |o| format!("{:?}", o.stop)),
            gbs_error,
            ngvs_error,
            gt_grid: gt_grid
                .into_iter()
                .filter(|g| g.0[2] == 0.0)
                .map(|g| ([g.0[0], g.0[1]], g.1))
                .collect(),
            trajectory,
        });
    }
    Ok(out)
}

fn gbs_config(cli: &Cli) -> GbsConfig {
    GbsConfig {
        half_x: cli.gbs_half_x,
        half_y: cli.gbs_half_y,
        min_gain: cli.gbs_min_gain,
        ..GbsConfig::default()
    }
}

/// Dense grid scan of the true accuracy around the PBVS pose over the thesis's GBS range: a coarse
/// grid, then 1 mm steps around its best. Entries are ([x, y, fine?], accuracy).
fn gt_scan(robot: &mut SimRobot, step: f64) -> anyhow::Result<Vec<([f64; 3], f64)>> {
    // The thesis's GBS range, wider than our default grid: GT is the best anywhere near.
    let g = GbsConfig::thesis();
    let nx = (2.0 * g.half_x / step).round() as i64;
    let ny = (2.0 * g.half_y / step).round() as i64;
    let mut out = Vec::new();
    for j in 0..=ny {
        for i in 0..=nx {
            let o = [-g.half_x + i as f64 * step, -g.half_y + j as f64 * step];
            if robot.try_offset(o) {
                out.push(([o[0], o[1], 0.0], robot.accuracy()?));
            }
        }
    }
    let Some(best) = out.iter().max_by(|a, b| a.1.total_cmp(&b.1)).map(|b| b.0) else {
        return Ok(out);
    };
    let r = (step / 0.001).round() as i64 / 2;
    for j in -r..=r {
        for i in -r..=r {
            if i == 0 && j == 0 {
                continue;
            }
            let o = [best[0] + i as f64 * 0.001, best[1] + j as f64 * 0.001];
            if robot.try_offset(o) {
                out.push(([o[0], o[1], 1.0], robot.accuracy()?));
            }
        }
    }
    Ok(out)
}

/// Table 6.5: RMSE of the model on the data set's held-out (test-split) pairs, or on all its
/// pairs, through ort.
fn model_rmse(
    model: &mut dyn AccuracyModel,
    grid: &std::path::Path,
    all_pairs: bool,
) -> anyhow::Result<(f64, usize, usize)> {
    let splits: &[&str] = if all_pairs {
        &["train", "val", "test"]
    } else {
        &["test"]
    };
    let mut se = 0.0;
    let mut n = 0;
    let mut berries = std::collections::BTreeSet::new();
    // File by file, so an error names the file and line it is in.
    for split in splits {
        let path = grid.join(format!("pairs_{split}.jsonl"));
        let text = std::fs::read_to_string(&path)
            .with_context(|| format!("reading {}", path.display()))?;
        for (i, line) in text.lines().enumerate() {
            let v: serde_json::Value = serde_json::from_str(line)
                .with_context(|| format!("{}:{}", path.display(), i + 1))?;
            let field = |k: &str| {
                v[k].as_f64()
                    .with_context(|| format!("{}:{}: no number '{k}'", path.display(), i + 1))
            };
            let image_path = grid.join(v["image1"].as_str().context("no image1")?);
            let img = image::open(&image_path)
                .with_context(|| format!("reading {}", image_path.display()))?
                .to_rgb8();
            let mut view = View::new(img.width(), img.into_raw())?;
            if let Some(depth) = v["depth1"].as_str() {
                let depth_path = grid.join(depth);
                let d = image::open(&depth_path)
                    .with_context(|| format!("reading {}", depth_path.display()))?
                    .to_luma16();
                view = view.with_depth(d.into_raw())?;
            }
            let p = model.predict(&view, &[[field("dx")?, field("dy")?]])?;
            se += (p[0].accuracy - field("accuracy2")?).powi(2);
            n += 1;
            berries.insert((v["world_seed"].as_u64(), v["berry"].as_u64()));
        }
    }
    anyhow::ensure!(
        n > 0,
        "{} has no pairs in pairs_{{{}}}.jsonl",
        grid.display(),
        splits.join(",")
    );
    Ok(((se / n as f64).sqrt(), n, berries.len()))
}

struct Stats {
    mean: f64,
    std: f64,
    margin: f64,
    min: f64,
    max: f64,
}

fn stats(v: &[f64]) -> Stats {
    let n = v.len().max(1) as f64;
    let mean = v.iter().sum::<f64>() / n;
    // Sample standard deviation, as numpy/pandas report it in the thesis's tables.
    let std = (v.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / (n - 1.0).max(1.0)).sqrt();
    Stats {
        mean,
        std,
        margin: 1.96 * std / n.sqrt(),
        min: v.iter().copied().fold(f64::INFINITY, f64::min),
        max: v.iter().copied().fold(f64::NEG_INFINITY, f64::max),
    }
}

fn main() -> anyhow::Result<()> {
    let cli = Cli::parse();
    params(&cli).validate().map_err(anyhow::Error::msg)?;
    anyhow::ensure!(
        cli.n > 0 && cli.threads > 0,
        "--n and --threads must be at least 1"
    );
    anyhow::ensure!(cli.gt_step >= 0.001, "--gt-step must be at least 0.001 m");
    std::fs::create_dir_all(&cli.out)?;
    let started = Instant::now();

    let mut model = OnnxAccuracyModel::load(&cli.model, 2).context("loading the accuracy model")?;
    let table65 = match &cli.grid_data {
        Some(g) => Some(model_rmse(&mut model, g, cli.grid_all_pairs)?),
        None => None,
    };

    let next_world = AtomicU64::new(0);
    let collected = AtomicUsize::new(0);
    let trajectories = AtomicUsize::new(cli.trajectories);
    let skips = Mutex::new(Skips::default());
    let results: Mutex<Vec<(u64, Vec<Sample>)>> = Mutex::new(Vec::new());
    let bar = indicatif::ProgressBar::new(cli.n as u64).with_style(
        indicatif::ProgressStyle::with_template(
            "{bar:40} {pos}/{len} berries {elapsed} (eta {eta})",
        )
        .expect("template"),
    );
    let failure: Mutex<Option<anyhow::Error>> = Mutex::new(None);
    let cli_arc = Arc::new(cli.clone());
    std::thread::scope(|s| {
        for _ in 0..cli.threads {
            s.spawn(|| {
                let mut model = match OnnxAccuracyModel::load(&cli_arc.model, 1) {
                    Ok(m) => m,
                    Err(e) => {
                        *failure.lock().unwrap() = Some(e.into());
                        return;
                    }
                };
                while collected.load(Ordering::SeqCst) < cli_arc.n
                    && failure.lock().unwrap().is_none()
                {
                    let w = next_world.fetch_add(1, Ordering::SeqCst);
                    match run_world(&cli_arc, w, &mut model, &trajectories, &skips) {
                        Ok(samples) => {
                            let got = collected.fetch_add(samples.len(), Ordering::SeqCst)
                                + samples.len();
                            bar.set_position(got.min(cli_arc.n) as u64);
                            results.lock().unwrap().push((w, samples));
                        }
                        Err(e) => *failure.lock().unwrap() = Some(e.context(format!("world {w}"))),
                    }
                }
            });
        }
    });
    bar.finish_and_clear();
    if let Some(e) = failure.into_inner().unwrap() {
        return Err(e);
    }
    // Worlds were handed out in order and each finished: the first N by (world, berry) do not
    // depend on the threads' timing.
    let mut worlds = results.into_inner().unwrap();
    worlds.sort_by_key(|w| w.0);
    let mut samples: Vec<Sample> = worlds.into_iter().flat_map(|w| w.1).collect();
    samples.truncate(cli.n);
    let secs = started.elapsed().as_secs_f64();
    let n = samples.len();
    let skips = skips.into_inner().unwrap();

    println!(
        "servo_eval: {n} berries, seed {}, {:.1} s ({:.2} s per berry, {} threads)",
        cli.seed,
        secs,
        secs / n.max(1) as f64,
        cli.threads
    );
    println!(
        "skipped: {} overview pose unreachable, {} not detected from it, {} PBVS failures",
        skips.overview_unreachable, skips.not_detected, skips.pbvs_failed
    );
    println!();
    match table65 {
        Some((rmse, pairs, berries)) => println!(
            "Table 6.5  accuracy model RMSE on held-out berries      ours {rmse:.3} ({pairs} test pairs, {berries} berries)   thesis 0.104"
        ),
        None => {
            println!("Table 6.5  (pass --grid-data DIR for the model's test RMSE; thesis 0.104)")
        }
    }
    let off: Vec<f64> = samples.iter().map(|s| s.offset_cm).collect();
    let o = stats(&off);
    let within = off.iter().filter(|x| x.abs() <= 1.0).count();
    println!();
    println!("Table 6.6  PBVS distance offset (cm)   ours (sim)   thesis sim   thesis real");
    println!(
        "  Minimum                              {:>10.3}   {:>10}   {:>11}",
        o.min, "0.000", "-0.970"
    );
    println!(
        "  Maximum                              {:>10.3}   {:>10}   {:>11}",
        o.max, "0.001", "0.820"
    );
    println!(
        "  Average                              {:>10.3}   {:>10}   {:>11}",
        o.mean, "0.000", "0.201"
    );
    println!(
        "  Std. Dev.                            {:>10.3}   {:>10}   {:>11}",
        o.std, "0.000", "0.479"
    );
    println!("  within ±1 cm: {within}/{n}");
    let thesis_rules: [(&str, Vec<f64>); 2] = [
        (
            "GBS, always move",
            samples.iter().map(|s| s.gbs_thesis).collect(),
        ),
        (
            if cli.ngvs_selection == "own" {
                "NGVS, consensus pick"
            } else {
                "NGVS, own-image pick"
            },
            samples.iter().map(|s| s.ngvs_thesis).collect(),
        ),
    ];
    let cols: [(&str, Vec<f64>, [f64; 3]); 4] = [
        (
            "Baseline",
            samples.iter().map(|s| s.baseline).collect(),
            [0.901, 0.114, 0.007],
        ),
        (
            "GBS",
            samples.iter().map(|s| s.gbs).collect(),
            [0.918, 0.115, 0.007],
        ),
        (
            "NGVS",
            samples.iter().map(|s| s.ngvs).collect(),
            [0.945, 0.077, 0.005],
        ),
        (
            "GT",
            samples.iter().map(|s| s.gt).collect(),
            [0.973, 0.047, 0.003],
        ),
    ];
    println!();
    println!("Table 6.7  true sensor accuracy over {n} berries: ours (thesis, N = 1000)");
    println!(
        "  {:<26}{:>18}{:>18}{:>18}{:>18}",
        "Metric", "Baseline", "GBS", "NGVS", "GT"
    );
    let st: Vec<Stats> = cols.iter().map(|c| stats(&c.1)).collect();
    let row = |name: &str, f: &dyn Fn(&Stats) -> f64, k: usize| {
        let cells: String = st
            .iter()
            .zip(&cols)
            .map(|(s, c)| format!("{:>18}", format!("{:.3} ({:.3})", f(s), c.2[k])))
            .collect();
        println!("  {name:<26}{cells}");
    };
    row("Mean", &|s| s.mean, 0);
    row("Standard Deviation", &|s| s.std, 1);
    row("Margin of Error (95% CI)", &|s| s.margin, 2);
    let gbs_fail = samples.iter().filter(|s| s.gbs_error.is_some()).count();
    let ngvs_fail = samples.iter().filter(|s| s.ngvs_error.is_some()).count();
    let better = |a: &dyn Fn(&Sample) -> f64, b: &dyn Fn(&Sample) -> f64| {
        samples.iter().filter(|s| a(s) > b(s) + 1e-9).count()
    };
    println!(
        "  NGVS better than baseline on {}/{n}, worse on {}; GBS better on {}, worse on {}; gap NGVS to GT {:.3}",
        better(&|s| s.ngvs, &|s| s.baseline),
        better(&|s| s.baseline, &|s| s.ngvs),
        better(&|s| s.gbs, &|s| s.baseline),
        better(&|s| s.baseline, &|s| s.gbs),
        st[3].mean - st[2].mean
    );
    let mean_iter = samples
        .iter()
        .map(|s| s.ngvs_iterations as f64)
        .sum::<f64>()
        / n.max(1) as f64;
    let mut stops = std::collections::BTreeMap::<&str, usize>::new();
    for s in &samples {
        *stops.entry(s.ngvs_stop.as_str()).or_default() += 1;
    }
    println!(
        "  NGVS: {mean_iter:.1} poses per berry on average, stops {stops:?}; GBS errors {gbs_fail}, NGVS errors {ngvs_fail}"
    );
    println!(
        "  GBS above moves only for a predicted gain >= {:.2}; NGVS above ends at the {} pick. The other rules on the same runs:",
        cli.gbs_min_gain, cli.ngvs_selection
    );
    let rule_stats: Vec<(String, Stats)> = thesis_rules
        .iter()
        .map(|(name, v)| (name.to_string(), stats(v)))
        .collect();
    for (name, s) in &rule_stats {
        println!(
            "    {name:<22} mean {:.3}  std {:.3}  margin {:.3}",
            s.mean, s.std, s.margin
        );
    }

    plots::all(&cli.out, &samples).context("drawing the figures")?;
    let json = serde_json::json!({
        "n": n, "seed": cli.seed, "seconds": secs, "seconds_per_berry": secs / n.max(1) as f64,
        "threads": cli.threads, "noise": !cli.no_noise,
        "world": {"plants_per_row": cli.plants_per_row, "occlusion": cli.occlusion, "light": cli.light},
        "ngvs": {"gain": cli.ngvs_gain, "clip": cli.ngvs_clip, "threshold": cli.ngvs_threshold, "max_radius": cli.ngvs_max_radius, "max_iterations": cli.ngvs_max_iterations, "selection": cli.ngvs_selection},
        "gbs": {"half_x": cli.gbs_half_x, "half_y": cli.gbs_half_y, "min_gain": cli.gbs_min_gain},
        "table_6_5_rmse": table65.map(|t| t.0),
        "thesis_rules": rule_stats.iter().map(|(name, s)| (name.clone(), serde_json::json!({"mean": s.mean, "std": s.std, "margin95": s.margin}))).collect::<serde_json::Map<_, _>>(),
        "table_6_6_cm": {"min": o.min, "max": o.max, "mean": o.mean, "std": o.std, "within_1cm": within},
        "table_6_7": cols.iter().zip(&st).map(|(c, s)| (c.0.to_string(), serde_json::json!({"mean": s.mean, "std": s.std, "margin95": s.margin}))).collect::<serde_json::Map<_, _>>(),
        "skips": skips,
        "samples": samples,
    });
    let path = cli.out.join("servo_eval.json");
    std::fs::write(&path, serde_json::to_string_pretty(&json)?)?;
    println!("\nfigures and {} written", path.display());
    Ok(())
}
