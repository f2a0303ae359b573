//! Locating the SUMO binaries (`sumo`, `sumo-gui`, `netconvert`) and preparing their
//! environment.
//!
//! Lookup order for each tool, first hit wins:
//! 1. the environment variable (`SUMO_BINARY`, `SUMO_GUI_BINARY`, `NETCONVERT_BINARY`); when it is set
//!    but does not name an executable file that is an error, never a silent fallback;
//! 2. the project venv made by `bash scripts/setup-sumo.sh`, `<repo>/.venv`, where the repo
//!    root is searched from this crate's source location (fixed at compile time), the
//!    running executable's ancestors and the current directory's ancestors;
//! 3. `PATH`.
//!
//! In the venv the real ELF binary inside the `sumo` Python package
//! (`.venv/lib/python3.*/site-packages/sumo/bin/`) is preferred over the `.venv/bin/sumo`
//! entry point: that entry point is a Python wrapper that runs the binary as a child, so
//! killing the wrapper would orphan the simulator.
//!
//! `SUMO_HOME`: the pip binaries run without it (checked: `--version`, networks, routes,
//! `--collision.*` options), but SUMO uses it to find its XML schemas and data files, so
//! [`command`] sets it to the package directory when the caller has not set it.

use std::ffi::{OsStr, OsString};
use std::path::{Path, PathBuf};
use std::process::Command;

/// The command that installs SUMO for this project (run in the repository root).
pub const SETUP_COMMAND: &str = "bash scripts/setup-sumo.sh";

/// The SUMO version the project is pinned to (the set-up script installs exactly this).
pub const SUMO_VERSION: &str = "1.28.0";

/// A SUMO tool the project runs.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Tool {
    /// The simulator, `sumo`.
    Sumo,
    /// The simulator with its window, `sumo-gui` (the same wheel ships it).
    SumoGui,
    /// The network generator, `netconvert`.
    Netconvert,
}

impl Tool {
    /// File name of the binary.
    pub fn binary_name(self) -> &'static str {
        match self {
            Tool::Sumo => "sumo",
            Tool::SumoGui => "sumo-gui",
            Tool::Netconvert => "netconvert",
        }
    }

    /// The environment variable that overrides the lookup.
    pub fn env_var(self) -> &'static str {
        match self {
            Tool::Sumo => "SUMO_BINARY",
            Tool::SumoGui => "SUMO_GUI_BINARY",
            Tool::Netconvert => "NETCONVERT_BINARY",
        }
    }
}

/// A SUMO tool could not be found.
#[derive(Debug, thiserror::Error)]
pub enum FindError {
    /// The override variable is set but does not name an executable file.
    #[error("{var} is set to {path:?}, which is not an executable file; fix or unset {var}, or run `{SETUP_COMMAND}` in the repository root and unset it")]
    BadOverride {
        /// The variable (`SUMO_BINARY`, `SUMO_GUI_BINARY` or `NETCONVERT_BINARY`).
        var: &'static str,
        /// The path it names, which is not a runnable file.
        path: PathBuf,
    },
    /// Neither the override, the project venv nor `PATH` has the tool.
    #[error("`{tool}` not found (no {var}, not in any project venv {venvs:?}, not on PATH); run `{SETUP_COMMAND}` in the repository root")]
    NotFound {
        /// Binary name.
        tool: &'static str,
        /// The override variable that was unset.
        var: &'static str,
        /// The venv directories that were searched.
        venvs: Vec<PathBuf>,
    },
}

/// Finds the `sumo` binary (see the module docs for the order).
pub fn find_sumo() -> Result<PathBuf, FindError> {
    find(Tool::Sumo)
}

/// Finds the `sumo-gui` binary (see the module docs for the order).
pub fn find_sumo_gui() -> Result<PathBuf, FindError> {
    find(Tool::SumoGui)
}

/// Finds the `netconvert` binary (see the module docs for the order).
pub fn find_netconvert() -> Result<PathBuf, FindError> {
    find(Tool::Netconvert)
}

/// Finds `tool` from this process's environment.
pub fn find(tool: Tool) -> Result<PathBuf, FindError> {
    resolve(
        tool,
        std::env::var_os(tool.env_var()),
        &candidate_repo_roots(),
        std::env::var_os("PATH"),
    )
}

