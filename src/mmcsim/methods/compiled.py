"""A method's kernel compiled for the interface, and a checked call of it from Python.

The compiled loop holds a method as the address of its compiled C wrapper (an integer,
:attr:`MethodPointer.address`) and calls it with :func:`call_method_at`: the loop is compiled
once for every method, and a method compiles on its first use and loads from numba's cache
after (``cache=True``; a changed source file recompiles). An address costs nothing to pass
into the compiled loop; numba's first-class function objects, the other way to hold a function
of a fixed signature, are unboxed at every call of the loop through a pickled copy of their
signature, which measured 1.4 ms per call for this interface's records (6 % of a 1.5 s
arm-averaged run, and once per progress chunk of a longer one).
"""

from __future__ import annotations

import time

import numba
import numpy as np
from llvmlite import ir
from numba import njit, types

# numba's first-class function support takes the address of a dispatcher's compiled
# C wrapper through this helper (numba is pinned to 0.68.x in pyproject.toml)
from numba.experimental.function_type import _get_wrapper_address
from numba.extending import intrinsic

from mmcsim.methods.interface import (
    FUNCTION_TYPE,
    METHOD_INPUT,
    METHOD_OUTPUT,
    OPTIONAL_OUTPUTS,
    SIGNATURE,
    ReferenceMethod,
)

#: Guard cells written around a probed method's ``state`` and ``par`` to detect writes outside
#: them.
GUARD = 64
_CANARY = -7.7e307

_POINTERS: dict[tuple[int, int], MethodPointer] = {}
#: The method behind each address handed to the compiled loop (for messages).
_BY_ADDRESS: dict[int, ReferenceMethod] = {}
_BOUNDS_CHECKED: dict[tuple[int, int], tuple] = {}


class MethodError(ValueError):
    """A reference method cannot be used: not compilable, wrong interface, non-finite output."""


class MethodPointer(types.WrapperAddressProtocol):
    """A method's compiled kernel, by the address the compiled loop calls.

    It is a numba wrapper-address object too, so it can be given where numba expects a
    first-class function of :data:`SIGNATURE`.

    Parameters
    ----------
    method : ReferenceMethod
        The method.
    kernel : numba dispatcher, optional
        The kernel to call (:meth:`ReferenceMethod.kernel_at`; default ``method.kernel``),
        compiled for :data:`SIGNATURE` here (or loaded from the cache).

    Raises
    ------
    MethodError
        If numba cannot compile the kernel for the interface.
    """

    def __init__(self, method: ReferenceMethod, kernel=None) -> None:
        self.method = method
        self.kernel = method.kernel if kernel is None else kernel
        try:
            self.kernel.compile(SIGNATURE.args)
        except Exception as exc:  # noqa: BLE001 - every compile failure is the method's
            raise MethodError(
                f"reference method {method.name!r} does not compile for the interface "
                f"kernel(inp, par, state, out) (docs/methods.md): {type(exc).__name__}: "
                f"{_first_lines(exc)}") from None
        #: Address of the compiled kernel's C wrapper (what :func:`call_method_at` calls).
        self.address = int(_get_wrapper_address(self.kernel, SIGNATURE))
        _BY_ADDRESS[self.address] = method

    def __wrapper_address__(self) -> int:
        return self.address

    def signature(self):
        """The numba signature (:data:`SIGNATURE`)."""
        return SIGNATURE


@njit(cache=True, _nrt=False)
def _idle_kernel(inp, par, state, out):
    pass


#: A method that does nothing, for controllers that never call one (the open loop).
IDLE = ReferenceMethod("idle", _idle_kernel, description="does nothing (open loop)")


def method_pointer(method: ReferenceMethod, par: np.ndarray | None = None) -> MethodPointer:
    """The compiled kernel of a method, once per process.

    Parameters
    ----------
    method : ReferenceMethod
        The method.
    par : ndarray, optional
        Its constants for a run: the kernel is the one that runs with them
        (:meth:`ReferenceMethod.kernel_at`).

    Returns
    -------
    MethodPointer
    """
    kernel = method.kernel_at(par)
    key = (id(method), id(kernel))
    p = _POINTERS.get(key)
    if p is None or p.method is not method or p.kernel is not kernel:
        p = MethodPointer(method, kernel)
        _POINTERS[key] = p
    return p


