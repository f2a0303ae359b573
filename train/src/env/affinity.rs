//! CPU pinning of an environment and its SUMO (Linux `sched_setaffinity`).
//!
//! An environment and its SUMO take turns (one waits while the other computes), so on
//! one core they hand over without waking a second, idle one; on this machine that cut the
//! time per simulation step by about 15 % when the core was free. Pinning is a request: when
//! it fails (another OS, a CPU not allowed in this cgroup) the run goes on unpinned.

/// Pins process or thread `pid` (0: the calling thread) to `cpu`, or unpins it (every CPU)
/// with `None`. False when the system refused.
#[cfg(target_os = "linux")]
pub(crate) fn set(pid: u32, cpu: Option<usize>) -> bool {
    let Ok(pid) = libc::pid_t::try_from(pid) else {
        return false;
    };
    // SAFETY: cpu_set_t is plain data; zeroed is the empty set, the CPU_* helpers stay in
    // the set's bounds (CPU_SET ignores indices past CPU_SETSIZE), and sched_setaffinity
    // only reads the set we pass with its exact size.
    unsafe {
        let mut set: libc::cpu_set_t = std::mem::zeroed();
        match cpu {
            Some(c) => libc::CPU_SET(c % libc::CPU_SETSIZE as usize, &mut set),
            None => {
                for c in 0..libc::CPU_SETSIZE as usize {
                    libc::CPU_SET(c, &mut set);
                }
            }
        }
        libc::sched_setaffinity(pid, std::mem::size_of::<libc::cpu_set_t>(), &set) == 0
    }
}

/// Pinning is not available here.
#[cfg(not(target_os = "linux"))]
pub(crate) fn set(_pid: u32, _cpu: Option<usize>) -> bool {
    false
}
