#!/usr/bin/env python3
"""Times the place library at scale, the code before the database ("old") beside today's ("new"), in one
run: for each library folder made by `make_library` (a version-1 file and a database of the same N
grids, 100 grids to train, 100 queries), whole processes, wall time and peak RSS:

- `train` of 100 more grids (old: into a copy of the version-1 file; new: into a copy of the database);
- one `recognize` (old: the version-1 file; new: the database, full search, and --prune);
- a batch of 100 queries in one `recognize` (new, full and --prune; old too unless --skip-old-batch);
- `inspect` of the database (opening it and listing every entry).

Usage: scale.py --old OLD_BINARY --new NEW_BINARY DIR [DIR ...]   (see benches/scale.sh)
"""
import argparse
import json
import os
import shutil
import subprocess
import sys
import tempfile
import time


def run(cmd, stdout=subprocess.DEVNULL):
    """Runs cmd; returns (seconds, peak RSS in MB, stdout text or None)."""
    t0 = time.perf_counter()
    p = subprocess.Popen(cmd, stdout=stdout, stderr=subprocess.PIPE)
    out = p.stdout.read() if stdout == subprocess.PIPE else None
    err = p.stderr.read()
    _, status, usage = os.wait4(p.pid, 0)
    dt = time.perf_counter() - t0
    if os.waitstatus_to_exitcode(status) != 0:
        sys.exit(f"{' '.join(cmd)} failed: {err.decode(errors='replace').strip()}")
    return dt, usage.ru_maxrss / 1024.0, out.decode() if out is not None else None


def mb(n):
    return f"{n / 1e6:.0f} MB"


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--old", required=True)
    ap.add_argument("--new", required=True)
    ap.add_argument("--skip-old-batch", action="store_true")
    ap.add_argument("dirs", nargs="+")
    a = ap.parse_args()
    main_rows, prune_rows = [], []
    for d in a.dirs:
        meta = json.load(open(os.path.join(d, "meta.json")))
        n, kind = meta["grids"], meta["kind"]
        train = sorted(os.path.join(d, "train", f) for f in os.listdir(os.path.join(d, "train")))
        queries = os.path.join(d, "queries.txt")
        q0 = open(queries).readline().strip()
        with tempfile.TemporaryDirectory(dir=d) as tmp:
            old_lib = os.path.join(tmp, "v1.placelib")
            new_lib = os.path.join(tmp, "lib.placedb")
            shutil.copy(os.path.join(d, "v1.placelib"), old_lib)
            shutil.copy(os.path.join(d, "lib.placedb"), new_lib)
            v1_size, db_size = os.path.getsize(old_lib), os.path.getsize(new_lib)
            old_rec = run([a.old, "recognize", "--library", old_lib, q0])
            new_rec = run([a.new, "recognize", "--library", new_lib, "--json", q0], subprocess.PIPE)
            new_pruned = run([a.new, "recognize", "--library", new_lib, "--prune", "--json", q0], subprocess.PIPE)
            full, pruned = json.loads(new_rec[2]), json.loads(new_pruned[2])
            if (full["entry"], full["score"]) != (pruned["entry"], pruned["score"]):
                sys.exit(f"{d}: pruned and full answers differ: {pruned} {full}")
            old_train = run([a.old, "train", "--library", old_lib, "--place", "room-new"] + train)
            new_train = run([a.new, "train", "--library", new_lib, "--place", "room-new"] + train)
            batch = run([a.new, "recognize", "--library", new_lib, "--json", "--queries", queries], subprocess.PIPE)
            batch_pruned = run(
                [a.new, "recognize", "--library", new_lib, "--prune", "--json", "--queries", queries], subprocess.PIPE
            )
            lines = [json.loads(l) for l in batch_pruned[2].splitlines()]
            visited = sum(l["registered"] for l in lines) / max(1, sum(l["stored"] for l in lines))
            old_batch = None
            if not a.skip_old_batch:
                old_batch = run([a.old, "recognize", "--library", old_lib, "--json", "--queries", queries])
            opened = run([a.new, "inspect", new_lib])
        main_rows.append(
            f"| {n:,} | {kind} | {mb(v1_size)} / {mb(db_size)} | {old_train[0]:.2f} s / {new_train[0]:.2f} s "
            f"| {old_rec[0]:.2f} s / {new_rec[0]:.2f} s | {old_rec[1]:.0f} MB / {new_rec[1]:.0f} MB "
            f"| {(old_batch[0] if old_batch else float('nan')):.1f} s / {batch[0]:.1f} s | {opened[0]:.2f} s |"
        )
        prune_rows.append(
            f"| {n:,} | {kind} | {new_rec[0]:.2f} s | {new_pruned[0]:.2f} s | {pruned['registered']:,} of {pruned['stored']:,} "
            f"| {batch[0]:.1f} s | {batch_pruned[0]:.1f} s | {100 * visited:.0f}% |"
        )
    print("Whole processes, old (version-1 file) / new (database); 2 cores.\n")
    print("| stored grids | library | file | `train` of 100 more | `recognize` one query | peak RSS | 100 queries in one `recognize` | `inspect` |")
    print("| --- | --- | --- | --- | --- | --- | --- | --- |")
    print("\n".join(main_rows))
    print("\nExact best match in the database: full search against --prune.\n")
    print("| stored grids | library | one query, full | one query, --prune | grids registered | 100 queries, full | 100 queries, --prune | registered |")
    print("| --- | --- | --- | --- | --- | --- | --- | --- |")
    print("\n".join(prune_rows))


if __name__ == "__main__":
    main()
