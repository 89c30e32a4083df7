"""`grip bench process`: wall time and peak memory of processing sessions of several lengths,
each in a fresh process (what `grip process` does: the pipeline without the preview, and the
RESULT written), so that one length's heap does not carry into the next.

Run as `python -m services.cli.bench_process SESSION RESULT REPORT.json`, this module is that child:
it processes SESSION, writes RESULT and the stage timings to REPORT.json.
"""

from __future__ import annotations

import json
import os
import signal
import statistics
import subprocess
import sys
import threading
import time
from pathlib import Path
from typing import Any

SYNTH_SEED = 7


def session_of(minutes: float, work: Path) -> Path:
    """A synthetic session of `minutes` (made once under `work`)."""
    from services.sensors.dataset import synthesize

    folder = work / f"session_{minutes:g}min"
    path = folder / "seq_00000.npz"
    if not path.exists():
        synthesize(folder, sequences=1, seconds=60.0 * minutes, seed=SYNTH_SEED, workers=1,
                   progress=False)
    return path


def run_child(session: Path, result: Path, report: Path, timeout_s: float) -> dict[str, Any]:
    """Process `session` in a fresh Python process; its wall time, peak RSS and timings."""
    cmd = [sys.executable, "-m", "services.cli.bench_process", str(session), str(result),
           str(report)]
    start = time.perf_counter()
    proc = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
    killer = threading.Timer(timeout_s, lambda: os.kill(proc.pid, signal.SIGKILL))
    killer.start()
    try:
        _, status, usage = os.wait4(proc.pid, 0)  # this child's own rusage
    finally:
        killer.cancel()
    wall = time.perf_counter() - start
    proc.returncode = os.waitstatus_to_exitcode(status)
    stderr = proc.stderr.read().decode(errors="replace") if proc.stderr else ""
    if proc.returncode != 0:
        raise RuntimeError(f"processing {session} failed (exit {proc.returncode}): "
                           f"{stderr.strip()[-2000:]}")
    inner = json.loads(report.read_text())
    return {"wall_s": round(wall, 2), "peak_rss_mib": round(usage.ru_maxrss / 1024, 1),
            "cpu_s": round(usage.ru_utime + usage.ru_stime, 2), **inner}


def bench(minutes: list[float], work: Path, timeout_s: float = 3600.0) -> dict[str, Any]:
    """Each length in turn: synthesise (once), process in a fresh process, measure."""
    if not minutes or any(not m > 0 for m in minutes):
        raise ValueError(f"--minutes {minutes}: give positive lengths, e.g. 1,10,30")
    work.mkdir(parents=True, exist_ok=True)
    rows = []
    for m in minutes:
        session = session_of(m, work)
        load = os.getloadavg()[0]
        r = run_child(session, work / f"result_{m:g}min.npz", work / f"report_{m:g}min.json",
                      timeout_s)
        rows.append({"minutes": m, "load_average_before": round(load, 2), **r,
                     "wall_s_per_input_min": round(r["wall_s"] / m, 2),
                     "pipeline_s_per_input_min": round(r["pipeline_s"] / m, 2),
                     "cpu_s_per_input_min": round(r["cpu_s"] / m, 2),
                     "real_time_factor": round(60.0 * m / r["wall_s"], 2)})
    first = rows[0]
    for r in rows:
        r["peak_rss_vs_first"] = round(r["peak_rss_mib"] / first["peak_rss_mib"], 3)
        r["pipeline_s_per_min_vs_first"] = round(
            r["pipeline_s_per_input_min"] / first["pipeline_s_per_input_min"], 3)
        r["cpu_s_per_min_vs_first"] = round(
            r["cpu_s_per_input_min"] / first["cpu_s_per_input_min"], 3)
    return {"cpus": os.cpu_count(), "rows": rows, "summary": _summary(rows)}


def _summary(rows: list[dict[str, Any]]) -> dict[str, float]:
    """The figures the acceptance reads: the longest session's peak RSS against the
    shortest's, and how far each time per input minute strays from its median (%)."""
    longest = max(rows, key=lambda r: r["minutes"])
    shortest = min(rows, key=lambda r: r["minutes"])

    def spread(key: str) -> float:
        values = [r[key] for r in rows]
        mid = statistics.median(values)
        return round(100.0 * max(abs(v - mid) for v in values) / mid, 1)

    return {"peak_rss_longest_vs_shortest": round(
                longest["peak_rss_mib"] / shortest["peak_rss_mib"], 3),
            "peak_rss_longest_mib": longest["peak_rss_mib"],
            "cpu_s_per_min_spread_pct": spread("cpu_s_per_input_min"),
            "pipeline_s_per_min_spread_pct": spread("pipeline_s_per_input_min")}


def _child(session: Path, result: Path, report: Path) -> None:
    from services.pipeline import process, use_torch_threads

    use_torch_threads()
    start = time.perf_counter()
    r = process(session)
    pipeline_s = time.perf_counter() - start
    r.save(result)
    report.write_text(json.dumps({"pipeline_s": round(pipeline_s, 2),
                                  "save_s": round(time.perf_counter() - start - pipeline_s, 2),
                                  "frames": int(r.arrays["root_pos"].shape[0]),
                                  "stages_s": r.timings}))


if __name__ == "__main__":
    _child(*(Path(a) for a in sys.argv[1:4]))
