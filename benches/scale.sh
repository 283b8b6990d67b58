#!/usr/bin/env bash
# The place library at scale, the version-1 file (the code at OLD_REV, default e3b4155, the last before
# the database) beside today's database, in one run: prints the tables of benches/scale.py.
#
#   bash benches/scale.sh [SIZE ...]         # default: 1000 2000 5000 10000
#
# Builds both binaries in release (OLD_REV in a git worktree under target/scale/), makes the libraries
# with the `make_library` example (random 128 x 128 rooms, and the simulated building:N/5 with 5 cases a
# room; cached under target/scale/), then times whole processes. Needs about 2 GB of disk per 10,000
# grids and several minutes; the machine should be otherwise idle.
set -euo pipefail
cd "$(dirname "$0")/.."
sizes=("${@:-1000 2000 5000 10000}")
read -r -a sizes <<< "${sizes[*]}"
old_rev="${OLD_REV:-e3b4155}"
work="target/scale"
mkdir -p "$work"
cargo build --release -q -p placelearn-cli -p placestore --example make_library
if [ ! -x "$work/old-target/release/placelearn" ]; then
    rm -rf "$work/old-src"
    git worktree add -f --detach "$work/old-src" "$old_rev" > /dev/null
    (cd "$work/old-src" && CARGO_TARGET_DIR="$PWD/../old-target" cargo build --release -q -p placelearn-cli)
    git worktree remove --force "$work/old-src"
fi
dirs=()
for kind in random building; do
    for n in "${sizes[@]}"; do
        d="$work/$kind-$n"
        [ -f "$d/meta.json" ] || target/release/examples/make_library "$kind" "$n" "$d"
        dirs+=("$d")
    done
done
python3 benches/scale.py --skip-old-batch --old "$work/old-target/release/placelearn" --new target/release/placelearn "${dirs[@]}"
