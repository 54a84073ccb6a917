"""Sweep benchmark: survival maps of >= 1000 arm-averaged 1.5 s runs on this machine.

Runs the built-in map studies (``mmcsim.sweep.study.preset_study``) with the default joblib
backend on all local cores: every run is an arm-averaged simulation of 1.5 simulated seconds
(fault at 0.5 s, cleared at 1.25 s, controller of the paper, protection on; a run that trips
stops early). Reports wall time, runs per minute, warm-up and per-run wall-time statistics
(``timing.csv``), outcome counts per method and the load average of the machine before and
after each study, writes ``benchmarks/results/sweep.json`` (after every study, so an
interrupted benchmark keeps the finished ones) and copies the map figures into
``--figures-dir`` (default ``docs/figures/``; sequence map; (V, phase) maps of types C, D).

Usage::

    PYTHONPATH=src python benchmarks/bench_sweep.py [--presets sequence bollen]
        [--resolution coarse fine dense] [--jobs 2] [--out /tmp/mmcsim_bench_sweep]
        [--figures-dir docs/figures] [--robustness N]

``--robustness N`` runs the robustness study of the paper's claims instead
(:func:`mmcsim.sweep.robustness.robustness_study`, N configurations of 52 arm-averaged 3 s runs).
"""

from __future__ import annotations

import argparse
import csv
import json
import os
import platform
import shutil
import statistics
import subprocess
import sys
import time
from pathlib import Path

import numba
import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "src"))

from mmcsim._machine import cpu_model  # noqa: E402
from mmcsim.studies.paper import TIMINGS  # noqa: E402
from mmcsim.sweep import load_results, run_sweep  # noqa: E402
from mmcsim.sweep.maps import make_maps  # noqa: E402
from mmcsim.sweep.robustness import robustness_study  # noqa: E402
from mmcsim.sweep.study import preset_study  # noqa: E402


def git_state() -> dict:
    def git(*a):
        return subprocess.run(["git", *a], cwd=ROOT, capture_output=True, text=True).stdout
    return {"commit": git("rev-parse", "HEAD").strip(),
            "dirty_simulator_files": sorted(
                line[3:] for line in git("status", "--porcelain", "src/mmcsim").splitlines()
                if not line[3:].startswith("src/mmcsim/sweep"))}


def bench_one(study, jobs: int, out: Path, fig_dir: Path) -> dict:
    folder = out / study.name
    if folder.exists():
        shutil.rmtree(folder)
    points = study.points()
    n_unique = len({p.run_id for p in points})
    print(f"{study.name}: {study.size} grid points, {n_unique} distinct runs "
          f"(axes {dict(zip(study.axes, study.shape, strict=True))})", flush=True)
    load_before = [round(x, 2) for x in os.getloadavg()]
    t0 = time.perf_counter()
    res = run_sweep(study, folder, backend="joblib", n_jobs=jobs)  # bar only on a terminal
    wall = time.perf_counter() - t0
    load_after = [round(x, 2) for x in os.getloadavg()]
    with (folder / "timing.csv").open() as fh:
        walls = [float(r["wall_s"]) for r in csv.DictReader(fh)]
    df = load_results(folder)
    counts = {}
    # the robustness study names its cells "scenario/m<method>"
    by = (df["control.method"] if "control.method" in df
          else df["set.cell"].astype(str).str.partition("/m")[2])
    for m, sub in df.groupby(by):
        vc = sub["outcome"].value_counts()
        counts[f"method_{m}"] = {k: int(v) for k, v in vc.items()}
    t_fig = time.perf_counter()
    figs = make_maps(folder) if study.name.startswith("map_") else []
    t_fig = time.perf_counter() - t_fig
    copied = []
    for f in figs:
        # docs keep the sequence map and the (V, phase) maps of types C and D
        if f.suffix == ".png" and not any(f"_{t}." in f.name for t in "EFG"):
            fig_dir.mkdir(parents=True, exist_ok=True)
            dst = fig_dir / f"sweep_{study.name}_{f.name}"
            shutil.copyfile(f, dst)
            copied.append(str(dst.relative_to(ROOT)) if dst.is_relative_to(ROOT) else str(dst))
    sim_s = (study.base.sim.t_end if study.name.startswith("map_")
             else TIMINGS["short"][2])
    out_d = {
        "study": study.name,
        "grid_points": study.size,
        "neg_ratio_values": len(study.axes["neg_ratio"]) if "neg_ratio" in study.axes else None,
        "runs": res.n_run,
        "failed": res.n_failed,
        "simulated_s_per_run": sim_s,
        "model": study.base.sim.model,
        "fault": {"t_start": study.base.fault.t_start, "t_clear": study.base.fault.t_clear}
        if study.name.startswith("map_") else "the paper's cells (short timing)",
        "backend": "joblib",
        "workers": jobs,
        "wall_s": round(wall, 2),
        "runs_per_min": round(60.0 * res.n_run / wall, 1),
        "run_wall_s": {"median": round(statistics.median(walls), 4),
                       "p90": round(float(np.percentile(walls, 90)), 4),
                       "max": round(max(walls), 4), "sum": round(sum(walls), 1)},
        "parallel_efficiency": round(sum(walls) / (jobs * wall), 3),
        "maps_wall_s": round(t_fig, 2),
        "loadavg_1_5_15_before": load_before,
        "loadavg_1_5_15_after": load_after,
        "outcomes": counts,
        "figures": copied,
    }
    print(json.dumps(out_d, indent=1), flush=True)
    return out_d


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--presets", nargs="+", default=["sequence", "bollen"])
    ap.add_argument("--resolution", nargs="+", default=["fine"],
                    choices=("coarse", "fine", "dense"))
    ap.add_argument("--jobs", type=int, default=os.cpu_count() or 2)
    ap.add_argument("--out", type=Path, default=Path("/tmp/mmcsim_bench_sweep"))
    ap.add_argument("--json", type=Path, default=ROOT / "benchmarks" / "results" / "sweep.json")
    ap.add_argument("--figures-dir", type=Path, default=ROOT / "docs" / "figures",
                    help="where the map figures are copied (default docs/figures)")
    ap.add_argument("--robustness", type=int, default=0, metavar="N",
                    help="instead of the maps: the robustness study of the paper's claims with "
                    "N configurations (200 in docs/reproduction.md; 52 runs each)")
    a = ap.parse_args()
    a.out.mkdir(parents=True, exist_ok=True)
    code = git_state()
    doc = {
        "machine": {"cpu_model": cpu_model(), "nproc": os.cpu_count(),
                    "affinity": len(os.sched_getaffinity(0)), "python": platform.python_version(),
                    "numpy": np.__version__, "numba": numba.__version__,
                    "platform": platform.platform()},
        "code": code,
        "benchmarks": [],
    }
    a.json.parent.mkdir(parents=True, exist_ok=True)
    from mmcsim.sweep.study import PRESETS
    if a.robustness:
        doc["benchmarks"].append(bench_one(robustness_study(a.robustness), a.jobs, a.out,
                                           a.figures_dir))
        a.json.write_text(json.dumps(doc, indent=1) + "\n")
        print(f"wrote {a.json}", flush=True)
        return
    for r in a.resolution:
        for p in a.presets:
            if r not in PRESETS[p]:  # "dense" is the 10,000-run sequence map only
                continue
            doc["benchmarks"].append(bench_one(preset_study(p, r), a.jobs, a.out,
                                               a.figures_dir))
            a.json.write_text(json.dumps(doc, indent=1) + "\n")
            print(f"wrote {a.json}", flush=True)


if __name__ == "__main__":
    main()
