#!/usr/bin/env python3
"""Writes the seed corpus of the log, model, config, health and processor
targets from real bytes: a processed seafuse log (the demo's, `seafuse demo`
writes it under its output directory), the repository's configuration
files and point clouds written by the mcap and laspy-free standard library.

    python3 daemon/fuzz/make_seeds.py <processed-log.mcap>

The sensor-stream targets (s7k_*, nmea, pd0, pd6, can) keep hand-made seeds.
Needs the `mcap` package (pip install mcap zstandard lz4).
"""

import struct
import sys
from pathlib import Path

from mcap.reader import make_reader
from mcap.writer import CompressionType, Writer

HERE = Path(__file__).resolve().parent
ROOT = HERE.parent.parent
SEEDS = HERE / "seeds"
# Order of the `log_message` target's decoder table (first byte).
DECODERS = ["/raw/", "/mbes/swath", "/nav/pose", "/nav/fix", "/log", "/registration/correction"]
# Order of the `processor` target's inputs.
INPUTS = ["/raw/sonar", None, "/raw/ins", "/raw/dvl", None, "/raw/pps"]


def seed(target, name, data):
    d = SEEDS / target
    d.mkdir(parents=True, exist_ok=True)
    (d / name).write_bytes(data)


def raw_payload(message):
    """Field 1 (the bytes) of a seafuse.RawBytes protobuf message."""
    pos = 0
    while pos < len(message):
        key = message[pos]
        pos += 1
        length = shift = 0
        while True:
            b = message[pos]
            pos += 1
            length |= (b & 0x7F) << shift
            shift += 7
            if b < 0x80:
                break
        if key == 0x0A:
            return message[pos : pos + length]
        pos += length
    return b""


def pick(log, per_topic=6, max_size=24_000):
    kept = {}
    with open(log, "rb") as f:
        for schema, channel, message in make_reader(f).iter_messages():
            got = kept.setdefault(channel.topic, (schema, channel, []))
            if len(got[2]) < per_topic and len(message.data) <= max_size:
                got[2].append(message)
            if all(len(v[2]) >= per_topic for v in kept.values()) and len(kept) >= 10:
                break
    return kept


def small_log(kept, compression, topics=None, metadata=None):
    from io import BytesIO

    out = BytesIO()
    w = Writer(out, compression=compression, chunk_size=16 * 1024)
    w.start(profile="", library="seafuse fuzz seeds")
    for topic, (schema, channel, messages) in sorted(kept.items()):
        if topics and not any(topic.startswith(t) for t in topics):
            continue
        sid = w.register_schema(schema.name, schema.encoding, schema.data) if schema else 0
        cid = w.register_channel(topic, channel.message_encoding, sid, channel.metadata)
        for m in messages[:3]:
            w.add_message(cid, m.log_time, m.data, m.publish_time, m.sequence)
    for name, data in (metadata or {}).items():
        w.add_metadata(name, data)
    w.finish()
    return out.getvalue()


def source_totals(path):
    """The `seafuse.totals` record of the source log, if it has one."""
    with open(path, "rb") as f:
        for m in make_reader(f).iter_metadata():
            if m.name == "seafuse.totals":
                return dict(m.metadata)
    return None


