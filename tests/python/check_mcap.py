#!/usr/bin/env python3
"""Independent check of a mountnet drive MCAP with the official `mcap` package.

Usage: python3 tests/python/check_mcap.py FILE.mcap
Prints a JSON summary: {"count", "first_t_ns", "last_t_ns", "sum_acc_z", "license"}.
Exits 2 when the `mcap` package is missing, 1 when the file is not as expected.
Needs: pip install mcap zstandard
"""
import json
import sys

try:
    from mcap.reader import make_reader
except ImportError:
    print("the Python 'mcap' package is missing: pip install mcap zstandard", file=sys.stderr)
    sys.exit(2)

TOPIC = "/imu/raw"


def fail(msg):
    print(f"check_mcap: {msg}", file=sys.stderr)
    sys.exit(1)


def main(path):
    with open(path, "rb") as f:
        reader = make_reader(f)
        count, first, last, sum_acc_z = 0, None, None, 0.0
        # File order, not log-time order: timestamps may repeat or go backwards.
        for schema, channel, message in reader.iter_messages(log_time_order=False):
            if channel.topic != TOPIC:
                continue
            if channel.message_encoding != "json":
                fail(f"message encoding {channel.message_encoding!r}, expected 'json'")
            if schema is None or schema.encoding != "jsonschema":
                fail("schema encoding is not 'jsonschema'")
            json.loads(schema.data)
            m = json.loads(message.data)
            for key in ("t_ns", "seq", "acc", "gyro", "flags"):
                if key not in m:
                    fail(f"message {count} has no {key!r}")
            if len(m["acc"]) != 3 or len(m["gyro"]) != 3:
                fail(f"message {count}: acc and gyro must have 3 values")
            if m["t_ns"] != message.log_time or m["t_ns"] != message.publish_time:
                fail(f"message {count}: t_ns differs from log/publish time")
            if first is None:
                first = m["t_ns"]
            last = m["t_ns"]
            sum_acc_z += m["acc"][2]
            count += 1
        if count == 0:
            fail(f"no messages on {TOPIC}")
        drive = [md for md in reader.iter_metadata() if md.name == "drive"]
        if not drive:
            fail("no 'drive' metadata record")
        license_ = drive[0].metadata.get("license", "")
        if not license_:
            fail("the 'drive' metadata record has no license")
    print(json.dumps({
        "count": count,
        "first_t_ns": first,
        "last_t_ns": last,
        "sum_acc_z": sum_acc_z,
        "license": license_,
    }))


if __name__ == "__main__":
    if len(sys.argv) != 2:
        print(__doc__, file=sys.stderr)
        sys.exit(64)
    main(sys.argv[1])
