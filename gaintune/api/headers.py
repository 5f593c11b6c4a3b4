"""Headers on every answer: what a browser may do with the service's pages and files.

- `Content-Security-Policy`: scripts only from the service's own files (no inline
  script, no other origin, no eval), no plugins, no framing (`frame-ancestors 'none'`),
  forms post only here. Styles may be inline (plotly.js and Swagger UI set them); data:
  images are the favicon and Swagger UI's icons; ReDoc runs its search in a blob: worker.
- `X-Content-Type-Options: nosniff`: a file is what its Content-Type says, never a page
  guessed from its bytes; user content (URDFs, gains YAML) is also sent as an
  attachment by its route.
- `X-Frame-Options: DENY` for browsers that predate frame-ancestors, and no referrer.
"""

from __future__ import annotations

from collections.abc import Awaitable, Callable, MutableMapping
from typing import Any

Message = MutableMapping[str, Any]
ASGIApp = Callable[..., Awaitable[None]]

CONTENT_SECURITY_POLICY = "; ".join(
    [
        "default-src 'self'",
        "script-src 'self'",
        "style-src 'self' 'unsafe-inline'",
        "img-src 'self' data:",
        "worker-src 'self' blob:",
        "connect-src 'self'",
        "object-src 'none'",
        "base-uri 'none'",
        "form-action 'self'",
        "frame-ancestors 'none'",
    ]
)
SECURITY_HEADERS = [
    (b"content-security-policy", CONTENT_SECURITY_POLICY.encode()),
    (b"x-content-type-options", b"nosniff"),
    (b"x-frame-options", b"DENY"),
    (b"referrer-policy", b"no-referrer"),
]


class SecurityHeaders:
    def __init__(self, app: ASGIApp) -> None:
        self.app = app

    async def __call__(self, scope: MutableMapping[str, Any], receive: Any, send: Any) -> None:
        if scope["type"] != "http":
            await self.app(scope, receive, send)
            return

        async def with_headers(message: Message) -> None:
            if message["type"] == "http.response.start":
                names = {name.lower() for name, _ in message.get("headers", [])}
                extra = [(n, v) for n, v in SECURITY_HEADERS if n not in names]
                message["headers"] = [*message.get("headers", []), *extra]
            await send(message)

        await self.app(scope, receive, with_headers)
