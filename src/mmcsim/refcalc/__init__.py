"""AC additive current reference calculation (paper Sections IV-V) and sequence tools."""

from mmcsim._jitcache import invalidate_stale as _invalidate_stale
from mmcsim.refcalc.method5 import (
    METHOD5_NAME,
    OUT5_SIZE,
    SCALE_PU,
    SCALE_SI,
    Method5Batch,
    Method5Result,
    method5_batch,
    method5_core,
    method5_core_prox,
    method5_matrix,
    method5_scale,
    proximal_weight,
    solve_method5,
)
from mmcsim.refcalc.sequences import (
    ALPHA,
    abc_to_seq,
    inst_to_phasor,
    phase_phasor,
    phasor_to_inst,
    seq_to_abc,
)
from mmcsim.refcalc.udiff0 import KI_PAPER, KP_PAPER, udiff0_bound, udiff0_estimate
from mmcsim.refcalc.vertical import (
    CLIP,
    OUT_SIZE,
    RCOND,
    ReferenceBatch,
    ReferenceResult,
    ac_additive_reference,
    ac_additive_reference_batch,
    ac_additive_reference_loop,
    delivered_power,
    matrix_diagnostics,
    method_matrix,
    solve_reference,
    undelivered_power,
    vertical_power_phase,
)
from mmcsim.refcalc.vertical import METHOD_NAMES as _PAPER_METHOD_NAMES

#: Every reference method: the paper's 0-4 (:mod:`mmcsim.refcalc.vertical`) and the joint
#: allocation 5 (:mod:`mmcsim.refcalc.method5`, not in the paper).
METHOD_NAMES = {**_PAPER_METHOD_NAMES, 5: METHOD5_NAME}

# numba keys a cached kernel on its own file only, and Method 5's kernel freezes constants and
# inlines helpers of other refcalc files: without a guard, an edit of method5_zero_phase's
# threshold leaves the cached kernel running the old value in a refcalc-only script. The
# engine's guard runs only when the engine is imported, so the library guards itself too (its
# own stamp, beside the refcalc caches).
_invalidate_stale(method5_core)

__all__ = [
    "METHOD5_NAME",
    "ALPHA",
    "abc_to_seq",
    "seq_to_abc",
    "phase_phasor",
    "phasor_to_inst",
    "inst_to_phasor",
    "CLIP",
    "METHOD_NAMES",
    "OUT_SIZE",
    "RCOND",
    "ReferenceBatch",
    "ReferenceResult",
    "ac_additive_reference",
    "ac_additive_reference_batch",
    "ac_additive_reference_loop",
    "delivered_power",
    "matrix_diagnostics",
    "method_matrix",
    "solve_reference",
    "undelivered_power",
    "vertical_power_phase",
    "KP_PAPER",
    "KI_PAPER",
    "udiff0_bound",
    "udiff0_estimate",
    "OUT5_SIZE",
    "SCALE_PU",
    "SCALE_SI",
    "Method5Batch",
    "Method5Result",
    "method5_batch",
    "method5_core",
    "method5_core_prox",
    "method5_matrix",
    "method5_scale",
    "proximal_weight",
    "solve_method5",
]
