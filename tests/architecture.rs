//! The architecture's invariants (ARCHITECTURE.md "Invariants"), checked from `cargo metadata` and the
//! sources, in the manner of rust-analyzer's tidy tests: the crates form layers and no dependency runs
//! back up; only the binary parses arguments, draws or reports with anyhow; library crates read no
//! environment variables but the ones named here; a source file over 500 lines says at its top why it is
//! one file.

use std::collections::{BTreeMap, BTreeSet};
use std::path::{Path, PathBuf};
use std::process::Command;

/// Each workspace crate and the workspace crates it may depend on (normal dependencies). The order is
/// the layering: a crate names only crates above it in this list.
const LAYERS: &[(&str, &[&str])] = &[
    ("sensorlog", &[]),
    ("sonar-sim", &["sensorlog"]),
    ("evgrid", &["sensorlog"]),
    ("placelib", &["sensorlog", "evgrid"]),
    ("plantruth", &["sensorlog", "sonar-sim", "evgrid", "placelib"]),
    ("placestore", &["sensorlog", "evgrid", "placelib"]),
    ("placestudy", &["sensorlog", "sonar-sim", "evgrid", "placelib"]),
    (
        "placelearn-cli",
        &["sensorlog", "sonar-sim", "evgrid", "placelib", "plantruth", "placestore", "placestudy"],
    ),
    ("placelearn-benches", &["sensorlog", "sonar-sim", "evgrid", "placelib", "placestore"]),
];

/// External crates only the binary may use: argument parsing, application errors, progress, charts.
const BINARY_ONLY: &[&str] = &["clap", "anyhow", "indicatif", "plotters"];

/// The environment variables library crates read, each with its one home (limits are a `ReadLimits`
/// value the binary maps the environment onto).
const LIBRARY_ENV: &[(&str, &str)] = &[
    // The crash points of the tests, compiled only with the `fault-injection` feature.
    ("crates/placestore/src/lib.rs", "PLACELEARN_FAULT"),
];

fn root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../..")
}

/// Package name -> (normal dependencies, all dependencies), from `cargo metadata`.
fn metadata() -> BTreeMap<String, (BTreeSet<String>, BTreeSet<String>)> {
    let o = Command::new(env!("CARGO"))
        .args(["metadata", "--format-version", "1", "--no-deps", "--offline"])
        .current_dir(root())
        .output()
        .unwrap_or_else(|e| panic!("cargo metadata: {e}"));
    assert!(o.status.success(), "cargo metadata: {}", String::from_utf8_lossy(&o.stderr));
    let v: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap_or_else(|e| panic!("{e}"));
    let packages = v["packages"].as_array().unwrap_or_else(|| panic!("no packages in cargo metadata"));
    packages
        .iter()
        .map(|p| {
            let deps = p["dependencies"].as_array().unwrap_or_else(|| panic!("no dependencies in {p}"));
            let names = |normal_only: bool| {
                deps.iter()
                    .filter(|d| !normal_only || d["kind"].is_null())
                    .filter_map(|d| d["name"].as_str().map(str::to_string))
                    .collect()
            };
            let name = p["name"].as_str().unwrap_or_else(|| panic!("no name in {p}")).to_string();
            (name, (names(true), names(false)))
        })
        .collect()
}

#[test]
fn crates_depend_only_on_the_layers_below_them() {
    let meta = metadata();
    let ours: BTreeSet<&str> = LAYERS.iter().map(|l| l.0).collect();
    let listed: BTreeSet<&str> = meta.keys().map(String::as_str).collect();
    assert_eq!(listed, ours, "every workspace crate has its place in LAYERS, and only those");
    for (i, (name, allowed)) in LAYERS.iter().enumerate() {
        let above: BTreeSet<&str> = LAYERS[..i].iter().map(|l| l.0).collect();
        assert!(allowed.iter().all(|a| above.contains(a)), "{name}: LAYERS names a crate below it");
        let (normal, _) = &meta[*name];
        for dep in normal.iter().filter(|d| ours.contains(d.as_str())) {
            assert!(allowed.contains(&dep.as_str()), "{name} depends on {dep}, which is not below it");
        }
    }
    // Deliberately absent: the simulator and the grids do not know each other, the place library knows
    // no simulator, and nothing but the binary knows the store, the plans and the experiments together.
    let normal = |n: &str| &meta[n].0;
    assert!(!normal("sonar-sim").contains("evgrid") && !normal("evgrid").contains("sonar-sim"));
    assert!(!normal("placelib").contains("sonar-sim"), "placelib simulates nothing");
    assert!(!normal("placestudy").contains("placestore"), "the experiments use no database");
}

