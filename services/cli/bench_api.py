"""`grip bench api`: upload → succeeded latency of one session with one worker, and GET
latency percentiles under an open-loop load (requests sent on a fixed schedule)."""

from __future__ import annotations

import asyncio
import os
import subprocess
import sys
import tempfile
import time
from collections import defaultdict
from collections.abc import Iterator
from contextlib import contextmanager, suppress
from pathlib import Path

import httpx
import numpy as np
import typer

from services.cli.client import GripClient

READY_TIMEOUT_S = 120.0
TARGET_UPLOAD_S = 10.0
TARGET_P95_MS = 50.0


@contextmanager
def private_stack() -> Iterator[tuple[str, str]]:
    """An embedded stack (API + one worker) in a temporary directory: (URL, API key)."""
    import socket

    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    with tempfile.TemporaryDirectory(prefix="grip-bench-") as tmp:
        env = {k: v for k, v in os.environ.items()
               if not k.startswith("GRIP_") or k == "GRIP_WEIGHTS_DIR"}
        env.update({"GRIP_VAR_DIR": str(Path(tmp) / "var"), "GRIP_PORT": str(port),
                    "PYTHONUNBUFFERED": "1"})
        log = open(Path(tmp) / "serve.log", "w+b")  # noqa: SIM115 (closed below)
        proc = subprocess.Popen([sys.executable, "-m", "services.cli.platform", "serve",
                                 "--with-worker"], env=env, stdout=log,
                                stderr=subprocess.STDOUT, start_new_session=True)
        url = f"http://127.0.0.1:{port}"
        try:
            key = _wait_for_key(Path(tmp) / "serve.log", url, proc)
            yield url, key
        finally:
            proc.terminate()
            with suppress(subprocess.TimeoutExpired):
                proc.wait(timeout=30)
            if proc.poll() is None:
                proc.kill()
            log.close()


def _wait_for_key(log: Path, url: str, proc: subprocess.Popen[bytes]) -> str:
    deadline = time.monotonic() + READY_TIMEOUT_S
    while time.monotonic() < deadline:
        if proc.poll() is not None:
            raise RuntimeError(f"the stack exited:\n{log.read_text()[-3000:]}")
        lines = log.read_text(errors="replace").splitlines()
        keys = [ln.strip() for ln in lines if ln.strip().startswith("grip_")]
        with suppress(httpx.TransportError):
            if keys and httpx.get(url + "/readyz", timeout=2).status_code == 200:
                return keys[0]
        time.sleep(0.25)
    raise RuntimeError(f"the stack did not become ready:\n{log.read_text()[-3000:]}")


def upload_latency(client: GripClient, path: Path) -> dict[str, float]:
    """Seconds from the start of the upload to the run's `end` event, and the parts."""
    t0 = time.perf_counter()
    code, body = client.upload(path, {"subject_code": "BENCH", "notes": "grip bench api"})
    run = body["run"] if code == 201 else client.post(f"/sessions/{body['session']['id']}/runs")
    uploaded = time.perf_counter()
    final = client.wait(run["id"], timeout=600)
    done = time.perf_counter()
    if final["status"] != "succeeded":
        raise RuntimeError(f"run {final['id']} {final['status']}: {final.get('error')}")
    return {"total_s": done - t0, "upload_s": uploaded - t0,
            "processing_s": sum(final["timings"].values()), "run_id": final["id"],
            "session_id": final["session_id"], **{f"stage_{k}_s": v
                                                   for k, v in final["timings"].items()}}


async def _load(url: str, key: str, paths: list[str], rate: float, duration: float
                ) -> dict[str, list[float]]:
    latencies: dict[str, list[float]] = defaultdict(list)
    errors: dict[str, int] = defaultdict(int)
    limits = httpx.Limits(max_connections=64, max_keepalive_connections=64)
    async with httpx.AsyncClient(base_url=url, headers={"Authorization": f"Bearer {key}"},
                                 limits=limits, timeout=30) as http:
        start = time.perf_counter() + 0.5

        async def one(i: int) -> None:
            path = paths[i % len(paths)]
            due = start + i / rate
            await asyncio.sleep(max(0.0, due - time.perf_counter()))
            try:
                r = await http.get(path)
                ok = r.status_code == 200
            except httpx.HTTPError:
                ok = False
            # measured from when the request was due: queueing delay counts (open loop)
            (latencies[path].append(time.perf_counter() - due) if ok else
             errors.__setitem__(path, errors[path] + 1))

        await asyncio.gather(*(one(i) for i in range(int(rate * duration))))
    latencies["_errors"] = [float(sum(errors.values()))]
    return latencies


def _row(name: str, values: list[float]) -> str:
    ms = 1000 * np.asarray(values)
    p50, p95, p99 = np.percentile(ms, [50, 95, 99])
    return f"{name:<44}{len(ms):>7}{p50:>9.1f}{p95:>9.1f}{p99:>9.1f}{ms.max():>9.1f}"


def bench_api(api_url: str | None, key: str | None, session_seconds: float, rate: float,
              duration: float) -> None:
    """Run the benchmark and print its figures."""
    from services.cli.demo import example_session

    if (api_url is None) != (key is None):
        raise typer.BadParameter("give both --api-url and --key, or neither (private stack)")
    with tempfile.TemporaryDirectory() as tmp:
        warm = example_session(Path(tmp) / "warm", 2.0)
        big = example_session(Path(tmp) / "big", session_seconds)
        stack = private_stack() if api_url is None else _given(api_url, key or "")
        with stack as (url, api_key), GripClient(url, api_key) as client:
            typer.echo(f"API {url}; warming the worker up with a 2 s session …")
            upload_latency(client, warm)
            typer.echo(f"upload → succeeded, {session_seconds:g} s session, one worker:")
            up = upload_latency(client, big)
            for k, v in up.items():
                if k.endswith("_s"):
                    typer.echo(f"  {k:<28}{v:8.2f} s")
            without = up["total_s"] - up.get("stage_render_s", 0.0)
            typer.echo(f"  upload → succeeded {up['total_s']:.2f} s with the preview video, "
                       f"{without:.2f} s without it (target ≤ {TARGET_UPLOAD_S:g} s without "
                       "video)")
            rid, sid = up["run_id"], up["session_id"]
            paths = [f"/api/v1/runs/{rid}", "/api/v1/sessions?limit=20",
                     f"/api/v1/runs/{rid}/frames?start=0&stop=60",
                     f"/api/v1/runs/{rid}/metrics", f"/api/v1/sessions/{sid}"]
            typer.echo(f"GET load: {rate:g} requests/s for {duration:g} s "
                       f"over {len(paths)} endpoints …")
            lat = asyncio.run(_load(url, api_key, paths, rate, duration))
    errors = int(lat.pop("_errors")[0])
    typer.echo(f"{'endpoint':<44}{'n':>7}{'p50 ms':>9}{'p95 ms':>9}{'p99 ms':>9}{'max ms':>9}")
    for path in paths:
        if lat.get(path):
            typer.echo(_row(path.replace(f"/{rid}", "/{id}").replace(f"/{sid}", "/{id}"),
                            lat[path]))
    every = [v for vs in lat.values() for v in vs]
    typer.echo(_row("all GETs", every))
    p95 = 1000 * float(np.percentile(every, 95))
    typer.echo(f"errors: {errors}; GET p95 {p95:.1f} ms (target ≤ {TARGET_P95_MS:g} ms); "
               f"{os.cpu_count()} cores, load average {os.getloadavg()[0]:.2f}")


@contextmanager
def _given(url: str, key: str) -> Iterator[tuple[str, str]]:
    yield url.rstrip("/"), key
