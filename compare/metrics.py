"""Shock metrics of the enclosed supercritical region, for any Fields Dataset (either model).

The same functions measure DPM and shallow-flow Fields; each definition is written beside the
thesis's (Fransen 2012, sections 5.1.2 and 5.5-5.8) in docs/compare.md. In short:

* wet (one rule for both models): finite h, u, v, Fr and ``h > wet_depth_per_d * d`` with d the
  particle diameter (attr ``particle_diameter_m``; the thesis's 0.6 mm for Fields without one).
* centreline: ``y_center``, else attr ``impingement_y_m``/``impact_y_m``, else the h-weighted
  mean y of the wet cells.
* stagnation point (5.1.2; Johnson & Gray's): the foot of the jet's neutral streamline, on
  the centreline where the basal down-slope velocity of the layer changes sign from up-slope
  (< 0) to down-slope (>= 0). The basal velocity is ``u_base`` where the Fields have it (DPM:
  the grains touching the base, compare.coarse_grain's ``base_layer``), else the
  depth-averaged u (the shallow flow's plug velocity). Linear between the two cells; among
  several crossings the one nearest the impact point (attr ``impingement_x_m``/
  ``impact_x_m``), else the strongest.
* enclosed region: the connected wet ``Fr > 1`` component first met going down-slope along
  the centreline from the stagnation point, holes filled. ``closed`` when it touches neither
  the grid's edge nor a dry cell.
* length (5.7.1): stagnation point to the lowest point *on the centreline* inside the region;
  the lowest point is the middle of the run of centreline cells within ``flat_tol`` of the
  jump height above the centreline minimum (a flat bottom's middle; a smooth minimum's vertex).
* width (5.7.2, fig. 5.14b): in each cross-section, the distance between the two depth jumps,
  each placed where h rises through the mid-level between the least depth inside and the crest
  outside (linear between cells); the maximum over the region's columns.
* jump: depth ratio ``h2 / h1`` (crest outside over least depth inside) and height
  ``h2 - h1`` per side and column, averaged over ``jump_x_range``. Both are independent of how
  many cells the shock is spread over. ``jump_gradient`` is the thesis's "jump strength"
  (5.6.2, max |dh/dy| at the edges): it scales with 1/(cells across the shock), so it is kept
  only to set beside the thesis's 200 mm/m.
* mean depths: inside the region; around it (wet cells within half a maximum width); in the
  thesis's steady box ``steady_box`` (x 0.10-0.15, y 0.05-0.10 m; NaN where off the grid).
* shape (geometric): ``end_width_ratio = W(x_up + 0.9 (x_end - x_up)) / W_max`` of the Fr = 1
  widths; ``teardrop`` below 0.5, else ``blunted``; ``open`` when not closed.
* :func:`regime`: the phase-diagram classes; geometric (closed down-slope of the stagnation
  point + end-width ratio) and, beside it, Johnson & Gray's criticality class from the Froude
  number of the flow surrounding the shock's down-slope half.
"""
from __future__ import annotations

import math
from dataclasses import asdict, dataclass
from dataclasses import fields as dc_fields

import numpy as np
import xarray as xr
from scipy import ndimage, stats

from granjet.errors import check_range
from granjet.fields import validate_fields

WET_DEPTH_PER_D = 0.5
"""A cell is wet when its depth exceeds half a particle diameter: thinner than that there is no
flowing layer, only scattered grains (and the kernel's tails around them)."""
DEFAULT_DIAMETER_M = 6e-4
"""Particle diameter for Fields without ``particle_diameter_m``.

The thesis's d, docs/design.md §2.
"""
THESIS_STEADY_BOX = (0.10, 0.15, 0.05, 0.10)
"""The thesis's steady-flow box (x0, x1, y0, y1) [m] (5.5: phi and the outside depth)."""