#[test]
fn only_the_binary_parses_arguments_draws_and_uses_anyhow() {
    for (name, (_, all)) in metadata() {
        if name == "placelearn-cli" || name == "placelearn-benches" {
            continue;
        }
        for dep in BINARY_ONLY {
            assert!(!all.contains(*dep), "{name} depends on {dep}: that is the binary's");
        }
    }
}

/// Every `.rs` file under `dir`, sorted.
fn sources(dir: &Path) -> Vec<PathBuf> {
    let mut out = Vec::new();
    let mut stack = vec![dir.to_path_buf()];
    while let Some(d) = stack.pop() {
        for e in std::fs::read_dir(&d).unwrap_or_else(|e| panic!("{}: {e}", d.display())) {
            let p = e.unwrap_or_else(|e| panic!("{e}")).path();
            if p.is_dir() {
                stack.push(p);
            } else if p.extension().is_some_and(|x| x == "rs") {
                out.push(p);
            }
        }
    }
    out.sort();
    out
}

fn relative(p: &Path) -> String {
    let root = root().canonicalize().unwrap_or_else(|e| panic!("{e}"));
    let p = p.canonicalize().unwrap_or_else(|e| panic!("{e}"));
    p.strip_prefix(&root).unwrap_or(&p).to_string_lossy().replace('\\', "/")
}

#[test]
fn library_crates_read_only_their_named_environment_variables() {
    let mut seen = BTreeSet::new();
    for file in sources(&root().join("crates")) {
        let rel = relative(&file);
        if rel.starts_with("crates/cli/") || rel.contains("/tests/") || rel.contains("/examples/") {
            continue;
        }
        let text = std::fs::read_to_string(&file).unwrap_or_else(|e| panic!("{rel}: {e}"));
        for (line_no, line) in text.lines().enumerate() {
            for call in ["env::var(", "env::var_os("] {
                let Some(at) = line.find(call) else { continue };
                let var = line[at + call.len()..].trim_start_matches('"').split('"').next().unwrap_or("");
                let named = LIBRARY_ENV.iter().any(|&(f, v)| f == rel && v == var);
                assert!(named, "{rel}:{}: reads the environment ({var}) outside LIBRARY_ENV", line_no + 1);
                seen.insert((rel.clone(), var.to_string()));
            }
        }
    }
    let listed: BTreeSet<(String, String)> =
        LIBRARY_ENV.iter().map(|&(f, v)| (f.to_string(), v.to_string())).collect();
    assert_eq!(seen, listed, "LIBRARY_ENV lists exactly what is read");
}

/// The words a file over 500 lines says at its top (in its first 15 lines) to say why it is one file.
const WHY_ONE_FILE: &str = "One file:";

#[test]
fn long_source_files_say_why_they_are_one_file() {
    let mut long = Vec::new();
    for dir in ["crates", "tests", "benches"] {
        for file in sources(&root().join(dir)) {
            let text = std::fs::read_to_string(&file).unwrap_or_else(|e| panic!("{}: {e}", file.display()));
            let lines = text.lines().count();
            if lines > 500 && !text.lines().take(15).any(|l| l.contains(WHY_ONE_FILE)) {
                long.push(format!("{} ({lines} lines)", relative(&file)));
            }
        }
    }
    assert!(long.is_empty(), "over 500 lines without a '{WHY_ONE_FILE}' reason at the top: {long:?}");
}
