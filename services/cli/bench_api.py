"""`grip bench api`: upload → succeeded latency of one session with one worker, and GET
latency percentiles under an open-loop load (requests sent on a fixed schedule), with the
embedded worker idle, without it (`grip serve` alone) or with a run processing."""

from __future__ import annotations

import os
import subprocess
import tempfile
import threading
import time
from collections import defaultdict
from collections.abc import Iterator
from concurrent.futures import ThreadPoolExecutor
from contextlib import contextmanager, nullcontext, suppress
from pathlib import Path

import httpx
import numpy as np
import typer
import urllib3

from services.cli.client import GripClient
from services.cli.local_stack import CLI, clean_env, free_port

READY_TIMEOUT_S = 120.0
TARGET_UPLOAD_S = 10.0
WARMUP_S = 3.0  # of load before the measured window
# issue 16's acceptance on this machine: p99 at 200/s (API alone), at 100/s (a run processing)
TARGET_P99_MS = {"plain": 100.0, "busy": 150.0, "idle worker": 100.0}


@contextmanager
def private_stack(var_dir: Path | None = None, with_worker: bool = True,
                  key: str | None = None) -> Iterator[tuple[str, str]]:
    """An embedded stack in `var_dir` (default: a temporary directory): `grip serve`, with
    its worker unless told otherwise; yields (URL, API key). Without `key` the first key
    the server prints is used (a fresh directory)."""
    port = free_port()
    with tempfile.TemporaryDirectory(prefix="grip-bench-") as tmp:
        var = var_dir or Path(tmp) / "var"
        env = clean_env(GRIP_VAR_DIR=str(var), GRIP_PORT=str(port), PYTHONUNBUFFERED="1")
        if not with_worker:
            env["GRIP_READY_REQUIRES_WORKER"] = "false"
        log = open(Path(tmp) / "serve.log", "w+b")  # noqa: SIM115 (closed below)
        proc = subprocess.Popen([*CLI, "serve", *(["--with-worker"] if with_worker else [])],
                                env=env, stdout=log, stderr=subprocess.STDOUT,
                                start_new_session=True)
        url = f"http://127.0.0.1:{port}"
        try:
            key = _wait_for_key(Path(tmp) / "serve.log", url, proc, key)
            yield url, key
        finally:
            proc.terminate()
            with suppress(subprocess.TimeoutExpired):
                proc.wait(timeout=30)
            if proc.poll() is None:
                proc.kill()
            log.close()


def _wait_for_key(log: Path, url: str, proc: subprocess.Popen[bytes],
                  key: str | None = None) -> str:
    """`key`, or the first key the server printed, once the server is ready."""
    deadline = time.monotonic() + READY_TIMEOUT_S
    while time.monotonic() < deadline:
        if proc.poll() is not None:
            raise RuntimeError(f"the stack exited:\n{log.read_text()[-3000:]}")
        lines = log.read_text(errors="replace").splitlines()
        keys = [key] if key else [ln.strip() for ln in lines if ln.strip().startswith("grip_")]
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


def _load(url: str, key: str, paths: list[str], rate: float, duration: float,
          threads: int = 32, warmup: float = 0.0) -> dict[str, list[float]]:
    """GET `paths` in turn at `rate` per second for `warmup` + `duration` seconds, open
    loop: each request is due at a fixed time and its latency counts from then, so queueing
    in the API (or in the generator) counts too. The first `warmup` seconds (connections
    opened, the API's first queries compiled, its caches filled) are not recorded.
    urllib3 in a thread pool costs ~0.8 ms of CPU per request here, a fraction of httpx's
    asyncio client (4–9 ms measured), which left the generator, not the API, saturated
    above 100 requests/s."""
    parsed = urllib3.util.parse_url(url)
    pool = urllib3.HTTPConnectionPool(parsed.host, parsed.port, maxsize=threads, block=True,
                                      headers={"Authorization": f"Bearer {key}"})
    latencies: dict[str, list[float]] = defaultdict(list)
    errors = [0]
    lock = threading.Lock()

    def one(path: str, due: float, counted: bool) -> None:
        try:
            ok = pool.request("GET", path, retries=False, timeout=30.0).status == 200
        except urllib3.exceptions.HTTPError:
            ok = False
        took = time.perf_counter() - due
        if not counted:
            return
        with lock:
            if ok:
                latencies[path].append(took)
            else:
                errors[0] += 1

    with ThreadPoolExecutor(threads, thread_name_prefix="bench-get") as executor:
        start = time.perf_counter() + 0.5
        first = round(rate * warmup)
        for i in range(first + round(rate * duration)):
            due = start + i / rate
            time.sleep(max(0.0, due - time.perf_counter()))
            executor.submit(one, paths[i % len(paths)], due, i >= first)
    pool.close()
    latencies["_errors"] = [float(errors[0])]
    return latencies


def _row(name: str, values: list[float]) -> str:
    ms = 1000 * np.asarray(values)
    p50, p95, p99 = np.percentile(ms, [50, 95, 99])
    return f"{name:<44}{len(ms):>7}{p50:>9.1f}{p95:>9.1f}{p99:>9.1f}{ms.max():>9.1f}"