/// The `SUMO_HOME` that belongs to `binary`: the directory above its `bin/` when that holds
/// SUMO's `data/` folder (true for the pip package and for source installs).
pub fn sumo_home_for(binary: &Path) -> Option<PathBuf> {
    let home = binary.parent()?.parent()?;
    home.join("data")
        .join("xsd")
        .is_dir()
        .then(|| home.to_path_buf())
}

/// A [`Command`] for `binary` with `SUMO_HOME` set from [`sumo_home_for`] unless the caller's
/// environment already has one.
pub fn command(binary: &Path) -> Command {
    let mut command = Command::new(binary);
    if std::env::var_os("SUMO_HOME").is_none() {
        if let Some(home) = sumo_home_for(binary) {
            command.env("SUMO_HOME", home);
        }
    }
    command
}

/// Repository roots to search for `.venv`, most specific first, without duplicates.
fn candidate_repo_roots() -> Vec<PathBuf> {
    let mut roots = Vec::new();
    // This crate lives in <repo>/sim-bridge.
    if let Some(root) = Path::new(env!("CARGO_MANIFEST_DIR")).parent() {
        roots.push(root.to_path_buf());
    }
    if let Ok(exe) = std::env::current_exe() {
        roots.extend(exe.ancestors().skip(1).map(Path::to_path_buf));
    }
    if let Ok(dir) = std::env::current_dir() {
        roots.extend(dir.ancestors().map(Path::to_path_buf));
    }
    let mut unique: Vec<PathBuf> = Vec::with_capacity(roots.len());
    for root in roots {
        if !unique.contains(&root) {
            unique.push(root);
        }
    }
    unique
}

/// The lookup itself, on explicit inputs so that it can be tested without touching the
/// process environment.
fn resolve(
    tool: Tool,
    override_value: Option<OsString>,
    repo_roots: &[PathBuf],
    path_var: Option<OsString>,
) -> Result<PathBuf, FindError> {
    let name = tool.binary_name();
    if let Some(value) = override_value.filter(|v| !v.is_empty()) {
        let path = PathBuf::from(value);
        return if is_executable_file(&path) {
            Ok(path)
        } else {
            Err(FindError::BadOverride {
                var: tool.env_var(),
                path,
            })
        };
    }
    let venvs: Vec<PathBuf> = repo_roots
        .iter()
        .map(|root| root.join(".venv"))
        .filter(|venv| venv.is_dir())
        .collect();
    for venv in &venvs {
        if let Some(found) = venv_binary(venv, name) {
            return Ok(found);
        }
    }
    if let Some(found) = path_var
        .as_deref()
        .and_then(|paths| search_path(paths, name))
    {
        return Ok(found);
    }
    Err(FindError::NotFound {
        tool: name,
        var: tool.env_var(),
        venvs: if venvs.is_empty() {
            repo_roots.iter().map(|root| root.join(".venv")).collect()
        } else {
            venvs
        },
    })
}

/// `name` in a venv: the package's real binary first, then the `bin/` entry point.
fn venv_binary(venv: &Path, name: &str) -> Option<PathBuf> {
    let mut lib_dirs: Vec<PathBuf> = std::fs::read_dir(venv.join("lib"))
        .into_iter()
        .flatten()
        .flatten()
        .map(|entry| entry.path())
        .filter(|path| {
            path.file_name()
                .and_then(OsStr::to_str)
                .is_some_and(|n| n.starts_with("python"))
        })
        .collect();
    // Deterministic choice if several Python versions are present.
    lib_dirs.sort();
    lib_dirs
        .into_iter()
        .map(|lib| {
            lib.join("site-packages")
                .join("sumo")
                .join("bin")
                .join(name)
        })
        .chain(std::iter::once(venv.join("bin").join(name)))
        .find(|candidate| is_executable_file(candidate))
}

fn search_path(paths: &OsStr, name: &str) -> Option<PathBuf> {
    std::env::split_paths(paths)
        .map(|dir| dir.join(name))
        .find(|candidate| is_executable_file(candidate))
}

