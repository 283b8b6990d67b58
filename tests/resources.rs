// One file: every case runs under the same memory limit and time box, with the same helpers to make
// special and huge inputs.
//! Inputs that are valid, special or merely large rather than broken, each given to the commands that
//! read it, under a memory limit and a time box: every run ends in success or in one clear error line,
//! with an exit code and never an abort, a hang or memory beyond the limit, and special files as outputs
//! are left as they were. Large inputs are made at test time (sparse files, small files that claim to
//! be big); nothing large is committed.
#![cfg(unix)]

use evgrid::{EvidenceGrid, GridGeometry};
use std::os::unix::fs::FileTypeExt;
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

/// The address-space limit every run gets (`ulimit -v`): the memory bound the commands must keep to on
/// these inputs.
const MEMORY_LIMIT_KIB: u64 = 2 << 20;
/// The time every run gets before it counts as a hang.
const TIME_BOX: Duration = Duration::from_secs(60);

struct Outcome {
    code: Option<i32>,
    stderr: String,
}

/// Runs placelearn with `args` under the memory limit, killing it at the time box.
fn run(args: &[&str]) -> Outcome {
    run_within(args, MEMORY_LIMIT_KIB)
}

/// [`run`] under a memory limit of `limit_kib`.
fn run_within(args: &[&str], limit_kib: u64) -> Outcome {
    let mut child = Command::new("sh")
        .arg("-c")
        .arg(format!("ulimit -v {limit_kib} && exec \"$0\" \"$@\""))
        .arg(env!("CARGO_BIN_EXE_placelearn"))
        .args(args)
        .stdin(Stdio::null())
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap_or_else(|e| panic!("running placelearn: {e}"));
    let t0 = Instant::now();
    loop {
        match child.try_wait() {
            Ok(Some(_)) => break,
            Ok(None) if t0.elapsed() > TIME_BOX => {
                child.kill().ok();
                child.wait().ok();
                panic!("placelearn {args:?} did not finish within {TIME_BOX:?}");
            }
            Ok(None) => std::thread::sleep(Duration::from_millis(20)),
            Err(e) => panic!("waiting for placelearn: {e}"),
        }
    }
    let out = child.wait_with_output().unwrap_or_else(|e| panic!("{e}"));
    Outcome { code: out.status.code(), stderr: String::from_utf8_lossy(&out.stderr).into_owned() }
}

/// A run that must fail with exit code 1 and one line saying each of `words`.
fn refused(args: &[&str], words: &[&str]) {
    let o = run(args);
    assert_eq!(
        o.code,
        Some(1),
        "placelearn {args:?}: exit {:?}, want 1 (None: killed by a signal, an abort or the time box): {}",
        o.code,
        o.stderr
    );
    assert!(
        o.stderr.starts_with("error: ") && o.stderr.trim_end().lines().count() == 1,
        "{args:?}: {}",
        o.stderr
    );
    for w in words {
        assert!(o.stderr.contains(w), "placelearn {args:?}: message lacks '{w}': {}", o.stderr);
    }
}

/// A run that must succeed.
fn works(args: &[&str]) -> String {
    let o = run(args);
    assert_eq!(o.code, Some(0), "placelearn {args:?}: {}", o.stderr);
    o.stderr
}

fn s(p: &Path) -> String {
    p.to_string_lossy().into_owned()
}

fn mkfifo(p: &Path) {
    let st = Command::new("mkfifo").arg(p).status().unwrap_or_else(|e| panic!("mkfifo: {e}"));
    assert!(st.success(), "mkfifo {}", p.display());
}

fn grid(rows: usize, cols: usize) -> EvidenceGrid {
    let p: Vec<f64> = (0..rows * cols).map(|i| if i % 3 == 0 { 0.9 } else { 0.2 }).collect();
    EvidenceGrid::from_probabilities(GridGeometry { rows, cols, cell_size_m: 0.1, origin_m: [0.0, 0.0] }, &p)
        .unwrap_or_else(|e| panic!("{e}"))
}

