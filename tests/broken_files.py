"""A corpus of broken and hostile log files, generated (nothing binary is committed).

Each :class:`Case` is a file (name and bytes), the log spec to read it with, and the exact
message the reader must give, as a regular expression with ``{file}`` where the file is named
(the path in the CLI, "the uploaded log" over HTTP). Regex only where a number depends on the
mcap writer's layout (byte offsets, CRCs); every message names the place.

Run ``python -m tests.broken_files OUT_DIR`` to write the files and a ``cases.json`` manifest.
"""

from __future__ import annotations

import json
import random
import re
import sys
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import lz4.frame
import zstandard
from mcap.data_stream import RecordBuilder
from mcap.opcode import Opcode
from mcap.records import Channel, Chunk, DataEnd, Footer, Header, Message, Schema
from mcap.writer import CompressionType

from tests.core.logs import builders

CSV_SPEC: dict[str, Any] = {
    "format": "csv",
    "state": ["x"],
    "action": "a",
    "reward": "r",
    "episode": "episode",
    "time": "t",
}
MCAP_SPEC: dict[str, Any] = {
    "format": "mcap",
    "topic": "/step",
    "state": ["x"],
    "action": "a",
    "reward": "r",
}
MAGIC = b"\x89MCAP0\r\n"
# Bombs inflate to this many bytes (past the server's 64 MiB record cap), cheap to build
# (streamed) and small on disk; bench/bombs.py builds the 2 GiB ones of issue 12.
BOMB_BYTES = 80 * 1024 * 1024
BOMB_DECLARED = 1000
_NUM = r"\d+"


@dataclass(frozen=True)
class Case:
    """One broken file and what reading it must say."""

    name: str
    filename: str
    content: bytes
    spec: dict[str, Any]
    detail: str  # regex; "{file}" is replaced by the escaped file name

    def pattern(self, file: str) -> str:
        """The full-match pattern of the message for ``file``."""
        return f"Cannot read {re.escape(file)}: " + self.detail.replace("{file}", re.escape(file))


def _csv(rows: list[str]) -> bytes:
    return ("\n".join(["episode,t,x,a,r", *rows]) + "\n").encode()


GOOD_ROWS = [f"0,{i}.0,{i % 3},{i % 2},1.0" for i in range(6)]


def _json_mcap(
    tmp: Path, n: int = 40, compression: CompressionType = CompressionType.ZSTD
) -> bytes:
    messages = [("/step", i, {"x": float(i % 3), "a": float(i % 2), "r": 1.0}) for i in range(n)]
    path = builders.write_json_mcap(tmp / "good.mcap", messages, compression=compression)
    return path.read_bytes()


def _records(*records: Any) -> bytes:
    """A minimal unindexed MCAP file of ``records`` (Header, records, DataEnd, Footer)."""
    builder = RecordBuilder()
    Header(profile="", library="sigmaq-corpus").write(builder)
    for record in records:
        record.write(builder)
    DataEnd(data_section_crc=0).write(builder)
    Footer(summary_start=0, summary_offset_start=0, summary_crc=0).write(builder)
    return MAGIC + builder.end() + MAGIC


def _step_records(
    encoding: str = "json", schema_encoding: str = "jsonschema", data: bytes = b"{}"
) -> tuple[Schema, Channel]:
    name = "sigmaq_msgs/msg/Step" if schema_encoding == "ros2msg" else "Step"
    schema = Schema(id=1, name=name, encoding=schema_encoding, data=data)
    channel = Channel(id=1, topic="/step", message_encoding=encoding, schema_id=1, metadata={})
    return schema, channel


def _message(payload: bytes) -> Message:
    return Message(channel_id=1, sequence=0, log_time=1, publish_time=1, data=payload)


def _chunk_of(compression: str, data: bytes, declared: int) -> Chunk:
    return Chunk(
        compression=compression,
        data=data,
        message_start_time=1,
        message_end_time=1,
        uncompressed_crc=0,
        uncompressed_size=declared,
    )


