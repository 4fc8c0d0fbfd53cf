"""Depth-integrated momentum budget of a flow on the plate, term by term (either model's Fields).

For the particles, coarse-graining gives an exact balance (Weinhart et al. 2012; thesis
2.131-2.168): with the kernel integrated over z, the z-fluxes drop out, and in steady flow

    d_b M_ab = d_b S_ab + rho_a g_a + tau_b,a + f_col,a            (a, b in x, y)

with ``rho_a`` the areal mass (``mass_areal``), ``M_ab = int sum m v_a v_b W dz`` the momentum
flux, ``S_ab`` the depth-integrated contact stress (tension positive), ``tau_b`` the force
density of the base on the flow and ``f_col`` that of the falling column (compare.coarse_grain).
The momentum flux splits into the shallow-flow model's advection with shape factor 1,
``rho_a u_a u_b`` (u the mass-weighted depth average), and the rest ``M_ab - rho_a u_a u_b``
(the velocity profile's shape factor and the velocity fluctuations). Each term is a force per
plate area [N m^-2]:

=============  ==========================================================================
``adv``        ``d_b (rho_a u_a u_b)``, the advection of the depth-averaged flow
``dev``        ``d_b (M_ab - rho_a u_a u_b)``, shape factor != 1 and fluctuations
``stress``     ``d_b S_ab``, the in-plane divergence of the depth-integrated stress
``grav``       ``rho_a g_a`` (``g_x = g sin zeta``)
``base``       ``tau_b,a``, basal friction
``column``     ``f_col,a``, the falling column's contacts (zero for the shallow flow)
``residual``   ``grav + stress + base + column - adv - dev``: unsteadiness, the mass the
               column hands to the layer, and the discretisation
=============  ==========================================================================

The shallow-flow model replaces three of them (``*_model``): ``dev = 0`` (shape factor 1),
``stress = -d_a (K rho_a g cos(zeta) h / 2)`` (hydrostatic depth-integrated pressure with
earth-pressure ratio K) and ``base = -mu(h, Fr) rho_a g cos(zeta) u_a / |u|`` (its friction
law, evaluated by the caller at the particles' h and Fr). Diagnostics of the assumptions:
shape factor ``chi = M_ss / (rho_a |u|^2)`` along the flow direction s, earth-pressure ratio
``K_ss = S_ss / S_zz``, effective friction ``mu_eff = -tau_b . s / tau_bz``, and the
hydrostatic ratio ``S_zz / (-rho_a g cos(zeta) h / 2)``; each is a map of cell ratios, and a
region's value is the ratio of the region's sums of numerator and denominator
(:func:`region_means`).

Derivatives are second-order central differences on the Fields' grid (one-sided at the edges);
cells without flow count as zero mass, flux and stress.
"""
from __future__ import annotations

import math

import numpy as np
import xarray as xr
from scipy import ndimage

from granjet.errors import ConfigError, check_range

from .coarse_grain import BUDGET_FIELDS

NEEDED = ("mass_areal",) + tuple(k for k in BUDGET_FIELDS
                                 if k.startswith(("M_", "S_", "tau_b")))
"""Fields variables the budget needs (compare.coarse_grain.BUDGET_FIELDS)."""
TERMS = ("adv", "dev", "stress", "grav", "base", "column", "residual")
MODEL_TERMS = ("dev_model", "stress_model", "base_model", "residual_model")
DIAGNOSTICS = ("chi", "K_ss", "mu_eff", "hydrostatic", "mu_model")
NUM, DEN = "__num", "__den"
"""Suffixes of each diagnostic's numerator and denominator maps in the budget Dataset."""


def _z(a):
    return np.nan_to_num(np.asarray(a, float))


def _ddx(a, x, axis):
    return np.gradient(a, x, axis=axis, edge_order=2)


def has_budget_fields(fields: xr.Dataset) -> list:
    """The budget variables ``fields`` lacks (empty when the budget can be evaluated)."""
    return [k for k in NEEDED if k not in fields]


