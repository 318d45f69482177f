"""The exceptions of the efeplan client.

Every error the server answers with is an :class:`ApiError` (or one of its
subclasses, chosen by the HTTP status) carrying the status, the stable
``code`` from the server's error table (``x-error-codes`` in the OpenAPI
document), the message and the JSON pointer ``path`` of the field at fault.
Problems below HTTP (no connection, a cut-off answer) are
:class:`TransportError`. Everything derives from :class:`EfeplanError`.
"""

from dataclasses import dataclass
from typing import Any, Dict, List, Optional

__all__ = [
    "EfeplanError", "TransportError", "ErrorDetail", "ApiError", "BadRequest",
    "Unauthorized", "Forbidden", "NotFound", "PayloadTooLarge", "ValidationError",
    "Overloaded", "ServerError", "RunFailed", "WaitTimeout", "error_for",
]


class EfeplanError(Exception):
    """Base class of every exception this package raises."""


class TransportError(EfeplanError):
    """The request did not get an HTTP answer (connection refused or lost,
    timeout, an answer that is not HTTP or not JSON where JSON is due)."""


@dataclass(frozen=True)
class ErrorDetail:
    """One mistake of a request: a stable code, a message, and the JSON
    pointer (``/objective/agent``) or query parameter (``?status``) it is
    about ("" when it is about the request as a whole)."""

    code: str
    message: str
    path: str = ""


class ApiError(EfeplanError):
    """The server answered with an error.

    Attributes:
        status: the HTTP status (422, 404, ...).
        code: the stable error code (``missing_field``, ``not_found``, ...).
        message: the server's explanation.
        path: JSON pointer of the field at fault (``/belief/cov``), a query
            parameter as ``?name``, or "" when there is none.
        details: every mistake the server reported, as :class:`ErrorDetail`;
            the first is the one of ``code``, ``message`` and ``path``.
        request_id: the ``X-Request-Id`` of the answer (quote it when
            reporting a server bug).
        retry_after: seconds from ``Retry-After`` (503, 429), else None.
        body: the decoded error body (a dict), or None.
    """

    def __init__(self, status: int, code: str, message: str, path: str = "",
                 details: Optional[List[ErrorDetail]] = None, request_id: str = "",
                 retry_after: Optional[float] = None, body: Optional[Dict[str, Any]] = None):
        self.status = status
        self.code = code
        self.message = message
        self.path = path
        self.details = list(details) if details else [ErrorDetail(code, message, path)]
        self.request_id = request_id
        self.retry_after = retry_after
        self.body = body
        where = " at %s" % path if path else ""
        super().__init__("%d %s%s: %s" % (status, code, where, message))


class BadRequest(ApiError):
    """400: the request could not be read (not JSON, not an object, too deep)."""


class Unauthorized(ApiError):
    """401: the server has an API key and the request lacks it (or it is wrong)."""


class Forbidden(ApiError):
    """403: a cross-site request the server refuses."""


class NotFound(ApiError):
    """404: no such route or run."""


class Conflict(ApiError):
    """409: an agent step whose ``index`` is not the agent's index + 1
    (``index_conflict``; the message gives the current index), too many
    agents (``too_many_agents``), an agent past its last step index
    (``index_exhausted``), or a finished run (``run_finished``)."""


class PayloadTooLarge(ApiError):
    """413: the body is over the server's --max-body."""


class ValidationError(ApiError):
    """422: JSON (or query parameters) that break the contract; ``path``
    and ``details`` say where."""


class Overloaded(ApiError):
    """429 or 503 with a reason to try again later (``retry_after``)."""


class ServerError(ApiError):
    """Any other 5xx (a bug, a full disk); ``request_id`` finds it in the log."""


_BY_STATUS = {400: BadRequest, 401: Unauthorized, 403: Forbidden, 404: NotFound, 409: Conflict,
              413: PayloadTooLarge, 422: ValidationError, 429: Overloaded, 503: Overloaded}


def error_for(status: int, body: Any, request_id: str = "",
              retry_after: Optional[float] = None) -> ApiError:
    """The exception for an error answer: its class by status, its fields
    from the ``{"error": {...}}`` body (or a generic one when the body is
    not that shape)."""
    err = body.get("error") if isinstance(body, dict) else None
    if not isinstance(err, dict):
        err = {"code": "http_%d" % status, "message": "HTTP %d without an error body" % status}
    code = str(err.get("code", "http_%d" % status))
    message = str(err.get("message", ""))
    path = str(err.get("path", ""))
    details = []
    for d in err.get("details") or []:
        if isinstance(d, dict):
            details.append(ErrorDetail(str(d.get("code", "")), str(d.get("message", "")),
                                       str(d.get("path", ""))))
    cls = _BY_STATUS.get(status) or (ServerError if status >= 500 else ApiError)
    return cls(status, code, message, path, details, request_id or str(err.get("request_id", "")),
               retry_after, body if isinstance(body, dict) else None)


class RunFailed(EfeplanError):
    """A run that was waited for ended ``failed`` or ``cancelled``.

    Attributes:
        run: the run as ``GET /v1/runs/{id}`` last answered it.
        status: its status.
    """

    def __init__(self, run: Dict[str, Any]):
        self.run = run
        self.status = run.get("status")
        reason = run.get("error") or ""
        super().__init__("run %s %s%s" % (run.get("id"), self.status,
                                          (": " + reason) if reason else ""))


class WaitTimeout(EfeplanError, TimeoutError):
    """A run was not finished within the time given to ``wait_run``; ``run``
    is its last state (it goes on running on the server)."""

    def __init__(self, run: Dict[str, Any], timeout: float):
        self.run = run
        progress = run.get("progress") or {}
        super().__init__("run %s still %s after %.1f s (%s of %s trials)" % (
            run.get("id"), run.get("status"), timeout, progress.get("completed"),
            progress.get("total")))
