//! File output that never leaves a half-written file: a temporary file beside the target (tempfile),
//! written and fsynced, persisted over the target by rename, then the folder fsynced.

use anyhow::{Context, Result};
use std::fs::{self, File};
use std::io::Write;
use std::path::Path;

/// The prefix and suffix of `target`'s temporary files (`.NAME.<random>.tmp`), which a library writer
/// that finds one while holding the lock knows was left by a writer that died.
pub fn temp_affixes(target: &Path) -> (String, &'static str) {
    let name = target.file_name().map(|n| n.to_string_lossy().into_owned()).unwrap_or_default();
    (format!(".{name}."), ".tmp")
}

/// A fault to inject, for the crash tests (built only with the `fault-injection` feature): the process
/// aborts at the named point, as a crash or SIGKILL there would end it.
#[cfg(feature = "fault-injection")]
fn fault(point: &str) {
    if std::env::var_os("PLACELEARN_FAULT").is_some_and(|v| v == point) {
        std::process::abort();
    }
}

#[cfg(not(feature = "fault-injection"))]
fn fault(_point: &str) {}

/// Writes `bytes` to `path` atomically.
pub fn write_atomic(path: &Path, bytes: &[u8]) -> Result<()> {
    let dir = path.parent().filter(|d| !d.as_os_str().is_empty()).unwrap_or(Path::new("."));
    let (prefix, suffix) = temp_affixes(path);
    let ctx = || format!("writing {}", path.display());
    // Dropped on any error before persist: the temporary file is removed.
    let mut tmp =
        tempfile::Builder::new().prefix(&prefix).suffix(suffix).tempfile_in(dir).with_context(ctx)?;
    tmp.write_all(bytes).with_context(ctx)?;
    tmp.as_file().sync_all().with_context(ctx)?;
    fault("after-write");
    tmp.persist(path).map_err(|e| e.error).with_context(ctx)?;
    fault("after-rename");
    // Persist the rename; not every platform can open a folder, and the data is already in place, so a
    // folder that cannot be synced is not an error.
    if let Ok(d) = File::open(dir) {
        d.sync_all().ok();
    }
    Ok(())
}

/// Creates a folder and its parents.
pub fn create_dir(path: &Path) -> Result<()> {
    fs::create_dir_all(path).with_context(|| format!("creating folder {}", path.display()))
}

/// Checks that `path`'s folder exists, before any work is done.
pub fn check_parent(path: &Path) -> Result<()> {
    match path.parent().filter(|d| !d.as_os_str().is_empty()) {
        Some(d) if !d.is_dir() => {
            anyhow::bail!("cannot write {}: folder {} does not exist", path.display(), d.display())
        }
        _ => Ok(()),
    }
}