fn write_grid(dir: &Path, name: &str, g: &EvidenceGrid) -> String {
    let p = dir.join(name);
    std::fs::write(&p, evgrid::io::to_binary(g)).unwrap_or_else(|e| panic!("{e}"));
    s(&p)
}

/// A sparse file of `len` bytes (no disk, no memory).
fn sparse(p: &Path, len: u64) -> String {
    let f = std::fs::File::create(p).unwrap_or_else(|e| panic!("{e}"));
    f.set_len(len).unwrap_or_else(|e| panic!("{e}"));
    s(p)
}

/// A PNG that claims `w x h` pixels: a valid header, then nothing worth decoding.
fn claimed_png(p: &Path, w: u32, h: u32) {
    let chunk = |kind: &[u8], data: &[u8]| {
        let mut c = (data.len() as u32).to_be_bytes().to_vec();
        c.extend_from_slice(kind);
        c.extend_from_slice(data);
        let mut crc = flate2::Crc::new();
        crc.update(kind);
        crc.update(data);
        c.extend_from_slice(&crc.sum().to_be_bytes());
        c
    };
    let mut ihdr = w.to_be_bytes().to_vec();
    ihdr.extend_from_slice(&h.to_be_bytes());
    ihdr.extend_from_slice(&[8, 0, 0, 0, 0]); // 8-bit grey
    let mut png = b"\x89PNG\r\n\x1a\n".to_vec();
    png.extend(chunk(b"IHDR", &ihdr));
    png.extend(chunk(b"IDAT", &[0x78, 0x9c, 0x03, 0x00, 0x00, 0x00, 0x00, 0x01]));
    png.extend(chunk(b"IEND", &[]));
    std::fs::write(p, png).unwrap_or_else(|e| panic!("{e}"));
}

fn yaml(dir: &Path, name: &str, image: &str) -> String {
    let p = dir.join(name);
    let text = format!(
        "image: {image}\nresolution: 0.05\norigin: [0.0, 0.0, 0.0]\nnegate: 0\noccupied_thresh: 0.65\nfree_thresh: 0.196\n"
    );
    std::fs::write(&p, text).unwrap_or_else(|e| panic!("{e}"));
    s(&p)
}

