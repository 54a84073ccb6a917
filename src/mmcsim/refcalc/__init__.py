"""AC additive current reference calculation (paper Sections IV-V) and sequence tools."""

from mmcsim.refcalc.sequences import (
    ALPHA,
    abc_to_seq,
    inst_to_phasor,
    phase_phasor,
    phasor_to_inst,
    seq_to_abc,
)

__all__ = [
    "ALPHA",
    "abc_to_seq",
    "seq_to_abc",
    "phase_phasor",
    "phasor_to_inst",
    "inst_to_phasor",
]
