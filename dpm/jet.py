"""The granular-jet scenario of the thesis (chapter 3): rough base, funnel, top-up, removal.

Plate frame everywhere: x down-slope, y across, z normal to the plate, gravity
(g sin zeta, 0, -g cos zeta). The geometry functions are pure numpy (plus one numba kernel
for random placement) and can be used and tested without a running simulation;
:class:`JetScenario` puts them on a :class:`dpm.Simulation` and keeps the scenario's own
state (insertion RNG, counters, outlet bookkeeping) so that it can be checkpointed with the
solver and resumed bitwise.

Funnel (thesis §3.3, MercuryDPM ``Funnel::create_funnel``): n_z rings of fixed particles in
planes normal to gravity; ring k (k = 0 top, n_z - 1 outlet) has centre radius
``R_k = D/2 + (n_z - 1 - k) d sin a + r`` and sits ``(n_z - 1 - k) d cos a`` above the outlet
along the axis, so neighbouring rings touch (their centres are d apart) and the clear outlet
diameter is D. Each ring holds ``ceil(2 pi R_k / d)`` particles (spacing <= d: no gaps).
"""
from __future__ import annotations

import json
import math

import numba
import numpy as np
from scipy.spatial import cKDTree

from .config import JetConfig
from .config import funnel_geometry as _funnel_geometry_uncached
from .kernels import _cell_coord

_GEOMETRY: dict = {}

#: the inner list's largest pair gap in particle diameters: each particle's share of it grows
#: with its speed (dpm.kernels.inner_share), from 11 um for the slow plate flow to 90 um for
#: the falling column (~1 m/s, 8 um a step; d = 0.6 mm), which then lasts ~11 steps. The
#: choice cannot change the trajectory (the force loop visits the same contacts in the same
#: order); tests/dpm/test_determinism.py checks it bitwise. Measured: docs/performance.md.
INNER_SKIN_D = 0.3

#: a new jet's Verlet skin in particle diameters and its per-particle shares
#: (dpm.Simulation's skin, share_steps): the falling column and the sheet (a few percent of the
#: particles, ~1 m/s) get up to skin / 2, the slow heap skin / 8 plus its speed's 30 steps, so
#: the list lasts ~25 steps at the thesis's late state where one skin of 0.3 d for all lasted
#: ~10 (docs/performance.md). A resumed run keeps the settings it was started with.
VERLET_SKIN_D = 0.8
VERLET_SHARE_STEPS = 30


def funnel_geometry(cfg: JetConfig) -> dict:
    """dpm.config.funnel_geometry, memoised (a pure function of the frozen config; the events
    ask for it several times each)."""
    key = id(cfg)
    hit = _GEOMETRY.get(key)
    if hit is None or hit[0] is not cfg:
        hit = _GEOMETRY[key] = (cfg, _funnel_geometry_uncached(cfg))
    return hit[1]


# ---------------------------------------------------------------------------------------------
# rough base: random sequential addition of discs (numba) on the plate
# ---------------------------------------------------------------------------------------------
def rsa_discs_reference(cand: np.ndarray, d: float, n_target: int) -> np.ndarray:
    """NumPy O(k^2) reference of the placement rule (tests only): accepted centres (m, 2)."""
    acc: list[np.ndarray] = []
    for c in cand:
        if len(acc) >= n_target:
            break
        if not acc or np.min(np.sum((np.asarray(acc) - c) ** 2, axis=1)) >= d * d:
            acc.append(c)
    return np.asarray(acc).reshape(-1, 2)


def rough_base_positions(x_range, y_range, diameter: float, coverage: float,
                         rng: np.random.Generator, attempts_per_particle: int = 100,
                         z: float = 0.0) -> np.ndarray:
    """Random, non-overlapping discs of diameter d covering ``coverage`` of the plate.

    Centres uniform in the rectangle, accepted in order if at least d from every accepted
    centre (random sequential addition, jamming at 0.547). Raises ValueError naming
    ``base.coverage`` if the target is not reached within the attempts.
    Returns (N, 3) centres at height z, m.
    """
    (x0, x1), (y0, y1) = x_range, y_range
    area = (x1 - x0) * (y1 - y0)
    n_target = int(round(coverage * area / (math.pi * diameter**2 / 4.0)))
    if n_target == 0:
        return np.zeros((0, 3))
    nx = max(1, int((x1 - x0) / diameter))
    ny = max(1, int((y1 - y0) / diameter))
    # cells must be at least d wide for the 3x3 search to be exhaustive
    cdx, cdy = (x1 - x0) / nx, (y1 - y0) / ny
    assert cdx >= diameter and cdy >= diameter
    head = -np.ones(nx * ny, dtype=np.int64)
    nxt = -np.ones(n_target, dtype=np.int64)
    acc = np.zeros((n_target, 2))
    n_acc = 0
    budget = attempts_per_particle * n_target
    batch = 1 << 18
    while n_acc < n_target and budget > 0:
        k = min(batch, budget)
        budget -= k
        cand = np.column_stack([rng.uniform(x0, x1, k), rng.uniform(y0, y1, k)])
        n_acc = _rsa_grid(cand, diameter, x0, y0, cdx, cdy, nx, ny, head, nxt, acc, n_acc, n_target)
    if n_acc < n_target:
        raise ValueError(
            f"base.coverage = {coverage:g} not reached: random placement stopped at "
            f"{n_acc * math.pi * diameter**2 / 4 / area:.4f} after {attempts_per_particle} "
            "attempts per particle (raise base.attempts_per_particle or lower base.coverage; "
            "limit 0.547)")
    return np.column_stack([acc[:n_acc], np.full(n_acc, float(z))])


