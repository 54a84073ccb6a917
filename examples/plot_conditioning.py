r"""
Conditioning of Methods 0-4 across sag depth
============================================

For Bollen sag types C-G and retained voltage V in [0, 1] this plots, for every method, the
reciprocal condition number :math:`\sigma_{min}/\sigma_{max}` of the method's matrix (built
numerically from the vertical power identity by :func:`mmcsim.refcalc.method_matrix`). Values
at the float64 floor (~1e-16) mean an exactly singular matrix.

Top row, AC grid sags: :math:`U_g^\pm` from the Bollen sequence formulas (``background.md``
section 6), :math:`I_s^+ = \min(0.95/|U_g^+|, 1)` pu in phase with :math:`U_g^+` (rated active
current, limited to 1 pu), :math:`I_s^- = 0`, :math:`U_{diff} = U_g + Z_{eq} I_s` (KVL, Table II
impedances). The frame is the PLL frame (:math:`U_g^+` real).

Bottom row, internal sags: the *differential* voltages follow the Bollen formulas
(:math:`U_{diff}^- = U_{diff}^+` at V = 0 for C, E, G and :math:`-U_{diff}^+` for D, F), with
:math:`I_s^+ = 0.94` pu (the paper's internal type C current) and
:math:`U_g = U_{diff} - Z_{eq} I_s`; the common rotation of :math:`U_{diff}^\pm` is chosen so
that :math:`U_g^+` is real (PLL frame).

Where a 3x3 method's determinant changes sign between grid points, the exact root is found
(:func:`scipy.optimize.brentq`), added to the grid and labelled, so isolated singular points
are not hidden by the sampling.

From the shell::

    python examples/plot_conditioning.py            # docs/figures/conditioning.png
    python examples/plot_conditioning.py --short --out /tmp/c.png   # coarse grid

``--short`` uses 41 instead of 241 logarithmic grid points (the exact determinant roots are
still found and added); ``--out`` is the figure file (default: the documentation figure
``docs/figures/conditioning.png`` of this repository).
"""

# %%
# The operating points
# --------------------

import argparse
import math
from pathlib import Path

import matplotlib.pyplot as plt
import numpy as np
from scipy.optimize import brentq

from mmcsim.refcalc import matrix_diagnostics, method_matrix
from mmcsim.refcalc.compare import Z_ARM, Z_EQ

TYPES = ["C", "D", "E", "F", "G"]
FLOOR = 1e-17


def sag_sequences(kind: str, V: float) -> tuple[complex, complex]:
    return {
        "C": ((1 + V) / 2, (1 - V) / 2),
        "D": ((1 + V) / 2, -(1 - V) / 2),
        "E": ((1 + 2 * V) / 3, (1 - V) / 3),
        "F": ((1 + 2 * V) / 3, -(1 - V) / 3),
        "G": ((1 + 2 * V) / 3, (1 - V) / 3),
    }[kind]


def grid_sag_point(kind: str, V: float) -> dict:
    Up, Un = (complex(u) for u in sag_sequences(kind, V))
    Is_p = complex(min(0.95 / abs(Up), 1.0))
    return dict(Ug_p=Up, Ug_n=Un, Ud_p=Up + Z_EQ * Is_p, Ud_n=Un, Is_p=Is_p, Is_n=0j,
                Z_arm=Z_ARM)


def internal_sag_point(kind: str, V: float, Is_p: complex = 0.94 + 0j) -> dict:
    Dp, Dn = (complex(u) for u in sag_sequences(kind, V))
    delta = math.asin(max(-1.0, min(1.0, (Z_EQ * Is_p).imag / abs(Dp))))
    rot = complex(math.cos(delta), math.sin(delta))
    Ud_p, Ud_n = Dp * rot, Dn * rot
    return dict(Ug_p=Ud_p - Z_EQ * Is_p, Ug_n=Ud_n, Ud_p=Ud_p, Ud_n=Ud_n, Is_p=Is_p, Is_n=0j,
                Z_arm=Z_ARM)


# %%
# Singular points and condition numbers
# -------------------------------------


