"""Reads a `seafuse convert --ros2` file back with rosbags (an independent
ROS 2 bag reader and CDR deserialiser, with the standard message
definitions of ROS 2 Humble, not the file's own), message by message
against the seafuse log it came from (read with the mcap package):
counts per topic, log times, and the values.

Usage: python3 check_ros2.py SOURCE.mcap CONVERTED.mcap ; prints a JSON
summary."""

import base64
import json
import math
import sys

import numpy as np
from mcap.reader import make_reader
from rosbags.rosbag2 import Reader
from rosbags.typesys import Stores, get_types_from_msg, get_typestore

F32_TOL_M = 2e-3  # f32 at under 10 km from the mission origin


def fail(msg):
    raise SystemExit(f"check_ros2: {msg}")


def source_messages(path):
    out = {}
    with open(path, "rb") as f:
        for schema, channel, m in make_reader(f).iter_messages(log_time_order=False):
            out.setdefault(channel.topic, []).append((m.log_time, schema.name, m.data))
    return out


def converted_messages(path, store):
    out, types = {}, {}
    with Reader(path) as reader:
        for c in reader.connections:
            types[c.topic] = c.msgtype
            # The file's own definitions must parse as ROS 2 message text.
            get_types_from_msg(c.msgdef.data, c.msgtype)
        for conn, t, raw in reader.messages():
            out.setdefault(conn.topic, []).append((t, store.deserialize_cdr(raw, conn.msgtype)))
    return out, types


def points(msg):
    names = [f.name for f in msg.fields]
    fmt = {7: "<f4", 4: "<u2"}
    dtype = np.dtype({
        "names": names,
        "formats": [fmt[f.datatype] for f in msg.fields],
        "offsets": [f.offset for f in msg.fields],
        "itemsize": msg.point_step,
    })
    return np.frombuffer(bytes(msg.data), dtype=dtype)


def close(a, b, what):
    a, b = np.asarray(a, dtype=float), np.asarray(b, dtype=float)
    if a.shape != b.shape:
        fail(f"{what}: {a.shape} values against {b.shape}")
    both_nan = np.isnan(a) & np.isnan(b)
    err = np.abs(a - b)[~both_nan]
    if err.size and float(err.max()) > F32_TOL_M:
        fail(f"{what}: off by {float(err.max())}")


def same(got, want):
    """Equal, but for one ulp where the log holds the value only as a JSON
    number: serde_json's default float parsing (no `float_roundtrip`) is
    not always correctly rounded. Exact values (`seafuse_*` strings, point
    data) are compared bit for bit elsewhere."""
    return len(got) == len(want) and all(
        a == b or abs(a - b) <= math.ulp(b) for a, b in zip(got, want))


def stamp(h):
    return h.sec * 1_000_000_000 + h.nanosec


