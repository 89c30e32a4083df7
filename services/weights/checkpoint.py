"""Training checkpoints: atomic saves and the resume check shared by the trainers."""

from __future__ import annotations

import hashlib
from pathlib import Path
from typing import Any

import torch

from services.atomic import atomic_write


def save_atomic(obj: Any, path: Path) -> None:
    """torch.save to a temporary file beside `path`, then rename (never a partial file)."""
    atomic_write(path, lambda f: torch.save(obj, f))


def check_resumable(saved: dict, current: dict, overridable: tuple[str, ...], path: Path,
                    legacy: dict | None = None) -> None:
    """Raise unless a checkpoint's settings equal the current ones, except `overridable`
    (budget and machine settings, which do not change what is learned). `legacy` gives the
    values of settings added since, for a checkpoint that lacks them."""
    saved = {**(legacy or {}), **saved}
    diff = sorted(k for k in set(saved) | set(current)
                  if k not in overridable and saved.get(k) != current.get(k))
    if diff:
        raise ValueError(f"{path} was made with other settings ({', '.join(diff)}); "
                         "delete it to start over")


def file_sha256(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()
