#!/usr/bin/env python3
"""Independent check of a mountnet pipeline recording with the official `mcap` package.

Usage: python3 tests/python/check_recording.py FILE.mcap

Checks that the file opens and has a summary (it was finished), that every
channel is JSON with a `jsonschema` schema whose text parses, that every
message is a JSON object whose `t_ns` equals its log and publish time and
that it validates against its channel's schema (with the `jsonschema` package
when it is installed, else only the required keys are checked).

Prints one JSON object:
  {"finished": bool,
   "topics": {topic: {"count", "schema_name", "schema_encoding", "message_encoding",
                      "first_t_ns", "last_t_ns"}},
   "metadata": {name: {key: value}},
   "yaw_deg": [...], "state_name": [...]      (from /yaw/estimate, in file order)
   "validated_with": "jsonschema" | "required keys"}
Exits 2 when the `mcap` package is missing, 1 when the file is not as expected.
Needs: pip install mcap zstandard (optional: jsonschema)
"""
import json
import sys

try:
    from mcap.reader import make_reader
except ImportError:
    print("the Python 'mcap' package is missing: pip install mcap zstandard", file=sys.stderr)
    sys.exit(2)

try:
    import jsonschema
except ImportError:
    jsonschema = None


def fail(msg):
    print(f"check_recording: {msg}", file=sys.stderr)
    sys.exit(1)


def main(path):
    topics, metadata, validators = {}, {}, {}
    yaw_deg, state_name, yaw_rate_bias = [], [], []
    with open(path, "rb") as f:
        reader = make_reader(f)
        summary = reader.get_summary()
        for schema, channel, message in reader.iter_messages(log_time_order=False):
            t = channel.topic
            if channel.message_encoding != "json":
                fail(f"{t}: message encoding {channel.message_encoding!r}, expected 'json'")
            if schema is None or schema.encoding != "jsonschema":
                fail(f"{t}: schema encoding is not 'jsonschema'")
            if t not in validators:
                s = json.loads(schema.data)
                if jsonschema is not None:
                    validators[t] = jsonschema.Draft202012Validator(s)
                else:
                    validators[t] = s.get("required", [])
            info = topics.setdefault(t, {
                "count": 0,
                "schema_name": schema.name,
                "schema_encoding": schema.encoding,
                "message_encoding": channel.message_encoding,
                "first_t_ns": None,
                "last_t_ns": None,
            })
            m = json.loads(message.data)
            if not isinstance(m, dict):
                fail(f"{t} message {info['count']} is not a JSON object")
            v = validators[t]
            if jsonschema is not None:
                errors = list(v.iter_errors(m))
                if errors:
                    fail(f"{t} message {info['count']} does not match its schema: {errors[0].message}")
            else:
                for key in v:
                    if key not in m:
                        fail(f"{t} message {info['count']} has no {key!r}")
            if m["t_ns"] != message.log_time or m["t_ns"] != message.publish_time:
                fail(f"{t} message {info['count']}: t_ns differs from log/publish time")
            if info["first_t_ns"] is None:
                info["first_t_ns"] = m["t_ns"]
            info["last_t_ns"] = m["t_ns"]
            info["count"] += 1
            if t == "/yaw/estimate":
                yaw_deg.append(m["yaw_deg"])
                state_name.append(m["state_name"])
            elif t == "/yaw/raw":
                yaw_rate_bias.append(m.get("yaw_rate_bias"))
        for md in reader.iter_metadata():
            metadata[md.name] = dict(md.metadata)
    print(json.dumps({
        "finished": summary is not None,
        "topics": topics,
        "metadata": metadata,
        "yaw_deg": yaw_deg,
        "state_name": state_name,
        "yaw_rate_bias": yaw_rate_bias,
        "validated_with": "jsonschema" if jsonschema is not None else "required keys",
    }))


if __name__ == "__main__":
    if len(sys.argv) != 2:
        print(__doc__, file=sys.stderr)
        sys.exit(64)
    main(sys.argv[1])
