"""Bounds on reading an uploaded .npz before anything is decompressed: a small archive can
declare gigabytes (a zip bomb). The zip's central directory gives each member's uncompressed
size, and each .npy member's header its shape and dtype; both are checked against the limits
here, from the first bytes of each member only, so the read that follows allocates at most
what the limits allow (a member larger than its declared size fails zipfile's own check)."""

from __future__ import annotations

import math
import zipfile
from pathlib import Path

import numpy as np

from services.sensors.schema import Problem

MAX_MEMBERS = 64  # the format has at most 9 arrays; synthetic files add a few truth_* ones
MAX_META_BYTES = 64 * 1024  # the metadata JSON (subject, devices, notes)
META = "meta"
HEADER_READERS = {(1, 0): np.lib.format.read_array_header_1_0,
                  (2, 0): np.lib.format.read_array_header_2_0}


def default_max_bytes() -> int:
    """The decompressed size an upload may have in all (settings: GRIP_MAX_SESSION_MB)."""
    from services.settings import get_settings

    return int(get_settings().max_session_mb * 1e6)


def _mb(n: float) -> str:
    return f"{n / 1e6:,.1f} MB"


def _member_problem(zf: zipfile.ZipFile, info: zipfile.ZipInfo, limit: int) -> str | None:
    """What is wrong with one member, judged from its header; None: it may be read."""
    name = info.filename.removesuffix(".npy")
    if info.file_size > limit:
        return f"decompresses to {_mb(info.file_size)}; the limit is {_mb(limit)}"
    if not info.filename.endswith(".npy"):
        return None  # reported by the reader as a foreign file; its size is bounded above
    try:
        with zf.open(info) as f:
            version = np.lib.format.read_magic(f)
            read = HEADER_READERS.get(version)
            if read is None:
                return f"is a .npy file of version {version}; versions 1.0 and 2.0 are read"
            shape, _, dtype = read(f)
    except (ValueError, OSError, EOFError, zipfile.BadZipFile) as e:
        return f"cannot be read ({e}); arrays must be plain numbers"
    if dtype.hasobject:
        return "holds Python objects; arrays must be plain numbers"
    if dtype.kind == "c":
        return ("holds complex numbers; every sample must be a real number (give the real "
                "values only)")
    declared = math.prod(shape) * dtype.itemsize
    if declared > limit:
        return (f"declares shape {'×'.join(map(str, shape))} of {dtype} "
                f"({_mb(declared)}); the limit is {_mb(limit)}")
    if name == META and declared > MAX_META_BYTES:
        return (f"is {_mb(declared)} of metadata; at most {MAX_META_BYTES // 1024} kB "
                "(subject, devices and short notes)")
    if declared > info.file_size:
        return (f"declares {_mb(declared)} of data but holds {_mb(info.file_size)}; the "
                "archive is damaged")
    return None


def npz_problems(path: str | Path, max_bytes: int | None = None) -> list[Problem]:
    """Problems that forbid reading the .npz at `path` at all (empty: safe to read): more
    members than the format has, members or a total that decompress past `max_bytes`
    (default: settings), object or complex arrays, oversized metadata."""
    limit = default_max_bytes() if max_bytes is None else max_bytes
    try:
        zf = zipfile.ZipFile(path)
    except (OSError, zipfile.BadZipFile, ValueError):
        return []  # not a zip: np.load reports what it is
    with zf:
        members = zf.infolist()
        if len(members) > MAX_MEMBERS:
            return [Problem(field="file", problem=f"holds {len(members)} files; a session has "
                                                  f"at most {MAX_MEMBERS} arrays")]
        total = sum(m.file_size for m in members)
        problems = [Problem(field=m.filename.removesuffix(".npy"), problem=p)
                    for m in members if (p := _member_problem(zf, m, limit)) is not None]
        if total > limit and not problems:
            problems.append(Problem(field="file", problem=f"decompresses to {_mb(total)} in "
                                                          f"all; the limit is {_mb(limit)}"))
    return problems
