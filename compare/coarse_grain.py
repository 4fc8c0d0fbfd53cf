"""Coarse-graining of particle snapshots into continuum fields (thesis section 2.3, 5.2-5.7).

Pipeline: snapshot dict (``/tmp/snapshot_spec.md`` contract, or converted from MercuryDPM
``.data``/``.fstat``) -> :func:`coarse_grain` on a :class:`CGGrid` -> raw CG Dataset of linear
sums (density, momentum, ...) -> :func:`time_average` over snapshots -> :func:`derive`
(velocity, stresses) or :func:`depth_fields` (the Fields Dataset of docs/design.md section 1,
``model="dpm"``).

Conventions
-----------
* Kernel: Gaussian (2.132) of width ``w`` (standard deviation) cut at ``cutoff_factor * w`` and
  renormalised so it integrates to one over its support; or Lucy's polynomial
  ``(1 + 3q)(1 - q)^3``, ``q = r / c``, with cutoff ``c = 2 sqrt(3) w`` so that, in 3-D, its
  per-axis standard deviation equals ``w`` too.
* An integrated axis (``CGGrid.integrate``) uses the lower-dimensional kernel: the z-integrated
  ("depth") fields are sums with the 2-D kernel in (x, y), i.e. exact integrals over all z of
  the uncut 3-D Gaussian fields. Quantities then carry one length unit more (kg/m^2, m, N/m).
* Stress is the Cauchy stress of (2.168), tension positive: a static bed under gravity has
  ``sigma_zz = -rho g cos(zeta) (s - z)`` (compressive magnitude ``rho g cos(zeta) (s - z)``).
  Pair contacts contribute ``-f_ij (x) r_ij`` on the segment r_i -> r_j; contacts with fixed
  particles and walls ``-f_ik (x) (r_i - c_ik)`` on the segment r_i -> c_ik, plus the
  interaction force density ``t = sum f_ik W(r - c_ik)`` (2.159). Kinetic stress is
  ``-sum m u' u' W = -(sum m u u W - rho U U)`` (2.163-2.166).
* Only moving particles carry mass (2.131); fixed particles enter through their contacts.
"""
from __future__ import annotations

import math
import warnings
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import xarray as xr
from numba import get_num_threads

from dpm.io import SNAPSHOT_KEYS, read_snapshot
from granjet.errors import ConfigError, PhiEstimationError, check_range
from granjet.fields import make_fields

from . import kernels as K

COMP = ("x", "y", "z")
_BUFFER_BYTES = 512 * 2**20  # cap on the per-thread accumulation buffers


# --------------------------------------------------------------------------- parameters, grid
@dataclass(frozen=True)
class CGParams:
    """Coarse-graining kernel.

    width: Gaussian standard deviation w [m], > 0 (thesis default 2.5 mm = 4.17 d).
    kernel: ``"gaussian"`` (2.132, cut and renormalised) or ``"lucy"``.
    cutoff_factor: Gaussian cutoff in units of w [1], in [2, 10] (thesis and MercuryDPM: 3).
    """
    width: float = 0.0025
    kernel: str = "gaussian"
    cutoff_factor: float = 3.0

    def __post_init__(self):
        check_range("CGParams.width", self.width, 0.0, None, lo_open=True, units="m")
        if self.kernel not in ("gaussian", "lucy"):
            raise ConfigError(f"CGParams.kernel = {self.kernel!r} is not allowed: must be "
                              "'gaussian' or 'lucy'")
        check_range("CGParams.cutoff_factor", self.cutoff_factor, 2.0, 10.0)

    @property
    def kind(self) -> int:
        return K.GAUSS if self.kernel == "gaussian" else K.LUCY

    @property
    def cutoff(self) -> float:
        """Kernel support radius c [m]."""
        if self.kernel == "gaussian":
            return self.cutoff_factor * self.width
        return 2.0 * math.sqrt(3.0) * self.width

    def norm(self, dim: int) -> float:
        """Prefactor making the ``dim``-dimensional kernel integrate to one [m^-dim]."""
        w, c = self.width, self.cutoff
        if self.kernel == "lucy":
            return {1: 5.0 / (4.0 * c), 2: 5.0 / (math.pi * c * c),
                    3: 105.0 / (16.0 * math.pi * c ** 3)}[dim]
        a = c / (math.sqrt(2.0) * w)
        if dim == 1:
            return 1.0 / (math.sqrt(2.0 * math.pi) * w * math.erf(a))
        if dim == 2:
            return 1.0 / (2.0 * math.pi * w * w * (1.0 - math.exp(-a * a)))
        return 1.0 / ((2.0 * math.pi * w * w) ** 1.5
                      * (math.erf(a) - 2.0 / math.sqrt(math.pi) * a * math.exp(-a * a)))

    def weight(self, r, dim: int):
        """Kernel value at distance(s) ``r`` [m] in ``dim`` dimensions (NumPy; for references)."""
        r = np.asarray(r, float)
        c = self.cutoff
        if self.kernel == "gaussian":
            val = np.exp(-0.5 * (r / self.width) ** 2)
        else:
            q = r / c
            val = (1 + 3 * q) * (1 - q) ** 3
        return np.where(r < c, self.norm(dim) * val, 0.0)


def _axis(values, name):
    a = np.atleast_1d(np.asarray(values, float))
    if a.ndim != 1 or a.size == 0 or not np.all(np.isfinite(a)):
        raise ValueError(f"CGGrid.{name} must be a non-empty 1-D array of finite node coordinates")
    if a.size > 1:
        d = np.diff(a)
        if not np.all(d > 0) or np.max(np.abs(d - d.mean())) > 1e-6 * d.mean():
            raise ValueError(f"CGGrid.{name} must be uniformly spaced and increasing")
    return a


@dataclass(frozen=True)
class CGGrid:
    """Evaluation nodes [m]. ``integrate`` lists axes integrated over (their array is ignored).

    3-D fields: all three axes given. An (x, z) slice at y = y0: ``y=[y0]``. Depth-integrated
    (x, y) fields: ``integrate=("z",)``. Use :meth:`plate` for the usual depth-averaged grid.
    """
    x: np.ndarray
    y: np.ndarray
    z: np.ndarray = field(default_factory=lambda: np.zeros(1))
    integrate: tuple = ()

    def __post_init__(self):
        bad = [a for a in self.integrate if a not in COMP]
        if bad or len(set(self.integrate)) != len(self.integrate) or len(self.integrate) > 2:
            raise ValueError(f"CGGrid.integrate = {self.integrate!r} must be distinct axes from "
                             f"{COMP}, at most two")
        for name in COMP:
            arr = np.zeros(1) if name in self.integrate else _axis(getattr(self, name), name)
            object.__setattr__(self, name, arr)

    @classmethod
    def plate(cls, x0: float, x1: float, y0: float, y1: float, dx: float) -> CGGrid:
        """Depth-integrated grid of cell centres covering [x0, x1] x [y0, y1].

        Cell spacing is dx [m].
        """
        if not (dx > 0):
            raise ValueError(f"dx = {dx!r} must be > 0 m")
        if not (x1 - x0 >= 2 * dx and y1 - y0 >= 2 * dx):
            raise ValueError(f"plate extent [{x0}, {x1}] x [{y0}, {y1}] "
                             f"must span >= 2 cells of {dx} m")
        nx = int(round((x1 - x0) / dx))
        ny = int(round((y1 - y0) / dx))
        x = x0 + (np.arange(nx) + 0.5) * (x1 - x0) / nx
        y = y0 + (np.arange(ny) + 0.5) * (y1 - y0) / ny
        return cls(x=x, y=y, integrate=("z",))

    @property
    def active(self) -> np.ndarray:
        return np.array([0 if a in self.integrate else 1 for a in COMP], np.int64)

    @property
    def dim(self) -> int:
        return 3 - len(self.integrate)

    @property
    def shape(self) -> np.ndarray:
        return np.array([self.x.size, self.y.size, self.z.size], np.int64)

    def _origin_spacing(self):
        o = np.array([self.x[0], self.y[0], self.z[0]])
        s = np.array([(a[1] - a[0]) if a.size > 1 else 1.0 for a in (self.x, self.y, self.z)])
        return o, s

    @property
    def dims(self) -> tuple:
        return tuple(a for a in ("z", "y", "x") if a not in self.integrate)

    def coords(self) -> dict:
        return {a: (a, getattr(self, a), {"units": "m"}) for a in self.dims}


