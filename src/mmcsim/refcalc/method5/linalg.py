"""Small dense solvers of Method 5 on the kernel's scratch vector (allocation-free numba).

One 5x5 Cholesky factorisation and its substitutions (the dual Newton step and the interior
point's reduced system) and a Gauss elimination with partial pivoting (the polish's KKT
equations). Matrices are row major at an offset of the 1-D scratch ``wk``.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit


@njit(cache=True, error_model="numpy", inline="always", _nrt=False)
def _chol5_factor(wk, o, floor, repl):
    """Lower Cholesky factor of the symmetric 5x5 matrix at wk[o:o+25], in place.

    Only the lower triangle is read and written. A pivot that is not above ``floor`` (also a
    NaN one) is replaced by ``repl``, so the factor is always regular.
    """
    for j in range(5):
        s = wk[o + 6 * j]
        for k in range(j):
            s -= wk[o + 5 * j + k] * wk[o + 5 * j + k]
        if not s > floor:
            s = repl
        ljj = math.sqrt(s)
        wk[o + 6 * j] = ljj
        for i in range(j + 1, 5):
            s = wk[o + 5 * i + j]
            for k in range(j):
                s -= wk[o + 5 * i + k] * wk[o + 5 * j + k]
            wk[o + 5 * i + j] = s / ljj


@njit(cache=True, error_model="numpy", inline="always", _nrt=False)
def _chol5_solve(wk, o, xo):
    """Solve L L^T x = r in place (L from :func:`_chol5_factor` at wk[o:], r at wk[xo:xo+5])."""
    for i in range(5):
        s = wk[xo + i]
        for k in range(i):
            s -= wk[o + 5 * i + k] * wk[xo + k]
        wk[xo + i] = s / wk[o + 6 * i]
    for i in range(4, -1, -1):
        s = wk[xo + i]
        for k in range(i + 1, 5):
            s -= wk[o + 5 * k + i] * wk[xo + k]
        wk[xo + i] = s / wk[o + 6 * i]


@njit(cache=True, error_model="numpy", _nrt=False)
def _gauss_solve(wk, o, n):
    """Solve the n x n system of the row-major tableau wk[o:] (n + 1 columns, last the rhs).

    Partial pivoting; the solution overwrites the rhs column. Returns False if singular.
    """
    w = n + 1
    for j in range(n):
        p = j
        best = abs(wk[o + j * w + j])
        for r in range(j + 1, n):
            v = abs(wk[o + r * w + j])
            if v > best:
                best = v
                p = r
        if not best > 0.0 or not best < np.inf:
            return False
        if p != j:
            for c in range(w):
                t = wk[o + j * w + c]
                wk[o + j * w + c] = wk[o + p * w + c]
                wk[o + p * w + c] = t
        piv = wk[o + j * w + j]
        for r in range(j + 1, n):
            f = wk[o + r * w + j] / piv
            if f != 0.0:
                for c in range(j, w):
                    wk[o + r * w + c] -= f * wk[o + j * w + c]
    for j in range(n - 1, -1, -1):
        acc = wk[o + j * w + n]
        for c in range(j + 1, n):
            acc -= wk[o + j * w + c] * wk[o + c * w + n]
        wk[o + j * w + n] = acc / wk[o + j * w + j]
    return True
