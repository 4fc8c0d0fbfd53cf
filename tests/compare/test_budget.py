"""The momentum budget (compare.budget) on an exact steady shallow flow fed through the
coarse-graining, and the falling-column rule (compare.coarse_grain.plate_flow).

The flow: steady, x-uniform in y, on a plate at zeta with Coulomb friction mu and shape factor
chi = 1 + delta^2 (two grains per site moving at u (1 +- delta)). Volume flux q = h u is
constant and momentum obeys

    d/dx (chi rho h u^2 + rho g cos(zeta) h^2 / 2) = rho g h (sin(zeta) - mu cos(zeta)),

solved to round-off with scipy. Its particle realisation on a lattice of spacing a: grain
masses rho h a^2 / 2, pair contacts along x carrying the depth-integrated pressure
P = rho g cos h^2 / 2 (force P a between neighbours), and each grain's wall contact carrying
its share of the basal traction (-mu, 0, 1) rho g cos h a^2 / 2, with the grains at h/4 and
3h/4 so that the contact stress's S_zz is hydrostatic. Coarse-graining is a convolution, which
commutes with d/dx, so the coarse-grained fields obey the same balance; what is left is the
central differences' truncation, (dx^2 / 6) |d^3/dx^3 (M - S)|, and the lattice's O(a^2)
sampling of the same smooth fields.
"""
from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from compare.budget import impact_zone, momentum_budget, region_means, regions
from compare.coarse_grain import (
    CGGrid,
    CGParams,
    coarse_grain,
    column_vz,
    depth_fields,
    plate_flow,
)
from granjet.errors import ConfigError

ZETA, MU, RHO, G, DELTA, PHI = 26.7, 0.40, 800.0, 9.81, 0.3, 0.6
CHI = 1.0 + DELTA ** 2
GS, GC = G * math.sin(math.radians(ZETA)), G * math.cos(math.radians(ZETA))
H0, U0, X0, X1 = 4e-3, 1.0, -0.02, 0.12


def exact(x):
    """h(x) of the steady supercritical flow (module docstring), from h(X0) = H0."""
    q = H0 * U0

    def rhs(_, h):
        return G * h * (math.sin(math.radians(ZETA)) - MU * math.cos(math.radians(ZETA))) \
            / (GC * h - CHI * q * q / h ** 2)

    sol = solve_ivp(rhs, (X0, X1), [H0], rtol=1e-12, atol=1e-15, dense_output=True)
    return sol.sol(np.asarray(x, float))[0], q


def synthetic_snapshot(a: float, y_range=(0.0, 0.03)):
    xs = np.arange(X0, X1 + a / 2, a)
    ys = np.arange(y_range[0], y_range[1] + a / 2, a)
    h, q = exact(xs)
    u = q / h
    nx, ny = xs.size, ys.size
    X, Y = np.meshgrid(xs, ys)                 # (ny, nx)
    Hh, Uu = np.broadcast_to(h, X.shape), np.broadcast_to(u, X.shape)
    pos, vel, mass, rad = [], [], [], []
    for frac, du in ((0.25, -DELTA), (0.75, DELTA)):
        pos.append(np.stack([X, Y, frac * Hh], -1).reshape(-1, 3))
        vel.append(np.stack([Uu * (1 + du), 0 * X, 0 * X], -1).reshape(-1, 3))
        mass.append((RHO * Hh * a * a / 2).ravel())
        rad.append((((3 * PHI * Hh * a * a / 2) / (4 * math.pi)) ** (1 / 3)).ravel())
    pos, vel = np.concatenate(pos), np.concatenate(vel)
    mass, rad = np.concatenate(mass), np.concatenate(rad)
    n = pos.shape[0]
    ids = np.arange(n)
    lower = ids[: nx * ny].reshape(ny, nx)
    # pressure pairs between x-neighbours of the lower grains: force on the left one
    xm = 0.5 * (xs[:-1] + xs[1:])
    hm, _ = exact(xm)
    P = RHO * GC * hm ** 2 / 2
    ci = lower[:, :-1].ravel()
    cj = lower[:, 1:].ravel()
    fpair = np.zeros((ci.size, 3))
    fpair[:, 0] = -np.broadcast_to(P * a, (ny, nx - 1)).ravel()
    cpair = 0.5 * (pos[ci] + pos[cj])
    # basal contacts with the wall (j = -1) below every grain
    hb = pos[:, 2] / np.where(np.arange(n) < nx * ny, 0.25, 0.75)
    fb = np.stack([-MU * RHO * GC * hb * a * a / 2, 0 * hb, RHO * GC * hb * a * a / 2], -1)
    cb = pos * np.array([1.0, 1.0, 0.0])
    return {"time": 0.0, "box": np.array([[X0, X1], list(y_range), [0.0, 0.05]]), "id": ids,
            "position": pos, "velocity": vel, "omega": np.zeros((n, 3)), "radius": rad,
            "mass": mass, "fixed": np.zeros(n, bool),
            "contact_i": np.concatenate([ci, ids]),
            "contact_j": np.concatenate([cj, -np.ones(n, np.int64)]),
            "contact_point": np.concatenate([cpair, cb]),
            "contact_normal": np.tile([1.0, 0, 0], (ci.size + n, 1)),
            "contact_force": np.concatenate([fpair, fb]),
            "gravity": np.array([GS, 0.0, -GC]), "inclination_deg": ZETA,
            "fall_height_m": 0.05, "nozzle_diameter_m": 0.015}


