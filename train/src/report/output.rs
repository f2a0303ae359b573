//! Result folders that a reader always sees whole: the old set of files or the new one,
//! never a mix, and never a stray temporary file.
//!
//! [`OutputDir::prepare`] checks a folder before any work is done (a file in the way or an
//! unwritable place is an error naming the path, not a surprise after an hour of
//! simulation). [`OutputDir::write_set`] writes every file of a set into a staging folder
//! next to the output folder and then swaps the two in one `renameat2(RENAME_EXCHANGE)`
//! (Linux); other files a user keeps in the folder are moved across, and the old set goes.
//! Where the exchange is not supported, each file is renamed into place on its own
//! (atomic per file, as before). Files and folders get the user's umask.
//!
//! A staging folder is named `.<name>.staging-<pid>`; one left by a process that no
//! longer runs (killed mid-write) is removed by the next `prepare`.

use std::fs::File;
use std::io::Write as _;
use std::path::{Path, PathBuf};

use crate::report::ReportError;

/// A folder results are written into.
#[derive(Debug, Clone)]
pub struct OutputDir {
    dir: PathBuf,
}

fn io_error(path: &Path) -> impl Fn(std::io::Error) -> ReportError + '_ {
    move |source| ReportError::Io {
        path: path.to_path_buf(),
        source,
    }
}

impl OutputDir {
    /// Creates `dir` (and its parents) if needed and checks that files can be written in
    /// it and next to it, before anything is computed.
    pub fn prepare(dir: &Path) -> Result<OutputDir, ReportError> {
        if dir.exists() && !dir.is_dir() {
            return Err(ReportError::Io {
                path: dir.to_path_buf(),
                source: std::io::Error::other("exists and is not a folder"),
            });
        }
        std::fs::create_dir_all(dir).map_err(io_error(dir))?;
        let out = OutputDir {
            dir: dir.to_path_buf(),
        };
        out.remove_dead_staging();
        // Both places the set touches must take a new file: the staging folder's parent
        // and the folder itself (other files are moved across).
        for place in [out.parent(), dir.to_path_buf()] {
            let probe = tempfile::Builder::new()
                .prefix(".write-probe-")
                .tempfile_in(&place)
                .map_err(io_error(&place))?;
            drop(probe);
        }
        Ok(out)
    }

    /// The output folder the set goes to.
    pub fn path(&self) -> &Path {
        &self.dir
    }

    /// The path of file `name` of the set.
    pub fn file(&self, name: &str) -> PathBuf {
        self.dir.join(name)
    }

    fn parent(&self) -> PathBuf {
        match self.dir.parent() {
            Some(p) if !p.as_os_str().is_empty() => p.to_path_buf(),
            _ => PathBuf::from("."),
        }
    }

    fn staging_prefix(&self) -> String {
        let name = self
            .dir
            .file_name()
            .map_or_else(|| "out".into(), |n| n.to_string_lossy().into_owned());
        format!(".{name}.staging-")
    }

    /// Removes staging folders of processes that are gone.
    fn remove_dead_staging(&self) {
        let prefix = self.staging_prefix();
        let Ok(entries) = std::fs::read_dir(self.parent()) else {
            return;
        };
        for entry in entries.flatten() {
            let name = entry.file_name();
            let Some(pid) = name
                .to_str()
                .and_then(|n| n.strip_prefix(&prefix))
                .and_then(|pid| pid.parse::<u32>().ok())
            else {
                continue;
            };
            if pid != std::process::id() && !process_alive(pid) {
                tracing::info!(path = %entry.path().display(), "removing a dead run's staging folder");
                let _ = std::fs::remove_dir_all(entry.path());
            }
        }
    }

    /// Replaces the folder's set of files with `files` (name, contents) as one change.
    pub fn write_set(&self, files: &[(&str, &[u8])]) -> Result<(), ReportError> {
        self.write_set_retiring(files, &[])
    }

