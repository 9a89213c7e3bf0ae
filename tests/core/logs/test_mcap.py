import json
import math
import re

import pandas as pd
import pytest
from mcap.writer import CompressionType
from mcap.writer import Writer as McapWriter
from mcap_protobuf.schema import register_schema

from core.errors import LogReadError, SpecError
from core.logs import LogStats, read_log
from core.spec import LogSpec
from tests.core.logs import builders

STEP = dict(format="mcap", topic="/step", state=["x"], action="a", reward="r")


def read(path, **spec):
    log = LogSpec(**(STEP | spec))
    return pd.concat(list(read_log(path, log)), ignore_index=True)


def raises(path, message, **spec):
    msg = f"Cannot read {path}: {message}"
    return pytest.raises(LogReadError, match=f"^{re.escape(msg)}$")


def json_log(tmp_path, messages, name="log.mcap", **options):
    return builders.write_json_mcap(tmp_path / name, messages, **options)


def steps(n=4, topic="/step", **extra):
    return [
        (topic, builders.ns(0.5 * i), {"x": float(i), "a": float(i % 2), "r": 1.0, **extra})
        for i in range(n)
    ]


def test_field_paths_reach_into_nested_json_objects_and_arrays(tmp_path):
    messages = [
        ("/step", builders.ns(i), {"pose": {"position": [i, 10 * i, 100 * i]}, "a": 0, "r": 0})
        for i in range(3)
    ]
    out = read(json_log(tmp_path, messages), state=["pose.position[2]", "pose.position[0]"])
    assert out["s.pose.position[2]"].tolist() == [0.0, 100.0, 200.0]
    assert out["ns.pose.position[0]"].tolist()[:2] == [1.0, 2.0]


def test_field_paths_index_protobuf_repeated_fields(tmp_path):
    messages = [
        ("/step", builders.ns(i), dict(run_id="A", x=i, a=0.0, r=0.0, v=[i, -i])) for i in range(3)
    ]
    path = builders.write_protobuf_mcap(tmp_path / "pb.mcap", messages)
    out = read(path, state=["v[1]", "x"], episode="run_id")
    assert out["s.v[1]"].tolist() == [0.0, -1.0, -2.0]


def test_field_paths_index_ros2_nested_messages_and_arrays(tmp_path):
    msgdef = "\n".join(
        [
            "geometry_msgs/Point p",
            "float64[3] v",
            "int32 a",
            "float64 r",
            "=" * 80,
            "MSG: geometry_msgs/Point",
            "float64 x",
            "float64 y",
            "float64 z",
        ]
    )
    messages = [
        (
            "/step",
            builders.ns(i),
            {"p": {"x": 0.0, "y": 0.0, "z": 2.0 * i}, "v": [i, 0, 7], "a": 1, "r": 0.5},
        )
        for i in range(3)
    ]
    path = builders.write_ros2_mcap(tmp_path / "ros.mcap", messages, msgdef=msgdef)
    out = read(path, state=["p.z", "v[2]"])
    assert out["s.p.z"].tolist() == [0.0, 2.0, 4.0]
    assert out["s.v[2]"].tolist() == [7.0, 7.0, 7.0]
    assert out["action"].tolist() == [1.0, 1.0, 1.0]


def test_a_time_field_replaces_the_log_time(tmp_path):
    messages = [
        ("/step", builders.ns(i), {"x": i, "a": 0, "r": 0, "stamp": 100.0 + i}) for i in range(3)
    ]
    out = read(json_log(tmp_path, messages), time="stamp")
    assert out["time"].tolist() == [100.0, 101.0, 102.0]


def aligned_log(tmp_path):
    step = [
        ("/step", builders.ns(t), {"x": float(i), "a": 0, "r": 0})
        for i, t in enumerate([1.0, 2.0, 3.0, 4.0])
    ]
    imu = [
        ("/imu", builders.ns(t), {"w": w})
        for t, w in [(0.95, 9.5), (2.0, 20.0), (2.5, 25.0), (3.5, 35.0), (3.96, 39.6)]
    ]
    reward = [
        ("/reward", builders.ns(t), {"value": v})
        for t, v in [(0.99, -1.0), (1.99, -2.0), (2.99, -3.0), (3.99, -4.0)]
    ]
    messages = sorted(step + imu + reward, key=lambda m: m[1])
    return json_log(tmp_path, messages)


