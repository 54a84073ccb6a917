"""Resampled signals in chunks, so the exports stream whatever their size.

:func:`resampled_chunks` yields exactly the samples :func:`mmcsim.io.signals.resample` returns
(same time base, same linear interpolation, value for value), a block of samples at a time,
so that an export at a high ``--rate`` never holds more than one block in memory.
"""

from __future__ import annotations

import math
from collections.abc import Iterator

import numpy as np

from mmcsim._text import shown
from mmcsim.io.dataset import check_time

#: Samples per block of the streamed exports.
CHUNK = 65536


def check_rate(rate: float | None) -> None:
    """Refuse a sample rate that is not a finite number > 0 Hz (None is allowed).

    Parameters
    ----------
    rate : float or None
        The rate in Hz.

    Raises
    ------
    ValueError
        ``parameter 'rate' = ... is not allowed``.
    """
    if rate is None:
        return
    if isinstance(rate, bool) or not isinstance(rate, (int, float)) or not (
            math.isfinite(rate) and rate > 0):
        raise ValueError(f"parameter 'rate' = {shown(rate)} is not allowed: must be a number > 0 "
                         "Hz")


def n_resampled(t: np.ndarray, rate: float | None) -> int:
    """Number of samples of :func:`resampled_chunks` (as ``resample`` computes it).

    Parameters
    ----------
    t : ndarray
        Recorded times, s.
    rate : float or None
        Rate in Hz (None: the recorded samples).

    Returns
    -------
    int

    Raises
    ------
    ValueError
        A time axis that does not increase strictly (:func:`mmcsim.io.dataset.check_time`;
        exports write a sample rate and time stamps from it) or a bad rate.
    """
    check_time(t, "the result")
    if rate is None or t.size < 2:
        return int(t.size)
    check_rate(rate)
    return int(np.floor((t[-1] - t[0]) * rate * (1 + 1e-12))) + 1


def resampled_chunks(t: np.ndarray, values: np.ndarray, rate: float | None,
                     chunk: int = CHUNK) -> Iterator[tuple[int, np.ndarray, np.ndarray]]:
    """Yield ``(first_index, times, values)`` blocks of the resampled channels.

    Parameters
    ----------
    t : ndarray, shape (n,)
        Recorded times, s.
    values : ndarray, shape (n_channels, n)
        Recorded samples.
    rate : float or None
        Rate in Hz (linear interpolation, no anti-alias filter); None: the recorded samples.
    chunk : int
        Samples per block.

    Yields
    ------
    (int, ndarray, ndarray)
        Index of the block's first sample, its times ``(m,)`` and values
        ``(n_channels, m)``.
    """
    t = np.asarray(t, float)
    values = np.atleast_2d(np.asarray(values, float))
    n = n_resampled(t, rate)
    for i0 in range(0, n, chunk):
        i1 = min(n, i0 + chunk)
        if rate is None or t.size < 2:
            yield i0, t[i0:i1], values[:, i0:i1]
        else:
            tn = t[0] + np.arange(i0, i1) / rate
            yield i0, tn, np.vstack([np.interp(tn, t, v) for v in values])
