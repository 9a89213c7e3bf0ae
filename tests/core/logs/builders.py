"""Write small logs with the official libraries (pandas, mcap, mcap-protobuf, mcap-ros2)."""

from __future__ import annotations

import json
import math
from collections.abc import Iterable, Sequence
from pathlib import Path
from typing import Any

import pandas as pd
from google.protobuf import descriptor_pb2, descriptor_pool, message_factory
from mcap.writer import CompressionType
from mcap.writer import Writer as McapWriter
from mcap_protobuf.writer import Writer as ProtobufWriter
from mcap_ros2.writer import Writer as Ros2Writer

FIELDS = ("run_id", "x", "y", "a", "r", "term", "trunc")

ROS2_STEP = "\n".join(
    [
        "string run_id",
        "float64 x",
        "float64 y",
        "float64 a",
        "float64 r",
        "bool term",
        "bool trunc",
    ]
)


def step_rows() -> list[dict[str, Any]]:
    """The shared tiny log: three episodes, a terminal step, a final observation, a flag."""
    nan = math.nan
    return [
        dict(run_id="A", t=0.0, x=1.0, y=10.0, a=0.0, r=0.5, term=False, trunc=False),
        dict(run_id="A", t=0.5, x=2.0, y=20.0, a=1.0, r=-1.0, term=False, trunc=False),
        dict(run_id="A", t=1.0, x=3.0, y=30.0, a=2.0, r=2.0, term=True, trunc=False),
        dict(run_id="A", t=1.5, x=4.0, y=40.0, a=nan, r=nan, term=False, trunc=False),
        dict(run_id="B", t=2.0, x=5.0, y=50.0, a=1.0, r=0.25, term=False, trunc=False),
        dict(run_id="B", t=2.5, x=6.0, y=60.0, a=0.0, r=1.0, term=False, trunc=True),
        dict(run_id="C", t=3.0, x=7.0, y=70.0, a=2.0, r=0.0, term=False, trunc=False),
        dict(run_id="C", t=3.5, x=8.0, y=80.0, a=1.0, r=1.5, term=False, trunc=False),
    ]


def ns(seconds: float) -> int:
    return round(seconds * 1e9)


def write_csv(path: Path, rows: Sequence[dict[str, Any]], **to_csv: Any) -> Path:
    frame = pd.DataFrame(list(rows))
    for flag in ("term", "trunc"):
        if flag in frame:
            frame[flag] = frame[flag].astype(int)
    frame.to_csv(path, index=False, **to_csv)
    return path


def _json_ready(row: dict[str, Any]) -> dict[str, Any]:
    return {k: (None if isinstance(v, float) and math.isnan(v) else v) for k, v in row.items()}


def write_json_mcap(
    path: Path,
    messages: Iterable[tuple[str, int, dict[str, Any]]],
    *,
    compression: CompressionType = CompressionType.ZSTD,
    chunk_size: int = 1024 * 1024,
    index: bool = True,
    flush_after: Iterable[int] = (),
) -> Path:
    """``messages``: (topic, log time in ns, JSON object); a new chunk after ``flush_after``."""
    flush_after = set(flush_after)
    from mcap.writer import IndexType

    with open(path, "wb") as f:
        writer = McapWriter(
            f,
            compression=compression,
            chunk_size=chunk_size,
            index_types=IndexType.ALL if index else IndexType.NONE,
            use_summary_offsets=index,
            repeat_channels=index,
            repeat_schemas=index,
            use_statistics=index,
        )
        writer.start()
        schema_id = writer.register_schema(
            name="Step", encoding="jsonschema", data=json.dumps({"type": "object"}).encode()
        )
        channels: dict[str, int] = {}
        for i, (topic, log_time, obj) in enumerate(messages):
            if topic not in channels:
                channels[topic] = writer.register_channel(
                    topic=topic, message_encoding="json", schema_id=schema_id
                )
            writer.add_message(
                channel_id=channels[topic],
                log_time=log_time,
                publish_time=log_time,
                data=json.dumps(_json_ready(obj)).encode(),
            )
            if i in flush_after:
                writer.flush()
        writer.finish()
    return path


def step_message_class() -> type[Any]:
    """A protobuf ``sigmaq.test.Step`` class built at runtime (no protoc)."""
    fdp = descriptor_pb2.FileDescriptorProto(
        name="sigmaq_test_step.proto", package="sigmaq.test", syntax="proto3"
    )
    message = fdp.message_type.add(name="Step")
    field = descriptor_pb2.FieldDescriptorProto
    types = {
        "run_id": field.TYPE_STRING,
        "x": field.TYPE_DOUBLE,
        "y": field.TYPE_DOUBLE,
        "a": field.TYPE_DOUBLE,
        "r": field.TYPE_DOUBLE,
        "term": field.TYPE_BOOL,
        "trunc": field.TYPE_BOOL,
    }
    for number, (name, kind) in enumerate(types.items(), start=1):
        message.field.add(name=name, number=number, type=kind, label=field.LABEL_OPTIONAL)
    vec = message.field.add(name="v", number=8, type=field.TYPE_DOUBLE)
    vec.label = field.LABEL_REPEATED
    pool = descriptor_pool.DescriptorPool()
    pool.Add(fdp)
    return message_factory.GetMessageClass(pool.FindMessageTypeByName("sigmaq.test.Step"))


def write_protobuf_mcap(
    path: Path,
    messages: Iterable[tuple[str, int, dict[str, Any]]],
    *,
    compression: CompressionType = CompressionType.ZSTD,
) -> Path:
    step = step_message_class()
    with open(path, "wb") as f:
        writer = ProtobufWriter(f, compression=compression)
        for topic, log_time, obj in messages:
            writer.write_message(topic, step(**obj), log_time=log_time, publish_time=log_time)
        writer.finish()
    return path


def write_ros2_mcap(
    path: Path,
    messages: Iterable[tuple[str, int, dict[str, Any]]],
    *,
    msgdef: str = ROS2_STEP,
    datatype: str = "sigmaq_msgs/msg/Step",
    compression: CompressionType = CompressionType.LZ4,
) -> Path:
    with open(path, "wb") as f:
        writer = Ros2Writer(f, compression=compression)
        schema = writer.register_msgdef(datatype, msgdef)
        for topic, log_time, obj in messages:
            writer.write_message(topic, schema, obj, log_time=log_time, publish_time=log_time)
        writer.finish()
    return path


def step_messages(topic: str = "/step") -> list[tuple[str, int, dict[str, Any]]]:
    return [(topic, ns(row["t"]), {k: row[k] for k in FIELDS}) for row in step_rows()]
