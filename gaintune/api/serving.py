"""uvicorn's server, told of the shutdown signal: `gaintune serve` starts its workers'
shutdown at the signal, while uvicorn finishes the open requests, rather than after."""

from __future__ import annotations

import contextvars
import logging
import signal
import time
from collections.abc import Callable
from types import FrameType

import uvicorn

log = logging.getLogger("gaintune.serve")


class DrainingServer(uvicorn.Server):
    """A uvicorn server that logs the signal that stops it and calls `on_signal` once."""

    def __init__(self, config: uvicorn.Config, on_signal: Callable[[], None]) -> None:
        super().__init__(config)
        self.on_signal = on_signal
        self.stopping_since: float | None = None  # time.monotonic() at the first signal

    def handle_exit(self, sig: int, frame: FrameType | None) -> None:
        if self.stopping_since is None:
            self.stopping_since = time.monotonic()
            # the handler runs in whatever request the event loop was serving: log the
            # shutdown in a fresh context, not under that request's id
            contextvars.Context().run(self._begin_stop, signal.Signals(sig))
        super().handle_exit(sig, frame)

    def _begin_stop(self, sig: signal.Signals) -> None:
        log.info("%s: stopping intake (no new connections; open requests may finish)", sig.name)
        self.on_signal()
