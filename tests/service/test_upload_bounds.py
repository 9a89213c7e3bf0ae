"""Multipart bounds beyond the file's size (issue 12, item 6): parts, text bytes, headers.

600 text parts of 1 MiB each were once accepted (201, +580 MB of memory); each bound now
answers 413 as soon as it is passed, long before the end of the body, and leaves nothing in
the data directory.
"""

from __future__ import annotations

import asyncio
import json
from collections.abc import Iterator
from pathlib import Path

import pytest
from fastapi.testclient import TestClient

from service.errors import PayloadTooLarge
from service.upload import FIELD_LIMIT, MAX_PARTS, receive_upload
from tests.service.conftest import LOG_SPEC, chain_log, problem
from tests.service.test_upload import Feed

BOUNDARY = "bounds-test-boundary"
MIB = 1024 * 1024


def _part(name: str, value: bytes, headers: str = "") -> bytes:
    head = f'--{BOUNDARY}\r\nContent-Disposition: form-data; name="{name}"\r\n{headers}\r\n'
    return head.encode() + value + b"\r\n"


def _ordinary() -> list[bytes]:
    return [
        _part("spec", json.dumps(LOG_SPEC).encode()),
        _part("file", chain_log().encode(), "Content-Type: text/csv\r\n"),
    ]


class Body:
    """A streamed request body: the parts, then the closing boundary."""

    def __init__(self, parts: Iterator[bytes]) -> None:
        self.parts = parts

    def __iter__(self) -> Iterator[bytes]:
        yield from self.parts
        yield f"--{BOUNDARY}--\r\n".encode()


def _post(client: TestClient, body: Body) -> object:
    return client.post(
        "/v1/datasets",
        content=iter(body),
        headers={"content-type": f"multipart/form-data; boundary={BOUNDARY}"},
    )


def _datasets(data_dir: Path) -> set[str]:
    folder = data_dir / "datasets"
    return {p.name for p in folder.iterdir()} if folder.exists() else set()


def test_600_text_parts_of_1_mib_are_refused_at_the_second(
    client: TestClient, data_dir: Path
) -> None:
    before = _datasets(data_dir)
    body = Body(_part(f"f{i}", b"v" * MIB) for i in range(600))
    detail = problem(_post(client, body), 413)["detail"]
    assert detail == (
        f"the form's text parts are larger than {FIELD_LIMIT} bytes in all (at part 'f1'); "
        "the spec is the only text part needed"
    )
    assert _datasets(data_dir) == before


def test_more_than_max_parts_is_a_413_naming_the_bound(client: TestClient, data_dir: Path) -> None:
    before = _datasets(data_dir)
    body = Body(iter([*_ordinary(), *(_part(f"x{i}", b"") for i in range(10_000))]))
    detail = problem(_post(client, body), 413)["detail"]
    assert detail == f"the form has more than {MAX_PARTS} parts; send two: 'file' and 'spec'"
    assert _datasets(data_dir) == before


@pytest.mark.parametrize(
    "headers", ["X-Junk: " + "j" * 5000 + "\r\n", "".join(f"X-{i}: v\r\n" for i in range(9))]
)
def test_a_part_with_a_huge_header_or_too_many_is_a_400(client: TestClient, headers: str) -> None:
    body = Body(iter([_part("spec", b"{}", headers), *_ordinary()]))
    detail = problem(_post(client, body), 400)["detail"]
    assert detail.startswith("the multipart body cannot be parsed: Maximum header")


@pytest.mark.parametrize("extra", [0, MAX_PARTS - 2])
def test_an_upload_within_every_bound_is_accepted(client: TestClient, extra: int) -> None:
    body = Body(iter([*_ordinary(), *(_part(f"note{i}", b"hi") for i in range(extra))]))
    response = _post(client, body)
    assert response.status_code == 201, response.text  # type: ignore[attr-defined]


def test_the_receiver_stops_reading_at_the_bound_not_at_the_end(tmp_path: Path) -> None:
    body = b"".join(_part(f"f{i}", b"v" * MIB) for i in range(600)) + b"--" + BOUNDARY.encode()
    feed = Feed(body, chunk=64 * 1024)
    feed.scope["headers"] = [
        (b"content-type", f"multipart/form-data; boundary={BOUNDARY}".encode())
    ]
    with pytest.raises(PayloadTooLarge):
        asyncio.run(receive_upload(feed.request(), tmp_path / "f", limit=10))
    # One MiB of text is 16 chunks; it stopped within the second part, not after 600 MiB.
    assert feed.pulled <= 2 * 16 + 1