#[test]
fn special_and_huge_inputs_end_in_one_clear_line() {
    let tmp = tempfile::tempdir().unwrap_or_else(|e| panic!("{e}"));
    let d = tmp.path();
    let out = s(&d.join("out.grid.json"));
    let png = s(&d.join("x.png"));
    let mcap = s(&d.join("x.mcap"));

    // 1. Devices and FIFOs as inputs: refused by what they are, before they are opened.
    let fifo = d.join("fifo");
    mkfifo(&fifo);
    let fifo_s = s(&fifo);
    refused(
        &["worlds", "--world", &yaml(d, "zero.yaml", "/dev/zero")],
        &["/dev/zero", "is a device, not a file"],
    );
    refused(&["worlds", "--world", &yaml(d, "fifo.yaml", &fifo_s)], &["is a FIFO, not a file"]);
    let small = write_grid(d, "small-f.grid", &grid(3, 3));
    for (args, what) in [
        (vec!["render", "grid", "/dev/zero", "--out", &png], "is a device"),
        (vec!["inspect", "/dev/zero"], "is a device"),
        (vec!["grid", "/dev/zero", "--out", &out], "is a device"),
        (vec!["import", "carmen", "/dev/zero", "--out", &mcap], "is a device"),
        (vec!["render", "grid", &fifo_s, "--out", &png], "is a FIFO"),
        (vec!["grid", &fifo_s, "--out", &out], "is a FIFO"),
        (vec!["inspect", &fifo_s], "is a FIFO"),
        (vec!["recognize", "--library", &fifo_s, &small], "is a FIFO"),
        (vec!["train", "--library", &fifo_s, "--place", "a", &small], "not a regular file"),
        (vec!["inspect", &s(d)], "is a folder"),
    ] {
        refused(&args, &[what]);
    }

    // 1, 6. Files larger than their format's limit, as sparse files: refused from their size.
    refused(
        &["render", "grid", &sparse(&d.join("big.grid.json"), 2 << 30), "--out", &png],
        &["over the 1 GiB limit for a grid file"],
    );
    refused(
        &["import", "carmen", &sparse(&d.join("big.log"), 300 << 20), "--out", &mcap],
        &["over the 256 MiB limit for a CARMEN log"],
    );
    refused(&["worlds", "--world", &sparse(&d.join("big.yaml"), 2 << 20)], &["over the 1 MiB limit"]);
    // A limit raised past the memory there is (5 GB allowed, 2 GiB of address space): the file that
    // does not fit is one line naming it, not an abort in the allocator.
    let huge = sparse(&d.join("huge.grid.json"), 3 << 30);
    let o = Command::new("sh")
        .arg("-c")
        .arg(format!("ulimit -v {MEMORY_LIMIT_KIB} && exec \"$0\" \"$@\""))
        .arg(env!("CARGO_BIN_EXE_placelearn"))
        .args(["render", "grid", &huge, "--out", &png])
        .env("PLACELEARN_MAX_INPUT_MB", "5000")
        .output()
        .unwrap_or_else(|e| panic!("{e}"));
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(1), "{err}");
    assert!(err.trim_end().lines().count() == 1 && err.contains("huge.grid.json"), "{err}");
    assert!(err.contains("more than this machine can hold"), "{err}");

    // 3. A plan that decodes big: refused from its header.
    claimed_png(&d.join("huge.png"), 20_000, 20_000);
    let huge = yaml(d, "huge.yaml", "huge.png");
    refused(&["worlds", "--world", &huge], &["20000 x 20000", "over the limit"]);
    refused(&["render", "plan", "--world", &huge, "--out", &s(&d.join("p.png"))], &["over the limit"]);
    refused(&["simulate", "--world", &huge, "--out", &s(&d.join("sim"))], &["over the limit"]);

    // 2. Grids of very different shape: refused before the FFT is allocated; a library holding a tall
    // grid answers a wide query with an error, not an abort.
    let wide = write_grid(d, "wide.grid", &grid(1, 100_000));
    let tall = write_grid(d, "tall.grid", &grid(100_000, 1));
    refused(&["match", &wide, &tall], &["too different in shape"]);
    let lib = s(&d.join("l.placedb"));
    works(&["train", "--library", &lib, "--place", "corridor", &tall]);
    refused(&["recognize", "--library", &lib, &wide], &["too different in shape"]);

    // 3. A picture too large to render.
    let big = write_grid(d, "k.grid", &grid(1000, 1000));
    refused(
        &["render", "grid", &big, "--scale", "64", "--out", &s(&d.join("k.png"))],
        &["64000 x 64000", "--scale"],
    );
    works(&["render", "grid", &big, "--scale", "2", "--out", &s(&d.join("k.png"))]);

    // 5. A grid file of junk extra fields: refused, not copied into every output.
    let mut text = evgrid::io::to_json(&grid(2, 2), &sensorlog::Provenance::new());
    text.insert_str(1, &format!("\"junk\":\"{}\",", "x".repeat(10 << 20)));
    let junk = d.join("junk.grid.json");
    std::fs::write(&junk, text).unwrap_or_else(|e| panic!("{e}"));
    refused(&["train", "--library", &lib, "--place", "z", &s(&junk)], &["extra (provenance) fields"]);
}

