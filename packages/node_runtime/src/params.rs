//! Typed node parameters from ROS 2 YAML parameter files and `-p` overrides.
//!
//! A node's parameters are one serde struct: its `Default` declares every parameter (nested
//! structs become dotted names, `camera.fps`), loading rejects unknown names and wrong types
//! with the list of what the node knows, and sets through the parameter services are applied to
//! a copy, validated and only then committed.

use std::collections::BTreeMap;
use std::sync::{Arc, Mutex};

use interfaces::rcl_interfaces::msg::{ParameterType, ParameterValue};
use serde::Serialize;
use serde::de::DeserializeOwned;
use serde_json::Value;

use crate::RuntimeError;
use crate::args::RosArgs;

/// A node's parameter struct.
pub trait NodeParams:
    Serialize + DeserializeOwned + Default + Clone + Send + Sync + 'static
{
    /// Checks across fields; an `Err` rejects a file, an override or a set.
    fn validate(&self) -> Result<(), String> {
        Ok(())
    }
    /// `(dotted name, description)` for `ros2 param describe`.
    fn descriptions() -> &'static [(&'static str, &'static str)] {
        &[]
    }
    /// Names that can only be given at start-up; a group's name (`rgb_camera`) covers every
    /// parameter under it (`rgb_camera.color_profile`). Every other parameter must take
    /// effect when set.
    fn read_only() -> &'static [&'static str] {
        &[]
    }
}

/// Whether `name` is read-only for `P` (itself, or a group above it, is listed).
pub fn is_read_only<P: NodeParams>(name: &str) -> bool {
    P::read_only().iter().any(|r| {
        name == *r
            || name
                .strip_prefix(r)
                .is_some_and(|rest| rest.starts_with('.'))
    })
}

/// The rcl_interfaces type code of a JSON value.
pub fn type_of(value: &Value) -> u8 {
    match value {
        Value::Bool(_) => ParameterType::PARAMETER_BOOL,
        Value::Number(n) if n.is_f64() => ParameterType::PARAMETER_DOUBLE,
        Value::Number(_) => ParameterType::PARAMETER_INTEGER,
        Value::String(_) => ParameterType::PARAMETER_STRING,
        Value::Array(items) => match items.first() {
            Some(Value::Bool(_)) => ParameterType::PARAMETER_BOOL_ARRAY,
            Some(Value::Number(n)) if n.is_f64() => ParameterType::PARAMETER_DOUBLE_ARRAY,
            Some(Value::Number(_)) => ParameterType::PARAMETER_INTEGER_ARRAY,
            Some(Value::String(_)) => ParameterType::PARAMETER_STRING_ARRAY,
            _ => ParameterType::PARAMETER_NOT_SET,
        },
        _ => ParameterType::PARAMETER_NOT_SET,
    }
}

pub fn type_name(code: u8) -> &'static str {
    match code {
        ParameterType::PARAMETER_BOOL => "bool",
        ParameterType::PARAMETER_INTEGER => "integer",
        ParameterType::PARAMETER_DOUBLE => "double",
        ParameterType::PARAMETER_STRING => "string",
        ParameterType::PARAMETER_BYTE_ARRAY => "byte array",
        ParameterType::PARAMETER_BOOL_ARRAY => "bool array",
        ParameterType::PARAMETER_INTEGER_ARRAY => "integer array",
        ParameterType::PARAMETER_DOUBLE_ARRAY => "double array",
        ParameterType::PARAMETER_STRING_ARRAY => "string array",
        _ => "not set",
    }
}

/// Converts a value to the declared type, or says why it cannot be. Integers are accepted for
/// doubles (YAML writes `10` for ten); nothing else is converted.
fn coerce(name: &str, declared: u8, value: Value) -> Result<Value, String> {
    let given = type_of(&value);
    let int_as_double = |v: &Value| v.as_f64().map(Value::from);
    let ok = match (declared, given) {
        (d, g) if d == g => Some(value.clone()),
        (ParameterType::PARAMETER_NOT_SET, _) => Some(value.clone()),
        (ParameterType::PARAMETER_DOUBLE, ParameterType::PARAMETER_INTEGER) => {
            int_as_double(&value)
        }
        (ParameterType::PARAMETER_DOUBLE_ARRAY, ParameterType::PARAMETER_INTEGER_ARRAY) => value
            .as_array()
            .map(|a| Value::Array(a.iter().filter_map(int_as_double).collect())),
        // An empty list fits any array type.
        (d, ParameterType::PARAMETER_NOT_SET)
            if d >= ParameterType::PARAMETER_BYTE_ARRAY
                && value.as_array().is_some_and(Vec::is_empty) =>
        {
            Some(value.clone())
        }
        _ => None,
    };
    ok.ok_or_else(|| {
        format!(
            "parameter '{name}' is a {}, got a {} ({value})",
            type_name(declared),
            type_name(given)
        )
    })
}

