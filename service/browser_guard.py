"""Browser-side protection: loopback Host names only (key-less) and no foreign-origin writes.

A key-less service listens on loopback, but a web page the user visits can still reach it: by
DNS rebinding (a name of the attacker's that resolves to 127.0.0.1, so the browser sends its
own Host name) or by a cross-site form post (a multipart upload needs no CORS preflight). So:

* without API keys, a request whose ``Host`` is not a loopback name (``localhost``,
  127.0.0.0/8, ``[::1]``, any port) nor in ``SIGMAQ_ALLOWED_HOSTS`` is refused;
* a state-changing request (POST, PUT, PATCH, DELETE) with an ``Origin`` other than the
  service's own (scheme and Host of the request) and not in ``SIGMAQ_ALLOWED_ORIGINS`` is
  refused, with or without keys.

Both answer 403 problem+json. A request without ``Host`` or ``Origin`` passes those checks:
browsers always send both on such requests, so their absence means a non-browser client.
"""

from __future__ import annotations

from starlette.responses import JSONResponse
from starlette.types import ASGIApp, Receive, Scope, Send

from service.errors import PROBLEM_JSON, problem
from service.settings import Settings, is_loopback

__all__ = ["BrowserGuardMiddleware", "host_name"]

_UNSAFE = frozenset({"POST", "PUT", "PATCH", "DELETE"})


def host_name(host: str) -> str:
    """The name part of a ``Host`` header value: without its port, IPv6 brackets kept."""
    if host.startswith("["):
        return host[: host.find("]") + 1] if "]" in host else host
    return host.rsplit(":", 1)[0] if host.count(":") == 1 else host


class BrowserGuardMiddleware:
    """Refuse non-loopback Host names (key-less service) and foreign-origin writes."""

    def __init__(self, app: ASGIApp, settings: Settings) -> None:
        self.app = app
        self.check_host = not settings.api_keys
        self.hosts = frozenset(h.lower() for h in settings.allowed_hosts)
        self.origins = frozenset(o.lower().rstrip("/") for o in settings.allowed_origins)

    async def __call__(self, scope: Scope, receive: Receive, send: Send) -> None:
        """Pass the request on unless its Host or Origin is refused."""
        if scope["type"] != "http":
            await self.app(scope, receive, send)
            return
        headers = {k: v for k, v in scope["headers"] if k in (b"host", b"origin")}
        host = headers.get(b"host", b"").decode("latin-1").strip().lower()
        if self.check_host and host and not self._host_allowed(host):
            detail = (
                f"host {host!r} is not a loopback name; a service without API keys answers "
                "only localhost, 127.0.0.1 and [::1] (add names to SIGMAQ_ALLOWED_HOSTS)"
            )
            await _refuse(scope, send, "host-not-allowed", detail)
            return
        origin = headers.get(b"origin")
        if origin is not None and scope["method"] in _UNSAFE:
            text = origin.decode("latin-1").strip().lower().rstrip("/")
            own = f"{scope.get('scheme', 'http')}://{host}"
            if text != own and text not in self.origins:
                detail = (
                    f"a {scope['method']} from origin {text!r} is refused: only the service's "
                    f"own origin {own!r} and SIGMAQ_ALLOWED_ORIGINS may change its state"
                )
                await _refuse(scope, send, "foreign-origin", detail)
                return
        await self.app(scope, receive, send)

    def _host_allowed(self, host: str) -> bool:
        name = host_name(host)
        return is_loopback(name) or name in self.hosts


async def _refuse(scope: Scope, send: Send, slug: str, detail: str) -> None:
    body = problem(403, slug, "Forbidden", detail, instance=scope["path"])
    response = JSONResponse(body, status_code=403, media_type=PROBLEM_JSON)
    await response(scope, _no_body, send)


async def _no_body() -> dict[str, object]:
    return {"type": "http.request", "body": b"", "more_body": False}
