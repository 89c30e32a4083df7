"""A raw recording uploaded as one file: a .zip of the generic layout (manifest.yaml at its
top or in a single folder), unpacked safely and calibrated into a session .npz."""

from __future__ import annotations

import tempfile
import zipfile
from pathlib import Path, PurePosixPath

from services.sensors.devices.calibrate import Calibrated
from services.sensors.devices.generic import MANIFEST
from services.sensors.devices.raw import DeviceImportError

MAX_UNPACKED_BYTES = 2_000_000_000  # refuse archives that unpack past this (zip bombs)
MAX_MEMBERS = 256  # a recording is a manifest and a file per device; more is not one


def calibrate_archive(path: str | Path, out: str | Path) -> Calibrated:
    """Unpack the .zip at `path`, calibrate its recording and write the session to `out`."""
    from services.sensors.devices import import_device

    path = Path(path)
    try:
        zf = zipfile.ZipFile(path)
    except (zipfile.BadZipFile, OSError) as e:
        raise DeviceImportError(f"{path.name}: not a readable .zip ({e})") from None
    with zf, tempfile.TemporaryDirectory() as tmp:
        infos = zf.infolist()
        if len(infos) > MAX_MEMBERS:
            raise DeviceImportError(f"{path.name}: holds {len(infos)} files; a recording has "
                                    f"at most {MAX_MEMBERS}")
        if sum(i.file_size for i in infos) > MAX_UNPACKED_BYTES:
            raise DeviceImportError(f"{path.name}: unpacks to more than "
                                    f"{MAX_UNPACKED_BYTES / 1e9:.0f} GB")
        for i in infos:
            p = PurePosixPath(i.filename)
            if p.is_absolute() or ".." in p.parts:
                raise DeviceImportError(f"{path.name}: member {i.filename!r} leaves the archive")
        zf.extractall(tmp)
        manifests = sorted(Path(tmp).rglob(MANIFEST))
        if len(manifests) != 1:
            raise DeviceImportError(f"{path.name}: needs exactly one {MANIFEST} (found "
                                    f"{len(manifests)})")
        return import_device(manifests[0].parent, out)
