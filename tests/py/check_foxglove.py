"""Decodes every message of every topic of seafuse MCAP logs by the schema
its channel declares, independently of seafuse's own reader:

- protobuf channels through their FileDescriptorSet (google.protobuf),
  which must re-serialise to the same bytes;
- JSON channels against their JSON Schema (jsonschema), which must
  describe the message's fields (no bare {"type": "object"});
- point clouds: the fields Foxglove places points by (x, y, z) are
  FLOAT32 and local (under 10 km from the cloud's pose), never FLOAT64
  (the PG model on /model/points too; points are counted per topic);
- grids (foxglove.Grid): FLOAT32 cells that fill the data; the coverage
  grid's cells give its summary's footprint, covered cells and soundings,
  the change grid's its judged and changed cells;
- the frame tree: every frame any message names is connected by /tf;
- the configuration is in a `seafuse.config` metadata record;
- a file's `seafuse.totals` record, when it has one, counts its swaths,
  their soundings and its corrections, and lists the corrections.

Usage: python3 check_foxglove.py LOG.mcap... ; prints a JSON summary
(messages per topic, frames, the largest local coordinate)."""

import base64
import json
import sys
import tomllib

import jsonschema
import numpy as np
from google.protobuf import descriptor_pb2, descriptor_pool, message_factory
from mcap.reader import make_reader

FLOAT32, FLOAT64 = 7, 8
LOCAL_LIMIT_M = 10_000.0
NUMPY = {1: "u1", 2: "i1", 3: "u2", 4: "i2", 5: "u4", 6: "i4", 7: "f4", 8: "f8"}


def fail(msg):
    raise SystemExit(f"check_foxglove: {msg}")


def protobuf_class(schema):
    fds = descriptor_pb2.FileDescriptorSet.FromString(schema.data)
    pool = descriptor_pool.DescriptorPool()
    for f in fds.file:
        pool.Add(f)
    return message_factory.GetMessageClass(pool.FindMessageTypeByName(schema.name))


def check_cloud(topic, msg, stats):
    fields = {f["name"]: f for f in msg["fields"]}
    for axis in "xyz":
        if axis not in fields:
            fail(f"{topic}: point field {axis} missing")
        if fields[axis]["type"] != FLOAT32:
            fail(f"{topic}: point field {axis} is type {fields[axis]['type']}, not FLOAT32")
    data = base64.b64decode(msg["data"])
    stride = msg["point_stride"]
    if len(data) % stride:
        fail(f"{topic}: {len(data)} bytes of points, stride {stride}")
    if not data:
        return
    dtype = np.dtype({
        "names": list(fields),
        "formats": ["<" + NUMPY[f["type"]] for f in fields.values()],
        "offsets": [f["offset"] for f in fields.values()],
        "itemsize": stride,
    })
    pts = np.frombuffer(data, dtype=dtype)
    for axis in "xyz":
        v = pts[axis][np.isfinite(pts[axis])]
        if v.size:
            m = float(np.max(np.abs(v)))
            stats["largest_local_m"] = max(stats["largest_local_m"], m)
            if m > LOCAL_LIMIT_M:
                fail(f"{topic}: |{axis}| up to {m} m from the pose: not a local frame")
    for name, f in fields.items():
        if f["type"] == FLOAT64 and name in "xyz":
            fail(f"{topic}: {name} is FLOAT64")
    stats["cloud_points"] += len(pts)
    stats["points"][topic] = stats["points"].get(topic, 0) + len(pts)


def grid_cells(topic, msg):
    names = [f["name"] for f in msg["fields"]]
    for f in msg["fields"]:
        if f["type"] != FLOAT32:
            fail(f"{topic}: grid field {f['name']} is type {f['type']}, not FLOAT32")
    data = base64.b64decode(msg["data"])
    cols, stride = msg["column_count"], msg["cell_stride"]
    if stride != 4 * len(names) or msg["row_stride"] != cols * stride or len(data) % msg["row_stride"]:
        fail(f"{topic}: {len(data)} bytes, {cols} columns, strides {stride}/{msg['row_stride']}")
    cells = np.frombuffer(data, dtype="<f4").reshape(-1, len(names))
    return {n: cells[:, k] for k, n in enumerate(names)}


