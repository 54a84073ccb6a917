"""The plant's signals, declared once: what the converter shows to the controller and records.

:data:`PLANT_SIGNALS` declares every physical quantity of the plant that leaves the compiled
loop; :data:`MEASUREMENTS` is the subset the controller samples every ``T_s`` (the record
``meas`` the engine fills with :func:`mmcsim.plant.model.plant_measure`). Per-arm quantities
are ordered ``ua, ub, uc, la, lb, lc`` (:data:`ARM_NAMES`), per-phase ones ``a, b, c``.
:data:`SUBMODULE_SIGNALS` declares what the per-submodule recording (asked for with
``record_submodules``, :func:`mmcsim.sim.engine.run_engine`) holds of every submodule.
"""

from __future__ import annotations

from mmcsim.records import Record, Var

ARM_NAMES = ("ua", "ub", "uc", "la", "lb", "lc")
PHASE_NAMES = ("a", "b", "c")

PLANT_SIGNALS = Record("plant signals", [
    Var("t", "s", "time"),
    Var("u_g", "V", "grid phase voltage", (3,)),
    Var("i_s", "A", "grid current", (3,)),
    Var("i_arm", "A", "arm current", (6,)),
    Var("u_arm", "V", "inserted arm voltage", (6,)),
    Var("v_sum", "V", "arm capacitor voltage sum", (6,)),
    Var("v_max", "V", "highest submodule voltage (recorded: since the previous sample)", (6,)),
    Var("v_min", "V", "lowest submodule voltage (recorded: since the previous sample)", (6,)),
    Var("E_arm", "J", "arm energy", (6,)),
    Var("v_n", "V", "AC neutral potential"),
    Var("i_dc", "A", "DC current"),
    Var("u_dc", "V", "DC source voltage"),
], doc="physical quantities of the converter that leave the compiled loop")

MEASUREMENTS = PLANT_SIGNALS.pick(
    ("t", "u_g", "i_s", "i_arm", "v_sum", "v_max", "v_min", "E_arm", "i_dc", "u_dc"),
    "measurements", "what the controller samples every T_s (written by plant_measure)")

#: One submodule at one recorded row: the element type of the per-submodule recording, an
#: array of shape (rows, 6, N) (dimensions time, arm, submodule; submodule = its index in the
#: arm, the index of ``MMCParams.submodule_capacitances``) that the compiled loop fills at every
#: recorded row when a run asks for it (:func:`mmcsim.plant.model.plant_record`).
SUBMODULE_SIGNALS = Record("submodule signals", [
    Var("inserted", "", "1 if the submodule is inserted over the plant step from t, 0 if "
        "bypassed", dtype="i8"),
    Var("v_sm", "V", "submodule capacitor voltage"),
], doc="one submodule at one recorded row (per-submodule recording)")
