//! File output that never leaves a half-written file: a temporary file beside the target (tempfile),
//! written and fsynced, persisted over the target by rename, then the folder fsynced. The file keeps
//! the mode of the one it replaces; a new one gets the umask's.

use anyhow::{Context, Result};
use std::fs::{self, File};
use std::io::Write;
use std::path::{Path, PathBuf};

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

/// The file a write to `path` must replace: `path` itself, or, when `path` is a symlink, the file it
/// points to (so the link stays a link). Refuses to replace anything but a regular file (a device, a
/// FIFO, a folder) and a dangling link.
pub fn resolve_output(path: &Path) -> Result<PathBuf> {
    let meta = match fs::symlink_metadata(path) {
        Ok(m) => m,
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => return Ok(path.to_path_buf()),
        Err(e) => return Err(e).with_context(|| format!("writing {}", path.display())),
    };
    let real = if meta.file_type().is_symlink() {
        fs::canonicalize(path).with_context(|| {
            format!("writing {}: a symlink to nowhere that can be written", path.display())
        })?
    } else {
        path.to_path_buf()
    };
    let meta = fs::metadata(&real).with_context(|| format!("writing {}", path.display()))?;
    if !meta.is_file() {
        let kind = if meta.is_dir() { "a folder" } else { "not a regular file (a device, FIFO or socket)" };
        anyhow::bail!("refusing to replace {}: it is {kind}", path.display());
    }
    Ok(real)
}

/// A file written but not yet in place: renamed over its target by [`Staged::commit`], removed if dropped.
pub struct Staged {
    tmp: tempfile::NamedTempFile,
    target: PathBuf,
    shown: PathBuf,
}

impl Staged {
    /// Puts the file in place and syncs its folder.
    pub fn commit(self) -> Result<()> {
        let ctx = || format!("writing {}", self.shown.display());
        self.tmp.persist(&self.target).map_err(|e| e.error).with_context(ctx)?;
        fault("after-rename");
        // Persist the rename; not every platform can open a folder, and the data is already in place,
        // so a folder that cannot be synced is not an error.
        let dir = self.target.parent().filter(|d| !d.as_os_str().is_empty()).unwrap_or(Path::new("."));
        if let Ok(d) = File::open(dir) {
            d.sync_all().ok();
        }
        Ok(())
    }
}

/// Writes `bytes` to a temporary file beside `path`'s real target (see [`resolve_output`]), fsynced.
pub fn stage(path: &Path, bytes: &[u8]) -> Result<Staged> {
    let target = resolve_output(path)?;
    let dir = target.parent().filter(|d| !d.as_os_str().is_empty()).unwrap_or(Path::new("."));
    let (prefix, suffix) = temp_affixes(&target);
    let ctx = || format!("writing {}", path.display());
    // Dropped on any error before persist: the temporary file is removed. Its mode is what the file
    // it replaces has, else what a new file gets (0666 less the umask, as `open(2)` makes one), not
    // the temporary file's private 0600.
    let existing = fs::metadata(&target).ok().map(|m| m.permissions());
    let mut builder = tempfile::Builder::new();
    builder.prefix(&prefix).suffix(suffix);
    #[cfg(unix)]
    {
        use std::os::unix::fs::PermissionsExt;
        builder.permissions(fs::Permissions::from_mode(0o666));
    }
    let mut tmp = builder.tempfile_in(dir).with_context(ctx)?;
    if let Some(mode) = existing {
        tmp.as_file().set_permissions(mode).with_context(ctx)?;
    }
    tmp.write_all(bytes).with_context(ctx)?;
    tmp.as_file().sync_all().with_context(ctx)?;
    fault("after-write");
    Ok(Staged { tmp, target, shown: path.to_path_buf() })
}

/// Writes `bytes` to `path` atomically (through a symlink to its target).
pub fn write_atomic(path: &Path, bytes: &[u8]) -> Result<()> {
    stage(path, bytes)?.commit()
}

/// Writes several files, each atomically, none before all are written: a failure while writing leaves
/// every target as it was.
pub fn write_all_atomic(files: &[(&Path, &[u8])]) -> Result<()> {
    let staged = files.iter().map(|(p, b)| stage(p, b)).collect::<Result<Vec<_>>>()?;
    for s in staged {
        s.commit()?;
    }
    Ok(())
}

/// Creates a folder and its parents.
pub fn create_dir(path: &Path) -> Result<()> {
    fs::create_dir_all(path).with_context(|| format!("creating folder {}", path.display()))
}

/// Removes the file at `path` if there is one.
pub fn remove_if_present(path: &Path) -> Result<()> {
    match fs::remove_file(path) {
        Ok(()) => Ok(()),
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => Ok(()),
        Err(e) => Err(e).with_context(|| format!("removing the old {}", path.display())),
    }
}

/// Checks that the output `out` is not the input `input` (the same file, through any path or link):
/// writing it would destroy what is being read.
pub fn check_not_input(out: &Path, input: &Path) -> Result<()> {
    let same = match (fs::canonicalize(out), fs::canonicalize(input)) {
        (Ok(a), Ok(b)) => a == b,
        _ => false,
    };
    if same {
        anyhow::bail!("cannot write {}: it is the input {}", out.display(), input.display());
    }
    Ok(())
}

/// Checks that `path`'s folder exists, before any work is done.
pub fn check_parent(path: &Path) -> Result<()> {
    match path.parent().filter(|d| !d.as_os_str().is_empty()) {
        Some(d) if !d.is_dir() => {
            if d.exists() {
                anyhow::bail!("cannot write {}: {} is not a folder", path.display(), d.display())
            }
            anyhow::bail!("cannot write {}: folder {} does not exist", path.display(), d.display())
        }
        _ => resolve_output(path).map(|_| ()),
    }
}
