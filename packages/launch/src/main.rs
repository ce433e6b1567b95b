//! `launch FILE.launch.yaml`: starts every node of a launch description as its own process,
//! prefixes each output line with the node's name, forwards SIGINT / SIGTERM to all nodes
//! (SIGKILL for those still running after `shutdown_timeout`), and exits non-zero when a
//! node dies unexpectedly, naming it and its exit status.

use std::io::{BufRead, BufReader, Write};
use std::os::unix::process::{CommandExt, ExitStatusExt};
use std::path::{Path, PathBuf};
use std::process::{Child, Command, ExitCode, ExitStatus, Stdio};
use std::sync::atomic::{AtomicI32, Ordering};
use std::time::{Duration, Instant};

use anyhow::Context as _;
use clap::Parser;
use launch::{BinarySource, LaunchFile, NodeCommand, find_workspace};
use nix::sys::signal::{self, SigHandler, Signal};
use nix::unistd::Pid;

#[derive(Parser, Debug)]
#[command(
    name = "launch",
    version,
    about = "Start a launch description's nodes (colcon-free ros2 launch)"
)]
struct Cli {
    /// The launch description (YAML).
    file: PathBuf,
    /// Use release binaries (target/release).
    #[arg(long)]
    release: bool,
    /// Build the nodes' binaries with cargo before starting them.
    #[arg(long)]
    build: bool,
    /// The cargo target directory (default: $CARGO_TARGET_DIR, else <workspace>/target).
    #[arg(long)]
    target_dir: Option<PathBuf>,
    /// Print the commands and exit.
    #[arg(long)]
    dry_run: bool,
}

/// The signal that asked us to stop (0 = none yet).
static STOP: AtomicI32 = AtomicI32::new(0);

extern "C" fn on_signal(sig: i32) {
    STOP.store(sig, Ordering::SeqCst);
}

fn install_handlers() -> anyhow::Result<()> {
    for s in [Signal::SIGINT, Signal::SIGTERM] {
        // SAFETY: the handler only stores to an atomic, which is async-signal-safe.
        unsafe { signal::signal(s, SigHandler::Handler(on_signal)) }
            .with_context(|| format!("installing the {s} handler"))?;
    }
    Ok(())
}

struct Running {
    cmd: NodeCommand,
    child: Option<Child>,
    /// When a respawning node is due to start again.
    restart_at: Option<Instant>,
    /// How it ended (if it has).
    status: Option<ExitStatus>,
}

fn describe(status: &ExitStatus) -> String {
    match (status.code(), status.signal()) {
        (Some(c), _) => format!("exit status {c}"),
        (None, Some(s)) => format!(
            "killed by signal {s}{}",
            Signal::try_from(s)
                .map(|s| format!(" ({s})"))
                .unwrap_or_default()
        ),
        _ => status.to_string(),
    }
}

fn pipe_lines<R: std::io::Read + Send + 'static>(label: String, input: R, to_stderr: bool) {
    std::thread::spawn(move || {
        let reader = BufReader::new(input);
        for line in reader.split(b'\n') {
            let Ok(line) = line else { break };
            let text = String::from_utf8_lossy(&line);
            let text = text.trim_end_matches('\r');
            if to_stderr {
                let _ = writeln!(std::io::stderr().lock(), "[{label}] {text}");
            } else {
                let _ = writeln!(std::io::stdout().lock(), "[{label}] {text}");
            }
        }
    });
}

