"""studies.cases without Dask: config validation, case identity, the regime rule on analytic
regions, the plate-flow filter."""
import math
from pathlib import Path

import numpy as np
import pytest

from compare.coarse_grain import plate_flow
from compare.metrics import regime, shock_metrics
from granjet.errors import ConfigError
from granjet.fields import make_fields
from studies import cases as C
from studies import runners as R
from studies import store as S


def test_configs_validate_before_work():
    with pytest.raises(ValueError, match="inclination_deg"):
        C.SweCase(95.0, 0.05)
    with pytest.raises(ValueError, match="fall_height_m"):
        C.SweCase(26.7, -0.01)
    with pytest.raises(ValueError, match="x_range"):
        C.SweCase(26.7, 0.05, x_range=(0.2, 0.1))
    with pytest.raises(ValueError, match="phi"):
        C.DpmCase(26.7, 0.05, phi="guess")
    with pytest.raises(ValueError, match="threads"):
        C.DpmCase(26.7, 0.05, threads=0)
    # every range error is a ConfigError naming the parameter, its value and the range
    with pytest.raises(ConfigError, match=r"cell_size_m = 0.0 m is outside the allowed range"):
        C.SweCase(26.7, 0.05, cell_size_m=0.0)
    with pytest.raises(ConfigError, match="n_windows"):
        C.DpmCase(26.7, 0.05, n_windows=1)


def test_case_identity_is_the_whole_config():
    a = C.SweCase(26.7, 0.05)
    assert C.case_id(a) == C.case_id(C.SweCase(26.7, 0.05))
    assert C.case_id(a) != C.case_id(C.SweCase(26.7, 0.05, cell_size_m=1e-3))
    assert C.case_id(a).startswith("swe_zeta26.70_Hf50.0mm_D15.0mm_")
    assert C.case_from_config(C.case_config(a)) == a
    d = C.DpmCase(26.7, 0.05, preset="smoke")
    assert C.case_from_config(C.case_config(d)) == d


def test_dpm_config_follows_the_case_and_fits_the_funnel():
    from dpm import config as dc

    cfg = C.DpmCase(29.0, 0.075, preset="quick").config()
    assert cfg.domain.inclination_deg == 29.0 and cfg.funnel.fall_height == 0.075
    # the funnel's top (plus 2 d) is inside the raised domain
    top = dc.funnel_geometry(cfg)["extent"]["z"][1]
    assert top <= cfg.domain.z[1]
    comp = C.companion_swe(C.DpmCase(26.7, 0.05, preset="quick"))
    cq = C.DpmCase(26.7, 0.05, preset="quick").config()
    assert comp.x_range == tuple(cq.domain.x) and comp.y_range == tuple(cq.domain.y)
    assert comp.impact_x == pytest.approx(dc.funnel_geometry(cq)["impact"][0])


def _region_fields(inside, dry=None, nx=120, ny=60):
    """Fields on [0, 0.3] x [0, 0.15] m: Fr = 2 where ``inside(X, Y)``, 0.5 elsewhere; h = 0
    where ``dry(X, Y)``. u > 0 everywhere so Fr is |u| / sqrt(g h cos zeta) by construction."""
    x = (np.arange(nx) + 0.5) * 0.3 / nx
    y = (np.arange(ny) + 0.5) * 0.15 / ny
    X, Y = np.meshgrid(x, y)
    fr = np.where(inside(X, Y), 2.0, 0.5)
    h = np.full(X.shape, 2e-3)
    if dry is not None:
        h = np.where(dry(X, Y), 0.0, h)
        fr = np.where(dry(X, Y), np.nan, fr)
    u = fr * np.sqrt(9.81 * math.cos(math.radians(26.7)) * np.maximum(h, 1e-12))
    u = np.where(h > 0, u, np.nan)
    f = make_fields(x, y, h, u, np.where(h > 0, 0.0, np.nan), model="swe", inclination_deg=26.7,
                    Fr=fr)
    return f


STAG = (0.05, 0.075)


def _classify(f):
    m, _ = shock_metrics(f, stagnation=STAG)
    return m, regime(f, m, stagnation=STAG)


def test_regime_of_an_ellipse_is_blunted():
    # an ellipse's width at 90 % of its extent is sqrt(1 - 0.8^2) = 0.6 of its maximum > 0.5
    f = _region_fields(lambda X, Y: ((X - 0.12) / 0.08) ** 2 + ((Y - 0.075) / 0.03) ** 2 < 1)
    m, r = _classify(f)
    assert m.closed and r["enclosed"] and r["regime"] == "blunted"
    assert r["h_min_downslope_m"] == pytest.approx(2e-3)


def test_regime_of_a_wedge_is_teardrop():
    # a wedge narrowing linearly to a point: width at 90 % is 0.1-0.2 of its maximum < 0.5
    f = _region_fields(lambda X, Y: (X > 0.04) & (X < 0.25)
                       & (np.abs(Y - 0.075) < 0.03 * (0.25 - X) / 0.21))
    _, r = _classify(f)
    assert r["enclosed"] and r["regime"] == "teardrop"