def momentum_budget(fields: xr.Dataset, *, mu=None, K: float = 1.0) -> xr.Dataset:
    """Every term of the depth-integrated momentum balance on ``fields``' grid (module table).

    fields: time-averaged Fields (dims (y, x)) with :data:`NEEDED` (a DPM reduction by
        compare.coarse_grain; ``f_col_*`` optional, zero when absent).
    mu: optional (ny, nx) friction coefficient of the shallow-flow model at the flow's h and
        Fr [1]: adds the ``*_model`` terms and ``mu_model``.
    K: earth-pressure ratio of the model [1], > 0 (Johnson & Gray and the thesis: 1).

    Returns a Dataset with, for each term, ``TERM_x`` and ``TERM_y`` and the along-flow
    component ``TERM_s`` [N m^-2], and the diagnostics (module docstring).
    """
    missing = has_budget_fields(fields)
    if missing:
        raise ConfigError(f"fields lack the budget variables {missing}: reduce the run's "
                          "snapshots again with this version (granjet compare RUN_DIR, or for "
                          "a reference folder the command in its run.json), which writes "
                          "them (compare.coarse_grain.BUDGET_FIELDS)")
    if "time" in fields["h"].dims:
        raise ConfigError("momentum_budget needs time-averaged Fields (dims (y, x)); select or "
                          "average a time first")
    check_range("K", K, 0.0, None, lo_open=True)
    x = fields["x"].values
    y = fields["y"].values
    zeta = math.radians(float(fields.attrs["inclination_deg"]))
    g = float(fields.attrs.get("g", 9.81))
    gs, gc = g * math.sin(zeta), g * math.cos(zeta)
    rho = _z(fields["mass_areal"])
    flow = np.isfinite(np.asarray(fields["u"].values, float)) & (rho > 0)
    u = np.where(flow, _z(fields["u"]), 0.0)
    v = np.where(flow, _z(fields["v"]), 0.0)
    h = np.where(flow, _z(fields["h"]), 0.0)
    M = {ab: _z(fields[f"M_{ab}"]) for ab in ("xx", "xy", "yy")}
    S = {ab: _z(fields[f"S_{ab}"]) for ab in ("xx", "xy", "yy", "zz")}
    tb = [_z(fields[f"tau_b{c}"]) for c in "xyz"]
    fc = [_z(fields[f"f_col_{c}"]) if f"f_col_{c}" in fields else np.zeros_like(rho)
          for c in "xyz"]

    def div(axx, axy, ayy):
        """(d_x a_xx + d_y a_xy, d_x a_xy + d_y a_yy)"""
        return (_ddx(axx, x, 1) + _ddx(axy, y, 0), _ddx(axy, x, 1) + _ddx(ayy, y, 0))

    ruu, ruv, rvv = rho * u * u, rho * u * v, rho * v * v
    t = {"adv": div(ruu, ruv, rvv),
         "dev": div(M["xx"] - ruu, M["xy"] - ruv, M["yy"] - rvv),
         "stress": div(S["xx"], S["xy"], S["yy"]),
         "grav": (rho * gs, np.zeros_like(rho)),
         "base": (tb[0], tb[1]),
         "column": (fc[0], fc[1])}
    t["residual"] = tuple(t["grav"][c] + t["stress"][c] + t["base"][c] + t["column"][c]
                          - t["adv"][c] - t["dev"][c] for c in range(2))
    speed = np.hypot(u, v)
    moving = flow & (speed > 0)
    with np.errstate(invalid="ignore", divide="ignore"):
        sx = np.where(moving, u / speed, np.nan)
        sy = np.where(moving, v / speed, np.nan)
        m_ss = M["xx"] * sx * sx + 2 * M["xy"] * sx * sy + M["yy"] * sy * sy
        s_ss = S["xx"] * sx * sx + 2 * S["xy"] * sx * sy + S["yy"] * sy * sy
        # each diagnostic as (numerator, denominator) on the cells where it is defined: the
        # maps are their ratio, a region's value the ratio of their sums (region_means)
        parts = {"chi": (moving, m_ss, rho * speed ** 2),
                 "K_ss": (flow & (S["zz"] < 0), s_ss, S["zz"]),
                 "mu_eff": (moving & (tb[2] > 0), -(tb[0] * sx + tb[1] * sy), tb[2]),
                 "hydrostatic": (flow & (h > 0), S["zz"], -rho * gc * h / 2)}
        diag = {k: np.where(ok, num / den, np.nan) for k, (ok, num, den) in parts.items()}
    if mu is not None:
        mu = np.asarray(mu, float)
        if mu.shape != rho.shape:
            raise ConfigError(f"mu has shape {mu.shape}, the fields {rho.shape}")
        p = K * rho * gc * h / 2
        t["dev_model"] = (np.zeros_like(rho), np.zeros_like(rho))
        t["stress_model"] = (-_ddx(p, x, 1), -_ddx(p, y, 0))
        mu0 = np.where(moving, np.nan_to_num(mu), 0.0)
        t["base_model"] = (-mu0 * rho * gc * np.nan_to_num(sx),
                           -mu0 * rho * gc * np.nan_to_num(sy))
        t["residual_model"] = tuple(t["grav"][c] + t["stress_model"][c] + t["base_model"][c]
                                    + t["column"][c] - t["adv"][c] for c in range(2))
        diag["mu_model"] = np.where(moving, mu, np.nan)
        # weighted by the model's basal normal stress, as its friction term is
        parts["mu_model"] = (moving & np.isfinite(mu), mu * rho * gc, rho * gc)
    data = {}
    for name, (tx, ty) in t.items():
        data[f"{name}_x"] = (("y", "x"), np.where(flow, tx, np.nan), {"units": "N m^-2"})
        data[f"{name}_y"] = (("y", "x"), np.where(flow, ty, np.nan), {"units": "N m^-2"})
        data[f"{name}_s"] = (("y", "x"), np.where(moving, tx * sx + ty * sy, np.nan),
                             {"units": "N m^-2", "long_name": f"{name}, along the flow"})
    for k, a in diag.items():
        ok, num, den = parts[k]
        data[k] = (("y", "x"), a, {"units": "1"})
        data[f"{k}{NUM}"] = (("y", "x"), np.where(ok, num, np.nan), {"units": "N m^-2"})
        data[f"{k}{DEN}"] = (("y", "x"), np.where(ok, den, np.nan), {"units": "N m^-2"})
    data["rho_g"] = (("y", "x"), np.where(flow, rho * g, np.nan),
                     {"units": "N m^-2", "long_name": "areal weight rho_a g"})
    return xr.Dataset(data, coords={"x": fields["x"], "y": fields["y"]},
                      attrs={"K": K, "inclination_deg": float(fields.attrs["inclination_deg"]),
                             "g": g})