@dataclass(frozen=True)
class ShockMetrics:
    """Characteristics of the enclosed supercritical region. Lengths in m, depths in m."""
    model: str
    """model that produced the Fields ("dpm" or "swe")"""
    found: bool
    """a supercritical region was found"""
    closed: bool
    """the region is surrounded by subcritical wet flow (not the grid edge or dry cells)"""
    shape: str
    """geometric class: "teardrop", "blunted", "open" (not closed) or "none" (no region)"""
    wet_depth_m: float
    """depth above which a cell is wet [m] (WET_DEPTH_PER_D particle diameters)"""
    stagnation_x_m: float
    """stagnation point, down-slope position [m]"""
    stagnation_y_m: float
    """stagnation point, cross-slope position [m] (the centreline)"""
    x_upstream_m: float
    """up-slope end of the region (Fr = 1) [m]"""
    x_end_m: float
    """down-slope end of the region (Fr = 1) [m]"""
    length_m: float
    """stagnation point to the lowest point on the centreline (thesis 5.7.1) [m]"""
    length_end_m: float
    """stagnation point to the region's down-slope end [m]"""
    lowest_x_m: float
    """down-slope position of the lowest point on the centreline [m]"""
    h_lowest_m: float
    """least depth on the centreline inside the region [m]"""
    max_width_m: float
    """largest distance between the two depth jumps of a cross-section (fig. 5.14b) [m]"""
    max_width_x_m: float
    """down-slope position of the maximum width [m]"""
    width_fr1_m: float
    """largest cross-slope extent of the Fr > 1 region [m]"""
    h_min_m: float
    """least depth anywhere in the region [m]"""
    h_min_x_m: float
    """position of that least depth, x [m]"""
    h_min_y_m: float
    """position of that least depth, y [m]"""
    h_mean_inside_m: float
    """mean depth of the wet cells inside the region [m]"""
    h_mean_around_m: float
    """mean depth of the wet cells outside the region within half a maximum width of it [m]"""
    h_mean_box_m: float
    """mean depth of the wet cells in the steady box (default the thesis's) [m]"""
    jump_ratio: float
    """depth ratio across the jump, crest outside over least depth inside [1]"""
    jump_height_m: float
    """depth rise across the jump, crest outside minus least depth inside [m]"""
    jump_gradient: float
    """the thesis's jump strength, mean max |dh/dy| at the edges [m/m] (grid dependent)"""
    jump_x_range_m: tuple
    """down-slope range over which the jump is averaged [m]"""
    end_width_ratio: float
    """Fr = 1 width at 90 % of the down-slope extent over the maximum Fr = 1 width [1]"""
    area_m2: float
    """area of the region [m^2]"""

    def to_dict(self) -> dict:
        d = asdict(self)
        d["jump_x_range_m"] = list(self.jump_x_range_m)
        return {k: (None if isinstance(v, float) and not math.isfinite(v) else v)
                for k, v in d.items()}


NUMERIC = tuple(f.name for f in dc_fields(ShockMetrics)
                if f.type in ("float", float) and f.name != "wet_depth_m")
"""The ShockMetrics fields that are numbers measured from the flow (error bars, gathering)."""


def summary(m: ShockMetrics) -> str:
    """One-line summary of a ShockMetrics (lengths in mm)."""
    if not m.found:
        return f"{m.model}: no supercritical region"
    mm = 1e3
    return (f"{m.model}: {m.shape} region ({'closed' if m.closed else 'open'}), stagnation "
            f"x={m.stagnation_x_m * mm:.1f} mm, length {m.length_m * mm:.1f} mm to the lowest "
            f"point ({m.length_end_m * mm:.1f} mm to the end), width {m.max_width_m * mm:.1f} mm "
            f"at x={m.max_width_x_m * mm:.1f} mm, h_min {m.h_min_m * mm:.2f} mm, h inside/box "
            f"{m.h_mean_inside_m * mm:.2f}/{m.h_mean_box_m * mm:.2f} mm, jump ratio "
            f"{m.jump_ratio:.2f} (height {m.jump_height_m * mm:.2f} mm), end-width ratio "
            f"{m.end_width_ratio:.2f}")


def _select_time(fields: xr.Dataset, time):
    if "time" in fields["h"].dims:
        if time is None:
            return fields.isel(time=-1)
        return fields.sel(time=time, method="nearest")
    return fields


def froude_contours(fields: xr.Dataset, level: float = 1.0, time=None) -> list:
    """The ``Fr = level`` contour lines as a list of (n, 2) arrays of (x, y) [m]."""
    import contourpy

    f = _select_time(validate_fields(fields), time)
    fr = np.ma.masked_invalid(np.asarray(f["Fr"].values, float))
    gen = contourpy.contour_generator(f["x"].values, f["y"].values, fr,
                                      line_type=contourpy.LineType.Separate)
    return [np.asarray(line) for line in gen.lines(level)]


