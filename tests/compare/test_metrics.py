"""Metrics on synthetic Fields with known answers (analytic teardrop / blunted regions, known jump).

Tolerances: every Fr = 1 edge and every depth jump is placed by linear interpolation between
the last inside and the first outside cell, so it is bracketed and off by at most one cell
(dx); a width has two edges (2 dx); the maximum over columns sampled every dx of a smooth width
W(x) adds at most |W''| dx^2 / 8, negligible here. Depth values sit on nodes and are exact.
"""
import math

import numpy as np
import pytest
from scipy import stats

from compare.metrics import (
    NUMERIC,
    enclosed_region,
    froude_contours,
    grid_spread,
    regime,
    shock_metrics,
    significant,
    spread,
    stagnation_point,
)
from granjet.errors import ConfigError
from granjet.fields import make_fields

from .synthetic import ZETA, G, half_width, half_width_slope, region_fields

SHAPES = {"teardrop": "teardrop", "ellipse": "blunted", "superellipse": "blunted"}
BOX = (0.09, 0.11, 0.0, 0.08)  # the synthetic plate's steady part (h = h_out exactly)


@pytest.mark.parametrize("shape", sorted(SHAPES))
def test_region_geometry(shape):
    f, s = region_fields(shape)
    dx = s["dx"]
    m, line = shock_metrics(f, steady_box=BOX)
    assert m.found and m.closed
    assert abs(m.stagnation_x_m - s["xs"]) <= dx
    assert abs(m.stagnation_y_m - s["yc"]) <= dx / 2
    assert abs(m.x_end_m - s["x_end"]) <= dx
    assert abs(m.x_upstream_m - s["x_up"]) <= dx
    assert abs(m.length_end_m - (s["x_end"] - s["xs"])) <= 2 * dx
    # the depth ramp is centred on the Fr = 1 line: both widths are the analytic 2B
    assert abs(m.width_fr1_m - s["width"]) <= 2 * dx
    assert abs(m.max_width_m - s["width"]) <= 2 * dx
    # depth minimum: the dip's node, exact; it lies on the centreline, so the lowest point too
    assert m.h_min_m == pytest.approx(s["h_min"], abs=1e-12)
    assert m.h_min_x_m == pytest.approx(s["xm"], abs=1e-12)
    assert m.h_min_y_m == pytest.approx(s["yc"], abs=1e-12)
    assert m.h_lowest_m == pytest.approx(s["h_min"], abs=1e-12)
    assert abs(m.lowest_x_m - s["xm"]) <= dx / 2
    assert abs(m.length_m - (s["xm"] - s["xs"])) <= dx
    assert m.h_mean_box_m == pytest.approx(s["h_out"], rel=1e-12)
    assert m.h_mean_inside_m == pytest.approx(s["h"][s["delta"] < 0].mean(), rel=1e-9)
    # the ramp's slope is exact for central differences with both neighbours on the ramp
    assert m.jump_gradient == pytest.approx(s["jump"], rel=1e-9)
    # crest outside is h_out; the least depth inside each column lies between h0 - dip and h0
    assert s["h_out"] / s["h0"] <= m.jump_ratio <= s["h_out"] / s["h_min"]
    assert m.shape == SHAPES[shape], line
    sf = 0.9
    ratio = half_width(shape, sf) / 1.0
    slope = abs(half_width_slope(shape, sf)) * 2 * s["B"] / s["L"]
    tol = (2 * dx * (1 + ratio) + slope * dx) / s["width"]
    assert abs(m.end_width_ratio - ratio) <= tol
    assert isinstance(line, str) and "\n" not in line


# metrics that are positions: compared in absolute terms (a cell of the coarse grid)
POSITIONS = {"stagnation_x_m", "stagnation_y_m", "x_upstream_m", "x_end_m", "lowest_x_m",
             "max_width_x_m", "h_min_x_m", "h_min_y_m"}


@pytest.mark.parametrize("shape", ["teardrop", "ellipse"])
def test_every_metric_is_grid_independent_for_a_shock_over_two_cells(shape):
    # the same flow sampled at 1 mm and 0.5 mm, its depth jump spread over two cells at each
    # resolution (as a shock-capturing scheme or a kernel of width ~dx spreads it). Each edge is
    # bracketed within a coarse cell (1 mm) and the region's lengths are 25-55 mm, so lengths
    # agree to ~2 dx / 25 mm = 8 %; mean depths differ only through the boundary cells.
    # Positions must agree within a coarse cell plus the max-width column's plateau (the
    # ellipse's width is within dx^2-order of its maximum over ~1/4 of its length).
    out = {}
    for dx in (1e-3, 5e-4):
        f, s = region_fields(shape, dx=dx, dj=2 * dx, xs=0.0263)
        out[dx] = shock_metrics(f, steady_box=BOX, stagnation=(0.0263, s["yc"]))[0].to_dict()
    a, b = out[1e-3], out[5e-4]
    for k in NUMERIC:
        if k in ("jump_gradient", "max_width_x_m"):
            continue
        if k in POSITIONS:
            assert abs(a[k] - b[k]) <= 1.5e-3, k
        else:
            assert abs(a[k] - b[k]) <= 0.10 * abs(b[k]), (k, a[k], b[k])
    # the thesis's jump strength is not: half the cells, twice the gradient
    assert a["jump_gradient"] == pytest.approx(0.5 * b["jump_gradient"], rel=0.05)


