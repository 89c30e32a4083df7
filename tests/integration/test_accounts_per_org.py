"""Emails are unique per organization (issue 16): migration 0003 on a populated database, up
and down, on PostgreSQL and SQLite; sign-in when an email has accounts in several
organizations; and what `POST /users` says about an email (nothing about other clinics)."""

from __future__ import annotations

import uuid
from collections.abc import Iterator
from datetime import datetime, timedelta
from pathlib import Path

import httpx
import psycopg
import pytest
import sqlalchemy as sa
from alembic import command
from platform_stack import PG_ADMIN, Stack

from services.store import accounts
from services.store.db import dispose_all, get_engine, transaction
from services.store.migrate import (
    alembic_config,
    current_revision,
    head_revision,
    pending_differences,
    upgrade,
)

API = "/api/v1"
TTL = timedelta(hours=1)
TABLES = ("organizations", "users", "api_keys", "subjects", "sessions", "runs", "run_frames",
          "run_metrics", "artifacts")


@pytest.fixture(params=["postgresql", "sqlite"])
def db_url(request: pytest.FixtureRequest, tmp_path: Path) -> Iterator[str]:
    """An empty database: a private PostgreSQL schema, or a SQLite file."""
    if request.param == "sqlite":
        yield f"sqlite:///{tmp_path / 'grip.db'}"
        dispose_all()
        return
    schema = f"grip_acc_{uuid.uuid4().hex[:10]}"
    with psycopg.connect(PG_ADMIN, autocommit=True) as conn:
        conn.execute(f'CREATE SCHEMA "{schema}"')
    try:
        yield f"{PG_ADMIN}?options=-csearch_path%3D{schema}"
    finally:
        dispose_all()
        with psycopg.connect(PG_ADMIN, autocommit=True) as conn:
            conn.execute(f'DROP SCHEMA "{schema}" CASCADE')


def _populate_at_0002(url: str) -> None:
    """Two organizations with users, keys, a subject, a session, a run and its results, in
    the schema of revision 0002 (SQL, since the models are at the head)."""
    ts = datetime(2026, 12, 1, 10, 0, 0)
    rows = {
        "organizations": [{"id": 1, "name": "clinic-a", "created_at": ts},
                          {"id": 2, "name": "clinic-b", "created_at": ts}],
        "users": [{"id": i, "organization_id": org, "email": email, "role": "admin",
                   "password_hash": None, "created_at": ts}
                  for i, org, email in ((1, 1, "a@x.test"), (2, 1, "c@x.test"),
                                        (3, 2, "b@x.test"))],
        "api_keys": [{"id": i, "organization_id": org, "user_id": i, "name": "k",
                      "kind": "api_key", "prefix": f"grip_{i}", "key_hash": f"{i:064d}",
                      "created_at": ts, "expires_at": None, "revoked_at": None}
                     for i, org in ((1, 1), (2, 1), (3, 2))],
        "subjects": [{"id": 1, "organization_id": 1, "code": "P-1", "height_m": 1.7,
                      "mass_kg": 70.0, "sex": None, "birth_year": None, "notes": "",
                      "created_at": ts, "updated_at": ts}],
        "sessions": [{"id": 1, "organization_id": 1, "subject_id": 1, "uploaded_by_id": 2,
                      "recorded_at": None, "uploaded_at": ts, "sha256": "f" * 64,
                      "format": "npz", "filename": "s.npz", "size_bytes": 10,
                      "duration_s": 1.0, "sample_rate_hz": 60.0, "meta": {}, "notes": "",
                      "blob_key": "b/1"}],
        "runs": [{"id": 1, "organization_id": 1, "session_id": 1, "model_version": "v",
                  "status": "succeeded", "stage": None, "progress": 1.0, "timings": {},
                  "error": None, "worker_host": None, "attempt": 1, "task_id": "t",
                  "fps": 60.0, "num_frames": 60, "frame_layout": {}, "budget_s": 60.0,
                  "created_at": ts, "started_at": ts, "heartbeat_at": ts, "finished_at": ts,
                  "deadline_at": ts, "published_at": ts}],
        "run_frames": [{"id": 1, "run_id": 1, "chunk_index": 0, "start_frame": 0,
                        "num_frames": 60, "root_pos": b"\x00" * 8, "joint_quat": None,
                        "joint_pos": None, "torque": None, "grf": None, "contact": None,
                        "source": None}],
        "run_metrics": [{"run_id": 1, "metrics": {"cadence": 110}, "created_at": ts}],
        "artifacts": [{"id": 1, "run_id": 1, "name": "result.npz", "kind": "result",
                       "blob_key": "b/r", "size_bytes": 5, "content_type": "x",
                       "created_at": ts}],
    }
    meta = sa.MetaData()
    meta.reflect(get_engine(url), only=TABLES)
    with get_engine(url).begin() as conn:
        for table in TABLES:
            conn.execute(meta.tables[table].insert(), rows[table])


