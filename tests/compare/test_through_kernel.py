"""A shallow flow's depth field seen through the particles' coarse-graining kernel
(compare.coarse_grain.through_kernel): uniform fields unchanged, h and hu conserved, a step
smoothed to the Gaussian's error function.

Tolerances: the kernel is cut at 3 w and renormalised, which moves weight 1 - exp(-4.5)
= 1.1 % inward, so a smoothed step differs from the uncut Gaussian's erf profile by at most
~0.011 of its height; sampling the kernel on cells of w / 5 adds O((dx / w)^2 / 12) = 0.003.
Sums over a field away from the edges are conserved to rounding."""
import math

import numpy as np
import pytest
from scipy.special import erf

from compare.coarse_grain import CGParams, kernel_params, through_kernel
from granjet.errors import ConfigError
from granjet.fields import make_fields

W = 2.5e-3
DX = W / 5


def _fields(h, u, v):
    ny, nx = h.shape
    x = (np.arange(nx) + 0.5) * DX
    y = (np.arange(ny) + 0.5) * DX
    return make_fields(x, y, h, u, v, model="swe", inclination_deg=26.7, fall_height_m=0.05,
                       nozzle_diameter_m=0.015, g=9.81)


def test_uniform_field_is_unchanged_inside():
    h = np.full((80, 100), 2e-3)
    f = through_kernel(_fields(h, np.full_like(h, 0.4), np.full_like(h, -0.1)), CGParams(W))
    inner = (slice(20, -20), slice(20, -20))           # farther than the cutoff from an edge
    assert np.allclose(f["h"].values[inner], 2e-3, rtol=1e-12)
    assert np.allclose(f["u"].values[inner], 0.4, rtol=1e-12)
    assert np.allclose(f["v"].values[inner], -0.1, rtol=1e-12)


def test_depth_and_momentum_are_conserved():
    X, Y = np.meshgrid(np.arange(100), np.arange(80))
    blob = np.exp(-((X - 50) ** 2 + (Y - 40) ** 2) / 60.0)
    h = np.where(blob > 0.05, 1e-3 * blob, 0.0)        # a wet patch in a dry plate
    u = np.where(h > 0, 0.3 + 0.01 * X, np.nan)
    v = np.where(h > 0, 0.02 * (Y - 40), np.nan)
    f = _fields(h, u, v)
    g = through_kernel(f, CGParams(W))
    hs, us, vs = (np.nan_to_num(g[k].values) for k in ("h", "u", "v"))
    assert hs.sum() == pytest.approx(h.sum(), rel=1e-12)
    assert (hs * us).sum() == pytest.approx((h * np.nan_to_num(u)).sum(), rel=1e-12)
    assert (hs * vs).sum() == pytest.approx((h * np.nan_to_num(v)).sum(), abs=1e-15)
    # wider than the patch now, and dry only beyond the cutoff
    assert (hs > 0).sum() > (h > 0).sum()
    assert np.isnan(g["u"].values[0, 0]) and hs[0, 0] == 0.0


def test_a_step_becomes_the_gaussian_error_function():
    nx, ny = 120, 60
    x = (np.arange(nx) + 0.5) * DX
    xs = x[60] - DX / 2                                 # the step on a cell face
    h0, dh = 1e-3, 2e-3
    h = np.broadcast_to(h0 + dh * (x >= xs), (ny, nx)).copy()
    f = through_kernel(_fields(h, np.zeros_like(h), np.zeros_like(h)), CGParams(W))
    row = f["h"].values[ny // 2]
    exact = h0 + dh * 0.5 * (1.0 + erf((x - xs) / (math.sqrt(2.0) * W)))
    inner = slice(20, -20)
    assert np.max(np.abs(row[inner] - exact[inner])) <= 0.02 * dh


def test_kernel_params_from_the_reductions_attrs_and_fail_loud():
    h = np.full((10, 10), 1e-3)
    f = _fields(h, h * 0, h * 0)
    with pytest.raises(ConfigError, match="coarse-graining attrs"):
        kernel_params(f)
    f.attrs.update(kernel="gaussian", width_m=W, cutoff_m=3 * W)
    p = kernel_params(f)
    assert p.width == W and p.kernel == "gaussian" and p.cutoff == pytest.approx(3 * W)
    with pytest.raises(ConfigError, match="one time"):
        through_kernel(f.expand_dims(time=[0.0]), p)
