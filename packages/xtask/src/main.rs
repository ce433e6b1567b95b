//! `cargo xtask <task>`: the project's two README commands (`test`, `demo`) and what they need.
//!
//! Everything a fresh machine lacks is installed here, pinned, into ignored folders of the
//! repository (`.deps/`, `.venv/`), and only once: a second run downloads nothing.

use std::path::{Path, PathBuf};
use std::process::Command;
use std::time::Instant;

use anyhow::{Context, Result, bail};
use clap::{Parser, Subcommand};

mod chaos;

/// Native libraries come from these PyPI wheels (../shared/notes/dependencies.md): the crates'
/// own downloaders reach hosts this network cannot.
const ONNXRUNTIME_WHEEL: &str = "onnxruntime==1.31.1";
const ORT_LIBRARY: &str = "onnxruntime/capi/libonnxruntime.so.1.31.1";
const MUJOCO_WHEEL: &str = "mujoco==3.17.0";
const MUJOCO_LIBRARY: &str = "mujoco/libmujoco.so.3.17.0";

/// Debian packages the stack runs on: EGL/Mesa for headless MuJoCo.
const RUNTIME_PACKAGES: &[&str] = &[
    "libegl1",
    "libegl-mesa0",
    "libgl1-mesa-dri",
    // Text in the evaluation figures and the demo report (plotters renders DejaVu Sans).
    "fonts-dejavu-core",
];

/// Debian packages only the tests need: Fast DDS for the rmw_fastrtps interop peer (fastddsgen
/// brings a Java runtime, the biggest part of a fresh set-up, which the demo does without).
const TEST_PACKAGES: &[&str] = &[
    "libfastrtps-dev",
    "libfastcdr-dev",
    "libfoonathan-memory-dev",
    "fastddsgen",
    "cmake",
    // `cargo xtask chaos`: network namespaces and datagram loss on their loopback.
    "iproute2",
    "iptables",
];

#[derive(Parser)]
#[command(about = "Strawberry inspection stack tasks")]
struct Cli {
    #[command(subcommand)]
    task: Task,
}

#[derive(Subcommand)]
enum Task {
    /// Install what the build and the checks need (idempotent).
    Setup,
    /// Set up, build, lint and run the whole test suite (the README's test command).
    Test {
        /// Skip fmt and clippy.
        #[arg(long)]
        no_lint: bool,
    },
    /// The simulated inspection demo (the README's main command): a 0.9 m row inspected by
    /// the moving base, or with --view the berries in one view.
    Demo {
        /// pbvs, gbs, ngvs or ngvs3d (NGVS also along the view axis: the validated best).
        #[arg(long, default_value = "ngvs3d")]
        method: String,
        /// The single-view demo: the berries in view from the start pose, no base motion.
        #[arg(long)]
        view: bool,
    },
    /// The demo's inspection with 0, 3, 10 and 20 % of datagrams dropped, each level in a
    /// network namespace of its own (root; iptables): berries inspected, time, failures.
    Chaos {
        /// Loss levels, percent.
        #[arg(long, value_delimiter = ',', default_values_t = [0.0, 3.0, 10.0, 20.0])]
        levels: Vec<f64>,
        /// pbvs, gbs or ngvs.
        #[arg(long, default_value = "ngvs")]
        method: String,
        /// Give one level's inspection this long, seconds.
        #[arg(long, default_value_t = 300.0)]
        timeout: f64,
    },
    /// Benchmarks that print figures.
    Bench {
        #[command(subcommand)]
        which: Bench,
    },
}

#[derive(Subcommand)]
enum Bench {
    /// 640×480 rgb8 + 16UC1 at 30 Hz, Rust→Rust, Rust→Cyclone, Rust→Fast DDS, Cyclone→Cyclone.
    Transport {
        #[arg(long, default_value_t = 60)]
        seconds: u32,
    },
    /// No-loss recording: 2 × 30 Hz 640×480 streams plus the stack's other topics through
    /// `bag record`; published vs recorded counts per topic.
    Bag {
        #[arg(long, default_value_t = 60)]
        seconds: u32,
    },
}

fn root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../..")
        .canonicalize()
        .expect("repository root")
}

fn run(cmd: &mut Command) -> Result<()> {
    let shown = format!("{cmd:?}");
    eprintln!("+ {shown}");
    let status = cmd.status().with_context(|| format!("starting {shown}"))?;
    if !status.success() {
        bail!("{shown} failed with {status}");
    }
    Ok(())
}

fn is_root() -> bool {
    Command::new("id")
        .arg("-u")
        .output()
        .map(|o| String::from_utf8_lossy(&o.stdout).trim() == "0")
        .unwrap_or(false)
}

