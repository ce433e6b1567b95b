//! `cargo xtask chaos`: the demo's inspection on a lossy network. Each loss level runs the
//! whole stack (config/demo.launch.yaml) and the `inspect` client in a network namespace of
//! its own whose loopback drops that share of incoming datagrams at random (iptables
//! `statistic`; this kernel has no netem). Nothing outside the namespace is touched, and the
//! namespace goes when the level ends, also on failure or Ctrl-C.

use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant};

use anyhow::{Context, Result, bail};

/// One level's outcome.
#[derive(Debug, Clone, serde::Serialize)]
pub struct LevelResult {
    pub scenario: String,
    pub loss_percent: f64,
    /// Datagrams the namespace's loopback received and dropped (iptables counters).
    pub datagrams: u64,
    pub dropped: u64,
    pub berries_found: u64,
    pub berries_inspected: u64,
    pub seconds: f64,
    pub mean_accuracy: f64,
    /// The inspection's own message and each failed berry's reason.
    pub message: String,
    pub failures: Vec<String>,
}

/// A network namespace that removes itself (and every process left in it) when dropped.
struct Namespace {
    name: String,
}

fn ip(args: &[&str]) -> Result<()> {
    let out = Command::new("ip")
        .args(args)
        .output()
        .with_context(|| "running ip (Debian package iproute2)".to_string())?;
    if !out.status.success() {
        bail!(
            "ip {}: {}",
            args.join(" "),
            String::from_utf8_lossy(&out.stderr).trim()
        );
    }
    Ok(())
}

impl Namespace {
    /// A namespace with its loopback up (multicast on, for DDS discovery) dropping
    /// `loss` (0..1) of what it receives.
    fn create(name: &str, loss: f64) -> Result<Namespace> {
        ip(&["netns", "add", name])?;
        let ns = Namespace {
            name: name.to_string(),
        };
        ip(&["-n", name, "link", "set", "lo", "up"])?;
        ip(&["-n", name, "link", "set", "lo", "multicast", "on"])?;
        ip(&["-n", name, "route", "add", "224.0.0.0/4", "dev", "lo"])?;
        if loss <= 0.0 {
            return Ok(ns);
        }
        let probability = format!("{loss:.4}");
        let rule = [
            "-A",
            "INPUT",
            "-i",
            "lo",
            "-m",
            "statistic",
            "--mode",
            "random",
            "--probability",
            &probability,
            "-j",
            "DROP",
        ];
        let status = ns
            .exec("iptables")
            .args(rule)
            .status()
            .context("running iptables (Debian package iptables; `cargo xtask setup`)")?;
        if !status.success() {
            bail!("iptables {} failed in namespace {name}", rule.join(" "));
        }
        Ok(ns)
    }

    /// `program` to run inside the namespace.
    fn exec(&self, program: impl AsRef<std::ffi::OsStr>) -> Command {
        let mut cmd = Command::new("ip");
        cmd.args(["netns", "exec", &self.name]).arg(program);
        cmd
    }

    /// (received, dropped) datagrams on the loopback: the rule's counters.
    fn counters(&self) -> (u64, u64) {
        let Ok(out) = self
            .exec("iptables")
            .args(["-L", "INPUT", "-v", "-x", "-n"])
            .output()
        else {
            return (0, 0);
        };
        let text = String::from_utf8_lossy(&out.stdout);
        let dropped = text
            .lines()
            .find(|l| l.contains("DROP"))
            .and_then(|l| l.split_whitespace().next()?.parse().ok())
            .unwrap_or(0);
        let received = self
            .exec("cat")
            .arg("/sys/class/net/lo/statistics/rx_packets")
            .output()
            .ok()
            .and_then(|o| String::from_utf8_lossy(&o.stdout).trim().parse().ok())
            .unwrap_or(0);
        (received, dropped)
    }
}

impl Drop for Namespace {
    fn drop(&mut self) {
        // Whatever still runs in it (a node the launcher left behind) goes first.
        if let Ok(out) = Command::new("ip")
            .args(["netns", "pids", &self.name])
            .output()
        {
            for pid in String::from_utf8_lossy(&out.stdout).split_whitespace() {
                let _ = Command::new("kill").args(["-KILL", pid]).status();
            }
        }
        if let Err(e) = ip(&["netns", "del", &self.name]) {
            eprintln!("chaos: removing namespace {}: {e:#}", self.name);
        }
    }
}

