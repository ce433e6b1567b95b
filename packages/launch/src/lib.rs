//! Launch descriptions (YAML) and the command line each node gets; the process supervision
//! is in `main.rs`.
//!
//! ```yaml
//! shutdown_timeout: 10          # seconds between SIGINT and SIGKILL (default 10)
//! env: {RUST_LOG: info}         # for every node
//! nodes:
//!   - package: sim_node         # cargo package; the binary is target/<profile>/<executable>
//!     executable: sim_node      # default: the package name; a path (with '/') runs that file
//!     name: sim                 # -r __node:=sim
//!     namespace: /robot1        # -r __ns:=/robot1
//!     params_files: [sim.yaml]  # --params-file, relative to this file's directory
//!     parameters: {seed: 7}     # -p seed:=7
//!     remappings: {/clock: /sim/clock}   # -r /clock:=/sim/clock
//!     env: {ROS_DOMAIN_ID: "3"}
//!     args: []                  # before --ros-args
//!     respawn: false            # restart when it exits
//!     respawn_delay: 1.0
//! ```

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use serde::Deserialize;

#[derive(Debug, thiserror::Error)]
pub enum LaunchError {
    #[error("{0}: {1}")]
    Io(String, std::io::Error),
    #[error("{0}: {1}")]
    Parse(String, String),
    #[error("{0}: {1}")]
    Invalid(String, String),
}

fn default_timeout() -> f64 {
    10.0
}

#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct LaunchFile {
    pub nodes: Vec<NodeSpec>,
    #[serde(default = "default_timeout")]
    pub shutdown_timeout: f64,
    #[serde(default)]
    pub env: BTreeMap<String, String>,
}

#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct NodeSpec {
    #[serde(default)]
    pub package: Option<String>,
    #[serde(default)]
    pub executable: Option<String>,
    #[serde(default)]
    pub name: Option<String>,
    #[serde(default)]
    pub namespace: Option<String>,
    #[serde(default)]
    pub params_files: Vec<String>,
    #[serde(default)]
    pub parameters: serde_yaml::Mapping,
    #[serde(default)]
    pub remappings: serde_yaml::Mapping,
    #[serde(default)]
    pub env: BTreeMap<String, String>,
    #[serde(default)]
    pub args: Vec<String>,
    #[serde(default)]
    pub respawn: bool,
    #[serde(default)]
    pub respawn_delay: f64,
}

/// Where node binaries come from.
#[derive(Debug, Clone)]
pub struct BinarySource {
    /// The cargo workspace (for `cargo run`).
    pub workspace: PathBuf,
    /// `<target dir>/<profile>`.
    pub bin_dir: PathBuf,
    pub release: bool,
}

/// One node, ready to start.
#[derive(Debug, Clone, PartialEq)]
pub struct NodeCommand {
    /// The label its output is prefixed with: the node name, else the executable.
    pub label: String,
    pub program: PathBuf,
    pub args: Vec<String>,
    pub env: BTreeMap<String, String>,
    pub cwd: PathBuf,
    pub respawn: bool,
    pub respawn_delay: f64,
}

/// A YAML scalar or list as a `-p name:=value` value (one line, rcl parses it as YAML).
fn param_value(v: &serde_yaml::Value) -> Result<String, String> {
    use serde_yaml::Value;
    Ok(match v {
        Value::Sequence(items) => {
            let parts: Result<Vec<String>, String> = items.iter().map(param_value).collect();
            format!("[{}]", parts?.join(", "))
        }
        Value::Mapping(_) => return Err("a parameter value cannot be a mapping".into()),
        Value::Tagged(_) => return Err("tagged YAML values are not parameters".into()),
        Value::Null => return Err("a parameter needs a value".into()),
        other => serde_yaml::to_string(other)
            .map_err(|e| e.to_string())?
            .trim_end()
            .to_owned(),
    })
}

fn key_string(k: &serde_yaml::Value, what: &str) -> Result<String, String> {
    k.as_str()
        .map(str::to_owned)
        .ok_or_else(|| format!("{what} names must be strings, got {k:?}"))
}