/// What the nodes need to build and run: the demo's set-up.
fn setup_runtime() -> Result<()> {
    let root = root();
    debian_packages(RUNTIME_PACKAGES)?;
    native_library(&root, ONNXRUNTIME_WHEEL, ORT_LIBRARY, "onnxruntime")?;
    native_library(&root, MUJOCO_WHEEL, MUJOCO_LIBRARY, "mujoco")
}

/// Everything: the runtime plus the independent peers the tests and benches check against.
fn setup() -> Result<()> {
    let root = root();
    setup_runtime()?;
    debian_packages(TEST_PACKAGES)?;
    python_venv(&root)?;
    let peer = root.join("tests/interop/fastdds_peer/build.sh");
    if peer.exists() {
        run(Command::new("bash").arg(&peer))?;
    }
    Ok(())
}

fn debian_packages(packages: &[&str]) -> Result<()> {
    let missing: Vec<&str> = packages
        .iter()
        .copied()
        .filter(|p| {
            let out = Command::new("dpkg-query").args(["-W", "-f=${Status}", p]).output();
            !matches!(out, Ok(o) if String::from_utf8_lossy(&o.stdout).contains("install ok installed"))
        })
        .collect();
    if missing.is_empty() {
        return Ok(());
    }
    if !is_root() {
        bail!(
            "missing Debian packages (install them as root): apt-get install {}",
            missing.join(" ")
        );
    }
    run(Command::new("apt-get").arg("update").arg("-q"))?;
    run(Command::new("apt-get")
        .args(["install", "-y", "-q", "--no-install-recommends"])
        .args(&missing)
        .env("DEBIAN_FRONTEND", "noninteractive"))
}

/// Unpack one native library (and MuJoCo's headers) from its wheel into `.deps/<name>/`.
fn native_library(root: &Path, wheel: &str, library: &str, name: &str) -> Result<()> {
    let dest = root.join(".deps").join(name);
    let file_name = Path::new(library)
        .file_name()
        .expect("library has a file name");
    let lib = dest.join(file_name);
    if lib.exists() {
        return Ok(());
    }
    let wheels = root.join(".deps/wheels");
    std::fs::create_dir_all(&wheels)?;
    run(Command::new("python3")
        .args([
            "-m",
            "pip",
            "download",
            "--quiet",
            "--no-deps",
            "--only-binary=:all:",
            "-d",
        ])
        .arg(&wheels)
        .arg(wheel))?;
    let prefix = wheel.split("==").next().unwrap_or(wheel).replace('-', "_");
    let version = wheel.split("==").nth(1).unwrap_or_default();
    let found = std::fs::read_dir(&wheels)?
        .filter_map(|e| e.ok().map(|e| e.path()))
        .find(|p| {
            let n = p.file_name().and_then(|n| n.to_str()).unwrap_or_default();
            n.starts_with(&format!("{prefix}-{version}-")) && n.ends_with(".whl")
        })
        .with_context(|| format!("no wheel for {wheel} in {}", wheels.display()))?;
    let unpacked = root.join(".deps/unpacked").join(name);
    std::fs::create_dir_all(&unpacked)?;
    run(Command::new("python3")
        .args(["-m", "zipfile", "-e"])
        .arg(&found)
        .arg(&unpacked))?;
    std::fs::create_dir_all(&dest)?;
    std::fs::copy(unpacked.join(library), &lib)?;
    // mujoco-rs links `-lmujoco` from MUJOCO_DYNAMIC_LINK_DIR and needs the headers too.
    if name == "mujoco" {
        let link = dest.join("libmujoco.so");
        if !link.exists() {
            std::os::unix::fs::symlink(file_name, &link)?;
        }
        let include = unpacked.join("mujoco/include");
        if include.exists() {
            run(Command::new("cp").arg("-r").arg(&include).arg(&dest))?;
        }
    }
    eprintln!("{name}: {}", lib.display());
    Ok(())
}

fn python_venv(root: &Path) -> Result<()> {
    let venv = root.join(".venv");
    let requirements = root.join("tests/requirements.txt");
    let stamp = venv.join(".installed-requirements.txt");
    let wanted = std::fs::read_to_string(&requirements).context("tests/requirements.txt")?;
    if std::fs::read_to_string(&stamp).ok().as_deref() == Some(wanted.as_str()) {
        return Ok(());
    }
    if !venv.join("bin/python").exists() {
        run(Command::new("python3").args(["-m", "venv"]).arg(&venv))?;
    }
    run(Command::new(venv.join("bin/python"))
        .args([
            "-m",
            "pip",
            "install",
            "--quiet",
            "--disable-pip-version-check",
            "-r",
        ])
        .arg(&requirements))?;
    std::fs::write(&stamp, wanted)?;
    Ok(())
}

