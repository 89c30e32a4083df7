"""Initial schema: organizations, users, API keys, subjects, sessions, runs and their results.

Revision ID: 0001
Revises:
Create Date: 2026-12-13
"""

from __future__ import annotations

import sqlalchemy as sa
from alembic import op

revision = "0001"
down_revision = None
branch_labels = None
depends_on = None


def _ts(name: str, nullable: bool = False) -> sa.Column:
    return sa.Column(name, sa.DateTime(timezone=True), nullable=nullable)


def _id() -> sa.Column:
    return sa.Column("id", sa.Integer(), primary_key=True)


def _fk(name: str, target: str, ondelete: str, nullable: bool = False) -> sa.Column:
    return sa.Column(name, sa.Integer(), sa.ForeignKey(target, ondelete=ondelete),
                     nullable=nullable)


def _org() -> sa.Column:
    return _fk("organization_id", "organizations.id", "CASCADE")


def _index(table: str, *columns: str) -> None:
    op.create_index(f"ix_{table}_{'_'.join(columns)}", table, list(columns))


def upgrade() -> None:
    op.create_table(
        "organizations", _id(),
        sa.Column("name", sa.String(120), nullable=False, unique=True),
        _ts("created_at"),
    )
    op.create_table(
        "users", _id(), _org(),
        sa.Column("email", sa.String(254), nullable=False, unique=True),
        sa.Column("role", sa.String(16), nullable=False),
        sa.Column("password_hash", sa.String(255)),
        _ts("created_at"),
        sa.CheckConstraint("role IN ('clinician', 'admin')", name="ck_users_role"),
    )
    _index("users", "organization_id")
    op.create_table(
        "api_keys", _id(), _org(), _fk("user_id", "users.id", "CASCADE"),
        sa.Column("name", sa.String(120), nullable=False),
        sa.Column("kind", sa.String(16), nullable=False),
        sa.Column("prefix", sa.String(16), nullable=False),
        sa.Column("key_hash", sa.String(64), nullable=False, unique=True),
        _ts("created_at"), _ts("expires_at", True), _ts("revoked_at", True),
        sa.CheckConstraint("kind IN ('api_key', 'token')", name="ck_api_keys_kind"),
    )
    _index("api_keys", "organization_id")
    _index("api_keys", "user_id")
    op.create_table(
        "subjects", _id(), _org(),
        sa.Column("code", sa.String(64), nullable=False),
        sa.Column("height_m", sa.Float()),
        sa.Column("mass_kg", sa.Float()),
        sa.Column("sex", sa.String(16)),
        sa.Column("birth_year", sa.Integer()),
        sa.Column("notes", sa.Text(), nullable=False),
        _ts("created_at"), _ts("updated_at"),
        sa.UniqueConstraint("organization_id", "code", name="uq_subjects_org_code"),
    )
    _index("subjects", "organization_id")
    op.create_table(
        "sessions", _id(), _org(),
        _fk("subject_id", "subjects.id", "RESTRICT", nullable=True),
        _fk("uploaded_by_id", "users.id", "SET NULL", nullable=True),
        _ts("recorded_at", True), _ts("uploaded_at"),
        sa.Column("sha256", sa.String(64), nullable=False),
        sa.Column("format", sa.String(8), nullable=False),
        sa.Column("filename", sa.String(255), nullable=False),
        sa.Column("size_bytes", sa.BigInteger(), nullable=False),
        sa.Column("duration_s", sa.Float(), nullable=False),
        sa.Column("sample_rate_hz", sa.Float(), nullable=False),
        sa.Column("meta", sa.JSON(), nullable=False),
        sa.Column("notes", sa.Text(), nullable=False),
        sa.Column("blob_key", sa.String(512), nullable=False),
        sa.UniqueConstraint("organization_id", "sha256", name="uq_sessions_org_sha"),
    )
    _index("sessions", "organization_id")
    _index("sessions", "subject_id")
    _index("sessions", "uploaded_at")
    op.create_table(
        "runs", _id(), _org(), _fk("session_id", "sessions.id", "CASCADE"),
        sa.Column("model_version", sa.String(200), nullable=False),
        sa.Column("status", sa.String(16), nullable=False),
        sa.Column("stage", sa.String(64)),
        sa.Column("progress", sa.Float(), nullable=False),
        sa.Column("timings", sa.JSON(), nullable=False),
        sa.Column("error", sa.Text()),
        sa.Column("worker_host", sa.String(255)),
        sa.Column("attempt", sa.Integer(), nullable=False),
        sa.Column("task_id", sa.String(64), nullable=False),
        sa.Column("fps", sa.Float()),
        sa.Column("num_frames", sa.Integer()),
        sa.Column("frame_layout", sa.JSON(), nullable=False),
        sa.Column("budget_s", sa.Float(), nullable=False),
        _ts("created_at"), _ts("started_at", True), _ts("heartbeat_at", True),
        _ts("finished_at", True), _ts("deadline_at"),
        sa.CheckConstraint("status IN ('queued', 'running', 'succeeded', 'failed', "
                           "'cancelled')", name="ck_runs_status"),
        sa.CheckConstraint("progress >= 0 AND progress <= 1", name="ck_runs_progress"),
    )
    _index("runs", "organization_id")
    _index("runs", "session_id")
    _index("runs", "status", "heartbeat_at")
    op.create_table(
        "run_frames", _id(), _fk("run_id", "runs.id", "CASCADE"),
        sa.Column("chunk_index", sa.Integer(), nullable=False),
        sa.Column("start_frame", sa.Integer(), nullable=False),
        sa.Column("num_frames", sa.Integer(), nullable=False),
        *(sa.Column(name, sa.LargeBinary()) for name in
          ("root_pos", "joint_quat", "joint_pos", "torque", "grf", "contact", "source")),
        sa.UniqueConstraint("run_id", "chunk_index", name="uq_run_frames_chunk"),
    )
    _index("run_frames", "run_id")
    op.create_table(
        "run_metrics",
        sa.Column("run_id", sa.Integer(), sa.ForeignKey("runs.id", ondelete="CASCADE"),
                  primary_key=True),
        sa.Column("metrics", sa.JSON(), nullable=False),
        _ts("created_at"),
    )
    op.create_table(
        "artifacts", _id(), _fk("run_id", "runs.id", "CASCADE"),
        sa.Column("name", sa.String(120), nullable=False),
        sa.Column("kind", sa.String(32), nullable=False),
        sa.Column("blob_key", sa.String(512), nullable=False),
        sa.Column("size_bytes", sa.BigInteger(), nullable=False),
        sa.Column("content_type", sa.String(120), nullable=False),
        _ts("created_at"),
        sa.UniqueConstraint("run_id", "name", name="uq_artifacts_run_name"),
    )
    _index("artifacts", "run_id")


def downgrade() -> None:
    for table in ("artifacts", "run_metrics", "run_frames", "runs", "sessions", "subjects",
                  "api_keys", "users", "organizations"):
        op.drop_table(table)
