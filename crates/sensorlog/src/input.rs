//! Reading input files within stated limits: only regular files (a FIFO would block forever, a device
//! such as `/dev/zero` never ends), and never more bytes than the format can honestly need.
//!
//! Every limit is in [`Limit`]; [`ReadLimits`] can raise (or lower) all byte limits at once, for a user
//! whose real files are larger than ours, and the pixels of an image. The readers take the limits the
//! program installed ([`ReadLimits::install`]; placelearn maps `PLACELEARN_MAX_INPUT_MB` and
//! `PLACELEARN_MAX_PIXELS` onto them), else the defaults: no library crate reads the environment.

use crate::error::{LogError, Result};
use std::io::Read;
use std::path::Path;
use std::sync::OnceLock;

/// Most pixels in one image, by default (25 Mi: a 5000 x 5000 plan, 250 m a side at 5 cm a pixel; the
/// shared plans are under 1 Mi). A world made from a plan and its ground-truth image holds about 27
/// bytes a pixel (428 MB measured for 4000 x 4000), so the default bounds it to under 750 MB.
pub const DEFAULT_MAX_PIXELS: u64 = 25 << 20;

/// The size limits every reader keeps to.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct ReadLimits {
    /// Every byte limit of [`Limit`] at once, when set (at least 1 MiB); the streamed kinds have none.
    pub max_input_bytes: Option<u64>,
    /// Most pixels in one image (checked from its header, before decoding).
    pub max_pixels: u64,
}

impl Default for ReadLimits {
    fn default() -> Self {
        Self { max_input_bytes: None, max_pixels: DEFAULT_MAX_PIXELS }
    }
}

static INSTALLED: OnceLock<ReadLimits> = OnceLock::new();

impl ReadLimits {
    /// Makes these the limits of this process (once, before anything is read); `false` when limits
    /// were installed already (they stay).
    pub fn install(self) -> bool {
        INSTALLED.set(self).is_ok()
    }

    /// The limits in force: the installed ones, else the defaults.
    pub fn current() -> Self {
        INSTALLED.get().copied().unwrap_or_default()
    }

    /// The byte limit of files of kind `limit`.
    pub fn bytes(&self, limit: Limit) -> u64 {
        if matches!(limit, Limit::SensorLog | Limit::Database) {
            return u64::MAX;
        }
        if let Some(b) = self.max_input_bytes {
            return b.max(1 << 20);
        }
        match limit {
            Limit::MapYaml => 1 << 20,
            Limit::Image | Limit::CarmenLog => 256 << 20,
            Limit::FileList | Limit::Json => 16 << 20,
            Limit::Grid => 1 << 30,
            Limit::Library => 4 << 30,
            Limit::SensorLog | Limit::Database => u64::MAX,
        }
    }
}

/// Byte limits of the files placelearn reads, by kind.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Limit {
    /// A map_server YAML file: 1 MiB.
    MapYaml,
    /// A plan or ground-truth image (PNG or PGM): 256 MiB (decoded size is limited separately).
    Image,
    /// A CARMEN log, plain or gzip (and its decompressed text): 256 MiB.
    CarmenLog,
    /// A grid file, JSON or binary: 1 GiB (a grid of the largest size, 64 Mi cells, as JSON).
    Grid,
    /// A place library: 4 GiB.
    Library,
    /// A sensor log: streamed, so no byte limit (and `PLACELEARN_MAX_INPUT_MB` does not apply).
    SensorLog,
    /// A list of file names, one a line: 16 MiB.
    FileList,
    /// A small JSON file of ours (an alignment): 16 MiB.
    Json,
    /// A library database: read a page at a time as needed, so no byte limit.
    Database,
}

impl Limit {
    /// The limit in bytes under the limits in force ([`ReadLimits::current`]).
    pub fn bytes(self) -> u64 {
        ReadLimits::current().bytes(self)
    }

    /// What the limit is for, in words.
    pub fn what(self) -> &'static str {
        match self {
            Limit::MapYaml => "a map YAML file",
            Limit::Image => "an image",
            Limit::CarmenLog => "a CARMEN log",
            Limit::Grid => "a grid file",
            Limit::Library => "a version-1 place library",
            Limit::Database => "a library database",
            Limit::SensorLog => "a sensor log",
            Limit::FileList => "a list of files",
            Limit::Json => "a JSON file",
        }
    }
}

/// Bytes as a person reads them: `512 B`, `1.5 MiB`, `8 GiB`.
pub fn human_bytes(n: u64) -> String {
    const UNITS: [&str; 4] = ["KiB", "MiB", "GiB", "TiB"];
    if n < 1024 {
        return format!("{n} B");
    }
    let mut v = n as f64 / 1024.0;
    let mut unit = 0;
    while v >= 1024.0 && unit + 1 < UNITS.len() {
        v /= 1024.0;
        unit += 1;
    }
    let text = format!("{v:.1}");
    format!("{} {}", text.strip_suffix(".0").unwrap_or(&text), UNITS[unit])
}