def test_lowest_point_on_a_flat_bottomed_region_is_on_the_centreline():
    # flat inside (no dip), with one cell off the centreline slightly lower: the region-wide
    # minimum is there, the thesis's lowest point is the middle of the centreline's flat run
    f, s = region_fields("ellipse", dip=0.0)
    dx = s["dx"]
    h = f["h"].values.copy()
    j_off = int(np.argmin(np.abs(s["y"] - (s["yc"] + 0.006))))
    k_off = int(np.argmin(np.abs(s["x"] - 0.035)))
    h[j_off, k_off] -= 1e-5
    g = make_fields(s["x"], s["y"], h, f["u"].values, f["v"].values, model="swe",
                    inclination_deg=ZETA, g=G, attrs=dict(f.attrs))
    m, _ = shock_metrics(g)
    assert m.h_min_y_m == pytest.approx(s["y"][j_off])
    assert m.h_min_x_m == pytest.approx(s["x"][k_off])
    assert m.h_lowest_m == pytest.approx(s["h0"])
    # the flat run on the centreline: from the stagnation point to where the ramp starts,
    # B b(s) = dj / 2 (h within flat_tol = 5 % of the jump height of h0 up to ~0.05 dj later)
    sc = np.linspace(0.5, 1, 200001)
    x_flat_end = s["x0"] + s["L"] * sc[np.nonzero(s["B"] * half_width("ellipse", sc)
                                                  >= s["dj"] / 2)[0][-1]]
    expect = 0.5 * (m.stagnation_x_m + x_flat_end)
    assert abs(m.lowest_x_m - expect) <= dx  # each end of the run within a cell
    assert m.length_m == pytest.approx(m.lowest_x_m - m.stagnation_x_m)


def test_stagnation_point_is_where_u_reverses_on_the_centreline():
    f, s = region_fields("teardrop")
    xs, ys = stagnation_point(f)
    assert abs(xs - s["xs"]) <= s["dx"] and abs(ys - s["yc"]) <= s["dx"] / 2


def test_error_bars_cover_the_noise_free_value_at_the_stated_rate():
    # four windows of a field with independent 3 % noise; the 95 % t-intervals of the averaged
    # metrics must cover the noise-free value in 95 % of trials, within the binomial 3-sigma
    # band of N trials. (Extremum metrics, h_min, max width, jump ratio, are biased by noise and
    # are not claimed; docs/compare.md.)
    f, s = region_fields("ellipse", dx=1e-3, dj=3e-3)
    stag = (s["xs"], s["yc"])
    truth = shock_metrics(f, steady_box=BOX, stagnation=stag)[0]
    rng = np.random.default_rng(20261216)
    keys = ("h_mean_inside_m", "h_mean_box_m", "area_m2", "length_end_m")
    hits = dict.fromkeys(keys, 0)
    n_trials = 60
    for _ in range(n_trials):
        wins = []
        for _ in range(4):
            h = f["h"].values * (1 + rng.normal(0, 0.03, f["h"].shape))
            g = make_fields(s["x"], s["y"], h, f["u"].values, f["v"].values, model="dpm",
                            inclination_deg=ZETA, g=G, attrs=dict(f.attrs))
            wins.append(shock_metrics(g, steady_box=BOX, stagnation=stag)[0])
        sp = spread(wins, confidence=0.95)
        for k in keys:
            hits[k] += abs(sp[k]["mean"] - getattr(truth, k)) <= sp[k]["half_width"]
    band = 3 * math.sqrt(0.95 * 0.05 / n_trials)
    for k in keys:
        assert hits[k] / n_trials >= 0.95 - band, (k, hits[k])


