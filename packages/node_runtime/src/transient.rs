//! Errors in a node's running loop (a reply, a publish, an action's status or result) are
//! transient: the node logs and counts them and goes on. Only start-up errors end a node.

use std::collections::BTreeMap;

/// Counts of the transient errors a node met, by what failed.
#[derive(Debug, Default)]
pub struct TransientErrors {
    counts: BTreeMap<String, u64>,
}

impl TransientErrors {
    /// `result`'s value, or None after counting its error under `what` and logging it (the
    /// first of each kind, then every 100th, so a lasting fault does not flood the log).
    pub fn check<T, E: std::fmt::Display>(
        &mut self,
        what: &str,
        result: Result<T, E>,
    ) -> Option<T> {
        match result {
            Ok(value) => Some(value),
            Err(e) => {
                let n = self.counts.entry(what.to_string()).or_default();
                *n += 1;
                if *n == 1 || n.is_multiple_of(100) {
                    tracing::warn!("{what}: {e} (error {n} of this kind; the node goes on)");
                }
                None
            }
        }
    }

    /// How many errors of kind `what` were met.
    pub fn count(&self, what: &str) -> u64 {
        self.counts.get(what).copied().unwrap_or(0)
    }

    /// How many errors were met in all.
    pub fn total(&self) -> u64 {
        self.counts.values().sum()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn errors_are_counted_by_kind_and_values_pass_through() {
        let mut errors = TransientErrors::default();
        assert_eq!(errors.check::<_, String>("reply", Ok(3)), Some(3));
        for _ in 0..150 {
            assert_eq!(errors.check::<i32, _>("reply", Err("gone")), None);
        }
        assert_eq!(errors.check::<(), _>("publish /odom", Err("full")), None);
        assert_eq!(errors.count("reply"), 150);
        assert_eq!(errors.count("publish /odom"), 1);
        assert_eq!(errors.count("other"), 0);
        assert_eq!(errors.total(), 151);
    }
}