    /// [`OutputDir::write_set`], and the files named in `retired` (of an earlier run's
    /// set, not of this one: an optional output not asked for this time) go with the old
    /// set instead of staying beside the new one.
    pub fn write_set_retiring(
        &self,
        files: &[(&str, &[u8])],
        retired: &[&str],
    ) -> Result<(), ReportError> {
        let staging =
            self.parent()
                .join(format!("{}{}", self.staging_prefix(), std::process::id()));
        if staging.exists() {
            std::fs::remove_dir_all(&staging).map_err(io_error(&staging))?;
        }
        std::fs::create_dir(&staging).map_err(io_error(&staging))?;
        let staged = (|| {
            for (name, contents) in files {
                let path = staging.join(name);
                let mut file = File::create(&path).map_err(io_error(&path))?;
                file.write_all(contents).map_err(io_error(&path))?;
                file.sync_all().map_err(io_error(&path))?;
            }
            sync_dir(&staging)
        })();
        if let Err(e) = staged {
            let _ = std::fs::remove_dir_all(&staging);
            return Err(e);
        }
        let result = if exchange(&staging, &self.dir).is_ok() {
            // `staging` now holds the previous contents: keep what is not part of the set.
            self.move_back_others(&staging, files, retired)
        } else {
            self.rename_each(&staging, files, retired)
        };
        let _ = std::fs::remove_dir_all(&staging);
        result?;
        sync_dir(&self.parent())
    }

    fn move_back_others(
        &self,
        old: &Path,
        files: &[(&str, &[u8])],
        retired: &[&str],
    ) -> Result<(), ReportError> {
        let entries = std::fs::read_dir(old).map_err(io_error(old))?;
        for entry in entries.flatten() {
            let name = entry.file_name();
            let named = |n: &str| name.to_str() == Some(n);
            let in_set = files.iter().any(|(n, _)| named(n)) || retired.iter().any(|n| named(n));
            if !in_set {
                let to = self.dir.join(&name);
                std::fs::rename(entry.path(), &to).map_err(io_error(&to))?;
            }
        }
        Ok(())
    }

    fn rename_each(
        &self,
        staging: &Path,
        files: &[(&str, &[u8])],
        retired: &[&str],
    ) -> Result<(), ReportError> {
        for (name, _) in files {
            let to = self.dir.join(name);
            std::fs::rename(staging.join(name), &to).map_err(io_error(&to))?;
        }
        for name in retired {
            let path = self.dir.join(name);
            match std::fs::remove_file(&path) {
                Err(e) if e.kind() != std::io::ErrorKind::NotFound => {
                    return Err(io_error(&path)(e))
                }
                _ => {}
            }
        }
        sync_dir(&self.dir)
    }
}

/// Swaps two folders in one step.
#[cfg(target_os = "linux")]
fn exchange(a: &Path, b: &Path) -> std::io::Result<()> {
    use rustix::fs::{renameat_with, RenameFlags, CWD};
    Ok(renameat_with(CWD, a, CWD, b, RenameFlags::EXCHANGE)?)
}

#[cfg(not(target_os = "linux"))]
fn exchange(_a: &Path, _b: &Path) -> std::io::Result<()> {
    Err(std::io::Error::other("no atomic folder exchange here"))
}

fn sync_dir(dir: &Path) -> Result<(), ReportError> {
    File::open(dir)
        .and_then(|d| d.sync_all())
        .map_err(io_error(dir))
}