fn is_executable_file(path: &Path) -> bool {
    use std::os::unix::fs::PermissionsExt;
    std::fs::metadata(path)
        .map(|meta| meta.is_file() && meta.permissions().mode() & 0o111 != 0)
        .unwrap_or(false)
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::os::unix::fs::PermissionsExt;

    fn make_executable(path: &Path) {
        std::fs::create_dir_all(path.parent().unwrap()).unwrap();
        std::fs::write(path, "#!/bin/sh\n").unwrap();
        std::fs::set_permissions(path, std::fs::Permissions::from_mode(0o755)).unwrap();
    }

    #[test]
    fn override_wins_over_venv_and_path() {
        let dir = tempfile::tempdir().unwrap();
        let chosen = dir.path().join("custom/sumo");
        make_executable(&chosen);
        make_executable(&dir.path().join("repo/.venv/bin/sumo"));
        let found = resolve(
            Tool::Sumo,
            Some(chosen.clone().into()),
            &[dir.path().join("repo")],
            None,
        )
        .unwrap();
        assert_eq!(found, chosen);
    }

    #[test]
    fn bad_override_is_an_error_naming_the_variable() {
        let dir = tempfile::tempdir().unwrap();
        let missing = dir.path().join("nope");
        let err = resolve(Tool::Netconvert, Some(missing.clone().into()), &[], None).unwrap_err();
        match &err {
            FindError::BadOverride { var, path } => {
                assert_eq!(*var, "NETCONVERT_BINARY");
                assert_eq!(path, &missing);
            }
            other => panic!("unexpected {other:?}"),
        }
        assert!(err.to_string().contains(SETUP_COMMAND));
    }

    #[test]
    fn venv_package_binary_is_preferred_over_the_wrapper() {
        let dir = tempfile::tempdir().unwrap();
        let venv = dir.path().join(".venv");
        let real = venv.join("lib/python3.11/site-packages/sumo/bin/sumo");
        make_executable(&real);
        make_executable(&venv.join("bin/sumo"));
        let found = resolve(Tool::Sumo, None, &[dir.path().to_path_buf()], None).unwrap();
        assert_eq!(found, real);
    }

    #[test]
    fn venv_wrapper_then_path_are_fallbacks() {
        let dir = tempfile::tempdir().unwrap();
        let wrapper = dir.path().join("repo/.venv/bin/netconvert");
        make_executable(&wrapper);
        let on_path = dir.path().join("usr/bin/netconvert");
        make_executable(&on_path);
        let path_var =
            std::env::join_paths([dir.path().join("empty"), dir.path().join("usr/bin")]).unwrap();
        let with_venv = resolve(
            Tool::Netconvert,
            None,
            &[dir.path().join("repo")],
            Some(path_var.clone()),
        )
        .unwrap();
        assert_eq!(with_venv, wrapper);
        let without_venv = resolve(
            Tool::Netconvert,
            None,
            &[dir.path().join("elsewhere")],
            Some(path_var),
        )
        .unwrap();
        assert_eq!(without_venv, on_path);
    }

    #[test]
    fn nothing_found_says_what_to_run() {
        let dir = tempfile::tempdir().unwrap();
        let err = resolve(
            Tool::Sumo,
            None,
            &[dir.path().to_path_buf()],
            Some("".into()),
        )
        .unwrap_err();
        assert!(matches!(err, FindError::NotFound { tool: "sumo", .. }));
        assert!(err.to_string().contains("bash scripts/setup-sumo.sh"));
    }

    #[test]
    fn non_executable_files_are_skipped() {
        let dir = tempfile::tempdir().unwrap();
        let plain = dir.path().join("bin/sumo");
        std::fs::create_dir_all(plain.parent().unwrap()).unwrap();
        std::fs::write(&plain, "").unwrap();
        let path_var = std::env::join_paths([dir.path().join("bin")]).unwrap();
        assert!(resolve(Tool::Sumo, None, &[], Some(path_var)).is_err());
    }

    #[test]
    fn the_project_venv_has_the_pinned_sumo() {
        // Real lookup on this machine: the set-up script must have run (it is part of CI).
        let sumo = find_sumo().unwrap();
        let out = command(&sumo).arg("--version").output().unwrap();
        let text = String::from_utf8_lossy(&out.stdout);
        assert!(text.contains(SUMO_VERSION), "{sumo:?} --version: {text}");
        assert!(sumo_home_for(&sumo).is_some() || std::env::var_os("SUMO_BINARY").is_some());
        find_netconvert().unwrap();
        // sumo-gui from the same package, next to sumo (unless overridden).
        let gui = find_sumo_gui().unwrap();
        if std::env::var_os("SUMO_BINARY").is_none()
            && std::env::var_os("SUMO_GUI_BINARY").is_none()
        {
            assert_eq!(gui.parent(), sumo.parent());
        }
    }
}
