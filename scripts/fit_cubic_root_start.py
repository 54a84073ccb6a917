"""Fit the polynomial of ``mmcsim.refcalc.linalg3._cubic_root_h`` (docs/theory.md section 4).

h(s) in [1/2, 1/sqrt(3)] solves h^2 (3 + 2 s h) = 1 for s in [0, 1]; x = -1/2 - s h is then the
smallest root of 4x^3 - 3x = r with s = sqrt((1 - r)/2), i.e. cos(acos(r)/3 + 2 pi/3). h is
computed here by Newton's method in long double precision, fitted by least squares on Chebyshev
nodes with a polynomial in u = 2s - 1, and the largest error on a dense grid is printed.

Run:  python scripts/fit_cubic_root_start.py [--degree 11]
"""

from __future__ import annotations

import argparse

import numpy as np

LD = np.longdouble


def h_exact(s: np.ndarray) -> np.ndarray:
    """h(s) by Newton's method on h^2 (3 + 2 s h) - 1 in long double (converged)."""
    s = np.asarray(s, dtype=LD)
    h = np.full_like(s, LD(1) / np.sqrt(LD(3)))
    for _ in range(60):
        h = h - (h * h * (3 + 2 * s * h) - 1) / (6 * h * (1 + s * h))
    return h


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--degree", type=int, default=11)
    ap.add_argument("--nodes", type=int, default=400)
    args = ap.parse_args()
    k = np.arange(args.nodes)
    u = np.cos(np.pi * (k + 0.5) / args.nodes)
    c = np.polynomial.polynomial.polyfit(u, h_exact((u + 1) / 2).astype(float), args.degree)
    ss = np.linspace(0.0, 1.0, 200_001)
    err = np.abs(np.polynomial.polynomial.polyval(2 * ss - 1, c) - h_exact(ss).astype(float))
    print("coefficients (u^0 first):", repr(tuple(float(x) for x in c)))
    print(f"largest error on [0, 1]: {err.max():.2e}")


if __name__ == "__main__":
    main()
