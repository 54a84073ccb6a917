"""The controller as the engine sees it: one bundle and one step call.

The engine calls :func:`control_step` every ``T_s`` with the measurement record and receives a
:data:`~mmcsim.control.signals.CONTROL_OUTPUT` record. Which controller runs is data
(:attr:`Controller.kind`), not a compiled-in choice, so the engine compiles once for both:

- ``PAPER``: the paper's controller (:mod:`mmcsim.control.controller`);
- ``OPENLOOP``: the phasor steady-state references (:mod:`mmcsim.control.openloop`), for plant
  tests and benchmarks.

A numba function taking another compiled function as an argument cannot be cached on disk;
a branch on the kind keeps the whole loop cacheable.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
from numba import njit

from mmcsim.control.controller import (
    CONTROLLER_PARAMS,
    CONTROLLER_STATE,
    ControlConfig,
    controller_initial_state,
    controller_params,
    controller_step,
    frt_table_array,
)
from mmcsim.control.openloop import openloop_step
from mmcsim.plant.params import MMCParams, OperatingPoint
from mmcsim.plant.steady import SteadyState

OPENLOOP = 0
PAPER = 1


class Controller(NamedTuple):
    """A controller for the engine.

    Attributes
    ----------
    kind : int
        :data:`PAPER` or :data:`OPENLOOP`.
    st : ndarray
        One-element :data:`~mmcsim.control.controller.CONTROLLER_STATE` record (modified by the
        run; zeros for the open loop).
    par : ndarray
        One-element :data:`~mmcsim.control.controller.CONTROLLER_PARAMS` record.
    frt : ndarray, shape (n, 3)
        Fault-ride-through current table.
    ol : ndarray
        Open-loop parameters (:func:`mmcsim.control.openloop.openloop_params`).
    """

    kind: int
    st: np.ndarray
    par: np.ndarray
    frt: np.ndarray
    ol: np.ndarray


def paper_controller(params: MMCParams, op: OperatingPoint, cc: ControlConfig,
                     ss: SteadyState, frt_table: np.ndarray | None = None,
                     delay_samples: int = 1) -> Controller:
    """The paper's controller started in the steady state ``ss``.

    Parameters
    ----------
    params : MMCParams
        Plant parameters.
    op : OperatingPoint
        Set-points.
    cc : ControlConfig
        Controller settings.
    ss : SteadyState
        Steady state of the operating point (presets the controller's states).
    frt_table : ndarray of shape (n, 3), optional
        Fault-ride-through current set-points (``GridSchedule.frt_table()``).
    delay_samples : int
        Computation delay of the engine in samples.

    Returns
    -------
    Controller
    """
    par = controller_params(params, op, cc, delay_samples)
    st = controller_initial_state(params, par, ss, cc)
    return Controller(PAPER, st, par, frt_table_array(frt_table), np.zeros(7))


def openloop_controller(cpar: np.ndarray) -> Controller:
    """The open-loop reference generator as a :class:`Controller`.

    Parameters
    ----------
    cpar : ndarray
        Parameters from :func:`mmcsim.control.openloop.openloop_params`.

    Returns
    -------
    Controller
    """
    return Controller(OPENLOOP, CONTROLLER_STATE.zeros(), CONTROLLER_PARAMS.zeros(),
                      frt_table_array(None), np.ascontiguousarray(cpar, dtype=np.float64))


@njit(cache=True, inline="always", _nrt=False)
def control_step(c, meas, t, out):
    """One controller sample: write ``out`` from ``meas`` at time ``t``.

    Parameters
    ----------
    c : Controller
        The controller (its state is advanced in place).
    meas : record
        :data:`~mmcsim.plant.signals.MEASUREMENTS`.
    t : float
        Time in s.
    out : record
        :data:`~mmcsim.control.signals.CONTROL_OUTPUT`.
    """
    if c.kind == OPENLOOP:
        openloop_step(c.ol, meas, t, out)
    else:
        controller_step(c.st[0], c.par[0], c.frt, meas, t, out)