#[test]
fn outputs_respect_what_is_there() {
    let tmp = tempfile::tempdir().unwrap_or_else(|e| panic!("{e}"));
    let d = tmp.path();
    let g = write_grid(d, "g.grid", &grid(20, 30));

    // 8. A special file as the output is refused and left as it is.
    let fifo = d.join("out.fifo");
    mkfifo(&fifo);
    refused(
        &["export", &g, "--format", "mcap", "--out", &s(&fifo)],
        &["refusing to replace", "not a regular file"],
    );
    let meta = std::fs::symlink_metadata(&fifo).unwrap_or_else(|e| panic!("{e}"));
    assert!(meta.file_type().is_fifo(), "the FIFO was replaced");
    refused(&["export", &g, "--format", "mcap", "--out", &s(d)], &["refusing to replace", "it is a folder"]);
    // A device node as the output (our own, in the temporary folder: as root, `--out /dev/full` once
    // replaced the real one). Making a node needs root; without it this part cannot run and says so.
    let node = d.join("null-device");
    if Command::new("mknod").arg(&node).args(["c", "1", "3"]).status().is_ok_and(|st| st.success()) {
        refused(
            &["export", &g, "--format", "mcap", "--out", &s(&node)],
            &["refusing to replace", "not a regular file"],
        );
        let meta = std::fs::symlink_metadata(&node).unwrap_or_else(|e| panic!("{e}"));
        assert!(meta.file_type().is_char_device(), "the device node was replaced");
        // And through a symlink to it.
        let link = d.join("to-device");
        std::os::unix::fs::symlink(&node, &link).unwrap_or_else(|e| panic!("{e}"));
        refused(&["export", &g, "--format", "mcap", "--out", &s(&link)], &["refusing to replace"]);
        assert!(std::fs::symlink_metadata(&node).is_ok_and(|m| m.file_type().is_char_device()));
    } else {
        eprintln!("resources: not root, so the device-node output case was not run");
    }

    // 8. A library reached through a symlink: written at its target, the link stays a link.
    let real = d.join("real.placedb");
    let link = d.join("link.placedb");
    works(&["train", "--library", &s(&real), "--place", "a", &g]);
    std::os::unix::fs::symlink(&real, &link).unwrap_or_else(|e| panic!("{e}"));
    works(&["train", "--library", &s(&link), "--place", "b", &g]);
    assert!(
        std::fs::symlink_metadata(&link).map(|m| m.file_type().is_symlink()).unwrap_or(false),
        "link replaced"
    );
    let o = Command::new(env!("CARGO_BIN_EXE_placelearn")).args(["inspect", &s(&real), "--json"]).output();
    let o = o.unwrap_or_else(|e| panic!("{e}"));
    let inspected = String::from_utf8_lossy(&o.stdout);
    assert!(
        inspected.contains("\"b\""),
        "the grid trained through the link is not in the target: {inspected}"
    );
    // A dangling link is refused, and stays.
    let dangling = d.join("dangling.placelib");
    std::os::unix::fs::symlink(d.join("nowhere/x.placelib"), &dangling).unwrap_or_else(|e| panic!("{e}"));
    refused(&["train", "--library", &s(&dangling), "--place", "a", &g], &["dangling.placelib"]);

    // 9. A ROS map whose name YAML would misread reads back; both files or neither.
    let odd = d.join("a#b: c.yaml");
    works(&["export", &g, "--format", "ros-map", "--out", &s(&odd)]);
    works(&["worlds", "--world", &s(&odd)]);
    let bad = d.join("x\ny.yaml");
    refused(&["export", &g, "--format", "ros-map", "--out", &s(&bad)], &["control characters"]);
    assert!(!d.join("x\ny.pgm").exists() && !bad.exists(), "a half-written ROS map was left");

    // 7. A folder a killed simulate left (a stale manifest, temporary files): cleaned, then complete.
    let sim = d.join("sim");
    std::fs::create_dir(&sim).unwrap_or_else(|e| panic!("{e}"));
    std::fs::write(sim.join("manifest.json"), "{\"stale\": true}").unwrap_or_else(|e| panic!("{e}"));
    std::fs::write(sim.join(".a-000.mcap.Xy12.tmp"), "partial").unwrap_or_else(|e| panic!("{e}"));
    std::fs::write(sim.join("notes.txt"), "the user's").unwrap_or_else(|e| panic!("{e}"));
    works(&["simulate", "--world", "office", "--places", "a", "--cases", "2", "--out", &s(&sim)]);
    let mut names: Vec<String> = std::fs::read_dir(&sim)
        .unwrap_or_else(|e| panic!("{e}"))
        .flatten()
        .map(|e| e.file_name().to_string_lossy().into_owned())
        .collect();
    names.sort();
    assert_eq!(
        names,
        ["a-000.grid.json", "a-000.mcap", "a-001.grid.json", "a-001.mcap", "manifest.json", "notes.txt"]
    );
    let manifest = std::fs::read_to_string(sim.join("manifest.json")).unwrap_or_else(|e| panic!("{e}"));
    assert!(manifest.contains("placelearn-simulation") && !manifest.contains("stale"), "{manifest}");
}

