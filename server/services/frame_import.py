"""Convert an uploaded frame file into an MCAP recording in a child process.

LALFrame (the GWF reader behind gwpy) dies with a segmentation fault on some malformed
GWF files; a crash there must not take the server down. :func:`convert_in_child` runs
:func:`recordings.import_archive` in a ``spawn`` child with a timeout: the child's
exception comes back as the same error, a crash or a timeout becomes an
:class:`~server.services.errors.InvalidInputError` (422) naming the file.
"""

from __future__ import annotations

import multiprocessing
import pickle
from collections.abc import Callable, Mapping
from multiprocessing.connection import Connection
from pathlib import Path

import recordings

from .errors import InvalidInputError

__all__ = ["FRAME_SUFFIXES", "IMPORT_TIMEOUT_S", "convert_in_child"]

#: Upload suffixes converted with :func:`recordings.import_archive`.
FRAME_SUFFIXES = (".gwf", ".h5", ".hdf5", ".csv", ".npz")
#: Wall-clock bound on one conversion (the child is killed after it).
IMPORT_TIMEOUT_S = 300.0


def _child(
    conn: Connection,
    source: str,
    output: str,
    suspension: str,
    rate_hz: float,
    channels: dict[str, str] | None,
) -> None:
    """Child process body: import, then send ``None`` or the exception."""
    from recordings import import_archive

    try:
        import_archive(
            [source], output, suspension=suspension, sample_rate_hz=rate_hz, channels=channels
        )
    except Exception as exc:  # every failure goes back to the parent, as it was raised
        try:
            pickle.dumps(exc)
            conn.send(exc)
        except Exception:
            conn.send(RuntimeError(f"{type(exc).__name__}: {exc}"))
    else:
        conn.send(None)
    finally:
        conn.close()


def convert_in_child(
    source: Path,
    output: Path,
    *,
    filename: str,
    suspension: str,
    rate_hz: float,
    channels: Mapping[str, str] | None,
    timeout_s: float = IMPORT_TIMEOUT_S,
    worker: Callable[..., None] | None = None,
) -> None:
    """Import ``source`` into the recording ``output`` in a spawned child process.

    ``worker`` replaces the child's body (a module-level function taking the arguments of
    ``_child``); tests use it to make a child crash.

    Raises
    ------
    recordings.RecordingError
        The importer's own error (missing channel, not a frame file, no data, ...).
    InvalidInputError
        When the child crashes (a signal, e.g. LALFrame's segfault on a malformed GWF),
        exits without an answer, runs past ``timeout_s``, or the reader refuses the file
        with an ``OSError``/``ValueError``; the message names ``filename``.
    """
    ctx = multiprocessing.get_context("spawn")
    parent, child = ctx.Pipe(duplex=False)
    args = (child, str(source), str(output), suspension, rate_hz, dict(channels or {}) or None)
    proc = ctx.Process(target=worker or _child, args=args, daemon=True)
    proc.start()
    child.close()
    timed_out = False
    try:
        answered = parent.poll(timeout_s)
        timed_out = not answered
        result = parent.recv() if answered else None
    except EOFError:  # the child died before answering
        answered, result = False, None
    finally:
        parent.close()
        proc.join(5.0 if answered else 0.1)
        if proc.is_alive():
            proc.kill()
            proc.join()
    if timed_out and proc.exitcode == -9:
        raise InvalidInputError(
            f"{filename}: the conversion took longer than {timeout_s:g} s and was stopped"
        )
    if not answered:
        code = proc.exitcode
        if code is not None and code < 0:
            raise InvalidInputError(
                f"{filename}: the frame reader crashed (signal {-code}) reading it; "
                "the file is malformed"
            )
        raise InvalidInputError(f"{filename}: the frame reader exited ({code}) without a result")
    if result is None:
        return
    # the importer names the files it was given: the server's temporary ones
    text = str(result).replace(str(source), filename).replace(str(output), "the recording")
    if isinstance(result, recordings.RecordingError):
        try:
            renamed = type(result)(text)
        except TypeError:  # a subclass with another signature: keep the sentence
            raise InvalidInputError(text) from None
        raise renamed
    if isinstance(result, OSError | ValueError | KeyError):
        raise InvalidInputError(f"{filename}: cannot be read as a frame file: {text}")
    raise result
