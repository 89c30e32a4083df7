"""Request and response bodies of the API."""

from __future__ import annotations

from collections.abc import Callable
from datetime import datetime
from typing import Annotated, Any, Generic, TypeVar

from fastapi import Path, Query
from pydantic import BaseModel, ConfigDict, Field, field_validator

from services.store.models import Artifact, Run, SessionRecord, Subject

API = "/api/v1"
MAX_ID = 2**31 - 1  # ids are 32-bit integers (PostgreSQL int4): larger ones name nothing
RowId = Annotated[int, Path(ge=1, le=MAX_ID)]
FilterId = Annotated[int | None, Query(ge=1, le=MAX_ID)]
Offset = Annotated[int, Query(ge=0, le=MAX_ID)]


class ProblemOut(BaseModel):
    field: str
    problem: str


class ErrorOut(BaseModel):
    detail: str
    problems: list[ProblemOut] = Field(default_factory=list)


T = TypeVar("T")


class Page(BaseModel, Generic[T]):  # noqa: UP046 (Python 3.11)
    items: list[T]
    total: int
    limit: int
    offset: int

    @classmethod
    def of(cls, page: Any, item: Callable[[Any], T]) -> Page[T]:
        """The response for a store page (services.store.pagination.Page), each row by item."""
        return cls(items=[item(r) for r in page.items], total=page.total, limit=page.limit,
                   offset=page.offset)


class SubjectIn(BaseModel):
    model_config = ConfigDict(extra="forbid")

    code: str = Field(min_length=1, max_length=64, description="pseudonymous code, no names")
    height_m: float | None = Field(default=None, ge=0.5, le=2.5)
    mass_kg: float | None = Field(default=None, ge=10, le=300)
    sex: str | None = Field(default=None, max_length=16)
    birth_year: int | None = Field(default=None, ge=1900, le=2100)
    notes: str = Field(default="", max_length=10_000)


class SubjectPatch(BaseModel):
    model_config = ConfigDict(extra="forbid")

    code: str | None = Field(default=None, min_length=1, max_length=64)
    height_m: float | None = Field(default=None, ge=0.5, le=2.5)
    mass_kg: float | None = Field(default=None, ge=10, le=300)
    sex: str | None = Field(default=None, max_length=16)
    birth_year: int | None = Field(default=None, ge=1900, le=2100)
    notes: str | None = Field(default=None, max_length=10_000)

    @field_validator("code")
    @classmethod
    def _code_given(cls, value: str | None) -> str:  # only runs for a code that was sent
        if value is None:
            raise ValueError("a subject always has a code; send a new one or leave it out")
        return value


class SubjectOut(BaseModel):
    id: int
    code: str
    height_m: float | None
    mass_kg: float | None
    sex: str | None
    birth_year: int | None
    notes: str
    created_at: datetime
    updated_at: datetime

    @classmethod
    def of(cls, s: Subject) -> SubjectOut:
        return cls.model_validate(s, from_attributes=True)


class RunOut(BaseModel):
    id: int
    session_id: int
    status: str
    stage: str | None
    progress: float
    model_version: str
    timings: dict[str, float]
    error: str | None
    attempt: int
    fps: float | None
    num_frames: int | None
    created_at: datetime
    started_at: datetime | None
    finished_at: datetime | None
    deadline_at: datetime
    links: dict[str, str]

    @classmethod
    def of(cls, r: Run) -> RunOut:
        base = f"{API}/runs/{r.id}"
        links = {"self": base, "events": f"{base}/events", "cancel": f"{base}/cancel",
                 "frames": f"{base}/frames", "result": f"{base}/result.npz",
                 "metrics": f"{base}/metrics", "artifacts": f"{base}/artifacts"}
        return cls(id=r.id, session_id=r.session_id, status=r.status, stage=r.stage,
                   progress=r.progress, model_version=r.model_version,
                   timings=dict(r.timings or {}), error=r.error, attempt=r.attempt,
                   fps=r.fps, num_frames=r.num_frames,
                   created_at=r.created_at, started_at=r.started_at,
                   finished_at=r.finished_at, deadline_at=r.deadline_at, links=links)


class SessionOut(BaseModel):
    id: int
    subject_id: int | None
    recorded_at: datetime | None
    uploaded_at: datetime
    sha256: str
    format: str
    filename: str
    size_bytes: int
    duration_s: float
    sample_rate_hz: float
    meta: dict[str, Any]
    notes: str

    @classmethod
    def of(cls, s: SessionRecord) -> SessionOut:
        return cls.model_validate(s, from_attributes=True)


class UploadOut(BaseModel):
    session: SessionOut
    run: RunOut | None
    created: bool


class FramesOut(BaseModel):
    run_id: int
    fps: float | None
    num_frames: int
    start: int
    stop: int
    fields: dict[str, Any] = Field(description="per field: frames × … nested lists (float32)")


class MetricsOut(BaseModel):
    run_id: int
    model_version: str
    metrics: dict[str, Any]
    timings: dict[str, float]


class ArtifactOut(BaseModel):
    id: int
    name: str
    kind: str
    size_bytes: int
    content_type: str
    created_at: datetime
    url: str

    @classmethod
    def of(cls, a: Artifact) -> ArtifactOut:
        return cls(id=a.id, name=a.name, kind=a.kind, size_bytes=a.size_bytes,
                   content_type=a.content_type, created_at=a.created_at,
                   url=f"{API}/runs/{a.run_id}/artifacts/{a.name}")


class TokenIn(BaseModel):
    email: str
    password: str
    organization: str | None = Field(
        default=None, max_length=120,
        description="the organization's name; needed only when the email has accounts with "
                    "this password in several organizations")


class KeyOut(BaseModel):
    id: int
    name: str
    kind: str
    prefix: str
    created_at: datetime
    expires_at: datetime | None
    revoked_at: datetime | None


class NewKeyOut(KeyOut):
    key: str = Field(description="the secret; shown only this once")


class KeyIn(BaseModel):
    model_config = ConfigDict(extra="forbid")

    name: str = Field(default="", max_length=120)


class UserIn(BaseModel):
    model_config = ConfigDict(extra="forbid")

    email: str = Field(min_length=3, max_length=254)
    role: str = Field(default="clinician", pattern="^(clinician|admin)$")
    password: str | None = Field(default=None, min_length=8, max_length=200)


class UserOut(BaseModel):
    id: int
    email: str
    role: str
    created_at: datetime
