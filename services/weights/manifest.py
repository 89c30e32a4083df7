"""The weights manifest: how each shipped checkpoint was made and what it scored."""

from __future__ import annotations

import json
from datetime import UTC, datetime
from pathlib import Path
from typing import Any

from services.atomic import atomic_write

MANIFEST_NAME = "manifest.json"
# the physics stage's checkpoint per base (settings.dynamics_base; the file is NAME.pt), and
# the checkpoints a processing run on that base uses
DYNAMICS_MODELS = {"qp": "dynamics_qp", "policy": "dynamics"}
PIPELINE_MODELS = {base: ("kinematics", name) for base, name in DYNAMICS_MODELS.items()}


def manifest_path(weights_dir: Path) -> Path:
    return weights_dir / MANIFEST_NAME


def read_manifest(weights_dir: Path) -> dict[str, Any]:
    """The manifest as a dict ({"models": {}} when there is none yet)."""
    p = manifest_path(weights_dir)
    if not p.exists():
        return {"models": {}}
    return json.loads(p.read_text())


def update_entry(weights_dir: Path, name: str, entry: dict[str, Any]) -> dict[str, Any]:
    """Merge `entry` into the model `name` and write the manifest atomically."""
    data = read_manifest(weights_dir)
    current = data.setdefault("models", {}).get(name, {})
    current.update(entry)
    current["updated"] = datetime.now(UTC).isoformat(timespec="seconds")
    data["models"][name] = current
    text = json.dumps(data, indent=2, sort_keys=True) + "\n"
    atomic_write(manifest_path(weights_dir), lambda f: f.write(text.encode()))
    return current


def model_version(weights_dir: Path, base: str) -> str:
    """A version string naming the checkpoints a run on physics base `base` uses, e.g.
    'kinematics@3a9f…+dynamics_qp@…'."""
    if base not in PIPELINE_MODELS:
        raise ValueError(f"dynamics base {base!r} is not one of {sorted(PIPELINE_MODELS)}")
    models = read_manifest(weights_dir).get("models", {})
    parts = [f"{n}@{models[n].get('sha256', 'none')[:10]}" for n in PIPELINE_MODELS[base]
             if n in models]
    return "+".join(parts) or "untrained"
