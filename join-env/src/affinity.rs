//! CPU pinning of an environment and its SUMO (Linux `sched_setaffinity`).
//!
//! An environment and its SUMO take turns (one waits while the other computes), so on
//! one core they hand over without waking a second, idle one (measured in
//! docs/PERFORMANCE.md). Pinning is a request: when
//! it fails (another OS, a CPU not allowed in this cgroup) the run goes on unpinned.

/// Pins process or thread `pid` (0: the calling thread) to `cpu`, or unpins it (every CPU)
/// with `None`. False when the system refused.
#[cfg(target_os = "linux")]
pub(crate) fn set(pid: u32, cpu: Option<usize>) -> bool {
    use rustix::process::Pid;
    use rustix::thread::{sched_setaffinity, CpuSet};
    // Pid 0 (not a valid Pid) means the calling thread, which rustix spells `None`.
    let target = match i32::try_from(pid) {
        Ok(0) => None,
        Ok(raw) => match Pid::from_raw(raw) {
            Some(pid) => Some(pid),
            None => return false,
        },
        Err(_) => return false,
    };
    let mut set = CpuSet::new();
    match cpu {
        Some(c) => set.set(c % CpuSet::MAX_CPU),
        None => (0..CpuSet::MAX_CPU).for_each(|c| set.set(c)),
    }
    sched_setaffinity(target, &set).is_ok()
}

/// Pinning is not available here.
#[cfg(not(target_os = "linux"))]
pub(crate) fn set(_pid: u32, _cpu: Option<usize>) -> bool {
    false
}

#[cfg(all(test, target_os = "linux"))]
mod tests {
    use rustix::thread::sched_getaffinity;

    /// Pinning the calling thread leaves it exactly one CPU; unpinning gives it back
    /// every CPU it may use.
    #[test]
    fn pins_and_unpins_the_calling_thread() {
        std::thread::spawn(|| {
            let allowed = sched_getaffinity(None).unwrap().count();
            assert!(super::set(0, Some(0)));
            let pinned = sched_getaffinity(None).unwrap();
            assert_eq!(pinned.count(), 1);
            assert!(pinned.is_set(0));
            assert!(super::set(0, None));
            assert_eq!(sched_getaffinity(None).unwrap().count(), allowed);
            assert!(!super::set(u32::MAX, Some(0)), "no such pid");
        })
        .join()
        .unwrap();
    }
}
