r"""The interface of a reference method: what it receives, what it returns, how it declares itself.

A reference method turns the vertical power requests of the energy loops into the AC additive
current references :math:`I_{sum}^+, I_{sum}^-` (and, if it wants, :math:`U_{diff}^{0DC}`, the
DC additive currents and a fundamental zero-sequence differential voltage). The controller calls
it at every reference update (every ``control.refcalc_every`` samples of ``T_s``) as

.. code-block:: python

    kernel(inp, par, state, out)

a numba function compiled for :data:`SIGNATURE`:

- ``inp``, a :data:`METHOD_INPUT` record: the sequence phasors the controller has, the requests
  of the six energy loops, the DC additive currents, the limits, the previous output;
- ``par``, a 1-D float64 array of the method's constants, built once per run by the method's
  ``params`` function from the plant parameters, the operating point and the control settings
  (:class:`MethodContext`; empty by default);
- ``state``, a 1-D float64 array of ``state_size`` entries, persistent from one update to the
  next (zeros at the start): the method's memory and scratch;
- ``out``, a :data:`METHOD_OUTPUT` record the method fills; it is held between updates.

**Conventions** (``docs/theory.md`` §1, the paper's): phasors are RMS, complex, in the PLL frame
(:math:`U_g^+` real and positive when the PLL is locked); a phase quantity is
:math:`X^k = X^+ e^{j\alpha_k} + X^- e^{-j\alpha_k}` with :math:`\alpha = 0, -2\pi/3, +2\pi/3`
for phases a, b, c; :math:`U_{diff} = (U_l - U_u)/2`, :math:`I_{sum} = (I_u + I_l)/2`,
:math:`I_s = I_u - I_l`; :math:`P_{u\to l}^k > 0` moves energy from the upper to the lower arm
of phase k. All quantities are SI (V, A, W, ohm, s).

**Optional outputs.** A method declares which of :data:`OPTIONAL_OUTPUTS` it sets:

- ``"U0"``: :math:`U_{diff}^{0DC}` comes from ``out.U0`` (within ``±inp.U0_max``; the controller
  clamps it there) instead of the controller's U_diff^0DC loop (the paper's PI on the estimate
  :math:`-\sum_k P_{u\to l}^k / (2\sum_k I_{sum}^{kDC})`);
- ``"I_dc"``: the DC additive current references are ``out.I_dc`` instead of the controller's
  (``inp.I_dc``: each leg's AC power plus the total and horizontal loops' requests); their sum
  should stay that of ``inp.I_dc`` (the DC power);
- ``"U_z"``: ``out.U_z``, a fundamental zero-sequence differential voltage phasor, is added to
  every phase's :math:`u_{diff}^*`. Only with an isolated AC neutral (with an earthed neutral
  it would drive a zero-sequence grid current); refused otherwise.

The mandatory outputs are ``Isum_p``, ``Isum_n``, ``P_und``, ``undelivered``, ``sigma_min``,
``limited``, ``hold``, ``singular``, ``scale`` and ``delivered`` (see :data:`METHOD_OUTPUT`).
Every output the controller reads must be finite: a NaN or inf stops the run with the method's
name, the time and the inputs of that update.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numba
import numpy as np
from numba import types
from numba.core.imputils import impl_ret_borrowed
from numba.extending import intrinsic
from numba.np.arrayobj import make_array, populate_array

from mmcsim.records import Record, Var

#: The outputs a method may take over from the controller (see the module docstring).
OPTIONAL_OUTPUTS = ("U0", "I_dc", "U_z")


def _c(name: str, unit: str, description: str) -> Var:
    return Var(name, unit, description, dtype="c16")


METHOD_INPUT = Record("reference method input", [
    _c("Ug_p", "V", "positive-sequence grid voltage U_g+ (RMS phasor, PLL frame)"),
    _c("Ug_n", "V", "negative-sequence grid voltage U_g-"),
    _c("Ud_p", "V", "positive-sequence differential voltage reference U_diff+"),
    _c("Ud_n", "V", "negative-sequence differential voltage reference U_diff-"),
    _c("Ud_0", "V", "zero-sequence differential voltage reference U_diff^0 (fundamental)"),
    _c("Is_p", "A", "positive-sequence grid current I_s+"),
    _c("Is_n", "A", "negative-sequence grid current I_s-"),
    _c("Z_arm", "ohm", "nominal arm impedance R_arm + j omega L_arm"),
    Var("P_ul", "W", "vertical power requests P_{u->l}^k* of the vertical energy loops", (3,)),
    Var("P_t", "W", "total power request P_t* of the total energy loop"),
    Var("P_ab", "W", "horizontal power request P_{a->b}* (leg a to leg b)"),
    Var("P_ac", "W", "horizontal power request P_{a->c}* (leg a to leg c)"),
    Var("I_dc", "A", "DC additive current references I_sum^kDC* of the controller", (3,)),
    Var("I_max", "A", "allowed AC additive current per phase (RMS) of the limiter", (3,)),
    Var("U0_max", "V", "bound of the magnitude of U_diff^0DC that keeps the arm references "
        "in [0, v_Csum]"),
    Var("U0", "V", "U_diff^0DC applied since the last update"),
    _c("Isum_p_prev", "A", "I_sum+ of the last update (zero before the first)"),
    _c("Isum_n_prev", "A", "I_sum- of the last update"),
    Var("v_sum", "V", "measured capacitor voltage sums of the six arms (ua, ub, uc, la, lb, "
        "lc)", (6,)),
    Var("U_dc", "V", "DC voltage (nominal)"),
    Var("omega", "rad/s", "angular frequency of the PLL"),
    Var("T", "s", "period of the reference updates"),
    Var("t", "s", "time of this update"),
], doc="what a reference method receives at every update (written by the controller)")

METHOD_OUTPUT = Record("reference method output", [
    _c("Isum_p", "A", "AC additive current reference I_sum+* (RMS phasor, PLL frame)"),
    _c("Isum_n", "A", "AC additive current reference I_sum-*"),
    Var("U0", "V", "U_diff^0DC (read only if the method sets \"U0\")"),
    Var("I_dc", "A", "DC additive current references (read only if the method sets \"I_dc\")",
        (3,)),
    _c("U_z", "V", "fundamental zero-sequence differential voltage added to u_diff* (read "
       "only if the method sets \"U_z\")"),
    Var("P_und", "W", "vertical power request left undelivered, per phase (read with "
        "control.U0_mode = residual)", (3,)),
    Var("undelivered", "W", "norm of the undelivered vertical power (the method's measure)"),
    Var("sigma_min", "V", "smallest singular value of the method's map from currents to "
        "vertical powers (W per A; 0 where it has none)"),
    Var("limited", "", "1: a limit of the allocation is active, else 0"),
    Var("hold", "", "1: the vertical energy integrators hold (anti-windup), else 0"),
    Var("singular", "", "1: the method's map is singular at this point, else 0"),
    Var("scale", "1", "factor by which the limiter scaled the solution (1: none)"),
    Var("delivered", "1", "fraction of the requested vertical power delivered"),
], doc="what a reference method returns at every update (held between updates)")

#: numba type of :data:`METHOD_INPUT`.
INPUT_TYPE = numba.from_dtype(METHOD_INPUT.dtype)
#: numba type of :data:`METHOD_OUTPUT`.
OUTPUT_TYPE = numba.from_dtype(METHOD_OUTPUT.dtype)
#: The signature every method kernel is compiled for: ``(inp, par, state, out) -> None``.
SIGNATURE = types.void(INPUT_TYPE, types.float64[::1], types.float64[::1], OUTPUT_TYPE)
#: The numba type of a method as the controller holds it (a first-class function: the loop is
#: compiled once and calls any method through its address).
FUNCTION_TYPE = types.FunctionType(SIGNATURE)


@dataclass(frozen=True)
class MethodContext:
    """What a method's ``params`` function is given at the start of a run.

    Attributes
    ----------
    plant : MMCParams
        The plant parameters (:class:`mmcsim.plant.MMCParams`, SI and per unit).
    op : OperatingPoint
        The operating point (set-points, per unit).
    control : ControlConfig
        The control settings (:class:`mmcsim.control.ControlConfig`).
    kp_vertical : float
        Proportional gain of the vertical energy loops in 1/s: a vertical energy error of
        ``e`` J asks for ``kp_vertical * e`` W.
    T : float
        Period of the reference updates in s.
    """

    plant: Any
    op: Any
    control: Any
    kp_vertical: float
    T: float


@intrinsic
def state_matrix(typingctx, state, start, rows, cols):
    """A C-contiguous ``(rows, cols)`` view of ``state[start:start + rows * cols]``.

    For a method's scratch matrices in its 1-D ``state`` (compiled code only; no bounds
    check, no copy). The same view as ``state[start:start + rows * cols].reshape((rows,
    cols))``, at a fraction of its cost: numba's general reshape measured about 240
    instructions per call, this builds the view's shape and strides directly (a few).

    Parameters
    ----------
    state : ndarray of float64, 1-D, C-contiguous
        The array.
    start, rows, cols : int
        First element and shape of the view.

    Returns
    -------
    ndarray of float64, shape (rows, cols)
    """
    ret = types.Array(types.float64, 2, "C")

    def codegen(context, builder, sig, args):
        ary = make_array(sig.args[0])(context, builder, args[0])
        out = make_array(ret)(context, builder)
        intp = context.get_value_type(types.intp)
        start_, rows_, cols_ = (context.cast(builder, a, t, types.intp)
                                for a, t in zip(args[1:], sig.args[1:], strict=True))
        item = context.get_constant(types.intp, 8)
        populate_array(out, data=builder.gep(ary.data, [start_]),
                       shape=[rows_, cols_], strides=[builder.mul(cols_, item), item],
                       itemsize=intp(8), meminfo=ary.meminfo, parent=ary.parent)
        # a view shares the state's memory: with reference counting on (a kernel compiled
        # with numba's defaults) it holds a reference, as numba's own views do
        return impl_ret_borrowed(context, builder, sig.return_type, out._getvalue())

    return ret(state, start, rows, cols), codegen


def _no_params(ctx: MethodContext) -> np.ndarray:
    """No constants: an empty ``par``.

    Parameters
    ----------
    ctx : MethodContext
        Unused.

    Returns
    -------
    ndarray
        Empty float array.
    """
    return np.zeros(0)


@dataclass(frozen=True, eq=False)
class ReferenceMethod:
    """A reference method: its kernel and what it declares.

    Parameters
    ----------
    name : str
        How it is selected and labelled: ``"0"`` … ``"5"`` for the built-ins, the import path
        ``"package.module:function"`` for any other.
    kernel : numba dispatcher
        ``kernel(inp, par, state, out)`` (module docstring), compiled for :data:`SIGNATURE`.
    state_size : int
        Length of the persistent state array.
    sets : tuple of str
        Which of :data:`OPTIONAL_OUTPUTS` it sets.
    params : callable, optional
        ``params(ctx) -> 1-D float array`` (:class:`MethodContext`): the method's constants
        for a run (``par``). Default: an empty array.
    description : str
        One line for ``mmcsim list`` and the reports.
    builtin : int, optional
        0..5 for the built-in methods, None for any other.
    conditioning : callable, optional
        ``conditioning(Ug_p, Ug_n, Is_p, z_s, z_arm) -> sigma_min/sigma_max`` over arrays of
        per-unit phasors (as :func:`mmcsim.refcalc.conditioning.rcond_of`), drawn beside the
        survival maps; None: not drawn.
    kernel_for : callable, optional
        ``kernel_for(par) -> kernel``: for a method whose configurations run different code
        paths, the kernel (same interface) that runs with the constants ``par``, so that a run
        compiles only that path; None: always ``kernel``.
    """

    name: str
    kernel: Any
    state_size: int = 0
    sets: tuple[str, ...] = ()
    params: Callable[..., np.ndarray] = field(default=_no_params)
    description: str = ""
    builtin: int | None = None
    conditioning: Callable[..., np.ndarray] | None = None
    kernel_for: Callable[[np.ndarray], Any] | None = None

    def __post_init__(self) -> None:
        if not isinstance(self.state_size, int) or isinstance(self.state_size, bool) or not (
                0 <= self.state_size <= 1_000_000):
            raise ValueError(f"method {self.name!r}: state_size = {self.state_size!r} is not "
                             "allowed: must be an integer in 0..1000000")
        bad = [s for s in self.sets if s not in OPTIONAL_OUTPUTS]
        if bad or isinstance(self.sets, str):
            raise ValueError(f"method {self.name!r}: sets = {self.sets!r} is not allowed: must "
                             f"be a tuple of {', '.join(map(repr, OPTIONAL_OUTPUTS))}")
        object.__setattr__(self, "sets", tuple(self.sets))

    def kernel_at(self, par: np.ndarray | None = None):
        """The kernel that runs with the constants ``par``.

        Parameters
        ----------
        par : ndarray, optional
            The method's constants for a run (its ``params`` output).

        Returns
        -------
        numba dispatcher
            ``kernel_for(par)``; ``kernel`` without ``par`` or without ``kernel_for``.
        """
        if par is None or self.kernel_for is None:
            return self.kernel
        return self.kernel_for(par)

    @property
    def label(self) -> str:
        """Short label for file names and table columns: ``m4`` or the function's name."""
        return method_label(self.name)

    @property
    def title(self) -> str:
        """Title for figures: ``Method 4`` or the import path."""
        return f"Method {self.builtin}" if self.builtin is not None else self.name

    def __repr__(self) -> str:
        return f"<ReferenceMethod {self.name}>"