def test_other_topics_are_joined_as_of_the_step_log_time(tmp_path):
    out = read(
        aligned_log(tmp_path),
        state=["x", "/imu:w"],
        reward="/reward:value",
        align={"tolerance": 0.6},
    )
    # At 2.0 the imu message of the same log time counts; at 3.0 the latest is 2.5 (0.5 s old),
    # never the one at 3.5 from the step's future.
    assert out["s./imu:w"].tolist() == [9.5, 20.0, 25.0, 39.6]
    assert out["reward"].tolist() == [-1.0, -2.0, -3.0, -4.0]
    assert out["ns./imu:w"].tolist()[:3] == [20.0, 25.0, 39.6]


def test_a_step_without_an_aligned_message_is_rejected_or_dropped(tmp_path):
    path = aligned_log(tmp_path)
    spec = dict(state=["x", "/imu:w"], reward="/reward:value", align={"tolerance": 0.06})
    message = (
        "message 3 on topic '/step', field '/imu:w': expected a message on topic '/imu' at most "
        "0.06 s before the step, found no message within the tolerance"
    )
    with raises(path, message):
        read(path, **spec)
    stats = LogStats()
    log = LogSpec(**(STEP | spec | {"invalid": "drop"}))
    out = pd.concat(list(read_log(path, log, stats=stats)), ignore_index=True)
    assert out["s.x"].tolist() == [0.0, 1.0, 3.0]
    assert stats.dropped == {"no aligned message": 1}


def test_overlapping_chunks_are_merged_in_log_time_order(tmp_path):
    times = [1.0, 5.0, 3.0, 6.0]
    messages = [("/step", builders.ns(t), {"x": t, "a": 0, "r": 0}) for t in times]
    out = read(json_log(tmp_path, messages, flush_after=[1]))
    assert out["time"].tolist() == [1.0, 3.0, 5.0, 6.0]
    assert out["ns.x"].tolist()[:3] == [3.0, 5.0, 6.0]


def test_chunks_too_far_out_of_order_are_rejected(tmp_path):
    messages = [("/step", t, {"x": 0, "a": 0, "r": 0}) for t in [1, 2, 3, 0]]
    path = json_log(tmp_path, messages, flush_after=[0, 1, 2])
    message = (
        "messages are not in log-time order across chunks: a message at log time 0 ns comes "
        "after one at 2 ns was already read; re-record or sort the file (e.g. 'mcap sort')"
    )
    with raises(path, message):
        read(path)


@pytest.mark.parametrize("index", [True, False])
def test_an_unknown_topic_is_named_with_the_topics_present(tmp_path, index):
    path = json_log(tmp_path, [*steps(topic="/steps"), ("/imu", 9, {"w": 1})], index=index)
    with raises(path, "topic '/step' not found; the file has topics ['/imu', '/steps']"):
        read(path)


def test_a_missing_field_names_the_fields_present(tmp_path):
    path = json_log(tmp_path, [*steps(2), ("/step", builders.ns(9), {"x": 1, "a": 0})])
    message = (
        "message 3 on topic '/step', field 'r': no field 'r' in the message; fields present: "
        "['x', 'a']"
    )
    with raises(path, message):
        read(path)


def test_an_index_out_of_range_is_reported(tmp_path):
    messages = [("/step", 1, {"p": [1, 2], "a": 0, "r": 0})]
    path = json_log(tmp_path, messages)
    with raises(
        path, "message 1 on topic '/step', field 'p[2]': index [2] of p is out of range (length 2)"
    ):
        read(path, state=["p[2]"])


def test_null_values_follow_the_invalid_policy(tmp_path):
    messages = steps(3)
    messages[1][2]["x"] = None
    path = json_log(tmp_path, messages)
    with raises(
        path, "message 2 on topic '/step', field 'x': expected a number, found an empty value"
    ):
        read(path)
    assert read(path, invalid="drop")["s.x"].tolist() == [0.0, 2.0]