@numba.njit(cache=True)
def _rsa_grid(cand, d, x0, y0, cdx, cdy, nx, ny, head, nxt, acc_xy, n_acc, n_target):
    """Accept candidates (in order) whose disc does not overlap an accepted one.

    cand (k, 2); cells cdx x cdy (both >= d, so overlapping discs are in neighbouring cells);
    head (nx*ny,) last accepted index per cell (-1 none) and nxt a linked list; acc_xy (cap, 2)
    accepted centres, n_acc how many so far. Returns the new n_acc.
    """
    d2 = d * d
    for c in range(cand.shape[0]):
        if n_acc >= n_target:
            break
        x = cand[c, 0]
        y = cand[c, 1]
        cx = min(int((x - x0) / cdx), nx - 1)
        cy = min(int((y - y0) / cdy), ny - 1)
        ok = True
        for ix in range(max(cx - 1, 0), min(cx + 2, nx)):
            for iy in range(max(cy - 1, 0), min(cy + 2, ny)):
                p = head[ix * ny + iy]
                while p >= 0:
                    dx = acc_xy[p, 0] - x
                    dy = acc_xy[p, 1] - y
                    if dx * dx + dy * dy < d2:
                        ok = False
                        break
                    p = nxt[p]
                if not ok:
                    break
            if not ok:
                break
        if ok:
            acc_xy[n_acc, 0] = x
            acc_xy[n_acc, 1] = y
            cell = cx * ny + cy
            nxt[n_acc] = head[cell]
            head[cell] = n_acc
            n_acc += 1
    return n_acc


# ---------------------------------------------------------------------------------------------
# funnel
# ---------------------------------------------------------------------------------------------
def _funnel_frame(zeta: float):
    """Unit vectors: up (against gravity), e1 (in the x-z plane, normal to up), e2 = y."""
    up = np.array([-math.sin(zeta), 0.0, math.cos(zeta)])
    e1 = np.array([math.cos(zeta), 0.0, math.sin(zeta)])
    e2 = np.array([0.0, 1.0, 0.0])
    return up, e1, e2


def funnel_ring_positions(cfg: JetConfig) -> tuple[np.ndarray, np.ndarray]:
    """Centres of the funnel's fixed particles (M, 3), m, and the ring index (M,) of each."""
    geo = funnel_geometry(cfg)
    f, d = cfg.funnel, cfg.species.diameter
    a = math.radians(f.growth_angle_deg)
    up, e1, e2 = _funnel_frame(cfg.zeta)
    outlet = np.asarray(geo["outlet"])
    out, ring = [], []
    for k, rk in enumerate(geo["ring_radii"]):
        s_k = (f.n_rings - 1 - k) * d * math.cos(a)
        nc = int(math.ceil(2.0 * math.pi * rk / d))
        th = 2.0 * math.pi * np.arange(nc) / nc
        c = outlet + s_k * up
        out.append(c + rk * (np.cos(th)[:, None] * e1 + np.sin(th)[:, None] * e2))
        ring.append(np.full(nc, k))
    return np.concatenate(out), np.concatenate(ring)


