"""Per-frame plot series of a succeeded run: joint angles, vGRF (insole vs simulated), joint
moments — computed by services.analysis.series from the run's result and its session file."""

from __future__ import annotations

import functools
from typing import Any

from fastapi import APIRouter, HTTPException, status
from fastapi.concurrency import run_in_threadpool
from pydantic import BaseModel, Field

from api.deps import Caller
from api.routers.runs import _run, _succeeded
from api.schemas import ErrorOut, RowId
from services.analysis.series import frame_series
from services.result import RESULT_NAME, Result
from services.sensors.format import SessionInvalid, load_session
from services.store import runs
from services.store.blobs import open_blob_store
from services.store.db import reading
from services.store.models import SessionRecord

router = APIRouter(tags=["runs"])
Sides = dict[str, list[float | None]]


class VgrfOut(BaseModel):
    insole: Sides | None = Field(description="vertical force the insoles measured, N")
    simulated: Sides | None = Field(description="vertical ground reaction force on the "
                                                "simulated feet, N")


class SeriesOut(BaseModel):
    run_id: int
    fps: float
    num_frames: int
    time_s: list[float | None]
    angles_deg: dict[str, Sides] = Field(description="hip, knee flexion +, ankle "
                                                     "dorsiflexion +; per side, one per frame")
    vgrf_n: VgrfOut
    body_weight_n: float | None
    moments_nm_per_kg: dict[str, Sides] | None = Field(
        description="sagittal internal joint moments: hip, knee extensor +, ankle "
                    "plantarflexor +; absent without simulated torques")
    recovered: list[int] = Field(description="1 where the frame came from fall recovery")
    conventions: dict[str, str]


@functools.lru_cache(maxsize=8)
def _series(run_id: int, result_key: str, session_key: str, session_format: str
            ) -> dict[str, Any]:
    """The series of one run (its result and session never change once it succeeded)."""
    blobs = open_blob_store()
    arrays = Result.load(blobs.read_bytes(result_key))
    try:
        with blobs.local_path(session_key, suffix=f".{session_format}") as path:
            session = load_session(path)
    except SessionInvalid:
        session = None  # accepted under older rules: plot without the insoles
    return frame_series(arrays, session)


@router.get("/runs/{run_id}/series", response_model=SeriesOut,
            responses={404: {"model": ErrorOut}, 409: {"model": ErrorOut}})
async def run_series(who: Caller, run_id: RowId) -> SeriesOut:
    """Per-frame series for the dashboard's plots, one value per result frame: sagittal hip,
    knee and ankle angles (deg), vertical GRF of the insoles and of the simulation (N), and
    sagittal joint moments (N·m/kg), in the gait report's clinical conventions."""
    run = _succeeded(await run_in_threadpool(_run, run_id, who))

    def keys() -> tuple[str | None, SessionRecord | None]:
        with reading() as db:
            art = runs.artifact(db, run.id, RESULT_NAME)
            return (art.blob_key if art else None), db.get(SessionRecord, run.session_id)

    result_key, record = await run_in_threadpool(keys)
    if result_key is None or record is None:
        raise HTTPException(status.HTTP_404_NOT_FOUND,
                            f"run {run_id} has no result archive or session file")
    data = await run_in_threadpool(_series, run.id, result_key, record.blob_key, record.format)
    return SeriesOut(run_id=run.id, **data)
