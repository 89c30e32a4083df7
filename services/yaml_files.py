"""YAML files that users write (marker sets, device manifests, BVH name mappings): a file that
does not parse is refused with the caller's own error, naming the file."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import yaml


def read_yaml(path: str | Path, error: type[Exception], what: str) -> Any:
    """The YAML document in `path`; raises `error` ("`what`: not valid YAML (…)") where it
    does not parse."""
    try:
        return yaml.safe_load(Path(path).read_text())
    except yaml.YAMLError as e:
        raise error(f"{what}: not valid YAML ({e})") from None