#[test]
fn a_library_of_many_small_entries_loads_in_linear_time() {
    // 4. Loading inserts each entry in constant time: 20 000 tiny entries load well within the time box
    // (loading was quadratic: 6.5 s in a release build, minutes in a test build).
    let tmp = tempfile::tempdir().unwrap_or_else(|e| panic!("{e}"));
    let mut lib = placelib::PlaceLibrary::new();
    for i in 0..20_000u32 {
        let place = format!("p{}", i % 500);
        lib.insert(&place, grid(2, 2), sensorlog::Provenance::new()).unwrap_or_else(|e| panic!("{e}"));
    }
    let path: PathBuf = tmp.path().join("many.placelib");
    std::fs::write(&path, lib.to_bytes()).unwrap_or_else(|e| panic!("{e}"));
    let stderr = works(&["inspect", &s(&path)]);
    assert!(!stderr.contains("error"), "{stderr}");
}

/// A small tmpfs mounted for one test (root only), unmounted when dropped.
struct Mount(PathBuf);

impl Mount {
    fn tmpfs(at: &Path, size: &str) -> Option<Mount> {
        std::fs::create_dir_all(at).unwrap_or_else(|e| panic!("{e}"));
        let st = Command::new("mount")
            .args(["-t", "tmpfs", "-o", &format!("size={size}"), "tmpfs"])
            .arg(at)
            .stderr(Stdio::null())
            .status();
        st.is_ok_and(|st| st.success()).then(|| Mount(at.to_path_buf()))
    }
    fn read_only(&self) {
        let st = Command::new("mount").args(["-o", "remount,ro"]).arg(&self.0).status();
        assert!(st.is_ok_and(|st| st.success()), "remounting {} read-only", self.0.display());
    }
}

impl Drop for Mount {
    fn drop(&mut self) {
        Command::new("umount").arg("-l").arg(&self.0).status().ok();
    }
}

fn grids_in(lib: &str) -> u64 {
    let o = Command::new(env!("CARGO_BIN_EXE_placelearn")).args(["inspect", lib, "--json"]).output();
    let o = o.unwrap_or_else(|e| panic!("{e}"));
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let v: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap_or_else(|e| panic!("{e}"));
    v["grids"].as_u64().unwrap_or(u64::MAX)
}