fn io_error(path: &Path, reason: impl Into<String>) -> LogError {
    LogError::Input { path: path.to_path_buf(), reason: reason.into() }
}

/// Checks that `path` is a regular file (following symlinks) of at most `limit` bytes, without opening it
/// (opening a FIFO blocks); returns its size.
pub fn check_regular(path: &Path, limit: Limit) -> Result<u64> {
    check_regular_within(path, limit, limit.bytes())
}

fn check_regular_within(path: &Path, limit: Limit, max: u64) -> Result<u64> {
    let meta = std::fs::metadata(path).map_err(|e| io_error(path, e.to_string()))?;
    let ft = meta.file_type();
    if !ft.is_file() {
        #[cfg(unix)]
        let kind = {
            use std::os::unix::fs::FileTypeExt;
            if ft.is_dir() {
                "a folder"
            } else if ft.is_fifo() {
                "a FIFO"
            } else if ft.is_socket() {
                "a socket"
            } else if ft.is_char_device() || ft.is_block_device() {
                "a device"
            } else {
                "not a regular file"
            }
        };
        #[cfg(not(unix))]
        let kind = if ft.is_dir() { "a folder" } else { "not a regular file" };
        return Err(io_error(path, format!("is {kind}, not a file")));
    }
    if meta.len() > max {
        return Err(io_error(
            path,
            format!(
                "is {}, over the {} limit for {} (PLACELEARN_MAX_INPUT_MB raises it)",
                human_bytes(meta.len()),
                human_bytes(max),
                limit.what()
            ),
        ));
    }
    Ok(meta.len())
}

/// Reads a whole regular file of at most `limit` bytes (see [`check_regular`]); a file that grows past the
/// limit while it is read is refused too.
pub fn read_file(path: &Path, limit: Limit) -> Result<Vec<u8>> {
    read_limited(path, limit, &ReadLimits::current())
}

/// [`read_file`] under the limits `limits` rather than the installed ones.
pub fn read_limited(path: &Path, limit: Limit, limits: &ReadLimits) -> Result<Vec<u8>> {
    let max = limits.bytes(limit);
    let len = check_regular_within(path, limit, max)?;
    let file = std::fs::File::open(path).map_err(|e| io_error(path, e.to_string()))?;
    // Fallible: a limit raised past the memory there is gives an error naming the file, not an abort.
    let mut out = Vec::new();
    out.try_reserve_exact(usize::try_from(len).unwrap_or(usize::MAX)).map_err(|_| {
        io_error(path, format!("is {}, more than this machine can hold in memory", human_bytes(len)))
    })?;
    file.take(max.saturating_add(1)).read_to_end(&mut out).map_err(|e| io_error(path, e.to_string()))?;
    if out.len() as u64 > max {
        return Err(io_error(path, format!("grew past the {} limit for {}", human_bytes(max), limit.what())));
    }
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_largest_limit_still_reads_files() {
        let dir = tempfile::tempdir().unwrap_or_else(|e| panic!("{e}"));
        let p = dir.path().join("f.json");
        std::fs::write(&p, b"{}").unwrap_or_else(|e| panic!("{e}"));
        let huge = ReadLimits { max_input_bytes: Some(u64::MAX), ..ReadLimits::default() };
        assert_eq!(huge.bytes(Limit::Json), u64::MAX);
        // `max + 1` once wrapped to 0 here, and every file read as empty.
        assert_eq!(read_limited(&p, Limit::Json, &huge).ok(), Some(b"{}".to_vec()));
    }

    #[test]
    fn sizes_read_as_people_write_them() {
        assert_eq!(human_bytes(512), "512 B");
        assert_eq!(human_bytes(1536), "1.5 KiB");
        assert_eq!(human_bytes(4 << 30), "4 GiB");
    }

    #[test]
    fn folders_and_devices_are_refused_before_they_are_opened() {
        let dir = tempfile::tempdir().unwrap_or_else(|e| panic!("{e}"));
        let e = read_file(dir.path(), Limit::Grid).err().map(|e| e.to_string()).unwrap_or_default();
        assert!(e.contains("is a folder, not a file"), "{e}");
        #[cfg(unix)]
        {
            let e = read_file(Path::new("/dev/zero"), Limit::Grid)
                .err()
                .map(|e| e.to_string())
                .unwrap_or_default();
            assert!(e.contains("is a device, not a file"), "{e}");
        }
        let f = dir.path().join("big.yaml");
        std::fs::write(&f, vec![b'#'; (1 << 20) + 1]).unwrap_or_else(|e| panic!("{e}"));
        let e = read_file(&f, Limit::MapYaml).err().map(|e| e.to_string()).unwrap_or_default();
        assert!(e.contains("over the 1 MiB limit for a map YAML file"), "{e}");
    }
}
