"""Scenario geometry (pure numpy/numba, no simulation): rough base, funnel rings, top-up."""
import math

import numpy as np
import pytest
from scipy.spatial import cKDTree

from dpm import config as C
from dpm import jet as J


def _min_dist(p):
    d, _ = cKDTree(p).query(p, k=2)
    return d[:, 1].min()


def test_base_is_non_overlapping_dense_and_seeded():
    d = 1e-3
    rng = np.random.default_rng(3)
    b = J.rough_base_positions((0, 0.03), (0, 0.02), d, 0.5, rng, attempts_per_particle=100)
    assert b.shape[1] == 3 and np.all(b[:, 2] == 0.0)
    assert _min_dist(b[:, :2]) >= d                       # non-overlapping discs
    area = 0.03 * 0.02
    coverage = len(b) * math.pi * d**2 / 4 / area
    # target within 1 disc
    assert coverage == pytest.approx(0.5, abs=0.5 * math.pi * d**2 / 4 / area)
    assert np.all((b[:, 0] >= 0) & (b[:, 0] <= 0.03) & (b[:, 1] >= 0) & (b[:, 1] <= 0.02))
    again = J.rough_base_positions((0, 0.03), (0, 0.02), d, 0.5, np.random.default_rng(3), 100)
    assert np.array_equal(b, again)


def test_base_numba_kernel_matches_numpy_reference():
    d = 1e-3
    rng = np.random.default_rng(7)
    cand = np.column_stack([rng.uniform(0, 0.01, 2000), rng.uniform(0, 0.008, 2000)])
    ref = J.rsa_discs_reference(cand, d, n_target=60)
    nx, ny = 10, 8
    head = -np.ones(nx * ny, dtype=np.int64)
    nxt = -np.ones(60, dtype=np.int64)
    acc = np.zeros((60, 2))
    n = J._rsa_grid(cand, d, 0.0, 0.0, 0.001, 0.001, nx, ny, head, nxt, acc, 0, 60)
    assert n == len(ref)
    assert np.array_equal(acc[:n], ref)


def test_base_beyond_jamming_raises_naming_the_key():
    with pytest.raises(ValueError, match="base.coverage"):
        J.rough_base_positions((0, 0.01), (0, 0.01), 1e-3, 0.53, np.random.default_rng(0), 2)


def test_funnel_local_with_s_min_is_the_same_where_asked():
    # the events' form: the radial distance only above s_min, inf below; the same bits where
    # it is computed, so the masks the events build from it are unchanged
    cfg = C.load_config(preset="thesis-steady")
    rng = np.random.default_rng(5)
    lo, hi = np.array([0.0, 0.0, 0.0]), np.array([0.25, 0.15, 0.12])
    pos = lo + rng.random((5000, 3)) * (hi - lo)
    s, radial = J.funnel_local(cfg, pos)
    s_min = -0.01
    s2, radial2 = J.funnel_local(cfg, pos, s_min=s_min)
    np.testing.assert_array_equal(s2, s)
    above = s > s_min
    assert 0 < above.sum() < len(s)
    np.testing.assert_array_equal(radial2[above], radial[above])
    assert np.all(np.isinf(radial2[~above]))


def test_funnel_rings_geometry():
    cfg = C.load_config(preset="thesis-steady")
    p, ring = J.funnel_ring_positions(cfg)
    geo = C.funnel_geometry(cfg)
    d = cfg.species.diameter
    a = math.radians(60)
    s, radial = J.funnel_local(cfg, p)
    assert ring.max() == 24
    for k in range(25):
        sel = ring == k
        # a ring is a circle in a plane normal to gravity at its axial height
        assert np.allclose(s[sel], (24 - k) * d * math.cos(a), atol=1e-15)
        assert np.allclose(radial[sel], geo["ring_radii"][k], rtol=1e-12)
        # neighbours on a ring are at most d apart: no gap a particle fits through
        q = p[sel]
        gap = np.linalg.norm(q - np.roll(q, 1, axis=0), axis=1)
        assert gap.max() <= d * (1 + 1e-12)
    # consecutive rings touch: their centre lines are d apart (d sin a radially, d cos a axially)
    assert (math.hypot(geo["ring_radii"][0] - geo["ring_radii"][1], d * math.cos(a))
            == pytest.approx(d))
    # clear outlet diameter D
    assert 2 * (radial[ring == 24].min() - d / 2) == pytest.approx(0.015, rel=1e-12)
    # the axis is along gravity
    g = np.array(cfg.gravity_vector)
    top = p[ring == 0].mean(0)
    out = p[ring == 24].mean(0)
    axis = (out - top) / np.linalg.norm(out - top)
    assert np.allclose(axis, g / np.linalg.norm(g), atol=1e-12)
    # origin: top centre at x = origin_x, mid-width
    assert np.allclose(top[:2], (0.0, 0.075), atol=1e-12)
    lo, hi = geo["extent"]["x"]
    # the validated extent bounds the particles (a ring's discrete points may miss the circle's
    # extreme by at most R (1 - cos(pi / n_c)) < d^2 / R)
    assert lo <= p[:, 0].min() - d / 2 < lo + d * d / geo["ring_radii"][-1]
    assert hi - d * d / geo["ring_radii"][-1] < p[:, 0].max() + d / 2 <= hi


