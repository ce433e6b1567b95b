//! QoS profiles as rosbag2 stores them (`offered_qos_profiles`): the metadata version 9
//! layout (lowercase names) on write; version 8 (integers) is read too.

use serde::{Deserialize, Serialize};

use crate::BagError;

macro_rules! policy_enum {
    ($(#[$m:meta])* $name:ident { $($variant:ident = $int:literal, $text:literal;)* }) => {
        $(#[$m])*
        #[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
        pub enum $name { $($variant,)* }

        impl $name {
            pub fn as_str(self) -> &'static str {
                match self { $($name::$variant => $text,)* }
            }
            fn from_value(v: &serde_yaml::Value) -> Option<Self> {
                if let Some(i) = v.as_u64() {
                    return match i { $($int => Some($name::$variant),)* _ => None };
                }
                match v.as_str()?.to_ascii_lowercase().as_str() {
                    $($text => Some($name::$variant),)*
                    _ => None,
                }
            }
        }

        impl Serialize for $name {
            fn serialize<S: serde::Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
                s.serialize_str(self.as_str())
            }
        }

        impl<'de> Deserialize<'de> for $name {
            fn deserialize<D: serde::Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
                let v = serde_yaml::Value::deserialize(d)?;
                $name::from_value(&v).ok_or_else(|| {
                    serde::de::Error::custom(format!(
                        concat!("unknown ", stringify!($name), " {:?}"), v))
                })
            }
        }
    };
}

policy_enum!(
    /// rmw_qos_history_policy_e
    History {
        SystemDefault = 0, "system_default";
        KeepLast = 1, "keep_last";
        KeepAll = 2, "keep_all";
        Unknown = 3, "unknown";
    }
);
policy_enum!(
    /// rmw_qos_reliability_policy_e
    Reliability {
        SystemDefault = 0, "system_default";
        Reliable = 1, "reliable";
        BestEffort = 2, "best_effort";
        Unknown = 3, "unknown";
        BestAvailable = 4, "best_available";
    }
);
policy_enum!(
    /// rmw_qos_durability_policy_e
    Durability {
        SystemDefault = 0, "system_default";
        TransientLocal = 1, "transient_local";
        Volatile = 2, "volatile";
        Unknown = 3, "unknown";
        BestAvailable = 4, "best_available";
    }
);
policy_enum!(
    /// rmw_qos_liveliness_policy_e
    Liveliness {
        SystemDefault = 0, "system_default";
        Automatic = 1, "automatic";
        ManualByNode = 2, "manual_by_node";
        ManualByTopic = 3, "manual_by_topic";
        Unknown = 4, "unknown";
        BestAvailable = 5, "best_available";
    }
);

/// A duration as rmw_time_t; rosbag2 writes "infinite" as `RMW_DURATION_INFINITE`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
pub struct QosTime {
    pub sec: u64,
    pub nsec: u64,
}

impl QosTime {
    /// `RMW_DURATION_INFINITE` (i64::MAX ns) split the way rosbag2 Jazzy writes it.
    pub const INFINITE: QosTime = QosTime {
        sec: 9_223_372_036,
        nsec: 854_775_807,
    };
    /// rmw's "unspecified" (0, 0): the middleware default.
    pub const DEFAULT: QosTime = QosTime { sec: 0, nsec: 0 };

    pub fn is_infinite(&self) -> bool {
        self.as_nanos() >= i64::MAX as u128 || (self.sec >= 0x7fff_ffff && self.nsec >= 999_999_999)
    }

    pub fn as_nanos(&self) -> u128 {
        self.sec as u128 * 1_000_000_000 + self.nsec as u128
    }

    pub fn from_nanos(ns: u128) -> Self {
        if ns >= i64::MAX as u128 {
            return Self::INFINITE;
        }
        QosTime {
            sec: (ns / 1_000_000_000) as u64,
            nsec: (ns % 1_000_000_000) as u64,
        }
    }
}