# ----------------------------------------------------------------------------- wetness
def wet_depth(fields: xr.Dataset, wet_depth_per_d: float = WET_DEPTH_PER_D) -> float:
    """The depth [m] above which a cell of ``fields`` is wet: ``wet_depth_per_d`` diameters."""
    check_range("wet_depth_per_d", wet_depth_per_d, 0.0, 100.0)
    d = float(fields.attrs.get("particle_diameter_m", DEFAULT_DIAMETER_M))
    if not (math.isfinite(d) and d > 0):
        d = DEFAULT_DIAMETER_M
    return wet_depth_per_d * d


def wet_mask(fields: xr.Dataset, h_wet: float | None = None) -> np.ndarray:
    """(ny, nx) bool: finite h, u, v, Fr and ``h > h_wet`` (default :func:`wet_depth`)."""
    h_wet = wet_depth(fields) if h_wet is None else float(h_wet)
    arrs = [np.asarray(fields[k].values, float) for k in ("h", "u", "v", "Fr")]
    ok = np.logical_and.reduce([np.isfinite(a) for a in arrs])
    return ok & (np.nan_to_num(arrs[0]) > h_wet)


def _centre_row(f, wet, y_center):
    y = f["y"].values
    if y_center is None:  # the DPM side and swe.jet both write impingement_y_m
        y_center = f.attrs.get("impingement_y_m", f.attrs.get("impact_y_m"))
    if y_center is None or not np.isfinite(y_center):
        hw = np.where(wet, np.nan_to_num(f["h"].values), 0.0)
        y_center = float((hw.sum(axis=1) * y).sum() / hw.sum())
    return int(np.argmin(np.abs(y - y_center)))


def stagnation_point(fields: xr.Dataset, *, y_center=None, h_wet=None, time=None):
    """(x, y) [m]: where the basal velocity turns from up-slope to down-slope on the
    centreline (see module)."""
    f = _select_time(validate_fields(fields), time)
    wet = wet_mask(f, h_wet)
    x, y = f["x"].values, f["y"].values
    if not wet.any():
        return float("nan"), float("nan")
    jc = _centre_row(f, wet, y_center)
    basal = "u_base" if "u_base" in f else "u"
    u = np.asarray(f[basal].values[jc], float)
    w = wet[jc] & np.isfinite(u)
    k = np.nonzero(w[:-1] & w[1:] & (u[:-1] < 0.0) & (u[1:] >= 0.0))[0]
    x_imp = f.attrs.get("impingement_x_m", f.attrs.get("impact_x_m"))
    if k.size:
        xc = x[k] + (x[k + 1] - x[k]) * (-u[k]) / (u[k + 1] - u[k])
        if x_imp is not None and np.isfinite(x_imp):
            best = int(np.argmin(np.abs(xc - x_imp)))
        else:
            best = int(np.argmax(u[k + 1] - u[k]))
        return float(xc[best]), float(y[jc])
    if x_imp is not None and np.isfinite(x_imp):  # no reversal (e.g. a short run): the impact
        return float(x_imp), float(y[jc])
    sp = np.where(w, np.hypot(u, f["v"].values[jc]), np.inf)
    return float(x[int(np.argmin(sp))]), float(y[jc])


