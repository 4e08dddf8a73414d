"""Writes a doctored copy of an etic recording with the Python mcap package, for the tests that
check `etic replay` notices: `--snapshot-x K DELTA` adds DELTA to x[0] of the first recorded
snapshot of an event from K on (the state the trigger saw), `--format V` gives the file another
recording format version. Prints how many messages it changed and which event."""

import argparse
import json

from mcap.reader import make_reader
from mcap.writer import CompressionType, Writer


def main():
    parser = argparse.ArgumentParser()
    parser.add_argument("source")
    parser.add_argument("target")
    parser.add_argument("--snapshot-x", nargs=2, metavar=("K", "DELTA"))
    parser.add_argument("--format")
    args = parser.parse_args()
    doctored = 0
    # The first recorded snapshot of an event from K on: a recorder starved under load may have
    # missed event K's own.
    target_k = None
    if args.snapshot_x:
        with open(args.source, "rb") as f:
            for _s, _c, message in make_reader(f).iter_messages(topics=["/snapshot"]):
                k = json.loads(message.data)["k"]
                if k >= int(args.snapshot_x[0]) and (target_k is None or k < target_k):
                    target_k = k
    with open(args.source, "rb") as f, open(args.target, "wb") as out:
        reader = make_reader(f)
        summary = reader.get_summary()
        # Uncompressed, as etic writes.
        writer = Writer(out, compression=CompressionType.NONE)
        header = reader.get_header()
        writer.start(header.profile, header.library)
        schemas = {
            sid: writer.register_schema(s.name, s.encoding, s.data)
            for sid, s in summary.schemas.items()
        }
        channels = {
            cid: writer.register_channel(
                c.topic, c.message_encoding, schemas.get(c.schema_id, 0), c.metadata
            )
            for cid, c in summary.channels.items()
        }
        for m in reader.iter_metadata():
            data = dict(m.metadata)
            if m.name == "etic" and args.format is not None:
                data["format"] = args.format
            writer.add_metadata(m.name, data)
        for a in reader.iter_attachments():
            writer.add_attachment(a.create_time, a.log_time, a.name, a.media_type, a.data)
        for _schema, channel, message in reader.iter_messages(log_time_order=False):
            data = message.data
            if args.snapshot_x and channel.topic == "/snapshot":
                body = json.loads(data)
                if body["k"] == target_k and doctored == 0:
                    body["x"][0] += float(args.snapshot_x[1])
                    data = json.dumps(body).encode()
                    doctored += 1
            writer.add_message(
                channels[message.channel_id],
                message.log_time,
                data,
                message.publish_time,
                message.sequence,
            )
        writer.finish()
    print(json.dumps({"doctored": doctored, "k": target_k}))


if __name__ == "__main__":
    main()