fn flatten(prefix: &str, value: &Value, out: &mut BTreeMap<String, Value>) {
    match value {
        Value::Object(map) => {
            for (k, v) in map {
                let name = if prefix.is_empty() {
                    k.clone()
                } else {
                    format!("{prefix}.{k}")
                };
                flatten(&name, v, out);
            }
        }
        other => {
            out.insert(prefix.to_owned(), other.clone());
        }
    }
}

fn unflatten(flat: &BTreeMap<String, Value>) -> Value {
    let mut root = serde_json::Map::new();
    for (name, value) in flat {
        let mut node = &mut root;
        let mut parts = name.split('.').peekable();
        while let Some(part) = parts.next() {
            if parts.peek().is_none() {
                node.insert(part.to_owned(), value.clone());
            } else {
                node = node
                    .entry(part.to_owned())
                    .or_insert_with(|| Value::Object(Default::default()))
                    .as_object_mut()
                    .expect("a dotted prefix is always an object");
            }
        }
    }
    Value::Object(root)
}

/// Whether a parameter-file section key names this node (`/**`, `name`, `/ns/name`, `/**/name`).
fn section_matches(key: &str, namespace: &str, name: &str) -> bool {
    let fqn = if namespace == "/" {
        format!("/{name}")
    } else {
        format!("{namespace}/{name}")
    };
    key == "/**"
        || key == "**"
        || key == fqn
        || key.trim_start_matches('/') == fqn.trim_start_matches('/')
        || key == format!("/**/{name}")
}

struct State<P> {
    flat: BTreeMap<String, Value>,
    declared: BTreeMap<String, u8>,
    typed: P,
    use_sim_time: bool,
    version: u64,
}

/// The live parameters of one node, shared between the node's code and its services.
pub struct Parameters<P: NodeParams> {
    state: Arc<Mutex<State<P>>>,
}

impl<P: NodeParams> Clone for Parameters<P> {
    fn clone(&self) -> Self {
        Parameters {
            state: Arc::clone(&self.state),
        }
    }
}

/// One parameter as the services see it.
#[derive(Debug, Clone, PartialEq)]
pub struct ParamEntry {
    pub name: String,
    pub value: Value,
    pub type_code: u8,
    pub description: String,
    pub read_only: bool,
}

impl<P: NodeParams> Parameters<P> {
    /// Declare from `P::default()`, then apply the parameter files and `-p` overrides in the
    /// order ROS 2 does (files first, in order; overrides last).
    pub fn load(args: &RosArgs, namespace: &str, node_name: &str) -> Result<Self, RuntimeError> {
        let err = RuntimeError::Params;
        let mut flat = BTreeMap::new();
        let defaults = serde_json::to_value(P::default()).map_err(|e| err(e.to_string()))?;
        flatten("", &defaults, &mut flat);
        flat.insert("use_sim_time".into(), Value::Bool(false));
        let declared: BTreeMap<String, u8> =
            flat.iter().map(|(k, v)| (k.clone(), type_of(v))).collect();

        let mut given: Vec<(String, Value, String)> = Vec::new();
        let source = |what: String| {
            move |e: Box<dyn std::error::Error + Send + Sync>| RuntimeError::ParamSource {
                what,
                source: e,
            }
        };
        for file in &args.params_files {
            let text = std::fs::read_to_string(file)
                .map_err(|e| source(format!("parameter file {file}"))(e.into()))?;
            let doc: serde_yaml::Value = serde_yaml::from_str(&text)
                .map_err(|e| source(format!("parameter file {file}"))(e.into()))?;
            let serde_yaml::Value::Mapping(sections) = doc else {
                return Err(err(format!(
                    "parameter file {file}: expected 'node_name: ros__parameters: ...'"
                )));
            };
            for (key, section) in sections {
                let key = key.as_str().unwrap_or_default().to_owned();
                if !section_matches(&key, namespace, node_name) {
                    continue;
                }
                let params = section.get("ros__parameters").ok_or_else(|| {
                    err(format!(
                        "parameter file {file}: section '{key}' has no 'ros__parameters'"
                    ))
                })?;
                let json = serde_json::to_value(params)
                    .map_err(|e| source(format!("parameter file {file}"))(e.into()))?;
                let mut values = BTreeMap::new();
                flatten("", &json, &mut values);
                given.extend(
                    values
                        .into_iter()
                        .map(|(k, v)| (k, v, format!("file {file}"))),
                );
            }
        }
        for (name, text) in &args.param_overrides {
            let yaml: serde_yaml::Value = serde_yaml::from_str(text)
                .map_err(|e| source(format!("-p {name}:={text}"))(e.into()))?;
            let value = serde_json::to_value(yaml)
                .map_err(|e| source(format!("-p {name}:={text}"))(e.into()))?;
            given.push((name.clone(), value, format!("-p {name}:={text}")));
        }

        for (name, value, source) in given {
            let Some(&declared_type) = declared.get(&name) else {
                let known: Vec<&str> = declared.keys().map(String::as_str).collect();
                return Err(err(format!(
                    "unknown parameter '{name}' ({source}) for node {node_name}; it has: {}",
                    known.join(", ")
                )));
            };
            let value =
                coerce(&name, declared_type, value).map_err(|e| err(format!("{e} ({source})")))?;
            flat.insert(name, value);
        }
        let (typed, use_sim_time) = Self::build(&flat).map_err(err)?;
        Ok(Parameters {
            state: Arc::new(Mutex::new(State {
                flat,
                declared,
                typed,
                use_sim_time,
                version: 0,
            })),
        })
    }

