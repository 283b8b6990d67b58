#!/usr/bin/env bash
# Grid build from recorded bags: MB of bag read per second and peak memory (RSS) of `placelearn grid`,
# on the bags of scripts/bench_bags.py (an hour of laser and tf; 70 s with a camera topic beside them).
# Usage: scripts/bench_grid.sh [DIR]   (DIR keeps the bags between runs; default target/bench-bags)
set -euo pipefail
cd "$(dirname "$0")/.."
source scripts/venv.sh
dir=${1:-target/bench-bags}
mkdir -p "$dir"
if [[ ! -s $dir/hour.mcap || ! -s $dir/camera.mcap ]]; then
  echo "writing the bags (a few minutes)..."
  "$venv/bin/python" scripts/bench_bags.py "$dir"
fi
cargo build --quiet --release -p placelearn-cli
bin=target/release/placelearn
for bag in hour camera; do
  for args in "" "--topic /scan"; do
    f=$dir/$bag.mcap
    mb=$(($(stat -c %s "$f") / 1000000))
    /usr/bin/time -f "%e %M" -o "$dir/time.txt" "$bin" grid "$f" $args --out "$dir/$bag.grid" 2>"$dir/log.txt"
    read -r secs kb <"$dir/time.txt"
    echo "$bag.mcap ($mb MB) ${args:-every topic}: $secs s, $(awk "BEGIN {printf \"%.0f\", $mb / $secs}") MB/s, peak RSS $((kb / 1024)) MB; $(grep 'scans used' "$dir/log.txt")"
  done
done
