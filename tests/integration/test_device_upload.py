"""The upload API takes a raw device recording (.zip of the generic layout) and stores its
calibrated session with its calibration quality; an uncalibratable one is a 422 naming the
reason, and leaves no session behind."""

from __future__ import annotations

import zipfile
from pathlib import Path

import numpy as np
import pytest
from platform_stack import Stack

from services.motion.activities import Stand, Walk
from services.motion.gait_params import GaitParams, Subject
from services.motion.procedural import generate
from services.sensors.devices import write_generic
from services.sensors.devices.simulate import simulate

pytestmark = pytest.mark.slow


def _zip(tmp_path: Path, walk: bool) -> Path:
    prog = [Stand(3.0), Walk(10, GaitParams(speed=1.2)), Stand(1.0)] if walk else [Stand(5.0)]
    m = generate(prog, Subject(1.7, 68.0), 240.0)
    sim = simulate(m, np.random.default_rng(3))
    folder = write_generic(sim.raw, tmp_path / ("walk" if walk else "stand"), sim.rates)
    out = tmp_path / f"{folder.name}.zip"
    with zipfile.ZipFile(out, "w", zipfile.ZIP_DEFLATED) as z:
        for f in folder.iterdir():
            z.write(f, f.name)
    return out


def test_raw_recording_upload(stack: Stack, tmp_path: Path) -> None:
    with stack.client() as c:
        code, body = c.upload(_zip(tmp_path, walk=True), {"notes": "raw devices"})
        assert code == 201, body
        assert body["session"]["format"] == "npz"
        assert body["session"]["duration_s"] > 8.0
        # the calibration quality is stored with the session and read back with it
        stored = c.get(f"/sessions/{body['session']['id']}")["meta"]["devices"]
        assert stored == body["session"]["meta"]["devices"]
        assert 0 <= stored["left_wrist"]["calibration"]["gravity_axis_deg"] < 2.0
        assert stored["right_foot"]["calibration"]["heading_spread_deg"] < 10.0
        assert 0.8 < stored["left"]["calibration"]["body_weight_ratio_single_support"] < 1.2
        total = c.get("/sessions")["total"]
        bad = _zip(tmp_path, walk=False)
        r = c.http.post("/api/v1/sessions", files={"file": (bad.name, bad.read_bytes())})
        assert r.status_code == 422
        problem = r.json()["problems"][0]
        assert problem["field"] == "file"
        assert "no walking after the still period" in problem["problem"]
        assert c.get("/sessions")["total"] == total  # nothing stored half-done
