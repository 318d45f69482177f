"""The efeplan HTTP client (standard library only).

One :class:`Client` holds one kept-alive HTTP/1.1 connection to the server
(``http.client``), sends the API key when given, raises typed errors
(:mod:`efeplan.errors`) and decodes answers into plain dicts and lists, or
into numpy arrays with ``arrays=True``.

Every endpoint is one short method over :meth:`Client.request`: a compute
endpoint is ``self._post(path, request, fields)``, a paged list is
``self._get(path, query)`` plus an ``iter_`` generator over
:meth:`Client._pages`. Adding an endpoint to the client is adding one such
method.
"""

import gzip
import http.client
import json
import threading
import time
import urllib.parse
from typing import Any, Callable, Dict, Iterator, List, Mapping, Optional, Tuple

from . import arrays as _arrays
from .errors import ApiError, RunFailed, TransportError, WaitTimeout, error_for

__all__ = ["Client", "Response", "print_progress", "DEFAULT_URL"]

DEFAULT_URL = "http://127.0.0.1:8080"
_FINISHED = ("done", "failed", "cancelled")
# Errors that mean a kept-alive connection was closed by the server while
# idle (its keep-alive timeout): the request is sent again once, on a new
# connection, when the old one had served a request before.
_STALE = (http.client.RemoteDisconnected, http.client.CannotSendRequest,
          http.client.BadStatusLine, ConnectionResetError, BrokenPipeError,
          ConnectionAbortedError)


class Response:
    """A raw answer: ``status``, ``headers`` (a dict, lower-case names) and
    ``body`` (bytes, decompressed)."""

    __slots__ = ("status", "headers", "body")

    def __init__(self, status: int, headers: Dict[str, str], body: bytes):
        self.status = status
        self.headers = headers
        self.body = body

    def json(self) -> Any:
        """The body decoded as JSON (TransportError when it is not JSON)."""
        try:
            return json.loads(self.body.decode("utf-8"))
        except (UnicodeDecodeError, ValueError) as e:
            raise TransportError("the answer (HTTP %d) is not JSON: %s" % (self.status, e)) from e


def print_progress(run: Mapping[str, Any]) -> None:
    """A ``progress`` callback for :meth:`Client.wait_run`: one line a call,
    ``<id> <status> <completed>/<total>``."""
    p = run.get("progress") or {}
    print("%s %s %s/%s" % (run.get("id", "?")[:8], run.get("status"), p.get("completed"),
                           p.get("total")), flush=True)


