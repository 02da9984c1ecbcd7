"""The server's own error tree.

Each error carries the HTTP status it maps to; :mod:`server.handlers` is the one place
that turns them (and the observer's and recordings' errors) into responses. Services raise
these; routes never build ``HTTPException`` themselves.
"""

from __future__ import annotations

__all__ = [
    "BadRequestError",
    "ConflictError",
    "InvalidInputError",
    "LimitError",
    "NotFoundError",
    "PayloadTooLargeError",
    "ServiceError",
    "UnauthorizedError",
    "UnsupportedMediaError",
]


class ServiceError(Exception):
    """Base of the server's errors; ``status`` is the HTTP status code it maps to."""

    status: int = 400


class BadRequestError(ServiceError, ValueError):
    """The request cannot be parsed (malformed JSON, missing multipart field)."""

    status = 400


class UnauthorizedError(ServiceError, PermissionError):
    """A state-changing request without the right bearer token."""

    status = 401


class NotFoundError(ServiceError, KeyError):
    """An unknown id (model, recording, identification, session, alarm)."""

    status = 404

    def __str__(self) -> str:
        # KeyError quotes its argument; a user wants the sentence.
        return str(self.args[0]) if self.args else "not found"


class ConflictError(ServiceError):
    """The request clashes with the current state (e.g. seeking a live session)."""

    status = 409


class LimitError(ConflictError):
    """A configured bound is reached (sessions, clients per session, model order)."""


class PayloadTooLargeError(ServiceError):
    """An upload above ``max_upload_bytes``."""

    status = 413


class UnsupportedMediaError(ServiceError):
    """A file type or content type the endpoint does not take."""

    status = 415


class InvalidInputError(ServiceError, ValueError):
    """Well-formed input that fails validation (unstable model, wrong keys)."""

    status = 422
