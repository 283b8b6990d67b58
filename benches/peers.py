#!/usr/bin/env python3
"""Per-pair exhaustive LPS registration: ours against OpenCV matchTemplate (TM_CCORR on the zero-padded
ternary images) and scipy.signal.correlate (method "fft"), on the same inputs, single-threaded, and a check
that the peers' best scores equal ours. Run through benches/peers.sh, which sets up the venv."""
import json
import subprocess
import sys
import time

import numpy as np
import cv2
import scipy.signal

cv2.setNumThreads(1)


def median_s(f, repeats):
    f()
    ts = []
    for _ in range(repeats):
        t = time.perf_counter()
        f()
        ts.append(time.perf_counter() - t)
    return sorted(ts)[len(ts) // 2]


def main(work, repeats):
    out = subprocess.run(
        ["cargo", "run", "--release", "-q", "-p", "placelib", "--example", "time_pairs", "--", work, str(repeats)],
        check=True, capture_output=True, text=True,
    ).stdout
    rows = []
    for line in out.splitlines():
        ours = json.loads(line)
        n = ours["n"]
        q = np.fromfile(f"{work}/q{n}.i8", dtype=np.int8).reshape(n, n).astype(np.float32)
        s = np.fromfile(f"{work}/s{n}.i8", dtype=np.int8).reshape(n, n).astype(np.float32)
        pad = np.pad(s, ((n - 1, n - 1), (n - 1, n - 1)))
        cv = cv2.matchTemplate(pad, q, cv2.TM_CCORR)
        sp = scipy.signal.correlate(s, q, mode="full", method="fft")
        # Index (dy + n - 1, dx + n - 1) holds the score of shift (dx, dy) in both.
        at = (ours["dy"] + n - 1, ours["dx"] + n - 1)
        for name, m in (("opencv", cv), ("scipy", sp)):
            if round(float(m.max())) != ours["score"] or round(float(m[at])) != ours["score"]:
                sys.exit(f"peers.py: {name} disagrees at {n}: max {m.max()}, at our shift {m[at]}, ours {ours['score']}")
        t_cv = median_s(lambda: cv2.matchTemplate(np.pad(s, ((n - 1, n - 1), (n - 1, n - 1))), q, cv2.TM_CCORR), repeats)
        t_sp = median_s(lambda: scipy.signal.correlate(s, q, mode="full", method="fft"), repeats)
        rows.append((n, ours, t_cv, t_sp))
    print("| size | ours, in a library | ours, query prepared too | ours, cold | ours, no match | MB, in a library | naive | OpenCV | scipy | OpenCV / ours | scipy / ours |")
    print("| --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- |")
    ms = lambda v: "-" if v is None else f"{v * 1e3:.3f} ms"
    for n, o, t_cv, t_sp in rows:
        lib, wq, nm = o["ours_in_library_s"], o["ours_with_query_s"], o["ours_no_match_s"]
        print(
            f"| {n}x{n} | {ms(lib)} | {ms(wq)} | {ms(o['ours_cold_s'])} | {ms(nm)} | {ms(o['ours_mb_in_library_s'])} | {ms(o['naive_s'])} "
            f"| {ms(t_cv)} | {ms(t_sp)} | {t_cv / lib:.1f}x ({t_cv / wq:.1f}x; {t_cv / nm:.1f}x) "
            f"| {t_sp / lib:.1f}x ({t_sp / wq:.1f}x; {t_sp / nm:.1f}x) |"
        )
    print("Ratios: in a library (query prepared too; no match). MB / LPS in a library: "
          + ", ".join(f"{n}: {o['ours_mb_in_library_s'] / o['ours_in_library_s']:.1f}x" for n, o, _, _ in rows))
    print("peers agree with our best scores: OK")


if __name__ == "__main__":
    main(sys.argv[1], int(sys.argv[2]) if len(sys.argv) > 2 else 30)
