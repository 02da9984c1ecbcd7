"""Real modal canonical form and the mode table.

The real modal form (Kailath 1980, Linear Systems, sec. 2.2 and p. 606; Skogestad &
Postlethwaite 2005, p. 126) puts ``A`` in block-diagonal form with a 1x1 block per real
pole and a block ``[[s, w], [-w, s]]`` per complex pair ``z = s +/- i w`` of the discrete
pole. A mode's frequency and damping come from the continuous pole ``s_c = ln(z) / dt``:
``f = |s_c| / 2 pi`` and ``zeta = -Re(s_c) / |s_c|``.
"""

from __future__ import annotations

from typing import Literal

import numpy as np
import scipy.linalg as la

from . import _validation as check
from .errors import NumericalError
from .types import FloatArray, ModalModel, Mode, StateSpaceModel

__all__ = ["MAX_RESONANCE_DAMPING", "continuous_pole", "modal_form", "modal_h2_norms", "mode_table"]

Scaling = Literal["balanced", "unit_output", "none"]

#: Above this condition number of the eigenvector basis the poles are treated as defective
#: (a Jordan block): no well-conditioned real modal form exists.
MAX_CONDITION = 1e12


def continuous_pole(z: complex, dt_s: float) -> tuple[float, float, complex]:
    """Frequency (Hz), damping ratio and continuous pole of one discrete pole.

    Parameters
    ----------
    z : complex
        Discrete pole.
    dt_s : float
        Sample period in seconds.

    Returns
    -------
    frequency_hz, damping_ratio, s : float, float, complex
        ``s = ln(z) / dt_s`` (principal branch), ``f = |s| / 2 pi``,
        ``zeta = -Re(s) / |s|`` (0 for ``s = 0``).
    """
    zc = complex(z)
    mag = max(abs(zc), 1e-300)
    s = complex(np.log(mag), np.angle(zc)) / dt_s
    w = abs(s)
    return w / (2.0 * np.pi), (-s.real / w if w > 0 else 0.0), s


def _block_scales(
    Bx: np.ndarray, shapes: list[np.ndarray], pair: list[bool], scaling: Scaling
) -> list[complex]:
    """Complex factor per mode: its modulus scales, its phase rotates the block's states.

    ``Bx`` holds the modes' rows of ``T^-1 [B K]`` and ``shapes`` their output shapes, both
    in the unit-norm complex eigenvector basis. For a pair the two real rows of ``[B K]``
    are ``2 Re r`` and ``-2 Im r`` (``x = 2 Re(v c)``), hence the factor 2.
    """
    out: list[complex] = []
    for row, shape, is_pair in zip(Bx, shapes, pair, strict=True):
        bnorm = float(np.linalg.norm(row)) * (2.0 if is_pair else 1.0)
        cnorm = float(np.linalg.norm(shape))
        if scaling == "balanced":
            mag = float(np.sqrt(bnorm / cnorm)) if bnorm > 0 and cnorm > 0 else 1.0
        elif scaling == "unit_output":
            mag = 1.0 / cnorm if cnorm > 0 else 1.0
        else:
            mag = 1.0
        k = int(np.argmax(np.abs(shape)))
        phase = shape[k] / abs(shape[k]) if abs(shape[k]) > 0 else 1.0
        out.append(complex(mag * np.conj(phase)))
    return out


