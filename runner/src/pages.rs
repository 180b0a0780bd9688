//! 2 MB pages for a process's memory once it is large, 4 KB pages before.
//!
//! Where the kernel's transparent huge pages are on (`always`, or `madvise` for memory that asks,
//! as mimalloc's arenas do), a first touch anywhere in 2 MB of fresh memory makes the kernel
//! zero and map all of it. A small run touches many such blocks and uses little of each: with
//! 2 MB pages a 10,000-iteration goal-babbling learner held about 1,900 bytes of resident memory
//! per record against 600 with 4 KB pages. A large learner gains from them: its trees and
//! records are spread over tens or hundreds of megabytes, which 4 KB pages cover with far more
//! TLB misses; SGIM-PB's iteration at 250,000 over its iteration at 25,000 came out 3 % higher
//! without them, and goal babbling's iterations at 100,000 and 250,000 about 9 % dearer with
//! 4 KB pages up to 128 MB (docs/performance.md).
//!
//! So [`defer_huge_pages`] starts the process without them (`prctl(PR_SET_THP_DISABLE)`, which
//! the kernel checks at each fault since Linux 4.18) and a watcher thread allows them again once
//! the process's resident memory (all its learners together, its code included) passes a
//! threshold, [`DEFAULT_THRESHOLD_MB`] or `SGIM_HUGE_PAGES_MB`. Memory first touched before then
//! gets 4 KB pages (which the kernel's khugepaged may later merge where it asked for 2 MB ones);
//! memory touched after gets 2 MB pages where it asked. Nothing the learner computes depends on
//! it. Linux only: elsewhere nothing is done.
//!
//! The flag is the process's and its children inherit it: a child `sgim` applies this policy
//! again, clearing it once its own memory is large; another program started by an `sgim` still
//! under the threshold starts without 2 MB pages. `SGIM_HUGE_PAGES_MB=0`, or `MIMALLOC_ALLOW_THP`
//! set (mimalloc's own switch), leaves the process as it started, an inherited flag included.

use std::time::Duration;

/// The resident memory past which 2 MB pages are allowed: a few times what the CPU's TLB covers
/// in 4 KB pages (about 6 MB here), where their misses start to cost. A 10,000-iteration
/// goal-babbling run (about 20 MB with its code) stays below; with 128 MB its iterations at
/// 100,000 and 250,000 cost about 9 % more than with 2 MB pages throughout, with 32 MB less.
pub const DEFAULT_THRESHOLD_MB: u64 = 32;
/// The environment variable that sets the threshold in MB (0: 2 MB pages from the start).
pub const THRESHOLD_VAR: &str = "SGIM_HUGE_PAGES_MB";
/// mimalloc's own switch: set, the process's pages are left to it.
pub const MIMALLOC_VAR: &str = "MIMALLOC_ALLOW_THP";
/// How often the watcher reads the resident memory at first; the interval doubles after each
/// reading up to [`POLL_MAX`], so that a small process that lives long (a broker, a teacher)
/// wakes once a second, while a learner that grows fast is caught within a few tenths.
const POLL: Duration = Duration::from_millis(50);
const POLL_MAX: Duration = Duration::from_secs(1);

/// What [`defer_huge_pages`] does.
#[derive(Debug, Clone, PartialEq)]
pub enum HugePages {
    /// Off until the resident memory passes this many bytes.
    Deferred { threshold_bytes: u64 },
    /// Left as the kernel and the allocator set them (the threshold is 0, `MIMALLOC_ALLOW_THP`
    /// is set, or the system is not Linux).
    Untouched,
}

/// A threshold that is not a number of MB.
#[derive(Debug, thiserror::Error)]
#[error(
    "{THRESHOLD_VAR}={value:?}: a resident memory in MB is expected (0: 2 MB pages from the start)"
)]
pub struct ThresholdError {
    pub value: String,
}

/// What to do, given the two variables' values (read by the caller, so that this is tested
/// without touching the process's environment).
pub fn plan(
    mimalloc: Option<&str>,
    threshold_mb: Option<&str>,
) -> Result<HugePages, ThresholdError> {
    let mb = match threshold_mb {
        None => DEFAULT_THRESHOLD_MB,
        Some(v) => v.trim().parse::<u64>().map_err(|_| ThresholdError {
            value: v.to_string(),
        })?,
    };
    if mimalloc.is_some() || mb == 0 || !cfg!(target_os = "linux") {
        return Ok(HugePages::Untouched);
    }
    Ok(HugePages::Deferred {
        threshold_bytes: mb.saturating_mul(1 << 20),
    })
}

/// Carries out [`plan`] for this process from its environment: at the start of `main`, before
/// the learner's memory is touched. A kernel that refuses the call leaves the pages as they were.
pub fn defer_huge_pages() -> Result<HugePages, ThresholdError> {
    // A value that is not Unicode is no number of MB either: refused, not taken as unset.
    let threshold = std::env::var_os(THRESHOLD_VAR).map(|v| v.to_string_lossy().into_owned());
    let mimalloc = std::env::var_os(MIMALLOC_VAR).map(|_| "set");
    let plan = plan(mimalloc, threshold.as_deref())?;
    if let HugePages::Deferred { threshold_bytes } = plan {
        let before = sys::disabled();
        if !sys::set_disabled(true) {
            return Ok(HugePages::Untouched);
        }
        let spawned = std::thread::Builder::new()
            .name("sgim-pages".into())
            .spawn(move || watch(threshold_bytes, sys::resident_bytes, POLL));
        if spawned.is_err() {
            // No watcher, no 2 MB pages later: the process is put back as it started.
            sys::set_disabled(before.unwrap_or(false));
            return Ok(HugePages::Untouched);
        }
    }
    Ok(plan)
}

