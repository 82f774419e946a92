"""Reading a trial.mcap back, whole or truncated.

A writer killed before `finish()` leaves a file without summary or footer: the seeking
reader refuses it, but its records up to the last complete chunk are intact. `read_mcap`
reads records in file order and stops at the first one that is cut off; it then keeps
what belongs to finished steps (everything up to the last `/trial/step_end`) and counts
the rest (the step in flight) as dropped.
"""

from __future__ import annotations

import json
from collections.abc import Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from mcap.records import Attachment, Channel, DataEnd, Footer, Message, Metadata, Schema
from mcap.stream_reader import StreamReader

STEP_END = "/trial/step_end"


class JsonDecoderFactory:
    """For mcap's own readers (`make_reader(f, decoder_factories=[DecoderFactory(),
    JsonDecoderFactory()])`): decodes the JSON channels into dicts."""

    def decoder_for(self, message_encoding: str, schema: Any):
        return json.loads if message_encoding == "json" else None


@dataclass
class LoggedMessage:
    topic: str
    schema: str
    log_time: int
    data: Any  # a protobuf message, or a dict for JSON channels
    raw: bytes = field(repr=False, default=b"")


@dataclass
class McapLog:
    path: Path
    complete: bool  # the writer finished the file (footer present)
    messages: list[LoggedMessage]
    attachments: dict[str, bytes]
    metadata: dict[str, dict[str, str]]
    last_step: int | None  # the last step whose data is all there (None: not even step 0)
    dropped: int  # messages of the step in flight, left out
    problem: str | None = None  # why reading stopped early (truncated file), else None

    def topic(self, name: str) -> list[Any]:
        return [m.data for m in self.messages if m.topic == name]

    def topics(self) -> dict[str, int]:
        counts: dict[str, int] = {}
        for m in self.messages:
            counts[m.topic] = counts.get(m.topic, 0) + 1
        return counts

    @property
    def config(self) -> dict[str, Any] | None:
        data = self.attachments.get("config.yaml")
        if data is None:
            return None
        import yaml

        return yaml.safe_load(data.decode())

    @property
    def trial(self) -> dict[str, str]:
        return self.metadata.get("trial", {})

    @property
    def result(self) -> dict[str, Any] | None:
        results = self.topic("/trial/result")
        return results[-1] if results else None


def _records(path: Path) -> Iterator[Any]:
    with open(path, "rb") as f:
        yield from StreamReader(f, record_size_limit=1 << 30).records


def read_mcap(path: Path | str, decode: bool = True) -> McapLog:
    """Every message of a trial.mcap (protobuf decoded with the file's own schemas, JSON
    parsed), its attachments and metadata; tolerant of a file cut off mid-write."""
    from mcap_protobuf.decoder import DecoderFactory

    path = Path(path)
    schemas: dict[int, Schema] = {}
    channels: dict[int, Channel] = {}
    decoders: dict[int, Any] = {}
    factory = DecoderFactory()
    messages: list[LoggedMessage] = []
    attachments: dict[str, bytes] = {}
    metadata: dict[str, dict[str, str]] = {}
    complete, problem = False, None
    try:
        for record in _records(path):
            if isinstance(record, Schema):
                schemas[record.id] = record
            elif isinstance(record, Channel):
                channels[record.id] = record
            elif isinstance(record, Message):
                channel = channels.get(record.channel_id)
                if channel is None:
                    continue
                schema = schemas.get(channel.schema_id)
                data: Any = record.data
                if decode:
                    if channel.message_encoding == "json":
                        data = json.loads(record.data)
                    elif channel.message_encoding == "protobuf" and schema is not None:
                        if channel.id not in decoders:
                            decoders[channel.id] = factory.decoder_for(channel.message_encoding, schema)
                        data = decoders[channel.id](record.data)
                messages.append(LoggedMessage(channel.topic, schema.name if schema else "", record.log_time, data, record.data))
            elif isinstance(record, Attachment):
                attachments[record.name] = record.data
            elif isinstance(record, Metadata):
                metadata[record.name] = dict(record.metadata)
            elif isinstance(record, (DataEnd, Footer)):
                complete = complete or isinstance(record, Footer)
    except Exception as err:  # a record cut off by a killed writer: keep what came before
        problem = f"{type(err).__name__}: {err}" if str(err) else type(err).__name__
    complete = complete and problem is None
    last_step, cut = None, 0
    for i, m in enumerate(messages):
        if m.topic == STEP_END:
            data = m.data if isinstance(m.data, dict) else json.loads(m.raw)
            last_step, cut = int(data["step"]), i + 1
    dropped = 0
    if not complete:
        dropped = len(messages) - cut
        messages = messages[:cut]
    if not complete and problem is None:
        problem = "the file ends without a footer (the writer did not finish)"
    return McapLog(path, complete, messages, attachments, metadata, last_step, dropped, problem)