#[test]
fn a_library_on_full_read_only_or_locked_storage_fails_in_one_line_and_loses_nothing() {
    let tmp = tempfile::tempdir().unwrap_or_else(|e| panic!("{e}"));
    let d = tmp.path();
    let small = write_grid(d, "small.grid", &grid(20, 20));
    // 200 x 200 cells, 160 KB each: 20 of them do not fit in 2 MB.
    let big: Vec<String> = (0..20).map(|i| write_grid(d, &format!("big{i}.grid"), &grid(200, 200))).collect();
    let big: Vec<&str> = big.iter().map(String::as_str).collect();

    // A full disk: a 2 MB tmpfs as root; else a file-size limit (`ulimit -f`) on the writer.
    let full_dir = d.join("full");
    let mount = Mount::tmpfs(&full_dir, "2m");
    std::fs::create_dir_all(&full_dir).unwrap_or_else(|e| panic!("{e}"));
    let lib = s(&full_dir.join("l.placedb"));
    works(&["train", "--library", &lib, "--place", "a", &small]);
    let mut args = vec!["train", "--library", &lib, "--place", "b"];
    args.extend(&big);
    if mount.is_some() {
        refused(&args, &["l.placedb", "disk is full", "nothing of this change was stored"]);
    } else {
        eprintln!("resources: not root, so the full disk is a file-size limit rather than a full tmpfs");
        let o = Command::new("sh")
            .arg("-c")
            .arg("trap '' XFSZ; ulimit -f 1024; exec \"$0\" \"$@\"")
            .arg(env!("CARGO_BIN_EXE_placelearn"))
            .args(&args)
            .output()
            .unwrap_or_else(|e| panic!("{e}"));
        let err = String::from_utf8_lossy(&o.stderr);
        assert!(!o.status.success() && err.trim_end().lines().count() == 1, "{err}");
        assert!(err.contains("l.placedb") && (err.contains("disk is full") || err.contains("I/O")), "{err}");
    }
    assert_eq!(grids_in(&lib), 1, "the failed train stored something, or lost the grid before it");
    works(&["train", "--library", &lib, "--place", "c", &small]);
    assert_eq!(grids_in(&lib), 2);

    // Read-only: a read-only mount as root (root writes through file modes), else a file without write
    // permission. Readers work; writers say so; nothing changes.
    let ro_dir = d.join("ro");
    let mount = Mount::tmpfs(&ro_dir, "8m");
    std::fs::create_dir_all(&ro_dir).unwrap_or_else(|e| panic!("{e}"));
    let lib = s(&ro_dir.join("l.placedb"));
    works(&["train", "--library", &lib, "--place", "a", &small]);
    let before = std::fs::read(&lib).unwrap_or_else(|e| panic!("{e}"));
    match &mount {
        Some(m) => m.read_only(),
        None => {
            use std::os::unix::fs::PermissionsExt;
            std::fs::set_permissions(&lib, std::fs::Permissions::from_mode(0o444))
                .unwrap_or_else(|e| panic!("{e}"));
        }
    }
    works(&["recognize", "--library", &lib, &small]);
    works(&["inspect", &lib]);
    refused(&["train", "--library", &lib, "--place", "b", &small], &["l.placedb", "read-only"]);
    refused(&["forget", "--library", &lib, "--place", "a"], &["l.placedb", "read-only"]);
    assert_eq!(
        std::fs::read(&lib).unwrap_or_else(|e| panic!("{e}")),
        before,
        "the read-only library changed"
    );
    drop(mount);

    // Locked: another process holds the write lock past --busy-timeout; readers are not held up.
    let lib = s(&d.join("locked.placedb"));
    works(&["train", "--library", &lib, "--place", "a", &small]);
    let holder = rusqlite::Connection::open(&lib).unwrap_or_else(|e| panic!("{e}"));
    holder.execute_batch("BEGIN IMMEDIATE").unwrap_or_else(|e| panic!("{e}"));
    refused(
        &["train", "--library", &lib, "--place", "b", &small, "--busy-timeout", "0.3"],
        &["locked.placedb", "locked by another process", "300 ms", "nothing was changed"],
    );
    works(&["recognize", "--library", &lib, &small]);
    holder.execute_batch("ROLLBACK").unwrap_or_else(|e| panic!("{e}"));
    drop(holder);
    works(&["train", "--library", &lib, "--place", "b", &small]);
    assert_eq!(grids_in(&lib), 2);
}

