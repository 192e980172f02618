"""Reads an MCAP with the `mcap` package from PyPI (Foxglove's reader, not our writer) and
prints what bridge/tests/mcap.rs checks: every channel with its schema, message count and
time range, the summary's statistics, the metadata; every message's JSON is parsed and
poses' quaternions checked."""

import json
import math
import sys

from mcap.reader import make_reader


def main(path):
    topics = {}
    with open(path, "rb") as f:
        reader = make_reader(f)
        summary = reader.get_summary()
        for schema, channel, message in reader.iter_messages():
            t = topics.setdefault(channel.topic, {
                "schema": schema.name, "encoding": schema.encoding,
                "message_encoding": channel.message_encoding,
                "count": 0, "start_ns": message.log_time, "end_ns": message.log_time,
                "metadata": dict(channel.metadata),
            })
            t["count"] += 1
            t["start_ns"] = min(t["start_ns"], message.log_time)
            t["end_ns"] = max(t["end_ns"], message.log_time)
            data = json.loads(message.data)
            if schema.name in ("foxglove.PoseInFrame", "foxglove.FrameTransform"):
                q = data["pose"]["orientation"] if "pose" in data else data["rotation"]
                norm = math.sqrt(sum(q[k] ** 2 for k in "xyzw"))
                if abs(norm - 1) > 1e-6:
                    raise SystemExit(f"{channel.topic}: quaternion norm {norm}")
                stamp = data["timestamp"]["sec"] * 10**9 + data["timestamp"]["nsec"]
                if stamp != message.log_time:
                    raise SystemExit(f"{channel.topic}: timestamp {stamp} vs log time {message.log_time}")
        f.seek(0)
        metadata = {m.name: dict(m.metadata) for m in make_reader(f).iter_metadata()}
    s = summary.statistics
    print(json.dumps({
        "topics": topics,
        "statistics": {
            "message_count": s.message_count,
            "message_start_time": s.message_start_time,
            "message_end_time": s.message_end_time,
            "channel_count": s.channel_count,
        },
        "metadata": metadata,
    }))


if __name__ == "__main__":
    main(sys.argv[1])
