"""``granjet budget`` end to end: on a folder holding the exact steady shallow flow fed through
the coarse-graining (tests/compare/test_budget.py) every region's residual stays at the
discretisation level; a folder whose Fields lack the budget variables fails loud."""
from __future__ import annotations

import json

import numpy as np

from granjet.fields import write_netcdf
from studies import budget
from tests.compare.test_budget import budget_of


def test_budget_command_on_an_exact_steady_flow(tmp_path):
    fields, b, _, _ = budget_of(a=0.5e-3, dx=1e-3, w=2e-3)
    ref = tmp_path / "ref"
    ref.mkdir()
    write_netcdf(fields, ref / "fields.nc")
    (ref / "inputs.json").write_text(json.dumps({"impact_x_m": 0.01, "impact_y_m": 0.015,
                                                 "nozzle_diameter_m": 0.004}))
    out = tmp_path / "out"
    assert budget.main([str(ref), "--out", str(out), "--no-swe"]) == 0
    res = json.loads((out / "budget.json").read_text())
    for png in ("profiles.png", "terms.png", "diagnostics.png"):
        assert (out / png).stat().st_size > 10_000
    means = res["means"]
    # the supercritical flow (Fr ~ 5) touches the grid's edges: one open region, the sheet
    assert res["dpm_metrics"]["shape"] == "open"
    assert means["impact"]["cells"] > 0 and means["sheet"]["cells"] > 0
    assert means["outside"]["cells"] == 0
    # the flow closes its budget everywhere: the residual is the one the module test bounds
    rmax = float(np.nanmax(np.abs(b["residual_x"].values[:, 5:-5])))
    for name in ("impact", "sheet"):
        assert abs(means[name]["residual_x"]) <= rmax
        assert means[name]["grav_x_per_weight"] > 0.4      # sin(26.7 deg) = 0.449
    a = res["assumptions"]["sheet"]
    assert abs(a["shape_factor_chi"] - 1.09) < 2e-3 and abs(a["earth_pressure_K"] - 1) < 5e-3
    assert abs(a["mu_eff"] - 0.40) < 1e-6


def test_budget_command_fails_loud_without_budget_fields(tmp_path, capsys):
    # a reference folder reduced before the budget variables existed: its fields hold h, u, v
    fields, _, _, _ = budget_of(a=0.5e-3, dx=1e-3, w=2e-3)
    ref = tmp_path / "ref"
    ref.mkdir()
    write_netcdf(fields.drop_vars([v for v in fields.data_vars if v.startswith(("M_", "S_"))]),
                 ref / "fields.nc")
    (ref / "inputs.json").write_text(json.dumps({"impact_x_m": 0.01, "impact_y_m": 0.015,
                                                 "nozzle_diameter_m": 0.004}))
    rc = budget.main([str(ref), "--out", str(tmp_path / "out"), "--no-swe"])
    assert rc == 2
    err = capsys.readouterr().err
    assert "budget variables" in err and "M_xx" in err and "granjet compare" in err
