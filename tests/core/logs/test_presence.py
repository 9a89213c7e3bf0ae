"""Protobuf field presence: unset optional fields are missing, like empty CSV cells (issue 12/8).

The shared tiny log (builders.step_rows) has a final observation without action and reward.
Written as proto3 ``optional``, proto2 optional or wrapper-typed fields, those two are simply
not set; every source must then give the same canonical table as CSV, JSON and ROS 2.
"""

import math

import pandas as pd
import pytest
from google.protobuf import descriptor_pb2, descriptor_pool, message_factory, wrappers_pb2

from core.logs import read_log
from core.spec import LogSpec
from tests.core.logs import builders
from tests.core.logs.test_sources import COMMON, expected_table, write_source

FIELD = descriptor_pb2.FieldDescriptorProto
KINDS = {"run_id": FIELD.TYPE_STRING, "x": FIELD.TYPE_DOUBLE, "y": FIELD.TYPE_DOUBLE}
FLAGS = {"term": FIELD.TYPE_BOOL, "trunc": FIELD.TYPE_BOOL}


def _message_class(style):
    """A Step class whose action ``a`` (int32) and reward ``r`` (double) track presence."""
    syntax = "proto2" if style == "proto2" else "proto3"
    fdp = descriptor_pb2.FileDescriptorProto(
        name=f"presence_{style}.proto", package="sigmaq.presence", syntax=syntax
    )
    pool = descriptor_pool.DescriptorPool()
    if style == "wrappers":
        wrappers = descriptor_pb2.FileDescriptorProto()
        wrappers_pb2.DESCRIPTOR.CopyToProto(wrappers)
        pool.Add(wrappers)
        fdp.dependency.append(wrappers.name)
    message = fdp.message_type.add(name="Step")
    number = 0
    for name, kind in (KINDS | FLAGS).items():
        number += 1
        message.field.add(name=name, number=number, type=kind, label=FIELD.LABEL_OPTIONAL)
    for name, kind, wrapper in (
        ("a", FIELD.TYPE_INT32, ".google.protobuf.Int32Value"),
        ("r", FIELD.TYPE_DOUBLE, ".google.protobuf.DoubleValue"),
    ):
        number += 1
        field = message.field.add(name=name, number=number, label=FIELD.LABEL_OPTIONAL)
        if style == "wrappers":
            field.type = FIELD.TYPE_MESSAGE
            field.type_name = wrapper
        else:
            field.type = kind
        if style == "proto3":
            field.proto3_optional = True
            field.oneof_index = len(message.oneof_decl)
            message.oneof_decl.add(name=f"_{name}")
    pool.Add(fdp)
    return message_factory.GetMessageClass(pool.FindMessageTypeByName("sigmaq.presence.Step"))


def _write(path, style):
    from mcap_protobuf.writer import Writer

    step = _message_class(style)
    with open(path, "wb") as f:
        writer = Writer(f)
        for topic, log_time, obj in builders.step_messages():
            values = {k: v for k, v in obj.items() if not (isinstance(v, float) and math.isnan(v))}
            for key in ("a", "r"):
                if key in values:
                    value = int(values[key]) if key == "a" else values[key]
                    values[key] = {"value": value} if style == "wrappers" else value
            writer.write_message(topic, step(**values), log_time=log_time, publish_time=log_time)
        writer.finish()
    return path


@pytest.mark.parametrize("style", ["proto3", "proto2", "wrappers"])
def test_unset_optional_fields_read_like_empty_csv_cells(style, tmp_path):
    path = _write(tmp_path / f"{style}.mcap", style)
    spec = LogSpec(format="mcap", topic="/step", **COMMON)
    frame = pd.concat(list(read_log(path, spec)), ignore_index=True)
    pd.testing.assert_frame_equal(frame, expected_table())


def test_the_four_formats_agree_on_a_log_with_optional_fields(tmp_path):
    proto = _write(tmp_path / "proto3.mcap", "proto3")
    frames = [pd.concat(list(read_log(proto, LogSpec(format="mcap", topic="/step", **COMMON))))]
    for kind in ("csv", "json", "ros2"):
        path, spec = write_source(kind, tmp_path)
        frames.append(pd.concat(list(read_log(path, spec))))
    for frame in frames[1:]:
        pd.testing.assert_frame_equal(
            frame.reset_index(drop=True), frames[0].reset_index(drop=True)
        )
    # and the final observation is no transition in any of them
    assert [f["reward"].isna().sum() for f in frames] == [1, 1, 1, 1]


def test_a_set_optional_zero_is_a_value_not_missing(tmp_path):
    step = _message_class("proto3")
    path = tmp_path / "zero.mcap"
    from mcap_protobuf.writer import Writer

    with open(path, "wb") as f:
        writer = Writer(f)
        for i in range(3):
            message = step(run_id="A", x=float(i), y=0.0, a=0, r=0.0)
            writer.write_message("/step", message, log_time=i, publish_time=i)
        writer.finish()
    spec = LogSpec(format="mcap", topic="/step", state=["x"], action="a", reward="r")
    frame = pd.concat(list(read_log(path, spec)), ignore_index=True)
    assert frame["action"].tolist()[:2] == [0.0, 0.0]
    assert frame["reward"].tolist()[:2] == [0.0, 0.0]
