r"""Method 5: one joint allocation of the vertical power over I_sum^+, I_sum^- and U_diff^0DC.

Model (Method 4's, ``docs/theory.md`` section "Method 5"): the identity with
:math:`U_{sum}^\pm = -2 Z_{arm} I_{sum}^\pm`,

.. math:: P^k = -2\,\mathrm{Re}\{E^k\,\overline{I_{sum}^k}\} - 2\,U_{diff}^{0DC} I_{sum}^{kDC},
          \qquad E^k = U_{diff}^k + \tfrac12\,\overline{Z_{arm}}\,I_s^k,

i.e. phase k's vertical power depends on the AC additive current only through that phase's own
phasor :math:`I_{sum}^k = I_{sum}^+ e^{j\alpha_k} + I_{sum}^- e^{-j\alpha_k}` and an effective
voltage :math:`E^k`. :math:`E^k` is not re-derived here: it is read off the Method-4 model of
:mod:`mmcsim.refcalc.power_identity` (``_unit_current_powers``), and the DC column from
``vertical_power_phase``.

Problem, in scaled units (currents over ``I_ref``, :math:`U_{diff}^{0DC}` over ``U_ref``,
powers over ``S_ref``; :data:`SCALE_SI`, :data:`SCALE_PU`, :func:`method5_scale`):

.. math:: \min_{x \in C}\ \tfrac12 \|A x - b\|^2 + \tfrac{\varepsilon}{2} \|x\|^2,\qquad
          C = \{|I_{sum}^k| \le I_{max}^k\ (k = a, b, c),\ |U_{diff}^{0DC}| \le U_0^{max}\}

with :math:`\|x\|^2 = (|I_{sum}^+|^2 + |I_{sum}^-|^2)/I_{ref}^2 + (U_{diff}^{0DC}/U_{ref})^2`
(cost: fraction of each resource's rated range, squared) and a tiny a-priori
:math:`\varepsilon` (:data:`EPS_DEFAULT`). It is strictly convex, so its minimiser is unique
and continuous in every input (no full-rank assumption). As :math:`\varepsilon \to 0` it is the
lexicographic problem "deliver the closest achievable power to ``P_ref``, and among the
allocations that do, take the cheapest"; with :math:`\varepsilon = 10^{-12}` it delivers
``P_ref`` to a relative :math:`\varepsilon/\sigma_{min}^2` wherever that is possible within
the limits.

Solver (bounded, allocation-free):

1. Fast path: the unconstrained minimiser :math:`x = A^T (A A^T + \varepsilon I)^{-1} b`
   (3x3 Cholesky, one refinement step). If it is within the limits it is the answer.
2. Otherwise the dual in phase coordinates: with multipliers :math:`m \in R^3` (powers) and
   :math:`n \in R^2` (the constraint :math:`\sum_k I_{sum}^k = 0`) the primal is separable,
   :math:`i^k = \Pi_{|i| \le \rho_k}(3(m_k a_k + n))`, :math:`u = \Pi_{[-\hat U, \hat U]}(c^T m)`,
   and :math:`(m, n)` minimises a convex, C^1, piecewise-smooth function :math:`\Psi`.
   Semismooth Newton with Armijo backtracking, warm-started at the fast-path multipliers, at most
   :data:`MAX_NEWTON` iterations of at most :data:`MAX_BACKTRACK` halvings (with a
   Levenberg-Marquardt shift where no halving descends).
3. If Newton fails, an interior-point method on the same problem, whose answer is polished
   onto its active limits (KKT equations of the active set, Newton); ``status`` = 4, or 2 if
   it does not converge (the returned point is then the best iterate, within the limits).
4. A phase limit at or below ``max(ZERO_EFFORT, ZERO_LIMIT_REL * max limit)`` (normalised
   units) counts as zero and the exact reduced problem of :mod:`~mmcsim.refcalc.method5_zero_phase`
   is solved instead (no degenerate cone for the solvers above); a zero U_diff^0DC bound drops
   U_diff^0DC's column.

Output vector of :func:`method5_core` (:data:`OUT5_SIZE` entries; index constants ``O5_*``):

=====  ==========================================================================
0-3    Re I_sum+, Im I_sum+, Re I_sum-, Im I_sum-   (unit of ``I_max``)
4      limited: 1 if any limit (a phase current or a non-zero U_diff^0DC bound) is active
5      sigma_min of the scaled 3x5 matrix (dimensionless, S_ref per scaled unit; 3x4 when
       the U_diff^0DC bound is zero)
6      undelivered power ||P_ref - A x||_2 (unit of ``P_ref``)
7      singular: 1 if sigma_min <= sqrt(eps) (a direction is damped, not delivered)
8      U_diff^0DC (unit of ``U0max``)
9-11   undelivered power per phase P_ref^k - P^k(x)
12     ||A||_F of the scaled 3x5 matrix
13     solver iterations (0: fast path)
14     status: 0 fast path, 1 constrained (converged), 2 iteration cap hit, 3 trivial,
       4 interior point (converged)
=====  ==========================================================================

Entries 0-7 mean what they mean in :func:`mmcsim.refcalc.vertical.ac_additive_reference`.

Modules: :mod:`~mmcsim.refcalc.method5.scaling` (the a-priori scales and the proximal weight),
:mod:`~mmcsim.refcalc.method5.layout` (the output vector and the scratch layout),
:mod:`~mmcsim.refcalc.method5.kernel` (the compiled kernel of one point),
:mod:`~mmcsim.refcalc.method5.fast` (step 1), :mod:`~mmcsim.refcalc.method5.newton` (step 2),
:mod:`~mmcsim.refcalc.method5.interior` and :mod:`~mmcsim.refcalc.method5.polish` (step 3),
:mod:`~mmcsim.refcalc.method5.linalg` (the small dense solvers they share) and
:mod:`~mmcsim.refcalc.method5.wrappers` (the entry points with their own scratch: the loop
over many points and the Python functions); step 4 is :mod:`mmcsim.refcalc.method5_zero_phase`.
"""