def _inner(schema: Schema, channel: Channel) -> bytes:
    builder = RecordBuilder()
    schema.write(builder)
    channel.write(builder)
    _message(json.dumps({"x": 0.0, "a": 0.0, "r": 0.0}).encode()).write(builder)
    return builder.end()


def zstd_bomb(total: int = BOMB_BYTES, declared: int = BOMB_DECLARED) -> bytes:
    """An MCAP file whose zstd chunk declares ``declared`` bytes and inflates to ``total``.

    The frame carries its true content size, so a reader that follows the frame allocates it.
    """
    schema, channel = _step_records()
    compressor = zstandard.ZstdCompressor(level=3).compressobj(size=total)
    zeros = bytes(1 << 20)
    parts = [compressor.compress(_inner(schema, channel))]
    left = total - len(_inner(schema, channel))
    while left > 0:
        piece = zeros[: min(left, len(zeros))]
        parts.append(compressor.compress(piece))
        left -= len(piece)
    parts.append(compressor.flush())
    return _records(schema, channel, _chunk_of("zstd", b"".join(parts), declared))


def lz4_bomb(total: int = BOMB_BYTES, declared: int = BOMB_DECLARED) -> bytes:
    """An MCAP file whose lz4 chunk declares ``declared`` bytes and inflates to ``total``."""
    schema, channel = _step_records()
    compressor = lz4.frame.LZ4FrameCompressor()
    zeros = bytes(1 << 20)
    inner = _inner(schema, channel)
    parts = [compressor.begin(), compressor.compress(inner)]
    left = total - len(inner)
    while left > 0:
        piece = zeros[: min(left, len(zeros))]
        parts.append(compressor.compress(piece))
        left -= len(piece)
    parts.append(compressor.flush())
    return _records(schema, channel, _chunk_of("lz4", b"".join(parts), declared))


def _truncated_mid_chunk(tmp: Path) -> bytes:
    data = _json_mcap(tmp, 200, CompressionType.NONE)
    chunk = data.index(bytes([Opcode.CHUNK]), len(MAGIC))
    return data[: chunk + 200]


def _bad_crc(tmp: Path) -> bytes:
    data = bytearray(_json_mcap(tmp, 5, CompressionType.NONE))
    at = data.index(b'"x": 2.0')
    data[at + 6] = ord("7")
    return bytes(data)


def _oversized_record(tmp: Path) -> bytes:
    data = bytearray(_json_mcap(tmp, 5, CompressionType.NONE))
    chunk = data.index(bytes([Opcode.CHUNK]), len(MAGIC))
    data[chunk + 1 : chunk + 9] = (1 << 40).to_bytes(8, "little")
    return bytes(data)


def _corrupt_zstd(tmp: Path) -> bytes:
    data = bytearray(_json_mcap(tmp, 20))
    frame = data.index(b"\x28\xb5\x2f\xfd")
    data[frame + 5] ^= 0xFF
    return bytes(data)


def _single(encoding: str, schema_encoding: str, schema: bytes, payload: bytes) -> bytes:
    records = _step_records(encoding, schema_encoding, schema)
    return _records(*records, _message(payload))


_Row = tuple[str, str, Callable[[], bytes], dict[str, Any], str]


def build(tmp: Path) -> list[Case]:
    """Every case; ``tmp`` is a scratch directory for the mcap writer."""
    return [Case(n, f, make(), spec, detail) for n, f, make, spec, detail in _table(tmp)]