def main():
    kept = pick(sys.argv[1])
    for i, prefix in enumerate(DECODERS):
        n = 0
        for topic, (_, _, messages) in sorted(kept.items()):
            if topic.startswith(prefix):
                for m in messages[:3]:
                    seed("log_message", f"{topic.strip('/').replace('/', '-')}-{n}", bytes([i]) + m.data)
                    n += 1
    nav = ["/nav", "/registration", "/log"]
    for name, comp in [("zstd", CompressionType.ZSTD), ("lz4", CompressionType.LZ4), ("none", CompressionType.NONE)]:
        whole = small_log(kept, comp, nav)
        for target in ["mcap_read", "recover"]:
            seed(target, f"log-{name}", whole)
            seed(target, f"log-{name}-cut", whole[: len(whole) * 2 // 3])
    # A file's totals record, as the writer ends a file with it: the
    # source log's own, its corrections cut to the messages kept.
    totals = source_totals(sys.argv[1])
    if totals is not None:
        corrections = kept.get("/registration/correction", (None, None, []))[2][:3]
        totals["corrections"] = "[" + ",".join(m.data.decode() for m in corrections) + "]"
        whole = small_log(kept, CompressionType.ZSTD, nav + ["/mbes/swath"], {"seafuse.totals": totals})
        seed("totals", "log-with-totals", whole)
        seed("totals", "log-with-totals-cut", whole[: len(whole) - 40])
    seed("totals", "log-without-totals", small_log(kept, CompressionType.ZSTD, nav))
    with_raw = small_log(kept, CompressionType.ZSTD, nav + ["/raw/ins", "/raw/pps"])
    seed("mcap_read", "log-raw", with_raw)
    # The processor: [sensor, length, arrival step] then the bytes, per chunk.
    frames = []
    for sensor, topic in enumerate(INPUTS):
        if topic and topic in kept:
            for m in kept[topic][2][:3]:
                payload = raw_payload(m.data)
                for i in range(0, len(payload), 255):
                    part = payload[i : i + 255]
                    frames.append(bytes([sensor, len(part), 10]) + part)
    seed("processor", "demo-sensors", b"".join(frames[:400]))
    # Models: PLY ASCII and binary, XYZ, and LAS 1.2 (first byte picks the reader).
    pts = [(456123.25 + i * 0.1, 3987654.5 - i * 0.05, -57.0 + i * 0.01) for i in range(40)]
    head = "ply\nformat {} 1.0\ncomment seed\nelement vertex {}\nproperty double x\nproperty double y\nproperty double z\nproperty uchar red\nproperty uchar green\nproperty uchar blue\nelement face 1\nproperty list uchar int vertex_indices\nend_header\n"
    ascii_body = "".join(f"{x} {y} {z} 10 20 30\n" for x, y, z in pts) + "3 0 1 2\n"
    seed("cloud", "ply-ascii", b"\x00" + head.format("ascii", len(pts)).encode() + ascii_body.encode())
    binary = b"".join(struct.pack("<dddBBB", x, y, z, 10, 20, 30) for x, y, z in pts) + struct.pack("<Biii", 3, 0, 1, 2)
    seed("cloud", "ply-binary", b"\x00" + head.format("binary_little_endian", len(pts)).encode() + binary)
    seed("cloud", "xyz", b"\x01" + "x,y,z,r,g,b\n".encode() + "".join(f"{x},{y},{z},1,2,3\n" for x, y, z in pts).encode())
    seed("cloud", "las12", b"\x02" + las12(pts))
    for path in sorted((ROOT / "deploy").glob("*.toml")) + sorted((ROOT / "config").rglob("*.toml")):
        if path.name != "Cargo.toml":
            seed("config_toml", path.name, path.read_bytes())
    for i, line in enumerate([b'{"request":"status"}', b'{"request":"health"}', b'{"request":"version"}', b'{"request":"nope"}', b'{"request":1}', b"status"]):
        seed("health_request", f"line-{i}", line)


def las12(pts):
    """A LAS 1.2 point format 0 file with millimetre scale."""
    n = len(pts)
    scale = 0.001
    off = [round(sum(p[k] for p in pts) / n) for k in range(3)]
    h = bytearray(227)
    h[0:4] = b"LASF"
    h[24], h[25] = 1, 2
    h[26:58] = b"seafuse seeds".ljust(32, b"\0")
    struct.pack_into("<HIIBHI", h, 94, 227, 227, 0, 0, 20, n)
    struct.pack_into("<3d3d", h, 131, scale, scale, scale, *off)
    for k in range(3):
        vals = [p[k] for p in pts]
        struct.pack_into("<dd", h, 179 + 16 * k, max(vals), min(vals))
    body = b"".join(
        struct.pack("<iiiHBBbBH", *(round((p[k] - off[k]) / scale) for k in range(3)), 0, 1, 2, 0, 0, 0) for p in pts
    )
    return bytes(h) + body


if __name__ == "__main__":
    main()