impl LaunchFile {
    pub fn parse(text: &str, origin: &str) -> Result<Self, LaunchError> {
        let f: LaunchFile = serde_yaml::from_str(text)
            .map_err(|e| LaunchError::Parse(origin.to_owned(), e.to_string()))?;
        if f.nodes.is_empty() {
            return Err(LaunchError::Invalid(origin.to_owned(), "no nodes".into()));
        }
        if f.shutdown_timeout.is_nan() || f.shutdown_timeout <= 0.0 {
            return Err(LaunchError::Invalid(
                origin.to_owned(),
                "shutdown_timeout must be > 0".into(),
            ));
        }
        Ok(f)
    }

    pub fn read(path: &Path) -> Result<Self, LaunchError> {
        let text = std::fs::read_to_string(path)
            .map_err(|e| LaunchError::Io(path.display().to_string(), e))?;
        Self::parse(&text, &path.display().to_string())
    }

    /// The commands of all nodes; relative files resolve against `base` (the launch
    /// file's directory).
    pub fn commands(
        &self,
        base: &Path,
        bins: &BinarySource,
    ) -> Result<Vec<NodeCommand>, LaunchError> {
        let mut labels = std::collections::HashSet::new();
        let mut out = Vec::new();
        for (i, n) in self.nodes.iter().enumerate() {
            let what = format!(
                "node {} ({})",
                i + 1,
                n.name.as_deref().or(n.package.as_deref()).unwrap_or("?")
            );
            let c = n
                .command(base, bins, &self.env)
                .map_err(|e| LaunchError::Invalid(what.clone(), e))?;
            if !labels.insert(c.label.clone()) {
                return Err(LaunchError::Invalid(
                    what,
                    format!(
                        "two nodes are called '{}' (give them distinct names)",
                        c.label
                    ),
                ));
            }
            out.push(c);
        }
        Ok(out)
    }
}

impl NodeSpec {
    fn command(
        &self,
        base: &Path,
        bins: &BinarySource,
        common_env: &BTreeMap<String, String>,
    ) -> Result<NodeCommand, String> {
        let executable = match (&self.executable, &self.package) {
            (Some(e), _) => e.clone(),
            (None, Some(p)) => p.clone(),
            (None, None) => return Err("needs a package or an executable".into()),
        };
        let mut args = self.args.clone();
        let mut ros = vec!["--ros-args".to_owned()];
        if let Some(name) = &self.name {
            if name.is_empty() || name.contains('/') {
                return Err(format!("bad node name '{name}'"));
            }
            ros.extend(["-r".into(), format!("__node:={name}")]);
        }
        if let Some(ns) = &self.namespace {
            if !ns.starts_with('/') {
                return Err(format!("namespace '{ns}' must start with '/'"));
            }
            ros.extend(["-r".into(), format!("__ns:={ns}")]);
        }
        for f in &self.params_files {
            let p = base.join(f);
            if !p.is_file() {
                return Err(format!("parameter file {} does not exist", p.display()));
            }
            ros.extend(["--params-file".into(), p.display().to_string()]);
        }
        for (k, v) in &self.parameters {
            let k = key_string(k, "parameter")?;
            let v = param_value(v).map_err(|e| format!("parameter {k}: {e}"))?;
            ros.extend(["-p".into(), format!("{k}:={v}")]);
        }
        for (k, v) in &self.remappings {
            let from = key_string(k, "remapping")?;
            let to = key_string(v, "remapping")?;
            ros.extend(["-r".into(), format!("{from}:={to}")]);
        }
        let mut env = common_env.clone();
        env.extend(self.env.clone());
        let label = self.name.clone().unwrap_or_else(|| {
            Path::new(&executable)
                .file_name()
                .map(|f| f.to_string_lossy().into_owned())
                .unwrap_or(executable.clone())
        });
        let (program, mut pre) = if executable.contains('/') {
            let p = base.join(&executable);
            (p, Vec::new())
        } else {
            let built = bins.bin_dir.join(&executable);
            if built.is_file() {
                (built, Vec::new())
            } else {
                let package = self.package.clone().unwrap_or(executable.clone());
                let mut a = vec!["run".to_owned(), "--quiet".into()];
                if bins.release {
                    a.push("--release".into());
                }
                a.extend([
                    "-p".into(),
                    package,
                    "--bin".into(),
                    executable.clone(),
                    "--".into(),
                ]);
                (PathBuf::from("cargo"), a)
            }
        };
        if self.respawn_delay.is_nan() || self.respawn_delay < 0.0 {
            return Err("respawn_delay must be >= 0".into());
        }
        pre.append(&mut args);
        pre.extend(ros);
        Ok(NodeCommand {
            label,
            program,
            args: pre,
            env,
            cwd: bins.workspace.clone(),
            respawn: self.respawn,
            respawn_delay: self.respawn_delay,
        })
    }
}

