"""The prediction score (studies.predict): the tolerance is the wider of 15 % and twice the
particles' 95 % half-width; regimes must agree; the centreline L1 is taken on the particles'
cells outside the footprint."""
from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from granjet.fields import make_fields
from studies.predict import SCORED, centreline_l1, score


def test_score_takes_the_wider_tolerance():
    dpm = {k: 0.010 for k in SCORED}
    spread = {"length_m": {"half_width": 0.002}}          # 2 x 2 mm beats 15 % of 10 mm
    swe = dict(dpm, length_m=0.0139, max_width_m=0.0116, h_min_m=0.0084)
    s = score(dpm, spread, swe, "blunted", "blunted", 0.1)
    assert s["length_m"]["pass"] and s["length_m"]["tolerance"] == pytest.approx(0.004)
    assert not s["max_width_m"]["pass"]                   # 16 % off, no error bar
    assert not s["h_min_m"]["pass"]
    assert s["regime"]["pass"] and s["centreline_l1"]["pass"] and not s["all"]
    ok = score(dpm, {}, dict(dpm), "teardrop", "teardrop", 0.19)
    assert ok["all"]
    assert not score(dpm, {}, dict(dpm), "teardrop", "blunted", 0.0)["all"]
    assert not score(dpm, {}, dict(dpm, h_min_m=None), "none", "none", 0.0)["all"]
    assert not score(dpm, {}, dict(dpm), "none", "none", 0.21)["all"]
    # neither model has an enclosed region: its metrics are not applicable, not misses
    nothing = {k: None for k in SCORED}
    both_none = score(nothing, {}, dict(nothing), "none", "none", 0.15)
    assert all(both_none[k]["pass"] is None for k in SCORED) and both_none["all"]
    assert not score(nothing, {}, dict(nothing), "none", "none", 0.25)["all"]
    assert not score(nothing, {}, dict(dpm), "none", "blunted", 0.15)["all"]


def test_centreline_l1_on_the_particles_cells():
    x = np.linspace(0.0, 0.1, 101)
    y = np.linspace(0.0, 0.02, 21)
    hd = np.broadcast_to(0.002 + 0.01 * x, (y.size, x.size)).copy()
    kw = dict(model="dpm", inclination_deg=26.7, fall_height_m=0.05, nozzle_diameter_m=0.015,
              g=9.81)
    z = np.zeros_like(hd)
    dpm = make_fields(x, y, hd, z, z, **kw)
    # the shallow flow on a coarser grid, 10 % deeper everywhere: L1 = 0.1 on any cells
    xs = np.linspace(0.0, 0.1, 51)
    hs = np.broadcast_to(1.1 * (0.002 + 0.01 * xs), (y.size, xs.size)).copy()
    zs = np.zeros_like(hs)
    swe = make_fields(xs, y, hs, zs, zs, **dict(kw, model="swe"))
    assert centreline_l1(dpm, swe, 0.01, 0.02, 1e-4) == pytest.approx(0.1, rel=1e-9)
    # cells up-slope of x_from do not count
    hs2 = hs.copy()
    hs2[:, xs < 0.02] = 0.0
    swe2 = make_fields(xs, y, hs2, zs, zs, **dict(kw, model="swe"))
    assert centreline_l1(dpm, swe2, 0.01, 0.021, 1e-4) == pytest.approx(0.1, rel=1e-9)


def test_a_regenerated_folder_is_predicted_again(tmp_path):
    # the cache and a kept record are of the folder as it was: a new version of it (here
    # another phi, as a new realization gives) is run again and its old variants dropped
    import json
    import shutil

    from studies.predict import load_dpm, predict
    src = Path(__file__).resolve().parents[2] / "reference" / "quick-26.7deg"
    ref = tmp_path / "quick-26.7deg"
    shutil.copytree(src, ref)
    out = tmp_path / "pred"
    kw = {"t_end": 0.2, "cache": out / "swe", "cell_size_per_d": 5.0}
    r1 = predict([ref], out, ["dissipative"], keep=True, **kw)
    v1 = r1["cases"]["quick-26.7deg"]["variants"]["dissipative"]
    # scored as the particles are measured: the run seen through their coarse-graining kernel
    from compare.budget import impact_zone
    from compare.coarse_grain import kernel_params, through_kernel
    from compare.metrics import shock_metrics
    from granjet.fields import read_fields
    case = load_dpm(ref)
    raw = read_fields(out / "swe" / "quick-26.7deg_dissipative.nc")
    raw = raw.isel(time=-1) if "time" in raw["h"].dims else raw
    seen = through_kernel(raw, kernel_params(case["fields"]))
    inp = json.loads((ref / "inputs.json").read_text())
    foot = impact_zone(seen, (inp["impact_x_m"], inp["impact_y_m"]),
                       0.5 * inp["nozzle_diameter_m"])
    assert v1["metrics"] == json.loads(json.dumps(shock_metrics(seen, footprint=foot)[0]
                                                  .to_dict(), default=float))
    assert float(seen["h"].max()) < float(raw["h"].max())     # the kernel smooths the peak
    assert "metrics_unsmoothed" in v1
    predict([ref], out, ["jg-calibrated"], keep=True, **kw)
    again = predict([ref], out, ["dissipative"], keep=True, **kw)["cases"]["quick-26.7deg"]
    assert again["variants"]["dissipative"]["wall_s"] == v1["wall_s"]      # from the cache
    assert sorted(again["variants"]) == ["dissipative", "jg-calibrated"]    # kept
    m = json.loads((ref / "metrics.json").read_text())
    m["phi"] = 0.9 * m["phi"]
    (ref / "metrics.json").write_text(json.dumps(m))
    new = predict([ref], out, ["dissipative"], keep=True, **kw)["cases"]["quick-26.7deg"]
    assert new["variants"]["dissipative"]["wall_s"] != v1["wall_s"]        # run again
    assert sorted(new["variants"]) == ["dissipative"]                        # old one dropped
    assert new["fingerprint"] != again["fingerprint"]


def test_landing_variant_supplies_the_sheet_at_the_column_footprint(tmp_path):
    import shutil

    from compare.budget import landing_footprint
    from granjet.errors import ConfigError
    from granjet.fields import read_fields, write_netcdf
    from studies.predict import _variants, load_dpm, predict, run_variant
    ref = Path(__file__).resolve().parents[2] / "reference" / "quick-26.7deg"
    case = load_dpm(ref)
    xc, yc, r = landing_footprint(case["fields"])
    out, _ = run_variant(case, _variants()["dissipative-thin-landing"], 0.1, 2.5)
    assert out.attrs["impingement_x_m"] == pytest.approx(xc)
    assert out.attrs["impingement_y_m"] == pytest.approx(yc)
    assert out.attrs["impact_radius_m"] == pytest.approx(r)
    # without the column's force in the fields the variant fails before any run
    bad = tmp_path / "quick-26.7deg"
    shutil.copytree(ref, bad)
    f = read_fields(bad / "fields.nc")
    write_netcdf(f.drop_vars([k for k in f.data_vars if k.startswith("f_col")]),
                 bad / "fields.nc")
    pred = tmp_path / "pred"
    with pytest.raises(ConfigError, match="landing variant"):
        predict([bad], pred, ["dissipative", "dissipative-thin-landing"], t_end=0.005,
                cell_size_per_d=5.0)
    assert not (pred / "swe").exists() or not any((pred / "swe").iterdir())