def test_spread_grid_spread_and_significance():
    f, s = region_fields("ellipse")
    m = shock_metrics(f)[0]
    sp = spread([m, m, m])
    assert sp["length_m"]["mean"] == pytest.approx(m.length_m) and sp["length_m"]["half_width"] == 0
    # t quantile for n = 2 samples 1 and 3: mean 2, s = sqrt(2), hw = t_{1,0.975} sqrt(2)/sqrt(2)
    d1, d2 = m.to_dict(), m.to_dict()
    d1["length_m"], d2["length_m"] = 1.0, 3.0
    assert spread([d1, d2])["length_m"]["half_width"] == pytest.approx(stats.t.ppf(0.975, 1))
    gs = grid_spread(m, shock_metrics(region_fields("ellipse", dx=1e-3)[0])[0])
    assert gs["max_width_m"]["half_width"] >= 0
    assert significant({"mean": 1.0, "half_width": 0.2}, {"mean": 1.5, "half_width": 0.2})
    assert not significant({"mean": 1.0, "half_width": 0.3}, {"mean": 1.5, "half_width": 0.3})
    assert significant({"mean": 1.0, "half_width": None}, {"mean": 2.0, "half_width": 0.1}) is None


def _ellipse_fields(fr_out=0.5, nx=120, ny=60):
    """Fr = 2 inside an ellipse on [0, 0.3] x [0, 0.15] m, 0.5 in a gap of 6 mm around it and
    ``fr_out`` beyond; h = 2 mm, u > 0 so Fr = |u| / sqrt(g h cos zeta) by construction."""
    x = (np.arange(nx) + 0.5) * 0.3 / nx
    y = (np.arange(ny) + 0.5) * 0.15 / ny
    X, Y = np.meshgrid(x, y)
    r = np.sqrt(((X - 0.12) / 0.08) ** 2 + ((Y - 0.075) / 0.03) ** 2)
    fr = np.where(r < 1, 2.0, np.where(r < 1.2, 0.5, fr_out))
    h = np.full(X.shape, 2e-3)
    u = fr * np.sqrt(G * math.cos(math.radians(ZETA)) * h)
    return make_fields(x, y, h, u, 0 * u, model="swe", inclination_deg=ZETA, g=G, Fr=fr)


def test_regime_classes_geometric_and_criticality():
    stag = (0.05, 0.075)
    f = _ellipse_fields()
    m = shock_metrics(f, stagnation=stag)[0]
    r = regime(f, m)
    assert r["enclosed"] and r["regime"] == "blunted"  # an ellipse's end-width ratio is 0.6
    assert r["fr_surround"] == pytest.approx(0.5) and r["regime_jg"] == "blunted"
    g = _ellipse_fields(fr_out=1.5)  # supercritical surroundings: Johnson & Gray's teardrop
    r2 = regime(g, shock_metrics(g, stagnation=stag)[0])
    assert r2["regime"] == "blunted" and r2["fr_surround"] == pytest.approx(1.5)
    assert r2["regime_jg"] == "teardrop"


def test_region_mask_and_contour():
    f, s = region_fields("ellipse")
    mask, (xs, ys), closed = enclosed_region(f)
    assert closed
    assert np.array_equal(mask, s["delta"] < 0)
    lines = froude_contours(f)
    outer = max(lines, key=len)
    sc = np.linspace(0, 1, 20001)
    cx = s["x0"] + sc * s["L"]
    cy = s["B"] * half_width("ellipse", sc)
    curve = np.concatenate([np.column_stack([cx, s["yc"] + cy]),
                            np.column_stack([cx, s["yc"] - cy])])
    dist = np.min(np.hypot(outer[:, None, 0] - curve[None, :, 0],
                           outer[:, None, 1] - curve[None, :, 1]), axis=1)
    assert np.max(dist) <= s["dx"]


def test_open_region_touching_edge():
    f, s = region_fields("ellipse", extent=(0.0, 0.07, 0.0, 0.08))
    m, line = shock_metrics(f)
    assert m.found and not m.closed and m.shape == "open"


def test_no_region():
    x = np.linspace(0, 0.05, 51)
    y = np.linspace(0, 0.04, 41)
    h = np.full((41, 51), 2e-3)
    f = make_fields(x, y, h, 0.01 + 0 * h, 0 * h, model="swe", inclination_deg=ZETA)
    m, line = shock_metrics(f)
    assert not m.found and m.shape == "none" and "no supercritical" in line


def test_wetness_is_a_depth_in_particle_diameters():
    # h = 0.4 mm cells are dry for d = 1 mm (threshold 0.5 d) and wet for d = 0.6 mm
    f, s = region_fields("ellipse")
    g = f.copy(deep=True)
    g["h"].values[:, -10:] = 0.4e-3
    g.attrs["particle_diameter_m"] = 1e-3
    m, _ = shock_metrics(g, steady_box=(0.09, 0.12, 0.0, 0.08))
    assert m.wet_depth_m == pytest.approx(0.5e-3)
    assert m.h_mean_box_m == pytest.approx(s["h_out"])  # the 0.4 mm strip is dry, left out
    g.attrs["particle_diameter_m"] = 0.6e-3
    assert shock_metrics(g)[0].wet_depth_m == pytest.approx(0.3e-3)