def main(source_path, converted_path):
    store = get_typestore(Stores.ROS2_HUMBLE)
    src = source_messages(source_path)
    dst, types = converted_messages(converted_path, store)
    counts = {t: len(v) for t, v in src.items()}
    if counts != {t: len(v) for t, v in dst.items()}:
        fail(f"counts differ: {counts} against {({t: len(v) for t, v in dst.items()})}")
    origin = None
    for _, _, data in src.get("/tf", []):
        for t in json.loads(data)["transforms"]:
            if t["child_frame_id"] == "mission":
                origin = (t["translation"]["x"], t["translation"]["y"])
                break
        if origin:
            break
    placed = {"/mbes/swath", "/mbes/fused", "/nav/pose"} & set(src)
    if origin is None and placed:
        fail(f"{sorted(placed)} but no mission frame on /tf")
    ox, oy = origin or (0.0, 0.0)
    checked = {}
    for topic, pairs in src.items():
        for (log_time, schema, data), (t, msg) in zip(pairs, dst[topic]):
            if t != log_time:
                fail(f"{topic}: log time {t} against {log_time}")
            kind = types[topic]
            if topic.startswith("/raw/"):
                # seafuse.RawBytes: field 1 (bytes) is first, length-prefixed.
                n, i, shift = 0, 1, 0
                while True:
                    b = data[i]
                    n |= (b & 0x7F) << shift
                    i += 1
                    shift += 7
                    if b < 0x80:
                        break
                if bytes(msg.data) != data[i:i + n]:
                    fail(f"{topic}: raw bytes differ at {log_time}")
            elif topic == "/mbes/swath":
                s = json.loads(data)
                raw = base64.b64decode(s["data"])
                pts = np.frombuffer(raw, dtype=np.dtype({
                    "names": ["e", "n", "d", "u", "beam", "flags"],
                    "formats": ["<f8", "<f8", "<f8", "<f4", "<u2", "<u2"],
                    "offsets": [12, 20, 28, 56, 64, 66], "itemsize": s["point_stride"]}))
                p = points(msg)
                if msg.header.frame_id != "mission" or stamp(msg.header.stamp) != s["seafuse_swath"]["time_utc_ns"]:
                    fail(f"{topic}: header {msg.header}")
                close(p["x"], pts["e"] - ox, f"{topic} x")
                close(p["y"], pts["n"] - oy, f"{topic} y")
                close(p["z"], -pts["d"], f"{topic} z")
                if not (np.array_equal(p["uncertainty"], pts["u"]) and np.array_equal(p["beam"], pts["beam"])
                        and np.array_equal(p["flags"], pts["flags"])):
                    fail(f"{topic}: attributes differ at {log_time}")
            elif topic == "/mbes/fused":
                s = json.loads(data)
                raw = base64.b64decode(s["data"])
                pts = np.frombuffer(raw, dtype=np.dtype({
                    "names": ["x", "y", "z", "dist", "beam", "flags"],
                    "formats": ["<f4", "<f4", "<f4", "<f4", "<u2", "<u2"],
                    "offsets": [0, 4, 8, 24, 32, 34], "itemsize": s["point_stride"]}))
                pos = s["pose"]["position"]
                p = points(msg)
                local = {k: pts[k].astype(np.float64) for k in "xyz"}
                close(p["x"], local["x"] + pos["x"] - ox, f"{topic} x")
                close(p["y"], local["y"] + pos["y"] - oy, f"{topic} y")
                close(p["z"], local["z"] + pos["z"], f"{topic} z")
                close(p["model_distance"], pts["dist"], f"{topic} model_distance")
                if not (np.array_equal(p["beam"], pts["beam"]) and np.array_equal(p["flags"], pts["flags"])):
                    fail(f"{topic}: attributes differ at {log_time}")
            elif topic == "/nav/pose":
                s = json.loads(data)
                e = s["seafuse_pose"]
                want = [float(e["easting"]) - ox, float(e["northing"]) - oy, -float(e["depth"])]
                got = [msg.pose.position.x, msg.pose.position.y, msg.pose.position.z]
                q = s["pose"]["orientation"]
                if got != want or not same([msg.pose.orientation.x, msg.pose.orientation.y,
                                            msg.pose.orientation.z, msg.pose.orientation.w],
                                           [q["x"], q["y"], q["z"], q["w"]]):
                    fail(f"{topic}: {got} against {want}")
            elif topic == "/nav/fix":
                s = json.loads(data)
                e = s["seafuse_fix"]
                alt = float(e["altitude_m"])
                if (msg.latitude, msg.longitude) != (float(e["latitude_deg"]), float(e["longitude_deg"])):
                    fail(f"{topic}: position differs at {log_time}")
                if not (msg.altitude == alt or (math.isnan(alt) and math.isnan(msg.altitude))):
                    fail(f"{topic}: altitude {msg.altitude} against {alt}")
                if list(msg.position_covariance) != s["position_covariance"] or \
                        msg.position_covariance_type != s["position_covariance_type"]:
                    fail(f"{topic}: covariance differs")
                if msg.header.frame_id != s["frame_id"]:
                    fail(f"{topic}: frame {msg.header.frame_id}")
            elif topic in ("/tf", "/model/tf"):
                s = json.loads(data)["transforms"]
                if len(s) != len(msg.transforms):
                    fail(f"{topic}: {len(msg.transforms)} transforms against {len(s)}")
                for a, b in zip(s, msg.transforms):
                    tr, r = b.transform.translation, b.transform.rotation
                    if (b.header.frame_id, b.child_frame_id) != (a["parent_frame_id"], a["child_frame_id"]) \
                            or not same([tr.x, tr.y, tr.z], [a["translation"][k] for k in "xyz"]) \
                            or not same([r.x, r.y, r.z, r.w], [a["rotation"][k] for k in "xyzw"]):
                        fail(f"{topic}: transform differs at {log_time}")
            elif topic == "/nav/track":
                s = json.loads(data)
                if len(s["poses"]) != len(msg.poses):
                    fail(f"{topic}: {len(msg.poses)} poses against {len(s['poses'])}")
                for a, b in zip(s["poses"], msg.poses):
                    if not same([b.pose.position.x, b.pose.position.y, b.pose.position.z],
                                [a["position"][k] for k in "xyz"]):
                        fail(f"{topic}: pose differs at {log_time}")
            elif topic == "/log":
                s = json.loads(data)
                if (msg.level, msg.name, msg.msg) != (s["level"] * 10, s["name"], s["message"]):
                    fail(f"{topic}: {msg} against {s}")
            elif topic == "/health":
                s = json.loads(data)
                status = {st.name: st for st in msg.status}
                for sensor in s["sensors"]:
                    st = status[f"seafuse/sensor/{sensor['name']}"]
                    if st.level != (0 if sensor["connected"] else 1):
                        fail(f"{topic}: {sensor['name']} level {st.level}")
                graph = s["registration"].get("graph")
                if graph is not None:
                    kv = {v.key: v.value for v in status["seafuse/registration/graph"].values}
                    for k in ("submaps", "closures_accepted", "closures_rejected", "bytes"):
                        if kv[k] != str(graph[k]):
                            fail(f"{topic}: graph {k} {kv[k]} against {graph[k]}")
                elif "seafuse/registration/graph" in status:
                    fail(f"{topic}: a graph status without a graph")
                pipeline = {kv.key: kv.value for kv in status["seafuse/pipeline"].values}
                for k in ("pings", "soundings", "heartbeat"):
                    if pipeline[k] != str(s["pipeline"][k]):
                        fail(f"{topic}: pipeline {k} {pipeline[k]} against {s['pipeline'][k]}")
                if stamp(msg.header.stamp) != log_time:
                    fail(f"{topic}: stamp")
            elif kind == "std_msgs/msg/String":
                if msg.data != data.decode():
                    fail(f"{topic}: text differs at {log_time}")
            else:
                fail(f"{topic}: no check for {kind}")
            checked[topic] = checked.get(topic, 0) + 1
    print(json.dumps({"messages": counts, "types": types, "checked": checked}))


if __name__ == "__main__":
    main(sys.argv[1], sys.argv[2])