def impact_zone(fields: xr.Dataset, impact_xy, jet_radius: float) -> np.ndarray:
    """Mask of the jet's footprint on the plate: the ellipse of semi-axes
    ``jet_radius / cos(zeta)`` down-slope and ``jet_radius`` across around ``impact_xy`` [m]
    (a round jet falling along gravity, cut by the plate)."""
    check_range("jet_radius", jet_radius, 0.0, None, lo_open=True, units="m")
    zeta = math.radians(float(fields.attrs["inclination_deg"]))
    X, Y = np.meshgrid(fields["x"].values, fields["y"].values)
    ax = jet_radius / math.cos(zeta)
    return ((X - impact_xy[0]) / ax) ** 2 + ((Y - impact_xy[1]) / jet_radius) ** 2 <= 1.0


def landing_footprint(fields: xr.Dataset) -> tuple[float, float, float]:
    """Where the particles' falling column joins the layer: the centroid ``(x, y)`` [m] and
    the disc-equivalent radius ``sqrt(2 <r^2>)`` [m] about it (a uniform disc of radius R
    gives R) of the column's plate-normal force on the layer, ``-f_col_z``, over the plate.

    The column meets the heap under the jet, not the bare plate: its footprint is centred
    up-slope of the jet axis's foot and wider than the column measured above the heap."""
    if "f_col_z" not in fields:
        raise ConfigError("fields lack f_col_z, the falling column's force on the layer: "
                          "reduce the run's snapshots again with this version "
                          "(compare.coarse_grain.BUDGET_FIELDS)")
    f = fields["f_col_z"]
    if "time" in f.dims:
        raise ConfigError("landing_footprint needs time-averaged Fields (dims (y, x))")
    w = np.clip(-_z(f.values), 0.0, None)
    total = float(w.sum())
    if not total > 0:
        raise ConfigError("f_col_z holds no downward force of a falling column: no column "
                          "landed in these fields")
    X, Y = np.meshgrid(fields["x"].values, fields["y"].values)
    xc, yc = float((w * X).sum() / total), float((w * Y).sum() / total)
    r2 = float((w * ((X - xc) ** 2 + (Y - yc) ** 2)).sum() / total)
    return xc, yc, math.sqrt(2.0 * r2)


def regions(fields: xr.Dataset, region_mask, impact_mask, band_m: float) -> dict:
    """The budget's regions, as masks over the flowing cells: ``impact`` (the jet's footprint),
    ``sheet`` (the enclosed supercritical region outside the footprint), ``jump`` (the cells
    within ``band_m`` [m] outside the region), ``outside`` (the rest of the flow)."""
    check_range("band_m", band_m, 0.0, None, lo_open=True, units="m")
    x, y = fields["x"].values, fields["y"].values
    flow = np.isfinite(np.asarray(fields["u"].values, float))
    region = np.asarray(region_mask, bool)
    imp = np.asarray(impact_mask, bool) & flow
    if region.any():
        dist = ndimage.distance_transform_edt(~region, sampling=(y[1] - y[0], x[1] - x[0]))
        band = (dist > 0) & (dist <= band_m)
    else:
        band = np.zeros_like(region)
    out = {"impact": imp, "sheet": region & flow & ~imp, "jump": band & flow & ~imp}
    out["outside"] = flow & ~imp & ~region & ~band
    return out


