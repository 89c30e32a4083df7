"""The synthetic dataset behind `grip synth`: procedural motion → virtual sensors → session files.

`synthesize` writes out/seq_00000.npz … (session v1 files with truth_* arrays, see
synth.motion_to_session) and out/manifest.json. The output is a function of the seed alone:
sequence i draws its motion seed and noise seed from np.random.SeedSequence(seed).spawn(n)[i],
whatever the number of worker processes.
"""

from __future__ import annotations

import hashlib
import json
import multiprocessing as mp
import os
import time
from dataclasses import dataclass
from datetime import UTC, datetime
from pathlib import Path
from typing import Any

import numpy as np
from tqdm import tqdm

from services.sensors.format import write_session
from services.sensors.noise import NoiseModel
from services.sensors.schema import MAX_DURATION_S, MIN_DURATION_S
from services.sensors.synth import motion_to_session

SYNTH_VERSION = "1"
FPS = 60.0
MANIFEST = "manifest.json"


@dataclass(frozen=True)
class SequenceJob:
    """Everything one worker needs to write one sequence."""

    index: int
    motion_seed: int
    noise_seed: int
    seconds: float
    noise: bool
    path: Path


def file_name(index: int) -> str:
    """seq_00000.npz, seq_00001.npz, …"""
    return f"seq_{index:05d}.npz"


def sequence_seeds(seed: int, sequences: int) -> list[tuple[int, int]]:
    """(motion seed, noise seed) of each sequence, from SeedSequence(seed).spawn(sequences)."""
    children = np.random.SeedSequence(seed).spawn(sequences)
    return [(int(a), int(b)) for a, b in (c.generate_state(2) for c in children)]


def synthesize_sequence(job: SequenceJob) -> dict[str, Any]:
    """Generate, sense and write one sequence; returns its manifest entry."""
    from services.motion.procedural import generate_motion

    motion = generate_motion(job.motion_seed, job.seconds, FPS)
    noise = NoiseModel() if job.noise else None
    session = motion_to_session(
        motion,
        noise,
        np.random.default_rng(job.noise_seed),
        notes=f"grip synth {SYNTH_VERSION}: motion seed {job.motion_seed}, "
        f"noise seed {job.noise_seed if job.noise else 'off'}",
    )
    write_session(session, job.path)
    return {
        "file": job.path.name,
        "motion_seed": job.motion_seed,
        "noise_seed": job.noise_seed,
        "frames": motion.num_frames,
        "seconds": motion.duration_s,
        "height_m": motion.height_m,
        "mass_kg": motion.mass_kg,
        "labels": list(motion.labels),
    }


def _worker_count(workers: int | None, sequences: int) -> int:
    if workers is None:
        workers = (
            len(os.sched_getaffinity(0))
            if hasattr(os, "sched_getaffinity")
            else (os.cpu_count() or 1)
        )
    if workers < 1:
        raise ValueError(f"workers={workers} must be >= 1 (or None: one per core)")
    return min(workers, sequences)


def _generator_version() -> dict[str, Any]:
    """Versions of the generator, plus a digest of the sources that shape the data."""
    from services.motion import procedural

    motion_version = getattr(procedural, "GENERATOR_VERSION", None)  # none defined yet
    here = Path(__file__).resolve().parent
    sources = sorted(Path(procedural.__file__).resolve().parent.glob("*.py"))
    sources += [here / n for n in ("synth.py", "noise.py", "dataset.py")]
    digest = hashlib.sha256()
    for path in sources:
        digest.update(path.name.encode() + b"\0" + path.read_bytes())
    return {"synth": SYNTH_VERSION, "motion": motion_version, "sources_sha256": digest.hexdigest()}


def _remove_stale(out: Path, keep: set[str]) -> None:
    """Delete the files a previous manifest in `out` listed that this run does not write."""
    old = out / MANIFEST
    if not old.is_file():
        return
    try:
        names = [f["file"] for f in json.loads(old.read_text()).get("files", [])]
    except (ValueError, KeyError, TypeError, AttributeError):
        return
    for name in names:
        path = out / Path(name).name
        if path.name not in keep and path.is_file():
            path.unlink()


def synthesize(
    out: Path,
    *,
    sequences: int,
    seconds: float,
    seed: int,
    noise: bool = True,
    workers: int | None = None,
    progress: bool = True,
) -> list[Path]:
    """Write `sequences` session files of `seconds` each, and manifest.json, into `out`.

    Deterministic in `seed` for any `workers` (None: one process per available core).
    Returns the session paths in order.
    """
    if isinstance(sequences, bool) or not isinstance(sequences, int | np.integer) or sequences < 1:
        raise ValueError(f"sequences={sequences!r} must be a whole number >= 1")
    if not MIN_DURATION_S <= seconds <= MAX_DURATION_S:
        raise ValueError(
            f"seconds={seconds} must be within {MIN_DURATION_S:g}–{MAX_DURATION_S:g} s "
            "(format v1's session length)"
        )
    if isinstance(seed, bool) or not isinstance(seed, int | np.integer) or seed < 0:
        raise ValueError(f"seed={seed!r} must be a non-negative whole number")
    n_workers = _worker_count(workers, sequences)
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    sequences, seed = int(sequences), int(seed)
    jobs = [
        SequenceJob(i, ms, ns, float(seconds), bool(noise), out / file_name(i))
        for i, (ms, ns) in enumerate(sequence_seeds(seed, sequences))
    ]
    _remove_stale(out, {j.path.name for j in jobs})

    start = time.perf_counter()
    entries: list[dict[str, Any]] = []
    if n_workers == 1:
        with tqdm(total=sequences, desc="grip synth", unit="seq", disable=not progress) as bar:
            for job in jobs:
                entries.append(synthesize_sequence(job))
                bar.update()
    else:
        # fork: the workers inherit the imported modules (numpy, torch via rotations) for free;
        # they only run numpy code and hold no threads or GL contexts.
        method = "fork" if "fork" in mp.get_all_start_methods() else "spawn"
        with (
            mp.get_context(method).Pool(n_workers) as pool,
            tqdm(total=sequences, desc="grip synth", unit="seq", disable=not progress) as bar,
        ):
            for entry in pool.imap_unordered(synthesize_sequence, jobs):
                entries.append(entry)
                bar.update()
    elapsed = time.perf_counter() - start
    entries.sort(key=lambda e: e["file"])

    frames = sum(e["frames"] for e in entries)
    manifest = {
        "generator": _generator_version(),
        "seed": seed,
        "sequences": sequences,
        "seconds": float(seconds),
        "fps": FPS,
        "noise": bool(noise),
        "noise_model": NoiseModel().model_dump() if noise else None,
        "total_frames": frames,
        "total_hours": frames / FPS / 3600.0,
        "created": datetime.now(UTC).isoformat(timespec="seconds"),
        "workers": n_workers,
        "elapsed_s": round(elapsed, 3),
        "frames_per_s": round(frames / elapsed, 1) if elapsed > 0 else None,
        "files": entries,
    }
    tmp = out / f".{MANIFEST}.tmp"
    tmp.write_text(json.dumps(manifest, indent=2) + "\n")
    os.replace(tmp, out / MANIFEST)
    return [j.path for j in jobs]