# ----------------------------------------------------------------------------- region
def enclosed_region(fields: xr.Dataset, *, stagnation=None, y_center=None, h_wet=None,
                    time=None, froude_level: float = 1.0):
    """Mask (ny, nx) of the enclosed region and the stagnation point ``(x, y)`` [m].

    Returns ``(mask, (x_s, y_s), closed)``; the mask is all False when no region exists.
    """
    f = _select_time(validate_fields(fields), time)
    x, y = f["x"].values, f["y"].values
    wet = wet_mask(f, h_wet)
    if not wet.any():
        return np.zeros_like(wet), (np.nan, np.nan), False
    if stagnation is None:
        stagnation = stagnation_point(f, y_center=y_center, h_wet=h_wet)
    xs, ys = float(stagnation[0]), float(stagnation[1])
    sup = wet & (np.nan_to_num(f["Fr"].values) > froude_level)
    lab, n = ndimage.label(sup)
    if n == 0:
        return np.zeros_like(sup), (xs, ys), False
    js = int(np.argmin(np.abs(y - ys)))
    ks = int(np.argmin(np.abs(x - xs)))
    down = np.nonzero(lab[js, ks:])[0]
    if down.size:  # the first supercritical cell down-slope of the stagnation point
        comp = lab[js, ks + down[0]]
    else:          # else the component nearest to it
        jj, kk = np.nonzero(sup)
        i = int(np.argmin((x[kk] - xs) ** 2 + (y[jj] - ys) ** 2))
        comp = lab[jj[i], kk[i]]
    chosen = ndimage.binary_fill_holes(lab == comp)
    edge = chosen[0].any() or chosen[-1].any() or chosen[:, 0].any() or chosen[:, -1].any()
    ring = ndimage.binary_dilation(chosen) & ~chosen
    closed = (not edge) and bool(np.all(wet[ring]))
    return chosen, (xs, ys), closed


def _crossing(a, b, fa, fb, level=1.0):
    """Position where a linear function with values fa at a and fb at b equals ``level``."""
    if not (np.isfinite(fa) and np.isfinite(fb)) or fa == fb:
        return 0.5 * (a + b)
    t = (fa - level) / (fa - fb)
    return a + min(max(t, 0.0), 1.0) * (b - a)


def _fr1_extent(mask, x, y, fr, level=1.0):
    """Up-slope and down-slope ends [m] and the Fr = 1 width of each column [m]."""
    ny, nx = mask.shape
    dx, dy = float(x[1] - x[0]), float(y[1] - y[0])
    x_end, x_up = -np.inf, np.inf
    for j in np.nonzero(mask.any(axis=1))[0]:
        ks = np.nonzero(mask[j])[0]
        k0, k1 = ks[0], ks[-1]
        xe = _crossing(x[k1], x[k1 + 1], fr[j, k1], fr[j, k1 + 1], level) if k1 + 1 < nx \
            else x[k1] + dx / 2
        xu = _crossing(x[k0], x[k0 - 1], fr[j, k0], fr[j, k0 - 1], level) if k0 > 0 \
            else x[k0] - dx / 2
        x_end, x_up = max(x_end, xe), min(x_up, xu)
    widths = np.zeros(nx)
    edges = np.full((nx, 2), -1)
    for k in np.nonzero(mask.any(axis=0))[0]:
        js = np.nonzero(mask[:, k])[0]
        j0, j1 = js[0], js[-1]
        edges[k] = j0, j1
        ylo = _crossing(y[j0], y[j0 - 1], fr[j0, k], fr[j0 - 1, k], level) if j0 > 0 \
            else y[j0] - dy / 2
        yhi = _crossing(y[j1], y[j1 + 1], fr[j1, k], fr[j1 + 1, k], level) if j1 + 1 < ny \
            else y[j1] + dy / 2
        widths[k] = yhi - ylo
    return float(x_up), float(x_end), widths, edges


def _side_jump(yy, hh):
    """One side of a cross-section, ordered outward from the centreline: the jump position
    (h rising through the mid-level between the least depth and the crest), h1, h2."""
    ok = np.isfinite(hh)
    if ok.sum() < 2:
        return np.nan, np.nan, np.nan
    hh = np.where(ok, hh, -np.inf)
    kc = int(np.argmax(hh))              # crest
    h2 = float(hh[kc])
    inner = hh[:kc + 1]
    h1 = float(np.min(inner[np.isfinite(inner)])) if kc > 0 else np.nan
    if not (h2 > h1):
        return np.nan, h1, h2
    mid = 0.5 * (h1 + h2)
    below = np.nonzero(inner[:kc] < mid)[0]
    if below.size == 0:                  # crest a rounding step above the floor: no jump
        return np.nan, h1, h2
    j = int(below[-1])                   # last cell below the mid-level before the crest
    return float(_crossing(yy[j], yy[j + 1], hh[j], hh[j + 1], mid)), h1, h2