# ------------------------------------------------------------------------------- snapshots
def validate_snapshot(s: dict) -> dict:
    """Check a snapshot dict against the native contract; return it with arrays as float/int."""
    missing = [k for k in ("position", "velocity", "radius", "mass", "fixed") if k not in s]
    if missing:
        raise ValueError(f"snapshot lacks keys {missing} (contract: {SNAPSHOT_KEYS})")
    out = dict(s)
    pos = np.asarray(s["position"], float).reshape(-1, 3)
    n = pos.shape[0]
    out["position"] = pos
    out["velocity"] = np.asarray(s["velocity"], float).reshape(n, 3)
    out["radius"] = np.asarray(s["radius"], float).reshape(n)
    out["mass"] = np.asarray(s["mass"], float).reshape(n)
    out["fixed"] = np.asarray(s["fixed"], bool).reshape(n)
    out["id"] = np.asarray(s.get("id", np.arange(n)), np.int64).reshape(n)
    mov = ~out["fixed"]
    if not np.all(np.isfinite(pos[mov])) or not np.all(np.isfinite(out["velocity"][mov])):
        raise ValueError("snapshot position/velocity of moving particles must be finite")
    if np.any(out["mass"][mov] <= 0) or np.any(out["radius"] <= 0):
        raise ValueError("snapshot mass (moving particles) and radius must be > 0")
    m = np.asarray(s.get("contact_i", np.zeros(0)), np.int64).size
    out["contact_i"] = np.asarray(s.get("contact_i", np.zeros(0)), np.int64).reshape(m)
    out["contact_j"] = np.asarray(s.get("contact_j", np.zeros(0)), np.int64).reshape(m)
    for k in ("contact_point", "contact_force", "contact_normal"):
        out[k] = np.asarray(s.get(k, np.zeros((m, 3))), float).reshape(m, 3)
    out["gravity"] = np.asarray(s.get("gravity", [0.0, 0.0, -9.81]), float).reshape(3)
    out["time"] = float(np.asarray(s.get("time", 0.0)))
    for k in ("inclination_deg", "fall_height_m", "nozzle_diameter_m"):
        out[k] = float(np.asarray(s.get(k, np.nan)))
    return out


def load_snapshot(path) -> dict:
    """Read a native ``snap_NNNNNN.npz`` snapshot (``dpm.io.read_snapshot``) and validate it."""
    p = Path(path)
    if not p.is_file():
        raise ConfigError(f"snapshot path = {str(path)!r} is not a file")
    return validate_snapshot(read_snapshot(p))


def plate_flow(snap: dict, z_cut: float, *, column_vz: float | None = None) -> dict:
    """The flow on the plate: free particles whose centre is at most ``z_cut`` [m] above the
    base (``box[2, 0]``, else z = 0), with their contacts; the funnel's contents and the
    free-falling column above are left out (fixed particles stay: they enter only through
    their contacts). The rule is :data:`PLATE_FLOW_RULE`.

    column_vz: with a value [m/s] (< 0), free particles moving towards the plate faster than
        that (``v_z < column_vz``) are left out too: the falling column below ``z_cut``, which
        has not yet struck the layer (:data:`COLUMN_RULE`, :func:`column_vz`). The contacts
        between a kept particle and a left-out one are kept as the force the column exerts on
        the layer (keys ``column_point``, ``column_force``: contact point and force on the kept
        particle), which :func:`coarse_grain` turns into the force density ``f_col``.
    """
    check_range("z_cut", z_cut, 0.0, None, lo_open=True, units="m")
    if column_vz is not None:
        check_range("column_vz", column_vz, None, 0.0, hi_open=True, units="m/s")
    box = np.asarray(snap.get("box", np.zeros((3, 2))), float)
    z0 = float(box[2, 0]) if box.shape == (3, 2) else 0.0
    fixed = np.asarray(snap["fixed"], bool)
    keep = fixed | (np.asarray(snap["position"])[:, 2] - z0 <= z_cut)
    if column_vz is not None:
        keep &= fixed | (np.asarray(snap["velocity"])[:, 2] >= column_vz)
    if keep.all() and column_vz is None:
        return snap
    out = dict(snap)
    if column_vz is not None:
        out["column_point"] = np.zeros((0, 3))
        out["column_force"] = np.zeros((0, 3))
    for k in ("id", "position", "velocity", "omega", "radius", "mass", "fixed"):
        if k in out:
            out[k] = np.asarray(out[k])[keep]
    kept_ids = np.asarray(snap["id"])[keep]
    ci = np.asarray(snap.get("contact_i", np.zeros(0, np.int64)))
    cj = np.asarray(snap.get("contact_j", np.zeros(0, np.int64)))
    in_i = np.isin(ci, kept_ids)
    in_j = (cj < 0) | np.isin(cj, kept_ids)
    ok = in_i & in_j
    if column_vz is not None and ci.size:
        # contacts of a kept free particle with a left-out one: the column pushing on the layer
        all_ids = np.asarray(snap["id"])
        free_kept = all_ids[keep & ~fixed]
        free_out = all_ids[~keep & ~fixed]
        ki = np.isin(ci, free_kept) & np.isin(cj, free_out)
        kj = np.isin(cj, free_kept) & np.isin(ci, free_out)
        f = np.asarray(snap["contact_force"], float)
        c = np.asarray(snap["contact_point"], float)
        out["column_point"] = np.concatenate([c[ki], c[kj]]).reshape(-1, 3)
        out["column_force"] = np.concatenate([f[ki], -f[kj]]).reshape(-1, 3)
    for k in ("contact_i", "contact_j", "contact_point", "contact_normal", "contact_force"):
        if k in out:
            out[k] = np.asarray(out[k])[ok]
    return out


def column_vz(fall_height_m: float, inclination_deg: float, g: float = 9.81,
              fraction: float = 0.6) -> float:
    """Threshold normal velocity [m/s] of the falling-column rule (:data:`COLUMN_RULE`):
    ``-fraction * sqrt(2 g H_f) cos(zeta)``, a ``fraction`` of the plate-normal speed a grain
    has after falling H_f [m] along gravity (zeta [deg]). Below z_cut the grains' v_z is
    bimodal: the column falls at 0.78-1.0 of that speed (it has fallen from H_f - z_cut to
    H_f), the layer's grains have lost it in their collisions (a rebound at restitution 0.6
    moves up) and spread about 0 with a tail to about -0.5 of it; 0.6 lies in the gap between
    (docs/budget.md)."""
    check_range("fall_height_m", fall_height_m, 0.0, None, lo_open=True, units="m")
    check_range("inclination_deg", inclination_deg, 0.0, 90.0, hi_open=True, units="deg")
    check_range("fraction", fraction, 0.0, 1.0, lo_open=True, hi_open=True)
    return -fraction * math.sqrt(2.0 * g * fall_height_m) * math.cos(math.radians(inclination_deg))


COLUMN_RULE = ("falling column left out: free particles below z_cut with plate-normal velocity "
               "v_z < -{fraction:g} sqrt(2 g H_f) cos(zeta) (still falling at more than "
               "{fraction:g} of the jet's normal impact speed); their contacts with the layer "
               "kept as f_col")
"""The falling-column rule's text, to be formatted with the ``fraction`` of
:func:`column_vz`."""


PLATE_FLOW_RULE = ("free particles with centre at most z_cut above the base (z_cut = "
                   "z_cut_per_d particle diameters); the funnel's contents and the free-falling "
                   "column above are left out; fixed particles enter only through contacts")


