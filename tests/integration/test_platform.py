"""Upload → run → results through every endpoint, on both runtime modes."""

from __future__ import annotations

import hashlib
import io
import math

import httpx
import numpy as np
import pytest
from platform_stack import Processed, Stack, needs_weights

from services.cli.client import ApiError
from services.pipeline import stage_names
from services.render.encode import probe
from services.settings import Settings
from services.store.db import reading
from services.store.frames import CHUNK_FRAMES
from services.store.models import RunFrames
from services.weights.manifest import model_version

pytestmark = pytest.mark.slow


def test_health_readiness_metrics_and_docs(stack: Stack) -> None:
    assert httpx.get(stack.url + "/healthz").json() == {"status": "ok"}
    ready = httpx.get(stack.url + "/readyz").json()
    assert ready == {"status": "ready", "database": "ok", "broker": "ok", "worker": "ok"}
    assert "text/html" in httpx.get(stack.url + "/docs").headers["content-type"]
    paths = httpx.get(stack.url + "/openapi.json").json()["paths"]
    for p in ("/api/v1/sessions", "/api/v1/runs/{run_id}/events", "/api/v1/runs/{run_id}/frames",
              "/api/v1/runs/{run_id}/result.npz", "/api/v1/subjects/{subject_id}"):
        assert p in paths
    assert httpx.get(stack.url + "/metrics").status_code == 401
    metrics = httpx.get(stack.url + "/metrics",
                        headers={"Authorization": f"Bearer {stack.key}"}).text
    assert 'grip_http_requests_total{method="GET",route="/readyz",status="200"}' in metrics
    assert 'grip_runs{status="queued"}' in metrics


def test_requests_without_a_valid_key_get_401(stack: Stack) -> None:
    for headers in ({}, {"Authorization": "Basic abc"}, {"Authorization": "Bearer grip_nope"}):
        r = httpx.get(stack.url + "/api/v1/sessions", headers=headers)
        assert r.status_code == 401, r.text
        assert r.headers["www-authenticate"] == "Bearer"
    r = httpx.post(stack.url + "/api/v1/sessions", files={"file": ("x.npz", b"x")})
    assert r.status_code == 401


@needs_weights
def test_upload_runs_to_success_with_live_progress(stack: Stack, processed: Processed) -> None:
    run, events = processed.run, processed.events
    assert events[-1][0] == "end" and events[-1][1]["status"] == "succeeded"
    progress = [e["progress"] for _, e in events]
    assert progress == sorted(progress) and progress[-1] == 1.0
    seen = {e["stage"] for name, e in events if name == "progress" and e["stage"]}
    assert seen <= set(stage_names()) | {"done"}
    assert run["model_version"] == model_version(Settings().weights_dir,
                                                 Settings().dynamics_base)
    assert "dynamics_qp@" in run["model_version"]  # the QP base's residual policy runs
    assert set(run["timings"]) == set(stage_names())
    assert run["attempt"] == 1 and stack.worker_host(run["id"])
    assert "worker_host" not in run  # which machine and process ran it is not the caller's
    assert run["num_frames"] == 600 and run["fps"] == pytest.approx(60.0)
    s = processed.session
    assert s["duration_s"] == pytest.approx(10.0) and s["sample_rate_hz"] == pytest.approx(60.0)
    assert s["meta"]["subject"]["height_m"] > 1.0 and s["recorded_at"].startswith("2026-03-01")


