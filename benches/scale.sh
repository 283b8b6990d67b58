#!/usr/bin/env bash
# The place library at scale, the code at OLD_REV (default 68d5fbf, the last before the full search read
# the stored LPS crops instead of the grids) beside today's, in one run: prints the tables of
# benches/scale.py. (f062bfd, the last before `train` kept the open-set calibration current, is the
# revision the open-set figures of issue 27 were measured against.)
#
#   bash benches/scale.sh [SIZE ...]         # default: 1000 2000 5000 10000; KINDS="random" for one kind
#
# Builds both binaries in release (OLD_REV in a git worktree under target/scale/), makes the libraries
# with the `make_library` example (random 128 x 128 rooms, and the simulated building:N/5 with 5 cases a
# room, each with its open-set calibration made; cached under target/scale/), then times whole
# processes. Needs about 2 GB of disk per 10,000 grids and, at 10,000 grids, about 15 minutes (the old
# code fits the unknown-place model in each recognize); the machine should be otherwise idle.
set -euo pipefail
cd "$(dirname "$0")/.."
sizes=("${@:-1000 2000 5000 10000}")
read -r -a sizes <<< "${sizes[*]}"
old_rev="${OLD_REV:-68d5fbf}"
work="target/scale"
mkdir -p "$work"
# (Two builds: with --example named, cargo builds no binary.)
cargo build --release -q -p placelearn-cli
cargo build --release -q -p placestore --example make_library
if [ ! -x "$work/old-target/release/placelearn" ] || [ "$(cat "$work/old-rev" 2>/dev/null)" != "$old_rev" ]; then
    rm -rf "$work/old-src"
    git worktree add -f --detach "$work/old-src" "$old_rev" > /dev/null
    (cd "$work/old-src" && CARGO_TARGET_DIR="$PWD/../old-target" cargo build --release -q -p placelearn-cli)
    git worktree remove --force "$work/old-src"
    echo "$old_rev" > "$work/old-rev"
fi
dirs=()
read -r -a kinds <<< "${KINDS:-random building}"
for kind in "${kinds[@]}"; do
    for n in "${sizes[@]}"; do
        d="$work/$kind-$n"
        # (Libraries of schema version 2; benches/scale.py gives the old binary a version-1 copy.)
        [ -f "$d/meta.json" ] && [ -f "$d/calibrated-v2.1" ] || { rm -rf "$d" && target/release/examples/make_library "$kind" "$n" "$d" && touch "$d/calibrated-v2.1"; }
        dirs+=("$d")
    done
done
python3 benches/scale.py --old "$work/old-target/release/placelearn" --new target/release/placelearn "${dirs[@]}"