def _depth_jumps(h, mask, edges, y, jc, reach):
    """Per column: (y_lo, y_hi) of the two depth jumps and (h1, h2) of each side, NaN where the
    column is not in the region. The search runs from the centreline to ``reach`` cells beyond
    the Fr = 1 edge."""
    ny, nx = h.shape
    out = np.full((nx, 6), np.nan)       # y_lo, y_hi, h1_lo, h2_lo, h1_hi, h2_hi
    for k in np.nonzero(edges[:, 0] >= 0)[0]:
        j0, j1 = edges[k]
        up = slice(jc, min(ny, j1 + reach + 1))
        dn = slice(max(0, j0 - reach), jc + 1)
        yh, h1h, h2h = _side_jump(y[up], h[up, k])
        yl, h1l, h2l = _side_jump(y[dn][::-1], h[dn, k][::-1])
        out[k] = yl, yh, h1l, h2l, h1h, h2h
    return out


def _lowest_on_centreline(h, wet, mask, x, jc, xs, jump_height, flat_tol):
    """x [m] and depth [m] of the lowest point on the centreline inside the region, the
    middle of the run within ``flat_tol * jump_height`` of the minimum."""
    row = np.where(mask[jc] & wet[jc] & (x >= xs), h[jc], np.nan)
    if not np.isfinite(row).any():
        return np.nan, np.nan
    k = int(np.nanargmin(row))
    hmin = float(row[k])
    tol = flat_tol * (jump_height if np.isfinite(jump_height) and jump_height > 0 else hmin)
    near = np.isfinite(row) & (row <= hmin + tol)
    a = b = k
    while a > 0 and near[a - 1]:
        a -= 1
    while b < x.size - 1 and near[b + 1]:
        b += 1
    if a == b and 0 < k < x.size - 1 and np.isfinite(row[k - 1]) and np.isfinite(row[k + 1]):
        c = row[k - 1] - 2 * row[k] + row[k + 1]  # parabola's vertex, within half a cell
        off = 0.5 * (row[k - 1] - row[k + 1]) / c if c > 0 else 0.0
        return float(x[k] + np.clip(off, -0.5, 0.5) * (x[1] - x[0])), hmin
    return float(0.5 * (x[a] + x[b])), hmin


def _jump_gradient(h, wet, edges, x, y, jx, nwin):
    """The thesis's jump strength: mean of the largest outward |dh/dy| near each edge."""
    ny = h.shape[0]
    dhdy = np.gradient(np.where(wet, h, np.nan), float(y[1] - y[0]), axis=0)
    grads = []
    for k in np.nonzero((x >= jx[0]) & (x <= jx[1]) & (edges[:, 0] >= 0))[0]:
        for j_edge, sign in ((edges[k, 0], -1.0), (edges[k, 1], 1.0)):
            g = sign * dhdy[max(0, j_edge - nwin):min(ny, j_edge + nwin + 1), k]
            g = g[np.isfinite(g)]
            if g.size:
                grads.append(float(g.max()))
    return float(np.mean(grads)) if grads else np.nan


def _mean_depths(h, wet, mask, x, y, max_width, box):
    dx, dy = float(x[1] - x[0]), float(y[1] - y[0])
    inside = mask & wet
    h_in = float(np.mean(h[inside])) if inside.any() else np.nan
    dist = ndimage.distance_transform_edt(~mask, sampling=(dy, dx))
    around = (dist <= 0.5 * max_width) & ~mask & wet
    h_around = float(np.mean(h[around])) if around.any() else np.nan
    bx0, bx1, by0, by1 = box
    inbox = ((x[None, :] >= bx0) & (x[None, :] <= bx1) & (y[:, None] >= by0)
             & (y[:, None] <= by1) & wet)
    h_box = float(np.mean(h[inbox])) if inbox.any() else np.nan
    return h_in, h_around, h_box


def _no_region(model, h_wet, xs, ys):
    nan = float("nan")
    vals = {f.name: nan for f in dc_fields(ShockMetrics)}
    vals.update(model=model, found=False, closed=False, shape="none", wet_depth_m=h_wet,
                stagnation_x_m=xs, stagnation_y_m=ys, jump_x_range_m=(nan, nan), area_m2=0.0)
    return ShockMetrics(**vals)


