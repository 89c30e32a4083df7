"""Alembic, driven from code: the migrations ship inside this package (store/migrations)."""

from __future__ import annotations

from pathlib import Path
from typing import Any

from alembic import command
from alembic.autogenerate import compare_metadata
from alembic.config import Config
from alembic.migration import MigrationContext
from alembic.script import ScriptDirectory

from services.store.db import get_engine, normalise_url

MIGRATIONS = Path(__file__).resolve().parent / "migrations"


def alembic_config(url: str | None = None) -> Config:
    """An Alembic Config for the database at `url` (default: settings)."""
    if url is None:
        from services.settings import get_settings

        url = get_settings().resolved_database_url()
    cfg = Config()
    cfg.set_main_option("script_location", str(MIGRATIONS))
    cfg.set_main_option("sqlalchemy.url", normalise_url(url).replace("%", "%%"))
    cfg.attributes["url"] = normalise_url(url)
    return cfg


def upgrade(url: str | None = None, revision: str = "head") -> str:
    """Migrate the database to `revision`; returns the revision it is at afterwards."""
    cfg = alembic_config(url)
    command.upgrade(cfg, revision)
    return current_revision(cfg.attributes["url"]) or ""


def head_revision() -> str:
    return ScriptDirectory.from_config(alembic_config("sqlite://")).get_current_head() or ""


def current_revision(url: str | None = None) -> str | None:
    """The revision the database is at (None: never migrated)."""
    with get_engine(url).connect() as conn:
        return MigrationContext.configure(conn).get_current_revision()


def pending_differences(url: str | None = None) -> list[Any]:
    """Differences between the models and the migrated schema (empty when they agree)."""
    from services.store.models import Base

    with get_engine(url).connect() as conn:
        ctx = MigrationContext.configure(conn, opts={"compare_type": True})
        return [d for d in compare_metadata(ctx, Base.metadata) if not _ignorable(d)]


def _ignorable(diff: Any) -> bool:
    # Alembic's own version table is not a model.
    return isinstance(diff, tuple) and diff[0] == "remove_table" and \
        diff[1].name == "alembic_version"