class _KeepBusy:
    """A thread that keeps a run of session `session_id` processing (a new one whenever none
    is queued or running) and samples how much of the time one was running."""

    def __init__(self, url: str, key: str, session_id: int) -> None:
        self.client = GripClient(url, key)
        self.session_id = session_id
        self.samples: list[bool] = []
        self.started = 0
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._loop, name="bench-busy", daemon=True)

    def _loop(self) -> None:
        while not self._stop.is_set():
            runs = self.client.get(f"/sessions/{self.session_id}/runs")
            states = {r["status"] for r in runs}
            self.samples.append("running" in states)
            if not states & {"queued", "running"}:
                self.client.post(f"/sessions/{self.session_id}/runs")
                self.started += 1
            self._stop.wait(0.5)

    def __enter__(self) -> _KeepBusy:
        self._thread.start()
        deadline = time.monotonic() + 60
        while not any(self.samples[-1:]) and time.monotonic() < deadline:
            time.sleep(0.1)  # the load starts once a run is running
        return self

    def __exit__(self, *exc: object) -> None:
        self._stop.set()
        self._thread.join(timeout=10)
        with suppress(Exception):
            for r in self.client.get(f"/sessions/{self.session_id}/runs"):
                if r["status"] in ("queued", "running"):
                    self.client.post(f"/runs/{r['id']}/cancel")
        self.client.close()

    @property
    def running_share(self) -> float:
        return sum(self.samples) / max(1, len(self.samples))


def _prepare(client: GripClient, session_seconds: float, tmp: Path) -> dict[str, float]:
    """Warm the worker up, then time one upload → succeeded of a `session_seconds` session."""
    from services.cli.demo import example_session

    warm = example_session(tmp / "warm", 2.0)
    big = example_session(tmp / "big", session_seconds)
    typer.echo(f"API {client.base_url}; warming the worker up with a 2 s session …")
    upload_latency(client, warm)
    typer.echo(f"upload → succeeded, {session_seconds:g} s session, one worker:")
    up = upload_latency(client, big)
    for k, v in up.items():
        if k.endswith("_s"):
            typer.echo(f"  {k:<28}{v:8.2f} s")
    without = up["total_s"] - up.get("stage_render_s", 0.0)
    typer.echo(f"  upload → succeeded {up['total_s']:.2f} s with the preview video, "
               f"{without:.2f} s without it (target ≤ {TARGET_UPLOAD_S:g} s without video)")
    return up


def _load_and_report(url: str, key: str, run_id: int, session_id: int, rate: float,
                     duration: float, mode: str) -> None:
    paths = [f"/api/v1/runs/{run_id}", "/api/v1/sessions?limit=20",
             f"/api/v1/runs/{run_id}/frames?start=0&stop=60",
             f"/api/v1/runs/{run_id}/metrics", f"/api/v1/sessions/{session_id}"]
    typer.echo(f"GET load ({mode}): {rate:g} requests/s for {duration:g} s "
               f"over {len(paths)} endpoints (after {WARMUP_S:g} s not counted) …")
    busy = _KeepBusy(url, key, session_id) if mode == "busy" else None
    cpu0 = os.times()
    with busy or nullcontext():
        lat = _load(url, key, paths, rate, duration, warmup=WARMUP_S)
    own = os.times()
    errors = int(lat.pop("_errors")[0])
    typer.echo(f"{'endpoint':<44}{'n':>7}{'p50 ms':>9}{'p95 ms':>9}{'p99 ms':>9}{'max ms':>9}")
    for path in paths:
        if lat.get(path):
            typer.echo(_row(path.replace(f"/{run_id}", "/{id}")
                            .replace(f"/{session_id}", "/{id}"), lat[path]))
    every = [v for vs in lat.values() for v in vs]
    typer.echo(_row("all GETs", every))
    p99 = 1000 * float(np.percentile(every, 99))
    if busy is not None:
        typer.echo(f"a run was running {100 * busy.running_share:.0f} % of the load "
                   f"({busy.started} run(s) started)")
    gen_ms = 1000 * ((own.user + own.system) - (cpu0.user + cpu0.system)) / max(1, len(every))
    typer.echo(f"errors: {errors}; GET p99 {p99:.1f} ms (target < {TARGET_P99_MS[mode]:g} "
               f"ms); load generator {gen_ms:.2f} ms CPU per request; {os.cpu_count()} "
               f"cores, load average {os.getloadavg()[0]:.2f}")


def bench_api(api_url: str | None, key: str | None, session_seconds: float, rate: float,
              duration: float, mode: str = "idle worker") -> None:
    """Run the benchmark and print its figures. `mode`: "idle worker" (`serve
    --with-worker`, nothing processing), "plain" (`grip serve` alone, restarted without its
    worker once the session is processed), "busy" (a run processing all through the load)."""
    if mode not in TARGET_P99_MS:
        raise typer.BadParameter(f"mode {mode!r}: one of {', '.join(TARGET_P99_MS)}")
    if (api_url is None) != (key is None):
        raise typer.BadParameter("give both --api-url and --key, or neither (private stack)")
    if api_url is not None and mode == "plain":
        raise typer.BadParameter("--mode plain restarts a private stack: drop --api-url")
    with tempfile.TemporaryDirectory() as tmp:
        var = Path(tmp) / "var"
        stack = private_stack(var) if api_url is None else _given(api_url, key or "")
        with stack as (url, api_key), GripClient(url, api_key) as client:
            up = _prepare(client, session_seconds, Path(tmp))
            if mode != "plain":
                _load_and_report(url, api_key, up["run_id"], up["session_id"], rate,
                                 duration, mode)
        if mode == "plain":
            with private_stack(var, with_worker=False, key=api_key) as (url, _):
                _load_and_report(url, api_key, up["run_id"], up["session_id"], rate,
                                 duration, mode)


@contextmanager
def _given(url: str, key: str) -> Iterator[tuple[str, str]]:
    yield url.rstrip("/"), key
