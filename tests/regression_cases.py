"""Definition of the stored regression runs (shared by the test and the script that writes them).

Regenerate the references (only after an intended change of results, with the reason in the
commit message): ``PYTHONPATH=src python tests/regression_cases.py [case ...]`` (no case: all).

- ``ac_C_m0`` ... ``ac_C_m4``: AC-grid singular C per method with the limiter of before issue 14
  (``control.limiter = "fixed"``); their references were written before the limiter existed, so
  they prove that ``"fixed"`` reproduces that behaviour (``test_fixed_limiter_bit_for_bit``
  compares them exactly, on the kind of machine that wrote them: see :func:`fp_platform`).
- ``internal_D_m4`` and ``internal_D_m4_vc_off``: the mechanism of issue 14 with the default
  (headroom) limiter, vertical control on and off.
"""

from __future__ import annotations

import platform
import sys
from pathlib import Path

from mmcsim.studies.paper import paper_scenario

DATA = Path(__file__).parent / "data"
SIGNALS = ("E_ul_f", "E_ab_f", "E_ac_f", "i_arm", "v_sum", "U0dc", "I_dc_ref")
#: case -> (paper scenario, method, arm model, signals stored besides SIGNALS, control overrides)
CASES = {
    **{f"ac_C_m{m}": ("ac_C", m, "averaged", (), {"limiter": "fixed"}) for m in range(5)},
    # internal singular sag: the grid current follows the scenario's FRT set-point
    "internal_C_m4": ("internal_C", 4, "averaged", ("i_s", "I_s_ref_re", "I_s_ref_im"),
                      {"limiter": "fixed"}),
    # per-submodule model (NLC, sorting): highest and lowest submodule voltage per arm
    "ac_C_m4_submodule": ("ac_C", 4, "submodule", ("v_max", "v_min"), {"limiter": "fixed"}),
    # the mechanism of issue 14 with the default (headroom) limiter, vertical control on, off
    "internal_D_m4": ("internal_D", 4, "averaged", (), {}),
    "internal_D_m4_vc_off": ("internal_D", 4, "averaged", (), {"vertical_control": False}),
}


def fp_platform() -> str:
    """What the last bits of a run depend on besides the code: CPU, compile target, libraries.

    The compiled loop's rounding differs between CPUs (the references written on an Intel Xeon
    host differ on an AMD EPYC, Zen 1, host by up to 7.0e-12 of a signal's peak after 0.45 s,
    with the same statuses and stop times; the first difference is within the first
    millisecond), so an exact comparison is only meaningful on the machine kind that wrote
    the references. Stored with each reference as the attribute ``fp_platform``.
    """
    import llvmlite.binding as llvm
    import numba
    import numpy

    from mmcsim._machine import cpu_model

    cpu = cpu_model()
    libc = "-".join(platform.libc_ver())
    return (f"{cpu} ({llvm.get_host_cpu_name()}), {platform.machine()}, {libc}, "
            f"numpy {numpy.__version__}, numba {numba.__version__}")


def signals(case: str) -> tuple[str, ...]:
    return SIGNALS + CASES[case][3]


def scenario(case: str):
    name, method, model, _, control = CASES[case]
    s = paper_scenario(name, method, model, rec_dt=1e-3)
    return s.with_(sim={"t_end": 0.45}, fault={"t_start": 0.1, "t_clear": 0.35},
                   control=control)


def run(case: str):
    ds = scenario(case).run().to_xarray()
    keep = ds[list(signals(case))]
    keep.attrs = {k: ds.attrs[k] for k in ("status", "tripped", "stop_time_s", "trip_cause")}
    return keep


if __name__ == "__main__":
    DATA.mkdir(exist_ok=True)
    for case in sys.argv[1:] or CASES:
        ds = run(case)
        ds.attrs["fp_platform"] = fp_platform()
        enc = {v: {"zlib": True, "complevel": 4} for v in ds.data_vars}
        ds.to_netcdf(DATA / f"regression_{case}.nc", engine="h5netcdf", encoding=enc)
        print(case, ds.attrs["status"], ds.attrs["stop_time_s"])
