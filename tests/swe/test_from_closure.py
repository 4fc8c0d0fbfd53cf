"""swe.friction.from_closure: a closure.json round trip, the law in the solver's model, the
default-friction switch of swe.jet."""
import importlib
import json
import math
from pathlib import Path

import numpy as np
import pytest

import swe
from granjet.errors import ConfigError
from swe.friction import Pouliquen, from_closure

PARAMS = {"delta1_deg": 21.5, "delta2_deg": 33.0, "A": 3.2, "beta": 0.55, "gamma": 0.08,
          "d_m": 6e-4, "L_m": 3.2 * 6e-4,
          "pouliquen": {"delta1_deg": 21.2, "delta2_deg": 34.0, "beta": 0.6, "L_m": 2.0e-3}}


def _write(tmp_path, data):
    p = tmp_path / "closure.json"
    p.write_text(json.dumps(data))
    return p


def test_round_trip(tmp_path):
    law = from_closure(_write(tmp_path, {"law": "weinhart2012", "params": PARAMS}))
    q = PARAMS                                  # the fitted law itself, offset included
    assert law == Pouliquen(q["delta1_deg"], q["delta2_deg"], q["beta"], q["L_m"], q["gamma"])
    h, z = 6e-3, 25.0
    fr = law.steady_froude(h, z)
    # the law's steady Froude number balances gravity: mu(h, Fr) = tan(zeta)
    assert float(law.mu(h, fr)) == pytest.approx(math.tan(math.radians(z)), rel=1e-12)
    # ... and is Weinhart's flow rule Fr = beta h / h_stop - gamma, h_stop = L (t2 - tz)/(tz - t1)
    t1, t2, tz = (math.tan(math.radians(v)) for v in (q["delta1_deg"], q["delta2_deg"], z))
    h_stop = q["L_m"] * (t2 - tz) / (tz - t1)
    assert fr == pytest.approx(q["beta"] * h / h_stop - q["gamma"], rel=1e-12)
    assert float(law.mu(h, 0.7)) == pytest.approx(
        t1 + (t2 - t1) / (1 + q["beta"] * h / (q["L_m"] * (0.7 + q["gamma"]))), rel=1e-12)
    model = swe.Model(25.0, law)                 # accepted wherever swe takes a law
    assert model.friction is law


def test_bad_files_raise_config_error(tmp_path):
    with pytest.raises(ConfigError, match="law"):
        from_closure(_write(tmp_path, {"law": "coulomb", "params": PARAMS}))
    with pytest.raises(ConfigError, match="params"):
        from_closure(_write(tmp_path, {"law": "weinhart2012", "params": {}}))
    with pytest.raises(ConfigError, match="readable JSON"):
        from_closure(tmp_path / "missing.json")


def test_default_friction_is_the_packaged_calibration():
    """The calibrated law ships as package data (swe/data/closure.json), a copy of the
    committed calibration reference/closure/closure.json: a recalibration updates both."""
    J = importlib.import_module("swe.jet")
    assert "illustrative" in J.FRICTION_LAWS and "jg2011" in J.FRICTION_LAWS
    assert J.CLOSURE_PATH.is_file()
    assert from_closure(J.CLOSURE_PATH) == J.DEFAULT_FRICTION
    assert J.FRICTION_LAWS["closure"] is J.DEFAULT_FRICTION
    ref = Path(__file__).resolve().parents[2] / "reference" / "closure" / "closure.json"
    assert J.CLOSURE_PATH.read_bytes() == ref.read_bytes(), \
        "swe/data/closure.json differs from reference/closure/closure.json: copy it over"
    assert np.isfinite(J.ILLUSTRATIVE_FRICTION.mu(1e-3, 1.0))


def test_thin_law_is_the_packaged_refit():
    """The thin-flow refit ships the same way: swe/data/thin_friction.json is a copy of
    reference/thin-friction/thin_friction.json, in closure.json's form."""
    J = importlib.import_module("swe.jet")
    ref = Path(__file__).resolve().parents[2] / "reference" / "thin-friction" / "thin_friction.json"
    assert J.THIN_PATH.read_bytes() == ref.read_bytes(), \
        "swe/data/thin_friction.json differs from reference/thin-friction/: copy it over"
    assert from_closure(J.THIN_PATH) == J.FRICTION_LAWS["thin"]
    # the refit keeps A (the arrested/flowing brackets) and so the calibration's length scale
    thin_length, closure_length = J.FRICTION_LAWS["thin"].L, J.DEFAULT_FRICTION.L
    assert thin_length == pytest.approx(closure_length, rel=1e-12)


def test_law_of_other_particles_scales_its_length_with_d(tmp_path):
    """A law of h / d made for particles twice as large: L = A d doubles, and the law at
    (2 h, Fr) equals the calibration's at (h, Fr); at the calibration's own d it is unchanged."""
    p = _write(tmp_path, {"law": "weinhart2012", "params": PARAMS})
    own, big = from_closure(p), from_closure(p, particle_diameter_m=2 * PARAMS["d_m"])
    big_length, own_length = big.L, own.L
    assert big_length == pytest.approx(2 * own_length, rel=1e-12)
    assert float(big.mu(2 * 3e-3, 0.8)) == pytest.approx(float(own.mu(3e-3, 0.8)), rel=1e-12)
    same_length = from_closure(p, particle_diameter_m=PARAMS["d_m"]).L
    assert same_length == pytest.approx(own_length, rel=1e-12)
    with pytest.raises(ConfigError, match="particle_diameter_m"):
        from_closure(p, particle_diameter_m=-1.0)
    J = importlib.import_module("swe.jet")
    with pytest.raises(ConfigError, match="friction"):
        J.calibrated_friction("nonsense", 1e-3)


def test_from_dpm_gives_the_law_of_the_runs_particles():
    """A quick-scale DPM case (d = 1.2 mm) meets the calibrated law made of its particles,
    unless a law object is passed."""
    J = importlib.import_module("swe.jet")
    ref = Path(__file__).resolve().parents[2] / "reference" / "quick-26.7deg"
    d = json.loads((ref / "inputs.json").read_text())["particle_diameter_m"]
    sc = swe.from_dpm(ref, cell_size_m=4e-3)
    assert sc.model.friction == J.calibrated_friction("closure", d)
    run_length = sc.model.friction.L
    assert run_length == pytest.approx(J.DEFAULT_FRICTION.L * d / 6e-4, rel=1e-12)
    thin = swe.from_dpm(ref, cell_size_m=4e-3, friction="thin")
    assert thin.model.friction == J.calibrated_friction("thin", d)
    fixed = swe.from_dpm(ref, cell_size_m=4e-3, friction=J.DEFAULT_FRICTION)
    assert fixed.model.friction is J.DEFAULT_FRICTION