def _writer(path):
    f = open(path, "wb")  # noqa: SIM115
    writer = McapWriter(f, compression=CompressionType.NONE)
    writer.start()
    return f, writer


def test_an_unsupported_encoding_is_named(tmp_path):
    path = tmp_path / "cbor.mcap"
    f, writer = _writer(path)
    channel = writer.register_channel(topic="/step", message_encoding="cbor", schema_id=0)
    writer.add_message(channel_id=channel, log_time=1, publish_time=1, data=b"\xa0")
    writer.finish()
    f.close()
    message = (
        "topic '/step' has message encoding 'cbor' with schema encoding 'none'; expected json, "
        "protobuf (protobuf schema) or cdr (ros2msg schema)"
    )
    with raises(path, message):
        read(path)


def test_a_message_that_does_not_decode_is_reported(tmp_path):
    path = tmp_path / "bad.mcap"
    f, writer = _writer(path)
    channel = writer.register_channel(topic="/step", message_encoding="json", schema_id=0)
    good = json.dumps({"x": 0, "a": 0, "r": 0}).encode()
    writer.add_message(channel_id=channel, log_time=1, publish_time=1, data=good)
    writer.add_message(channel_id=channel, log_time=2, publish_time=2, data=b"{x: 1}")
    writer.finish()
    f.close()
    message = (
        "message 2 on topic '/step' cannot be decoded as json: Expecting property name "
        "enclosed in double quotes: line 1 column 2 (char 1)"
    )
    with raises(path, message):
        read(path)


def test_an_unusable_protobuf_schema_is_reported(tmp_path):
    path = tmp_path / "schema.mcap"
    f, writer = _writer(path)
    schema = writer.register_schema(name="sigmaq.test.Step", encoding="protobuf", data=b"\x0a\xff")
    channel = writer.register_channel(topic="/step", message_encoding="protobuf", schema_id=schema)
    writer.add_message(channel_id=channel, log_time=1, publish_time=1, data=b"")
    writer.finish()
    f.close()
    message = (
        "the schema of topic '/step' cannot be used: Error parsing message with type "
        "'google.protobuf.FileDescriptorSet': Wire format was corrupt"
    )
    with raises(path, message):
        read(path)


def test_json_and_protobuf_on_one_topic_are_rejected(tmp_path):
    path = tmp_path / "mixed.mcap"
    f, writer = _writer(path)
    step = builders.step_message_class()
    pb_schema = register_schema(writer, step)
    pb = writer.register_channel(topic="/step", message_encoding="protobuf", schema_id=pb_schema)
    js = writer.register_channel(topic="/step", message_encoding="json", schema_id=0)
    writer.add_message(
        channel_id=pb, log_time=1, publish_time=1, data=step(x=1.0).SerializeToString()
    )
    writer.add_message(channel_id=js, log_time=2, publish_time=2, data=b'{"x": 1, "a": 0, "r": 0}')
    writer.finish()
    f.close()
    with raises(
        path,
        "topic '/step' mixes JSON and binary message encodings; expected one encoding per topic",
    ):
        read(path)


def test_a_truncated_file_is_reported(tmp_path):
    path = json_log(tmp_path, steps(50))
    data = path.read_bytes()
    for cut, detail in [
        (len(data) - 37, "it ends before its footer"),
        (len(data) - 18, "a FOOTER record needs 20 bytes, 10 remain"),
        (0, "it is empty"),
    ]:
        path.write_bytes(data[:cut])
        at = "0" if cut == 0 else r"\d+"
        pattern = (
            rf"^Cannot read {re.escape(str(path))}: the MCAP file is truncated at byte {at} "
            rf"\({re.escape(detail)}\)$"
        )
        with pytest.raises(LogReadError, match=pattern):
            read(path)
    path = json_log(tmp_path, steps(50), name="plain.mcap", compression=CompressionType.NONE)
    path.write_bytes(path.read_bytes()[:300])
    pattern = (
        rf"^Cannot read {re.escape(str(path))}: the MCAP file is truncated at byte \d+ "
        r"\(a CHUNK record needs \d+ bytes, \d+ remain\)$"
    )
    with pytest.raises(LogReadError, match=pattern):
        read(path)