    fn build(flat: &BTreeMap<String, Value>) -> Result<(P, bool), String> {
        let mut own = flat.clone();
        let use_sim_time = own
            .remove("use_sim_time")
            .and_then(|v| v.as_bool())
            .unwrap_or(false);
        let typed: P = serde_json::from_value(unflatten(&own)).map_err(|e| e.to_string())?;
        typed.validate()?;
        Ok((typed, use_sim_time))
    }

    fn lock(&self) -> std::sync::MutexGuard<'_, State<P>> {
        // A panic elsewhere must not take the parameters with it: the data is still whole.
        self.state.lock().unwrap_or_else(|p| p.into_inner())
    }

    /// The current values.
    pub fn get(&self) -> P {
        self.lock().typed.clone()
    }

    pub fn use_sim_time(&self) -> bool {
        self.lock().use_sim_time
    }

    /// Bumped on every committed set; poll it to react to changes.
    pub fn version(&self) -> u64 {
        self.lock().version
    }

    pub fn names(&self) -> Vec<String> {
        self.lock().flat.keys().cloned().collect()
    }

    pub fn entry(&self, name: &str) -> Option<ParamEntry> {
        let state = self.lock();
        let value = state.flat.get(name)?.clone();
        let type_code = match state.declared[name] {
            ParameterType::PARAMETER_NOT_SET => type_of(&value),
            t => t,
        };
        Some(ParamEntry {
            name: name.to_owned(),
            type_code,
            description: P::descriptions()
                .iter()
                .find(|(n, _)| *n == name)
                .map(|(_, d)| (*d).to_owned())
                .unwrap_or_default(),
            read_only: is_read_only::<P>(name),
            value,
        })
    }

    /// Set several parameters at once: all are applied or none.
    pub fn set_all(&self, values: &[(String, Value)]) -> Result<(), String> {
        self.set_all_accepted(values, &mut |_| Ok(()))
    }

    /// As [`Self::set_all`], the new values offered to `accept` after validation and
    /// committed only if it takes them.
    pub fn set_all_accepted(
        &self,
        values: &[(String, Value)],
        accept: &mut dyn FnMut(&P) -> Result<(), String>,
    ) -> Result<(), String> {
        let mut state = self.lock();
        let mut flat = state.flat.clone();
        for (name, value) in values {
            let Some(&declared) = state.declared.get(name) else {
                return Err(format!("parameter '{name}' is not declared"));
            };
            if is_read_only::<P>(name) {
                return Err(format!(
                    "parameter '{name}' is read-only: the node uses it once, at start (restart it with -p {name}:=<value>)"
                ));
            }
            flat.insert(name.clone(), coerce(name, declared, value.clone())?);
        }
        let (typed, use_sim_time) = Self::build(&flat)?;
        accept(&typed)?;
        state.flat = flat;
        state.typed = typed;
        state.use_sim_time = use_sim_time;
        state.version += 1;
        Ok(())
    }
}