def test_dry_cells_and_time_dim():
    f, s = region_fields("teardrop")
    f2 = f.expand_dims(time=[0.0, 1.0])
    m1, _ = shock_metrics(f)
    m2, _ = shock_metrics(f2)
    assert m1 == m2
    g = f.copy(deep=True)
    g["h"].values[:, -10:] = np.nan
    g["Fr"].values[:, -10:] = np.nan
    m3, _ = shock_metrics(g)
    assert m3.closed == m1.closed and m3.x_end_m == m1.x_end_m


def test_metrics_bad_arguments():
    f, _ = region_fields("teardrop")
    with pytest.raises(ConfigError, match="end_fraction"):
        shock_metrics(f, end_fraction=1.5)
    with pytest.raises(ConfigError, match="teardrop_ratio"):
        shock_metrics(f, teardrop_ratio=0.0)
    with pytest.raises(ValueError, match="Fr"):
        shock_metrics(f.drop_vars("Fr"))


def test_side_jump_with_a_crest_one_rounding_step_above_the_floor():
    # a flat floor whose "crest" is the next double up: the mid-level rounds onto the floor,
    # so no cell lies below it; there is no jump to place (it crashed a 1 mm jet at 23 deg)
    from compare.metrics import _side_jump
    h1 = next(v for v in 3.0e-4 + np.arange(8) * 1e-19              # ties round to even:
              if 0.5 * (v + np.nextafter(v, 1.0)) == v)               # half of them to v
    hh = np.array([h1, h1, np.nextafter(h1, 1.0), h1])
    y = np.arange(4) * 1e-3
    yj, a, b = _side_jump(y, hh)
    assert np.isnan(yj) and a == h1 and b > h1
    # a real jump is still placed between its cells
    yj, _, _ = _side_jump(y, np.array([1e-3, 1e-3, 3e-3, 3e-3]))
    assert 1e-3 < yj < 2e-3


def test_footprint_is_left_out_of_the_lowest_point_and_the_least_depth():
    # a deeper dip inside the jet's footprint (a supply annulus's hole) must not be the
    # sheet's floor when the footprint is given; without it, it is
    f, s = region_fields("teardrop")
    X, Y = s["X"], s["Y"]
    x_hole = s["xs"] + 0.004
    hole = ((X - x_hole) ** 2 + (Y - s["yc"]) ** 2) <= 0.0015 ** 2
    h = np.where(hole, 0.45 * s["h0"], f["h"].values)   # wet (above 0.3 mm), below h_min
    g = make_fields(s["x"], s["y"], h, f["u"].values, f["v"].values, model="swe",
                    inclination_deg=ZETA, g=G, attrs=dict(f.attrs))
    m_all, _ = shock_metrics(g)
    assert m_all.h_min_m == pytest.approx(0.45 * s["h0"])
    assert abs(m_all.lowest_x_m - x_hole) < 0.0015
    m, _ = shock_metrics(g, footprint=hole)
    assert m.h_min_m == pytest.approx(s["h_min"], rel=1e-3)
    assert abs(m.lowest_x_m - s["xm"]) <= s["dx"]


def test_widest_section_among_real_jumps():
    # the ellipse's jump, and in the region's tail (x > x0 + 0.8 L) a bump of 5 % of its height
    # 0.3 B further out: every section's width still has a jump position, so the widest is the
    # bump's (2.6 B at most) unless sections need half the region's mean jump height
    f, s = region_fields("ellipse")
    X, Y, B, dx = s["X"], s["Y"], s["B"], s["dx"]
    x_tail = s["x0"] + 0.8 * s["L"]
    tail = np.greater(X, x_tail)
    bump = s["h0"] + 0.05 * (s["h_out"] - s["h0"]) * np.clip(
        (np.abs(Y - s["yc"]) - 1.3 * B) / s["dj"] + 0.5, 0.0, 1.0)
    f["h"] = (("y", "x"), np.where(tail, bump, s["h"]), f["h"].attrs)
    every = shock_metrics(f, steady_box=BOX)[0]
    assert every.max_width_x_m > x_tail
    assert every.max_width_m > 2 * B + 4 * dx
    strong = shock_metrics(f, steady_box=BOX, min_jump_fraction=0.5)[0]
    assert abs(strong.max_width_m - 2 * B) <= 2 * dx
    assert strong.max_width_x_m < x_tail
    # the option leaves the rest of the region's measures alone
    for k in ("length_m", "h_min_m", "jump_height_m", "width_fr1_m", "stagnation_x_m"):
        assert getattr(strong, k) == getattr(every, k)
    with pytest.raises(ConfigError, match="min_jump_fraction"):
        shock_metrics(f, min_jump_fraction=1.5)
