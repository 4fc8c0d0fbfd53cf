"""The reference folders committed under reference/ (regression tier): complete, small, and
consistent with today's metric functions.

The report's headline recomputes the DPM reference's metrics from its fields.nc with
compare.metrics, but takes their error bars from the windows stored in metrics.json; the
two belong together only while compare.metrics still gives metrics.json's values on that
field. An intended change of a metric therefore fails here: regenerate the folder's
metrics (docs/thesis-reference.md, "Regenerate") in the same change.
"""
import json
import math
import tomllib
from pathlib import Path

import numpy as np
import pytest

from compare.metrics import shock_metrics, spread
from granjet.fields import read_fields
from studies.headline import REFERENCE_DIR
from studies.thesis_reference import MAX_BYTES

ROOT = Path(__file__).resolve().parents[2]
THESIS_FILES = {"fields.nc", "metrics.json", "run.json", "diagnostics.csv", "inputs.json",
                "config.toml", "top_view.png"}
EVOLUTION_FILES = {"evolution.json", "evolution.png"}
"""what thesis-reference --evolution adds (the unsteady kinetic case)"""


def _same(a, b) -> bool:
    if isinstance(a, float) and isinstance(b, float):
        return a == b or (math.isnan(a) and math.isnan(b))
    if isinstance(a, dict) and isinstance(b, dict):
        return a.keys() == b.keys() and all(_same(a[k], b[k]) for k in a)
    if isinstance(a, (list, tuple)) and isinstance(b, (list, tuple)):
        return len(a) == len(b) and all(_same(x, y) for x, y in zip(a, b, strict=True))
    return a == b


DPM_REFERENCES = sorted(p.parent.name for p in (ROOT / "reference").glob("*/fields.nc"))
"""Every committed DPM reduction (a folder with fields.nc): thesis-steady and the others."""


@pytest.mark.parametrize("name", sorted(p.name for p in (ROOT / "reference").iterdir()
                                        if p.is_dir()))
def test_reference_folder_is_under_the_size_limit(name):
    folder = ROOT / "reference" / name
    size = sum(p.stat().st_size for p in folder.rglob("*") if p.is_file())
    assert 0 < size < MAX_BYTES, f"reference/{name}: {size} bytes (limit {MAX_BYTES})"


def test_the_thesis_reference_is_among_them():
    assert REFERENCE_DIR.name in DPM_REFERENCES


@pytest.fixture(scope="module", params=DPM_REFERENCES)
def thesis(request):
    d = ROOT / "reference" / request.param
    return dict(dir=d, fields=read_fields(d / "fields.nc"),
                metrics=json.loads((d / "metrics.json").read_text()),
                run=json.loads((d / "run.json").read_text()))


def test_thesis_reference_holds_the_issue_files_and_keys(thesis):
    names = {p.name for p in thesis["dir"].iterdir()}
    assert names in (THESIS_FILES, THESIS_FILES | EVOLUTION_FILES), names
    assert thesis["fields"].attrs["model"] == "dpm"
    for key in ("inflow_particles_per_s", "phi", "stagnation_x_m", "h_mean_outside_box_m",
                "steady_error", "length_m", "max_width_m", "h_min_m", "h_mean_inside_m",
                "spread", "windows", "averaged_s"):
        assert key in thesis["metrics"], key
    for key in ("command", "commit", "complete", "simulated_s", "wall_s", "threads", "steps",
                "peak_free_particles", "fixed_particles", "peak_particles"):
        assert key in thesis["run"], key


def test_thesis_reference_is_a_run_of_its_config_to_its_end_when_complete(thesis):
    run, m = thesis["run"], thesis["metrics"]
    cfg = tomllib.loads((thesis["dir"] / "config.toml").read_text())
    t_end = run["simulated_s"]
    sp = cfg["species"]
    dt = sp["collision_time"] / 50                # the solver's step (docs/design.md)
    if run["complete"]:
        # a run ends on the step nearest its duration
        assert t_end == pytest.approx(cfg["run"]["duration"], abs=dt)
    assert 0 < t_end <= cfg["run"]["duration"] + dt
    assert m["averaged_s"][1] == pytest.approx(t_end, abs=1e-9)
    assert run["peak_particles"] == run["peak_free_particles"] + run["fixed_particles"]
    # the diagnostics are thinned, so their largest count is a lower bound of the peak
    rows = np.genfromtxt(thesis["dir"] / "diagnostics.csv", delimiter=",", names=True)
    # the last diagnostics row written at or before t_end (an interim reduction's t_end is
    # its checkpoint's time, between two rows)
    interval = cfg["output"]["diagnostics_interval"]
    assert t_end - interval - dt <= rows["time"][-1] <= t_end + dt
    assert 0 < np.nanmax(rows["present"]) <= run["peak_free_particles"]


def test_thesis_reference_metrics_are_todays_metrics_of_its_field(thesis):
    f, m = thesis["fields"], thesis["metrics"]
    now = shock_metrics(f)[0].to_dict()
    stale = {k: (v, m.get(k)) for k, v in now.items() if not _same(v, m.get(k))}
    assert not stale, f"compare.metrics no longer gives metrics.json's values: {stale}"
    assert m["phi"] == f.attrs["phi"]
    e = np.asarray(f["h_err"].values, float)
    e = e[np.isfinite(e)]
    # NaN where no cell holds min_count particles (a coarse grain on a 1 mm grid)
    assert _same(m["steady_error"], float(np.median(e)) if e.size else float("nan"))
    # the error bars are the spread of the stored windows, which are windows of this run
    assert len(m["windows"]) >= 2
    got = spread(m["windows"])
    stale = {k: (v, m["spread"].get(k)) for k, v in got.items()
             if not _same(v, m["spread"].get(k))}
    assert not stale, f"metrics.json's spread is not its windows' spread: {stale}"


def test_an_evolution_ends_on_the_folders_own_window(thesis):
    path = thesis["dir"] / "evolution.json"
    if not path.is_file():
        pytest.skip(f"{thesis['dir'].name}: steady, no evolution.json")
    evo, m = json.loads(path.read_text()), thesis["metrics"]
    ends = [e["t_end_s"] for e in evo["times"]]
    assert ends == sorted(ends) and len(set(ends)) == len(ends) >= 2
    for e in evo["times"]:
        assert e["averaged_s"] == pytest.approx([e["t_end_s"] - evo["average_s"], e["t_end_s"]])
    last = evo["times"][-1]
    assert last["averaged_s"] == pytest.approx(m["averaged_s"], abs=1e-9)
    stale = {k: (v, m.get(k)) for k, v in last["metrics"].items() if not _same(v, m.get(k))}
    assert not stale, f"evolution.json's last window is not the folder's: {stale}"
    assert _same(last["spread"], m["spread"])
