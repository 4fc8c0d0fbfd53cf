"""A non-editable install (``pip install .`` into a fresh virtual environment, run from another
directory) runs the same physics as the source tree: the calibrated friction law ships as
package data and is the shallow-flow default, and the ``granjet`` program is there.

The package is built once from a copy of the source files (so the checkout gets no build/ or
egg-info), without network: ``--no-build-isolation`` with the test extras' setuptools and
wheel, ``--no-deps`` into a venv that sees this environment's packages through a ``.pth`` file
(its site-packages, whether this is a venv or the base interpreter: a venv's
``--system-site-packages`` would show the base interpreter's instead). About 15 s on a 2-core
machine.
"""
from __future__ import annotations

import json
import re
import shutil
import subprocess
import sys
import sysconfig
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
PACKAGES = ("granjet", "dpm", "swe", "compare", "studies")
PACKAGED_CLOSURE = ROOT / "swe" / "data" / "closure.json"
needs_packaged_closure = pytest.mark.xfail(
    not PACKAGED_CLOSURE.is_file(), strict=True,
    reason="swe/data/closure.json and swe.jet reading it through importlib.resources are the "
           "swe owner's change; until then a non-editable install runs the illustrative law")

CHECK = """
import importlib, json, sys
import swe
from swe.friction import from_closure
J = importlib.import_module("swe.jet")          # swe.jet is also the function swe.jet()
ref = from_closure(sys.argv[1])
print(json.dumps({"swe": swe.__file__, "default_is_calibrated": J.DEFAULT_FRICTION == ref,
                  "closure_law": J.FRICTION_LAWS.get("closure") == ref}))
"""


def _source_files() -> list[str]:
    """The repository's files that a build reads: tracked or new, not ignored."""
    try:
        out = subprocess.run(["git", "ls-files", "--cached", "--others", "--exclude-standard",
                              "--", "pyproject.toml", "README.md", *PACKAGES],
                             cwd=ROOT, capture_output=True, text=True, check=True).stdout
    except (OSError, subprocess.CalledProcessError) as e:
        pytest.fail(f"cannot list the source files with git (needs a checkout): {e}")
    return [f for f in out.splitlines() if (ROOT / f).is_file()]


@pytest.fixture(scope="module")
def installed(tmp_path_factory):
    """(venv python, a directory outside the checkout) with granjet installed non-editable."""
    tmp = tmp_path_factory.mktemp("install")
    src = tmp / "src"
    for rel in _source_files():
        (src / rel).parent.mkdir(parents=True, exist_ok=True)
        shutil.copy2(ROOT / rel, src / rel)
    venv = tmp / "venv"
    subprocess.run([sys.executable, "-m", "venv", "--without-pip", str(venv)], check=True)
    py = venv / "bin" / "python"
    # this environment's packages (numpy, numba, ..., setuptools, wheel) seen from the new
    # venv, after its own site-packages, so the install below shadows any granjet of ours
    inner = subprocess.run([str(py), "-c", "import sysconfig; print(sysconfig.get_paths()"
                            "['purelib'])"], capture_output=True, text=True, check=True)
    outer = {sysconfig.get_paths()[k] for k in ("purelib", "platlib")}
    Path(inner.stdout.strip(), "outer-environment.pth").write_text(
        "".join(f"{d}\n" for d in sorted(outer)))
    cmd = [sys.executable, "-m", "pip", "--python", str(py), "install", "--no-deps",
           "--no-build-isolation", "--no-index", "--ignore-installed", "-q", str(src)]
    r = subprocess.run(cmd, capture_output=True, text=True, cwd=tmp)
    assert r.returncode == 0, f"{' '.join(cmd)} failed:\n{r.stdout}\n{r.stderr}"
    away = tmp / "elsewhere"
    away.mkdir()
    return py, away


@needs_packaged_closure
def test_non_editable_install_runs_the_calibrated_friction_law(installed):
    py, away = installed
    ref = ROOT / "reference" / "closure" / "closure.json"
    r = subprocess.run([str(py), "-c", CHECK, str(ref)], cwd=away, capture_output=True,
                       text=True)
    assert r.returncode == 0, r.stderr
    got = json.loads(r.stdout.strip().splitlines()[-1])
    assert not Path(got["swe"]).resolve().is_relative_to(ROOT), got["swe"]   # the venv's copy
    assert got["closure_law"] and got["default_is_calibrated"], got


def test_non_editable_install_has_the_granjet_program(installed):
    py, away = installed
    exe = py.parent / "granjet"
    r = subprocess.run([str(exe), "--help"], cwd=away, capture_output=True, text=True)
    assert r.returncode == 0, r.stderr
    for name in ("dpm", "swe", "compare", "study", "report", "closure", "thesis-reference",
                 "bench"):
        assert re.search(rf"^    {re.escape(name)}\b", r.stdout, re.M), name
    r = subprocess.run([str(exe), "bench", "chute"], cwd=away, capture_output=True, text=True)
    assert r.returncode == 2 and "clone of the repository" in r.stderr   # no source tree here


@needs_packaged_closure
def test_packaged_closure_is_the_committed_calibration():
    """swe/data/closure.json (what an install ships) is reference/closure/closure.json (what
    docs/closure.md describes and `granjet closure --preset full` regenerates)."""
    pkg = PACKAGED_CLOSURE
    ref = ROOT / "reference" / "closure" / "closure.json"
    assert pkg.is_file(), f"{pkg} missing: copy {ref} there"
    assert json.loads(pkg.read_text()) == json.loads(ref.read_text()), \
        f"{pkg} differs from {ref}: copy the regenerated calibration there too"
