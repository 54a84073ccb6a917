"""Entry points of Method 5 with their own scratch: one point, a batch, the scaled matrix.

:func:`method5_reference` (one point) and :func:`method5_loop` (N points) are compiled and
allocate the scratch of :func:`~mmcsim.refcalc.method5.kernel.method5_core`;
:func:`solve_method5` and :func:`method5_batch` call them from Python and return the output
vector as named fields; :func:`method5_matrix` builds the scaled 3x5 matrix of the problem for
conditioning maps and checks.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numba import njit

from mmcsim.refcalc.method5.kernel import method5_core
from mmcsim.refcalc.method5.layout import (
    O5_FRO,
    O5_ITER,
    O5_LIMITED,
    O5_RES,
    O5_SIGMA_MIN,
    O5_SINGULAR,
    O5_STATUS,
    O5_U0,
    O5_UNDELIVERED,
    OUT5_SIZE,
    WORK5_SIZE,
)
from mmcsim.refcalc.method5.scaling import SCALE5_SIZE, SCALE_SI
from mmcsim.refcalc.power_identity import _build_matrix, vertical_power_phase


@njit(cache=True, error_model="numpy")
def method5_reference(
    Ug_p, Ug_n, Ud_p, Ud_n, Is_p, Is_n, Z_arm, P_ref, I_dc, I_max, U0max, scale, out
):
    """:func:`method5_core` with its own scratch (allocates; for Python and tests).

    Parameters
    ----------
    Ug_p, Ug_n, Ud_p, Ud_n, Is_p, Is_n, Z_arm : complex
        As in :func:`method5_core`.
    P_ref, I_dc, I_max : ndarray of float64, shape (3,)
        As in :func:`method5_core`.
    U0max : float
        As in :func:`method5_core`.
    scale : ndarray of float64, shape (4,)
        As in :func:`method5_core`.
    out : ndarray of float64, shape (OUT5_SIZE,)
        Output vector.
    """
    mat = np.empty((3, 3))
    work = np.empty(WORK5_SIZE)
    method5_core(Ug_p, Ug_n, Ud_p, Ud_n, Is_p, Is_n, Z_arm, P_ref, I_dc, I_max, U0max, scale,
                 out, mat, work)


@njit(cache=True, error_model="numpy")
def method5_loop(Ug_p, Ug_n, Ud_p, Ud_n, Is_p, Is_n, Z_arm, P_ref, I_dc, I_max, U0max, scale,
                 out):
    """Loop of :func:`method5_core` over N operating points (numba, one core).

    Parameters
    ----------
    Ug_p, Ug_n, Ud_p, Ud_n, Is_p, Is_n, Z_arm : ndarray of complex128, shape (N,)
        Phasors per point.
    P_ref, I_dc, I_max : ndarray of float64, shape (N, 3), C-contiguous
        Vertical power references, DC additive currents and per-phase current limits.
    U0max : ndarray of float64, shape (N,)
        U_diff^0DC bound per point.
    scale : ndarray of float64, shape (4,)
        ``[I_ref, U_ref, S_ref, eps]``, the same for every point.
    out : ndarray of float64, shape (N, OUT5_SIZE)
        Kernel outputs, row by row.
    """
    mat = np.empty((3, 3))
    work = np.empty(WORK5_SIZE)
    _method5_rows(Ug_p, Ug_n, Ud_p, Ud_n, Is_p, Is_n, Z_arm, P_ref, I_dc, I_max, U0max, scale,
                  out, mat, work)


@njit(cache=True, error_model="numpy", _nrt=False)
def _method5_rows(Ug_p, Ug_n, Ud_p, Ud_n, Is_p, Is_n, Z_arm, P_ref, I_dc, I_max, U0max, scale,
                  out, mat, work):
    """Body of :func:`method5_loop` without reference counting (row views cost nothing)."""
    for i in range(Ug_p.shape[0]):
        method5_core(Ug_p[i], Ug_n[i], Ud_p[i], Ud_n[i], Is_p[i], Is_n[i], Z_arm[i], P_ref[i],
                     I_dc[i], I_max[i], U0max[i], scale, out[i], mat, work)


def _scale_arg(scale: np.ndarray | None) -> np.ndarray:
    s = SCALE_SI if scale is None else np.ascontiguousarray(scale, dtype=float)
    if s.shape != (SCALE5_SIZE,):
        raise ValueError(f"scale must have shape ({SCALE5_SIZE},), got {s.shape}")
    return s


def _imax3(I_max: np.ndarray | float) -> np.ndarray:
    a = np.asarray(I_max, dtype=float)
    return np.ascontiguousarray(np.broadcast_to(a, (3,)) if a.ndim == 0 else a)


@dataclass(frozen=True)
class Method5Result:
    """Result of :func:`solve_method5` (one operating point).

    Attributes
    ----------
    I_sum_p, I_sum_n : complex
        AC additive current references (RMS phasors, frame of the inputs).
    U0dc : float
        :math:`U_{diff}^{0DC}` reference.
    limited : bool
        True if a limit (a phase current or the U_diff^0DC bound) is active.
    sigma_min : float
        Smallest singular value of the scaled 3x5 matrix (dimensionless).
    undelivered : float
        ``||P_ref - P(x)||_2`` (unit of ``P_ref``).
    singular : bool
        True if ``sigma_min <= sqrt(eps)`` (a direction is damped rather than delivered).
    residual : ndarray, shape (3,)
        Undelivered power per phase.
    fro : float
        Frobenius norm of the scaled matrix.
    iterations : int
        Newton iterations (0 on the fast path).
    status : int
        ``STATUS_FAST`` (0), ``STATUS_CONSTRAINED`` (1), ``STATUS_CAP`` (2), ``STATUS_TRIVIAL``
        (3).
    """

    I_sum_p: complex
    I_sum_n: complex
    U0dc: float
    limited: bool
    sigma_min: float
    undelivered: float
    singular: bool
    residual: np.ndarray
    fro: float
    iterations: int
    status: int


def solve_method5(
    Ud_p: complex,
    Ud_n: complex,
    Is_p: complex,
    Is_n: complex,
    Z_arm: complex,
    P_ref: np.ndarray,
    I_dc: np.ndarray,
    I_max: np.ndarray | float,
    U0max: float,
    scale: np.ndarray | None = None,
    Ug_p: complex = 0j,
    Ug_n: complex = 0j,
) -> Method5Result:
    """Python-friendly wrapper of :func:`method5_core` for one operating point.

    Parameters
    ----------
    Ud_p, Ud_n, Is_p, Is_n, Z_arm : complex
        Differential voltage and grid current sequence phasors, arm impedance.
    P_ref, I_dc : array_like of float, shape (3,)
        Vertical power references and DC additive currents.
    I_max : float or array_like of float, shape (3,)
        Per-phase limits of the RMS AC additive current (a float applies to every phase).
    U0max : float
        Bound of :math:`|U_{diff}^{0DC}|`.
    scale : array_like, shape (4,), optional
        ``[I_ref, U_ref, S_ref, eps]`` (default :data:`SCALE_SI`, for SI inputs).
    Ug_p, Ug_n : complex
        Grid voltage (unused by the model; kept for the common interface).

    Returns
    -------
    Method5Result
        References and diagnostics.
    """
    out = np.empty(OUT5_SIZE)
    method5_reference(
        complex(Ug_p), complex(Ug_n), complex(Ud_p), complex(Ud_n), complex(Is_p),
        complex(Is_n), complex(Z_arm), np.ascontiguousarray(P_ref, dtype=float),
        np.ascontiguousarray(I_dc, dtype=float), _imax3(I_max), float(U0max),
        _scale_arg(scale), out,
    )
    return Method5Result(
        complex(out[0], out[1]), complex(out[2], out[3]), float(out[O5_U0]),
        bool(out[O5_LIMITED] > 0.5), float(out[O5_SIGMA_MIN]), float(out[O5_UNDELIVERED]),
        bool(out[O5_SINGULAR] > 0.5), out[O5_RES:O5_RES + 3].copy(), float(out[O5_FRO]),
        int(out[O5_ITER]), int(out[O5_STATUS]),
    )


@dataclass(frozen=True)
class Method5Batch:
    """Result of :func:`method5_batch` (arrays of shape (N,) unless stated).

    Attributes
    ----------
    I_sum_p, I_sum_n : ndarray of complex
        AC additive current references.
    U0dc : ndarray of float
        :math:`U_{diff}^{0DC}` references.
    limited, singular : ndarray of bool
        Flags, as in :class:`Method5Result`.
    sigma_min, undelivered : ndarray of float
        Diagnostics, as in :class:`Method5Result`.
    status : ndarray of int
        Solver status per point.
    raw : ndarray of float, shape (N, OUT5_SIZE)
        The kernel's output rows.
    """

    I_sum_p: np.ndarray
    I_sum_n: np.ndarray
    U0dc: np.ndarray
    limited: np.ndarray
    sigma_min: np.ndarray
    undelivered: np.ndarray
    singular: np.ndarray
    status: np.ndarray
    raw: np.ndarray


def method5_batch(
    Ud_p: np.ndarray | complex,
    Ud_n: np.ndarray | complex,
    Is_p: np.ndarray | complex,
    Is_n: np.ndarray | complex,
    Z_arm: np.ndarray | complex,
    P_ref: np.ndarray,
    I_dc: np.ndarray,
    I_max: np.ndarray | float,
    U0max: np.ndarray | float,
    scale: np.ndarray | None = None,
    Ug_p: np.ndarray | complex = 0j,
    Ug_n: np.ndarray | complex = 0j,
) -> Method5Batch:
    """Vectorised :func:`method5_core` over many operating points (one core).

    Phasors broadcast to shape (N,); ``P_ref``, ``I_dc`` and ``I_max`` to (N, 3) (a scalar or
    shape-(N,) ``I_max`` applies to all three phases); ``U0max`` to (N,).

    Parameters
    ----------
    Ud_p, Ud_n, Is_p, Is_n, Z_arm : complex or array_like
        Phasors per point.
    P_ref, I_dc : array_like, shape (3,) or (N, 3)
        Vertical power references and DC additive currents.
    I_max : float or array_like, shape (N,), (3,) or (N, 3)
        Per-phase AC additive current limits.
    U0max : float or array_like, shape (N,)
        U_diff^0DC bounds.
    scale : array_like, shape (4,), optional
        ``[I_ref, U_ref, S_ref, eps]`` (default :data:`SCALE_SI`).
    Ug_p, Ug_n : complex or array_like
        Grid voltage (unused by the model).

    Returns
    -------
    Method5Batch
        References and diagnostics per point.
    """
    cplx = [np.asarray(a, dtype=np.complex128) for a in (Ug_p, Ug_n, Ud_p, Ud_n, Is_p, Is_n,
                                                         Z_arm)]
    P_ref = np.asarray(P_ref, dtype=float)
    I_dc = np.asarray(I_dc, dtype=float)
    Im = np.asarray(I_max, dtype=float)
    U0 = np.asarray(U0max, dtype=float)
    if P_ref.shape[-1:] != (3,) or I_dc.shape[-1:] != (3,):
        raise ValueError("P_ref and I_dc must have a last axis of length 3")
    if Im.ndim == 0 or (Im.ndim == 1 and Im.shape != (3,)):
        Im = Im[..., None]
    shape = np.broadcast_shapes(*(a.shape for a in cplx), P_ref.shape[:-1], I_dc.shape[:-1],
                                Im.shape[:-1], U0.shape, (1,))
    if len(shape) != 1:
        raise ValueError(f"operating points must broadcast to a 1-D shape, got {shape}")
    N = shape[0]
    cplx = [np.ascontiguousarray(np.broadcast_to(a, shape)) for a in cplx]
    P_ref = np.ascontiguousarray(np.broadcast_to(P_ref, (N, 3)))
    I_dc = np.ascontiguousarray(np.broadcast_to(I_dc, (N, 3)))
    Im = np.ascontiguousarray(np.broadcast_to(Im, (N, 3)))
    U0 = np.ascontiguousarray(np.broadcast_to(U0, shape))
    out = np.empty((N, OUT5_SIZE))
    method5_loop(*cplx, P_ref, I_dc, Im, U0, _scale_arg(scale), out)
    return Method5Batch(
        out[:, 0] + 1j * out[:, 1], out[:, 2] + 1j * out[:, 3], out[:, O5_U0].copy(),
        out[:, O5_LIMITED] > 0.5, out[:, O5_SIGMA_MIN].copy(), out[:, O5_UNDELIVERED].copy(),
        out[:, O5_SINGULAR] > 0.5, out[:, O5_STATUS].astype(int), out,
    )


def method5_matrix(
    Ud_p: complex,
    Ud_n: complex,
    Is_p: complex,
    Is_n: complex,
    Z_arm: complex,
    I_dc: np.ndarray,
    scale: np.ndarray | None = None,
) -> np.ndarray:
    r"""The scaled 3x5 matrix of Method 5 (for conditioning maps and checks).

    Built from the identity: the Method-4 model of ``power_identity._build_matrix`` for the current
    columns, ``vertical_power_phase`` for the :math:`U_{diff}^{0DC}` column, then scaled.

    Parameters
    ----------
    Ud_p, Ud_n, Is_p, Is_n, Z_arm : complex
        Differential voltage and grid current sequence phasors, arm impedance.
    I_dc : array_like of float, shape (3,)
        DC additive currents.
    scale : array_like, shape (4,), optional
        ``[I_ref, U_ref, S_ref, eps]`` (default :data:`SCALE_SI`).

    Returns
    -------
    ndarray, shape (3, 5)
        ``A`` with :math:`(P^a, P^b, P^c)/S_{ref} = A\,x` for the scaled unknowns
        :math:`x = [\mathrm{Re} I^+, \mathrm{Im} I^+, \mathrm{Re} I^-, \mathrm{Im} I^-]/I_{ref}`
        and :math:`x_5 = U_{diff}^{0DC}/U_{ref}` (the sequence order, ``+`` before ``-``).
    """
    s = _scale_arg(scale)
    M = np.empty((3, 4))
    _build_matrix(4, 0j, 0j, complex(Ud_p), complex(Ud_n), complex(Is_p), complex(Is_n),
                  complex(Z_arm), M, np.empty(3))
    idc = np.ascontiguousarray(I_dc, dtype=float)
    col = np.array([vertical_power_phase(0j, 0j, 0j, 0j, 1.0, float(idc[k])) for k in range(3)])
    A = np.empty((3, 5))
    A[:, 0:2] = M[:, 2:4] * s[0]
    A[:, 2:4] = M[:, 0:2] * s[0]
    A[:, 4] = col * s[1]
    return A / s[2]