def region_means(budget: xr.Dataset, masks: dict) -> dict:
    """Area means of every term per region (x and along-flow components, N m^-2; and over the
    region's mean ``rho_a g``, in units of the weight), and each diagnostic as the ratio of its
    numerator's and denominator's sums over the region (``mu_eff``: the region's friction force
    over its normal force), which slow cells with near-zero speed or stress cannot dominate as
    they dominate a mean of cell ratios."""
    out = {}
    for name, mask in masks.items():
        mask = np.asarray(mask, bool)
        rec = {"cells": int(mask.sum())}
        if mask.any():
            rg = float(np.nanmean(budget["rho_g"].values[mask]))
            rec["rho_g_N_m2"] = rg
            for v in budget.data_vars:
                if v == "rho_g" or v.endswith((NUM, DEN)):
                    continue
                if f"{v}{NUM}" in budget:
                    num = budget[f"{v}{NUM}"].values[mask]
                    den = budget[f"{v}{DEN}"].values[mask]
                    ok = np.isfinite(num) & np.isfinite(den)
                    dsum = float(den[ok].sum())
                    rec[v] = float(num[ok].sum()) / dsum if ok.any() and dsum != 0 else None
                    continue
                a = budget[v].values[mask]
                val = float(np.nanmean(a)) if np.isfinite(a).any() else None
                rec[v] = val
                if v.endswith(("_x", "_s")) and val is not None and rg > 0:
                    rec[v + "_per_weight"] = val / rg
        out[name] = rec
    return out


def sheet_profile(fields: xr.Dataset, impact_xy, radius: float, n_theta: int = 16,
                  width: float | None = None) -> dict:
    """The sheet leaving the impact: on the ring of ``radius`` [m] around ``impact_xy`` [m]
    (cells within ``width`` [m] of it, default 1.5 cells), per azimuth bin (theta from
    down-slope, ``n_theta`` bins): the bulk volume flux per unit azimuth ``r h u_r``
    [m^3 s^-1 rad^-1], the flux-weighted radial speed ``u_r`` [m/s] and the mean depth [m];
    and over the whole ring the total volume flux and the flux-weighted mean radial speed.
    The same function for either model's Fields (h, u, v)."""
    check_range("radius", radius, 0.0, None, lo_open=True, units="m")
    check_range("n_theta", n_theta, 4, 360)
    x, y = fields["x"].values, fields["y"].values
    dx = float(x[1] - x[0])
    width = 1.5 * dx if width is None else width
    X, Y = np.meshgrid(x, y)
    rx, ry = X - impact_xy[0], Y - impact_xy[1]
    r = np.hypot(rx, ry)
    ring = np.abs(r - radius) <= width / 2
    h = _z(fields["h"])
    u, v = _z(fields["u"]), _z(fields["v"])
    with np.errstate(invalid="ignore", divide="ignore"):
        ur = (u * rx + v * ry) / r
    th = np.mod(np.arctan2(ry, rx), 2 * math.pi)
    edges = np.linspace(0, 2 * math.pi, n_theta + 1)
    k = np.clip(np.digitize(th, edges) - 1, 0, n_theta - 1)
    flux, speed, depth = np.zeros(n_theta), np.full(n_theta, np.nan), np.full(n_theta, np.nan)
    for b in range(n_theta):
        sel = ring & (k == b)
        if not sel.any():
            continue
        q = h[sel] * ur[sel]                      # volume flux per unit length of the ring
        flux[b] = radius * float(q.mean())        # per unit azimuth
        depth[b] = float(h[sel].mean())
        pos = q > 0
        if pos.any():
            speed[b] = float((q[pos] * ur[sel][pos]).sum() / q[pos].sum())
    total = float(flux.sum() * (2 * math.pi / n_theta))
    ok = np.isfinite(speed) & (flux > 0)
    mean_speed = float((flux[ok] * speed[ok]).sum() / flux[ok].sum()) if ok.any() else np.nan
    return {"theta_rad": (0.5 * (edges[1:] + edges[:-1])).tolist(), "flux_per_rad": flux.tolist(),
            "radial_speed_m_s": speed.tolist(), "depth_m": depth.tolist(),
            "volume_flux_m3_s": total, "mean_radial_speed_m_s": mean_speed, "radius_m": radius}
