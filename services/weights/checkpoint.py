"""Network files: loading a shipped one (the check of its kind), atomic saves and the resume
check shared by the trainers."""

from __future__ import annotations

import hashlib
from pathlib import Path
from typing import Any

import torch

from services.atomic import atomic_write

# a network file's `kind` -> the network's name and the command that makes the file
NETWORKS = {"kinematics": ("KinematicsNet", "grip train kinematics"),
            "dynamics": ("DynamicsNet", "grip train dynamics")}


def load_network(path: Path, kind: str) -> dict[str, Any]:
    """The contents of a network file written by `grip train <kind>` (on the CPU); a missing
    file or one of another kind is an error that says so."""
    net, command = NETWORKS[kind]
    if not path.exists():
        raise FileNotFoundError(f"{net} weights not found at {path}; run `{command}` or check "
                                "GRIP_WEIGHTS_DIR")
    ck = torch.load(path, map_location="cpu", weights_only=False)
    if not isinstance(ck, dict) or ck.get("kind") != kind:
        raise ValueError(f"{path} is not a {net} checkpoint")
    return ck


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