def snapshot_from_mercury(data: dict, fstat: dict | None = None, *, particle_density: float,
                          gravity, fixed=None, inclination_deg: float = float("nan"),
                          fall_height_m: float = float("nan"),
                          nozzle_diameter_m: float = float("nan")) -> dict:
    """Native snapshot dict from one MercuryDPM ``.data`` time step (and its ``.fstat`` step).

    data: dict with keys time, box, position (N,3), velocity (N,3), radius (N,), as returned by
        ``dpm.io.read_data``; fstat: dict with keys i, j, point, fn, ft, normal, tangential as
        returned by ``dpm.io.read_fstat`` (j < 0 for walls), or None.
    particle_density: material density [kg/m^3], > 0 (``.data`` has no masses).
    gravity: (3,) [m/s^2], plate frame.
    fixed: (N,) bool; default: particles whose velocity and angular velocity are exactly zero
        (MercuryDPM writes fixed particles so; a moving particle at exactly rest is improbable).

    ``.fstat`` lists each particle pair once per particle; the rows are de-duplicated in
    :func:`contact_terms`. Each row's force ``fn n + ft t`` is oriented as the force on i by
    checking n against the branch vector (r_i - r_j, or r_i - c for a wall).
    """
    if not (particle_density > 0):
        raise ValueError(f"particle_density = {particle_density!r} must be > 0 kg/m^3")
    pos = np.asarray(data["position"], float).reshape(-1, 3)
    n = pos.shape[0]
    vel = np.asarray(data["velocity"], float).reshape(n, 3)
    rad = np.asarray(data["radius"], float).reshape(n)
    om = np.asarray(data.get("omega", np.zeros((n, 3))), float).reshape(n, 3)
    if fixed is None:
        fixed = np.all(vel == 0.0, axis=1) & np.all(om == 0.0, axis=1)
    snap = {"time": float(data["time"]),
            "box": np.asarray(data.get("box", np.zeros((3, 2))), float),
            "id": np.arange(n), "position": pos, "velocity": vel, "omega": om, "radius": rad,
            "mass": particle_density * 4.0 / 3.0 * math.pi * rad ** 3,
            "fixed": np.asarray(fixed, bool), "gravity": np.asarray(gravity, float),
            "inclination_deg": inclination_deg, "fall_height_m": fall_height_m,
            "nozzle_diameter_m": nozzle_diameter_m}
    if fstat is not None and len(np.atleast_1d(fstat["i"])):
        i = np.asarray(fstat["i"], np.int64)
        j = np.asarray(fstat["j"], np.int64)
        c = np.asarray(fstat["point"], float).reshape(-1, 3)
        nrm = np.asarray(fstat["normal"], float).reshape(-1, 3)
        tan = np.asarray(fstat["tangential"], float).reshape(-1, 3)
        f = (np.asarray(fstat["fn"], float)[:, None] * nrm
             + np.asarray(fstat["ft"], float)[:, None] * tan)
        other = np.where(j[:, None] >= 0, pos[np.clip(j, 0, n - 1)], c)
        branch = pos[i] - other
        flip = np.einsum("ij,ij->i", nrm, branch) < 0
        f[flip] *= -1.0
        nrm[flip] *= -1.0
        snap.update(contact_i=i, contact_j=j, contact_point=c, contact_normal=nrm,
                    contact_force=f)
    return validate_snapshot(snap)


def _min_image(dx, box_len):
    """Minimum-image difference vectors: components on axes with ``box_len > 0`` wrapped into
    [-L/2, L/2] (periodic), the others unchanged. dx (M, 3) [m], box_len (3,) [m]."""
    L = np.asarray(box_len, float)
    per = L > 0
    if not per.any():
        return dx
    out = np.array(dx, float, copy=True)
    out[:, per] -= L[per] * np.round(out[:, per] / L[per])
    return out


def contact_terms(snap: dict, box_len=None):
    """Segments and values for the contact stress and the interaction force density.

    box_len: (3,) periodic lengths [m] (0 for an open axis) or None: a contact's branch vector
    is taken by minimum image, so a pair across a periodic seam is the short segment from the
    moving particle towards its partner's nearest image (the far end may lie outside the box).

    Returns ``(a, b, fb, c, f)``: segment ends a, b (M', 3), ``fb`` (M', 9) the tensor
    ``-f (x) branch`` (row-major alpha, beta), and boundary contact points c (B, 3) with their
    forces f (B, 3) for (2.159). A contact listed twice (a pair in either order, as MercuryDPM's
    .fstat does, or a moving-fixed contact from both sides) is counted once; contacts with a
    fixed particle as i are turned around so the moving particle is i.
    """
    s = snap
    m = s["contact_i"].size
    if m == 0:
        z3 = np.zeros((0, 3))
        return z3, z3, np.zeros((0, 9)), z3, z3
    ids = s["id"]
    order = np.argsort(ids)
    sid = ids[order]

    def index(q):
        k = np.searchsorted(sid, q)
        k = np.clip(k, 0, sid.size - 1)
        ok = sid[k] == q
        return order[k], ok

    ci, cj = s["contact_i"], s["contact_j"]
    F = s["contact_force"].copy()
    cp = s["contact_point"]
    ii, ok_i = index(ci)
    wall = cj < 0
    jj, ok_j = index(np.where(wall, 0, cj))
    ok_j |= wall
    if not np.all(ok_i & ok_j):
        bad = int(np.count_nonzero(~(ok_i & ok_j)))
        raise ValueError(f"snapshot has {bad} contacts naming ids absent from snapshot['id']")
    fixed = s["fixed"]
    fi = fixed[ii]
    fj = np.where(wall, True, fixed[jj])
    pair = ~fi & ~fj
    # boundary contacts: moving particle first
    bnd_a = ~fi & fj
    bnd_b = fi & ~fj & ~wall
    pos = s["position"]
    # pairs: canonical (lo, hi) id order, then drop duplicates
    pi, pj, pf = ii[pair], jj[pair], F[pair]
    swap = ids[pi] > ids[pj]
    pi2 = np.where(swap, pj, pi)
    pj2 = np.where(swap, pi, pj)
    pf[swap] *= -1.0
    key = np.stack([ids[pi2], ids[pj2]], axis=1)
    _, first = np.unique(key, axis=0, return_index=True)
    pi2, pj2, pf = pi2[first], pj2[first], pf[first]
    a_pair = pos[pi2]
    b_pair = pos[pj2]
    if box_len is not None:
        b_pair = a_pair - _min_image(a_pair - b_pair, box_len)
    fb_pair = -np.einsum("ma,mb->mab", pf, a_pair - b_pair).reshape(-1, 9)
    bi = np.concatenate([ii[bnd_a], jj[bnd_b]])
    bf = np.concatenate([F[bnd_a], -F[bnd_b]])
    bc = np.concatenate([cp[bnd_a], cp[bnd_b]])
    # the boundary partner: a fixed particle's id, or the wall code j < 0
    other = np.concatenate([np.where(wall[bnd_a], cj[bnd_a], ids[jj[bnd_a]]), ids[ii[bnd_b]]])
    _, first = np.unique(np.stack([ids[bi], other], axis=1), axis=0, return_index=True)
    bi, bf, bc = bi[first], bf[first], bc[first]
    a_b = pos[bi]
    if box_len is not None:
        bc = a_b - _min_image(a_b - bc, box_len)
    fb_b = -np.einsum("ma,mb->mab", bf, a_b - bc).reshape(-1, 9)
    return (np.concatenate([a_pair, a_b]), np.concatenate([b_pair, bc]),
            np.concatenate([fb_pair, fb_b]), bc, bf)


