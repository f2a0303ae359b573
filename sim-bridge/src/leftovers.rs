//! Temporary files and folders of this crate carry the owning process's id in their
//! names (`platoon-scenario-<pid>-…`, `sumo-<pid>-….log`), so what a killed process left
//! in the temporary folder (SIGKILL runs no destructor) can be told apart from what a
//! running one uses. The first scenario or SUMO of a process removes the leftovers of
//! processes that no longer exist.

use std::path::Path;
use std::sync::Once;

/// Prefix of a scenario folder of this process.
pub(crate) fn scenario_prefix() -> String {
    format!("{SCENARIO}{}-", std::process::id())
}

/// Prefix of a SUMO log file of this process.
pub(crate) fn sumo_log_prefix() -> String {
    format!("{SUMO_LOG}{}-", std::process::id())
}

const SCENARIO: &str = "platoon-scenario-";
const SUMO_LOG: &str = "sumo-";

/// Removes, once per process, the leftovers of dead processes from the temporary folder.
pub(crate) fn clean_once() {
    static ONCE: Once = Once::new();
    ONCE.call_once(|| clean(&std::env::temp_dir()));
}

/// Removes the leftovers of dead processes from `dir`.
fn clean(dir: &Path) {
    let Ok(entries) = std::fs::read_dir(dir) else {
        return;
    };
    for entry in entries.flatten() {
        let name = entry.file_name();
        let Some(name) = name.to_str() else {
            continue;
        };
        let owner = [SCENARIO, SUMO_LOG].iter().find_map(|prefix| {
            let rest = name.strip_prefix(prefix)?;
            rest.split_once('-')?.0.parse::<u32>().ok()
        });
        let Some(pid) = owner else {
            continue;
        };
        if pid == std::process::id() || alive(pid) {
            continue;
        }
        let path = entry.path();
        let removed = if path.is_dir() {
            std::fs::remove_dir_all(&path)
        } else {
            std::fs::remove_file(&path)
        };
        match removed {
            Ok(()) => tracing::debug!(path = %path.display(), "removed a dead process's leftover"),
            Err(e) => {
                tracing::debug!(path = %path.display(), error = %e, "cannot remove a leftover")
            }
        }
    }
}

/// True while process `pid` exists (signal 0 reaches it or is refused for permission).
fn alive(pid: u32) -> bool {
    use rustix::process::{test_kill_process, Pid};
    let Some(pid) = i32::try_from(pid).ok().and_then(Pid::from_raw) else {
        return false;
    };
    test_kill_process(pid) != Err(rustix::io::Errno::SRCH)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn only_dead_processes_leftovers_go() {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path();
        // A child that has exited and been reaped: its pid is free (reuse within the test
        // would need the whole pid space to wrap).
        let dead = {
            let mut child = std::process::Command::new("true").spawn().unwrap();
            let pid = child.id();
            child.wait().unwrap();
            pid
        };
        let me = std::process::id();
        let parent = std::os::unix::process::parent_id();
        for name in [
            format!("platoon-scenario-{dead}-abc"),
            format!("platoon-scenario-{me}-abc"),
            format!("platoon-scenario-{parent}-abc"),
            format!("platoon-scenario-{}-abc", u32::MAX - 1),
            "platoon-scenario-old".to_string(),
        ] {
            std::fs::create_dir(p.join(&name)).unwrap();
            std::fs::write(p.join(&name).join("scenario.sumocfg"), "x").unwrap();
        }
        std::fs::write(p.join(format!("sumo-{dead}-x.log")), "x").unwrap();
        std::fs::write(p.join("sumo-notapid.log"), "x").unwrap();
        clean(p);
        let mut left: Vec<String> = std::fs::read_dir(p)
            .unwrap()
            .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
            .collect();
        left.sort();
        let mut kept = vec![
            format!("platoon-scenario-{me}-abc"),
            format!("platoon-scenario-{parent}-abc"),
            "platoon-scenario-old".to_string(),
            "sumo-notapid.log".to_string(),
        ];
        kept.sort();
        assert_eq!(left, kept);
    }
}
