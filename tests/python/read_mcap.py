"""Reads a Fulcrum run log with the `mcap` package from PyPI (an independent reader, not
Fulcrum's): prints one JSON object with the message count per topic, the commanded and
measured joint positions per tick, and whether the file was complete.

Usage: python3 tests/python/read_mcap.py RUN_DIR/run.mcap
"""
import json
import sys

from mcap.reader import make_reader

path = sys.argv[1]
counts = {}
commanded = []
measured = []
states = []
with open(path, "rb") as f:
    reader = make_reader(f)
    for _schema, channel, message in reader.iter_messages():
        counts[channel.topic] = counts.get(channel.topic, 0) + 1
        value = json.loads(message.data)
        if channel.topic == "/joints/commanded":
            commanded.append(value["position"])
        elif channel.topic == "/joints/measured":
            measured.append(value["position"])
        elif channel.topic == "/operating_state":
            states.append(value["state"])
    summary = reader.get_summary()
    stats = summary.statistics if summary is not None else None
print(json.dumps({
    "counts": counts,
    "commanded": commanded,
    "measured": measured,
    "states": states,
    "message_count": stats.message_count if stats is not None else None,
}))
