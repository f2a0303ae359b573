//! Files written whole or not at all: a reader (or a run that was cut off) sees the old
//! file or the new one, never a part. Every front end's outputs go through here: the
//! car's traces, the reports, checkpoints' companions, the Python package's blobs.

use std::io::Write as _;
use std::path::Path;

/// Writes `contents` to `path` atomically (a temporary file in the same folder, synced,
/// then renamed over `path`). The error names the path.
pub fn write_atomic(path: &Path, contents: &[u8]) -> std::io::Result<()> {
    let named =
        |e: std::io::Error| std::io::Error::new(e.kind(), format!("{}: {e}", path.display()));
    let dir = match path.parent() {
        Some(parent) if !parent.as_os_str().is_empty() => parent,
        _ => Path::new("."),
    };
    // A temporary file is private (0600) by default; what we write is meant to be read,
    // so it gets the mode of any new file: 0666 less the user's umask.
    let mut builder = tempfile::Builder::new();
    #[cfg(unix)]
    {
        use std::os::unix::fs::PermissionsExt as _;
        builder.permissions(std::fs::Permissions::from_mode(0o666));
    }
    let mut file = builder.tempfile_in(dir).map_err(named)?;
    file.write_all(contents).map_err(named)?;
    file.as_file().sync_all().map_err(named)?;
    file.persist(path).map_err(|e| named(e.error))?;
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_file_is_replaced_whole_and_readable() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("out.txt");
        write_atomic(&path, b"first").unwrap();
        write_atomic(&path, b"second").unwrap();
        assert_eq!(std::fs::read(&path).unwrap(), b"second");
        let leftovers = std::fs::read_dir(dir.path()).unwrap().count();
        assert_eq!(leftovers, 1, "no temporary file stays behind");
        #[cfg(unix)]
        {
            use std::os::unix::fs::PermissionsExt as _;
            let mode = std::fs::metadata(&path).unwrap().permissions().mode();
            assert_ne!(
                mode & 0o044,
                0,
                "readable by others than the owner: {mode:o}"
            );
        }
    }

    #[test]
    fn a_missing_folder_is_an_error_naming_the_path() {
        let e = write_atomic(Path::new("/nonexistent-dir/x/out.txt"), b"x").unwrap_err();
        assert!(e.to_string().contains("/nonexistent-dir/x/out.txt"), "{e}");
    }
}
