"""Reference methods: the interface every method implements, the built-ins, and finding one.

A reference method turns the vertical power requests of the energy loops into the AC additive
current references (``docs/methods.md``, "Write your own reference method"). The built-ins are
the paper's Methods 0-4 (:mod:`mmcsim.methods.paper`) and the joint allocation, Method 5
(:mod:`mmcsim.methods.joint`); any other method is a function in any importable module,
selected by its import path (``--method package.module:function``) or given as an object in
Python (``mmcsim.run("ac_C", method=fn)``).

- :mod:`~mmcsim.methods.interface`: :data:`METHOD_INPUT`, :data:`METHOD_OUTPUT`, the kernel
  signature, :class:`ReferenceMethod` and the :func:`reference_method` decorator;
- :mod:`~mmcsim.methods.registry`: :func:`resolve_method`, :func:`method_spec`,
  :func:`builtin_methods`;
- :mod:`~mmcsim.methods.compiled`: the compiled kernel as the loop holds it, and a checked
  call from Python (:func:`call_method`).
"""

from mmcsim.methods.compiled import MethodError, call_method, method_pointer
from mmcsim.methods.interface import (
    METHOD_INPUT,
    METHOD_OUTPUT,
    OPTIONAL_OUTPUTS,
    SIGNATURE,
    MethodContext,
    ReferenceMethod,
    reference_method,
    state_matrix,
)
from mmcsim.methods.registry import (
    builtin_methods,
    method_key,
    method_label,
    method_spec,
    resolve_method,
)

__all__ = ["METHOD_INPUT", "METHOD_OUTPUT", "OPTIONAL_OUTPUTS", "SIGNATURE", "MethodContext",
           "MethodError", "ReferenceMethod", "builtin_methods", "call_method", "method_key",
           "method_label", "method_pointer", "method_spec", "reference_method", "resolve_method",
           "state_matrix"]