/// The cargo workspace above `start` (the first directory with a `[workspace]` Cargo.toml).
pub fn find_workspace(start: &Path) -> Option<PathBuf> {
    let mut dir = Some(start);
    while let Some(d) = dir {
        let toml = d.join("Cargo.toml");
        if std::fs::read_to_string(&toml).is_ok_and(|t| t.contains("[workspace]")) {
            return Some(d.to_owned());
        }
        dir = d.parent();
    }
    None
}

#[cfg(test)]
mod tests {
    use super::*;

    fn bins(dir: &Path) -> BinarySource {
        BinarySource {
            workspace: dir.to_owned(),
            bin_dir: dir.join("target/debug"),
            release: false,
        }
    }

    #[test]
    fn commands_follow_ros2_launch() {
        let tmp = tempfile::tempdir().unwrap();
        std::fs::create_dir_all(tmp.path().join("target/debug")).unwrap();
        std::fs::write(tmp.path().join("target/debug/sim_node"), "").unwrap();
        std::fs::write(tmp.path().join("sim.yaml"), "sim: {ros__parameters: {}}").unwrap();
        let f = LaunchFile::parse(
            "env: {A: '1'}\nnodes:\n  - package: sim_node\n    name: sim\n    namespace: /r1\n    params_files: [sim.yaml]\n    parameters: {seed: 7, rate: 1.5, label: '7', on: true, list: [1, 2]}\n    remappings: {/clock: /c}\n    env: {B: '2'}\n  - package: detector\n",
            "test",
        )
        .unwrap();
        assert_eq!(f.shutdown_timeout, 10.0);
        let c = f.commands(tmp.path(), &bins(tmp.path())).unwrap();
        assert_eq!(c[0].label, "sim");
        assert_eq!(c[0].program, tmp.path().join("target/debug/sim_node"));
        let p = tmp.path().join("sim.yaml").display().to_string();
        let expected: Vec<String> = [
            "--ros-args",
            "-r",
            "__node:=sim",
            "-r",
            "__ns:=/r1",
            "--params-file",
            &p,
            "-p",
            "seed:=7",
            "-p",
            "rate:=1.5",
            "-p",
            "label:='7'",
            "-p",
            "on:=true",
            "-p",
            "list:=[1, 2]",
            "-r",
            "/clock:=/c",
        ]
        .iter()
        .map(|s| s.to_string())
        .collect();
        assert_eq!(c[0].args, expected);
        assert_eq!(c[0].env.get("A").map(String::as_str), Some("1"));
        assert_eq!(c[0].env.get("B").map(String::as_str), Some("2"));
        // Not built: cargo run.
        assert_eq!(c[1].program, PathBuf::from("cargo"));
        assert_eq!(
            c[1].args,
            [
                "run",
                "--quiet",
                "-p",
                "detector",
                "--bin",
                "detector",
                "--",
                "--ros-args"
            ]
        );
        assert_eq!(c[1].label, "detector");
    }

    #[test]
    fn bad_descriptions_are_refused() {
        let tmp = tempfile::tempdir().unwrap();
        let b = bins(tmp.path());
        let bad = |text: &str| {
            LaunchFile::parse(text, "t").and_then(|f| f.commands(tmp.path(), &b).map(|_| ()))
        };
        assert!(bad("nodes: []").is_err());
        assert!(bad("nodes:\n  - {package: a, colour: red}").is_err());
        assert!(bad("nodes:\n  - {name: x}").is_err());
        assert!(bad("nodes:\n  - {package: a, params_files: [missing.yaml]}").is_err());
        assert!(bad("nodes:\n  - {package: a, namespace: relative}").is_err());
        assert!(bad("nodes:\n  - {package: a}\n  - {package: a}").is_err());
        assert!(bad("nodes:\n  - {package: a, parameters: {x: {y: 1}}}").is_err());
        assert!(bad("shutdown_timeout: 0\nnodes:\n  - {package: a}").is_err());
        assert!(bad("nodes:\n  - {package: a}\n  - {package: a, name: b}").is_ok());
    }
}