def funnel_local(cfg: JetConfig, positions: np.ndarray,
                 s_min: float | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Axial height s above the outlet plane and radial distance from the axis, m. With s_min
    [m], the radial distance only where s > s_min (inf elsewhere): a jet's events ask about
    the funnel, and most particles lie far below it."""
    geo = funnel_geometry(cfg)
    up, _, _ = _funnel_frame(cfg.zeta)
    rel = np.asarray(positions) - np.asarray(geo["outlet"])
    s = rel @ up
    if s_min is None:
        return s, np.linalg.norm(rel - s[:, None] * up, axis=1)
    radial = np.full(len(s), np.inf)
    above = s > s_min
    radial[above] = np.linalg.norm(rel[above] - s[above, None] * up, axis=1)
    return s, radial


def fill_region(cfg: JetConfig) -> tuple[float, float]:
    """Axial range [s_lo, s_hi] above the outlet where new particles are inserted, m."""
    geo = funnel_geometry(cfg)
    h = geo["height"]
    return h * (1.0 - cfg.funnel.fill_fraction), h


def inner_radius(cfg: JetConfig, s: np.ndarray) -> np.ndarray:
    """Largest radial distance of a free particle centre at axial height s that clears the
    ring particles: the ring centres lie on a line at angle a to the axis, so clearing it by
    d needs a radial offset d / cos a (m)."""
    f, d = cfg.funnel, cfg.species.diameter
    a = math.radians(f.growth_angle_deg)
    rc = 0.5 * f.outlet_diameter + 0.5 * d + np.asarray(s) * math.tan(a)
    return np.maximum(rc - d / math.cos(a), 0.0)


def insertion_candidates(cfg: JetConfig, rng: np.random.Generator, n: int) -> np.ndarray:
    """n random centres, uniform by volume in the fill region of the funnel (n, 3), m."""
    s_lo, s_hi = fill_region(cfg)
    up, e1, e2 = _funnel_frame(cfg.zeta)
    outlet = np.asarray(funnel_geometry(cfg)["outlet"])
    # uniform in volume of a frustum: draw s with density ~ R(s)^2 by rejection-free inversion
    # on a fine table (R is linear in s), then the radius ~ sqrt(U) R(s)
    u = rng.random((n, 3))
    grid = np.linspace(s_lo, s_hi, 257)
    w = inner_radius(cfg, grid) ** 2
    cdf = np.concatenate([[0.0], np.cumsum(0.5 * (w[1:] + w[:-1]) * np.diff(grid))])
    if cdf[-1] <= 0:
        return np.zeros((0, 3))
    s = np.interp(u[:, 0] * cdf[-1], cdf, grid)
    rad = inner_radius(cfg, s) * np.sqrt(u[:, 1])
    th = 2.0 * math.pi * u[:, 2]
    return (outlet + s[:, None] * up + (rad * np.cos(th))[:, None] * e1
            + (rad * np.sin(th))[:, None] * e2)


def accept_non_overlapping(cand: np.ndarray, existing: np.ndarray, diameter: float) -> np.ndarray:
    """Indices of candidates kept, in order: each at least d from every existing centre and
    from every earlier kept candidate (equal spheres of diameter d).

    One pass on a cell grid over the candidates' box: with the ~10^5 centres of the kinetic
    case's funnel, 2 ms an event, where two k-d trees took 18 ms."""
    cand = np.ascontiguousarray(cand, dtype=float).reshape(-1, 3)
    if len(cand) == 0:
        return np.zeros(0, dtype=np.int64)
    existing = np.ascontiguousarray(existing, dtype=float).reshape(-1, 3)
    d = float(diameter)
    lo, hi = cand.min(axis=0) - d, cand.max(axis=0) + d
    # cells of side >= d (an overlap lies in a neighbouring cell), at most ~4 per candidate
    # or per existing centre
    ncell = np.maximum(1, ((hi - lo) / d).astype(np.int64))
    while int(np.prod(ncell)) > 4 * (len(cand) + len(existing)) + 64:
        ncell = np.maximum(1, ncell // 2)
    return np.flatnonzero(_accept_grid(existing, cand, d, lo, hi, (hi - lo) / ncell, ncell))


@numba.njit(cache=True)
def _accept_grid(existing, cand, d, lo, hi, side, ncell):
    """The candidates' kept mask: in order, a candidate is kept (and enters the grid) if no
    centre in the grid is closer than d. The existing centres inside (lo, hi) enter first
    (one outside is at least d from every candidate). Linked-list cells of side `side`
    (>= d) from `lo`, ncell per axis; a candidate's row in the lists is n_existing + its
    index."""
    ne = existing.shape[0]
    nx, ny, nz = ncell[0], ncell[1], ncell[2]
    head = np.full(nx * ny * nz, -1, dtype=np.int64)
    nxt = np.empty(ne + cand.shape[0], dtype=np.int64)
    for p in range(ne):
        e = existing[p]
        if (lo[0] < e[0] < hi[0]) and (lo[1] < e[1] < hi[1]) and (lo[2] < e[2] < hi[2]):
            ix = _cell_coord(e[0], lo[0], side[0], nx, False)
            iy = _cell_coord(e[1], lo[1], side[1], ny, False)
            iz = _cell_coord(e[2], lo[2], side[2], nz, False)
            cell = (ix * ny + iy) * nz + iz
            nxt[p] = head[cell]
            head[cell] = p
    kept = np.zeros(cand.shape[0], dtype=np.bool_)
    d2 = d * d
    for k in range(cand.shape[0]):
        c = cand[k]
        cx = _cell_coord(c[0], lo[0], side[0], nx, False)
        cy = _cell_coord(c[1], lo[1], side[1], ny, False)
        cz = _cell_coord(c[2], lo[2], side[2], nz, False)
        ok = True
        for ix in range(max(cx - 1, 0), min(cx + 2, nx)):
            for iy in range(max(cy - 1, 0), min(cy + 2, ny)):
                for iz in range(max(cz - 1, 0), min(cz + 2, nz)):
                    q = head[(ix * ny + iy) * nz + iz]
                    while q >= 0 and ok:
                        o = existing[q] if q < ne else cand[q - ne]
                        dx = o[0] - c[0]
                        dy = o[1] - c[1]
                        dz = o[2] - c[2]
                        ok = dx * dx + dy * dy + dz * dz >= d2
                        q = nxt[q]
        if ok:
            kept[k] = True
            cell = (cx * ny + cy) * nz + cz
            nxt[ne + k] = head[cell]
            head[cell] = ne + k
    return kept


def accept_until_failed(cand: np.ndarray, existing, diameter: float, max_failed: int,
                        failed: int = 0, placed: np.ndarray | None = None):
    """MercuryDPM's insertion loop (InsertionBoundary::checkBoundaryBeforeTimeStep): take the
    candidates in order, keep each that is at least d from every existing centre (an array or
    a cKDTree of them), from every earlier `placed` one and every kept one; stop after
    max_failed + 1 failures in a row, counting the `failed` ones a previous batch ended with.
    Returns (kept indices, stopped, failures in a row at the end)."""
    kept: list[int] = []
    if len(cand) == 0:
        return np.zeros(0, dtype=np.int64), False, failed
    tree = existing if isinstance(existing, cKDTree) else (
        cKDTree(existing) if len(existing) else None)
    free = np.ones(len(cand), dtype=bool)
    if tree is not None:
        dist, _ = tree.query(cand, k=1, distance_upper_bound=diameter)
        free = dist >= diameter
    prior = np.zeros((0, 3)) if placed is None else np.asarray(placed)
    d2 = diameter * diameter
    for m in range(len(cand)):
        ok = bool(free[m])
        if ok:
            others = np.concatenate([prior, cand[kept]]) if kept else prior
            ok = len(others) == 0 or bool(np.min(np.sum((others - cand[m]) ** 2, axis=1)) >= d2)
        if ok:
            kept.append(m)
            failed = 0
        else:
            failed += 1
            if failed > max_failed:
                return np.asarray(kept, dtype=np.int64), True, failed
    return np.asarray(kept, dtype=np.int64), False, failed


def clear_radius(cfg: JetConfig, s):
    """Radius of the ring particles' inner surface at axial height s above the outlet,
    D/2 + s tan a, m (inner_radius is the smaller one a free centre can reach)."""
    f = cfg.funnel
    return 0.5 * f.outlet_diameter + s * math.tan(math.radians(f.growth_angle_deg))


def funnel_interior_volume(cfg: JetConfig, s_lo: float, s_hi: float) -> float:
    """Volume inside the ring particles' inner surfaces between axial heights s_lo and s_hi
    above the outlet (a cone frustum of radii clear_radius), m^3."""
    r0, r1 = clear_radius(cfg, s_lo), clear_radius(cfg, s_hi)
    return math.pi * (s_hi - s_lo) * (r0 * r0 + r0 * r1 + r1 * r1) / 3.0


def funnel_fill(cfg: JetConfig, positions: np.ndarray) -> dict:
    """How full the funnel is: free particles with centres inside the funnel (axial height in
    [0, H], radial distance within the clear radius D/2 + s tan a), their volume fraction in
    the funnel's interior, and the volume fraction in the fill region (1)."""
    s, radial = funnel_local(cfg, positions)
    d = cfg.species.diameter
    h = funnel_geometry(cfg)["height"]
    inside = (s >= 0.0) & (s <= h) & (radial <= clear_radius(cfg, s))
    s_lo, s_hi = fill_region(cfg)
    in_fill = inside & (s >= s_lo)
    vp = math.pi * d**3 / 6.0
    return dict(n_funnel=int(inside.sum()),
                phi_funnel=float(inside.sum() * vp / funnel_interior_volume(cfg, 0.0, h)),
                n_fill=int(in_fill.sum()),
                phi_fill=float(in_fill.sum() * vp / funnel_interior_volume(cfg, s_lo, s_hi)))


def outside_xy(positions: np.ndarray, cfg: JetConfig) -> np.ndarray:
    """True where a centre has left the x or y range (thesis §3.5)."""
    (x0, x1), (y0, y1) = cfg.domain.x, cfg.domain.y
    p = np.asarray(positions)
    return (p[:, 0] < x0) | (p[:, 0] > x1) | (p[:, 1] < y0) | (p[:, 1] > y1)


def below_outlet(cfg: JetConfig, positions: np.ndarray) -> np.ndarray:
    """True where a centre lies more than funnel.remove_below_outlet below the outlet plane,
    along gravity (the plane through the outlet centre normal to gravity)."""
    s, _ = funnel_local(cfg, positions)
    return s < -cfg.funnel.remove_below_outlet


def section_flux(positions, velocities, masses, sections, width):
    """Particle and mass flux through planes x = x_s (5.10), estimated from the slab
    |x - x_s| < width/2: N_dot = sum u_i / width (1/s), M_dot = sum m_i u_i / width (kg/s)."""
    x = positions[:, 0]
    u = velocities[:, 0]
    n_dot = np.empty(len(sections))
    m_dot = np.empty(len(sections))
    for k, xs in enumerate(sections):
        sel = np.abs(x - xs) < 0.5 * width
        n_dot[k] = u[sel].sum() / width
        m_dot[k] = (masses[sel] * u[sel]).sum() / width
    return n_dot, m_dot


def falling_column(cfg: JetConfig, positions, velocities):
    """Speed and radius of the falling jet between the heights output.column_band above the
    plate (the jet's free fall, below the outlet and above the pile under it).

    A particle belongs to the column if its centre is in the band, within one outlet
    diameter of the funnel axis (the line through the outlet along gravity) and moving down
    along gravity. Returns (mean speed m/s, radius m = sqrt(2 <r^2>), the radius of a
    uniformly filled disc with that mean square distance, count); NaN when empty."""
    geo = funnel_geometry(cfg)
    g_hat = np.asarray(cfg.gravity_vector, dtype=float)
    g_hat = g_hat / np.linalg.norm(g_hat)
    rel = np.asarray(positions) - np.asarray(geo["outlet"])
    s = rel @ g_hat
    radial2 = np.sum((rel - s[:, None] * g_hat) ** 2, axis=1)
    z = np.asarray(positions)[:, 2] - cfg.domain.z[0]
    lo, hi = cfg.output.column_band
    sel = ((z >= lo) & (z <= hi) & (radial2 < cfg.funnel.outlet_diameter ** 2)
           & (np.asarray(velocities) @ g_hat > 0.0))
    n = int(sel.sum())
    if n == 0:
        return float("nan"), float("nan"), 0
    speed = float(np.linalg.norm(np.asarray(velocities)[sel], axis=1).mean())
    return speed, float(np.sqrt(2.0 * radial2[sel].mean())), n


def jet_inputs(cfg: JetConfig) -> dict:
    """The jet's inputs as another model needs them (written to RUN_DIR/inputs.json): the
    plate, the inclination, the fall height and nozzle, where the funnel axis meets the
    plate, the particles (SI units)."""
    geo = funnel_geometry(cfg)
    return {"inclination_deg": float(cfg.domain.inclination_deg),
            "fall_height_m": float(cfg.funnel.fall_height),
            "fall_height_reference": cfg.funnel.fall_height_reference,
            "nozzle_diameter_m": float(cfg.funnel.outlet_diameter),
            "gravity_m_s2": float(cfg.domain.gravity),
            "impact_x_m": float(geo["impact"][0]), "impact_y_m": float(geo["impact"][1]),
            "outlet_m": [float(v) for v in geo["outlet"]],
            "plate_x_m": [float(v) for v in cfg.domain.x],
            "plate_y_m": [float(v) for v in cfg.domain.y],
            "particle_diameter_m": float(cfg.species.diameter),
            "particle_density_kg_m3": float(cfg.species.density)}


def jet_probe_plane(cfg: JetConfig) -> float:
    """z of the plane where jet particles are caught on their first arrival, m."""
    return cfg.domain.z[0] + cfg.jet_probe_height


def first_arrivals(cfg: JetConfig, ids, positions, velocities, arrived: np.ndarray):
    """Speeds of particles that are below the probe plane for the first time.

    `arrived` is a boolean array indexed by particle id (grown as needed), True once a
    particle has been below the plane; only particles that came from the funnel (above the
    plane, moving down) can arrive, so rebounds and the spreading flow are never counted
    twice. Returns (speeds of the new arrivals, updated `arrived`)."""
    h = jet_probe_plane(cfg)
    if len(ids) and ids.max() >= len(arrived):
        grown = np.zeros(max(int(ids.max()) + 1, 2 * len(arrived)), dtype=bool)
        grown[:len(arrived)] = arrived
        arrived = grown
    below = positions[:, 2] < h
    new = below & ~arrived[ids]
    arrived[ids[below]] = True
    return np.linalg.norm(velocities[new], axis=1), arrived


# ---------------------------------------------------------------------------------------------
# the scenario on a Simulation
# ---------------------------------------------------------------------------------------------
def _sorted_ids(sim) -> np.ndarray:
    ids = getattr(sim, "particle_ids", None)
    return np.asarray(ids) if ids is not None else np.sort(np.asarray(sim.ids))


def simulation_box(cfg: JetConfig) -> tuple:
    """Box handed to the solver (it only sizes the cell grid): the domain, reaching down to the
    base particles' bottoms and up to the funnel's top, m."""
    d = cfg.species.diameter
    geo = funnel_geometry(cfg)
    z0 = cfg.domain.z[0] - d
    z1 = max(cfg.domain.z[1], geo["extent"]["z"][1] + d)
    return (tuple(cfg.domain.x), tuple(cfg.domain.y), (z0, z1))


class JetScenario:
    """Builds the jet on a :class:`dpm.Simulation` and performs the periodic boundary events.

    State of its own (all checkpointed): the insertion RNG, counters (inserted, removed,
    passed through the outlet), the ids above the outlet plane at the last event.
    """

    def __init__(self, cfg: JetConfig, sim, rng: np.random.Generator, counters: dict | None = None,
                 in_funnel_ids: np.ndarray | None = None, n_fixed: int = 0,
                 arrived: np.ndarray | None = None, probe_acc=None):
        self.cfg = cfg
        self.sim = sim
        # built or resumed, the jet's inner skin (not part of the trajectory: INNER_SKIN_D)
        sim.set_inner_skin(min(INNER_SKIN_D * sim.species.diameter, sim.skin))
        self.rng = rng
        self.counters = (dict(inserted=0, removed=0, outlet=0, events=0) if counters is None
                         else dict(counters))
        self.in_funnel_ids = (np.zeros(0, dtype=np.int64) if in_funnel_ids is None
                              else np.asarray(in_funnel_ids))
        self.n_fixed = int(n_fixed)
        # jet probe: ids that have reached the probe plane; speed sum/count since last read
        self.arrived = (np.zeros(0, dtype=bool) if arrived is None
                        else np.asarray(arrived, dtype=bool))
        self.probe_acc = [0.0, 0] if probe_acc is None else [float(probe_acc[0]), int(probe_acc[1])]

    # ---- construction
    @classmethod
    def build(cls, cfg: JetConfig):
        import dpm  # the core; imported lazily so that geometry works without it

        s = cfg.species
        species = dpm.Species(diameter=s.diameter, density=s.density,
                              collision_time=s.collision_time, restitution=s.restitution,
                              friction=s.friction, kt_over_kn=s.kt_over_kn,
                              gt_over_gn=s.gt_over_gn)
        sim = dpm.Simulation(species, domain=simulation_box(cfg), periodic=(False, False, False),
                             gravity=cfg.gravity_vector, timestep=cfg.timestep,
                             threads=cfg.run.threads or None,
                             skin=VERLET_SKIN_D * s.diameter, share_steps=VERLET_SHARE_STEPS)
        base_rng = np.random.default_rng([cfg.run.seed, 0])
        n_fixed = 0
        if cfg.base.rough:
            base = rough_base_positions(cfg.domain.x, cfg.domain.y, s.diameter, cfg.base.coverage,
                                        base_rng, cfg.base.attempts_per_particle, z=cfg.domain.z[0])
            sim.add_particles(base, fixed=True)
            n_fixed += len(base)
            # planar wall touching the base particles' bottoms: nothing falls through the gaps
            sim.add_wall((0.0, 0.0, 1.0), (0.0, 0.0, cfg.domain.z[0] - 0.5 * s.diameter))
        else:
            sim.add_wall((0.0, 0.0, 1.0), (0.0, 0.0, cfg.domain.z[0]))
        funnel, _ = funnel_ring_positions(cfg)
        sim.add_particles(funnel, fixed=True)
        n_fixed += len(funnel)
        scen = cls(cfg, sim, np.random.default_rng([cfg.run.seed, 1]), n_fixed=n_fixed)
        scen.in_funnel_ids = scen.top_up()
        # the fixed particles are never jet particles
        scen.arrived = np.zeros(int(_sorted_ids(sim).max()) + 1, dtype=bool)
        scen.arrived[_sorted_ids(sim)[np.asarray(sim.fixed)]] = True
        return scen

    # ---- events
    def _free_state(self):
        """ids, positions, velocities of the free particles (one read of the solver, in its
        row order: nothing here depends on the order, and sorting 10^5 ids per event cost
        more than the event itself)."""
        ids, pos, vel = self.sim.free_state()
        return ids.copy(), pos.copy(), vel.copy()

    #: how far outside the fill region, in particle diameters, a centre can overlap an insertion
    FILL_MARGIN_D = 2.0

    def _ids_in_funnel(self, ids, local):
        s, radial = local
        geo = funnel_geometry(self.cfg)
        inside = (s > 0.0) & (radial < geo["ring_radii"][0] + self.cfg.species.diameter)
        return ids[inside]

    def _near_fill(self, pos, local=None):
        """Mask of centres close enough to the fill region to overlap an insertion candidate
        (local: funnel_local(cfg, pos), if the caller has it)."""
        cfg, m = self.cfg, self.FILL_MARGIN_D * self.cfg.species.diameter
        s, radial = funnel_local(cfg, pos) if local is None else local
        s_lo, s_hi = fill_region(cfg)
        return ((s > s_lo - m) & (s < s_hi + m)
                & (radial < funnel_geometry(cfg)["ring_radii"][0] + m))

    def _funnel_s_min(self) -> float:
        """The axial height [m] above which _ids_in_funnel (s > 0) and _near_fill look at the
        radial distance: funnel_local's s_min for both."""
        return min(0.0, fill_region(self.cfg)[0] - self.FILL_MARGIN_D * self.cfg.species.diameter)

    def top_up(self, free_pos: np.ndarray | None = None, local=None) -> np.ndarray:
        """Insert particles at random non-overlapping positions in the fill region; returns
        their ids. `free_pos`: current free-particle centres, if the caller has them, and
        `local` their funnel_local coordinates."""
        cfg = self.cfg
        d = cfg.species.diameter
        mode = cfg.funnel.insertion
        if mode == "sweep":  # drawn first, as always: the default's RNG stream is unchanged
            cand = insertion_candidates(cfg, self.rng, cfg.funnel.insertion_attempts)
        if getattr(self, "_fixed_near", None) is None:
            # fixed particles never move: find once those near the fill region
            pos_all = np.asarray(self.sim.positions)
            fixed = np.asarray(self.sim.fixed)
            fp = pos_all[fixed]
            self._fixed_near = fp[self._near_fill(fp)]
        if free_pos is None:
            free_pos, local = self._free_state()[1], None
        existing = np.concatenate([self._fixed_near,
                                   free_pos[self._near_fill(free_pos, local)]])
        if mode == "sweep":
            new_pos = cand[accept_non_overlapping(cand, existing, d)]
        elif mode == "until_failed":
            new_pos = self._until_failed(existing)
        else:
            new_pos = self._keep_full(existing)
        new_ids = (self.sim.add_particles(new_pos) if len(new_pos)
                   else np.zeros(0, dtype=np.int64))
        self.counters["inserted"] += len(new_pos)
        return np.asarray(new_ids, dtype=np.int64)

    def _until_failed(self, existing: np.ndarray) -> np.ndarray:
        """Positions one at a time until max_failed + 1 in a row fail (MercuryDPM's loop),
        drawn in batches; the draws after the stop are discarded."""
        cfg, d = self.cfg, self.cfg.species.diameter
        batch = max(16, 4 * (cfg.funnel.max_failed + 1))
        tree = cKDTree(existing) if len(existing) else np.zeros((0, 3))
        placed, failed = np.zeros((0, 3)), 0
        while True:
            cand = insertion_candidates(cfg, self.rng, batch)
            if len(cand) == 0:
                return placed
            keep, stopped, failed = accept_until_failed(cand, tree, d, cfg.funnel.max_failed,
                                                        failed, placed)
            placed = np.concatenate([placed, cand[keep]])
            if stopped:
                return placed

    def _keep_full(self, existing: np.ndarray) -> np.ndarray:
        """Sweeps of insertion_attempts positions until a sweep inserts none. Terminates: each
        accepted sphere removes its volume from the finite fill region."""
        cfg, d = self.cfg, self.cfg.species.diameter
        placed = [np.zeros((0, 3))]
        while True:
            cand = insertion_candidates(cfg, self.rng, cfg.funnel.insertion_attempts)
            keep = accept_non_overlapping(cand, existing, d)
            if len(keep) == 0:
                return np.concatenate(placed)
            placed.append(cand[keep])
            existing = np.concatenate([existing, cand[keep]])

    def boundary_event(self) -> None:
        """Called every run.boundary_every steps, on one read of the state: the jet probe,
        removal of particles outside the x/y range (thesis §3.5; and, if
        funnel.remove_below_outlet is set, those fallen that far below the outlet), the outlet
        count (particles that were above the outlet plane at the last event and are below it
        now), top-up."""
        with self.sim.timer("boundaries"):
            cfg = self.cfg
            ids, pos, vel = self._free_state()
            speeds, self.arrived = first_arrivals(cfg, ids, pos, vel, self.arrived)
            self.probe_acc[0] += float(speeds.sum())
            self.probe_acc[1] += len(speeds)
            out = outside_xy(pos, cfg)
            if cfg.funnel.remove_below_outlet is not None:
                out |= below_outlet(cfg, pos)
            removed = ids[out]
            if out.any():
                # _free_state's arrays are the solver's free rows in order: remove by row
                self.sim.remove_rows(np.flatnonzero(out))
                ids, pos = ids[~out], pos[~out]
            self.counters["removed"] += len(removed)
            local = funnel_local(cfg, pos, s_min=self._funnel_s_min())    # for both uses below
            now_in = self._ids_in_funnel(ids, local)
            # the last event's funnel ids neither in the funnel now nor removed (the last
            # event's funnel ids were all free then, and only events remove): masks by id
            gone = np.ones(int(max(ids.max(initial=0), removed.max(initial=0),
                                   self.in_funnel_ids.max(initial=0))) + 1, dtype=bool)
            gone[now_in] = False
            gone[removed] = False
            passed = self.in_funnel_ids[gone[self.in_funnel_ids]]
            self.counters["outlet"] += len(passed)
            new_ids = self.top_up(pos, local)
            # inserted particles are in the fill region, above the outlet plane by construction;
            # their ids are new and increasing, so the sorted union is a concatenation (numpy
            # 2.4's union1d hashes: 31 ms an event for the kinetic funnel's 90,000 ids)
            self.in_funnel_ids = np.concatenate([np.sort(now_in), new_ids])
            self.counters["events"] += 1

    # ---- diagnostics
    def n_free(self) -> int:
        # fixed particles are never removed
        return int(self.sim.n_particles - self.n_fixed)

    def diagnostics(self) -> dict:
        """Instantaneous diagnostics (counters are cumulative)."""
        cfg, sim = self.cfg, self.sim
        _, pos, vel = sim.free_state()
        mass = sim.mass[:sim.n_free]
        n_dot, m_dot = section_flux(pos, vel, mass, cfg.output.flux_sections,
                                    cfg.output.flux_slab_width)
        # mean speed of the jet particles that first reached the probe plane since the last row
        n_probe = self.probe_acc[1]
        speed = self.probe_acc[0] / n_probe if n_probe else float("nan")
        self.probe_acc = [0.0, 0]
        row = dict(time=float(sim.time), step=int(sim.step_count),
                   inserted=self.counters["inserted"], removed=self.counters["removed"],
                   present=len(pos), outlet_passed=self.counters["outlet"],
                   kinetic_energy=float(sim.kinetic_energy()), jet_speed=speed,
                   jet_arrivals=n_probe)
        col_speed, col_radius, col_n = falling_column(cfg, pos, vel)
        row.update(column_speed_m_s=col_speed, column_radius_m=col_radius, column_count=col_n)
        for xs, nd, md in zip(cfg.output.flux_sections, n_dot, m_dot):
            row[f"flux_n_x{xs:.4f}"] = float(nd)
            row[f"flux_m_x{xs:.4f}"] = float(md)
        return row

    # ---- checkpoint support
    def state_dict(self) -> dict:
        return {
            "rng_state": np.array(json.dumps(self.rng.bit_generator.state)),
            "counters": np.array(json.dumps(self.counters)),
            "in_funnel_ids": np.asarray(self.in_funnel_ids, dtype=np.int64),
            "n_fixed": np.array(self.n_fixed, dtype=np.int64),
            "arrived": np.asarray(self.arrived, dtype=bool),
            "probe_acc": np.array(json.dumps(self.probe_acc)),
        }

    @classmethod
    def from_state_dict(cls, cfg: JetConfig, sim, d: dict):
        rng = np.random.default_rng()
        rng.bit_generator.state = json.loads(str(d["rng_state"]))
        return cls(cfg, sim, rng, counters=json.loads(str(d["counters"])),
                   in_funnel_ids=np.asarray(d["in_funnel_ids"], dtype=np.int64),
                   n_fixed=int(d["n_fixed"]), arrived=np.asarray(d["arrived"], dtype=bool),
                   probe_acc=json.loads(str(d["probe_acc"])))
