#!/usr/bin/env python3
"""Times the place library at scale, the code before the stored open-set calibration was kept current
("old") beside today's ("new"), in one run: for each library folder made by `make_library` (a database
of N grids, 100 grids to train, 100 queries), whole processes, wall time and peak RSS, in the order a
user meets them, each binary on its own copy of the database:

- `train` of 100 more grids (new: the open-set calibration updated with them; old: it goes stale);
- one `recognize` with the open-set answer (the default: old fits the unknown-place model now, new
  reads the one kept current) and one with `--unknown off`;
- a batch of 100 queries in one `recognize` (default options);
- `recognize --prune` of one query (new), and the fraction of grids the batch's pruned search registers.

The answers of old and new must agree (place, entry, score; the open-set probabilities differ where
the calibration's sample grids do).

Usage: scale.py --old OLD_BINARY --new NEW_BINARY DIR [DIR ...]   (see benches/scale.sh)
"""
import argparse
import json
import os
import shutil
import sqlite3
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


def side(binary, d, tmp, name, train, q0, queries, version_1=False):
    """One binary's user path on its own copy of the database: train, one query (open set on, off), a batch.
    With version_1, the copy is taken to schema version 1 first (its `search_data` dropped), which is what
    a build before it reads."""
    lib = os.path.join(tmp, name)
    shutil.copy(os.path.join(d, "lib.placedb"), lib)
    if version_1:
        c = sqlite3.connect(lib)
        c.executescript("DROP TABLE IF EXISTS search_data; PRAGMA user_version = 1;")
        c.close()
    t = run([binary, "train", "--library", lib, "--place", "room-new"] + train)
    on = run([binary, "recognize", "--library", lib, "--json", q0], subprocess.PIPE)
    off = run([binary, "recognize", "--library", lib, "--unknown", "off", "--json", q0], subprocess.PIPE)
    batch = run([binary, "recognize", "--library", lib, "--json", "--queries", queries], subprocess.PIPE)
    return {"train": t, "on": on, "off": off, "batch": batch, "lib": lib}


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--old", required=True)
    ap.add_argument("--new", required=True)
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
            old = side(a.old, d, tmp, "old.placedb", train, q0, queries, version_1=True)
            new = side(a.new, d, tmp, "new.placedb", train, q0, queries)
            for key in ["on", "off"]:
                o, w = json.loads(old[key][2]), json.loads(new[key][2])
                if (o["entry"], o["score"]) != (w["entry"], w["score"]):
                    sys.exit(f"{d}: old and new answers differ ({key}): {o} {w}")
            pruned = run([a.new, "recognize", "--library", new["lib"], "--prune", "--json", q0], subprocess.PIPE)
            full, p1 = json.loads(new["off"][2]), json.loads(pruned[2])
            if (full["entry"], full["score"]) != (p1["entry"], p1["score"]):
                sys.exit(f"{d}: pruned and full answers differ: {p1} {full}")
            batch_pruned = run(
                [a.new, "recognize", "--library", new["lib"], "--prune", "--json", "--queries", queries], subprocess.PIPE
            )
            lines = [json.loads(l) for l in batch_pruned[2].splitlines()]
            visited = sum(l["registered"] for l in lines) / max(1, sum(l["stored"] for l in lines))
            db_size = os.path.getsize(new["lib"])
        pair = lambda k, i=0, f="{:.2f} s": f"{f.format(old[k][i])} / {f.format(new[k][i])}"
        rss = max(old[k][1] for k in ["on", "off", "batch"]), max(new[k][1] for k in ["on", "off", "batch"])
        main_rows.append(
            f"| {n:,} | {kind} | {mb(db_size)} | {pair('train')} | {pair('on')} | {pair('off')} "
            f"| {pair('batch', f='{:.1f} s')} | {rss[0]:.0f} MB / {rss[1]:.0f} MB |"
        )
        prune_rows.append(
            f"| {n:,} | {kind} | {new['off'][0]:.2f} s | {pruned[0]:.2f} s | {p1['registered']:,} of {p1['stored']:,} "
            f"| {batch_pruned[0]:.1f} s | {100 * visited:.0f}% |"
        )
    print("Whole processes, old / new, each on its own copy of the database; 2 cores.\n")
    print(
        "| stored grids | library | database | `train` of 100 more | one query, open set (default) "
        "| one query, `--unknown off` | 100 queries in one `recognize` | peak RSS of recognize |"
    )
    print("| --- | --- | --- | --- | --- | --- | --- | --- |")
    print("\n".join(main_rows))
    print("\nExact best match (new): the full search against --prune, closed set.\n")
    print("| stored grids | library | one query, full | one query, --prune | grids registered | 100 queries, --prune | registered |")
    print("| --- | --- | --- | --- | --- | --- | --- |")
    print("\n".join(prune_rows))


if __name__ == "__main__":
    main()