def reference_method(kernel: Callable | None = None, *, state_size: int = 0,
                     sets: tuple[str, ...] = (), params: Callable | None = None,
                     description: str = "", conditioning: Callable | None = None):
    """Declare a function as a reference method (a decorator, with or without arguments).

    Parameters
    ----------
    kernel : callable
        ``kernel(inp, par, state, out)``: a numba-compiled function, or a plain Python function
        that numba can compile (it is compiled with ``njit(cache=True, error_model="numpy")``).
    state_size, sets, params, description, conditioning
        As in :class:`ReferenceMethod`.

    Returns
    -------
    ReferenceMethod
        Its ``name`` is the kernel's import path ``module:qualname``.

    Examples
    --------
    >>> from mmcsim.methods import reference_method
    >>> @reference_method(sets=("U0",))
    ... def no_ac(inp, par, state, out):
    ...     out.Isum_p = 0j
    ...     out.Isum_n = 0j
    ...     out.U0 = 0.0
    ...     for k in range(3):
    ...         out.P_und[k] = inp.P_ul[k]
    >>> no_ac.sets
    ('U0',)
    """
    def wrap(fn):
        k = as_kernel(fn)
        py = getattr(k, "py_func", fn)
        name = f"{py.__module__}:{py.__qualname__}"
        return ReferenceMethod(name, k, state_size, tuple(sets), params or _no_params,
                               description or _first_line(py.__doc__), None, conditioning)

    return wrap(kernel) if kernel is not None else wrap