@needs_weights
def test_results_readable_through_every_endpoint(stack: Stack, processed: Processed,
                                                 session_file) -> None:
    rid, sid = processed.run["id"], processed.session["id"]
    with stack.client() as c:
        pages = [c.get(f"/runs/{rid}/frames", start=a, stop=min(a + 250, 600))
                 for a in range(0, 600, 250)]
        frames = {k: np.concatenate([np.asarray(p["fields"][k]) for p in pages])
                  for k in pages[0]["fields"]}
        assert frames["joint_quat"].shape == (600, 24, 4)
        assert frames["root_pos"].shape == (600, 3) and frames["contact"].shape == (600, 2)

        whole = c.http.get(f"/api/v1/runs/{rid}/result.npz")
        assert whole.status_code == 200 and whole.headers["accept-ranges"] == "bytes"
        with np.load(io.BytesIO(whole.content)) as z:
            result = {k: z[k] for k in z.files}
        for k, v in frames.items():  # the JSON frames are the archive's, to 6 decimals
            np.testing.assert_allclose(v, result[k].astype(np.float64), atol=1e-6)
        part = c.http.get(f"/api/v1/runs/{rid}/result.npz", headers={"Range": "bytes=100-1099"})
        assert part.status_code == 206 and part.content == whole.content[100:1100]
        assert part.headers["content-range"] == f"bytes 100-1099/{len(whole.content)}"
        tail = c.http.get(f"/api/v1/runs/{rid}/result.npz", headers={"Range": "bytes=-10"})
        assert tail.content == whole.content[-10:]
        bad = c.http.get(f"/api/v1/runs/{rid}/result.npz",
                         headers={"Range": f"bytes={len(whole.content)}-"})
        assert bad.status_code == 416

        metrics = c.get(f"/runs/{rid}/metrics")
        assert metrics["metrics"]["session"]["frames"] == 600
        assert set(metrics["timings"]) == set(stage_names())
        arts = c.get(f"/runs/{rid}/artifacts")
        assert [a["name"] for a in arts] == ["result.npz", "preview.mp4"]
        assert arts[0]["size_bytes"] == len(whole.content)
        assert arts[0]["kind"] == "result" and arts[1]["kind"] == "video"

        # the preview video: an H.264 MP4 of the first 10 s, served with range requests
        video = c.http.get(arts[1]["url"])
        assert video.status_code == 200 and video.headers["content-type"] == "video/mp4"
        assert video.headers["accept-ranges"] == "bytes"
        assert len(video.content) == arts[1]["size_bytes"] > 10_000
        head = c.http.get(arts[1]["url"], headers={"Range": "bytes=0-1023"})
        assert head.status_code == 206 and head.content == video.content[:1024]
        assert head.content[4:8] == b"ftyp"
        path = stack.base / f"run-{rid}-preview.mp4"
        path.write_bytes(video.content)
        p = probe(path)
        assert (p.codec, p.pix_fmt, p.width, p.height) == ("h264", "yuv420p", 640, 360)
        assert p.frames == 300 and p.fps == pytest.approx(30.0) and p.faststart

        original = c.http.get(f"/api/v1/sessions/{sid}/file").content
        assert hashlib.sha256(original).hexdigest() == processed.session["sha256"]
        assert original == session_file.read_bytes()
        assert c.get(f"/sessions/{sid}")["sha256"] == processed.session["sha256"]
        assert [r["id"] for r in c.get(f"/sessions/{sid}/runs")][0] == rid

        # lab exports, read back: C3D with ezc3d, the text formats by their headers
        import ezc3d

        c3d = c.http.get(f"/api/v1/runs/{rid}/export.c3d")
        assert c3d.status_code == 200
        assert "attachment" in c3d.headers["content-disposition"]
        path = stack.base / f"run-{rid}.c3d"
        path.write_bytes(c3d.content)
        points = ezc3d.c3d(str(path))["data"]["points"]
        assert points.shape[2] == 600
        for fmt, head in (("trc", "PathFileType"), ("mot", "endheader"), ("bvh", "HIERARCHY")):
            r = c.http.get(f"/api/v1/runs/{rid}/export.{fmt}")
            assert r.status_code == 200 and head in r.text, fmt
        table = c.http.get(f"/api/v1/runs/{rid}/export.csv").text.splitlines()
        assert len(table) == 601 and table[0].startswith("frame,time_s")
        assert c.http.get(f"/api/v1/runs/{rid}/export.xlsx").status_code == 404

        subject = c.get("/subjects", code="P-001")["items"][0]
        assert subject["height_m"] == pytest.approx(processed.session["meta"]["subject"]
                                                    ["height_m"])
        listed = c.get("/sessions", subject_id=subject["id"], format="npz")
        assert [x["id"] for x in listed["items"]] == [sid]
        assert c.get("/sessions", format="csv")["total"] == 0
        assert c.get("/sessions", sha256=processed.session["sha256"])["total"] == 1
        assert c.get("/sessions", recorded_from="2026-03-02T00:00:00Z")["total"] == 0
        page = c.get("/sessions", limit=1, offset=0)
        assert page["limit"] == 1 and len(page["items"]) == 1 and page["total"] >= 1
        assert c.get("/runs", status="succeeded", session_id=sid)["total"] >= 1

        r = c.http.get(f"/api/v1/runs/{rid}/frames", params={"start": 590, "stop": 700})
        assert r.status_code == 422 and r.json()["problems"][0]["field"] == "stop"
    with reading(stack.db_url) as db:  # exactly one copy of each frame
        chunks = db.query(RunFrames).filter(RunFrames.run_id == rid).all()
    assert len(chunks) == math.ceil(600 / CHUNK_FRAMES)
    assert sum(c.num_frames for c in chunks) == 600


@needs_weights
def test_same_bytes_again_returns_the_existing_session(stack: Stack, processed: Processed,
                                                       session_file) -> None:
    with stack.client() as c:
        before = c.get("/runs", session_id=processed.session["id"])["total"]
        code, body = c.upload(session_file, {"subject_code": "other-code"})
        assert code == 200 and body["created"] is False
        assert body["session"]["id"] == processed.session["id"]
        assert body["run"]["session_id"] == processed.session["id"]
        assert c.get("/runs", session_id=processed.session["id"])["total"] == before
        assert c.get("/subjects", code="other-code")["total"] == 0