def method_at(address: int) -> ReferenceMethod | None:
    """The method whose compiled kernel is at ``address`` (None if unknown).

    Parameters
    ----------
    address : int
        :attr:`MethodPointer.address`.

    Returns
    -------
    ReferenceMethod or None
    """
    return _BY_ADDRESS.get(int(address))


@intrinsic
def call_method_at(typingctx, address, inp, par, state, out):
    """Call the method kernel whose C wrapper is at ``address`` (compiled code only).

    ``kernel(inp, par, state, out)`` of :data:`SIGNATURE`: the arguments are passed as the
    kernel's C wrapper takes them (records by pointer, arrays as their structs), exactly as a
    call through a numba first-class function of that signature.

    Parameters
    ----------
    address : int
        :attr:`MethodPointer.address` (an ``int64``).
    inp, par, state, out
        The kernel's arguments.
    """
    sig = types.void(address, inp, par, state, out)

    def codegen(context, builder, signature, args):
        dmm = context.data_model_manager
        fnty = ir.FunctionType(dmm.lookup(types.void).get_value_type(),
                               [dmm.lookup(t).get_value_type() for t in signature.args[1:]])
        fn = builder.inttoptr(args[0], fnty.as_pointer())
        builder.call(fn, args[1:])
        return context.get_dummy_value()

    return sig, codegen


@njit(cache=True, _nrt=False)
def _call(address, inp, par, state, out):
    call_method_at(address, inp, par, state, out)


@njit(cache=True, _nrt=False)
def _call_all(address, inputs, par, state, out):
    for i in range(inputs.shape[0]):
        call_method_at(address, inputs[i], par, state, out)


def time_calls(method: ReferenceMethod, inputs: np.ndarray, par: np.ndarray) -> float:
    """Wall time of one call of a method's kernel over a batch of inputs, in s.

    The calls go through the same function pointer as in the controller; the state carries
    from one input to the next.

    Parameters
    ----------
    method : ReferenceMethod
        The method.
    inputs : ndarray
        Records of :data:`METHOD_INPUT`.
    par : ndarray
        The method's constants.

    Returns
    -------
    float
        Seconds per call (one batch; take the best of several for a figure).
    """
    ptr = method_pointer(method, par)
    state = np.zeros(method.state_size)
    out = METHOD_OUTPUT.zeros()
    _call_all(ptr.address, inputs[:1], par, state, out[0])  # compiled and warm
    t0 = time.perf_counter()
    _call_all(ptr.address, inputs, par, state, out[0])
    return (time.perf_counter() - t0) / max(inputs.shape[0], 1)


def _bounds_checked(method: ReferenceMethod, kernel):
    """A bounds-checked copy (not cached) of the method's kernel ``kernel``, or None (built-ins)."""
    key = (id(method), id(kernel))
    hit = _BOUNDS_CHECKED.get(key)
    if hit is not None and hit[0] is method and hit[1] is kernel:
        return hit[2]
    py = getattr(kernel, "py_func", None)
    k = None
    if py is not None and method.builtin is None:
        k = numba.njit(boundscheck=True, error_model="numpy")(py)
    _BOUNDS_CHECKED[key] = (method, kernel, k)
    return k


