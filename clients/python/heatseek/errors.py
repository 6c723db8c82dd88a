"""Typed errors carrying the server's error code.

Every error the server answers is ``{"error": {"code", "message"}}`` with its
HTTP status; the client raises the subclass of :class:`HeatseekError` that
matches the status, with ``code`` (stable, machine-readable: ``no_vocabulary``,
``truncated_file``, ``store_unavailable``…), ``message`` and, for 429 and 503,
``retry_after`` in seconds.
"""

from __future__ import annotations

import json
from typing import Optional


class HeatseekError(Exception):
    """An error answer of the server (status 0: the server was not reached)."""

    def __init__(self, status: int, code: str, message: str, retry_after: Optional[float] = None):
        super().__init__(f"{status} {code}: {message}")
        self.status = status
        self.code = code
        self.message = message
        self.retry_after = retry_after


class BadRequest(HeatseekError):
    """400: a parameter or body the server cannot take."""


class Unauthorized(HeatseekError):
    """401 or 403: a key is missing, or does not allow the call."""


class NotFound(HeatseekError):
    """404: no such shape, task or route."""


class Conflict(HeatseekError):
    """409: not possible now (no vocabulary yet, a retrain refused)."""


class TooLarge(HeatseekError):
    """413: a body or model over the server's limits."""


class UnsupportedFormat(HeatseekError):
    """415: a model format the server does not read."""


class InvalidModel(HeatseekError):
    """422: the model was read but cannot be used (broken, too small…)."""


class Busy(HeatseekError):
    """429: the ingest queue is full; retry after ``retry_after`` s."""


class Unavailable(HeatseekError):
    """503: the compute pool, the memory budget or the store is busy or
    away; retry after ``retry_after`` s."""


class ServerError(HeatseekError):
    """500 and other statuses."""


_BY_STATUS = {
    400: BadRequest,
    401: Unauthorized,
    403: Unauthorized,
    404: NotFound,
    405: BadRequest,
    409: Conflict,
    413: TooLarge,
    415: UnsupportedFormat,
    422: InvalidModel,
    429: Busy,
    503: Unavailable,
}


def error_for(status: int, body: bytes, retry_after: Optional[str]) -> HeatseekError:
    """The typed error of an answer's status, body and ``Retry-After``."""
    code, message = "http_error", body.decode("utf-8", "replace")[:500]
    try:
        e = json.loads(body)["error"]
        code, message = e["code"], e["message"]
    except (ValueError, KeyError, TypeError):
        pass
    after = None
    if retry_after is not None:
        try:
            after = float(retry_after)
        except ValueError:
            after = None
    return _BY_STATUS.get(status, ServerError)(status, code, message, after)
