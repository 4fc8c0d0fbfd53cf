"""``granjet budget`` end to end: on a folder holding the exact steady shallow flow fed through
the coarse-graining (tests/compare/test_budget.py) every region's residual stays at the
discretisation level; a folder whose Fields lack the budget variables fails loud."""
from __future__ import annotations

import json

import numpy as np

from compare.budget import NEEDED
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
    write_netcdf(fields.drop_vars([v for v in NEEDED if v != "mass_areal" and v in fields]),
                 ref / "fields.nc")
    (ref / "inputs.json").write_text(json.dumps({"impact_x_m": 0.01, "impact_y_m": 0.015,
                                                 "nozzle_diameter_m": 0.004}))
    rc = budget.main([str(ref), "--out", str(tmp_path / "out"), "--no-swe"])
    assert rc == 2
    err = capsys.readouterr().err
    assert "budget variables" in err and "M_xx" in err and "granjet compare" in err


def test_sheet_rings_measure_a_radial_source():
    # a sheet leaving (0, 0) radially at U with volume flux Q, its depth distributed over the
    # azimuth as 1 + a cos(theta): through every ring the flux is Q and the speed U, and the
    # down-slope sector |theta| < pi/8 carries (pi/4 + 2 a sin(pi/8)) / (2 pi) of the flux
    from granjet.fields import make_fields
    U, Q, a, dx = 0.5, 30e-6, 0.5, 0.2e-3
    x = np.arange(-0.04 + dx / 2, 0.04, dx)
    X, Y = np.meshgrid(x, x)
    r, th = np.hypot(X, Y), np.arctan2(Y, X)
    with np.errstate(divide="ignore", invalid="ignore"):
        h = np.where(r > 1e-3, Q * (1 + a * np.cos(th)) / (2 * np.pi * r * U), 0.0)
        u, v = np.where(r > 0, U * X / r, 0.0), np.where(r > 0, U * Y / r, 0.0)
    f = make_fields(x, x, h, u, v, model="swe", inclination_deg=26.7)
    share = (np.pi / 4 + 2 * a * np.sin(np.pi / 8)) / (2 * np.pi)
    for ring in budget.sheet(f, (0.0, 0.0), [0.010, 0.020]):
        # the ring's ~470 cells (width 1.5 cells at r = 10 mm) sample q = h u_r ~ 1/r and the
        # sector edges cut through cells: errors of order one cell in 470, 0.2 %
        assert abs(ring["volume_flux_m3_s"] / Q - 1) < 5e-3
        assert abs(ring["downslope_speed_m_s"] / U - 1) < 1e-9
        assert abs(ring["downslope_flux_fraction"] / share - 1) < 5e-3