def test_dry_cells_up_slope_do_not_open_the_region_but_down_slope_do():
    ell = lambda X, Y: ((X - 0.12) / 0.08) ** 2 + ((Y - 0.075) / 0.03) ** 2 < 1  # noqa: E731
    # dry patch touching the region up-slope of the stagnation point (x = 0.05 m)
    up = _region_fields(ell, dry=lambda X, Y: (X < 0.045) & (np.abs(Y - 0.075) < 0.01))
    m, r = _classify(up)
    assert not m.closed and m.shape == "open"  # compare's strict rule
    assert r["enclosed"] and r["regime"] == "blunted"  # closed down-slope
    down = _region_fields(ell, dry=lambda X, Y: (X > 0.19) & (np.abs(Y - 0.075) < 0.01))
    _, r = _classify(down)
    assert not r["enclosed"] and r["regime"] == "none"


def test_region_running_off_the_plate_is_none():
    f = _region_fields(lambda X, Y: (X > 0.04) & (np.abs(Y - 0.075) < 0.03))
    _, r = _classify(f)
    assert r["regime"] == "none" and not r["enclosed"]


def test_z_filter_drops_high_free_particles_and_their_contacts():
    s = {"id": np.arange(5), "fixed": np.array([True, False, False, False, True]),
         "position": np.array([[0, 0, 0.0], [0, 0, 0.001], [0, 0, 0.05], [0, 0, 0.002],
                               [0, 0, 0.06]]),
         "velocity": np.zeros((5, 3)), "omega": np.zeros((5, 3)), "radius": np.full(5, 1e-3),
         "mass": np.ones(5), "contact_i": np.array([1, 2, 3, 1]),
         "contact_j": np.array([0, 3, -1, 4]), "contact_point": np.zeros((4, 3)),
         "contact_normal": np.zeros((4, 3)), "contact_force": np.zeros((4, 3))}
    out = plate_flow(s, 0.01)
    # particle 2 (free, z = 0.05) goes; particle 4 is fixed (funnel) and stays
    assert out["id"].tolist() == [0, 1, 3, 4]
    assert out["contact_i"].tolist() == [1, 3, 1] and out["contact_j"].tolist() == [0, -1, 4]


def test_a_failing_case_leaves_an_error_record_and_stays_unfinished(tmp_path):
    from studies.report import load_failures

    case = C.SweCase(26.7, 0.05, cell_size_m=6e-3, x_range=(-0.021, 0.1), y_range=(0, 0.06),
                     t_end=0.5, steady_interval=0.05, max_steps=3)
    with pytest.raises(RuntimeError, match="max_steps"):
        R.run_case(case, tmp_path)
    rec = S.read_metrics(S.case_dir(tmp_path, case) / "error.json")
    assert rec["status"] == "failed" and rec["config"] == C.case_config(case)
    assert S.case_status(tmp_path, case) == "broken"
    assert [f["case_id"] for f in load_failures(tmp_path)] == [C.case_id(case)]


def test_friction_by_name_is_stored_as_the_laws_parameters():
    import swe
    from studies.cases import SweCase, case_id, friction_law, friction_params
    from swe.jet import FRICTION_LAWS
    ill = SweCase(26.7, 0.05, friction="illustrative")
    assert ill.friction == ("pouliquen_forterre", 22.0, 40.0, 24.0, 0.136, 0.3e-3)
    assert isinstance(friction_law(ill.friction), swe.PouliquenForterre)
    # the same law given by its numbers is the same case
    assert case_id(SweCase(26.7, 0.05, friction=(22.0, 40.0, 24.0, 0.136, 0.3e-3))) == \
        case_id(ill)
    if "closure" in FRICTION_LAWS:          # reference/closure/ is in the repository
        cal = SweCase(26.7, 0.05, friction="closure")
        law = FRICTION_LAWS["closure"]
        assert cal.friction == ("pouliquen", law.delta1_deg, law.delta2_deg, law.beta, law.L,
                                law.gamma)
        assert friction_law(cal.friction) == law
        assert SweCase(26.7, 0.05).friction == cal.friction      # the default is calibrated
        assert case_id(cal) != case_id(ill)
    with pytest.raises(ConfigError, match="friction = 'bogus'"):
        friction_params("bogus")
    with pytest.raises(ConfigError, match="5 numbers"):
        SweCase(26.7, 0.05, friction=(1.0, 2.0))


def test_a_matched_case_is_redone_when_its_folder_changes(tmp_path):
    import json
    import shutil
    ref = tmp_path / "ref"
    src = Path(__file__).resolve().parents[2] / "reference" / "quick-26.7deg"
    ref.mkdir()
    for name in S.MATCH_FILES:
        if (src / name).is_file():
            shutil.copy(src / name, ref / name)
    case = C.SweCase(26.7, 0.05, cell_size_m=6e-3, t_end=0.3, steady_interval=0.1,
                     matched_to=str(ref))
    R.run_case(case, tmp_path / "out")
    assert S.case_status(tmp_path / "out", case) == "done"
    rec = S.read_metrics(S.case_dir(tmp_path / "out", case) / "metrics.json")
    assert rec["matched_to"]["fingerprint"] == S.source_fingerprint(ref)
    # the folder regenerated (a new realization: another phi): the same case id, redone
    m = json.loads((ref / "metrics.json").read_text())
    m["phi"] = 0.9 * m["phi"]
    (ref / "metrics.json").write_text(json.dumps(m))
    assert S.case_status(tmp_path / "out", case) == "broken"
