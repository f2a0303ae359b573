//! Which source a measurement came from: the git revision of the checkout a command runs
//! in, recorded by learning runs (in the blobs they export) and by evaluations (in their
//! `summary.json`), so results measured across code changes can be told apart.

/// `git rev-parse --short=12 HEAD` of the working directory, or `unknown` outside a git
/// checkout (uncommitted changes are not marked).
pub fn source_revision() -> String {
    std::process::Command::new("git")
        .args(["rev-parse", "--short=12", "HEAD"])
        .output()
        .ok()
        .filter(|o| o.status.success())
        .map(|o| String::from_utf8_lossy(&o.stdout).trim().to_string())
        .unwrap_or_else(|| "unknown".to_string())
}
