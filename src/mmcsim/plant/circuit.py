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

Compiled with ``_nrt=False`` like every plant kernel (no reference counting of arrays, see
:mod:`mmcsim.plant.arms`).
"""

from __future__ import annotations

import numpy as np
from numba import njit

from mmcsim.records import Record, Var

#: Constants of the network (one record per run, built by :func:`network_record`).
NETWORK = Record("network", [
    Var("Minv", "", "inverse of the constant 10x10 network matrix (network_inverse)", (10, 10),
        dims=("row", "col")),
    Var("R_arm", "ohm", "arm resistances (on-state resistance of the inserted submodules "
        "included)", (6,)),
    Var("R_s", "ohm", "phase reactor resistance"),
    Var("R_dc", "ohm", "resistance of each DC pole"),
    Var("U_dc", "V", "DC source voltage, pole to pole"),
], doc="constants of the arm, reactor and DC network")

#: Network state and integrator scratch (fields of the plant state record).
NETWORK_STATE = (
    Var("i_arm", "A", "arm currents (upper a, b, c, lower a, b, c)", (6,)),
    Var("q", "C", "charge int i dt of each arm over the last step", (6,)),
    # integrator scratch (no state is kept in these between steps)
    Var("z_i", "A", "scratch: RK4 stage currents", (6,)),
    Var("z_u", "V", "scratch: RK4 stage arm voltages", (6,)),
    Var("k_i", "A/s", "scratch: RK4 stage derivatives of the currents", (4, 6),
        dims=("stage", "arm")),
    Var("k_u", "V/s", "scratch: RK4 stage derivatives of the arm voltages", (4, 6),
        dims=("stage", "arm")),
)


def network_record(R_arm6: np.ndarray, L_arm6: np.ndarray, L_s: float, R_s: float,
                   L_dc: float, R_dc: float, U_dc: float, earthed: bool) -> np.ndarray:
    """The :data:`NETWORK` record of a converter.

    Parameters
    ----------
    R_arm6, L_arm6 : ndarray, shape (6,)
        Arm resistances (ohm) and inductances (H), upper a, b, c, lower a, b, c.
    L_s, R_s : float
        Phase reactor inductance (H) and resistance (ohm).
    L_dc, R_dc : float
        Inductance (H) and resistance (ohm) of each DC pole.
    U_dc : float
        DC source voltage in V.
    earthed : bool
        True if the AC neutral is tied to the DC midpoint.

    Returns
    -------
    ndarray
        A one-element structured array of dtype ``NETWORK.dtype``.
    """
    net = NETWORK.zeros()
    r = net[0]
    r["Minv"][...] = network_inverse(L_arm6, L_s, L_dc, earthed)
    r["R_arm"][...] = R_arm6
    r["R_s"] = R_s
    r["R_dc"] = R_dc
    r["U_dc"] = U_dc
    return net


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


@njit(cache=True, inline="always", _nrt=False)
def circuit_rhs(i6, u6, ug3, R6, R_s, R_dc, U_dc):
    """Right-hand side ``b`` of the network equations (its first nine rows).

    ``b[9]`` is always 0 (the neutral equation, sum of di_s = 0 or v_n = 0, has no right-hand
    side), so it is left out; the nine values are returned as a tuple so that the compiled
    caller keeps them in registers (inlined).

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

    Returns
    -------
    tuple of 9 float
        ``b[0:9]``: upper arms a, b, c, lower arms a, b, c, AC phases a, b, c.
    """
    ip = i6[0] + i6[1] + i6[2]
    im = i6[3] + i6[4] + i6[5]
    hu = 0.5 * U_dc
    return (hu - u6[0] - R6[0] * i6[0] - R_dc * ip,
            hu - u6[1] - R6[1] * i6[1] - R_dc * ip,
            hu - u6[2] - R6[2] * i6[2] - R_dc * ip,
            hu - u6[3] - R6[3] * i6[3] - R_dc * im,
            hu - u6[4] - R6[4] * i6[4] - R_dc * im,
            hu - u6[5] - R6[5] * i6[5] - R_dc * im,
            -R_s * (i6[0] - i6[3]) - ug3[0],
            -R_s * (i6[1] - i6[4]) - ug3[1],
            -R_s * (i6[2] - i6[5]) - ug3[2])


@njit(cache=True, inline="always", _nrt=False)
def circuit_row(Minv, b, r):
    """Row ``r`` of ``y = Minv @ b``.

    ``b`` comes from :func:`circuit_rhs`; its zero tenth row is left out, which gives the same
    sum to the last bit.

    Parameters
    ----------
    Minv : ndarray, shape (10, 10)
        Inverse of the network matrix (:func:`network_inverse`).
    b : tuple of 9 float
        Right-hand side (:func:`circuit_rhs`).
    r : int
        Row: 0-5 the arm current derivatives, 6-8 v_x, 9 the neutral potential.

    Returns
    -------
    float
        ``(Minv @ b)[r]``, summed over the columns in order.
    """
    return ((((((((0.0 + Minv[r, 0] * b[0]) + Minv[r, 1] * b[1]) + Minv[r, 2] * b[2])
                 + Minv[r, 3] * b[3]) + Minv[r, 4] * b[4]) + Minv[r, 5] * b[5])
              + Minv[r, 6] * b[6]) + Minv[r, 7] * b[7]) + Minv[r, 8] * b[8]


@njit(cache=True, inline="always", _nrt=False)
def _derivs(net, st, i6, u6, ug3, di, du):
    """Derivatives of one RK4 stage: di = rows 0-5 of the network solution, du = S i.

    The integrator needs only these six rows of ``y = Minv @ b`` (v_x and v_n, rows 6-9, are
    not; :func:`neutral_potential` evaluates row 9 when a row is recorded). Inlined, with the
    right-hand side in registers: the stage costs about a quarter less than with ``b`` in
    memory and a call per stage (callgrind, ``docs/benchmarks.md``), the same bits.
    """
    b = circuit_rhs(i6, u6, ug3, net.R_arm, net.R_s, net.R_dc, net.U_dc)
    M = net.Minv
    S = st.S
    for j in range(6):
        di[j] = circuit_row(M, b, j)
        du[j] = S[j] * i6[j]


@njit(cache=True, inline="always", _nrt=False)
def network_step(net, st, ug0, ug1, ug2, dt):
    """Advance the arm currents by one step ``dt`` with the insertion held (classical RK4).

    The arm voltages obey du/dt = S i within the step (S = the arm elastance ``st.S``), so the
    state (i, u) is integrated together and the charge q = int i dt of the step is returned in
    ``st.q`` (the RK4 weights on di give the same quadrature as on du/S).

    Parameters
    ----------
    net : record
        :data:`NETWORK` constants.
    st : record
        Plant state: reads ``i_arm``, ``u_arm``, ``S``; writes ``i_arm`` and ``q``.
    ug0, ug1, ug2 : ndarray, shape (3,)
        Grid phase voltages at t, t + dt/2 and t + dt in V.
    dt : float
        Step in s.
    """
    i6 = st.i_arm
    u6 = st.u_arm
    k = st.k_i
    ku = st.k_u
    _derivs(net, st, i6, u6, ug0, k[0], ku[0])
    for j in range(6):
        st.z_i[j] = i6[j] + 0.5 * dt * k[0, j]
        st.z_u[j] = u6[j] + 0.5 * dt * ku[0, j]
    _derivs(net, st, st.z_i, st.z_u, ug1, k[1], ku[1])
    for j in range(6):
        st.z_i[j] = i6[j] + 0.5 * dt * k[1, j]
        st.z_u[j] = u6[j] + 0.5 * dt * ku[1, j]
    _derivs(net, st, st.z_i, st.z_u, ug1, k[2], ku[2])
    for j in range(6):
        st.z_i[j] = i6[j] + dt * k[2, j]
        st.z_u[j] = u6[j] + dt * ku[2, j]
    _derivs(net, st, st.z_i, st.z_u, ug2, k[3], ku[3])
    for j in range(6):
        st.q[j] = dt * (i6[j] + dt * (k[0, j] + k[1, j] + k[2, j]) / 6.0)
        i6[j] += dt * (k[0, j] + 2.0 * k[1, j] + 2.0 * k[2, j] + k[3, j]) / 6.0


@njit(cache=True, _nrt=False)
def neutral_potential(net, st, ug3):
    """Potential v_n of the AC neutral for the present currents and inserted voltages.

    Parameters
    ----------
    net : record
        :data:`NETWORK` constants.
    st : record
        Plant state (``i_arm``, ``u_arm``).
    ug3 : ndarray, shape (3,)
        Grid phase voltages in V.

    Returns
    -------
    float
        v_n in V.
    """
    b = circuit_rhs(st.i_arm, st.u_arm, ug3, net.R_arm, net.R_s, net.R_dc, net.U_dc)
    return circuit_row(net.Minv, b, 9)