/// rcl_interfaces ParameterValue from JSON.
pub fn to_parameter_value(value: &Value) -> ParameterValue {
    let mut out = ParameterValue {
        r#type: type_of(value),
        ..Default::default()
    };
    match value {
        Value::Bool(b) => out.bool_value = *b,
        Value::Number(n) if n.is_f64() => out.double_value = n.as_f64().unwrap_or_default(),
        Value::Number(n) => out.integer_value = n.as_i64().unwrap_or_default(),
        Value::String(s) => out.string_value = s.clone(),
        Value::Array(items) => match out.r#type {
            ParameterType::PARAMETER_BOOL_ARRAY => {
                out.bool_array_value = items.iter().filter_map(Value::as_bool).collect()
            }
            ParameterType::PARAMETER_INTEGER_ARRAY => {
                out.integer_array_value = items.iter().filter_map(Value::as_i64).collect()
            }
            ParameterType::PARAMETER_DOUBLE_ARRAY => {
                out.double_array_value = items.iter().filter_map(Value::as_f64).collect()
            }
            ParameterType::PARAMETER_STRING_ARRAY => {
                out.string_array_value = items
                    .iter()
                    .filter_map(|v| v.as_str().map(str::to_owned))
                    .collect()
            }
            _ => {}
        },
        _ => {}
    }
    out
}