def call_method(method: ReferenceMethod, inp: np.ndarray, par: np.ndarray,
                state: np.ndarray) -> np.ndarray:
    """One checked call of a method from Python, through the same function pointer as the loop.

    ``state`` is advanced in place. The call runs with guard cells around ``par`` and
    ``state``; a write into them, or a non-finite output the controller reads, raises.

    Parameters
    ----------
    method : ReferenceMethod
        The method.
    inp : ndarray
        One-element :data:`METHOD_INPUT` array.
    par : ndarray
        The method's constants.
    state : ndarray
        Its state (``method.state_size`` entries).

    Returns
    -------
    ndarray
        One-element :data:`METHOD_OUTPUT` array.

    Raises
    ------
    MethodError
        On a write outside ``par`` or ``state`` or a non-finite output.
    """
    ptr = method_pointer(method, par)
    checked = _bounds_checked(method, ptr.kernel)
    if checked is not None:
        # the user's kernel once more with numba's bounds checks, on copies of its arrays:
        # an index outside an array (a state, par or output field too short) is an error
        try:
            checked(inp.copy()[0], par.copy(), state.copy(), METHOD_OUTPUT.zeros()[0])
        except IndexError as exc:
            raise MethodError(
                f"reference method {method.name!r} indexes outside an array ({exc}): check "
                "its state_size and the sizes of the output fields (METHOD_OUTPUT)") from None
    n_par, n_st = par.size, state.size
    pbuf = np.full(n_par + 2 * GUARD, _CANARY)
    sbuf = np.full(n_st + 2 * GUARD, _CANARY)
    pbuf[GUARD:GUARD + n_par] = par
    sbuf[GUARD:GUARD + n_st] = state
    out = METHOD_OUTPUT.zeros()
    _call(ptr.address, inp[0], pbuf[GUARD:GUARD + n_par], sbuf[GUARD:GUARD + n_st], out[0])
    for what, buf, n in (("par", pbuf, n_par), ("state", sbuf, n_st)):
        if np.any(buf[:GUARD] != _CANARY) or np.any(buf[GUARD + n:] != _CANARY):
            raise MethodError(
                f"reference method {method.name!r} wrote outside its {what} array of {n} "
                f"entries" + (" (declare a larger state_size)" if what == "state" else ""))
    state[...] = sbuf[GUARD:GUARD + n_st]
    bad = nonfinite_outputs(out[0], method.sets)
    if bad:
        raise MethodError(f"reference method {method.name!r} returned a non-finite "
                          f"{', '.join(bad)}")
    return out


def read_outputs(sets: tuple[str, ...]) -> tuple[str, ...]:
    """The output fields the controller reads from a method that sets ``sets``.

    Parameters
    ----------
    sets : tuple of str
        Which of :data:`OPTIONAL_OUTPUTS` the method sets.

    Returns
    -------
    tuple of str
    """
    return tuple(n for n in METHOD_OUTPUT.names if n not in OPTIONAL_OUTPUTS or n in sets)


def nonfinite_outputs(out, sets: tuple[str, ...]) -> list[str]:
    """Names of the outputs the controller reads that are NaN or infinite.

    Parameters
    ----------
    out : numpy.void
        A :data:`METHOD_OUTPUT` record.
    sets : tuple of str
        Which optional outputs the method sets.

    Returns
    -------
    list of str
    """
    return [n for n in read_outputs(sets) if not np.all(np.isfinite(out[n]))]


def describe_record(rec, limit: int = 12) -> str:
    """A one-line ``name=value`` text of a record's fields (for error messages).

    Parameters
    ----------
    rec : numpy.void
        A record of :data:`METHOD_INPUT` or :data:`METHOD_OUTPUT`.
    limit : int
        Most fields shown.

    Returns
    -------
    str
    """
    parts = []
    for name in rec.dtype.names[:limit]:
        v = np.asarray(rec[name])
        parts.append(f"{name}={np.array2string(v, precision=4, separator=',')}"
                     if v.ndim else f"{name}={v.item():.6g}")
    return ", ".join(parts)


def _first_lines(exc: BaseException, n: int = 3) -> str:
    lines = [ln.strip() for ln in str(exc).strip().splitlines() if ln.strip()]
    text = " ".join(lines[:n])
    return text if len(text) <= 400 else text[:397] + "..."


__all__ = ["FUNCTION_TYPE", "IDLE", "METHOD_INPUT", "MethodError", "MethodPointer", "call_method",
           "call_method_at", "describe_record", "method_at", "method_pointer",
           "nonfinite_outputs", "read_outputs", "time_calls"]