def modal_form(model: StateSpaceModel, *, scaling: Scaling = "balanced") -> ModalModel:
    """Transform a model to real modal canonical form, sorted by frequency.

    Parameters
    ----------
    model : StateSpaceModel
        Any discrete model whose ``A`` is diagonalisable (distinct or well-separated
        repeated poles).
    scaling : {"balanced", "unit_output", "none"}
        How each mode's states are scaled, which the modal form leaves free (a block
        ``[[s, w], [-w, s]]`` commutes with any scaled rotation of its two states):

        - ``"balanced"`` (default): each mode is scaled so that the norm of its (one or
          two) rows of ``[B K]`` equals the norm of its columns of ``C``, as in
          balanced truncation (Moore 1981): the state amplitudes of different modes
          become comparable whatever their units, which is what the paper needs to read
          the estimated modal states side by side (its Fig. 6);
        - ``"unit_output"``: each mode's output shape has unit norm, so a modal state is
          read directly in output units;
        - ``"none"``: unit-norm complex eigenvectors, ``T = [Re v, Im v, ...]``.

        In every case each mode is also rotated so that its largest output-shape entry
        is real and positive, which makes the form unique for distinct poles.

    Returns
    -------
    ModalModel
        ``model``: the model in the new coordinates (``A`` exactly block diagonal, built
        from the eigenvalues; ``B``, ``C``, ``K`` transformed, ``D`` and the noise
        covariance unchanged); ``T`` with ``x_original = T x_modal``; ``modes`` the
        mode table.

    Raises
    ------
    DimensionError
        On an unknown ``scaling``.
    NumericalError
        When the eigen-decomposition fails or the eigenvector basis is too ill
        conditioned (condition number above ``1e12``: defective, Jordan-type poles).

    Notes
    -----
    For a complex eigenpair ``A v = (s + i w) v``, ``A [Re v, Im v] = [Re v, Im v]
    [[s, w], [-w, s]]`` (Kailath 1980, p. 606), so the columns ``Re v, Im v`` of ``T``
    give exactly the required block. Eigenvectors come from LAPACK ``dgeev``, which
    returns exactly real eigenvalues as real and complex ones in conjugate pairs.
    """
    check.choice("scaling", scaling, ("balanced", "unit_output", "none"))
    n = model.n_states
    if n == 0:
        return ModalModel(model=model, T=np.zeros((0, 0)), modes=())
    try:
        lam, V = la.eig(model.A)
    except (la.LinAlgError, ValueError) as exc:
        raise NumericalError(f"eigen-decomposition of A failed: {exc}") from None
    upper = [i for i in range(n) if lam[i].imag > 0]
    real = [i for i in range(n) if lam[i].imag == 0]
    if 2 * len(upper) + len(real) != n:
        raise NumericalError("eigenvalues of A do not come in conjugate pairs")
    dt = model.dt_s
    # (frequency, damping, eigen-index) sorted by frequency, then damping
    order = sorted(
        (continuous_pole(lam[i], dt)[0], continuous_pole(lam[i], dt)[1], i) for i in upper + real
    )
    vecs = [V[:, i] / np.linalg.norm(V[:, i]) for _, _, i in order]
    Bx_parts = np.hstack([model.B] + ([model.K] if model.K is not None else []))
    # rows of T^-1 [B K] in the complex eigenvector basis (one row per listed eigenvalue)
    Vfull = np.column_stack(
        [v for v, (_, _, i) in zip(vecs, order, strict=True)]
        + [v.conj() for v, (_, _, i) in zip(vecs, order, strict=True) if lam[i].imag > 0]
    )
    cond = float(np.linalg.cond(Vfull))
    if not np.isfinite(cond) or cond > MAX_CONDITION:
        raise NumericalError(
            f"A has (nearly) defective poles: eigenvector basis condition number {cond:.3g} "
            f"> {MAX_CONDITION:.0e}; no well-conditioned modal form exists"
        )
    Bx = np.linalg.solve(Vfull, Bx_parts.astype(np.complex128))[: len(vecs)]
    shapes = [model.C @ v for v in vecs]
    factors = _block_scales(Bx, shapes, [bool(lam[i].imag > 0) for _, _, i in order], scaling)
    cols: list[np.ndarray] = []
    blocks: list[np.ndarray] = []
    mode_states: list[tuple[int, ...]] = []
    for (_, _, i), v, fac in zip(order, vecs, factors, strict=True):
        vv = v * fac
        z = lam[i]
        k = len(cols)
        if z.imag > 0:
            cols += [vv.real, vv.imag]
            blocks.append(np.array([[z.real, z.imag], [-z.imag, z.real]]))
            mode_states.append((k, k + 1))
        else:
            vr = vv.real
            cols.append(vr)
            blocks.append(np.array([[z.real]]))
            mode_states.append((k,))
    T = np.column_stack(cols)
    moved = model.similarity(T)
    modal = StateSpaceModel(
        A=la.block_diag(*blocks),
        B=moved.B,
        C=moved.C,
        D=moved.D,
        dt_s=dt,
        K=moved.K,
        noise_covariance=moved.noise_covariance,
        input_names=model.input_names,
        output_names=model.output_names,
        name=model.name,
        metadata={**model.metadata, "modal_scaling": scaling},
    )
    modes = []
    for idx, ((freq, zeta, i), states) in enumerate(zip(order, mode_states, strict=True)):
        Cm = modal.C[:, list(states)]
        shape = Cm[:, 0] + 1j * Cm[:, 1] if len(states) == 2 else Cm[:, 0].astype(np.complex128)
        shape.setflags(write=False)
        modes.append(
            Mode(
                index=idx,
                frequency_hz=float(freq),
                damping_ratio=float(zeta),
                pole=complex(lam[i]),
                states=states,
                shape=shape,
            )
        )
    T.setflags(write=False)
    return ModalModel(model=modal, T=T, modes=tuple(modes))


def mode_table(model: StateSpaceModel) -> tuple[Mode, ...]:
    """Mode table of a model: one entry per real pole or complex pair, by frequency.

    Parameters
    ----------
    model : StateSpaceModel
        Any diagonalisable discrete model.

    Returns
    -------
    tuple of Mode
        ``frequency_hz`` and ``damping_ratio`` from ``s = ln(z) / dt``; ``shape`` the
        mode's shape at the outputs (``C`` times its complex eigenvector in the
        balanced modal form, see :func:`modal_form`).

    Raises
    ------
    NumericalError
        As :func:`modal_form`.
    """
    return modal_form(model).modes


#: Above this damping ratio a pole pair is not a resonance one can track: identified
#: models carry a few pairs at 0.4 to 1 (noise dynamics, not modes of the suspension).
MAX_RESONANCE_DAMPING = 0.3


def modal_h2_norms(modal: ModalModel) -> FloatArray:
    """H2 norm of each mode's share of the input-output response.

    Parameters
    ----------
    modal : ModalModel
        A model in real modal form (:func:`modal_form`).

    Returns
    -------
    (n_modes,) array
        ``||C_i (zI - A_i)^-1 B_i||_2`` for each mode ``i`` of ``modal.modes`` (its one or
        two states), from the discrete Lyapunov equation ``P = A_i P A_i^T + B_i B_i^T``
        as ``sqrt(trace(C_i P C_i^T))`` (Zhou, Doyle & Glover 1996, *Robust and Optimal
        Control*, sec. 4.4, p. 53; ``D`` belongs to no mode and is left out). Output units
        per unit input, per root sample. NaN for a mode on or outside the unit circle.
    """
    m = modal.model
    out = np.full(len(modal.modes), np.nan)
    for i, mode in enumerate(modal.modes):
        st = list(mode.states)
        Ai, Bi, Ci = m.A[np.ix_(st, st)], m.B[st], m.C[:, st]
        if not np.all(np.abs(la.eigvals(Ai)) < 1.0):
            continue
        P = la.solve_discrete_lyapunov(Ai, Bi @ Bi.T)
        out[i] = np.sqrt(max(0.0, float(np.trace(Ci @ P @ Ci.T))))
    return out