fn spawn(cmd: &NodeCommand) -> anyhow::Result<Child> {
    let mut c = Command::new(&cmd.program);
    c.args(&cmd.args)
        .envs(&cmd.env)
        .current_dir(&cmd.cwd)
        .stdin(Stdio::null())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        // Its own process group: a terminal's Ctrl-C reaches only us, and we signal the
        // whole group (a `cargo run` and the node under it).
        .process_group(0);
    let mut child = c
        .spawn()
        .with_context(|| format!("starting {} ({})", cmd.label, cmd.program.display()))?;
    if let Some(out) = child.stdout.take() {
        pipe_lines(cmd.label.clone(), out, false);
    }
    if let Some(err) = child.stderr.take() {
        pipe_lines(cmd.label.clone(), err, true);
    }
    eprintln!(
        "launch: started {} (pid {}): {} {}",
        cmd.label,
        child.id(),
        cmd.program.display(),
        cmd.args.join(" ")
    );
    Ok(child)
}

fn signal_group(child: &Child, sig: Signal) {
    let _ = signal::killpg(Pid::from_raw(child.id() as i32), sig);
}

fn main() -> ExitCode {
    match run() {
        Ok(code) => code,
        Err(e) => {
            eprintln!("launch: error: {e:#}");
            ExitCode::from(2)
        }
    }
}

