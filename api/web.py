"""The dashboard: the built single-page app (web/dist) served at `/`, every other path that
is not a file falling back to index.html (client routes), without shadowing the API."""

from __future__ import annotations

from pathlib import Path

from fastapi import FastAPI, HTTPException, status
from fastapi.responses import FileResponse, HTMLResponse, Response

WEB_DIST = Path(__file__).resolve().parents[1] / "web" / "dist"
# first path segments that belong to the API process, never to the dashboard
RESERVED = frozenset({"api", "docs", "redoc", "openapi.json", "healthz", "readyz", "metrics"})
NOT_BUILT = """<!doctype html><html lang="en"><meta charset="utf-8"><title>GRIP</title>
<body><h1>The dashboard is not built</h1><p>Run <code>make web</code> (npm ci and npm run build
in <code>web/</code>) and reload. The API is at <a href="/docs">/docs</a>.</p></body></html>"""


def _file(dist: Path, path: str) -> Path | None:
    """The file under `dist` that `path` names, or None (also for paths leaving `dist`)."""
    if not path:
        return None
    candidate = (dist / path).resolve()
    if not candidate.is_relative_to(dist) or not candidate.is_file():
        return None
    return candidate


def install(app: FastAPI, dist: Path | None = None) -> None:
    """Serve the dashboard from `dist` (default web/dist). Register after every other route:
    the catch-all only sees paths nothing else answered."""
    root = (dist or WEB_DIST).resolve()

    @app.get("/{path:path}", include_in_schema=False)
    def dashboard(path: str) -> Response:
        parts = path.split("/")
        if parts[0] in RESERVED:
            raise HTTPException(status.HTTP_404_NOT_FOUND, f"no route /{path}")
        if ".." in parts:
            raise HTTPException(status.HTTP_404_NOT_FOUND, "no file outside the dashboard")
        index = root / "index.html"
        if not index.is_file():
            return HTMLResponse(NOT_BUILT, status_code=status.HTTP_503_SERVICE_UNAVAILABLE)
        found = _file(root, path)
        if found is not None:
            immutable = found.parent.name == "assets"  # content-hashed names from Vite
            return FileResponse(found, headers={"Cache-Control": "public, max-age=31536000, "
                                                "immutable" if immutable else "no-cache"})
        if "." in path.rsplit("/", 1)[-1]:  # a missing file, not a client route
            raise HTTPException(status.HTTP_404_NOT_FOUND, f"no file /{path}")
        return FileResponse(index, headers={"Cache-Control": "no-cache"})
