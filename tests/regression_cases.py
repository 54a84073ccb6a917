"""Definition of the stored regression runs (shared by the test and the script that writes them).

Regenerate the references (only after an intended change of results, with the reason in the
commit message): ``PYTHONPATH=src python tests/regression_cases.py [case ...]`` (no case: all).
``python tests/regression_cases.py --verify`` runs every case on this machine and, where the
run is identical to its reference to the bit, adds this machine to the reference's
``fp_platforms_identical`` (the exact comparison then runs here too).

- ``ac_C_m0`` ... ``ac_C_m4``, ``internal_C_m4``, ``ac_C_m4_submodule``: the paper's sags with
  ``control.limiter = "fixed"`` (the per-phase limits without the headroom limiter);
  ``test_regression_bit_for_bit`` compares them exactly.
- ``internal_D_m4`` and ``internal_D_m4_vc_off``: Method 4 with the default (headroom) limiter,
  vertical control on and off, on an internal singular sag.
- ``ac_C_m5``, ``internal_D_m5``, ``internal_D_m4_submodule``, ``internal_D_m5_submodule``: the
  default configuration (headroom limiter) with Methods 4 and 5 on both arm models.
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
    # the default (headroom) limiter on an internal singular sag, vertical control on, off
    "internal_D_m4": ("internal_D", 4, "averaged", (), {}),
    "internal_D_m4_vc_off": ("internal_D", 4, "averaged", (), {"vertical_control": False}),
    # the default configuration: Methods 4 and 5, both arm models
    "ac_C_m5": ("ac_C", 5, "averaged", (), {}),
    "internal_D_m5": ("internal_D", 5, "averaged", (), {}),
    "internal_D_m4_submodule": ("internal_D", 4, "submodule", ("v_max", "v_min"), {}),
    "internal_D_m5_submodule": ("internal_D", 5, "submodule", ("v_max", "v_min"), {}),
}

#: Plant step, length and recording step of every regression run (s).
DT, T_END, REC_DT = 20e-6, 0.45, 1e-3
#: Rounding allowance of one plant step, in units of the double-precision epsilon: a
#: different order of the same floating-point operations (another CPU's vector width, fused
#: multiply-adds, another compiler) changes a sum of n terms by at most about n units in the
#: last place; the largest sums of a step (the controller's filters and matrix products, the
#: per-submodule arm sums are kept as accumulators) have fewer than 100 terms.
ULPS_PER_STEP = 100
#: Allowed difference of a stored signal from its reference on another machine, relative to the
#: signal's peak, derived a priori: the closed loop is stable (it does not amplify an earlier
#: error), so each of the T_END/DT steps adds at most ULPS_PER_STEP eps of the state's scale:
#: 100 x 2.2e-16 x 22500 = 5.0e-10. (Measured between an Intel Xeon and an AMD EPYC host:
#: 7.0e-12 at most; between AMD EPYC Zen 1 and Zen 5: identical.)
REL_TOL = ULPS_PER_STEP * 2.0 ** -52 * round(T_END / DT)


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
    s = paper_scenario(name, method, model, rec_dt=REC_DT)
    assert s.sim.dt == DT
    return s.with_(sim={"t_end": T_END, "rec_dt": REC_DT},
                   fault={"t_start": 0.1, "t_clear": 0.35}, control=control)


def run(case: str):
    ds = scenario(case).run().to_xarray()
    keep = ds[list(signals(case))]
    keep.attrs = {k: ds.attrs[k] for k in ("status", "tripped", "stop_time_s", "trip_cause")}
    return keep


def exact_here(ref) -> bool:
    """Whether this machine is one on which the reference is known to be reproduced exactly."""
    known = {ref.attrs.get("fp_platform", "not recorded"),
             *str(ref.attrs.get("fp_platforms_identical", "")).split(";")}
    return fp_platform() in known


def _write(case: str) -> None:
    ds = run(case)
    ds.attrs["fp_platform"] = fp_platform()
    enc = {v: {"zlib": True, "complevel": 4} for v in ds.data_vars}
    ds.to_netcdf(DATA / f"regression_{case}.nc", engine="h5netcdf", encoding=enc)
    print(case, ds.attrs["status"], ds.attrs["stop_time_s"])


def _verify(case: str) -> None:
    import numpy as np
    import xarray as xr

    path = DATA / f"regression_{case}.nc"
    ref = xr.load_dataset(path, engine="h5netcdf")
    new = run(case)
    same = all(new.attrs[k] == ref.attrs[k] for k in new.attrs) and all(
        np.array_equal(new[v].values, ref[v].values) for v in signals(case))
    here = fp_platform()
    print(case, "identical" if same else "differs", "on", here)
    if same and not exact_here(ref):
        known = [p for p in str(ref.attrs.get("fp_platforms_identical", "")).split(";") if p]
        ref.attrs["fp_platforms_identical"] = ";".join([*known, here])
        enc = {v: {"zlib": True, "complevel": 4} for v in ref.data_vars}
        ref.to_netcdf(path, engine="h5netcdf", encoding=enc)


if __name__ == "__main__":
    DATA.mkdir(exist_ok=True)
    verify = "--verify" in sys.argv[1:]
    for case in [c for c in sys.argv[1:] if c != "--verify"] or CASES:
        (_verify if verify else _write)(case)
