#!/usr/bin/env python3
"""Independent check of placelearn's MCAP files with the PyPI `mcap` and `mcap-ros2-support` readers.

Usage:
  check_mcap.py sensor-log FILE.mcap... [--manifest manifest.json]   simulated sonar logs
  check_mcap.py laser-log FILE.mcap --scans N                        imported laser logs
  check_mcap.py occupancy-grid FILE.mcap --grid G.grid.json          exported grids

Reads every record with CRC validation, decodes every message with the ROS 2 decoder built from the
schema text in the file, and checks message counts, types, frames, range limits and the field of view,
or that an OccupancyGrid equals the grid file it came from. Exits non-zero on the first failure.
"""
import json
import math
import sys

from mcap.reader import make_reader
from mcap.stream_reader import StreamReader
from mcap_ros2.decoder import DecoderFactory


def fail(msg):
    print(f"check_mcap: FAIL: {msg}", file=sys.stderr)
    sys.exit(1)


def crc_pass(path):
    # StreamReader validates chunk and data CRCs while it reads every record.
    with open(path, "rb") as f:
        n = sum(1 for _ in StreamReader(f, validate_crcs=True).records)
    if n == 0:
        fail(f"{path}: no records")


def decoded(path):
    with open(path, "rb") as f:
        reader = make_reader(f, decoder_factories=[DecoderFactory()], validate_crcs=True)
        meta = {m.name: dict(m.metadata) for m in reader.iter_metadata()}
        msgs = list(reader.iter_decoded_messages())
    return meta, msgs


def check_sensor_log(path, expect_scans=None):
    crc_pass(path)
    meta, msgs = decoded(path)
    md = meta.get("placelearn")
    if md is None or md.get("format") != "placelearn-sensor-log" or md.get("version") != "1":
        fail(f"{path}: missing or wrong placelearn metadata: {meta}")
    by_topic = {}
    last_time = -1
    for schema, channel, message, obj in msgs:
        if message.log_time < last_time:
            fail(f"{path}: messages not in time order")
        last_time = message.log_time
        by_topic.setdefault(channel.topic, []).append((schema.name, message, obj))
    statics = by_topic.get("/tf_static", [])
    tf = by_topic.get("/tf", [])
    sonar = by_topic.get("/sonar", [])
    if len(statics) != 1:
        fail(f"{path}: want one /tf_static message, found {len(statics)}")
    frames = {t.child_frame_id for t in statics[0][2].transforms}
    if expect_scans is not None and len(tf) != expect_scans:
        fail(f"{path}: want {expect_scans} /tf messages, found {len(tf)}")
    for name, _, obj in tf:
        if name != "tf2_msgs/msg/TFMessage":
            fail(f"{path}: /tf has type {name}")
        t = obj.transforms[0]
        if (t.header.frame_id, t.child_frame_id) != ("odom", "base_link"):
            fail(f"{path}: /tf transform {t.header.frame_id} -> {t.child_frame_id}")
        q = t.transform.rotation
        if abs(q.x * q.x + q.y * q.y + q.z * q.z + q.w * q.w - 1.0) > 1e-9:
            fail(f"{path}: rotation is not a unit quaternion")
    if not sonar:
        fail(f"{path}: no /sonar messages")
    if len(sonar) % len(tf) != 0:
        fail(f"{path}: {len(sonar)} Range messages for {len(tf)} scans")
    fov = None
    for name, _, r in sonar:
        if name != "sensor_msgs/msg/Range":
            fail(f"{path}: /sonar has type {name}")
        if r.radiation_type != 0:
            fail(f"{path}: radiation_type {r.radiation_type}, want ULTRASOUND (0)")
        if r.header.frame_id not in frames:
            fail(f"{path}: Range frame {r.header.frame_id} has no /tf_static transform")
        if not (r.min_range - 1e-6 <= r.range <= r.max_range + 1e-6) or math.isnan(r.range):
            fail(f"{path}: range {r.range} outside [{r.min_range}, {r.max_range}]")
        fov = r.field_of_view if fov is None else fov
        if abs(r.field_of_view - fov) > 1e-9 or not (0 < r.field_of_view < math.pi):
            fail(f"{path}: field of view {r.field_of_view}")
    cfg = json.loads(md["config"])
    want_fov = 2 * cfg["sonar"]["half_cone_rad"]
    if abs(fov - want_fov) > 1e-6:
        fail(f"{path}: field of view {fov}, config says {want_fov}")
    per_scan = len(sonar) // len(tf)
    if per_scan != cfg["sonar"]["count"]:
        fail(f"{path}: {per_scan} readings per scan, config has {cfg['sonar']['count']} sonars")
    return len(tf), len(sonar)