# --------------------------------------------------------------------------- coarse-graining
def _nchunks(grid: CGGrid, nk: int, n_items: int) -> int:
    per = int(np.prod(grid.shape)) * nk * 8
    nt = max(1, get_num_threads())
    return int(max(1, min(nt, _BUFFER_BYTES // max(per, 1), max(1, n_items // 256))))


def _scatter_points(pos, vals, grid: CGGrid, p: CGParams):
    o, s = grid._origin_spacing()
    vals = np.ascontiguousarray(vals, float)
    out = K.scatter_points(np.ascontiguousarray(pos, float), vals, o, s, grid.shape, grid.active,
                           p.kind, p.width, p.cutoff, p.norm(grid.dim),
                           _nchunks(grid, vals.shape[1], pos.shape[0]))
    return out


def _scatter_lines(a, b, vals, grid: CGGrid, p: CGParams):
    o, s = grid._origin_spacing()
    vals = np.ascontiguousarray(vals, float)
    return K.scatter_lines(np.ascontiguousarray(a, float), np.ascontiguousarray(b, float), vals,
                           o, s, grid.shape, grid.active, p.kind, p.width, p.cutoff,
                           p.norm(grid.dim), _nchunks(grid, vals.shape[1], a.shape[0]))


def _squeeze(out, grid: CGGrid):
    """(nz, ny, nx, K) -> grid.dims + (K,)"""
    keep = [i for i, a in enumerate(("z", "y", "x")) if a not in grid.integrate]
    drop = tuple(i for i in range(3) if i not in keep)
    return out.squeeze(axis=drop) if drop else out


def _periodic_axes(periodic, grid: CGGrid):
    """(lo (3,), box_len (3,)) from ``periodic`` = {axis: (lo, hi)}; box_len 0 for open axes.
    Nodes on a periodic axis the kernel acts on must lie in [lo, hi]."""
    lo = np.zeros(3)
    length = np.zeros(3)
    if not periodic:
        return lo, length
    for name, rng in dict(periodic).items():
        if name not in COMP:
            raise ConfigError(f"periodic axis = {name!r} is not allowed: must be one of {COMP}")
        a, b = (float(v) for v in rng)
        if not (math.isfinite(a) and math.isfinite(b) and b > a):
            raise ConfigError(f"periodic[{name!r}] = {rng!r} is not allowed: must be (lo, hi) "
                              "finite with lo < hi [m]")
        ax = COMP.index(name)
        lo[ax], length[ax] = a, b - a
        nodes = getattr(grid, name)
        if name not in grid.integrate and (nodes.min() < a or nodes.max() > b):
            raise ConfigError(f"CGGrid.{name} spans [{nodes.min():.6g}, {nodes.max():.6g}] m: "
                              f"on the periodic axis it must lie in [{a:.6g}, {b:.6g}] m")
    return lo, length


def _images(a, b, vals, lo, length, active, reach):
    """Periodic images of points (b None) or segments a -> b: along each periodic axis the
    kernel acts on, every copy shifted by a multiple of the box length whose extent comes
    within ``reach`` (the kernel's cutoff) of the box [lo, lo + L]. Returns (a, b, vals)."""
    for ax in range(3):
        L = length[ax]
        if L <= 0 or not active[ax] or a.shape[0] == 0:
            continue
        e0 = a[:, ax] if b is None else np.minimum(a[:, ax], b[:, ax])
        e1 = a[:, ax] if b is None else np.maximum(a[:, ax], b[:, ax])
        kmax = int(math.ceil((reach + np.max(e1 - e0) + np.max(np.abs(a[:, ax] - lo[ax])))
                             / L)) + 1
        pa, pb, pv = [], [], []
        for k in range(-kmax, kmax + 1):
            sh = k * L
            keep = (e0 + sh <= lo[ax] + L + reach) & (e1 + sh >= lo[ax] - reach)
            if not keep.any():
                continue
            da = a[keep].copy()
            da[:, ax] += sh
            pa.append(da)
            pv.append(vals[keep])
            if b is not None:
                db = b[keep].copy()
                db[:, ax] += sh
                pb.append(db)
        a = np.concatenate(pa) if pa else a[:0]
        vals = np.concatenate(pv) if pv else vals[:0]
        if b is not None:
            b = np.concatenate(pb) if pb else b[:0]
    return a, b, vals


def coarse_grain(snap: dict, grid: CGGrid, params: CGParams = CGParams(), *,
                 stress: bool = True, periodic=None, base_layer: float | None = None
                 ) -> xr.Dataset:
    """Coarse-grain one snapshot on ``grid``: a raw CG Dataset of linear kernel sums.

    periodic: None (open box) or {axis: (lo, hi)} [m] for the periodic axes of the
    simulation box (e.g. ``{"x": (0, Lx), "y": (0, Ly)}``): particle centres are wrapped into
    the box, contact branch vectors are taken by minimum image, and on an axis the kernel acts
    on, the kernel is wrapped (every particle and contact segment contributes through its
    periodic images). On an integrated axis nothing needs wrapping: the sums are integrals
    over the whole periodic length.

    Variables (D = grid.dim; units gain a length per integrated axis):
    ``count`` number density [m^-D]; ``density`` rho (2.140) [kg m^-D]; ``volume`` volume
    fraction nu (2.182; solid depth [m] when z is integrated); ``momentum`` P (2.141);
    ``mvv`` ``sum m u_a u_b W``; and with ``stress``: ``contact_stress`` (pair and boundary
    terms of 2.168, tension positive) and ``ifd`` t (2.159). Derived fields: :func:`derive`.

    base_layer: with a value [m] (> 0), also ``base_density`` and ``base_momentum``: the same
    sums over the free particles whose centre is at most ``base_layer`` above the base
    (``box[2, 0]``, else z = 0), the grains touching the plate, whose velocity is the flow's
    basal (slip) velocity. A snapshot from :func:`plate_flow` with ``column_vz`` adds ``f_col``,
    the force density of the falling column's contacts on the layer [N m^-D].
    """
    if not isinstance(grid, CGGrid):
        raise ValueError(f"grid must be a CGGrid, got {type(grid).__name__}")
    s = validate_snapshot(snap)
    plo, plen = _periodic_axes(periodic, grid)
    if plen.any():
        s = dict(s)
        pos_all = s["position"].copy()
        per = plen > 0
        pos_all[:, per] = plo[per] + np.mod(pos_all[:, per] - plo[per], plen[per])
        s["position"] = pos_all
    mov = ~s["fixed"]
    pos = s["position"][mov]
    vel = s["velocity"][mov]
    m = s["mass"][mov]
    vol = 4.0 / 3.0 * math.pi * s["radius"][mov] ** 3
    iu = np.triu_indices(3)  # xx xy xz yy yz zz
    mvv = m[:, None] * (vel[:, :, None] * vel[:, None, :])[:, iu[0], iu[1]]
    vals = np.column_stack([np.ones_like(m), m, vol, m[:, None] * vel, mvv])
    if base_layer is not None:
        check_range("base_layer", base_layer, 0.0, None, lo_open=True, units="m")
        box = np.asarray(s.get("box", np.zeros((3, 2))), float)
        z0 = float(box[2, 0]) if box.shape == (3, 2) else 0.0
        mb = np.where(pos[:, 2] - z0 <= base_layer, m, 0.0)
        vals = np.column_stack([vals, mb, mb[:, None] * vel])
    reach = params.cutoff
    pos, _, vals = _images(pos, None, vals, plo, plen, grid.active, reach)
    out = _squeeze(_scatter_points(pos, vals, grid, params), grid)
    D = grid.dim
    dims = grid.dims
    sym = np.zeros((3, 3), np.int64)
    sym[iu] = np.arange(6)
    sym[(iu[1], iu[0])] = np.arange(6)
    data = {
        "count": (dims, out[..., 0], {"units": f"m^-{D}", "long_name": "number density"}),
        "density": (dims, out[..., 1],
                    {"units": f"kg m^-{D}", "long_name": "mass density (2.140)"}),
        "volume": (dims, out[..., 2], {"units": "1" if D == 3 else f"m^{3 - D}",
                                       "long_name": "volume fraction (2.182)"}),
        "momentum": (dims + ("i",), out[..., 3:6],
                     {"units": f"kg m^{1 - D} s^-1", "long_name": "momentum density (2.141)"}),
        "mvv": (dims + ("i", "j"), out[..., 6:12][..., sym],
                {"units": f"kg m^{2 - D} s^-2", "long_name": "sum m u_a u_b W"}),
    }
    if base_layer is not None:
        data["base_density"] = (dims, out[..., 12], {"units": f"kg m^-{D}",
                                                     "long_name": "density of the basal grains"})
        data["base_momentum"] = (dims + ("i",), out[..., 13:16],
                                 {"units": f"kg m^{1 - D} s^-1",
                                  "long_name": "momentum density of the basal grains"})
    if stress:
        a, b, fb, cpt, cf = contact_terms(s, plen if plen.any() else None)
        if plen.any():
            a, b, fb = _images(a, b, fb, plo, plen, grid.active, reach)
            cpt, _, cf = _images(cpt, None, cf, plo, plen, grid.active, reach)
        if a.shape[0]:
            cs = _squeeze(_scatter_lines(a, b, fb, grid, params), grid)
            ifd = _squeeze(_scatter_points(cpt, cf, grid, params), grid) if cpt.shape[0] else None
        else:
            cs = None
            ifd = None
        shp = tuple(getattr(grid, d).size for d in dims)
        cs = np.zeros(shp + (9,)) if cs is None else cs
        ifd = np.zeros(shp + (3,)) if ifd is None else ifd
        data["contact_stress"] = (dims + ("i", "j"), cs.reshape(shp + (3, 3)),
                                  {"units": f"N m^{1 - D}",
                                   "long_name": "contact stress (2.168, pair + boundary)"})
        data["ifd"] = (dims + ("i",), ifd, {"units": f"N m^-{D}",
                                             "long_name": "interaction force density (2.159)"})
        if "column_point" in s:
            cp = np.asarray(s["column_point"], float).reshape(-1, 3)
            cf = np.asarray(s["column_force"], float).reshape(-1, 3)
            if plen.any():
                cp, _, cf = _images(cp, None, cf, plo, plen, grid.active, reach)
            fcol = (_squeeze(_scatter_points(cp, cf, grid, params), grid) if cp.shape[0]
                    else np.zeros(shp + (3,)))
            data["f_col"] = (dims + ("i",), fcol,
                             {"units": f"N m^-{D}",
                              "long_name": "force density of the falling column on the layer"})
    coords = grid.coords()
    coords["i"] = ("i", list(COMP))
    coords["j"] = ("j", list(COMP))
    attrs = {"time": s["time"], "kernel": params.kernel, "width_m": params.width,
             "cutoff_m": params.cutoff, "integrated_axes": ",".join(grid.integrate),
             "n_moving": int(mov.sum()), "particle_mass_kg": float(m.mean()) if m.size else np.nan,
             "particle_diameter_m": float(2 * s["radius"][mov].mean()) if m.size else np.nan,
             "particle_density_kg_m3": float(m.sum() / vol.sum()) if m.size else np.nan,
             "gravity": s["gravity"].tolist(), "inclination_deg": s["inclination_deg"],
             "fall_height_m": s["fall_height_m"], "nozzle_diameter_m": s["nozzle_diameter_m"]}
    if plen.any():
        attrs["periodic"] = ",".join(f"{COMP[a]}:{plo[a]:.9g}:{plo[a] + plen[a]:.9g}"
                                     for a in range(3) if plen[a] > 0)
    return xr.Dataset(data, coords=coords, attrs=attrs)


def kernel_params(fields: xr.Dataset) -> CGParams:
    """The in-plane kernel a DPM Fields Dataset was coarse-grained with (its attrs ``kernel``,
    ``width_m``, ``cutoff_m``, as :func:`depth_fields` writes them)."""
    missing = [k for k in ("kernel", "width_m") if k not in fields.attrs]
    if missing:
        raise ConfigError(f"fields lack the coarse-graining attrs {missing}: not a DPM "
                          "reduction of compare.coarse_grain")
    w = float(fields.attrs["width_m"])
    kind = str(fields.attrs["kernel"])
    if kind == "gaussian":
        return CGParams(width=w, kernel=kind,
                        cutoff_factor=float(fields.attrs.get("cutoff_m", 3.0 * w)) / w)
    return CGParams(width=w, kernel=kind)


def through_kernel(fields: xr.Dataset, params: CGParams) -> xr.Dataset:
    """A depth field seen as the particles' coarse-graining sees it: the areal quantities
    h, h u, h v of ``fields`` (a shallow flow's, on any uniform grid) convolved in the plane
    with the kernel of ``params`` (its 2-D weight sampled on the grid's cells within the
    cutoff and normalised to a unit sum, so the plate's h and hu are conserved but for what
    the kernel carries off its edges), then u = (hu)~ / h~, as :func:`depth_fields` derives the
    particles' u from their smoothed momentum and mass, and Fr from those. Cells with no
    depth within the kernel stay dry (h = 0, u NaN). The other variables are dropped."""
    from scipy import ndimage

    if "time" in fields["h"].dims:
        raise ConfigError("through_kernel needs a Fields Dataset of one time (dims (y, x))")
    x, y = fields["x"].values, fields["y"].values
    dx, dy = float(x[1] - x[0]), float(y[1] - y[0])
    c = params.cutoff
    kx = np.arange(-int(c // dx), int(c // dx) + 1) * dx
    ky = np.arange(-int(c // dy), int(c // dy) + 1) * dy
    r = np.hypot(*np.meshgrid(kx, ky))
    ker = np.where(r <= c, params.weight(r, 2), 0.0)
    ker /= ker.sum()
    h = np.nan_to_num(np.asarray(fields["h"].values, float))
    u = np.nan_to_num(np.asarray(fields["u"].values, float))
    v = np.nan_to_num(np.asarray(fields["v"].values, float))

    def smooth(a):
        return ndimage.convolve(a, ker, mode="constant", cval=0.0)

    hs, qx, qy = smooth(h), smooth(h * u), smooth(h * v)
    wet = hs > 0
    with np.errstate(invalid="ignore", divide="ignore"):
        us = np.where(wet, qx / hs, np.nan)
        vs = np.where(wet, qy / hs, np.nan)
    a = fields.attrs
    attrs = {k: a[k] for k in a if k not in ("model", "inclination_deg", "g", "fall_height_m",
                                             "nozzle_diameter_m")}
    attrs.update(kernel=params.kernel, width_m=params.width, cutoff_m=params.cutoff,
                 through_kernel="h, hu, hv convolved with the particles' in-plane kernel")
    return make_fields(x, y, np.where(wet, hs, 0.0), us, vs, model=str(a["model"]),
                       inclination_deg=float(a["inclination_deg"]),
                       fall_height_m=float(a.get("fall_height_m", np.nan)),
                       nozzle_diameter_m=float(a.get("nozzle_diameter_m", np.nan)),
                       g=float(a.get("g", 9.81)), attrs=attrs)


def time_average(raws: list) -> xr.Dataset:
    """Mean of raw CG Datasets over snapshots (linear sums, so derived fields stay consistent)."""
    if not raws:
        raise ValueError("time_average needs at least one raw CG Dataset")
    avg = xr.concat(raws, dim="time").mean("time")
    avg.attrs = dict(raws[-1].attrs)
    avg.attrs["time"] = float(np.mean([r.attrs["time"] for r in raws]))
    avg.attrs["time_window_s"] = [float(raws[0].attrs["time"]), float(raws[-1].attrs["time"])]
    avg.attrs["n_snapshots"] = len(raws)
    return avg


def derive(raw: xr.Dataset) -> xr.Dataset:
    """Add velocity U = P / rho (2.142), kinetic and total stress (2.168) to a raw Dataset."""
    ds = raw.copy()
    rho = raw["density"]
    with np.errstate(invalid="ignore", divide="ignore"):
        U = (raw["momentum"] / rho.where(rho > 0))
    ds["velocity"] = U.assign_attrs(units="m/s", long_name="velocity P/rho (2.142)")
    UU = U * U.rename(i="j")
    kin = -(raw["mvv"] - rho * UU).fillna(0.0)
    unit = raw["contact_stress"].attrs["units"] if "contact_stress" in raw else "Pa"
    ds["kinetic_stress"] = kin.assign_attrs(units=unit, long_name="kinetic stress -sum m u'u' W")
    if "contact_stress" in raw:
        ds["stress"] = (kin + raw["contact_stress"]).assign_attrs(
            units=unit, long_name="total stress (2.168), tension positive")
    return ds


# ------------------------------------------------------------------ depth-averaged quantities
def knudsen(nu, h, d: float):
    """Knudsen number ``lambda / h`` with ``lambda = sqrt(pi) d / (2^3 3 nu g3(nu))`` (2.179-2.183).

    nu: volume fraction [1] in (0, 1); h: length scale [m]; d: particle diameter [m].
    ``g3 = (1 - nu/2) / (1 - nu)^3`` (2.181). NaN where nu or h is not positive.
    """
    nu = np.asarray(nu, float)
    h = np.asarray(h, float)
    ok = (nu > 0) & (nu < 1) & (h > 0)
    nus = np.where(ok, nu, 0.5)
    g3 = (1 - nus / 2) / (1 - nus) ** 3
    lam = math.sqrt(math.pi) * d / (2 ** 3 * 3 * nus * g3)
    return np.where(ok, lam / np.where(ok, h, 1.0), np.nan)


def h_quantile(snap: dict, grid: CGGrid, params: CGParams = CGParams(),
               q: tuple = (0.1, 0.9)) -> np.ndarray:
    """Alternative flow depth from mass quantiles of particle heights [m], shape (ny, nx).

    With particle centres spread uniformly over [b + d/2, s - d/2] (a dense layer of depth
    h = s - b), the mass quantile is ``z_q = b + d/2 + q (h - d)``, so
    ``h = (z_q2 - z_q1) / (q2 - q1) + d``; quantiles q1 = 0.1 and q2 = 0.9 ignore the sparse
    saltating tails. Weights are ``m W2(x - x_i, y - y_i)`` (2-D kernel). NaN where empty.
    """
    if grid.integrate != ("z",):
        raise ValueError(f"h_quantile needs a depth grid (integrate=('z',)), got {grid.integrate}")
    q1, q2 = q
    if not (0.0 <= q1 < q2 <= 1.0):
        raise ValueError(f"q = {q!r} must satisfy 0 <= q1 < q2 <= 1")
    s = validate_snapshot(snap)
    mov = ~s["fixed"]
    pos = np.ascontiguousarray(s["position"][mov])
    m = s["mass"][mov]
    d = 2 * s["radius"][mov].mean() if m.size else 0.0
    o, sp = grid._origin_spacing()
    order = np.argsort(pos[:, 2], kind="stable")
    tot, zq = K.z_quantiles(pos, m, order, o, sp, grid.shape, params.kind, params.width,
                            params.cutoff, params.norm(2), np.array([q1, q2]))
    h = (zq[1] - zq[0]) / (q2 - q1) + d
    return np.where(tot > 0, h, np.nan)


def _gravity(raw):
    g = np.asarray(raw.attrs.get("gravity", [0, 0, -9.81]), float)
    gmag = float(np.linalg.norm(g))
    inc = raw.attrs.get("inclination_deg", np.nan)
    if not np.isfinite(inc):
        # plate frame gravity (g sin zeta, 0, -g cos zeta) (2.67)
        inc = math.degrees(math.atan2(g[0], -g[2])) if gmag > 0 else 0.0
    return gmag, float(inc)


def _phi_auto(phi_local, x, y, phi_box) -> float:
    """Mean of the local typical volume fraction (5.5) over the cells of ``phi_box``."""
    if phi_local is None:
        raise PhiEstimationError("phi='auto' needs contact stresses (coarse_grain(stress=True))")
    x0, x1, y0, y1 = phi_box
    box = (x[None, :] >= x0) & (x[None, :] <= x1) & (y[:, None] >= y0) & (y[:, None] <= y1)
    sel = phi_local[box & np.isfinite(phi_local)]
    if sel.size == 0:
        raise PhiEstimationError(f"phi='auto': no cell with particles and compressive stress in "
                                 f"phi_box = {tuple(phi_box)!r} m")
    return float(np.mean(sel))


def _phi_local(raw, flow, solid, gc, rho_p):
    """Local typical volume fraction (5.5) and the depth-integrated sigma_zz, where known."""
    if "contact_stress" not in raw:
        return None, None
    szz = derive(raw)["stress"].sel(i="z", j="z").values
    with np.errstate(invalid="ignore", divide="ignore"):
        return szz, np.where(flow & (szz < 0), -rho_p * gc * solid ** 2 / (2 * szz), np.nan)


BUDGET_FIELDS = {
    "M_xx": "kg s^-2", "M_xy": "kg s^-2", "M_yy": "kg s^-2",
    "S_xx": "N m^-1", "S_xy": "N m^-1", "S_yy": "N m^-1", "S_zz": "N m^-1",
    "tau_bx": "N m^-2", "tau_by": "N m^-2", "tau_bz": "N m^-2",
    "f_col_x": "N m^-2", "f_col_y": "N m^-2", "f_col_z": "N m^-2",
    "u_base": "m/s", "v_base": "m/s"}
"""The depth-integrated momentum-budget fields :func:`depth_fields` adds where the raw sums
have them (compare.budget): ``M_ab = int sum m v_a v_b W dz`` (momentum flux, shape factor and
velocity fluctuations included), ``S_ab = int sigma^c_ab dz`` (contact stress, tension
positive), ``tau_b`` the force density of the base (fixed particles and walls) on the flow
(2.159), ``f_col`` that of the falling column (plate_flow's ``column_vz``), and the basal
grains' velocity ``u_base``, ``v_base`` (coarse_grain's ``base_layer``)."""


def _budget_fields(raw: xr.Dataset, flow) -> dict:
    out = {}
    if "mvv" in raw:
        for ab in ("xx", "xy", "yy"):
            out[f"M_{ab}"] = (raw["mvv"].sel(i=ab[0], j=ab[1]).values, BUDGET_FIELDS[f"M_{ab}"])
    if "contact_stress" in raw:
        for ab in ("xx", "xy", "yy", "zz"):
            out[f"S_{ab}"] = (raw["contact_stress"].sel(i=ab[0], j=ab[1]).values,
                              BUDGET_FIELDS[f"S_{ab}"])
        for c in COMP:
            out[f"tau_b{c}"] = (raw["ifd"].sel(i=c).values, BUDGET_FIELDS[f"tau_b{c}"])
    if "f_col" in raw:
        for c in COMP:
            out[f"f_col_{c}"] = (raw["f_col"].sel(i=c).values, BUDGET_FIELDS[f"f_col_{c}"])
    if "base_density" in raw:
        mb = raw["base_density"].values
        ok = flow & (mb > 0)
        with np.errstate(invalid="ignore", divide="ignore"):
            for c, name in (("x", "u_base"), ("y", "v_base")):
                out[name] = (np.where(ok, raw["base_momentum"].sel(i=c).values / mb, np.nan),
                             "m/s")
    return out


def depth_fields(raw: xr.Dataset, *, z_extent: float, phi="auto",
                 phi_box: tuple = (0.10, 0.15, 0.05, 0.10), h_alt=None,
                 attrs: dict | None = None) -> xr.Dataset:
    """Fields Dataset (``model="dpm"``) from a z-integrated raw CG Dataset (one or averaged).

    z_extent: Z, the z-length of the domain [m] > 0, for the depth-averaged volume fraction
        ``nu = solid depth / Z`` of (5.1).
    phi: typical volume fraction in (0, 1), or ``"auto"``: mean of the local estimate (5.5)
        ``phi = -rho_p g cos(zeta) (Z nu)^2 / (2 int sigma_zz dz)`` (p = 0, full stress) over
        the cells of ``phi_box`` = (x0, x1, y0, y1) [m] (thesis: 0.10-0.15 x 0.05-0.10 m);
        :class:`granjet.errors.PhiEstimationError` when no cell there qualifies.
    h_alt: optional alternative depth [m] (e.g. :func:`h_quantile`), stored as ``h_quantile``
        and used for the volume fraction inside the flow in the Knudsen number.

    Only cells with no flow (no particle mass within the kernel) are masked (h, u, v, Fr NaN);
    the cell count (5.13) is kept as ``cell_count`` for the steady-state error maps (5.12),
    and thin, sparse cells are told apart by compare.metrics' wetness rule. Depth
    h = Z nu / phi (5.1). Velocity: mass-weighted depth average (P integrated / rho
    integrated), as the shallow-flow hu. Fr from (2.178). Knudsen number (2.183) with the
    flow's volume fraction solid_depth / h_alt (phi without h_alt) and length scale h.
    """
    if raw.attrs.get("integrated_axes") != "z":
        raise ConfigError("depth_fields needs a raw CG Dataset integrated over z")
    check_range("z_extent", z_extent, 0.0, None, lo_open=True, units="m")
    x, y = raw["x"].values, raw["y"].values
    g, inc = _gravity(raw)
    gc = g * math.cos(math.radians(inc))
    mass = raw["density"].values
    qx = raw["momentum"].sel(i="x").values
    qy = raw["momentum"].sel(i="y").values
    solid = raw["volume"].values
    count = raw["count"].values * float(x[1] - x[0]) * float(y[1] - y[0])  # (5.13)
    flow = mass > 0
    with np.errstate(invalid="ignore", divide="ignore"):
        u = np.where(flow, qx / mass, np.nan)
        v = np.where(flow, qy / mass, np.nan)
    rho_p = float(raw.attrs["particle_density_kg_m3"])
    szz, phi_local = _phi_local(raw, flow, solid, gc, rho_p)
    if isinstance(phi, str):
        if phi != "auto":
            raise ConfigError(f"phi = {phi!r} is not allowed: must be a number in (0, 1) or "
                              "'auto'")
        if "contact_stress" in raw and flow.any() and not np.any(raw["contact_stress"].values):
            # (5.5) rests on the contact stress: from the kinetic part alone it is meaningless
            raise PhiEstimationError("phi='auto' needs the contact forces, and these snapshots "
                                     "have none (e.g. LAMMPS dumps without contacts): give "
                                     "phi a value")
        phi_val = _phi_auto(phi_local, x, y, phi_box)
    else:
        phi_val = float(phi)
    if not (0.0 < phi_val < 1.0):
        raise PhiEstimationError(f"phi = {phi_val!r} is outside the allowed range (0, 1)")
    h = np.where(flow, solid / phi_val, np.nan)
    d = float(raw.attrs["particle_diameter_m"])
    extra = {"solid_depth": (solid, "m"), "mass_areal": (mass, "kg m^-2"),
             "qx": (qx, "kg m^-1 s^-1"), "qy": (qy, "kg m^-1 s^-1"),
             "cell_count": (count, "1"), "speed": (np.hypot(u, v), "m/s")}
    if szz is not None:
        extra["sigma_zz_int"] = (szz, "N m^-1")
        extra["phi_local"] = (phi_local, "1")
    nu_flow = np.full_like(h, phi_val)
    if h_alt is not None:
        h_alt = np.where(flow, np.asarray(h_alt, float), np.nan)
        extra["h_quantile"] = (h_alt, "m")
        with np.errstate(invalid="ignore", divide="ignore"):
            nu_flow = np.clip(solid / h_alt, 0.0, 0.74)
    extra["Kn"] = (knudsen(nu_flow, h, d), "1")
    extra.update(_budget_fields(raw, flow))
    a = {"phi": phi_val, "z_extent_m": float(z_extent), "mask_rule": "no particle mass",
         "kernel": raw.attrs["kernel"], "width_m": raw.attrs["width_m"],
         "cutoff_m": raw.attrs["cutoff_m"], "particle_diameter_m": d,
         "particle_mass_kg": raw.attrs["particle_mass_kg"],
         "particle_density_kg_m3": rho_p, "time_s": raw.attrs["time"],
         "n_snapshots": raw.attrs.get("n_snapshots", 1), "source": "compare.coarse_grain"}
    a.update(attrs or {})
    return make_fields(x, y, h, u, v, model="dpm", inclination_deg=inc,
                       fall_height_m=raw.attrs.get("fall_height_m", np.nan),
                       nozzle_diameter_m=raw.attrs.get("nozzle_diameter_m", np.nan), g=g,
                       nu=solid / z_extent, extra=extra, attrs=a)


def steady_state_error(fields_t: xr.Dataset, fields_avg: xr.Dataset,
                       min_count: float = 10.0) -> xr.Dataset:
    """Steady-state error maps (5.12) [%]: ``|h_t - h_avg| / h_avg`` and the same for speed.

    Cells where either Dataset has fewer than ``min_count`` particles (``cell_count``) are NaN.
    """
    ok = np.ones(fields_t["h"].shape, bool)
    for f in (fields_t, fields_avg):
        if "cell_count" in f:
            ok &= f["cell_count"].values >= min_count
    sp_t = np.hypot(fields_t["u"].values, fields_t["v"].values)
    sp_a = np.hypot(fields_avg["u"].values, fields_avg["v"].values)
    ha = fields_avg["h"].values
    with np.errstate(invalid="ignore", divide="ignore"):
        he = np.abs(fields_t["h"].values - ha) / ha * 100.0
        se = np.abs(sp_t - sp_a) / sp_a * 100.0
    dims = fields_avg["h"].dims
    return xr.Dataset({"h_err": (dims, np.where(ok, he, np.nan), {"units": "%"}),
                       "speed_err": (dims, np.where(ok, se, np.nan), {"units": "%"})},
                      coords={"x": fields_avg["x"], "y": fields_avg["y"]})


def section_flux(fields: xr.Dataset, normal: str = "x", *, particle_mass: float | None = None,
                 bulk_density: float | None = None) -> xr.DataArray:
    """Flux through sections normal to ``normal`` (5.10-5.11), one value per section.

    ``normal="x"``: ``N_x(x) = int int P_x / m_p dy dz`` (5.10); ``"y"``: (5.11). Uses the
    depth-integrated momentum ``qx``/``qy`` when the Fields have it (DPM); otherwise
    ``bulk_density * h * u`` (shallow flow; bulk_density [kg/m^3] required). With
    ``particle_mass`` [kg] the result is particles per second, otherwise kg/s.
    """
    if normal not in ("x", "y"):
        raise ValueError(f"normal = {normal!r} must be 'x' or 'y'")
    along = "y" if normal == "x" else "x"
    qname, vel = ("qx", "u") if normal == "x" else ("qy", "v")
    if qname in fields:
        q = fields[qname].fillna(0.0)
    else:
        if bulk_density is None or not (bulk_density > 0):
            raise ValueError(f"bulk_density = {bulk_density!r} must be > 0 kg/m^3 for Fields "
                             f"without {qname!r}")
        q = (bulk_density * fields["h"] * fields[vel]).fillna(0.0)
    c = fields[along].values
    flux = q.sum(along) * float(c[1] - c[0])
    if particle_mass is not None:
        if not (particle_mass > 0):
            raise ValueError(f"particle_mass = {particle_mass!r} must be > 0 kg")
        return (flux / particle_mass).assign_attrs(
            units="1/s", long_name=f"particle flux through {normal}-sections")
    return flux.assign_attrs(units="kg/s", long_name=f"mass flux through {normal}-sections")


# --------------------------------------------------------------------------------- whole runs
@dataclass
class CGRun:
    """Result of :func:`coarse_grain_snapshots`: time-averaged, per-window, per-snapshot Fields."""
    fields: xr.Dataset
    """time-averaged Fields (model="dpm"), with the steady-state error maps of the last snapshot"""
    per_time: xr.Dataset
    """per-snapshot Fields on (time, y, x), with the phi of the average"""
    raw: xr.Dataset
    """time-averaged raw z-integrated CG Dataset"""
    windows: list = field(default_factory=list)
    """Fields of ``n_windows`` consecutive, disjoint blocks of snapshots (same phi): the
    independent samples of the metrics' error bars (compare.metrics.spread)"""


def _cg_all(snaps, grid, params, quantile_h, base_layer=None):
    raws, hqs = [], []
    for s in snaps:
        raws.append(coarse_grain(s, grid, params, stress=True, base_layer=base_layer))
        if quantile_h:
            hqs.append(h_quantile(s, grid, params))
    if not raws:
        raise ConfigError("coarse_grain_snapshots got no snapshots")
    return raws, hqs


def _nanmean(arrs):
    if not arrs:
        return None
    with warnings.catch_warnings():  # cells empty in every snapshot stay NaN
        warnings.simplefilter("ignore", RuntimeWarning)
        return np.nanmean(np.stack(arrs), axis=0)


def coarse_grain_snapshots(snaps, grid: CGGrid, params: CGParams = CGParams(), *, z_extent: float,
                           phi="auto", phi_box=(0.10, 0.15, 0.05, 0.10), min_count: float = 10.0,
                           n_windows: int = 1, quantile_h: bool = True,
                           base_layer: float | None = None,
                           attrs: dict | None = None) -> CGRun:
    """Coarse-grain an iterable of snapshot dicts on a depth grid and time-average them.

    phi is estimated once from the time average (``"auto"``) and then used for every snapshot
    and window, so that h_t and h_avg in the steady-state error (5.12) share it.
    min_count: cells with fewer particles (5.13) are left out of the steady-state error maps
        (5.12) only [1], >= 0.
    n_windows: split the snapshots into this many consecutive blocks (>= 1, at most the
        number of snapshots) and time-average each into :attr:`CGRun.windows`.
    base_layer: height [m] above the base of the grains whose velocity is the basal velocity
        ``u_base``, ``v_base`` (:func:`coarse_grain`); None leaves them out.
    """
    check_range("min_count", min_count, 0.0, None)
    raws, hqs = _cg_all(snaps, grid, params, quantile_h, base_layer)
    check_range("n_windows", n_windows, 1, len(raws))
    avg = time_average(raws)
    fields = depth_fields(avg, z_extent=z_extent, phi=phi, phi_box=phi_box, h_alt=_nanmean(hqs),
                          attrs=attrs)
    phi_val = fields.attrs["phi"]
    per = [depth_fields(r, z_extent=z_extent, phi=phi_val, h_alt=hq, attrs=attrs) for r, hq in
           zip(raws, hqs if hqs else [None] * len(raws), strict=True)]
    per_time = xr.concat(per, dim="time", combine_attrs="override", data_vars="all")
    per_time = per_time.assign_coords(
        time=("time", [r.attrs["time"] for r in raws], {"units": "s"}))
    blocks = np.array_split(np.arange(len(raws)), int(n_windows))
    windows = [depth_fields(time_average([raws[i] for i in b]), z_extent=z_extent, phi=phi_val,
                            h_alt=_nanmean([hqs[i] for i in b]) if hqs else None, attrs=attrs)
               for b in blocks] if n_windows > 1 else [fields]
    err = steady_state_error(per[-1], fields, min_count)
    fields["h_err"] = err["h_err"]
    fields["speed_err"] = err["speed_err"]
    fields.attrs["min_count_5_13"] = float(min_count)
    return CGRun(fields=fields, per_time=per_time, raw=avg, windows=windows)


def reduce_plate_flow(snaps, grid: CGGrid, params: CGParams, *, z_cut: float,
                      column_fraction: float, base_layer: float, phi="auto",
                      phi_box=(0.10, 0.15, 0.05, 0.10), min_count: float = 10.0,
                      n_windows: int = 1, attrs: dict | None = None
                      ) -> tuple[CGRun, str, float | None]:
    """The plate flow of a DPM run's snapshots, coarse-grained: the one reduction that
    ``granjet compare``, the study's DPM cases and the thesis references share.

    z_cut [m]: :func:`plate_flow`'s height above the base; column_fraction: the falling-column
    rule's fraction of the fall speed (:func:`column_vz`; 0 keeps the column), needing the
    snapshots' ``fall_height_m`` and ``inclination_deg``; base_layer [m]: the basal layer of
    ``u_base``. The rule's text and the column's v_z bound go into the Fields' attrs
    (``plate_flow_rule``, ``z_cut_m``, ``base_layer_m``, ``column_vz_m_s``). Returns (the
    :class:`CGRun`, the rule's text, the v_z bound [m/s] or None).
    """
    check_range("column_fraction", column_fraction, 0.0, 1.0)
    check_range("base_layer", base_layer, 0.0, None, lo_open=True)
    s0 = snaps[-1]
    cvz = None
    if column_fraction > 0:
        if not (np.isfinite(s0["fall_height_m"]) and np.isfinite(s0["inclination_deg"])):
            raise ConfigError("the falling-column rule needs the snapshots' fall_height_m and "
                              "inclination_deg; set column_fraction = 0 to keep the column")
        cvz = column_vz(s0["fall_height_m"], s0["inclination_deg"],
                        float(np.linalg.norm(s0["gravity"])), column_fraction)
    flow = (plate_flow(s, z_cut, column_vz=cvz) for s in snaps)    # one snapshot at a time
    rule = PLATE_FLOW_RULE + ("; " + COLUMN_RULE.format(fraction=column_fraction)
                              if cvz is not None else "")
    attrs = dict(attrs or {}, plate_flow_rule=rule, z_cut_m=z_cut, base_layer_m=base_layer,
                 column_vz_m_s=np.nan if cvz is None else cvz)
    res = coarse_grain_snapshots(flow, grid, params, z_extent=z_cut, phi=phi, phi_box=phi_box,
                                 min_count=min_count, n_windows=n_windows,
                                 base_layer=base_layer, attrs=attrs)
    return res, rule, cvz


# ------------------------------------------------------------ depth profiles of periodic boxes
_EXTENSIVE = {"count": "m^-3", "density": "kg m^-3", "volume": "1", "momentum": "kg m^-2 s^-1",
              "mvv": "kg m^-1 s^-2", "contact_stress": "Pa", "ifd": "N m^-3"}


def depth_profile(snaps, z, params: CGParams, *, periodic: dict, stress: bool = True
                  ) -> xr.Dataset:
    """Depth profiles (z) of a box periodic in x and y: the snapshots coarse-grained with the
    1-D kernel in z, integrated over the whole periodic plane, divided by its area and
    time-averaged; then :func:`derive` (velocity, kinetic and total stress).

    z: node heights [m] (uniform). periodic: {"x": (x0, x1), "y": (y0, y1)} [m], both axes.
    Variables in 3-D units (kg/m^3, Pa, ...): the plane average of the 3-D fields, as if the
    kernel were the 3-D Gaussian wrapped in x and y (its integral over the periodic plane is
    the 1-D kernel in z over the area).
    """
    per = dict(periodic or {})
    if set(per) != {"x", "y"}:
        raise ConfigError(f"periodic = {periodic!r} is not allowed: depth profiles need both x "
                          "and y periodic, {'x': (x0, x1), 'y': (y0, y1)} [m]")
    grid = CGGrid(x=np.zeros(1), y=np.zeros(1), z=np.asarray(z, float), integrate=("x", "y"))
    area = float(np.diff(per["x"])[0] * np.diff(per["y"])[0])
    raws = [coarse_grain(s, grid, params, stress=stress, periodic=per) for s in snaps]
    if not raws:
        raise ConfigError("depth_profile got no snapshots")
    avg = time_average(raws)
    for k, unit in _EXTENSIVE.items():
        if k in avg:
            avg[k] = (avg[k] / area).assign_attrs(avg[k].attrs, units=unit)
    avg.attrs["plane_area_m2"] = area
    return derive(avg)
