//! - With the `training` feature, the binaries find libtorch at run time through an rpath
//!   to the folder torch-sys linked against (the venv's PyTorch), not through
//!   LD_LIBRARY_PATH.
//! - The git commit the binary is built from, as `VERGEN_GIT_SHA`, for
//!   `train::revision`. vergen reruns this script when HEAD or the branch's loose ref
//!   changes; once git packs its refs the branch has no loose ref, and the next commit
//!   writes a new one nobody watched, so the script also watches the refs folder and
//!   `packed-refs` of the repository's common git folder (worktrees included).

fn main() -> Result<(), Box<dyn std::error::Error>> {
    println!("cargo:rerun-if-env-changed=DEP_TCH_LIBTORCH_LIB");
    if let Ok(dir) = std::env::var("DEP_TCH_LIBTORCH_LIB") {
        println!("cargo:rustc-link-arg=-Wl,-rpath,{dir}");
    }
    watch_git_refs();
    // Outside a git checkout (a source tarball) vergen warns and emits a placeholder.
    let git = vergen_gitcl::GitclBuilder::default().sha(false).build()?;
    vergen_gitcl::Emitter::default()
        .add_instructions(&git)?
        .emit()?;
    Ok(())
}

/// `rerun-if-changed` for the refs folder and `packed-refs` of the common git folder;
/// nothing outside a git checkout. Only paths that exist: cargo reruns a script on every
/// build while a watched path is missing.
fn watch_git_refs() {
    let Ok(out) = std::process::Command::new("git")
        .args(["rev-parse", "--path-format=absolute", "--git-common-dir"])
        .output()
    else {
        return;
    };
    if !out.status.success() {
        return;
    }
    let common = std::path::PathBuf::from(String::from_utf8_lossy(&out.stdout).trim());
    for path in [
        common.join("refs").join("heads"),
        common.join("packed-refs"),
    ] {
        if path.exists() {
            println!("cargo:rerun-if-changed={}", path.display());
        }
    }
}