@needs_weights
def test_other_organizations_get_404(stack: Stack, processed: Processed) -> None:
    sid, rid = processed.session["id"], processed.run["id"]
    subject_id = processed.session["subject_id"]
    with stack.client(stack.other_key) as other:
        for method, path in (("GET", f"/sessions/{sid}"), ("GET", f"/sessions/{sid}/file"),
                             ("GET", f"/sessions/{sid}/runs"), ("POST", f"/sessions/{sid}/runs"),
                             ("GET", f"/runs/{rid}"), ("GET", f"/runs/{rid}/events"),
                             ("GET", f"/runs/{rid}/frames"), ("GET", f"/runs/{rid}/result.npz"),
                             ("GET", f"/runs/{rid}/metrics"), ("POST", f"/runs/{rid}/cancel"),
                             ("GET", f"/runs/{rid}/artifacts"),
                             ("GET", f"/subjects/{subject_id}"),
                             ("DELETE", f"/subjects/{subject_id}")):
            r = other.http.request(method, "/api/v1" + path)
            assert r.status_code == 404, (method, path, r.text)
        assert other.get("/sessions")["total"] == 0
        assert other.get("/runs")["total"] == 0
        code, body = other.upload(standing := _write_standing(stack), None)
        assert code == 201  # its own upload is its own
    with stack.client() as c:  # …and invisible to the first organization
        assert c.http.get(f"/api/v1/sessions/{body['session']['id']}").status_code == 404
        with pytest.raises(ApiError) as e:
            c.upload(standing, {"subject_id": _other_subject(stack)})
        assert e.value.status_code == 422
        assert [p["field"] for p in e.value.body["problems"]] == ["metadata.subject_id"]
        r = c.http.post("/api/v1/sessions", files={"file": ("x.npz", b"x")},
                        data={"metadata": f'{{"subject_id": {_other_subject(stack, "B-2")}}}'})
        assert r.status_code == 422  # reported beside the file's own problems
        assert {p["field"] for p in r.json()["problems"]} == {"metadata.subject_id", "file"}
        assert c.get("/sessions", sha256=body["session"]["sha256"])["total"] == 0


def _write_standing(stack: Stack):
    from services.sensors.example import standing_session
    from services.sensors.format import write_session

    return write_session(standing_session(2.0), stack.base / "org-b-standing.npz")


def _other_subject(stack: Stack, code: str = "B-1") -> int:
    with stack.client(stack.other_key) as other:
        return other.post("/subjects", {"code": code})["id"]


def test_subjects_crud(stack: Stack) -> None:
    with stack.client() as c:
        made = c.post("/subjects", {"code": "S-CRUD", "height_m": 1.7, "mass_kg": 65,
                                    "sex": "f", "birth_year": 1980})
        assert made["code"] == "S-CRUD" and made["height_m"] == 1.7
        dup = c.http.post("/api/v1/subjects", json={"code": "S-CRUD"})
        assert dup.status_code == 409
        bad = c.http.post("/api/v1/subjects", json={"code": "S-X", "height_m": 175,
                                                    "weight": 3})
        assert bad.status_code == 422
        assert {p["field"] for p in bad.json()["problems"]} == {"height_m", "weight"}
        assert c.get(f"/subjects/{made['id']}")["birth_year"] == 1980
        patched = c.http.patch(f"/api/v1/subjects/{made['id']}",
                               json={"mass_kg": 66.5, "notes": "post-op"}).json()
        assert patched["mass_kg"] == 66.5 and patched["notes"] == "post-op"
        assert patched["height_m"] == 1.7
        assert [s["id"] for s in c.get("/subjects", code="S-CRUD")["items"]] == [made["id"]]
        assert c.http.delete(f"/api/v1/subjects/{made['id']}").status_code == 204
        assert c.http.get(f"/api/v1/subjects/{made['id']}").status_code == 404


def test_password_sign_in_and_key_revocation(stack: Stack) -> None:
    stack.cli("admin", "set-password", "--email", "a@clinic-a.test",
              extra_env={"GRIP_NEW_PASSWORD": "correct horse"})
    r = httpx.post(stack.url + "/api/v1/auth/token",
                   json={"email": "a@clinic-a.test", "password": "wrong password"})
    assert r.status_code == 401
    token = httpx.post(stack.url + "/api/v1/auth/token",
                       json={"email": "A@clinic-a.test", "password": "correct horse"}).json()
    assert token["kind"] == "token" and token["expires_at"]
    with stack.client(token["key"]) as t:
        assert t.get("/me")["email"] == "a@clinic-a.test"
        made = t.post("/keys", {"name": "to revoke"})
        assert made["prefix"] == made["key"][:12]
        assert made["id"] in [k["id"] for k in t.get("/keys")]
    with stack.client(made["key"]) as k:
        assert k.get("/me")["role"] == "admin"
        assert k.http.delete(f"/api/v1/keys/{made['id']}").json()["revoked_at"]
        assert k.http.get("/api/v1/me").status_code == 401
