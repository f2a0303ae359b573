//! Which source a measurement came from: the git commit the binary was built from,
//! recorded by learning runs (in the blobs they export) and by evaluations (in their
//! `summary.json`), so results measured across code changes can be told apart. It is
//! the build's commit, not the working directory's: a binary built before a commit
//! records the commit it was built from.

/// The first 12 hex digits of the commit `train` was built from, or `unknown` for a build
/// outside a git checkout (uncommitted changes are not marked).
pub fn source_revision() -> String {
    let sha = env!("VERGEN_GIT_SHA");
    if sha.len() >= 12 && sha.bytes().all(|b| b.is_ascii_hexdigit()) {
        sha[..12].to_string()
    } else {
        "unknown".to_string()
    }
}

#[cfg(test)]
mod tests {
    /// The build's commit is the checkout's HEAD (cargo rebuilds when HEAD moves, so a
    /// commit made between building and running this test is the one way it can differ);
    /// outside a git checkout (a cargo-mutants copy without `.git`) it is `unknown`.
    #[test]
    fn the_revision_is_the_commit_this_test_was_built_from() {
        let head = std::process::Command::new("git")
            .args(["rev-parse", "HEAD"])
            .current_dir(env!("CARGO_MANIFEST_DIR"))
            .output()
            .ok()
            .filter(|o| o.status.success())
            .map(|o| String::from_utf8_lossy(&o.stdout).trim().to_string());
        match head {
            Some(head) => assert_eq!(super::source_revision(), head.get(..12).unwrap_or("")),
            None => assert_eq!(super::source_revision(), "unknown"),
        }
    }
}
