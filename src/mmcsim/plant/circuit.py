r"""The MMC circuit: three legs of two arms between the DC poles, phase reactors, AC grid.

Potentials are measured from the DC midpoint 0 (``docs/theory.md``, "Circuit"). Per phase k:

- upper arm, DC+ pole to AC terminal x_k: v_p - u_u - R_u i_u - L_u di_u/dt = v_x
- lower arm, AC terminal to DC- pole:      v_x - u_l - R_l i_l - L_l di_l/dt = v_m
- phase reactor and grid:                  v_x = R_s i_s + L_s di_s/dt + u_g + v_n
- i_s = i_u - i_l;  v_p = U_dc/2 - R_dc i_p - L_dc di_p/dt,  i_p = sum_k i_u;
  v_m = -U_dc/2 + R_dc i_m + L_dc di_m/dt, i_m = sum_k i_l.
- isolated neutral: sum_k di_s/dt = 0 (v_n unknown); earthed neutral: v_n = 0.

The ten unknowns y = [di_u (3), di_l (3), v_x (3), v_n] satisfy a linear system A y = b whose
matrix A depends only on the inductances (and the neutral option), so it is inverted once;
``b`` depends on the currents, the inserted arm voltages and the grid voltages. This handles
unequal arm impedances (paper Table III) without the sum/difference decoupling, which only holds
for equal arms.
"""

from __future__ import annotations

import numpy as np
from numba import njit


def network_inverse(
    L_arm6: np.ndarray, L_s: float, L_dc: float, earthed: bool
) -> np.ndarray:
    """Inverse of the constant 10x10 network matrix.

    Parameters
    ----------
    L_arm6 : ndarray, shape (6,)
        Arm inductances (upper a, b, c, lower a, b, c) in H.
    L_s : float
        Phase reactor inductance in H.
    L_dc : float
        Inductance of each DC pole in H.
    earthed : bool
        True if the AC neutral is tied to the DC midpoint.

    Returns
    -------
    ndarray, shape (10, 10)
        ``A^{-1}`` such that ``y = A^{-1} b``.
    """
    A = np.zeros((10, 10))
    for k in range(3):
        # upper arm k: L_u di_u + L_dc sum(di_u) + v_x = b
        A[k, k] += L_arm6[k]
        A[k, 0:3] += L_dc
        A[k, 6 + k] = 1.0
        # lower arm k: L_l di_l + L_dc sum(di_l) - v_x = b
        A[3 + k, 3 + k] += L_arm6[3 + k]
        A[3 + k, 3:6] += L_dc
        A[3 + k, 6 + k] = -1.0
        # AC k: L_s (di_u - di_l) - v_x + v_n = b
        A[6 + k, k] = L_s
        A[6 + k, 3 + k] = -L_s
        A[6 + k, 6 + k] = -1.0
        A[6 + k, 9] = 1.0
    if earthed:
        A[9, 9] = 1.0
    else:
        A[9, 0:3] = 1.0
        A[9, 3:6] = -1.0
    return np.linalg.inv(A)


@njit(cache=True)
def circuit_rhs(i6, u6, ug3, R6, R_s, R_dc, U_dc, b):
    """Fill the right-hand side ``b`` (length 10) of the network equations.

    Parameters
    ----------
    i6 : ndarray, shape (6,)
        Arm currents (upper a,b,c, lower a,b,c) in A.
    u6 : ndarray, shape (6,)
        Inserted arm voltages in V.
    ug3 : ndarray, shape (3,)
        Grid phase voltages in V.
    R6 : ndarray, shape (6,)
        Arm resistances in ohm.
    R_s, R_dc : float
        Phase reactor and DC pole resistances in ohm.
    U_dc : float
        DC source voltage (pole to pole) in V.
    b : ndarray, shape (10,)
        Output.
    """
    ip = i6[0] + i6[1] + i6[2]
    im = i6[3] + i6[4] + i6[5]
    for k in range(3):
        b[k] = 0.5 * U_dc - u6[k] - R6[k] * i6[k] - R_dc * ip
        b[3 + k] = 0.5 * U_dc - u6[3 + k] - R6[3 + k] * i6[3 + k] - R_dc * im
        b[6 + k] = -R_s * (i6[k] - i6[3 + k]) - ug3[k]
    b[9] = 0.0


@njit(cache=True)
def circuit_solve(Minv, b, y):
    """``y = Minv @ b`` for the 10x10 network (written out to avoid allocation)."""
    for r in range(10):
        acc = 0.0
        for c in range(10):
            acc += Minv[r, c] * b[c]
        y[r] = acc
