"""The user-data boundary: library errors on bad files are LogReadErrors; our bugs are not."""

import json

import pytest
from mcap.writer import CompressionType
from mcap.writer import Writer as McapWriter

import core.logs._mcap_decode
import core.logs.reader
from core.errors import LogReadError
from core.logs import read_log
from core.spec import LogSpec
from tests.core.logs import builders

SPEC = LogSpec(format="mcap", topic="/step", state=["x"], action="a", reward="r")


def steps(n=20):
    return [("/step", builders.ns(i), {"x": float(i), "a": 0.0, "r": 1.0}) for i in range(n)]


def read(path, spec=SPEC):
    return list(read_log(path, spec))


def test_a_flipped_zstd_byte_names_the_chunk_offset(tmp_path):
    path = builders.write_json_mcap(tmp_path / "z.mcap", steps())
    data = bytearray(path.read_bytes())
    frame = data.index(b"\x28\xb5\x2f\xfd")  # the zstd frame magic inside the chunk
    chunk = data.rindex(b"\x06", 0, frame)  # the chunk's opcode before it
    data[frame + 5] ^= 0xFF
    path.write_bytes(bytes(data))
    with pytest.raises(LogReadError) as info:
        read(path)
    assert info.value.message == (
        f"Cannot read {path}: the MCAP file is corrupt at byte {chunk} "
        "(zstd decompress error: Data corruption detected)"
    )
    assert info.value.fields["cause"] == "ZstdError"
    assert info.value.fields["file"] == str(path)


def test_a_garbage_ros2msg_schema_is_a_log_read_error(tmp_path):
    path = tmp_path / "ros.mcap"
    with open(path, "wb") as f:
        writer = McapWriter(f, compression=CompressionType.NONE)
        writer.start()
        schema = writer.register_schema(name="a/b/C", encoding="ros2msg", data=b"%%% not ros")
        channel = writer.register_channel(topic="/step", message_encoding="cdr", schema_id=schema)
        writer.add_message(channel_id=channel, log_time=1, publish_time=1, data=b"\0\1\0\0")
        writer.finish()
    with pytest.raises(LogReadError) as info:
        read(path)
    assert info.value.message.startswith(
        f"Cannot read {path}: the schema of topic '/step' cannot be used: "
    )
    assert info.value.fields["cause"] == "InvalidResourceName"
    assert isinstance(info.value.__cause__, Exception)


def test_an_exception_of_our_own_numerics_is_not_a_log_read_error(tmp_path, monkeypatch):
    path = builders.write_json_mcap(tmp_path / "ok.mcap", steps())

    def broken(self, frame):
        raise ZeroDivisionError("a bug")

    monkeypatch.setattr(core.logs.reader.Assembler, "push", broken)
    with pytest.raises(ZeroDivisionError, match="a bug"):
        read(path)


def test_memory_errors_in_a_decoder_are_not_blamed_on_the_file(tmp_path, monkeypatch):
    path = builders.write_json_mcap(tmp_path / "ok.mcap", steps())

    def exhausted(payload):
        raise MemoryError

    monkeypatch.setattr(core.logs._mcap_decode.json, "loads", exhausted)
    with pytest.raises(MemoryError):
        read(path)


def test_any_exception_of_a_csv_parser_names_the_file_and_place(tmp_path, monkeypatch):
    path = tmp_path / "log.csv"
    path.write_text("x,a,r\n" + "1,0,0\n" * 5)

    def odd(*args, **kwargs):
        raise OSError(json.dumps({"odd": "library error"}))

    monkeypatch.setattr(core.logs._csv.pacsv, "open_csv", odd)
    spec = LogSpec(format="csv", state=["x"], action="a", reward="r")
    with pytest.raises(LogReadError) as info:
        read(path, spec)
    assert info.value.message == (
        f'Cannot read {path}: the header or the first data row: OSError: {{"odd": "library error"}}'
    )
