"""What the contract tests' live uvicorn fixture hands to a test.

Kept out of ``tests/contract/conftest.py`` so tests import it by a name no other package's
conftest shares (``from conftest import ...`` picked whichever conftest pytest loaded first).
"""

from __future__ import annotations

from dataclasses import dataclass

#: The bearer token the live server is started with.
TOKEN = "contract-token"


@dataclass
class LiveServer:
    """Where the server listens and the headers that authorise changes."""

    base: str
    ws: str
    auth: dict[str, str]
    app: object