def as_kernel(fn):
    """The numba dispatcher of ``fn`` (compiled lazily), or ``fn`` if it is one already.

    Parameters
    ----------
    fn : callable
        A numba dispatcher or a Python function.

    Returns
    -------
    numba dispatcher
    """
    from numba.core.registry import CPUDispatcher

    if isinstance(fn, CPUDispatcher):
        return fn
    if not callable(fn):
        raise TypeError(f"a reference method must be a function, got {type(fn).__name__}")
    return numba.njit(cache=True, error_model="numpy")(fn)


def method_key(spec) -> tuple:
    """Sort key of method specs: the built-ins by number, then the others by name.

    Parameters
    ----------
    spec : int or str
        A method spec as a configuration or a table holds it (``4``, ``"4"``, a path).

    Returns
    -------
    tuple
    """
    text = str(spec)
    return (0, int(text), "") if text.isdigit() else (1, 0, text)


def method_label(spec) -> str:
    """Short label of a method for file names and columns: ``m4``, or the function's name.

    Parameters
    ----------
    spec : int or str
        A method spec.

    Returns
    -------
    str
    """
    text = str(spec)
    return f"m{text}" if text.isdigit() else text.rsplit(":", 1)[-1].rsplit(".", 1)[-1]


def _first_line(doc: str | None) -> str:
    return (doc or "").strip().split("\n", 1)[0].strip()