class Client:
    """A client of one efeplan server.

    Args:
        base_url: the server, ``http://host:port`` (``https://`` works too; a
            path after the port is a prefix, for a server behind a proxy).
        api_key: sent as ``Authorization: Bearer <key>`` on every request
            (the server's ``--api-key``); None sends none.
        timeout: seconds for connecting and for each read of an answer.
        arrays: decode numeric lists of results into numpy arrays
            (:func:`efeplan.arrays.to_arrays`); needs numpy.
        on_request: called as ``on_request(method, path, query, body)`` with
            every request sent (``query`` a dict of the query parameters,
            ``body`` the JSON value or None); for logging and for tests.

    A client keeps one connection open and serialises its requests with a
    lock, so one client may be shared by threads (each request waits for
    the one before); for parallel requests use one client per thread. Use
    it as a context manager, or call :meth:`close`.
    """

    def __init__(self, base_url: str = DEFAULT_URL, api_key: Optional[str] = None, *,
                 timeout: float = 60.0, arrays: bool = False,
                 on_request: Optional[Callable[[str, str, Dict[str, Any], Any], None]] = None):
        parts = urllib.parse.urlsplit(base_url)
        if parts.scheme not in ("http", "https") or not parts.hostname:
            raise ValueError("base_url must be http://host[:port] or https://host[:port], got %r"
                             % base_url)
        if arrays and not _arrays.HAVE_NUMPY:
            raise ImportError("arrays=True needs numpy: pip install numpy (or python3-numpy)")
        self.base_url = base_url.rstrip("/")
        self._https = parts.scheme == "https"
        self._host = parts.hostname
        self._port = parts.port or (443 if self._https else 80)
        self._prefix = parts.path.rstrip("/")
        self._api_key = api_key
        self.timeout = timeout
        self.arrays = arrays
        self.on_request = on_request
        self._conn: Optional[http.client.HTTPConnection] = None
        self._conn_used = False
        self._lock = threading.Lock()
        #: How many TCP connections this client has opened (1 while the
        #: server keeps the connection alive).
        self.connections_opened = 0

    # ------------------------------------------------------------ plumbing

    def close(self) -> None:
        """Closes the connection (a later request opens a new one)."""
        with self._lock:
            self._drop()

    def __enter__(self) -> "Client":
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def _drop(self) -> None:
        if self._conn is not None:
            self._conn.close()
        self._conn = None
        self._conn_used = False

    def _connection(self) -> http.client.HTTPConnection:
        if self._conn is None:
            cls = http.client.HTTPSConnection if self._https else http.client.HTTPConnection
            self._conn = cls(self._host, self._port, timeout=self.timeout)
            self._conn_used = False
            self.connections_opened += 1
        return self._conn

    def request(self, method: str, path: str, *, query: Optional[Mapping[str, Any]] = None,
                body: Any = None) -> Response:
        """Sends one request and returns the raw :class:`Response`, whatever
        its status (the endpoint methods raise on errors; this does not).

        ``path`` starts with ``/`` (``/v1/plan``); ``query`` values that are
        None are left out; ``body`` is sent as JSON when not None.
        """
        q = {k: v for k, v in (query or {}).items() if v is not None}
        target = self._prefix + urllib.parse.quote(path, safe="/{}")
        if q:
            target += "?" + urllib.parse.urlencode(
                {k: (str(v).lower() if isinstance(v, bool) else v) for k, v in q.items()})
        headers = {"Accept": "application/json", "Accept-Encoding": "gzip",
                   "User-Agent": "efeplan-python/0.1"}
        if self._api_key is not None:
            headers["Authorization"] = "Bearer " + self._api_key
        data = None
        if body is not None:
            data = json.dumps(body, allow_nan=False, separators=(",", ":")).encode("utf-8")
            headers["Content-Type"] = "application/json"
        elif method in ("POST", "PUT", "PATCH", "DELETE"):
            headers["Content-Length"] = "0"
        if self.on_request is not None:
            self.on_request(method, path, dict(q), body)
        with self._lock:
            return self._send(method, target, data, headers)

    def _send(self, method: str, target: str, data: Optional[bytes],
              headers: Dict[str, str]) -> Response:
        for attempt in (0, 1):
            conn = self._connection()
            reused = self._conn_used
            try:
                conn.request(method, target, body=data, headers=headers)
                resp = conn.getresponse()
                raw = resp.read()
            except _STALE as e:
                self._drop()
                if reused and attempt == 0:
                    continue  # the server closed the idle connection: once more, anew
                raise TransportError("%s %s: %s" % (method, target, e)) from e
            except (OSError, http.client.HTTPException) as e:
                self._drop()
                raise TransportError("%s %s: %s" % (method, target, e)) from e
            self._conn_used = True
            names = {k.lower(): v for k, v in resp.getheaders()}
            if resp.will_close:
                self._drop()
            if names.get("content-encoding") == "gzip":
                try:
                    raw = gzip.decompress(raw)
                except (OSError, EOFError) as e:
                    raise TransportError("a gzip answer that does not decompress: %s" % e) from e
            return Response(resp.status, names, raw)
        raise AssertionError("unreachable")

    def _call(self, method: str, path: str, *, query: Optional[Mapping[str, Any]] = None,
              body: Any = None, expect: Tuple[int, ...] = (200,), decode: bool = True) -> Any:
        """A request whose status must be in ``expect``; else the typed error."""
        r = self.request(method, path, query=query, body=body)
        if r.status not in expect:
            raise self._error(r)
        if r.status == 204 or not r.body:
            return None
        value = r.json()
        return _arrays.to_arrays(value) if (decode and self.arrays) else value

    @staticmethod
    def _error(r: Response) -> ApiError:
        try:
            body = json.loads(r.body.decode("utf-8")) if r.body else None
        except (UnicodeDecodeError, ValueError):
            body = None
        retry = r.headers.get("retry-after")
        try:
            retry_after = float(retry) if retry is not None else None
        except ValueError:
            retry_after = None
        return error_for(r.status, body, r.headers.get("x-request-id", ""), retry_after)

    def _get(self, path: str, query: Optional[Mapping[str, Any]] = None) -> Any:
        return self._call("GET", path, query=query)

    def _post(self, path: str, request: Optional[Mapping[str, Any]],
              fields: Mapping[str, Any], expect: Tuple[int, ...] = (200,)) -> Any:
        body = dict(request or {})
        body.update(fields)
        return self._call("POST", path, body=body, expect=expect)

    def _pages(self, path: str, query: Dict[str, Any], items: str) -> Iterator[Any]:
        """Every item of a paged list: follows ``next_offset`` (or, for lists
        without it, ``offset + len(page)`` until ``total``)."""
        query = dict(query)
        offset = query.get("offset") or 0
        while True:
            query["offset"] = offset
            page = self._get(path, query)
            got = page[items]
            yield from got
            if "next_offset" in page:
                nxt = page["next_offset"]
                if nxt is None:
                    return
                offset = int(nxt)
            else:
                offset += len(got)
                if not got or offset >= int(page.get("total", offset)):
                    return

    # ------------------------------------------------------------ service

    def health(self) -> Dict[str, Any]:
        """``GET /healthz``: ``{"status": "ok"}`` (ServerError 503 when the
        database does not answer)."""
        return self._call("GET", "/healthz", decode=False)

    def version(self) -> Dict[str, Any]:
        """``GET /v1/version``: the server's version, build and libraries."""
        return self._call("GET", "/v1/version", decode=False)

    def openapi(self) -> Dict[str, Any]:
        """``GET /v1/openapi.json``: the contract, with this server's limits."""
        return self._call("GET", "/v1/openapi.json", decode=False)

    def metrics(self) -> str:
        """``GET /metrics``: the Prometheus text."""
        r = self.request("GET", "/metrics")
        if r.status != 200:
            raise self._error(r)
        return r.body.decode("utf-8")

    # ------------------------------------------------------------ compute

    def filter(self, request: Optional[Mapping[str, Any]] = None, **fields: Any) -> Dict[str, Any]:
        """``POST /v1/filter``: Bayesian filter steps. The body is ``request``
        updated with the keyword fields (``model``, ``belief``,
        ``approximation``, ``control`` and ``observation`` or ``steps``)."""
        return self._post("/v1/filter", request, fields)

    def efe(self, request: Optional[Mapping[str, Any]] = None, **fields: Any) -> Dict[str, Any]:
        """``POST /v1/efe``: the expected free energy of given ``controls``
        and its gradient (``model``, ``belief``, ``goal``, ``objective``,
        ``controls``, ``response``)."""
        return self._post("/v1/efe", request, fields)

    def plan(self, request: Optional[Mapping[str, Any]] = None, **fields: Any) -> Dict[str, Any]:
        """``POST /v1/plan``: the control sequence that minimises the EFE
        (``model``, ``belief``, ``goal``, ``objective``, ``horizon``,
        ``control_bounds``, ``solver``, ``initial_controls``, ``response``)."""
        return self._post("/v1/plan", request, fields)

    def landscape(self, request: Optional[Mapping[str, Any]] = None,
                  **fields: Any) -> Dict[str, Any]:
        """``POST /v1/landscape``: objectives over a grid of the plane (``model``,
        ``goal``, ``cov``, ``x``, ``y``, ``objectives``, ``components``)."""
        return self._post("/v1/landscape", request, fields)

    def moments(self, request: Optional[Mapping[str, Any]] = None,
                **fields: Any) -> Dict[str, Any]:
        """``POST /v1/moments``: how well each approximation matches the
        sensor's moments at a belief, against a Monte Carlo reference
        (``model``, ``belief``, ``approximations``, ``reference``, and the
        rules' parameter blocks ``ut``, ``ckf``, ``gh``)."""
        return self._post("/v1/moments", request, fields)

    def capabilities(self) -> Dict[str, Any]:
        """``GET /v1/capabilities``: the sensors, dynamics presets,
        approximations, agents, algorithms and constraint kinds this server
        has, with their parameters."""
        return self._get("/v1/capabilities")
    # ------------------------------------------------------------ agents

    def create_agent(self, request: Optional[Mapping[str, Any]] = None,
                     **fields: Any) -> Dict[str, Any]:
        """``POST /v1/agents``: an agent (``model``, ``belief``, ``goal``,
        ``objective``, ``horizon``, ``control_bounds``, ``solver``,
        ``constraints``, ``filter``, ``name``); returns ``{"id", "name",
        "index": 0, "belief", "control", "plan"}``: apply ``control``
        first. Conflict (``too_many_agents``) past the server's
        --max-agents."""
        return self._post("/v1/agents", request, fields, expect=(201,))

    def step_agent(self, agent_id: str, observation: Any = None, *, control: Any = None,
                   index: Optional[int] = None, true_state: Any = None,
                   time_budget_ms: Optional[float] = None, response: Any = None) -> Dict[str, Any]:
        """``POST /v1/agents/{id}/steps``: one control step. ``control`` is
        what was applied (default: the agent's last answered control);
        ``observation`` None is a predict-only step (a dropped measurement).
        With ``index`` (the agent's index + 1) a retry after a lost answer
        is safe (the stored answer comes back) and a racing client gets
        Conflict (``index_conflict``). Returns ``{"index", "control",
        "belief"}`` and, with ``response="full"`` (or ``{"plan": True,
        ...}``), the plan, the filter's numbers and the timings."""
        body: Dict[str, Any] = {}
        if observation is not None:
            body["observation"] = observation
        for key, value in (("control", control), ("index", index), ("true_state", true_state),
                           ("time_budget_ms", time_budget_ms), ("response", response)):
            if value is not None:
                body[key] = value
        return self._call("POST", "/v1/agents/%s/steps" % agent_id, body=body)

    def get_agent(self, agent_id: str) -> Dict[str, Any]:
        """``GET /v1/agents/{id}``: config, ``index``, belief, last control
        and plan. NotFound for an unknown (or deleted) id."""
        return self._get("/v1/agents/" + agent_id)

    def list_agents(self, *, limit: Optional[int] = None,
                    offset: Optional[int] = None) -> Dict[str, Any]:
        """``GET /v1/agents``: one page of agents, newest first (``{"agents",
        "limit", "offset", "total", "next_offset", "max_agents"}``)."""
        return self._get("/v1/agents", {"limit": limit, "offset": offset})

    def iter_agents(self, *, page_size: Optional[int] = None) -> Iterator[Dict[str, Any]]:
        """Every agent, newest first, following ``next_offset``."""
        return self._pages("/v1/agents", {"limit": page_size}, "agents")

    def agent_history(self, agent_id: str, *, limit: Optional[int] = None,
                      offset: Optional[int] = None) -> Dict[str, Any]:
        """``GET /v1/agents/{id}/steps``: one page of its stored steps,
        oldest first (``{"id", "index", "steps", "limit", "offset",
        "total", "max_steps", "next_offset"}``)."""
        return self._get("/v1/agents/%s/steps" % agent_id, {"limit": limit, "offset": offset})

    def iter_agent_history(self, agent_id: str, *,
                           page_size: Optional[int] = None) -> Iterator[Dict[str, Any]]:
        """Every stored step of an agent, oldest first, following
        ``next_offset``."""
        return self._pages("/v1/agents/%s/steps" % agent_id, {"limit": page_size}, "steps")

    def delete_agent(self, agent_id: str) -> None:
        """``DELETE /v1/agents/{id}``: removes the agent and its history."""
        self._call("DELETE", "/v1/agents/" + agent_id, expect=(204,))

    # ------------------------------------------------------------ runs

    def create_run(self, request: Optional[Mapping[str, Any]] = None,
                   **fields: Any) -> Dict[str, Any]:
        """``POST /v1/runs``: queues a Monte Carlo run (``name``, ``preset``,
        ``scenario``, ``agents``, ``repetitions``, ``seed``,
        ``lost_threshold``); returns ``{"id", "status": "queued",
        "config_hash"}``."""
        return self._post("/v1/runs", request, fields, expect=(202,))

    def get_run(self, run_id: str) -> Dict[str, Any]:
        """``GET /v1/runs/{id}``: status, progress, config and (when done)
        the per-agent summary. NotFound for an unknown id."""
        return self._get("/v1/runs/" + run_id)

    def list_runs(self, *, status: Optional[str] = None, name: Optional[str] = None,
                  limit: Optional[int] = None, offset: Optional[int] = None) -> Dict[str, Any]:
        """``GET /v1/runs``: one page of runs, newest first (``{"runs",
        "limit", "offset", "total", "next_offset"}``), optionally only those
        with this ``status`` or this exact ``name``."""
        return self._get("/v1/runs", {"status": status, "name": name, "limit": limit,
                                      "offset": offset})

    def iter_runs(self, *, status: Optional[str] = None, name: Optional[str] = None,
                  page_size: int = 100) -> Iterator[Dict[str, Any]]:
        """Every run (newest first), fetched ``page_size`` at a time."""
        return self._pages("/v1/runs", {"status": status, "name": name, "limit": page_size},
                           "runs")

    def cancel_run(self, run_id: str) -> Dict[str, Any]:
        """``POST /v1/runs/{id}/cancel``: stops a queued or running run and
        returns it, now ``cancelled``, with the summary of the trials it
        finished. NotFound for an unknown id; ApiError (409) for a run that
        has already finished."""
        return self._call("POST", "/v1/runs/%s/cancel" % run_id)

    def delete_run(self, run_id: str) -> None:
        """``DELETE /v1/runs/{id}``: cancels the run if it is queued or
        running, and removes it."""
        self._call("DELETE", "/v1/runs/" + run_id, expect=(204,))

    def trajectories(self, run_id: str, *, agent: Optional[str] = None,
                     rep: Optional[int] = None, limit: Optional[int] = None,
                     offset: Optional[int] = None) -> Dict[str, Any]:
        """``GET /v1/runs/{id}/trajectories``: one page of stored trials
        (``{"id", "trajectories", "limit", "offset", "total",
        "next_offset"}``), optionally of one agent and/or one repetition."""
        return self._get("/v1/runs/%s/trajectories" % run_id,
                         {"agent": agent, "rep": rep, "limit": limit, "offset": offset})

    def iter_trajectories(self, run_id: str, *, agent: Optional[str] = None,
                          rep: Optional[int] = None,
                          page_size: Optional[int] = None) -> Iterator[Dict[str, Any]]:
        """Every stored trial of a run (or of one agent / repetition), one
        page at a time, following ``next_offset``."""
        return self._pages("/v1/runs/%s/trajectories" % run_id,
                           {"agent": agent, "rep": rep, "limit": page_size}, "trajectories")

    # ------------------------------------------------------------ sweeps

    def create_sweep(self, request: Optional[Mapping[str, Any]] = None,
                     **fields: Any) -> Dict[str, Any]:
        """``POST /v1/sweeps``: one run per point of a grid over fields of a
        base run (``name``, ``base``: a run request, ``grid``: ``[{"path":
        JSON pointer into the base run's config, "values": [...]}]``);
        returns ``{"id", "points", "runs", ...}`` (202)."""
        return self._post("/v1/sweeps", request, fields, expect=(202,))

    def get_sweep(self, sweep_id: str) -> Dict[str, Any]:
        """``GET /v1/sweeps/{id}``: per grid point its values, run, status
        and summary. NotFound for an unknown id."""
        return self._get("/v1/sweeps/" + sweep_id)

    def list_sweeps(self, *, limit: Optional[int] = None,
                    offset: Optional[int] = None) -> Dict[str, Any]:
        """``GET /v1/sweeps``: one page of sweeps, newest first (``{"sweeps",
        "limit", "offset", "total", "next_offset"}``)."""
        return self._get("/v1/sweeps", {"limit": limit, "offset": offset})

    def iter_sweeps(self, *, page_size: int = 100) -> Iterator[Dict[str, Any]]:
        """Every sweep (newest first), fetched ``page_size`` at a time."""
        return self._pages("/v1/sweeps", {"limit": page_size}, "sweeps")

    def delete_sweep(self, sweep_id: str) -> None:
        """``DELETE /v1/sweeps/{id}``: cancels and removes the sweep and its
        runs."""
        self._call("DELETE", "/v1/sweeps/" + sweep_id, expect=(204,))

    # ------------------------------------------------------------ waiting

    def wait_run(self, run_id: str, *, timeout: Optional[float] = None,
                 poll_interval: float = 0.1, max_interval: float = 2.0,
                 progress: Optional[Callable[[Dict[str, Any]], None]] = None,
                 raise_on_failure: bool = True) -> Dict[str, Any]:
        """Polls ``GET /v1/runs/{id}`` until the run is ``done``, ``failed``
        or ``cancelled`` and returns it.

        The interval starts at ``poll_interval`` seconds and grows by half
        each poll up to ``max_interval``. ``progress(run)`` is called with
        the first answer and whenever the status or the completed count
        changes. Raises :class:`WaitTimeout` after ``timeout`` seconds (None:
        no limit) and, with ``raise_on_failure``, :class:`RunFailed` for a
        run that failed or was cancelled.
        """
        start = time.monotonic()
        interval = poll_interval
        seen = None
        while True:
            run = self.get_run(run_id)
            state = (run.get("status"), (run.get("progress") or {}).get("completed"))
            if progress is not None and state != seen:
                progress(run)
            seen = state
            if run.get("status") in _FINISHED:
                if raise_on_failure and run.get("status") != "done":
                    raise RunFailed(run)
                return run
            elapsed = time.monotonic() - start
            if timeout is not None and elapsed >= timeout:
                raise WaitTimeout(run, timeout)
            pause = interval if timeout is None else min(interval, timeout - elapsed)
            time.sleep(max(pause, 0.0))
            interval = min(interval * 1.5, max_interval)

    def run(self, request: Optional[Mapping[str, Any]] = None, *, timeout: Optional[float] = None,
            progress: Optional[Callable[[Dict[str, Any]], None]] = None,
            **fields: Any) -> Dict[str, Any]:
        """:meth:`create_run` then :meth:`wait_run`: the finished run, with
        its ``summary``."""
        created = self.create_run(request, **fields)
        return self.wait_run(created["id"], timeout=timeout, progress=progress)
