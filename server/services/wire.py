"""The one rounding of complex matrices for the wire (REST answers and websocket frames).

Transfer functions go out as real and imaginary parts rounded to ``DIGITS`` significant
digits: far finer than any measured response (coherence-limited to a few percent) and the
plots, and it keeps JSON frames short. REST and the websocket used to round differently
(7 and 5 digits), so the same response read back differed by channel.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from numpy.typing import NDArray

__all__ = ["DIGITS", "complex_parts"]

#: Significant digits of every real and imaginary part sent to a client.
DIGITS = 6


def _significant(part: NDArray[np.float64], digits: int) -> list[Any]:
    mag = np.where(part == 0, 1.0, np.abs(part))
    scale = 10.0 ** (digits - 1 - np.floor(np.log10(mag)))
    out: list[Any] = (np.round(part * scale) / scale).tolist()
    return out


def complex_parts(H: NDArray[np.complex128], digits: int = DIGITS) -> tuple[list[Any], list[Any]]:
    """Real and imaginary parts of ``H`` as nested lists, each to ``digits`` significant digits.

    Parameters
    ----------
    H : (...) complex array
        A frequency response of any shape, e.g. ``(n_outputs, n_inputs, n_freq)``.
    digits : int
        Significant digits kept (``DIGITS`` on the wire).

    Returns
    -------
    re, im : nested lists of the shape of ``H``
    """
    return _significant(H.real, digits), _significant(H.imag, digits)