def budget_of(a, dx, w):
    snap = synthetic_snapshot(a)
    grid = CGGrid(x=np.arange(0.0, 0.1 + dx / 2, dx), y=np.arange(0.012, 0.018 + dx / 2, dx),
                  integrate=("z",))
    raw = coarse_grain(snap, grid, CGParams(width=w), stress=True, base_layer=1.0)
    fields = depth_fields(raw, z_extent=0.05, phi=PHI)
    h, _ = exact(grid.x)
    mu = np.full(fields["h"].shape, MU)
    return fields, momentum_budget(fields, mu=mu, K=1.0), grid, h


def truncation_bound(dx):
    """(dx^2 / 6) max |d^3/dx^3 (M_xx - S_xx)| of the exact solution, on [0, 0.1] m."""
    xf = np.linspace(-0.01, 0.11, 4001)
    h, q = exact(xf)
    f = CHI * RHO * q * q / h + RHO * GC * h ** 2 / 2
    d3 = np.gradient(np.gradient(np.gradient(f, xf), xf), xf)
    return dx ** 2 / 6 * float(np.max(np.abs(d3[200:-200])))


@pytest.fixture(scope="module")
def coarse():
    return budget_of(a=0.5e-3, dx=1e-3, w=2e-3)


def test_budget_closes_on_an_exact_steady_flow(coarse):
    fields, b, grid, h = coarse
    inner = (slice(None), slice(5, -5))          # away from the grid's one-sided edges
    grav = b["grav_x"].values[inner]
    res = b["residual_x"].values[inner]
    bound = truncation_bound(1e-3)
    # the terms that balance are O(grav) (13.8 N/m^2); their sum is left at the truncation
    # level plus the lattice's: its line-kernel sums give the pressure to the K_ss accuracy
    # (5e-3, below), its point sums a factor common to mass and forces (1e-5 of gravity)
    stress = np.nanmax(np.abs(b["stress_x"].values[inner]))
    assert np.nanmax(np.abs(grav)) > 10.0 and stress > 0.05
    tol = 2 * bound + 5e-3 * stress + 1e-5 * np.nanmax(np.abs(grav))
    assert np.nanmax(np.abs(res)) <= tol, (np.nanmax(np.abs(res)), tol)
    # and the terms themselves are the exact solution's, smoothed: friction = -mu weight
    assert np.allclose(b["base_x"].values[inner], -MU * RHO * GC * fields["h"].values[inner],
                       rtol=2e-3)


