"""Former home of :func:`one_blas_thread`, which now lives in :mod:`observer._threads`.

Only ``observer/subspace.py`` still imports it from here: it is being split on another
branch, which owns that import. Delete this module when that import names ``._threads``.
"""

from __future__ import annotations

from ._threads import one_blas_thread

__all__ = ["one_blas_thread"]
