"""Settings shared by every test module."""

from __future__ import annotations

from hypothesis import HealthCheck, settings

# Property tests are judged by what they find, never by how fast an example runs: hypothesis's
# default deadline (200 ms per example) and its too_slow health check fail on a loaded machine,
# and the first example of a test may compile numba code. Both are off for every test; a test
# may still tighten its own settings.
settings.register_profile("mmcsim", deadline=None,
                          suppress_health_check=[HealthCheck.too_slow])
settings.load_profile("mmcsim")
