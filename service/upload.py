"""Streaming ``multipart/form-data`` uploads: the file part goes to disk as it arrives.

Starlette's ``request.form()`` would accept the whole body before the handler could apply a
size limit; here the parser is fed chunk by chunk, the file part is written straight to a
file, and the limit is enforced while streaming (the request fails with 413 as soon as the
file grows past it, and the partial file is removed). Text parts (the spec) are kept in
memory, so everything else is bounded too (413 as soon as a bound is passed): at most
:data:`MAX_PARTS` parts and :data:`FIELD_LIMIT` bytes of text parts in all; python-multipart
bounds each part's headers (8 lines of at most 4 KiB; beyond that the body is malformed, 400).
The client's file name is never used for anything.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import IO

from python_multipart.multipart import MultipartParser, parse_options_header
from starlette.requests import Request

from service.errors import PayloadTooLarge, ServiceError, UnprocessableRequest

__all__ = [
    "FIELD_LIMIT",
    "MAX_PARTS",
    "MalformedUpload",
    "UnsupportedMediaType",
    "Upload",
    "receive_upload",
]

FIELD_LIMIT = 1024 * 1024
"""Largest total size of the text parts of one upload (the spec), in bytes."""
MAX_PARTS = 8
"""Most parts an upload may have (it needs two: ``file`` and ``spec``)."""
# Room for the multipart boundaries, part headers and text fields beyond the file itself.
_OVERHEAD = FIELD_LIMIT + 64 * 1024


class UnsupportedMediaType(ServiceError):
    """The request body is not ``multipart/form-data``."""

    status = 415
    slug = "unsupported-media-type"
    title = "Unsupported media type"


class MalformedUpload(ServiceError):
    """The multipart body cannot be parsed."""

    status = 400
    slug = "malformed-upload"
    title = "Malformed upload"


@dataclass
class Upload:
    """What a multipart request held.

    Attributes:
        size: Bytes of the file part (0 if there was none).
        has_file: Whether a part named ``file_field`` was present.
        fields: The text parts, by name (UTF-8).
    """

    size: int = 0
    has_file: bool = False
    fields: dict[str, str] = field(default_factory=dict)


class _Receiver:
    """Multipart callbacks that route the file part to ``out`` and the rest to memory."""

    def __init__(self, out: IO[bytes], file_field: str, limit: int) -> None:
        self.out = out
        self.file_field = file_field
        self.limit = limit
        self.upload = Upload()
        self._header_field = b""
        self._header_value = b""
        self._name: str | None = None
        self._is_file = False
        self._text = bytearray()
        self._text_total = 0
        self._parts = 0
        self.ended = False

    def on_end(self) -> None:
        self.ended = True

    def on_part_begin(self) -> None:
        self._parts += 1
        if self._parts > MAX_PARTS:
            msg = f"the form has more than {MAX_PARTS} parts; send two: 'file' and 'spec'"
            raise PayloadTooLarge(msg, limit=MAX_PARTS)
        self._name = None
        self._is_file = False
        self._text = bytearray()

    def on_header_field(self, data: bytes, start: int, end: int) -> None:
        self._header_field += data[start:end]

    def on_header_value(self, data: bytes, start: int, end: int) -> None:
        self._header_value += data[start:end]

    def on_header_end(self) -> None:
        if self._header_field.lower() == b"content-disposition":
            _, options = parse_options_header(self._header_value)
            self._name = options.get(b"name", b"").decode("utf-8", "replace")
        self._header_field = b""
        self._header_value = b""

    def on_headers_finished(self) -> None:
        self._is_file = self._name == self.file_field
        if self._is_file:
            if self.upload.has_file:
                msg = f"the form has more than one {self.file_field!r} part; send one log file"
                raise UnprocessableRequest(msg)
            self.upload.has_file = True

    def on_part_data(self, data: bytes, start: int, end: int) -> None:
        if self._is_file:
            self.upload.size += end - start
            if self.upload.size > self.limit:
                raise _too_large(self.limit)
            self.out.write(data[start:end])
            return
        self._text += data[start:end]
        self._text_total += end - start
        if self._text_total > FIELD_LIMIT:
            msg = (
                f"the form's text parts are larger than {FIELD_LIMIT} bytes in all "
                f"(at part {self._name!r}); the spec is the only text part needed"
            )
            raise PayloadTooLarge(msg, limit=FIELD_LIMIT)

    def on_part_end(self) -> None:
        if not self._is_file and self._name:
            try:
                self.upload.fields[self._name] = self._text.decode("utf-8")
            except UnicodeDecodeError:
                msg = f"form field {self._name!r} must be UTF-8 text"
                raise UnprocessableRequest(msg) from None


def _too_large(limit: int) -> PayloadTooLarge:
    msg = (
        f"the uploaded file is larger than the limit of {limit} bytes; split the log or ask "
        "the operator to raise SIGMAQ_MAX_UPLOAD_BYTES"
    )
    return PayloadTooLarge(msg, limit=limit)


async def receive_upload(
    request: Request, dest: Path, *, limit: int, file_field: str = "file"
) -> Upload:
    """Stream a multipart request: the ``file_field`` part into ``dest``.

    Args:
        request: The incoming request (its body is consumed).
        dest: Where the file part is written (created; the caller removes it on failure).
        limit: Largest file part accepted, in bytes.
        file_field: Name of the file part.

    Returns:
        The upload's size and text fields.

    Raises:
        UnsupportedMediaType: The body is not ``multipart/form-data`` with a boundary.
        PayloadTooLarge: The file part exceeds ``limit``, the text parts
            :data:`FIELD_LIMIT` or the parts :data:`MAX_PARTS`.
        MalformedUpload: The multipart body is malformed.
    """
    content_type, options = parse_options_header(request.headers.get("content-type"))
    boundary = options.get(b"boundary")
    if content_type != b"multipart/form-data" or not boundary:
        found = request.headers.get("content-type", "none")
        msg = f"expected a multipart/form-data body with parts 'file' and 'spec', got {found!r}"
        raise UnsupportedMediaType(msg)
    declared = request.headers.get("content-length", "")
    if declared.isdigit() and int(declared) > limit + _OVERHEAD:
        raise _too_large(limit)
    with open(dest, "xb") as out:
        receiver = _Receiver(out, file_field, limit)
        parser = MultipartParser(
            boundary,
            {
                "on_part_begin": receiver.on_part_begin,
                "on_header_field": receiver.on_header_field,
                "on_header_value": receiver.on_header_value,
                "on_header_end": receiver.on_header_end,
                "on_headers_finished": receiver.on_headers_finished,
                "on_part_data": receiver.on_part_data,
                "on_part_end": receiver.on_part_end,
                "on_end": receiver.on_end,
            },
        )
        async for chunk in request.stream():
            try:
                parser.write(chunk)
            except ServiceError:
                raise
            except Exception as err:
                msg = f"the multipart body cannot be parsed: {err}"
                raise MalformedUpload(msg) from None
        parser.finalize()
        if not receiver.ended:
            msg = "the multipart body ended before its closing boundary (truncated upload?)"
            raise MalformedUpload(msg)
    return receiver.upload