def test_a_corrupt_chunk_fails_its_crc(tmp_path):
    path = json_log(tmp_path, steps(5), compression=CompressionType.NONE)
    data = bytearray(path.read_bytes())
    at = data.index(b'"x": 2.0')
    data[at + 6] = ord("7")
    path.write_bytes(bytes(data))
    pattern = (
        rf"^Cannot read {re.escape(str(path))}: the chunk at byte \d+ fails its CRC check "
        r"\(expected \d+, calculated \d+\)$"
    )
    with pytest.raises(LogReadError, match=pattern):
        read(path)


def test_a_file_that_is_not_mcap_is_reported(tmp_path):
    path = tmp_path / "log.mcap"
    path.write_bytes(b"x,a,r\n1,0,0\n")
    magic = tuple(b"x,a,r\n1,")
    detail = f"not a valid MCAP file, invalid magic: {magic}"
    with raises(path, f"the MCAP file is corrupt at byte 0 ({detail})"):
        read(path)


def test_records_over_the_size_limit_are_rejected(tmp_path):
    path = json_log(tmp_path, steps(50))
    pattern = (
        rf"^Cannot read {re.escape(str(path))}: the record at byte \d+: CHUNK record has length "
        r"\d+ that exceeds limit 400; the limit is log.record_size_limit = 400 bytes$"
    )
    with pytest.raises(LogReadError, match=pattern):
        read(path, record_size_limit=400)


def test_a_chunk_that_inflates_past_the_size_limit_is_rejected(tmp_path):
    messages = [("/step", i, {"x": 0, "a": 0, "r": 0, "pad": "0" * 20_000}) for i in range(2)]
    path = json_log(tmp_path, messages)
    pattern = (
        rf"^Cannot read {re.escape(str(path))}: the chunk at byte \d+ declares \d+ bytes "
        r"\(uncompressed\), which exceeds the record size limit of 5000 bytes "
        r"\(log.record_size_limit\)$"
    )
    with pytest.raises(LogReadError, match=pattern):
        read(path, record_size_limit=5000)


def test_nan_action_and_reward_in_binary_encodings_mark_a_final_observation(tmp_path):
    messages = [
        ("/step", 1, dict(run_id="A", x=0.0, a=1.0, r=2.0)),
        ("/step", 2, dict(run_id="A", x=1.0, a=math.nan, r=math.nan)),
    ]
    path = builders.write_protobuf_mcap(tmp_path / "pb.mcap", messages)
    out = read(path)
    assert out["ns.x"].tolist()[0] == 1.0
    assert math.isnan(out["action"][1])
    assert not out["truncated"][1]


def test_a_message_on_an_unregistered_channel_is_corrupt(tmp_path):
    path = tmp_path / "orphan.mcap"
    f, writer = _writer(path)
    channel = writer.register_channel(topic="/step", message_encoding="json", schema_id=0)
    data = json.dumps({"x": 0, "a": 0, "r": 0}).encode()
    writer.add_message(channel_id=channel, log_time=1, publish_time=1, data=data)
    writer.add_message(channel_id=7, log_time=2, publish_time=2, data=data)
    writer.finish()
    f.close()
    pattern = (
        rf"^Cannot read {re.escape(str(path))}: the MCAP file is corrupt at byte \d+ \(a message "
        r"refers to channel 7, which has no Channel record\)$"
    )
    with pytest.raises(LogReadError, match=pattern):
        read(path)


def test_indexing_a_json_object_is_reported(tmp_path):
    path = json_log(tmp_path, [("/step", 1, {"p": {"a": 1}, "a": 0, "r": 0})])
    with raises(
        path, "message 1 on topic '/step', field 'p[0]': p is not a sequence, cannot take [0]"
    ):
        read(path, state=["p[0]"])


