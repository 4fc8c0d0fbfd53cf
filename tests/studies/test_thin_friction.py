"""studies.thin_friction: the joint fit recovers a known law, bad inputs fail loud, and the
command end to end on a committed quick jet writes a law swe reads."""
import json
from pathlib import Path

import numpy as np
import pytest

from granjet.errors import ConfigError
from studies import thin_friction as T
from swe.friction import from_closure

ROOT = Path(__file__).resolve().parents[2]
TRUE = np.array([0.32, 0.75, 0.20, 0.30])      # tan d1, tan d2, beta / A, gamma


def _synthetic(theta, noise, rng):
    hd = rng.uniform(5.0, 30.0, 14)
    fr = rng.uniform(0.3, 3.0, 14)
    chute = np.c_[hd, fr, T.law_mu(theta, hd, fr)]       # steady: mu = tan zeta
    n = 3000
    cells = {"hd": rng.uniform(0.5, 5.0, n), "fr": rng.uniform(0.2, 3.0, n),
             "w": rng.uniform(0.5, 1.5, n)}
    cells["mu"] = T.law_mu(theta, cells["hd"], cells["fr"]) + noise * rng.standard_normal(n)
    return chute, cells


def test_fit_recovers_a_known_law_exactly_without_noise():
    rng = np.random.default_rng(1)
    chute, cells = _synthetic(TRUE, 0.0, rng)
    theta, _ = T.fit(chute, cells, TRUE * [1.1, 1.2, 0.7, 1.3])
    np.testing.assert_allclose(theta, TRUE, rtol=1e-5)


def test_fit_recovers_a_known_law_within_its_errors_with_noise():
    """Independent noise of 0.01 in mu: the fit is within four of its standard errors (the
    errors are those of independent residuals, which these are)."""
    rng = np.random.default_rng(2)
    chute, cells = _synthetic(TRUE, 0.01, rng)
    theta, se = T.fit(chute, cells, TRUE * [1.1, 1.2, 0.7, 1.3])
    assert np.all(se > 0)
    assert np.all(np.abs(theta - TRUE) < 4 * se), (theta, se)


def test_reference_without_budget_fields_fails_loud(tmp_path):
    # a reference reduced before the budget variables existed
    import shutil

    from compare.budget import NEEDED
    from granjet.fields import read_fields, write_netcdf
    src, old = ROOT / "reference" / "quick-26.7deg", tmp_path / "old"
    old.mkdir()
    for name in ("inputs.json", "metrics.json", "run.json", "config.toml", "diagnostics.csv"):
        if (src / name).is_file():
            shutil.copy(src / name, old / name)
    f = read_fields(src / "fields.nc")
    write_netcdf(f.drop_vars([v for v in NEEDED if v != "mass_areal" and v in f]),
                 old / "fields.nc")
    with pytest.raises(ConfigError, match="budget fields"):
        T.sheet_cells(old)
    with pytest.raises(ConfigError, match="inputs.json|fields.nc"):
        T.sheet_cells(ROOT / "reference" / "closure")


def test_command_on_a_committed_jet(tmp_path):
    out = tmp_path / "thin"
    rc = T.main([str(ROOT / "reference" / "quick-26.7deg"), "--held-out",
                 str(ROOT / "reference" / "quick-29deg"), "--out", str(out)])
    assert rc == 0
    law = from_closure(out / "thin_friction.json")
    det = json.loads((out / "thin_friction_details.json").read_text())
    assert (out / "thin_friction.png").stat().st_size > 10_000
    assert law.delta1_deg == pytest.approx(det["law"]["delta1_deg"])
    train = det["cases"]["quick-26.7deg"]
    assert train["role"] == "train" and det["cases"]["quick-29deg"]["role"] == "held out"
    # the fit's own objective: the training sheet's cells are matched at least as well
    assert train["rms_thin"] <= train["rms_calibrated"]
    # the chute flows stay balanced: each fitted point's mu within its momentum-balance bound
    # (docs/closure.md, section 2), the calibration's own acceptance of a steady flow
    cl = json.loads((ROOT / "swe" / "data" / "closure.json").read_text())
    fit_ids = {(p["zeta_deg"], p["n_particles"]) for p in cl["points"] if p.get("in_fit")}
    recs = json.loads((ROOT / "reference" / "closure" / "closure_details.json").read_text())
    theta = T.closure_theta({"params": {**det["law"]}})
    n = 0
    for r in recs["records"]:
        if (r["zeta_deg"], r["n_particles"]) in fit_ids:
            res = T.law_mu(theta, r["h_m"] / cl["params"]["d_m"], r["Fr"]) - r["tan_zeta"]
            assert abs(res) <= r["mu_bound"], r["point_id"]
            n += 1
    assert n == len(fit_ids)
    assert len(det["held_out_chute"]["thin"]) == 3


def test_bad_closure_is_named(tmp_path):
    bad = tmp_path / "c.json"
    bad.write_text(json.dumps({"law": "coulomb"}))
    assert T.main([str(ROOT / "reference" / "quick-26.7deg"), "--closure", str(bad),
                   "--out", str(tmp_path / "o")]) == 2