def shock_metrics(fields: xr.Dataset, *, stagnation=None, y_center=None, h_wet=None,
                  time=None, jump_x_range=None, steady_box=THESIS_STEADY_BOX,
                  end_fraction: float = 0.9, teardrop_ratio: float = 0.5,
                  flat_tol: float = 0.05, froude_level: float = 1.0, footprint=None,
                  min_jump_fraction: float = 0.0):
    """Measure the enclosed region of a Fields Dataset. Returns ``(ShockMetrics, summary_str)``.

    stagnation: (x, y) [m] to override :func:`stagnation_point`. y_center: centreline [m].
    h_wet: depth [m] at or below which a cell is dry (default :func:`wet_depth`).
    time: which time of a ``(time, y, x)`` Dataset (nearest; default the last).
    jump_x_range: (x0, x1) [m] for the jump; default the middle half of stagnation to end.
    steady_box: (x0, x1, y0, y1) [m] for ``h_mean_box_m`` (default the thesis's).
    end_fraction: where along the extent the end width is taken, in (0.5, 1).
    teardrop_ratio: end-width ratio below which the shape is a teardrop, in (0, 1).
    flat_tol: a flat bottom is the centreline within this fraction of the jump height of the
        minimum, in [0, 1).
    footprint: optional (ny, nx) mask of the jet's footprint on the plate (e.g.
        compare.budget.impact_zone), left out of the searches for the lowest point and the
        least depth: the impact's own structure there (a shallow-flow model's supply annulus,
        the particles' heap under the jet) is not the sheet's floor.
    min_jump_fraction: the maximum width is taken over the sections whose depth jump (crest
        minus floor, the lower of the two sides) is at least this fraction of the region's
        mean jump height ``jump_height_m``, in [0, 1] (0: every section with a jump position).
    froude_level: the region is the connected ``Fr > froude_level`` component and its extent
        is read on that contour, >= 1 (1: the Fr = 1 line; above 1 for a shock whose
        surroundings are supercritical, Johnson & Gray's teardrop, where Fr = 1 lies outside
        the shock).
    """
    check_range("end_fraction", end_fraction, 0.5, 1.0, lo_open=True, hi_open=True)
    check_range("teardrop_ratio", teardrop_ratio, 0.0, 1.0, lo_open=True, hi_open=True)
    check_range("flat_tol", flat_tol, 0.0, 1.0, hi_open=True)
    check_range("froude_level", froude_level, 1.0, None)
    check_range("min_jump_fraction", min_jump_fraction, 0.0, 1.0)
    f = _select_time(validate_fields(fields), time)
    if f.sizes["x"] < 3 or f.sizes["y"] < 3:
        raise ValueError(f"shock_metrics needs >= 3 cells along x and y, got {f.sizes['x']} x "
                         f"{f.sizes['y']}")
    model = str(f.attrs["model"])
    h_wet = wet_depth(f) if h_wet is None else float(h_wet)
    mask, (xs, ys), closed = enclosed_region(f, stagnation=stagnation, y_center=y_center,
                                             h_wet=h_wet, froude_level=froude_level)
    if not mask.any():
        m = _no_region(model, h_wet, xs, ys)
        return m, summary(m)
    x, y = f["x"].values, f["y"].values
    dx, dy = float(x[1] - x[0]), float(y[1] - y[0])
    h = np.asarray(f["h"].values, float)
    fr = np.asarray(f["Fr"].values, float)
    wet = wet_mask(f, h_wet)
    x_up, x_end, w_fr, edges = _fr1_extent(mask, x, y, fr, froude_level)
    width_fr1 = float(w_fr.max())
    x_f = x_up + end_fraction * (x_end - x_up)
    end_ratio = float(np.interp(x_f, x, w_fr) / width_fr1) if width_fr1 > 0 else np.nan
    shape = ("teardrop" if end_ratio < teardrop_ratio else "blunted") if closed else "open"
    jc = int(np.argmin(np.abs(y - ys)))
    hd = np.where(wet, h, np.nan)
    reach = max(3, int(round(0.25 * width_fr1 / dy)))
    jumps = _depth_jumps(hd, mask, edges, y, jc, reach)
    widths = jumps[:, 1] - jumps[:, 0]
    if jump_x_range is None:
        jump_x_range = (xs + 0.25 * (x_end - xs), xs + 0.75 * (x_end - xs))
    jx = (float(jump_x_range[0]), float(jump_x_range[1]))
    cols = (x >= jx[0]) & (x <= jx[1])
    h1 = jumps[cols][:, [2, 4]].ravel()
    h2 = jumps[cols][:, [3, 5]].ravel()
    ok = np.isfinite(h1) & np.isfinite(h2) & (h1 > 0)
    jump_ratio = float(np.mean(h2[ok] / h1[ok])) if ok.any() else np.nan
    jump_height = float(np.mean(h2[ok] - h1[ok])) if ok.any() else np.nan
    if min_jump_fraction > 0 and np.isfinite(jump_height):
        # a section counts for the widest only where its jump (the lower side's rise) is
        # a jump, not a bump in the closing tail of the region
        rise = np.fmin(jumps[:, 3] - jumps[:, 2], jumps[:, 5] - jumps[:, 4])
        widths = np.where(rise >= min_jump_fraction * jump_height, widths, np.nan)
    kmax = int(np.nanargmax(widths)) if np.isfinite(widths).any() else int(np.argmax(w_fr))
    search = mask if footprint is None else mask & ~np.asarray(footprint, bool)
    lowest_x, h_lowest = _lowest_on_centreline(h, wet, search, x, jc, xs, jump_height, flat_tol)
    hin = np.where(search & wet, h, np.nan)
    jm, km = np.unravel_index(int(np.nanargmin(hin)), h.shape) if np.isfinite(hin).any() \
        else (jc, int(np.argmin(np.abs(x - xs))))
    max_width = float(widths[kmax]) if np.isfinite(widths[kmax]) else width_fr1
    h_in, h_around, h_box = _mean_depths(h, wet, mask, x, y, max_width, steady_box)
    nwin = max(1, int(round(max(2.0 * dy, 0.25 * width_fr1) / dy)))
    m = ShockMetrics(
        model=model, found=True, closed=bool(closed), shape=shape, wet_depth_m=h_wet,
        stagnation_x_m=xs, stagnation_y_m=ys, x_upstream_m=x_up, x_end_m=x_end,
        length_m=float(lowest_x - xs), length_end_m=float(x_end - xs), lowest_x_m=lowest_x,
        h_lowest_m=h_lowest, max_width_m=max_width, max_width_x_m=float(x[kmax]),
        width_fr1_m=width_fr1, h_min_m=float(h[jm, km]), h_min_x_m=float(x[km]),
        h_min_y_m=float(y[jm]), h_mean_inside_m=h_in, h_mean_around_m=h_around,
        h_mean_box_m=h_box, jump_ratio=jump_ratio, jump_height_m=jump_height,
        jump_gradient=_jump_gradient(h, wet, edges, x, y, jx, nwin), jump_x_range_m=jx,
        end_width_ratio=end_ratio, area_m2=float(mask.sum() * dx * dy))
    return m, summary(m)


