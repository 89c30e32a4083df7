"""HTTP hardening of every response: HEAD answered wherever GET is (headers only), security
headers (CSP, nosniff, frame-ancestors, referrer policy), and 405 answers whose `Allow` lists
every method the path has."""

from __future__ import annotations

from fastapi import FastAPI
from starlette.routing import Match
from starlette.types import Message, Receive, Scope, Send

from api.http_middleware import HttpMiddleware

# The dashboard is built to files of its own origin; React and uPlot set styles through the
# CSSOM (not blocked by CSP), three.js may make blob: URLs for textures.
CSP = ("default-src 'self'; script-src 'self'; style-src 'self' 'unsafe-inline'; "
       "img-src 'self' data: blob:; media-src 'self' blob:; worker-src 'self' blob:; "
       "connect-src 'self'; font-src 'self' data:; object-src 'none'; base-uri 'self'; "
       "form-action 'self'; frame-ancestors 'none'")
# /docs and /redoc are FastAPI's pages: their scripts and styles come from the CDN it names.
DOCS_CSP = ("default-src 'self'; script-src 'self' 'unsafe-inline' https://cdn.jsdelivr.net; "
            "style-src 'self' 'unsafe-inline' https://cdn.jsdelivr.net "
            "https://fonts.googleapis.com; font-src 'self' https://fonts.gstatic.com; "
            "img-src 'self' data: https://fastapi.tiangolo.com https://cdn.redoc.ly; "
            "worker-src 'self' blob:; connect-src 'self'; object-src 'none'; "
            "base-uri 'self'; frame-ancestors 'none'")
DOCS_PATHS = ("/docs", "/redoc")
METHODS = ("GET", "POST", "PUT", "PATCH", "DELETE")
CATCH_ALL = "/{path:path}"  # api.web's dashboard route
HEADERS = [(b"x-content-type-options", b"nosniff"), (b"x-frame-options", b"DENY"),
           (b"referrer-policy", b"no-referrer"),
           (b"cross-origin-opener-policy", b"same-origin"),
           (b"permissions-policy", b"camera=(), microphone=(), geolocation=()")]


class SecurityHeaders(HttpMiddleware):
    """ASGI middleware: the security headers on every HTTP response."""

    async def http(self, scope: Scope, receive: Receive, send: Send) -> None:
        csp = DOCS_CSP if scope["path"].startswith(DOCS_PATHS) else CSP

        async def sending(message: Message) -> None:
            if message["type"] == "http.response.start":
                headers = list(message.get("headers", []))
                have = {k.lower() for k, _ in headers}
                headers += [(k, v) for k, v in HEADERS if k not in have]
                if b"content-security-policy" not in have:
                    headers.append((b"content-security-policy", csp.encode()))
                message = {**message, "headers": headers}
            await send(message)

        await self.app(scope, receive, sending)


class HeadAsGet(HttpMiddleware):
    """ASGI middleware: HEAD runs the GET route and sends its status and headers only; once
    they are sent the route sees the client gone, so a stream (events, a video) stops."""

    def handles(self, scope: Scope) -> bool:
        return scope["method"] == "HEAD"

    async def http(self, scope: Scope, receive: Receive, send: Send) -> None:
        started = False
        ended = False

        async def receiving() -> Message:
            if started:
                return {"type": "http.disconnect"}
            return await receive()

        async def sending(message: Message) -> None:
            nonlocal started, ended
            if message["type"] == "http.response.start":
                started = True
                await send(message)
            elif message["type"] == "http.response.body" and not ended:
                ended = True
                await send({"type": "http.response.body", "body": b"", "more_body": False})

        await self.app({**scope, "method": "GET"}, receiving, sending)


def allowed_methods(app: FastAPI, scope: Scope) -> list[str]:
    """Every method some route of `app` answers at the request's path (HEAD with GET), the
    dashboard's catch-all aside."""
    routes = [r for r in app.router.routes if getattr(r, "path", None) != CATCH_ALL]
    methods = {m for m in METHODS
               if any(r.matches({**scope, "method": m})[0] is Match.FULL for r in routes)}
    if "GET" in methods:
        methods.add("HEAD")
    return sorted(methods)


def install(app: FastAPI) -> None:
    """Add the middlewares (call after the other middlewares: these run outermost)."""
    app.add_middleware(HeadAsGet)
    app.add_middleware(SecurityHeaders)
