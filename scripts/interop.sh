#!/usr/bin/env bash
# Decodes every kind of file placelearn writes with independent readers (PyPI `mcap` and
# `mcap-ros2-support`, pinned), and builds grids from bags their writer writes in the layouts of real
# robots (scripts/foreign_bags.py), in a venv under target/. Usage: scripts/interop.sh
set -euo pipefail
cd "$(dirname "$0")/.."
source scripts/venv.sh
cargo build --quiet -p placelearn-cli
bin=target/debug/placelearn
work=$(mktemp -d)
trap 'rm -rf "$work"' EXIT

# Sensor logs: every strategy, and the four-room world with bounces.
"$bin" simulate --world office --cases 2 --out "$work/office" 2>/dev/null
"$bin" simulate --world office --cases 1 --strategy two-position --out "$work/two" 2>/dev/null
"$bin" simulate --world four-rooms --cases 1 --strategy line --specular bounce2 --out "$work/line" 2>/dev/null
for d in office two line; do
  "$venv/bin/python" scripts/check_mcap.py sensor-log "$work/$d"/*.mcap --manifest "$work/$d/manifest.json"
done
# Grids: the OccupancyGrid export of a simulated grid and of a grid from the real Intel log.
"$bin" export "$work/office/a-000.grid.json" --format mcap --out "$work/a.map.mcap"
"$venv/bin/python" scripts/check_mcap.py occupancy-grid "$work/a.map.mcap" --grid "$work/office/a-000.grid.json"
"$bin" import carmen ../shared/data/carmen/intel-corrected.log.gz --out "$work/intel.mcap" 2>/dev/null
"$venv/bin/python" scripts/check_mcap.py laser-log "$work/intel.mcap" --scans 910
"$bin" grid "$work/intel.mcap" --scans 100..160 --out "$work/intel.grid.json" 2>/dev/null
"$bin" export "$work/intel.grid.json" --format mcap --out "$work/intel.map.mcap"
"$venv/bin/python" scripts/check_mcap.py occupancy-grid "$work/intel.map.mcap" --grid "$work/intel.grid.json"

# Foreign bags: the Python writer's files in the layouts of real robots, and CARMEN logs as printed.
mkdir "$work/foreign"
"$venv/bin/python" scripts/foreign_bags.py "$bin" "$work/foreign"

# ROS map export: re-imported as a world by our own map_server reader.
"$bin" export "$work/office/a-000.grid.json" --format ros-map --out "$work/a.yaml"
"$bin" worlds --world "$work/a.yaml" >/dev/null
echo "interop: OK"