# ----------------------------------------------------------------------------- regime
REGIMES = ("none", "blunted", "teardrop")
"""Phase-diagram classes; the index is the ``regime_code`` in the study's metrics Dataset."""


def regime(fields: xr.Dataset, metrics: ShockMetrics, *, stagnation=None, h_wet=None,
           teardrop_ratio: float = 0.5, froude_level: float = 1.0) -> dict:
    """Phase-diagram classes of a Fields Dataset and its metrics.

    ``regime`` (geometric): a region is enclosed when it touches neither the grid edge nor
    dry cells *down-slope* of the stagnation point (a shallow-flow source leaves a thin
    supercritical rim up-slope that can reach dry cells; the phase diagram asks whether the
    Fr = 1 line closes down-slope); then ``teardrop`` when the end-width ratio is below
    ``teardrop_ratio``, else ``blunted``; otherwise ``none``.

    ``regime_jg`` (Johnson & Gray 2011): from the criticality of the flow surrounding the
    shock, the median Fr of the wet cells outside the region within (0.25, 0.75] maximum
    widths of it, down-slope of the maximum width: supercritical (> 1) -> ``teardrop`` (an
    oblique jump that closes to a point), subcritical -> ``blunted`` (information travels
    up-slope and blunts the front); ``none`` without an enclosed region.

    Also ``enclosed``, ``fr_surround`` (that median) and ``h_min_downslope_m``.
    ``froude_level``: the region's Froude level, as given to :func:`shock_metrics`.
    """
    out = {"regime": "none", "regime_jg": "none", "enclosed": False,
           "fr_surround": float("nan"), "h_min_downslope_m": float("nan")}
    if not metrics.found:
        return out
    f = _select_time(fields, None)
    if stagnation is None:
        stagnation = (metrics.stagnation_x_m, metrics.stagnation_y_m)
    mask, (xs, _), _ = enclosed_region(f, stagnation=stagnation, h_wet=h_wet,
                                       froude_level=froude_level)
    if not mask.any():
        return out
    x, y = f["x"].values, f["y"].values
    h = np.asarray(f["h"].values, float)
    fr = np.asarray(f["Fr"].values, float)
    wet = wet_mask(f, h_wet)
    edge = mask[0].any() or mask[-1].any() or mask[:, 0].any() or mask[:, -1].any()
    ring = ndimage.binary_dilation(mask) & ~mask
    dry_down = ring & ~wet & (x[None, :] > xs)
    down = mask & wet & (x[None, :] >= xs)
    if down.any():
        out["h_min_downslope_m"] = float(h[down].min())
    enclosed = (not edge) and not dry_down.any()
    out["enclosed"] = bool(enclosed)
    if not enclosed:
        return out
    out["regime"] = "teardrop" if metrics.end_width_ratio < teardrop_ratio else "blunted"
    W = metrics.max_width_m if np.isfinite(metrics.max_width_m) else metrics.width_fr1_m
    dist = ndimage.distance_transform_edt(~mask, sampling=(float(y[1] - y[0]),
                                                           float(x[1] - x[0])))
    band = (wet & ~mask & (dist > 0.25 * W) & (dist <= 0.75 * W)
            & (x[None, :] >= metrics.max_width_x_m))
    if band.any():
        out["fr_surround"] = float(np.median(fr[band]))
        out["regime_jg"] = "teardrop" if out["fr_surround"] > 1.0 else "blunted"
    return out