/// Every switch in `tests/` that turns "prerequisite missing, skipped" into a failure. `cargo
/// xtask test` sets them all, so a build that lost a binary, a sample file or a peer cannot
/// pass by skipping (a test below keeps this list equal to the names the tests read).
const REQUIRE_VARS: &[&str] = &[
    "BAG_REPLAY_REQUIRE",
    "BAG_REQUIRE",
    "CAMERA_DRIVER_REQUIRE",
    "CDR_REQUIRE_SAMPLES",
    "INTEROP_REQUIRE_FIXTURE",
    "LAUNCH_REQUIRE",
    "PERCEPTION_REQUIRE",
    "ROW_REQUIRE_NODES",
    "SIM_REQUIRE_NODE",
];

fn cargo(root: &Path) -> Command {
    let mut cmd = Command::new(std::env::var("CARGO").unwrap_or_else(|_| "cargo".into()));
    cmd.current_dir(root);
    cmd
}

fn test(no_lint: bool) -> Result<()> {
    let started = Instant::now();
    let root = root();
    setup()?;
    let mut steps: Vec<(&str, f64)> = Vec::new();
    let mut step = |name: &'static str, f: &mut dyn FnMut() -> Result<()>| -> Result<()> {
        let t = Instant::now();
        eprintln!("\n=== {name}");
        f().with_context(|| format!("step '{name}'"))?;
        steps.push((name, t.elapsed().as_secs_f64()));
        Ok(())
    };
    if !no_lint {
        step("fmt", &mut || {
            run(cargo(&root).args(["fmt", "--all", "--", "--check"]))
        })?;
    }
    step("build", &mut || {
        run(cargo(&root).args(["build", "--workspace", "--all-targets"]))
    })?;
    if !no_lint {
        step("clippy", &mut || {
            run(cargo(&root).args([
                "clippy",
                "--workspace",
                "--all-targets",
                "--",
                "-D",
                "warnings",
            ]))
        })?;
    }
    step("rust tests", &mut || {
        run(cargo(&root).args(["nextest", "run", "--workspace", "--no-fail-fast"]))
    })?;
    let samples = root.join("target/cdr_samples.jsonl");
    step("cdr samples", &mut || {
        // Built by the workspace build above; `cargo run -p` alone would unify features
        // differently and rebuild the dependencies.
        run(Command::new(root.join("target/debug/examples/cdr_samples")).arg(&samples))
    })?;
    step("independent checks (pytest)", &mut || {
        run(Command::new(root.join(".venv/bin/python"))
            .current_dir(&root)
            .args(["-m", "pytest", "-q", "-rs", "tests"])
            .envs(REQUIRE_VARS.iter().map(|v| (v, "1")))
            .env("CDR_SAMPLES", &samples)
            .env("INTEROP_FIXTURE", root.join("target/debug/interop_fixture")))
    })?;
    eprintln!(
        "\nall tests passed in {:.0} s",
        started.elapsed().as_secs_f64()
    );
    for (name, secs) in steps {
        eprintln!("  {name:<30} {secs:>6.1} s");
    }
    Ok(())
}

/// Topics the demo records: everything but the raw images (a few MB for the whole run).
const DEMO_TOPICS: &[&str] = &[
    "/strawberry/detections",
    "/strawberry/widest_regions",
    "/joint_states",
    "/tf",
    "/tf_static",
    "/robot_description",
    "/clock",
    "/spectrometer/reading",
    "/sim/ground_truth",
    "/inspect/_action/feedback",
    "/inspect/_action/status",
    "/inspect_row/_action/feedback",
    "/inspect_row/_action/status",
    "/odom",
    "/cmd_vel",
    "/row/berry_map",
    "/row/berry_markers",
];

/// Sends SIGINT (a clean ROS shutdown) and waits, then kills.
fn interrupt(child: &mut std::process::Child, what: &str, timeout: std::time::Duration) {
    let _ = Command::new("kill")
        .args(["-INT", &child.id().to_string()])
        .status();
    let deadline = std::time::Instant::now() + timeout;
    while std::time::Instant::now() < deadline {
        if let Ok(Some(_)) = child.try_wait() {
            return;
        }
        std::thread::sleep(std::time::Duration::from_millis(100));
    }
    eprintln!("{what} did not stop on SIGINT; killing it");
    let _ = child.kill();
    let _ = child.wait();
}

