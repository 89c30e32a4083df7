"""The base of the app's own ASGI middlewares: HTTP requests go to the subclass, every other
scope (lifespan, websocket) passes through untouched."""

from __future__ import annotations

from abc import ABC, abstractmethod

from starlette.types import ASGIApp, Receive, Scope, Send


class HttpMiddleware(ABC):
    """ASGI middleware around `app` that handles the HTTP requests `handles` accepts (all of
    them unless a subclass says otherwise) in `http`; the rest go straight to `app`."""

    def __init__(self, app: ASGIApp) -> None:
        self.app = app

    def handles(self, scope: Scope) -> bool:
        """Whether this HTTP request is the middleware's (True: every one)."""
        return True

    async def __call__(self, scope: Scope, receive: Receive, send: Send) -> None:
        if scope["type"] != "http" or not self.handles(scope):
            await self.app(scope, receive, send)
            return
        await self.http(scope, receive, send)

    @abstractmethod
    async def http(self, scope: Scope, receive: Receive, send: Send) -> None:
        """Answer one HTTP request, calling `self.app` as the middleware needs."""