def test_a_protobuf_payload_that_does_not_parse_is_reported(tmp_path):
    path = tmp_path / "garbage.mcap"
    f, writer = _writer(path)
    step = builders.step_message_class()
    channel = writer.register_channel(
        topic="/step", message_encoding="protobuf", schema_id=register_schema(writer, step)
    )
    writer.add_message(channel_id=channel, log_time=1, publish_time=1, data=b"\xff\xff\xff")
    writer.finish()
    f.close()
    message = (
        "message 1 on topic '/step' cannot be decoded as protobuf: Error parsing message with "
        "type 'sigmaq.test.Step': Wire format was corrupt"
    )
    with raises(path, message):
        read(path)


@pytest.mark.parametrize(
    ("path", "message"),
    [
        (
            "pose..x",
            "field path 'pose..x' is not valid at character 5: expected "
            "name(.name|[index])*, e.g. 'pose.position[2]'",
        ),
        (
            ".a",
            "field path '.a' is not valid at character 1: expected name(.name|[index])*, "
            "e.g. 'pose.position[2]'",
        ),
        ("[0]", "field path '[0]' must start with a field name"),
        ("ab[0]cd", "field path 'ab[0]cd' needs a '.' before 'cd'"),
    ],
)
def test_malformed_field_paths_are_spec_errors(tmp_path, path, message):
    log = json_log(tmp_path, steps(2))
    with pytest.raises(SpecError, match=f"^{re.escape(message)}$"):
        read(log, state=[path])


def test_ros2_header_stamps_and_json_iso_text_are_times(tmp_path):
    msgdef = "\n".join(
        [
            "builtin_interfaces/Time stamp",
            "float64 x",
            "float64 a",
            "float64 r",
            "=" * 80,
            "MSG: builtin_interfaces/Time",
            "int32 sec",
            "uint32 nanosec",
        ]
    )
    messages = [
        ("/step", 1, {"stamp": {"sec": 100, "nanosec": 250_000_000}, "x": 0.0, "a": 0.0, "r": 0.0}),
        ("/step", 2, {"stamp": {"sec": 101, "nanosec": 0}, "x": 1.0, "a": 0.0, "r": 0.0}),
    ]
    path = builders.write_ros2_mcap(tmp_path / "ros.mcap", messages, msgdef=msgdef)
    assert read(path, time="stamp")["time"].tolist() == [100.25, 101.0]
    iso = [("/step", i, {"t": f"1970-01-01T00:00:0{i}Z", "x": i, "a": 0, "r": 0}) for i in range(2)]
    assert read(json_log(tmp_path, iso), time="t")["time"].tolist() == [0.0, 1.0]


def test_several_missing_topics_are_listed(tmp_path):
    path = json_log(tmp_path, steps(2))
    with raises(path, "topics ['/imu', '/reward'] not found; the file has topics ['/step']"):
        read(path, state=["x", "/imu:w"], reward="/reward:value", align={"tolerance": 0.1})


def test_a_missing_mcap_file_is_an_error(tmp_path):
    path = tmp_path / "nope.mcap"
    with raises(path, "No such file or directory"):
        read(path)


def test_a_record_running_past_its_chunk_is_corrupt(tmp_path):
    path = tmp_path / "nocrc.mcap"
    with open(path, "wb") as f:
        writer = McapWriter(f, compression=CompressionType.NONE, enable_crcs=False)
        writer.start()
        channel = writer.register_channel(topic="/step", message_encoding="json", schema_id=0)
        payload = json.dumps({"x": 0, "a": 0, "r": 0}).encode()
        writer.add_message(channel_id=channel, log_time=1, publish_time=1, data=payload)
        writer.finish()
    data = bytearray(path.read_bytes())
    record = data.index(payload) - 31  # opcode, length, then 22 bytes of message header
    assert data[record] == 0x05
    data[record + 1 : record + 9] = (10_000).to_bytes(8, "little")
    path.write_bytes(bytes(data))
    pattern = (
        rf"^Cannot read {re.escape(str(path))}: the MCAP file is corrupt at byte \d+ \(a record "
        r"in a chunk runs past the chunk's end \(\d+ > \d+ bytes\)\)$"
    )
    with pytest.raises(LogReadError, match=pattern):
        read(path)
