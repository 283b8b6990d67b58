//! What the end-to-end tests share: running the binary, the shared data, files in temporary folders.

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

pub fn bin() -> Command {
    Command::new(env!("CARGO_BIN_EXE_placelearn"))
}

pub fn shared(rel: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../../../shared").join(rel)
}

pub fn run(args: &[&str]) -> Output {
    bin().args(args).output().unwrap_or_else(|e| panic!("running placelearn: {e}"))
}

pub fn stderr(o: &Output) -> String {
    String::from_utf8_lossy(&o.stderr).into_owned()
}

pub fn ok(args: &[&str]) -> Output {
    let o = run(args);
    assert!(o.status.success(), "placelearn {args:?} failed: {}", stderr(&o));
    o
}

/// A command that must fail with a one-line message containing every word of `words`.
pub fn fails(args: &[&str], words: &[&str]) {
    let o = run(args);
    let err = stderr(&o);
    assert!(!o.status.success(), "placelearn {args:?} succeeded");
    assert!(!err.contains("panicked"), "placelearn {args:?} panicked: {err}");
    assert!(err.starts_with("error: ") && err.trim_end().lines().count() == 1, "{args:?}: {err}");
    for w in words {
        assert!(err.contains(w), "placelearn {args:?}: message lacks '{w}': {err}");
    }
}

pub fn files_in(dir: &Path) -> Vec<String> {
    let rd = std::fs::read_dir(dir).unwrap_or_else(|e| panic!("{}: {e}", dir.display()));
    let mut v: Vec<String> = rd
        .map(|e| e.map(|e| e.file_name().to_string_lossy().into_owned()))
        .collect::<Result<_, _>>()
        .unwrap_or_else(|e| panic!("{}: {e}", dir.display()));
    v.sort();
    v
}

pub fn read(p: &Path) -> Vec<u8> {
    std::fs::read(p).unwrap_or_else(|e| panic!("{}: {e}", p.display()))
}

pub fn write(p: &Path, bytes: impl AsRef<[u8]>) {
    std::fs::write(p, bytes).unwrap_or_else(|e| panic!("{}: {e}", p.display()));
}

pub fn json(bytes: &[u8]) -> serde_json::Value {
    serde_json::from_slice(bytes).unwrap_or_else(|e| panic!("{e}: {}", String::from_utf8_lossy(bytes)))
}

pub fn grid_file(p: &Path) -> (evgrid::EvidenceGrid, sensorlog::Provenance) {
    evgrid::io::from_bytes(&read(p)).unwrap_or_else(|e| panic!("{}: {e}", p.display()))
}

/// A PNG's size, decoded (not just its magic bytes).
pub fn png_size(p: &Path) -> (u32, u32) {
    let img = image::load_from_memory(&read(p)).unwrap_or_else(|e| panic!("{}: {e}", p.display()));
    (img.width(), img.height())
}

/// Simulated grids of the office world in `dir/sim`: `cases` per place.
pub fn office_grids(dir: &Path, cases: &str) -> PathBuf {
    let out = dir.join("sim");
    ok(&["simulate", "--world", "office", "--cases", cases, "--out", &out.to_string_lossy()]);
    out
}
