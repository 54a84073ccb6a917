"""The compiled fixed-step loop that runs plant, modulator and controller together.

Integration method (``docs/theory.md``, "Integration"): classical fourth-order Runge-Kutta on
the arm currents and the inserted arm voltages, with the insertion (arm-averaged index m or
the set of inserted submodules) held constant over each plant step and the grid voltage
evaluated at the stage times. Within a step an arm behaves as a capacitor of elastance
S = m^2/C_arm (averaged) or S = sum_inserted 1/C_i (per submodule), so the arm voltage obeys
du/dt = S i; the charge q = int i dt of the step is integrated alongside and then applied to
the capacitors (m q / C_arm to the averaged arm, q / C_i to each inserted submodule), which
conserves charge exactly and keeps both models on the same integrator. The fastest dynamics
are the arm LC resonance (about 150 Hz at Table II values) and the R/L decay (about 50 ms),
so at a 20 us step w*h ~ 0.02 and RK4's error per period is ~1e-9 relative: the system is not
stiff at this step and an explicit method is accurate and stable.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from mmcsim.control.controller import controller_step
from mmcsim.control.openloop import openloop_step
from mmcsim.faults.schedule import grid_voltage_abc_rot as _grid_abc
from mmcsim.plant.circuit import circuit_rhs, circuit_solve

CTRL_OPENLOOP = 0
CTRL_PAPER = 1


@njit(cache=True)
def _derivs(i6, u6, S6, ug3, Minv, R6, R_s, R_dc, U_dc, b, y, di, du):
    circuit_rhs(i6, u6, ug3, R6, R_s, R_dc, U_dc, b)
    circuit_solve(Minv, b, y)
    for j in range(6):
        di[j] = y[j]
        du[j] = S6[j] * i6[j]


@njit(cache=True)
def _natural_merge_sort(keys, idx, tmp, runs):
    """Stable sort of ``idx`` by ``keys[idx]``, merging the ascending runs already present.

    Between two sorting instants each plant step adds the same voltage step to a contiguous
    block of the previous order (equal capacitances), so the previous order splits into a few
    ascending runs and a natural merge sort costs about N log2(runs) instead of N log2(N).
    """
    n = idx.shape[0]
    nr = 0
    runs[0] = 0
    for a in range(1, n):
        if keys[idx[a]] < keys[idx[a - 1]]:
            nr += 1
            runs[nr] = a
    nr += 1
    runs[nr] = n
    while nr > 1:
        w = 0
        r = 0
        while r < nr:
            lo = runs[r]
            if r + 1 < nr:
                mid = runs[r + 1]
                hi = runs[r + 2]
                i = lo
                jj = mid
                o = lo
                while i < mid and jj < hi:
                    if keys[idx[jj]] < keys[idx[i]]:
                        tmp[o] = idx[jj]
                        jj += 1
                    else:
                        tmp[o] = idx[i]
                        i += 1
                    o += 1
                while i < mid:
                    tmp[o] = idx[i]
                    i += 1
                    o += 1
                while jj < hi:
                    tmp[o] = idx[jj]
                    jj += 1
                    o += 1
                for a in range(lo, hi):
                    idx[a] = tmp[a]
                runs[w] = lo
                w += 1
                r += 2
            else:
                runs[w] = lo
                w += 1
                r += 1
        runs[w] = n
        nr = w


@njit(cache=True)
def _resort(vsm, order, N, tmp, runs):
    for j in range(6):
        _natural_merge_sort(vsm[j], order[j], tmp, runs)


@njit(cache=True)
def _measure(t, model, i6, vsum6, vsm, Csm, C_arm, N, ug3, U_dc, meas):
    meas[0] = t
    for k in range(3):
        meas[1 + k] = ug3[k]
        meas[4 + k] = i6[k] - i6[3 + k]
    for j in range(6):
        meas[7 + j] = i6[j]
    if model == 0:
        for j in range(6):
            meas[13 + j] = vsum6[j]
            meas[19 + j] = vsum6[j] / N
            meas[25 + j] = vsum6[j] / N
            meas[31 + j] = 0.5 * C_arm * vsum6[j] * vsum6[j]
    else:
        for j in range(6):
            s = 0.0
            e = 0.0
            vmx = -1e300
            vmn = 1e300
            for a in range(N):
                v = vsm[j, a]
                s += v
                e += 0.5 * Csm[j, a] * v * v
                if v > vmx:
                    vmx = v
                if v < vmn:
                    vmn = v
            meas[13 + j] = s
            meas[19 + j] = vmx
            meas[25 + j] = vmn
            meas[31 + j] = e
    meas[37] = i6[0] + i6[1] + i6[2]
    meas[38] = U_dc


@njit(cache=True)
def run_loop(
    n_steps, dt, t0, ctrl_every, bal_every, rec_every, delay, model, sort_enabled,
    Minv, R6, R_s, R_dc, U_dc, omega, C_arm, N,
    sched, i6, vsum6, vsm, Csm, order,
    ctrl_kind, cstate, cpar, n_out,
    rec, i_abort, v_abort, status, last_state, zoh, step0, ir0, ext,
):
    """Run plant steps ``step0 .. n_steps-1``; see :mod:`mmcsim.sim.engine` for the arguments.

    The loop can be called in chunks (for a progress bar): ``zoh`` (float64[2*n_out + 1])
    carries the held and the pending controller outputs and a "first call" flag between
    chunks, ``step0`` is the first step of this chunk and ``ir0`` the next record row.
    ``status`` (int64[4]) returns [code, steps done, records written, trip cause];
    ``last_state`` (float64[13]) returns [t, i6, vsum6] at the stop; ``ext`` (float64[3])
    accumulates, at every controller sample and independently of the recording rate, the
    highest submodule voltage, the lowest submodule voltage and the largest |arm current|.
    """
    b = np.zeros(10)
    y = np.zeros(10)
    ug = np.zeros(3)
    meas = np.zeros(39)
    out = np.zeros(n_out)
    held = zoh[0:n_out]  # ZOH: references applied to the plant
    pending = zoh[n_out:2 * n_out]  # one-sample computation delay buffer
    u6 = np.zeros(6)
    S6 = np.zeros(6)
    m6 = np.zeros(6)
    nins = np.zeros(6, dtype=np.int64)
    chg = np.zeros(6, dtype=np.bool_)
    z_i = np.zeros(6)
    z_u = np.zeros(6)
    k1i = np.zeros(6)
    k2i = np.zeros(6)
    k3i = np.zeros(6)
    k4i = np.zeros(6)
    k1u = np.zeros(6)
    k2u = np.zeros(6)
    k3u = np.zeros(6)
    k4u = np.zeros(6)
    q6 = np.zeros(6)
    Esm = 1.0 / Csm  # elastances 1/C_i, once per call instead of a division per submodule
    stmp = np.zeros(N, dtype=np.int64)
    sruns = np.zeros(N + 2, dtype=np.int64)
    n_rec = rec.shape[0]
    n_rec_cols = rec.shape[1]
    ir = ir0
    code = 0
    cause = 0
    step = step0
    first = zoh[2 * n_out] < 0.5
    ch = math.cos(0.5 * omega * dt)
    sh = math.sin(0.5 * omega * dt)
    for step in range(step0, n_steps):
        t = t0 + step * dt
        c0 = math.cos(omega * t)
        s0 = math.sin(omega * t)
        c1 = c0 * ch - s0 * sh  # e^{j omega (t + dt/2)}
        s1 = s0 * ch + c0 * sh
        c2 = c1 * ch - s1 * sh  # e^{j omega (t + dt)}
        s2 = s1 * ch + c1 * sh
        # ---------------- controller (every T_s), ZOH and optional one-sample delay
        if step % ctrl_every == 0:
            _grid_abc(sched, t, c0, s0, ug)
            _measure(t, model, i6, vsum6, vsm, Csm, C_arm, N, ug, U_dc, meas)
            for j in range(6):
                if meas[19 + j] > ext[0]:
                    ext[0] = meas[19 + j]
                if meas[25 + j] < ext[1]:
                    ext[1] = meas[25 + j]
                if abs(meas[7 + j]) > ext[2]:
                    ext[2] = abs(meas[7 + j])
            if ctrl_kind == CTRL_OPENLOOP:
                openloop_step(cstate, cpar, meas, t, out)
            else:
                controller_step(cstate, cpar, meas, t, out)
            if first or delay == 0:
                for j in range(n_out):
                    held[j] = out[j]
                    pending[j] = out[j]
                first = False
                zoh[2 * n_out] = 1.0
            else:
                for j in range(n_out):
                    held[j] = pending[j]
                    pending[j] = out[j]
            if out[6] > 0.5:
                code = 2
                cause = int(out[7])
        if model == 1 and step % bal_every == 0:
            if sort_enabled:
                _resort(vsm, order, N, stmp, sruns)
            for j in range(6):
                vsum6[j] = np.sum(vsm[j, :])
        # ---------------- modulator: insertion held over the step
        for j in range(6):
            uref = held[j]
            if model == 0:
                vs = vsum6[j]
                m = uref / vs if vs > 0.0 else 0.0
                if m < 0.0:
                    m = 0.0
                elif m > 1.0:
                    m = 1.0
                m6[j] = m
                u6[j] = m * vs
                S6[j] = m * m / C_arm
            else:
                vbar = vsum6[j] / N
                n = int(math.floor(uref / vbar + 0.5)) if vbar > 0.0 else 0
                if n < 0:
                    n = 0
                elif n > N:
                    n = N
                nins[j] = n
                chg[j] = i6[j] >= 0.0
                s = 0.0
                el = 0.0
                lo = 0 if chg[j] else N - n
                for a in range(lo, lo + n):
                    idx = order[j, a]
                    s += vsm[j, idx]
                    el += Esm[j, idx]
                u6[j] = s
                S6[j] = el
        # ---------------- record (state at the start of the step)
        if step % rec_every == 0 and ir < n_rec:
            _grid_abc(sched, t, c0, s0, ug)
            circuit_rhs(i6, u6, ug, R6, R_s, R_dc, U_dc, b)
            circuit_solve(Minv, b, y)
            if step % ctrl_every != 0:
                _measure(t, model, i6, vsum6, vsm, Csm, C_arm, N, ug, U_dc, meas)
            r = rec[ir]
            r[0] = t
            for k in range(3):
                r[1 + k] = ug[k]
                r[4 + k] = i6[k] - i6[3 + k]
            for j in range(6):
                r[7 + j] = i6[j]
                r[13 + j] = u6[j]
                r[19 + j] = meas[13 + j]
                r[25 + j] = meas[19 + j]
                r[31 + j] = meas[25 + j]
                r[37 + j] = meas[31 + j]
                r[45 + j] = held[j]
            r[43] = y[9]
            r[44] = meas[37]
            for j in range(n_out - 8):
                if 51 + j < n_rec_cols:
                    r[51 + j] = held[8 + j]
            ir += 1
        if code != 0:
            break
        # ---------------- RK4 step on (i, u); q = int i dt
        _grid_abc(sched, t, c0, s0, ug)
        _derivs(i6, u6, S6, ug, Minv, R6, R_s, R_dc, U_dc, b, y, k1i, k1u)
        _grid_abc(sched, t + 0.5 * dt, c1, s1, ug)
        for j in range(6):
            z_i[j] = i6[j] + 0.5 * dt * k1i[j]
            z_u[j] = u6[j] + 0.5 * dt * k1u[j]
        _derivs(z_i, z_u, S6, ug, Minv, R6, R_s, R_dc, U_dc, b, y, k2i, k2u)
        for j in range(6):
            z_i[j] = i6[j] + 0.5 * dt * k2i[j]
            z_u[j] = u6[j] + 0.5 * dt * k2u[j]
        _derivs(z_i, z_u, S6, ug, Minv, R6, R_s, R_dc, U_dc, b, y, k3i, k3u)
        _grid_abc(sched, t + dt, c2, s2, ug)
        for j in range(6):
            z_i[j] = i6[j] + dt * k3i[j]
            z_u[j] = u6[j] + dt * k3u[j]
        _derivs(z_i, z_u, S6, ug, Minv, R6, R_s, R_dc, U_dc, b, y, k4i, k4u)
        for j in range(6):
            # q = int i dt; the RK4 weights on di give the same quadrature as on du/S
            q6[j] = dt * (i6[j] + dt * (k1i[j] + k2i[j] + k3i[j]) / 6.0)
            i6[j] += dt * (k1i[j] + 2.0 * k2i[j] + 2.0 * k3i[j] + k4i[j]) / 6.0
        # ---------------- capacitor update
        bad = False
        for j in range(6):
            if model == 0:
                vsum6[j] += m6[j] * q6[j] / C_arm
            else:
                n = nins[j]
                dv = 0.0
                lo = 0 if chg[j] else N - n
                qj = q6[j]
                for a in range(lo, lo + n):
                    idx = order[j, a]
                    inc = qj * Esm[j, idx]
                    vsm[j, idx] += inc
                    dv += inc
                vsum6[j] += dv  # re-summed exactly at every sort to avoid round-off drift
            if not (math.isfinite(i6[j]) and math.isfinite(vsum6[j])):
                bad = True
            elif abs(i6[j]) > i_abort or vsum6[j] > v_abort or vsum6[j] < -1e-3 * v_abort:
                bad = True
        if bad:
            code = 3
            break
    if code == 0:
        step = n_steps
    status[0] = code
    status[1] = step
    status[2] = ir
    status[3] = cause
    last_state[0] = t0 + step * dt
    for j in range(6):
        last_state[1 + j] = i6[j]
        last_state[7 + j] = vsum6[j]