def test_budget_diagnostics_measure_the_assumptions(coarse):
    fields, b, grid, h = coarse
    inner = (slice(None), slice(5, -5))
    # the solid depth / phi is the layer's depth: h recovered to the lattice's accuracy
    assert np.allclose(fields["h"].values[inner], h[5:-5], rtol=2e-3)
    # basal friction coefficient, shape factor, earth-pressure and hydrostatic ratios: the
    # flow's mu, 1 + delta^2, 1 and 1, up to the smoothing of products (O((w/L_h)^2), L_h =
    # h / |h'| > 0.3 m here) and the lattice
    assert np.allclose(b["mu_eff"].values[inner], MU, rtol=1e-6)
    assert np.allclose(b["chi"].values[inner], CHI, rtol=2e-3)
    assert np.allclose(b["K_ss"].values[inner], 1.0, rtol=5e-3)
    assert np.allclose(b["hydrostatic"].values[inner], 1.0, rtol=5e-3)
    # the model with the right mu, K = 1 and chi = 1 misses exactly the shape factor's term
    miss = b["residual_model_x"].values[inner] - b["residual_x"].values[inner]
    # (up to the model pressure's K = 1 against the measured S_xx, the K_ss tolerance)
    assert np.allclose(miss, b["dev_x"].values[inner], rtol=5e-3,
                       atol=2 * truncation_bound(1e-3))
    assert np.nanmax(np.abs(b["dev_x"].values[inner])) > 0.05


def test_budget_residual_converges_at_second_order(coarse):
    _, b1, _, _ = coarse
    _, b2, _, _ = budget_of(a=0.25e-3, dx=0.5e-3, w=2e-3)
    r1 = np.nanmax(np.abs(b1["residual_x"].values[:, 5:-5]))
    r2 = np.nanmax(np.abs(b2["residual_x"].values[:, 10:-10]))
    assert r2 < r1 / 2.5, (r1, r2)   # 4 for second order; the lattice term shrinks too


def test_budget_region_means_and_fail_loud(coarse):
    fields, b, grid, h = coarse
    region = np.zeros(fields["h"].shape, bool)
    region[:, 20:60] = True
    imp = impact_zone(fields, (0.03, 0.015), 0.004)
    masks = regions(fields, region, imp, band_m=0.005)
    assert not (masks["sheet"] & masks["impact"]).any()
    assert masks["jump"][:, 61:65].all() and not masks["jump"][:, 66:].any()
    means = region_means(b, masks)
    assert means["sheet"]["cells"] == int(masks["sheet"].sum())
    assert means["sheet"]["base_x_per_weight"] == pytest.approx(
        -MU * math.cos(math.radians(ZETA)), rel=2e-3)
    with pytest.raises(ConfigError, match="budget variables"):
        momentum_budget(fields.drop_vars("S_xx"))


def test_region_diagnostic_is_the_ratio_of_sums(coarse):
    # a slow cell (speed 1e-3 of the rest) turns its cell ratio chi into ~1e6 x its
    # fluctuations; the region's value is its momentum flux over its rho |u|^2, which that cell
    # barely touches
    fields, _, _, _ = coarse
    f = fields.copy(deep=True)
    j, i = 3, 40
    f["u"][j, i] *= 1e-3
    f["v"][j, i] *= 1e-3
    b = momentum_budget(f)
    assert b["chi"].values[j, i] > 1e4
    flow = np.isfinite(b["chi"].values)
    rec = region_means(b, {"all": flow})["all"]
    assert np.nanmean(b["chi"].values[flow]) > 10
    assert rec["chi"] == pytest.approx(CHI, rel=2e-3)
    assert rec["mu_eff"] == pytest.approx(MU, rel=1e-6)


