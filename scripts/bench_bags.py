#!/usr/bin/env python3
"""Writes the bags of the grid-build benchmark with the Python `mcap-ros2-support` writer (zstd chunks):

  hour.mcap    one hour of a robot circling in the room of foreign_bags.py: a 360-beam LaserScan at 10 Hz
               (36 000 scans) and /tf at 50 Hz, through odom -> base_footprint -> base_link -> laser;
  camera.mcap  70 s of the same with a 640 x 480 rgb8 camera at 10 Hz beside it (about 650 MB).

Usage: bench_bags.py OUT_DIR   (scripts/bench_grid.sh times `placelearn grid` on them)
"""
import math
import os
import sys

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import foreign_bags as fb  # noqa: E402


def circling(t):
    """A 0.8 m circle about (1, -0.5) once every 31 s, facing along it."""
    w = 0.2
    return (1.0 + 0.8 * math.cos(w * t), -0.5 + 0.8 * math.sin(w * t), w * t + math.pi / 2)


def main(argv):
    if len(argv) != 2:
        print(__doc__, file=sys.stderr)
        sys.exit(2)
    out = argv[1]
    fb.robot_at = circling
    fb.DURATION_S = 3600.0
    fb.write_bag(os.path.join(out, "hour.mcap"), {"chunk": 1 << 20})
    fb.DURATION_S = 70.0
    fb.write_bag(os.path.join(out, "camera.mcap"), {"chunk": 1 << 20, "camera": (480, 640)})


if __name__ == "__main__":
    main(sys.argv)
