"""Script the studio: a thin client of its JSON API (also what the tests use).

    import httpx
    from retarget.studio.client import StudioClient
    c = StudioClient(httpx.Client(base_url="http://127.0.0.1:8765"))   # reads the token from the page
    c.call("POST", "/open", {"root": 0, "path": "Ges01_wavehand.csv"})
    c.call("POST", "/map", {"linear": {"preset": "calibrated"}, "optimised": {"mode": "trajectory"}})

``http`` is any object with httpx's ``request(method, url, ...)`` (``httpx.Client``,
``starlette.testclient.TestClient``).
"""

from __future__ import annotations

import re
import time
from typing import Any

from retarget.errors import RetargetError


class StudioError(RetargetError):
    """The studio answered with an error (its one-line message), or a job failed."""

    def __init__(self, message: str, status: int | None = None) -> None:
        super().__init__(message)
        self.status = status


class StudioClient:
    """One session of a studio server; :meth:`call` waits for background jobs."""

    def __init__(self, http: Any, token: str | None = None, *, new_session: bool = True) -> None:
        self.http = http
        if token is None:
            page = http.request("GET", "/").text
            m = re.search(r'name="studio-token" content="([^"]+)"', page)
            if not m:
                raise StudioError("no studio token in the page")
            token = m.group(1)
        self.token = token
        self.session = self.request("POST", "/api/sessions")["session"] if new_session else None

    @property
    def headers(self) -> dict[str, str]:
        return {"X-Studio-Token": self.token}

    def raw(self, method: str, path: str, **kw: Any) -> Any:
        """The HTTP response itself (token added)."""
        return self.http.request(method, path, headers={**self.headers, **kw.pop("headers", {})}, **kw)

    def request(self, method: str, path: str, body: Any = None, *, wait: bool = True, timeout_s: float = 600.0,
                **kw: Any) -> Any:
        """JSON of ``method path``; a 202 job is polled until it is done (its result returned)."""
        if body is not None:
            kw["json"] = body
        r = self.raw(method, path, **kw)
        data = r.json()
        if r.status_code >= 400:
            raise StudioError(data.get("error", f"HTTP {r.status_code}"), r.status_code)
        if r.status_code == 202 and wait:
            return self.wait(data["job"], timeout_s)
        return data

    def call(self, method: str, rest: str, body: Any = None, **kw: Any) -> Any:
        """:meth:`request` on this session's ``/api/sessions/<id><rest>``."""
        return self.request(method, f"/api/sessions/{self.session}{rest}", body, **kw)

    def job(self, job_id: str) -> dict[str, Any]:
        return self.request("GET", f"/api/jobs/{job_id}?session={self.session}")

    def wait(self, job_id: str, timeout_s: float = 600.0) -> Any:
        end = time.monotonic() + timeout_s
        while True:
            j = self.job(job_id)
            if j["state"] == "done":
                return j["result"]
            if j["state"] == "error":
                raise StudioError(j["error"])
            if time.monotonic() > end:
                raise StudioError(f"job {job_id} ({j['kind']}) still {j['state']} after {timeout_s:.0f} s")
            time.sleep(0.05)