#[test]
fn a_tour_of_twenty_thousand_stops_streams_within_the_memory_limit() {
    // Each stop once held its grid, its registrations and more (28 KB a stop on these small grids, 560
    // MB for the tour; 260 KB a stop on simulated office grids, where 20,000 stops did not fit in
    // 2 GiB); a streamed tour keeps a few numbers a stop (24 MB in all), so 384 MiB of address space
    // is plenty. The code before aborted here.
    let tmp = tempfile::tempdir().unwrap_or_else(|e| panic!("{e}"));
    let d = tmp.path();
    let a = write_grid(d, "a.grid", &grid(20, 30));
    let b = write_grid(d, "b.grid", &grid(30, 20));
    let lib = s(&d.join("lib.placedb"));
    works(&["train", "--library", &lib, "--place", "a", &a]);
    works(&["train", "--library", &lib, "--place", "b", &b]);
    let route = d.join("route.txt");
    let lines: String = (0..20_000).map(|i| format!("{}\n", if i % 2 == 0 { &a } else { &b })).collect();
    std::fs::write(&route, lines).unwrap_or_else(|e| panic!("{e}"));
    let o =
        run_within(&["recognize", "--library", &lib, "--tour", "--json", "--queries", &s(&route)], 384 << 10);
    assert_eq!(o.code, Some(0), "{}", o.stderr);
}

/// `placelearn ARGS` with the umask set to `mask` first.
fn works_under_umask(mask: &str, args: &[&str]) {
    let o = Command::new("sh")
        .arg("-c")
        .arg(format!("umask {mask} && exec \"$0\" \"$@\""))
        .arg(env!("CARGO_BIN_EXE_placelearn"))
        .args(args)
        .output()
        .unwrap_or_else(|e| panic!("running placelearn: {e}"));
    assert!(o.status.success(), "placelearn {args:?}: {}", String::from_utf8_lossy(&o.stderr));
}

fn mode(p: &Path) -> u32 {
    use std::os::unix::fs::PermissionsExt;
    std::fs::metadata(p).map(|m| m.permissions().mode() & 0o777).unwrap_or_else(|e| panic!("{e}"))
}

#[test]
fn outputs_get_the_umask_or_keep_the_mode_they_replace() {
    use std::os::unix::fs::PermissionsExt;
    let tmp = tempfile::tempdir().unwrap_or_else(|e| panic!("{e}"));
    let d = tmp.path();
    let g = write_grid(d, "g.grid", &grid(20, 30));
    // New files: 0666 less the umask (grids for other users to read under 022, private under 077).
    for (mask, want) in [("022", 0o644), ("077", 0o600), ("002", 0o664)] {
        let out = d.join(format!("new-{mask}.mcap"));
        works_under_umask(mask, &["export", &g, "--format", "mcap", "--out", &s(&out)]);
        assert_eq!(mode(&out), want, "umask {mask}");
    }
    // A new library too (SQLite makes it, 0644 less the umask).
    let lib = d.join("lib.placedb");
    works_under_umask("022", &["train", "--library", &s(&lib), "--place", "a", &g]);
    assert_eq!(mode(&lib), 0o644);
    // A file replaced keeps its mode, whatever the umask; through a symlink too (the target's).
    let kept = d.join("kept.mcap");
    std::fs::write(&kept, "old").unwrap_or_else(|e| panic!("{e}"));
    std::fs::set_permissions(&kept, std::fs::Permissions::from_mode(0o640)).unwrap_or_else(|e| panic!("{e}"));
    works_under_umask("077", &["export", &g, "--format", "mcap", "--out", &s(&kept)]);
    assert_eq!(mode(&kept), 0o640);
    let link = d.join("link.mcap");
    std::os::unix::fs::symlink(&kept, &link).unwrap_or_else(|e| panic!("{e}"));
    std::fs::set_permissions(&kept, std::fs::Permissions::from_mode(0o644)).unwrap_or_else(|e| panic!("{e}"));
    works_under_umask("077", &["export", &g, "--format", "mcap", "--out", &s(&link)]);
    assert_eq!(mode(&kept), 0o644);
    assert!(std::fs::symlink_metadata(&link).is_ok_and(|m| m.file_type().is_symlink()));
}
