"""The one settings object of the platform; every field is read from GRIP_<NAME>."""

from __future__ import annotations

from functools import lru_cache
from pathlib import Path
from typing import Literal

from pydantic import Field
from pydantic_settings import BaseSettings, SettingsConfigDict

ROOT = Path(__file__).resolve().parent.parent


class Settings(BaseSettings):
    """Runtime configuration (environment variables with the GRIP_ prefix).

    The platform runs embedded (the defaults: SQLite under var/, a Redis server started by the
    app on a unix socket, blobs under var/blobs) or in production (GRIP_DATABASE_URL
    postgresql+psycopg://…, GRIP_BROKER_URL redis://…, GRIP_BLOB_URL s3://bucket/prefix);
    the code path is the same.
    """

    model_config = SettingsConfigDict(env_prefix="GRIP_", extra="ignore")

    var_dir: Path = ROOT / "var"
    weights_dir: Path = ROOT / "services" / "weights"
    torch_threads: int = 0  # 0: torch's default
    fps: float = 60.0
    # the physics stage's base: "qp", the whole-body inverse-dynamics QP (dynamics/wbc.py)
    # with the QP-base lineage's residual policy (dynamics_qp.pt); "policy", DynamicsNet on
    # the PD balance base it was trained with (dynamics.pt)
    dynamics_base: Literal["qp", "policy"] = "qp"
    realdata_dir: Path = ROOT.parent / "shared" / "realdata"  # real gait-lab recordings

    # platform: storage and messaging ("" = the embedded default under var_dir)
    database_url: str = ""
    broker_url: str = ""
    result_backend: str = ""  # Celery results are not needed (runs live in the database)
    blob_url: str = ""  # file:///abs/dir or s3://bucket[/prefix]
    s3_endpoint_url: str = ""  # MinIO or another S3-compatible store; AWS_* for credentials
    queue: str = "grip.runs"
    render_queue: str = "grip.render"  # the render stage's tasks (preview videos)
    maintenance_queue: str = "grip.maintenance"
    render_seconds: float = 60.0  # preview video length: the first N s (0: the whole session)

    # API
    host: str = "127.0.0.1"
    port: int = 8000
    api_url: str = ""  # what `grip demo` talks to; default http://127.0.0.1:<port>
    api_key: str = ""  # `grip demo` / `grip bench api` credentials
    max_upload_mb: float = 200.0
    max_session_mb: float = 512.0  # an upload's arrays decompressed, in all (zip bombs)
    token_ttl_h: float = 12.0  # password sign-in tokens
    sse_poll_s: float = 0.25
    header_timeout_s: float = 10.0  # a request's line and headers must arrive within this
    body_idle_timeout_s: float = 30.0  # a request body may pause this long between pieces
    signin_limit: str = "20/minute"  # wrong passwords per client address (limits notation)
    bad_key_limit: str = "60/minute"  # unknown, revoked or expired keys per client address
    rate_limit_url: str = ""  # limits storage (redis://…); default: the broker's Redis
    metrics_token: str = ""  # a bearer token for Prometheus: /metrics across organizations
    auth_cache_s: float = 5.0  # verified keys are trusted this long per API process (0: off)

    # workers
    embedded_worker_nice: int = Field(10, ge=0, le=19)  # serve --with-worker: the worker's
    # CPU priority this many nice steps below the API's (0: the same)
    run_budget_base_s: float = 300.0  # per-run time limit: base + per_session_s × duration
    run_budget_per_session_s: float = 3.0
    run_queue_allowance_s: float = 3600.0  # deadline = queued + allowance + budget
    heartbeat_s: float = 2.0
    heartbeat_timeout_s: float = 20.0  # a running run silent this long lost its worker
    max_attempts: int = 3
    task_retries: int = 4  # transient errors (database, broker, blob store unreachable)
    retry_backoff_s: float = 2.0
    watchdog_interval_s: float = 30.0
    visibility_timeout_s: float = 7200.0

    # reliability: a bound on every call to the broker, the database and the blob store; the
    # outbox of run tasks; readiness computed in the background
    broker_timeout_s: float = 5.0  # a broker socket read or connect
    db_timeout_s: float = 30.0  # PostgreSQL: connect (a sixth of it), statement, pool wait
    blob_timeout_s: float = 20.0  # S3: connect and read
    publish_wait_s: float = 0.5  # an API request waits this long for the broker, then leaves
    # the run to the outbox (the watchdog publishes it)
    publish_grace_s: float = 10.0  # a queued run unpublished this long is the watchdog's
    republish_after_s: float = 900.0  # a published run still queued this long is sent again
    ready_interval_s: float = 0.5  # readiness probes, each in a thread of its own
    ready_stale_s: float = 1.5  # a probe without an answer this long reads as down
    ready_requires_worker: bool = True  # /readyz also needs a live worker (heartbeat)
    worker_timeout_s: float = 15.0  # a worker heartbeat older than this: the worker is gone
    # an organization's runs in the broker or running at once; the rest wait in the outbox
    # (turns between clinics). Set it to the worker processes the deployment always runs
    # (replicas × --concurrency): then another clinic's run waits at most one run behind a
    # backlog, while one clinic alone still keeps every worker busy. 0: no limit
    tenant_max_in_flight: int = Field(1, ge=0)
    fault_point: str = ""  # fault injection for tests: "after_commit" kills the API process
    # (SIGKILL) between committing a new run and publishing its task

    def resolved_var_dir(self) -> Path:
        return self.var_dir.resolve()

    def resolved_database_url(self) -> str:
        return self.database_url or f"sqlite:///{self.resolved_var_dir() / 'grip.db'}"

    def resolved_blob_url(self) -> str:
        return self.blob_url or (self.resolved_var_dir() / "blobs").as_uri()

    def resolved_api_url(self) -> str:
        return (self.api_url or f"http://127.0.0.1:{self.port}").rstrip("/")

    @property
    def embedded_broker(self) -> bool:
        """True when no broker is configured: the app runs its own (workers.embedded_broker)."""
        return not self.broker_url


@lru_cache(maxsize=1)
def get_settings() -> Settings:
    """The process-wide settings (read once)."""
    return Settings()