/// The demo's binaries, in the debug profile: what `cargo xtask test` builds, with
/// dependencies and the per-pixel crates optimised (root Cargo.toml), so a tested tree builds
/// nothing more.
fn build_demo(root: &Path) -> Result<()> {
    run(cargo(root).args([
        "build",
        "-p",
        "sim_node",
        "-p",
        "detector",
        "-p",
        "widest_region",
        "-p",
        "servo",
        "-p",
        "launch",
        "-p",
        "bag_tool",
        "-p",
        "demo",
        "-p",
        "base_driver",
        "-p",
        "row_inspector",
    ]))
}

/// The simulated inspection: the sim and the stack as separate processes, the run recorded to
/// a bag, a per-berry table and a report. The row demo (config/row_demo.launch.yaml): an
/// /inspect_row goal over the sim's 0.9 m row, target/demo/row_report/. With `view`
/// (config/demo.launch.yaml): an /inspect goal over the berries in view, target/demo/report.html.
fn demo(method: &str, view: bool) -> Result<()> {
    let started = std::time::Instant::now();
    let root = root();
    setup_runtime()?;
    build_demo(&root)?;
    let bin = root.join("target/debug");
    let out = root.join("target/demo");
    if out.exists() {
        std::fs::remove_dir_all(&out).with_context(|| format!("clearing {}", out.display()))?;
    }
    std::fs::create_dir_all(&out)?;
    let log = std::fs::File::create(out.join("launch.log"))?;
    let launch_file = if view {
        "config/demo.launch.yaml"
    } else {
        "config/row_demo.launch.yaml"
    };
    println!(
        "launching the sim and the stack ({launch_file}); their output goes to {}",
        out.join("launch.log").display()
    );
    let mut launch = Command::new(bin.join("launch"))
        .current_dir(&root)
        .arg(launch_file)
        .stdout(log.try_clone()?)
        .stderr(log)
        .spawn()
        .context("starting the launcher")?;
    let record_log = std::fs::File::create(out.join("bag_record.log"))?;
    let mut record = Command::new(bin.join("bag"))
        .current_dir(&root)
        .args(["record", "-o"])
        .arg(out.join("bag"))
        .args(DEMO_TOPICS)
        .stdout(record_log.try_clone()?)
        .stderr(record_log)
        .spawn()
        .context("starting the recorder")?;
    let mut inspect = if view {
        Command::new(bin.join("inspect"))
            .current_dir(&root)
            .args(["--method", method, "--out"])
            .arg(&out)
            .spawn()
            .context("starting inspect")?
    } else {
        // The row of config/row_demo.launch.yaml: 3 plants 0.3 m apart about x = 0, the fruit
        // line at y = -0.16 (sim::world).
        Command::new(bin.join("inspect_row"))
            .current_dir(&root)
            .args(["--method", method])
            .args(["--start", "-0.45", "-0.16", "--end", "0.45", "-0.16"])
            .spawn()
            .context("starting inspect_row")?
    };
    // A node that dies ends the launcher: stop waiting for the inspection then.
    let inspect = loop {
        if let Some(status) = inspect.try_wait()? {
            break status;
        }
        if let Some(status) = launch.try_wait()? {
            let _ = inspect.kill();
            let _ = inspect.wait();
            interrupt(
                &mut record,
                "bag record",
                std::time::Duration::from_secs(15),
            );
            let log = std::fs::read_to_string(out.join("launch.log")).unwrap_or_default();
            let tail: Vec<&str> = log
                .lines()
                .filter(|l| l.contains("Error") || l.contains("launch:"))
                .collect();
            bail!(
                "the stack stopped ({status}) before the inspection finished:\n{}",
                tail.join("\n")
            );
        }
        std::thread::sleep(std::time::Duration::from_millis(200));
    };
    interrupt(
        &mut record,
        "bag record",
        std::time::Duration::from_secs(15),
    );
    interrupt(&mut launch, "launch", std::time::Duration::from_secs(30));
    let _ = Command::new(bin.join("bag"))
        .arg("info")
        .arg(out.join("bag"))
        .status();
    let report = if view {
        out.join("report.html")
    } else {
        out.join("row_report/goal_1/row_report.html")
    };
    println!(
        "demo finished in {:.0} s; report {}, bag {}, node logs {}",
        started.elapsed().as_secs_f64(),
        report.display(),
        out.join("bag").display(),
        out.join("launch.log").display()
    );
    if !inspect.success() {
        bail!(
            "the inspection did not succeed (see above and {})",
            out.join("launch.log").display()
        );
    }
    Ok(())
}

