//! Domain ids for tests that run graphs side by side on one machine: each process leases a
//! domain nobody else on the machine holds (an exclusive lock on a file per domain id), so two
//! tests never meet on the wire however their process ids fall. The lease ends with the process.

use std::fs::{File, OpenOptions};
use std::ops::RangeInclusive;
use std::path::PathBuf;
use std::sync::OnceLock;

/// A domain id held for the life of this process.
#[derive(Debug)]
pub struct DomainLease {
    pub domain_id: u16,
    _lock: File,
}

static LEASE: OnceLock<DomainLease> = OnceLock::new();

fn lock_dir() -> PathBuf {
    std::env::temp_dir().join("strawberry-ros-domains")
}

/// Try to lease one domain of `range`, starting at a place derived from the process id.
pub fn try_lease(range: RangeInclusive<u16>) -> std::io::Result<Option<DomainLease>> {
    let dir = lock_dir();
    std::fs::create_dir_all(&dir)?;
    let (first, last) = (*range.start(), *range.end());
    let span = u32::from(last.saturating_sub(first)) + 1;
    let start = std::process::id() % span;
    for k in 0..span {
        let domain_id = first + ((start + k) % span) as u16;
        let file = OpenOptions::new()
            .create(true)
            .truncate(false)
            .write(true)
            .open(dir.join(format!("{domain_id}.lock")))?;
        match file.try_lock() {
            Ok(()) => {
                return Ok(Some(DomainLease {
                    domain_id,
                    _lock: file,
                }));
            }
            Err(std::fs::TryLockError::WouldBlock) => continue,
            Err(std::fs::TryLockError::Error(e)) => return Err(e),
        }
    }
    Ok(None)
}

/// This process's domain within `range` (the same on every call; the range of the first call
/// decides). Panics when every domain of the range is held: for tests.
pub fn process_domain(range: RangeInclusive<u16>) -> u16 {
    LEASE
        .get_or_init(|| {
            try_lease(range.clone())
                .unwrap_or_else(|e| panic!("leasing a domain in {range:?}: {e}"))
                .unwrap_or_else(|| panic!("every domain in {range:?} is held by another process"))
        })
        .domain_id
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn two_leases_never_share_a_domain_and_a_full_range_says_so() {
        // Locks are per open file: within one process two opens of one file still exclude.
        let a = try_lease(231..=232).unwrap().expect("a free domain");
        let b = try_lease(231..=232).unwrap().expect("the other one");
        assert_ne!(a.domain_id, b.domain_id);
        assert!(try_lease(231..=232).unwrap().is_none());
        drop(a);
        assert!(try_lease(231..=232).unwrap().is_some());
    }
}
