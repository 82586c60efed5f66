//! Atomic files: every file of a run directory (and of a sweep's output) is written to a
//! temporary file in the destination's folder and renamed over the destination, so that
//! a reader, or a run killed at any instant, sees the old file or the new one, never half
//! of one. [`write_atomic`] also syncs, for files nothing else can rebuild.

use std::fs::File;
use std::io::Write;
use std::path::Path;

use super::RunDirError;

/// A run-directory result.
type Result<T> = std::result::Result<T, RunDirError>;

/// Writes `contents` to `path` atomically: temporary file in the same folder, fsync,
/// rename, fsync of the folder. Durable against power loss.
pub fn write_atomic(path: &Path, contents: &[u8]) -> Result<()> {
    write_replace(path, contents, true)
}

/// Writes `contents` to `path` atomically (temporary file, rename) without `fsync`:
/// a killed process still leaves the old or the new file, never half of one, but a
/// power cut may lose the update. For files rebuilt from a durable one (the metrics
/// files, rebuilt from the checkpoint), where an fsync each would double the cost of
/// a checkpoint.
pub fn write_replace_fast(path: &Path, contents: &[u8]) -> Result<()> {
    write_replace(path, contents, false)
}

/// Removes the temporary files (`.NAME.PID.tmp`) that writers killed between create
/// and rename left in `dir`; returns how many. Called when a run directory is
/// taken over (resume, `--force`), so that no one else is writing into it.
pub fn remove_stale_temporaries(dir: &Path) -> Result<usize> {
    let list = |source| RunDirError::List {
        path: dir.to_path_buf(),
        source,
    };
    let entries = std::fs::read_dir(dir).map_err(list)?;
    let mut removed = 0;
    for entry in entries {
        let entry = entry.map_err(list)?;
        let name = entry.file_name();
        let name = name.to_string_lossy();
        let pid = name
            .strip_prefix('.')
            .and_then(|n| n.strip_suffix(".tmp"))
            .and_then(|n| n.rsplit_once('.'))
            .map(|(_, pid)| pid);
        if pid.is_some_and(|p| !p.is_empty() && p.bytes().all(|b| b.is_ascii_digit())) {
            let path = entry.path();
            std::fs::remove_file(&path).map_err(|source| RunDirError::Remove {
                path: path.clone(),
                source,
            })?;
            removed += 1;
        }
    }
    Ok(removed)
}

fn write_replace(path: &Path, contents: &[u8], durable: bool) -> Result<()> {
    let dir = path
        .parent()
        .filter(|d| !d.as_os_str().is_empty())
        .unwrap_or(Path::new("."));
    let name = path
        .file_name()
        .ok_or_else(|| RunDirError::NotAFile {
            path: path.to_path_buf(),
        })?
        .to_string_lossy();
    let tmp = dir.join(format!(".{name}.{}.tmp", std::process::id()));
    let result = (|| -> std::io::Result<()> {
        let mut f = File::create(&tmp)?;
        f.write_all(contents)?;
        if durable {
            f.sync_all()?;
        }
        drop(f);
        std::fs::rename(&tmp, path)?;
        // The rename itself is durable only once the folder is synced; not every
        // platform can open a folder, and the data is already safe, so skip on error.
        if durable {
            if let Ok(d) = File::open(dir) {
                let _ = d.sync_all();
            }
        }
        Ok(())
    })();
    if result.is_err() {
        let _ = std::fs::remove_file(&tmp);
    }
    result.map_err(|source| RunDirError::Write {
        path: path.to_path_buf(),
        source,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn atomic_write_replaces_and_leaves_no_temporary() {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("f.bin");
        write_atomic(&p, b"one").unwrap();
        write_atomic(&p, b"two").unwrap();
        assert_eq!(std::fs::read(&p).unwrap(), b"two");
        assert_eq!(std::fs::read_dir(dir.path()).unwrap().count(), 1);
        let e = write_atomic(&dir.path().join("missing/f.bin"), b"x").unwrap_err();
        assert!(e.to_string().contains("cannot write"));
    }
}