fn run() -> anyhow::Result<ExitCode> {
    let cli = Cli::parse();
    let file = LaunchFile::read(&cli.file)?;
    let base = cli
        .file
        .canonicalize()
        .with_context(|| cli.file.display().to_string())?
        .parent()
        .map(Path::to_path_buf)
        .unwrap_or_default();
    let workspace = find_workspace(&base)
        .or_else(|| {
            std::env::current_dir()
                .ok()
                .and_then(|d| find_workspace(&d))
        })
        .unwrap_or_else(|| base.clone());
    let target = cli
        .target_dir
        .clone()
        .or_else(|| std::env::var_os("CARGO_TARGET_DIR").map(PathBuf::from))
        .unwrap_or_else(|| workspace.join("target"));
    let bins = BinarySource {
        workspace: workspace.clone(),
        bin_dir: target.join(if cli.release { "release" } else { "debug" }),
        release: cli.release,
    };
    if cli.build {
        let mut c = Command::new("cargo");
        c.arg("build").current_dir(&workspace);
        if cli.release {
            c.arg("--release");
        }
        for n in &file.nodes {
            if let Some(p) = &n.package {
                c.args(["-p", p]);
            }
        }
        let status = c.status().context("running cargo build")?;
        if !status.success() {
            anyhow::bail!("cargo build failed ({})", describe(&status));
        }
    }
    let commands = file.commands(&base, &bins)?;
    if cli.dry_run {
        for c in &commands {
            println!("{}: {} {}", c.label, c.program.display(), c.args.join(" "));
        }
        return Ok(ExitCode::SUCCESS);
    }
    install_handlers()?;
    let timeout = Duration::from_secs_f64(file.shutdown_timeout);
    let mut nodes: Vec<Running> = Vec::new();
    let mut failed: Vec<String> = Vec::new();
    for cmd in commands {
        match spawn(&cmd) {
            Ok(child) => nodes.push(Running {
                cmd,
                child: Some(child),
                restart_at: None,
                status: None,
            }),
            Err(e) => {
                eprintln!("launch: error: {e:#}");
                failed.push(cmd.label.clone());
                break;
            }
        }
    }

    // Supervise until a signal, a node's unexpected death, or every node has exited.
    let mut stop_signal = None;
    while failed.is_empty() {
        let sig = STOP.load(Ordering::SeqCst);
        if sig != 0 {
            stop_signal = Signal::try_from(sig).ok();
            break;
        }
        let mut all_done = true;
        for n in nodes.iter_mut() {
            if let Some(at) = n.restart_at {
                all_done = false;
                if Instant::now() >= at {
                    n.restart_at = None;
                    match spawn(&n.cmd) {
                        Ok(c) => n.child = Some(c),
                        Err(e) => {
                            eprintln!("launch: error: {e:#}");
                            failed.push(n.cmd.label.clone());
                        }
                    }
                }
                continue;
            }
            let Some(child) = n.child.as_mut() else {
                continue;
            };
            all_done = false;
            match child.try_wait() {
                Ok(None) => {}
                Ok(Some(status)) => {
                    n.child = None;
                    if n.cmd.respawn {
                        eprintln!(
                            "launch: {} exited ({}); respawning in {:.1} s",
                            n.cmd.label,
                            describe(&status),
                            n.cmd.respawn_delay
                        );
                        n.restart_at =
                            Some(Instant::now() + Duration::from_secs_f64(n.cmd.respawn_delay));
                    } else if status.success() {
                        eprintln!("launch: {} finished ({})", n.cmd.label, describe(&status));
                        n.status = Some(status);
                    } else {
                        eprintln!(
                            "launch: error: node '{}' died unexpectedly ({}); stopping the others",
                            n.cmd.label,
                            describe(&status)
                        );
                        n.status = Some(status);
                        failed.push(n.cmd.label.clone());
                    }
                }
                Err(e) => {
                    eprintln!("launch: error: waiting for {}: {e}", n.cmd.label);
                    failed.push(n.cmd.label.clone());
                }
            }
        }
        if all_done {
            eprintln!("launch: every node has finished");
            return Ok(ExitCode::SUCCESS);
        }
        std::thread::sleep(Duration::from_millis(50));
    }

    // Shutdown: the signal we got (SIGINT when a node died), then SIGKILL after the timeout.
    let sig = stop_signal.unwrap_or(Signal::SIGINT);
    eprintln!(
        "launch: stopping {} node(s) with {sig}",
        nodes.iter().filter(|n| n.child.is_some()).count()
    );
    for n in &nodes {
        if let Some(c) = &n.child {
            signal_group(c, sig);
        }
    }
    let deadline = Instant::now() + timeout;
    let mut killed = Vec::new();
    loop {
        let mut running = 0;
        for n in nodes.iter_mut() {
            let Some(child) = n.child.as_mut() else {
                continue;
            };
            match child.try_wait() {
                Ok(Some(status)) => {
                    eprintln!("launch: {} stopped ({})", n.cmd.label, describe(&status));
                    n.status = Some(status);
                    n.child = None;
                }
                _ => running += 1,
            }
        }
        if running == 0 {
            break;
        }
        if Instant::now() >= deadline {
            for n in nodes.iter_mut() {
                if let Some(mut child) = n.child.take() {
                    eprintln!(
                        "launch: error: {} did not stop within {:.1} s; sending SIGKILL",
                        n.cmd.label,
                        timeout.as_secs_f64()
                    );
                    signal_group(&child, Signal::SIGKILL);
                    let _ = child.wait();
                    killed.push(n.cmd.label.clone());
                }
            }
            break;
        }
        std::thread::sleep(Duration::from_millis(50));
    }
    // Let the output threads print what the nodes said last.
    std::thread::sleep(Duration::from_millis(100));
    let unclean: Vec<String> = nodes
        .iter()
        .filter(|n| {
            n.status.as_ref().is_some_and(|s| {
                // A node stopped by the signal we forwarded (no handler) stopped as asked.
                !(s.success() || s.signal() == Some(sig as i32))
            }) && !failed.contains(&n.cmd.label)
        })
        .map(|n| {
            format!(
                "{} ({})",
                n.cmd.label,
                describe(n.status.as_ref().expect("filtered"))
            )
        })
        .collect();
    if !failed.is_empty() {
        eprintln!("launch: failed: {} died unexpectedly", failed.join(", "));
        return Ok(ExitCode::from(1));
    }
    if !killed.is_empty() {
        eprintln!("launch: failed: {} had to be killed", killed.join(", "));
        return Ok(ExitCode::from(1));
    }
    if !unclean.is_empty() {
        eprintln!("launch: failed: unclean exit of {}", unclean.join(", "));
        return Ok(ExitCode::from(1));
    }
    eprintln!("launch: all nodes stopped cleanly");
    Ok(ExitCode::SUCCESS)
}