def check_laser_log(path, want_scans):
    crc_pass(path)
    meta, msgs = decoded(path)
    scans = [(s, m, o) for s, c, m, o in msgs if c.topic == "/scan"]
    tf = [o for s, c, m, o in msgs if c.topic == "/tf"]
    odom = [o for s, c, m, o in msgs if c.topic == "/odom"]
    if len(scans) != want_scans or len(tf) != want_scans:
        fail(f"{path}: want {want_scans} LaserScan and /tf messages, found {len(scans)} and {len(tf)}")
    for schema, _, s in scans:
        if schema.name != "sensor_msgs/msg/LaserScan":
            fail(f"{path}: /scan has type {schema.name}")
        # REP 117: +Inf is no return; anything else lies in [range_min, range_max].
        bad = [r for r in s.ranges if r != math.inf and not (s.range_min <= r <= s.range_max)]
        if not (s.range_min < s.range_max) or bad:
            fail(f"{path}: a range outside [{s.range_min}, {s.range_max}]: {bad[:1]}")
        n = len(s.ranges)
        if n < 2 or abs(s.angle_min + (n - 1) * s.angle_increment - s.angle_max) > 1e-4:
            fail(f"{path}: angles do not span the beams")
    print(f"check_mcap: {path}: {len(scans)} LaserScan, {len(odom)} odometry poses decoded: OK")


def check_occupancy_grid(path, grid_path):
    crc_pass(path)
    meta, msgs = decoded(path)
    grids = [(s, o) for s, c, m, o in msgs if c.topic == "/map"]
    if len(grids) != 1 or grids[0][0].name != "nav_msgs/msg/OccupancyGrid":
        fail(f"{path}: want one nav_msgs/msg/OccupancyGrid on /map")
    g = grids[0][1]
    ref = json.load(open(grid_path))
    if (g.info.width, g.info.height) != (ref["cols"], ref["rows"]):
        fail(f"{path}: {g.info.width} x {g.info.height}, grid file has {ref['cols']} x {ref['rows']}")
    if abs(g.info.resolution - ref["cell_size_m"]) > 1e-6:
        fail(f"{path}: resolution {g.info.resolution}")
    # Placed in the fixed frame the grid was built in: its origin shifted by the grid frame's start.
    start = ref.get("start_in_fixed", {"x_m": 0.0, "y_m": 0.0})
    want_origin = (ref["origin_m"][0] + start["x_m"], ref["origin_m"][1] + start["y_m"])
    o = g.info.origin.position
    if abs(o.x - want_origin[0]) > 1e-9 or abs(o.y - want_origin[1]) > 1e-9:
        fail(f"{path}: origin ({o.x}, {o.y}), want {want_origin}")
    if g.header.frame_id != ref.get("fixed_frame", "odom"):
        fail(f"{path}: frame {g.header.frame_id}, grid was built in {ref.get('fixed_frame', 'odom')}")
    want = [-1 if p == 0.5 else int(math.floor(p * 100 + 0.5)) for p in ref["probabilities"]]
    got = list(g.data)
    bad = [i for i, (a, b) in enumerate(zip(got, want)) if a != b and not (a >= 0 and b >= 0 and abs(a - b) <= 1)]
    if len(got) != len(want) or bad:
        fail(f"{path}: {len(bad)} cells differ from {grid_path} (first at {bad[:1]})")
    print(f"check_mcap: {path}: OccupancyGrid {g.info.width} x {g.info.height} equals {grid_path}: OK")


def option(files, name):
    if name not in files:
        fail(f"missing {name}\n{__doc__}")
    i = files.index(name)
    return files[i + 1], files[:i] + files[i + 2 :]


def main(argv):
    if len(argv) < 3 or argv[1] not in ("sensor-log", "laser-log", "occupancy-grid"):
        fail(__doc__)
    kind, files = argv[1], argv[2:]
    if kind == "laser-log":
        n, files = option(files, "--scans")
        for path in files:
            check_laser_log(path, int(n))
        return
    if kind == "occupancy-grid":
        grid, files = option(files, "--grid")
        for path in files:
            check_occupancy_grid(path, grid)
        return
    manifest = None
    if "--manifest" in files:
        i = files.index("--manifest")
        manifest = json.load(open(files[i + 1]))
        files = files[:i] + files[i + 2 :]
    expected = {}
    if manifest:
        expected = {c["log"]: c["scans"] for c in manifest["cases"]}
    total = [0, 0]
    for path in files:
        name = path.rsplit("/", 1)[-1]
        scans, msgs = check_sensor_log(path, expected.get(name))
        total[0] += scans
        total[1] += msgs
    print(f"check_mcap: {len(files)} {kind} files, {total[0]} scans, {total[1]} Range messages decoded: OK")


if __name__ == "__main__":
    main(sys.argv)