def test_insertion_candidates_inside_the_fill_region_and_non_overlapping():
    cfg = C.load_config(preset="quick")
    rng = np.random.default_rng(0)
    cand = J.insertion_candidates(cfg, rng, 5000)
    s, radial = J.funnel_local(cfg, cand)
    s_lo, s_hi = J.fill_region(cfg)
    assert np.all((s >= s_lo - 1e-12) & (s <= s_hi + 1e-12))
    assert np.all(radial <= J.inner_radius(cfg, s) + 1e-12)
    # uniform in volume: the fraction in the upper half of the region equals its volume share
    r_mid = J.inner_radius(cfg, 0.5 * (s_lo + s_hi))
    def frustum(r1, r2):
        return r1 * r1 + r1 * r2 + r2 * r2
    share = frustum(r_mid, J.inner_radius(cfg, s_hi)) / (
        frustum(r_mid, J.inner_radius(cfg, s_hi)) + frustum(J.inner_radius(cfg, s_lo), r_mid))
    frac = np.mean(s > 0.5 * (s_lo + s_hi))
    assert frac == pytest.approx(share, abs=4 * math.sqrt(share * (1 - share) / 5000))  # 4 sigma
    funnel, _ = J.funnel_ring_positions(cfg)
    keep = J.accept_non_overlapping(cand, funnel, cfg.species.diameter)
    both = np.concatenate([funnel, cand[keep]])
    assert len(keep) > 10
    assert _min_dist(both[len(funnel) - 0:]) >= cfg.species.diameter
    dist, _ = cKDTree(funnel).query(cand[keep])
    assert dist.min() >= cfg.species.diameter


def test_accept_non_overlapping_is_greedy_in_order():
    d = 1.0
    cand = np.array([[0, 0, 0], [0.5, 0, 0], [1.0, 0, 0], [3, 0, 0]], dtype=float)
    existing = np.array([[3.5, 0, 0]])
    # #1 overlaps #0; #2 touches #0 (distance d, allowed); #3 overlaps the existing one
    assert J.accept_non_overlapping(cand, existing, d).tolist() == [0, 2]


def _accept_reference(cand, existing, d):
    """accept_non_overlapping by a scan: in order, keep a candidate at least d from every
    existing centre and every kept candidate."""
    kept, centres = [], list(existing)
    for i, c in enumerate(cand):
        if all(np.sum((c - q) ** 2) >= d * d for q in centres):
            kept.append(i)
            centres.append(c)
    return kept


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_accept_non_overlapping_equals_a_scan(seed):
    # the cell grid gives the scan's choice: dense clouds (many conflicts), existing centres
    # inside and outside the candidates' box, the cell count capped for a sparse one
    rng = np.random.default_rng(seed)
    d = 0.1
    for n_ex, n_c, size in ((400, 150, 1.0), (50, 300, 0.8), (0, 200, 0.6), (30, 40, 20.0)):
        existing = rng.uniform(-0.2, size + 0.2, (n_ex, 3))
        cand = rng.uniform(0.0, size, (n_c, 3))
        assert (J.accept_non_overlapping(cand, existing, d).tolist()
                == _accept_reference(cand, existing, d))


def test_outside_and_section_flux():
    cfg = C.load_config(preset="smoke")
    p = np.array([[0.0, 0.02, 0.01], [-0.02, 0.02, 0.0], [0.0, 0.05, 0.0], [0.1, 0.0, 0.0]])
    assert J.outside_xy(p, cfg).tolist() == [False, True, True, True]
    # N particles moving at u through a slab of width w: flux = N u / w
    pos = np.array([[0.04, 0.01, 0.0], [0.041, 0.02, 0.0], [0.05, 0.0, 0.0]])
    vel = np.array([[0.5, 0, 0], [0.3, 0, 0], [9.0, 0, 0]])
    n_dot, m_dot = J.section_flux(pos, vel, np.array([1.0, 2.0, 1.0]), [0.04], 0.004)
    assert n_dot[0] == pytest.approx(0.8 / 0.004) and m_dot[0] == pytest.approx(1.1 / 0.004)


# ---- regression: the smoke preset's geometry for seed 1 -------------------------------------
# Regenerate (after an intended change of the placement rules) with
#   python tests/dpm/test_jet_geometry.py --regenerate
REFERENCE = __import__("pathlib").Path(__file__).parent / "data" / "smoke_geometry.json"


def _smoke_geometry() -> dict:
    cfg = C.load_config(preset="smoke")
    base = J.rough_base_positions(cfg.domain.x, cfg.domain.y, cfg.species.diameter,
                                  cfg.base.coverage, np.random.default_rng([cfg.run.seed, 0]),
                                  cfg.base.attempts_per_particle)
    funnel, ring = J.funnel_ring_positions(cfg)
    cand = J.insertion_candidates(cfg, np.random.default_rng([cfg.run.seed, 1]),
                                  cfg.funnel.insertion_attempts)
    keep = J.accept_non_overlapping(cand, funnel, cfg.species.diameter)
    return {"n_base": len(base), "base_first": base[:3].tolist(),
            "ring_counts": np.bincount(ring).tolist(), "funnel_first": funnel[:2].tolist(),
            "n_first_insertion": len(keep), "first_inserted": cand[keep][:2].tolist()}


def test_smoke_geometry_regression():
    import json
    ref = json.loads(REFERENCE.read_text())
    now = _smoke_geometry()
    assert now["n_base"] == ref["n_base"] and now["ring_counts"] == ref["ring_counts"]
    assert now["n_first_insertion"] == ref["n_first_insertion"]
    for k in ("base_first", "funnel_first", "first_inserted"):
        # positions: same draws, same arithmetic up to libm differences (a few ulp of 0.1 m)
        assert np.allclose(now[k], ref[k], rtol=0, atol=1e-15), k


if __name__ == "__main__":
    import json
    import sys
    if "--regenerate" in sys.argv:
        REFERENCE.write_text(json.dumps(_smoke_geometry(), indent=1) + "\n")
        print(f"wrote {REFERENCE}")
