"""An independent reader of an elevib run: the MCAP project's Python reader.

Reads the file with CRC validation, checks that every channel has a JSON
Schema and every message parses and validates against it, and that the
per-topic message counts agree with `elevib inspect --json`.
Usage: check_mcap.py RUN.mcap INSPECT.json
"""

import json
import sys
from collections import Counter

import jsonschema
from mcap.reader import make_reader


def main(path: str, inspect_path: str) -> int:
    counts: Counter = Counter()
    validators = {}
    with open(path, "rb") as f:
        reader = make_reader(f, validate_crcs=True)
        summary = reader.get_summary()
        assert summary is not None, "no summary section"
        assert summary.statistics is not None, "no statistics"
        assert summary.chunk_indexes, "no chunk index"
        for channel in summary.channels.values():
            schema = summary.schemas[channel.schema_id]
            assert schema.encoding == "jsonschema", (channel.topic, schema.encoding)
            assert channel.message_encoding == "json", channel.topic
            doc = json.loads(schema.data)
            jsonschema.Draft202012Validator.check_schema(doc)
            validators[channel.id] = jsonschema.Draft202012Validator(doc)
        for schema, channel, message in reader.iter_messages(log_time_order=False):
            value = json.loads(message.data)
            validators[channel.id].validate(value)
            counts[channel.topic] += 1
        assert sum(counts.values()) == summary.statistics.message_count
    header = make_reader(open(path, "rb")).get_header()
    assert header.library.startswith("elevib "), header.library
    ours = json.load(open(inspect_path))
    assert ours["ok"], ours["problems"]
    theirs = {c["topic"]: c["messages"] for c in ours["channels"]}
    assert theirs == dict(counts), (theirs, dict(counts))
    print(f"python mcap reader: {sum(counts.values())} messages on {len(counts)} channels, "
          f"CRCs and schemas valid, counts agree with elevib inspect")
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1], sys.argv[2]))
