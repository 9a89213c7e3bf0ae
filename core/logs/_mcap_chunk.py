"""Bounded decompression of MCAP chunks: a chunk never inflates past what it declares.

``mcap.stream_reader.get_chunk_data_stream`` decompresses a whole chunk at once, and zstandard
then follows the frame's own content size while lz4 has no bound at all: a 65 KB file can
inflate to gigabytes before any check runs (issue 12, item 5). Here the chunk's declared
uncompressed size is first checked against the record size limit, then the data is inflated
in pieces and refused as soon as it produces one byte more than declared, so at most
``min(declared, limit) + 1`` bytes are ever held, whatever the frames claim.
"""

from __future__ import annotations

import zlib

import lz4.frame
import zstandard
from mcap.records import Chunk

from core.errors import LogReadError

__all__ = ["chunk_data"]

# Inflate in pieces of this size: small enough that the refusal of a bomb costs little.
_PIECE = 1 << 20


def chunk_data(chunk: Chunk, *, limit: int, path: str, where: str) -> bytes | bytearray:
    """The uncompressed records of ``chunk``, checked against its size and CRC.

    Args:
        chunk: The Chunk record (its ``data`` is still compressed).
        limit: ``record_size_limit`` in bytes.
        path: The file, for error messages.
        where: The chunk's place in the file (``"the chunk at byte 1234"``).

    Raises:
        LogReadError: The declared size exceeds ``limit``, the data inflates to more or less
            than declared, the compression is unknown or the CRC does not match.
    """
    declared = chunk.uncompressed_size
    if declared > limit:
        msg = (
            f"Cannot read {path}: {where} declares {declared} bytes (uncompressed), which "
            f"exceeds the record size limit of {limit} bytes (log.record_size_limit)"
        )
        raise LogReadError(msg, file=path, limit=limit, length=declared, position=where)
    data: bytes | bytearray
    if chunk.compression == "zstd":
        data = _zstd(chunk.data, declared)
    elif chunk.compression == "lz4":
        data = _lz4(chunk.data, declared)
    elif chunk.compression == "":
        data = chunk.data
    else:
        msg = (
            f"Cannot read {path}: {where} uses compression {chunk.compression!r}; expected "
            "'zstd', 'lz4' or none"
        )
        raise LogReadError(msg, file=path, position=where, compression=chunk.compression)
    size = len(data)
    if size != declared:
        # The error's traceback keeps this frame alive while the service answers: free the
        # buffer first, or concurrent refusals each hold a chunk's worth of memory.
        del data
        more = "more" if size > declared else "fewer"
        found = f"{size}" if size <= declared else f"over {declared}"
        msg = (
            f"Cannot read {path}: {where} inflates to {more} bytes than the {declared} it "
            f"declares ({found} bytes); the file is corrupt or a decompression bomb"
        )
        raise LogReadError(msg, file=path, position=where, length=declared)
    if chunk.uncompressed_crc != 0:
        crc = zlib.crc32(data)
        if crc != chunk.uncompressed_crc:
            del data
            msg = (
                f"Cannot read {path}: {where} fails its CRC check (expected "
                f"{chunk.uncompressed_crc}, calculated {crc})"
            )
            raise LogReadError(msg, file=path, position=where)
    return data


def _zstd(data: bytes, declared: int) -> bytearray:
    """At most ``declared + 1`` bytes of the zstd frames in ``data``."""
    # One buffer of the declared size, filled in place: joining pieces would hold it twice.
    out = bytearray(declared + 1)
    view = memoryview(out)
    have = 0
    # The stream reader inflates on demand and ignores the frame's content size.
    with zstandard.ZstdDecompressor().stream_reader(data, read_across_frames=True) as reader:
        while have <= declared:
            n = reader.readinto(view[have : have + min(_PIECE, declared + 1 - have)])
            if not n:
                break
            have += n
    view.release()
    del out[have:]
    return out


def _lz4(data: bytes, declared: int) -> bytes:
    """At most ``declared + 1`` bytes of the lz4 frame in ``data``."""
    return bytes(lz4.frame.LZ4FrameDecompressor().decompress(data, max_length=declared + 1))