def _table(tmp: Path) -> list[_Row]:
    """The cases with their contents still to be made (cheap to list)."""
    rng = random.Random(12)

    def mcap() -> bytes:
        return _json_mcap(tmp)

    utf8 = "is not valid UTF-8 text"
    long_line = (
        "is longer than the line length limit of 2097152 bytes (2 MiB); a CSV log needs one "
        "step per line"
    )
    bomb = (
        rf"the chunk at byte {_NUM} inflates to more bytes than the 1000 it declares \(over 1000 "
        r"bytes\); the file is corrupt or a decompression bomb"
    )
    return [
        (
            "empty",
            "empty.csv",
            lambda: b"",
            CSV_SPEC,
            re.escape("the file is empty (expected a header line)"),
        ),
        (
            "junk",
            "junk.csv",
            lambda: b"\xff\xfe" + rng.randbytes(4000),
            CSV_SPEC,
            re.escape(f"the header line {utf8} (byte 0xff at position 1 of the line)"),
        ),
        (
            "ragged",
            "ragged.csv",
            lambda: _csv([*GOOD_ROWS[:2], "0,2.0,1", *GOOD_ROWS[3:]]),
            CSV_SPEC,
            re.escape("data row 3 has 3 fields, expected 5 ('0,2.0,1')"),
        ),
        (
            "wrong-delimiter",
            "semicolons.csv",
            lambda: _csv(GOOD_ROWS).replace(b",", b";"),
            CSV_SPEC,
            re.escape(
                "columns ['x', 'a', 'r', 'episode', 't'] not found; the file has "
                "['episode;t;x;a;r']"
            ),
        ),
        (
            "nan-state",
            "nan.csv",
            lambda: _csv([GOOD_ROWS[0], "0,1.0,nan,0,1.0"]),
            CSV_SPEC,
            re.escape("row 2, column 'x': expected a finite number, found nan"),
        ),
        (
            "inf-reward",
            "inf.csv",
            lambda: _csv([GOOD_ROWS[0], "0,1.0,1,0,inf"]),
            CSV_SPEC,
            re.escape("row 2, column 'r': expected a finite number, found inf"),
        ),
        (
            "header-not-utf8",
            "header.csv",
            lambda: _csv(GOOD_ROWS).replace(b"episode", b"epis\xffode", 1),
            CSV_SPEC,
            re.escape(f"the header line {utf8} (byte 0xff at position 5 of the line)"),
        ),
        (
            "data-not-utf8",
            "data.csv",
            lambda: _csv([GOOD_ROWS[0], "0,1.0,\xff1,0,1.0", *GOOD_ROWS[2:]]).replace(
                "\xff".encode(), b"\xff"
            ),
            CSV_SPEC,
            re.escape(f"data row 2 {utf8} (byte 0xff at position 7 of the line)"),
        ),
        (
            "long-line",
            "long.csv",
            lambda: _csv([GOOD_ROWS[0], "0,1.0,1,0," + "9" * 10_000_000, *GOOD_ROWS[2:]]),
            CSV_SPEC,
            re.escape(f"data row 2 {long_line}"),
        ),
        (
            "mcap-named-csv",
            "log.csv",
            mcap,
            CSV_SPEC,
            re.escape(f"the header line {utf8} (byte 0x89 at position 1 of the line)"),
        ),
        (
            "csv-named-mcap",
            "log.mcap",
            lambda: _csv(GOOD_ROWS),
            MCAP_SPEC,
            re.escape(
                "the MCAP file is corrupt at byte 0 (not a valid MCAP file, invalid magic: "
                f"{tuple(_csv(GOOD_ROWS)[:8])})"
            ),
        ),
        (
            "truncated-mid-chunk",
            "truncated.mcap",
            lambda: _truncated_mid_chunk(tmp),
            MCAP_SPEC,
            rf"the MCAP file is truncated at byte {_NUM} \(a CHUNK record needs {_NUM} bytes, "
            rf"{_NUM} remain\)",
        ),
        (
            "bad-crc",
            "crc.mcap",
            lambda: _bad_crc(tmp),
            MCAP_SPEC,
            rf"the chunk at byte {_NUM} fails its CRC check \(expected {_NUM}, calculated {_NUM}\)",
        ),
        (
            "oversized-record",
            "oversized.mcap",
            lambda: _oversized_record(tmp),
            MCAP_SPEC,
            rf"the record at byte {_NUM}: CHUNK record has length 1099511627776 that exceeds "
            rf"limit {_NUM}; the limit is log.record_size_limit = {_NUM} bytes",
        ),
        (
            "chunk-declares-too-much",
            "declared.mcap",
            lambda: _records(*_step_records(), _chunk_of("", b"", 1 << 40)),
            MCAP_SPEC,
            rf"the chunk at byte {_NUM} declares 1099511627776 bytes \(uncompressed\), which "
            rf"exceeds the record size limit of {_NUM} bytes \(log.record_size_limit\)",
        ),
        ("zstd-bomb", "zstd_bomb.mcap", zstd_bomb, MCAP_SPEC, bomb),
        ("lz4-bomb", "lz4_bomb.mcap", lz4_bomb, MCAP_SPEC, bomb),
        (
            "corrupt-zstd",
            "flipped.mcap",
            lambda: _corrupt_zstd(tmp),
            MCAP_SPEC,
            rf"the MCAP file is corrupt at byte {_NUM} \(zstd decompress error: Data corruption "
            r"detected\)",
        ),
        (
            "unknown-compression",
            "brotli.mcap",
            lambda: _records(*_step_records(), _chunk_of("brotli", b"xx", 2)),
            MCAP_SPEC,
            rf"the chunk at byte {_NUM} uses compression 'brotli'; expected 'zstd', 'lz4' or none",
        ),
        (
            "wrong-schema-encoding",
            "cbor.mcap",
            lambda: _single("cbor", "jsonschema", b"{}", b"\xa0"),
            MCAP_SPEC,
            re.escape(
                "topic '/step' has message encoding 'cbor' with schema encoding 'jsonschema'; "
                "expected json, protobuf (protobuf schema) or cdr (ros2msg schema)"
            ),
        ),
        (
            "garbage-ros2msg",
            "ros2.mcap",
            lambda: _single("cdr", "ros2msg", b"%%% not a message definition", b"\0\1\0\0"),
            MCAP_SPEC,
            re.escape(
                "the schema of topic '/step' cannot be used: '%%%' is an invalid message name. "
                "It should have the pattern '^[A-Z][A-Za-z0-9]*$'"
            ),
        ),
        (
            "garbage-protobuf-schema",
            "proto.mcap",
            lambda: _single("protobuf", "protobuf", b"\xff\xff\xff", b""),
            MCAP_SPEC,
            re.escape(
                "the schema of topic '/step' cannot be used: Error parsing message with type "
                "'google.protobuf.FileDescriptorSet': Wire format was corrupt"
            ),
        ),
        (
            "garbage-cdr-payload",
            "cdr.mcap",
            lambda: _single("cdr", "ros2msg", b"float64 x\nfloat64 a\nfloat64 r", b"\0\1"),
            MCAP_SPEC,
            re.escape(
                "message 1 on topic '/step' cannot be decoded as cdr: Invalid CDR data size 2, "
                "must contain at least a 4-byte header"
            ),
        ),
        (
            "bad-json-payload",
            "json.mcap",
            lambda: _single("json", "jsonschema", b"{}", b"{not json"),
            MCAP_SPEC,
            re.escape(
                "message 1 on topic '/step' cannot be decoded as json: Expecting property name "
                "enclosed in double quotes: line 1 column 2 (char 1)"
            ),
        ),
        (
            "unknown-topic",
            "topic.mcap",
            mcap,
            {**MCAP_SPEC, "topic": "/nope"},
            re.escape("topic '/nope' not found; the file has topics ['/step']"),
        ),
    ]


CASE_NAMES = [row[0] for row in _table(Path())]


def main(argv: list[str]) -> int:
    """Write the corpus and ``cases.json`` into ``argv[0]``."""
    out = Path(argv[0])
    out.mkdir(parents=True, exist_ok=True)
    manifest = []
    for case in build(out):
        (out / case.filename).write_bytes(case.content)
        manifest.append({"name": case.name, "file": case.filename, "spec": case.spec})
    (out / "cases.json").write_text(json.dumps(manifest, indent=2) + "\n")
    return 0


if __name__ == "__main__":
    raise SystemExit(main(sys.argv[1:]))
