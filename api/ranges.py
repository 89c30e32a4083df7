"""Serving blobs with HTTP range requests (RFC 9110: a single byte range)."""

from __future__ import annotations

import re

from fastapi import HTTPException, status
from fastapi.responses import StreamingResponse

from services.store.blobs import BlobNotFound, BlobStore

_RANGE = re.compile(r"^bytes=(\d*)-(\d*)$")


def parse_range(header: str | None, size: int) -> tuple[int, int] | None:
    """[start, stop) asked for by a Range header; None for the whole file. Raises 416 for a
    range outside the file or one that cannot be read."""
    if not header:
        return None
    m = _RANGE.match(header.strip())
    if m is None or (not m.group(1) and not m.group(2)):
        raise _unsatisfiable(size, "only one byte range of the form bytes=START-END is served")
    first, last = m.group(1), m.group(2)
    if not first:  # suffix: the last N bytes
        n = int(last)
        if n == 0:
            raise _unsatisfiable(size, "an empty suffix range")
        return max(0, size - n), size
    start = int(first)
    stop = size if not last else min(size, int(last) + 1)
    if start >= size or stop <= start:
        raise _unsatisfiable(size, f"the range starts past the end ({size} bytes)")
    return start, stop


def _unsatisfiable(size: int, why: str) -> HTTPException:
    return HTTPException(status.HTTP_416_RANGE_NOT_SATISFIABLE, why,
                         headers={"Content-Range": f"bytes */{size}"})


def blob_response(blobs: BlobStore, key: str, range_header: str | None, content_type: str,
                  filename: str) -> StreamingResponse:
    """The blob as a download, or the asked-for part of it (206)."""
    try:
        size = blobs.size(key)
    except BlobNotFound:
        raise HTTPException(status.HTTP_404_NOT_FOUND, "the file is missing from storage"
                            ) from None
    span = parse_range(range_header, size)
    headers = {"Accept-Ranges": "bytes",
               "Content-Disposition": f'attachment; filename="{filename}"'}
    if span is None:
        headers["Content-Length"] = str(size)
        return StreamingResponse(blobs.read(key), media_type=content_type, headers=headers)
    start, stop = span
    headers.update({"Content-Range": f"bytes {start}-{stop - 1}/{size}",
                    "Content-Length": str(stop - start)})
    return StreamingResponse(blobs.read(key, start, stop), status_code=206,
                             media_type=content_type, headers=headers)