/// One offered QoS profile (`rmw_qos_profile_t` without the deprecated fields).
#[derive(Debug, Clone, PartialEq, Eq, Hash, Serialize, Deserialize)]
pub struct Qos {
    pub history: History,
    pub depth: u32,
    pub reliability: Reliability,
    pub durability: Durability,
    pub deadline: QosTime,
    pub lifespan: QosTime,
    pub liveliness: Liveliness,
    pub liveliness_lease_duration: QosTime,
    pub avoid_ros_namespace_conventions: bool,
}

impl Qos {
    /// A profile with rmw's defaults for everything but the three policies that matter
    /// for matching and replay.
    pub fn new(
        reliability: Reliability,
        durability: Durability,
        history: History,
        depth: u32,
    ) -> Self {
        Qos {
            history,
            depth,
            reliability,
            durability,
            deadline: QosTime::INFINITE,
            lifespan: QosTime::INFINITE,
            liveliness: Liveliness::Automatic,
            liveliness_lease_duration: QosTime::INFINITE,
            avoid_ros_namespace_conventions: false,
        }
    }

    pub fn is_reliable(&self) -> bool {
        self.reliability == Reliability::Reliable
    }

    pub fn is_transient_local(&self) -> bool {
        self.durability == Durability::TransientLocal
    }
}

/// The YAML text rosbag2 puts in the channel's `offered_qos_profiles` metadata (and, as a
/// list, in metadata.yaml). An empty list is written as an empty string, like rosbag2.
pub fn profiles_to_yaml(profiles: &[Qos]) -> Result<String, BagError> {
    if profiles.is_empty() {
        return Ok(String::new());
    }
    let text = serde_yaml::to_string(profiles).map_err(|source| BagError::Yaml {
        what: "offered_qos_profiles".into(),
        source,
    })?;
    Ok(text.trim_end().to_owned())
}

/// Parses `offered_qos_profiles` from a channel's metadata string or a metadata.yaml value
/// (a list, or in version 8 a string holding the list).
pub fn profiles_from_yaml(text: &str) -> Result<Vec<Qos>, BagError> {
    if text.trim().is_empty() {
        return Ok(Vec::new());
    }
    let value: serde_yaml::Value = serde_yaml::from_str(text).map_err(|source| BagError::Yaml {
        what: "offered_qos_profiles".into(),
        source,
    })?;
    profiles_from_value(&value)
}

pub(crate) fn profiles_from_value(value: &serde_yaml::Value) -> Result<Vec<Qos>, BagError> {
    match value {
        serde_yaml::Value::Null => Ok(Vec::new()),
        serde_yaml::Value::String(s) => profiles_from_yaml(s),
        v => serde_yaml::from_value(v.clone()).map_err(|source| BagError::Yaml {
            what: "offered_qos_profiles".into(),
            source,
        }),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn yaml_round_trip_in_both_versions() {
        let q = Qos::new(
            Reliability::BestEffort,
            Durability::Volatile,
            History::KeepLast,
            5,
        );
        let text = profiles_to_yaml(std::slice::from_ref(&q)).unwrap();
        assert!(text.contains("reliability: best_effort"), "{text}");
        assert!(text.contains("sec: 9223372036"), "{text}");
        assert_eq!(profiles_from_yaml(&text).unwrap(), vec![q.clone()]);
        let v8 = "- history: 1\n  depth: 5\n  reliability: 2\n  durability: 2\n  deadline: {sec: 9223372036, nsec: 854775807}\n  lifespan: {sec: 9223372036, nsec: 854775807}\n  liveliness: 1\n  liveliness_lease_duration: {sec: 9223372036, nsec: 854775807}\n  avoid_ros_namespace_conventions: false";
        assert_eq!(profiles_from_yaml(v8).unwrap(), vec![q]);
        assert!(profiles_from_yaml("").unwrap().is_empty());
        assert!(profiles_from_yaml("- history: sometimes").is_err());
    }

    #[test]
    fn infinite_times() {
        assert!(QosTime::INFINITE.is_infinite());
        assert!(!QosTime { sec: 1, nsec: 0 }.is_infinite());
        assert_eq!(
            QosTime::from_nanos(1_500_000_000),
            QosTime {
                sec: 1,
                nsec: 500_000_000
            }
        );
        assert_eq!(QosTime::from_nanos(u128::MAX), QosTime::INFINITE);
    }
}
