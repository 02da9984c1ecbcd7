"""The alarm table in SQLite (stdlib ``sqlite3``), so a session's alarms survive restarts.

Every change is written to ``alarms.sqlite`` under the data dir: a server or worker
restart keeps the alarms of a session, with acknowledge and shelve (author, reason,
expiry).
"""

from __future__ import annotations

import math
import sqlite3
import threading
from datetime import UTC, datetime
from pathlib import Path

from ...messages import AlarmInfo

__all__ = ["AlarmDB", "utc_now"]

_COLUMNS = (
    "id",
    "session",
    "model",
    "mode",
    "kind",
    "state",
    "severity",
    "since_s",
    "fired_s",
    "value",
    "reference",
    "acknowledged",
    "acknowledged_by",
    "ack_reason",
    "acknowledged_utc",
    "shelved_until_s",
    "shelved_until_utc",
    "shelved_until_replay_s",
    "shelved_by",
    "shelve_reason",
    "message",
    "pass_number",
    "since_utc",
    "episodes",
    "chattering",
    "raised_s",
)

# columns added after the first release: (name, SQL type and default), added to older files
_ADDED_COLUMNS = (
    ("pass_number", "INTEGER DEFAULT 1"),
    ("since_utc", "TEXT"),
    ("episodes", "INTEGER DEFAULT 1"),
    ("chattering", "INTEGER DEFAULT 0"),
    # the operator's word: when acknowledged, and a shelve's wall-clock end (issue 15)
    ("acknowledged_utc", "TEXT"),
    ("shelved_until_utc", "TEXT"),
    ("shelved_until_replay_s", "REAL"),
    ("raised_s", "REAL"),
)


def utc_now() -> str:
    """Return the current UTC time, ISO 8601 to the second (``2026-12-13T19:46:40Z``)."""
    return datetime.now(UTC).strftime("%Y-%m-%dT%H:%M:%SZ")


class AlarmDB:
    """The alarm table in SQLite (one connection, guarded by a lock)."""

    def __init__(self, path: Path) -> None:
        path.parent.mkdir(parents=True, exist_ok=True)
        self._lock = threading.Lock()
        self._db = sqlite3.connect(str(path), check_same_thread=False, isolation_level=None)
        self._db.execute("PRAGMA journal_mode=WAL")
        self._db.execute(
            "CREATE TABLE IF NOT EXISTS alarms (id TEXT PRIMARY KEY, session TEXT, model TEXT,"
            " mode INTEGER, kind TEXT, state TEXT, severity TEXT, since_s REAL, fired_s REAL,"
            " value REAL, reference REAL, acknowledged INTEGER, acknowledged_by TEXT,"
            " shelved_until_s REAL, shelved_by TEXT, shelve_reason TEXT, message TEXT,"
            " ack_reason TEXT, updated REAL DEFAULT (julianday('now')))"
        )
        self._db.execute("CREATE INDEX IF NOT EXISTS by_session ON alarms (session)")
        have = {r[1] for r in self._db.execute("PRAGMA table_info(alarms)")}
        for name, decl in _ADDED_COLUMNS:  # an older file keeps its history
            if name not in have:
                self._db.execute(f"ALTER TABLE alarms ADD COLUMN {name} {decl}")

    def save(self, session: str, a: AlarmInfo) -> None:
        """Insert or update one alarm."""
        d = a.model_dump()
        row = [d["id"], session] + [d[c] for c in _COLUMNS[2:]]
        row = [None if isinstance(v, float) and not math.isfinite(v) else v for v in row]
        marks = ", ".join("?" * len(_COLUMNS))
        q = f"INSERT OR REPLACE INTO alarms ({', '.join(_COLUMNS)}) VALUES ({marks})"
        with self._lock:
            self._db.execute(q, row)

    def load(self, session: str) -> list[AlarmInfo]:
        """Every alarm of a session, oldest first."""
        with self._lock:
            cur = self._db.execute(
                f"SELECT {', '.join(_COLUMNS)} FROM alarms WHERE session = ? ORDER BY rowid",
                (session,),
            )
            rows = cur.fetchall()
        out = []
        for r in rows:
            d = dict(zip(_COLUMNS, r, strict=True))
            d.pop("session")
            d["acknowledged"] = bool(d["acknowledged"])
            d["pass_number"] = int(d["pass_number"] or 1)
            d["episodes"] = int(d["episodes"] or 1)
            d["chattering"] = bool(d["chattering"])
            out.append(AlarmInfo(**d))
        return out

    def close(self) -> None:
        """Close the connection."""
        with self._lock:
            self._db.close()