def _dump(url: str) -> dict[str, list[tuple]]:
    """Every row of every table, ordered, as plain tuples."""
    meta = sa.MetaData()
    meta.reflect(get_engine(url), only=TABLES)
    with get_engine(url).connect() as conn:
        return {t: [tuple(r) for r in conn.execute(
            sa.select(meta.tables[t]).order_by(*meta.tables[t].primary_key.columns))]
                for t in TABLES}


def _add_user(url: str, user_id: int, org: int, email: str) -> None:
    with get_engine(url).begin() as conn:
        conn.execute(sa.text("INSERT INTO users (id, organization_id, email, role, created_at) "
                             "VALUES (:i, :o, :e, 'clinician', :t)"),
                     {"i": user_id, "o": org, "e": email, "t": "2026-12-02 10:00:00"})


def test_migration_0003_keeps_every_row_up_and_down(db_url: str) -> None:
    upgrade(db_url, "0002")
    _populate_at_0002(db_url)
    before = _dump(db_url)

    assert upgrade(db_url) == head_revision() == "0003"
    assert pending_differences(db_url) == []
    assert _dump(db_url) == before  # SQLite rebuilt `users`: nothing cascaded away
    _add_user(db_url, 10, 2, "a@x.test")  # the same email in another organization
    with pytest.raises(sa.exc.IntegrityError):
        _add_user(db_url, 11, 1, "a@x.test")  # twice in one: still refused

    with pytest.raises(RuntimeError, match=r"a@x\.test"):  # it cannot stay unique everywhere
        command.downgrade(alembic_config(db_url), "0002")
    assert current_revision(db_url) == "0003"
    with get_engine(db_url).begin() as conn:
        conn.execute(sa.text("DELETE FROM users WHERE organization_id = 2 "
                             "AND email = 'a@x.test'"))
    command.downgrade(alembic_config(db_url), "0002")
    assert current_revision(db_url) == "0002"
    assert _dump(db_url) == before
    with pytest.raises(sa.exc.IntegrityError):
        _add_user(db_url, 12, 2, "a@x.test")  # unique across the platform again

    assert upgrade(db_url) == "0003" and _dump(db_url) == before


def _two_accounts(url: str, same_password: bool) -> tuple[int, int]:
    """doc@x.test in clinic-a and clinic-b (ids), with their passwords."""
    upgrade(url)
    with transaction(url) as db:
        a = accounts.get_or_create_user(db, "doc@x.test", "clinic-a", "clinician")
        b = accounts.get_or_create_user(db, " DOC@x.test", "clinic-b", "clinician")
        accounts.set_password(db, a, "password-of-a")
        accounts.set_password(db, b, "password-of-a" if same_password else "password-of-b")
        return a.id, b.id


def _signed_in_as(url: str, email: str, password: str, org: str | None = None) -> int | None:
    with transaction(url) as db:
        got = accounts.sign_in(db, email, password, TTL, org)
        return got[1].user_id if got else None


