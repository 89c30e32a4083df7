"""Raw wearable recordings → session v1: readers (`generic`: one CSV per device and a
manifest; `moticon`: Moticon OpenGo text exports, and `movesense`: Movesense IMU logs in
JSON, both listed in the manifest), the raw data model (`raw`), clock alignment and resampling
(`align`), calibration (`calibrate`: orientation by VQF, sensor-to-segment from standing still,
heading from walking straight, insole scale from body weight; `quality`: the residuals that
need a look) and synthetic raw recordings for fixtures (`simulate`). `import_device(path,
out)` reads, calibrates and writes a session."""

from __future__ import annotations

from pathlib import Path

from services.sensors.devices.calibrate import Calibrated, calibrate
from services.sensors.devices.generic import read_generic, write_generic
from services.sensors.devices.raw import DeviceImportError, RawRecording
from services.sensors.format import write_session

__all__ = ["Calibrated", "DeviceImportError", "RawRecording", "calibrate", "import_device",
           "read_generic", "read_raw", "write_generic"]


def read_raw(path: str | Path) -> RawRecording:
    """A raw recording from a folder in the generic layout."""
    p = Path(path)
    if not p.exists():
        raise DeviceImportError(f"{p}: no such file or folder")
    return read_generic(p)


def import_device(path: str | Path, out: str | Path) -> Calibrated:
    """Read a raw recording (a folder in the generic layout, or that folder as one .zip),
    calibrate it and write the session to `out` (.npz); nothing is written when it cannot be
    calibrated."""
    if Path(path).is_file() and Path(path).suffix.lower() == ".zip":
        from services.sensors.devices.archive import calibrate_archive

        return calibrate_archive(path, out)
    cal = calibrate(read_raw(path))
    write_session(cal.session, out)
    return cal