fn bench_transport(seconds: u32) -> Result<()> {
    let root = root();
    setup()?;
    run(cargo(&root).args(["build", "--release", "-p", "transport_bench"]))?;
    run(Command::new(root.join(".venv/bin/python"))
        .current_dir(&root)
        .arg("tests/interop/transport_bench.py")
        .arg("--seconds")
        .arg(seconds.to_string())
        .env(
            "TRANSPORT_BENCH",
            root.join("target/release/transport_bench"),
        ))
}

fn bench_bag(seconds: u32) -> Result<()> {
    let root = root();
    setup()?;
    run(cargo(&root).args(["build", "--release", "-p", "bag_tool", "--bins"]))?;
    run(Command::new(root.join("target/release/bag_bench"))
        .current_dir(&root)
        .args(["--seconds", &seconds.to_string()]))
}

fn main() -> std::process::ExitCode {
    let outcome = match Cli::parse().task {
        Task::Setup => setup(),
        Task::Test { no_lint } => test(no_lint),
        Task::Demo { method, view } => demo(&method, view),
        Task::Chaos {
            levels,
            method,
            timeout,
        } => setup_runtime()
            .and_then(|()| debian_packages(&["iproute2", "iptables"]))
            .and_then(|()| build_demo(&root()))
            .and_then(|()| chaos::chaos(&root(), &levels, &method, timeout)),
        Task::Bench {
            which: Bench::Transport { seconds },
        } => bench_transport(seconds),
        Task::Bench {
            which: Bench::Bag { seconds },
        } => bench_bag(seconds),
    };
    match outcome {
        Ok(()) => std::process::ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("error: {e:#}");
            std::process::ExitCode::FAILURE
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn python_tests() -> Vec<(PathBuf, String)> {
        fn walk(dir: &Path, out: &mut Vec<(PathBuf, String)>) {
            for entry in std::fs::read_dir(dir).expect("tests/ readable").flatten() {
                let path = entry.path();
                let name = path
                    .file_name()
                    .and_then(|n| n.to_str())
                    .unwrap_or_default();
                if path.is_dir() && !name.starts_with('.') && name != "build" {
                    walk(&path, out);
                } else if name.ends_with(".py") {
                    let text = std::fs::read_to_string(&path).expect("utf-8 test file");
                    out.push((path, text));
                }
            }
        }
        let mut out = Vec::new();
        walk(&root().join("tests"), &mut out);
        assert!(
            out.len() > 5,
            "found only {} Python files in tests/",
            out.len()
        );
        out
    }

    /// `NAME_REQUIRE...` read through `os.environ.get("...")`.
    fn require_names(text: &str) -> Vec<String> {
        text.split("os.environ.get(\"")
            .skip(1)
            .filter_map(|rest| rest.split('"').next())
            .filter(|name| name.contains("_REQUIRE"))
            .map(str::to_owned)
            .collect()
    }

    #[test]
    fn every_require_switch_the_tests_read_is_set_by_xtask_test() {
        let mut read: Vec<String> = python_tests()
            .iter()
            .flat_map(|(_, text)| require_names(text))
            .collect();
        read.sort();
        read.dedup();
        let mut set: Vec<String> = REQUIRE_VARS.iter().map(|s| s.to_string()).collect();
        set.sort();
        assert_eq!(
            read, set,
            "REQUIRE_VARS must list exactly the switches tests/ reads"
        );
    }

    /// A skip in a test file is either a prerequisite check guarded by a REQUIRE switch just
    /// above it, or says on its line that it is not one.
    #[test]
    fn every_skip_is_guarded_by_a_require_switch() {
        let mut unguarded = Vec::new();
        for (path, text) in python_tests() {
            let lines: Vec<&str> = text.lines().collect();
            for (i, line) in lines.iter().enumerate() {
                let skips = line.contains("pytest.skip(") || line.contains("mark.skipif(");
                if !skips || line.contains("# not a missing prerequisite") {
                    continue;
                }
                let guarded = lines[i.saturating_sub(4)..i]
                    .iter()
                    .any(|l| l.contains("_REQUIRE"));
                if !guarded {
                    unguarded.push(format!("{}:{}: {}", path.display(), i + 1, line.trim()));
                }
            }
        }
        assert!(
            unguarded.is_empty(),
            "skips with no REQUIRE switch:\n{}",
            unguarded.join("\n")
        );
    }

    #[test]
    fn require_names_are_read_from_environ_gets() {
        let text = r#"if os.environ.get("A_REQUIRE") == "1": x = os.environ.get("PATH")"#;
        assert_eq!(require_names(text), vec!["A_REQUIRE".to_string()]);
    }
}
