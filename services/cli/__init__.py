"""`grip`, the one command line: `main` builds the Typer app from the command modules
(`analysis`, `render`, `bench`, `platform`); the tools they drive sit beside them (`demo`,
`client`, `bench_api`, `chaos`, `bench_process`, `bench_scale`).

`app` is resolved on first access, so that `python -m services.cli.platform` (the process
`grip serve` starts for its worker) does not build the whole app first.
"""

from __future__ import annotations

from typing import Any


def __getattr__(name: str) -> Any:
    if name == "app":
        from services.cli.main import app

        return app
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