def det_roots(builder, kind: str, V: np.ndarray) -> list[float]:
    """Retained voltages where a 3x3 method's determinant changes sign (exactly singular)."""
    roots = []
    for m in (0, 2, 4):
        def f(v, m=m):
            return float(np.linalg.det(method_matrix(m, **builder(kind, float(v)))))

        d = np.array([f(v) for v in V])
        for i in np.nonzero(np.sign(d[1:]) * np.sign(d[:-1]) < 0)[0]:
            roots.append(brentq(f, V[i], V[i + 1], xtol=1e-15))
    return roots


def rcond_curves(builder, V: np.ndarray) -> dict[str, tuple[np.ndarray, np.ndarray, list]]:
    out = {}
    for kind in TYPES:
        roots = det_roots(builder, kind, V)
        Vk = np.unique(np.concatenate([V, roots]))
        arr = np.empty((5, Vk.size))
        for i, v in enumerate(Vk):
            op = builder(kind, float(v))
            for m in range(5):
                arr[m, i] = matrix_diagnostics(method_matrix(m, **op))["rcond"]
        out[kind] = (Vk, np.maximum(arr, FLOOR), roots)
    return out


# %%
# Options
# -------
ap = argparse.ArgumentParser(description="Conditioning of Methods 0-4 across sag depth.")
ap.add_argument("--short", action="store_true",
                help="coarser grid of retained voltages (41 instead of 241 points)")
ap.add_argument("--out", default=None,
                help="figure file (default: docs/figures/conditioning.png)")
args, _ = ap.parse_known_args()
if args.out is None:  # the documentation figure of this repository
    args.out = Path(__file__).resolve().parents[1] / "docs" / "figures" / "conditioning.png"

# %%
# The figure
# ----------
# V = 0 plus a logarithmic grid, to show how each method approaches its singularity.
V = np.concatenate([[0.0], np.geomspace(1e-6, 1.0, 41 if args.short else 241)])
rows = [("AC grid sag", rcond_curves(grid_sag_point, V)),
        ("internal sag (U_diff)", rcond_curves(internal_sag_point, V))]
styles = [dict(color="C3", lw=2.5), dict(color="C1", lw=1.5, ls="--"),
          dict(color="C0", lw=2.5), dict(color="C9", lw=1.5, ls="--"),
          dict(color="C2", lw=2.0)]
fig, axes = plt.subplots(2, 5, figsize=(16, 6.5), sharex=True, sharey=True)
for r, (title, curves) in enumerate(rows):
    for c, kind in enumerate(TYPES):
        ax = axes[r, c]
        Vk, rc, roots = curves[kind]
        for m in range(5):
            ax.semilogy(Vk, rc[m], label=f"Method {m}", **styles[m])
        for v in (r for r in roots if r > 1e-5):  # V = 0 itself is already on the grid
            ax.annotate(f"V={v:.4f}", (v, 3 * FLOOR), fontsize=7, rotation=90,
                        ha="right", va="bottom", color="0.3")
            print(f"{title}, type {kind}: a 3x3 determinant is exactly zero at V = {v:.6f}")
        ax.axhspan(FLOOR, 1e-10, color="0.85", zorder=0)
        ax.set_ylim(FLOOR / 3, 2)
        ax.set_xscale("symlog", linthresh=1e-6)
        ax.set_xlim(0.0, 1.0)
        ax.set_xticks([0, 1e-5, 1e-3, 1e-1, 1])
        ax.set_title(f"{title}, type {kind}", fontsize=10)
        ax.grid(True, which="major", alpha=0.3)
        if r == 1:
            ax.set_xlabel("retained voltage V (pu), symlog")
    axes[r, 0].set_ylabel("sigma_min / sigma_max")
axes[0, 0].text(1e-3, 3e-15, "singular", fontsize=9, color="0.4", ha="center")
axes[0, 4].legend(loc="center right", fontsize=8)
fig.suptitle("Conditioning of the AC additive current reference methods (grey: singular, "
             "rcond < 1e-10). Methods 0/1 (U_g) break at AC grid sags C-G with V = 0, "
             "Methods 2/3 (U_diff) at internal sags with V = 0;\nMethod 4 is regular at "
             "both, but its determinant crosses zero at one small V of the internal family "
             "(as does Method 0's): exact roots are added to the grid and labelled",
             fontsize=10)
fig.tight_layout()

# %%
# Save
# ----
path = Path(args.out)
path.parent.mkdir(parents=True, exist_ok=True)
fig.savefig(path, dpi=110)
print(f"wrote {path.name}")