def check_grid(topic, msg, stats):
    """Cells against what the grid's summary says of them, which they
    determine exactly (counts are whole numbers, exact in f32); coverage
    counts never shrink. Nothing against the modem summaries: their
    coverage counts each swath where the correction in force puts it, the
    grid where the navigation does; change comes from the fused swaths.
    A coarsened change grid's summary counts the cells it holds."""
    cells, s = grid_cells(topic, msg), msg["seafuse_grid"]
    if topic == "/coverage/grid":
        v = cells["soundings"]
        inside = v[np.isfinite(v)]
        covered = int(np.sum(inside >= s["min_soundings"]))
        soundings = int(np.sum(inside.astype(np.int64)))
        got = (inside.size, covered, soundings)
        if got != (s["footprint_cells"], s["covered_cells"], s["soundings"]):
            fail(f"{topic}: {got} cells, covered, soundings; summary {s}")
        last = stats.pop("_coverage", None)
        if last is not None and (last.shape != v.shape or np.any(np.nan_to_num(v) < np.nan_to_num(last))):
            fail(f"{topic}: the footprint changed or a cell's sounding count went down")
        stats["_coverage"] = v
        stats["coverage_grids"] += 1
        stats["covered_cells"] = covered
        stats["coverage_soundings"] = soundings
    elif topic == "/change/grid":
        changed = int(np.nansum(cells["changed"]))
        judged = int(np.sum(np.isfinite(cells["mean_m"])))
        if (judged, changed) != (s["cells"], s["changed_cells"]):
            fail(f"{topic}: {judged} judged, {changed} changed; summary {s}")
        stats["change_grids"] += 1
        stats["changed_cells"] = changed
        stats["judged_cells"] = judged


def check_fix(msg):
    if msg["altitude"] is None and msg["position_covariance_type"] == 3:
        fail("/nav/fix: unknown altitude with a known covariance")


def main(paths):
    counts, frames, edges = {}, set(), set()
    stats = {"largest_local_m": 0.0, "cloud_points": 0, "coverage_grids": 0, "change_grids": 0,
             "points": {}}
    config_records = 0
    for path in paths:
        with open(path, "rb") as f:
            reader = make_reader(f)
            validators, protos = {}, {}
            totals = None
            for meta in reader.iter_metadata():
                if meta.name == "seafuse.config":
                    tomllib.loads(meta.metadata["seafused.toml"])
                    config_records += 1
                elif meta.name == "seafuse.totals":
                    totals = meta.metadata
            f.seek(0)
            reader = make_reader(f)
            swaths, soundings, corrections = 0, 0, []
            for schema, channel, message in reader.iter_messages():
                topic = channel.topic
                counts[topic] = counts.get(topic, 0) + 1
                if topic == "/mbes/swath":
                    m = json.loads(message.data)
                    swaths += 1
                    soundings += len(base64.b64decode(m["data"])) // m["point_stride"]
                elif topic == "/registration/correction":
                    corrections.append(json.loads(message.data))
                if schema.encoding == "protobuf":
                    if schema.id not in protos:
                        protos[schema.id] = protobuf_class(schema)
                    decoded = protos[schema.id].FromString(message.data)
                    if decoded.SerializeToString() != message.data:
                        fail(f"{topic}: protobuf message does not re-serialise to its bytes")
                    continue
                if schema.encoding != "jsonschema" or channel.message_encoding != "json":
                    fail(f"{topic}: schema encoding {schema.encoding!r}, {channel.message_encoding!r}")
                if schema.id not in validators:
                    s = json.loads(schema.data)
                    if not s.get("properties"):
                        fail(f"{topic}: schema {schema.name} describes no fields: {s}")
                    validators[schema.id] = jsonschema.Draft202012Validator(s)
                msg = json.loads(message.data)
                errors = list(validators[schema.id].iter_errors(msg))
                if errors:
                    fail(f"{topic} ({schema.name}): {errors[0].message} at {list(errors[0].path)}")
                if isinstance(msg.get("frame_id"), str):
                    frames.add(msg["frame_id"])
                if schema.name == "foxglove.PointCloud":
                    check_cloud(topic, msg, stats)
                elif schema.name == "foxglove.Grid":
                    check_grid(topic, msg, stats)
                elif schema.name == "foxglove.LocationFix":
                    check_fix(msg)
                elif schema.name == "foxglove.FrameTransforms":
                    for t in msg["transforms"]:
                        edges.add((t["parent_frame_id"], t["child_frame_id"]))
            if totals is not None:
                got = (int(totals["swaths"]), int(totals["soundings"]), json.loads(totals["corrections"]))
                if got != (swaths, soundings, corrections):
                    fail(f"{path}: seafuse.totals {got[:2]} and {len(got[2])} corrections; "
                         f"the file {swaths, soundings} and {len(corrections)}")
                stats["totals_records"] = stats.get("totals_records", 0) + 1
    if config_records != len(paths):
        fail(f"{config_records} seafuse.config records in {len(paths)} files")
    named = set(frames)
    for p, c in edges:
        named.update((p, c))
    # Connected: every frame reaches every other through the tree's edges.
    if named:
        adjacent = {f: set() for f in named}
        for p, c in edges:
            adjacent[p].add(c)
            adjacent[c].add(p)
        start = next(iter(sorted(named)))
        seen, todo = {start}, [start]
        while todo:
            for n in adjacent[todo.pop()]:
                if n not in seen:
                    seen.add(n)
                    todo.append(n)
        if seen != named:
            fail(f"frames not connected to the tree: {sorted(named - seen)} (edges {sorted(edges)})")
    stats.pop("_coverage", None)
    print(json.dumps({"messages": counts, "frames": sorted(named), **stats}))


if __name__ == "__main__":
    main(sys.argv[1:])