/// Pids of the processes in namespace `ns` whose command line runs `binary`.
fn pids_running(ns: &str, binary: &str) -> Vec<String> {
    let Ok(out) = Command::new("ip").args(["netns", "pids", ns]).output() else {
        return vec![];
    };
    String::from_utf8_lossy(&out.stdout)
        .split_whitespace()
        .filter(|pid| {
            std::fs::read(format!("/proc/{pid}/cmdline")).is_ok_and(|c| {
                c.split(|&b| b == 0)
                    .next()
                    .is_some_and(|exe| exe.ends_with(binary.as_bytes()))
            })
        })
        .map(str::to_owned)
        .collect()
}

/// One level: the stack and the client in a fresh namespace. With `freeze_detector_after`,
/// the detector is stopped (SIGSTOP: alive but silent, as a hung or partitioned node) that
/// many seconds into the inspection.
#[allow(clippy::too_many_arguments)]
fn run_level(
    root: &Path,
    out: &Path,
    loss_percent: f64,
    method: &str,
    timeout_s: f64,
    freeze_detector_after: Option<f64>,
    interrupted: &AtomicBool,
) -> Result<LevelResult> {
    let name = format!(
        "strawberry-chaos-{}-{loss_percent}{}",
        std::process::id(),
        if freeze_detector_after.is_some() {
            "-stopped"
        } else {
            ""
        }
    );
    let ns = Namespace::create(&name, loss_percent / 100.0)?;
    std::fs::create_dir_all(out)?;
    let bin = root.join("target/debug");
    let log = std::fs::File::create(out.join("launch.log"))?;
    let mut launch = ns
        .exec(bin.join("launch"))
        .current_dir(root)
        .arg("config/demo.launch.yaml")
        .stdout(log.try_clone()?)
        .stderr(log)
        .spawn()
        .context("starting the launcher in the namespace")?;
    let client_log = std::fs::File::create(out.join("inspect.log"))?;
    let mut client = ns
        .exec(bin.join("inspect"))
        .current_dir(root)
        .args([
            "--method",
            method,
            "--timeout",
            &timeout_s.to_string(),
            "--out",
        ])
        .arg(out)
        .stdout(client_log.try_clone()?)
        .stderr(client_log)
        .stdin(Stdio::null())
        .spawn()
        .context("starting inspect in the namespace")?;
    let started = Instant::now();
    let mut frozen: Vec<String> = Vec::new();
    let outcome = loop {
        if let Some(after) = freeze_detector_after
            && frozen.is_empty()
            && started.elapsed().as_secs_f64() >= after
        {
            frozen = pids_running(&name, "/detector");
            for pid in &frozen {
                let _ = Command::new("kill").args(["-STOP", pid]).status();
            }
            if frozen.is_empty() {
                super::interrupt(&mut client, "inspect", Duration::from_secs(5));
                break Err(anyhow::anyhow!("no detector process found to stop"));
            }
        }
        if interrupted.load(Ordering::SeqCst) {
            super::interrupt(&mut client, "inspect", Duration::from_secs(5));
            break Err(anyhow::anyhow!("interrupted"));
        }
        if let Some(status) = client.try_wait()? {
            break Ok(status);
        }
        if let Some(status) = launch.try_wait()? {
            super::interrupt(&mut client, "inspect", Duration::from_secs(5));
            break Err(anyhow::anyhow!(
                "the stack stopped ({status}) before the inspection ended; see {}",
                out.join("launch.log").display()
            ));
        }
        std::thread::sleep(Duration::from_millis(200));
    };
    let seconds = started.elapsed().as_secs_f64();
    let (datagrams, dropped) = ns.counters();
    for pid in &frozen {
        let _ = Command::new("kill").args(["-CONT", pid]).status();
    }
    super::interrupt(&mut launch, "launch", Duration::from_secs(20));
    drop(ns);
    let status = outcome?;
    let report = std::fs::read_to_string(out.join("report.json"));
    let Ok(report) = report else {
        let tail = std::fs::read_to_string(out.join("inspect.log")).unwrap_or_default();
        let tail: String = tail.lines().rev().take(5).collect::<Vec<_>>().join(" | ");
        return Ok(LevelResult {
            scenario: String::new(),
            loss_percent,
            datagrams,
            dropped,
            berries_found: 0,
            berries_inspected: 0,
            seconds,
            mean_accuracy: 0.0,
            message: format!("inspect exited {status} without a report: {tail}"),
            failures: vec![],
        });
    };
    let json: serde_json::Value = serde_json::from_str(&report).context("report.json")?;
    let berries = json["berries"].as_array().cloned().unwrap_or_default();
    let failures = berries
        .iter()
        .filter(|b| b["outcome"] != "succeeded")
        .map(|b| {
            format!(
                "track {}: {} ({})",
                b["track_id"],
                b["outcome"].as_str().unwrap_or("?"),
                b["reason"].as_str().unwrap_or("")
            )
        })
        .collect();
    Ok(LevelResult {
        scenario: String::new(),
        loss_percent,
        datagrams,
        dropped,
        berries_found: berries.len() as u64,
        berries_inspected: json["succeeded"].as_u64().unwrap_or(0),
        seconds: json["seconds"].as_f64().unwrap_or(seconds),
        mean_accuracy: json["mean_accuracy"].as_f64().unwrap_or(0.0),
        message: json["message"].as_str().unwrap_or("").to_string(),
        failures,
    })
}