def test_the_password_picks_the_account_of_an_email_in_two_organizations(db_url: str) -> None:
    a, b = _two_accounts(db_url, same_password=False)
    assert a != b
    assert _signed_in_as(db_url, "doc@x.test", "password-of-a") == a
    assert _signed_in_as(db_url, "Doc@X.test", "password-of-b") == b
    assert _signed_in_as(db_url, "doc@x.test", "password-of-b", "clinic-a") is None
    assert _signed_in_as(db_url, "doc@x.test", "wrong password") is None
    assert _signed_in_as(db_url, "nobody@x.test", "password-of-a") is None
    with transaction(db_url) as db:
        assert accounts.get_or_create_user(db, "doc@x.test", "clinic-b").id == b
        assert accounts.email_taken(db, db.get(accounts.User, a).organization_id, "doc@x.test")
        assert not accounts.email_taken(db, accounts.get_or_create_org(db, "c").id,
                                        "doc@x.test")


def test_a_password_right_in_two_organizations_needs_the_organization(db_url: str) -> None:
    a, b = _two_accounts(db_url, same_password=True)
    with transaction(db_url) as db, pytest.raises(accounts.AmbiguousEmailError) as e:
        accounts.sign_in(db, "doc@x.test", "password-of-a", TTL)
    assert e.value.organizations == ["clinic-a", "clinic-b"]
    assert _signed_in_as(db_url, "doc@x.test", "password-of-a", "clinic-b") == b
    assert _signed_in_as(db_url, "doc@x.test", "password-of-a", "clinic-a") == a
    with transaction(db_url) as db, pytest.raises(accounts.AmbiguousEmailError):
        accounts.user_by_email(db, "doc@x.test")


# ---------------------------------------------------------------- through the API and CLI

def test_post_users_is_blind_to_other_organizations(stack: Stack) -> None:
    email = f"shared-{uuid.uuid4().hex[:8]}@x.test"
    with stack.client(stack.other_key) as b:  # clinic-b has the address first
        made_b = b.post("/users", {"email": email, "password": "passphrase-b"})
    with stack.client() as a:
        created = a.http.post(f"{API}/users", json={"email": email.upper(),
                                                    "password": "passphrase-a"})
        assert created.status_code == 201, created.text
        again = a.http.post(f"{API}/users", json={"email": email})
        assert again.status_code == 409
        assert again.json()["detail"] == f"{email} already has an account in this organization"
        assert [u["email"] for u in a.get("/users")].count(email) == 1

    def token(password: str, org: str | None = None) -> httpx.Response:
        body = {"email": email, "password": password} | ({"organization": org} if org else {})
        return httpx.post(f"{stack.url}{API}/auth/token", json=body)

    for password, user_id in (("passphrase-a", created.json()["id"]),
                              ("passphrase-b", made_b["id"])):
        got = token(password)
        assert got.status_code == 200, got.text
        with stack.client(got.json()["key"]) as t:
            assert t.get("/me")["id"] == user_id


def test_sign_in_and_set_password_ask_for_the_organization_when_ambiguous(
        stack: Stack) -> None:
    email = f"twice-{uuid.uuid4().hex[:8]}@x.test"
    for org in ("clinic-a", "clinic-b"):
        stack.cli("admin", "create-key", "--email", email, "--org", org, "--role", "clinician")
    same = {"GRIP_NEW_PASSWORD": "one passphrase"}
    vague = stack.cli("admin", "set-password", "--email", email, extra_env=same, check=False)
    assert vague.returncode == 2 and "clinic-a, clinic-b" in vague.stderr
    assert "--org" in vague.stderr
    for org in ("clinic-a", "clinic-b"):
        done = stack.cli("admin", "set-password", "--email", email, "--org", org,
                         extra_env=same)
        assert f"organization {org}" in done.stdout

    url = f"{stack.url}{API}/auth/token"
    r = httpx.post(url, json={"email": email, "password": "one passphrase"})
    assert r.status_code == 409 and "clinic-a, clinic-b" in r.json()["detail"]
    r = httpx.post(url, json={"email": email, "password": "one passphrase",
                              "organization": "clinic-b"})
    assert r.status_code == 200, r.text
    with stack.client(r.json()["key"]) as t, stack.client(stack.other_key) as b:
        assert t.get("/me")["id"] in [u["id"] for u in b.get("/users")]
    wrong = httpx.post(url, json={"email": email, "password": "not the passphrase"})
    assert wrong.status_code == 401
