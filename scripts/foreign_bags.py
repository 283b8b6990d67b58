#!/usr/bin/env python3
"""Bags as real robots record them, written by the PyPI `mcap-ros2-support` writer (not ours), and
CARMEN logs as public data sets print them, each turned into a grid by `placelearn grid`.

Usage: foreign_bags.py PLACELEARN_BINARY WORK_DIR

A robot drives and turns inside a rectangular room of known walls (x in [-2.03, 3.97], y in [-3.03, 1.97] in odom)
with a 360-beam laser. Each layout either builds a grid whose four walls lie within one cell of the truth
(read from the grid file, placed in the fixed frame by its provenance), or is refused with the message
the layout names. The exported OccupancyGrid (MCAP, read back with the `mcap` readers) and ROS map
(YAML + PGM) of a grid are checked to put a known wall cell at its known coordinate in the fixed frame.
Exits non-zero on the first failure.
"""
import json
import math
import os
import subprocess
import sys

from mcap.reader import make_reader
from mcap.writer import CompressionType
from mcap_ros2.decoder import DecoderFactory
from mcap_ros2.writer import Writer

X0, X1, Y0, Y1 = -2.03, 3.97, -3.03, 1.97  # room walls in odom, off the cell boundaries of the grid frame
SEP = "=" * 80 + "\n"
TIME = "MSG: builtin_interfaces/Time\nint32 sec\nuint32 nanosec\n"
HEADER = "MSG: std_msgs/Header\nbuiltin_interfaces/Time stamp\nstring frame_id\n"
VEC3 = "MSG: geometry_msgs/Vector3\nfloat64 x\nfloat64 y\nfloat64 z\n"
POINT = "MSG: geometry_msgs/Point\nfloat64 x\nfloat64 y\nfloat64 z\n"
QUAT = "MSG: geometry_msgs/Quaternion\nfloat64 x 0\nfloat64 y 0\nfloat64 z 0\nfloat64 w 1\n"


def msgdef(main, *deps):
    return main + "".join(SEP + d for d in deps)


LASER = msgdef(
    "std_msgs/Header header\nfloat32 angle_min\nfloat32 angle_max\nfloat32 angle_increment\n"
    "float32 time_increment\nfloat32 scan_time\nfloat32 range_min\nfloat32 range_max\n"
    "float32[] ranges\nfloat32[] intensities\n",
    HEADER,
    TIME,
)
TF = msgdef(
    "geometry_msgs/TransformStamped[] transforms\n",
    "MSG: geometry_msgs/TransformStamped\nstd_msgs/Header header\nstring child_frame_id\n"
    "geometry_msgs/Transform transform\n",
    HEADER,
    TIME,
    "MSG: geometry_msgs/Transform\ngeometry_msgs/Vector3 translation\ngeometry_msgs/Quaternion rotation\n",
    VEC3,
    QUAT,
)
ODOM = msgdef(
    "std_msgs/Header header\nstring child_frame_id\ngeometry_msgs/PoseWithCovariance pose\n"
    "geometry_msgs/TwistWithCovariance twist\n",
    HEADER,
    TIME,
    "MSG: geometry_msgs/PoseWithCovariance\ngeometry_msgs/Pose pose\nfloat64[36] covariance\n",
    "MSG: geometry_msgs/Pose\ngeometry_msgs/Point position\ngeometry_msgs/Quaternion orientation\n",
    POINT,
    QUAT,
    "MSG: geometry_msgs/TwistWithCovariance\ngeometry_msgs/Twist twist\nfloat64[36] covariance\n",
    "MSG: geometry_msgs/Twist\ngeometry_msgs/Vector3 linear\ngeometry_msgs/Vector3 angular\n",
    VEC3,
)
RANGE = msgdef(
    "uint8 ULTRASOUND=0\nuint8 INFRARED=1\nstd_msgs/Header header\nuint8 radiation_type\n"
    "float32 field_of_view\nfloat32 min_range\nfloat32 max_range\nfloat32 range\n",
    HEADER,
    TIME,
)
IMAGE = msgdef(
    "std_msgs/Header header\nuint32 height\nuint32 width\nstring encoding\nuint8 is_bigendian\n"
    "uint32 step\nuint8[] data\n",
    HEADER,
    TIME,
)

T0 = 1_700_000_000 * 10**9  # recordings are stamped with wall-clock time
DURATION_S = 4.0