def test_column_rule_removes_a_falling_column_and_keeps_the_layer():
    rng = np.random.default_rng(3)
    H_f, d = 0.05, 1e-3
    vz = column_vz(H_f, ZETA)
    wn = math.sqrt(2 * G * H_f) * math.cos(math.radians(ZETA))
    assert vz == pytest.approx(-0.6 * wn)
    # a dense layer (v_z spread about 0, down-slope speed) and a column falling along gravity
    n_l, n_c = 400, 150
    lay = np.column_stack([rng.uniform(0, 0.05, n_l), rng.uniform(0, 0.02, n_l),
                           rng.uniform(d, 4 * d, n_l)])
    v_l = np.column_stack([rng.normal(0.5, 0.1, n_l), rng.normal(0, 0.05, n_l),
                           rng.normal(0, 0.15 * wn, n_l)])
    col = np.column_stack([rng.normal(0.02, 0.003, n_c), rng.normal(0.01, 0.003, n_c),
                           rng.uniform(4 * d, 12 * d, n_c)])
    speed = rng.uniform(0.8, 1.0, n_c) * math.sqrt(2 * G * H_f)
    gdir = np.array([math.sin(math.radians(ZETA)), 0, -math.cos(math.radians(ZETA))])
    v_c = speed[:, None] * gdir
    pos, vel = np.concatenate([lay, col]), np.concatenate([v_l, v_c])
    n = n_l + n_c
    # one contact of a column grain with a layer grain, one within the layer
    snap = {"time": 0.0, "box": np.array([[0, 0.05], [0, 0.02], [0.0, 0.1]]),
            "id": np.arange(n), "position": pos, "velocity": vel, "radius": np.full(n, d / 2),
            "mass": np.full(n, 1e-6), "fixed": np.zeros(n, bool),
            "contact_i": np.array([0, n_l]), "contact_j": np.array([1, 2]),
            "contact_point": np.zeros((2, 3)), "contact_normal": np.tile([0, 0, 1.0], (2, 1)),
            "contact_force": np.array([[0.0, 0, 1e-4], [0.0, 0, 3e-4]]),
            "gravity": 9.81 * gdir}
    out = plate_flow(snap, 15 * d, column_vz=vz)
    kept = set(out["id"].tolist())
    assert set(range(n_l)) <= kept                       # the whole layer stays
    assert not kept & set(range(n_l, n))                 # the whole column goes
    assert out["contact_i"].tolist() == [0]              # the layer's own contact stays
    # the column's contact becomes the force on the layer grain (id 2): minus the force on i
    assert np.allclose(out["column_force"], [[0.0, 0.0, -3e-4]])
    # without the rule the column below z_cut stays (the rule is what removes it)
    assert len(plate_flow(snap, 15 * d)["id"]) == n
    with pytest.raises(ValueError, match="column_vz"):
        plate_flow(snap, 15 * d, column_vz=0.5)


def test_phi_auto_refuses_snapshots_without_contacts():
    from compare.coarse_grain import coarse_grain, depth_fields
    from granjet.errors import PhiEstimationError
    snap = synthetic_snapshot(1e-3, y_range=(0.0, 0.01))
    for k in ("contact_i", "contact_j", "contact_point", "contact_normal", "contact_force"):
        snap.pop(k)
    grid = CGGrid(x=np.arange(0.0, 0.1, 2e-3), y=np.arange(0.002, 0.008, 2e-3),
                  integrate=("z",))
    raw = coarse_grain(snap, grid, CGParams(width=2e-3), stress=True)
    with pytest.raises(PhiEstimationError, match="contact forces"):
        depth_fields(raw, z_extent=0.05, phi="auto", phi_box=(0.0, 0.1, 0.0, 0.01))
    assert depth_fields(raw, z_extent=0.05, phi=PHI).attrs["phi"] == PHI


def test_landing_footprint_of_a_disc():
    # a uniform disc of radius R about an off-grid centre: centroid and sqrt(2 <r^2>) = R,
    # to the cell sampling (the cells whose centres fall inside R lie between the discs of
    # R -+ half a cell diagonal)
    from compare.budget import landing_footprint
    from granjet.fields import make_fields

    dx = 2.5e-4
    x = np.arange(0.0, 0.04, dx) + dx / 2
    y = np.arange(0.0, 0.03, dx) + dx / 2
    X, Y = np.meshgrid(x, y)
    xc, yc, R = 0.01712, 0.01493, 0.006
    fz = np.where(np.hypot(X - xc, Y - yc) <= R, -500.0, 0.0)
    fz[0, 0] = 40.0                                 # an upward speck is not the column's force
    z = np.zeros_like(fz)
    f = make_fields(x, y, z + 1e-3, z, z, model="dpm", inclination_deg=26.7,
                    fall_height_m=0.05, nozzle_diameter_m=0.015, g=9.81)
    f["f_col_z"] = (("y", "x"), fz)
    gx, gy, gr = landing_footprint(f)
    assert abs(gx - xc) <= dx / 2 and abs(gy - yc) <= dx / 2
    assert abs(gr - R) <= dx / math.sqrt(2)
    with pytest.raises(ConfigError, match="f_col_z"):
        landing_footprint(f.drop_vars("f_col_z"))
    f["f_col_z"] = (("y", "x"), np.abs(fz))         # no downward force: no column landed
    with pytest.raises(ConfigError, match="no downward force"):
        landing_footprint(f)