/// Every level in turn; prints the table and writes `target/chaos/chaos.json`.
pub fn chaos(root: &Path, levels: &[f64], method: &str, timeout_s: f64) -> Result<()> {
    let mut runs: Vec<(String, f64, Option<f64>)> = levels
        .iter()
        .map(|&l| (format!("{l} % of datagrams dropped"), l, None))
        .collect();
    // A dead input: the detector stops answering a third into the no-loss inspection time.
    runs.push((
        "no loss, the detector stopped 15 s in".into(),
        0.0,
        Some(15.0),
    ));
    if !super::is_root() {
        bail!("chaos makes network namespaces and iptables rules: run it as root");
    }
    let interrupted = Arc::new(AtomicBool::new(false));
    {
        let flag = Arc::clone(&interrupted);
        ctrlc::set_handler(move || flag.store(true, Ordering::SeqCst))
            .context("installing the Ctrl-C handler")?;
    }
    let out: PathBuf = root.join("target/chaos");
    if out.exists() {
        std::fs::remove_dir_all(&out)?;
    }
    let mut results = Vec::new();
    for (what, level, freeze) in runs {
        if interrupted.load(Ordering::SeqCst) {
            break;
        }
        println!("chaos: {what} ...");
        let dir = out.join(if freeze.is_some() {
            "detector_stopped".to_string()
        } else {
            format!("loss_{level}")
        });
        let run = run_level(root, &dir, level, method, timeout_s, freeze, &interrupted);
        match run.map(|r| LevelResult {
            scenario: what.clone(),
            ..r
        }) {
            Ok(r) => {
                println!(
                    "  {} of {} berries inspected in {:.0} s (mean accuracy {:.3}); {} of {} datagrams dropped",
                    r.berries_inspected,
                    r.berries_found,
                    r.seconds,
                    r.mean_accuracy,
                    r.dropped,
                    r.datagrams
                );
                results.push(r);
            }
            Err(e) => {
                eprintln!("  level {level} %: {e:#}");
                results.push(LevelResult {
                    scenario: what.clone(),
                    loss_percent: level,
                    datagrams: 0,
                    dropped: 0,
                    berries_found: 0,
                    berries_inspected: 0,
                    seconds: 0.0,
                    mean_accuracy: 0.0,
                    message: format!("{e:#}"),
                    failures: vec![],
                });
            }
        }
    }
    print_table(&results);
    std::fs::create_dir_all(&out)?;
    std::fs::write(
        out.join("chaos.json"),
        serde_json::to_string_pretty(&results)?,
    )?;
    println!("written: {}", out.join("chaos.json").display());
    if interrupted.load(Ordering::SeqCst) {
        bail!("interrupted");
    }
    Ok(())
}

fn print_table(results: &[LevelResult]) {
    let baseline = results
        .iter()
        .find(|r| r.loss_percent == 0.0 && r.seconds > 0.0)
        .map(|r| r.seconds);
    println!(
        "\n{:<40} {:>9} {:>10} {:>8} {:>9} {:>9}  message / failures",
        "scenario", "measured", "inspected", "time s", "x no-loss", "accuracy"
    );
    for r in results {
        let measured = if r.datagrams > 0 {
            format!("{:.1} %", 100.0 * r.dropped as f64 / r.datagrams as f64)
        } else {
            "-".into()
        };
        let ratio = baseline
            .filter(|_| r.seconds > 0.0)
            .map_or("-".into(), |b| format!("{:.2}", r.seconds / b));
        println!(
            "{:<40} {:>9} {:>10} {:>8.0} {:>9} {:>9.3}  {}",
            r.scenario,
            measured,
            format!("{} / {}", r.berries_inspected, r.berries_found),
            r.seconds,
            ratio,
            r.mean_accuracy,
            r.message
        );
        for f in &r.failures {
            println!("{:>42}{f}", "");
        }
    }
}
