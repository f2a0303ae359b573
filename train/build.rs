//! - With the `training` feature, the binaries find libtorch at run time through an rpath
//!   to the folder torch-sys linked against (the venv's PyTorch), not through
//!   LD_LIBRARY_PATH.
//! - The git commit the binary is built from, as `VERGEN_GIT_SHA` (vergen reruns this
//!   script when HEAD moves), for `train::revision`.

fn main() -> Result<(), Box<dyn std::error::Error>> {
    println!("cargo:rerun-if-env-changed=DEP_TCH_LIBTORCH_LIB");
    if let Ok(dir) = std::env::var("DEP_TCH_LIBTORCH_LIB") {
        println!("cargo:rustc-link-arg=-Wl,-rpath,{dir}");
    }
    // Outside a git checkout (a source tarball) vergen warns and emits a placeholder.
    let git = vergen_gitcl::GitclBuilder::default().sha(false).build()?;
    vergen_gitcl::Emitter::default()
        .add_instructions(&git)?
        .emit()?;
    Ok(())
}
