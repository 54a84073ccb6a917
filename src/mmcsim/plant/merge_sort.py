"""Stable natural merge sort of an arm's positions by voltage (the balancing instant's sort).

Between two balancing instants the positions that shared an insertion history gained the same
voltage, so the previous order is a few ascending runs; merging them costs about N log2(runs).
A stable sort is unique, so the result is the element-wise stable merge's whatever the block
sizes. Used by :func:`mmcsim.plant.arms.arms_balance`; compiled with ``_nrt=False``, as the
whole plant.
"""

from __future__ import annotations

from numba import njit

from mmcsim.plant.arm_positions import _U


@njit(cache=True, inline="always", _nrt=False)
def _bisect(x, lo, hi, key, strict):
    """Smallest t in [lo, hi] with x[t] >= key (``strict``) or x[t] > key; x ascending.

    Every t < lo is below the key, and x[hi] is not (or hi is the end); x[hi] is not read.
    Each step is arithmetic on the comparison's 0 or 1, not a branch: the compiler makes it a
    conditional update, and the search mispredicts nothing but its loop exit.
    """
    n = hi - lo
    while n > 0:
        half = n >> 1
        xm = x[_U(lo + half)]
        c = int((xm < key) if strict else (xm <= key))
        lo += c * (half + 1)
        n = half - c * (2 * half + 1 - n)
    return lo


@njit(cache=True, inline="always", _nrt=False)
def _first_not_below(x, a, b, key, strict):
    """Smallest t in [a, b] with x[t] >= key (``strict``) or x[t] > key, x ascending on [a, b).

    An exponential search from a (probes a, a+1, a+3, a+7, ...: one mispredicted exit), then
    :func:`_bisect` of the bracket; b if every value is below.
    """
    lo = a  # every t < lo has x[t] below the key
    d = 1
    hi = b
    while True:
        p = lo + d - 1
        if p >= b:
            break
        xp = x[_U(p)]
        if (xp < key) if strict else (xp <= key):
            lo = p + 1
            d <<= 1
        else:
            hi = p
            break
    return _bisect(x, lo, hi, key, strict)


@njit(cache=True, inline="always", _nrt=False)
def _move(dx, dix, o, sx, six, s, n):
    """Copy n (value, index) pairs from (sx, six)[s:] to (dx, dix)[o:].

    In ascending order, so a move to the left within one array is safe.
    """
    for k in range(n):
        dx[_U(o + k)] = sx[_U(s + k)]
        dix[_U(o + k)] = six[_U(s + k)]


@njit(cache=True, _nrt=False)
def _merge(x, ix, lo, mid, hi, tx, ti):
    """Stable in-place merge of the ascending runs [lo, mid) and [mid, hi) of (x, ix).

    The head of the left run that is <= the right run's first value and the tail of the right
    run that is >= the left run's last value are already in place (binary searches); of the
    rest, the left run is copied to the scratch and merged back (ties: left first) by blocks:
    submodules that shared an insertion history have gained the same voltage, so the merged
    order alternates between the runs a few times only (about 6 times per arm at N = 433);
    each block's end is found by :func:`_first_not_below` and the block copied whole. (An
    element-wise merge compares and branches per element; an earlier block merge whose binary
    searches branched mispredicted twice as many branches and was slower,
    ``docs/benchmarks.md``.) The result is the element-wise stable merge's, which is unique.
    """
    # the trims search long ranges, where a branch's speculation beats the dependent chain of
    # conditional updates (measured): plain binary searches
    xm = x[_U(mid)]
    a = lo
    b = mid
    while a < b:  # first left value > x[mid]
        c = (a + b) >> 1
        if x[_U(c)] <= xm:
            a = c + 1
        else:
            b = c
    lo = a
    if lo == mid:
        return
    xl = x[_U(mid - 1)]
    a = mid
    b = hi
    while a < b:  # first right value >= x[mid - 1]
        c = (a + b) >> 1
        if x[_U(c)] < xl:
            a = c + 1
        else:
            b = c
    hi = a
    nl = mid - lo
    _move(tx, ti, 0, x, ix, lo, nl)
    i = 0
    r = mid
    o = lo  # o + (nl - i) == r throughout: the left values still to place fill the gap
    while True:
        # the right values below the next left value go first (ties: left first)
        # (each block is non-empty by the trims; max() keeps the loop finite should a NaN
        # make the comparisons inconsistent)
        e = max(_first_not_below(x, r, hi, tx[_U(i)], True), r + 1)
        _move(x, ix, o, x, ix, r, e - r)
        o += e - r
        r = e
        if r == hi:
            break
        # then the left values up to the next right value
        e = max(_first_not_below(tx, i, nl, x[_U(r)], False), i + 1)
        _move(x, ix, o, tx, ti, i, e - i)
        o += e - i
        i = e
        if i == nl:  # the rest of the right run is in place
            break
    _move(x, ix, o, tx, ti, i, nl - i)


@njit(cache=True, _nrt=False)
def _merge_runs(x, ix, tx, ti, runs, nr):
    """Merge the ``nr`` ascending runs ``runs[0] .. runs[nr]`` of (x, ix), pairwise, stably."""
    n = x.shape[0]
    while nr > 1:
        w = 0
        r = 0
        while r < nr:
            lo = runs[_U(r)]
            if r + 1 < nr:
                _merge(x, ix, lo, runs[_U(r + 1)], runs[_U(r + 2)], tx, ti)
                r += 2
            else:
                r += 1
            runs[w] = lo
            w += 1
        runs[w] = n
        nr = w


@njit(cache=True, _nrt=False)
def natural_merge_sort(x, ix, tx, ti, runs):
    """Stable sort of the positions (x, ix) by x, merging the ascending runs already present.

    Between two balancing instants every run of positions that shared an insertion history
    gained the same voltage (equal capacitances), so the previous order splits into a few
    ascending runs and the sort costs about N log2(runs) instead of N log2(N). A stable sort
    is unique: ties keep their previous order. (:func:`arms_balance` finds the runs in the
    pass of its rebase and calls :func:`_merge_runs` directly.)

    Parameters
    ----------
    x : ndarray, shape (N,)
        Sort keys (the voltages of one arm by position), permuted in place.
    ix : ndarray of int64, shape (N,)
        Submodule index of each position, permuted with ``x``.
    tx, ti : ndarray, shape (N,)
        Scratch.
    runs : ndarray of int64, shape (N + 2,)
        Scratch.
    """
    n = x.shape[0]
    nr = 0
    runs[0] = 0
    for a in range(1, n):
        if x[_U(a)] < x[_U(a - 1)]:
            nr += 1
            runs[_U(nr)] = a
    nr += 1
    runs[_U(nr)] = n
    _merge_runs(x, ix, tx, ti, runs, nr)
