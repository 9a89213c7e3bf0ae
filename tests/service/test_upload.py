"""The multipart receiver: streams to disk and stops as soon as the file passes the limit."""

from __future__ import annotations

import asyncio
import re
from pathlib import Path

import pytest
from starlette.requests import Request

from service.errors import PayloadTooLarge
from service.upload import FIELD_LIMIT, MalformedUpload, Upload, receive_upload

BOUNDARY = "sigmaq-test-boundary"


def _body(file_bytes: bytes, spec: str = "{}") -> bytes:
    return (
        (
            f"--{BOUNDARY}\r\n"
            'Content-Disposition: form-data; name="spec"\r\n\r\n'
            f"{spec}\r\n"
            f"--{BOUNDARY}\r\n"
            'Content-Disposition: form-data; name="file"; filename="../x.csv"\r\n'
            "Content-Type: text/csv\r\n\r\n"
        ).encode()
        + file_bytes
        + f"\r\n--{BOUNDARY}--\r\n".encode()
    )


class Feed:
    """An ASGI request whose body arrives in chunks; counts the chunks the app pulled."""

    def __init__(self, body: bytes, chunk: int, headers: dict[str, str] | None = None) -> None:
        self.chunks = [body[i : i + chunk] for i in range(0, len(body), chunk)]
        self.pulled = 0
        hdrs = {"content-type": f"multipart/form-data; boundary={BOUNDARY}", **(headers or {})}
        self.scope = {
            "type": "http",
            "method": "POST",
            "path": "/v1/datasets",
            "headers": [(k.encode(), v.encode()) for k, v in hdrs.items()],
        }

    async def receive(self) -> dict[str, object]:
        if self.pulled < len(self.chunks):
            self.pulled += 1
            more = self.pulled < len(self.chunks)
            return {"type": "http.request", "body": self.chunks[self.pulled - 1], "more_body": more}
        return {"type": "http.request", "body": b"", "more_body": False}

    def request(self) -> Request:
        return Request(self.scope, self.receive)


def _receive(feed: Feed, dest: Path, limit: int) -> Upload:
    return asyncio.run(receive_upload(feed.request(), dest, limit=limit))


def test_the_file_part_is_written_to_disk_and_text_parts_kept(tmp_path: Path) -> None:
    data = bytes(range(256)) * 40
    feed = Feed(_body(data, '{"format": "csv"}'), chunk=100)
    upload = _receive(feed, tmp_path / "f", limit=len(data))
    assert (tmp_path / "f").read_bytes() == data
    assert upload.size == len(data)
    assert upload.fields == {"spec": '{"format": "csv"}'}
    assert feed.pulled == len(feed.chunks)


def test_the_limit_stops_the_upload_while_it_streams(tmp_path: Path) -> None:
    feed = Feed(_body(b"x" * 100_000), chunk=1000)
    msg = (
        "the uploaded file is larger than the limit of 5000 bytes; split the log or ask "
        "the operator to raise SIGMAQ_MAX_UPLOAD_BYTES"
    )
    with pytest.raises(PayloadTooLarge, match=f"^{re.escape(msg)}$"):
        _receive(feed, tmp_path / "f", limit=5000)
    # It stopped reading a few chunks past the limit, not at the end of the body.
    assert feed.pulled <= 7
    assert (tmp_path / "f").stat().st_size <= 5000


def test_a_declared_length_far_over_the_limit_is_refused_before_reading(tmp_path: Path) -> None:
    feed = Feed(_body(b"x" * 10), chunk=10, headers={"content-length": str(10**12)})
    with pytest.raises(PayloadTooLarge):
        _receive(feed, tmp_path / "f", limit=1000)
    assert feed.pulled == 0
    assert not (tmp_path / "f").exists()


def test_a_text_part_is_capped(tmp_path: Path) -> None:
    feed = Feed(_body(b"x", spec="s" * (FIELD_LIMIT + 1)), chunk=65536)
    msg = (
        f"the form's text parts are larger than {FIELD_LIMIT} bytes in all (at part 'spec'); "
        "the spec is the only text part needed"
    )
    with pytest.raises(PayloadTooLarge, match=f"^{re.escape(msg)}$"):
        _receive(feed, tmp_path / "f", limit=10)


def test_a_truncated_body_is_malformed(tmp_path: Path) -> None:
    body = _body(b"abc")
    feed = Feed(body[: len(body) - 10], chunk=50)
    msg = "the multipart body ended before its closing boundary (truncated upload?)"
    with pytest.raises(MalformedUpload, match=f"^{re.escape(msg)}$"):
        _receive(feed, tmp_path / "f", limit=1000)
