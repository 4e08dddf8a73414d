"""Reads an etic recording with the Python mcap package, independently of etic's own reader, and
prints what it holds as one JSON document: messages per topic, the snapshots and impulses that are
neither end markers nor announcements, each channel's encodings, the metadata and attachments.

With --stream it reads the file record by record from the start, as a viewer reads a file a killed
run left (no summary, cut inside a chunk), and says where it stopped."""

import collections
import json
import sys

from mcap.exceptions import EndOfFile
from mcap.reader import make_reader
from mcap.records import Channel, Message, Metadata
from mcap.stream_reader import StreamReader


def stream(path):
    topics = collections.Counter()
    channels = {}
    metadata = {}
    complete = True
    with open(path, "rb") as f:
        try:
            for record in StreamReader(f).records:
                if isinstance(record, Channel):
                    channels[record.id] = record.topic
                elif isinstance(record, Message):
                    json.loads(record.data)
                    topics[channels[record.channel_id]] += 1
                elif isinstance(record, Metadata):
                    metadata[record.name] = dict(record.metadata)
        except EndOfFile:
            complete = False
    json.dump({"topics": topics, "metadata": metadata, "complete": complete}, sys.stdout)


def main(path):
    topics = collections.Counter()
    snapshots = impulses = finals = 0
    with open(path, "rb") as f:
        reader = make_reader(f)
        summary = reader.get_summary()
        encodings = {
            c.topic: [c.message_encoding, summary.schemas[c.schema_id].encoding]
            for c in summary.channels.values()
        }
        for _schema, channel, message in reader.iter_messages():
            topics[channel.topic] += 1
            body = json.loads(message.data)
            if channel.topic == "/snapshot" and not body["end"]:
                snapshots += 1
            if channel.topic == "/impulse" and not body["end"] and not body["announce"]:
                impulses += 1
            if channel.topic == "/state" and body["final"]:
                finals += 1
        metadata = {m.name: dict(m.metadata) for m in reader.iter_metadata()}
        attachments = sorted(a.name for a in reader.iter_attachments())
    json.dump(
        {
            "topics": topics,
            "snapshots": snapshots,
            "impulses": impulses,
            "final_samples": finals,
            "encodings": encodings,
            "metadata": metadata,
            "attachments": attachments,
        },
        sys.stdout,
    )


if __name__ == "__main__":
    if sys.argv[1] == "--stream":
        stream(sys.argv[2])
    else:
        main(sys.argv[1])
