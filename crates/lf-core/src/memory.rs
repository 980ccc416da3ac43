//! How much memory this process may still allocate: the least of what the
//! machine has available, what the address-space and data rlimits leave, and
//! what the process's memory cgroup (v1 or v2) leaves. A job is refused
//! before it allocates if its estimate is more, so that a limit set by
//! `ulimit -v`, a container or a batch scheduler gives a clear message
//! instead of an abort in the allocator.
//!
//! No crate does all of this: `sysinfo` reads only the root cgroup (not the
//! process's own, nor its parents) and counts the page cache as used, and
//! none reads the rlimits; so the few files are read here.

use std::path::Path;

use crate::CoreError;

fn small_file(path: &Path) -> Option<String> {
    let bytes = crate::fsio::read_input(path, 1 << 20, "system file").ok()?;
    String::from_utf8(bytes).ok()
}

/// A `Key: N kB` line of a `/proc` file, in bytes.
fn proc_kib(text: &str, key: &str) -> Option<u64> {
    let line = text.lines().find(|l| l.starts_with(key))?;
    let kib: u64 = line[key.len()..].split_whitespace().next()?.parse().ok()?;
    Some(kib * 1024)
}

/// `MemAvailable` of `/proc/meminfo`.
pub fn machine_available() -> Option<u64> {
    proc_kib(&small_file(Path::new("/proc/meminfo"))?, "MemAvailable:")
}

/// What the address-space (`ulimit -v`) and data rlimits leave, beyond what
/// the process already maps.
#[cfg(unix)]
pub fn rlimit_available() -> Option<u64> {
    let status = small_file(Path::new("/proc/self/status"));
    let mut best: Option<u64> = None;
    for (resource, used_key) in [(libc::RLIMIT_AS, "VmSize:"), (libc::RLIMIT_DATA, "VmData:")] {
        let mut lim = libc::rlimit {
            rlim_cur: 0,
            rlim_max: 0,
        };
        // SAFETY: getrlimit writes into the struct it is given.
        if unsafe { libc::getrlimit(resource, &mut lim) } != 0 || lim.rlim_cur == libc::RLIM_INFINITY {
            continue;
        }
        let used = status.as_deref().and_then(|s| proc_kib(s, used_key)).unwrap_or(0);
        // rlim_t is u64 on Linux but not on every Unix.
        #[allow(clippy::unnecessary_cast)]
        let free = (lim.rlim_cur as u64).saturating_sub(used);
        best = Some(best.map_or(free, |b| b.min(free)));
    }
    best
}

/// What the rlimits leave (none off Unix).
#[cfg(not(unix))]
pub fn rlimit_available() -> Option<u64> {
    None
}

fn read_u64(path: &Path) -> Option<u64> {
    small_file(path)?.trim().parse().ok()
}

/// What the process's memory cgroup and each of its parents leave: limit
/// less usage, where usage leaves out the inactive page cache the kernel
/// reclaims before it refuses memory. Cgroup v2 (`memory.max`) and v1
/// (`memory.limit_in_bytes`).
pub fn cgroup_available() -> Option<u64> {
    let text = small_file(Path::new("/proc/self/cgroup"))?;
    let mut best: Option<u64> = None;
    for line in text.lines() {
        let mut parts = line.splitn(3, ':');
        let (Some(id), Some(controllers), Some(rel)) = (parts.next(), parts.next(), parts.next()) else {
            continue;
        };
        let (root, limit, usage, inactive) = if id == "0" && controllers.is_empty() {
            ("/sys/fs/cgroup", "memory.max", "memory.current", "inactive_file")
        } else if controllers.split(',').any(|c| c == "memory") {
            (
                "/sys/fs/cgroup/memory",
                "memory.limit_in_bytes",
                "memory.usage_in_bytes",
                "total_inactive_file",
            )
        } else {
            continue;
        };
        let root = Path::new(root);
        let own = root.join(rel.trim_start_matches('/'));
        // Inside a cgroup namespace the process's path is not visible and
        // the mount's root is its own cgroup.
        let start = if own.is_dir() { own } else { root.to_path_buf() };
        for dir in start.ancestors() {
            if !dir.starts_with(root) {
                break;
            }
            // "max" (v2) or a huge number (v1): no limit at this level.
            let Some(lim) = read_u64(&dir.join(limit)).filter(|&l| l < 1 << 62) else {
                continue;
            };
            let used = read_u64(&dir.join(usage)).unwrap_or(0);
            let cache = small_file(&dir.join("memory.stat"))
                .and_then(|s| {
                    s.lines()
                        .find_map(|l| l.strip_prefix(inactive)?.strip_prefix(' ')?.trim().parse::<u64>().ok())
                })
                .unwrap_or(0);
            let free = lim.saturating_sub(used.saturating_sub(cache));
            best = Some(best.map_or(free, |b| b.min(free)));
        }
    }
    best
}

/// Memory this process may still allocate, in bytes: the least of
/// [`machine_available`], [`rlimit_available`] and [`cgroup_available`];
/// `None` where none of them is known.
pub fn available_memory() -> Option<u64> {
    [machine_available(), rlimit_available(), cgroup_available()]
        .into_iter()
        .flatten()
        .min()
}

/// Refuses, before allocating, work whose estimated memory `needed` (bytes)
/// exceeds what this process may allocate ([`available_memory`]). `what`
/// names the work.
pub fn check_memory(needed: u64, what: &str) -> Result<(), CoreError> {
    if let Some(avail) = available_memory() {
        if needed > avail {
            return Err(CoreError::OutOfMemory {
                what: what.to_string(),
                needed,
                available: avail,
            });
        }
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn proc_lines_are_read_in_bytes() {
        let t = "MemTotal:       24000000 kB\nMemAvailable:   1000 kB\n";
        assert_eq!(proc_kib(t, "MemAvailable:"), Some(1_024_000));
        assert_eq!(proc_kib(t, "VmSize:"), None);
    }

    #[cfg(target_os = "linux")]
    #[test]
    fn the_least_limit_is_taken() {
        let all = available_memory().expect("Linux knows its memory");
        assert!(all <= machine_available().unwrap());
        if let Some(c) = cgroup_available() {
            assert!(all <= c);
        }
    }
}
