//! The machine a measurement ran on, as the model cards state it: the CPU model and the
//! number of logical CPUs, both read from the machine (`/proc/cpuinfo` through `procfs` on
//! Linux; elsewhere the CPU model is unknown and the count is the standard library's).
//!
//! A learning run records where it trained in its folder's [`MACHINE_FILE`], one line per
//! machine it ran on (a resumed run may move), so a card exported later names the machine
//! that measured its wall time, not the one that exported it.

use std::fmt;
use std::path::Path;

use crate::report::ReportError;

/// The file in a run folder that names the machines the run trained on, one per line.
pub const MACHINE_FILE: &str = "machine.txt";

/// What a card says about a machine.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Machine {
    /// The CPU's model name (`/proc/cpuinfo`'s "model name" of the first CPU); `None`
    /// when the machine does not say.
    pub cpu_model: Option<String>,
    /// Logical CPUs (the `/proc/cpuinfo` entries; elsewhere
    /// [`std::thread::available_parallelism`]); `None` when unknown.
    pub logical_cpus: Option<usize>,
}

impl Machine {
    /// The machine this process runs on.
    pub fn this() -> Machine {
        #[cfg(target_os = "linux")]
        {
            use procfs::Current;
            if let Ok(info) = procfs::CpuInfo::current() {
                return Machine {
                    cpu_model: info.model_name(0).map(|m| m.trim().to_string()),
                    logical_cpus: Some(info.num_cores()).filter(|&n| n > 0),
                };
            }
        }
        Machine {
            cpu_model: None,
            logical_cpus: std::thread::available_parallelism()
                .ok()
                .map(std::num::NonZeroUsize::get),
        }
    }
}

impl fmt::Display for Machine {
    /// `AMD EPYC, 2 logical CPUs`; `unknown` for what the machine did not say.
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let model = self.cpu_model.as_deref().unwrap_or("unknown CPU");
        match self.logical_cpus {
            Some(1) => write!(f, "{model}, 1 logical CPU"),
            Some(n) => write!(f, "{model}, {n} logical CPUs"),
            None => write!(f, "{model}, unknown number of CPUs"),
        }
    }
}

/// Adds this machine to `run`'s [`MACHINE_FILE`] unless it is already listed.
pub fn record(run: &Path) -> Result<(), ReportError> {
    let mut machines = recorded(run)?;
    let this = Machine::this().to_string();
    if machines.contains(&this) {
        return Ok(());
    }
    machines.push(this);
    join_env::write_atomic(
        &run.join(MACHINE_FILE),
        (machines.join("\n") + "\n").as_bytes(),
    )?;
    Ok(())
}

/// The machines `run` recorded, in the order it first ran on them (none when the run
/// predates the record).
pub fn recorded(run: &Path) -> Result<Vec<String>, ReportError> {
    let path = run.join(MACHINE_FILE);
    match std::fs::read_to_string(&path) {
        Ok(text) => Ok(text
            .lines()
            .map(str::trim)
            .filter(|l| !l.is_empty())
            .map(str::to_string)
            .collect()),
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => Ok(Vec::new()),
        Err(e) => Err(ReportError::Unreadable {
            path,
            message: e.to_string(),
        }),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_card_names_the_model_and_the_count() {
        let m = Machine {
            cpu_model: Some("AMD EPYC".into()),
            logical_cpus: Some(2),
        };
        assert_eq!(m.to_string(), "AMD EPYC, 2 logical CPUs");
        let unknown = Machine {
            cpu_model: None,
            logical_cpus: None,
        };
        assert_eq!(unknown.to_string(), "unknown CPU, unknown number of CPUs");
    }

    #[cfg(target_os = "linux")]
    #[test]
    fn this_machine_is_read_from_proc_cpuinfo() {
        // Independent of procfs: count the "processor" lines and take the first model name.
        let text = std::fs::read_to_string("/proc/cpuinfo").unwrap();
        let processors = text
            .lines()
            .filter(|l| l.split(':').next().map(str::trim) == Some("processor"))
            .count();
        let model = text
            .lines()
            .find(|l| l.split(':').next().map(str::trim) == Some("model name"))
            .and_then(|l| l.split_once(':'))
            .map(|(_, v)| v.trim().to_string());
        let m = Machine::this();
        assert_eq!(m.logical_cpus, Some(processors));
        assert_eq!(m.cpu_model, model);
    }

    #[test]
    fn a_run_records_each_machine_once() {
        let dir = tempfile::tempdir().unwrap();
        assert!(recorded(dir.path()).unwrap().is_empty());
        record(dir.path()).unwrap();
        record(dir.path()).unwrap();
        assert_eq!(
            recorded(dir.path()).unwrap(),
            vec![Machine::this().to_string()]
        );
        std::fs::write(
            dir.path().join(MACHINE_FILE),
            "Other CPU, 64 logical CPUs\n",
        )
        .unwrap();
        record(dir.path()).unwrap();
        assert_eq!(
            recorded(dir.path()).unwrap(),
            vec![
                "Other CPU, 64 logical CPUs".to_string(),
                Machine::this().to_string()
            ]
        );
    }
}