/// True while process `pid` exists (signal 0 reaches it or is refused for permission).
fn process_alive(pid: u32) -> bool {
    use rustix::process::{test_kill_process, Pid};
    let Some(pid) = i32::try_from(pid).ok().and_then(Pid::from_raw) else {
        return false;
    };
    test_kill_process(pid) != Err(rustix::io::Errno::SRCH)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn names(dir: &Path) -> Vec<String> {
        let mut v: Vec<String> = std::fs::read_dir(dir)
            .unwrap()
            .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
            .collect();
        v.sort();
        v
    }

    #[test]
    fn a_new_set_replaces_the_old_one_and_keeps_other_files() {
        let root = tempfile::tempdir().unwrap();
        let dir = root.path().join("out");
        let out = OutputDir::prepare(&dir).unwrap();
        out.write_set(&[("a.csv", b"old a"), ("b.csv", b"old b")])
            .unwrap();
        std::fs::write(dir.join("notes.txt"), "mine").unwrap();
        out.write_set(&[("a.csv", b"new a")]).unwrap();
        assert_eq!(names(&dir), ["a.csv", "b.csv", "notes.txt"]);
        assert_eq!(std::fs::read(dir.join("a.csv")).unwrap(), b"new a");
        // b.csv was not part of the new set: the folder keeps it like any other file.
        assert_eq!(std::fs::read(dir.join("notes.txt")).unwrap(), b"mine");
        // Nothing is left next to the folder.
        assert_eq!(names(root.path()), ["out"]);
    }

    #[test]
    fn a_retired_file_goes_with_the_old_set() {
        let root = tempfile::tempdir().unwrap();
        let dir = root.path().join("out");
        let out = OutputDir::prepare(&dir).unwrap();
        out.write_set(&[("a.csv", b"old a"), ("extra.csv", b"old extra")])
            .unwrap();
        std::fs::write(dir.join("notes.txt"), "mine").unwrap();
        out.write_set_retiring(&[("a.csv", b"new a")], &["extra.csv", "never.csv"])
            .unwrap();
        assert_eq!(names(&dir), ["a.csv", "notes.txt"]);
        assert_eq!(names(root.path()), ["out"]);
    }

    #[cfg(unix)]
    #[test]
    fn files_follow_the_umask() {
        use std::os::unix::fs::PermissionsExt as _;
        let root = tempfile::tempdir().unwrap();
        let out = OutputDir::prepare(&root.path().join("out")).unwrap();
        out.write_set(&[("a.csv", b"x")]).unwrap();
        let mode = std::fs::metadata(out.file("a.csv"))
            .unwrap()
            .permissions()
            .mode();
        // Readable by others under the usual umask 022 (a temporary file would be 0600).
        assert_eq!(mode & 0o777, 0o666 & !current_umask());
    }

    #[cfg(unix)]
    fn current_umask() -> u32 {
        // Read from /proc (setting it to read it would race with other tests).
        std::fs::read_to_string("/proc/self/status")
            .unwrap()
            .lines()
            .find_map(|l| l.strip_prefix("Umask:"))
            .map(|v| u32::from_str_radix(v.trim(), 8).unwrap())
            .unwrap()
    }

    #[test]
    fn a_file_in_the_way_or_an_unwritable_place_is_refused_up_front() {
        let root = tempfile::tempdir().unwrap();
        let file = root.path().join("taken");
        std::fs::write(&file, "x").unwrap();
        let err = OutputDir::prepare(&file).unwrap_err().to_string();
        assert!(
            err.contains("taken") && err.contains("not a folder"),
            "{err}"
        );
        let err = OutputDir::prepare(&file.join("below"))
            .unwrap_err()
            .to_string();
        assert!(err.contains("taken"), "{err}");
    }

    #[test]
    fn a_dead_runs_staging_folder_is_removed() {
        let root = tempfile::tempdir().unwrap();
        // No process has pid u32::MAX - 1 (Linux pids stay below 2^22).
        let stale = root.path().join(format!(".out.staging-{}", u32::MAX - 1));
        std::fs::create_dir(&stale).unwrap();
        std::fs::write(stale.join("half.csv"), "x").unwrap();
        let mine = root.path().join(".other.staging-1");
        std::fs::create_dir(&mine).unwrap();
        OutputDir::prepare(&root.path().join("out")).unwrap();
        assert!(!stale.exists());
        assert!(
            mine.exists(),
            "another folder's staging is not ours to remove"
        );
    }
}
