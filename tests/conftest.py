"""Settings shared by every test module."""

from __future__ import annotations

import shutil
from pathlib import Path

import pytest
from hypothesis import HealthCheck, settings

# Property tests are judged by what they find, never by how fast an example runs: hypothesis's
# default deadline (200 ms per example) and its too_slow health check fail on a loaded machine,
# and the first example of a test may compile numba code. Both are off for every test; a test
# may still tighten its own settings.
settings.register_profile("mmcsim", deadline=None,
                          suppress_health_check=[HealthCheck.too_slow])
settings.load_profile("mmcsim")


#: The short default case the input tests read: AC-grid singular sag C, Method 4, averaged
#: model, fault 0.02-0.04 s, 0.06 s.
SHORT_RUN = ("--set", "sim.t_end=0.06", "--set", "fault.t_start=0.02", "--set",
             "fault.t_clear=0.04")


@pytest.fixture(scope="session")
def short_run_folder(tmp_path_factory) -> Path:
    """``mmcsim run`` of :data:`SHORT_RUN` (no figure), simulated once per test session."""
    from mmcsim import cli

    out = tmp_path_factory.mktemp("short_run") / "case"
    assert cli.main(["run", "ac_C", *SHORT_RUN, "--out", str(out), "-q", "--no-figure"]) == 0
    return out


@pytest.fixture(scope="module")
def result(short_run_folder, tmp_path_factory) -> Path:
    """The ``result.nc`` of the shared short run, in a folder of the test module's own.

    Commands that write next to their input (``mmcsim export``, ``plot``) then write into
    that copy, so no module sees another's files.
    """
    out = tmp_path_factory.mktemp("res") / "case"
    shutil.copytree(short_run_folder, out)
    return out / "result.nc"