/// The watcher: reads the resident memory (`resident`), first after `poll` and then at doubling
/// intervals up to [`POLL_MAX`], until it reaches `threshold_bytes` or cannot be read, then
/// allows 2 MB pages again.
fn watch(threshold_bytes: u64, resident: impl Fn() -> Option<u64>, mut poll: Duration) {
    while resident().is_some_and(|r| r < threshold_bytes) {
        std::thread::sleep(poll);
        poll = (poll * 2).min(POLL_MAX);
    }
    sys::set_disabled(false);
}

/// This process's resident memory in bytes (Linux; `None` elsewhere or unreadable): what the
/// watcher compares with the threshold, and what the growth bench divides by its records.
pub fn resident_bytes() -> Option<u64> {
    sys::resident_bytes()
}

#[cfg(target_os = "linux")]
mod sys {
    use libc::c_ulong;

    /// Sets or clears the process's PR_SET_THP_DISABLE flag; whether the kernel took it.
    pub fn set_disabled(off: bool) -> bool {
        // SAFETY: prctl with this option reads no pointer, only its integer arguments (the
        // unused ones given as the unsigned longs the kernel reads, and zero, as it requires);
        // it sets one flag of the process.
        unsafe {
            libc::prctl(
                libc::PR_SET_THP_DISABLE,
                c_ulong::from(off),
                0 as c_ulong,
                0 as c_ulong,
                0 as c_ulong,
            ) == 0
        }
    }

    pub fn disabled() -> Option<bool> {
        // SAFETY: as above; the call only reads the flag (non-zero when set: newer kernels add
        // bits to its value).
        let r = unsafe {
            libc::prctl(
                libc::PR_GET_THP_DISABLE,
                0 as c_ulong,
                0 as c_ulong,
                0 as c_ulong,
                0 as c_ulong,
            )
        };
        (r >= 0).then_some(r != 0)
    }

    /// The resident memory from /proc/self/statm (its second field, in pages).
    pub fn resident_bytes() -> Option<u64> {
        let statm = std::fs::read_to_string("/proc/self/statm").ok()?;
        let pages: u64 = statm.split_whitespace().nth(1)?.parse().ok()?;
        // SAFETY: sysconf reads a constant of the system.
        let page = unsafe { libc::sysconf(libc::_SC_PAGESIZE) };
        Some(pages * u64::try_from(page).ok()?)
    }
}

#[cfg(not(target_os = "linux"))]
mod sys {
    pub fn set_disabled(_: bool) -> bool {
        false
    }
    pub fn disabled() -> Option<bool> {
        None
    }
    pub fn resident_bytes() -> Option<u64> {
        None
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_threshold_is_read_in_mb() {
        let deferred = |mb: u64| HugePages::Deferred {
            threshold_bytes: mb << 20,
        };
        if cfg!(target_os = "linux") {
            assert_eq!(plan(None, None).unwrap(), deferred(DEFAULT_THRESHOLD_MB));
            assert_eq!(plan(None, Some(" 64 ")).unwrap(), deferred(64));
        }
        assert_eq!(plan(None, Some("0")).unwrap(), HugePages::Untouched);
        assert_eq!(plan(Some("1"), None).unwrap(), HugePages::Untouched);
        assert_eq!(plan(Some("0"), Some("64")).unwrap(), HugePages::Untouched);
        for bad in ["", "-1", "1.5", "128MB"] {
            let e = plan(None, Some(bad)).unwrap_err().to_string();
            assert!(e.contains(THRESHOLD_VAR) && e.contains(bad), "{e}");
        }
    }

    /// The watcher waits while the memory is below the threshold, and allows 2 MB pages once it
    /// is not (or cannot be read). Skipped where the kernel refuses the flag.
    #[cfg(target_os = "linux")]
    #[test]
    fn huge_pages_come_back_past_the_threshold() {
        use std::cell::Cell;
        for (readings, expected_reads) in [
            (vec![Some(10), Some(20), Some(32), Some(5)], 3),
            (vec![Some(10), None, Some(5)], 2),
            (vec![Some(40)], 1),
        ] {
            if !sys::set_disabled(true) {
                eprintln!("skipped: this kernel refuses PR_SET_THP_DISABLE");
                return;
            }
            assert_eq!(sys::disabled(), Some(true));
            let reads = Cell::new(0);
            let resident = || {
                reads.set(reads.get() + 1);
                readings[reads.get() - 1]
            };
            watch(32, resident, Duration::from_millis(1));
            assert_eq!(reads.get(), expected_reads, "{readings:?}");
            assert_eq!(sys::disabled(), Some(false), "{readings:?}");
        }
        assert!(resident_bytes().is_some_and(|r| r > 1 << 20));
    }
}
