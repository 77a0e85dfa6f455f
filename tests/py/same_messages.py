"""Whether two MCAP files hold the same messages: per topic, the same
log times and bytes in the same order, and the same schema (name,
encoding, text) and message encoding. Read with the mcap package only.

Usage: python3 same_messages.py A.mcap B.mcap ; prints a JSON summary
(messages per topic), or fails naming the first difference."""

import json
import sys

from mcap.reader import make_reader


def messages(path):
    out, channels = {}, {}
    with open(path, "rb") as f:
        reader = make_reader(f)
        profile = reader.get_header().profile
        for schema, channel, m in reader.iter_messages(log_time_order=False):
            channels[channel.topic] = (schema.name, schema.encoding, bytes(schema.data),
                                       channel.message_encoding)
            out.setdefault(channel.topic, []).append((m.log_time, m.publish_time, bytes(m.data)))
    return profile, channels, out


def main(a, b):
    pa, ca, ma = messages(a)
    pb, cb, mb = messages(b)
    if pa != pb:
        raise SystemExit(f"same_messages: profile {pa!r} against {pb!r}")
    if ca != cb:
        diff = sorted(t for t in set(ca) | set(cb) if ca.get(t) != cb.get(t))
        raise SystemExit(f"same_messages: channels differ: {diff}")
    for topic in sorted(set(ma) | set(mb)):
        x, y = ma.get(topic, []), mb.get(topic, [])
        if len(x) != len(y):
            raise SystemExit(f"same_messages: {topic}: {len(x)} messages against {len(y)}")
        for i, (p, q) in enumerate(zip(x, y)):
            if p != q:
                raise SystemExit(f"same_messages: {topic}: message {i} differs")
    print(json.dumps({"profile": pa, "messages": {t: len(v) for t, v in ma.items()}}))


if __name__ == "__main__":
    main(*sys.argv[1:3])
