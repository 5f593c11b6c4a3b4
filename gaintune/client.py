"""A typed client of the tuning service (`gaintune serve`), on httpx.

    from gaintune.client import Client
    with Client("http://127.0.0.1:8000") as client:
        job = client.submit({"controller": "pid", "study": "examples/quick"})
        job = client.wait(job["id"])
        yaml_text = client.download(job["id"])

Connection errors and 5xx answers are retried with exponential backoff, a 429 after its
`Retry-After`; a submission carries an `Idempotency-Key` made here, so a retry after a
timeout can never queue the job twice. A 4xx is a `ServiceError` with the server's
`detail` (which names the field). The token comes from `GAINTUNE_API_TOKEN` unless
given. `wait` polls through a server restart: it only gives up after `timeout_s`.
"""

from __future__ import annotations

import os
import time
import uuid
from collections.abc import Callable
from types import TracebackType
from typing import Any

import httpx

FINISHED = frozenset({"succeeded", "failed", "cancelled"})


class ServiceError(Exception):
    """The service refused a request (4xx) or stayed unreachable through the retries."""

    def __init__(self, message: str, status: int | None = None, detail: Any = None) -> None:
        super().__init__(message)
        self.status, self.detail = status, detail


class Client:
    def __init__(
        self,
        base_url: str,
        token: str | None = None,
        *,
        timeout_s: float = 30.0,
        retries: int = 6,
        backoff_s: float = 0.5,
        sleep: Callable[[float], None] = time.sleep,
        transport: httpx.BaseTransport | None = None,
    ) -> None:
        token = token if token is not None else os.environ.get("GAINTUNE_API_TOKEN")
        headers = {"Authorization": f"Bearer {token}"} if token else {}
        self.http = httpx.Client(
            base_url=base_url.rstrip("/"), headers=headers, timeout=timeout_s, transport=transport
        )
        self.retries, self.backoff_s, self.sleep = retries, backoff_s, sleep

    def __enter__(self) -> Client:
        return self

    def __exit__(self, *exc: type[BaseException] | BaseException | TracebackType | None) -> None:
        self.close()

    def close(self) -> None:
        self.http.close()

    # -- requests with retries ----------------------------------------------------------

    def request(self, method: str, path: str, **kwargs: Any) -> httpx.Response:
        """One request, retried on connection errors, 5xx and 429."""
        last = "no attempt"
        for attempt in range(self.retries + 1):
            delay = self.backoff_s * 2**attempt
            try:
                response = self.http.request(method, path, **kwargs)
            except httpx.TransportError as e:  # refused, reset, timed out: try again
                last = f"{type(e).__name__}: {e}"
            else:
                if response.status_code == 429:
                    last = _detail(response)
                    delay = max(delay, float(response.headers.get("retry-after", delay)))
                elif response.status_code >= 500:
                    last = f"{response.status_code}: {_detail(response)}"
                elif response.status_code >= 400:
                    raise ServiceError(
                        f"{method} {path}: {response.status_code}: {_detail(response)}",
                        response.status_code,
                        _json(response).get("detail"),
                    )
                else:
                    return response
            if attempt < self.retries:
                self.sleep(delay)
        raise ServiceError(f"{method} {path}: {self.http.base_url} did not answer: {last}")

    def _json(self, method: str, path: str, **kwargs: Any) -> dict[str, Any]:
        body: dict[str, Any] = self.request(method, path, **kwargs).json()
        return body

    # -- the API ------------------------------------------------------------------------

    def submit(self, job: dict[str, Any], idempotency_key: str | None = None) -> dict[str, Any]:
        """Queue a job (the body of POST /jobs); safe to retry: one key per call."""
        key = idempotency_key or uuid.uuid4().hex
        return self._json("POST", "/jobs", json=job, headers={"Idempotency-Key": key})

    def get(self, job_id: str) -> dict[str, Any]:
        return self._json("GET", f"/jobs/{job_id}")

    def jobs(self, state: str | None = None, offset: int = 0, limit: int = 50) -> dict[str, Any]:
        params: dict[str, Any] = {"offset": offset, "limit": limit}
        if state:
            params["state"] = state
        return self._json("GET", "/jobs", params=params)

    def cancel(self, job_id: str) -> dict[str, Any]:
        return self._json("POST", f"/jobs/{job_id}/cancel")

    def delete(self, job_id: str) -> None:
        self.request("DELETE", f"/jobs/{job_id}")

    def result(self, job_id: str) -> dict[str, Any]:
        return self._json("GET", f"/jobs/{job_id}/result")

    def download(self, job_id: str) -> str:
        """The best-gain YAML of a finished job."""
        return self.request("GET", f"/jobs/{job_id}/gains.yaml").text

    def wait(
        self,
        job_id: str,
        *,
        poll_s: float = 0.5,
        timeout_s: float | None = None,
        on_progress: Callable[[dict[str, Any]], None] | None = None,
    ) -> dict[str, Any]:
        """Poll until the job has finished; returns it. A server that goes away meanwhile
        is waited for (each poll retries); ServiceError once `timeout_s` has passed."""
        deadline = None if timeout_s is None else time.monotonic() + timeout_s
        while True:
            try:
                job = self.get(job_id)
            except ServiceError as e:
                if e.status is not None:  # the server answered: 404 and the like are final
                    raise
                job = {}
            if job:
                if on_progress is not None:
                    on_progress(job)
                if job["state"] in FINISHED:
                    return job
            if deadline is not None and time.monotonic() > deadline:
                raise ServiceError(f"job {job_id} did not finish within {timeout_s:g} s")
            self.sleep(poll_s)


def _json(response: httpx.Response) -> dict[str, Any]:
    try:
        body = response.json()
    except ValueError:
        return {}
    return body if isinstance(body, dict) else {}


def _detail(response: httpx.Response) -> str:
    detail = _json(response).get("detail")
    return str(detail) if detail is not None else response.text[:200]
