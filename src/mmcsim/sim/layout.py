"""Fixed array layouts shared by the compiled engine, the controllers and the results.

The engine and the controller exchange two float64 vectors every control period:

- ``meas`` (engine -> controller), layout :data:`MEAS`;
- ``out`` (controller -> engine): ``out[0:6]`` arm voltage references (upper a, b, c, lower a,
  b, c, in V), ``out[6]`` trip flag (1.0 = trip), ``out[7]`` trip cause code, ``out[8:]``
  signals the controller wants recorded (names given by the controller).
"""

from __future__ import annotations

ARM_NAMES = ("ua", "ub", "uc", "la", "lb", "lc")
PHASE_NAMES = ("a", "b", "c")

# measurement vector layout: name -> (start, length)
MEAS = {
    "t": (0, 1),
    "u_g": (1, 3),
    "i_s": (4, 3),
    "i_arm": (7, 6),
    "v_sum": (13, 6),
    "v_max": (19, 6),
    "v_min": (25, 6),
    "E_arm": (31, 6),
    "i_dc": (37, 1),
    "u_dc": (38, 1),
}
N_MEAS = 39

OUT_UREF = 0
OUT_TRIP = 6
OUT_CAUSE = 7
OUT_REC = 8

#: Trip cause codes written by controllers into ``out[7]``; 0 = none.
TRIP_CAUSES = {
    0: "",
    1: "submodule capacitor overvoltage",
    2: "arm capacitor under-voltage",
    3: "arm overcurrent",
    4: "sustained overmodulation",
    5: "AC overcurrent",
}

#: Engine status codes.
STATUS = {0: "completed", 2: "tripped", 3: "numerical or physical bound violated"}

# recorded plant signals: name -> (start, length); the controller's signals follow.
REC_PLANT = {
    "t": (0, 1),
    "u_g": (1, 3),
    "i_s": (4, 3),
    "i_arm": (7, 6),
    "u_arm": (13, 6),
    "v_sum": (19, 6),
    "v_max": (25, 6),
    "v_min": (31, 6),
    "E_arm": (37, 6),
    "v_n": (43, 1),
    "i_dc": (44, 1),
    "u_ref": (45, 6),
}
N_REC_PLANT = 51