from mmcsim.refcalc.method5.interior import (
    MAX_IPM,
    TOL_IPM,
    TOL_IPM_ACCEPT,
)
from mmcsim.refcalc.method5.kernel import (
    ACTIVE_TOL,
    METHOD5_NAME,
    method5_core,
    method5_core_prox,
    method5_core_prox_zero,
)
from mmcsim.refcalc.method5.layout import (
    O5_FRO,
    O5_IN_IM,
    O5_IN_RE,
    O5_IP_IM,
    O5_IP_RE,
    O5_ITER,
    O5_LIMITED,
    O5_RES,
    O5_SIGMA_MIN,
    O5_SINGULAR,
    O5_STATUS,
    O5_U0,
    O5_UNDELIVERED,
    OUT5_SIZE,
    STATUS_CAP,
    STATUS_CONSTRAINED,
    STATUS_FAST,
    STATUS_IPM,
    STATUS_TRIVIAL,
    WORK5_SIZE,
)
from mmcsim.refcalc.method5.newton import (
    MAX_BACKTRACK,
    MAX_BACKTRACK_SHIFTED,
    MAX_NEWTON,
    MAX_SHIFTED,
    TOL_NEWTON,
)
from mmcsim.refcalc.method5.polish import (
    POLISH_ACTIVE,
    POLISH_ITER,
)
from mmcsim.refcalc.method5.scaling import (
    EPS_DEFAULT,
    EPS_SMOOTH,
    SCALE5_SIZE,
    SCALE_PU,
    SCALE_SI,
    method5_scale,
    proximal_weight,
)
from mmcsim.refcalc.method5.wrappers import (
    Method5Batch,
    Method5Result,
    method5_batch,
    method5_loop,
    method5_matrix,
    method5_reference,
    solve_method5,
)

__all__ = [
    "METHOD5_NAME",
    "OUT5_SIZE",
    "O5_IP_RE",
    "O5_IP_IM",
    "O5_IN_RE",
    "O5_IN_IM",
    "O5_LIMITED",
    "O5_SIGMA_MIN",
    "O5_UNDELIVERED",
    "O5_SINGULAR",
    "O5_U0",
    "O5_RES",
    "O5_FRO",
    "O5_ITER",
    "O5_STATUS",
    "STATUS_FAST",
    "STATUS_CONSTRAINED",
    "STATUS_CAP",
    "STATUS_TRIVIAL",
    "STATUS_IPM",
    "WORK5_SIZE",
    "SCALE5_SIZE",
    "EPS_DEFAULT",
    "EPS_SMOOTH",
    "MAX_NEWTON",
    "MAX_BACKTRACK",
    "MAX_BACKTRACK_SHIFTED",
    "MAX_SHIFTED",
    "TOL_NEWTON",
    "MAX_IPM",
    "TOL_IPM",
    "TOL_IPM_ACCEPT",
    "ACTIVE_TOL",
    "POLISH_ITER",
    "POLISH_ACTIVE",
    "method5_scale",
    "proximal_weight",
    "SCALE_SI",
    "SCALE_PU",
    "method5_core",
    "method5_core_prox",
    "method5_core_prox_zero",
    "method5_reference",
    "method5_loop",
    "Method5Result",
    "solve_method5",
    "Method5Batch",
    "method5_batch",
    "method5_matrix",
]