def fail(msg):
    print(f"foreign_bags: FAIL: {msg}", file=sys.stderr)
    sys.exit(1)


def robot_at(t):
    """base_footprint in odom at t seconds: driving and turning fast (3 rad/s, so that a stamp 25 ms off turns the map by 4 degrees)."""
    return (0.5 + 0.3 * t, -0.5 + 0.1 * t, 0.3 + 3.0 * t)


def quat(roll=0.0, pitch=0.0, yaw=0.0):
    cr, sr = math.cos(roll / 2), math.sin(roll / 2)
    cp, sp = math.cos(pitch / 2), math.sin(pitch / 2)
    cy, sy = math.cos(yaw / 2), math.sin(yaw / 2)
    return {
        "x": sr * cp * cy - cr * sp * sy,
        "y": cr * sp * cy + sr * cp * sy,
        "z": cr * cp * sy - sr * sp * cy,
        "w": cr * cp * cy + sr * sp * sy,
    }


def stamp(ns):
    return {"sec": ns // 10**9, "nanosec": ns % 10**9}


def transform(parent, child, ns, x, y, z=0.0, roll=0.0, pitch=0.0, yaw=0.0):
    return {
        "header": {"stamp": stamp(ns), "frame_id": parent},
        "child_frame_id": child,
        "transform": {"translation": {"x": x, "y": y, "z": z}, "rotation": quat(roll, pitch, yaw)},
    }


def cast(x, y, heading):
    """Distance from (x, y) along heading to the room's walls."""
    dx, dy = math.cos(heading), math.sin(heading)
    best = math.inf
    if dx > 1e-12:
        best = min(best, (X1 - x) / dx)
    if dx < -1e-12:
        best = min(best, (X0 - x) / dx)
    if dy > 1e-12:
        best = min(best, (Y1 - y) / dy)
    if dy < -1e-12:
        best = min(best, (Y0 - y) / dy)
    return best


BEAMS = 360
INC = 2 * math.pi / BEAMS
MOUNT = (0.2, 0.0, 0.3)  # base_link -> laser


def laser_ranges(t, upside_down=False, odom_to_fixed=None):
    bx, by, byaw = robot_at(t)
    lx = bx + MOUNT[0] * math.cos(byaw)
    ly = by + MOUNT[0] * math.sin(byaw)
    out = []
    for i in range(BEAMS):
        a = -math.pi + i * INC
        # Upside down (roll pi), the beam at +a in the laser frame points at -a in the base frame.
        out.append(cast(lx, ly, byaw + (-a if upside_down else a)))
    return out


def write_bag(path, layout):
    """Writes one bag in `layout` (a dict of options) with the Python writer."""
    comp = {"zstd": CompressionType.ZSTD, "lz4": CompressionType.LZ4, "none": CompressionType.NONE}
    with open(path, "wb") as f:
        w = Writer(f, chunk_size=layout.get("chunk", 64 * 1024), compression=comp[layout.get("compression", "zstd")])
        s_tf = w.register_msgdef("tf2_msgs/msg/TFMessage", TF)
        s_laser = w.register_msgdef("sensor_msgs/msg/LaserScan", LASER)
        s_odom = w.register_msgdef("nav_msgs/msg/Odometry", ODOM)
        s_range = w.register_msgdef("sensor_msgs/msg/Range", RANGE)
        s_image = w.register_msgdef("sensor_msgs/msg/Image", IMAGE)
        events = []  # (log_time, topic, schema, message)
        mount = dict(x=MOUNT[0], y=MOUNT[1], z=MOUNT[2])
        mount.update(layout.get("mount", {}))
        statics = [
            transform("base_footprint", "base_link", T0, 0.0, 0.0, 0.1),
            transform("base_link", "laser", T0, **mount),
        ]
        if "map_from_odom" in layout:
            mx, my, myaw = layout["map_from_odom"]
            statics.append(transform("map", "odom", T0, mx, my, yaw=myaw))
        events.append((T0, "/tf_static", s_tf, {"transforms": statics}))
        tf_start = T0 + layout.get("tf_late_ns", 0)
        k = 0
        while True:
            ns = tf_start + k * 20_000_000  # 50 Hz
            t = (ns - T0) / 1e9
            if t > DURATION_S + 0.1:
                break
            x, y, yaw = robot_at(t)
            gap = layout.get("tf_gap_s")
            if gap and gap[0] < t < gap[1]:
                k += 1
                continue
            if layout.get("pose") == "odometry":
                odo = {
                    "header": {"stamp": stamp(ns), "frame_id": "odom"},
                    "child_frame_id": "base_footprint",
                    "pose": {"pose": {"position": {"x": x, "y": y, "z": 0.0}, "orientation": quat(yaw=yaw)},
                             "covariance": [0.0] * 36},
                    "twist": {"twist": {"linear": {"x": 0.3, "y": 0.0, "z": 0.0},
                                        "angular": {"x": 0.0, "y": 0.0, "z": 3.0}},
                              "covariance": [0.0] * 36},
                }
                events.append((ns, "/odom", s_odom, odo))
            else:
                tf = transform("odom", "base_footprint", ns, x, y, yaw=yaw)
                events.append((ns, "/tf", s_tf, {"transforms": [tf]}))
            k += 1
        delay = layout.get("log_delay_ns", 0)
        for j in range(int(DURATION_S * 10)):
            ns = T0 + j * 100_000_000  # 10 Hz
            t = j / 10.0
            ranges = laser_ranges(t, upside_down=layout.get("upside_down", False))
            range_max = layout.get("range_max", 12.0)
            if "garbage" in layout and j == 17:
                ranges[123] = layout["garbage"]
            codes = layout.get("no_return_codes")
            if codes:
                for b in range(0, BEAMS, 7):  # glass: no echo
                    ranges[b] = codes[(b // 7) % len(codes)]
            ranges = [r if r <= range_max else math.inf for r in ranges] if "garbage" not in layout else ranges
            scan = {
                "header": {"stamp": stamp(ns), "frame_id": "laser"},
                "angle_min": -math.pi, "angle_max": -math.pi + (BEAMS - 1) * INC, "angle_increment": INC,
                "time_increment": 0.0, "scan_time": 0.1, "range_min": 0.1, "range_max": range_max,
                "ranges": ranges, "intensities": [],
            }
            events.append((ns + delay, "/scan", s_laser, scan))
            if layout.get("ir"):
                ir = {"header": {"stamp": stamp(ns), "frame_id": "base_link"}, "radiation_type": 1,
                      "field_of_view": 0.1, "min_range": 0.3, "max_range": 0.3, "range": 0.3}
                events.append((ns, "/ir_bumper", s_range, ir))
            if layout.get("camera"):
                h, wd = layout["camera"]
                img = {"header": {"stamp": stamp(ns), "frame_id": "camera"}, "height": h, "width": wd,
                       "encoding": "rgb8", "is_bigendian": 0, "step": 3 * wd,
                       "data": os.urandom(3 * wd * h)}
                events.append((ns, "/camera/image_raw", s_image, img))
        events.sort(key=lambda e: e[0])
        for seq, (ns, topic, schema, msg) in enumerate(events):
            w.write_message(topic=topic, schema=schema, message=msg, log_time=ns, publish_time=ns, sequence=seq)
        w.finish()
    if "truncate" in layout:
        size = os.path.getsize(path)
        with open(path, "r+b") as f:
            f.truncate(int(size * layout["truncate"]))


def run(cmd):
    p = subprocess.run(cmd, capture_output=True, text=True)
    return p.returncode, p.stdout + p.stderr


def walls_in(frame_from_odom):
    """Sample points on the four walls (every 0.25 m, 0.4 m clear of corners) with the inward normal,
    in the fixed frame given by `frame_from_odom` (x, y, yaw)."""
    fx, fy, fyaw = frame_from_odom
    c, s = math.cos(fyaw), math.sin(fyaw)
    pts = []
    def add(x, y, nx, ny):
        pts.append((fx + c * x - s * y, fy + s * x + c * y, c * nx - s * ny, s * nx + c * ny))
    n = lambda a, b: [a + 0.4 + 0.25 * i for i in range(int((b - a - 0.8) / 0.25) + 1)]
    for x in n(X0, X1):
        add(x, Y0, 0, 1)
        add(x, Y1, 0, -1)
    for y in n(Y0, Y1):
        add(X0, y, 1, 0)
        add(X1, y, -1, 0)
    return pts


def check_walls(grid_path, frame_from_odom, want_frame, name):
    g = json.load(open(grid_path))
    if g.get("fixed_frame") != want_frame:
        fail(f"{name}: grid built in {g.get('fixed_frame')}, want {want_frame}")
    st = g["start_in_fixed"]
    cs, (ox, oy), rows, cols, p = g["cell_size_m"], g["origin_m"], g["rows"], g["cols"], g["probabilities"]

    def prob(x, y):  # a fixed-frame point's cell
        c = math.floor((x - st["x_m"] - ox) / cs)
        r = math.floor((y - st["y_m"] - oy) / cs)
        return p[r * cols + c] if 0 <= r < rows and 0 <= c < cols else 0.5

    pts = walls_in(frame_from_odom)
    hit = 0
    for x, y, nx, ny in pts:
        # Across the wall, four cells either side: the most occupied cell is within one of the truth.
        across = [(prob(x + k * cs * nx, y + k * cs * ny), -abs(k)) for k in range(-4, 5)]
        best_p, best_k = max(across)
        hit += best_p > 0.5 and best_k >= -1
    free = sum(1 for x, y, nx, ny in pts if prob(x + 0.5 * nx, y + 0.5 * ny) < 1 / 3)
    if hit < 0.9 * len(pts) or free < 0.9 * len(pts):
        fail(f"{name}: the wall is within a cell at {hit} of {len(pts)} points, free 0.5 m inside at {free}")
    return len(pts)


def check_export(binary, grid_path, work, frame_from_odom, want_frame, name):
    """The exported OccupancyGrid and ROS map put the walls at their coordinates in the fixed frame."""
    out = os.path.join(work, name + ".map.mcap")
    rc, text = run([binary, "export", grid_path, "--format", "mcap", "--out", out])
    if rc != 0:
        fail(f"{name}: export: {text}")
    g = json.load(open(grid_path))
    with open(out, "rb") as f:
        msgs = [o for _, c, _, o in make_reader(f, decoder_factories=[DecoderFactory()]).iter_decoded_messages() if c.topic == "/map"]
    m = msgs[0]
    if m.header.frame_id != want_frame:
        fail(f"{name}: OccupancyGrid frame {m.header.frame_id}, want {want_frame}")
    stamp_ns = m.header.stamp.sec * 10**9 + m.header.stamp.nanosec
    if stamp_ns != g["first_scan_stamp_ns"]:
        fail(f"{name}: OccupancyGrid stamped {stamp_ns}, first scan at {g['first_scan_stamp_ns']}")
    res, o = m.info.resolution, m.info.origin.position
    yaw = 2 * math.atan2(m.info.origin.orientation.z, m.info.origin.orientation.w)
    pts = walls_in(frame_from_odom)
    hits = 0
    for x, y, nx, ny in pts:
        best = -1
        for k in (-1, 0, 1):
            px, py = x + k * res * nx - o.x, y + k * res * ny - o.y
            gx = math.cos(-yaw) * px - math.sin(-yaw) * py
            gy = math.sin(-yaw) * px + math.cos(-yaw) * py
            c, r = math.floor(gx / res), math.floor(gy / res)
            if 0 <= r < m.info.height and 0 <= c < m.info.width:
                best = max(best, m.data[r * m.info.width + c])
        hits += best >= 65
    if hits < 0.9 * len(pts):
        fail(f"{name}: the exported OccupancyGrid has {hits} of {len(pts)} wall points occupied where they are")
    # The ROS map: YAML origin and PGM pixels (row 0 at the top).
    yaml_path = os.path.join(work, name + ".yaml")
    rc, text = run([binary, "export", grid_path, "--format", "ros-map", "--out", yaml_path])
    if rc != 0:
        fail(f"{name}: export ros-map: {text}")
    origin = None
    for line in open(yaml_path):
        if line.startswith("origin:"):
            origin = [float(v) for v in line.split("[")[1].split("]")[0].split(",")]
    pgm = open(yaml_path[:-5] + ".pgm", "rb").read()
    lines = [l for l in pgm.split(b"\n", 4)]
    wd, ht = (int(v) for v in lines[2].split())
    pixels = pgm[len(b"\n".join(lines[:4])) + 1 :]
    hits = 0
    for x, y, nx, ny in pts:
        ok = False
        for k in (-1, 0, 1):
            c = math.floor((x + k * res * nx - origin[0]) / res)
            r = math.floor((y + k * res * ny - origin[1]) / res)
            if 0 <= r < ht and 0 <= c < wd and pixels[(ht - 1 - r) * wd + c] == 0:
                ok = True
        hits += ok
    if hits < 0.9 * len(pts):
        fail(f"{name}: the exported ROS map has {hits} of {len(pts)} wall points occupied where they are")


LAYOUTS = [
    # name, bag layout, extra grid arguments, expected: ("walls", frame, frame_from_odom) or ("refused", text)
    ("nav2-zstd", {}, [], ("walls", "odom", (0, 0, 0))),
    ("lz4", {"compression": "lz4"}, [], ("walls", "odom", (0, 0, 0))),
    ("uncompressed", {"compression": "none"}, [], ("walls", "odom", (0, 0, 0))),
    ("map-frame", {"map_from_odom": (3.0, 1.0, 0.5)}, ["--fixed-frame", "map"], ("walls", "map", (3.0, 1.0, 0.5))),
    ("odometry", {"pose": "odometry"}, ["--pose-source", "odometry"], ("walls", "odom", (0, 0, 0))),
    # A driver that writes "no echo" as a fixed range below range_max (one value, or two neighbouring ones).
    ("no-return-code-50", {"no_return_codes": (50.0,), "range_max": 80.0}, [],
     ("walls", "odom", (0, 0, 0), "are 50.00 m, a spike at the top")),
    ("no-return-codes-51", {"no_return_codes": (51.05, 51.1), "range_max": 80.0}, [],
     ("walls", "odom", (0, 0, 0), "are 51.05 to 51.10 m, a spike at the top")),
    ("odometry-without-the-flag", {"pose": "odometry"}, [], ("refused", "try --pose-source odometry:/odom")),
    ("scan-7ms-before-tf", {"tf_late_ns": 7_000_000}, [], ("walls", "odom", (0, 0, 0))),
    ("scan-250ms-before-tf", {"tf_late_ns": 250_000_000}, [], ("walls", "odom", (0, 0, 0), "2 before the first pose")),
    ("scan-250ms-before-tf-strict", {"tf_late_ns": 250_000_000}, ["--strict"], ("refused", "before the first pose")),
    ("tf-dropout-2s", {"tf_gap_s": (1.0, 3.0)}, [], ("walls", "odom", (0, 0, 0), "19 in a gap between poses")),
    ("upside-down-laser", {"upside_down": True, "mount": {"roll": math.pi}}, [], ("walls", "odom", (0, 0, 0))),
    ("tilted-laser", {"mount": {"pitch": 0.5}}, [], ("refused", "tilted 28.6 degrees")),
    ("stamp-25ms-before-log-time", {"log_delay_ns": 25_000_000}, [], ("walls", "odom", (0, 0, 0))),
    ("fixed-distance-ir", {"ir": True}, [], ("walls", "odom", (0, 0, 0), "fixed-distance Range sensor")),
    ("truncated-80pc", {"truncate": 0.8, "chunk": 32 * 1024}, [], ("walls", "odom", (0, 0, 0), "truncated")),
    ("truncated-80pc-strict", {"truncate": 0.8, "chunk": 32 * 1024}, ["--strict"], ("refused", "truncated")),
    ("garbage-echo-beyond-range-max", {"garbage": 20_000.0}, [], ("walls", "odom", (0, 0, 0), "1 beyond range_max")),
    ("garbage-echo-within-range-max", {"garbage": 20_000.0, "range_max": 100_000.0}, [], ("refused", "scan 17 (stamp")),
    ("garbage-echo-capped", {"garbage": 20_000.0, "range_max": 100_000.0}, ["--max-range", "30"], ("walls", "odom", (0, 0, 0))),
    ("camera-topic", {"camera": (120, 160)}, ["--topic", "/scan"], ("walls", "odom", (0, 0, 0))),
    ("unknown-topic", {}, ["--topic", "/front_scan"], ("refused", "topic /front_scan is not a LaserScan or Range topic")),
    ("unknown-frame", {}, ["--fixed-frame", "world"], ("refused", "fixed frame 'world' is not in the log's transforms")),
]


def carmen_room(path, percent_g, no_return=None, param=True):
    """A CARMEN log of the room: 180 beams over 180 degrees, poses in the (corrected) map frame; every
    seventh beam reads `no_return` (a value, or a tuple of values taken in turn), given by a PARAM line
    when `param`."""
    codes = no_return if isinstance(no_return, tuple) else (no_return,)
    with open(path, "w") as f:
        if no_return and param:
            f.write(f"PARAM robot_front_laser_max {codes[0]} nohost 0\n")
        for j in range(int(DURATION_S * 10)):
            t = j / 10.0
            x, y, yaw = robot_at(t)
            ranges = []
            for b in range(180):
                a = -math.pi / 2 + b * math.pi / 179
                r = cast(x, y, yaw + a)
                if no_return and b % 7 == 0:
                    r = codes[(b // 7) % len(codes)]  # glass: no echo
                ranges.append(f"{r:.3f}")
            ts = 1134860000.0 + t
            tt = f"{ts:g}" if percent_g else f"{ts:.6f}"
            f.write(f"FLASER 180 {' '.join(ranges)} {x:.6f} {y:.6f} {yaw:.6f} {x:.6f} {y:.6f} {yaw:.6f} {tt} host {tt}\n")
            f.write(f"ODOM {x:.6f} {y:.6f} {yaw:.6f} 0 0 0 {tt} host {tt}\n")


def main(argv):
    if len(argv) != 3:
        fail(__doc__)
    binary, work = argv[1], argv[2]
    for name, layout, extra, want in LAYOUTS:
        bag = os.path.join(work, name + ".mcap")
        write_bag(bag, layout)
        grid = os.path.join(work, name + ".grid.json")
        rc, text = run([binary, "grid", bag, "--out", grid] + extra)
        if "panicked" in text:
            fail(f"{name}: panicked: {text}")
        if want[0] == "refused":
            if rc == 0 or want[1] not in text or len(text.strip().splitlines()) > 4:
                fail(f"{name}: want a refusal saying '{want[1]}', got (exit {rc}): {text}")
            if os.path.exists(grid):
                fail(f"{name}: refused but wrote {grid}")
            print(f"foreign_bags: {name}: refused: {text.strip().splitlines()[-1]}")
            continue
        if rc != 0:
            fail(f"{name}: grid failed: {text}")
        if len(want) > 3 and want[3] not in text:
            fail(f"{name}: want the output to say '{want[3]}': {text}")
        n = check_walls(grid, want[2], want[1], name)
        if name.startswith("no-return"):
            g = json.load(open(grid))
            extent = max(g["rows"], g["cols"]) * g["cell_size_m"]
            if extent > 10:
                fail(f"{name}: grid spans {extent:.1f} m: no-return readings were taken as echoes")
        if name in ("nav2-zstd", "map-frame"):
            check_export(binary, grid, work, want[2], want[1], name)
        print(f"foreign_bags: {name}: walls within a cell at {n} points: OK")
    # CARMEN: %g times (hundreds of lines share one), a no-return value of 50 given by PARAM, and no-return
    # values without a PARAM line (50.0; 51.05 and 51.1), found in the readings.
    carmen = (
        ("carmen-percent-g", True, None, True, None),
        ("carmen-no-return-50", False, 50, True, None),
        ("carmen-no-param-50", False, 50.0, False, "are 50.00 m, a spike at the top"),
        ("carmen-no-param-51", False, (51.05, 51.1), False, "are 51.05 to 51.10 m, a spike at the top"),
    )
    for name, percent_g, no_return, param, says in carmen:
        log = os.path.join(work, name + ".log")
        carmen_room(log, percent_g, no_return, param)
        bag = os.path.join(work, name + "-corrected.mcap")
        rc, text = run([binary, "import", "carmen", log, "--pose-frame", "map", "--out", bag])
        if rc != 0:
            fail(f"{name}: import: {text}")
        if percent_g and "spread evenly" not in text:
            fail(f"{name}: import does not say the times were spread: {text}")
        if says and says not in text:
            fail(f"{name}: import does not say '{says}': {text}")
        grid = os.path.join(work, name + ".grid.json")
        rc, text = run([binary, "grid", bag, "--out", grid])
        if rc != 0:
            fail(f"{name}: grid: {text}")
        n = check_walls(grid, (0, 0, 0), "map", name)
        g = json.load(open(grid))
        extent = max(g["rows"], g["cols"]) * g["cell_size_m"]
        if extent > 10:
            fail(f"{name}: grid spans {extent:.1f} m: no-return readings were taken as echoes")
        print(f"foreign_bags: {name}: walls within a cell at {n} points, grid spans {extent:.1f} m: OK")
    print("foreign_bags: OK")


if __name__ == "__main__":
    main(sys.argv)
