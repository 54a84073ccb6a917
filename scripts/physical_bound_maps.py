"""The physical balance bound on the survival maps: simulations, bound tables, maps, checks.

Stages (each resumable; the sweeps skip finished runs, the bound tables finished sags):

    PYTHONPATH=src python scripts/physical_bound_maps.py sims  --out RUNS [--jobs 2]
    PYTHONPATH=src python scripts/physical_bound_maps.py bound --out RUNS [--jobs 1]
    PYTHONPATH=src python scripts/physical_bound_maps.py maps  --out RUNS [--docs]
    PYTHONPATH=src python scripts/physical_bound_maps.py report --out RUNS

``sims``: the dense sequence map (Methods 0-5, |U+| = 0.5 pu, the paper's internal-singular FRT
current), the fine Bollen map, and both with the vertical loops off (Method 4's controller
with ``control.vertical_control = false``). ``bound``: the bound table of every sweep folder
(``mmcsim.sweep.bound``: all degrees of freedom, those of Methods 0-5, DC currents only).
``maps``: the survival maps with the bound drawn (``--docs``: also copied to docs/figures).
``report``: survivable counts, each method's fraction, the consistency classes (markdown on
stdout, CSV in RUNS).
"""

from __future__ import annotations

import argparse
import shutil
import sys
from pathlib import Path

STUDIES = {
    "seq_dense": ("sequence", "dense"),
    "bollen_fine": ("bollen", "fine"),
}
#: Names of the figures in docs/figures (those of benchmarks/bench_sweep.py, which the README,
#: docs/sweeps.md and docs/benchmarks.md show).
DOC_PREFIX = {"seq_dense": "sweep_map_sequence_dense_", "bollen_fine": "sweep_map_bollen_fine_"}


def vertical_off(study):
    """The same grid with Method 4's controller and the vertical loops off."""
    from mmcsim.sweep.study import study_from_dict

    d = study.to_dict()
    axes = dict(d["axes"])
    axes["control.method"] = [4]
    axes = {"control.vertical_control": [False], **axes}
    return study_from_dict({"study": {"name": d["name"] + "_vc_off",
                                      "description": d["description"] + ", vertical loops off"},
                            "base": d["base"], "axes": axes}, allow_large=True)


def folders(out: Path) -> dict[str, Path]:
    """Sweep folder of every study (methods and vertical-off)."""
    f = {}
    for key in STUDIES:
        f[key] = out / key
        f[key + "_vc_off"] = out / (key + "_vc_off")
    return f


def stage_sims(out: Path, jobs: int) -> None:
    from mmcsim.sweep import run_sweep
    from mmcsim.sweep.study import preset_study

    for key, (preset, res) in STUDIES.items():
        st = preset_study(preset, res)
        for study, folder in ((st, out / key), (vertical_off(st), out / (key + "_vc_off"))):
            print(f"sweep {study.name}: {study.size} points -> {folder}", flush=True)
            run_sweep(study, folder, backend="joblib", n_jobs=jobs,
                      resume=(folder / "results.csv").exists(), progress=False)


def stage_bound(out: Path, jobs: int) -> None:
    from mmcsim.sweep.bound import bound_table

    for key in STUDIES:
        print(f"bound table {key}", flush=True)
        bound_table(out / key, n_jobs=jobs, progress=True)


def stage_maps(out: Path, docs: bool) -> None:
    from mmcsim.sweep.maps import make_maps

    root = Path(__file__).resolve().parents[1]
    for key in STUDIES:
        files = make_maps(out / key)
        for f in files:
            print("wrote", f)
            if docs and f.suffix == ".png":
                dst = root / "docs" / "figures" / f"{DOC_PREFIX[key]}{f.name}"
                shutil.copyfile(f, dst)
                print("copied", dst)


def stage_report(out: Path) -> None:
    from mmcsim.sweep.bound import consistency_report

    for key in STUDIES:
        rep = consistency_report(out / key, out / (key + "_vc_off"))
        (out / f"{key}_report.md").write_text(rep["markdown"])
        rep["table"].to_csv(out / f"{key}_classes.csv", index=False)
        print(f"## {key}\n\n{rep['markdown']}")


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("stage", choices=("sims", "bound", "maps", "report"))
    p.add_argument("--out", required=True, help="folder of the sweeps and tables")
    p.add_argument("--jobs", type=int, default=1)
    p.add_argument("--docs", action="store_true", help="copy the map figures to docs/figures")
    a = p.parse_args(argv)
    out = Path(a.out)
    out.mkdir(parents=True, exist_ok=True)
    if a.stage == "sims":
        stage_sims(out, a.jobs)
    elif a.stage == "bound":
        stage_bound(out, a.jobs)
    elif a.stage == "maps":
        stage_maps(out, a.docs)
    else:
        stage_report(out)
    return 0


if __name__ == "__main__":
    sys.exit(main())