/// JSON from rcl_interfaces ParameterValue; `None` for NOT_SET (which would undeclare).
pub fn from_parameter_value(value: &ParameterValue) -> Option<Value> {
    Some(match value.r#type {
        ParameterType::PARAMETER_BOOL => Value::Bool(value.bool_value),
        ParameterType::PARAMETER_INTEGER => Value::from(value.integer_value),
        ParameterType::PARAMETER_DOUBLE => Value::from(value.double_value),
        ParameterType::PARAMETER_STRING => Value::from(value.string_value.clone()),
        ParameterType::PARAMETER_BYTE_ARRAY => Value::from(value.byte_array_value.clone()),
        ParameterType::PARAMETER_BOOL_ARRAY => Value::from(value.bool_array_value.clone()),
        ParameterType::PARAMETER_INTEGER_ARRAY => Value::from(value.integer_array_value.clone()),
        ParameterType::PARAMETER_DOUBLE_ARRAY => Value::from(value.double_array_value.clone()),
        ParameterType::PARAMETER_STRING_ARRAY => Value::from(value.string_array_value.clone()),
        _ => return None,
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use serde::Deserialize;

    #[derive(Debug, Clone, Default, Serialize, Deserialize, PartialEq)]
    #[serde(deny_unknown_fields)]
    struct Camera {
        fps: f64,
        width: i64,
    }

    #[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
    #[serde(deny_unknown_fields)]
    struct P {
        name: String,
        enabled: bool,
        camera: Camera,
        classes: Vec<String>,
    }

    impl Default for P {
        fn default() -> Self {
            P {
                name: "a".into(),
                enabled: true,
                camera: Camera {
                    fps: 30.0,
                    width: 640,
                },
                classes: vec!["ripe".into()],
            }
        }
    }

    impl NodeParams for P {
        fn validate(&self) -> Result<(), String> {
            if self.camera.fps <= 0.0 {
                return Err(format!(
                    "camera.fps must be positive, got {}",
                    self.camera.fps
                ));
            }
            Ok(())
        }
        fn read_only() -> &'static [&'static str] {
            &["camera.width"]
        }
    }

    fn args(
        file: Option<&str>,
        overrides: &[(&str, &str)],
    ) -> (RosArgs, Option<tempfile::NamedTempFile>) {
        let tmp = file.map(|text| {
            let f = tempfile::NamedTempFile::new().unwrap();
            std::fs::write(f.path(), text).unwrap();
            f
        });
        let args = RosArgs {
            params_files: tmp.iter().map(|f| f.path().display().to_string()).collect(),
            param_overrides: overrides
                .iter()
                .map(|(a, b)| (a.to_string(), b.to_string()))
                .collect(),
            ..Default::default()
        };
        (args, tmp)
    }

    #[test]
    fn files_then_overrides_with_nested_names() {
        let (a, _f) = args(
            Some(
                "/**:\n  ros__parameters:\n    name: b\ncam:\n  ros__parameters:\n    camera:\n      fps: 15\nother:\n  ros__parameters:\n    nope: 1\n",
            ),
            &[("enabled", "false"), ("use_sim_time", "true")],
        );
        let p = Parameters::<P>::load(&a, "/", "cam").unwrap();
        let v = p.get();
        assert_eq!(v.name, "b");
        assert_eq!(v.camera.fps, 15.0, "an integer is taken for a double");
        assert!(!v.enabled);
        assert!(p.use_sim_time());
        assert!(p.names().contains(&"camera.width".to_string()));
    }

    #[test]
    fn unknown_names_and_wrong_types_are_rejected_clearly() {
        let (a, _f) = args(
            Some("cam:\n  ros__parameters:\n    camra:\n      fps: 1.0\n"),
            &[],
        );
        let e = Parameters::<P>::load(&a, "/", "cam")
            .err()
            .unwrap()
            .to_string();
        assert!(
            e.contains("unknown parameter 'camra.fps'") && e.contains("camera.fps"),
            "{e}"
        );
        let (a, _f) = args(None, &[("camera.width", "wide")]);
        let e = Parameters::<P>::load(&a, "/", "cam")
            .err()
            .unwrap()
            .to_string();
        assert!(
            e.contains("'camera.width' is a integer, got a string"),
            "{e}"
        );
        let (a, _f) = args(None, &[("camera.fps", "-1.0")]);
        let e = Parameters::<P>::load(&a, "/", "cam")
            .err()
            .unwrap()
            .to_string();
        assert!(e.contains("must be positive"), "{e}");
        let (a, _f) = args(Some("cam:\n  other: 1\n"), &[]);
        assert!(Parameters::<P>::load(&a, "/", "cam").is_err());
    }

    #[test]
    fn sets_are_validated_atomically() {
        let (a, _f) = args(None, &[]);
        let p = Parameters::<P>::load(&a, "/robot1", "cam").unwrap();
        let before = p.get();
        let bad = [
            ("name".to_string(), Value::from("x")),
            ("camera.fps".to_string(), Value::from(0.0)),
        ];
        assert!(p.set_all(&bad).unwrap_err().contains("positive"));
        assert_eq!(p.get(), before, "nothing applied");
        assert!(
            p.set_all(&[("camera.width".into(), Value::from(1))])
                .unwrap_err()
                .contains("read-only")
        );
        p.set_all(&[("classes".into(), Value::from(vec!["a", "b"]))])
            .unwrap();
        assert_eq!(p.get().classes, ["a", "b"]);
        assert_eq!(p.version(), 1);
        // A component may refuse what validate took; then nothing changes either.
        let refused = p.set_all_accepted(&[("name".into(), Value::from("z"))], &mut |new| {
            Err(format!("{} refused", new.name))
        });
        assert_eq!(refused.unwrap_err(), "z refused");
        assert_eq!((p.get().name.as_str(), p.version()), ("a", 1));
    }

    #[test]
    fn an_unreadable_parameter_file_keeps_its_cause() {
        let args = RosArgs {
            params_files: vec!["/no/such/params.yaml".into()],
            ..Default::default()
        };
        let e = Parameters::<P>::load(&args, "/", "cam")
            .err()
            .expect("refused");
        assert!(e.to_string().contains("/no/such/params.yaml"), "{e}");
        let cause = std::error::Error::source(&e).expect("a source");
        let io = cause
            .downcast_ref::<std::io::Error>()
            .expect("the I/O error");
        assert_eq!(io.kind(), std::io::ErrorKind::NotFound);
    }

    #[test]
    fn a_group_name_makes_its_members_read_only() {
        #[derive(Debug, Clone, Default, Serialize, Deserialize)]
        struct Q {
            camera: Camera,
            cameras: bool,
        }
        impl NodeParams for Q {
            fn read_only() -> &'static [&'static str] {
                &["camera"]
            }
        }
        assert!(is_read_only::<Q>("camera"));
        assert!(is_read_only::<Q>("camera.fps"));
        assert!(
            !is_read_only::<Q>("cameras"),
            "a prefix of a name is not a group"
        );
    }

    #[test]
    fn parameter_value_round_trip() {
        for v in [
            Value::from(true),
            Value::from(3),
            Value::from(2.5),
            Value::from("s"),
            Value::from(vec![1.5, 2.0]),
            Value::from(vec!["a"]),
        ] {
            assert_eq!(from_parameter_value(&to_parameter_value(&v)), Some(v));
        }
    }

    #[test]
    fn section_keys() {
        assert!(section_matches("/robot1/cam", "/robot1", "cam"));
        assert!(section_matches("robot1/cam", "/robot1", "cam"));
        assert!(section_matches("/**/cam", "/robot1", "cam"));
        assert!(section_matches("cam", "/", "cam"));
        assert!(!section_matches("cam2", "/", "cam"));
    }
}