# ----------------------------------------------------------------------------- error bars
def spread(samples, confidence: float = 0.95) -> dict:
    """Mean and confidence half-width of each numeric metric over independent samples.

    samples: ShockMetrics (or their dicts) from independent time windows of one run. The
    half-width is ``t_{n-1} s / sqrt(n)`` (Student's t, sample standard deviation s), which
    covers the noise-free value at the rate ``confidence`` when the window values scatter
    independently and normally about it. Returns ``{name: {"mean", "half_width", "n"}}``.
    """
    check_range("confidence", confidence, 0.0, 1.0, lo_open=True, hi_open=True)
    dicts = [s.to_dict() if isinstance(s, ShockMetrics) else dict(s) for s in samples]
    out = {}
    for name in NUMERIC:
        v = np.array([d.get(name) for d in dicts], dtype=float)
        v = v[np.isfinite(v)]
        if v.size == 0:
            out[name] = {"mean": None, "half_width": None, "n": 0}
            continue
        hw = (float(stats.t.ppf(0.5 + confidence / 2, v.size - 1) * v.std(ddof=1)
                    / math.sqrt(v.size)) if v.size >= 2 else None)
        out[name] = {"mean": float(v.mean()), "half_width": hw, "n": int(v.size)}
    return out


def grid_spread(fine: ShockMetrics, coarse: ShockMetrics) -> dict:
    """Grid-convergence uncertainty of each numeric metric: ``|m(fine) - m(coarse)|`` at two
    resolutions (for a first-order method the fine grid's error is about that difference;
    for second order a third of it, so this errs on the wide side).
    Returns ``{name: {"mean": fine value, "half_width", "n": 2}}``."""
    a, b = fine.to_dict(), coarse.to_dict()
    out = {}
    for name in NUMERIC:
        va, vb = a.get(name), b.get(name)
        hw = abs(va - vb) if va is not None and vb is not None else None
        out[name] = {"mean": va, "half_width": hw, "n": 2}
    return out


def significant(a: dict | None, b: dict | None) -> bool | None:
    """Whether two models' values of a metric differ beyond both uncertainties:
    ``|mean_a - mean_b| > half_width_a + half_width_b``; None when either is unknown."""
    if not a or not b or a.get("mean") is None or b.get("mean") is None:
        return None
    if a.get("half_width") is None or b.get("half_width") is None:
        return None
    return bool(abs(a["mean"] - b["mean"]) > a["half_width"] + b["half_width"])
