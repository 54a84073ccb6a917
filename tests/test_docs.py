"""The documentation's code runs as written.

- ``docs/getting-started.md``: its Python blocks run in order, in one namespace, in a fresh
  folder; its first run (``mmcsim run``) prints the line the page shows and writes the files
  its table lists, and a second run refuses the non-empty folder with the exit code the page
  names. The "Next steps" commands run as well, in order, behind the ``slow`` marker (about a
  minute on the reference machine): ``python -m pytest -m slow tests/test_docs.py``.
- The API reference covers every public module (checked on the generator's module list, so no
  Sphinx is needed here).

Shell lines are run through the ``mmcsim`` entry point of ``pyproject.toml`` in-process, so the
test does not depend on which ``mmcsim`` script is first on the PATH.
"""

from __future__ import annotations

import importlib
import re
import shlex
import sys
import tomllib
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
PAGE = ROOT / "docs" / "getting-started.md"


def code_blocks(text: str, lang: str) -> list[str]:
    """Fenced code blocks of one language (```` ```lang ````), in page order."""
    return re.findall(rf"^```{re.escape(lang)}[ \t]*\n(.*?)^```[ \t]*$", text, re.S | re.M)


def commands(block: str) -> list[list[str]]:
    """The ``mmcsim`` command lines of a shell block (comments dropped), as argv lists."""
    out = []
    for line in block.splitlines():
        argv = shlex.split(line, comments=True)
        if argv and argv[0] == "mmcsim":
            out.append(argv[1:])
    return out


def mmcsim_main():
    """The function behind the ``mmcsim`` command (``[project.scripts]`` of pyproject.toml)."""
    target = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]["scripts"]["mmcsim"]
    mod, func = target.split(":")
    return getattr(importlib.import_module(mod), func)


def run_mmcsim(argv: list[str]) -> int:
    try:
        code = mmcsim_main()(argv)
    except SystemExit as exc:
        code = exc.code
    return int(code or 0)


@pytest.fixture(scope="module")
def page() -> str:
    return PAGE.read_text(encoding="utf-8")


@pytest.fixture(autouse=True)
def _agg(monkeypatch):
    import matplotlib

    monkeypatch.setenv("MPLBACKEND", "Agg")
    matplotlib.use("Agg", force=True)
    yield
    import matplotlib.pyplot as plt

    plt.close("all")


def test_the_page_has_the_code_these_tests_run(page):
    # guards against a vacuous pass: the blocks the tests below execute are there
    assert len(code_blocks(page, "python")) >= 1
    assert ["run"] in [c for b in code_blocks(page, "bash") for c in commands(b)]
    assert len(commands(_next_steps_block(page))) >= 5


def test_python_blocks_run(page, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    namespace: dict = {"__name__": "__getting_started__"}
    for block in code_blocks(page, "python"):
        exec(compile(block, str(PAGE), "exec"), namespace)  # noqa: S102 - the page's own code
    # every file name the blocks mention in a call was written
    for name in re.findall(r"\(\"([\w.-]+\.(?:nc|png|csv))\"\)", "".join(
            code_blocks(page, "python"))):
        assert (tmp_path / name).is_file(), name


def _first_run(page):
    """The first run's printed line, its output folder and the files its table lists."""
    parts = page.split("```bash\nmmcsim run\n```", 1)
    assert len(parts) == 2, "the page no longer shows the first run as its own block"
    shown = code_blocks(parts[1], "")[0].strip()  # the next block without a language
    folder = re.search(r"The folder `([^`]+)` then holds", page).group(1)
    table = page.split(f"The folder `{folder}` then holds", 1)[1]
    files = []
    for row in re.findall(r"^\| (.+?) \|", table.split("\n\n", 2)[1], re.M):
        files += re.findall(r"`([^`]+)`", row)
    return shown, folder, files


def test_first_run_as_documented(page, tmp_path, monkeypatch, capsys):
    shown, folder, files = _first_run(page)
    monkeypatch.chdir(tmp_path)
    assert run_mmcsim(["run"]) == 0
    printed = capsys.readouterr().out.strip().splitlines()[-1]
    # the page's line as the run prints it, the figures included; only the wall time is the
    # machine's own
    def wall(line):
        return re.sub(r"\[[0-9.]+ s wall\]", "[... s wall]", line)

    assert wall(printed) == wall(shown), (printed, shown)
    assert files == ["result.nc", "config.toml", "config.json", "metrics.csv", "summary.png"]
    for f in files:
        assert (tmp_path / folder / f).stat().st_size > 0, f
    # "refuses to write into an existing non-empty folder (exit code 2)"
    code = re.search(r"refuses to write into an existing non-empty folder \(exit code (\d)\)",
                     page.replace("\n", " ")).group(1)
    assert run_mmcsim(["run"]) == int(code)


def _next_steps_block(page) -> str:
    section = page.split("## Next steps", 1)[1]
    return code_blocks(section, "bash")[0]


@pytest.mark.slow
def test_next_steps_commands_run(page, tmp_path, monkeypatch, capsys):
    """The next steps as a reader types them: the ``mmcsim`` lines, and the ``cp`` that makes
    the scenario file one of them runs (a reader's step the block shows, so it runs here too)."""
    import shutil

    monkeypatch.chdir(tmp_path)
    assert run_mmcsim(["run"]) == 0  # the page's first run, which the next steps build on
    for line in _next_steps_block(page).splitlines():
        argv = shlex.split(line, comments=True)
        if argv[:1] == ["cp"]:
            shutil.copy(argv[1], argv[2])
        elif argv[:1] == ["mmcsim"]:
            assert run_mmcsim(argv[1:]) == 0, (argv, capsys.readouterr().err[-2000:])
        else:
            assert not argv, f"a next-steps line this test cannot run: {line!r}"


def test_api_reference_covers_every_public_module():
    sys.path.insert(0, str(ROOT / "docs" / "api"))
    try:
        import apigen
    finally:
        sys.path.remove(str(ROOT / "docs" / "api"))
    mods = apigen.public_modules()
    for pkg in ("mmcsim", "mmcsim.api", "mmcsim.refcalc", "mmcsim.plant", "mmcsim.control",
                "mmcsim.faults", "mmcsim.sim", "mmcsim.studies", "mmcsim.results",
                "mmcsim.plots", "mmcsim.io"):
        assert pkg in mods, pkg
    # a module below a package is listed on its package's page: the package must be public
    for m in mods:
        if m.count(".") >= 2:
            assert m.rsplit(".", 1)[0] in mods, m
    top = apigen.module_page("mmcsim", [])
    assert "~api.run" in top  # the lazy top level links to where it is defined (mmcsim.api)
    assert "mmcsim.run" in apigen.ALIASES
    page = apigen.module_page("mmcsim.refcalc.vertical", [])
    # a compiled numba function is documented like a Python function
    assert ".. autofunction:: mmcsim.refcalc.vertical.ac_additive_reference" in page


def _inventory(name: str) -> dict[str, str]:
    """``name domain:role -> uri`` of one of docs/_inventories/*.inv (Sphinx format 2)."""
    import zlib

    raw = (ROOT / "docs" / "_inventories" / f"{name}.inv").read_bytes()
    head = b"".join(raw.splitlines(keepends=True)[:4])
    assert head.startswith(b"# Sphinx inventory version 2"), name
    out = {}
    for line in zlib.decompress(raw[len(head):]).decode().splitlines():
        m = re.match(r"(.+?)\s+(\S+:\S+)\s+(-?\d+)\s+(\S*)\s+(.*)", line)
        key, role, uri = m.group(1), m.group(2), m.group(4)
        out[f"{key} {role}"] = uri[:-1] + key if uri.endswith("$") else uri
    return out


def test_offline_inventories_hold_what_the_docs_link_to():
    # the docs build reads these instead of downloading the upstream inventories (docs/conf.py)
    np_inv, xr_inv = _inventory("numpy"), _inventory("xarray")
    mpl_inv, py_inv = _inventory("matplotlib"), _inventory("python")
    assert np_inv["numpy.ndarray py:class"] == (
        "reference/generated/numpy.ndarray.html#numpy.ndarray")
    assert np_inv["array_like std:term"] == "glossary.html#term-array_like"
    assert xr_inv["xarray.Dataset py:class"] == "generated/xarray.Dataset.html#xarray.Dataset"
    assert "xarray.DataArray.sel py:method" in xr_inv
    assert mpl_inv["matplotlib.figure.Figure py:class"] == (
        "api/_as_gen/matplotlib.figure.Figure.html#matplotlib.figure.Figure")
    assert "matplotlib.axes.Axes.plot py:method" in mpl_inv
    # numpydoc's default type links need these (an unresolved :term: or :ref: is a warning)
    for key in ("iterable std:term", "sequence std:term", "path-like object std:term",
                "bltin-boolean-values std:label"):
        assert key in py_inv, key


def test_the_user_guide_lists_the_attributes_result_nc_has(tmp_path):
    """The user guide's list of result.nc attributes is the one a saved result has (it listed
    scenario_json and resolved_config_json, which no result has had for a long time)."""
    from mmcsim.io.dataset import _LEGACY_CONFIG_ATTRS, RUN_ATTRS
    from mmcsim.io.netcdf import provenance_attrs

    para = (ROOT / "docs" / "user-guide.md").read_text(encoding="utf-8").split(
        "Dataset attributes", 1)[1].split("\n\n", 1)[0]
    current, older = para.split("Files of older versions", 1)
    named = set(re.findall(r"`([A-Za-z_]+)`", current))
    written = set(RUN_ATTRS) | set(provenance_attrs())
    assert written <= named, written - named
    assert not (named & set(_LEGACY_CONFIG_ATTRS)), named & set(_LEGACY_CONFIG_ATTRS)
    assert set(_LEGACY_CONFIG_ATTRS) <= set(re.findall(r"`([A-Za-z_]+)`", older))


def test_one_speed_figure_for_the_models_from_the_benchmarks():
    """Every page states the same speed of the two models, the one of docs/benchmarks.md
    (its first section, "Closed-loop engine"), which is also the table the time estimates use."""
    from mmcsim.studies.budget import COST

    newest = (ROOT / "docs" / "benchmarks.md").read_text(encoding="utf-8")
    avg = float(re.search(r"\*\*averaged ([0-9.]+)x\*\* real time", newest).group(1))
    sub = float(re.search(r"\*\*per submodule at N = 433 ([0-9.]+)x\*\*", newest).group(1))
    assert COST["averaged"]["realtime"] == pytest.approx(avg, rel=0.02)
    assert COST["submodule"]["realtime"] == pytest.approx(sub, rel=0.02)
    pages = [ROOT / "README.md", *sorted((ROOT / "docs").glob("*.md"))]
    found = 0
    for page in pages:
        if page.name == "benchmarks.md":
            continue
        text = " ".join(page.read_text(encoding="utf-8").split())
        for m in re.finditer(r"submodule[^.;]*?\(?~?([0-9.]+)x slower|About ([0-9.]+) times the "
                             r"run time", text):
            ratio = float(m.group(1) or m.group(2))
            assert ratio == pytest.approx(avg / sub, rel=0.05), (page.name, m.group(0))
            found += 1
        for m in re.finditer(r"\(([0-9.]+)x against ([0-9.]+)x faster than real time", text):
            assert (float(m.group(1)), float(m.group(2))) == (round(sub), round(avg)), m.group(0)
            found += 1
        for m in re.finditer(r"averaged model runs about ([0-9.]+) times faster than real time, "
                             r"the per-submodule model about ([0-9.]+) times", text):
            assert (float(m.group(1)), float(m.group(2))) == (round(avg), round(sub)), m.group(0)
            found += 1
    assert found >= 3


def test_the_user_guide_says_where_each_command_writes_by_default():
    """The default folders are made in the current folder, as the commands make them; map DIR
    writes into DIR (it read as if everything went under out/)."""
    text = " ".join((ROOT / "docs" / "user-guide.md").read_text(encoding="utf-8").split())
    para = text.split("**Names and paths.**", 1)[1].split("**", 1)[0]
    assert "created in the current folder" in para
    for folder in ("`out/<scenario>-m<method>-<model>/` for `run`", "`sweep_<name>/` for `sweep`",
                   "`map_<preset>_<resolution>/` for `map --preset`",
                   "`reproduce_out/` for `reproduce`", "`mmcsim map DIR`"):
        assert folder in para, folder


def test_benchmarks_page_is_a_reference_page():
    """docs/benchmarks.md stays under 200 lines, and every script its "Running the benchmarks"
    block names is in benchmarks/."""
    text = (ROOT / "docs" / "benchmarks.md").read_text(encoding="utf-8")
    assert len(text.splitlines()) < 200
    block = text.split("## Running the benchmarks", 1)[1].split("```bash", 1)[1].split("```")[0]
    scripts = set(re.findall(r"benchmarks/([a-z_]+\.py)", block))
    assert len(scripts) >= 8
    for name in scripts:
        assert (ROOT / "benchmarks" / name).is_file(), name


def test_mooc_loader_runs_the_definitions_and_stops_before_the_solve(tmp_path):
    """bench_mooc executes a MOOC-style file's definitions, never its solve or what follows."""
    import importlib.util

    spec = importlib.util.spec_from_file_location("bench_mooc",
                                                  ROOT / "benchmarks" / "bench_mooc.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    names = "N Carm Rarm Larm Rf Lf f vdc Vm Sbase Ibase".split()
    fake = tmp_path / "MMC.py"
    fake.write_text("from scipy.integrate import solve_ivp\n"
                    + "".join(f"{k} = {i + 1}.0\n" for i, k in enumerate(names))
                    + "x0 = [0] * 12\n"
                    + "def dxdt(t, x):\n    return [0.0] * 12\n"
                    + "res = solve_ivp(dxdt, (0, 1), x0)\n"
                    + "raise RuntimeError('ran past the solve')\n")
    ns = mod.load_mooc(fake)
    assert ns["dxdt"](0.0, ns["x0"]) == [0.0] * 12 and "res" not in ns
    fake.write_text("x0 = [0] * 12\n")
    with pytest.raises(SystemExit, match="no solve_ivp call"):
        mod.load_mooc(fake)
